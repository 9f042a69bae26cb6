//! Point pair features (Drost et al. 2010) and their quantisation.
//!
//! For two oriented points (p1, n1), (p2, n2) with d = p2 − p1 the feature is
//! F = (‖d‖, ∠(n1, d), ∠(n2, d), ∠(n1, n2)). Distances are quantised by the distance step,
//! angles by the angle step (2π / angle bins, Drost's convention: 30 bins → 12°, so the
//! three angles in [0, π] take 15 bins each). The rotation angle α of a pair about the
//! reference normal uses the full 2π range with `angle_bins` bins.
//!
//! Every pair also has its "planar angle" φ: move p1 to the origin and turn n1 onto +x
//! ([`to_x_frame`]); φ is the angle of the moved p2 about the x-axis. A scene pair and a
//! model pair with the same feature align by a turn of θ = φ_model − φ_scene about x.

use glam::{Quat, Vec3};
use std::f32::consts::{PI, TAU};

/// A feature within this fraction of a bin of a bin boundary also looks up the bin across.
pub const SPREAD_MARGIN: f32 = 0.25;

/// Quantisation of features and planar angles.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quantizer {
    /// Distance step (m).
    pub distance_step: f32,
    /// Angle step (radians) = 2π / `alpha_bins`.
    pub angle_step: f32,
    /// Distance bins (covering the model diameter).
    pub distance_bins: u32,
    /// Bins of each feature angle in [0, π].
    pub feature_angle_bins: u32,
    /// Bins of the planar angle in [0, 2π).
    pub alpha_bins: u32,
}

impl Quantizer {
    /// A quantiser for a model of `diameter` metres.
    pub fn new(diameter: f32, distance_step: f32, angle_bins: u32) -> Quantizer {
        let angle_bins = angle_bins.clamp(4, 32);
        let angle_step = TAU / angle_bins as f32;
        Quantizer {
            distance_step,
            angle_step,
            distance_bins: (diameter / distance_step).ceil() as u32 + 2,
            feature_angle_bins: (PI / angle_step).ceil() as u32,
            alpha_bins: angle_bins,
        }
    }

    /// Number of distinct keys.
    pub fn key_count(&self) -> usize {
        self.distance_bins as usize * (self.feature_angle_bins as usize).pow(3)
    }

    fn continuous(&self, f: [f32; 4]) -> [f32; 4] {
        [
            f[0] / self.distance_step,
            f[1] / self.angle_step,
            f[2] / self.angle_step,
            f[3] / self.angle_step,
        ]
    }

    fn limit(&self, dim: usize) -> i64 {
        if dim == 0 {
            self.distance_bins as i64
        } else {
            self.feature_angle_bins as i64
        }
    }

    fn key_of(&self, b: [i64; 4]) -> Option<u32> {
        for (dim, &v) in b.iter().enumerate() {
            if v < 0 || v >= self.limit(dim) {
                return None;
            }
        }
        let a = self.feature_angle_bins as i64;
        Some((((b[0] * a + b[1]) * a + b[2]) * a + b[3]) as u32)
    }

    /// The key of feature `f`, `None` beyond the table (pair longer than the model).
    pub fn key(&self, f: [f32; 4]) -> Option<u32> {
        let u = self.continuous(f);
        self.key_of(u.map(|x| x.floor() as i64))
    }

    /// The key of `f` and those of the neighbouring bins it lies close to (within
    /// [`SPREAD_MARGIN`] of a bin of the boundary, per dimension): vote spreading after Vidal et al. 2018,
    /// which keeps the lookups at 1–16 instead of Hinterstoisser's 81. Written into `out`.
    pub fn spread_keys(&self, f: [f32; 4], out: &mut Vec<u32>) {
        out.clear();
        let u = self.continuous(f);
        let mut options = [[0i64; 2]; 4];
        let mut counts = [1usize; 4];
        for dim in 0..4 {
            let b = u[dim].floor();
            let frac = u[dim] - b;
            options[dim][0] = b as i64;
            if frac < SPREAD_MARGIN {
                options[dim][1] = b as i64 - 1;
                counts[dim] = 2;
            } else if frac > 1.0 - SPREAD_MARGIN {
                options[dim][1] = b as i64 + 1;
                counts[dim] = 2;
            }
        }
        for i0 in 0..counts[0] {
            for i1 in 0..counts[1] {
                for i2 in 0..counts[2] {
                    for i3 in 0..counts[3] {
                        let b = [options[0][i0], options[1][i1], options[2][i2], options[3][i3]];
                        if let Some(k) = self.key_of(b) {
                            out.push(k);
                        }
                    }
                }
            }
        }
    }

    /// The bin of a planar angle (any real; wrapped into [0, 2π)).
    pub fn alpha_bin(&self, angle: f32) -> u32 {
        let a = angle.rem_euclid(TAU);
        ((a / self.angle_step) as u32).min(self.alpha_bins - 1)
    }

    /// The centre angle of a planar-angle bin.
    pub fn alpha_of_bin(&self, bin: u32) -> f32 {
        (bin as f32 + 0.5) * self.angle_step
    }
}

/// The angle between two unit vectors, accurate over [0, π].
#[inline]
pub fn angle_between(a: Vec3, b: Vec3) -> f32 {
    a.cross(b).length().atan2(a.dot(b))
}

/// F = (‖d‖, ∠(n1, d), ∠(n2, d), ∠(n1, n2)); `None` for coincident points.
#[inline]
pub fn feature(p1: Vec3, n1: Vec3, p2: Vec3, n2: Vec3) -> Option<[f32; 4]> {
    let d = p2 - p1;
    let len = d.length();
    if len < 1e-6 {
        return None;
    }
    let dn = d / len;
    Some([len, angle_between(n1, dn), angle_between(n2, dn), angle_between(n1, n2)])
}

/// The rotation that turns the unit normal `n` onto +x (about the point it belongs to).
#[inline]
pub fn to_x_frame(n: Vec3) -> Quat {
    Quat::from_rotation_arc(n.normalize_or(Vec3::X), Vec3::X)
}

/// The planar angle φ of `p2` seen from the reference (p1, rotation `r1` = [`to_x_frame`] of n1).
#[inline]
pub fn planar_angle(p1: Vec3, r1: Quat, p2: Vec3) -> f32 {
    let q = r1 * (p2 - p1);
    q.z.atan2(q.y)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn feature_is_rigid_invariant() {
        let (p1, n1) = (Vec3::new(0.1, 0.2, 0.3), Vec3::new(0.0, 0.6, 0.8));
        let (p2, n2) = (Vec3::new(0.5, -0.2, 0.1), Vec3::new(1.0, 0.0, 0.0));
        let r = Quat::from_axis_angle(Vec3::new(1.0, 2.0, -0.5).normalize(), 1.1);
        let t = Vec3::new(3.0, -1.0, 2.0);
        let a = feature(p1, n1, p2, n2).unwrap();
        let b = feature(r * p1 + t, r * n1, r * p2 + t, r * n2).unwrap();
        for i in 0..4 {
            assert!((a[i] - b[i]).abs() < 1e-5);
        }
    }

    #[test]
    fn spread_keys_contain_the_key() {
        let q = Quantizer::new(2.0, 0.1, 30);
        let f = [0.73, 1.0, 2.0, 0.5];
        let mut keys = Vec::new();
        q.spread_keys(f, &mut keys);
        assert!(keys.contains(&q.key(f).unwrap()));
        assert!(!keys.is_empty() && keys.len() <= 16);
    }

    #[test]
    fn planar_angle_aligns_pairs() {
        // A model pair and the same pair turned about the reference normal by 40°:
        // θ = φ_m − φ_s recovers the turn.
        let (p1, n1) = (Vec3::ZERO, Vec3::Z);
        let p2 = Vec3::new(0.3, 0.1, 0.2);
        let turn = Quat::from_axis_angle(Vec3::Z, 0.7);
        let r = to_x_frame(n1);
        let phi_m = planar_angle(p1, r, p2);
        let phi_s = planar_angle(p1, r, turn * p2);
        let theta = phi_m - phi_s;
        let aligned = Quat::from_rotation_x(theta) * (r * (turn * p2));
        assert!((aligned - r * p2).length() < 1e-5);
    }
}
