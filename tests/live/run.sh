#!/usr/bin/env bash
# The live stream read by a client nobody here wrote: `helictl fly --rig sim --live` on a
# free loopback port, tests/live/client.mjs (@foxglove/ws-protocol over `ws`, installed
# from package-lock.json) subscribed to every channel during the flight, and check.py
# comparing every received value with trace.csv. Then the same flight with a viewer that
# stops reading, to show the flight is not delayed (lateness percentiles printed).
#
#   bash tests/live/run.sh path/to/helictl [workdir]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
# shellcheck source=tests/live/lib.sh
. "$here/lib.sh"
bin="$(cd "$(dirname "$1")" && pwd)/$(basename "$1")"
work="${2:-$here/../../target/live-test}"
rm -rf "$work"
mkdir -p "$work"
(cd "$here" && npm ci --no-audit --no-fund --silent)

# flies with --live on a free port for $2 s; with a client (its flags: $3...) unless $3 is
# `alone`; $1 names the flight's folder
fly_live() {
  local name="$1" duration="$2"
  shift 2
  local dir="$work/$name"
  timeout 120 "$bin" fly paper-exp --controller proposed --rig sim --duration "$duration" \
    --live 127.0.0.1:0 --live-rate "${LIVE_RATE:-100}" --out "$dir" -q 2>"$work/$name.err" &
  local fly=$!
  local url
  url="$(live_url "$work/$name.err")"
  if [ -z "$url" ]; then
    cat "$work/$name.err" >&2
    echo "live: the flight never printed its address" >&2
    return 1
  fi
  if [ "${1:-}" != alone ]; then
    timeout 90 node "$here/client.mjs" "$url" "$work/$name.json" --timeout-ms 60000 "$@"
  fi
  wait "$fly"
}

fly_live received 4
python3 "$here/check.py" "$work/received.json" "$work/received"

# the virtual rig's own stream, viewed while a flight drives it
rig_log="$work/rig"
timeout 120 "$bin" rig serve paper-sim --listen 127.0.0.1:0 --sessions 1 --out "$rig_log" \
  --live 127.0.0.1:0 >"$work/rig.out" 2>"$work/rig.err" &
serve=$!
port="" url=""
for _ in $(seq 100); do
  port="$(grep -o 'listening on [0-9.:]*' "$work/rig.out" | sed 's/.*://' || true)"
  url="$(grep -o 'ws://[0-9.:]* (' "$work/rig.err" | sed 's/ ($//' || true)"
  [ -n "$port" ] && [ -n "$url" ] && break
  sleep 0.1
done
[ -n "$port" ] && [ -n "$url" ] || { cat "$work/rig.out" "$work/rig.err" >&2; exit 1; }
timeout 90 node "$here/client.mjs" "$url" "$work/rig.json" --timeout-ms 60000 &
viewer=$!
sleep 1
timeout 60 "$bin" fly paper-sim --rig "udp://127.0.0.1:$port" --duration 3 --out "$work/rig-fly" -q
wait "$serve"
wait "$viewer"
python3 "$here/check.py" --rig "$work/rig.json" "$rig_log"

# lateness with and without a viewer that stops reading, every row streamed (1 kHz)
LIVE_RATE=1000 fly_live alone 10 alone
LIVE_RATE=1000 fly_live slow 10 --slow
python3 - "$work" <<'EOF2'
import json, sys
w = sys.argv[1]
p50 = {}
for name in ["alone", "slow"]:
    s = json.load(open(f"{w}/{name}/summary.json"))
    l, live = s["timing"]["lateness_ns"], s["live"]
    assert s["stop_reason"] == "completed", s["stop_reason"]
    p50[name] = l["p50"]
    print(
        f"live, {name}: lateness p50/p99/max {l['p50']}/{l['p99']}/{l['max']} ns, "
        f"deadline misses {s['timing']['deadline_misses']}; clients {live['clients_connected']}, "
        f"sent {live['messages_sent']}, dropped {live['messages_dropped']}, rows dropped {live['rows_dropped']}"
    )
# loose, for a loaded shared machine: the tails are the machine's, the median is the loop's
assert p50["slow"] <= 2 * p50["alone"] + 200_000, p50
EOF2
