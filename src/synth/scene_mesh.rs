//! All posed block meshes and the ground in one triangle mesh with a BVH (parry), for
//! the sensors' ray casts; every triangle knows the block it belongs to.

use super::stack::PlacedBlock;
use crate::catalog::TriMesh;
use glam::Vec3;
use parry3d::query::{Ray, RayCast};

/// Instance id of ground points.
pub const GROUND: i32 = -1;

/// What a ray hit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Distance along the (unit) ray.
    pub range: f32,
    /// The surface point.
    pub point: Vec3,
    /// Outward normal of the triangle hit.
    pub normal: Vec3,
    /// Block instance id, or [`GROUND`].
    pub instance: i32,
}

/// The measured surface of a scene.
pub struct SceneMesh {
    mesh: parry3d::shape::TriMesh,
    normals: Vec<Vec3>,
    instance: Vec<i32>,
}

impl SceneMesh {
    /// Joins the ground and the posed blocks (`(instance id, model mesh, pose)`).
    pub fn new(ground: &TriMesh, blocks: &[(i32, &TriMesh, PlacedBlock)]) -> Result<SceneMesh, String> {
        let mut vertices: Vec<Vec3> = ground.vertices.clone();
        let mut triangles: Vec<[u32; 3]> = ground.triangles.clone();
        let mut instance = vec![GROUND; ground.triangles.len()];
        for (id, mesh, pose) in blocks {
            let base = vertices.len() as u32;
            vertices.extend(mesh.vertices.iter().map(|&v| pose.world_from_block(v)));
            triangles.extend(mesh.triangles.iter().map(|t| [t[0] + base, t[1] + base, t[2] + base]));
            instance.extend(std::iter::repeat_n(*id, mesh.triangles.len()));
        }
        let normals = triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| vertices[i as usize]);
                (b - a).cross(c - a).normalize_or_zero()
            })
            .collect();
        let mesh = parry3d::shape::TriMesh::new(vertices, triangles).map_err(|e| format!("scene mesh: {e}"))?;
        Ok(SceneMesh { mesh, normals, instance })
    }

    /// First surface along the ray from `origin` in unit direction `dir`, within `max_range`.
    pub fn cast(&self, origin: Vec3, dir: Vec3, max_range: f32) -> Option<Hit> {
        let hit = self.mesh.cast_local_ray_and_get_normal(&Ray::new(origin, dir), max_range, false)?;
        let tri = hit.subshape as usize;
        let normal = self.normals.get(tri).copied().unwrap_or(hit.normal);
        let instance = self.instance.get(tri).copied().unwrap_or(GROUND);
        Some(Hit { range: hit.time_of_impact, point: origin + dir * hit.time_of_impact, normal, instance })
    }

    /// True when nothing lies between the surface point `from` (nudged off the surface
    /// along `normal`) and `to`.
    pub fn sees(&self, from: Vec3, normal: Vec3, to: Vec3) -> bool {
        let start = from + normal * 2e-3;
        let d = to - start;
        let len = d.length();
        if len <= 1e-6 {
            return true;
        }
        self.mesh.cast_local_ray(&Ray::new(start, d / len), len, false).is_none()
    }
}
