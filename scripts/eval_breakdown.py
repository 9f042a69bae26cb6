# Where detection loses blocks, pooled over runs of eval_detect.sh:
#   python3 scripts/eval_breakdown.py SET_DIR OUT_DIR [SET_DIR OUT_DIR ...]
# (a synth set and eval_detect.sh's output on it, in pairs). Prints two tables: the visible truth blocks (>= 50 points)
# by their visible points with how many were detected (ADD-S < 0.1 H), and the predictions that are not correct by kind
# (wrong type, right type but off, matched to no truth block).
import glob, json, os, sys

args = sys.argv[1:]
if not args or len(args) % 2:
    sys.exit("usage: eval_breakdown.py SET_DIR OUT_DIR [SET_DIR OUT_DIR ...]")
BANDS = [(50, 100), (100, 200), (200, 400), (400, None)]
visible = {b: [0, 0] for b in BANDS}
kinds = {"wrong type": 0, "right type, ADD-S 0.1-0.2 H": 0, "right type, ADD-S > 0.2 H": 0, "matched to no truth block": 0}
predicted = 0
scenes = 0
for set_dir, out_dir in zip(args[::2], args[1::2]):
    for ev in sorted(glob.glob(os.path.join(out_dir, "*.eval.json"))):
        name = os.path.basename(ev)[: -len(".eval.json")]
        truth_path = os.path.join(set_dir, name + ".truth.json")
        try:
            pose = json.load(open(ev))["pose"]
            truth = {b["id"]: b for b in json.load(open(truth_path))["blocks"]}
        except (OSError, ValueError, KeyError) as e:
            print(f"skipped {ev}: {e}", file=sys.stderr)
            continue
        scenes += 1
        correct = {p["truth_id"] for p in pose["pairs"] if p["correct"]}
        for tid, b in truth.items():
            n = b.get("points", 0)
            for band in BANDS:
                lo, hi = band
                if n >= lo and (hi is None or n < hi):
                    visible[band][0] += 1
                    visible[band][1] += tid in correct
        predicted += pose["predicted_blocks"]
        for p in pose["pairs"]:
            if p["correct"]:
                continue
            if not p["type_correct"]:
                kinds["wrong type"] += 1
            elif p["add_s_m"] < 0.2 * p["height_m"]:
                kinds["right type, ADD-S 0.1-0.2 H"] += 1
            else:
                kinds["right type, ADD-S > 0.2 H"] += 1
        kinds["matched to no truth block"] += len(pose["unmatched_predicted"])

print(f"{scenes} scenes\n")
print("| visible points of the block | blocks | detected |\n|---|---:|---:|")
for (lo, hi), (n, found) in visible.items():
    print(f"| {lo}–{hi - 1} | {n} | {found} |" if hi else f"| {lo} and more | {n} | {found} |")
print(f"\n| predictions not correct ({predicted} predicted) | count |\n|---|---:|")
for k, v in kinds.items():
    print(f"| {k} | {v} |")
