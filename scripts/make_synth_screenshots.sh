#!/bin/sh
# Pictures of synthetic scenes for the README and issue notes: a UAV scene and an MBES
# scene (50 blocks each), top and oblique views, coloured by instance.
# Usage: scripts/make_synth_screenshots.sh   (from the repository root; builds blockscan)
set -eu
cargo build --quiet
B=${CARGO_TARGET_DIR:-target}/debug/blockscan
T=$(mktemp -d)
$B synth --sensor uav --blocks 50 --seed 2 --out "$T/uav" >/dev/null
# A submerged section (toe 11 m, crest 6 m below the water) surveyed by a ship only.
$B synth --sensor mbes --blocks 50 --seed 3 --toe-z -7 --crest-z -2 --water-level 4 --out "$T/mbes" >/dev/null
for s in uav mbes; do
  for v in top oblique; do
    $B render "$T/$s/scene.ply" --color instance --view $v --out "screenshots/synth_${s}_${v}.png"
  done
done
rm -rf "$T"
