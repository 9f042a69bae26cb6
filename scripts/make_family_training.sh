#!/bin/bash
# Training sets for the segmentation network from the dev families only (issue 43; never the left-out
# ones): scripts/make_family_training.sh OUT_DIR [SEED_BASE]. Seeds SEED_BASE + 1 … (default 6000), used by
# no evaluation set. The old world (no variety) is kept in the mix so that its scenes do not regress.
set -euo pipefail
E=${1:?usage: make_family_training.sh OUT_DIR [SEED_BASE]}
S=${2:-6000}
B=${BLOCKSCAN:-target/release/blockscan}
V=$(dirname "$0")/families/dev.toml
mk() { local name=$1 seed=$2; shift 2; [ -f "$E/$name/manifest.json" ] || $B synth --out "$E/$name" --seed $((S + seed)) "$@"; }
mk v_dense_uav   1 --variety "$V" --types TP4,TP8 --blocks 60 --slope 1.3..2.0 --water-level -3.5 --scenes 10
mk v_dense_mbes  2 --variety "$V" --types TP4,TP8 --blocks 60 --slope 1.3..2.0 --water-level 4.5 --scenes 12
mk v_dense_both  3 --variety "$V" --types TP4,TP8 --blocks 80 --slope 1.3..2.0 --scenes 8
mk v_crane       4 --variety "$V" --types TP4,TP8 --blocks 85 --placement crane --slope 1.3..2.0 --water-level 2.0 --scenes 6
mk v_loose_uav   5 --variety "$V" --types TP4,TP8 --blocks 30 --placement loose --water-level -3.5 --scenes 8
mk v_loose_mbes  6 --variety "$V" --types TP4,TP8 --blocks 30 --placement loose --water-level 4.5 --scenes 8
mk v_dolos       7 --variety "$V" --types DL5,DL10 --blocks 50 --slope 1.3..2.0 --scenes 8
mk v_mixed       8 --variety "$V" --types TP8,DL10 --blocks 60 --slope 1.3..2.0 --scenes 8
mk v_pile        9 --variety "$V" --types TP4,TP8 --blocks 40 --layout pile --scenes 4
mk o_mbes45     11 --types TP4,TP8 --blocks 60 --slope 1.3..2.0 --water-level 4.5 --scenes 12
mk o_def100     12 --types TP4,TP8 --blocks 100 --slope 1.3..2.0 --scenes 6
mk o_lowater    13 --types TP4,TP8 --blocks 50 --slope 1.3..2.0 --water-level -2.0 --scenes 6
mk o_crane      14 --types TP4,TP8 --blocks 85 --placement crane --slope 1.3..2.0 --water-level 2.0 --scenes 4
