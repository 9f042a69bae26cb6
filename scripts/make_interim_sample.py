#!/usr/bin/env python3
"""Make the bundled sample survey of a breakwater armour slope (assets/samples/).

INTERIM: this is a stand-in made with Open3D ray casting until blockscan's own
`blockscan synth` (physics stacking, a later issue) replaces it.  The blocks
are not stacked by physics: each is dropped straight down onto the bed or the
blocks already placed, which is plausible and free of interpenetration, no more.

Rerun with (after creating the venv, see scripts/requirements.txt):

    scripts/.venv/bin/python scripts/make_interim_sample.py

Options: `--seed N` (default 1), `--out DIR` (default assets/samples),
`--picture PATH.png` (an optional top view coloured by instance, for looking at;
keep it out of the repository).  Everything is seeded, so a rerun with the same
seed and the same pinned package versions writes the same files.

The scene, in a local frame (x along the breakwater, y landwards, z up from the
water level at z = 0), 16 m x 14 m in plan:

- bed: a rough rock underlayer sloping 1:1.5 (rising in +y) from z = -5 at the
  toe to z = +4 at the crest;
- about 30 Tetrapods (catalog types TP4 and TP8, meshes from
  assets/blocks/meshes) in a rough two-layer armour: a jittered, staggered grid
  for the first layer from the toe upwards, then a few blocks in its gaps; every
  block gets a uniform random rotation (the lowest-resting of a few random
  tries, so that few stand on one leg tip) and is lowered along -z until it
  touches the bed or a placed block (contact found by vertical ray casting
  between surface samples, then checked: penetration < 2 cm by signed
  distance);
- UAV photogrammetry (z > 0 only): surface samples seen from at least two of
  four camera stations 30 m up (one nadir, three oblique), thinned to about
  500 points/m2 of plan, Gaussian noise 1.5 cm along a random direction, 1 %
  outliers (uniform within +-0.3 m), RGB colour;
- multibeam echo sounder (z < 0 only): three ship tracks along x offshore,
  beams fanned +-60 deg across track, thinned to about 300 points/m2 of plan,
  range noise sigma = 0.01 + 0.004 * depth (m);
- both clouds clipped to the 16 m x 14 m plan extent.

Written (coordinates in the survey frame: the local frame plus the origin
531250.0, 3912480.0, 0.0, like UTM / JGD2011 plane-rectangular coordinates):

- sample_uav.ply: binary little-endian PLY, double x y z, uchar red green blue,
  int instance (block id 1..N, -1 for the bed), int type (index into TYPES
  below, i.e. 0 = TP4, 1 = TP8; -1 for the bed);
- sample_mbes.xyz: text, header `x y z instance type`, 3 decimals;
- sample_truth.json: the blocks' true poses as a blockscan-plan/1 stacking plan
  (world = rotation . model + position, model origin at the volume centroid);
- README.md: what the files are, with counts and densities measured from them.

Outlier points keep the instance and type of the surface point they came from.
"""

from __future__ import annotations

import argparse
import json
import re
import struct
import tomllib
import zlib
from importlib.metadata import version
from pathlib import Path

import numpy as np
import open3d as o3d

from plyfile import PlyData, PlyElement

ROOT = Path(__file__).resolve().parent.parent
CATALOG = ROOT / "assets" / "blocks" / "catalog.toml"
DEFAULT_OUT = ROOT / "assets" / "samples"

# Survey origin added to every coordinate written (z stays relative to the water level).
ORIGIN = np.array([531250.0, 3912480.0, 0.0])

# Catalog types used, in the order of the `type` field's index.
TYPES = ["TP4", "TP8"]
SHARE_TP8 = 0.2

# Plan extent of the scene (local frame, m) and the bed profile.
EXTENT_X = 16.0
EXTENT_Y = 14.0
TOE_Z = -5.0
CREST_Z = 4.0
TOE_Y = 0.25  # the slope starts here and rises 1:1.5 to the crest
SLOPE = 1.0 / 1.5
BED_STEP = 0.1  # bed mesh grid spacing (m)

# Armour layout: first-layer rows (plan y of the row centres) and columns.
ROW_Y = [1.3, 3.8, 6.3, 8.8, 11.3]
COL_X_EVEN = [2.0, 5.0, 8.0, 11.0, 14.0]
COL_X_ODD = [3.5, 6.5, 9.5, 12.5]
JITTER = 0.3
SECOND_LAYER = 7
ORIENTATION_TRIES = 6
MAX_PENETRATION = 0.02
BLOCK_SAMPLES = 4000  # surface samples per block for the contact search

# UAV photogrammetry.
UAV_STATIONS = np.array([
    [8.0, 10.5, 30.0],  # nadir over the dry part
    [8.0, -3.0, 30.0],  # oblique from the sea
    [-5.0, 17.0, 30.0],  # oblique from the west, landwards
    [21.0, 17.0, 30.0],  # oblique from the east, landwards
])
UAV_LOOK_AT = np.array([8.0, 10.5, 1.5])
UAV_HALF_FOV_DEG = 40.0
UAV_MIN_COS_INCIDENCE = 0.15
UAV_CANDIDATES_PER_M2 = 2500.0  # surface samples before visibility and thinning
UAV_DENSITY = 500.0
UAV_SIGMA = 0.015
UAV_OUTLIERS = 0.01
UAV_OUTLIER_HALF = 0.3
VISIBLE_TOLERANCE = 0.01

# Multibeam echo sounder.
MBES_TRACK_Y = [-4.0, -1.0, 2.0]
MBES_X = (-1.0, 17.0)
MBES_PING_STEP = 0.04
MBES_BEAMS = 400
MBES_HALF_FAN_DEG = 60.0
MBES_DENSITY = 300.0

CONCRETE_RGB = np.array([170.0, 170.0, 165.0])
BED_RGB = np.array([105.0, 100.0, 92.0])
SUN = np.array([0.35, -0.45, 0.82]) / np.linalg.norm([0.35, -0.45, 0.82])


# ---------------------------------------------------------------- geometry


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """Uniform random rotation (from a normalised Gaussian quaternion)."""
    q = rng.normal(size=4)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def sample_surface(v: np.ndarray, f: np.ndarray, n: int, rng: np.random.Generator):
    """n area-weighted random points on a triangle mesh, with face normals."""
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    cross = np.cross(b - a, c - a)
    area = 0.5 * np.linalg.norm(cross, axis=1)
    normal = cross / np.maximum(2.0 * area, 1e-12)[:, None]
    tri = rng.choice(len(f), size=n, p=area / area.sum())
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    p = (1 - s)[:, None] * a[tri] + (s * (1 - r2))[:, None] * b[tri] + (s * r2)[:, None] * c[tri]
    return p, normal[tri]


def mesh_area(v: np.ndarray, f: np.ndarray) -> float:
    return float(0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1).sum())


def tmesh(v: np.ndarray, f: np.ndarray) -> o3d.t.geometry.TriangleMesh:
    m = o3d.t.geometry.TriangleMesh()
    m.vertex.positions = o3d.core.Tensor(v.astype(np.float32))
    m.triangle.indices = o3d.core.Tensor(f.astype(np.int32))
    return m


def scene_of(meshes) -> tuple[o3d.t.geometry.RaycastingScene, list[int]]:
    s = o3d.t.geometry.RaycastingScene()
    ids = [s.add_triangles(tmesh(v, f)) for v, f in meshes]
    return s, ids


def cast(scene, origins: np.ndarray, dirs: np.ndarray):
    rays = np.hstack([origins, dirs]).astype(np.float32)
    ans = scene.cast_rays(o3d.core.Tensor(rays))
    return ans["t_hit"].numpy().astype(np.float64), ans["geometry_ids"].numpy().astype(np.int64)


def signed_distance(scene, pts: np.ndarray) -> np.ndarray:
    return scene.compute_signed_distance(o3d.core.Tensor(pts.astype(np.float32))).numpy().astype(np.float64)


def bed_mesh(rng: np.random.Generator):
    """Height-field mesh of the sloped bed with a rough rock-underlayer surface."""
    nx, ny = round(EXTENT_X / BED_STEP) + 1, round(EXTENT_Y / BED_STEP) + 1
    x, y = np.meshgrid(np.linspace(0, EXTENT_X, nx), np.linspace(0, EXTENT_Y, ny))
    z = np.clip(TOE_Z + (y - TOE_Y) * SLOPE, TOE_Z, CREST_Z)
    rough = np.zeros_like(z)
    for wavelength, amp in [(3.0, 0.06), (1.6, 0.05), (0.9, 0.04), (0.6, 0.03)]:
        for _ in range(3):
            k = 2 * np.pi / wavelength
            th = rng.uniform(0, 2 * np.pi)
            rough += amp / np.sqrt(3) * np.sin(k * (x * np.cos(th) + y * np.sin(th)) + rng.uniform(0, 2 * np.pi))
    z = z + rough
    v = np.column_stack([x.ravel(), y.ravel(), z.ravel()])
    i = np.arange(nx * ny).reshape(ny, nx)
    a, b, c, d = i[:-1, :-1].ravel(), i[:-1, 1:].ravel(), i[1:, 1:].ravel(), i[1:, :-1].ravel()
    f = np.vstack([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    return v, f


# ---------------------------------------------------------------- placement


def place_blocks(rng, models, bed):
    """Drops blocks one by one; returns a list of dicts (type, R, p, posed vertices, samples)."""
    bed_scene, _ = scene_of([bed])
    sites = []
    for r, y in enumerate(ROW_Y):
        for x in COL_X_EVEN if r % 2 == 0 else COL_X_ODD:
            sites.append((x, y))
    # Second layer: in the triangular gaps of the staggered first layer, spread out.
    gaps = []
    for r in range(len(ROW_Y) - 1):
        even = r % 2 == 0
        lower, upper = (COL_X_EVEN, COL_X_ODD) if even else (COL_X_ODD, COL_X_EVEN)
        dy = ROW_Y[r + 1] - ROW_Y[r]
        for x in upper:
            if min(lower) < x < max(lower):
                gaps.append((x, ROW_Y[r] + dy / 3))
        for x in lower:
            if min(upper) < x < max(upper):
                gaps.append((x, ROW_Y[r] + 2 * dy / 3))
    order = rng.permutation(len(gaps))
    second = []
    for k in order:
        g = gaps[k]
        if all(np.hypot(g[0] - s[0], g[1] - s[1]) > 3.0 for s in second):
            second.append(g)
        if len(second) == SECOND_LAYER:
            break
    sites += second

    n = len(sites)
    is_big = np.zeros(n, bool)
    is_big[rng.choice(n, size=round(SHARE_TP8 * n), replace=False)] = True

    placed = []
    for i, (sx, sy) in enumerate(sites):
        t = 1 if is_big[i] else 0
        mv, mf, msamples = models[t]
        xy = np.array([sx, sy]) + rng.uniform(-JITTER, JITTER, 2)
        placed_scene, _ = scene_of([(b["v"], b["f"]) for b in placed]) if placed else (None, None)
        static_scene, _ = scene_of([bed] + [(b["v"], b["f"]) for b in placed])
        best = None
        for _ in range(ORIENTATION_TRIES):
            R = random_rotation(rng)
            start = np.array([xy[0], xy[1], 15.0])
            pts = msamples @ R.T + start
            pv = mv @ R.T + start
            # Falling new block vs everything below it.
            down = np.tile([0.0, 0.0, -1.0], (len(pts), 1))
            t_hit, _ = cast(static_scene, pts, down)
            drop = t_hit.min()
            # Placed blocks' points rising into the new block.
            if placed:
                lo, hi = pv[:, :2].min(0) - 0.05, pv[:, :2].max(0) + 0.05
                old = np.vstack([b["samples"] for b in placed])
                near = old[np.all((old[:, :2] >= lo) & (old[:, :2] <= hi), axis=1)]
                if len(near):
                    new_scene, _ = scene_of([(pv, mf)])
                    t_up, _ = cast(new_scene, near, np.tile([0.0, 0.0, 1.0], (len(near), 1)))
                    drop = min(drop, t_up.min())
            if not np.isfinite(drop):
                raise RuntimeError(f"block {i + 1} at {xy} falls off the scene")
            p = start - np.array([0.0, 0.0, drop - 0.002])
            # Check the resting pose; nudge up where sampling left a deeper contact.
            for _lift in range(50):
                pen = penetration(mv @ R.T + p, mf, msamples @ R.T + p, placed, placed_scene, bed_scene)
                if pen < MAX_PENETRATION:
                    break
                p = p + np.array([0.0, 0.0, 0.005])
            else:
                raise RuntimeError(f"block {i + 1}: cannot free it from its neighbours")
            bed_z = bed_height(bed_scene, p[None, :2])[0]
            key = p[2] - bed_z  # lowest resting centroid above the bed: the steadiest-looking
            if best is None or key < best[0]:
                best = (key, R, p, pen)
        _, R, p, pen = best
        placed.append({
            "type": t, "R": R, "p": p, "v": mv @ R.T + p, "f": mf,
            "samples": msamples @ R.T + p, "penetration": pen, "layer": 1 if i < n - len(second) else 2,
        })
    return placed


def bed_height(bed_scene, xy: np.ndarray) -> np.ndarray:
    origins = np.column_stack([xy, np.full(len(xy), 50.0)])
    t, _ = cast(bed_scene, origins, np.tile([0.0, 0.0, -1.0], (len(xy), 1)))
    return np.where(np.isfinite(t), 50.0 - t, -np.inf)


def penetration(pv, pf, pts, placed, placed_scene, bed_scene) -> float:
    """Deepest penetration (m) between a posed block and the bed or the placed blocks."""
    pen = float(np.max(bed_height(bed_scene, pts[:, :2]) - pts[:, 2]))
    if placed:
        pen = max(pen, float(-signed_distance(placed_scene, pts).min()))
        lo, hi = pv.min(0) - 0.05, pv.max(0) + 0.05
        old = np.vstack([b["samples"] for b in placed])
        near = old[np.all((old >= lo) & (old <= hi), axis=1)]
        if len(near):
            s, _ = scene_of([(pv, pf)])
            pen = max(pen, float(-signed_distance(s, near).min()))
    return max(pen, 0.0)


# ---------------------------------------------------------------- sensors


def colours(rng, normals, inst, z, tint):
    shade = 0.72 + 0.28 * np.clip(normals @ SUN, 0.0, 1.0)
    base = np.where((inst > 0)[:, None], CONCRETE_RGB * tint[np.maximum(inst, 1) - 1][:, None], BED_RGB)
    grain = np.where(inst > 0, 5.0, 14.0)[:, None] * rng.normal(size=(len(z), 3)).mean(1, keepdims=True)
    rgb = base * shade[:, None] + grain + rng.normal(0, 2.0, (len(z), 3))
    wet = z < 0.35
    rgb[wet] *= 0.82
    return np.clip(np.rint(rgb), 0, 255).astype(np.uint8)


def inside(p: np.ndarray) -> np.ndarray:
    """Within the scene's plan extent (the area the survey is clipped to)."""
    return (p[:, 0] >= 0) & (p[:, 0] < EXTENT_X) & (p[:, 1] >= 0) & (p[:, 1] < EXTENT_Y)


def occupied_cells(xy: np.ndarray) -> int:
    return len(np.unique(np.floor(xy).astype(np.int64), axis=0))


def simulate_uav(rng, scene, geom_inst, surfaces, tint):
    """surfaces: list of (vertices, faces, instance). Returns local points, rgb, instance."""
    pts, nrm, inst = [], [], []
    for v, f, k in surfaces:
        n = int(round(mesh_area(v, f) * UAV_CANDIDATES_PER_M2))
        p, nn = sample_surface(v, f, n, rng)
        keep = p[:, 2] > 0.0
        pts.append(p[keep]), nrm.append(nn[keep]), inst.append(np.full(keep.sum(), k))
    pts, nrm, inst = np.vstack(pts), np.vstack(nrm), np.concatenate(inst)
    seen = np.zeros(len(pts), np.int64)
    for st in UAV_STATIONS:
        d = pts - st
        dist = np.linalg.norm(d, axis=1)
        d /= dist[:, None]
        axis = (UAV_LOOK_AT - st) / np.linalg.norm(UAV_LOOK_AT - st)
        in_view = d @ axis > np.cos(np.radians(UAV_HALF_FOV_DEG))
        facing = -(nrm * d).sum(1) > UAV_MIN_COS_INCIDENCE
        t_hit, _ = cast(scene, np.tile(st, (len(pts), 1)), d)
        seen += (in_view & facing & (np.abs(t_hit - dist) < VISIBLE_TOLERANCE)).astype(np.int64)
    ok = (seen >= 2) & inside(pts)
    pts, nrm, inst = pts[ok], nrm[ok], inst[ok]
    target = int(round(UAV_DENSITY * occupied_cells(pts[:, :2])))
    pick = np.sort(rng.choice(len(pts), size=min(target, len(pts)), replace=False))
    pts, nrm, inst = pts[pick], nrm[pick], inst[pick]
    rgb = colours(rng, nrm, inst, pts[:, 2], tint)
    dirs = rng.normal(size=(len(pts), 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    noisy = pts + dirs * rng.normal(0.0, UAV_SIGMA, (len(pts), 1))
    out = rng.random(len(pts)) < UAV_OUTLIERS
    noisy[out] = pts[out] + rng.uniform(-UAV_OUTLIER_HALF, UAV_OUTLIER_HALF, (out.sum(), 3))
    keep = inside(noisy)  # the survey is clipped to the scene's plan extent
    return noisy[keep], rgb[keep], inst[keep], int((out & keep).sum())


def simulate_mbes(rng, scene, geom_inst):
    xs = np.arange(MBES_X[0], MBES_X[1] + 1e-9, MBES_PING_STEP)
    th = np.radians(np.linspace(-MBES_HALF_FAN_DEG, MBES_HALF_FAN_DEG, MBES_BEAMS))
    origins, dirs = [], []
    for ty in MBES_TRACK_Y:
        for x in xs:
            x0 = x + rng.normal(0, 0.005)
            jit = th + rng.normal(0, np.radians(0.05), len(th))
            origins.append(np.tile([x0, ty + rng.normal(0, 0.05), 0.0], (len(th), 1)))
            dirs.append(np.column_stack([np.zeros_like(jit), np.sin(jit), -np.cos(jit)]))
    origins, dirs = np.vstack(origins), np.vstack(dirs)
    t_hit, gid = cast(scene, origins, dirs)
    ok = np.isfinite(t_hit)
    origins, dirs, t_hit, gid = origins[ok], dirs[ok], t_hit[ok], gid[ok]
    pts = origins + dirs * t_hit[:, None]
    ok = (pts[:, 2] < 0.0) & inside(pts)
    origins, dirs, t_hit, gid, pts = origins[ok], dirs[ok], t_hit[ok], gid[ok], pts[ok]
    target = int(round(MBES_DENSITY * occupied_cells(pts[:, :2])))
    pick = np.sort(rng.choice(len(pts), size=min(target, len(pts)), replace=False))
    dirs, t_hit, gid, pts = dirs[pick], t_hit[pick], gid[pick], pts[pick]
    sigma = 0.01 + 0.004 * np.maximum(-pts[:, 2], 0.0)
    noisy = pts + dirs * (rng.normal(size=len(pts)) * sigma)[:, None]
    keep = inside(noisy)
    return noisy[keep], geom_inst[gid][keep]


# ---------------------------------------------------------------- output


def write_png(path: Path, img: np.ndarray) -> None:
    h, w, _ = img.shape
    raw = b"".join(b"\x00" + img[r].tobytes() for r in range(h))

    def chunk(tag, data):
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
    png += chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b"")
    path.write_bytes(png)


def top_view(path: Path, xyz: np.ndarray, inst: np.ndarray, n_blocks: int, px: float = 0.025) -> None:
    """Orthographic top view (highest point per pixel), blocks coloured by instance, bed grey by height."""
    pal_rng = np.random.default_rng(12345)
    pal = pal_rng.integers(60, 256, (n_blocks + 1, 3)).astype(np.float64)
    lo = np.array([-1.0, -1.0])
    w, h = int((EXTENT_X + 2) / px), int((EXTENT_Y + 2) / px)
    col = np.floor((xyz[:, 0] - lo[0]) / px).astype(int)
    row = h - 1 - np.floor((xyz[:, 1] - lo[1]) / px).astype(int)
    zbuf = np.full((h, w), -np.inf)
    img = np.full((h, w, 3), 255, np.uint8)
    g = np.clip((xyz[:, 2] - TOE_Z) / (CREST_Z + 3 - TOE_Z), 0, 1)
    c = np.where((inst > 0)[:, None], pal[np.maximum(inst, 0)], (50 + 120 * g)[:, None].repeat(3, 1))
    c = np.where((xyz[:, 2] < 0)[:, None] & (inst < 0)[:, None], c * np.array([0.7, 0.8, 1.0]), c)
    order = np.argsort(xyz[:, 2])  # later (higher) points overwrite
    for dr in (0, 1):
        for dc in (0, 1):
            r, cc = row[order] + dr, col[order] + dc
            ok = (r >= 0) & (r < h) & (cc >= 0) & (cc < w)
            r, cc, o = r[ok], cc[ok], order[ok]
            upd = xyz[o, 2] >= zbuf[r, cc]
            zbuf[r[upd], cc[upd]] = xyz[o[upd], 2]
            img[r[upd], cc[upd]] = c[o[upd]].astype(np.uint8)
    write_png(path, img)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--picture", type=Path, default=None, help="also write a top-view PNG here (not for the repo)")
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)

    catalog = tomllib.loads(CATALOG.read_text())
    by_name = {b["name"]: b for b in catalog["block"]}
    models = []
    for name in TYPES:
        entry = by_name[name]
        assert entry["units"] == "m", entry
        m = o3d.io.read_triangle_mesh(str(CATALOG.parent / entry["mesh"]))
        v = np.asarray(m.vertices, dtype=np.float64)
        f = np.asarray(m.triangles, dtype=np.int64)
        samples, _ = sample_surface(v, f, BLOCK_SAMPLES, rng)
        models.append((v, f, np.vstack([samples, v])))

    bed = bed_mesh(rng)
    blocks = place_blocks(rng, models, bed)
    n = len(blocks)
    print(f"placed {n} blocks ({sum(b['type'] == 1 for b in blocks)} {TYPES[1]}), "
          f"max penetration {max(b['penetration'] for b in blocks) * 100:.1f} cm")

    # Sensor scene: the bed and every posed block.
    surfaces = [(bed[0], bed[1], -1)] + [(b["v"], b["f"], i + 1) for i, b in enumerate(blocks)]
    scene, ids = scene_of([(v, f) for v, f, _ in surfaces])
    geom_inst = np.full(max(ids) + 2, -1, np.int64)
    for gid, (_, _, k) in zip(ids, surfaces):
        geom_inst[gid] = k
    block_type = np.array([b["type"] for b in blocks])
    tint = 1.0 + rng.uniform(-0.06, 0.06, n)

    uav, rgb, uav_inst, uav_outliers = simulate_uav(rng, scene, geom_inst, surfaces, tint)
    mbes, mbes_inst = simulate_mbes(rng, scene, geom_inst)
    uav_type = np.where(uav_inst > 0, block_type[np.maximum(uav_inst, 1) - 1], -1)
    mbes_type = np.where(mbes_inst > 0, block_type[np.maximum(mbes_inst, 1) - 1], -1)

    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    type_note = ", ".join(f"{i} = {t}" for i, t in enumerate(TYPES))

    # UAV: binary little-endian PLY.
    vert = np.empty(len(uav), dtype=[("x", "<f8"), ("y", "<f8"), ("z", "<f8"), ("red", "u1"), ("green", "u1"),
                                      ("blue", "u1"), ("instance", "<i4"), ("type", "<i4")])
    uav_w = uav + ORIGIN
    vert["x"], vert["y"], vert["z"] = uav_w[:, 0], uav_w[:, 1], uav_w[:, 2]
    vert["red"], vert["green"], vert["blue"] = rgb[:, 0], rgb[:, 1], rgb[:, 2]
    vert["instance"], vert["type"] = uav_inst, uav_type
    comments = [
        "blockscan interim sample (scripts/make_interim_sample.py), simulated UAV photogrammetry",
        f"seed {args.seed}; survey frame, origin {ORIGIN[0]:.1f} {ORIGIN[1]:.1f} {ORIGIN[2]:.1f}; z from water level",
        f"instance: block id 1..{n} (sample_truth.json), -1 bed; type: {type_note}, -1 bed",
    ]
    PlyData([PlyElement.describe(vert, "vertex")], text=False, byte_order="<", comments=comments).write(
        str(out / "sample_uav.ply"))

    # MBES: text.
    mbes_w = mbes + ORIGIN
    with open(out / "sample_mbes.xyz", "w", newline="\n") as fh:
        fh.write("x y z instance type\n")
        fh.writelines(f"{p[0]:.3f} {p[1]:.3f} {p[2]:.3f} {k} {t}\n" for p, k, t in zip(mbes_w, mbes_inst, mbes_type))

    # Truth plan.
    counts = np.bincount(np.concatenate([uav_inst[uav_inst > 0], mbes_inst[mbes_inst > 0]]), minlength=n + 1)
    plan_blocks = []
    for i, b in enumerate(blocks):
        plan_blocks.append({
            "id": i + 1,
            "type": TYPES[b["type"]],
            "position": [round(float(c), 6) for c in b["p"] + ORIGIN],
            "rotation": [[float(c) for c in row] for row in b["R"]],
            "fitness": 1.0,
            "rmse": 0.0,
            "points": int(counts[i + 1]),
            "status": "detected",
        })
    plan = {"format": "blockscan-plan/1", "origin": ORIGIN.tolist(), "catalog": "../blocks/catalog.toml",
            "blocks": plan_blocks}
    text = json.dumps(plan, indent=2)
    # Keep number arrays (position, rotation rows) on one line each.
    text = re.sub(r"\[\s+([-0-9.e+,\s]+?)\s+\]", lambda m: "[" + re.sub(r",\s+", ", ", m.group(1)) + "]", text)
    (out / "sample_truth.json").write_text(text + "\n")

    # README with figures measured from the files as written.
    uav_back = PlyData.read(str(out / "sample_uav.ply"))["vertex"]
    uxy = np.column_stack([uav_back["x"], uav_back["y"]]) - ORIGIN[:2]
    mb = np.loadtxt(out / "sample_mbes.xyz", skiprows=1)
    mxy = mb[:, :2] - ORIGIN[:2]
    u_cells, m_cells = occupied_cells(uxy), occupied_cells(mxy)
    a_cells = occupied_cells(np.vstack([uxy, mxy]))
    sizes = {p.name: p.stat().st_size for p in sorted(out.glob("sample_*"))}
    n_big = sum(b["type"] == 1 for b in blocks)
    layer2 = sum(b["layer"] == 2 for b in blocks)
    stats = {
        "uav_points": len(uav_back), "uav_cells": u_cells, "uav_density": len(uav_back) / u_cells,
        "uav_block_points": int((uav_inst > 0).sum()), "uav_outliers": uav_outliers,
        "mbes_points": len(mb), "mbes_cells": m_cells, "mbes_density": len(mb) / m_cells,
        "mbes_block_points": int((mbes_inst > 0).sum()),
        "all_density": (len(uav_back) + len(mb)) / a_cells, "all_cells": a_cells,
    }
    readme = f"""# Sample survey (interim)

A small simulated survey of a breakwater armour slope, bundled so that `blockscan info`,
`convert` and (later) `detect` have something realistic-looking to run on:

```sh
cargo run -- info assets/samples/sample_uav.ply assets/samples/sample_mbes.xyz
```

**Interim:** made by `scripts/make_interim_sample.py` with Open3D ray casting, not by blockscan.
The blocks are dropped straight down onto the bed or the blocks already placed (no physics); the
sample will be replaced by one from `blockscan synth` (physics stacking) when that lands.

Made with (seed {args.seed}; numpy {version("numpy")}, open3d {version("open3d")}, plyfile {version("plyfile")}):

```sh
scripts/.venv/bin/python scripts/make_interim_sample.py
```

## Scene

16 m × 14 m in plan; a rough rock bed sloping 1:1.5 (rising landwards, +y) from z = −5 m at the
toe to z = +4 m at the crest; water level z = 0. {n} Tetrapods ({n - n_big} `TP4`, {n_big} `TP8`, from
`../blocks/catalog.toml`) in a rough two-layer armour: {n - layer2} in a jittered staggered grid, {layer2}
more in its gaps, uniform random orientations (the lowest-resting of {ORIENTATION_TRIES} random tries per block),
each lowered straight down until it touches the bed or a placed block; none overlaps another or the bed
by 2 cm or more (deepest overlap found {max(b["penetration"] for b in blocks) * 1000:.1f} mm; resting
blocks keep a 2 mm gap at their contacts). The armour is sparse next to a real one: the bed shows between
the blocks.

Coordinates are in the survey frame: the scene's local metres plus the origin
({ORIGIN[0]:.1f}, {ORIGIN[1]:.1f}, {ORIGIN[2]:.1f}) (like UTM / JGD2011 plane-rectangular
coordinates); z is height above the water level. Both clouds are clipped to the 16 m × 14 m plan
extent (local x 0..16, y 0..14), so blocks at the edges are cut.

## Files

| file | what | points | occupied 1 m cells | density (points/m² of occupied cells) | size |
|---|---|---:|---:|---:|---:|
| `sample_uav.ply` | UAV photogrammetry, above water (z > 0) | {stats["uav_points"]} | {u_cells} | {stats["uav_density"]:.0f} | {sizes["sample_uav.ply"] / 1e6:.2f} MB |
| `sample_mbes.xyz` | multibeam echo sounder, below water (z < 0) | {stats["mbes_points"]} | {m_cells} | {stats["mbes_density"]:.0f} | {sizes["sample_mbes.xyz"] / 1e6:.2f} MB |
| `sample_truth.json` | true block poses, `blockscan-plan/1` | {n} blocks | | | {sizes["sample_truth.json"] / 1e3:.1f} kB |

Both clouds together: {stats["uav_points"] + stats["mbes_points"]} points over {a_cells} occupied cells,
{stats["all_density"]:.0f} points/m². Block points: {stats["uav_block_points"]} (UAV) and
{stats["mbes_block_points"]} (MBES); the rest are bed.

- **`sample_uav.ply`** — binary little-endian PLY: `double x y z`, `uchar red green blue`,
  `int instance` (block id 1..{n} as in the truth plan, −1 for the bed), `int type` ({type_note}; −1 for the
  bed). Surface points seen from at least two of four camera stations 30 m up (one nadir, three oblique),
  thinned to about {UAV_DENSITY:.0f} points/m², Gaussian noise σ = {UAV_SIGMA * 100:.1f} cm along a
  random direction, {stats["uav_outliers"]} outliers ({stats["uav_outliers"] / stats["uav_points"] * 100:.1f} %,
  uniform within ±{UAV_OUTLIER_HALF} m; they keep the labels of the point they came from). Concrete grey with
  shading, darker bed, darker still where wet (z < 0.35 m).
- **`sample_mbes.xyz`** — text, header `x y z instance type`, coordinates to 1 mm, same labels. Three ship
  tracks along x at y = {", ".join(f"{y:g}" for y in MBES_TRACK_Y)} m (local), beams fanned ±{MBES_HALF_FAN_DEG:.0f}°
  across track, thinned to about {MBES_DENSITY:.0f} points/m², range noise σ = 0.01 + 0.004 · depth m.
  As in real surveys there is a coverage gap just below the water line, and shadows behind blocks.
- **`sample_truth.json`** — every block's type and true pose (`world = rotation · model + position`, model
  origin at the mesh's volume centroid), status `detected`, fitness 1, rmse 0, `points` = labelled points of
  the block in both clouds.
"""
    (out / "README.md").write_text(readme)

    for k, v in stats.items():
        print(f"{k}: {v:.1f}" if isinstance(v, float) else f"{k}: {v}")
    for k, v in sizes.items():
        print(f"{k}: {v} bytes")
    zero = [b["id"] for b in plan_blocks if b["points"] == 0]
    if zero:
        print(f"warning: blocks without points: {zero}")

    if args.picture:
        top_view(args.picture, np.vstack([uav, mbes]), np.concatenate([uav_inst, mbes_inst]), n)
        print(f"picture: {args.picture}")


if __name__ == "__main__":
    main()
