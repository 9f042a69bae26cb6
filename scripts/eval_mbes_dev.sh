#!/bin/bash
# The MBES development scenes refinement is tuned on, scored as the README's "pool" and "fresh set" figures:
#   scripts/eval_mbes_dev.sh WORK_DIR [detect options, e.g. --seed 2]     (from the repository root)
# pool: 12 MBES-mostly sets (seeds 9106, 9306, 9906, 10006, 10106 … 10806; 36 scenes, 1,746 blocks with >= 50 points);
# fresh: seeds 20006, 20106, 20206 (9 scenes, 415 blocks). The sets are made once under WORK_DIR/sets; each run's
# plans go to WORK_DIR/NAME (NAME from $RUN, default "run"). Prints one summary line per group (right / false at the end).
set -uo pipefail
W=${1:?usage: eval_mbes_dev.sh WORK_DIR [detect options]}; shift
B=${BLOCKSCAN:-target/release/blockscan}
here=$(dirname "$0")
pool="9106 9306 9906 10006 10106 10206 10306 10406 10506 10606 10706 10806"
fresh="20006 20106 20206"
for s in $pool $fresh; do
  d=$W/sets/$s
  if [ ! -f "$d/.complete" ]; then
    $B synth --catalog assets/blocks/catalog.toml --out "$d" --blocks 60 --slope 1.3..2.0 --water-level 4.5 --scenes 3 --seed "$s" > /dev/null \
      && touch "$d/.complete" || { echo "synth failed for seed $s" >&2; exit 1; }
  fi
  BLOCKSCAN=$B "$here/eval_detect.sh" "$d" "$W/${RUN:-run}/$s" --types TP4,TP8 "$@" > /dev/null
done
python3 "$here/eval_summary.py" $(for s in $pool; do echo "$W/${RUN:-run}/$s"; done) | sed 's/^[^:]*:/pool:/'
python3 "$here/eval_summary.py" $(for s in $fresh; do echo "$W/${RUN:-run}/$s"; done) | sed 's/^[^:]*:/fresh:/'
