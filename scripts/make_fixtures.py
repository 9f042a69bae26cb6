#!/usr/bin/env python3
"""Generate small point-cloud fixtures written by *other* tools than blockscan.

Rerun with (after creating the venv, see scripts/requirements.txt):

    python3 -m venv scripts/.venv
    scripts/.venv/bin/pip install -r scripts/requirements.txt
    scripts/.venv/bin/python scripts/make_fixtures.py

open3d needs the system library libusb-1.0-0 (apt-get install -y libusb-1.0-0).

Everything is seeded, so a rerun with the same pinned versions writes
byte-identical files (the LAS creation date is fixed too).  Output goes to
tests/fixtures/ together with tests/fixtures/expected.json, whose bounds are
computed by reading each file back with an independent reader (plyfile for
PLY, laspy for LAS/LAZ, numpy for text), i.e. from the values actually
stored: scaled LAS coordinates, float32 values for float32 PLY, and the
parsed text for ASCII files.
"""

from __future__ import annotations

import datetime
import json
import os
import sys
from importlib.metadata import version
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "tests" / "fixtures"
REL = Path("tests") / "fixtures"
SEED = 20240611
MAX_BYTES = 100 * 1024

# Survey-size origin, like UTM / JGD2011 plane-rectangular coordinates.
SURVEY_X = 531_250.0
SURVEY_Y = 3_912_480.0


def survey_points(rng: np.random.Generator, n: int) -> np.ndarray:
    """n x 3 float64, x ~ 5.3e5, y ~ 3.9e6, z in -15..+8 m, mm resolution."""
    x = SURVEY_X + rng.uniform(0.0, 120.0, n)
    y = SURVEY_Y + rng.uniform(0.0, 80.0, n)
    # Gentle terrain plus noise, clipped into -15..+8.
    z = -3.5 + 6.0 * np.sin((x - SURVEY_X) / 17.0) * np.cos((y - SURVEY_Y) / 23.0)
    z = z + rng.normal(0.0, 1.5, n)
    z = np.clip(z, -15.0, 8.0)
    # Put one point on each z extreme so the range is really -15..+8.
    z[0], z[1] = -15.0, 8.0
    pts = np.column_stack([x, y, z])
    return np.round(pts, 3)


def local_points(rng: np.random.Generator, n: int, half: float = 5.0) -> np.ndarray:
    """n x 3 float64 small local coordinates in [-half, half]."""
    return rng.uniform(-half, half, (n, 3))


def bounds(xyz: np.ndarray) -> tuple[list[float], list[float]]:
    xyz = np.asarray(xyz, dtype=np.float64)
    return [float(v) for v in xyz.min(axis=0)], [float(v) for v in xyz.max(axis=0)]


def entry(name: str, fmt: str, xyz: np.ndarray, writer: str) -> dict:
    mn, mx = bounds(xyz)
    return {
        "path": str(REL / name),
        "format": fmt,
        "points": int(len(xyz)),
        "min": mn,
        "max": mx,
        "writer": writer,
    }


# ---------------------------------------------------------------- PLY -----

def ply_xyz_readback(path: Path) -> np.ndarray:
    """x, y, z of the vertex element as stored (declared dtype), as float64."""
    from plyfile import PlyData

    v = PlyData.read(str(path))["vertex"]
    # .astype(float64) of a float32 array is exact, so these are the float32 values.
    return np.column_stack([np.asarray(v[c]).astype(np.float64) for c in ("x", "y", "z")])


def write_open3d(rng: np.random.Generator, files: list) -> None:
    import open3d as o3d

    writer = f"open3d {o3d.__version__}"

    # ASCII: open3d (rply) prints doubles with a short %g-style format, so
    # use small local coordinates where that loses little.
    n = 600
    xyz = local_points(rng, n, 4.0)
    nrm = rng.normal(size=(n, 3))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    col = rng.uniform(0.0, 1.0, (n, 3))
    pcd = o3d.geometry.PointCloud()
    pcd.points = o3d.utility.Vector3dVector(xyz)
    pcd.normals = o3d.utility.Vector3dVector(nrm)
    pcd.colors = o3d.utility.Vector3dVector(col)
    p = OUT / "o3d_ascii.ply"
    ok = o3d.io.write_point_cloud(str(p), pcd, write_ascii=True, compressed=False)
    assert ok, p
    files.append(entry(p.name, "ply", ply_xyz_readback(p), writer))

    # Binary: survey-size coordinates (open3d stores double x, y, z).
    n = 1200
    xyz = survey_points(rng, n)
    nrm = rng.normal(size=(n, 3))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    col = rng.uniform(0.0, 1.0, (n, 3))
    pcd = o3d.geometry.PointCloud()
    pcd.points = o3d.utility.Vector3dVector(xyz)
    pcd.normals = o3d.utility.Vector3dVector(nrm)
    pcd.colors = o3d.utility.Vector3dVector(col)
    p = OUT / "o3d_binary.ply"
    ok = o3d.io.write_point_cloud(str(p), pcd, write_ascii=False, compressed=False)
    assert ok, p
    files.append(entry(p.name, "ply", ply_xyz_readback(p), writer))


def write_plyfile(rng: np.random.Generator, files: list) -> None:
    from plyfile import PlyData, PlyElement

    writer = f"plyfile {version('plyfile')}"

    # float32 little endian, properties in an unusual order.
    n = 2000
    xyz = local_points(rng, n, 12.5).astype(np.float32)
    dt = [
        ("intensity", "<f4"),
        ("z", "<f4"),
        ("red", "u1"),
        ("x", "<f4"),
        ("y", "<f4"),
        ("green", "u1"),
        ("blue", "u1"),
    ]
    a = np.empty(n, dtype=dt)
    a["x"], a["y"], a["z"] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    a["intensity"] = rng.uniform(0.0, 1.0, n).astype(np.float32)
    rgb = rng.integers(0, 256, (n, 3), dtype=np.uint8)
    a["red"], a["green"], a["blue"] = rgb[:, 0], rgb[:, 1], rgb[:, 2]
    p = OUT / "plyfile_float_le.ply"
    PlyData(
        [PlyElement.describe(a, "vertex")],
        text=False,
        byte_order="<",
        comments=["written by plyfile for blockscan tests", "property order is deliberate"],
    ).write(str(p))
    files.append(entry(p.name, "ply", ply_xyz_readback(p), writer))

    # float64 big endian, survey-size coordinates.
    n = 1500
    xyz = survey_points(rng, n)
    a = np.empty(n, dtype=[("x", ">f8"), ("y", ">f8"), ("z", ">f8")])
    a["x"], a["y"], a["z"] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    p = OUT / "plyfile_double_be.ply"
    PlyData([PlyElement.describe(a, "vertex")], text=False, byte_order=">").write(str(p))
    files.append(entry(p.name, "ply", ply_xyz_readback(p), writer))

    # ASCII mesh: a 20 x 20 height-field grid with triangle faces.
    k = 20
    gx, gy = np.meshgrid(np.linspace(-2.0, 2.0, k), np.linspace(-1.5, 1.5, k))
    gz = 0.25 * np.sin(gx * 1.7) * np.cos(gy * 2.1) + rng.normal(0.0, 0.01, gx.shape)
    v = np.empty(k * k, dtype=[("x", "f4"), ("y", "f4"), ("z", "f4")])
    v["x"], v["y"], v["z"] = gx.ravel(), gy.ravel(), gz.ravel()
    tris = []
    for r in range(k - 1):
        for c in range(k - 1):
            i = r * k + c
            tris.append([i, i + 1, i + k])
            tris.append([i + 1, i + k + 1, i + k])
    f = np.empty(len(tris), dtype=[("vertex_indices", "O")])
    f["vertex_indices"] = [np.array(t, dtype=np.int32) for t in tris]
    p = OUT / "plyfile_ascii_faces.ply"
    PlyData(
        [
            PlyElement.describe(v, "vertex"),
            PlyElement.describe(f, "face", val_types={"vertex_indices": "i4"}, len_types={"vertex_indices": "u1"}),
        ],
        text=True,
        comments=["height-field mesh; a point-cloud reader must ignore the faces"],
    ).write(str(p))
    files.append(entry(p.name, "ply", ply_xyz_readback(p), writer))


# ---------------------------------------------------------------- LAS -----

FIXED_DATE = datetime.date(2024, 6, 11)


def las_fill(las, rng: np.random.Generator, xyz: np.ndarray, rgb: bool) -> None:
    n = len(xyz)
    las.x = xyz[:, 0]
    las.y = xyz[:, 1]
    las.z = xyz[:, 2]
    las.intensity = rng.integers(0, 65536, n, dtype=np.uint16)
    las.classification = rng.choice(np.array([1, 2, 3, 5, 6, 9], dtype=np.uint8), n)
    las.return_number = np.ones(n, dtype=np.uint8)
    las.number_of_returns = np.ones(n, dtype=np.uint8)
    las.gps_time = np.sort(rng.uniform(3.0e8, 3.0e8 + 60.0, n))
    if rgb:
        c = rng.integers(0, 256, (n, 3), dtype=np.uint16) * 257
        las.red, las.green, las.blue = c[:, 0], c[:, 1], c[:, 2]


def las_readback(path: Path) -> np.ndarray:
    import laspy

    las = laspy.read(str(path))
    return np.column_stack([np.asarray(las.x), np.asarray(las.y), np.asarray(las.z)])


def write_laspy(rng: np.random.Generator, files: list) -> None:
    import laspy

    base = f"laspy {laspy.__version__}"

    def header(fmt: int, ver: str, offsets) -> "laspy.LasHeader":
        h = laspy.LasHeader(point_format=fmt, version=ver)
        h.scales = np.array([0.001, 0.001, 0.001])
        h.offsets = np.array(offsets, dtype=np.float64)
        h.date = FIXED_DATE
        h.system_identifier = "blockscan fixtures"
        h.generating_software = base
        return h

    # LAS 1.2, point format 3 (GPS time + RGB), survey-size coordinates.
    n = 2000
    xyz = survey_points(rng, n)
    h = header(3, "1.2", [SURVEY_X, SURVEY_Y, 0.0])
    las = laspy.LasData(h)
    las_fill(las, rng, xyz, rgb=True)
    p = OUT / "laspy_v12.las"
    las.write(str(p))
    files.append(entry(p.name, "las", las_readback(p), base))

    # LAS 1.4, point format 6, small local coordinates (negative too).
    n = 1800
    xyz = np.round(local_points(rng, n, 25.0), 3)
    h = header(6, "1.4", [0.0, 0.0, 0.0])
    las = laspy.LasData(h)
    las_fill(las, rng, xyz, rgb=False)
    p = OUT / "laspy_v14.las"
    las.write(str(p))
    files.append(entry(p.name, "las", las_readback(p), base))

    # LAZ (LAS 1.4, point format 7 = 6 + RGB), compressed with lazrs.
    n = 2000
    xyz = survey_points(rng, n)
    h = header(7, "1.4", [SURVEY_X, SURVEY_Y, 0.0])
    las = laspy.LasData(h)
    las_fill(las, rng, xyz, rgb=True)
    p = OUT / "laspy_v14.laz"
    las.write(str(p), laz_backend=laspy.LazBackend.Lazrs)
    files.append(entry(p.name, "laz", las_readback(p), f"{base} + lazrs {version('lazrs')}"))


# --------------------------------------------------------------- text -----

def write_text(rng: np.random.Generator, files: list) -> None:
    writer = f"numpy {np.__version__}"

    # Comma separated with header, survey-size coordinates.
    n = 1000
    xyz = survey_points(rng, n)
    inten = rng.integers(0, 4096, n)
    p = OUT / "numpy_comma.csv"
    with open(p, "w", newline="\n") as fh:
        fh.write("x,y,z,intensity\n")
        np.savetxt(fh, np.column_stack([xyz, inten]), fmt=["%.3f", "%.3f", "%.3f", "%d"], delimiter=",")
    back = np.loadtxt(p, delimiter=",", skiprows=1)
    files.append(entry(p.name, "xyz", back[:, :3], writer))

    # Whitespace separated, no header, local coordinates.
    n = 1500
    xyz = local_points(rng, n, 50.0)
    p = OUT / "numpy_space.xyz"
    with open(p, "w", newline="\n") as fh:
        np.savetxt(fh, xyz, fmt="%.3f", delimiter=" ")
    back = np.loadtxt(p)
    files.append(entry(p.name, "xyz", back[:, :3], writer))

    # Semicolon separated with header, survey-size coordinates.
    n = 800
    xyz = survey_points(rng, n)
    inten = rng.integers(0, 256, n)
    p = OUT / "numpy_semicolon.txt"
    with open(p, "w", newline="\n") as fh:
        fh.write("X;Y;Z;Intensity\n")
        np.savetxt(fh, np.column_stack([xyz, inten]), fmt=["%.3f", "%.3f", "%.3f", "%d"], delimiter=";")
    back = np.loadtxt(p, delimiter=";", skiprows=1)
    files.append(entry(p.name, "xyz", back[:, :3], writer))


def main() -> int:
    OUT.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(SEED)
    files: list[dict] = []
    write_open3d(rng, files)
    write_plyfile(rng, files)
    write_laspy(rng, files)
    write_text(rng, files)

    too_big = []
    for f in files:
        size = os.path.getsize(ROOT / f["path"])
        print(f"{f['path']:40s} {f['points']:5d} pts {size:7d} B  {f['writer']}")
        if size >= MAX_BYTES:
            too_big.append(f["path"])
    with open(OUT / "expected.json", "w", newline="\n") as fh:
        json.dump({"files": files}, fh, indent=2)
        fh.write("\n")
    print(f"wrote {OUT / 'expected.json'}")
    if too_big:
        print("fixtures over 100 KB: " + ", ".join(too_big), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
