//! Scene normals: principal component analysis of each point's k nearest neighbours
//! (kiddo), oriented towards the sensor.
//!
//! Orientation. Both sensors look from above: the UAV camera, and for MBES the ship's
//! transducer at the water surface (the swath reaches blocks from above and from the
//! side, never from below). A normal that is clearly not horizontal (|n_z| ≥
//! [`STEEP_NZ`]) is therefore turned upwards. For near-vertical surfaces "up" says
//! little, so those are turned away from the vertical axis through the segment centroid —
//! outwards, which is right for the convex-looking side of a block and the side a
//! sensor standing off the pile would see.

use super::PoseError;
use glam::Vec3;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{Matrix3, SymmetricEigen};
use std::num::NonZero;

/// Normals with |n_z| at least this are oriented upwards; flatter ones outwards.
pub const STEEP_NZ: f32 = 0.25;

/// Unit normals of `points` from their `k` nearest neighbours (k clamped to 3..=64),
/// oriented as the module describes. Errors when fewer than 3 points are given.
pub fn estimate_normals(points: &[Vec3], k: usize) -> Result<Vec<Vec3>, PoseError> {
    if points.len() < 3 {
        return Err(PoseError::TooFewPoints { points: points.len(), needed: 3 });
    }
    let entries: Vec<[f32; 3]> = points.iter().map(|p| p.to_array()).collect();
    let tree: ImmutableKdTree<f32, 3> = ImmutableKdTree::new_from_slice(&entries)
        .map_err(|e| PoseError::Index { message: format!("{e:?}") })?;
    let k = NonZero::new(k.clamp(3, 64).min(points.len())).ok_or(PoseError::TooFewPoints { points: 0, needed: 3 })?;
    let centroid = points.iter().fold(Vec3::ZERO, |a, &p| a + p) / points.len() as f32;
    use rayon::prelude::*;
    Ok(points
        .par_iter()
        .map(|p| {
            let nn = tree.query(&p.to_array()).nearest_n::<SquaredEuclidean<f32>>(k).execute();
            let neighbours = nn.iter().filter_map(|r| points.get(r.item as usize).copied());
            let n = pca_normal(neighbours).unwrap_or(Vec3::Z);
            orient(n, *p, centroid)
        })
        .collect())
}

/// The normal of a neighbourhood: eigenvector of the smallest covariance eigenvalue.
fn pca_normal(points: impl Iterator<Item = Vec3> + Clone) -> Option<Vec3> {
    let mut count = 0usize;
    let mut mean = Vec3::ZERO;
    for p in points.clone() {
        mean += p;
        count += 1;
    }
    if count < 3 {
        return None;
    }
    mean /= count as f32;
    let mut c = Matrix3::<f32>::zeros();
    for p in points {
        let d = p - mean;
        let v = nalgebra::Vector3::new(d.x, d.y, d.z);
        c += v * v.transpose();
    }
    let eig = SymmetricEigen::new(c);
    let (imin, _) = eig.eigenvalues.iter().enumerate().min_by(|a, b| a.1.total_cmp(b.1))?;
    let v = eig.eigenvectors.column(imin);
    Vec3::new(v[0], v[1], v[2]).try_normalize()
}

/// Normals estimated over a larger set (a whole survey) re-oriented for a subset of it as
/// [`estimate_normals`] would orient them: about the subset's centroid.
pub fn orient_all(points: &[Vec3], normals: &[Vec3]) -> Vec<Vec3> {
    let centroid = points.iter().fold(Vec3::ZERO, |a, &p| a + p) / points.len().max(1) as f32;
    points.iter().zip(normals).map(|(p, n)| orient(*n, *p, centroid)).collect()
}

/// Orients `n` at `p` towards the sensor (see the module notes).
pub fn orient(n: Vec3, p: Vec3, centroid: Vec3) -> Vec3 {
    if n.z.abs() >= STEEP_NZ {
        if n.z < 0.0 { -n } else { n }
    } else {
        let out = Vec3::new(p.x - centroid.x, p.y - centroid.y, 0.0);
        if n.dot(out) < 0.0 { -n } else { n }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plane_normals_point_up() {
        let mut pts = Vec::new();
        for i in 0..20 {
            for j in 0..20 {
                pts.push(Vec3::new(i as f32 * 0.05, j as f32 * 0.05, 0.3 * i as f32 * 0.05));
            }
        }
        let n = estimate_normals(&pts, 10).unwrap();
        let expect = Vec3::new(-0.3, 0.0, 1.0).normalize();
        assert!(n.iter().all(|v| v.dot(expect) > 0.99));
    }
}
