//! Small helpers for rotation matrices: angle, axis-angle construction, re-orthonormalisation.

use glam::{DMat3, DVec3};

/// The rotation angle of `r` in radians, in `[0, π]`.
///
/// Uses `atan2(sin, cos)` from the antisymmetric part and the trace, which stays accurate
/// for small angles where `acos((trace - 1) / 2)` loses precision.
pub fn rotation_angle(r: DMat3) -> f64 {
    let (x, y, z) = (r.x_axis, r.y_axis, r.z_axis);
    // Antisymmetric part: v = (R32 - R23, R13 - R31, R21 - R12) = 2 sin(θ) axis.
    let v = DVec3::new(y.z - z.y, z.x - x.z, x.y - y.x);
    let trace = x.x + y.y + z.z;
    (0.5 * v.length()).atan2(0.5 * (trace - 1.0))
}

/// The rotation angle of `r` in degrees, in `[0, 180]`.
pub fn rotation_angle_deg(r: DMat3) -> f64 {
    rotation_angle(r).to_degrees()
}

/// The rotation by `angle` radians about `axis` (any non-zero length; right-hand rule).
/// A zero or non-finite axis gives the identity.
pub fn rotation_about(axis: DVec3, angle: f64) -> DMat3 {
    match axis.try_normalize() {
        Some(a) => DMat3::from_axis_angle(a, angle),
        None => DMat3::IDENTITY,
    }
}

/// The nearest proper rotation to an almost-orthonormal `m` (Gram–Schmidt on the columns),
/// used to keep products of many rotations from drifting.
pub fn orthonormalize(m: DMat3) -> DMat3 {
    let x = m.x_axis.normalize_or(DVec3::X);
    let y = (m.y_axis - x * x.dot(m.y_axis)).normalize_or(x.any_orthonormal_vector());
    let z = x.cross(y);
    DMat3::from_cols(x, y, z)
}

/// The largest absolute difference between corresponding entries of `a` and `b`.
pub fn max_abs_diff(a: DMat3, b: DMat3) -> f64 {
    (a - b)
        .to_cols_array()
        .iter()
        .fold(0.0_f64, |m, v| m.max(v.abs()))
}

/// The axis of a rotation (unit), or `None` for the identity (angle below 1e-9 rad).
/// For a half-turn the sign of the axis is arbitrary but deterministic.
pub fn rotation_axis(r: DMat3) -> Option<DVec3> {
    let angle = rotation_angle(r);
    if angle < 1e-9 {
        return None;
    }
    let (x, y, z) = (r.x_axis, r.y_axis, r.z_axis);
    let v = DVec3::new(y.z - z.y, z.x - x.z, x.y - y.x);
    if angle < std::f64::consts::PI - 1e-6 {
        return v.try_normalize();
    }
    // Near a half-turn: R + I = 2 a aᵀ; take the largest column.
    let s = r + DMat3::IDENTITY;
    let cols = [s.x_axis, s.y_axis, s.z_axis];
    let best = cols.iter().copied().fold(DVec3::ZERO, |b, c| {
        if c.length_squared() > b.length_squared() {
            c
        } else {
            b
        }
    });
    let a = best.try_normalize()?;
    // Deterministic sign: first clearly non-zero component positive.
    let first = [a.x, a.y, a.z]
        .into_iter()
        .find(|c| c.abs() > 1e-9)
        .unwrap_or(1.0);
    Some(if first < 0.0 { -a } else { a })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn angle_of_axis_angle_rotations() {
        for &deg in &[0.0, 1e-6, 0.5, 30.0, 90.0, 179.0, 180.0] {
            let r = rotation_about(DVec3::new(1.0, -2.0, 0.5), f64::to_radians(deg));
            assert!(
                (rotation_angle_deg(r) - deg).abs() < 1e-9,
                "{deg}: {}",
                rotation_angle_deg(r)
            );
        }
    }

    #[test]
    fn axis_recovered() {
        let axis = DVec3::new(1.0, 2.0, 3.0).normalize();
        for &angle in &[0.3, 2.0, PI] {
            let a = rotation_axis(rotation_about(axis, angle)).unwrap();
            assert!(a.dot(axis).abs() > 1.0 - 1e-9);
        }
        assert!(rotation_axis(DMat3::IDENTITY).is_none());
    }

    #[test]
    fn orthonormalize_repairs_drift() {
        let r = rotation_about(DVec3::Y, 0.7) * 1.001;
        let o = orthonormalize(r);
        assert!((o.determinant() - 1.0).abs() < 1e-12);
        assert!(max_abs_diff(o.transpose() * o, DMat3::IDENTITY) < 1e-12);
    }
}
