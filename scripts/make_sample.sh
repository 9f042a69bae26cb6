#!/bin/sh
# Regenerates the bundled sample (assets/samples) with blockscan's own synth command.
set -eu
cargo build --quiet
B=${CARGO_TARGET_DIR:-target}/debug/blockscan
T=$(mktemp -d)
$B synth --catalog assets/blocks/catalog.toml --types TP4,TP8 --blocks 30 --toe-z -2.5 --crest-z 1.0 \
  --sensor both --seed 1 --split-sensors --name sample --origin 531250,3912480,0 --out "$T"
cp "$T/sample_uav.ply" "$T/sample_mbes.xyz" "$T/sample_truth.json" assets/samples/
sed 's#"catalog": "[^"]*"#"catalog": "../blocks/catalog.toml"#' "$T/sample_truth.json" > assets/samples/sample_truth.json
for v in top oblique; do
  $B render assets/samples/sample_uav.ply assets/samples/sample_mbes.xyz --color instance --view $v --out "screenshots/sample_${v}.png"
done
rm -rf "$T"
