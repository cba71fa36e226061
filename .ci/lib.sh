# Shell helpers of .ci/run and tests/sdk/run.sh (sourced, not run).

# start_relmo BIN DIR: starts `BIN serve` on 127.0.0.1 (a free port) with a
# fresh store under DIR, its log in DIR/server.log; sets $server (the pid)
# and $addr (host:port) once the server has said where it listens.
start_relmo() {
  local bin="$1" dir="$2"
  mkdir -p "$dir"
  "$bin" serve --addr 127.0.0.1:0 --data-dir "$dir/store" 2> "$dir/server.log" &
  server=$!
  addr=""
  for _ in $(seq 1 100); do
    addr=$(grep -o 'addr=[0-9.:]*' "$dir/server.log" | head -1 | cut -d= -f2 || true)
    [ -n "$addr" ] && return 0
    sleep 0.1
  done
  echo "error: the server did not start" >&2
  cat "$dir/server.log" >&2
  return 1
}

# as_root CMD…: runs CMD as root (directly when already root, else with sudo).
as_root() {
  if [ "$(id -u)" = 0 ]; then "$@"; else sudo "$@"; fi
}

# apt_install PKG…: apt-get install, updating the package lists first if needed.
apt_install() {
  as_root apt-get install -y "$@" || { as_root apt-get update && as_root apt-get install -y "$@"; }
}
