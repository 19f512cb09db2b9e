#!/usr/bin/env bash
# Peak memory of the UR5 map job at 10^6 and 10^8 configurations (issue: flat within 10%).
# Usage: scripts/memory-flatness.sh [WSMAP_BINARY]   (default: target/release/wsmap)
# Prints the run summaries' peak memory (VmHWM) and the ratio. 10^8 took about 42 s on a 2-core AMD EPYC (AVX2), 2026-12-18.
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${1:-target/release/wsmap}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
peak() {
  sed -e "s|^mechanism = .*|mechanism = \"$PWD/data/robots/ur5.toml\"|" \
      -e "s|^count = .*|count = $1|" data/jobs/ur5.toml >"$tmp/job.toml"
  "$bin" run "$tmp/job.toml" -o "$tmp/out.mcap" --yes-large --quiet |
    awk '/peak memory/ { print $3 }'
}
small=$(peak 1000000)
large=$(peak 100000000)
echo "peak memory: 10^6 configurations ${small} MiB, 10^8 configurations ${large} MiB"
awk -v a="$small" -v b="$large" 'BEGIN { printf "ratio 10^8 / 10^6: %.3f\n", b / a }'
