#!/usr/bin/env bash
# A one-node SLURM cluster on this machine, for tests and trying hydra/launcher=slurm:
#
#   scripts/slurm-local.sh up       # munge key, slurm.conf for this host, munged + slurmctld + slurmd
#   scripts/slurm-local.sh status   # the node's state (sinfo)
#   scripts/slurm-local.sh down     # stop the daemons this script started
#
# Root only (the daemons run as root; munged as the munge user). Needs Debian's slurm-wlm
# (slurmctld, slurmd, slurm-client) and munge packages: apt-get install slurmctld slurmd
# slurm-client munge. Everything but the munge key lives in $PFCOMPARE_SLURM_DIR (default
# /tmp/pfcompare-slurm); clients find the cluster through SLURM_CONF, which `up` prints:
#
#   export SLURM_CONF=/tmp/pfcompare-slurm/slurm.conf
#
# Exit codes: 0 done; 2 bad usage; 3 not root or packages missing (one line saying which).
set -euo pipefail

STATE="${PFCOMPARE_SLURM_DIR:-/tmp/pfcompare-slurm}"
CONF="$STATE/slurm.conf"
MUNGE_KEY=/etc/munge/munge.key
MUNGE_RUN=/run/munge

die() { echo "slurm-local: $2" >&2; exit "$1"; }

check() {
    [ "$(id -u)" = 0 ] || die 3 "needs root (the SLURM daemons run as root)"
    local missing=()
    for b in munged slurmctld slurmd sbatch sinfo; do
        command -v "$b" >/dev/null 2>&1 || missing+=("$b")
    done
    [ ${#missing[@]} = 0 ] || die 3 "missing ${missing[*]} (apt-get install slurmctld slurmd slurm-client munge)"
}

alive() { [ -s "$1" ] && kill -0 "$(cat "$1")" 2>/dev/null; }

write_conf() {
    local host cpus mem
    host="$(hostname -s)"
    cpus="$(nproc)"
    mem="$(awk '/^MemTotal:/ {printf "%d", $2 / 1024 * 0.9}' /proc/meminfo)"
    mkdir -p "$STATE/ctld" "$STATE/spool" "$STATE/log"
    cat > "$CONF" <<EOF
# Written by scripts/slurm-local.sh for $host: one node, no accounting, no cgroups.
ClusterName=pfcompare
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
SlurmctldPort=16817
SlurmdPort=16818
StateSaveLocation=$STATE/ctld
SlurmdSpoolDir=$STATE/spool
SlurmctldPidFile=$STATE/slurmctld.pid
SlurmdPidFile=$STATE/slurmd.pid
SlurmctldLogFile=$STATE/log/slurmctld.log
SlurmdLogFile=$STATE/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
MpiDefault=none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU_Memory
ReturnToService=2
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
MaxArraySize=20001
MaxJobCount=50000
MinJobAge=300
DefMemPerCPU=1024
KillWait=5
InactiveLimit=0
NodeName=$host CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=local Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
}

start_munge() {
    if [ ! -s "$MUNGE_KEY" ]; then
        mkdir -p "$(dirname "$MUNGE_KEY")"
        dd if=/dev/urandom of="$MUNGE_KEY" bs=1024 count=1 status=none
        echo "$MUNGE_KEY" > "$STATE/munge.key.created"
    fi
    chown munge:munge "$MUNGE_KEY" && chmod 0400 "$MUNGE_KEY"
    mkdir -p "$MUNGE_RUN" /var/lib/munge /var/log/munge
    chown munge:munge "$MUNGE_RUN" /var/lib/munge /var/log/munge
    if alive "$MUNGE_RUN/munged.pid"; then
        return 0  # a munged already runs (ours or the system's): use it
    fi
    runuser -u munge -- munged
    cat "$MUNGE_RUN/munged.pid" > "$STATE/munged.pid"
}

up() {
    check
    mkdir -p "$STATE"
    if alive "$STATE/slurmctld.pid" && alive "$STATE/slurmd.pid"; then
        echo "slurm-local: already up"
    else
        write_conf
        start_munge
        alive "$STATE/slurmctld.pid" || slurmctld -f "$CONF"
        alive "$STATE/slurmd.pid" || slurmd -f "$CONF"
    fi
    local i state=""
    for i in $(seq 1 60); do
        state="$(SLURM_CONF="$CONF" sinfo -h -o '%t' 2>/dev/null | head -n1 || true)"
        case "$state" in idle|mix|alloc) break ;; esac
        sleep 0.5
    done
    case "$state" in
        idle|mix|alloc) ;;
        *) die 1 "the node did not come up (state '${state:-none}'); see $STATE/log/" ;;
    esac
    echo "slurm-local: up (node $(hostname -s), $(nproc) CPUs, partition local)"
    echo "export SLURM_CONF=$CONF"
}

stop_pid() {  # the daemon whose pid file is $1, if it runs
    if alive "$1"; then
        local pid
        pid="$(cat "$1")"
        kill "$pid"
        for _ in $(seq 1 40); do kill -0 "$pid" 2>/dev/null || break; sleep 0.25; done
    fi
    rm -f "$1"
}

down() {
    check
    stop_pid "$STATE/slurmd.pid"
    stop_pid "$STATE/slurmctld.pid"
    if [ -s "$STATE/munged.pid" ]; then  # only the munged this script started
        stop_pid "$STATE/munged.pid"
    fi
    echo "slurm-local: down"
}

status() {
    check
    SLURM_CONF="$CONF" sinfo
}

case "${1:-}" in
    up) up ;;
    down) down ;;
    status) status ;;
    *) die 2 "usage: $0 up|down|status" ;;
esac
