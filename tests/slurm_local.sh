#!/usr/bin/env bash
# slurm_local.sh start DIR | stop DIR - a throw-away Slurm on this machine for tests: munged
# with its own key and socket, slurmctld and slurmd (one node, this host, 2 CPUs) from a
# generated DIR/slurm.conf, on free ports; everything lives in DIR.  `start` prints the line
# "SLURM_CONF=DIR/slurm.conf" when the node is idle, or "SKIP: <reason>" and exits 1.
# `stop` ends exactly the daemons it started (their pid files).
set -u
cmd=${1:-}; D=${2:-}
[ -n "$cmd" ] && [ -n "$D" ] || { echo "usage: $0 start|stop DIR" >&2; exit 2; }
if [ "$cmd" = stop ]; then
  for p in slurmd slurmctld munged; do
    [ -f "$D/$p.pid" ] && kill "$(cat "$D/$p.pid")" 2>/dev/null
  done
  sleep 1
  for p in slurmd slurmctld munged; do
    [ -f "$D/$p.pid" ] && kill -9 "$(cat "$D/$p.pid")" 2>/dev/null
    rm -f "$D/$p.pid"
  done
  exit 0
fi
skip() { echo "SKIP: $*"; exit 1; }
for b in munged slurmctld slurmd sbatch squeue scontrol; do
  command -v "$b" >/dev/null 2>&1 || [ -x "/usr/sbin/$b" ] || skip "$b is not installed (Debian: slurmctld slurmd slurm-client munge; scripts/install-deps.sh --test)"
done
export PATH="$PATH:/usr/sbin"
mkdir -p "$D/state" "$D/spool" "$D/munge" && chmod 700 "$D/munge" || skip "cannot create $D"
host=$(hostname -s)
dd if=/dev/urandom of="$D/munge/munge.key" bs=1024 count=1 2>/dev/null && chmod 400 "$D/munge/munge.key"
munged --key-file="$D/munge/munge.key" --socket="$D/munge/munge.socket" \
  --pid-file="$D/munged.pid" --log-file="$D/munged.log" --seed-file="$D/munge/seed" --force \
  >"$D/munged.out" 2>&1 || skip "munged does not start: $(tail -n 2 "$D/munged.out" "$D/munged.log" 2>/dev/null | tr '\n' ' ')"
port=$(( 20000 + ($$ % 20000) ))
cat > "$D/slurm.conf" <<CONF
ClusterName=bcstest
SlurmctldHost=$host
SlurmUser=$(id -un)
SlurmdUser=$(id -un)
SlurmctldPort=$port
SlurmdPort=$(( port + 1 ))
AuthType=auth/munge
AuthInfo=socket=$D/munge/munge.socket
CredType=cred/munge
StateSaveLocation=$D/state
SlurmdSpoolDir=$D/spool
SlurmctldPidFile=$D/slurmctld.pid
SlurmdPidFile=$D/slurmd.pid
SlurmctldLogFile=$D/slurmctld.log
SlurmdLogFile=$D/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SchedulerType=sched/builtin
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
MpiDefault=none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SlurmctldTimeout=30
SlurmdTimeout=30
NodeName=$host NodeAddr=127.0.0.1 CPUs=2 State=UNKNOWN
PartitionName=bcs Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
export SLURM_CONF="$D/slurm.conf"
slurmctld -f "$SLURM_CONF" -i >"$D/slurmctld.out" 2>&1 || skip "slurmctld does not start: $(tail -n 3 "$D/slurmctld.log" 2>/dev/null | tr '\n' ' ')"
slurmd -f "$SLURM_CONF" -N "$host" >"$D/slurmd.out" 2>&1 || skip "slurmd does not start: $(tail -n 3 "$D/slurmd.log" "$D/slurmd.out" 2>/dev/null | tr '\n' ' ')"
for i in $(seq 1 60); do
  st=$(sinfo -h -N -o %t 2>/dev/null | head -n 1)
  case "$st" in idle*|mix*|alloc*) echo "SLURM_CONF=$SLURM_CONF"; exit 0 ;; esac
  sleep 0.5
done
skip "the Slurm node did not become idle in 30 s (state '${st:-none}'): $(tail -n 3 "$D/slurmd.log" "$D/slurmctld.log" 2>/dev/null | tr '\n' ' ')"
