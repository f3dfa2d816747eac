#!/usr/bin/env bash
# A real single-node Slurm cluster on this machine, for the cluster tests and benchmarks:
#
#   scripts/slurm-local.sh install   installs Debian's slurmctld, slurmd, slurm-client, munge
#   scripts/slurm-local.sh start     installs if needed, starts munged, slurmctld and slurmd
#   scripts/slurm-local.sh stop      stops them by their pid files
#   scripts/slurm-local.sh env       prints `export SLURM_CONF=...` for a running cluster
#
# Everything lives under one state folder, $VOBENCH_SLURM_DIR (default /tmp/vobench-slurm):
# the munge key, socket, pid and log files, slurm.conf, spool and state. Nothing is written to
# /etc. Needs root (the daemons run as root, without systemd). Exit codes: 0 ok, 1 failure,
# 2 usage, 3 this machine cannot run it (not root, or no apt-get to install it).
set -euo pipefail

STATE="${VOBENCH_SLURM_DIR:-/tmp/vobench-slurm}"
PACKAGES=(slurmctld slurmd slurm-client munge)

die() { echo "slurm-local: $*" >&2; exit 1; }
cannot() { echo "slurm-local: $*" >&2; exit 3; }

installed() {
    for p in "${PACKAGES[@]}"; do
        dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || return 1
    done
}

install() {
    if installed; then return 0; fi
    [ "$(id -u)" -eq 0 ] || cannot "not root: cannot install ${PACKAGES[*]}"
    command -v apt-get >/dev/null 2>&1 || cannot "no apt-get: cannot install ${PACKAGES[*]}"
    echo "slurm-local: installing ${PACKAGES[*]}"
    # The package scripts do not start the services here (no systemd); we start them below.
    if ! DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends "${PACKAGES[@]}" >"$STATE.apt.log" 2>&1; then
        apt-get update >>"$STATE.apt.log" 2>&1 || true
        DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends "${PACKAGES[@]}" >>"$STATE.apt.log" 2>&1 \
            || die "apt-get install failed (log: $STATE.apt.log)"
    fi
}

alive() { [ -f "$1" ] && kill -0 "$(cat "$1")" 2>/dev/null; }

wait_for() { # wait_for SECONDS DESCRIPTION COMMAND...
    local limit=$1 what=$2; shift 2
    local deadline=$(( $(date +%s) + limit ))
    until "$@" >/dev/null 2>&1; do
        [ "$(date +%s)" -lt "$deadline" ] || die "timed out after ${limit} s waiting for $what"
        sleep 0.2
    done
}

write_conf() {
    local host node mem
    host=$(hostname -s)
    # The node as slurmd sees it, with RealMemory lowered by 10 % so that the daemon's own
    # measurement never falls below the configured value (the node would be drained).
    node=$(slurmd -C | head -n1)
    mem=$(sed -n 's/.*RealMemory=\([0-9]*\).*/\1/p' <<<"$node")
    [ -n "$mem" ] || die "cannot read RealMemory from 'slurmd -C': $node"
    node=$(sed "s/RealMemory=[0-9]*/RealMemory=$(( mem * 9 / 10 ))/" <<<"$node")
    cat >"$STATE/slurm.conf" <<EOF
# Written by scripts/slurm-local.sh: a one-node test cluster.
ClusterName=vobench-local
SlurmctldHost=${host}(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
# cred_expire=10: a requeued job may start again after about 11 s instead of about 120 s.
AuthInfo=socket=$STATE/munge/munge.socket.2,cred_expire=10
StateSaveLocation=$STATE/ctld
SlurmdSpoolDir=$STATE/spool
SlurmctldPidFile=$STATE/slurmctld.pid
SlurmdPidFile=$STATE/slurmd.pid
SlurmctldLogFile=$STATE/slurmctld.log
SlurmdLogFile=$STATE/slurmd.log
SlurmctldDebug=info
SlurmdDebug=info
# No cgroups here (no systemd).
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
MpiDefault=none
ReturnToService=2
JobRequeue=1
SchedulerType=sched/backfill
# Pending jobs start within about 1 s: the main and backfill loops every second, and batch
# jobs scheduled at once rather than up to 3 s later (batch_sched_delay).
SchedulerParameters=sched_interval=1,bf_interval=1,batch_sched_delay=0
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
$node NodeAddr=127.0.0.1 State=UNKNOWN
PartitionName=debug Nodes=$(sed 's/^NodeName=\([^ ]*\).*/\1/' <<<"$node") Default=YES MaxTime=INFINITE State=UP
EOF
}

start() {
    install
    [ "$(id -u)" -eq 0 ] || cannot "not root: the daemons must run as root"
    mkdir -p "$STATE/munge" "$STATE/ctld" "$STATE/spool"
    # munged refuses a socket folder other users cannot enter ("Socket is inaccessible" with 700).
    chmod 755 "$STATE" "$STATE/munge"
    if ! alive "$STATE/munge/munged.pid"; then
        [ -f "$STATE/munge/munge.key" ] || mungekey --create --keyfile="$STATE/munge/munge.key" >/dev/null
        chmod 600 "$STATE/munge/munge.key"
        munged --force --socket="$STATE/munge/munge.socket.2" --key-file="$STATE/munge/munge.key" \
            --pid-file="$STATE/munge/munged.pid" --log-file="$STATE/munge/munged.log" \
            --seed-file="$STATE/munge/munged.seed"
        wait_for 10 munged test -S "$STATE/munge/munge.socket.2"
    fi
    write_conf
    export SLURM_CONF="$STATE/slurm.conf"
    if ! alive "$STATE/slurmctld.pid"; then
        slurmctld -f "$SLURM_CONF" || die "slurmctld did not start (log: $STATE/slurmctld.log)"
        wait_for 20 slurmctld scontrol ping
    fi
    if ! alive "$STATE/slurmd.pid"; then
        slurmd -f "$SLURM_CONF" -N "$(sed -n 's/^NodeName=\([^ ]*\).*/\1/p' "$SLURM_CONF")" \
            || die "slurmd did not start (log: $STATE/slurmd.log)"
    fi
    # The node answers once it is idle; a node left down by an earlier run is resumed.
    node=$(sed -n 's/^NodeName=\([^ ]*\).*/\1/p' "$SLURM_CONF")
    scontrol update NodeName="$node" State=RESUME >/dev/null 2>&1 || true
    wait_for 30 "node $node to be idle" sh -c "sinfo -h -n '$node' -o %t | grep -qx 'idle\\|mix\\|alloc'"
    echo "export SLURM_CONF=$SLURM_CONF"
}

stop_one() { # stop_one PIDFILE NAME
    local pidfile=$1 name=$2
    if alive "$pidfile"; then
        local pid; pid=$(cat "$pidfile")
        kill "$pid" 2>/dev/null || true
        for _ in $(seq 1 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
        if kill -0 "$pid" 2>/dev/null; then kill -9 "$pid" 2>/dev/null || true; fi
        echo "slurm-local: stopped $name ($pid)"
    fi
    rm -f "$pidfile"
}

stop() {
    # A killed slurmd may still show as idle in sinfo for a while: the pid is what counts.
    stop_one "$STATE/slurmd.pid" slurmd
    stop_one "$STATE/slurmctld.pid" slurmctld
    stop_one "$STATE/munge/munged.pid" munged
}

case "${1:-}" in
    install) install ;;
    start) start ;;
    stop) stop ;;
    env) [ -f "$STATE/slurm.conf" ] || die "no cluster under $STATE (start it first)"; echo "export SLURM_CONF=$STATE/slurm.conf" ;;
    *) echo "usage: $0 install|start|stop|env" >&2; exit 2 ;;
esac
