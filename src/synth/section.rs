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
    /// Median size of the stones of a rubble under-layer (m); 0 = smooth waves only.
    pub stone_size_m: f64,
    /// Height of a flat concrete cap on the crest (m); 0 = none.
    pub crest_cap_m: f64,
    /// Plan width of a berm on the slope (m); 0 = none.
    pub berm_width_m: f64,
    /// Level of the berm (m, scene z), between toe and crest.
    pub berm_z: f64,
}

impl Section {
    /// Extent across the breakwater, y (m).
    pub fn width_m(&self) -> f64 {
        if self.flat {
            return self.length_m;
        }
        self.toe_width_m + self.slope_width_m() + self.crest_width_m
    }

    /// Plan width of the slope (m), a berm included.
    pub fn slope_width_m(&self) -> f64 {
        if self.flat { 0.0 } else { (self.crest_z - self.toe_z).max(0.0) * self.slope_run + self.berm_width() }
    }

    fn berm_width(&self) -> f64 {
        if self.berm_width_m > 0.0 && self.berm_z > self.toe_z && self.berm_z < self.crest_z { self.berm_width_m } else { 0.0 }
    }

    /// Where the crest cap begins (plan y, m); beyond the area when there is none.
    pub fn cap_start_y(&self) -> f64 {
        if self.flat || self.crest_cap_m <= 0.0 {
            return f64::INFINITY;
        }
        self.toe_width_m + self.slope_width_m() + 0.25 * self.crest_width_m
    }

    /// Length of the ground surface across the section, measured along it (m).
    pub fn surface_width_m(&self) -> f64 {
        if self.flat {
            return self.length_m;
        }
        let rise = (self.crest_z - self.toe_z).max(0.0);
        let run = rise * self.slope_run;
        self.toe_width_m + (run * run + rise * rise).sqrt() + self.berm_width() + self.crest_width_m
    }

    /// Height of the smooth profile (no roughness) at `y`.
    pub fn profile_z(&self, y: f64) -> f64 {
        if self.flat {
            return self.toe_z;
        }
        let s = y - self.toe_width_m;
        let berm = self.berm_width();
        let to_berm = if berm > 0.0 { (self.berm_z - self.toe_z) * self.slope_run } else { f64::INFINITY };
        if s <= 0.0 {
            self.toe_z
        } else if y >= self.cap_start_y() {
            self.crest_z + self.crest_cap_m
        } else if s >= self.slope_width_m() {
            self.crest_z
        } else if s <= to_berm {
            self.toe_z + s / self.slope_run
        } else if s <= to_berm + berm {
            self.berm_z
        } else {
            self.berm_z + (s - to_berm - berm) / self.slope_run
        }
    }

    /// Builds the ground mesh on a grid of `cell_m`, extended by `margin_m` on every side
    /// so that blocks at the edges rest on ground too.
    pub fn mesh(&self, cell_m: f64, margin_m: f64) -> Ground {
        let rough = Roughness::new(self.seed, self.roughness_m);
        // Stones need a grid finer than themselves.
        let cell_m = if self.stone_size_m > 0.0 { (self.stone_size_m / 3.0).clamp(0.04, cell_m) } else { cell_m };
        let x0 = -margin_m;
        let y0 = -margin_m;
        let nx = ((self.length_m + 2.0 * margin_m) / cell_m).ceil() as usize + 1;
        let ny = ((self.width_m() + 2.0 * margin_m) / cell_m).ceil() as usize + 1;
        let mut vertices = Vec::with_capacity(nx * ny);
        for j in 0..ny {
            for i in 0..nx {
                let x = x0 + i as f64 * cell_m;
                let y = y0 + j as f64 * cell_m;
                let on_cap = y >= self.cap_start_y();
                let z = self.profile_z(y) + if on_cap { 0.0 } else { rough.at(x, y) };
                vertices.push(Vec3::new(x as f32, y as f32, z as f32));
            }
        }
        if self.stone_size_m > 0.0 {
            let stones = Stones::new(self, x0, y0, nx, ny, cell_m);
            stones.raise(&mut vertices, x0, y0, nx, ny, cell_m, &|y| y >= self.cap_start_y());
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

/// A rubble under-layer: faceted convex stones, each the intersection of half-spaces about
/// its centre, partly buried in the profile; the ground is the highest of profile and stones.
struct Stones {
    stones: Vec<Stone>,
}

struct Stone {
    centre: [f64; 3],
    /// Plan radius that bounds the stone (m).
    reach: f64,
    /// cos, sin of the stone's turn about z.
    turn: (f64, f64),
    /// Half-spaces m·q ≤ d in the stone frame.
    planes: Vec<([f64; 3], f64)>,
}

impl Stones {
    fn new(section: &Section, x0: f64, y0: f64, nx: usize, ny: usize, cell_m: f64) -> Stones {
        let mut rng = ChaCha8Rng::seed_from_u64(section.seed ^ 0x0057_01E5);
        let size = section.stone_size_m;
        let spacing = 0.7 * size;
        let (x1, y1) = (x0 + (nx - 1) as f64 * cell_m, y0 + (ny - 1) as f64 * cell_m);
        let mut stones = Vec::new();
        let mut y = y0;
        while y < y1 {
            let mut x = x0;
            while x < x1 {
                let cx = x + rng.random_range(0.0..spacing);
                let cy = y + rng.random_range(0.0..spacing);
                let s = size * rng.random_range(0.7..1.3);
                let half = [s * rng.random_range(0.4..0.62), s * rng.random_range(0.4..0.62), s * rng.random_range(0.25..0.4)];
                let mut planes: Vec<([f64; 3], f64)> = (0..3)
                    .flat_map(|k| {
                        let mut m = [0.0; 3];
                        m[k] = 1.0 / half[k];
                        let mut n = [0.0; 3];
                        n[k] = -1.0 / half[k];
                        [(m, 1.0), (n, 1.0)]
                    })
                    .collect();
                for _ in 0..10 {
                    let u: f64 = rng.random_range(-1.0..1.0);
                    let a: f64 = rng.random_range(0.0..std::f64::consts::TAU);
                    let r = (1.0 - u * u).sqrt();
                    let n = [r * a.cos() / half[0], r * a.sin() / half[1], u / half[2]];
                    planes.push((n, rng.random_range(0.75..0.95)));
                }
                let turn: f64 = rng.random_range(0.0..std::f64::consts::TAU);
                let base = section.profile_z(cy);
                let cz = base + half[2] * rng.random_range(-0.4..0.3);
                stones.push(Stone { centre: [cx, cy, cz], reach: half[0].max(half[1]) * 1.01, turn: (turn.cos(), turn.sin()), planes });
                x += spacing;
            }
            y += spacing;
        }
        Stones { stones }
    }

    /// Raises every grid vertex to the top of the stones over it, except where `skip(y)`.
    #[allow(clippy::too_many_arguments)]
    fn raise(&self, vertices: &mut [Vec3], x0: f64, y0: f64, nx: usize, ny: usize, cell_m: f64, skip: &dyn Fn(f64) -> bool) {
        for s in &self.stones {
            let [cx, cy, cz] = s.centre;
            let i0 = (((cx - s.reach - x0) / cell_m).floor().max(0.0) as usize).min(nx - 1);
            let i1 = (((cx + s.reach - x0) / cell_m).ceil().max(0.0) as usize).min(nx - 1);
            let j0 = (((cy - s.reach - y0) / cell_m).floor().max(0.0) as usize).min(ny - 1);
            let j1 = (((cy + s.reach - y0) / cell_m).ceil().max(0.0) as usize).min(ny - 1);
            for j in j0..=j1 {
                let y = y0 + j as f64 * cell_m;
                if skip(y) {
                    continue;
                }
                for i in i0..=i1 {
                    let x = x0 + i as f64 * cell_m;
                    let (dx, dy) = (x - cx, y - cy);
                    let (c, sn) = s.turn;
                    let (qx, qy) = (c * dx + sn * dy, -sn * dx + c * dy);
                    if let Some(top) = s.top(qx, qy) {
                        let v = &mut vertices[j * nx + i];
                        v.z = v.z.max((cz + top) as f32);
                    }
                }
            }
        }
    }
}

impl Stone {
    /// Height of the stone's top above its centre at plan offset (qx, qy) in its frame.
    fn top(&self, qx: f64, qy: f64) -> Option<f64> {
        let (mut upper, mut lower) = (f64::INFINITY, f64::NEG_INFINITY);
        for &(m, d) in &self.planes {
            let rest = d - m[0] * qx - m[1] * qy;
            if m[2] > 0.0 {
                upper = upper.min(rest / m[2]);
            } else if m[2] < 0.0 {
                lower = lower.max(rest / m[2]);
            } else if rest < 0.0 {
                return None;
            }
        }
        (upper >= lower).then_some(upper)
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
            stone_size_m: 0.0,
            crest_cap_m: 0.0,
            berm_width_m: 0.0,
            berm_z: 0.0,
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

    #[test]
    fn berm_cap_and_rubble_shape_the_ground() {
        let s = Section {
            length_m: 4.0,
            toe_z: -4.0,
            toe_width_m: 2.0,
            crest_z: 2.0,
            crest_width_m: 2.0,
            slope_run: 1.5,
            roughness_m: 0.0,
            flat: false,
            seed: 3,
            stone_size_m: 0.3,
            crest_cap_m: 0.4,
            berm_width_m: 1.5,
            berm_z: -1.0,
        };
        assert!((s.slope_width_m() - 10.5).abs() < 1e-12);
        // The berm: flat at -1 from 4.5 m up the slope for 1.5 m.
        assert!((s.profile_z(2.0 + 5.0) + 1.0).abs() < 1e-12);
        assert!((s.profile_z(2.0 + 6.0) + 1.0).abs() < 1e-12);
        assert!(s.profile_z(2.0 + 7.0) > -1.0);
        // The cap: a step up a quarter of the crest in.
        assert_eq!(s.profile_z(2.0 + 10.5 + 0.1), 2.0);
        assert_eq!(s.profile_z(2.0 + 10.5 + 1.0), 2.4);
        let g = s.mesh(0.25, 1.0);
        // Stones stand above the profile on the slope, up to about their size; the cap stays flat.
        let ys: Vec<f64> = (0..200).map(|k| 2.2 + 4.0 * k as f64 / 200.0).collect();
        let above: Vec<f64> = ys.iter().map(|&y| g.height(1.7, y) - s.profile_z(y)).collect();
        let max = above.iter().cloned().fold(f64::MIN, f64::max);
        assert!(above.iter().all(|&d| d > -1e-6), "never below the profile");
        assert!(max > 0.05 && max < 0.4, "stones of ~0.3 m, highest {max}");
        assert!((g.height(2.0, 2.0 + 10.5 + 1.2) - 2.4).abs() < 1e-6);
    }
}
