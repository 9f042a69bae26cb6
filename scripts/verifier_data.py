# Candidate blocks of refinement with what step 2 judges them by, labelled by the truth: the data of a
# learned fit verifier (issue 43). Runs `detect` with BLOCKSCAN_DEBUG_REFINE on every scene of the given
# synth sets (types from each set's manifest, so that screening does not choose them) and writes one JSON
# line per judged candidate: the set, scene, features and `correct` (within 0.1 H of a truth block's
# position, H of that block's type).
#   python3 scripts/verifier_data.py OUT.jsonl SET_DIR... [--bin BLOCKSCAN] [--work DIR] [--model MODEL_DIR]
# (--model: the segmentation network `detect` runs, so that the verifier is fitted on that network's candidates.)
import json, math, os, re, subprocess, sys, glob
args = sys.argv[1:]
binary = os.environ.get('BLOCKSCAN', 'target/release/blockscan')
work = '/tmp/verifier_work'
if '--bin' in args:
    i = args.index('--bin'); binary = args[i + 1]; del args[i:i + 2]
model = []
if '--model' in args:
    i = args.index('--model'); model = ['--model', args[i + 1]]; del args[i:i + 2]
if '--work' in args:
    i = args.index('--work'); work = args[i + 1]; del args[i:i + 2]
out, sets = args[0], args[1:]
os.makedirs(work, exist_ok=True)
LINE = re.compile(r'refine: block (\d+) at \(([-\d.]+), ([-\d.]+), ([-\d.]+)\) fitness ([\d.]+) explained (\d+) mbes (\d+) free ([\d.]+) inside (\d+) thickness ([\d.]+) foreground (\d+) taken (\d+)')
heights = {}
def height(t):
    if not heights:
        catalog = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', 'assets', 'blocks', 'catalog.toml')
        info = subprocess.run([binary, 'blocks', 'info', catalog], capture_output=True, text=True).stdout
        for l in info.splitlines()[1:]:
            c = l.split()
            if len(c) > 3: heights[c[0]] = float(c[3])
    return heights.get(t, 2.0)
with open(out, 'a') as f:
    for s in sets:
        manifest = json.load(open(os.path.join(s, 'manifest.json')))
        types = ','.join(t for t, _ in manifest['config']['types'])
        for scene in manifest['scenes'][:int(os.environ.get('MAX_SCENES', 1000000))]:
            name = scene['name']; cloud = os.path.join(s, scene['clouds'][0])
            truth = json.load(open(os.path.join(s, scene['truth'])))
            log = os.path.join(work, os.path.basename(s.rstrip('/')) + '_' + name + '.log')
            if not os.path.exists(log):
                env = dict(os.environ, BLOCKSCAN_DEBUG_REFINE='1')
                r = subprocess.run([binary, 'detect', cloud, '--out', log + '.plan.json', '--types', types] + model, env=env, capture_output=True, text=True)
                open(log, 'w').write(r.stderr)
            # The debug positions are relative to the detected plan's origin.
            o = json.load(open(log + '.plan.json'))['origin']
            T = [([b['position'][k] - o[k] for k in range(3)], b['type']) for b in truth['blocks']]
            for l in open(log):
                m = LINE.search(l)
                if not m: continue
                g = m.groups(); p = [float(g[1]), float(g[2]), float(g[3])]
                d, t = min((math.dist(p, q), t) for q, t in T) if T else (1e9, '')
                e = int(g[5])
                rec = dict(set=os.path.basename(s.rstrip('/')), scene=name, id=int(g[0]), fitness=float(g[4]), explained=e,
                           mbes=int(g[6]) / max(e, 1), free=float(g[7]), inside=int(g[8]) / max(e, 1), thickness=float(g[9]),
                           foreground=int(g[10]) / max(e, 1), taken=int(g[11]) / max(e, 1), truth_distance=d,
                           correct=d < 0.1 * height(t))
                f.write(json.dumps(rec) + '\n')
            print(s, name, file=sys.stderr)
