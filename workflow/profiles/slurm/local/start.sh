#!/usr/bin/env bash
# A real single-node SLURM on this machine, to try workflow/profiles/slurm without a cluster:
# Debian's SLURM (22.05 on bookworm) with munge, slurmctld and slurmd on 127.0.0.1, and
# accounting through slurmdbd on a local MariaDB (the executor plugin polls job states with
# `sacct`). Run as root on a Debian machine without an init system (containers, CI):
#
#   bash workflow/profiles/slurm/local/start.sh     # installs, configures, starts; ~15 s
#   bash workflow/profiles/slurm/local/stop.sh      # stops only the daemons this script started
#
# Idempotent: packages already installed are not reinstalled, daemons already answering are
# left alone (and not recorded, so stop.sh leaves them alone too); it returns once `sinfo`
# shows the node idle, or fails after SLURM_LOCAL_TIMEOUT seconds (default 120) with the
# daemons' logs. One partition `debug` (the default), one account `ci` with root in it; the node
# has this machine's CPUs and a little less than its memory.
#
# State (pids of the daemons started here, logs, spool, the database) lives in
# SLURM_LOCAL_STATE (default /tmp/airpath-slurm). Config files it writes carry the marker below;
# it refuses to overwrite a slurm.conf or slurmdbd.conf that it did not write.
set -euo pipefail

STATE=${SLURM_LOCAL_STATE:-/tmp/airpath-slurm}
TIMEOUT=${SLURM_LOCAL_TIMEOUT:-120}
MARKER="# written by airpath workflow/profiles/slurm/local/start.sh"
PARTITION=debug
ACCOUNT=ci
CLUSTER=airpath
ETC=/etc/slurm
t0=$(date +%s)

log() { printf '[slurm-local %3ds] %s\n' "$(( $(date +%s) - t0 ))" "$*"; }
die() {
    log "ERROR: $*"
    for f in "$STATE"/log/*.log; do
        [ -s "$f" ] && { echo "--- last lines of $f"; tail -n 20 "$f"; }
    done
    exit 1
}
[ "$(id -u)" -eq 0 ] || die "run as root (it installs packages and starts daemons)"

# wait_for SECONDS WHAT CMD...: poll CMD every 0.5 s until it succeeds.
wait_for() {
    local limit=$1 what=$2
    shift 2
    local end=$(( $(date +%s) + limit ))
    until "$@" >/dev/null 2>&1; do
        [ "$(date +%s)" -lt "$end" ] || die "timed out after ${limit}s waiting for $what"
        for f in "$STATE"/pids/*; do  # a daemon started here that died: no point waiting
            [ -s "$f" ] && ! kill -0 "$(cat "$f")" 2>/dev/null && die "${f##*/} exited"
        done
        sleep 0.5
    done
}
remaining() { local r=$(( TIMEOUT - ($(date +%s) - t0) )); [ "$r" -gt 5 ] && echo "$r" || echo 5; }

# start NAME CMD...: run CMD (a daemon that forks or is put in the background here) and record
# the pid from its pid file as one this script started.
record() { echo "$2" > "$STATE/pids/$1"; log "started $1 (pid $2)"; }

node_idle() { [ "$(timeout 5 sinfo -h -N -o %t 2>/dev/null | head -n 1)" = idle ]; }

# --- already up? ----------------------------------------------------------------------------
if command -v sinfo >/dev/null && pgrep -x slurmctld >/dev/null && node_idle; then
    log "SLURM already answers and the node is idle: nothing to do"
    sinfo
    exit 0
fi
mkdir -p "$STATE"/{pids,log,spool/ctld,spool/d,mysql,run}
rm -f "$STATE"/log/*.log                # this start's logs only

# --- packages -------------------------------------------------------------------------------
PKGS=(munge mariadb-server slurmdbd slurmctld slurmd slurm-client)
missing=()
for p in "${PKGS[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
    log "installing ${missing[*]}"
    created_policy=0
    if [ ! -e /usr/sbin/policy-rc.d ]; then
        # no init system here: keep the packages from trying to start their services
        printf '#!/bin/sh\nexit 101\n' > /usr/sbin/policy-rc.d
        chmod +x /usr/sbin/policy-rc.d
        created_policy=1
    fi
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq || log "apt-get update failed; trying the install with the old lists"
    apt-get install -y -qq --no-install-recommends "${missing[@]}" > "$STATE/log/apt.log" 2>&1 \
        || { tail -n 30 "$STATE/log/apt.log"; die "apt-get install failed"; }
    [ "$created_policy" = 1 ] && rm -f /usr/sbin/policy-rc.d
fi
log "$(slurmctld -V), munge $(dpkg-query -W -f='${Version}' munge), $(mariadbd --version | awk '{print $3}')"

# --- configuration --------------------------------------------------------------------------
HOST=$(hostname -s)
CPUS=$(getconf _NPROCESSORS_ONLN)  # (not nproc: it follows OMP_NUM_THREADS)
MEM_MB=$(awk '/MemTotal/ {print int($2 / 1024)}' /proc/meminfo)
REAL_MB=$(( MEM_MB * 9 / 10 ))          # leave room for the daemons and the login side
DEF_MB=$(( REAL_MB / CPUS ))            # a job without --mem gets its CPUs' share, not the node

write_conf() {  # write_conf FILE MODE OWNER: stdin to FILE unless someone else's file is there
    local f=$1
    if [ -e "$f" ] && ! grep -qF "$MARKER" "$f"; then
        die "$f exists and was not written by this script: not overwriting it"
    fi
    cat > "$f.new"
    chmod "$2" "$f.new"
    chown "$3" "$f.new"
    mv "$f.new" "$f"
}
mkdir -p "$ETC"
write_conf "$ETC/slurm.conf" 644 root:root <<EOF
$MARKER
ClusterName=$CLUSTER
SlurmctldHost=$HOST(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
StateSaveLocation=$STATE/spool/ctld
SlurmdSpoolDir=$STATE/spool/d
SlurmctldPidFile=$STATE/run/slurmctld.pid
SlurmdPidFile=$STATE/run/slurmd.pid
SlurmctldLogFile=$STATE/log/slurmctld.log
SlurmdLogFile=$STATE/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
MpiDefault=none
MailProg=/bin/true
ReturnToService=2
PropagatePrioProcess=1
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
DefMemPerCPU=$DEF_MB
SlurmctldTimeout=30
SlurmdTimeout=30
InactiveLimit=0
MinJobAge=300
KillWait=10
Waittime=0
AccountingStorageType=accounting_storage/slurmdbd
AccountingStorageHost=127.0.0.1
AccountingStorageEnforce=associations
JobAcctGatherType=jobacct_gather/linux
JobAcctGatherFrequency=30
JobCompType=jobcomp/none
AccountingStoreFlags=job_comment
NodeName=$HOST NodeAddr=127.0.0.1 CPUs=$CPUS RealMemory=$REAL_MB State=UNKNOWN
PartitionName=$PARTITION Nodes=$HOST Default=YES MaxTime=INFINITE State=UP
EOF
write_conf "$ETC/slurmdbd.conf" 600 root:root <<EOF
$MARKER
AuthType=auth/munge
DbdHost=$HOST
DbdAddr=127.0.0.1
SlurmUser=root
PidFile=$STATE/run/slurmdbd.pid
LogFile=$STATE/log/slurmdbd.log
StorageType=accounting_storage/mysql
StorageHost=localhost
StorageLoc=slurm_acct_db
StorageUser=slurm
StoragePass=slurm
StoragePort=3306
EOF

# --- munge ----------------------------------------------------------------------------------
if ! munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
    if [ ! -s /etc/munge/munge.key ]; then
        mkdir -p /etc/munge
        dd if=/dev/urandom of=/etc/munge/munge.key bs=1024 count=1 status=none
    fi
    chown -R munge:munge /etc/munge /var/lib/munge /var/log/munge 2>/dev/null || true
    chmod 0400 /etc/munge/munge.key
    mkdir -p /run/munge && chown munge:munge /run/munge && chmod 0755 /run/munge
    rm -f /run/munge/munged.pid
    # (munged insists on a log file owned by its user: its default, /var/log/munge/munged.log)
    runuser -u munge -- /usr/sbin/munged --pid-file=/run/munge/munged.pid \
        2>>"$STATE/log/munged.log" || { tail -n 5 /var/log/munge/munged.log; die "munged did not start"; }
    wait_for 20 "munged" test -s /run/munge/munged.pid
    record munged "$(cat /run/munge/munged.pid)"
    wait_for 20 "munge to answer" sh -c 'munge -n | unmunge'
else
    log "munged already answers"
fi

# --- MariaDB (the accounting database) ------------------------------------------------------
SOCK=/run/mysqld/mysqld.sock            # the default, where slurmdbd looks for it
db() { mariadb --socket="$SOCK" -uroot "$@"; }
if ! db -e 'SELECT 1' >/dev/null 2>&1; then
    chown -R mysql:mysql "$STATE/mysql"
    if [ ! -d "$STATE/mysql/mysql" ]; then
        mariadb-install-db --user=mysql --datadir="$STATE/mysql" --auth-root-authentication-method=socket \
            --skip-test-db > "$STATE/log/mariadb-install.log" 2>&1 || die "mariadb-install-db failed"
    fi
    mkdir -p /run/mysqld && chown mysql:mysql /run/mysqld "$STATE/run"
    rm -f "$STATE/run/mariadbd.pid"
    # mariadbd does not fork: its own session, in the background, with a pid file
    setsid /usr/sbin/mariadbd --user=mysql --datadir="$STATE/mysql" --socket="$SOCK" \
        --pid-file="$STATE/run/mariadbd.pid" --bind-address=127.0.0.1 --port=3306 \
        --log-error="$STATE/log/mariadbd.log" --innodb-buffer-pool-size=128M --innodb-lock-wait-timeout=900 \
        </dev/null >/dev/null 2>&1 &
    wait_for 60 "MariaDB" db -e 'SELECT 1'
    record mariadbd "$(cat "$STATE/run/mariadbd.pid")"
else
    log "MariaDB already answers on $SOCK"
fi
db <<'EOF'
CREATE DATABASE IF NOT EXISTS slurm_acct_db;
CREATE USER IF NOT EXISTS 'slurm'@'localhost' IDENTIFIED BY 'slurm';
GRANT ALL ON slurm_acct_db.* TO 'slurm'@'localhost';
FLUSH PRIVILEGES;
EOF

# --- slurmdbd, then the cluster, account and association ------------------------------------
if ! sacctmgr -n show cluster >/dev/null 2>&1; then
    rm -f "$STATE/run/slurmdbd.pid"
    slurmdbd || die "slurmdbd did not start"
    wait_for 30 "slurmdbd's pid file" test -s "$STATE/run/slurmdbd.pid"
    record slurmdbd "$(cat "$STATE/run/slurmdbd.pid")"
    wait_for 60 "slurmdbd to answer" sacctmgr -n show cluster
else
    log "slurmdbd already answers"
fi
sacctmgr -n show cluster format=cluster | grep -qw "$CLUSTER" \
    || sacctmgr -i add cluster "$CLUSTER" >/dev/null
sacctmgr -n show account format=account | grep -qw "$ACCOUNT" \
    || sacctmgr -i add account "$ACCOUNT" Cluster="$CLUSTER" Description="airpath CI" \
        Organization=airpath >/dev/null
sacctmgr -n show assoc where user=root account="$ACCOUNT" format=user | grep -qw root \
    || sacctmgr -i add user root Account="$ACCOUNT" DefaultAccount="$ACCOUNT" >/dev/null

# --- slurmctld, slurmd ----------------------------------------------------------------------
if ! scontrol ping 2>/dev/null | grep -q "is UP"; then
    rm -f "$STATE/run/slurmctld.pid"
    slurmctld || die "slurmctld did not start"
    wait_for 30 "slurmctld's pid file" test -s "$STATE/run/slurmctld.pid"
    record slurmctld "$(cat "$STATE/run/slurmctld.pid")"
    wait_for "$(remaining)" "slurmctld to answer" sh -c 'scontrol ping | grep -q "is UP"'
else
    log "slurmctld already answers"
fi
if [ ! -s "$STATE/run/slurmd.pid" ] || ! kill -0 "$(cat "$STATE/run/slurmd.pid")" 2>/dev/null; then
    rm -f "$STATE/run/slurmd.pid"
    slurmd || die "slurmd did not start"
    wait_for 30 "slurmd's pid file" test -s "$STATE/run/slurmd.pid"
    record slurmd "$(cat "$STATE/run/slurmd.pid")"
fi
# A node that was down (an earlier run killed) comes back with ReturnToService=2; make sure.
scontrol update nodename="$HOST" state=resume >/dev/null 2>&1 || true
wait_for "$(remaining)" "the node to be idle in sinfo" node_idle
log "up: partition $PARTITION, account $ACCOUNT, node $HOST with $CPUS CPUs and $REAL_MB MB"
sinfo
