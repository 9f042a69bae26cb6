//! The 3D viewport: the session's points and blocks drawn by the custom wgpu renderer
//! ([`renderer`]), camera control ([`camera`]), picking and the point under the cursor.
//!
//! The viewport keeps CPU-side vertex data built from the session and rebuilds it when the
//! session's generation numbers change; the renderer uploads what changed.

pub mod camera;
pub mod colors;
pub mod renderer;

use self::camera::{Camera, Preset};
use self::colors::{BlockColor, PointColor};
use self::renderer::{Frame, LineVertex, MeshVertex, Tagged, ViewportCallback};
use super::state::Session;
use glam::{DVec3, Vec2, Vec3};
use std::collections::HashMap;
use std::sync::Arc;

/// Most points drawn while the camera moves; the budget adapts below this to keep moving
/// frames near [`TARGET_FRAME`].
pub const MOVING_BUDGET: usize = 2_000_000;
/// Fewest points drawn while moving.
pub const MIN_MOVING_BUDGET: usize = 50_000;
/// Frame time the moving budget aims at.
pub const TARGET_FRAME: std::time::Duration = std::time::Duration::from_millis(40);
/// Points drawn when it is still (on a GPU).
pub const STILL_BUDGET: usize = 50_000_000;
/// Points drawn when still on a software renderer (llvmpipe draws about a million splats a
/// second on two cores, so more would make every repaint take seconds).
pub const SOFTWARE_STILL_BUDGET: usize = 1_000_000;

/// Draw order and positions of a scene's points, made off the UI thread.
struct Prepared {
    /// Global point index (over all clouds, in scene order) of each draw slot.
    order: Arc<Vec<u32>>,
    /// First global index of each cloud.
    starts: Arc<Vec<usize>>,
    positions: Vec<[f32; 3]>,
}

type ColorKey = (u64, u64, PointColor);

/// The point-cloud part of the viewport data.
#[derive(Default)]
struct CloudData {
    order: Arc<Vec<u32>>,
    starts: Arc<Vec<usize>>,
    positions: Tagged<[f32; 3]>,
    colors: Tagged<[u8; 4]>,
    /// Scene generation of `positions`.
    positions_for: u64,
    /// (scene generation, plan generation, mode) of `colors`.
    colors_for: Option<ColorKey>,
    pending_positions: Option<(u64, std::sync::mpsc::Receiver<Prepared>)>,
    pending_colors: Option<(ColorKey, std::sync::mpsc::Receiver<Vec<[u8; 4]>>)>,
}

/// One block's triangles among the mesh vertices, for picking.
struct BlockSpan {
    id: u32,
    center: Vec3,
    radius: f32,
    vertices: std::ops::Range<usize>,
}

#[derive(Default)]
struct MeshData {
    mesh: Tagged<MeshVertex>,
    lines: Tagged<LineVertex>,
    spans: Vec<BlockSpan>,
    made_for: (u64, Option<BlockColor>, bool),
}

/// What the user did in the viewport this frame.
#[derive(Default, Debug, PartialEq)]
pub struct ViewportOutput {
    /// A click: the block under it, or `Some(None)` for empty space.
    pub clicked: Option<Option<u32>>,
}

/// The 3D view and its options.
pub struct Viewport {
    /// The camera.
    pub camera: Camera,
    /// Point colouring.
    pub point_color: PointColor,
    /// Block colouring.
    pub block_color: BlockColor,
    /// Smallest splat size in pixels.
    pub point_px: f32,
    /// Splat size in metres.
    pub point_m: f32,
    /// Draw the points.
    pub show_points: bool,
    /// Draw the blocks.
    pub show_blocks: bool,
    /// See-through blocks.
    pub transparent: bool,
    /// Block edges.
    pub wireframe: bool,
    /// Point budget when still.
    pub still_budget: usize,
    /// Point budget while moving (adapted to the measured frame time).
    pub moving_budget: usize,
    last_frame: Option<std::time::Instant>,
    cloud: CloudData,
    mesh: MeshData,
    fitted_for: u64,
    last_motion: f64,
    /// Survey coordinates of the point under the cursor.
    pub hovered_point: Option<DVec3>,
    hover_key: Option<(Vec2, Camera)>,
    /// Whether a renderer is installed (false: no wgpu; the viewport says so).
    pub gpu: bool,
    /// Points drawn in the last frame.
    pub drawn_points: usize,
    /// Where the viewport was in the last frame (points).
    pub last_rect: Option<egui::Rect>,
    /// The last frame found its point data out of date for the session.
    stale: bool,
    prepared: Option<Prepared>,
    generation: u64,
}

impl Default for Viewport {
    fn default() -> Self {
        Viewport {
            camera: Camera::default(),
            point_color: PointColor::Height,
            block_color: BlockColor::Type,
            point_px: 2.0,
            point_m: 0.05,
            show_points: true,
            show_blocks: true,
            transparent: false,
            wireframe: false,
            moving_budget: MOVING_BUDGET / 4,
            still_budget: STILL_BUDGET,
            last_frame: None,
            cloud: CloudData::default(),
            mesh: MeshData::default(),
            fitted_for: 0,
            last_motion: f64::NEG_INFINITY,
            hovered_point: None,
            hover_key: None,
            gpu: false,
            drawn_points: 0,
            last_rect: None,
            stale: false,
            prepared: None,
            generation: 0,
        }
    }
}

fn rgba(c: [u8; 3]) -> [u8; 4] {
    [c[0], c[1], c[2], 255]
}

impl Viewport {
    fn next_generation(&mut self) -> u64 {
        self.generation += 1;
        self.generation
    }

    /// Sets the budgets for the adapter: a software renderer (`cpu`) draws fewer points.
    pub fn set_software_renderer(&mut self, cpu: bool) {
        self.still_budget = if cpu { SOFTWARE_STILL_BUDGET } else { STILL_BUDGET };
    }

    /// Treats this frame as camera motion (the moving point budget applies).
    pub fn mark_moving(&mut self) {
        self.last_motion = f64::INFINITY;
    }

    /// Frames everything: the clouds, else the blocks.
    pub fn fit(&mut self, session: &Session) {
        let origin = session.origin();
        let (min, max) = match &session.scene {
            Some(s) if !s.is_empty() => {
                let b = s.bounds();
                ((b.min - origin).as_vec3(), (b.max - origin).as_vec3())
            }
            _ => {
                let mut min = Vec3::splat(f32::INFINITY);
                let mut max = Vec3::splat(f32::NEG_INFINITY);
                for b in &session.plan.blocks {
                    let p = (b.position_vec() - origin).as_vec3();
                    min = min.min(p - 1.5);
                    max = max.max(p + 1.5);
                }
                (min, max)
            }
        };
        self.camera.fit(min, max);
    }

    /// Turns to a preset and frames the scene.
    pub fn preset(&mut self, session: &Session, p: Preset) {
        self.camera.preset(p);
        self.fit(session);
    }

    fn sync_cloud(&mut self, session: &Session) {
        let t0 = std::time::Instant::now();
        self.sync_cloud_inner(session);
        if std::env::var_os("BLOCKSCAN_PROFILE").is_some() {
            eprintln!("sync_cloud {:?}", t0.elapsed());
        }
    }

    fn sync_cloud_inner(&mut self, session: &Session) {
        let scene_gen = session.scene_generation;
        let Some(scene) = session.scene.clone() else {
            self.stale = false;
            if self.cloud.positions_for != scene_gen {
                self.cloud = CloudData { positions_for: scene_gen, ..Default::default() };
                self.cloud.positions.generation = self.next_generation();
                self.cloud.colors.generation = self.next_generation();
            }
            return;
        };
        // Draw order and positions: a seeded shuffle, so that any prefix is an even thinning.
        use std::sync::mpsc::TryRecvError;
        if let Some((g, rx)) = &self.cloud.pending_positions
            && let Err(TryRecvError::Disconnected) = rx.try_recv().map(|p| {
                // Sent: take it in below (a second try_recv would find the channel empty).
                self.prepared = Some(p);
            })
        {
            // The thread died (a bug): keep what is drawn rather than retry forever.
            let g = *g;
            self.cloud.pending_positions = None;
            self.cloud.positions_for = g;
        }
        // A result for an older scene is dropped (a new preparation starts below).
        if let Some(p) = self.prepared.take()
            && let Some((g, _)) = self.cloud.pending_positions.take()
            && g == scene_gen
        {
            self.cloud.order = p.order;
            self.cloud.starts = p.starts;
            self.cloud.positions = Tagged { generation: self.next_generation(), data: Arc::new(p.positions) };
            self.cloud.positions_for = g;
        }
        if self.cloud.positions_for != scene_gen
            && self.cloud.pending_positions.as_ref().is_none_or(|(g, _)| *g != scene_gen)
        {
            let (tx, rx) = std::sync::mpsc::channel();
            let sc = scene.clone();
            std::thread::spawn(move || {
                // The receiver may be gone (a newer scene); nothing to do then.
                let t = std::time::Instant::now();
                let p = prepare_points(&sc);
                if std::env::var_os("BLOCKSCAN_PROFILE").is_some() {
                    eprintln!("prepare points {:?}", t.elapsed());
                }
                let _ = tx.send(p);
            });
            self.cloud.pending_positions = Some((scene_gen, rx));
        }
        if self.cloud.positions_for != scene_gen {
            self.stale = true;
            return;
        }
        let plan_matters = matches!(self.point_color, PointColor::Type | PointColor::Fitness | PointColor::Distance);
        let key: ColorKey = (scene_gen, if plan_matters { session.plan_generation } else { 0 }, self.point_color);
        if let Some((k, rx)) = &self.cloud.pending_colors {
            let k = *k;
            match rx.try_recv() {
                Ok(c) => {
                    self.cloud.pending_colors = None;
                    if k.0 == scene_gen {
                        self.cloud.colors = Tagged { generation: self.next_generation(), data: Arc::new(c) };
                        self.cloud.colors_for = Some(k);
                    }
                }
                Err(TryRecvError::Disconnected) => {
                    // The thread died (a bug): keep the old colours rather than retry forever.
                    self.cloud.pending_colors = None;
                    self.cloud.colors_for = Some(k);
                }
                Err(TryRecvError::Empty) => {}
            }
        }
        self.stale = self.cloud.colors_for != Some(key);
        if self.cloud.colors_for != Some(key) && self.cloud.pending_colors.as_ref().is_none_or(|(k, _)| *k != key) {
            let (tx, rx) = std::sync::mpsc::channel();
            let inputs = ColorInputs::new(session, self.point_color);
            let (order, starts) = (self.cloud.order.clone(), self.cloud.starts.clone());
            std::thread::spawn(move || {
                let t = std::time::Instant::now();
                let c = point_colors(&scene, &order, &starts, &inputs);
                if std::env::var_os("BLOCKSCAN_PROFILE").is_some() {
                    eprintln!("point colours {:?}", t.elapsed());
                }
                let _ = tx.send(c);
            });
            self.cloud.pending_colors = Some((key, rx));
        }
    }

    /// Whether point data is still being prepared in the background, or is out of date and
    /// will be at the next frame.
    pub fn preparing(&self) -> bool {
        let has_points = !self.cloud.positions.data.is_empty();
        self.cloud.pending_positions.is_some()
            || self.cloud.pending_colors.is_some()
            || self.stale
            || (has_points && self.cloud.colors_for.map(|k| k.2) != Some(self.point_color))
    }

    fn sync_mesh(&mut self, session: &Session) {
        let key = (session.plan_generation, Some(self.block_color), self.wireframe);
        if self.mesh.made_for == key {
            return;
        }
        let (mesh, lines, spans) = build_meshes(session, self.block_color, self.wireframe);
        self.mesh.mesh = Tagged { generation: self.next_generation(), data: Arc::new(mesh) };
        self.mesh.lines = Tagged { generation: self.next_generation(), data: Arc::new(lines) };
        self.mesh.spans = spans;
        self.mesh.made_for = key;
    }

    /// The block under a ray (scene frame), nearest first hit.
    pub fn pick_block(&self, origin: Vec3, dir: Vec3) -> Option<u32> {
        let verts = &self.mesh.mesh.data;
        let mut best: Option<(f32, u32)> = None;
        for span in &self.mesh.spans {
            let oc = span.center - origin;
            let along = oc.dot(dir);
            if (oc - dir * along).length_squared() > span.radius * span.radius {
                continue;
            }
            let Some(tris) = verts.get(span.vertices.clone()) else { continue };
            for t in tris.chunks_exact(3) {
                let [a, b, c] = [0, 1, 2].map(|k| Vec3::from_array(t[k].pos));
                if let Some(d) = ray_triangle(origin, dir, a, b, c)
                    && best.is_none_or(|(bd, _)| d < bd)
                {
                    best = Some((d, span.id));
                }
            }
        }
        best.map(|(_, id)| id)
    }

    /// The point nearest the cursor ray within `radius_px`, nearest the eye among close ones.
    fn pick_point(&self, ndc: Vec2, aspect: f32, size: Vec2, radius_px: f32) -> Option<Vec3> {
        let clip_from_world = self.camera.clip_from_world(aspect);
        let n = self.cloud.positions.data.len().min(2_000_000);
        let mut best: Option<(f32, Vec3)> = None;
        let r_ndc = Vec2::new(2.0 * radius_px / size.x.max(1.0), 2.0 * radius_px / size.y.max(1.0));
        for p in self.cloud.positions.data.iter().take(n) {
            let p = Vec3::from_array(*p);
            let c = clip_from_world * p.extend(1.0);
            if c.w <= 0.0 {
                continue;
            }
            let q = Vec2::new(c.x / c.w, c.y / c.w);
            let d = (q - ndc) / r_ndc;
            if d.length_squared() <= 1.0 && best.is_none_or(|(bw, _)| c.w < bw) {
                best = Some((c.w, p));
            }
        }
        best.map(|(_, p)| p)
    }

    /// Draws the viewport into the rest of `ui` and handles camera input.
    pub fn ui(&mut self, ui: &mut egui::Ui, session: &Session) -> ViewportOutput {
        let mut out = ViewportOutput::default();
        let (rect, response) = ui.allocate_exact_size(ui.available_size(), egui::Sense::click_and_drag());
        self.last_rect = Some(rect);
        self.sync_cloud(session);
        self.sync_mesh(session);
        if self.fitted_for != session.scene_generation && (session.scene.is_some() || !session.plan.blocks.is_empty())
        {
            self.fit(session);
            self.fitted_for = session.scene_generation;
        }
        let aspect = rect.width() / rect.height().max(1.0);
        let now = ui.input(|i| i.time);
        let to_ndc = |p: egui::Pos2| {
            Vec2::new((p.x - rect.left()) / rect.width() * 2.0 - 1.0, 1.0 - (p.y - rect.top()) / rect.height() * 2.0)
        };

        let mut moved = false;
        let shift = ui.input(|i| i.modifiers.shift);
        if response.dragged_by(egui::PointerButton::Primary) && !shift {
            let d = response.drag_delta();
            self.camera.orbit(Vec2::new(d.x, d.y));
            moved = true;
        } else if response.dragged_by(egui::PointerButton::Secondary)
            || response.dragged_by(egui::PointerButton::Middle)
            || (response.dragged_by(egui::PointerButton::Primary) && shift)
        {
            let d = response.drag_delta();
            self.camera.pan(Vec2::new(d.x, d.y), rect.height());
            moved = true;
        }
        if let Some(pos) = response.hover_pos() {
            let scroll = ui.input(|i| i.smooth_scroll_delta.y);
            if scroll != 0.0 {
                let hit = self.hovered_point.map(|p| (p - session.origin()).as_vec3());
                self.camera.zoom_towards((-scroll * 0.002).exp(), to_ndc(pos), aspect, hit);
                moved = true;
            }
        }
        if response.clicked()
            && let Some(pos) = response.interact_pointer_pos()
        {
            let (o, d) = self.camera.ray(to_ndc(pos), aspect);
            out.clicked = Some(self.pick_block(o, d));
        }
        if moved {
            self.last_motion = now;
        }
        let moving = now - self.last_motion < 0.25;
        if self.last_motion.is_infinite() && self.last_motion > 0.0 {
            self.last_motion = now;
        }
        if moving {
            ui.ctx().request_repaint_after(std::time::Duration::from_millis(300));
        }

        // The point under the cursor, once the camera is still.
        match response.hover_pos() {
            Some(pos) if !moving && self.show_points => {
                let key = (Vec2::new(pos.x, pos.y), self.camera);
                if self.hover_key != Some(key) {
                    self.hover_key = Some(key);
                    let size = Vec2::new(rect.width(), rect.height());
                    self.hovered_point =
                        self.pick_point(to_ndc(pos), aspect, size, 4.0).map(|p| session.origin() + p.as_dvec3());
                }
            }
            Some(_) => {}
            None => {
                self.hovered_point = None;
                self.hover_key = None;
            }
        }

        let ppp = ui.ctx().pixels_per_point();
        let size_px = [(rect.width() * ppp).round().max(1.0) as u32, (rect.height() * ppp).round().max(1.0) as u32];
        // Adapt the moving budget to the wall time between consecutive moving frames.
        let wall = std::time::Instant::now();
        if moving {
            if let Some(prev) = self.last_frame {
                let dt = wall.duration_since(prev);
                if dt > TARGET_FRAME * 3 / 2 {
                    self.moving_budget = (self.moving_budget * 2 / 3).max(MIN_MOVING_BUDGET);
                } else if dt < TARGET_FRAME * 2 / 3 {
                    self.moving_budget = (self.moving_budget * 5 / 4).min(MOVING_BUDGET);
                }
            }
            self.last_frame = Some(wall);
        } else {
            self.last_frame = None;
        }
        let budget = if moving { self.moving_budget.min(self.still_budget) } else { self.still_budget };
        let n = if self.show_points { self.cloud.positions.data.len().min(budget) } else { 0 };
        self.drawn_points = n;
        let frame = Frame {
            size_px,
            clip_from_world: self.camera.clip_from_world(aspect),
            eye: self.camera.eye(),
            focal_px: size_px[1] as f32 / (2.0 * (self.camera.fov_y * 0.5).tan()),
            point_px: self.point_px * ppp,
            point_m: self.point_m,
            points: self.cloud.positions.clone(),
            point_colors: self.cloud.colors.clone(),
            draw_points: n as u32,
            fast_points: moving,
            mesh: if self.show_blocks { self.mesh.mesh.clone() } else { Tagged::default() },
            mesh_alpha: if self.transparent { 0.45 } else { 1.0 },
            lines: if self.show_blocks { self.mesh.lines.clone() } else { Tagged::default() },
        };
        if self.gpu {
            ui.painter().add(egui_wgpu::Callback::new_paint_callback(rect, ViewportCallback(frame)));
        } else {
            ui.painter().rect_filled(rect, 0.0, egui::Color32::from_gray(30));
            ui.painter().text(
                rect.center(),
                egui::Align2::CENTER_CENTER,
                "3D view unavailable: no wgpu renderer",
                egui::FontId::proportional(16.0),
                egui::Color32::LIGHT_RED,
            );
        }
        self.overlay_ui(ui, rect, session);
        out
    }

    fn overlay_ui(&self, ui: &egui::Ui, rect: egui::Rect, session: &Session) {
        let painter = ui.painter_at(rect);
        let text = match self.hovered_point {
            Some(p) => format!("x {:.3}  y {:.3}  z {:.3} m (survey)", p.x, p.y, p.z),
            None => String::new(),
        };
        let total = self.cloud.positions.data.len();
        let status = if total > 0 {
            format!("{} of {} points · {} blocks", self.drawn_points, total, session.plan.blocks.len())
        } else {
            format!("{} blocks", session.plan.blocks.len())
        };
        let font = egui::FontId::monospace(12.0);
        painter.text(rect.left_bottom() + egui::vec2(8.0, -8.0), egui::Align2::LEFT_BOTTOM, text, font.clone(), egui::Color32::WHITE);
        painter.text(rect.right_bottom() + egui::vec2(-8.0, -8.0), egui::Align2::RIGHT_BOTTOM, status, font, egui::Color32::LIGHT_GRAY);
        crate::app::compare::arrows(&painter, session, &|p| self.to_screen(rect, (p - session.origin()).as_vec3()));
        // Axis cross: x red, y green, z blue, as seen by the camera.
        let (right, up) = self.camera.right_up();
        let c = rect.left_top() + egui::vec2(36.0, 36.0);
        for (axis, color, label) in [
            (Vec3::X, egui::Color32::from_rgb(230, 80, 80), "x"),
            (Vec3::Y, egui::Color32::from_rgb(90, 200, 90), "y"),
            (Vec3::Z, egui::Color32::from_rgb(90, 140, 240), "z"),
        ] {
            let v = egui::vec2(axis.dot(right), -axis.dot(up)) * 24.0;
            painter.line_segment([c, c + v], egui::Stroke::new(2.0, color));
            painter.text(c + v * 1.25, egui::Align2::CENTER_CENTER, label, egui::FontId::proportional(11.0), color);
        }
    }

    /// Screen position (points) of a survey point in the last frame's viewport.
    pub fn survey_to_screen(&self, session: &Session, p: DVec3) -> Option<egui::Pos2> {
        self.to_screen(self.last_rect?, (p - session.origin()).as_vec3())
    }

    /// Screen position (points) of a scene point in a viewport rect, if in front of the camera.
    pub fn to_screen(&self, rect: egui::Rect, p: Vec3) -> Option<egui::Pos2> {
        let aspect = rect.width() / rect.height().max(1.0);
        let q = self.camera.project(p, aspect)?;
        Some(egui::pos2(rect.left() + (q.x + 1.0) * 0.5 * rect.width(), rect.top() + (1.0 - q.y) * 0.5 * rect.height()))
    }
}

/// Möller–Trumbore: distance along the ray to the triangle, if hit.
fn ray_triangle(o: Vec3, d: Vec3, a: Vec3, b: Vec3, c: Vec3) -> Option<f32> {
    let e1 = b - a;
    let e2 = c - a;
    let p = d.cross(e2);
    let det = e1.dot(p);
    if det.abs() < 1e-9 {
        return None;
    }
    let inv = 1.0 / det;
    let s = o - a;
    let u = s.dot(p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(e1);
    let v = d.dot(q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let t = e2.dot(q) * inv;
    (t > 0.0).then_some(t)
}

/// Index of each type name: catalog order, then any others in the plan, sorted.
pub fn type_indices(session: &Session) -> HashMap<String, usize> {
    let mut names: Vec<String> = session.type_names();
    let mut extra: Vec<String> =
        session.plan.blocks.iter().map(|b| b.type_name.clone()).filter(|t| !names.contains(t)).collect();
    extra.sort();
    extra.dedup();
    names.extend(extra);
    names.into_iter().enumerate().map(|(i, n)| (n, i)).collect()
}

/// What point colouring needs from the session (taken on the UI thread).
struct ColorInputs {
    mode: PointColor,
    /// Block id → (type index, fitness).
    blocks: HashMap<i64, (usize, f64)>,
    /// Posed surface samples of every block (scene frame), for `Distance`.
    samples: Vec<[f32; 3]>,
}

impl ColorInputs {
    fn new(session: &Session, mode: PointColor) -> ColorInputs {
        let types = type_indices(session);
        let blocks = session
            .plan
            .blocks
            .iter()
            .map(|b| (b.id as i64, (types.get(&b.type_name).copied().unwrap_or(0), b.fitness)))
            .collect();
        let mut samples = Vec::new();
        if mode == PointColor::Distance
            && let Some(catalog) = &session.catalog
        {
            let origin = session.origin();
            for b in &session.plan.blocks {
                if let Some(t) = catalog.get(&b.type_name) {
                    let (r, offset) = (b.rotation_matrix(), b.position_vec() - origin);
                    samples.extend(t.samples.iter().map(|(s, _)| (r * s.as_dvec3() + offset).as_vec3().to_array()));
                }
            }
        }
        ColorInputs { mode, blocks, samples }
    }
}

fn prepare_points(scene: &crate::cloud::Scene) -> Prepared {
    use rand::seq::SliceRandom;
    use rand::SeedableRng;
    let n = scene.len().min(u32::MAX as usize);
    let mut order: Vec<u32> = (0..n as u32).collect();
    order.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(7));
    let mut starts = Vec::with_capacity(scene.clouds.len());
    let mut total = 0;
    for c in &scene.clouds {
        starts.push(total);
        total += c.points.len();
    }
    let point = |g: usize| {
        let ci = starts.partition_point(|&s| s <= g).saturating_sub(1);
        scene.clouds.get(ci).and_then(|c| c.points.get(g - starts[ci])).map(|p| p.to_array())
    };
    use rayon::prelude::*;
    let positions = order.par_iter().filter_map(|&g| point(g as usize)).collect();
    Prepared { order: Arc::new(order), starts: Arc::new(starts), positions }
}

fn point_colors(scene: &crate::cloud::Scene, order: &[u32], starts: &[usize], inputs: &ColorInputs) -> Vec<[u8; 4]> {
    let mode = inputs.mode;
    let blocks = &inputs.blocks;
    let bounds = scene.bounds();
    let (z0, z1) = ((bounds.min.z - scene.origin.z) as f32, (bounds.max.z - scene.origin.z) as f32);
    let tree = (mode == PointColor::Distance && !inputs.samples.is_empty())
        .then(|| kiddo::ImmutableKdTree::<f32, 3>::new_from_slice(&inputs.samples).ok())
        .flatten();
    let instance_fields: Vec<Option<&crate::cloud::FieldValues>> =
        scene.clouds.iter().map(|c| c.field("instance").map(|f| &f.values)).collect();
    use rayon::prelude::*;
    order
        .par_iter()
        .map(|&g| {
            let g = g as usize;
            let ci = starts.partition_point(|&s| s <= g).saturating_sub(1);
            let Some(cloud) = scene.clouds.get(ci) else { return rgba(colors::UNLABELLED) };
            let i = g - starts.get(ci).copied().unwrap_or(0);
            let instance = || instance_fields.get(ci).copied().flatten().and_then(|f| f.get_f64(i)).map(|v| v as i64);
            let c = match mode {
                PointColor::Rgb => cloud.colors.as_ref().and_then(|c| c.get(i).copied()).unwrap_or([150, 150, 150]),
                PointColor::Height => {
                    let z = cloud.points.get(i).map_or(0.0, |p| p.z);
                    colors::ramp((z - z0) / (z1 - z0).max(1e-6))
                }
                PointColor::Sensor => colors::category(match cloud.sensor {
                    crate::cloud::Sensor::Uav => 0,
                    crate::cloud::Sensor::Mbes => 1,
                    crate::cloud::Sensor::Other => 7,
                }),
                PointColor::Instance => instance().map_or(colors::UNLABELLED, colors::instance),
                PointColor::Type => match instance().and_then(|id| blocks.get(&id)) {
                    Some(&(t, _)) => colors::category(t),
                    None => colors::UNLABELLED,
                },
                PointColor::Distance => match (&tree, cloud.points.get(i)) {
                    (Some(t), Some(p)) => {
                        let n = t.query(&p.to_array()).nearest_one::<kiddo::SquaredEuclidean<f32>>().execute();
                        colors::ramp(n.distance.max(0.0).sqrt() / colors::DISTANCE_RANGE_M)
                    }
                    _ => colors::UNLABELLED,
                },
                PointColor::Fitness => match instance().and_then(|id| blocks.get(&id)) {
                    Some(&(_, f)) => colors::fitness(f),
                    None => colors::UNLABELLED,
                },
            };
            rgba(c)
        })
        .collect()
}

fn build_meshes(session: &Session, mode: BlockColor, wireframe: bool) -> (Vec<MeshVertex>, Vec<LineVertex>, Vec<BlockSpan>) {
    let mut mesh = Vec::new();
    let mut lines = Vec::new();
    let mut spans = Vec::new();
    let Some(catalog) = &session.catalog else { return (mesh, lines, spans) };
    let origin = session.origin();
    let types = type_indices(session);
    for b in &session.plan.blocks {
        let Some(t) = catalog.get(&b.type_name) else { continue };
        let r = b.rotation_matrix();
        let offset = b.position_vec() - origin;
        let selected = session.selection == Some(b.id);
        let base = match mode {
            BlockColor::Type => colors::category(types.get(&b.type_name).copied().unwrap_or(0)),
            BlockColor::Fitness => colors::fitness(b.fitness),
            BlockColor::Displacement => crate::app::compare::displacement_color(session, b.id),
        };
        // New blocks of supplemental works keep their own colour whatever the mode.
        let base = if b.status == crate::plan::Status::Supplemental && mode != BlockColor::Displacement { colors::SUPPLEMENTAL } else { base };
        let color = if selected { colors::mix(base, colors::SELECTED, 0.6) } else { base };
        let posed: Vec<Vec3> = t.mesh.vertices.iter().map(|v| (r * v.as_dvec3() + offset).as_vec3()).collect();
        let start = mesh.len();
        let mut center = Vec3::ZERO;
        for tri in &t.mesh.triangles {
            let Some(p) = tri.iter().map(|&i| posed.get(i as usize).copied()).collect::<Option<Vec<Vec3>>>() else {
                continue;
            };
            let n = (p[1] - p[0]).cross(p[2] - p[0]).normalize_or_zero();
            for q in &p {
                mesh.push(MeshVertex { pos: q.to_array(), normal: n.to_array(), color: rgba(color) });
            }
        }
        for p in &posed {
            center += *p;
        }
        center /= posed.len().max(1) as f32;
        let radius = posed.iter().map(|p| p.distance(center)).fold(0.0, f32::max);
        spans.push(BlockSpan { id: b.id, center, radius, vertices: start..mesh.len() });
        if wireframe || selected {
            let line = if selected { [255, 245, 120, 255] } else { [20, 20, 20, 160] };
            let mut edges: Vec<(u32, u32)> = t
                .mesh
                .triangles
                .iter()
                .flat_map(|t| [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])])
                .map(|(a, b)| (a.min(b), a.max(b)))
                .collect();
            edges.sort_unstable();
            edges.dedup();
            for (a, c) in edges {
                if let (Some(pa), Some(pc)) = (posed.get(a as usize), posed.get(c as usize)) {
                    lines.push(LineVertex { pos: pa.to_array(), color: line });
                    lines.push(LineVertex { pos: pc.to_array(), color: line });
                }
            }
        }
    }
    (mesh, lines, spans)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ray_hits_a_triangle_in_front_only() {
        let (a, b, c) = (Vec3::new(-1.0, -1.0, 0.0), Vec3::new(1.0, -1.0, 0.0), Vec3::new(0.0, 1.0, 0.0));
        assert_eq!(ray_triangle(Vec3::new(0.0, 0.0, 5.0), -Vec3::Z, a, b, c), Some(5.0));
        assert_eq!(ray_triangle(Vec3::new(0.0, 0.0, 5.0), Vec3::Z, a, b, c), None);
        assert_eq!(ray_triangle(Vec3::new(3.0, 0.0, 5.0), -Vec3::Z, a, b, c), None);
    }
}
