#!/usr/bin/env bash
# The cluster path on a real Slurm: a one-node cluster on this machine runs
# scripts/slurm-sweep.sh as an array job, and the merged shards must equal the unsharded
# sweep row for row (every column but `shard`). Then the same array again, with one task
# killed mid-run (SIGKILL) and requeued by hand, and another sent Slurm's time-limit signal
# (SIGTERM to its batch shell), which the script answers by requeueing itself: both resume
# from their journals, and the merge must again equal the unsharded sweep.
#
#   scripts/ci-slurm.sh [path/to/helictl]      # as root; installs slurm-wlm and munge
#
# Needs root (it installs Debian's slurm-wlm and munge when they are missing, writes
# /etc/slurm/slurm.conf and starts munged, slurmctld and slurmd) and python3 (to compare the
# CSV files). It stops the daemons it started when it ends.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT="$PWD"
HELICTL="$(realpath "${1:-target/release/helictl}")"
[[ -x "${HELICTL}" ]] || { echo "no helictl binary at ${HELICTL}" >&2; exit 1; }
[[ $(id -u) -eq 0 ]] || { echo "scripts/ci-slurm.sh must run as root" >&2; exit 1; }

log() { echo "ci-slurm: $*"; }

if ! command -v slurmctld >/dev/null || ! command -v slurmd >/dev/null \
    || ! command -v munged >/dev/null || ! command -v sbatch >/dev/null; then
    log "installing slurm-wlm and munge"
    apt-get update -q
    DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends \
        slurm-wlm munge >/dev/null
fi

W="$(mktemp -d /tmp/helictl-ci-slurm.XXXXXX)"
chmod 755 "${W}"
STARTED=()
cleanup() {
    local rc=$?
    if [[ ${rc} -ne 0 ]]; then
        log "failed; the daemons' logs:"
        tail -n 30 "${W}"/slurmctld.log "${W}"/slurmd.log 2>/dev/null || true
        tail -n 20 "${W}"/*.out 2>/dev/null || true
    fi
    scancel --quiet --user=root 2>/dev/null || true
    for p in "${STARTED[@]:-}"; do
        [[ -n "${p}" ]] && kill "${p}" 2>/dev/null || true
    done
    exit "${rc}"
}
trap cleanup EXIT

# munge: a key, its directories, the daemon.
mkdir -p /etc/munge /var/lib/munge /var/log/munge /run/munge
if [[ ! -s /etc/munge/munge.key ]]; then
    if command -v mungekey >/dev/null; then
        mungekey --create --keyfile=/etc/munge/munge.key
    else
        dd if=/dev/urandom bs=1 count=1024 of=/etc/munge/munge.key status=none
    fi
fi
chown -R munge:munge /etc/munge /var/lib/munge /var/log/munge /run/munge
chmod 0700 /etc/munge /var/lib/munge /var/log/munge
chmod 0755 /run/munge
chmod 0400 /etc/munge/munge.key
if ! munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
    runuser -u munge -- /usr/sbin/munged --force
    STARTED+=("$(cat /run/munge/munged.pid 2>/dev/null || true)")
fi
munge -n | unmunge >/dev/null
log "munge works"

# A one-node cluster: this machine is the controller and the only compute node.
HOST="$(hostname -s)"
CPUS="$(nproc)"
MEM_MB=$(( $(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 - 512 ))
mkdir -p /etc/slurm /var/spool/slurmctld /var/spool/slurmd /var/log/slurm
cat > /etc/slurm/slurm.conf <<EOF
ClusterName=helictl-ci
SlurmctldHost=${HOST}
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
MpiDefault=none
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldPidFile=/run/slurmctld.pid
SlurmdPidFile=/run/slurmd.pid
SlurmctldLogFile=${W}/slurmctld.log
SlurmdLogFile=${W}/slurmd.log
SlurmctldTimeout=30
SlurmdTimeout=30
MinJobAge=600
KillWait=5
NodeName=${HOST} CPUs=${CPUS} RealMemory=${MEM_MB} State=UNKNOWN
PartitionName=ci Nodes=${HOST} Default=YES MaxTime=INFINITE State=UP
EOF
# slurmd initializes a cgroup plugin even when no cgroup plugin tracks or confines tasks:
# let it detect the machine's hierarchy, and confine nothing.
cat > /etc/slurm/cgroup.conf <<EOF
CgroupPlugin=autodetect
ConstrainCores=no
ConstrainRAMSpace=no
ConstrainDevices=no
EOF

/usr/sbin/slurmctld -i -c
STARTED+=("$(cat /run/slurmctld.pid 2>/dev/null || pgrep -n -x slurmctld || true)")
/usr/sbin/slurmd
sleep 1
STARTED+=("$(cat /run/slurmd.pid 2>/dev/null || pgrep -n -x slurmd || true)")
for _ in $(seq 60); do
    state="$(sinfo -h -n "${HOST}" -o %T 2>/dev/null || true)"
    [[ "${state}" == idle* ]] && break
    sleep 1
done
[[ "${state}" == idle* ]] || { log "the node did not come up (state: ${state:-none})"; exit 1; }
log "one-node Slurm up: $(sinfo -h -o '%P %D %c %T')"

# The sweep (scripts/ci-slurm.toml): 4 shards, each a few seconds on one CPU.
cp "${ROOT}/scripts/ci-slurm.toml" "${W}/ci.toml"
"${HELICTL}" sweep "${W}/ci.toml" --out "${W}/all" --quiet >/dev/null
log "unsharded sweep: $(($(wc -l < "${W}/all/sweep.csv") - 1)) rows"

# Submits the array; prints the job id.
submit() {
    sbatch --parsable --chdir="${W}" --array=0-3 --cpus-per-task=1 --mem-per-cpu=300M \
        --time=00:10:00 --export=ALL,SWEEP="${W}/ci.toml",OUT="$1",HELICTL="${HELICTL}" \
        "${ROOT}/scripts/slurm-sweep.sh"
}

# Waits until no task of job $1 is pending or running (at most $2 seconds).
wait_job() {
    local t=0
    while [[ -n "$(squeue -h -j "$1" -o %i 2>/dev/null)" ]]; do
        sleep 1
        t=$((t + 1))
        if [[ ${t} -ge $2 ]]; then
            log "job $1 still queued after $2 s:"
            squeue -j "$1"
            return 1
        fi
    done
}

# The rows of two sweep CSV files are equal but for the `shard` column.
same_rows() {
    python3 - "$1" "$2" <<'EOF'
import csv, sys
def rows(p):
    with open(p, newline="") as f:
        r = list(csv.reader(f))
    i = r[0].index("shard")
    return [row[:i] + row[i + 1:] for row in r]
a, b = rows(sys.argv[1]), rows(sys.argv[2])
if a != b:
    diff = next((k for k, (x, y) in enumerate(zip(a, b)) if x != y), min(len(a), len(b)))
    sys.exit(f"{sys.argv[1]} and {sys.argv[2]} differ from row {diff} ({len(a)} vs {len(b)} rows)")
print(f"{len(a) - 1} rows equal")
EOF
}

# Rows in a shard's journal (lines after the header).
journaled() {
    local n=0
    [[ -f "$1" ]] && n=$(wc -l < "$1")
    echo $((n > 0 ? n - 1 : 0))
}

# 1. The array as submitted, merged.
job=$(submit "${W}/r1")
job=${job%%;*}
log "submitted array ${job}"
wait_job "${job}" 300
"${HELICTL}" merge "${W}/r1" --quiet
log "merged: $(same_rows "${W}/r1/sweep.csv" "${W}/all/sweep.csv")"

# 2. Again, with task 1 killed mid-run and requeued by hand, and task 2 stopped by the
#    time-limit signal, which requeues itself.
job=$(submit "${W}/r2")
job=${job%%;*}
# Task 2 waits (held) until task 1 is dealt with, so that it cannot finish unobserved.
scontrol hold "${job}_2"
log "submitted array ${job} (task 2 held)"
wait_mid_run() { # task, journal: until the task has journaled some runs but not all
    local t=0 n
    while :; do
        n=$(journaled "${W}/r2/sweep-shard-$1-of-4.journal")
        [[ ${n} -ge 10 && ${n} -lt 120 ]] && break
        if [[ ${n} -ge 120 || ${t} -ge 3000 ]]; then
            log "task $1 was not caught mid-run (${n} runs journaled)" >&2
            return 1
        fi
        sleep 0.1
        t=$((t + 1))
    done
    echo "${n}"
}
# The pid of the helictl process of array task $2 of job $1 (from its Slurm environment).
task_helictl() {
    local p
    for p in $(pgrep -x helictl); do
        if tr '\0' '\n' <"/proc/${p}/environ" 2>/dev/null | grep -qx "SLURM_ARRAY_JOB_ID=$1" \
            && tr '\0' '\n' <"/proc/${p}/environ" 2>/dev/null | grep -qx "SLURM_ARRAY_TASK_ID=$2"
        then
            echo "${p}"
            return 0
        fi
    done
    return 1
}
n1=$(wait_mid_run 1)
# SIGKILL to the task's helictl itself, as a node failure or the OOM killer would end it:
# nothing of it runs after the signal. (`scancel --signal=KILL` may let Slurm end the task
# through SIGTERM first, which the task answers by finishing its runs and requeueing itself.)
pid1=$(task_helictl "${job}" 1) || { log "no helictl process of task 1 found"; exit 1; }
kill -KILL "${pid1}"
log "task 1's helictl (pid ${pid1}) killed with SIGKILL after ${n1} of 120 runs"
for _ in $(seq 150); do
    state="$(squeue -h -j "${job}_1" -o %T 2>/dev/null || true)"
    [[ -z "${state}" || "${state}" != RUNNING ]] && break
    sleep 0.2
done
# Its batch script exits with helictl's status (137), so the task ends FAILED, not requeued.
grep -q "requeueing" "${W}/helictl-sweep-${job}_1.out" 2>/dev/null \
    && { log "task 1 requeued itself: it was not killed outright"; exit 1; }
scontrol requeue "${job}_1"
scontrol update JobId="${job}_1" StartTime=now >/dev/null 2>&1 || true
log "task 1 requeued"
scontrol release "${job}_2"
n2=$(wait_mid_run 2)
scancel --signal=TERM --batch "${job}_2"
log "task 2 sent SIGTERM after ${n2} of 120 runs"
# A requeued task may be held back by Slurm's requeue delay; let it start.
for _ in $(seq 30); do
    sleep 2
    for task in 1 2; do
        scontrol update JobId="${job}_${task}" StartTime=now >/dev/null 2>&1 || true
        scontrol release "${job}_${task}" >/dev/null 2>&1 || true
    done
    [[ -z "$(squeue -h -j "${job}" -o %i)" ]] && break
done
wait_job "${job}" 300
grep -q "requeueing" "${W}/helictl-sweep-${job}_2.out" \
    || { log "task 2 did not requeue itself after SIGTERM"; exit 1; }
for task in 0 1 2 3; do
    j="${W}/r2/sweep-shard-${task}-of-4.journal"
    rows=$(($(wc -l < "${W}/r2/sweep-shard-${task}-of-4.csv") - 1))
    [[ $(journaled "${j}") -eq ${rows} && ${rows} -eq 120 ]] \
        || { log "shard ${task}: $(journaled "${j}") journaled rows, ${rows} CSV rows"; exit 1; }
done
"${HELICTL}" merge "${W}/r2" --quiet
log "killed, resumed and merged: $(same_rows "${W}/r2/sweep.csv" "${W}/all/sweep.csv")"
log "passed"
rm -rf "${W}"
