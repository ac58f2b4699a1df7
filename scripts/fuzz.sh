#!/usr/bin/env bash
# Runs every cargo-fuzz target of fuzz/ for SECONDS each (default 60), one after another.
# New inputs go to fuzz/work/<target>/ (not committed; the seeds are fuzz/corpus/<target>/);
# a crash is written to fuzz/artifacts/<target>/ and fails the script: minimize it
# (`cargo +nightly fuzz tmin <target> <file>`), add it to fuzz/corpus/<target>/ as
# regression-<what>, fix the bug, and the stable replay test (crates/cli/tests/fuzz_corpus.rs)
# keeps it. Needs the nightly toolchain and cargo-fuzz (`cargo install cargo-fuzz`).
# Prints, per target, the executions and the time, for docs/robustness.md.
set -euo pipefail
cd "$(dirname "$0")/../fuzz"
SECONDS_PER_TARGET="${1:-60}"
TARGETS=(scenario sweep set_override trace_csv protocol identify_record)
if ! cargo +nightly --version >/dev/null 2>&1; then
  echo "fuzz: no nightly toolchain; cargo-fuzz needs one (rustup toolchain install nightly)" >&2
  exit 2
fi
if ! cargo +nightly fuzz --version >/dev/null 2>&1; then
  echo "fuzz: cargo-fuzz is not installed (cargo install cargo-fuzz)" >&2
  exit 2
fi
cargo +nightly fuzz build -O
status=0
for t in "${TARGETS[@]}"; do
  mkdir -p "work/$t"
  log="work/$t.log"
  start=$(date +%s)
  if cargo +nightly fuzz run -O "$t" "work/$t" "corpus/$t" -- \
      -max_total_time="$SECONDS_PER_TARGET" -timeout=10 -rss_limit_mb=2048 -max_len=65536 \
      -print_final_stats=1 >"$log" 2>&1; then
    result=ok
  else
    result="FAILED (see fuzz/$log and fuzz/artifacts/$t/)"
    status=1
  fi
  execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' | tail -1 || true)
  cov=$(grep -o 'cov: [0-9]*' "$log" | tail -1 || true)
  echo "fuzz: $t: ${execs:-?} executions in $(( $(date +%s) - start )) s, ${cov:-cov: ?}: $result"
done
exit $status
