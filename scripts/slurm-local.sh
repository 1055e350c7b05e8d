#!/usr/bin/env bash
# A one-node Slurm cluster on localhost, for trying `softmanip experiment plan --format slurm` for
# real (tests/integration/slurm.rs runs it). Installs slurm-wlm and munge from the distribution when
# missing and run as root with apt-get (scripts/setup.sh does it first, with network); starts
# munged if none answers, then slurmctld and slurmd with a private slurm.conf (the machine's cores,
# one partition) under $SLURM_LOCAL_DIR.
#   usage: scripts/slurm-local.sh start|stop     then: export SLURM_CONF=$SLURM_LOCAL_DIR/slurm.conf
# Prints which step failed and why; `start` is safe to rerun (a running cluster is stopped first).
set -euo pipefail
dir="${SLURM_LOCAL_DIR:-/tmp/softmanip-slurm}"
step="starting"
trap 'echo "slurm-local: failed while $step (line $LINENO: $BASH_COMMAND)" >&2' ERR

stop() {
  for daemon in slurmd slurmctld; do
    if [ -f "$dir/$daemon.pid" ]; then
      kill "$(cat "$dir/$daemon.pid")" 2>/dev/null || true
      rm -f "$dir/$daemon.pid"
    fi
  done
}

case "${1:-}" in
  stop) stop; exit 0 ;;
  start) ;;
  *) echo "usage: $0 start|stop" >&2; exit 2 ;;
esac

step="installing slurm-wlm and munge"
if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
  if [ "$(id -u)" != 0 ] || ! command -v apt-get >/dev/null; then
    echo "slurm-local: Slurm is not installed, and installing it needs root and apt-get" >&2
    exit 1
  fi
  DEBIAN_FRONTEND=noninteractive apt-get install -y -q slurm-wlm munge >/dev/null
fi

step="starting munged"
if ! munge -n </dev/null >/dev/null 2>&1; then
  if [ ! -s /etc/munge/munge.key ]; then
    dd if=/dev/urandom of=/etc/munge/munge.key bs=1024 count=1 status=none
  fi
  chown munge:munge /etc/munge/munge.key
  chmod 400 /etc/munge/munge.key
  mkdir -p /run/munge /var/log/munge /var/lib/munge
  chown munge:munge /run/munge /var/log/munge /var/lib/munge
  runuser -u munge -- munged
  for _ in $(seq 50); do munge -n </dev/null >/dev/null 2>&1 && break; sleep 0.1; done
  munge -n </dev/null >/dev/null
fi

step="writing $dir/slurm.conf"
stop
mkdir -p "$dir/state" "$dir/spool"
cat >"$dir/slurm.conf" <<EOF
ClusterName=softmanip-local
SlurmctldHost=localhost(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/slurmctld.log
SlurmdLogFile=$dir/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
MpiDefault=none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
MinJobAge=600
NodeName=localhost NodeAddr=127.0.0.1 CPUs=$(nproc) State=UNKNOWN
PartitionName=local Nodes=localhost Default=YES MaxTime=INFINITE State=UP
EOF
export SLURM_CONF="$dir/slurm.conf"

step="starting slurmctld and slurmd (logs in $dir)"
# -c: a fresh controller state, so an earlier try's jobs are not taken up again.
slurmctld -c
slurmd -N localhost
for _ in $(seq 100); do
  state="$(sinfo -h -n localhost -o %T 2>/dev/null || true)"
  [ "$state" = idle ] && break
  sleep 0.2
done
step="waiting for the node to become idle (sinfo says '${state:-nothing}')"
[ "$state" = idle ]
echo "slurm-local: up; export SLURM_CONF=$SLURM_CONF"
