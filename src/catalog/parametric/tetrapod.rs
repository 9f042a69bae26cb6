//! The Tetrapod: four truncated-cone legs from a common centre towards the vertices of a
//! regular tetrahedron (109.47° between legs).
//!
//! # Proportions
//! [`TETRAPOD_SPM`] follows the Tetrapod dimension table of the US Army Corps of Engineers
//! *Shore Protection Manual* (1984, Vol. II, ch. 7; from Hudson (ed.), *Concrete armor units
//! for protection against wave attack*, WES Misc. Paper H-74-2, 1974), as ratios of the
//! height H: leg-tip diameter A = 0.302 H (radius B = 0.151 H), leg-base diameter
//! D = 0.470 H (radius E = 0.235 H), cone length C = 0.477 H, centre-to-tip F = 0.644 H,
//! volume 0.280 H³. These ratios were quoted from memory of that table, not re-read from
//! the original figure; they are self-consistent (the derived plan radius of the tip
//! centres, 0.943 F = 0.607 H, and their drop below the centre, F/3 = 0.215 H, equal the
//! table's I = 0.606 H and G = 0.215 H, and the leg bases of radius E at F − C = 0.167 H
//! from the centre just touch each other; the standing height they imply, 4F/3 + 0.943 B,
//! is 1.001 H). The mesh (30 sides per leg) encloses 0.277 H³; finer meshes approach 0.28 H³.
//!
//! # Shape and frame
//! Each leg is a cone of radius ρ(t) = R0 − s·t at distance t along its axis, through
//! radius E at t = F − C and B at t = F, capped flat at t = F. The centre is filled by the
//! legs themselves, extended inwards: point x belongs to the leg whose axis it is closest
//! to in angle (largest x·u), so neighbouring legs meet on the bisector planes, where the
//! two cones intersect in the same curve. Model frame: origin at the centre (the volume
//! centroid, by symmetry), leg 0 along +z, leg 1 in the xz-plane towards +x, legs 1–3
//! pointing down at 19.47° below the horizontal; the block stands on the lowest rim
//! points of their tips. `height` is the z-extent: the standing height H. Its rotation group is
//! [`SymmetryGroup::tetrahedral`](crate::geom::SymmetryGroup::tetrahedral) (order 12).
//!
//! # Watertight construction
//! The six seam curves (leg i ∩ leg j, in their bisector plane) are sampled once, with the
//! four triple points (where three legs meet, on the rays −u_l) shared by three seams.
//! Each leg's lateral surface is a grid along its cone's straight generators, from its
//! seam loop (shared vertices) to its tip ring, closed by a fan at the tip.

use super::{Builder, z_extent};
use crate::catalog::TriMesh;
use crate::geom::symmetry::tetrahedral_axes;

/// Tetrapod dimensions as fractions of the height H (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TetrapodProportions {
    /// Radius of the flat leg tip (B = A/2).
    pub tip_radius: f64,
    /// Radius of the leg where the cone starts (E = D/2).
    pub base_radius: f64,
    /// Distance from the centre to the cone start (F − C).
    pub base_distance: f64,
    /// Distance from the centre to the tip face (F).
    pub leg_length: f64,
}

/// The Shore Protection Manual (1984) Tetrapod: B = 0.151, E = 0.235, F − C = 0.167, F = 0.644 (× H).
pub const TETRAPOD_SPM: TetrapodProportions = TetrapodProportions {
    tip_radius: 0.151,
    base_radius: 0.235,
    base_distance: 0.644 - 0.477,
    leg_length: 0.644,
};

/// A tetrapod of standing height `height` metres with [`TETRAPOD_SPM`] proportions,
/// 30 sides per leg (about 1100 triangles).
pub fn tetrapod(height: f64) -> TriMesh {
    tetrapod_with(height, &TETRAPOD_SPM, 10, 4)
}

/// A tetrapod with the given proportions; each of the three seams around a leg has
/// `seam_segments` (≥ 2) segments, so a leg has 3·`seam_segments` sides, and each leg's
/// side is cut into `levels` (≥ 1) rings. The result is scaled so its z-extent is `height`.
pub fn tetrapod_with(
    height: f64,
    p: &TetrapodProportions,
    seam_segments: usize,
    levels: usize,
) -> TriMesh {
    let seam_segments = seam_segments.max(2);
    let levels = levels.max(1);
    let legs = tetrahedral_axes();
    let slope = (p.base_radius - p.tip_radius) / (p.leg_length - p.base_distance);
    let r0 = p.base_radius + p.base_distance * slope;
    let radius = |t: f64| r0 - slope * t;
    let mut b = Builder::default();

    // Triple points: on the ray -u_l, where the three legs other than l meet.
    let tau = r0 / ((8.0_f64 / 9.0).sqrt() + slope / 3.0);
    let triple: Vec<u32> = legs.iter().map(|&u| b.vertex(-tau * u)).collect();

    // Seam interiors, per unordered pair of legs.
    let mut seam: Vec<((usize, usize), Vec<u32>)> = Vec::new();
    for i in 0..4 {
        for j in i + 1..4 {
            let [k, l] = others(i, j);
            let m = (legs[i] + legs[j]).normalize();
            let w = (legs[l] - legs[k]).normalize();
            let psi0 = (-legs[k]).dot(w).atan2((-legs[k]).dot(m));
            let mut points = Vec::with_capacity(seam_segments - 1);
            for s in 1..seam_segments {
                let psi = -psi0 + 2.0 * psi0 * s as f64 / seam_segments as f64;
                let d = psi.cos() * m + psi.sin() * w;
                let c = d.dot(legs[i]);
                let lambda = r0 / ((1.0 - c * c).sqrt() + slope * c);
                points.push(b.vertex(lambda * d));
            }
            seam.push(((i, j), points));
        }
    }

    for (i, &u) in legs.iter().enumerate() {
        // The loop where this leg meets the others, sorted by angle about its axis.
        let e1 = u.any_orthonormal_vector();
        let e2 = u.cross(e1);
        let mut boundary: Vec<u32> = (0..4).filter(|&l| l != i).map(|l| triple[l]).collect();
        for ((a, c), points) in &seam {
            if *a == i || *c == i {
                boundary.extend_from_slice(points);
            }
        }
        let angle = |v: u32| {
            let x = b.vertices[v as usize];
            x.dot(e2).atan2(x.dot(e1))
        };
        boundary.sort_by(|&x, &y| angle(x).total_cmp(&angle(y)));

        // Rings along the straight generators, from the seam (level 0) to the tip.
        let mut grid: Vec<Vec<u32>> = Vec::with_capacity(boundary.len());
        for &start in &boundary {
            let x = b.vertices[start as usize];
            let t0 = x.dot(u);
            let dir = (x - t0 * u).normalize();
            let mut column = vec![start];
            for k in 1..=levels {
                let t = t0 + (p.leg_length - t0) * k as f64 / levels as f64;
                column.push(b.vertex(t * u + radius(t) * dir));
            }
            grid.push(column);
        }
        let n = grid.len();
        for g in 0..n {
            let h = (g + 1) % n;
            for k in 0..levels {
                let (a, bb, c, d) = (grid[g][k], grid[h][k], grid[h][k + 1], grid[g][k + 1]);
                b.triangle(a, bb, c);
                b.triangle(a, c, d);
            }
        }
        let tip: Vec<u32> = grid.iter().map(|column| column[levels]).collect();
        b.cap(p.leg_length * u, &tip);
    }

    let scale = height / z_extent(&b.vertices);
    b.finish(scale)
}

/// The two leg indices other than `i` and `j`, ascending.
fn others(i: usize, j: usize) -> [usize; 2] {
    let mut o = (0..4).filter(|&x| x != i && x != j);
    let k = o.next().unwrap_or(0);
    let l = o.next().unwrap_or(0);
    [k, l]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn watertight_outward_and_about_0_28_h3() {
        for h in [1.0, 2.3] {
            let m = tetrapod(h);
            assert_eq!(m.check_watertight(), Ok(()));
            assert!((m.height() - h).abs() < 1e-5 * h);
            let ratio = m.volume() / (h * h * h);
            assert!((ratio - 0.28).abs() < 0.028, "volume {ratio} H³");
            assert!(
                m.centroid().length() < 1e-5 * h,
                "centroid {:?}",
                m.centroid()
            );
            assert!(m.triangles.len() <= 5000);
        }
    }

    #[test]
    fn finer_mesh_converges_to_the_same_volume() {
        let coarse = tetrapod_with(1.0, &TETRAPOD_SPM, 10, 4).volume();
        let fine = tetrapod_with(1.0, &TETRAPOD_SPM, 40, 8).volume();
        assert!((fine - 0.28).abs() < 0.01, "fine {fine}");
        assert!(
            coarse < fine && fine - coarse < 0.01,
            "coarse {coarse} fine {fine}"
        );
    }

    #[test]
    fn vertices_are_mapped_onto_vertices_by_the_group() {
        let m = tetrapod(1.0);
        for &g in &crate::geom::SymmetryGroup::tetrahedral().rotations {
            for v in &m.vertices {
                let w = (g * v.as_dvec3()).as_vec3();
                let nearest = m
                    .vertices
                    .iter()
                    .map(|x| x.distance(w))
                    .fold(f32::INFINITY, f32::min);
                assert!(nearest < 1e-5, "{nearest}");
            }
        }
    }

    #[test]
    fn leg_angle_is_tetrahedral() {
        let legs = tetrahedral_axes();
        let deg = legs[0].angle_between(legs[1]).to_degrees();
        assert!((deg - 109.47).abs() < 0.01);
    }
}
