#!/usr/bin/env bash
#SBATCH --job-name=wsmap-shard
# One shard of a wsmap map job per task of a Slurm job array (docs/cluster.md):
#
#   sbatch --array=0-7 --cpus-per-task=4 scripts/slurm/array.sbatch WSMAP JOB.toml OUT.mcap
#
# WSMAP is the wsmap binary (a path, or `wsmap` to find it on the node's PATH). Task K of an
# N-task array runs `wsmap run JOB.toml --shard auto --threads $SLURM_CPUS_PER_TASK` (wsmap reads
# K and N from SLURM_ARRAY_TASK_ID and SLURM_ARRAY_TASK_COUNT) and writes the shard beside OUT:
# DIR/STEM.shard-K-of-N.mcap for OUT = DIR/STEM.mcap, the names `wsmap merge` takes
# (scripts/slurm/merge.sbatch). Give absolute paths: the task runs in the directory sbatch was
# called from, which must be reachable from the node. wsmap replaces this shell (exec), so a
# signal from Slurm (SIGTERM at the time limit, or `--signal=B:TERM@SECONDS` before it) reaches it
# directly: it writes the configurations evaluated so far, marked complete = false, and exits 143.
set -euo pipefail

if [ $# -ne 3 ]; then
  echo "usage: sbatch --array=0-(N-1) [--cpus-per-task=T] $0 WSMAP JOB.toml OUT.mcap" >&2
  exit 2
fi
wsmap=$1 job=$2 out=$3
: "${SLURM_ARRAY_TASK_ID:?is not set: submit this script as a job array, sbatch --array=0-(N-1)}"

# K and N as wsmap computes them (crates/cli/src/shard.rs), for the output name only.
min=${SLURM_ARRAY_TASK_MIN:-0}
step=${SLURM_ARRAY_TASK_STEP:-1}
count=${SLURM_ARRAY_TASK_COUNT:-$(((${SLURM_ARRAY_TASK_MAX:?} - min) / step + 1))}
k=$(((SLURM_ARRAY_TASK_ID - min) / step))
threads=${SLURM_CPUS_PER_TASK:-1}

dir=$(dirname -- "$out")
stem=$(basename -- "$out" .mcap)
shard=$dir/$stem.shard-$k-of-$count.mcap
mkdir -p -- "$dir"
echo "wsmap-shard: job ${SLURM_ARRAY_JOB_ID:-?} task $SLURM_ARRAY_TASK_ID: shard $k of $count of $job, $threads threads on $(hostname) -> $shard" >&2
exec "$wsmap" run "$job" --shard auto --threads "$threads" --quiet -o "$shard"
