//! Blocks as cast rather than as drawn: the catalog's parametric types with varied
//! proportions (one mould per type and scene), worn edges, and per-block casting defects
//! (smooth dents). Detection still matches against the catalog's drawn meshes.

use crate::catalog::parametric::{DOLOS_STANDARD, DolosProportions, TETRAPOD_SPM, TetrapodProportions, dolos_with, tetrapod_with};
use crate::catalog::{BlockType, TriMesh};
use glam::Vec3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The mould of `block`: its parametric shape with each proportion times `factors[k]` and
/// edges worn by up to `wear_m`, at the catalog height. A type whose mesh is not the
/// catalog's parametric one keeps its mesh (worn only).
pub fn mould(block: &BlockType, factors: &[f64], wear_m: f64) -> TriMesh {
    let f = |k: usize| factors.get(k).copied().unwrap_or(1.0);
    let h = block.height;
    let (nominal, varied) = match block.family.as_str() {
        "tetrapod" => {
            let p = TETRAPOD_SPM;
            let v = TetrapodProportions {
                tip_radius: p.tip_radius * f(0),
                base_radius: p.base_radius * f(1),
                base_distance: p.base_distance * f(2),
                leg_length: p.leg_length * f(3),
            };
            (tetrapod_with(h, &p, 10, 4), tetrapod_with(h, &v, 10, 4))
        }
        "dolos" => {
            let v = DolosProportions { waist_ratio: DOLOS_STANDARD.waist_ratio * f(0) };
            (dolos_with(h, &DOLOS_STANDARD), dolos_with(h, &v))
        }
        _ => (block.mesh.clone(), block.mesh.clone()),
    };
    let same = nominal.vertices.len() == block.mesh.vertices.len()
        && nominal.vertices.iter().zip(&block.mesh.vertices).all(|(a, b)| a.distance(*b) < 1e-3);
    let mesh = if same { varied } else { block.mesh.clone() };
    worn(mesh, wear_m)
}

/// Vertex normals (area-weighted) and neighbours of a mesh.
fn normals_and_neighbours(mesh: &TriMesh) -> (Vec<Vec3>, Vec<Vec<u32>>) {
    let mut normals = vec![Vec3::ZERO; mesh.vertices.len()];
    let mut neighbours = vec![Vec::new(); mesh.vertices.len()];
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|i| mesh.vertices[i as usize]);
        let n = (b - a).cross(c - a);
        for k in 0..3 {
            let (i, j) = (t[k] as usize, t[(k + 1) % 3]);
            normals[i] += n;
            if !neighbours[i].contains(&j) {
                neighbours[i].push(j);
                neighbours[j as usize].push(t[k]);
            }
        }
    }
    (normals.into_iter().map(|n| n.normalize_or_zero()).collect(), neighbours)
}

/// Wears edges: a few rounds of umbrella smoothing, each vertex moving at most `depth_m`
/// from where it was cast, so that sharp rims round off and flat faces stay.
pub fn worn(mut mesh: TriMesh, depth_m: f64) -> TriMesh {
    if depth_m <= 0.0 {
        return mesh;
    }
    let (_, neighbours) = normals_and_neighbours(&mesh);
    let cast = mesh.vertices.clone();
    let limit = depth_m as f32;
    for _ in 0..4 {
        let next: Vec<Vec3> = (0..mesh.vertices.len())
            .map(|i| {
                let n = &neighbours[i];
                if n.is_empty() {
                    return mesh.vertices[i];
                }
                let mean = n.iter().map(|&j| mesh.vertices[j as usize]).sum::<Vec3>() / n.len() as f32;
                let moved = mesh.vertices[i].lerp(mean, 0.5);
                let off = moved - cast[i];
                if off.length() > limit { cast[i] + off.normalize() * limit } else { moved }
            })
            .collect();
        mesh.vertices = next;
    }
    mesh
}

/// One block's casting defects: between `count[0]` and `count[1]` dents of depth within
/// `depth_m`, each a smooth bowl about a random vertex, radius 2–4 × its depth plus 4 % of
/// the block's size. Seeded per block.
pub fn with_defects(mesh: &TriMesh, count: [u32; 2], depth_m: [f64; 2], seed: u64) -> TriMesh {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xDE_FEC7);
    let n = if count[1] > count[0] { rng.random_range(count[0]..=count[1]) } else { count[0] };
    let mut out = mesh.clone();
    if n == 0 || mesh.vertices.is_empty() {
        return out;
    }
    let (normals, _) = normals_and_neighbours(mesh);
    let size = mesh.diameter() as f32;
    for _ in 0..n {
        let centre_index = rng.random_range(0..mesh.vertices.len());
        let centre = mesh.vertices[centre_index];
        let depth = if depth_m[1] > depth_m[0] { rng.random_range(depth_m[0]..depth_m[1]) } else { depth_m[0] } as f32;
        let radius = depth * rng.random_range(2.0..4.0) + 0.04 * size;
        for (v, n) in out.vertices.iter_mut().zip(&normals) {
            let d = v.distance(centre);
            if d < radius {
                let w = 1.0 - (d / radius).powi(2);
                *v -= *n * depth * w * w;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::catalog::parametric::tetrapod;

    fn tetrapod_type() -> BlockType {
        BlockType::from_mesh("TP", "tetrapod", None, tetrapod(2.0), None)
    }

    #[test]
    fn a_varied_mould_keeps_height_and_changes_shape() {
        let t = tetrapod_type();
        let same = mould(&t, &[1.0; 4], 0.0);
        assert_eq!(same.vertices, t.mesh.vertices);
        let varied = mould(&t, &[1.1, 0.9, 1.05, 0.95], 0.0);
        assert!((varied.height() - 2.0).abs() < 1e-4);
        assert!((varied.volume() - t.volume).abs() > 0.01 * t.volume);
        assert!(varied.watertight());
    }

    #[test]
    fn wear_and_defects_stay_within_their_depth() {
        let t = tetrapod_type();
        let w = worn(t.mesh.clone(), 0.02);
        let moved = w.vertices.iter().zip(&t.mesh.vertices).map(|(a, b)| a.distance(*b)).fold(0.0f32, f32::max);
        assert!(moved > 0.005 && moved <= 0.02 + 1e-6, "worn by {moved}");
        let d = with_defects(&t.mesh, [2, 2], [0.03, 0.03], 5);
        let moved = d.vertices.iter().zip(&t.mesh.vertices).map(|(a, b)| a.distance(*b)).fold(0.0f32, f32::max);
        assert!(moved > 0.0 && moved <= 0.06 + 1e-6, "dented by {moved}");
        assert_eq!(d.vertices, with_defects(&t.mesh, [2, 2], [0.03, 0.03], 5).vertices);
        assert!(d.volume() < t.volume);
    }
}
