#!/usr/bin/env python3
"""Dump a C3D file's marker positions with ezc3d (an independent reader), for
relmo's oracle test (tests/c3d.rs, `RELMO_C3D_ORACLE`).

    python3 -m venv /tmp/c3dvenv && /tmp/c3dvenv/bin/pip install ezc3d
    /tmp/c3dvenv/bin/python scripts/c3d_oracle.py ../shared/data/c3d/Qualisys.c3d > /tmp/qualisys.json
    RELMO_C3D_ORACLE=/tmp/qualisys.json cargo test --test c3d oracle -- --nocapture

Output (JSON): file name, rate, units, labels, and per frame per marker
[x, y, z] in file units or null where ezc3d reports the sample invalid
(residual < 0, which ezc3d gives as NaN coordinates).
"""
import json
import math
import os
import sys

import ezc3d


def main() -> None:
    path = sys.argv[1]
    c = ezc3d.c3d(path)
    pts = c["data"]["points"]  # 4 × markers × frames
    labels = list(c["parameters"]["POINT"]["LABELS"]["value"])
    units = c["parameters"]["POINT"]["UNITS"]["value"]
    rate = float(c["header"]["points"]["frame_rate"])
    n_markers, n_frames = pts.shape[1], pts.shape[2]
    frames = []
    for t in range(n_frames):
        row = []
        for m in range(n_markers):
            x, y, z = (float(pts[a, m, t]) for a in range(3))
            row.append(None if any(math.isnan(v) for v in (x, y, z)) else [x, y, z])
        frames.append(row)
    json.dump(
        {
            "file": os.path.basename(path),
            "rate": rate,
            "units": units[0] if units else "",
            "labels": labels[:n_markers],
            "frames": frames,
        },
        sys.stdout,
    )


if __name__ == "__main__":
    main()
