#!/bin/bash
# Runs `detect` on every scene of a synth set and scores it with `eval`; prints one summary line.
#   scripts/eval_detect.sh SET_DIR OUT_DIR [detect options, e.g. --classical --types TP4,TP8]
set -uo pipefail
set_dir=$1; out=$2; shift 2; mkdir -p "$out"
B=${BLOCKSCAN:-target/debug/blockscan}
for t in "$set_dir"/*.truth.json; do
  n=$(basename "$t" .truth.json)
  $B detect "$set_dir/$n.ply" --out "$out/$n.plan.json" --labels "$out/$n.labels.ply" "$@" > "$out/$n.detect.txt" 2>&1
  $B eval --truth "$t" --plan "$out/$n.plan.json" --labels "$out/$n.labels.ply" --truth-labels "$set_dir/$n.ply" --json > "$out/$n.eval.json" 2> "$out/$n.eval.err"
done
python3 "$(dirname "$0")/eval_summary.py" "$out"
