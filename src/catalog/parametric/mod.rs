//! Block meshes made by code: the [`tetrapod`] and a [`dolos`]-like block.
//!
//! Both are built as one closed, consistently outward-oriented surface: the pieces
//! (legs, shank, flukes) are cut along their exact mutual intersection curves, and the
//! vertices on those curves are created once and shared by both sides, so no edge is
//! left open and no triangle is doubled. Every vertex lies exactly on the ideal surface,
//! and the vertex sets are invariant under the shapes' rotation groups (the tessellation
//! is symmetric, not just the shape).

mod dolos;
mod tetrapod;

pub use dolos::{DOLOS_STANDARD, DolosProportions, dolos, dolos_with};
pub use tetrapod::{TETRAPOD_SPM, TetrapodProportions, tetrapod, tetrapod_with};

use super::TriMesh;
use glam::DVec3;

/// Accumulates vertices (f64) and triangles while a shape is built.
#[derive(Default)]
struct Builder {
    vertices: Vec<DVec3>,
    triangles: Vec<[u32; 3]>,
}

impl Builder {
    fn vertex(&mut self, p: DVec3) -> u32 {
        self.vertices.push(p);
        (self.vertices.len() - 1) as u32
    }

    fn triangle(&mut self, a: u32, b: u32, c: u32) {
        self.triangles.push([a, b, c]);
    }

    /// Triangulates the strip between two polylines `p` and `q` whose vertices carry a
    /// parameter along the strip (ascending in each). The triangles face the side of
    /// (direction of increasing parameter) × (direction from `p` to `q`).
    fn zip(&mut self, p: &[(u32, f64)], q: &[(u32, f64)]) {
        let (mut i, mut j) = (0, 0);
        while i + 1 < p.len() || j + 1 < q.len() {
            let advance_p = if i + 1 >= p.len() {
                false
            } else if j + 1 >= q.len() {
                true
            } else {
                p[i + 1].1 <= q[j + 1].1
            };
            if advance_p {
                self.triangle(p[i].0, p[i + 1].0, q[j].0);
                i += 1;
            } else {
                self.triangle(p[i].0, q[j + 1].0, q[j].0);
                j += 1;
            }
        }
    }

    /// A fan from a new centre vertex over a closed ring, facing the side given by the
    /// ring's order (counter-clockwise seen from outside).
    fn cap(&mut self, centre: DVec3, ring: &[u32]) {
        let c = self.vertex(centre);
        for k in 0..ring.len() {
            self.triangle(c, ring[k], ring[(k + 1) % ring.len()]);
        }
    }

    fn finish(self, scale: f64) -> TriMesh {
        TriMesh {
            vertices: self
                .vertices
                .iter()
                .map(|&v| (v * scale).as_vec3())
                .collect(),
            triangles: self.triangles,
        }
    }
}

/// The extent along z of a set of points.
fn z_extent(points: &[DVec3]) -> f64 {
    let (lo, hi) = points
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p.z), hi.max(p.z))
        });
    hi - lo
}
