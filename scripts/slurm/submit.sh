#!/usr/bin/env bash
# Submits a wsmap map job to Slurm as a job array of N shards and a merge job that runs after it
# (docs/cluster.md):
#
#   scripts/slurm/submit.sh [--wsmap PATH] [--cpus T] [--time LIMIT] [--partial] \
#       JOB.toml N OUT.mcap [-- SBATCH_OPTION…]
#
# Array task K (0 ≤ K < N) runs scripts/slurm/array.sbatch: `wsmap run JOB.toml --shard auto
# --threads T` into DIR/STEM.shard-K-of-N.mcap, for OUT.mcap = DIR/STEM.mcap. The merge job runs
# scripts/slurm/merge.sbatch, `wsmap merge` of those shards into OUT.mcap, once every task has
# succeeded (--dependency=afterok; it is cancelled if one fails). With --partial it runs after
# the array whatever the tasks' ends (afterany) and merges the shards there are with
# `wsmap merge --partial`: the time-limit case, where a task stopped by SIGTERM leaves a valid
# partial shard. Slurm's output goes to DIR/slurm/STEM-ARRAYID_K.out and DIR/slurm/STEM-merge-ID.out.
#
#   --wsmap PATH   the wsmap binary (default: $WSMAP, else `wsmap` on the nodes' PATH)
#   --cpus T       CPUs per array task, and wsmap's --threads (default 1)
#   --time LIMIT   the array tasks' time limit (sbatch --time; default: the partition's)
#   --partial      merge whatever the tasks left (see above)
#   -- OPTIONS     more sbatch options for both jobs (--partition, --account, --signal=B:TERM@60…)
#
# Paths are made absolute here; OUT's directory must be on a file system that every node sees.
# Prints `array_job=ID` and `merge_job=ID` on standard output. (Empty arrays are expanded as
# ${a[@]+"${a[@]}"}: bash before 4.4, still on some clusters, calls "${a[@]}" unbound under set -u.)
set -euo pipefail

here=$(cd -- "$(dirname -- "${BASH_SOURCE[0]}")" && pwd -P)
usage() {
  echo "usage: $0 [--wsmap PATH] [--cpus T] [--time LIMIT] [--partial] JOB.toml N OUT.mcap [-- SBATCH_OPTION…]" >&2
  exit 2
}

wsmap=${WSMAP:-wsmap}
cpus=1
time_limit=
partial=
args=()
while [ $# -gt 0 ]; do
  case $1 in
    --wsmap) [ $# -ge 2 ] || usage; wsmap=$2; shift 2 ;;
    --cpus) [ $# -ge 2 ] || usage; cpus=$2; shift 2 ;;
    --time) [ $# -ge 2 ] || usage; time_limit=$2; shift 2 ;;
    --partial) partial=1; shift ;;
    --) shift; break ;;
    -h | --help) usage ;;
    -*) echo "submit.sh: unknown option $1" >&2; usage ;;
    *) args+=("$1"); shift ;;
  esac
done
extra=("$@")
[ ${#args[@]} -eq 3 ] || usage
job=${args[0]} n=${args[1]} out=${args[2]}

case $n in '' | *[!0-9]* | 0*) echo "submit.sh: the shard count must be a positive number, not \`$n'" >&2; exit 2 ;; esac
case $cpus in '' | *[!0-9]* | 0*) echo "submit.sh: --cpus must be a positive number, not \`$cpus'" >&2; exit 2 ;; esac
[ -f "$job" ] || { echo "submit.sh: no job file $job" >&2; exit 2; }
case $out in *.mcap) ;; *) echo "submit.sh: the output must end in .mcap: $out" >&2; exit 2 ;; esac

abs() { case $1 in /*) echo "$1" ;; *) echo "$PWD/$1" ;; esac; }
job=$(abs "$job")
out=$(abs "$out")
# A bare name is looked up on the nodes' PATH; anything with a slash is made absolute.
case $wsmap in
  */*) wsmap=$(abs "$wsmap"); [ -x "$wsmap" ] || { echo "submit.sh: $wsmap is not executable" >&2; exit 2; } ;;
  *) command -v "$wsmap" >/dev/null || echo "submit.sh: warning: no $wsmap on this PATH; the nodes must have it" >&2 ;;
esac

dir=$(dirname -- "$out")
stem=$(basename -- "$out" .mcap)
mkdir -p -- "$dir/slurm"

opts=()
[ -n "$time_limit" ] && opts+=(--time="$time_limit")
# --parsable prints ID or ID;CLUSTER.
array_job=$(sbatch --parsable --job-name="wsmap-$stem" --array="0-$((n - 1))" \
  --cpus-per-task="$cpus" --output="$dir/slurm/$stem-%A_%a.out" ${opts[@]+"${opts[@]}"} ${extra[@]+"${extra[@]}"} \
  "$here/array.sbatch" "$wsmap" "$job" "$out")
array_job=${array_job%%;*}

if [ -n "$partial" ]; then
  dep=afterany merge_args=(--partial)
else
  dep=afterok merge_args=()
fi
merge_job=$(sbatch --parsable --job-name="wsmap-$stem-merge" --dependency="$dep:$array_job" \
  --kill-on-invalid-dep=yes --cpus-per-task=1 --output="$dir/slurm/$stem-merge-%j.out" \
  ${extra[@]+"${extra[@]}"} "$here/merge.sbatch" "$wsmap" "$out" "$n" ${merge_args[@]+"${merge_args[@]}"}) || {
  echo "submit.sh: the merge job was not submitted: cancelling the array $array_job" >&2
  scancel "$array_job" || true
  exit 1
}
merge_job=${merge_job%%;*}

echo "submit.sh: array job $array_job ($n shards of $job, $cpus CPUs each), merge job $merge_job ($dep) -> $out" >&2
echo "array_job=$array_job"
echo "merge_job=$merge_job"
