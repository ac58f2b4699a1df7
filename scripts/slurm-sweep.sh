#!/usr/bin/env bash
# One shard of a helictl sweep per Slurm array task; the shards are merged afterwards.
#
#   scripts/slurm-sweep.sh submit     # submits the array and a merge job that waits for it
#
# or by hand:
#
#   jobid=$(sbatch --parsable scripts/slurm-sweep.sh)
#   sbatch --dependency=afterok:${jobid%%;*} --wrap "helictl merge results/"
#
# Each array task runs `helictl sweep --resume`, which reads SLURM_ARRAY_TASK_ID and
# SLURM_ARRAY_TASK_COUNT itself and writes results/sweep-shard-I-of-N.csv with its .json
# sidecar; run r belongs to shard r mod N. Task ids are shard indices, so the array must be
# 0-(N-1): change N in --array to change the number of shards, nothing else.
#
# Preemption and time limits: every finished run goes to the shard's journal
# (results/sweep-shard-I-of-N.journal) as it finishes. 60 s before the time limit Slurm
# sends SIGTERM to this script (--signal=B:TERM@60), which passes it on to helictl: the runs
# in flight finish, helictl exits 3, and the script requeues its own task (--requeue), which
# starts again and resumes from the journal: no run is lost and none runs twice. A task that
# was killed outright (node failure, scancel) resumes the same way once requeued:
#
#   scontrol requeue <jobid>_<task>
#
# To redo one shard, pass it explicitly:
#
#   sbatch --wrap "helictl sweep sweeps/robustness.toml --out results --shard-index 5 --shard-count 8"
#
# Settings (environment, exported to the tasks by sbatch):
#   SWEEP    sweep file               (default sweeps/robustness.toml)
#   OUT      shared output directory  (default results)
#   HELICTL  the helictl binary       (default helictl on PATH)
#
#SBATCH --job-name=helictl-sweep
#SBATCH --array=0-7
#SBATCH --cpus-per-task=2
#SBATCH --mem-per-cpu=500M
#SBATCH --time=00:15:00
#SBATCH --output=helictl-sweep-%A_%a.out
#SBATCH --open-mode=append
#SBATCH --signal=B:TERM@60
#SBATCH --requeue
set -euo pipefail

SWEEP="${SWEEP:-sweeps/robustness.toml}"
OUT="${OUT:-results}"
HELICTL="${HELICTL:-helictl}"
export SWEEP OUT HELICTL

if [[ "${1:-}" == "submit" ]]; then
    jobid=$(sbatch --parsable "$0")
    jobid=${jobid%%;*}
    sbatch --dependency="afterok:${jobid}" --job-name=helictl-merge \
        --output="helictl-merge-%j.out" --wrap "\"${HELICTL}\" merge \"${OUT}\""
    echo "submitted sweep array ${jobid} and its merge into ${OUT}/sweep.csv"
    exit 0
fi

# Use the task's CPUs when Slurm says how many; otherwise every core helictl can see.
# helictl runs in the background so that this shell can pass Slurm's SIGTERM on to it.
"${HELICTL}" sweep "${SWEEP}" --out "${OUT}" ${SLURM_CPUS_PER_TASK:+--jobs "${SLURM_CPUS_PER_TASK}"} \
    --resume --quiet &
pid=$!
trap 'kill -TERM "${pid}" 2>/dev/null || true' TERM
set +e
wait "${pid}"
rc=$?
# A trapped signal interrupts `wait`; wait again for helictl's own exit status.
while kill -0 "${pid}" 2>/dev/null; do
    wait "${pid}"
    rc=$?
done
set -e
if [[ ${rc} -eq 3 && -n "${SLURM_JOB_ID:-}" ]]; then
    # Stopped by the signal before the time limit: run this task again; it resumes.
    task="${SLURM_JOB_ID}"
    if [[ -n "${SLURM_ARRAY_JOB_ID:-}" ]]; then
        task="${SLURM_ARRAY_JOB_ID}_${SLURM_ARRAY_TASK_ID}"
    fi
    echo "helictl stopped by SIGTERM; requeueing ${task} to resume from its journal" >&2
    scontrol requeue "${task}"
fi
exit "${rc}"
