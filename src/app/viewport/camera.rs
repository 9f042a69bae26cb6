//! The orbit camera of the 3D viewport, in scene coordinates (metres relative to the scene
//! origin, z up). Pure math: no UI, no GPU.

use glam::{Mat4, Vec2, Vec3};

/// View presets.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Preset {
    /// Looking down, +y up on screen.
    Top,
    /// Looking along +y (from the sea side).
    Front,
    /// Looking along -x.
    Side,
    /// The default oblique view.
    Oblique,
}

impl Preset {
    /// Parses "top", "front", "side" or "oblique".
    pub fn parse(s: &str) -> Option<Preset> {
        match s {
            "top" => Some(Preset::Top),
            "front" => Some(Preset::Front),
            "side" => Some(Preset::Side),
            "oblique" => Some(Preset::Oblique),
            _ => None,
        }
    }
}

/// An orbit camera: looks at `target` from `distance` away, in direction (`yaw`, `pitch`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// The point orbited about (scene frame).
    pub target: Vec3,
    /// Distance of the eye from the target (m).
    pub distance: f32,
    /// Azimuth of the eye seen from the target, radians from +x towards +y.
    pub yaw: f32,
    /// Elevation of the eye, radians (positive: above).
    pub pitch: f32,
    /// Vertical field of view, radians.
    pub fov_y: f32,
}

const MAX_PITCH: f32 = 89.9 * std::f32::consts::PI / 180.0;

impl Default for Camera {
    fn default() -> Self {
        Camera { target: Vec3::ZERO, distance: 20.0, yaw: -1.2, pitch: 0.6, fov_y: 45f32.to_radians() }
    }
}

impl Camera {
    /// Unit vector from the target to the eye.
    pub fn back(&self) -> Vec3 {
        Vec3::new(self.pitch.cos() * self.yaw.cos(), self.pitch.cos() * self.yaw.sin(), self.pitch.sin())
    }

    /// The eye position.
    pub fn eye(&self) -> Vec3 {
        self.target + self.back() * self.distance
    }

    /// Screen-right and screen-up directions in the scene frame.
    pub fn right_up(&self) -> (Vec3, Vec3) {
        let forward = -self.back();
        let right = forward.cross(Vec3::Z).try_normalize().unwrap_or(Vec3::X);
        (right, right.cross(forward))
    }

    /// `point_in_view = view_from_world * point_in_world`.
    pub fn view_from_world(&self) -> Mat4 {
        let (_, up) = self.right_up();
        glam::camera::rh::view::look_at_mat4(self.eye(), self.target, up)
    }

    /// Perspective projection (wgpu depth 0..1) with near/far planes from the distance.
    pub fn clip_from_view(&self, aspect: f32) -> Mat4 {
        let near = (self.distance * 0.005).max(0.01);
        let far = self.distance * 50.0 + 1000.0;
        glam::camera::rh::proj::directx::perspective(self.fov_y, aspect.max(1e-3), near, far)
    }

    /// `clip_from_world` for a viewport of this aspect ratio.
    pub fn clip_from_world(&self, aspect: f32) -> Mat4 {
        self.clip_from_view(aspect) * self.view_from_world()
    }

    /// Rotates about the target by a mouse drag in points.
    pub fn orbit(&mut self, drag: Vec2) {
        self.yaw -= drag.x * 0.008;
        self.pitch = (self.pitch + drag.y * 0.008).clamp(-MAX_PITCH, MAX_PITCH);
    }

    /// Metres per screen point at the target's depth, for a viewport `height` points tall.
    pub fn metres_per_point(&self, height: f32) -> f32 {
        2.0 * self.distance * (self.fov_y * 0.5).tan() / height.max(1.0)
    }

    /// Moves target and eye so that the scene follows a drag of `drag` points.
    pub fn pan(&mut self, drag: Vec2, height: f32) {
        let (right, up) = self.right_up();
        let m = self.metres_per_point(height);
        self.target += (-right * drag.x + up * drag.y) * m;
    }

    /// The ray through a point of the viewport: `ndc` in -1..1 (y up). Returns origin and unit direction.
    pub fn ray(&self, ndc: Vec2, aspect: f32) -> (Vec3, Vec3) {
        let (right, up) = self.right_up();
        let t = (self.fov_y * 0.5).tan();
        let dir = (-self.back() + right * ndc.x * t * aspect + up * ndc.y * t).normalize();
        (self.eye(), dir)
    }

    /// Zooms by `factor` (< 1 closer) towards the scene point under the cursor (`ndc`), so
    /// that point stays under the cursor. `hit` is that point when known (a picked point),
    /// else the cursor ray meets the plane through the target facing the camera.
    pub fn zoom_towards(&mut self, factor: f32, ndc: Vec2, aspect: f32, hit: Option<Vec3>) {
        let factor = factor.clamp(0.05, 20.0);
        let p = hit.unwrap_or_else(|| {
            let (o, d) = self.ray(ndc, aspect);
            let n = self.back();
            let denom = d.dot(n);
            if denom.abs() < 1e-6 { self.target } else { o + d * ((self.target - o).dot(n) / denom) }
        });
        let eye = p + (self.eye() - p) * factor;
        let target = p + (self.target - p) * factor;
        self.target = target;
        self.distance = (eye - target).length().max(0.05);
    }

    /// Frames a box (scene frame): target at its centre, the whole box in view.
    pub fn fit(&mut self, min: Vec3, max: Vec3) {
        if !(min.is_finite() && max.is_finite()) || min.cmpgt(max).any() {
            return;
        }
        self.target = (min + max) * 0.5;
        let radius = ((max - min).length() * 0.5).max(0.5);
        self.distance = radius / (self.fov_y * 0.5).sin() * 1.05;
    }

    /// Turns to a preset direction, keeping target and distance.
    pub fn preset(&mut self, p: Preset) {
        use std::f32::consts::FRAC_PI_2;
        let (yaw, pitch) = match p {
            Preset::Top => (-FRAC_PI_2, MAX_PITCH),
            Preset::Front => (-FRAC_PI_2, 0.0),
            Preset::Side => (0.0, 0.0),
            Preset::Oblique => (-1.2, 0.6),
        };
        self.yaw = yaw;
        self.pitch = pitch;
    }

    /// Projects a scene point to normalised device coordinates (x, y in -1..1, y up) and
    /// depth; `None` behind the eye.
    pub fn project(&self, p: Vec3, aspect: f32) -> Option<Vec3> {
        let c = self.clip_from_world(aspect) * p.extend(1.0);
        (c.w > 1e-6).then(|| c.truncate() / c.w)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_target_projects_to_the_centre() {
        let c = Camera { target: Vec3::new(3.0, 4.0, 1.0), ..Camera::default() };
        let p = c.project(c.target, 1.5).unwrap();
        assert!(p.x.abs() < 1e-5 && p.y.abs() < 1e-5, "{p}");
        assert!(p.z > 0.0 && p.z < 1.0);
    }

    #[test]
    fn a_ray_through_a_projected_point_passes_through_it() {
        let c = Camera::default();
        let q = Vec3::new(1.0, -2.0, 0.5);
        let ndc = c.project(q, 1.6).unwrap();
        let (o, d) = c.ray(ndc.truncate(), 1.6);
        let off = (q - o) - d * (q - o).dot(d);
        assert!(off.length() < 1e-3, "{off}");
    }

    #[test]
    fn zoom_keeps_the_point_under_the_cursor() {
        let mut c = Camera::default();
        let ndc = Vec2::new(0.4, -0.3);
        let (o, d) = c.ray(ndc, 1.5);
        let hit = o + d * 15.0;
        c.zoom_towards(0.5, ndc, 1.5, Some(hit));
        let p = c.project(hit, 1.5).unwrap();
        assert!((p.truncate() - ndc).length() < 1e-3, "{p} vs {ndc}");
    }

    #[test]
    fn top_view_looks_down_with_north_up() {
        let mut c = Camera::default();
        c.preset(Preset::Top);
        let (right, up) = c.right_up();
        assert!(c.back().z > 0.999);
        assert!(right.x > 0.99 && up.y > 0.99, "{right} {up}");
    }

    #[test]
    fn fit_shows_the_whole_box() {
        let mut c = Camera::default();
        let (min, max) = (Vec3::new(0.0, 0.0, -5.0), Vec3::new(16.0, 14.0, 4.0));
        c.fit(min, max);
        for corner in [min, max, Vec3::new(min.x, max.y, min.z), Vec3::new(max.x, min.y, max.z)] {
            let p = c.project(corner, 1.0).unwrap();
            assert!(p.x.abs() <= 1.0 && p.y.abs() <= 1.0, "{corner} -> {p}");
        }
    }
}
