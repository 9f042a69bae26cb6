#!/bin/bash
# Held-out evaluation sets for `detect` (seeds never used in training): scripts/make_eval_sets.sh OUT_DIR [SEED_BASE]
# Seeds are SEED_BASE + 1 … + 7 (default 9100: 9101–9107, the sets refinement was developed on; 9200 gives fresh ones).
set -euo pipefail
E=${1:?usage: make_eval_sets.sh OUT_DIR [SEED_BASE]}
S=${2:-9100}
B=${BLOCKSCAN:-target/debug/blockscan}
C=assets/blocks/catalog.toml
mkdir -p "$E"
$B synth --catalog $C --out $E/both --blocks 100 --slope 1.3..2.0 --scenes 3 --seed $((S + 1))
$B synth --catalog $C --out $E/crane --blocks 100 --placement crane --slope 1.3..2.0 --scenes 3 --seed $((S + 2))
$B synth --catalog $C --out $E/pile --blocks 40 --layout pile --scenes 3 --seed $((S + 3))
$B synth --catalog $C --out $E/uav --blocks 60 --slope 1.3..2.0 --water-level -3.5 --scenes 3 --seed $((S + 5))
$B synth --catalog $C --out $E/mbes --blocks 60 --slope 1.3..2.0 --water-level 4.5 --scenes 3 --seed $((S + 6))
$B synth --out /tmp/unused --print-profile > $E/default.toml
sed 's/^density_per_m2 = 500.0/density_per_m2 = 250.0/; s/^density_per_m2 = 300.0/density_per_m2 = 150.0/' $E/default.toml > $E/half_density.toml
sed 's/^density_per_m2 = 500.0/density_per_m2 = 1000.0/; s/^density_per_m2 = 300.0/density_per_m2 = 600.0/' $E/default.toml > $E/double_density.toml
sed 's/^noise_sigma_m = 0.015 /noise_sigma_m = 0.0225/; s/^noise_sigma_m = 0.01 /noise_sigma_m = 0.015/; s/^noise_per_depth = 0.003 /noise_per_depth = 0.0045/' $E/default.toml > $E/noise_1_5.toml
for p in half_density double_density noise_1_5; do
  $B synth --catalog $C --out $E/$p --blocks 60 --slope 1.3..2.0 --profile $E/$p.toml --scenes 2 --seed $((S + 7))
done
$B synth --catalog $C --out $E/base60 --blocks 60 --slope 1.3..2.0 --scenes 2 --seed $((S + 7))
