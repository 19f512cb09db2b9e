#!/usr/bin/env bash
# A throw-away one-node Slurm cluster in a directory, for tests and for trying the scripts here
# without a real cluster. Needs root and Debian's `slurm-wlm` and `munge` packages.
#
#   scripts/slurm/local-cluster.sh start DIR   # writes DIR/slurm.conf; starts munged, slurmctld, slurmd
#   export SLURM_CONF=DIR/slurm.conf            # then sbatch, squeue, sinfo, … talk to it
#   scripts/slurm/local-cluster.sh stop DIR    # cancels its jobs, stops the daemons it started
#
# Everything lives in DIR: the configuration, slurmctld's state, slurmd's spool, a munged of its
# own (its socket, pid, log and seed files; the key is the system's /etc/munge/munge.key, or
# $MUNGE_KEY), every log and pid file. Nothing global is written, and ports are chosen free
# (or $LOCAL_SLURM_PORT for slurmctld and the next one for slurmd), so clusters of other users on
# the same machine are left alone. `stop` ends only the processes named by DIR's pid files.
# `start` waits (at most $LOCAL_SLURM_TIMEOUT seconds, default 30) for the node to be idle; on a
# failure it prints the logs, stops what it started and exits non-zero.
set -euo pipefail

usage() {
  echo "usage: $0 start|stop|status DIR" >&2
  exit 2
}
[ $# -eq 2 ] || usage
cmd=$1
if [ "$cmd" = start ]; then
  mkdir -p -- "$2"
elif [ ! -d "$2" ]; then
  exit 0 # nothing was started there
fi
dir=$(cd -- "$2" && pwd -P)
conf=$dir/slurm.conf
export SLURM_CONF=$conf

log() { echo "local-cluster: $*" >&2; }

# The pid in FILE if that process is alive and is NAME (a recycled pid is not ours).
live_pid() {
  local file=$1 name=$2 pid
  [ -s "$file" ] || return 1
  pid=$(tr -dc 0-9 <"$file")
  [ -n "$pid" ] && [ -r "/proc/$pid/comm" ] || return 1
  [ "$(cat "/proc/$pid/comm")" = "$name" ] || return 1
  echo "$pid"
}

# SIGTERM to the daemons named by FILE:NAME pairs, all at once (each takes a second or two to
# shut down); SIGKILL to those still running after 10 s.
stop_daemons() {
  local spec pid pids=() i
  for spec in "$@"; do
    if pid=$(live_pid "${spec%%:*}" "${spec##*:}"); then
      kill -TERM "$pid" 2>/dev/null || true
      pids+=("$pid")
    fi
  done
  for pid in "${pids[@]}"; do
    for i in $(seq 100); do
      [ -d "/proc/$pid" ] || break
      sleep 0.1
    done
    if [ -d "/proc/$pid" ]; then
      log "$(cat "/proc/$pid/comm" 2>/dev/null) ($pid) still running after 10 s: SIGKILL"
      kill -KILL "$pid" 2>/dev/null || true
    fi
  done
  for spec in "$@"; do
    rm -f -- "${spec%%:*}"
  done
}

show_logs() {
  local f
  for f in "$dir"/munge/munged.log "$dir"/slurmctld.log "$dir"/slurmd.log; do
    [ -r "$f" ] || continue
    echo "----- $f (last 40 lines)" >&2
    tail -n 40 -- "$f" >&2
  done
}

stop() {
  # Jobs first (only this cluster's: SLURM_CONF points at it), so no step outlives slurmd.
  if live_pid "$dir/slurmctld.pid" slurmctld >/dev/null; then
    local jobs i
    jobs=$(timeout 10 squeue -h -o %A 2>/dev/null || true)
    if [ -n "$jobs" ]; then
      # shellcheck disable=SC2086 # one job id per word
      timeout 10 scancel $jobs 2>/dev/null || true
      for i in $(seq 50); do
        [ -z "$(timeout 10 squeue -h -o %A 2>/dev/null || true)" ] && break
        sleep 0.2
      done
    fi
  fi
  stop_daemons "$dir/slurmd.pid:slurmd" "$dir/slurmctld.pid:slurmctld" "$dir/munge/munged.pid:munged"
}

fail() {
  log "$*"
  show_logs
  stop
  exit 1
}

# A TCP port nothing listens on (and the one after it), for slurmctld and slurmd.
free_port() {
  local p i
  for i in $(seq 50); do
    p=$((20000 + RANDOM % 30000))
    if ! (exec 3<>"/dev/tcp/127.0.0.1/$p") 2>/dev/null \
      && ! (exec 3<>"/dev/tcp/127.0.0.1/$((p + 1))") 2>/dev/null; then
      echo "$p"
      return
    fi
  done
  echo "no free port found" >&2
  return 1
}

start() {
  local d
  [ "$(id -u)" = 0 ] || { log "needs root (slurmd runs jobs as their users)"; exit 3; }
  for d in munged munge slurmctld slurmd sinfo sbatch; do
    command -v "$d" >/dev/null || { log "$d not found (apt-get install slurm-wlm munge)"; exit 3; }
  done
  id munge >/dev/null 2>&1 || { log "no user munge (apt-get install munge)"; exit 3; }
  if live_pid "$dir/slurmctld.pid" slurmctld >/dev/null; then
    log "a cluster is already running in $dir"
    exit 1
  fi

  local host cpus port key sock timeout i state
  host=$(hostname -s)
  cpus=$(nproc)
  port=${LOCAL_SLURM_PORT:-$(free_port)}
  key=${MUNGE_KEY:-/etc/munge/munge.key}
  timeout=${LOCAL_SLURM_TIMEOUT:-30}
  sock=$dir/munge/munge.socket

  # munged refuses to run as root, and checks that its directories are its own.
  mkdir -p "$dir/munge" "$dir/state" "$dir/spool"
  chown munge:munge "$dir/munge"
  chmod 0755 "$dir/munge" # clients need to reach the socket
  su -s /bin/sh munge -c "exec munged --socket='$sock' --pid-file='$dir/munge/munged.pid' \
    --log-file='$dir/munge/munged.log' --seed-file='$dir/munge/munged.seed' --key-file='$key'" \
    || fail "munged did not start"
  munge -n -S "$sock" | unmunge -S "$sock" >/dev/null || fail "munge -n | unmunge failed"

  cat >"$conf" <<CONF
# Written by scripts/slurm/local-cluster.sh: a one-node cluster living in $dir.
ClusterName=wsmap
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=$port
SlurmdPort=$((port + 1))
AuthType=auth/munge
AuthInfo=socket=$sock
CredType=cred/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
MpiDefault=none
SlurmUser=root
SlurmdUser=root
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/slurmctld.log
SlurmdLogFile=$dir/slurmd.log
SchedulerType=sched/builtin
# Schedule at once on a submission or a job end (by default up to 3 s later: batch_sched_delay).
SchedulerParameters=batch_sched_delay=0,sched_min_interval=0
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
JobCompType=jobcomp/none
AccountingStorageType=accounting_storage/none
MailProg=/bin/true
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus State=UNKNOWN
PartitionName=debug Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF

  slurmctld || fail "slurmctld did not start"
  slurmd || fail "slurmd did not start"
  for i in $(seq $((timeout * 5))); do
    state=$(timeout 5 sinfo -h -n "$host" -o %T 2>/dev/null || true)
    if [ "$state" = idle ]; then
      log "node $host idle after $((i / 5)).$((i % 5 * 2)) s (SLURM_CONF=$conf)"
      return
    fi
    sleep 0.2
  done
  fail "node $host not idle after $timeout s (state: ${state:-none})"
}

case $cmd in
  start) start ;;
  stop) stop ;;
  status)
    for d in munged:munge/munged.pid slurmctld:slurmctld.pid slurmd:slurmd.pid; do
      if pid=$(live_pid "$dir/${d#*:}" "${d%%:*}"); then
        echo "${d%%:*} $pid"
      else
        echo "${d%%:*} not running"
      fi
    done
    ;;
  *) usage ;;
esac
