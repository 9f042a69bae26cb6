//! Soundings moved onto their local surface before detection. An echo-sounder's range noise
//! (a few centimetres, growing with depth) is as large as the tolerance a block's pose is
//! judged by, and it blurs every normal a fit starts from; the surface under a few dozen
//! neighbouring soundings is known far better than any one of them.
//!
//! Each sounding's neighbours (of the same sensor, within [`SmoothParams::radius_m`], the
//! sounding among them, weighted by a Gaussian of their distance to it) give a weighted plane, and over it a quadric height field (a plane where there are too few
//! neighbours for one), fitted twice with the second fit's weights cut where the first
//! one's residual is large (so that a neighbouring block's face across a crease, or a
//! spike, pulls little). The sounding moves along the plane's normal onto that surface,
//! unless it lies further off than [`SmoothParams::max_move_m`] (left as it is). A spike
//! with no neighbours within the radius is left too; one among them is pulled towards
//! their surface, as far as its own weight lets the fit go.
//! Every fit uses the soundings as read, so the result does not depend on their order.

use super::{Scene, Sensor};
use glam::Vec3;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{Matrix3, Matrix6, SymmetricEigen, Vector6};
use rayon::prelude::*;
use std::num::NonZero;

/// Settings of [`smooth_soundings`].
#[derive(Clone, Debug, PartialEq)]
pub struct SmoothParams {
    /// Sensors whose points are smoothed (codes of [`Sensor::code`]).
    pub sensors: Vec<i32>,
    /// Nearest neighbours a point's surface is fitted to (the point itself among them).
    pub neighbours: usize,
    /// Neighbours further than this are left out (m); they weigh by a Gaussian of half
    /// this width.
    pub radius_m: f32,
    /// Fewer neighbours than this within the radius (the point among them): the point is
    /// left as it is.
    pub min_neighbours: usize,
    /// A quadric is fitted with at least this many neighbours, else a plane.
    pub quadric_neighbours: usize,
    /// A point further off its fitted surface than this is left as it is (m).
    pub max_move_m: f32,
}

impl Default for SmoothParams {
    fn default() -> Self {
        SmoothParams { sensors: vec![Sensor::Mbes.code()], neighbours: 32, radius_m: 0.2, min_neighbours: 6, quadric_neighbours: 12, max_move_m: 0.12 }
    }
}

/// What [`smooth_soundings`] did.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct SmoothReport {
    /// Points of the smoothed sensors.
    pub points: usize,
    /// Of those, moved onto their surface.
    pub moved: usize,
    /// Median distance moved (m).
    pub median_move_m: f32,
    /// Left as they were: further off their surface than the limit.
    pub spikes: usize,
    /// Left as they were: too few neighbours within the radius to fit a surface to.
    pub isolated: usize,
    /// Left as they were: the neighbours lie along a line (or the fit failed), so no
    /// surface is known.
    pub unfitted: usize,
}

impl SmoothReport {
    /// What smoothing did, in one line for people.
    pub fn summary(&self) -> String {
        format!(
            "smoothing: {} of {} soundings moved onto their local surface (median {:.1} cm); left as they were: {} too far off it (spikes), {} with too few neighbours, {} with no surface to fit",
            self.moved,
            self.points,
            100.0 * self.median_move_m,
            self.spikes,
            self.isolated,
            self.unfitted
        )
    }
}

/// Whether any point of the scene is an MBES sounding (by its cloud's sensor or its own
/// `sensor` field).
pub fn has_soundings(scene: &Scene) -> bool {
    let mbes = Sensor::Mbes.code();
    scene.clouds.iter().any(|c| (0..c.len()).any(|i| c.sensor_code(i) == Some(mbes)))
}

/// Moves the scene's points of `params.sensors` onto their local surface ([module
/// notes](self)); `None` when the scene has none.
pub fn smooth_soundings(scene: &mut Scene, params: &SmoothParams) -> Option<SmoothReport> {
    let mut at: Vec<(usize, usize)> = Vec::new();
    for (c, cloud) in scene.clouds.iter().enumerate() {
        for i in 0..cloud.points.len() {
            let Some(code) = cloud.sensor_code(i) else { continue };
            if params.sensors.contains(&code) && cloud.points[i].is_finite() {
                at.push((c, i));
            }
        }
    }
    if at.len() < params.min_neighbours.max(3) {
        return None;
    }
    let points: Vec<Vec3> = at.iter().map(|&(c, i)| scene.clouds[c].points[i]).collect();
    let entries: Vec<[f32; 3]> = points.iter().map(|p| p.to_array()).collect();
    let tree: ImmutableKdTree<f32, 3> = ImmutableKdTree::new_from_slice(&entries).ok()?;
    let k = NonZero::new(params.neighbours.max(params.min_neighbours).max(3)).unwrap_or(NonZero::<usize>::MIN);
    let r2 = params.radius_m * params.radius_m;
    let moves: Vec<Option<Option<Vec3>>> = points
        .par_iter()
        .map(|p| {
            let mut near: Vec<(f32, Vec3)> = tree
                .query(&p.to_array())
                .nearest_n::<SquaredEuclidean<f32>>(k)
                .execute()
                .into_iter()
                .filter(|n| n.distance <= r2)
                .map(|n| (n.distance, points[n.item as usize]))
                .collect();
            // In an order that does not depend on how the tree was built, so that the sums
            // come out the same whatever the order of the points.
            near.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.x.total_cmp(&b.1.x)).then(a.1.y.total_cmp(&b.1.y)).then(a.1.z.total_cmp(&b.1.z)));
            let near: Vec<Vec3> = near.into_iter().map(|(_, q)| q).collect();
            (near.len() >= params.min_neighbours).then(|| onto_surface(*p, &near, params))
        })
        .collect();
    let mut report = SmoothReport { points: points.len(), ..SmoothReport::default() };
    let mut distances = Vec::new();
    for (&(c, i), m) in at.iter().zip(&moves) {
        match m {
            Some(Some(d)) if d.length() > params.max_move_m => report.spikes += 1,
            Some(Some(d)) => {
                scene.clouds[c].points[i] += *d;
                distances.push(d.length());
            }
            Some(None) => report.unfitted += 1,
            None => report.isolated += 1,
        }
    }
    report.moved = distances.len();
    if !distances.is_empty() {
        let mid = distances.len() / 2;
        distances.select_nth_unstable_by(mid, f32::total_cmp);
        report.median_move_m = distances[mid];
    }
    let origin = scene.origin;
    for c in &mut scene.clouds {
        c.recompute_bounds(origin);
    }
    Some(report)
}

/// The step that takes `p` onto the surface of its neighbours `near` (which include it);
/// `None` where they show no surface.
fn onto_surface(p: Vec3, near: &[Vec3], params: &SmoothParams) -> Option<Vec3> {
    let h = 0.5 * params.radius_m.max(1e-3);
    let mut weights: Vec<f32> = near.iter().map(|q| (-(*q - p).length_squared() / (2.0 * h * h)).exp()).collect();
    let (centre, normal) = weighted_plane(near, &weights)?;
    // A frame on the plane: u, v across it, the normal up.
    let u = normal.any_orthonormal_vector();
    let v = normal.cross(u);
    let local: Vec<[f64; 3]> = near.iter().map(|q| {
        let d = *q - centre;
        [f64::from(d.dot(u)), f64::from(d.dot(v)), f64::from(d.dot(normal))]
    }).collect();
    let d = p - centre;
    let (x0, y0, z0) = (f64::from(d.dot(u)), f64::from(d.dot(v)), f64::from(d.dot(normal)));
    let quadric = near.len() >= params.quadric_neighbours;
    let mut height = None;
    for round in 0..2 {
        // A second fit that has too few neighbours left for a quadric falls back to a plane.
        let Some(c) = height_field(&local, &weights, quadric).or_else(|| if round > 0 && quadric { height_field(&local, &weights, false) } else { None }) else { break };
        height = Some(c);
        if round == 0 {
            // Neighbours far off the first surface (another face across a crease, a spike)
            // weigh little in the second.
            let residuals: Vec<f64> = local.iter().map(|l| (l[2] - evaluate(&c, l[0], l[1])).abs()).collect();
            let mut sorted = residuals.clone();
            sorted.sort_by(f64::total_cmp);
            let scale = (1.4826 * sorted[sorted.len() / 2]).max(1e-4);
            for (w, r) in weights.iter_mut().zip(&residuals) {
                let t = r / (3.0 * scale);
                *w *= if t < 1.0 { ((1.0 - t * t) * (1.0 - t * t)) as f32 } else { 0.0 };
            }
        }
    }
    let step = normal * (evaluate(&height?, x0, y0) - z0) as f32;
    step.is_finite().then_some(step)
}

/// Weighted centroid and normal (smallest axis) of `points`; `None` where they lie along a
/// line (the middle axis under a tenth of the largest, in spread), which gives no normal.
fn weighted_plane(points: &[Vec3], weights: &[f32]) -> Option<(Vec3, Vec3)> {
    let total: f32 = weights.iter().sum();
    if !(total > 0.0) {
        return None;
    }
    let centre = points.iter().zip(weights).map(|(p, w)| *p * *w).sum::<Vec3>() / total;
    let mut cov = Matrix3::<f64>::zeros();
    for (p, w) in points.iter().zip(weights) {
        let d = (*p - centre).as_dvec3();
        let d = nalgebra::Vector3::new(d.x, d.y, d.z);
        cov += d * d.transpose() * f64::from(*w);
    }
    let eig = SymmetricEigen::new(cov);
    let mut axes: Vec<(usize, f64)> = eig.eigenvalues.iter().copied().enumerate().collect();
    axes.sort_by(|a, b| a.1.total_cmp(&b.1));
    if !(axes[1].1 >= 0.01 * axes[2].1 && axes[2].1 > 0.0) {
        return None;
    }
    let n = eig.eigenvectors.column(axes[0].0);
    let normal = Vec3::new(n[0] as f32, n[1] as f32, n[2] as f32).normalize_or_zero();
    (normal != Vec3::ZERO).then_some((centre, normal))
}

/// Coefficients of `z = c0 + c1 x + c2 y + c3 x² + c4 xy + c5 y²` (the last three zero for a
/// plane), weighted least squares.
fn height_field(local: &[[f64; 3]], weights: &[f32], quadric: bool) -> Option<[f64; 6]> {
    let terms = if quadric { 6 } else { 3 };
    let mut ata = Matrix6::<f64>::zeros();
    let mut atb = Vector6::<f64>::zeros();
    let mut used = 0;
    for (l, &w) in local.iter().zip(weights) {
        if w <= 1e-6 {
            continue;
        }
        used += 1;
        let row = [1.0, l[0], l[1], l[0] * l[0], l[0] * l[1], l[1] * l[1]];
        for a in 0..terms {
            atb[a] += f64::from(w) * row[a] * l[2];
            for b in 0..terms {
                ata[(a, b)] += f64::from(w) * row[a] * row[b];
            }
        }
    }
    if used < terms + 2 {
        return None;
    }
    for a in terms..6 {
        ata[(a, a)] = 1.0;
    }
    // A little ridge on the curvature terms keeps a thin neighbourhood from bending wildly.
    for a in 3..terms {
        ata[(a, a)] += 1e-6 * ata[(0, 0)];
    }
    let c = ata.cholesky()?.solve(&atb);
    let out = [c[0], c[1], c[2], c[3], c[4], c[5]];
    out.iter().all(|v| v.is_finite()).then_some(out)
}

fn evaluate(c: &[f64; 6], x: f64, y: f64) -> f64 {
    c[0] + c[1] * x + c[2] * y + c[3] * x * x + c[4] * x * y + c[5] * y * y
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cloud::Cloud;
    use glam::DVec3;

    /// A noisy MBES sounding of the surface `z(x, y)` every 5 cm over 2 × 2 m.
    fn soundings(surface: impl Fn(f32, f32) -> f32, sigma: f32) -> Scene {
        let mut cloud = Cloud::new(Sensor::Mbes);
        let mut state = 12345u64;
        let mut gauss = || {
            // Box-Muller from a small LCG: enough for a test.
            let mut u = || {
                state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                ((state >> 11) as f64 / (1u64 << 53) as f64).max(1e-12)
            };
            ((-2.0 * u().ln()).sqrt() * (std::f64::consts::TAU * u()).cos()) as f32
        };
        for i in 0..40 {
            for j in 0..40 {
                let (x, y) = (i as f32 * 0.05, j as f32 * 0.05);
                cloud.points.push(Vec3::new(x, y, surface(x, y) + sigma * gauss()));
            }
        }
        cloud.recompute_bounds(DVec3::ZERO);
        Scene { origin: DVec3::ZERO, clouds: vec![cloud] }
    }

    fn rms_off(scene: &Scene, surface: impl Fn(f32, f32) -> f32) -> f32 {
        // Inner points only: the border has half a neighbourhood.
        let off: Vec<f32> = scene.clouds[0].points.iter().filter(|p| p.x > 0.3 && p.x < 1.65 && p.y > 0.3 && p.y < 1.65).map(|p| p.z - surface(p.x, p.y)).collect();
        (off.iter().map(|d| d * d).sum::<f32>() / off.len() as f32).sqrt()
    }

    #[test]
    fn noise_on_a_curved_face_shrinks_without_flattening_it() {
        // A cylinder of radius 0.4 m (a block's leg, seen from above).
        let surface = |x: f32, _y: f32| (0.16 - (x - 1.0).powi(2)).max(0.0).sqrt();
        let leg = |x: f32, y: f32| if (x - 1.0).abs() < 0.3 { surface(x, y) } else { f32::NAN };
        let mut scene = soundings(surface, 0.04);
        scene.clouds[0].points.retain(|p| !leg(p.x, p.y).is_nan());
        let before = rms_off(&scene, surface);
        let r = smooth_soundings(&mut scene, &SmoothParams::default()).expect("soundings to smooth");
        let after = rms_off(&scene, surface);
        assert!(r.moved > 0 && r.median_move_m > 0.01, "{r:?}");
        assert!(after < 0.7 * before, "rms off the face {before:.4} → {after:.4} m");
        // Not flattened: along the crown the points stay on the face on average.
        let crown: Vec<f32> = scene.clouds[0].points.iter().filter(|p| (p.x - 1.0).abs() < 0.1 && p.y > 0.3 && p.y < 1.65).map(|p| p.z - surface(p.x, p.y)).collect();
        let bias = crown.iter().sum::<f32>() / crown.len() as f32;
        assert!(bias.abs() < 0.005, "crown {bias:+.4} m off the face");
    }

    #[test]
    fn a_spike_is_left_and_other_sensors_are_not_touched() {
        let flat = |_x: f32, _y: f32| 0.0;
        let mut scene = soundings(flat, 0.02);
        // Within the radius of some neighbours (pulled towards their surface), and one far
        // off with none (left).
        let (spike, far) = (820, 420);
        scene.clouds[0].points[spike].z = 0.15;
        scene.clouds[0].points[far].z = 0.5;
        let mut uav = soundings(flat, 0.02);
        uav.clouds[0].sensor = Sensor::Uav;
        let uav_before = uav.clouds[0].points.clone();
        scene.clouds.push(uav.clouds.remove(0));
        let r = smooth_soundings(&mut scene, &SmoothParams::default()).expect("soundings to smooth");
        let pulled = scene.clouds[0].points[spike].z;
        assert!(pulled < 0.12, "the spike near the surface stayed at {pulled}");
        assert_eq!(scene.clouds[0].points[far].z, 0.5, "the lone spike was moved");
        assert!(r.isolated == 1 && r.unfitted == 0, "{r:?}");
        assert_eq!(scene.clouds[1].points, uav_before, "UAV points were moved");
        assert_eq!(r.points, 1600);
        // The rest lie closer to the plane than they were measured (0.02 m).
        scene.clouds[0].points[spike].z = 0.0;
        scene.clouds[0].points[far].z = 0.0;
        assert!(rms_off(&scene, flat) < 0.01, "{}", rms_off(&scene, flat));
    }

    #[test]
    fn a_merged_cloud_is_smoothed_where_its_sensor_field_says_mbes() {
        let flat = |_x: f32, _y: f32| 0.0;
        let mut scene = soundings(flat, 0.03);
        let cloud = &mut scene.clouds[0];
        cloud.sensor = Sensor::Other;
        // Rows below y = 1 m are soundings, the rest UAV.
        let codes: Vec<i32> = cloud.points.iter().map(|p| if p.y < 1.0 { 1 } else { 0 }).collect();
        cloud.fields.push(crate::cloud::Field { name: "sensor".into(), values: crate::cloud::FieldValues::Int(codes.clone()) });
        let before = cloud.points.clone();
        assert!(has_soundings(&scene));
        let r = smooth_soundings(&mut scene, &SmoothParams::default()).expect("soundings to smooth");
        assert_eq!(r.points, codes.iter().filter(|&&c| c == 1).count());
        for ((p, q), c) in scene.clouds[0].points.iter().zip(&before).zip(&codes) {
            if *c == 0 {
                assert_eq!(p, q, "a UAV point moved");
            }
        }
        // A scene of UAV points only has nothing to smooth.
        let mut uav = soundings(flat, 0.03);
        uav.clouds[0].sensor = Sensor::Uav;
        assert!(!has_soundings(&uav) && smooth_soundings(&mut uav, &SmoothParams::default()).is_none());
    }

    #[test]
    fn the_result_does_not_depend_on_the_order_of_the_points() {
        let surface = |x: f32, y: f32| 0.1 * x + 0.05 * y * y;
        let mut a = soundings(surface, 0.03);
        let mut b = a.clone();
        b.clouds[0].points.reverse();
        smooth_soundings(&mut a, &SmoothParams::default());
        smooth_soundings(&mut b, &SmoothParams::default());
        b.clouds[0].points.reverse();
        for (p, q) in a.clouds[0].points.iter().zip(&b.clouds[0].points) {
            assert!((*p - *q).length() < 1e-5, "{p:?} {q:?}");
        }
    }
}
