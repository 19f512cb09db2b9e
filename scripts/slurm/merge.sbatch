#!/usr/bin/env bash
#SBATCH --job-name=wsmap-merge
# Merges the shards that scripts/slurm/array.sbatch wrote into one file (docs/cluster.md):
#
#   sbatch --dependency=afterok:ARRAY_JOB_ID scripts/slurm/merge.sbatch WSMAP OUT.mcap N [--partial]
#
# Runs `wsmap merge DIR/STEM.shard-*-of-N.mcap -o OUT.mcap` (OUT = DIR/STEM.mcap) on the shard
# files that exist, in shard order; a missing one is named here, and `wsmap merge` refuses a
# missing or incomplete shard (exit 2) unless `--partial` is given, which merges what there is.
set -euo pipefail

if [ $# -lt 3 ] || [ $# -gt 4 ] || { [ $# -eq 4 ] && [ "$4" != --partial ]; }; then
  echo "usage: sbatch [--dependency=afterok:ID] $0 WSMAP OUT.mcap N [--partial]" >&2
  exit 2
fi
wsmap=$1 out=$2 n=$3
partial=()
[ $# -eq 4 ] && partial=(--partial)

dir=$(dirname -- "$out")
stem=$(basename -- "$out" .mcap)
shards=()
missing=0
for ((k = 0; k < n; k++)); do
  f=$dir/$stem.shard-$k-of-$n.mcap
  if [ -e "$f" ]; then
    shards+=("$f")
  else
    echo "wsmap-merge: shard $k of $n is missing: $f" >&2
    missing=$((missing + 1))
  fi
done
if [ ${#shards[@]} -eq 0 ]; then
  echo "wsmap-merge: none of the $n shards $dir/$stem.shard-K-of-$n.mcap exists" >&2
  exit 2
fi
echo "wsmap-merge: job ${SLURM_JOB_ID:-?}: $((n - missing)) of $n shards -> $out" >&2
# ${a[@]+…}: an empty array under set -u in bash before 4.4.
exec "$wsmap" merge "${shards[@]}" -o "$out" ${partial[@]+"${partial[@]}"}
