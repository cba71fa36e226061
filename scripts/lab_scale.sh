#!/usr/bin/env bash
# The lab-scale measurement (issue 16, item 6) of one corpus folder, e.g. one
# written by `relmo-bench corpus build --out DIR --scale 4` (or --hours 60):
#
#   scripts/lab_scale.sh CORPUS_DIR [--repeat N] [--out FILE.md] [--port P]
#                        [--seconds S] [--work DIR] [--keep] [--no-labels]
#
# Per run: the in-process pipeline (`relmo-bench features`, per core, and 2×
# for the 2 cores), a fresh `relmo serve` on its own data dir, `relmo ingest`
# of the corpus at its default settings (batch 32, 8 jobs; the corpus'
# labels.csv for labels and skeletons; --no-labels: none, skeletons found
# beside the files, so batches are full), ingest wall time and frames/s, the
# rate of the first vs the last 10 % of the batches (completion times of the
# client's log lines, taken on the client side), store size vs the corpus'
# raw bytes, server peak RSS (VmHWM) and RSS after ingest, `relmo-bench corpus
# measure` (query p50/p99 at 1, 8, 64 clients; templates; annotation of a
# 10-minute motion; retrieval full DP vs keyframes), then SIGTERM, a restart
# and the time until /healthz answers 200 and a query answers, and whatever
# the server logged about snapshots.
#
# Output: a markdown table on stdout and in --out (default
# WORK/lab_scale.md), the raw figures as TSV beside it. With --repeat N the
# table has a column per run, the median and the spread (max − min) / median.
#
# Environment: RELMO_BIN (default target/release/relmo), RELMO_BENCH_BIN (the
# benchmarks, default relmo-bench beside RELMO_BIN: cargo build --release
# --workspace), RELMO_DATA_DIR (the shared corpus, default ../shared/data).
set -euo pipefail

usage() {
    sed -n '2,27p' "$0" | sed 's/^# \{0,1\}//'
    exit 2
}

[[ $# -ge 1 ]] || usage
CORPUS=$1
shift
BIN=${RELMO_BIN:-target/release/relmo}
BENCH_BIN=${RELMO_BENCH_BIN:-$(dirname "$BIN")/relmo-bench}
DATA=${RELMO_DATA_DIR:-../shared/data}
REPEAT=1
OUT=""
PORT=18480
QSECONDS=3
WORK=""
KEEP=0
LABELS=1
while [[ $# -gt 0 ]]; do
    case $1 in
        --repeat) REPEAT=$2; shift 2 ;;
        --out) OUT=$2; shift 2 ;;
        --port) PORT=$2; shift 2 ;;
        --seconds) QSECONDS=$2; shift 2 ;;
        --work) WORK=$2; shift 2 ;;
        --keep) KEEP=1; shift ;;
        --no-labels) LABELS=0; shift ;;
        -h|--help) usage ;;
        *) echo "lab_scale: unknown option $1" >&2; usage ;;
    esac
done
[[ -f $CORPUS/labels.csv ]] || { echo "lab_scale: $CORPUS has no labels.csv" >&2; exit 2; }
[[ -x $BIN ]] || { echo "lab_scale: $BIN is not built (cargo build --release)" >&2; exit 2; }
[[ -x $BENCH_BIN ]] || { echo "lab_scale: $BENCH_BIN is not built (cargo build --release -p relmo-bench)" >&2; exit 2; }
CORPUS=$(cd "$CORPUS" && pwd)
DATA=$(cd "$DATA" && pwd)
BIN=$(cd "$(dirname "$BIN")" && pwd)/$(basename "$BIN")
BENCH_BIN=$(cd "$(dirname "$BENCH_BIN")" && pwd)/$(basename "$BENCH_BIN")
WORK=${WORK:-$(mktemp -d /tmp/relmo-lab.XXXXXX)}
mkdir -p "$WORK"
OUT=${OUT:-$WORK/lab_scale.md}
URL=http://127.0.0.1:$PORT

SERVER_PID=""
cleanup() {
    if [[ -n $SERVER_PID ]] && kill -0 "$SERVER_PID" 2>/dev/null; then
        kill -TERM "$SERVER_PID" 2>/dev/null || true
        wait "$SERVER_PID" 2>/dev/null || true
    fi
}
trap cleanup EXIT

log() { echo "lab_scale: $*" >&2; }
now() { echo "$EPOCHREALTIME"; }
elapsed() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.3f", b - a }'; }
status_of() { curl -s -o /dev/null -w '%{http_code}' --max-time 30 "$@" || true; }
proc_kb() { awk -v k="$2:" '$1 == k { print $2 }' "/proc/$1/status"; }

start_server() { # data_dir log_file
    if [[ $(status_of "$URL/healthz") == 200 ]]; then
        log "something already answers on $URL; pick another --port"
        exit 1
    fi
    "$BIN" serve --data-dir "$1" --addr "127.0.0.1:$PORT" >>"$2" 2>&1 &
    SERVER_PID=$!
}

stop_server() {
    kill -TERM "$SERVER_PID"
    wait "$SERVER_PID" 2>/dev/null || true
    SERVER_PID=""
}

wait_health() { # timeout_s
    local deadline=$((SECONDS + $1))
    until [[ $(status_of "$URL/healthz") == 200 ]]; do
        kill -0 "$SERVER_PID" 2>/dev/null || { log "the server exited"; exit 1; }
        ((SECONDS < deadline)) || { log "no /healthz after $1 s"; exit 1; }
        sleep 0.02
    done
}

run_once() { # run number → $WORK/runN/figures.tsv
    local dir=$WORK/run$1
    rm -rf "$dir"
    mkdir -p "$dir"
    local tsv=$dir/figures.tsv
    : >"$tsv"
    put() { printf '%s\t%s\t%s\t%s\n' "$1" "$2" "$3" "${4:-}" >>"$tsv"; }

    put "load average at start" "$(cut -d' ' -f1 /proc/loadavg)" "" "1-minute load on $(nproc) cores (other engineers' builds count too)"

    log "run $1: in-process pipeline (relmo-bench features)"
    local pipe
    pipe=$("$BENCH_BIN" features --data "$DATA" --repeat 3 | sed -n 's/^pipeline:.*: \([0-9.]*\) frames\/s per core.*/\1/p')
    put "in-process pipeline per core" "$pipe" "frames/s" "relmo-bench features on the shared corpus: parse → FK → features"
    put "in-process pipeline 2 cores (2×)" "$(awk -v p="$pipe" 'BEGIN { printf "%.0f", 2 * p }')" "frames/s" "the reference for end-to-end"

    log "run $1: serve on a fresh data dir, ingest $CORPUS"
    local data=$dir/data
    start_server "$data" "$dir/server.log"
    wait_health 120
    local t0 t1 labels=()
    ((LABELS == 0)) || labels=(--labels "$CORPUS/labels.csv")
    t0=$(now)
    {
        "$BIN" ingest "$CORPUS" --server "$URL" "${labels[@]}" --quiet --json 2>&1 1>&3 |
            while IFS= read -r line; do printf '%s %s\n' "$EPOCHREALTIME" "$line"; done >"$dir/ingest.log"
    } 3>"$dir/ingest.json" || log "run $1: relmo ingest exited non-zero (see $dir/ingest.json)"
    t1=$(now)
    local wall frames
    wall=$(elapsed "$t0" "$t1")
    frames=$(sed -n 's/.*"frames": *\([0-9]*\).*/\1/p' "$dir/ingest.json" | head -1)
    put "ingest wall time" "$wall" "s" "relmo ingest at its defaults (batch 32, 8 jobs)$(((LABELS)) && echo ', --labels' || echo ', no labels'), $(sed -n 's/.*"stored": *\([0-9]*\).*/\1/p' "$dir/ingest.json" | head -1) motions stored, $(sed -n 's/.*"failed": *\([0-9]*\).*/\1/p' "$dir/ingest.json" | head -1) failed"
    put "ingest frames" "$frames" "frames" ""
    put "ingest end-to-end" "$(awk -v f="$frames" -v w="$wall" 'BEGIN { printf "%.0f", f / w }')" "frames/s" "client to stored, on loopback"
    put "end-to-end / in-process (2 cores)" "$(awk -v f="$frames" -v w="$wall" -v p="$pipe" 'BEGIN { printf "%.3f", f / w / (2 * p) }')" "" ""
    # Batches by completion time (the client logs a line when a batch's task
    # ends); the clock starts when the client has hashed the corpus, checked
    # the catalogue and begins to upload ("N files to upload").
    awk -v t0="$t0" '
        / ingest: [0-9]+ files to upload/ { t0 = $1 }
        / ingest: task [^ ]*: [0-9]+ files,/ {
            n++; ts[n] = $1; fr[n] = ($NF == "frames") ? $(NF - 1) : 0
        }
        END {
            if (n == 0) { exit }
            k = int(n / 10); if (k < 1) k = 1
            f1 = 0; for (i = 1; i <= k; i++) f1 += fr[i]
            s1 = ts[k] - t0
            f2 = 0; for (i = n - k + 1; i <= n; i++) f2 += fr[i]
            s2 = ts[n] - ((n - k >= 1) ? ts[n - k] : t0)
            r1 = (s1 > 0) ? f1 / s1 : 0; r2 = (s2 > 0) ? f2 / s2 : 0
            printf "batches\t%d\t\t10 %% = %d batches; uploads began %.2f s into the ingest (hashing, catalogue)\n", n, k, t0 - start
            printf "first 10 %% of batches\t%.0f\tframes/s\t%.3f s per batch completion\n", r1, s1 / k
            printf "last 10 %% of batches\t%.0f\tframes/s\t%.3f s per batch completion\n", r2, s2 / k
            printf "last / first 10 %%\t%.3f\t\trate ratio (1 = no slow-down)\n", (r1 > 0) ? r2 / r1 : 0
        }' start="$t0" "$dir/ingest.log" >>"$tsv"
    put "server peak RSS after ingest" "$(($(proc_kb "$SERVER_PID" VmHWM) / 1024))" "MiB" "VmHWM"
    put "server RSS after ingest" "$(($(proc_kb "$SERVER_PID" VmRSS) / 1024))" "MiB" "VmRSS"
    local store raw
    store=$(du -sb "$data" | cut -f1)
    raw=$(find "$CORPUS" -type f \( -iname '*.amc' -o -iname '*.bvh' -o -iname '*.asf' \) -printf '%s\n' | awk '{ s += $1 } END { print s + 0 }')
    put "store on disk" "$(awk -v s="$store" 'BEGIN { printf "%.1f", s / 1048576 }')" "MiB" "du of the data dir after ingest"
    put "corpus raw bytes" "$(awk -v s="$raw" 'BEGIN { printf "%.1f", s / 1048576 }')" "MiB" "AMC + ASF + BVH files"
    put "store / raw" "$(awk -v s="$store" -v r="$raw" 'BEGIN { printf "%.3f", s / r }')" "" ""

    log "run $1: relmo-bench corpus measure"
    "$BENCH_BIN" corpus measure --server "$URL" --data "$DATA" --seconds "$QSECONDS" >>"$tsv"
    put "server peak RSS (whole run)" "$(($(proc_kb "$SERVER_PID" VmHWM) / 1024))" "MiB" "VmHWM after the queries, templates, annotation, retrieval"

    log "run $1: SIGTERM and restart"
    local id body
    id=$(curl -s "$URL/v1/motions?limit=1" | sed -n 's/.*"id": *"\([^"]*\)".*/\1/p' | head -1)
    body="{\"example\": {\"motion_id\": \"$id\", \"from_s\": 0.0, \"to_s\": 0.5}, \"mode\": \"fuzzy\", \"limit\": 1}"
    local ts te
    ts=$(now)
    stop_server
    te=$(now)
    put "stop (SIGTERM to exit)" "$(elapsed "$ts" "$te")" "s" ""
    echo "---- restart ----" >>"$dir/server.log"
    ts=$(now)
    start_server "$data" "$dir/server.log"
    wait_health 600
    local th
    th=$(now)
    local deadline=$((SECONDS + 600))
    until [[ $(status_of -H 'content-type: application/json' -d "$body" "$URL/v1/queries") == 200 ]]; do
        ((SECONDS < deadline)) || { log "no query answer after 600 s"; exit 1; }
        sleep 0.02
    done
    local tq
    tq=$(now)
    put "restart to /healthz 200" "$(elapsed "$ts" "$th")" "s" "start of relmo serve on the stored data"
    put "restart to a query answer" "$(elapsed "$ts" "$tq")" "s" "fuzzy query by example of a stored motion"
    put "server RSS after restart" "$(($(proc_kb "$SERVER_PID" VmRSS) / 1024))" "MiB" "right after the first query"
    stop_server
    local snap
    snap=$(grep -ai 'snapshot' "$dir/server.log" | tail -1 | cut -c1-200 | tr '\t' ' ' || true)
    if [[ -n $snap ]]; then
        put "snapshot log lines" "$(grep -aci 'snapshot' "$dir/server.log")" "" "last: $snap"
    else
        put "snapshot log lines" "0" "" "the server logs nothing about snapshots"
    fi
    if ((KEEP == 0)); then rm -rf "$data"; fi
}

for ((i = 1; i <= REPEAT; i++)); do
    run_once "$i"
done

# The table.
{
    echo "## Lab-scale figures: $(basename "$CORPUS")"
    echo
    echo "Corpus $CORPUS ($(awk -F, 'NR > 1 && ($2 == "amc" || $2 == "bvh") { n++; f += $5 } END { printf "%d motion files, %d frames at 120 Hz = %.2f h", n, f, f / 432000 }' "$CORPUS/labels.csv")); binary $BIN ($(date -r "$BIN" -u '+%Y-%m-%d %H:%M UTC')); $(date -u '+%Y-%m-%d %H:%M UTC'); $(nproc) cores, $(free -g | awk '/^Mem:/ { print $2 }') GiB; server and clients on loopback on the same machine, which other engineers also compile on (the load average of each run is in the table). $REPEAT run(s)."
    echo
    awk -F'\t' -v runs="$REPEAT" '
        FNR == 1 { r++ }
        {
            if (!($1 in seen)) { seen[$1] = 1; order[++n] = $1; unit[$1] = $3; note[$1] = $4 }
            val[$1, r] = $2
        }
        function fmt(v) { return v == "" ? "–" : v }
        END {
            if (runs == 1) {
                print "| measurement | value | unit | note |"
                print "|---|---|---|---|"
                for (i = 1; i <= n; i++) { k = order[i]; printf "| %s | %s | %s | %s |\n", k, fmt(val[k, 1]), unit[k], note[k] }
                exit
            }
            printf "| measurement | unit |"; for (j = 1; j <= runs; j++) printf " run %d |", j
            print " median | spread | note (run 1) |"
            printf "|---|---|"; for (j = 1; j <= runs; j++) printf "---|"; print "---|---|---|"
            for (i = 1; i <= n; i++) {
                k = order[i]; m = 0; numeric = 1
                printf "| %s | %s |", k, unit[k]
                for (j = 1; j <= runs; j++) {
                    v = val[k, j]; printf " %s |", fmt(v)
                    if (v == "" || v !~ /^-?[0-9.]+$/) numeric = 0; else xs[++m] = v + 0
                }
                if (numeric && m > 0) {
                    for (a = 1; a <= m; a++) for (b = a + 1; b <= m; b++) if (xs[b] < xs[a]) { t = xs[a]; xs[a] = xs[b]; xs[b] = t }
                    med = m % 2 ? xs[(m + 1) / 2] : (xs[m / 2] + xs[m / 2 + 1]) / 2
                    sp = med != 0 ? sprintf("%.0f %%", 100 * (xs[m] - xs[1]) / (med < 0 ? -med : med)) : "–"
                    printf " %g | %s |", med, sp
                } else printf " – | – |"
                printf " %s |\n", note[k]
                delete xs
            }
        }' $(for ((i = 1; i <= REPEAT; i++)); do echo "$WORK/run$i/figures.tsv"; done)
} | tee "$OUT"
log "table in $OUT, raw figures in $WORK/run*/figures.tsv"
