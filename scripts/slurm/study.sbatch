#!/bin/bash
#SBATCH --job-name=coincide-study
#SBATCH --output=coincide-study-%A_%a.log
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
#SBATCH --time=01:00:00
#
# One shard of a coincide study per task of a Slurm job array: task I of N runs
# its share of the study's run indices and writes OUT_DIR/shard-I/*.jsonl; once
# every task is done, `coincide study merge` puts the shards back together into
# the same outputs (and summary) as the unsharded run.
#
# Usage:
#   sbatch --array=0-3 [--output=OUT_DIR/logs/%A_%a.log] scripts/slurm/study.sbatch \
#       OUT_DIR -- study repeatability --sensor ideal --runs 40 --seed 7
#   # when the array is done:
#   coincide study merge OUT_DIR/shard-* --out MERGED_DIR
#
# Each task runs
#   $COINCIDE <study args> --shard slurm --out OUT_DIR/shard-$SLURM_ARRAY_TASK_ID --quiet
# (--shard slurm takes the shard index and count from SLURM_ARRAY_TASK_ID,
# SLURM_ARRAY_TASK_MIN and SLURM_ARRAY_TASK_COUNT, so any --array range works,
# e.g. --array=1-8; the array must have no gaps or step).
#
# Arguments, or the environment variables used where an argument is left out:
#   OUT_DIR          first argument, else $COINCIDE_STUDY_OUT. A relative path is
#                    relative to the directory sbatch was run in. It must be on a
#                    file system every compute node shares.
#   study args       everything after `--`, else $COINCIDE_STUDY_ARGS (split on
#                    white space), e.g. "study repeatability --sensor ideal --runs 40".
#                    Must not contain --shard, --out or --quiet: this script adds them.
#   COINCIDE         the coincide binary (default: `coincide` on PATH); give an
#                    absolute path on a shared file system.
#
# The #SBATCH lines above are defaults: options given to sbatch override them.
# The default log goes to coincide-study-<job>_<task>.log in the submit directory;
# --output=OUT_DIR/logs/%A_%a.log puts it under the output directory instead
# (create OUT_DIR/logs first: Slurm does not create the log's directory).
set -euo pipefail

me="coincide-study"

out=""
if [ "$#" -gt 0 ] && [ "$1" != "--" ]; then
    out=$1
    shift
fi
out=${out:-${COINCIDE_STUDY_OUT:-}}
if [ "$#" -gt 0 ] && [ "$1" = "--" ]; then
    shift
fi
if [ "$#" -gt 0 ]; then
    args=("$@")
else
    read -r -a args <<<"${COINCIDE_STUDY_ARGS:-}"
fi

if [ -z "$out" ]; then
    echo "$me: no output directory: give OUT_DIR as the first argument (or set COINCIDE_STUDY_OUT)" >&2
    exit 2
fi
if [ "${#args[@]}" -eq 0 ]; then
    echo "$me: no study arguments: give them after -- (or set COINCIDE_STUDY_ARGS)" >&2
    exit 2
fi
if [ -z "${SLURM_ARRAY_TASK_ID:-}" ]; then
    echo "$me: SLURM_ARRAY_TASK_ID is not set: submit this as an array job (sbatch --array=0-3 ...)" >&2
    exit 2
fi

coincide=${COINCIDE:-coincide}
if ! command -v "$coincide" >/dev/null 2>&1; then
    echo "$me: coincide binary not found: $coincide (set COINCIDE to its absolute path)" >&2
    exit 2
fi

shard_dir="$out/shard-$SLURM_ARRAY_TASK_ID"
mkdir -p "$shard_dir"
echo "$me: job ${SLURM_ARRAY_JOB_ID:-?} task $SLURM_ARRAY_TASK_ID (of ${SLURM_ARRAY_TASK_COUNT:-?}) on $(hostname -s): $coincide ${args[*]} --shard slurm --out $shard_dir --quiet"
start=$(date +%s)
rc=0
"$coincide" "${args[@]}" --shard slurm --out "$shard_dir" --quiet || rc=$?
echo "$me: task $SLURM_ARRAY_TASK_ID exited $rc after $(($(date +%s) - start)) s"
exit "$rc"
