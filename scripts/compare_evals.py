# Compares two runs of eval_detect.sh block by block: for each truth block whose status differs between the runs
# (ok = ADD-S < 0.1 H, wrong = matched but off, /type = wrong type, none = no prediction), counts the transitions per
# set, and the predictions matched to no truth block in each run. Summaries hide a run that finds four blocks and
# loses four others; this shows it.
#   python3 scripts/compare_evals.py OUT_A OUT_B     (folders holding SET/scene_*.eval.json, or scene_*.eval.json)
import json, sys, glob, os
from collections import Counter


def runs(root):
    """{(set, scene): eval report} for every report under root (one level of set folders, or none)."""
    out = {}
    for f in sorted(glob.glob(os.path.join(root, '*.eval.json')) + glob.glob(os.path.join(root, '*', '*.eval.json'))):
        rel = os.path.relpath(f, root)
        parts = rel.split(os.sep)
        key = (parts[0] if len(parts) > 1 else '.', os.path.basename(f).split('.')[0])
        try:
            out[key] = json.load(open(f))
        except (OSError, ValueError) as e:
            print(f'{f}: unreadable ({e})', file=sys.stderr)
    return out


def statuses(report):
    s = {}
    for q in report['pose']['pairs']:
        s[q['truth_id']] = ('ok' if q['correct'] else 'wrong') + ('' if q['type_correct'] else '/type')
    return s


def unmatched(report):
    u = report['pose']['unmatched_predicted']
    return len(u) if isinstance(u, list) else int(u)


if len(sys.argv) != 3:
    sys.exit(__doc__ or 'usage: compare_evals.py OUT_A OUT_B')
a, b = runs(sys.argv[1]), runs(sys.argv[2])
common = sorted(set(a) & set(b))
if not common:
    sys.exit(f'no scene is in both {sys.argv[1]} and {sys.argv[2]}')
moves = Counter()
extra = Counter()
for key in common:
    sa, sb = statuses(a[key]), statuses(b[key])
    for t in set(sa) | set(sb):
        x, y = sa.get(t, 'none'), sb.get(t, 'none')
        if x != y:
            moves[(key[0], x, y)] += 1
    extra[(key[0], 0)] += unmatched(a[key])
    extra[(key[0], 1)] += unmatched(b[key])
print(f'{len(common)} scenes in both runs')
print('| set | A | B | truth blocks |')
print('|---|---|---|---:|')
for (s, x, y), n in sorted(moves.items()):
    print(f'| {s} | {x} | {y} | {n} |')
for s in sorted({k[0] for k in common}):
    print(f'{s}: predictions matched to no truth block A {extra[(s, 0)]}, B {extra[(s, 1)]}')
