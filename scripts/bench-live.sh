#!/usr/bin/env bash
# The flight's lateness with and without a live viewer: paper-exp's proposed controller on the
# in-process rig for SECONDS (default 10) at 1 kHz, in ROUNDS alternated rounds (default 2) of
# five cases: no --live; --live with no viewer; a viewer at the default 100 Hz; a viewer
# reading every row (--live-rate 1000); a viewer that stops reading once subscribed (its
# socket paused, every row streamed). Prints the
# lateness and compute percentiles (µs) and the stream's counters of each flight.
#
#   bash scripts/bench-live.sh [SECONDS] [ROUNDS]    (after cargo build --release; npm ci in tests/live)
set -euo pipefail
cd "$(dirname "$0")/.."
# shellcheck source=tests/live/lib.sh
. tests/live/lib.sh
secs="${1:-10}"
rounds="${2:-2}"
bin="$PWD/target/release/helictl"
[ -n "${CARGO_TARGET_DIR:-}" ] && bin="$CARGO_TARGET_DIR/release/helictl"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
(cd tests/live && npm ci --no-audit --no-fund --silent)

flight() { # name, mode (nolive, none, viewer, slow), live rate
  local name="$1" mode="$2" rate="${3:-1000}" dir="$work/$1"
  local live=(--live 127.0.0.1:0 --live-rate "$rate")
  [ "$mode" = nolive ] && live=()
  timeout $((secs + 60)) "$bin" fly paper-exp --controller proposed --rig sim --duration "$secs" \
    "${live[@]}" --out "$dir" -q 2>"$work/$name.err" &
  local fly=$!
  if [ "$mode" = viewer ] || [ "$mode" = slow ]; then
    local url
    url="$(live_url "$work/$name.err")"
    local flags=()
    [ "$mode" = slow ] && flags=(--slow)
    timeout $((secs + 60)) node tests/live/client.mjs "$url" "$work/$name.json" \
      --timeout-ms $(((secs + 30) * 1000)) "${flags[@]}" >/dev/null
  fi
  wait "$fly"
  python3 - "$dir/summary.json" "$name" <<'EOF'
import json, sys
s = json.load(open(sys.argv[1]))
t, l, c = s["timing"], s["timing"]["lateness_ns"], s["timing"]["compute_ns"]
us = lambda p: f"{p['p50'] / 1e3:.1f}/{p['p99'] / 1e3:.1f}/{p['max'] / 1e3:.1f}"
live = s.get("live")
extra = " | —" if live is None else (
    f" | viewers {live['clients_connected']}, sent {live['messages_sent']}, "
    f"dropped {live['messages_dropped']}, rows dropped {live['rows_dropped']}")
print(f"| {sys.argv[2]} | {us(l)} | {us(c)} | {t['deadline_misses']} of {t['steps']}{extra} |")
EOF
}

echo "| case | lateness µs p50/p99/max | compute µs p50/p99/max | deadline misses | live |"
for r in $(seq "$rounds"); do
  flight "no-live-$r" nolive
  flight "live-no-viewer-$r" none
  flight "viewer-100Hz-$r" viewer 100
  flight "viewer-$r" viewer
  flight "slow-viewer-$r" slow
done
