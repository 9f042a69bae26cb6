//! Area-weighted random surface samples with face normals, reproducible from a seed.

use super::TriMesh;
use glam::Vec3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// `n` points drawn uniformly over the surface (each triangle with probability proportional
/// to its area, uniformly inside it), each with its triangle's outward unit normal. The same
/// mesh, `n` and `seed` give the same samples. An empty or zero-area mesh gives none.
pub fn sample_surface(mesh: &TriMesh, n: usize, seed: u64) -> Vec<(Vec3, Vec3)> {
    let mut cumulative = Vec::with_capacity(mesh.triangles.len());
    let mut total = 0.0_f64;
    for t in &mesh.triangles {
        let [a, b, c] = corners(mesh, t);
        total += 0.5 * f64::from((b - a).cross(c - a).length());
        cumulative.push(total);
    }
    if total.is_nan() || total <= 0.0 {
        return Vec::new();
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        let pick = rng.random::<f64>() * total;
        let t = cumulative
            .partition_point(|&c| c <= pick)
            .min(cumulative.len() - 1);
        let [a, b, c] = corners(mesh, &mesh.triangles[t]);
        let (mut u, mut v) = (rng.random::<f32>(), rng.random::<f32>());
        if u + v > 1.0 {
            (u, v) = (1.0 - u, 1.0 - v);
        }
        let point = a + u * (b - a) + v * (c - a);
        out.push((point, (b - a).cross(c - a).normalize_or_zero()));
    }
    out
}

fn corners(mesh: &TriMesh, t: &[u32; 3]) -> [Vec3; 3] {
    t.map(|i| mesh.vertices.get(i as usize).copied().unwrap_or(Vec3::ZERO))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::catalog::mesh::tests::cube;

    #[test]
    fn seeded_and_on_the_surface() {
        let m = cube();
        let a = sample_surface(&m, 2000, 7);
        assert_eq!(a, sample_surface(&m, 2000, 7));
        assert_ne!(a, sample_surface(&m, 2000, 8));
        for (p, n) in &a {
            // On a face of the unit cube, normal pointing out of that face.
            let on_face = [p.x, p.y, p.z]
                .iter()
                .any(|c| c.abs() < 1e-6 || (c - 1.0).abs() < 1e-6);
            assert!(on_face, "{p:?}");
            let inward = *p - Vec3::splat(0.5);
            assert!(n.dot(inward) > 0.0 && (n.length() - 1.0).abs() < 1e-6);
        }
        // Area weighting: about a sixth on the top face.
        let top = a.iter().filter(|(p, _)| (p.z - 1.0).abs() < 1e-6).count();
        assert!((250..420).contains(&top), "{top}");
    }
}
