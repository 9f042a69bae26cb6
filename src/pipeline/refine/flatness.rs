//! How flat a block's explained points are, and the length that is judged against.

use crate::pose::PoseModel;
use glam::Vec3;
use super::params::RefineParams;
use super::retype::RETYPE_SIZE_RATIO;

/// RMS distance of points to their best-fitting plane (√ of the smallest covariance
/// eigenvalue); 0 for fewer than 3 points.
pub fn thickness(points: impl Iterator<Item = Vec3> + Clone) -> f32 {
    let (mut n, mut mean) = (0usize, glam::DVec3::ZERO);
    for p in points.clone() {
        mean += p.as_dvec3();
        n += 1;
    }
    if n < 3 {
        return 0.0;
    }
    mean /= n as f64;
    let mut c = nalgebra::Matrix3::<f64>::zeros();
    for p in points {
        let d = p.as_dvec3() - mean;
        let v = nalgebra::Vector3::new(d.x, d.y, d.z);
        c += v * v.transpose();
    }
    c /= n as f64;
    let smallest = nalgebra::SymmetricEigen::new(c).eigenvalues.iter().copied().fold(f64::INFINITY, f64::min);
    smallest.max(0.0).sqrt() as f32
}

/// Whether two types are of one family: the same shape in another size (same symmetry
/// group order).
pub(super) fn same_family(a: &PoseModel, b: &PoseModel) -> bool {
    a.symmetry.rotations.len() == b.symmetry.rotations.len()
}

/// The length a block's [`thickness`] is divided by for the flatness tests: with
/// [`RefineParams::flatness_by_family`] the diameter of the next smaller of `models` in
/// `model`'s family (same symmetry) when it is at most [`RETYPE_SIZE_RATIO`] smaller (the
/// type a partly seen block of this one is confused with), else `model`'s own diameter.
pub fn flatness_scale(models: &[&PoseModel], model: &PoseModel, p: &RefineParams) -> f32 {
    if !p.flatness_by_family {
        return model.diameter;
    }
    let family = models.iter().filter(|o| same_family(o, model));
    family.map(|o| o.diameter).filter(|&d| d * RETYPE_SIZE_RATIO >= model.diameter).fold(model.diameter, f32::min)
}
