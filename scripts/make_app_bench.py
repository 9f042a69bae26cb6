#!/usr/bin/env python3
"""Data for the app's frame-time benchmark (no dependencies beyond Python 3):

    python3 scripts/make_app_bench.py OUT_DIR [POINTS]

writes OUT_DIR/bench_POINTS.ply (binary PLY, double x y z, a wavy 40 m x 25 m surface in survey
coordinates) and OUT_DIR/bench_100.json (a plan of 100 TP4 blocks on a 10 x 10 grid over it)."""
import array, json, math, random, sys, os

out = sys.argv[1]
n = int(sys.argv[2]) if len(sys.argv) > 2 else 1_000_000
os.makedirs(out, exist_ok=True)
ox, oy = 531000.0, 3912000.0
rng = random.Random(1)
path = os.path.join(out, f"bench_{n}.ply")
with open(path, "wb") as f:
    f.write(f"ply\nformat binary_little_endian 1.0\nelement vertex {n}\nproperty double x\nproperty double y\nproperty double z\nend_header\n".encode())
    chunk = 1_000_000
    for start in range(0, n, chunk):
        a = array.array("d")
        for _ in range(min(chunk, n - start)):
            x, y = rng.random() * 40.0, rng.random() * 25.0
            a.extend((ox + x, oy + y, 0.4 * math.sin(x * 0.7) + 0.3 * math.cos(y * 0.9) + 0.08 * y))
        if sys.byteorder != "little":
            a.byteswap()
        a.tofile(f)
blocks = []
for i in range(100):
    x, y = 2.0 + (i % 10) * 4.0, 1.5 + (i // 10) * 2.4
    z = 0.4 * math.sin(x * 0.7) + 0.3 * math.cos(y * 0.9) + 0.08 * y + 0.8
    blocks.append({"id": i + 1, "type": "TP4", "position": [ox + x, oy + y, z],
                   "rotation": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "fitness": round(rng.random(), 3),
                   "rmse": 0.02, "points": 0, "status": "detected"})
with open(os.path.join(out, "bench_100.json"), "w") as f:
    json.dump({"format": "blockscan-plan/1", "origin": [ox, oy, 0.0], "catalog": "", "blocks": blocks}, f, indent=1)
print("wrote", path)
