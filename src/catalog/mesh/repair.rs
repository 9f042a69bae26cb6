//! Repairs that leave a mesh's shape as it is, for meshes as CAD exports and boolean unions
//! write them: coincident vertices merged, triangles collapsed by the merge and duplicate
//! faces dropped, zero-area slivers removed by flipping their longest edge, and a surface
//! wound inside out turned the right way. What cannot be made a closed surface this way is
//! left for [`TriMesh::check_watertight`] to refuse.

use super::TriMesh;
use glam::{DVec3, Vec3};
use std::collections::{HashMap, HashSet};

/// Vertices closer than this share of the mesh's diameter are merged, and triangles thinner
/// than it (height over their longest edge) count as slivers.
pub const WELD_TOLERANCE_REL: f64 = 1e-6;

/// What [`TriMesh::repair`] changed.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct MeshRepair {
    /// Vertices merged into another within the tolerance.
    pub merged_vertices: usize,
    /// Vertices no triangle used, dropped.
    pub unused_vertices: usize,
    /// Triangles with a repeated corner after merging, dropped.
    pub collapsed_triangles: usize,
    /// Faces repeating another (same corners), dropped; a face and its reverse are both
    /// dropped (a sheet of no volume).
    pub duplicate_faces: usize,
    /// Zero-area slivers removed by flipping their longest edge into the neighbour.
    pub flipped_slivers: usize,
    /// Zero-area slivers that could not be removed (no neighbour across the longest edge).
    pub remaining_slivers: usize,
    /// Whether every triangle was reversed (the surface faced inwards).
    pub reversed: bool,
}

impl MeshRepair {
    /// Whether nothing was changed.
    pub fn is_empty(&self) -> bool {
        *self == MeshRepair::default()
    }
}

impl std::fmt::Display for MeshRepair {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mut parts = Vec::new();
        let mut add = |n: usize, what: &str| {
            if n > 0 {
                parts.push(format!("{n} {what}"));
            }
        };
        add(self.merged_vertices, "coincident vertices merged");
        add(self.unused_vertices, "unused vertices dropped");
        add(self.collapsed_triangles, "collapsed triangles dropped");
        add(self.duplicate_faces, "duplicate faces dropped");
        add(self.flipped_slivers, "zero-area slivers flipped away");
        add(self.remaining_slivers, "zero-area slivers left");
        if self.reversed {
            parts.push("winding reversed (it faced inwards)".to_string());
        }
        if parts.is_empty() { write!(f, "nothing to repair") } else { write!(f, "{}", parts.join(", ")) }
    }
}

impl TriMesh {
    /// Repairs the mesh in place without changing its shape (see the module doc) and says
    /// what it did. Out-of-range indices are left for [`TriMesh::check_indices`].
    pub fn repair(&mut self) -> MeshRepair {
        let mut report = MeshRepair::default();
        if self.check_indices().is_err() || self.triangles.is_empty() {
            return report;
        }
        let tolerance = WELD_TOLERANCE_REL * self.diameter().max(f64::MIN_POSITIVE);
        report.merged_vertices = self.weld(tolerance);
        report.collapsed_triangles = self.drop_collapsed();
        report.duplicate_faces = self.drop_duplicate_faces();
        let (flipped, remaining) = self.flip_slivers(tolerance);
        report.flipped_slivers = flipped;
        report.remaining_slivers = remaining;
        // A flip can leave a repeated face where a sliver sat between two copies.
        report.duplicate_faces += self.drop_duplicate_faces();
        report.unused_vertices = self.drop_unused_vertices();
        if self.check_watertight().is_ok() && self.volume() < 0.0 {
            for t in &mut self.triangles {
                t.swap(1, 2);
            }
            report.reversed = true;
        }
        report
    }

    /// Merges vertices within `tolerance` (m) of an earlier one; returns how many.
    fn weld(&mut self, tolerance: f64) -> usize {
        let cell = tolerance.max(f64::MIN_POSITIVE);
        let key = |p: DVec3| ((p.x / cell).floor() as i64, (p.y / cell).floor() as i64, (p.z / cell).floor() as i64);
        let mut grid: HashMap<(i64, i64, i64), Vec<u32>> = HashMap::new();
        let mut kept: Vec<Vec3> = Vec::with_capacity(self.vertices.len());
        let mut new_index = Vec::with_capacity(self.vertices.len());
        for v in &self.vertices {
            let p = v.as_dvec3();
            let (x, y, z) = key(p);
            let mut found = None;
            'search: for dx in -1..=1 {
                for dy in -1..=1 {
                    for dz in -1..=1 {
                        if let Some(list) = grid.get(&(x + dx, y + dy, z + dz)) {
                            for &k in list {
                                if kept[k as usize].as_dvec3().distance(p) <= tolerance {
                                    found = Some(k);
                                    break 'search;
                                }
                            }
                        }
                    }
                }
            }
            let index = found.unwrap_or_else(|| {
                let k = kept.len() as u32;
                kept.push(*v);
                grid.entry((x, y, z)).or_default().push(k);
                k
            });
            new_index.push(index);
        }
        let merged = self.vertices.len() - kept.len();
        for t in &mut self.triangles {
            for i in t.iter_mut() {
                *i = new_index[*i as usize];
            }
        }
        self.vertices = kept;
        merged
    }

    /// Drops triangles with a repeated corner; returns how many.
    fn drop_collapsed(&mut self) -> usize {
        let before = self.triangles.len();
        self.triangles.retain(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2]);
        before - self.triangles.len()
    }

    /// Drops repeated faces (keeping one) and face / reverse pairs (keeping neither).
    fn drop_duplicate_faces(&mut self) -> usize {
        // Key: the corners rotated so the smallest comes first (keeps the winding).
        let rotated = |t: &[u32; 3]| {
            let k = (0..3).min_by_key(|&k| t[k]).unwrap_or(0);
            [t[k], t[(k + 1) % 3], t[(k + 2) % 3]]
        };
        let mut count: HashMap<[u32; 3], usize> = HashMap::new();
        for t in &self.triangles {
            *count.entry(rotated(t)).or_default() += 1;
        }
        let before = self.triangles.len();
        let mut seen = HashSet::new();
        self.triangles.retain(|t| {
            let r = rotated(t);
            let reverse = rotated(&[t[0], t[2], t[1]]);
            if count.contains_key(&reverse) {
                return false;
            }
            seen.insert(r)
        });
        before - self.triangles.len()
    }

    /// Removes triangles thinner than `tolerance` (m) by flipping their longest edge into
    /// the triangle on its other side: the sliver's far corner lies on that edge, so the two
    /// new triangles cover the same surface. Returns (flipped, left).
    fn flip_slivers(&mut self, tolerance: f64) -> (usize, usize) {
        let mut flipped = 0;
        // Each flip removes one sliver; a flip can make a new one only where the neighbour
        // was itself degenerate, so the passes are bounded by the triangle count.
        for _ in 0..self.triangles.len().max(1) {
            let Some(s) = (0..self.triangles.len()).find(|&t| self.sliver_edge(t, tolerance).is_some()) else {
                return (flipped, 0);
            };
            let Some(k) = self.sliver_edge(s, tolerance) else { break };
            let t = self.triangles[s];
            let (a, b, c) = (t[k], t[(k + 1) % 3], t[(k + 2) % 3]);
            // The neighbour runs the edge the other way: b → a → d.
            let neighbour = (0..self.triangles.len()).find_map(|n| {
                if n == s {
                    return None;
                }
                let u = self.triangles[n];
                (0..3).find(|&j| u[j] == b && u[(j + 1) % 3] == a).map(|j| (n, u[(j + 2) % 3]))
            });
            let Some((n, d)) = neighbour.filter(|&(_, d)| d != c) else {
                let left = (0..self.triangles.len()).filter(|&t| self.sliver_edge(t, tolerance).is_some()).count();
                return (flipped, left);
            };
            self.triangles[s] = [a, d, c];
            self.triangles[n] = [d, b, c];
            flipped += 1;
        }
        let left = (0..self.triangles.len()).filter(|&t| self.sliver_edge(t, tolerance).is_some()).count();
        (flipped, left)
    }

    /// Where triangle `t` is a sliver (its height over the longest edge below `tolerance`),
    /// the position k of that edge's first corner (the edge runs from corner k to k + 1).
    fn sliver_edge(&self, t: usize, tolerance: f64) -> Option<usize> {
        let tri = self.triangles[t];
        let p = self.corners(&tri);
        let lengths = [p[0].distance(p[1]), p[1].distance(p[2]), p[2].distance(p[0])];
        let k = (0..3).max_by(|&i, &j| lengths[i].total_cmp(&lengths[j]))?;
        let longest = lengths[k];
        if longest <= 0.0 {
            return None;
        }
        let double_area = (p[1] - p[0]).cross(p[2] - p[0]).length();
        (double_area / longest < tolerance).then_some(k)
    }

    /// Drops vertices no triangle uses; returns how many.
    fn drop_unused_vertices(&mut self) -> usize {
        let mut used = vec![false; self.vertices.len()];
        for t in &self.triangles {
            for &i in t {
                used[i as usize] = true;
            }
        }
        let mut new_index = vec![u32::MAX; self.vertices.len()];
        let mut kept = Vec::with_capacity(self.vertices.len());
        for (i, v) in self.vertices.iter().enumerate() {
            if used[i] {
                new_index[i] = kept.len() as u32;
                kept.push(*v);
            }
        }
        let dropped = self.vertices.len() - kept.len();
        for t in &mut self.triangles {
            for i in t.iter_mut() {
                *i = new_index[*i as usize];
            }
        }
        self.vertices = kept;
        dropped
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::cube;
    use super::*;

    /// The unit cube with vertex `m` inserted on edge 0–1, closed by a zero-area sliver, as
    /// boolean unions leave T-junctions.
    fn cube_with_sliver() -> TriMesh {
        let mut m = cube();
        let (a, b) = (0u32, 1u32);
        let mid = (m.vertices[a as usize] + m.vertices[b as usize]) * 0.5;
        m.vertices.push(mid);
        let mi = (m.vertices.len() - 1) as u32;
        // Split the triangle that runs a → b into two through the midpoint.
        let t = (0..m.triangles.len()).find(|&t| (0..3).any(|j| m.triangles[t][j] == a && m.triangles[t][(j + 1) % 3] == b)).expect("edge 0-1");
        let tri = m.triangles[t];
        let j = (0..3).find(|&j| tri[j] == a && tri[(j + 1) % 3] == b).expect("edge");
        let x = tri[(j + 2) % 3];
        m.triangles[t] = [a, mi, x];
        m.triangles.push([mi, b, x]);
        m.triangles.push([a, b, mi]);
        m
    }

    #[test]
    fn sliver_is_flipped_and_the_cube_closes() {
        let mut m = cube_with_sliver();
        assert!(m.check_watertight().is_err());
        let volume = m.volume();
        let report = m.repair();
        assert_eq!(report.flipped_slivers, 1, "{report}");
        assert_eq!(m.check_watertight(), Ok(()));
        assert!((m.volume() - volume).abs() < 1e-9);
    }

    #[test]
    fn per_face_vertices_are_welded() {
        let c = cube();
        let mut soup = TriMesh::default();
        for t in &c.triangles {
            let base = soup.vertices.len() as u32;
            soup.vertices.extend(t.iter().map(|&i| c.vertices[i as usize]));
            soup.triangles.push([base, base + 1, base + 2]);
        }
        assert!(soup.check_watertight().is_err());
        let report = soup.repair();
        assert_eq!(soup.vertices.len(), 8);
        assert_eq!(report.merged_vertices, 36 - 8);
        assert_eq!(soup.check_watertight(), Ok(()));
    }

    #[test]
    fn duplicates_and_inside_out_are_fixed() {
        let mut m = cube();
        m.triangles.push(m.triangles[0]);
        for t in &mut m.triangles {
            t.swap(1, 2);
        }
        let report = m.repair();
        assert_eq!(report.duplicate_faces, 1);
        assert!(report.reversed);
        assert_eq!(m.check_watertight(), Ok(()));
        assert!(m.volume() > 0.0);
    }

    #[test]
    fn a_hole_is_not_repaired() {
        let mut m = cube();
        m.triangles.pop();
        let report = m.repair();
        assert!(!report.reversed);
        assert!(m.check_watertight().is_err());
        assert!(cube().repair().is_empty());
    }
}
