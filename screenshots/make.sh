#!/bin/sh
# Regenerates the PNGs in this folder with the app's headless mode (software Vulkan is fine):
#
#     screenshots/make.sh
#
# run from the repository root. Every picture is a real render of the bundled sample (its truth
# plan as the blocks under review; fitness.png shows a Pipeline ▸ Run result).
set -eu
cd "$(dirname "$0")/.."
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d)}"
cargo build --quiet
bin="${CARGO_TARGET_DIR:-target}/debug/blockscan"
run() { "$bin" gui --headless --size 1280x800 "$@"; }
run --screenshot screenshots/sample_types.png
run --script screenshots/scripts/table_selected.json --screenshot screenshots/table_selected.png
run --script screenshots/scripts/fitness.json --screenshot screenshots/fitness.png
run --script screenshots/scripts/distance.json --screenshot screenshots/distance.png
run --script screenshots/scripts/block_types.json --screenshot screenshots/block_types.png
run --script screenshots/scripts/seeded_runs.json --screenshot screenshots/seeded_runs.png
run --script screenshots/scripts/edit.json
echo "wrote screenshots/*.png"
