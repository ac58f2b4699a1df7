#!/usr/bin/env bash
# helictl against independent implementations of paper-sim (BENCHMARKS.md, "Against
# independent implementations"). From the repository root:
#
#   PYTHON=/path/to/venv/bin/python bash benches/reference/run.sh [ROUNDS]
#
# PYTHON needs numpy and control (pip install numpy scipy control). Takes about 10 minutes
# (the NumPy and python-control runs are the slow part). Prints agreement, medians, ratios.
set -euo pipefail
cd "$(dirname "$0")/../.."
here=benches/reference
py=${PYTHON:-python3}
rounds=${1:-5}
target=${CARGO_TARGET_DIR:-target}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

cargo build --release -q -p helictl
cargo build --release -q -p helictl-tracefile --example time_run
helictl=$target/release/helictl
time_run=$target/release/examples/time_run
cc -O3 -march=native -ffp-contract=off -Wall -Wextra -Werror -o "$tmp/loop" $here/loop.c -lm
echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)," \
  "load average $(cut -d' ' -f1-3 /proc/loadavg); $(cc --version | head -1)"

echo "== agreement with helictl's trace.csv"
"$py" $here/check.py "$helictl" "$tmp/loop" --pcontrol

echo "== in process: the C loop (best of 15) and helictl's run (time_run, best of 15), alternated"
for _ in $(seq "$rounds"); do
  "$tmp/loop" proposed 1 - 15 | awk '{print "c", $6 * 1e3}'
  "$tmp/loop" pd 1 - 15 | awk '{print "cpd", $6 * 1e3}'
  "$time_run" | awk '/loop \+ recorder/ {print $1 "-loop", $5; print $1 "-run", $NF == "ms" ? $(NF-1) : $NF}'
done > "$tmp/inproc"
"$py" - "$tmp/inproc" <<'EOF'
import statistics, sys
v = {}
for line in open(sys.argv[1]):
    k, x = line.split()
    v.setdefault(k, []).append(float(x))
m = {k: statistics.median(x) for k, x in v.items()}
for k, x in sorted(v.items()):
    print(f"  {k:<14} median {m[k]:8.3f} ms  ({min(x):.3f}-{max(x):.3f}, {len(x)} rounds)")
print(f"  C loop / helictl loop+recorder (proposed): {m['c'] / m['proposed-loop']:.2f}x (target >= 2.5)")
print(f"  C loop / helictl run::run      (proposed): {m['c'] / m['proposed-run']:.2f}x")
print(f"  C loop / helictl loop+recorder (pd):       {m['cpd'] / m['pd-loop']:.2f}x")
EOF

run() { echo "$helictl run paper-sim --controller $1 --out $tmp/$1 --force -q"; }
echo "== process: helictl run (CSV written) against the NumPy reference (B/A: target >= 400)"
"$py" $here/pair.py "$rounds" "$(run proposed)" "$py $here/reference.py proposed 1 $tmp/np.csv"
echo "== process start (A) against a whole helictl run (B)"
"$py" $here/pair.py "$((rounds * 4))" "$helictl --version" "$(run proposed)"
echo "== PD: helictl run (A) against python-control, ZOH per sample (B: target >= 60)"
"$py" $here/pair.py "$(( (rounds + 1) / 2 ))" "$(run pd)" "$py $here/pcontrol.py zoh $tmp/pc.csv"
echo "== PD: helictl run (A) against python-control, one continuous call (B)"
"$py" $here/pair.py "$rounds" "$(run pd)" "$py $here/pcontrol.py continuous $tmp/pc.csv"
