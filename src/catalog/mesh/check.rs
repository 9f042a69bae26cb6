//! Closed-surface checks: indices in range, no degenerate triangles, every edge shared by
//! exactly two triangles that traverse it in opposite directions.

use super::TriMesh;
use std::collections::HashMap;

/// Why a mesh is not a closed, consistently oriented surface.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum MeshDefect {
    /// No triangles at all.
    #[error("no triangles")]
    Empty,
    /// A triangle names a vertex that does not exist.
    #[error("triangle {triangle} names vertex {index}, but there are only {vertices} vertices")]
    IndexOutOfRange {
        /// The triangle's position in the list.
        triangle: usize,
        /// The bad index.
        index: u32,
        /// How many vertices the mesh has.
        vertices: usize,
    },
    /// Triangles with a repeated corner or (almost) zero area.
    #[error(
        "{count} degenerate triangles (repeated corner or zero area), the first is triangle {first}"
    )]
    Degenerate {
        /// How many.
        count: usize,
        /// The first one's position in the list.
        first: usize,
    },
    /// Edges used by only one triangle: the surface has holes.
    #[error("not watertight: {count} boundary edges")]
    BoundaryEdges {
        /// How many.
        count: usize,
    },
    /// Edges used by more than two triangles.
    #[error("not a manifold: {count} edges shared by more than two triangles")]
    NonManifoldEdges {
        /// How many.
        count: usize,
    },
    /// Edges whose two triangles run the same way: normals flip across them.
    #[error(
        "inconsistent orientation: {count} edges where neighbouring triangles face opposite ways"
    )]
    InconsistentOrientation {
        /// How many.
        count: usize,
    },
}

impl TriMesh {
    /// Checks that every triangle names existing vertices.
    pub fn check_indices(&self) -> Result<(), MeshDefect> {
        let n = self.vertices.len();
        for (t, tri) in self.triangles.iter().enumerate() {
            if let Some(&index) = tri.iter().find(|&&i| i as usize >= n) {
                return Err(MeshDefect::IndexOutOfRange {
                    triangle: t,
                    index,
                    vertices: n,
                });
            }
        }
        Ok(())
    }

    /// Checks that the mesh is a closed, consistently oriented 2-manifold surface (several
    /// closed pieces are allowed) without degenerate triangles. Outward orientation is not
    /// checked here: see [`TriMesh::volume`] (positive when outward).
    pub fn check_watertight(&self) -> Result<(), MeshDefect> {
        if self.triangles.is_empty() {
            return Err(MeshDefect::Empty);
        }
        self.check_indices()?;
        self.check_degenerate()?;
        // Directed edge -> number of triangles using it in that direction.
        let mut directed: HashMap<(u32, u32), u32> =
            HashMap::with_capacity(self.triangles.len() * 3);
        for t in &self.triangles {
            for k in 0..3 {
                *directed.entry((t[k], t[(k + 1) % 3])).or_insert(0) += 1;
            }
        }
        let (mut boundary, mut non_manifold, mut flipped) = (0, 0, 0);
        for (&(a, b), &forward) in &directed {
            let backward = directed.get(&(b, a)).copied().unwrap_or(0);
            if a > b && backward > 0 {
                continue; // counted from the other direction
            }
            match forward + backward {
                1 => boundary += 1,
                2 if forward == 1 => {}
                2 => flipped += 1,
                _ => non_manifold += 1,
            }
        }
        if boundary > 0 {
            Err(MeshDefect::BoundaryEdges { count: boundary })
        } else if non_manifold > 0 {
            Err(MeshDefect::NonManifoldEdges {
                count: non_manifold,
            })
        } else if flipped > 0 {
            Err(MeshDefect::InconsistentOrientation { count: flipped })
        } else {
            Ok(())
        }
    }

    /// Whether [`TriMesh::check_watertight`] passes.
    pub fn watertight(&self) -> bool {
        self.check_watertight().is_ok()
    }

    fn check_degenerate(&self) -> Result<(), MeshDefect> {
        let Some((lo, hi)) = self.bounds() else {
            return Ok(());
        };
        let scale = f64::from((hi - lo).length()).max(f64::MIN_POSITIVE);
        let min_double_area = 1e-12 * scale * scale;
        let mut count = 0;
        let mut first = None;
        for (i, t) in self.triangles.iter().enumerate() {
            let [a, b, c] = t.map(|k| self.vertices[k as usize].as_dvec3());
            let repeated = t[0] == t[1] || t[1] == t[2] || t[0] == t[2];
            if repeated || (b - a).cross(c - a).length() <= min_double_area {
                count += 1;
                first.get_or_insert(i);
            }
        }
        match first {
            Some(first) => Err(MeshDefect::Degenerate { count, first }),
            None => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::cube;
    use super::*;

    #[test]
    fn cube_is_watertight() {
        assert_eq!(cube().check_watertight(), Ok(()));
    }

    #[test]
    fn missing_triangle_gives_boundary_edges() {
        let mut m = cube();
        m.triangles.pop();
        assert_eq!(
            m.check_watertight(),
            Err(MeshDefect::BoundaryEdges { count: 3 })
        );
    }

    #[test]
    fn flipped_triangle_is_inconsistent() {
        let mut m = cube();
        m.triangles[0].swap(1, 2);
        assert!(matches!(
            m.check_watertight(),
            Err(MeshDefect::InconsistentOrientation { .. })
        ));
    }

    #[test]
    fn degenerate_and_bad_index() {
        let mut m = cube();
        m.triangles.push([0, 0, 1]);
        assert!(matches!(
            m.check_watertight(),
            Err(MeshDefect::Degenerate {
                count: 1,
                first: 12
            })
        ));
        let mut m = cube();
        m.triangles[3][1] = 99;
        assert!(matches!(
            m.check_watertight(),
            Err(MeshDefect::IndexOutOfRange { index: 99, .. })
        ));
        assert_eq!(
            TriMesh::default().check_watertight(),
            Err(MeshDefect::Empty)
        );
    }
}
