#!/usr/bin/env python3
"""Checks every example of openapi/openapi.json against its schema (JSON
Schema 2020-12, as OpenAPI 3.1 uses): request bodies, responses and
parameters. Run by .ci/run with the schemathesis venv's python, which has
`jsonschema_rs` (a dependency of schemathesis):

    python tests/openapi_examples.py openapi/openapi.json

Multipart bodies are skipped (their example names the file parts in words;
the parts are bytes). Exits non-zero, listing each example that fails.
"""

import json
import sys
import urllib.parse

from jsonschema_rs import Draft202012Validator


def main(path):
    spec = json.load(open(path))

    def check(pointer, example, where, failures):
        # the spec itself as the root schema (its other keys are unknown
        # keywords, which 2020-12 ignores), so that `#/components/…` resolve
        fragment = urllib.parse.quote(pointer, safe="/~")
        validator = Draft202012Validator(dict(spec, **{"$ref": f"#{fragment}"}))
        for e in validator.iter_errors(example):
            failures.append(f"{where}: {e.instance_path}: {e.message[:300]}")

    def esc(s):
        return s.replace("~", "~0").replace("/", "~1")

    failures, checked = [], 0
    for p, item in spec["paths"].items():
        for method, op in item.items():
            where = f"{method.upper()} {p}"
            base = f"/paths/{esc(p)}/{method}"
            for ct, c in op.get("requestBody", {}).get("content", {}).items():
                if "example" in c and ct == "application/json":
                    check(f"{base}/requestBody/content/{esc(ct)}/schema", c["example"], f"{where} request", failures)
                    checked += 1
            for status, r in op.get("responses", {}).items():
                for ct, c in r.get("content", {}).items():
                    if "example" in c:
                        check(f"{base}/responses/{status}/content/{esc(ct)}/schema", c["example"],
                              f"{where} {status}", failures)
                        checked += 1
            for i, prm in enumerate(op.get("parameters", [])):
                if "example" in prm:
                    check(f"{base}/parameters/{i}/schema", prm["example"], f"{where} parameter {prm['name']}", failures)
                    checked += 1
    for f in failures:
        print(f)
    print(f"openapi examples: {checked} checked, {len(failures)} failed")
    return 1 if failures or checked == 0 else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
