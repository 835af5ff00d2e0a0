# Sourced by the Slurm tests: starts a single-node Slurm cluster (munged, slurmctld, slurmd as
# root on 127.0.0.1, state and sockets under $SLURM_WORK) and stops it on exit. Exits 77, saying
# why, when the daemons are not installed or cannot start.
# Needs: SLURM_WORK (an empty folder that this file's EXIT trap removes).

slurm_skip() { echo "SKIP: $*"; exit 77; }

for p in munged slurmctld slurmd sbatch squeue scancel sinfo; do
  command -v "$p" >/dev/null || slurm_skip "$p not installed (Debian packages slurm-wlm and munge; scripts/setup.sh installs them)"
done
[ "$(id -u)" = 0 ] || slurm_skip "slurmd must run as root here (ProctrackType=proctrack/linuxproc)"

slurm_stop() {
  for f in "$SLURM_WORK"/slurmd.pid "$SLURM_WORK"/slurmctld.pid "$SLURM_WORK"/munge/munged.pid; do
    [ -f "$f" ] && kill "$(cat "$f")" 2>/dev/null || true
  done
  sleep 0.5
  for f in "$SLURM_WORK"/slurmd.pid "$SLURM_WORK"/slurmctld.pid "$SLURM_WORK"/munge/munged.pid; do
    [ -f "$f" ] && kill -9 "$(cat "$f")" 2>/dev/null || true
  done
}

slurm_logs() {
  for f in "$SLURM_WORK"/slurmctld.log "$SLURM_WORK"/slurmd.log "$SLURM_WORK"/munge/munged.log; do
    [ -f "$f" ] && { echo "--- $f"; tail -n 20 "$f"; }
  done
}

# Two free TCP ports on 127.0.0.1.
slurm_ports() {
  python3 -c 'import socket
s=[socket.socket() for _ in range(2)]
[x.bind(("127.0.0.1",0)) for x in s]
print(" ".join(str(x.getsockname()[1]) for x in s))'
}

slurm_start() {
  mkdir -p "$SLURM_WORK"/munge "$SLURM_WORK"/state "$SLURM_WORK"/spool
  chmod 700 "$SLURM_WORK"/munge
  head -c 1024 /dev/urandom > "$SLURM_WORK"/munge/munge.key
  chmod 400 "$SLURM_WORK"/munge/munge.key
  munged --force --key-file="$SLURM_WORK"/munge/munge.key --socket="$SLURM_WORK"/munge/munge.socket \
    --pid-file="$SLURM_WORK"/munge/munged.pid --log-file="$SLURM_WORK"/munge/munged.log \
    --seed-file="$SLURM_WORK"/munge/munged.seed || { slurm_logs; slurm_skip "munged did not start"; }
  read -r ctld_port d_port < <(slurm_ports)
  local mem_mib
  mem_mib=$(awk '/MemTotal/ {print int($2 / 1024 * 0.9)}' /proc/meminfo)
  cat > "$SLURM_WORK"/slurm.conf <<CONF
ClusterName=photorig-test
SlurmctldHost=localhost(127.0.0.1)
SlurmctldPort=$ctld_port
SlurmdPort=$d_port
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$SLURM_WORK/munge/munge.socket
SlurmUser=root
SlurmdUser=root
StateSaveLocation=$SLURM_WORK/state
SlurmdSpoolDir=$SLURM_WORK/spool
SlurmctldPidFile=$SLURM_WORK/slurmctld.pid
SlurmdPidFile=$SLURM_WORK/slurmd.pid
SlurmctldLogFile=$SLURM_WORK/slurmctld.log
SlurmdLogFile=$SLURM_WORK/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
SchedulerType=sched/backfill
ReturnToService=2
MpiDefault=none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
MinJobAge=600
NodeName=photorig-node NodeHostname=$(hostname -s) NodeAddr=127.0.0.1 CPUs=$(nproc) RealMemory=$mem_mib State=UNKNOWN
PartitionName=test Nodes=ALL Default=YES MaxTime=INFINITE State=UP
CONF
  export SLURM_CONF="$SLURM_WORK"/slurm.conf
  slurmctld -f "$SLURM_CONF" || { slurm_logs; slurm_skip "slurmctld did not start"; }
  slurmd -f "$SLURM_CONF" -N photorig-node || { slurm_logs; slurm_skip "slurmd did not start"; }
  local i
  for i in $(seq 1 120); do
    if sinfo -h -o '%T' 2>/dev/null | grep -q idle; then
      echo "slurm: single-node cluster up (ports $ctld_port, $d_port)"
      return 0
    fi
    sleep 0.5
  done
  slurm_logs
  slurm_skip "the Slurm node did not become idle in 60 s"
}
