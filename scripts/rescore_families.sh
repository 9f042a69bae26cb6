#!/bin/bash
# Scores again (eval only, no detection) every plan of an eval_families.sh results folder, e.g. after eval gained a metric:
#   scripts/rescore_families.sh SETS_DIR RESULTS_DIR
set -uo pipefail
sets=$1; out=$2
B=${BLOCKSCAN:-target/release/blockscan}
for p in "$out"/*/*/*.plan.json; do
  d=$(dirname "$p"); n=$(basename "$p" .plan.json); kind=$(basename "$d"); fam=$(basename "$(dirname "$d")")
  s="$sets/$fam/$kind"
  $B eval --truth "$s/$n.truth.json" --plan "$p" --labels "$d/$n.labels.ply" --truth-labels "$s/$n.ply" --json > "$d/$n.eval.json" 2> "$d/$n.eval.err"
done
