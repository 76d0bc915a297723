#!/bin/bash
# `make test-slurm`: a single-node Slurm on localhost (slurmctld + slurmd + munge, Debian's
# slurm-wlm), the smoke campaign submitted as an array job with its merge job, compared byte for
# byte with the single-process run, in one job of the cluster and outside it (docs/campaigns.md,
# "On a cluster"). Needs root (it starts the daemons) and the release binary; everything lives in
# a temporary directory and the daemons are stopped on exit.
set -euo pipefail
EXO_RUN=${EXO_RUN:-$(pwd)/target/release/exo-run}
CAMPAIGN=${CAMPAIGN:-$(pwd)/problems/campaigns/smoke.toml}
SHARDS=${SHARDS:-3}
work=$(mktemp -d /tmp/exo-slurm.XXXXXX)
host=$(hostname -s)
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
  wait 2>/dev/null || true
}
trap cleanup EXIT

# munge: a key of our own, a daemon on a socket in $work.
mkdir -p "$work/munge"
dd if=/dev/urandom of="$work/munge/munge.key" bs=1024 count=1 status=none
chmod 400 "$work/munge/munge.key"
munged --force --key-file="$work/munge/munge.key" --socket="$work/munge/socket" \
  --pid-file="$work/munge/munged.pid" --log-file="$work/munge/munged.log" --seed-file="$work/munge/seed"
pids+=("$(cat "$work/munge/munged.pid")")

cpus=$(nproc)
mem=$(awk '/MemTotal/ {print int($2 / 1024 * 0.8)}' /proc/meminfo)
cat > "$work/slurm.conf" <<CONF
ClusterName=exo
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$work/munge/socket
CredType=cred/munge
StateSaveLocation=$work/state
SlurmdSpoolDir=$work/spool
SlurmctldPidFile=$work/slurmctld.pid
SlurmdPidFile=$work/slurmd.pid
SlurmctldLogFile=$work/slurmctld.log
SlurmdLogFile=$work/slurmd.log
SlurmctldPort=16817
SlurmdPort=16818
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
MpiDefault=none
ReturnToService=2
NodeName=$host CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=exo Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
mkdir -p "$work/state" "$work/spool"
export SLURM_CONF="$work/slurm.conf"
slurmctld -D -f "$SLURM_CONF" > "$work/slurmctld.out" 2>&1 & pids+=($!)
slurmd -D -f "$SLURM_CONF" > "$work/slurmd.out" 2>&1 & pids+=($!)
for i in $(seq 60); do
  if sinfo -h -o %T 2>/dev/null | grep -q idle; then break; fi
  sleep 1
  if [ "$i" = 60 ]; then echo "test-slurm: the node never became idle"; cat "$work"/slurm*.log; exit 1; fi
done
echo "test-slurm: single-node Slurm up on $host ($cpus CPUs)"

"$EXO_RUN" campaign "$CAMPAIGN" --emit-slurm "$work/array" --shards "$SHARDS" --jobs 1
bash "$work/array/submit.sh"
for i in $(seq 900); do
  if [ -z "$(squeue -h 2>/dev/null)" ]; then break; fi
  sleep 1
  if [ "$i" = 900 ]; then echo "test-slurm: jobs still queued after 15 min"; squeue; exit 1; fi
done
test -f "$work/array/merged/summary.json" || { echo "test-slurm: no merged summary"; cat "$work"/array/*.log; exit 1; }

# The single-process reference: the whole campaign in one job of the same cluster, and one
# outside Slurm.
sbatch --wait --parsable --cpus-per-task=2 --output="$work/single.log" \
  --wrap "'$EXO_RUN' campaign '$CAMPAIGN' -o '$work/single' --jobs 2" > /dev/null
"$EXO_RUN" campaign "$CAMPAIGN" -o "$work/local" --jobs 2 > /dev/null
# Byte for byte: the same rows and the same summary (but its two timings).
python3 - "$work/array/merged" "$work/single" "$work/local" <<'PY'
import json, sys
dirs = sys.argv[1:]
rows = [open(f"{d}/runs.jsonl").read() for d in dirs]
summ = [{k: v for k, v in json.load(open(f"{d}/summary.json")).items() if k not in ("wall_s", "runs_per_s")} for d in dirs]
assert summ[0] == summ[1] == summ[2], summ
for name, text in zip(dirs[1:], rows[1:]):
    if text != rows[0]:
        for i, (x, y) in enumerate(zip(rows[0].splitlines(), text.splitlines())):
            if x != y:
                sys.exit(f"test-slurm: merged array != {name} at line {i + 1}:\n{x}\n{y}")
        sys.exit(f"test-slurm: merged array != {name}: {len(rows[0].splitlines())} against {len(text.splitlines())} rows")
    print(f"test-slurm: merged array == {name}, byte for byte")
PY
echo "test-slurm: passed ($work)"
