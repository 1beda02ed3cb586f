#!/usr/bin/env bash
# End-to-end test of the Slurm study scripts on a throwaway single-node cluster:
#
#   1. installs munge and Slurm (slurmctld, slurmd, slurm-client) from Debian's
#      packages where they are missing (needs root; apt-get update runs once);
#   2. starts a private munged, slurmctld and slurmd on this machine, everything
#      (keys, config, state, spool, logs, pid files, sockets) under a new
#      /tmp/coincide-slurm.XXXXXX, on free ports (none of the system's Slurm or
#      munge files are read or written), and waits for the node to be idle;
#   3. submits scripts/slurm/study.sbatch as a 4-task array job (one shard per
#      task), waits for it, merges the shards with `coincide study merge` and
#      checks the merged result equals the unsharded run: repeatability.csv (and
#      the PNG plots) byte for byte, the summaries (stdout of --format json, and
#      repeatability.json) equal once every "wall_time_s" key is dropped;
#   4. stops every daemon and job process it started (on success, failure or
#      interrupt) and removes the temporary directory (kept on failure).
#
# Every wait is bounded. Run as root:  make test-slurm  (builds the binary first)
# or  bash scripts/slurm/test-slurm.sh  with an already built target/debug/coincide.
#
# Environment:
#   COINCIDE                  coincide binary (default: target/debug/coincide)
#   COINCIDE_SLURM_SMOKE=1    test only the cluster and study.sbatch, with a stand-in
#                             for coincide that records its arguments (no binary needed)
#   COINCIDE_SLURM_TASKS      array tasks, i.e. shards (default 4)
#   COINCIDE_SLURM_STUDY      the study's arguments
#                             (default "study repeatability --sensor ideal --runs 40 --seed 7")
#   COINCIDE_SLURM_TIMEOUT    seconds to wait for the array job (default 900)
#   COINCIDE_SLURM_KEEP=1     keep the temporary directory even on success
set -euo pipefail

here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
repo=$(cd "$here/../.." && pwd)
sbatch_script="$here/study.sbatch"

smoke=${COINCIDE_SLURM_SMOKE:-0}
tasks=${COINCIDE_SLURM_TASKS:-4}
study=${COINCIDE_SLURM_STUDY:-study repeatability --sensor ideal --runs 40 --seed 7}
job_timeout=${COINCIDE_SLURM_TIMEOUT:-900}
keep=${COINCIDE_SLURM_KEEP:-0}
up_timeout=60

say() { echo "slurm test: $*"; }
fail() {
    echo "slurm test: FAILED: $*" >&2
    exit 1
}

[ "$(id -u)" -eq 0 ] || fail "must run as root (it installs packages and runs slurmd, which must be root)"

# ---------------------------------------------------------------- 1. packages
packages=(munge slurmctld slurmd slurm-client)
missing=()
for p in "${packages[@]}"; do
    if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
        missing+=("$p")
    fi
done
if [ "${#missing[@]}" -gt 0 ]; then
    say "installing Debian packages: ${missing[*]}"
    export DEBIAN_FRONTEND=noninteractive
    # The packages' maintainer scripts would start the system munge/slurm
    # services; this test runs its own, so forbid service starts while
    # installing (unless the machine already has a policy, as Docker images do).
    policy=/usr/sbin/policy-rc.d
    added_policy=0
    if [ ! -e "$policy" ]; then
        printf '#!/bin/sh\nexit 101\n' >"$policy"
        chmod 755 "$policy"
        added_policy=1
    fi
    install_rc=0
    {
        timeout 300 apt-get -o DPkg::Lock::Timeout=120 update -qq &&
            timeout 900 apt-get -o DPkg::Lock::Timeout=120 install -y -qq --no-install-recommends "${missing[@]}"
    } >/tmp/coincide-slurm-apt.log 2>&1 || install_rc=$?
    [ "$added_policy" -eq 0 ] || rm -f "$policy"
    if [ "$install_rc" -ne 0 ]; then
        tail -n 30 /tmp/coincide-slurm-apt.log >&2
        fail "apt-get failed (exit $install_rc); full log: /tmp/coincide-slurm-apt.log"
    fi
    rm -f /tmp/coincide-slurm-apt.log
    say "installed ${missing[*]}"
fi
for cmd in munged slurmctld slurmd sbatch sinfo squeue scontrol scancel; do
    command -v "$cmd" >/dev/null 2>&1 || fail "$cmd not found after installing ${packages[*]}"
done

# ---------------------------------------------------------------- the binary
if [ "$smoke" = 1 ]; then
    coincide=""
else
    coincide=${COINCIDE:-$repo/target/debug/coincide}
    if [[ "$coincide" != */* ]]; then
        coincide=$(command -v "$coincide") || fail "COINCIDE=${COINCIDE} not found on PATH"
    fi
    [ -x "$coincide" ] || fail "no coincide binary at $coincide (build it: cargo build --bin coincide, or run make test-slurm)"
    coincide=$(cd "$(dirname "$coincide")" && pwd)/$(basename "$coincide")
    "$coincide" study merge --help >/dev/null 2>&1 ||
        fail "$coincide has no working 'study merge' (rebuild it)"
fi
if [ -x /usr/bin/python3 ]; then python=/usr/bin/python3; else python=$(command -v python3) || fail "python3 not found"; fi

# ---------------------------------------------------------------- 2. cluster
# The processes this test started, but for its own session (this script and
# its commands): those that carry the marker in their environment, and the
# Slurm and munge daemons whose working directory or open files are in $tmp
# (slurmstepd overwrites its environment with its process title).
marked_pids() {
    local d pid sid f ours
    for d in /proc/[0-9]*; do
        pid=${d#/proc/}
        [ "$pid" != "$$" ] || continue
        ours=0
        if grep -qzxF "COINCIDE_SLURM_TEST_ID=$tmp" "$d/environ" 2>/dev/null; then
            ours=1
        else
            case $(cat "$d/comm" 2>/dev/null) in
            slurmstepd | slurmd | slurmctld | munged)
                for f in "$d/cwd" "$d"/fd/*; do
                    case $(readlink "$f" 2>/dev/null) in
                    "$tmp"/*) ours=1 && break ;;
                    esac
                done
                ;;
            esac
        fi
        [ "$ours" = 1 ] || continue
        sid=$(awk '{print $6}' "$d/stat" 2>/dev/null) || continue
        [ "$sid" != "$my_sid" ] || continue
        echo "$pid"
    done
}

# Sends SIGTERM to the pids, then SIGKILL to those alive after $2 seconds.
stop_pids() {
    local pids=$1 secs=$2 pid alive i
    [ -n "$pids" ] || return 0
    # shellcheck disable=SC2086
    kill -TERM $pids 2>/dev/null || true
    for ((i = 0; i < secs * 10; i++)); do
        alive=""
        for pid in $pids; do
            if kill -0 "$pid" 2>/dev/null && ! grep -q '^State:.*Z' "/proc/$pid/status" 2>/dev/null; then
                alive="$alive $pid"
            fi
        done
        [ -n "$alive" ] || return 0
        sleep 0.1
    done
    # shellcheck disable=SC2086
    kill -KILL $alive 2>/dev/null || true
    sleep 0.5
}

pid_of() { cat "$1" 2>/dev/null || true; }

show_logs() {
    local f
    for f in "$tmp"/log/*.log "$tmp"/jobs/logs/*.log; do
        [ -s "$f" ] || continue
        echo "----- ${f#"$tmp"/} (last 25 lines)" >&2
        tr '\r' '\n' <"$f" | tail -n 25 >&2
    done
}

cleanup() {
    local rc=$? left
    set +e
    trap - EXIT INT TERM
    if [ "$rc" -ne 0 ]; then show_logs; fi
    # Cancel whatever is still queued or running, then stop the daemons.
    if [ -s "$tmp/run/slurmctld.pid" ]; then
        timeout 15 scancel --quiet --user=root >/dev/null 2>&1
        local until=$(($(date +%s) + 15))
        while [ "$(date +%s)" -lt "$until" ] && [ -n "$(timeout 5 squeue -h -o %i 2>/dev/null)" ]; do
            sleep 0.2
        done
    fi
    stop_pids "$(pid_of "$tmp/run/slurmd.pid")" 10
    stop_pids "$(pid_of "$tmp/run/slurmctld.pid")" 10
    stop_pids "$(pid_of "$tmp/run/munged.pid")" 10
    # Anything else this test started (job steps, slurmstepd, a daemon whose pid file is gone).
    stop_pids "$(marked_pids | tr '\n' ' ')" 5
    left=$(marked_pids | tr '\n' ' ')
    if [ -n "$left" ]; then
        echo "slurm test: FAILED: processes left behind: $left" >&2
        # shellcheck disable=SC2086
        ps -o pid,ppid,cmd -p "$(echo $left | tr ' ' ',')" >&2 2>/dev/null
        rc=1
    fi
    if [ "$rc" -eq 0 ] && [ "$keep" != 1 ]; then
        rm -rf "$tmp"
        say "stopped the cluster"
    else
        say "stopped the cluster; files kept in $tmp"
    fi
    exit "$rc"
}
my_sid=$(awk '{print $6}' /proc/$$/stat)
tmp=$(mktemp -d /tmp/coincide-slurm.XXXXXX)
trap cleanup EXIT
trap 'echo "slurm test: interrupted" >&2; exit 130' INT
trap 'echo "slurm test: terminated" >&2; exit 143' TERM
chmod 755 "$tmp" # munged wants its socket's directory and those above it searchable by all
# Every process this test starts inherits this marker, so cleanup can find
# whatever is left (daemons, slurmstepd, job steps) by its environment.
export COINCIDE_SLURM_TEST_ID="$tmp"

# Drop Slurm variables inherited from an enclosing job or shell (they would
# steer sbatch/squeue); SLURM_CONF points every client at the test's cluster.
while IFS= read -r v; do unset "$v"; done < <(compgen -e | grep '^SLURM_' || true)
export SLURM_CONF="$tmp/etc/slurm.conf"

mkdir -p "$tmp"/{etc,munge,log,run,state,spool,jobs}
chmod 755 "$tmp/run"
chmod 700 "$tmp/munge"

# Two free TCP ports in a row, from 16817 up (a real Slurm uses 6817/6818).
port_busy() { timeout 1 bash -c "exec 3<>/dev/tcp/127.0.0.1/$1" 2>/dev/null; }
port=${COINCIDE_SLURM_PORT:-16817}
while port_busy "$port" || port_busy "$((port + 1))"; do
    port=$((port + 2))
    [ "$port" -lt 17817 ] || fail "no free ports for slurmctld/slurmd between 16817 and 17817"
done

# munge: a private key, socket and daemon.
say "starting munged and Slurm under $tmp"
key="$tmp/munge/munge.key"
if command -v mungekey >/dev/null 2>&1; then
    mungekey --create --keyfile="$key" >/dev/null 2>&1 || true
fi
[ -s "$key" ] || dd if=/dev/urandom of="$key" bs=1024 count=1 status=none
chmod 400 "$key"
socket="$tmp/run/munge.socket"
munged --key-file="$key" --socket="$socket" --pid-file="$tmp/run/munged.pid" \
    --log-file="$tmp/log/munged.log" --seed-file="$tmp/munge/munged.seed" \
    </dev/null >>"$tmp/log/munged.log" 2>&1 || fail "munged did not start"
for _ in $(seq 1 50); do
    [ -S "$socket" ] && break
    sleep 0.1
done
[ -S "$socket" ] || fail "munged socket $socket did not appear"
echo test | timeout 10 munge --socket="$socket" | timeout 10 unmunge --socket="$socket" >/dev/null ||
    fail "munge/unmunge round trip through $socket failed"

# slurm.conf for one node, this machine.
host=$(hostname -s)
node_line=$(slurmd -C 2>/dev/null | grep '^NodeName=' | head -n 1) ||
    fail "slurmd -C printed no NodeName line"
node_name=${node_line%% *}
node_name=${node_name#NodeName=}
cat >"$SLURM_CONF" <<EOF
# Written by scripts/slurm/test-slurm.sh: a throwaway single-node cluster.
ClusterName=coincide-test
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=$port
SlurmdPort=$((port + 1))
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$socket
CredType=cred/munge
MpiDefault=none
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
SwitchType=switch/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
MinJobAge=300
KillWait=5
InactiveLimit=0
Waittime=0
SlurmdTimeout=60
StateSaveLocation=$tmp/state
SlurmdSpoolDir=$tmp/spool/%n
SlurmctldPidFile=$tmp/run/slurmctld.pid
SlurmdPidFile=$tmp/run/slurmd.pid
SlurmctldLogFile=$tmp/log/slurmctld.log
SlurmdLogFile=$tmp/log/slurmd.log
SlurmctldDebug=info
SlurmdDebug=info
$node_line NodeAddr=127.0.0.1 State=UNKNOWN
PartitionName=test Nodes=$node_name Default=YES MaxTime=INFINITE State=UP
EOF
mkdir -p "$tmp/spool/$node_name"

slurmctld -c -f "$SLURM_CONF" </dev/null >>"$tmp/log/slurmctld.stdout.log" 2>&1 ||
    fail "slurmctld did not start"
slurmd -f "$SLURM_CONF" </dev/null >>"$tmp/log/slurmd.stdout.log" 2>&1 ||
    fail "slurmd did not start"

state=""
for ((i = 0; i < up_timeout * 2; i++)); do
    state=$(timeout 10 sinfo -h -N -n "$node_name" -o %T 2>/dev/null || true)
    [ "$state" = idle ] && break
    sleep 0.5
done
[ "$state" = idle ] || fail "node $node_name not idle after ${up_timeout} s (sinfo says: '${state:-nothing}')"
say "node $node_name idle ($(sed 's/^NodeName=[^ ]* //; s/ Boards.*RealMemory=/, RealMemory=/' <<<"$node_line"))"

# ---------------------------------------------------------------- 3. the study
out="$tmp/jobs"
mkdir -p "$out/logs"
if [ "$smoke" = 1 ]; then
    # Stand-in for coincide: records its arguments and the task's Slurm variables.
    job_bin="$tmp/fake-coincide"
    cat >"$job_bin" <<'EOF'
#!/bin/bash
set -euo pipefail
args="$*"
out=""
while [ "$#" -gt 0 ]; do
    if [ "$1" = --out ]; then out=$2; shift; fi
    shift
done
[ -n "$out" ]
mkdir -p "$out"
echo "task=$SLURM_ARRAY_TASK_ID min=${SLURM_ARRAY_TASK_MIN:-} count=${SLURM_ARRAY_TASK_COUNT:-} args=$args" >"$out/task.txt"
EOF
    chmod +x "$job_bin"
else
    job_bin=$coincide
fi

read -r -a study_args <<<"$study"
t0=$(date +%s)
job=$(COINCIDE="$job_bin" timeout 30 sbatch --parsable --array="0-$((tasks - 1))" \
    --output="$out/logs/%A_%a.log" --chdir="$tmp" \
    "$sbatch_script" "$out" -- "${study_args[@]}") || fail "sbatch failed"
job=${job%%;*}
say "submitted array job $job: $tasks tasks of: coincide $study"

# Wait (bounded) until every task has finished; the controller keeps finished
# jobs for MinJobAge, so their states and exit codes stay visible without accounting.
terminal='^(COMPLETED|FAILED|CANCELLED|TIMEOUT|NODE_FAIL|OUT_OF_MEMORY|BOOT_FAIL|DEADLINE|PREEMPTED)$'
while :; do
    info=$(timeout 20 scontrol -o show job "$job" 2>/dev/null || true)
    states=$(grep -o 'JobState=[A-Z_]*' <<<"$info" | cut -d= -f2 || true)
    n_done=$(grep -cE "$terminal" <<<"$states" || true)
    if [ -n "$info" ] && [ "$n_done" -eq "$tasks" ] && [ "$(grep -c . <<<"$states")" -eq "$tasks" ]; then
        break
    fi
    if [ $(($(date +%s) - t0)) -ge "$job_timeout" ]; then
        fail "array job $job not finished after $job_timeout s (states: $(tr '\n' ' ' <<<"$states"))"
    fi
    sleep 1
done
n_ok=$(grep -c 'JobState=COMPLETED .*ExitCode=0:0' <<<"$info" || true)
if [ "$n_ok" -ne "$tasks" ]; then
    bad=$(grep -v 'JobState=COMPLETED .*ExitCode=0:0' <<<"$info" |
        grep -oE 'ArrayTaskId=[0-9]+|JobState=[A-Z_]+|ExitCode=[0-9:]+' | paste -sd ' ' - || true)
    fail "array job $job: $((tasks - n_ok)) of $tasks tasks did not complete with exit 0: $bad"
fi
say "array job $job: $tasks tasks completed in $(($(date +%s) - t0)) s"

if [ "$smoke" = 1 ]; then
    for ((i = 0; i < tasks; i++)); do
        f="$out/shard-$i/task.txt"
        [ -s "$f" ] || fail "task $i left no $f"
        want="task=$i min=0 count=$tasks args=$study --shard slurm --out $out/shard-$i --quiet"
        [ "$(cat "$f")" = "$want" ] || fail "task $i: got '$(cat "$f")', want '$want'"
    done
    say "smoke: all $tasks tasks ran study.sbatch with the right shard, arguments and Slurm variables"
    say "PASSED (smoke, $(($(date +%s) - t0)) s of jobs)"
    exit 0
fi

# Each task must have written exactly its own shard file.
for ((i = 0; i < tasks; i++)); do
    n=$(find "$out/shard-$i" -maxdepth 1 -name '*.jsonl' | wc -l)
    [ "$n" -eq 1 ] || fail "shard-$i holds $n .jsonl files, want 1: $(ls "$out/shard-$i" 2>&1 | tr '\n' ' ')"
done

merged="$tmp/merged"
unsharded="$tmp/unsharded"
mkdir -p "$merged" "$unsharded"
say "merging the $tasks shards"
timeout 600 "$coincide" study merge "$out"/shard-* --out "$merged" --format json \
    >"$merged/stdout.json" 2>"$tmp/log/merge.stderr.log" ||
    fail "coincide study merge failed"
say "running the same study unsharded"
timeout "$job_timeout" "$coincide" "${study_args[@]}" --out "$unsharded" --format json \
    >"$unsharded/stdout.json" 2>"$tmp/log/unsharded.stderr.log" ||
    fail "the unsharded study failed"

# Every output of the unsharded run must come out of the merge too: the data
# (CSV) and plots (PNG) byte for byte, the JSON summaries but for wall_time_s.
# (Its runs' file, *.jsonl, is the merge's input, not one of its outputs.)
[ -f "$unsharded/repeatability.csv" ] || fail "the unsharded run wrote no repeatability.csv in $unsharded"
exact=()
summaries=(stdout.json)
while IFS= read -r f; do
    case $f in
    stdout.json | *.jsonl) ;;
    *.json) summaries+=("$f") ;;
    *) exact+=("$f") ;;
    esac
done < <(find "$unsharded" -maxdepth 1 -type f -printf '%f\n' | sort)
for f in "${exact[@]}"; do
    [ -f "$merged/$f" ] || fail "the merge wrote no $f"
    cmp -s "$unsharded/$f" "$merged/$f" || fail "$f differs between the merged and the unsharded run ($(cmp "$unsharded/$f" "$merged/$f" 2>&1))"
done
for f in "${summaries[@]}"; do
    [ -f "$merged/$f" ] || fail "the merge wrote no $f"
    "$python" - "$unsharded/$f" "$merged/$f" <<'EOF' || fail "$f differs between the merged and the unsharded run (ignoring wall_time_s)"
import json
import sys


def strip(v):
    if isinstance(v, dict):
        return {k: strip(x) for k, x in v.items() if k != "wall_time_s"}
    if isinstance(v, list):
        return [strip(x) for x in v]
    return v


a, b = (strip(json.load(open(p))) for p in sys.argv[1:3])
if a != b:
    for k in sorted(set(a) | set(b)) if isinstance(a, dict) and isinstance(b, dict) else []:
        if a.get(k) != b.get(k):
            print(f"  key {k!r}: unsharded {a.get(k)!r:.200} merged {b.get(k)!r:.200}", file=sys.stderr)
    sys.exit(1)
EOF
done
say "merged == unsharded: ${exact[*]} byte for byte; ${summaries[*]} equal but for wall_time_s"
say "PASSED ($(($(date +%s) - t0)) s from submit to check)"
