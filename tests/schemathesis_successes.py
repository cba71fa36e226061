#!/usr/bin/env python3
"""Reads schemathesis' HAR report and checks that the operations that need
real data were reached with it: at least one 2xx answer each among the
generated cases (else schemathesis only ever tested their refusals).

    python tests/schemathesis_successes.py REPORT.har OPERATION...

OPERATION is `METHOD /path` with `{id}` for a path parameter. Prints the
2xx count and the total of every operation, and exits non-zero if one of
those named has no 2xx answer.
"""

import collections
import json
import re
import sys


def main(har, wanted):
    entries = json.load(open(har))["log"]["entries"]
    ok, total = collections.Counter(), collections.Counter()
    for e in entries:
        path = re.sub(r"^https?://[^/]+", "", e["request"]["url"]).split("?")[0]
        # relmo's ids: a letter and 16 hex digits; a task: t and 10 digits
        path = re.sub(r"/[a-z][0-9a-f]{16}(?=/|$)|/t[0-9]{10}(?=/|$)", "/{id}", path)
        key = f"{e['request']['method']} {path}"
        total[key] += 1
        if 200 <= e["response"]["status"] < 300:
            ok[key] += 1
    missing = []
    for key in wanted:
        print(f"{key}: {ok[key]} of {total[key]} answered 2xx")
        if ok[key] == 0:
            missing.append(key)
    if missing:
        print(f"never answered 2xx: {', '.join(missing)}")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2:]))
