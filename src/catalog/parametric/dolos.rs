//! A Dolos-like block: a straight shank with a fluke across each end, the two flukes
//! perpendicular to each other and to the shank; rotation group D2 (order 4).
//!
//! # Proportions
//! The Dolos (E. M. Merrifield, East London, South Africa, 1963) is sized by its overall
//! length C; its "waist ratio" (shank thickness / C) is usually about 0.32, and the
//! flukes are as long as the block. The real unit has octagonal, tapering members and a
//! volume of about 0.16 C³ (Shore Protection Manual, 1984, ch. 7; both figures quoted from
//! memory of that manual, not re-read). This simplified block uses round members of one
//! radius r = waist·C/2 (shank and flukes), flukes of length C, and the shank between the
//! fluke axes, so its overall length along the shank is C as well; its volume is 0.19 C³
//! (untapered flukes). Use a CAD mesh for a real Dolos.
//!
//! # Frame
//! Origin at the centre (the volume centroid), shank along z, fluke A at z = +h along
//! (1, 1, 0)/√2, fluke B at z = −h along (1, −1, 0)/√2, h = C/2 − r. The half-turns about
//! x, y and z map the block onto itself: [`SymmetryGroup::d2`](crate::geom::SymmetryGroup::d2).
//! `height` (the z-extent) is C.
//!
//! # Watertight construction
//! Where the shank (radius r) ends on a fluke's axis, two cylinders of equal radius meet
//! at right angles: they intersect in the curve (r cos θ, r sin θ, r |cos θ|) of the
//! fluke's frame (two half-ellipses). That curve is sampled once per fluke (the "hole"
//! vertices) at the angles both cylinders use (multiples of 15°), and both the fluke's
//! side (split around the hole) and the shank's side are stitched to those shared vertices.

use super::{Builder, z_extent};
use crate::catalog::TriMesh;
use glam::{DMat3, DVec3};
use std::f64::consts::{FRAC_1_SQRT_2, PI};

/// Dolos dimensions as fractions of the overall length C.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DolosProportions {
    /// Member thickness / C (the waist ratio).
    pub waist_ratio: f64,
}

/// The usual waist ratio 0.32.
pub const DOLOS_STANDARD: DolosProportions = DolosProportions { waist_ratio: 0.32 };

/// Angular steps around every member (15°).
const STEPS: usize = 24;

/// A Dolos-like block of overall length `height` metres (z-extent), [`DOLOS_STANDARD`].
pub fn dolos(height: f64) -> TriMesh {
    dolos_with(height, &DOLOS_STANDARD)
}

/// One fluke: a cylinder along `ex` centred at `centre`; `ez` points towards the shank.
struct Fluke {
    centre: DVec3,
    ex: DVec3,
    ey: DVec3,
    /// Per angular step: (left, right, full) polylines along the fluke as (vertex, X).
    /// Steps facing the shank have left/right parts split by the hole; the others a full line;
    /// the two side steps (±90°) touch the hole in one point and have all three.
    left: Vec<Vec<(u32, f64)>>,
    right: Vec<Vec<(u32, f64)>>,
    full: Vec<Vec<(u32, f64)>>,
}

/// A Dolos-like block with the given proportions, scaled so its z-extent is `height`.
pub fn dolos_with(height: f64, p: &DolosProportions) -> TriMesh {
    let length = 1.0;
    let r = 0.5 * p.waist_ratio.clamp(0.05, 0.6) * length;
    let h = 0.5 * length - r;
    let mut b = Builder::default();

    let a_frame = DMat3::from_cols(
        DVec3::new(FRAC_1_SQRT_2, FRAC_1_SQRT_2, 0.0),
        DVec3::new(FRAC_1_SQRT_2, -FRAC_1_SQRT_2, 0.0),
        -DVec3::Z,
    );
    let half_turn_x = DMat3::from_rotation_x(PI);
    let b_frame = half_turn_x * a_frame;
    let flukes = [
        build_fluke(&mut b, DVec3::new(0.0, 0.0, h), a_frame, r, length),
        build_fluke(&mut b, DVec3::new(0.0, 0.0, -h), b_frame, r, length),
    ];

    // Shank generators, from fluke B's hole up to fluke A's hole.
    let shank_levels = 4;
    let mut generators: Vec<Vec<(u32, f64)>> = Vec::with_capacity(STEPS);
    for s in 0..STEPS {
        let beta = step_angle(s);
        let d = DVec3::new(beta.cos(), beta.sin(), 0.0);
        let top = hole_vertex(&flukes[0], d);
        let bottom = hole_vertex(&flukes[1], d);
        let (z0, z1) = (b.vertices[bottom as usize].z, b.vertices[top as usize].z);
        let mut g = vec![(bottom, z0)];
        for k in 1..shank_levels {
            let z = z0 + (z1 - z0) * k as f64 / shank_levels as f64;
            g.push((b.vertex(r * d + DVec3::new(0.0, 0.0, z)), z));
        }
        g.push((top, z1));
        generators.push(g);
    }
    for s in 0..STEPS {
        b.zip(&generators[(s + 1) % STEPS], &generators[s]);
    }

    for f in &flukes {
        for k in 0..STEPS {
            let n = (k + 1) % STEPS;
            if !f.full[k].is_empty() && !f.full[n].is_empty() {
                b.zip(&f.full[k], &f.full[n]);
            } else {
                b.zip(&f.left[k], &f.left[n]);
                b.zip(&f.right[k], &f.right[n]);
            }
        }
        let first = |k: usize| {
            if f.full[k].is_empty() {
                f.left[k][0].0
            } else {
                f.full[k][0].0
            }
        };
        let last = |k: usize| {
            let line = if f.full[k].is_empty() {
                &f.right[k]
            } else {
                &f.full[k]
            };
            line[line.len() - 1].0
        };
        let near: Vec<u32> = (0..STEPS).map(first).collect();
        let far: Vec<u32> = (0..STEPS).rev().map(last).collect();
        b.cap(f.centre - 0.5 * length * f.ex, &near);
        b.cap(f.centre + 0.5 * length * f.ex, &far);
    }

    let scale = height / z_extent(&b.vertices);
    b.finish(scale)
}

fn step_angle(k: usize) -> f64 {
    2.0 * PI * k as f64 / STEPS as f64
}

fn build_fluke(b: &mut Builder, centre: DVec3, frame: DMat3, r: f64, length: f64) -> Fluke {
    let (ex, ey, ez) = (frame.x_axis, frame.y_axis, frame.z_axis);
    let point = |x: f64, alpha: f64| centre + x * ex + r * (alpha.sin() * ey + alpha.cos() * ez);
    let stations = [
        -0.5 * length,
        -0.25 * length,
        0.0,
        0.25 * length,
        0.5 * length,
    ];
    let mut f = Fluke {
        centre,
        ex,
        ey,
        left: vec![],
        right: vec![],
        full: vec![],
    };
    for k in 0..STEPS {
        let alpha = step_angle(k);
        let c = alpha.cos();
        let (mut left, mut right, mut full) = (vec![], vec![], vec![]);
        if c.abs() < 1e-9 {
            // Side step: the hole touches this line at X = 0.
            for &x in &stations {
                full.push((b.vertex(point(x, alpha)), x));
            }
            left = full[..3].to_vec();
            right = full[2..].to_vec();
        } else if c > 0.0 {
            let hole = r * c;
            for &x in stations.iter().filter(|&&x| x < -hole) {
                left.push((b.vertex(point(x, alpha)), x));
            }
            left.push((b.vertex(point(-hole, alpha)), -hole));
            right.push((b.vertex(point(hole, alpha)), hole));
            for &x in stations.iter().filter(|&&x| x > hole) {
                right.push((b.vertex(point(x, alpha)), x));
            }
        } else {
            for &x in &stations {
                full.push((b.vertex(point(x, alpha)), x));
            }
        }
        f.left.push(left);
        f.right.push(right);
        f.full.push(full);
    }
    f
}

/// The fluke's hole vertex where the shank generator in direction `d` (horizontal, unit) ends.
fn hole_vertex(f: &Fluke, d: DVec3) -> u32 {
    let (c, s) = (d.dot(f.ex), d.dot(f.ey));
    // On the fluke: sin α = sin θ, cos α = |cos θ|; the side of the hole is the sign of cos θ.
    let alpha = s.atan2(c.abs());
    let k = ((alpha / step_angle(1)).round() as i64).rem_euclid(STEPS as i64) as usize;
    let line_end = |line: &Vec<(u32, f64)>, last: bool| {
        if last {
            line[line.len() - 1].0
        } else {
            line[0].0
        }
    };
    if c.abs() < 1e-9 {
        f.full[k][2].0
    } else if c > 0.0 {
        line_end(&f.right[k], false)
    } else {
        line_end(&f.left[k], true)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::SymmetryGroup;

    #[test]
    fn watertight_outward_and_sized() {
        for c in [1.0, 2.5] {
            let m = dolos(c);
            assert_eq!(m.check_watertight(), Ok(()));
            assert!((m.height() - c).abs() < 1e-5 * c);
            let ratio = m.volume() / (c * c * c);
            assert!((0.17..0.21).contains(&ratio), "volume {ratio} C³");
            assert!(m.centroid().length() < 1e-5 * c);
            assert!(m.triangles.len() <= 5000);
        }
    }

    #[test]
    fn shared_hole_vertices_lie_on_the_shank() {
        let m = dolos(1.0);
        let r = 0.16_f32;
        // Every vertex is on the shank cylinder or on a fluke cylinder (or a cap).
        for v in &m.vertices {
            let on_shank = ((v.x * v.x + v.y * v.y).sqrt() - r).abs() < 1e-5;
            let mut on_fluke = false;
            for (zc, ax) in [
                (0.34_f32, glam::Vec3::new(1.0, 1.0, 0.0)),
                (-0.34, glam::Vec3::new(1.0, -1.0, 0.0)),
            ] {
                let rel = *v - glam::Vec3::new(0.0, 0.0, zc);
                let along = rel.dot(ax.normalize());
                let radial = (rel - along * ax.normalize()).length();
                on_fluke |= (radial - r).abs() < 1e-5
                    || ((along.abs() - 0.5).abs() < 1e-5 && radial <= r + 1e-5);
            }
            assert!(on_shank || on_fluke, "{v:?}");
        }
    }

    #[test]
    fn vertices_are_mapped_onto_vertices_by_d2() {
        let m = dolos(1.0);
        for &g in &SymmetryGroup::d2().rotations {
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
        // A quarter turn about z is not a symmetry.
        let q = DMat3::from_rotation_z(PI / 2.0);
        let worst = m
            .vertices
            .iter()
            .map(|v| {
                let w = (q * v.as_dvec3()).as_vec3();
                m.vertices
                    .iter()
                    .map(|x| x.distance(w))
                    .fold(f32::INFINITY, f32::min)
            })
            .fold(0.0_f32, f32::max);
        assert!(worst > 0.1);
    }
}
