//! Physics stacking with rapier: blocks dropped (random pile) or set down by crane on a
//! grid (two layers), each simulated until it has settled.

use super::collider::block_collider;
use super::section::{Ground, Section};
use crate::catalog::BlockType;
use glam::{Quat, Vec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier3d::prelude::*;

/// How blocks are put on the slope.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Placement {
    /// Dropped with random orientation over the area, in batches, until the layer is complete.
    Random,
    /// Set down on a regular grid, two layers, random orientation at each node.
    Crane,
    /// A loose single layer: dropped over the toe and the lower slope only, sparser than
    /// one complete layer, leaving bed showing between blocks and the upper slope bare.
    Loose,
}

/// Share of the slope's plan width, above the toe berm, that a loose layer covers.
pub const LOOSE_SLOPE_SHARE: f64 = 0.55;

/// Blocks × Dn² per m² of the area a loose layer covers (one complete layer holds about 0.52).
pub const LOOSE_PACKING: f64 = 0.3;

/// Settling and drop parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct StackParams {
    /// Placement mode.
    pub placement: Placement,
    /// Number of blocks.
    pub blocks: usize,
    /// A batch has settled when no block moves faster than this (m/s)...
    pub settle_speed: f32,
    /// ... and none turns faster than this (rad/s).
    pub settle_spin: f32,
    /// Simulated time cap per batch (s).
    pub max_batch_time_s: f32,
    /// Seed of drop positions, orientations and type choice.
    pub seed: u64,
}

/// One block after settling.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlacedBlock {
    /// Index into the types given to [`stack`].
    pub type_index: usize,
    /// Rotation of `world_from_block`.
    pub rotation: Quat,
    /// Translation of `world_from_block` (scene frame).
    pub translation: Vec3,
}

impl PlacedBlock {
    /// `point_in_world = world_from_block(point_in_block)`.
    pub fn world_from_block(&self, p: Vec3) -> Vec3 {
        self.rotation * p + self.translation
    }
}

/// What the stacking did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StackReport {
    /// Simulation steps taken.
    pub steps: usize,
    /// Batches dropped.
    pub batches: usize,
    /// Batches that hit the time cap before settling.
    pub unsettled_batches: usize,
    /// Blocks lost over the edge of the area and removed.
    pub lost: usize,
}

/// Uniformly random rotation (Shoemake).
pub fn random_rotation(rng: &mut impl Rng) -> Quat {
    let (u1, u2, u3): (f32, f32, f32) = (rng.random(), rng.random(), rng.random());
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    let t = std::f32::consts::TAU;
    Quat::from_xyzw(a * (t * u2).sin(), a * (t * u2).cos(), b * (t * u3).sin(), b * (t * u3).cos()).normalize()
}

struct World {
    physics: PhysicsWorld,
    bodies: Vec<(RigidBodyHandle, usize)>,
    steps: usize,
}

impl World {
    fn new(ground: &Ground, section: &Section, wall_height: f32) -> World {
        let mut physics = PhysicsWorld::new();
        physics.gravity = Vector::new(0.0, 0.0, -9.81);
        physics.integration_parameters.dt = 1.0 / 60.0;
        let mesh = &ground.mesh;
        let ground_collider = ColliderBuilder::trimesh(mesh.vertices.clone(), mesh.triangles.clone())
            .map(|b| b.friction(0.8).restitution(0.0).build());
        if let Ok(c) = ground_collider {
            physics.colliders.insert(c);
        }
        // Invisible walls just outside the area keep the layer from spreading out of it.
        let (l, w) = (section.length_m as f32, section.width_m() as f32);
        let (zmin, zmax) = (section.toe_z.min(section.crest_z) as f32 - 2.0, section.crest_z.max(section.toe_z) as f32 + wall_height);
        let hz = 0.5 * (zmax - zmin);
        let cz = 0.5 * (zmax + zmin);
        let t = 0.5;
        let walls = [
            (Vector::new(-t, 0.5 * w, cz), Vector::new(t, 0.5 * w + 2.0, hz)),
            (Vector::new(l + t, 0.5 * w, cz), Vector::new(t, 0.5 * w + 2.0, hz)),
            (Vector::new(0.5 * l, -t, cz), Vector::new(0.5 * l + 2.0, t, hz)),
            (Vector::new(0.5 * l, w + t, cz), Vector::new(0.5 * l + 2.0, t, hz)),
        ];
        // Loose piles spread freely; blocks rolling off the ground are removed as lost.
        let walls = if section.flat { &walls[..0] } else { &walls[..] };
        for &(centre, half) in walls {
            physics.colliders.insert(ColliderBuilder::cuboid(half.x, half.y, half.z).translation(centre).friction(0.3).build());
        }
        World { physics, bodies: Vec::new(), steps: 0 }
    }

    fn add(&mut self, shape: SharedShape, type_index: usize, rotation: Quat, translation: Vec3) {
        let body = RigidBodyBuilder::dynamic()
            .pose(Pose::from_parts(translation, rotation))
            .linear_damping(0.3)
            .angular_damping(0.5)
            .build();
        let collider = ColliderBuilder::new(shape).density(2.3).friction(0.8).restitution(0.05).build();
        let (h, _) = self.physics.insert(body, collider);
        self.bodies.push((h, type_index));
    }

    /// Steps until every body is slow or the time cap; true when settled.
    fn settle(&mut self, params: &StackParams) -> bool {
        let max_steps = (params.max_batch_time_s / self.physics.integration_parameters.dt).ceil() as usize;
        let min_steps = 20;
        for i in 0..max_steps {
            self.physics.step();
            self.steps += 1;
            if i >= min_steps && i % 5 == 0 && self.is_settled(params) {
                return true;
            }
        }
        false
    }

    fn is_settled(&self, params: &StackParams) -> bool {
        self.bodies.iter().all(|(h, _)| match self.physics.bodies.get(*h) {
            Some(b) => b.is_sleeping() || (b.linvel().length() < params.settle_speed && b.angvel().length() < params.settle_spin),
            None => true,
        })
    }

    fn placed(&self) -> Vec<PlacedBlock> {
        self.bodies
            .iter()
            .filter_map(|(h, t)| {
                let b = self.physics.bodies.get(*h)?;
                let pose = b.position();
                Some(PlacedBlock { type_index: *t, rotation: pose.rotation.normalize(), translation: pose.translation })
            })
            .collect()
    }

    /// Removes bodies that left the area (fell off or sank through the ground).
    fn remove_lost(&mut self, section: &Section, ground: &Ground, margin: f32) -> usize {
        let (l, w) = (section.length_m as f32, section.width_m() as f32);
        let mut lost = Vec::new();
        for (k, (h, _)) in self.bodies.iter().enumerate() {
            let Some(b) = self.physics.bodies.get(*h) else { continue };
            let p = b.translation();
            let below = (p.z as f64) < ground.height(p.x as f64, p.y as f64) - 1.0;
            let finite = p.is_finite();
            if !finite || below || p.x < -margin || p.y < -margin || p.x > l + margin || p.y > w + margin {
                lost.push(k);
            }
        }
        for &k in lost.iter().rev() {
            let (h, _) = self.bodies.remove(k);
            self.physics.remove_body(h);
        }
        lost.len()
    }
}

/// Density of a two-layer random armour: blocks per m² of slope = φ / Dn², with the
/// packing coefficient φ = 1.04 of two-layer Tetrapod armour (Dn = volume^(1/3)).
pub const TWO_LAYER_PACKING: f64 = 1.04;

/// Stacks `params.blocks` blocks on the ground of `section`; types are drawn with the
/// given weights. Deterministic for a seed.
pub fn stack(
    types: &[&BlockType],
    weights: &[f64],
    section: &Section,
    ground: &Ground,
    params: &StackParams,
) -> (Vec<PlacedBlock>, StackReport) {
    let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
    let shapes: Vec<SharedShape> = types.iter().map(|t| block_collider(t)).collect();
    let max_height = types.iter().map(|t| t.height).fold(0.0f64, f64::max) as f32;
    let mut world = World::new(ground, section, 4.0 * max_height + 4.0);
    let mut report = StackReport::default();
    let total_weight: f64 = weights.iter().sum();
    let pick_type = |rng: &mut ChaCha8Rng| {
        let mut r = rng.random_range(0.0..total_weight.max(1e-12));
        for (i, w) in weights.iter().enumerate() {
            if r < *w {
                return i;
            }
            r -= w;
        }
        weights.len() - 1
    };
    let y_max = match params.placement {
        Placement::Loose => (section.toe_width_m + LOOSE_SLOPE_SHARE * section.slope_width_m()) as f32,
        _ => section.width_m() as f32,
    };
    match params.placement {
        Placement::Random | Placement::Loose => {
            let batch = (params.blocks / 6).clamp(4, 12);
            let mut attempts = 0;
            while world.bodies.len() < params.blocks && attempts < 4 * params.blocks / batch + 8 {
                attempts += 1;
                let n = batch.min(params.blocks - world.bodies.len());
                let mut spawned: Vec<(Vec3, f32)> = Vec::new();
                let existing: Vec<(Vec3, f32)> =
                    world.placed().iter().map(|b| (b.translation, types[b.type_index].height as f32)).collect();
                for _ in 0..n {
                    let t = pick_type(&mut rng);
                    let h = types[t].height as f32;
                    let p = drop_point(&mut rng, section, ground, &existing, &spawned, h, y_max);
                    spawned.push((p, h));
                    world.add(shapes[t].clone(), t, random_rotation(&mut rng), p);
                }
                report.batches += 1;
                if !world.settle(params) {
                    report.unsettled_batches += 1;
                }
                report.lost += world.remove_lost(section, ground, 0.5 * max_height);
            }
        }
        Placement::Crane => {
            let nodes = crane_nodes(types, weights, section, params.blocks);
            // Four interleaved sub-batches per layer, so that neighbours never start in contact.
            for layer in 0..2 {
                for parity in 0..4 {
                    let existing: Vec<(Vec3, f32)> =
                        world.placed().iter().map(|b| (b.translation, types[b.type_index].height as f32)).collect();
                    let mut any = false;
                    for node in nodes.iter().filter(|n| n.layer == layer && n.parity == parity) {
                        let t = pick_type(&mut rng);
                        let h = types[t].height as f32;
                        let jitter = Vec3::new(rng.random_range(-0.1..0.1), rng.random_range(-0.1..0.1), 0.0) * h;
                        let (x, y) = (node.x + jitter.x, node.y + jitter.y);
                        let top = local_top(ground, &existing, x, y, h);
                        world.add(shapes[t].clone(), t, random_rotation(&mut rng), Vec3::new(x, y, top + 0.6 * h));
                        any = true;
                    }
                    if any {
                        report.batches += 1;
                        if !world.settle(params) {
                            report.unsettled_batches += 1;
                        }
                    }
                }
            }
            report.lost += world.remove_lost(section, ground, 0.5 * max_height);
        }
    }
    report.steps = world.steps;
    (world.placed(), report)
}

struct Node {
    x: f32,
    y: f32,
    layer: usize,
    parity: usize,
}

/// Grid nodes for crane placement: two staggered layers filling the area, trimmed to `blocks`.
fn crane_nodes(types: &[&BlockType], weights: &[f64], section: &Section, blocks: usize) -> Vec<Node> {
    let dn = mean_nominal_diameter(types, weights);
    // Per layer: φ/2 blocks per Dn² of slope; square grid spacing from that.
    let spacing = (dn / (TWO_LAYER_PACKING / 2.0).sqrt()) as f32;
    let (l, w) = (section.length_m as f32, section.width_m() as f32);
    let nx = ((l / spacing).floor() as usize).max(1);
    // Plan spacing across the slope is shorter by the slope's cosine.
    let run = section.slope_run.max(1e-6) as f32;
    let cos = if section.flat { 1.0 } else { run / (run * run + 1.0).sqrt() };
    let sy = spacing * cos;
    let ny = ((w / sy).floor() as usize).max(1);
    let mut nodes = Vec::new();
    for layer in 0..2 {
        let off = if layer == 0 { 0.5 } else { 0.0 };
        for j in 0..ny {
            for i in 0..nx {
                let x = (i as f32 + off + 0.25) * spacing;
                let y = (j as f32 + off + 0.25) * sy;
                if x > l || y > w {
                    continue;
                }
                nodes.push(Node { x, y, layer, parity: (i % 2) + 2 * (j % 2) });
            }
        }
    }
    // Lowest rows first within a layer, so trimming removes crest nodes of the top layer.
    nodes.sort_by_key(|n| (n.layer, n.y as i64));
    nodes.truncate(blocks);
    nodes
}

/// Mean nominal diameter Dn = volume^(1/3) over the types, weighted.
pub fn mean_nominal_diameter(types: &[&BlockType], weights: &[f64]) -> f64 {
    let total: f64 = weights.iter().sum::<f64>().max(1e-12);
    types.iter().zip(weights).map(|(t, w)| t.volume.cbrt() * w / total).sum()
}

/// The height a new block dropped at (x, y) must clear: ground or the tops of blocks nearby.
fn local_top(ground: &Ground, existing: &[(Vec3, f32)], x: f32, y: f32, h: f32) -> f32 {
    let mut top = ground.height(x as f64, y as f64) as f32 + 0.5 * h;
    for (p, hp) in existing {
        let d = ((p.x - x).powi(2) + (p.y - y).powi(2)).sqrt();
        if d < 0.5 * (h + hp) {
            top = top.max(p.z + 0.5 * hp + 0.5 * h);
        }
    }
    top
}

/// A drop point where the layer is thinnest (best of a few random candidates), high
/// enough to clear what lies there and the other blocks of this batch.
fn drop_point(
    rng: &mut ChaCha8Rng,
    section: &Section,
    ground: &Ground,
    existing: &[(Vec3, f32)],
    spawned: &[(Vec3, f32)],
    h: f32,
    y_max: f32,
) -> Vec3 {
    let (l, w) = (section.length_m as f32, (section.width_m() as f32).min(y_max));
    let m = 0.35 * h;
    let mut best = (f32::INFINITY, Vec3::ZERO);
    // A pile: dropped around its centre, one try; a layer: the thinnest of 12 tries.
    let tries = if section.flat { 1 } else { 12 };
    for _ in 0..tries {
        let (x, y) = if section.flat {
            let s = l / 7.0;
            let x = (0.5 * l + s * super::sensor::gaussian(rng)).clamp(m, l - m);
            let y = (0.5 * w + s * super::sensor::gaussian(rng)).clamp(m, w - m);
            (x, y)
        } else {
            (rng.random_range(m..(l - m).max(m + 1e-3)), rng.random_range(m..(w - m).max(m + 1e-3)))
        };
        let crowd: f32 = existing
            .iter()
            .chain(spawned)
            .map(|(p, hp)| {
                let d2 = (p.x - x).powi(2) + (p.y - y).powi(2);
                let r = 0.6 * (h + hp);
                (-(d2 / (r * r))).exp()
            })
            .sum();
        let score = crowd + rng.random_range(0.0..0.05);
        if score < best.0 {
            best = (score, Vec3::new(x, y, 0.0));
        }
    }
    let (x, y) = (best.1.x, best.1.y);
    let mut z = local_top(ground, existing, x, y, h) + 0.4 * h;
    for (p, hp) in spawned {
        let d = ((p.x - x).powi(2) + (p.y - y).powi(2)).sqrt();
        if d < 0.6 * (h + hp) {
            z = z.max(p.z + 0.6 * (h + hp));
        }
    }
    Vec3::new(x, y, z)
}
