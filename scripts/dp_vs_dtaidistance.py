#!/usr/bin/env python3
"""relmo's subsequence-DTW kernel against dtaidistance's, in one run.

    python3 scripts/dp_vs_dtaidistance.py [--data ../shared/data] [--repeat 3]

Needs `dtaidistance` (PyPI, with its C extension) and numpy, e.g. in a venv:
`python3 -m venv /tmp/dtai && /tmp/dtai/bin/pip install dtaidistance numpy`,
then run the script with that interpreter. RELMO_BENCH_BIN names the relmo-bench binary
(default target/release/relmo-bench: cargo build --release -p relmo-bench).

relmo: `relmo-bench templates` (one core): the Δ_C curves of the 11 class
motion templates learnt from the shared HDM05 clips over the 1,320-document
database, its "cells/s per core" line.

dtaidistance: the same DP shape, one query of K frames per template against
one series of the database's length, with 39 dimensions (the features),
through its public subsequence API `SubsequenceAlignment(...).align_fast()`
(C, one thread; its cost per cell does not depend on the values, which are
random 0/1 here). Cells = K × N, summed over the templates.

The two alternate `--repeat` times; each reports its fastest and slowest
run, and the ratio is of the fastest.
"""

import argparse
import os
import re
import subprocess
import sys
import time

import numpy as np
from dtaidistance.subsequence.subsequencealignment import SubsequenceAlignment


def relmo_run(binary, data):
    out = subprocess.run(
        [binary, "templates", "--data", data],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    m = re.search(r"subsequence DTW \(Δ_C only\): (\d+) cells in [0-9.]+ s: ([0-9.e+]+) cells/s", out)
    if not m:
        sys.exit("no cells/s line in the output of relmo-bench templates:\n" + out)
    ks = [int(k) for k in re.findall(r"K = +(\d+): +\d+ hits", out)]
    n = int(re.search(r"database: \d+ documents, (\d+) frames", out).group(1))
    return float(m.group(2)), ks, n


def dtai_run(ks, n, rng):
    series = rng.integers(0, 2, size=(n, 39)).astype(np.double)
    cells = 0
    t0 = time.perf_counter()
    for k in ks:
        query = rng.integers(0, 2, size=(k, 39)).astype(np.double)
        sa = SubsequenceAlignment(query, series, use_c=True)
        sa.align_fast()
        cells += k * n
    return cells / (time.perf_counter() - t0)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", default=os.environ.get("RELMO_DATA_DIR", "../shared/data"))
    p.add_argument("--repeat", type=int, default=3)
    a = p.parse_args()
    binary = os.environ.get("RELMO_BENCH_BIN", "target/release/relmo-bench")
    rng = np.random.default_rng(1)
    relmo, dtai = [], []
    ks, n = None, None
    for _ in range(a.repeat):
        r, ks, n = relmo_run(binary, a.data)
        relmo.append(r)
        dtai.append(dtai_run(ks, n, rng))
    print(f"shape: {len(ks)} templates, K = {sum(ks)} columns in all, N = {n} frames, 39 features")
    print(f"relmo        {max(relmo):.3e} cells/s (slowest run {min(relmo):.3e}), one core")
    print(f"dtaidistance {max(dtai):.3e} cells/s (slowest run {min(dtai):.3e}), one thread")
    print(f"ratio {max(relmo) / max(dtai):.1f}x (fastest runs; {min(relmo) / max(dtai):.1f}x-{max(relmo) / min(dtai):.1f}x over all pairs)")
    print(f"load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
