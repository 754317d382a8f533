#!/usr/bin/env bash
# Stop what workflow/profiles/slurm/local/start.sh started, and nothing else: cancel the jobs
# still queued or running on the local cluster, then stop each daemon whose pid start.sh
# recorded (slurmd, slurmctld, slurmdbd, MariaDB, munged, in that order), by that pid: SIGTERM,
# up to 30 s, then SIGKILL. Daemons that were already running when start.sh ran were not
# recorded and are left alone. Safe to run twice.
set -uo pipefail

STATE=${SLURM_LOCAL_STATE:-/tmp/airpath-slurm}
log() { printf '[slurm-local stop] %s\n' "$*"; }

if [ ! -d "$STATE/pids" ] || [ -z "$(ls -A "$STATE/pids" 2>/dev/null)" ]; then
    log "no daemons recorded in $STATE/pids: nothing to stop"
    exit 0
fi
if [ -e "$STATE/pids/slurmctld" ] && command -v squeue >/dev/null; then
    left=$(timeout 10 squeue -h -o %i 2>/dev/null | tr '\n' ' ')
    if [ -n "${left// /}" ]; then
        log "cancelling jobs still in the queue: $left"
        # shellcheck disable=SC2086
        timeout 20 scancel $left 2>/dev/null || true
        sleep 1
    fi
fi
for name in slurmd slurmctld slurmdbd mariadbd munged; do
    f=$STATE/pids/$name
    [ -s "$f" ] || continue
    pid=$(cat "$f")
    if ! kill -0 "$pid" 2>/dev/null; then
        log "$name (pid $pid) is not running any more"
        rm -f "$f"
        continue
    fi
    kill -TERM "$pid" 2>/dev/null
    for _ in $(seq 60); do
        kill -0 "$pid" 2>/dev/null || break
        sleep 0.5
    done
    if kill -0 "$pid" 2>/dev/null; then
        log "$name (pid $pid) did not stop within 30 s: SIGKILL"
        kill -KILL "$pid" 2>/dev/null
    fi
    log "stopped $name (pid $pid)"
    rm -f "$f"
done
