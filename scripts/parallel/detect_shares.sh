#!/usr/bin/env bash
# blockscan detect in N shares with GNU parallel on one machine (or, with parallel's
# --sshlogin, on several), then the shares joined by `blockscan merge`:
#
#   scripts/parallel/detect_shares.sh N OUT FILE... [-- DETECT OPTIONS]
#
# writes OUT/share-K.json for K = 0 … N−1 and OUT/plan.json. Each share runs
#   blockscan detect FILES... --tiles-of N --tile K --resume --out OUT/share-K.json
# so running the script again after a stop goes on from the shares' tile journals.
# JOBS shares run at once (default: all N), each with cores ÷ JOBS threads. BLOCKSCAN
# names the binary (default: blockscan on PATH).
set -euo pipefail

BLOCKSCAN="${BLOCKSCAN:-blockscan}"
if [ $# -lt 3 ] || [ "$1" = -h ] || [ "$1" = --help ]; then
  sed -n '2,13p' "$0" | sed 's/^# \{0,1\}//' >&2
  exit 2
fi
n="$1"; out="$2"; shift 2
files=()
options=()
seen=0
for a in "$@"; do
  if [ "$seen" = 0 ] && [ "$a" = "--" ]; then seen=1; continue; fi
  if [ "$seen" = 0 ]; then files+=("$a"); else options+=("$a"); fi
done
command -v parallel >/dev/null 2>&1 || { echo "detect_shares.sh: GNU parallel is not installed (apt-get install parallel)" >&2; exit 1; }
mkdir -p "$out"
jobs="${JOBS:-$n}"
cores=$(nproc)
threads=$(( cores / jobs )); [ "$threads" -ge 1 ] || threads=1
export BLOCKSCAN RAYON_NUM_THREADS="$threads"
seq 0 $((n - 1)) | parallel --halt now,fail=1 -j "$jobs" --line-buffer --tagstring 'share {}' \
  "$BLOCKSCAN" detect "${files[@]@Q}" --tiles-of "$n" --tile {} --resume --out "$out/share-{}.json" "${options[@]@Q}"
shares=()
for k in $(seq 0 $((n - 1))); do shares+=("$out/share-$k.json"); done
"$BLOCKSCAN" merge "${shares[@]}" --out "$out/plan.json"
