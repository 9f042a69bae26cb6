# The family table of scripts/eval_families.sh: per scene kind, detection P / R and strict recall on the
# left-out families beside the dev (in-family) ones, and false detections on bare ground per 100 m² of
# exposed bed. Recall counts the blocks the survey sees (≥ 50 points of the scene, as `eval` reports them:
# a sensor above water or from above cannot see a covered under-layer); "R all" counts every truth block. Usage: family_table.py RESULTS_DIR (holding out/KIND/*.eval.json and dev/KIND/*.eval.json).
import json, glob, os, sys
root = sys.argv[1]

def pooled(folder):
    t = dict(n=0, tp=0, stp=0, np=0, nt=0, tpv=0, stpv=0, nv=0, fg=0, bed=0.0)
    for f in sorted(glob.glob(folder + '/*.eval.json')):
        try:
            d = json.load(open(f))
        except Exception:
            continue
        p = d['pose']; t['n'] += 1
        t['tp'] += p['correct']['true_positives']; t['stp'] += p['strictly_correct']['true_positives']
        t['np'] += p['predicted_blocks']; t['nt'] += p['truth_blocks']
        if p.get('visible_truth_blocks') is not None:
            t['nv'] += p['visible_truth_blocks']
            t['tpv'] += p['correct_visible']['true_positives']; t['stpv'] += p['strictly_correct_visible']['true_positives']
        else:
            t['nv'] += p['truth_blocks']; t['tpv'] += p['correct']['true_positives']; t['stpv'] += p['strictly_correct']['true_positives']
        g = d.get('bare_ground')
        if g:
            t['fg'] += g['false_on_ground']; t['bed'] += g['exposed_bed_m2']
    return t

def cells(t):
    if t['n'] == 0:
        return '–', '–', '–', '–', '–'
    r = lambda a, b: f"{100 * a / b:.1f}" if b else '–'
    ground = f"{100 * t['fg'] / t['bed']:.2f} ({t['fg']} on {t['bed']:.0f} m²)" if t['bed'] > 0 else '–'
    return r(t['tp'], t['np']), r(t['tpv'], t['nv']), r(t['stpv'], t['nv']), r(t['tp'], t['nt']), ground

kinds = sorted({os.path.basename(k) for k in glob.glob(root + '/*/*')})
print('| scene kind | scenes | left out: P | R | strict R | R all | bare-ground false / 100 m² | dev: P | R | strict R | R all | bare-ground false / 100 m² |')
print('|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|')
total = {'out': None, 'dev': None}
for k in kinds:
    o, d = pooled(f'{root}/out/{k}'), pooled(f'{root}/dev/{k}')
    for fam, t in (('out', o), ('dev', d)):
        total[fam] = t if total[fam] is None else {x: total[fam][x] + t[x] for x in t}
    print(f"| {k} | {o['n']} + {d['n']} | " + ' | '.join(cells(o)) + ' | ' + ' | '.join(cells(d)) + ' |')
if kinds:
    o, d = total['out'], total['dev']
    print(f"| **all** | {o['n']} + {d['n']} | " + ' | '.join(cells(o)) + ' | ' + ' | '.join(cells(d)) + ' |')
