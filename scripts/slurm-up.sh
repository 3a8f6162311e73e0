#!/usr/bin/env bash
# Bring up a one-node Slurm cluster on this machine (slurmctld + slurmd on localhost, a private
# munged), for testing batch runs. Needs root; installs Debian's slurm-wlm and munge if missing
# (apt-get). Everything lives in $SLURM_DIR (default /tmp/ferl-slurm); use the cluster with
#   export SLURM_CONF=$SLURM_DIR/slurm.conf
# and stop it with scripts/slurm-down.sh (it stops only the daemons this script started).
# Exit codes: 0 up, 3 cannot run here (not root, no apt, install failed), 1 started but broken.
set -euo pipefail
SLURM_DIR=${SLURM_DIR:-/tmp/ferl-slurm}
CPUS=${SLURM_CPUS:-$(nproc)}
CTLD_PORT=${SLURM_CTLD_PORT:-16817}
SLURMD_PORT=${SLURM_SLURMD_PORT:-16818}
say() { echo "slurm-up: $*" >&2; }

[ "$(id -u)" = 0 ] || { say "needs root"; exit 3; }
if ! command -v slurmctld >/dev/null || ! command -v slurmd >/dev/null || ! command -v munged >/dev/null; then
  command -v apt-get >/dev/null || { say "slurm not installed and no apt-get"; exit 3; }
  say "installing slurm-wlm and munge"
  { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq slurm-wlm munge; } \
    >"${TMPDIR:-/tmp}/ferl-slurm-apt.log" 2>&1 || { say "apt-get failed (see ${TMPDIR:-/tmp}/ferl-slurm-apt.log)"; exit 3; }
fi
MUNGED=$(command -v munged); SLURMCTLD=$(command -v slurmctld); SLURMD=$(command -v slurmd)

if [ -f "$SLURM_DIR/slurmctld.pid" ] && kill -0 "$(cat "$SLURM_DIR/slurmctld.pid")" 2>/dev/null; then
  say "already running in $SLURM_DIR"; exit 0
fi
mkdir -p "$SLURM_DIR"/{spool,state,munge,log}
chmod 700 "$SLURM_DIR/munge"
# munge: a private key and socket, so nothing on the machine is touched
if [ ! -s "$SLURM_DIR/munge/munge.key" ]; then
  dd if=/dev/urandom of="$SLURM_DIR/munge/munge.key" bs=1024 count=1 status=none
  chmod 400 "$SLURM_DIR/munge/munge.key"
fi
SOCK="$SLURM_DIR/munge/munge.socket"
"$MUNGED" --force --key-file="$SLURM_DIR/munge/munge.key" --socket="$SOCK" \
  --pid-file="$SLURM_DIR/munge/munged.pid" --log-file="$SLURM_DIR/log/munged.log" \
  --seed-file="$SLURM_DIR/munge/munged.seed"

HOST=$(hostname -s)
cat >"$SLURM_DIR/slurm.conf" <<CONF
ClusterName=ferl
SlurmctldHost=$HOST(127.0.0.1)
SlurmUser=root
SlurmdUser=root
SlurmctldPort=$CTLD_PORT
SlurmdPort=$SLURMD_PORT
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$SOCK
StateSaveLocation=$SLURM_DIR/state
SlurmdSpoolDir=$SLURM_DIR/spool/slurmd-%n
SlurmctldPidFile=$SLURM_DIR/slurmctld.pid
SlurmdPidFile=$SLURM_DIR/slurmd.pid
SlurmctldLogFile=$SLURM_DIR/log/slurmctld.log
SlurmdLogFile=$SLURM_DIR/log/slurmd.log
SlurmctldDebug=info
SlurmdDebug=info
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/backfill
MpiDefault=none
ReturnToService=2
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/filetxt
JobCompLoc=$SLURM_DIR/log/jobcomp.txt
MinJobAge=600
KillWait=5
NodeName=localhost NodeHostname=$HOST NodeAddr=127.0.0.1 CPUs=$CPUS State=UNKNOWN
PartitionName=debug Nodes=localhost Default=YES MaxTime=INFINITE State=UP OverSubscribe=NO
CONF
export SLURM_CONF="$SLURM_DIR/slurm.conf"
"$SLURMCTLD" -f "$SLURM_CONF" -c
"$SLURMD" -f "$SLURM_CONF" -N localhost
for _ in $(seq 1 60); do
  state=$(sinfo -h -N -o %t 2>/dev/null | head -1 || true)
  case "$state" in
    idle*|mix*|alloc*) say "up: node localhost $state, SLURM_CONF=$SLURM_CONF"; exit 0;;
    down*|drain*) scontrol update nodename=localhost state=resume 2>/dev/null || true;;
  esac
  sleep 0.5
done
say "daemons started but the node is not idle (state '${state:-none}'); logs in $SLURM_DIR/log"
exit 1
