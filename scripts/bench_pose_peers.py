#!/usr/bin/env python3
"""Pose peer benchmark: blockscan fit vs OpenCV PPF3DDetector + ICP vs Open3D FPFH + RANSAC + ICP.

Usage (outside the product; pinned packages in scripts/requirements.txt):

    scripts/.venv/bin/python scripts/bench_pose_peers.py SCENE.ply [SCENE.ply ...] \
        [--catalog assets/blocks/catalog.toml] [--types TP4,TP8] \
        [--blockscan target/release/blockscan] [--max-segments 40] [--min-visible 0.3]

Each SCENE.ply is a `blockscan synth` scene (double x y z, int instance, int sensor) with
its truth plan STEM.truth.json beside it. The truth labels are the segments, for every
method alike. Per segment and candidate type each peer estimates a pose; the type whose
posed model has the best fitness (share of segment points within tau = 2.5 sigma of the
posed model samples) wins, the same rule for both peers. blockscan runs `blockscan fit` on
the same cloud and its plan is scored by the same code here.

Metrics (same definitions as `blockscan eval`): translation error; rotation error up to the
tetrahedral group for tetrapods (Dolos: ADD-S only); ADD-S; correct = ADD-S < 0.1 H;
strict = translation < 0.05 H and rotation < 5 deg; type accuracy. Only blocks with at least
--min-visible of their surface covered by their points (samples within 6 cm) are counted,
as in `blockscan bench fit --scene`.

Times: wall time of each method over the segments. The peers run single-threaded in this
process; blockscan uses all cores (its CPU time is printed too).
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import tomllib

import numpy as np


def read_scene(path):
    from plyfile import PlyData

    ply = PlyData.read(path)
    v = ply["vertex"]
    xyz = np.stack([np.asarray(v["x"], float), np.asarray(v["y"], float), np.asarray(v["z"], float)], axis=1)
    inst = np.asarray(v["instance"], int)
    names = v.data.dtype.names
    sensor = np.asarray(v["sensor"], int) if "sensor" in names else np.zeros(len(inst), int)
    return xyz, inst, sensor


def tetrahedral_group():
    """The 12 rotations of the tetrapod (axes as blockscan's geom::symmetry)."""
    s = np.sqrt(8.0 / 9.0)
    leg0 = np.array([0.0, 0.0, 1.0])
    leg1 = np.array([s, 0.0, -1.0 / 3.0])

    def rot(axis, angle):
        a = axis / np.linalg.norm(axis)
        k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
        return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k

    gens = [rot(leg0, 2 * np.pi / 3), rot(leg0 + leg1, np.pi)]
    group = [np.eye(3)]
    changed = True
    while changed:
        changed = False
        for g in list(group):
            for h in gens:
                m = g @ h
                if not any(np.abs(m - x).max() < 1e-6 for x in group):
                    group.append(m)
                    changed = True
    assert len(group) == 12, len(group)
    return group


def angle_deg(r):
    c = np.clip((np.trace(r) - 1) / 2, -1, 1)
    return float(np.degrees(np.arccos(c)))


class BlockModel:
    def __init__(self, name, entry, catalog_dir):
        import open3d as o3d

        self.name = name
        mesh_path = entry["mesh"]
        if not os.path.isabs(mesh_path):
            mesh_path = os.path.join(catalog_dir, mesh_path)
        scale = 0.001 if entry.get("units", "m") == "mm" else 1.0
        mesh = o3d.io.read_triangle_mesh(mesh_path)
        mesh.scale(scale, center=(0, 0, 0))
        mesh.compute_triangle_normals()
        mesh.compute_vertex_normals()
        self.mesh = mesh
        v = np.asarray(mesh.vertices)
        self.height = float(v[:, 2].max() - v[:, 2].min())
        d = v[:, None, :] - v[None, ::7, :]
        self.diameter = float(np.sqrt((d**2).sum(-1)).max())
        o3d.utility.random.seed(1)
        pcd = mesh.sample_points_uniformly(4096, use_triangle_normal=True)
        self.samples = np.asarray(pcd.points)
        self.sample_normals = np.asarray(pcd.normals)
        self.family = entry.get("family", "")
        self.symmetry = tetrahedral_group() if entry.get("symmetry") == "tetrahedral" else None


def nearest_distances(queries, points):
    """Distance from each query point to its nearest neighbour among `points` (Open3D)."""
    import open3d as o3d

    q = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(queries, float)))
    p = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, float)))
    return np.asarray(q.compute_point_cloud_distance(p))


def add_s(model, rt, tt, rp, tp):
    a = model.samples @ rt.T + tt
    b = model.samples @ rp.T + tp
    return float(nearest_distances(a, b).mean())


def fitness(model, r, t, points, tau):
    posed = model.samples @ r.T + t
    return float((nearest_distances(points, posed) <= tau).mean())


def coverage(model, r, t, points):
    posed = model.samples[::4] @ r.T + t
    return float((nearest_distances(posed, points) <= 0.06).mean())


# ---------------------------------------------------------------- peers


def opencv_train(model, cache):
    import cv2

    if model.name not in cache:
        m = np.ascontiguousarray(np.hstack([model.samples, model.sample_normals]).astype(np.float32))
        det = cv2.ppf_match_3d.PPF3DDetector(0.05, 0.05)
        det.trainModel(m)
        cache[model.name] = (det, m)
    return cache[model.name]


def open3d_train(model, cache):
    import open3d as o3d

    reg = o3d.pipelines.registration
    voxel = 0.05 * model.diameter
    if model.name not in cache:
        src = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(model.samples))
        src.normals = o3d.utility.Vector3dVector(model.sample_normals)
        src_d = src.voxel_down_sample(voxel)
        f = reg.compute_fpfh_feature(src_d, o3d.geometry.KDTreeSearchParamHybrid(radius=5 * voxel, max_nn=100))
        cache[model.name] = (src, src_d, f)
    return cache[model.name]


def opencv_fit(model, pts, cache):
    import cv2

    ppf = cv2.ppf_match_3d
    det, m = opencv_train(model, cache)
    scene = np.ascontiguousarray(pts.astype(np.float32))
    _, scene_n = ppf.computeNormalsPC3d(scene, 10, False, (0.0, 0.0, 1000.0))
    results = det.match(scene_n, 1.0 / 5.0, 0.05)
    if not results:
        return None
    icp = ppf.ICP(100, 0.005, 2.5, 8)
    top = results[: min(3, len(results))]
    _, top = icp.registerModelToScene(m, scene_n, top)
    best = min(top, key=lambda p: p.residual)
    pose = np.asarray(best.pose)
    return pose[:3, :3], pose[:3, 3]


def open3d_fit(model, pts, cache):
    import open3d as o3d

    voxel = 0.05 * model.diameter
    reg = o3d.pipelines.registration
    src, src_d, src_f = open3d_train(model, cache)
    dst = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    dst.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(12))
    dst.orient_normals_towards_camera_location(np.array([0.0, 0.0, 1000.0]))
    dst_d = dst.voxel_down_sample(voxel)
    dst_f = reg.compute_fpfh_feature(dst_d, o3d.geometry.KDTreeSearchParamHybrid(radius=5 * voxel, max_nn=100))
    res = reg.registration_ransac_based_on_feature_matching(
        src_d, dst_d, src_f, dst_f, True, 1.5 * voxel,
        reg.TransformationEstimationPointToPoint(False), 3,
        [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9), reg.CorrespondenceCheckerBasedOnDistance(1.5 * voxel)],
        reg.RANSACConvergenceCriteria(100000, 0.999),
    )
    icp = reg.registration_icp(src, dst, 0.5 * voxel, res.transformation, reg.TransformationEstimationPointToPlane())
    t = np.asarray(icp.transformation)
    return t[:3, :3], t[:3, 3]


# ---------------------------------------------------------------- scoring


class Tally:
    def __init__(self):
        self.n = self.correct = self.strict = self.type_ok = self.fitted = 0
        self.dt = []
        self.dr = []
        self.seconds = 0.0
        self.segments = 0

    def add(self, truth_model, rt, tt, pred_model, rp, tp):
        self.n += 1
        if rp is None:
            return
        self.fitted += 1
        h = truth_model.height
        dt = float(np.linalg.norm(tp - tt))
        if truth_model.symmetry is not None:
            dr = min(angle_deg(rt.T @ rp @ g) for g in truth_model.symmetry)
        else:
            dr = angle_deg(rt.T @ rp)
        adds = add_s(truth_model, rt, tt, rp, tp)
        self.correct += adds < 0.1 * h
        self.strict += dt < 0.05 * h and dr < 5.0
        self.type_ok += pred_model.name == truth_model.name
        self.dt.append(dt * 1000)
        self.dr.append(dr)

    def row(self, name):
        pct = lambda k, n: f"{100.0 * k / n:.1f} %" if n else "-"
        med = lambda v: f"{np.median(v):.1f}" if v else "-"
        per = f"{1000 * self.seconds / max(self.segments, 1):.0f}"
        return (f"| {name} | {self.n} | {pct(self.correct, self.n)} | {pct(self.strict, self.n)} | "
                f"{pct(self.type_ok, self.fitted)} | {med(self.dt)} | {med(self.dr)} | {self.seconds:.2f} | {per} |")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scenes", nargs="+")
    ap.add_argument("--catalog", default="assets/blocks/catalog.toml")
    ap.add_argument("--types", default="TP4,TP8")
    ap.add_argument("--blockscan", default="target/release/blockscan")
    ap.add_argument("--max-segments", type=int, default=0, help="per scene, 0 = all")
    ap.add_argument("--min-visible", type=float, default=0.3)
    ap.add_argument("--noise", type=float, default=0.015)
    ap.add_argument("--methods", default="blockscan,opencv,open3d")
    args = ap.parse_args()
    methods = args.methods.split(",")

    with open(args.catalog, "rb") as f:
        cat = tomllib.load(f)
    cat_dir = os.path.dirname(os.path.abspath(args.catalog))
    entries = {b["name"]: b for b in cat["block"]}
    types = [t.strip() for t in args.types.split(",")]
    models = {t: BlockModel(t, entries[t], cat_dir) for t in types}
    all_models = dict(models)
    tally = {m: Tally() for m in methods}
    caches = {"opencv": {}, "open3d": {}}
    tau = 2.5 * args.noise
    # Train the peers' models before timing (as blockscan's model build, done once).
    t0 = time.time()
    for model in models.values():
        if "opencv" in methods:
            opencv_train(model, caches["opencv"])
        if "open3d" in methods:
            open3d_train(model, caches["open3d"])
    print(f"peer model training {time.time() - t0:.1f} s (not counted below)", file=sys.stderr)

    for scene in args.scenes:
        xyz, inst, sensor = read_scene(scene)
        stem = scene[: -len(".ply")]
        with open(stem + ".truth.json") as f:
            truth = json.load(f)
        ids = sorted(i for i in set(inst.tolist()) if i >= 0)
        all_segments = len(ids)
        segs = {i: xyz[inst == i] for i in ids}
        tblocks = {b["id"]: b for b in truth["blocks"]}
        # Only blocks that count (enough of the surface covered) are given to the peers.
        def counted(i):
            tb = tblocks.get(i)
            if tb is None or tb["type"] not in all_models:
                return False
            return coverage(all_models[tb["type"]], np.array(tb["rotation"]), np.array(tb["position"]), segs[i]) >= args.min_visible
        ids = [i for i in ids if counted(i)]
        if args.max_segments:
            ids = ids[: args.max_segments]

        predicted = {m: {} for m in methods}
        if "blockscan" in methods:
            with tempfile.TemporaryDirectory() as tmp:
                out = os.path.join(tmp, "plan.json")
                t0 = time.time()
                r0 = os.times()
                cmd = [args.blockscan, "fit", scene, "--catalog", args.catalog, "--types", args.types, "--out", out]
                subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                r1 = os.times()
                tally["blockscan"].seconds += time.time() - t0
                tally["blockscan"].segments += all_segments
                print(f"{scene}: blockscan fit {time.time() - t0:.2f} s wall, "
                      f"{(r1.children_user - r0.children_user) + (r1.children_system - r0.children_system):.2f} s CPU", file=sys.stderr)
                with open(out) as f:
                    plan = json.load(f)
            for b in plan["blocks"]:
                predicted["blockscan"][b["id"]] = (b["type"], np.array(b["rotation"]), np.array(b["position"]))

        for m, fit in (("opencv", opencv_fit), ("open3d", open3d_fit)):
            if m not in methods:
                continue
            t0 = time.time()
            for i in ids:
                pts = segs[i]
                if len(pts) < 30:
                    continue
                c = pts.mean(axis=0)
                local = pts - c
                best = None
                for name, model in models.items():
                    try:
                        r = fit(model, local, caches[m])
                    except Exception as e:  # a peer failing on a segment counts as a miss
                        print(f"{m} segment {i} {name}: {e}", file=sys.stderr)
                        r = None
                    if r is None:
                        continue
                    score = fitness(model, r[0], r[1], local, tau)
                    if best is None or score > best[0]:
                        best = (score, name, r[0], r[1] + c)
                if best is not None:
                    predicted[m][i] = (best[1], best[2], best[3])
            tally[m].seconds += time.time() - t0
            tally[m].segments += len(ids)
            print(f"{scene}: {m} {time.time() - t0:.2f} s", file=sys.stderr)

        for i in ids:
            tb = tblocks.get(i)
            if tb is None or tb["type"] not in all_models:
                continue
            tm = all_models[tb["type"]]
            rt = np.array(tb["rotation"])
            tt = np.array(tb["position"])
            for m in methods:
                p = predicted[m].get(i)
                if p is None:
                    tally[m].add(tm, rt, tt, None, None, None)
                else:
                    tally[m].add(tm, rt, tt, all_models.get(p[0], tm), p[1], p[2])

    print()
    print(f"blocks with >= {100 * args.min_visible:.0f} % of the surface covered; candidates {args.types}")
    print()
    print("| method | blocks | correct (ADD-S < 0.1 H) | strictly correct | type accuracy | translation mm median | rotation deg median | total s | ms per segment |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    names = {"blockscan": "blockscan fit (PPF + ICP, 2 threads)", "opencv": "OpenCV PPF3DDetector + ICP (1 thread)",
             "open3d": "Open3D FPFH + RANSAC + ICP (1 thread)"}
    for m in methods:
        print(tally[m].row(names[m]))


if __name__ == "__main__":
    main()
