#!/usr/bin/env bash
# Re-judges the mutants that a quick pass of scripts/mutants.sh (run with SKIP=...) missed,
# with the whole test suite of the packages that judge them, and writes the verdicts to
# <dir>/recheck.txt ("caught <mutant>", "missed <mutant>"; a timeout counts as caught). Each mutant's diff (as
# cargo-mutants wrote it) is applied to a scratch worktree of HEAD, tested, and reverted;
# the checkout itself is never modified.
#
#   scripts/mutants-recheck.sh mutants.out/core/plant
set -euo pipefail

cd "$(dirname "$0")/.."
dir="${1:?usage: scripts/mutants-recheck.sh mutants.out/<name>}"
out="$dir/mutants.out"
[[ -f "$out/outcomes.json" ]] || { echo "no $out/outcomes.json" >&2; exit 2; }

work="$(mktemp -d "${TMPDIR:-/tmp}/helictl-recheck.XXXXXX")"
git worktree add -q --detach "$work" HEAD
trap 'git worktree remove --force "$work"' EXIT
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$PWD/target}"

# name<TAB>file<TAB>diff of every missed mutant
python3 - "$out/outcomes.json" >"$work/missed.tsv" <<'PY'
import json, sys
for o in json.load(open(sys.argv[1]))["outcomes"]:
    m = o["scenario"]
    if o["summary"] == "MissedMutant" and isinstance(m, dict) and "Mutant" in m:
        print(m["Mutant"]["name"], m["Mutant"]["file"], o["diff_path"], sep="\t")
PY

: >"$dir/recheck.txt"
while IFS=$'\t' read -r name file diff; do
  case "$file" in
    crates/core/*) pkgs=(-p helictl-core -p helictl-sim) ;;
    crates/control/*) pkgs=(-p helictl-control -p helictl-sim) ;;
    *) pkgs=(-p helictl-sim) ;;
  esac
  patch -s -d "$work" "$file" <"$out/$diff"
  if ! (cd "$work" && cargo test --profile mutants -q "${pkgs[@]}" --no-run >/dev/null 2>&1); then
    verdict=unviable
  elif (cd "$work" && timeout "${TIMEOUT:-600}" cargo test --profile mutants -q "${pkgs[@]}" >/dev/null 2>&1); then
    verdict=missed
  else
    verdict=caught
  fi
  git -C "$work" checkout -q -- "$file"
  echo "$verdict $name" | tee -a "$dir/recheck.txt"
done <"$work/missed.tsv"
