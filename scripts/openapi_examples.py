#!/usr/bin/env python3
"""Writes openapi/examples.json: a request and a response example for every
operation of the API, taken from a real server on the repo's stick fixture.

    python3 scripts/openapi_examples.py http://127.0.0.1:PORT > openapi/examples.json

The server must hold nothing but `tests/fixtures/stick.amc` uploaded with
`stick.asf` (as `.ci/run` does before schemathesis). Long arrays of the
answers are cut to a few items so that the examples stay readable; the
examples are then checked against the spec's schemas by
`tests/openapi_examples.py` (in CI) and their presence by a unit test of
`src/http/examples.rs`. Regenerate `openapi/openapi.json` afterwards
(`cargo run -- openapi > openapi/openapi.json`, see README.md).
"""

import json
import sys
import time
import urllib.request

BASE = sys.argv[1].rstrip("/")


def call(method, path, body=None):
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(BASE + path, data=data, method=method)
    if body is not None:
        req.add_header("content-type", "application/json")
    try:
        with urllib.request.urlopen(req) as r:
            raw = r.read()
            return r.status, (json.loads(raw) if raw else None)
    except urllib.error.HTTPError as e:
        return e.code, json.loads(e.read())


def trim(v, n=3):
    """Arrays cut to n items, recursively (the examples must stay short)."""
    if isinstance(v, list):
        return [trim(x, n) for x in v[:n]]
    if isinstance(v, dict):
        return {k: trim(x, n) for k, x in v.items()}
    return v


def main():
    out = {}

    def record(op, status, response, request=None, n=3):
        entry = {"responses": {str(status): trim(response, n)}}
        if request is not None:
            entry["request"] = request
        if op in out:
            out[op]["responses"].update(entry["responses"])
        else:
            out[op] = entry

    motions = call("GET", "/v1/motions")[1]
    assert motions["total"] == 1, "the server must hold the stick fixture alone"
    motion = motions["results"][0]
    mid = motion["id"]
    record("list_motions", 200, motions)
    record("get_motion", 200, call("GET", f"/v1/motions/{mid}")[1])
    tasks = call("GET", "/v1/tasks")[1]
    record("list_tasks", 200, tasks)
    task = call("GET", f"/v1/tasks/{tasks['results'][0]['id']}")[1]
    record("get_task", 200, task)
    # an upload answers its task while it is still queued
    queued = dict(task, state="enqueued", motion_ids=[], finished_at=None)
    queued["progress"] = dict(task["progress"], done=0, frames=0)
    record("upload_motions", 202, queued,
           request={"motion": "(the bytes of stick.amc)", "skeleton": "(the bytes of stick.asf)",
                    "label": "walk"})
    patch = {"label": "walk"}
    record("update_motion", 200, call("PATCH", f"/v1/motions/{mid}", patch)[1], request=patch)
    record("get_features", 200, call("GET", f"/v1/motions/{mid}/features?rate=30")[1], n=2)
    record("get_segments", 200, call("GET", f"/v1/motions/{mid}/segments")[1])
    record("get_trajectories", 200,
           call("GET", f"/v1/motions/{mid}/trajectories?n_frames=2")[1], n=2)
    skeletons = call("GET", "/v1/skeletons")[1]
    record("list_skeletons", 200, skeletons)
    record("get_skeleton", 200, call("GET", f"/v1/skeletons/{skeletons['results'][0]['id']}")[1])

    query = {"example": {"motion_id": mid},
             "body_part": "legs", "mode": "fuzzy", "limit": 10}
    record("run_query", 200, call("POST", "/v1/queries", query)[1], request=query)

    learn = {"name": "walk", "examples": [{"motion_id": mid}]}
    status, template = call("POST", "/v1/templates", learn)
    assert status == 201, template
    record("learn_template", 201, template, request=learn, n=2)
    tid = template["id"]
    record("get_template", 200, call("GET", f"/v1/templates/{tid}")[1], n=2)
    record("list_templates", 200, call("GET", "/v1/templates")[1], n=1)
    edit = {"name": "walk", "delta": template["delta"]}
    record("edit_template", 200, call("PUT", f"/v1/templates/{tid}", edit)[1], request=edit, n=2)
    retrieve = {"limit": 10}
    record("retrieve_template_hits", 200,
           call("POST", f"/v1/templates/{tid}/retrieve", retrieve)[1], request=retrieve)
    annotate = {"motion_id": mid, "curve_step": 10}
    record("annotate_motion", 200, call("POST", "/v1/annotations", annotate)[1], request=annotate)
    classify = {"motion_id": mid, "from_frame": 0, "to_frame": 11}
    record("classify_motion", 200, call("POST", "/v1/classifications", classify)[1], request=classify)

    # the picture operations take the same bodies as their JSON twins
    for op, req in [("render_query_hits", query), ("render_annotation", annotate)]:
        for fmt in ("png", "svg"):
            out[f"{op}_{fmt}"] = {"request": req, "responses": {}}
    record("feature_set", 200, call("GET", "/v1/features")[1], n=2)
    record("healthz", 200, call("GET", "/healthz")[1])
    record("readyz", 200, call("GET", "/readyz")[1])

    status, _ = call("DELETE", f"/v1/templates/{tid}")
    assert status == 204
    # the path parameter `id` of the operations that take one
    out["_ids"] = {"motion": mid, "template": tid, "task": task["id"],
                   "skeleton": skeletons["results"][0]["id"]}
    json.dump(out, sys.stdout, indent=1, sort_keys=True, ensure_ascii=False)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
