//! Exact closest points on a small triangle mesh through a uniform grid of candidate
//! triangles.
//!
//! ICP, the scores and refinement ask millions of closest-point queries of the same block
//! mesh, nearly all of them close to its surface. A BVH answers any query but walks a tree
//! with a priority queue each time; here a grid covers the mesh's box grown by `band`, and
//! each cell, the first time a query lands in it, lists every triangle that can be the
//! closest one to some point of the cell. With `d` the distance from the cell's centre to
//! the mesh and `h` half the cell's diagonal, the closest triangle of any point of the cell
//! lies within `d + 2h` of the centre (it is within `d + h` of the point, which is within
//! `h` of the centre); those are the cell's candidates. A cell farther than `band + h` from
//! the surface keeps no list, only on which side of the surface it lies: every point of it
//! is farther than `band`.
//!
//! Most queries only ask whether the surface is within a tolerance, and if not, on which
//! side the point lies ([`ClosestGrid::nearest_within`]): the candidate scan then stops at
//! candidates farther than the tolerance, and a cell the surface does not reach (its centre
//! farther from it than half the diagonal) knows its side, so points off the surface are
//! answered without a full search.
//!
//! Cells are filled by the mesh's BVH (parry), lazily and thread-safely, so only the part
//! of the grid that queries reach is ever built; the result of a query does not depend on
//! the order cells were filled in. A cell's candidates are sorted by their distance from its
//! centre, so a query stops as soon as the rest cannot be closer. Answers within the band
//! are exact (the closest point a full search finds; of equally close triangles, the one
//! listed first).

use glam::Vec3;
use std::sync::OnceLock;

/// Absolute margin of the plane bound in [`ClosestGrid`]'s candidate scan (m).
const PLANE_MARGIN_M: f32 = 1e-5;

/// What the grid knows of the surface near a point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Nearest {
    /// The closest surface point and its triangle (exact).
    Surface {
        /// Closest point on the surface.
        point: Vec3,
        /// Index of its triangle.
        triangle: u32,
    },
    /// No surface within the band; whether the point is inside the closed mesh.
    Far {
        /// Inside the solid (judged at the cell's centre by the closest triangle's normal).
        inside: bool,
        /// A distance the surface is at least this far from the point (at least the band).
        clear: f32,
    },
}

/// One grid cell, once filled.
enum Cell {
    /// No surface within `clear` (at least the band) of any point of the cell.
    Far { inside: bool, clear: f32 },
    /// Candidate triangles with their distance from the cell's centre, nearest first.
    Near {
        /// The candidates.
        list: Box<[(u32, f32)]>,
        /// Where the surface stays clear of the whole cell (its centre is farther from the
        /// surface than half its diagonal): whether the cell is inside the solid.
        inside: Option<bool>,
    },
}

/// What [`ClosestGrid::nearest_within`] knows of the surface near a point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Within {
    /// The closest surface point, within the asked distance, and its triangle (exact).
    Surface {
        /// Closest point on the surface.
        point: Vec3,
        /// Index of its triangle.
        triangle: u32,
    },
    /// No surface within the asked distance.
    Clear {
        /// Whether the point is inside the solid (judged as [`Nearest::Far`] judges it),
        /// where the grid knows without a full search: not where the point's cell meets
        /// the surface.
        inside: Option<bool>,
    },
    /// The asked distance exceeds the band: ask [`ClosestGrid::nearest`].
    Unknown,
}

/// The grid over one mesh; see the module docs.
pub struct ClosestGrid {
    /// The mesh with its BVH (fills the cells; answers beyond the band).
    shape: parry3d::shape::TriMesh,
    triangles: Vec<[Vec3; 3]>,
    /// Each triangle's plane: unit normal and offset (`n · x = offset` on it); zero for a
    /// sliver (edges at its first vertex less than 0.6° apart). The distance to the plane is a lower bound of the distance to
    /// the triangle, which skips most candidates without their closest point.
    planes: Vec<[f32; 4]>,
    normals: Vec<Vec3>,
    origin: Vec3,
    cell: f32,
    dims: [usize; 3],
    band: f32,
    cells: Vec<OnceLock<Cell>>,
}

impl ClosestGrid {
    /// The grid of the mesh (`vertices`, `triangles`, outward `normals` per triangle) with
    /// cells of edge `cell` over its box grown by `band`. `None` for an empty mesh, indices
    /// out of range, vertices not finite or sizes that are not positive.
    pub fn new(vertices: &[Vec3], triangles: &[[u32; 3]], normals: &[Vec3], band: f32, cell: f32) -> Option<ClosestGrid> {
        if triangles.is_empty() || triangles.len() != normals.len() || !(band > 0.0 && cell > 0.0) {
            return None;
        }
        let mut tris = Vec::with_capacity(triangles.len());
        for t in triangles {
            let v = |i: u32| vertices.get(i as usize).copied().filter(|v| v.is_finite());
            tris.push([v(t[0])?, v(t[1])?, v(t[2])?]);
        }
        let shape = parry3d::shape::TriMesh::new(vertices.to_vec(), triangles.to_vec()).ok()?;
        let (lo, hi) = tris.iter().flatten().fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), v| (lo.min(*v), hi.max(*v)));
        let origin = lo - Vec3::splat(band + cell);
        let span = (hi - lo) + Vec3::splat(2.0 * (band + cell));
        let dims = [0, 1, 2].map(|a| ((span[a] / cell).ceil() as usize).max(1));
        let count = dims[0].checked_mul(dims[1])?.checked_mul(dims[2])?;
        if count > 1 << 24 {
            return None;
        }
        let cells = (0..count).map(|_| OnceLock::new()).collect();
        let planes = tris
            .iter()
            .map(|&[a, b, c]| {
                // A sliver's normal is not accurate enough for a bound: no plane for it.
                let (ab, ac) = (b - a, c - a);
                let (cross, limit) = (ab.cross(ac), 1e-2 * ab.length() * ac.length());
                if cross.length().is_nan() || limit.is_nan() || cross.length() < limit {
                    return [0.0; 4];
                }
                let n = cross.normalize_or_zero();
                [n.x, n.y, n.z, n.dot(a)]
            })
            .collect();
        Some(ClosestGrid { shape, triangles: tris, planes, normals: normals.to_vec(), origin, cell, dims, band, cells })
    }

    /// Distance within which answers are exact (m).
    pub fn band(&self) -> f32 {
        self.band
    }

    /// The outward unit normal of `triangle` (zero for an index out of range).
    #[inline]
    pub fn normal(&self, triangle: u32) -> Vec3 {
        self.normals.get(triangle as usize).copied().unwrap_or(Vec3::ZERO)
    }

    /// The mesh as a parry shape (ray casts, full searches).
    pub fn shape(&self) -> &parry3d::shape::TriMesh {
        &self.shape
    }

    /// The closest surface point to `p`, or [`Nearest::Far`] when the surface is farther
    /// than the band (also for points outside the grid or not finite).
    #[inline]
    pub fn nearest(&self, p: Vec3) -> Nearest {
        let Some((cell, centre)) = self.cell_at(p) else { return Nearest::Far { inside: false, clear: self.band } };
        match cell {
            Cell::Far { inside, clear } => Nearest::Far { inside: *inside, clear: *clear },
            Cell::Near { list, .. } => match self.closest_candidate(p, centre, list, f32::INFINITY) {
                Some((point, triangle)) => Nearest::Surface { point, triangle },
                None => Nearest::Far { inside: false, clear: self.band },
            },
        }
    }

    /// The closest surface point to `p` if it is within `max_dist` (at most the band);
    /// else that there is none, and which side of the surface `p` lies on where the grid
    /// knows it without a full search. Where the surface is within `max_dist` the answer is
    /// [`Self::nearest`]'s; the search stops at candidates farther than `max_dist`, which
    /// is what makes it cheaper for points off the surface.
    #[inline]
    pub fn nearest_within(&self, p: Vec3, max_dist: f32) -> Within {
        if max_dist.is_nan() || max_dist > self.band {
            return Within::Unknown;
        }
        let Some((cell, centre)) = self.cell_at(p) else { return Within::Clear { inside: Some(false) } };
        match cell {
            Cell::Far { inside, .. } => Within::Clear { inside: Some(*inside) },
            Cell::Near { list, inside } => match self.closest_candidate(p, centre, list, max_dist) {
                Some((point, triangle)) => Within::Surface { point, triangle },
                None => Within::Clear { inside: *inside },
            },
        }
    }

    /// The (filled) cell holding `p` and its centre; `None` outside the grid (every such
    /// point is farther than the band from the surface) or for a point that is not finite.
    #[inline]
    fn cell_at(&self, p: Vec3) -> Option<(&Cell, Vec3)> {
        let g = (p - self.origin) / self.cell;
        if !(0..3).all(|a| g[a] >= 0.0 && g[a] < self.dims[a] as f32) {
            return None;
        }
        let (i, j, k) = (g.x as usize, g.y as usize, g.z as usize);
        let slot = self.cells.get((k * self.dims[1] + j) * self.dims[0] + i)?;
        Some((slot.get_or_init(|| self.fill(i, j, k)), self.centre(i, j, k)))
    }

    /// The closest of a cell's candidates to `p` (`centre` the cell's), if one is within
    /// `max_dist`.
    #[inline]
    fn closest_candidate(&self, p: Vec3, centre: Vec3, list: &[(u32, f32)], max_dist: f32) -> Option<(Vec3, u32)> {
        // A candidate at distance `dc` from the centre is at least `dc - r` from `p`.
        let r = p.distance(centre);
        let mut best_d = max_dist;
        let mut best_d2 = if max_dist.is_finite() { max_dist * max_dist } else { f32::INFINITY };
        let mut best = None;
        for &(t, dc) in list {
            if dc - r > best_d || (best.is_some() && dc - r >= best_d) {
                break;
            }
            // A triangle whose plane is clearly farther than the best so far cannot be
            // closer (nor equally close); the margin, 10 µm and 1e-4 of the distance, is
            // far above f32 rounding at block scale, so the answer is the full scan's.
            if let Some(&[nx, ny, nz, off]) = self.planes.get(t as usize)
                && (nx * p.x + ny * p.y + nz * p.z - off).abs() > best_d + PLANE_MARGIN_M + 1e-4 * best_d
            {
                continue;
            }
            let [a, b, c] = self.triangles[t as usize];
            let q = closest_on_triangle(p, a, b, c);
            let d2 = q.distance_squared(p);
            if d2 < best_d2 || (best.is_none() && d2 <= best_d2) {
                best_d2 = d2;
                best_d = d2.sqrt();
                best = Some((q, t));
            }
        }
        best
    }

    fn centre(&self, i: usize, j: usize, k: usize) -> Vec3 {
        self.origin + (Vec3::new(i as f32, j as f32, k as f32) + 0.5) * self.cell
    }

    /// The candidate list (or side) of cell (i, j, k).
    fn fill(&self, i: usize, j: usize, k: usize) -> Cell {
        use parry3d::query::PointQuery;
        let centre = self.centre(i, j, k);
        let half_diagonal = 0.5 * self.cell * 3f32.sqrt();
        let proj = self.shape.project_local_point(centre, false);
        let d = proj.point.distance(centre);
        if !d.is_finite() || d > self.band + half_diagonal {
            let clear = if d.is_finite() { d - half_diagonal } else { self.band };
            return Cell::Far { inside: (centre - proj.point).dot(self.normal(proj.subshape)) < 0.0, clear };
        }
        let reach = d + 2.0 * half_diagonal;
        let query = parry3d::bounding_volume::Aabb::new(centre - Vec3::splat(reach), centre + Vec3::splat(reach));
        let mut list: Vec<(u32, f32)> = self
            .shape
            .bvh()
            .intersect_aabb(&query)
            .filter_map(|t| {
                let [a, b, c] = *self.triangles.get(t as usize)?;
                let dc = closest_on_triangle(centre, a, b, c).distance(centre);
                (dc <= reach).then_some((t, dc))
            })
            .collect();
        list.sort_by(|x, y| x.1.total_cmp(&y.1).then(x.0.cmp(&y.0)));
        let inside = (d > half_diagonal).then(|| (centre - proj.point).dot(self.normal(proj.subshape)) < 0.0);
        Cell::Near { list: list.into_boxed_slice(), inside }
    }
}

/// The point of triangle (a, b, c) closest to `p`, by the Voronoi regions of its
/// vertices, edges and face (Ericson, Real-Time Collision Detection, §5.1.5).
#[inline]
pub fn closest_on_triangle(p: Vec3, a: Vec3, b: Vec3, c: Vec3) -> Vec3 {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return a + ab * v;
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return a + ac * w;
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return b + (c - b) * w;
    }
    let denom = va + vb + vc;
    if denom.abs() <= f32::MIN_POSITIVE {
        // Degenerate (zero-area) triangle: the nearest of its vertices.
        return [a, b, c].into_iter().fold(a, |m, v| if v.distance_squared(p) < m.distance_squared(p) { v } else { m });
    }
    let v = vb / denom;
    let w = vc / denom;
    a + ab * v + ac * w
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// A closed unit cube (12 triangles, outward normals).
    fn cube() -> (Vec<Vec3>, Vec<[u32; 3]>, Vec<Vec3>) {
        let v: Vec<Vec3> = (0..8).map(|i| Vec3::new((i & 1) as f32, ((i >> 1) & 1) as f32, ((i >> 2) & 1) as f32)).collect();
        let quads = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]];
        let mut t = Vec::new();
        for q in quads {
            t.push([q[0], q[1], q[2]]);
            t.push([q[0], q[2], q[3]]);
        }
        let n = t.iter().map(|t: &[u32; 3]| (v[t[1] as usize] - v[t[0] as usize]).cross(v[t[2] as usize] - v[t[0] as usize]).normalize()).collect();
        (v, t, n)
    }

    fn brute(p: Vec3, v: &[Vec3], t: &[[u32; 3]]) -> f32 {
        t.iter().map(|t| closest_on_triangle(p, v[t[0] as usize], v[t[1] as usize], v[t[2] as usize]).distance(p)).fold(f32::INFINITY, f32::min)
    }

    /// A UV sphere of radius 0.5 about (0.5, 0.5, 0.5): curved, with slivers at the poles.
    fn sphere() -> (Vec<Vec3>, Vec<[u32; 3]>, Vec<Vec3>) {
        let (rings, segments) = (24u32, 48u32);
        let mut v = Vec::new();
        for i in 0..=rings {
            let theta = std::f32::consts::PI * i as f32 / rings as f32;
            for j in 0..segments {
                let phi = std::f32::consts::TAU * j as f32 / segments as f32;
                v.push(Vec3::splat(0.5) + 0.5 * Vec3::new(theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos()));
            }
        }
        let mut t = Vec::new();
        for i in 0..rings {
            for j in 0..segments {
                let (a, b) = (i * segments + j, i * segments + (j + 1) % segments);
                let (c, d) = (a + segments, b + segments);
                t.push([a, c, b]);
                t.push([b, c, d]);
            }
        }
        let n = t.iter().map(|t: &[u32; 3]| (v[t[1] as usize] - v[t[0] as usize]).cross(v[t[2] as usize] - v[t[0] as usize]).normalize_or_zero()).collect();
        (v, t, n)
    }

    #[test]
    fn plane_bound_keeps_the_exact_answers() {
        // The same closest point (bit for bit) as scanning every candidate of the cell.
        let (v, t, n) = sphere();
        let grid = ClosestGrid::new(&v, &t, &n, 0.2, 0.05).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for _ in 0..20_000 {
            let p = Vec3::new(rng.random_range(-0.1..1.1), rng.random_range(-0.1..1.1), rng.random_range(-0.1..1.1));
            let Some((Cell::Near { list, .. }, centre)) = grid.cell_at(p) else { continue };
            let mut best: Option<(Vec3, u32)> = None;
            let mut best_d2 = f32::INFINITY;
            for &(tri, _) in list.iter() {
                let [a, b, c] = grid.triangles[tri as usize];
                let q = closest_on_triangle(p, a, b, c);
                let d2 = q.distance_squared(p);
                if d2 < best_d2 || (best.is_none() && d2 <= best_d2) {
                    best_d2 = d2;
                    best = Some((q, tri));
                }
            }
            let fast = grid.closest_candidate(p, centre, list, f32::INFINITY);
            assert_eq!(fast.map(|f| f.0), best.map(|b| b.0), "{p}");
        }
    }

    #[test]
    fn grid_answers_match_a_full_scan() {
        let (v, t, n) = cube();
        let grid = ClosestGrid::new(&v, &t, &n, 0.3, 0.07).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut near = 0;
        for _ in 0..5000 {
            let p = Vec3::new(rng.random_range(-0.6..1.6), rng.random_range(-0.6..1.6), rng.random_range(-0.6..1.6));
            let exact = brute(p, &v, &t);
            match grid.nearest(p) {
                Nearest::Surface { point, .. } => {
                    near += 1;
                    assert!((point.distance(p) - exact).abs() < 1e-5, "{p}: {} vs {exact}", point.distance(p));
                }
                Nearest::Far { inside, clear } => {
                    assert!(exact > 0.3 && clear >= 0.3 && exact >= clear - 1e-5, "{p}: far ({clear}) but {exact} from the surface");
                    let really_inside = p.cmpge(Vec3::ZERO).all() && p.cmple(Vec3::ONE).all();
                    assert_eq!(inside, really_inside, "{p}");
                }
            }
        }
        assert!(near > 1000, "{near}");
    }

    #[test]
    fn bounded_answers_agree_with_a_full_scan() {
        let (v, t, n) = cube();
        let grid = ClosestGrid::new(&v, &t, &n, 0.3, 0.07).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let (mut sided, mut unsided) = (0, 0);
        for _ in 0..5000 {
            let p = Vec3::new(rng.random_range(-0.6..1.6), rng.random_range(-0.6..1.6), rng.random_range(-0.6..1.6));
            let max = rng.random_range(0.01..0.3);
            let exact = brute(p, &v, &t);
            let really_inside = p.cmpge(Vec3::ZERO).all() && p.cmple(Vec3::ONE).all();
            match grid.nearest_within(p, max) {
                Within::Surface { point, .. } => assert!(exact <= max + 1e-6 && (point.distance(p) - exact).abs() < 1e-5, "{p}: {} vs {exact}", point.distance(p)),
                Within::Clear { inside } => {
                    assert!(exact > max - 1e-6, "{p}: clear of {max} but {exact} from the surface");
                    match inside {
                        Some(inside) => {
                            sided += 1;
                            assert_eq!(inside, really_inside, "{p}");
                        }
                        None => unsided += 1,
                    }
                }
                Within::Unknown => panic!("{p}: {max} is within the band"),
            }
        }
        // Most points off the surface are told their side without a full search.
        assert!(sided > 5 * unsided && sided > 1000, "{sided} with their side, {unsided} without");
        assert_eq!(grid.nearest_within(Vec3::splat(0.5), 0.31), Within::Unknown, "beyond the band");
    }

    #[test]
    fn triangle_regions() {
        let (a, b, c) = (Vec3::ZERO, Vec3::X, Vec3::Y);
        let near = |p: Vec3, want: Vec3| assert!(closest_on_triangle(p, a, b, c).distance(want) < 1e-6, "{p}");
        near(Vec3::new(0.2, 0.2, 1.0), Vec3::new(0.2, 0.2, 0.0));
        near(Vec3::new(-1.0, -1.0, 0.0), a);
        near(Vec3::new(2.0, -0.1, 0.0), b);
        near(Vec3::new(-0.1, 3.0, 0.5), c);
        near(Vec3::new(0.5, -1.0, 0.3), Vec3::new(0.5, 0.0, 0.0));
        near(Vec3::new(-1.0, 0.4, 0.0), Vec3::new(0.0, 0.4, 0.0));
        near(Vec3::new(1.0, 1.0, 0.0), Vec3::new(0.5, 0.5, 0.0));
        assert_eq!(closest_on_triangle(Vec3::ONE, a, a, a), a);
    }

    #[test]
    fn outside_and_non_finite_points_are_far() {
        let (v, t, n) = cube();
        let grid = ClosestGrid::new(&v, &t, &n, 0.2, 0.1).unwrap();
        assert_eq!(grid.nearest(Vec3::splat(5.0)), Nearest::Far { inside: false, clear: 0.2 });
        assert_eq!(grid.nearest(Vec3::splat(f32::NAN)), Nearest::Far { inside: false, clear: 0.2 });
        assert!(ClosestGrid::new(&v, &[], &[], 0.2, 0.1).is_none());
        assert!(ClosestGrid::new(&v, &[[0, 1, 99]], &[Vec3::Z], 0.2, 0.1).is_none());
    }
}
