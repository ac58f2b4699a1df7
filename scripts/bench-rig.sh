#!/usr/bin/env bash
# Real-time loop on loopback at 1 kHz: `helictl fly` against `helictl rig serve` with the
# float and the level channel and with signed datagrams (float), and against the in-process rig with and without a spin
# window. Prints one line per case: lateness, compute time and round trip (p50/p99/max,
# µs), deadline misses, payload and on-wire bytes per second (controller → rig).
# Usage: scripts/bench-rig.sh [SECONDS] (default 10), after `cargo build --release`.
set -euo pipefail
cd "$(dirname "$0")/.."
secs="${1:-10}"
H="${HELICTL:-./target/release/helictl}"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT

report() {
    python3 - "$1" "$2" <<'PY'
import json, sys
s = json.load(open(sys.argv[2] + "/summary.json"))
t, n = s["timing"], s["network"]
us = lambda p: "/".join(f"{p[k] / 1e3:.1f}" for k in ("p50", "p99", "max"))
line = f"{sys.argv[1]:<16} lateness {us(t['lateness_ns'])}  compute {us(t['compute_ns'])}  misses {t['deadline_misses']} of {t['steps']}"
if n:
    line += f"  rtt {us(n['rtt_ns'])}  payload {n['payload_bytes_per_s']['tx']:.0f} B/s  wire {n['wire_bytes_per_s']['tx']:.0f} B/s"
print(line)
PY
}

"$H" rig keygen "$tmp/rig.key" -q
for case in float levels signed; do
    ch="$case"
    key=()
    if [[ "$case" == signed ]]; then
        ch=float
        key=(--key "$tmp/rig.key")
    fi
    "$H" rig serve paper-sim --listen 127.0.0.1:0 --sessions 1 -q "${key[@]}" >"$tmp/serve-$case" &
    for _ in $(seq 50); do [[ -s "$tmp/serve-$case" ]] && break; sleep 0.1; done
    addr="$(head -1 "$tmp/serve-$case" | awk '{print $3}')"
    "$H" fly paper-sim --rig "udp://$addr" --duration "$secs" --channel "$ch" --out "$tmp/$case" -q "${key[@]}"
    wait
    report "udp $case" "$tmp/$case"
done
for spin in 0 50; do
    "$H" fly paper-sim --rig sim --duration "$secs" --spin-us "$spin" --out "$tmp/sim$spin" -q
    report "sim spin ${spin}us" "$tmp/sim$spin"
done
