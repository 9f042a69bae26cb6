//! A small offscreen point renderer for previews and screenshots of clouds: orthographic
//! views (top, oblique), square splats with a depth test, eye-dome lighting for shape.
//! Runs on the CPU, so it works on any machine and in CI.

use glam::Vec3;
use image::{Rgb, RgbImage};

/// Camera direction.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum View {
    /// Straight down, x to the right, y up the image.
    Top,
    /// From the seaward side (−y), 35° above the horizon, 30° to the side.
    Oblique,
}

/// Image size and splat size.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderOptions {
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
    /// Camera direction.
    pub view: View,
    /// Splat side (px); 0 picks one from the point density.
    pub point_px: u32,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions { width: 1200, height: 900, view: View::Top, point_px: 0 }
    }
}

fn basis(view: View) -> (Vec3, Vec3, Vec3) {
    match view {
        View::Top => (Vec3::X, Vec3::Y, -Vec3::Z),
        View::Oblique => {
            let (az, el) = (30f32.to_radians(), 35f32.to_radians());
            let forward = Vec3::new(el.cos() * az.sin(), el.cos() * az.cos(), -el.sin()).normalize();
            let right = forward.cross(Vec3::Z).normalize();
            let up = right.cross(forward);
            (right, up, forward)
        }
    }
}

/// Renders points (with one colour each) to an image; the view is fitted to the points.
pub fn render(points: &[Vec3], colors: &[[u8; 3]], options: &RenderOptions) -> RgbImage {
    let (w, h) = (options.width.max(16), options.height.max(16));
    let mut image = RgbImage::from_pixel(w, h, Rgb([246, 246, 244]));
    if points.is_empty() {
        return image;
    }
    let (right, up, forward) = basis(options.view);
    let projected: Vec<(f32, f32, f32)> = points.iter().map(|p| (p.dot(right), p.dot(up), p.dot(forward))).collect();
    let (mut umin, mut umax, mut vmin, mut vmax) = (f32::MAX, f32::MIN, f32::MAX, f32::MIN);
    for &(u, v, _) in &projected {
        umin = umin.min(u);
        umax = umax.max(u);
        vmin = vmin.min(v);
        vmax = vmax.max(v);
    }
    let margin = 0.04;
    let scale = ((w as f32 * (1.0 - 2.0 * margin)) / (umax - umin).max(1e-6))
        .min((h as f32 * (1.0 - 2.0 * margin)) / (vmax - vmin).max(1e-6));
    let (cu, cv) = (0.5 * (umin + umax), 0.5 * (vmin + vmax));
    // Splat side from the mean spacing of points on screen.
    let px = if options.point_px > 0 {
        options.point_px
    } else {
        // Mean spacing over the screen area the points cover (8 px cells), so that
        // sparse outskirts do not inflate the splats of the dense parts.
        let cells: std::collections::HashSet<(i32, i32)> = projected
            .iter()
            .map(|&(u, v, _)| (((u - umin) * scale / 8.0) as i32, ((v - vmin) * scale / 8.0) as i32))
            .collect();
        let screen_area = cells.len() as f32 * 64.0;
        ((screen_area / points.len() as f32).sqrt() * 1.2).clamp(1.0, 8.0).round() as u32
    };
    let n = (w * h) as usize;
    let mut depth = vec![f32::INFINITY; n];
    let mut colour = vec![[0u8; 3]; n];
    let half = px as i64 / 2;
    for (i, &(u, v, d)) in projected.iter().enumerate() {
        let x = ((u - cu) * scale + 0.5 * w as f32) as i64;
        let y = (0.5 * h as f32 - (v - cv) * scale) as i64;
        let c = colors.get(i).copied().unwrap_or([90, 90, 90]);
        for dy in -half..(px as i64 - half) {
            for dx in -half..(px as i64 - half) {
                let (sx, sy) = (x + dx, y + dy);
                if sx < 0 || sy < 0 || sx >= w as i64 || sy >= h as i64 {
                    continue;
                }
                let k = sy as usize * w as usize + sx as usize;
                if d < depth[k] {
                    depth[k] = d;
                    colour[k] = c;
                }
            }
        }
    }
    // Eye-dome lighting: darken pixels whose neighbours are nearer the camera.
    let strength = 2.5 * scale;
    let r = px.max(2) as i64;
    for y in 0..h as i64 {
        for x in 0..w as i64 {
            let k = y as usize * w as usize + x as usize;
            let d = depth[k];
            if !d.is_finite() {
                continue;
            }
            let mut occlusion = 0.0f32;
            for (dx, dy) in [(r, 0), (-r, 0), (0, r), (0, -r), (r, r), (-r, -r), (r, -r), (-r, r)] {
                let (sx, sy) = (x + dx, y + dy);
                if sx < 0 || sy < 0 || sx >= w as i64 || sy >= h as i64 {
                    continue;
                }
                let dn = depth[sy as usize * w as usize + sx as usize];
                if dn.is_finite() {
                    occlusion += (d - dn).max(0.0);
                }
            }
            let shade = (-(occlusion * strength / 800.0)).exp().clamp(0.25, 1.0);
            let c = colour[k];
            image.put_pixel(
                x as u32,
                y as u32,
                Rgb([(c[0] as f32 * shade) as u8, (c[1] as f32 * shade) as u8, (c[2] as f32 * shade) as u8]),
            );
        }
    }
    image
}

/// A distinct colour per instance id (golden-ratio hues); id < 1 is grey.
pub fn instance_color(id: i64) -> [u8; 3] {
    if id < 1 {
        return [150, 146, 140];
    }
    let hue = (id as f64 * 0.618_033_988_75).fract();
    let sat = 0.55 + 0.3 * ((id * 7 % 5) as f64 / 4.0);
    let val = 0.75 + 0.2 * ((id * 3 % 4) as f64 / 3.0);
    hsv(hue, sat, val)
}

/// A colour for a height between `lo` and `hi` (blue – green – yellow – red).
pub fn height_color(z: f64, lo: f64, hi: f64) -> [u8; 3] {
    let t = ((z - lo) / (hi - lo).max(1e-9)).clamp(0.0, 1.0);
    hsv(0.66 * (1.0 - t), 0.75, 0.9)
}

fn hsv(h: f64, s: f64, v: f64) -> [u8; 3] {
    let i = (h * 6.0).floor();
    let f = h * 6.0 - i;
    let (p, q, t) = (v * (1.0 - s), v * (1.0 - f * s), v * (1.0 - (1.0 - f) * s));
    let (r, g, b) = match i as i64 % 6 {
        0 => (v, t, p),
        1 => (q, v, p),
        2 => (p, v, t),
        3 => (p, q, v),
        4 => (t, p, v),
        _ => (v, p, q),
    };
    [(r * 255.0) as u8, (g * 255.0) as u8, (b * 255.0) as u8]
}
