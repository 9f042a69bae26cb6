#!/bin/bash
# The MBES-mostly scenes refinement is tuned and judged on, scored as the README's figures:
#   scripts/eval_mbes_dev.sh WORK_DIR [detect options, e.g. --seed 2]     (from the repository root)
# pool: 12 MBES-mostly sets (seeds 9106, 9306, 9906, 10006, 10106 … 10806; 36 scenes, 1,746 blocks with >= 50 points);
# fresh: seeds 20006, 20106, 20206 (9 scenes, 415 blocks); heldout: seeds 30006, 30106 … 30706 (24 scenes, 1,150
# blocks), made like the others but never used to choose anything: score it only to report a change already chosen.
# MBES_SETS picks the groups (default "pool fresh"; e.g. MBES_SETS=heldout). The sets are made once under WORK_DIR/sets;
# each run's plans go to WORK_DIR/NAME (NAME from $RUN, default "run"). Prints one summary line per group (right /
# false at the end).
set -uo pipefail
W=${1:?usage: eval_mbes_dev.sh WORK_DIR [detect options]}; shift
B=${BLOCKSCAN:-target/release/blockscan}
here=$(dirname "$0")
seeds_of() {
  case $1 in
    pool) echo "9106 9306 9906 10006 10106 10206 10306 10406 10506 10606 10706 10806" ;;
    fresh) echo "20006 20106 20206" ;;
    heldout) echo "30006 30106 30206 30306 30406 30506 30606 30706" ;;
    *) echo "unknown group $1 (pool, fresh, heldout)" >&2; exit 1 ;;
  esac
}
groups=${MBES_SETS:-pool fresh}
for g in $groups; do
  seeds=$(seeds_of "$g") || exit 1
  for s in $seeds; do
    d=$W/sets/$s
    if [ ! -f "$d/.complete" ]; then
      $B synth --catalog assets/blocks/catalog.toml --out "$d" --blocks 60 --slope 1.3..2.0 --water-level 4.5 --scenes 3 --seed "$s" > /dev/null \
        && touch "$d/.complete" || { echo "synth failed for seed $s" >&2; exit 1; }
    fi
    BLOCKSCAN=$B "$here/eval_detect.sh" "$d" "$W/${RUN:-run}/$s" --types TP4,TP8 "$@" > /dev/null
  done
done
for g in $groups; do
  python3 "$here/eval_summary.py" $(for s in $(seeds_of "$g"); do echo "$W/${RUN:-run}/$s"; done) | sed "s/^[^:]*:/$g:/"
done
