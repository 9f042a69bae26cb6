#!/usr/bin/env bash
# blockscan detect on a Slurm cluster: one array task per share of the survey's tiles,
# then one job that joins the shares (`blockscan merge`). Each task runs
#   blockscan detect FILES... --tiles-of N --tile K --resume --out OUT/share-K.json [OPTIONS]
# so a task that is stopped (time limit: Slurm sends SIGTERM; scancel; a node lost) and
# requeued goes on from its tile journal (OUT/share-K.json.tiles.jsonl).
#
# Submit both steps at once (N shares, the merge waits for every task):
#   scripts/slurm/detect_array.sh --submit N OUT FILE... [-- DETECT OPTIONS]
# or by hand:
#   sbatch --array=0-$((N-1)) scripts/slurm/detect_array.sh OUT FILE... [-- DETECT OPTIONS]
#   sbatch --dependency=afterok:JOBID scripts/slurm/detect_array.sh --merge OUT [-- MERGE OPTIONS]
#
# OUT must be on a file system every node sees. BLOCKSCAN names the binary (default:
# blockscan on PATH). Without Slurm, a task runs when SLURM_ARRAY_TASK_ID and
# SLURM_ARRAY_TASK_COUNT are set by hand (the tests do this).
#
#SBATCH --job-name=blockscan-detect
#SBATCH --cpus-per-task=16
#SBATCH --mem=8G
#SBATCH --time=04:00:00
#SBATCH --requeue
#SBATCH --output=blockscan-%A_%a.log
set -euo pipefail

BLOCKSCAN="${BLOCKSCAN:-blockscan}"

usage() {
  sed -n '2,17p' "$0" | sed 's/^# \{0,1\}//' >&2
  exit 2
}

# Splits "ARGS... -- OPTIONS..." into the arrays POSITIONAL and OPTIONS.
split_args() {
  POSITIONAL=()
  OPTIONS=()
  local seen=0
  for a in "$@"; do
    if [ "$seen" = 0 ] && [ "$a" = "--" ]; then seen=1; continue; fi
    if [ "$seen" = 0 ]; then POSITIONAL+=("$a"); else OPTIONS+=("$a"); fi
  done
}

case "${1:-}" in
  ""|-h|--help) usage ;;
  --submit)
    shift
    [ $# -ge 3 ] || usage
    n="$1"; shift
    split_args "$@"
    out="${POSITIONAL[0]}"
    mkdir -p "$out"
    job=$(sbatch --parsable --array="0-$((n - 1))" "$0" "$@")
    sbatch --dependency="afterok:${job%%;*}" --job-name=blockscan-merge --cpus-per-task=1 "$0" --merge "$out"
    echo "submitted array job $job ($n shares) and its merge into $out/plan.json"
    ;;
  --merge)
    shift
    split_args "$@"
    [ ${#POSITIONAL[@]} -eq 1 ] || usage
    out="${POSITIONAL[0]}"
    shopt -s nullglob
    shares=("$out"/share-*.json)
    [ ${#shares[@]} -gt 0 ] || { echo "detect_array.sh: no shares in $out" >&2; exit 1; }
    "$BLOCKSCAN" merge "${shares[@]}" --out "$out/plan.json" "${OPTIONS[@]}"
    ;;
  *)
    split_args "$@"
    [ ${#POSITIONAL[@]} -ge 2 ] || usage
    : "${SLURM_ARRAY_TASK_ID:?not an array task: submit with sbatch --array=0-N (or use --submit)}"
    count="${SLURM_ARRAY_TASK_COUNT:?SLURM_ARRAY_TASK_COUNT is not set (Slurm 17.02 or later sets it)}"
    k=$(( SLURM_ARRAY_TASK_ID - ${SLURM_ARRAY_TASK_MIN:-0} ))
    out="${POSITIONAL[0]}"
    mkdir -p "$out"
    # One task per node: every core of the allocation (rayon reads RAYON_NUM_THREADS).
    export RAYON_NUM_THREADS="${RAYON_NUM_THREADS:-${SLURM_CPUS_PER_TASK:-0}}"
    [ "$RAYON_NUM_THREADS" = 0 ] && unset RAYON_NUM_THREADS
    "$BLOCKSCAN" detect "${POSITIONAL[@]:1}" --tiles-of "$count" --tile "$k" --resume --out "$out/share-$k.json" "${OPTIONS[@]}"
    ;;
esac
