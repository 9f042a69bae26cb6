//! Volume overlap of two posed blocks: how deep the surface of one reaches inside the
//! solid of the other (parry's oriented triangle mesh tells inside from outside).

use glam::Vec3;
use parry3d::query::PointQuery;
use parry3d::shape::{TriMesh, TriMeshFlags};

/// A block mesh as a solid for inside tests; `None` when the mesh is not a valid one.
pub fn solid(vertices: &[Vec3], triangles: &[[u32; 3]]) -> Option<TriMesh> {
    TriMesh::with_flags(vertices.to_vec(), triangles.to_vec(), TriMeshFlags::ORIENTED).ok()
}

/// The deepest point of `samples` (surface samples of block A, in A's frame) inside
/// `solid_b` (block B's mesh, in B's frame), where `a_to_b` carries A's frame into B's:
/// 0 when A's surface stays outside B.
pub fn penetration_depth(samples: &[(Vec3, Vec3)], a_to_b: impl Fn(Vec3) -> Vec3, solid_b: &TriMesh) -> f32 {
    let mut deepest = 0.0f32;
    for (p, _) in samples {
        let q = a_to_b(*p);
        let proj = solid_b.project_local_point(q, false);
        if proj.is_inside {
            deepest = deepest.max(proj.point.distance(q));
        }
    }
    deepest
}
