//! The ground the blocks rest on: a breakwater cross-section (toe berm, armour slope,
//! crest) or flat ground for loose piles, with under-layer roughness, as a triangle mesh.
//!
//! Scene frame: x runs along the breakwater, y across it, rising landwards (+y), z up;
//! z = 0 is the datum the water level is given against.

use crate::catalog::TriMesh;
use glam::Vec3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Shape of the ground.
#[derive(Clone, Debug, PartialEq)]
pub struct Section {
    /// Extent along the breakwater, x (m).
    pub length_m: f64,
    /// Height of the toe berm (m).
    pub toe_z: f64,
    /// Width of the toe berm, y (m).
    pub toe_width_m: f64,
    /// Height of the crest (m).
    pub crest_z: f64,
    /// Width of the crest, y (m).
    pub crest_width_m: f64,
    /// Slope as horizontal run per unit rise (1.5 for a 1:1.5 slope).
    pub slope_run: f64,
    /// Amplitude of the under-layer roughness (m).
    pub roughness_m: f64,
    /// Flat ground instead of a sloped section (loose piles).
    pub flat: bool,
    /// Seed of the roughness.
    pub seed: u64,
}

impl Section {
    /// Extent across the breakwater, y (m).
    pub fn width_m(&self) -> f64 {
        if self.flat {
            return self.length_m;
        }
        self.toe_width_m + self.slope_width_m() + self.crest_width_m
    }

    /// Plan width of the slope (m).
    pub fn slope_width_m(&self) -> f64 {
        if self.flat { 0.0 } else { (self.crest_z - self.toe_z).max(0.0) * self.slope_run }
    }

    /// Length of the ground surface across the section, measured along it (m).
    pub fn surface_width_m(&self) -> f64 {
        if self.flat {
            return self.length_m;
        }
        let rise = (self.crest_z - self.toe_z).max(0.0);
        self.toe_width_m + (self.slope_width_m().powi(2) + rise * rise).sqrt() + self.crest_width_m
    }

    /// Height of the smooth profile (no roughness) at `y`.
    pub fn profile_z(&self, y: f64) -> f64 {
        if self.flat {
            return self.toe_z;
        }
        let s = y - self.toe_width_m;
        if s <= 0.0 {
            self.toe_z
        } else if s >= self.slope_width_m() {
            self.crest_z
        } else {
            self.toe_z + s / self.slope_run
        }
    }

    /// Builds the ground mesh on a grid of `cell_m`, extended by `margin_m` on every side
    /// so that blocks at the edges rest on ground too.
    pub fn mesh(&self, cell_m: f64, margin_m: f64) -> Ground {
        let rough = Roughness::new(self.seed, self.roughness_m);
        let x0 = -margin_m;
        let y0 = -margin_m;
        let nx = ((self.length_m + 2.0 * margin_m) / cell_m).ceil() as usize + 1;
        let ny = ((self.width_m() + 2.0 * margin_m) / cell_m).ceil() as usize + 1;
        let mut vertices = Vec::with_capacity(nx * ny);
        for j in 0..ny {
            for i in 0..nx {
                let x = x0 + i as f64 * cell_m;
                let y = y0 + j as f64 * cell_m;
                let z = self.profile_z(y) + rough.at(x, y);
                vertices.push(Vec3::new(x as f32, y as f32, z as f32));
            }
        }
        let mut triangles = Vec::with_capacity((nx - 1) * (ny - 1) * 2);
        for j in 0..ny - 1 {
            for i in 0..nx - 1 {
                let a = (j * nx + i) as u32;
                let b = a + 1;
                let c = a + nx as u32;
                let d = c + 1;
                // Counter-clockwise seen from above: normals point up.
                triangles.push([a, b, d]);
                triangles.push([a, d, c]);
            }
        }
        Ground { mesh: TriMesh { vertices, triangles }, x0, y0, cell_m, nx, ny }
    }
}

/// The ground as a height grid and its triangle mesh.
#[derive(Clone, Debug)]
pub struct Ground {
    /// Triangles, normals up.
    pub mesh: TriMesh,
    x0: f64,
    y0: f64,
    cell_m: f64,
    nx: usize,
    ny: usize,
}

impl Ground {
    /// Ground height at (x, y), bilinear between grid nodes (clamped at the edges).
    pub fn height(&self, x: f64, y: f64) -> f64 {
        let fx = ((x - self.x0) / self.cell_m).clamp(0.0, (self.nx - 1) as f64 - 1e-9);
        let fy = ((y - self.y0) / self.cell_m).clamp(0.0, (self.ny - 1) as f64 - 1e-9);
        let (i, j) = (fx.floor() as usize, fy.floor() as usize);
        let (tx, ty) = (fx - i as f64, fy - j as f64);
        let z = |i: usize, j: usize| self.mesh.vertices[j * self.nx + i].z as f64;
        let z0 = z(i, j) * (1.0 - tx) + z(i + 1, j) * tx;
        let z1 = z(i, j + 1) * (1.0 - tx) + z(i + 1, j + 1) * tx;
        z0 * (1.0 - ty) + z1 * ty
    }
}

/// Smooth seeded roughness: a sum of a few random plane waves, standing in for the
/// rock under-layer (wavelengths 0.6–3 m).
struct Roughness {
    waves: Vec<(f64, f64, f64, f64)>,
}

impl Roughness {
    fn new(seed: u64, amplitude: f64) -> Roughness {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x0B0D_0B0D);
        let n = 8;
        let waves = (0..n)
            .map(|_| {
                let wavelength: f64 = rng.random_range(0.6..3.0);
                let dir: f64 = rng.random_range(0.0..std::f64::consts::TAU);
                let k = std::f64::consts::TAU / wavelength;
                let phase: f64 = rng.random_range(0.0..std::f64::consts::TAU);
                (k * dir.cos(), k * dir.sin(), phase, amplitude / (n as f64).sqrt())
            })
            .collect();
        Roughness { waves }
    }

    fn at(&self, x: f64, y: f64) -> f64 {
        self.waves.iter().map(|&(kx, ky, ph, a)| a * (kx * x + ky * y + ph).sin()).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn profile_rises_from_toe_to_crest() {
        let s = Section {
            length_m: 6.0,
            toe_z: -4.0,
            toe_width_m: 2.0,
            crest_z: 2.0,
            crest_width_m: 2.0,
            slope_run: 1.5,
            roughness_m: 0.0,
            flat: false,
            seed: 1,
        };
        assert_eq!(s.width_m(), 2.0 + 9.0 + 2.0);
        assert_eq!(s.profile_z(1.0), -4.0);
        assert!((s.profile_z(2.0 + 4.5) - (-1.0)).abs() < 1e-12);
        assert_eq!(s.profile_z(12.5), 2.0);
        let g = s.mesh(0.25, 1.0);
        assert!((g.height(3.0, 2.0 + 4.5) + 1.0).abs() < 1e-6);
        assert!(g.mesh.check_watertight().is_err(), "an open ground sheet, not a solid");
        assert!(g.mesh.triangle_normal(0).z > 0.9);
    }
}
