#!/usr/bin/env bash
# The seed grid on a real Slurm, on this machine: installs a single-node Slurm and munge
# from Debian's packages (slurm-wlm, munge; needs root and apt), starts munged, slurmctld
# and slurmd with a configuration of their own under a temporary directory, submits
# the tiny preset for 2 seeds x 2 environments as a job array of 4 shards plus the
# dependent merge job (submit.sh), waits, and checks that the merged aggregate is
# byte-identical to the same seeds run in one process. Stops the daemons it started.
#
#   scripts/slurm/test-local.sh          # from the repository; prints PASS or FAIL
set -euo pipefail
repo="$(cd "$(dirname "$0")/../.." && pwd)"
cd "$repo"
work="$(mktemp -d /tmp/ssw-slurm.XXXXXX)"
started=()

say() { printf '[test-local] %s\n' "$*"; }
cleanup() {
  for pid in "${started[@]:-}"; do
    [[ -n "$pid" ]] && kill "$pid" 2>/dev/null || true
  done
  sleep 1
  for pid in "${started[@]:-}"; do
    [[ -n "$pid" ]] && kill -9 "$pid" 2>/dev/null || true
  done
  say "stopped the daemons this script started (${#started[@]})"
}
trap cleanup EXIT

if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
  say "installing slurm-wlm and munge from Debian's packages"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq slurm-wlm munge >/dev/null
fi
say "$(slurmctld -V)"

# munge: a key of its own, a socket of its own.
mkdir -p "$work/munge" && chmod 700 "$work/munge"
dd if=/dev/urandom of="$work/munge/munge.key" bs=1024 count=1 status=none
chmod 400 "$work/munge/munge.key"
munged --key-file="$work/munge/munge.key" --socket="$work/munge/socket" \
  --pid-file="$work/munge/munged.pid" --log-file="$work/munge/munged.log" \
  --seed-file="$work/munge/seed" --force
sleep 1
started+=("$(cat "$work/munge/munged.pid")")

# Slurm: one node (this machine), one partition, no accounting, no cgroups.
node="$(hostname -s)"
cpus="$(nproc)"
mem="$(awk '/MemTotal/ {print int($2 / 1024 * 0.9)}' /proc/meminfo)"
mkdir -p "$work/spool/ctld" "$work/spool/d" "$work/log"
cat > "$work/slurm.conf" <<EOF
ClusterName=ssw-local
SlurmctldHost=$node
AuthType=auth/munge
AuthInfo=socket=$work/munge/socket
CredType=cred/munge
SlurmUser=root
SlurmdUser=root
SlurmctldPort=46817
SlurmdPort=46818
StateSaveLocation=$work/spool/ctld
SlurmdSpoolDir=$work/spool/d
SlurmctldPidFile=$work/slurmctld.pid
SlurmdPidFile=$work/slurmd.pid
SlurmctldLogFile=$work/log/slurmctld.log
SlurmdLogFile=$work/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
MpiDefault=none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
ReturnToService=2
MinJobAge=600
NodeName=$node CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=local Nodes=$node Default=YES MaxTime=INFINITE State=UP
EOF
export SLURM_CONF="$work/slurm.conf"
slurmctld -c -f "$SLURM_CONF"
sleep 2
started+=("$(cat "$work/slurmctld.pid")")
slurmd -f "$SLURM_CONF"
sleep 2
started+=("$(cat "$work/slurmd.pid")")
for _ in $(seq 30); do
  sinfo -h -o '%T' | grep -q -E 'idle|mix|alloc' && break
  sleep 1
done
say "node: $(sinfo -h -o '%N %c CPUs %T')"

say "building the release binary"
cargo build --release -q
bin="$repo/target/release/ssw"

grid=(--preset tiny --seeds 0..2 --out "$work/sharded")
say "submitting 4 shards (2 seeds x 2 environments) and the merge"
ids="$(SSW_BIN="$bin" SBATCH_OPTS="--cpus-per-task=1 --chdir=$repo --output=$work/log/%x-%A_%a.out" \
  scripts/slurm/submit.sh 4 "${grid[@]}")"
say "$ids"
merge_id="$(echo "$ids" | sed -E 's/.*merge job ([0-9]+).*/\1/')"
for _ in $(seq 600); do
  [[ -z "$(squeue -h -j "$merge_id" 2>/dev/null)" ]] && break
  sleep 1
done
state="$(scontrol show job "$merge_id" 2>/dev/null | sed -nE 's/.*JobState=([A-Z_]+).*/\1/p')"
say "merge job $merge_id: ${state:-gone}"
for f in "$work"/log/ssw-*.out; do
  say "--- $(basename "$f")"
  tail -n 3 "$f"
done

say "the same seeds in one process"
"$bin" reproduce --threads 2 --preset tiny --seeds 0..2 --out "$work/whole" > "$work/log/whole.out" 2>&1

status=PASS
for f in aggregate.md seeds_mae.csv seeds_differences.csv seeds_claims.csv seeds_per_seed_mae.csv; do
  if cmp -s "$work/sharded/$f" "$work/whole/$f"; then
    say "identical: $f"
  else
    say "DIFFERENT: $f"
    status=FAIL
  fi
done
[[ "$state" == "COMPLETED" ]] || status=FAIL
say "$status ($work)"
[[ "$status" == PASS ]]
