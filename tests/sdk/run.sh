#!/usr/bin/env bash
# Generated SDKs against the committed spec (openapi/openapi.json):
#   1. openapi-generator (PyPI openapi-generator-cli, which bundles its JAR;
#      Java from Debian) makes a Python client, and tests/sdk/scenario.py runs
#      a whole session with it against a fresh `relmo serve` on real files
#      from $RELMO_DATA_DIR;
#   2. it makes a typescript-fetch client, which must pass `tsc --strict`
#      together with tests/sdk/usage.ts (typescript and @types/node from npm,
#      pinned by tests/sdk/package-lock.json), and usage.ts, a shorter
#      scenario, runs with node against a fresh server.
# Every tool version is pinned (tests/sdk/requirements.txt, package-lock.json).
#
#   cargo build && bash tests/sdk/run.sh      # RELMO_BIN, RELMO_DATA_DIR to override
set -euo pipefail
cd "$(dirname "$0")/../.."
. .ci/lib.sh

bin="${RELMO_BIN:-${CARGO_TARGET_DIR:-target}/debug/relmo}"
export RELMO_DATA_DIR="${RELMO_DATA_DIR:-$(pwd)/../shared/data}"
[ -x "$bin" ] || { echo "error: no relmo binary at $bin (cargo build, or set RELMO_BIN)" >&2; exit 1; }
[ -f "$RELMO_DATA_DIR/labels.csv" ] || { echo "error: no shared corpus at $RELMO_DATA_DIR" >&2; exit 1; }
command -v java >/dev/null || apt_install default-jre-headless

# The tools, in a venv kept between runs (like schemathesis's in .ci/run);
# a changed requirements.txt makes a new one.
venv="${TMPDIR:-/tmp}/relmo-sdk-venv-$(sha256sum tests/sdk/requirements.txt | cut -c1-12)"
if [ ! -x "$venv/bin/openapi-generator-cli" ]; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install --quiet --no-deps -r tests/sdk/requirements.txt
fi
npm ci --prefix tests/sdk --no-audit --no-fund --silent

work="$(mktemp -d)"
server=""
trap 'kill $server 2>/dev/null || true; rm -rf "$work"' EXIT

generate() { # generate GENERATOR OUT [OPTIONS…]
  local gen="$1" out="$2"
  shift 2
  "$venv/bin/openapi-generator-cli" generate --input-spec openapi/openapi.json \
    --generator-name "$gen" --output "$out" "$@" > "$work/$gen.log" 2>&1 \
    || { cat "$work/$gen.log" >&2; return 1; }
}

echo "-- openapi-generator $("$venv/bin/openapi-generator-cli" version): python"
generate python "$work/python" --package-name relmo_client
start_relmo "$bin" "$work/server-python"
RELMO_URL="http://$addr" PYTHONPATH="$work/python" "$venv/bin/python" tests/sdk/scenario.py
kill -TERM "$server"
wait "$server"

echo "-- openapi-generator: typescript-fetch, then tsc --strict and node"
generate typescript-fetch "$work/ts" --additional-properties=supportsES6=true
cp tests/sdk/usage.ts "$work/ts/usage.ts"
tests/sdk/node_modules/.bin/tsc --strict --target es2020 --module commonjs --moduleResolution node \
  --lib es2020,dom --types node --typeRoots tests/sdk/node_modules/@types \
  --outDir "$work/ts-out" "$work/ts/index.ts" "$work/ts/usage.ts"
start_relmo "$bin" "$work/server-ts"
RELMO_URL="http://$addr" node "$work/ts-out/usage.js"
kill -TERM "$server"
wait "$server"
echo "sdk: 2 passed, 0 failed"  # the Python and the TypeScript scenario
