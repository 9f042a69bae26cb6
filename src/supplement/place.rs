//! Placing new blocks by physics (rapier): the as-built blocks are fixed bodies with the
//! compound colliders of [`crate::synth::collider`], the ground a fixed triangle mesh; one
//! new block at a time is dropped with a seeded random orientation above the deepest short
//! cell, settled, and kept only when it is at rest inside the stretch, interpenetrates no
//! block by more than the allowed depth (checked on the catalog meshes with parry, not on
//! the colliders), rests on at least two blocks or the ground (contacts of rapier's narrow
//! phase), and helps: filling to the level ([`Placer::fill`]), it makes up at least
//! [`PlaceParams::min_help_rel`] of its own volume of the deficit; filling to the packing
//! ([`Placer::fill_to_packing`]), it is centred near the works of a section of chainage
//! that still lacks blocks and not on top of the layer. A kept block becomes fixed, so later drops cannot disturb what was checked.
//!
//! Physics runs in a local frame (`world − origin`, f32), as survey coordinates are too
//! large for f32.

use super::deficit::{Deficit, Grid, Top};
use super::ground::{GroundSurface, PosedBlock, bounding_radius};
use super::packing::Packing;
use crate::catalog::BlockType;
use crate::design::Design;
use crate::geom::overlap::{penetration_depth, solid};
use crate::synth::collider::block_collider;
use crate::synth::stack::random_rotation;
use glam::{DQuat, DVec3, Quat, Vec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier3d::prelude::*;
use serde::Serialize;
use std::collections::HashMap;

/// Two blocks whose colliders touch rest on each other when their meshes come this close (m).
pub const MESH_CONTACT_M: f64 = 0.05;

/// Settling and acceptance settings of the placement.
#[derive(Clone, Debug, PartialEq)]
pub struct PlaceParams {
    /// Seed of drop points and orientations.
    pub seed: u64,
    /// A new block is rejected when it reaches deeper than this into another block (m).
    pub max_penetration_m: f64,
    /// Two bodies touch when a contact point of the narrow phase is closer than this (m).
    pub contact_m: f64,
    /// A drop has settled when the block moves slower than this (m/s)...
    pub settle_speed: f32,
    /// ... and turns slower than this (rad/s).
    pub settle_spin: f32,
    /// Simulated time cap per drop (s).
    pub max_settle_time_s: f32,
    /// Placement stops after this many drops in a row that were not kept.
    pub max_failed: usize,
    /// A short cell is given up after this many drops aimed at it that were not kept.
    pub tries_per_cell: usize,
    /// At most this many new blocks.
    pub max_blocks: usize,
    /// A block is kept only when it makes up at least this share of its own volume of the
    /// deficit (0.3): one that comes to rest mostly on complete armour is taken away again.
    pub min_help_rel: f64,
}

impl Default for PlaceParams {
    fn default() -> Self {
        PlaceParams {
            seed: 1,
            max_penetration_m: 0.02,
            contact_m: 0.01,
            settle_speed: 0.05,
            settle_spin: 0.1,
            max_settle_time_s: 6.0,
            max_failed: 24,
            tries_per_cell: 6,
            max_blocks: 1000,
            min_help_rel: 0.3,
        }
    }
}

/// Why drops were not kept, and what placement did.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct PlaceReport {
    /// Blocks dropped.
    pub drops: usize,
    /// Blocks kept.
    pub kept: usize,
    /// Still moving at the time cap.
    pub unsettled: usize,
    /// Came to rest outside the stretch or fell through the ground.
    pub lost: usize,
    /// Reached deeper than the allowed depth into another block.
    pub overlapping: usize,
    /// Rested on fewer than two blocks and not on the ground.
    pub unsupported: usize,
    /// Settled where it made up less than `min_help_rel` of its volume of the deficit.
    pub no_help: usize,
    /// Simulation steps.
    pub steps: usize,
    /// Cells of the works: filling to the level, every cell that was short at some point
    /// (each filled up to the design surface, not only to within the tolerance); filling to
    /// the packing, the cells short by both level and packing.
    pub cells_in_works: usize,
    /// Cells of the works still below the design surface at the end (to the packing: the
    /// cells of parts that still lack half a block or more).
    pub works_below_design: usize,
    /// Why placement stopped: `filled`, `no drop helps`, `every short cell tried`, `lacking sections have no works with room` or `block limit`.
    pub stopped: String,
}

/// A kept new block, survey frame.
#[derive(Clone, Debug, PartialEq)]
pub struct NewBlock {
    /// Rotation of `world_from_block`.
    pub rotation: DQuat,
    /// Position of the model origin (m).
    pub position: DVec3,
    /// Bodies it rests on: other blocks (as-built or new) it touches.
    pub contacts: usize,
    /// Whether it touches the ground.
    pub on_ground: bool,
    /// Its deepest interpenetration with any other block (m, mesh check).
    pub penetration_m: f64,
}

/// One fixed block in the world (as-built or kept new).
struct Fixed {
    type_index: usize,
    rotation: Quat,
    translation: Vec3,
}

/// A settled drop that passed the physical checks.
struct Landing {
    rotation: Quat,
    translation: Vec3,
    world: DVec3,
    contacts: usize,
    on_ground: bool,
    penetration: f64,
}

enum Outcome {
    Kept(NewBlock),
    Unsettled,
    Lost,
    Overlapping,
    Unsupported,
    NoHelp,
}

/// The physics world of one placement.
pub struct Placer<'a> {
    physics: PhysicsWorld,
    origin: DVec3,
    design: &'a Design,
    grid: &'a Grid,
    ground: &'a GroundSurface,
    ground_collider: Option<ColliderHandle>,
    types: &'a [BlockType],
    new_type: usize,
    new_shape: SharedShape,
    solids: HashMap<usize, parry3d::shape::TriMesh>,
    radius: Vec<f32>,
    fixed: Vec<Fixed>,
    fixed_of_collider: HashMap<ColliderHandle, usize>,
    params: PlaceParams,
    rng: ChaCha8Rng,
    report: PlaceReport,
}

impl<'a> Placer<'a> {
    /// A world with the ground and the as-built blocks fixed; `new_type` indexes `types`.
    /// `Err` names a block type whose mesh is not a closed surface parry accepts.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        design: &'a Design,
        grid: &'a Grid,
        ground: &'a GroundSurface,
        types: &'a [BlockType],
        as_built: &[PosedBlock],
        new_type: usize,
        origin: DVec3,
        params: PlaceParams,
    ) -> Result<Placer<'a>, String> {
        let mut physics = PhysicsWorld::new();
        physics.gravity = Vector::new(0.0, 0.0, -9.81);
        physics.integration_parameters.dt = 1.0 / 60.0;
        let (vertices, triangles) = ground.mesh(design, origin);
        let ground_collider = match ColliderBuilder::trimesh(vertices, triangles) {
            Ok(b) => Some(physics.colliders.insert(b.friction(0.8).restitution(0.0).build())),
            Err(e) => return Err(format!("ground surface: {e}")),
        };
        let mut solids = HashMap::new();
        let mut needed: Vec<usize> = as_built.iter().map(|b| b.type_index).chain([new_type]).collect();
        needed.sort_unstable();
        needed.dedup();
        for t in needed {
            let bt = types.get(t).ok_or_else(|| format!("type index {t} is not in the catalog"))?;
            let mesh = solid(&bt.mesh.vertices, &bt.mesh.triangles).ok_or_else(|| format!("type {}: not a valid mesh", bt.name))?;
            solids.insert(t, mesh);
        }
        let new_shape = block_collider(&types[new_type]);
        let radius = types.iter().map(|t| bounding_radius(t) as f32).collect();
        let mut placer = Placer {
            physics,
            origin,
            design,
            grid,
            ground,
            ground_collider,
            types,
            new_type,
            new_shape,
            solids,
            radius,
            fixed: Vec::new(),
            fixed_of_collider: HashMap::new(),
            rng: ChaCha8Rng::seed_from_u64(params.seed),
            params,
            report: PlaceReport::default(),
        };
        for b in as_built {
            let shape = block_collider(&types[b.type_index]);
            placer.add_fixed(shape, b.type_index, b.rotation.as_quat().normalize(), (b.position - origin).as_vec3());
        }
        Ok(placer)
    }

    fn add_fixed(&mut self, shape: SharedShape, type_index: usize, rotation: Quat, translation: Vec3) {
        let body = RigidBodyBuilder::fixed().pose(Pose::from_parts(translation, rotation)).build();
        // Same material as the synthetic stacking (synth::stack).
        let collider = ColliderBuilder::new(shape).friction(0.8).restitution(0.05).build();
        let (_, c) = self.physics.insert(body, collider);
        self.fixed_of_collider.insert(c, self.fixed.len());
        self.fixed.push(Fixed { type_index, rotation, translation });
    }

    /// Drops blocks until no cell is short, or drops stop helping. A cell that is short (its
    /// deficit beyond the tolerance) joins the works and is filled up to the design surface,
    /// as a contractor rebuilds an out-of-tolerance stretch to the design line; cells within
    /// the tolerance are left alone. `top` is raised by every kept block. Returns the kept
    /// blocks and the report.
    pub fn fill(mut self, top: &mut Top, tolerance_m: f64) -> (Vec<NewBlock>, PlaceReport) {
        let mut kept = Vec::new();
        let mut failures = vec![0usize; self.grid.len()];
        let mut works = vec![false; self.grid.len()];
        let mut in_a_row = 0;
        let stopped = loop {
            let deficit = Deficit::of(top, self.grid, tolerance_m);
            for c in deficit.short_cells() {
                works[c] = true;
            }
            // Cells of the works below the design surface, deepest first.
            let mut targets: Vec<usize> = (0..self.grid.len()).filter(|&c| works[c] && deficit.per_cell_m[c] > 0.0).collect();
            targets.sort_by(|&a, &b| deficit.per_cell_m[b].total_cmp(&deficit.per_cell_m[a]).then(a.cmp(&b)));
            let target = match self.next_drop(&targets, &failures, in_a_row, kept.len()) {
                Ok(target) => target,
                Err(why) => break why,
            };
            let before = deficit.works_volume_m3(&works);
            let min_help = self.params.min_help_rel * self.types[self.new_type].volume;
            let mut raised_top = None;
            let outcome = self.drop_at(target, &mut |placer, l| {
                let raised = placer.raised(top, l.rotation, l.translation);
                let helps = before
                    - Deficit::of(&raised, placer.grid, deficit.tolerance_m)
                        .works_volume_m3(&works)
                    >= min_help;
                raised_top = helps.then_some(raised);
                helps
            });
            if let Some(raised) = raised_top {
                *top = raised;
            }
            in_a_row = if self.tally(outcome, &mut kept) { 0 } else { self.failed_at(target, &mut failures, in_a_row) };
        };
        self.report.stopped = stopped.to_string();
        let deficit = Deficit::of(top, self.grid, tolerance_m);
        self.report.cells_in_works = works.iter().filter(|&&w| w).count();
        self.report.works_below_design = (0..works.len()).filter(|&c| works[c] && deficit.per_cell_m[c] > 0.0).count();
        (kept, self.report)
    }

    /// Drops blocks until the armour holds the target packing, or drops stop helping. A cell
    /// whose window holds less than `1 − tolerance` of `packing`'s target, and whose armour
    /// surface (`top`: the as-built blocks and the points no block explains) lies more than
    /// `level_tolerance_m` below the design surface, joins the works: the level says where
    /// there is room, the packing how many blocks it takes. Room is judged on the as-built
    /// surface, before any new block. How many: with `sections` (the section of each cell),
    /// each section is filled until all its cells together lack less than half a new block,
    /// drops aim at its works and are kept in a cell with room within one cell of the works
    /// (`sections` must give one section per cell, else it is ignored);
    /// without, each connected part of the works is filled until its own cells lack less than
    /// half a block, and drops are kept in its cells with room. Either way a drop is kept
    /// only when, besides landing well, it stands at most `ceiling_m` above the design surface
    /// (a block standing higher is outside the layer). `top` and `packing` count every kept
    /// block.
    pub fn fill_to_packing(
        mut self,
        top: &mut Top,
        packing: &mut Packing,
        tolerance: f64,
        level_tolerance_m: f64,
        ceiling_m: f64,
        sections: Option<&[usize]>,
    ) -> (Vec<NewBlock>, PlaceReport) {
        let dn2 = self.types[self.new_type].volume.cbrt().powi(2);
        let mut kept = Vec::new();
        let mut failures = vec![0usize; self.grid.len()];
        let mut in_a_row = 0;
        // Room: the as-built armour surface (its blocks and the points no block explains, such
        // as blocks missing from the plan but standing on site) lies below the design surface.
        // It is judged once, before any new block: the legs of new blocks reach the design
        // surface long before the packing is back, so they must not close it.
        let level = Deficit::of(top, self.grid, level_tolerance_m);
        let room: Vec<bool> = level.per_cell_m.iter().map(|d| *d > 0.0).collect();
        let works: Vec<bool> = (0..self.grid.len()).map(|c| level.is_short(c) && packing.share(c) < 1.0 - tolerance).collect();
        // Each connected part of the works is filled until its cells together hold the
        // target: each block counts once, in the cell under its centre, so the blocks of the
        // complete armour at a hole's rim count as much as the new ones, and the fill does not
        // chase the packing of the armour around the hole as every window filled to the target
        // would.
        //
        // With `sections`, the count is each section's instead (every cell of it, works or
        // not): a section is filled until it holds the target, drops aim at its works and are
        // kept in a cell with room within one cell of them.
        let sections = sections.filter(|s| s.len() == self.grid.len());
        let (parts, accept) = match sections {
            Some(section_of) => {
                let n = section_of.iter().copied().max().map_or(0, |m| m + 1);
                let mut parts = vec![Vec::new(); n];
                for (c, &k) in section_of.iter().enumerate() {
                    parts[k].push(c);
                }
                let near_works = self.grid.dilated(&works);
                (parts, (0..self.grid.len()).map(|c| room[c] && near_works[c]).collect::<Vec<bool>>())
            }
            None => (self.grid.components(&works), works.clone()),
        };
        let mut part_of = vec![None; self.grid.len()];
        for (k, part) in parts.iter().enumerate() {
            for &c in part {
                part_of[c] = Some(k);
            }
        }
        let stopped = loop {
            let lacking: Vec<bool> = parts.iter().map(|p| packing.lacking_over(p) >= 0.5 * dn2).collect();
            let open = |cell: usize| accept[cell] && room[cell] && part_of[cell].is_some_and(|k| lacking[k]);
            let mut targets: Vec<usize> = (0..self.grid.len()).filter(|&c| works[c] && open(c)).collect();
            if targets.is_empty() && lacking.iter().any(|&l| l) {
                break "lacking sections have no works with room";
            }
            targets.sort_by(|&a, &b| packing.lacking_m2(b).total_cmp(&packing.lacking_m2(a)).then(a.cmp(&b)));
            let target = match self.next_drop(&targets, &failures, in_a_row, kept.len()) {
                Ok(target) => target,
                Err(why) => break why,
            };
            let outcome = self.drop_at(target, &mut |placer, l| {
                let (c, o) = placer.design.chainage_offset(l.world.truncate());
                let in_layer = placer.design.height_above_profile(l.world).is_some_and(|h| h <= ceiling_m);
                in_layer && placer.grid.cell_of(c, o).is_some_and(open)
            });
            if let Outcome::Kept(b) = &outcome {
                packing.add(self.design, self.grid, b.position, dn2);
                *top = self.raised(top, (b.rotation.as_quat()).normalize(), (b.position - self.origin).as_vec3());
            }
            in_a_row = if self.tally(outcome, &mut kept) { 0 } else { self.failed_at(target, &mut failures, in_a_row) };
        };
        self.report.stopped = stopped.to_string();
        self.report.cells_in_works = works.iter().filter(|&&w| w).count();
        self.report.works_below_design = parts
            .iter()
            .filter(|p| packing.lacking_over(p) >= 0.5 * dn2)
            .map(|p| p.iter().filter(|&&c| works[c]).count())
            .sum();
        (kept, self.report)
    }

    /// The cell to drop the next block above: the first of `targets` (most wanted first) not
    /// yet given up; or why placement stops. Counts the drop.
    fn next_drop(&mut self, targets: &[usize], failures: &[usize], in_a_row: usize, kept: usize) -> Result<usize, &'static str> {
        if targets.is_empty() {
            return Err("filled");
        }
        let Some(&target) = targets.iter().find(|&&c| failures[c] < self.params.tries_per_cell) else {
            return Err("every short cell tried");
        };
        if in_a_row >= self.params.max_failed {
            return Err("no drop helps");
        }
        if kept >= self.params.max_blocks {
            return Err("block limit");
        }
        self.report.drops += 1;
        Ok(target)
    }

    /// Counts a drop above `target` that was not kept; returns the failures in a row.
    fn failed_at(&self, target: usize, failures: &mut [usize], in_a_row: usize) -> usize {
        failures[target] += 1;
        in_a_row + 1
    }

    /// Counts an outcome in the report (and a kept block in `kept`); true when kept.
    fn tally(&mut self, outcome: Outcome, kept: &mut Vec<NewBlock>) -> bool {
        match outcome {
            Outcome::Kept(b) => {
                self.report.kept += 1;
                kept.push(b);
                return true;
            }
            Outcome::Unsettled => self.report.unsettled += 1,
            Outcome::Lost => self.report.lost += 1,
            Outcome::Overlapping => self.report.overlapping += 1,
            Outcome::Unsupported => self.report.unsupported += 1,
            Outcome::NoHelp => self.report.no_help += 1,
        }
        false
    }

    /// Local point of (chainage, offset) at survey height z.
    fn local(&self, chainage: f64, offset: f64, z: f64) -> Vec3 {
        let xy = self.design.world_xy(chainage, offset);
        (DVec3::new(xy.x, xy.y, z) - self.origin).as_vec3()
    }

    /// One drop above `cell`: settle, check, keep or remove; `helps` judges a landed block.
    fn drop_at(&mut self, cell: usize, helps: &mut dyn FnMut(&Self, &Landing) -> bool) -> Outcome {
        let (c, o) = self.grid.centre(cell);
        let jc = self.rng.random_range(-0.35..0.35) * self.grid.cell_chainage_m;
        let jo = self.rng.random_range(-0.35..0.35) * self.grid.cell_offset_m;
        let (c, o) = (c + jc, o + jo);
        let rotation = random_rotation(&mut self.rng);
        let r = self.radius[self.new_type];
        // Clear the ground and every block whose bounding sphere reaches the drop column.
        let xy = self.local(c, o, 0.0);
        let mut clear = (self.ground.height(c, o) - self.origin.z) as f32;
        for f in &self.fixed {
            let rf = self.radius[f.type_index];
            let d = ((f.translation.x - xy.x).powi(2) + (f.translation.y - xy.y).powi(2)).sqrt();
            if d < r + rf {
                clear = clear.max(f.translation.z + rf);
            }
        }
        let start = Vec3::new(xy.x, xy.y, clear + r + 0.05);
        let body = RigidBodyBuilder::dynamic()
            .pose(Pose::from_parts(start, rotation))
            .linear_damping(0.3)
            .angular_damping(0.5)
            .build();
        let collider = ColliderBuilder::new(self.new_shape.clone()).density(2.3).friction(0.8).restitution(0.05).build();
        let (handle, collider_handle) = self.physics.insert(body, collider);
        let settled = self.settle(handle);
        let outcome = match self.landing(handle, collider_handle, settled) {
            Ok(l) if helps(self, &l) => self.keep(collider_handle, l),
            Ok(_) => Outcome::NoHelp,
            Err(why) => why,
        };
        match &outcome {
            Outcome::Kept(_) => {
                if let Some(b) = self.physics.bodies.get_mut(handle) {
                    b.set_body_type(RigidBodyType::Fixed, false);
                }
            }
            _ => {
                self.physics.remove_body(handle);
            }
        }
        outcome
    }

    /// Steps until the new body is at rest or the time cap; true when at rest.
    fn settle(&mut self, handle: RigidBodyHandle) -> bool {
        let max_steps = (self.params.max_settle_time_s / self.physics.integration_parameters.dt).ceil() as usize;
        for i in 0..max_steps {
            self.physics.step();
            self.report.steps += 1;
            if i >= 20 && i % 5 == 0 {
                let Some(b) = self.physics.bodies.get(handle) else { return false };
                let p = b.translation();
                // Fell through the ground or off the lattice: no point in waiting.
                if !p.is_finite() || (p.z as f64 + self.origin.z) < self.ground_below(p) - 2.0 * self.radius[self.new_type] as f64 {
                    return true;
                }
                if b.is_sleeping() || (b.linvel().length() < self.params.settle_speed && b.angvel().length() < self.params.settle_spin) {
                    return true;
                }
            }
        }
        false
    }

    fn ground_below(&self, local: Vec3) -> f64 {
        let world = self.origin + local.as_dvec3();
        let (c, o) = self.design.chainage_offset(world.truncate());
        self.ground.height(c, o)
    }

    /// Where a settled drop came to rest, when it is inside the stretch, interpenetrates no
    /// block beyond the allowed depth and is supported; else why not.
    fn landing(
        &mut self,
        handle: RigidBodyHandle,
        collider: ColliderHandle,
        settled: bool,
    ) -> Result<Landing, Outcome> {
        if !settled {
            return Err(Outcome::Unsettled);
        }
        let Some(body) = self.physics.bodies.get(handle) else { return Err(Outcome::Lost) };
        let pose = *body.position();
        let (rotation, translation) = (pose.rotation.normalize(), pose.translation);
        let world = self.origin + translation.as_dvec3();
        let (c, o) = self.design.chainage_offset(world.truncate());
        let (lo, hi) = self.design.offset_range();
        let inside = self.design.in_stretch(c) && o >= lo && o <= hi;
        if !translation.is_finite() || !inside || world.z < self.ground.height(c, o) - self.radius[self.new_type] as f64 {
            return Err(Outcome::Lost);
        }
        let penetration = self.deepest_penetration(rotation, translation);
        if penetration > self.params.max_penetration_m {
            return Err(Outcome::Overlapping);
        }
        let (contacts, on_ground) = self.contacts(collider, rotation, translation);
        if !(on_ground || contacts >= 2) {
            return Err(Outcome::Unsupported);
        }
        Ok(Landing {
            rotation,
            translation,
            world,
            contacts,
            on_ground,
            penetration,
        })
    }

    /// `top` raised by the new block at `rotation`, `translation` (local frame).
    fn raised(&self, top: &Top, rotation: Quat, translation: Vec3) -> Top {
        let mut raised = top.clone();
        let t = &self.types[self.new_type];
        for (p, _) in &t.samples {
            raised.add(self.design, self.grid, self.origin + (rotation * *p + translation).as_dvec3());
        }
        for v in &t.mesh.vertices {
            raised.add(self.design, self.grid, self.origin + (rotation * *v + translation).as_dvec3());
        }
        raised
    }

    /// Makes a landed block part of the world (fixed for later drops) and returns it.
    fn keep(&mut self, collider: ColliderHandle, l: Landing) -> Outcome {
        self.fixed_of_collider.insert(collider, self.fixed.len());
        self.fixed.push(Fixed { type_index: self.new_type, rotation: l.rotation, translation: l.translation });
        Outcome::Kept(NewBlock {
            rotation: l.rotation.as_dquat().normalize(),
            position: l.world,
            contacts: l.contacts,
            on_ground: l.on_ground,
            penetration_m: l.penetration,
        })
    }

    /// Deepest reach (m) of the new block's surface into a neighbour's mesh, or of a
    /// neighbour's surface into the new block's mesh.
    fn deepest_penetration(&self, rotation: Quat, translation: Vec3) -> f64 {
        let t = &self.types[self.new_type];
        let Some(own) = self.solids.get(&self.new_type) else { return f64::INFINITY };
        let mut deepest = 0.0f32;
        for f in &self.fixed {
            let reach = self.radius[self.new_type] + self.radius[f.type_index];
            if f.translation.distance(translation) > reach {
                continue;
            }
            let Some(other) = self.solids.get(&f.type_index) else { return f64::INFINITY };
            let inv_f = f.rotation.inverse();
            let into_other = penetration_depth(&t.samples, |p| inv_f * (rotation * p + translation - f.translation), other);
            let inv_new = rotation.inverse();
            let ft = &self.types[f.type_index];
            let into_new = penetration_depth(&ft.samples, |p| inv_new * (f.rotation * p + f.translation - translation), own);
            deepest = deepest.max(into_other).max(into_new);
        }
        deepest as f64
    }

    /// Blocks the new collider touches (narrow-phase contact points closer than
    /// `contact_m`) whose catalog meshes also come within [`MESH_CONTACT_M`] of the new
    /// block's mesh at `rotation`, `translation` (the convex parts of the colliders stand a
    /// little off the meshes), and whether it touches the ground.
    fn contacts(
        &mut self,
        collider: ColliderHandle,
        rotation: Quat,
        translation: Vec3,
    ) -> (usize, bool) {
        self.physics.detect_collisions(&(), &());
        let mut others = Vec::new();
        let mut on_ground = false;
        for pair in self.physics.narrow_phase.contact_pairs_with(collider) {
            let touching = pair.manifolds().iter().any(|m| m.points.iter().any(|p| p.dist as f64 <= self.params.contact_m));
            if !touching {
                continue;
            }
            let other = if pair.collider1 == collider { pair.collider2 } else { pair.collider1 };
            if Some(other) == self.ground_collider {
                on_ground = true;
            } else if let Some(&k) = self.fixed_of_collider.get(&other) {
                others.push(k);
            }
        }
        others.sort_unstable();
        others.dedup();
        let Some(own) = self.solids.get(&self.new_type) else {
            return (0, on_ground);
        };
        let me = parry3d::math::Pose::from_parts(translation, rotation);
        let touching = others
            .iter()
            .filter(|&&k| {
                let f = &self.fixed[k];
                let Some(other) = self.solids.get(&f.type_index) else {
                    return false;
                };
                let them = parry3d::math::Pose::from_parts(f.translation, f.rotation);
                parry3d::query::distance(&me, own, &them, other)
                    .is_ok_and(|d| d.distance as f64 <= MESH_CONTACT_M)
            })
            .count();
        (touching, on_ground)
    }
}
