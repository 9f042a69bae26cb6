#!/usr/bin/env python3
"""Writes the mesh fixtures of tests/fixtures/meshes: block meshes as real tools write them.

- union_slivers.ply: a tetrapod-like block, the boolean union (trimesh + manifold3d) of four
  cones, exported with every face's corners apart (as boolean tools hand over soups), float
  noise of 1e-9 of the size on the copies, and T-junctions closed by zero-area slivers.
- soup.stl: the same union as binary STL, corners differing by float noise (no shared indices).
- quads.obj: a box of quads with vertex normals (`f a//n ...`).
- millimetres.ply: the union in millimetres (the catalog says units = "mm").

Run: pip install trimesh manifold3d numpy; python3 scripts/make_mesh_fixtures.py
Deterministic (fixed seed).
"""
import numpy as np
import trimesh
from pathlib import Path

OUT = Path(__file__).resolve().parent.parent / "tests" / "fixtures" / "meshes"
OUT.mkdir(parents=True, exist_ok=True)
rng = np.random.default_rng(7)


def tetrapod_union():
    """Four cones from the centre along the tetrahedral axes, unioned by manifold3d."""
    axes = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], float)
    axes /= np.linalg.norm(axes, axis=1)[:, None]
    legs = []
    for a in axes:
        cone = trimesh.creation.cone(radius=0.35, height=1.0, sections=16)
        # trimesh's cone points along +z from z=0; turn it onto the axis.
        r = trimesh.geometry.align_vectors([0, 0, 1], a)
        cone.apply_transform(r)
        legs.append(cone)
    union = trimesh.boolean.union(legs, engine="manifold")
    union.merge_vertices()
    return union


def soup(vertices, faces, noise):
    """Per-face corners with independent float noise (relative to the size)."""
    size = np.ptp(vertices, axis=0).max()
    corners = vertices[faces].reshape(-1, 3).copy()
    corners += rng.uniform(-noise, noise, corners.shape) * size
    return corners, np.arange(len(corners)).reshape(-1, 3)


def with_t_junctions(vertices, faces, count):
    """Splits `count` edges at their midpoints on one side and closes each with a sliver."""
    v = [tuple(p) for p in vertices]
    f = [list(t) for t in faces]
    done = set()
    made = 0
    for ti in range(len(f)):
        if made == count:
            break
        a, b, x = f[ti]
        if (a, b) in done or (b, a) in done:
            continue
        # only one split per triangle and per edge
        done.add((a, b))
        m = len(v)
        v.append(tuple((np.array(v[a]) + np.array(v[b])) / 2))
        f[ti] = [a, m, x]
        f.append([m, b, x])
        f.append([a, b, m])  # the sliver: zero area, closes the T-junction
        made += 1
    return np.array(v), np.array(f)


def write_ply(path, vertices, faces):
    with open(path, "w") as out:
        out.write("ply\nformat ascii 1.0\ncomment made by scripts/make_mesh_fixtures.py\n")
        out.write(f"element vertex {len(vertices)}\nproperty float x\nproperty float y\nproperty float z\n")
        out.write(f"element face {len(faces)}\nproperty list uchar int vertex_indices\nend_header\n")
        for p in vertices:
            out.write(f"{p[0]:.9g} {p[1]:.9g} {p[2]:.9g}\n")
        for t in faces:
            out.write(f"3 {t[0]} {t[1]} {t[2]}\n")


union = tetrapod_union()
print(f"union: {len(union.vertices)} vertices, {len(union.faces)} faces, volume {union.volume:.6f}, watertight {union.is_watertight}")
v, f = with_t_junctions(np.asarray(union.vertices), np.asarray(union.faces), 24)
v, f = soup(v, f, 1e-9)
write_ply(OUT / "union_slivers.ply", v, f)
sv, sf = soup(np.asarray(union.vertices), np.asarray(union.faces), 1e-9)
trimesh.Trimesh(sv, sf, process=False).export(OUT / "soup.stl")
write_ply(OUT / "millimetres.ply", np.asarray(union.vertices) * 1000.0, np.asarray(union.faces))

# A box of quads (a grid on each face, shared vertices) with vertex normals, as CAD
# exports write it.
half = np.array([0.6, 0.4, 0.3])
verts, index, quads = [], {}, []
def vertex(p):
    key = tuple(np.round(p, 9))
    if key not in index:
        index[key] = len(verts)
        verts.append(key)
    return index[key]
for axis in range(3):
    for sign in (-1.0, 1.0):
        u, w = [k for k in range(3) if k != axis]
        # (u, w, axis) right-handed for sign +1; swap for -1 so quads face outwards
        if sign < 0:
            u, w = w, u
        divisions = (3, 2, 2)  # per model axis, so neighbouring faces share their vertices
        nu, nw = divisions[u], divisions[w]
        for iu in range(nu):
            for iw in range(nw):
                corners = []
                for du, dw in ((0, 0), (1, 0), (1, 1), (0, 1)):
                    p = np.zeros(3)
                    p[axis] = sign * half[axis]
                    p[u] = -half[u] + 2 * half[u] * (iu + du) / nu
                    p[w] = -half[w] + 2 * half[w] * (iw + dw) / nw
                    corners.append(vertex(p))
                quads.append(corners)
vs = np.array(verts)
# outward winding check, flipping where needed
fixed = []
for q in quads:
    a, b, c = vs[q[0]], vs[q[1]], vs[q[2]]
    n = np.cross(b - a, c - a)
    centre = vs[q].mean(axis=0)
    fixed.append(q if np.dot(n, centre) > 0 else q[::-1])
with open(OUT / "quads.obj", "w") as out:
    out.write("# box of quads with vertex normals, made by scripts/make_mesh_fixtures.py\no box\n")
    for p in vs:
        out.write(f"v {p[0]:.9g} {p[1]:.9g} {p[2]:.9g}\n")
    for p in vs:
        n = p / np.linalg.norm(p)
        out.write(f"vn {n[0]:.6f} {n[1]:.6f} {n[2]:.6f}\n")
    for q in fixed:
        out.write("f " + " ".join(f"{x + 1}//{x + 1}" for x in q) + "\n")
print("box volume", float(np.prod(2 * half)))

(OUT / "catalog.toml").write_text("""# Meshes as real tools write them (scripts/make_mesh_fixtures.py); loading repairs them.
[[block]]
name = "UNION"
mesh = "union_slivers.ply"
units = "m"
family = "test"

[[block]]
name = "SOUP"
mesh = "soup.stl"
units = "m"
family = "test"

[[block]]
name = "QUADS"
mesh = "quads.obj"
units = "m"
family = "box"

[[block]]
name = "MM"
mesh = "millimetres.ply"
units = "mm"
family = "test"
""")
print("union volume", union.volume)
