#!/bin/sh
# Regenerates docs/ur5-slice.png, the picture in the README: builds the release binary, runs
# the built-in example (the UR5 map, written to wsmap-out/ur5.mcap) and draws its
# shoulder-lift / elbow slice with `wsmap plot`. The slice is a grid, so the picture is the same
# on every machine. Honours CARGO_TARGET_DIR.
set -eu
cd "$(dirname "$0")/.."
cargo build --release -p wsmap-cli
wsmap="${CARGO_TARGET_DIR:-target}/release/wsmap"
"$wsmap" run --quiet >/dev/null
"$wsmap" plot wsmap-out/ur5.mcap --topic /wsmap/map/slice/0 -o docs/ur5-slice.png
