//! Point-to-plane ICP against the block's mesh surface (closest points on the parry
//! TriMesh, not only its samples), trimmed and robust.
//!
//! Each iteration carries the points into the block frame (`x = Rᵀ(p − t)`), finds each
//! one's closest surface point `c` and the triangle normal `n` there, keeps pairs closer
//! than the trimming distance (which shrinks from `trim_start` to `trim_end`; the coarse
//! steps use a prefix of the points), weighs
//! them with Huber weights and solves the linearised 6×6 system for a small motion of the
//! block frame. Stops when the update is below 1e-6 m / 1e-6 rad.

use super::model::MeshSurface;
use glam::{DMat3, DVec3, Vec3};
use nalgebra::{Matrix6, Vector6};

/// ICP settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IcpParams {
    /// Most iterations.
    pub iterations: usize,
    /// Trimming distance of the first iteration (m).
    pub trim_start: f32,
    /// Trimming distance of the last iterations (m).
    pub trim_end: f32,
    /// Huber threshold (m).
    pub huber: f32,
    /// While the trimming distance exceeds twice `trim_end`, only this many of the points
    /// (a prefix: pass them in random order) are used — coarse steps need few.
    pub coarse_points: usize,
}

/// A refined pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IcpResult {
    /// Rotation `world_from_block`.
    pub rotation: DMat3,
    /// Translation.
    pub translation: DVec3,
    /// Points within the final trimming distance.
    pub inliers: usize,
    /// RMS distance of those inliers (m).
    pub inlier_rmse: f64,
    /// Iterations run.
    pub iterations: usize,
}

/// Refines (rotation, translation) so that `points` lie on `surface`.
pub fn refine(surface: &MeshSurface, points: &[Vec3], rotation: DMat3, translation: DVec3, params: &IcpParams) -> IcpResult {
    let mut r = rotation;
    let mut t = translation;
    let n_iter = params.iterations.max(1);
    // The trimming distance reaches trim_end after 60 % of the iterations.
    let shrink_steps = ((n_iter as f32) * 0.6).max(1.0);
    let decay = (params.trim_end / params.trim_start.max(params.trim_end)).powf(1.0 / shrink_steps);
    let mut trim = params.trim_start.max(params.trim_end);
    let mut iterations = 0;
    for _ in 0..n_iter {
        iterations += 1;
        let rt = r.transpose();
        let mut a = Matrix6::<f64>::zeros();
        let mut b = Vector6::<f64>::zeros();
        let mut count = 0usize;
        let active = if trim > 2.0 * params.trim_end { &points[..params.coarse_points.clamp(6, points.len().max(6)).min(points.len())] } else { points };
        for p in active {
            let x = rt * (p.as_dvec3() - t);
            let xf = x.as_vec3();
            let Some((c, n)) = surface.closest(xf, trim) else { continue };
            if n == Vec3::ZERO {
                continue;
            }
            let n = n.as_dvec3();
            let res = (x - c.as_dvec3()).dot(n);
            let w = huber_weight(res.abs(), f64::from(params.huber));
            let xn = x.cross(n);
            let j = Vector6::new(xn.x, xn.y, xn.z, n.x, n.y, n.z);
            a += w * j * j.transpose();
            b -= w * res * j;
            count += 1;
        }
        if count < 6 {
            break;
        }
        let Some(delta) = a.cholesky().map(|c| c.solve(&b)) else { break };
        let omega = DVec3::new(delta[0], delta[1], delta[2]);
        let dt = DVec3::new(delta[3], delta[4], delta[5]);
        let dr = match omega.try_normalize() {
            Some(axis) => DMat3::from_axis_angle(axis, omega.length()),
            None => DMat3::IDENTITY,
        };
        // Block frame moves by x' = dR·x + dt, so world_from_block becomes R·dRᵀ with
        // t' = t − R'·dt.
        r = crate::geom::rotation::orthonormalize(r * dr.transpose());
        t -= r * dt;
        trim = (trim * decay).max(params.trim_end);
        let fine = active.len() == points.len();
        if fine && omega.length() < 1e-6 && dt.length() < 1e-6 {
            break;
        }
    }
    let rt = r.transpose();
    let mut inliers = 0usize;
    let mut sum2 = 0.0f64;
    for p in points {
        let x = (rt * (p.as_dvec3() - t)).as_vec3();
        if let Some((c, _)) = surface.closest(x, params.trim_end) {
            inliers += 1;
            sum2 += f64::from(x.distance_squared(c));
        }
    }
    let inlier_rmse = if inliers > 0 { (sum2 / inliers as f64).sqrt() } else { 0.0 };
    IcpResult { rotation: r, translation: t, inliers, inlier_rmse, iterations }
}

#[inline]
fn huber_weight(r: f64, k: f64) -> f64 {
    if r <= k { 1.0 } else { k / r }
}
