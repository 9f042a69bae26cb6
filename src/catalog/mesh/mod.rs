//! Indexed triangle meshes of block types: measures, checks, and PLY / OBJ / STL files.
//!
//! Vertices are f32 metres in the block's model frame (the centre of mass near the origin);
//! measures are computed in f64.

mod check;
mod error;
mod obj;
mod ply;
mod repair;
mod stl;

pub use check::MeshDefect;
pub use error::MeshError;
pub use obj::{read_obj, read_obj_bytes, write_obj};
pub use ply::{read_ply, read_ply_bytes, write_ply};
pub use repair::{MeshRepair, WELD_TOLERANCE_REL};
pub use stl::{read_stl, read_stl_bytes};

use glam::{DVec3, Vec3};
use std::path::Path;

/// An indexed triangle mesh; triangles are counter-clockwise seen from outside.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TriMesh {
    /// Vertex positions in metres, model frame.
    pub vertices: Vec<Vec3>,
    /// Vertex indices of each triangle.
    pub triangles: Vec<[u32; 3]>,
}

/// Mesh file formats, chosen by file extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MeshFormat {
    /// Stanford PLY, ascii or binary.
    Ply,
    /// Wavefront OBJ.
    Obj,
    /// STL, ascii or binary.
    Stl,
}

impl MeshFormat {
    /// The format named by `path`'s extension (case-insensitive), if any.
    pub fn from_path(path: &Path) -> Option<MeshFormat> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "ply" => Some(MeshFormat::Ply),
            "obj" => Some(MeshFormat::Obj),
            "stl" => Some(MeshFormat::Stl),
            _ => None,
        }
    }
}

/// Reads a mesh file, choosing the reader by extension (.ply, .obj, .stl). Coordinates are
/// taken as they are; scale them with [`TriMesh::scaled`] when the file is not in metres.
pub fn read_mesh(path: &Path) -> Result<TriMesh, MeshError> {
    let bytes = std::fs::read(path).map_err(|error| MeshError::Io {
        path: path.to_path_buf(),
        error,
    })?;
    read_mesh_bytes(path, &bytes)
}

/// Like [`read_mesh`] for bytes already read; `path` names the file in errors and picks the format.
pub fn read_mesh_bytes(path: &Path, bytes: &[u8]) -> Result<TriMesh, MeshError> {
    match MeshFormat::from_path(path) {
        Some(MeshFormat::Ply) => read_ply_bytes(path, bytes),
        Some(MeshFormat::Obj) => read_obj_bytes(path, bytes),
        Some(MeshFormat::Stl) => read_stl_bytes(path, bytes),
        None => Err(MeshError::UnknownFormat {
            path: path.to_path_buf(),
        }),
    }
}

impl TriMesh {
    /// The three corners of triangle `t` in f64; an out-of-range index (see
    /// [`Self::check_indices`]) reads as the origin rather than panicking.
    fn corners(&self, t: &[u32; 3]) -> [DVec3; 3] {
        t.map(|i| {
            self.vertices
                .get(i as usize)
                .map_or(DVec3::ZERO, |v| v.as_dvec3())
        })
    }

    /// The mesh with every vertex multiplied by `factor` (e.g. 0.001 for millimetres).
    pub fn scaled(mut self, factor: f64) -> TriMesh {
        for v in &mut self.vertices {
            *v = (v.as_dvec3() * factor).as_vec3();
        }
        self
    }

    /// The mesh moved by `offset`.
    pub fn translated(mut self, offset: Vec3) -> TriMesh {
        for v in &mut self.vertices {
            *v += offset;
        }
        self
    }

    /// Enclosed volume in m³ by the divergence theorem: positive when the triangles face outward.
    /// Meaningful only for a closed mesh.
    pub fn volume(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = self.corners(t);
                a.dot(b.cross(c)) / 6.0
            })
            .sum()
    }

    /// Total area of the triangles in m².
    pub fn surface_area(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = self.corners(t);
                0.5 * (b - a).cross(c - a).length()
            })
            .sum()
    }

    /// Centre of the enclosed volume (the centre of mass of a homogeneous block), or the
    /// vertex mean when the volume is zero.
    pub fn centroid(&self) -> DVec3 {
        let mut sum = DVec3::ZERO;
        let mut vol = 0.0;
        for t in &self.triangles {
            let [a, b, c] = self.corners(t);
            let v = a.dot(b.cross(c)) / 6.0;
            sum += (a + b + c) * (v / 4.0);
            vol += v;
        }
        if vol.abs() > 0.0 {
            sum / vol
        } else if self.vertices.is_empty() {
            DVec3::ZERO
        } else {
            self.vertices.iter().map(|v| v.as_dvec3()).sum::<DVec3>() / self.vertices.len() as f64
        }
    }

    /// Second moments of the volume about `origin` (∫ x xᵀ dV, 3×3, row-major), for a closed mesh.
    pub fn second_moments(&self, origin: DVec3) -> [[f64; 3]; 3] {
        let mut m = [[0.0; 3]; 3];
        for t in &self.triangles {
            let [a, b, c] = self.corners(t).map(|p| p - origin);
            let det = a.dot(b.cross(c));
            // ∫ over the tetrahedron (0, a, b, c) of x_i x_j = det/120 · (Σ_k p_ki p_kj + (Σ p)_i (Σ p)_j).
            let s = a + b + c;
            for i in 0..3 {
                for j in 0..3 {
                    let sum_pp = a[i] * a[j] + b[i] * b[j] + c[i] * c[j];
                    m[i][j] += det / 120.0 * (sum_pp + s[i] * s[j]);
                }
            }
        }
        m
    }

    /// Axis-aligned bounds (min, max) of the vertices; `None` for an empty mesh.
    pub fn bounds(&self) -> Option<(Vec3, Vec3)> {
        let first = *self.vertices.first()?;
        Some(
            self.vertices
                .iter()
                .fold((first, first), |(lo, hi), &v| (lo.min(v), hi.max(v))),
        )
    }

    /// Height in metres: the extent along the model z-axis. For the parametric tetrapod
    /// (one leg up, three standing on the ground) this is the standing height H of the
    /// rule "volume ≈ 0.28 H³"; for the Dolos-like block (shank along z) it is the overall
    /// length C.
    pub fn height(&self) -> f64 {
        self.bounds().map_or(0.0, |(lo, hi)| f64::from(hi.z - lo.z))
    }

    /// Largest distance of a vertex from the model origin (m): the radius of the bounding
    /// sphere about the origin. Larger than half the [`Self::diameter`] where the origin
    /// is not the centre of the smallest enclosing sphere (the shipped tetrapods' tips lie
    /// 1.08 × half their diameter from their centre).
    pub fn radius(&self) -> f64 {
        self.vertices.iter().map(|v| f64::from(v.length())).fold(0.0, f64::max)
    }

    /// Diameter in metres: the largest distance between two vertices. Exact, by a
    /// branch-and-bound search around the vertex mean: block meshes (tips, corners) prune
    /// to a small fraction of the pairs; a sphere-like mesh degrades to all n² pairs.
    pub fn diameter(&self) -> f64 {
        let n = self.vertices.len();
        if n < 2 {
            return 0.0;
        }
        let pts: Vec<DVec3> = self.vertices.iter().map(|v| v.as_dvec3()).collect();
        let mean = pts.iter().sum::<DVec3>() / n as f64;
        let mut order: Vec<(f64, usize)> = pts
            .iter()
            .enumerate()
            .map(|(i, p)| (p.distance(mean), i))
            .collect();
        order.sort_by(|a, b| b.0.total_cmp(&a.0));
        let mut best = 0.0_f64;
        for (k, &(ri, i)) in order.iter().enumerate() {
            if 2.0 * ri <= best {
                break;
            }
            for &(rj, j) in &order[k + 1..] {
                if ri + rj <= best {
                    break;
                }
                best = best.max(pts[i].distance(pts[j]));
            }
        }
        best
    }

    /// The unit normal of triangle `t` (zero for a degenerate one).
    pub fn triangle_normal(&self, t: usize) -> Vec3 {
        match self.triangles.get(t) {
            Some(tri) => {
                let [a, b, c] = self.corners(tri);
                (b - a).cross(c - a).normalize_or_zero().as_vec3()
            }
            None => Vec3::ZERO,
        }
    }
}

/// Checks that a decoded vertex is finite and stores it as f32.
fn finite_vertex(path: &Path, place: String, p: [f64; 3]) -> Result<Vec3, MeshError> {
    if p.iter().all(|c| c.is_finite() && c.abs() < 1e30) {
        Ok(Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32))
    } else {
        Err(MeshError::parse(
            path,
            place,
            format!("non-finite vertex coordinate {p:?}"),
        ))
    }
}

/// Fan-triangulates a polygon (already range-checked indices) into `out`.
fn fan(
    path: &Path,
    place: String,
    polygon: &[u32],
    out: &mut Vec<[u32; 3]>,
) -> Result<(), MeshError> {
    if polygon.len() < 3 {
        return Err(MeshError::parse(
            path,
            place,
            format!(
                "a face needs 3 or more vertices, this one has {}",
                polygon.len()
            ),
        ));
    }
    for k in 1..polygon.len() - 1 {
        out.push([polygon[0], polygon[k], polygon[k + 1]]);
    }
    Ok(())
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A unit cube [0,1]³ with outward triangles.
    pub(crate) fn cube() -> TriMesh {
        let vertices = (0..8)
            .map(|i| Vec3::new((i & 1) as f32, ((i >> 1) & 1) as f32, ((i >> 2) & 1) as f32))
            .collect();
        let quads = [
            [0, 2, 3, 1], // z = 0, normal -z
            [4, 5, 7, 6], // z = 1
            [0, 1, 5, 4], // y = 0
            [2, 6, 7, 3], // y = 1
            [0, 4, 6, 2], // x = 0
            [1, 3, 7, 5], // x = 1
        ];
        let triangles = quads
            .iter()
            .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
            .collect();
        TriMesh {
            vertices,
            triangles,
        }
    }

    #[test]
    fn cube_measures() {
        let m = cube();
        assert!((m.volume() - 1.0).abs() < 1e-12);
        assert!((m.surface_area() - 6.0).abs() < 1e-12);
        assert!(m.centroid().distance(DVec3::splat(0.5)) < 1e-12);
        assert!((m.height() - 1.0).abs() < 1e-12);
        assert!((m.diameter() - 3f64.sqrt()).abs() < 1e-6);
        let s = m.second_moments(DVec3::splat(0.5));
        assert!((s[0][0] - 1.0 / 12.0).abs() < 1e-12);
        assert!(s[0][1].abs() < 1e-12);
        let big = cube().scaled(1000.0);
        assert!((big.volume() - 1e9).abs() < 1.0);
    }

    #[test]
    fn diameter_matches_brute_force() {
        let m = crate::catalog::parametric::tetrapod(2.0);
        let mut best = 0.0_f64;
        for a in &m.vertices {
            for b in &m.vertices {
                best = best.max(f64::from(a.distance(*b)));
            }
        }
        assert!((m.diameter() - best).abs() < 1e-5);
    }
}
