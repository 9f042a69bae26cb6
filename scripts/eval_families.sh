#!/bin/bash
# Scores `detect` on the family sets of scripts/make_family_sets.sh and prints the table, left-out first:
#   scripts/eval_families.sh SETS_DIR OUT_DIR [detect options, e.g. --classical]
set -uo pipefail
sets=$1; out=$2; shift 2
export BLOCKSCAN=${BLOCKSCAN:-target/release/blockscan}
for d in "$sets"/out/* "$sets"/dev/*; do
  fam=$(basename "$(dirname "$d")"); kind=$(basename "$d")
  r="$out/$fam/$kind"
  if ! ls "$r"/*.eval.json >/dev/null 2>&1; then
    "$(dirname "$0")/eval_detect.sh" "$d" "$r" "$@" > /dev/null
  fi
done
python3 "$(dirname "$0")/family_table.py" "$out"
