#!/usr/bin/env bash
# Mutation testing of helictl-core and of the simulator's integrators, sensors and metrics
# with cargo-mutants (https://mutants.rs). Not run in CI: a full run takes hours on two
# cores. Results go to mutants.out/<name>/ (outcomes.json, caught.txt, missed.txt, ...);
# docs/mutants.md lists what was run, the kill rate per file and why each survivor is
# equivalent.
#
#   scripts/mutants.sh                 # every file below
#   scripts/mutants.sh core/plant      # only the entries whose name contains the argument
#   TIMEOUT=300 JOBS=1 scripts/mutants.sh
#   SKIP=identify:: scripts/mutants.sh core/plant   # leave out tests whose name contains SKIP
#   MUTANTS_ARGS=--iterate scripts/mutants.sh core/plant   # go on after an interrupted run
#
# With SKIP the pass is quicker (the simulator's identify tests take ~26 s of the ~28 s
# suite) but may miss kills those tests would make: re-run each survivor with the whole
# suite (scripts/mutants-recheck.sh mutants.out/NAME) before calling it missed.
#
# Requires `cargo install cargo-mutants --locked`. cargo-mutants builds and tests in a copy
# of the tree, so the checkout is never modified.
set -euo pipefail

cd "$(dirname "$0")/.."
TIMEOUT="${TIMEOUT:-240}"          # s per mutant's test run (the suite takes ~20 s in release)
JOBS="${JOBS:-1}"                  # parallel mutants; each builds the workspace
OUT="${OUT:-mutants.out}"
FILTER="${1:-}"
SKIP="${SKIP:-}"
read -ra extra <<<"${MUTANTS_ARGS:-}"

# name | package whose code is mutated | file | packages whose tests judge the mutant
#
# Core mutants are judged by the core tests and by the simulator's, which hold the
# reference implementation (crates/sim/tests/reference_impl.rs) and the paper-sim bounds.
RUNS=(
  "core/controller-proposed|helictl-core|crates/core/src/controller/proposed.rs|helictl-core,helictl-sim"
  "core/controller-weights|helictl-core|crates/core/src/controller/weights.rs|helictl-core,helictl-sim"
  "core/controller-finite-time|helictl-core|crates/core/src/controller/finite_time.rs|helictl-core,helictl-sim"
  "core/controller-pd|helictl-core|crates/core/src/controller/pd.rs|helictl-core,helictl-sim"
  "core/controller-open-loop|helictl-core|crates/core/src/controller/open_loop.rs|helictl-core,helictl-sim"
  "core/controller-mod|helictl-core|crates/core/src/controller/mod.rs|helictl-core,helictl-sim"
  "core/quantizer|helictl-core|crates/core/src/quantizer.rs|helictl-core,helictl-sim"
  "core/plant|helictl-core|crates/core/src/plant.rs|helictl-core,helictl-sim"
  "core/rbf|helictl-core|crates/core/src/rbf.rs|helictl-core,helictl-sim"
  "core/math|helictl-core|crates/core/src/math.rs|helictl-core,helictl-sim"
  "core/dual|helictl-core|crates/core/src/dual.rs|helictl-core,helictl-sim"
  "core/constraint|helictl-core|crates/core/src/constraint.rs|helictl-core,helictl-sim"
  "core/reference|helictl-core|crates/core/src/reference.rs|helictl-core,helictl-sim"
  "core/error|helictl-core|crates/core/src/error.rs|helictl-core,helictl-sim"
  "control/integrate|helictl-control|crates/control/src/integrate.rs|helictl-control,helictl-sim"
  "control/sensor|helictl-control|crates/control/src/sensor.rs|helictl-control,helictl-sim"
  "sim/metrics|helictl-sim|crates/sim/src/metrics.rs|helictl-sim"
)

command -v cargo-mutants >/dev/null || {
  echo "cargo-mutants is not installed: cargo install cargo-mutants --locked" >&2
  exit 2
}

for entry in "${RUNS[@]}"; do
  IFS='|' read -r name package file tests <<<"$entry"
  [[ -n "$FILTER" && "$name" != *"$FILTER"* ]] && continue
  [[ -f "$file" ]] || { echo "skipping $name: no $file" >&2; continue; }
  echo "== $name ($file)"
  mkdir -p "$OUT/$name"
  # one --test-package per package: cargo-mutants does not split a comma list
  test_args=()
  IFS=',' read -ra test_pkgs <<<"$tests"
  for p in "${test_pkgs[@]}"; do test_args+=(--test-package "$p"); done
  harness_args=()
  [[ -n "$SKIP" ]] && harness_args=(-- -- --skip "$SKIP")
  # exit codes 2 (mutants missed) and 3 (timeouts) are results, not failures of the run
  cargo mutants \
    --package "$package" \
    --file "$file" \
    "${test_args[@]}" \
    --profile mutants \
    --timeout "$TIMEOUT" \
    --jobs "$JOBS" \
    --output "$OUT/$name" \
    --no-shuffle \
    "${extra[@]}" \
    "${harness_args[@]}" \
    || { rc=$?; [[ $rc -eq 2 || $rc -eq 3 ]]; }
  for outcome in caught missed timeout unviable; do
    f="$OUT/$name/mutants.out/$outcome.txt"
    printf '  %-9s %s\n' "$outcome" "$( [[ -f $f ]] && wc -l <"$f" || echo 0)"
  done
done
