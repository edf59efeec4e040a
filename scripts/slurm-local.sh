#!/usr/bin/env bash
# A single-node Slurm cluster on localhost for the farm test (crates/stf-cli/tests/farm.rs):
#   scripts/slurm-local.sh up     installs nothing; starts munged, slurmctld and slurmd
#   scripts/slurm-local.sh down   stops them and removes the state
# Needs Debian's slurmctld, slurmd, slurm-client and munge packages, and root.
set -euo pipefail
state=${STF_SLURM_STATE:-/tmp/stf-slurm}
conf_dir=/etc/slurm
case "${1:-}" in
up)
  mkdir -p "$state"/{spool,ctld,log} "$conf_dir" /run/munge /var/log/munge /var/lib/munge /etc/munge
  host=$(hostname -s)
  # The node as slurmd sees it (sockets, cores, threads), memory halved for headroom.
  node=$(slurmd -C | head -1 | awk '{ for (i = 1; i <= NF; i++) if ($i ~ /^RealMemory=/) { split($i, m, "="); $i = "RealMemory=" int(m[2] / 2) } print }')
  cat > "$conf_dir/slurm.conf" <<CONF
ClusterName=stf
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
StateSaveLocation=$state/ctld
SlurmdSpoolDir=$state/spool
SlurmctldPidFile=$state/slurmctld.pid
SlurmdPidFile=$state/slurmd.pid
SlurmctldLogFile=$state/log/slurmctld.log
SlurmdLogFile=$state/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
SwitchType=switch/none
MpiDefault=none
SchedulerType=sched/builtin
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
$node State=UNKNOWN
PartitionName=stf Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
  if [ ! -s /etc/munge/munge.key ]; then
    dd if=/dev/urandom of=/etc/munge/munge.key bs=1024 count=1 status=none
  fi
  chown -R munge:munge /etc/munge /run/munge /var/log/munge /var/lib/munge 2>/dev/null || true
  chmod 400 /etc/munge/munge.key
  pgrep -x munged >/dev/null || runuser -u munge -- /usr/sbin/munged || /usr/sbin/munged --force
  pgrep -x slurmctld >/dev/null || /usr/sbin/slurmctld || true
  pgrep -x slurmd >/dev/null || /usr/sbin/slurmd || true
  for _ in $(seq 1 30); do
    if timeout 5 sinfo -h -o %t 2>/dev/null | grep -qE '^(idle|mix|alloc)'; then
      echo "slurm: up on $host"
      exit 0
    fi
    sleep 1
  done
  echo "slurm: the node did not come up" >&2
  timeout 5 sinfo >&2 || true
  tail -n 5 "$state"/log/*.log >&2 || true
  exit 1
  ;;
down)
  for d in slurmd slurmctld munged; do
    pkill -x "$d" 2>/dev/null || true
    for _ in $(seq 1 20); do pgrep -x "$d" >/dev/null || break; sleep 0.5; done
  done
  rm -rf "$state"
  ;;
*)
  echo "usage: $0 up|down" >&2
  exit 2
  ;;
esac
