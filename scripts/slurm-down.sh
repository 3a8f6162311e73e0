#!/usr/bin/env bash
# Stop the daemons scripts/slurm-up.sh started (by the pid files in $SLURM_DIR), nothing else.
SLURM_DIR=${SLURM_DIR:-/tmp/ferl-slurm}
stop() {  # pidfile name
  [ -f "$1" ] || return 0
  pid=$(cat "$1")
  if kill -0 "$pid" 2>/dev/null; then
    kill "$pid"
    for _ in $(seq 1 40); do kill -0 "$pid" 2>/dev/null || break; sleep 0.25; done
    kill -0 "$pid" 2>/dev/null && kill -9 "$pid"
    echo "slurm-down: stopped $2 ($pid)" >&2
  fi
  rm -f "$1"
}
stop "$SLURM_DIR/slurmd.pid" slurmd
stop "$SLURM_DIR/slurmctld.pid" slurmctld
stop "$SLURM_DIR/munge/munged.pid" munged
exit 0
