# Fits the learned fit verifier (issue 43): an L2-regularised logistic regression of "this judged candidate is
# a real block at its position" on what refinement's step 2 measures, from scripts/verifier_data.py lines of the
# dev families; reports it on other lines (the left-out families) and writes the model TOML that `detect` reads.
#   python3 scripts/fit_verifier.py --train DEV.jsonl [--test OUT.jsonl] [--out assets/models/verifier.toml]
import json, math, sys, argparse
import numpy as np
FEATURES = ['fitness', 'log_thickness', 'inside', 'free', 'foreground', 'mbes']
def row(r):
    return [r['fitness'], math.log(r['thickness'] + 0.005), r['inside'], r['free'], r['foreground'], r['mbes']]
def load(path):
    rs = [json.loads(l) for l in open(path)]
    return np.array([row(r) for r in rs]), np.array([1.0 if r['correct'] else 0.0 for r in rs]), rs
def fit(X, y, l2=1e-2, iters=50):
    n, d = X.shape
    A = np.hstack([X, np.ones((n, 1))])
    w = np.zeros(d + 1)
    for _ in range(iters):
        p = 1 / (1 + np.exp(-A @ w))
        g = A.T @ (p - y) / n + l2 * np.r_[w[:-1], 0]
        H = (A * (p * (1 - p))[:, None]).T @ A / n + l2 * np.diag(np.r_[np.ones(d), 0])
        step = np.linalg.solve(H, g)
        w -= step
        if np.abs(step).max() < 1e-9: break
    return w
def auc(s, y):
    o = np.argsort(s); r = np.empty(len(s)); r[o] = np.arange(1, len(s) + 1)
    pos = y == 1; n1, n0 = pos.sum(), (~pos).sum()
    return (r[pos].sum() - n1 * (n1 + 1) / 2) / max(n1 * n0, 1)
def report(name, X, y, mean, scale, w):
    s = 1 / (1 + np.exp(-(((X - mean) / scale) @ w[:-1] + w[-1])))
    acc = ((s > 0.5) == (y == 1)).mean()
    tp = ((s > 0.5) & (y == 1)).sum(); fp = ((s > 0.5) & (y == 0)).sum(); fn = ((s <= 0.5) & (y == 1)).sum()
    print(f"{name}: {len(y)} candidates, {int(y.sum())} real | AUC {auc(s, y):.3f} | accuracy {acc:.3f} | real kept {tp}/{tp + fn} | false kept {fp}/{int((y == 0).sum())}")
ap = argparse.ArgumentParser()
ap.add_argument('--train', required=True); ap.add_argument('--test', action='append', default=[]); ap.add_argument('--out')
ap.add_argument('--l2', type=float, default=1e-2)
a = ap.parse_args()
X, y, _ = load(a.train)
mean, scale = X.mean(0), np.maximum(X.std(0), 0.01)
w = fit((X - mean) / scale, y, a.l2)
report('train ' + a.train, X, y, mean, scale, w)
for t in a.test:
    Xt, yt, _ = load(t)
    report('test ' + t, Xt, yt, mean, scale, w)
print('weights (standardised):', dict(zip(FEATURES + ['bias'], np.round(w, 3))))
if a.out:
    cmd = 'python3 scripts/fit_verifier.py ' + ' '.join(sys.argv[1:])
    with open(a.out, 'w') as f:
        f.write('# blockscan fit verifier: the probability that a judged candidate is a real block, a logistic regression\n')
        f.write('# of the standardised features below; trained on our own synthetic scenes of the dev families (issue 43)\n')
        f.write(f'# by: {cmd}\n# (data: scripts/verifier_data.py on the sets named in docs/experiments.md; no random choice)\n')
        f.write('format = "blockscan-verifier/1"\n')
        f.write('features = [' + ', '.join(f'"{x}"' for x in FEATURES) + ']\n')
        for key, v in (('mean', mean), ('scale', scale), ('weights', w[:-1])):
            f.write(f'{key} = [' + ', '.join(f'{x:.6g}' for x in v) + ']\n')
        f.write(f'bias = {w[-1]:.6g}\nthreshold = 0.5\n')
