#!/bin/bash
# Evaluation sets by family (issue 43): scripts/make_family_sets.sh OUT_DIR [SEED_BASE]
# One set per scene kind, made twice: from the dev families (scripts/families/dev.toml) and from the
# left-out ones (scripts/families/out.toml); see scripts/families/README.md. SCENES scenes per set (default 2).
set -euo pipefail
E=${1:?usage: make_family_sets.sh OUT_DIR [SEED_BASE]}
S=${2:-4300}
N=${SCENES:-2}
B=${BLOCKSCAN:-target/release/blockscan}
F=$(dirname "$0")/families
for fam in out dev; do
  V=$F/$fam.toml
  o=0; [ $fam = dev ] && o=50
  mk() { local name=$1 seed=$2; shift 2; [ -f "$E/$fam/$name/manifest.json" ] || $B synth --out "$E/$fam/$name" --variety "$V" --scenes "$N" --seed $((S + o + seed)) "$@"; }
  mk loose_uav 1 --blocks 30 --placement loose --sensor uav --water-level -3.5
  mk loose_mbes 2 --blocks 30 --placement loose --sensor mbes --water-level 4.5
  mk dense_uav 3 --blocks 60 --slope 1.3..2.0 --sensor uav --water-level -3.5
  mk dense_mbes 4 --blocks 60 --slope 1.3..2.0 --sensor mbes --water-level 4.5
  mk two_sizes_uav 5 --types DL5,DL10 --blocks 50 --slope 1.3..2.0 --sensor uav --water-level -3.5
  mk mixed_both 6 --types TP8,DL10 --blocks 60 --slope 1.3..2.0 --sensor both
done
# The old world (no variety: smooth beds, drawn shapes, default sensors), a dev family too.
[ -f "$E/dev/old_both/manifest.json" ] || $B synth --out "$E/dev/old_both" --blocks 100 --slope 1.3..2.0 --scenes "$N" --seed $((S + 5601))
[ -f "$E/dev/old_mbes/manifest.json" ] || $B synth --out "$E/dev/old_mbes" --blocks 60 --slope 1.3..2.0 --water-level 4.5 --scenes "$N" --seed $((S + 5606))
