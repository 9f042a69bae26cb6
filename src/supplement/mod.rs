//! Supplemental works: where the as-built armour falls short of the design section, and
//! new blocks of one type placed there by physics until it does not (issue 45, part 2).
//!
//! Flow ([`supplement`]):
//! 1. [`deficit`]: a grid over (chainage, offset) inside the design stretch and the
//!    profile's offsets, cells of [`SupplementParams::cell_rel`] × the new type's diameter.
//!    Each cell's top is the mean over its 3 × 3 columns of the highest point in each column,
//!    measured against the design level at its own offset, of the posed as-built block meshes
//!    (catalog surface samples and vertices) and of the ground; a cell is short when its top
//!    lies more than [`SupplementParams::tolerance_rel`] × the new type's height below the
//!    design surface. [`packing`]: over the same grid, the as-built blocks' packing (blocks ×
//!    Dn² per m² of design surface) in a window of [`SupplementParams::window_rel`] × the
//!    diameter around each cell, against the design's packing (its `packing`, else the
//!    catalog's for the new type); a window is short below `1 −`
//!    [`SupplementParams::packing_tolerance`] of it. [`SupplementParams::fill`] says which
//!    measure decides how many blocks go where: by default the packing, whose counts add up
//!    (a hole of `n` blocks lacks `n` blocks), with the level where no packing is known. The
//!    count is each section's of [`SupplementParams::section_m`] of chainage as a whole, so
//!    that it does not depend on which cells the works take in. Cells where points no block
//!    explains stand within the level tolerance of the design surface count as holding the
//!    design packing: armour on site but not in the plan needs no new blocks.
//! 2. [`ground`]: the ground. With survey clouds, the points no posed as-built block explains
//!    (farther than [`SupplementParams::explained_m`] from every block's surface): per column
//!    their 90th-percentile height is the column's ground top, and their median per lattice
//!    node the physics ground. Without clouds, and wherever the clouds say nothing, the design
//!    profile lowered by the layer thickness ([`SupplementParams::layer_thickness_m`], by
//!    default [`LAYER_COEFFICIENT`] × 2 × Dn of the new type: a two-layer armour) stands in:
//!    the under-layer the armour was designed to lie on.
//! 3. [`place`]: new blocks dropped by rapier above the deepest short cell, one at a time,
//!    kept when at rest, not interpenetrating, supported and helpful (by packing: centred in
//!    a section still lacking, within one cell of its works, in a cell with room, and no
//!    higher above the design surface than the as-built blocks' centres, [`centre_ceiling_m`]);
//!    until every section holds the design packing (or, by level, every short cell reaches the
//!    design) or no drop helps. Only [`crate::synth::collider::block_collider`] (the convex
//!    decomposition) and [`crate::synth::stack::random_rotation`] are shared with the
//!    synthetic stacking, whose world is private to it; the material constants are the same.
//! 4. The result: a `blockscan-plan/1` plan of the new blocks only (status `supplemental`,
//!    ids after the as-built's largest) and a [`Summary`] ([`write_supplement`] writes both).
//!
//! Deterministic for a seed: drops and orientations come from `rand_chacha`, rapier runs on
//! one thread, and every parallel step reduces in a fixed order.

pub mod deficit;
pub mod ground;
pub mod packing;
pub mod place;
pub mod synth_case;

use crate::catalog::Catalog;
use crate::cloud::Scene;
use crate::design::Design;
use crate::plan::{Block, Plan, PlanError, Status};
use deficit::{Deficit, DeficitStats, Grid, Top};
use glam::{DMat3, DVec3};
use ground::{PosedBlock, SurveyGround};
use packing::{Packing, PackingStats};
pub use place::{NewBlock, PlaceParams, PlaceReport};
use serde::Serialize;
use std::path::Path;

/// Layer coefficient kΔ of a random two-layer armour (CEM, Tetrapods and Dolosse: 1.04):
/// the layer is `n · kΔ · Dn` thick for `n` layers of blocks of nominal diameter `Dn`.
pub const LAYER_COEFFICIENT: f64 = 1.04;

/// Width of the chainage bins the summary counts new blocks in (m).
pub const BIN_M: f64 = 5.0;

/// Settings of [`supplement`].
#[derive(Clone, Debug, PartialEq)]
pub struct SupplementParams {
    /// Catalog name of the type to place.
    pub type_name: String,
    /// Grid cell size as a share of the new type's diameter (0.5: half a diameter).
    pub cell_rel: f64,
    /// A cell is short when its top lies more than this share of the new type's height below
    /// the design surface (0.25).
    pub tolerance_rel: f64,
    /// Thickness of the armour layer (m) between the design surface and the fallback ground;
    /// `None`: [`LAYER_COEFFICIENT`] × 2 × Dn of the new type.
    pub layer_thickness_m: Option<f64>,
    /// Survey points closer than this (m) to an as-built block's surface, or inside it, are
    /// explained by that block; the others are ground (0.10 m).
    pub explained_m: f64,
    /// What the new blocks fill the armour up to.
    pub fill: Fill,
    /// Radius of the window a cell's packing is counted in, as a share of the new type's
    /// diameter (1.0).
    pub window_rel: f64,
    /// A window is short when it holds less than `1 −` this share of the design packing (0.25).
    pub packing_tolerance: f64,
    /// Length of the sections of chainage (m) whose packing the fill brings to the target,
    /// each counted over all its cells; `None`: each connected part of the works on its own.
    pub section_m: Option<f64>,
    /// Physics and acceptance (seed, penetration, contacts, settling, stop rules).
    pub place: PlaceParams,
}

/// What [`supplement`] fills the armour up to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Fill {
    /// The design packing (the design's `packing`, else the catalog's for the new type) in
    /// every window that falls short of it, with every new block centred below the design
    /// surface ([`packing`]); the level rule where neither gives a packing.
    Packing,
    /// The design surface in every cell whose armour surface lies below it beyond the
    /// tolerance ([`deficit`]).
    Level,
}

impl SupplementParams {
    /// Defaults for type `type_name` and a seed.
    pub fn new(type_name: impl Into<String>, seed: u64) -> SupplementParams {
        SupplementParams {
            type_name: type_name.into(),
            cell_rel: 0.5,
            tolerance_rel: 0.25,
            layer_thickness_m: None,
            explained_m: 0.10,
            fill: Fill::Packing,
            window_rel: 1.0,
            packing_tolerance: 0.25,
            section_m: Some(BIN_M),
            place: PlaceParams { seed, ..PlaceParams::default() },
        }
    }

    /// Checks the numbers; `Err` names the setting.
    pub fn validate(&self) -> Result<(), String> {
        let positive = [
            ("cell_rel", self.cell_rel),
            ("tolerance_rel", self.tolerance_rel),
            ("explained_m", self.explained_m),
            ("window_rel", self.window_rel),
            ("packing_tolerance", self.packing_tolerance),
            ("max_penetration_m", self.place.max_penetration_m),
            ("contact_m", self.place.contact_m),
            ("max_settle_time_s", self.place.max_settle_time_s as f64),
        ];
        if !(self.place.min_help_rel.is_finite() && self.place.min_help_rel >= 0.0) {
            return Err(format!("min_help_rel must be ≥ 0, not {}", self.place.min_help_rel));
        }
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{name} must be a positive number, not {v}"));
            }
        }
        if let Some(s) = self.section_m
            && !(s.is_finite() && s > 0.0)
        {
            return Err(format!("section_m must be a positive number, not {s}"));
        }
        if let Some(t) = self.layer_thickness_m
            && !(t.is_finite() && t > 0.0)
        {
            return Err(format!("layer_thickness_m must be a positive number, not {t}"));
        }
        if self.place.max_failed == 0 || self.place.tries_per_cell == 0 {
            return Err("max_failed and tries_per_cell must be at least 1".into());
        }
        Ok(())
    }
}

/// Why a supplement could not be planned.
#[derive(Debug, thiserror::Error)]
pub enum SupplementError {
    /// The type to place is not in the catalog.
    #[error("type {name:?} is not in the catalog {catalog} (it has: {known})")]
    UnknownType {
        /// The name asked for.
        name: String,
        /// The catalog.
        catalog: String,
        /// The names it has.
        known: String,
    },
    /// An as-built block's type is not in the catalog.
    #[error("blocks: block {id} has type {name:?}, which is not in the catalog {catalog}")]
    UnknownAsBuiltType {
        /// The block.
        id: u32,
        /// Its type.
        name: String,
        /// The catalog.
        catalog: String,
    },
    /// No as-built block lies inside the design stretch.
    #[error(
        "blocks: none of the {blocks} blocks lies inside the design stretch (chainage {:.2}–{:.2} m, offsets {:.2}–{:.2} m of the axis {}); \
         are the plan and the design in the same survey frame?",
        chainage.0, chainage.1, offsets.0, offsets.1, design.display()
    )]
    OutsideStretch {
        /// Blocks in the plan.
        blocks: usize,
        /// The stretch (m).
        chainage: (f64, f64),
        /// The profile's offsets (m).
        offsets: (f64, f64),
        /// The design file.
        design: std::path::PathBuf,
    },
    /// A setting out of range.
    #[error("{0}")]
    Params(String),
    /// A mesh the physics could not use.
    #[error("{0}")]
    Mesh(String),
}

/// New blocks in one chainage bin.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BinCount {
    /// Bin start (m of chainage).
    pub from_m: f64,
    /// Bin end (m).
    pub to_m: f64,
    /// New blocks whose centre lies in the bin.
    pub count: usize,
    /// The as-built armour's packing over the bin (blocks × Dn² per m² of design surface;
    /// with `fill` = `packing`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub packing_before: Option<f64>,
    /// The packing with the new blocks.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub packing_after: Option<f64>,
    /// Blocks of the new type the bin still lacks to reach the design packing (0 when it
    /// holds it; cells the survey shows full count as holding it): what the fill did not
    /// place, for want of room or of drops that came to rest in the layer.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub still_lacking: Option<f64>,
}

/// The `summary` object of a supplemental plan.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Summary {
    /// The type placed.
    #[serde(rename = "type")]
    pub type_name: String,
    /// New blocks.
    pub count: usize,
    /// Their total mass (t), from the catalog's `mass_t`; `None` when the catalog gives none.
    pub total_mass_t: Option<f64>,
    /// New blocks per [`BIN_M`] m of chainage over the stretch.
    pub per_5m: Vec<BinCount>,
    /// The stretch planned (m of chainage).
    pub chainage_m: (f64, f64),
    /// Grid cell size (m along, m across the axis).
    pub cell_m: (f64, f64),
    /// A cell is short beyond this deficit (m).
    pub tolerance_m: f64,
    /// Where the ground came from: `survey points` or `design profile − layer thickness`.
    pub ground: String,
    /// The layer thickness used for the fallback ground (m).
    pub layer_thickness_m: f64,
    /// What the survey points said (absent without clouds).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub survey: Option<SurveyGround>,
    /// The deficit of the as-built armour.
    pub deficit_before: DeficitStats,
    /// The deficit left after the new blocks (the remaining deficit).
    pub remaining_deficit: DeficitStats,
    /// What the new blocks filled up to: `packing` or `level`.
    pub fill: String,
    /// The as-built armour's packing (with `fill` = `packing`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub packing_before: Option<PackingStats>,
    /// The packing after the new blocks (with `fill` = `packing`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub packing_after: Option<PackingStats>,
    /// How high above the design surface a new block's centre could stand (m; with `fill` = `packing`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub centre_ceiling_m: Option<f64>,
    /// Centres (chainage m, offset m) of the cells still short.
    pub cells_still_short: Vec<(f64, f64)>,
    /// What the placement did.
    pub placement: PlaceReport,
    /// The seed.
    pub seed: u64,
}

/// A supplemental plan and its summary.
#[derive(Clone, Debug, PartialEq)]
pub struct Supplement {
    /// The new blocks only, status `supplemental`.
    pub plan: Plan,
    /// Count, mass, per 5 m, deficits.
    pub summary: Summary,
    /// The kept blocks with their contact figures (parallel to `plan.blocks`).
    pub blocks: Vec<NewBlock>,
}

/// Plans the supplemental blocks of type `params.type_name` that bring the as-built armour
/// up to `design`. `survey`, when given, supplies the ground (points no block explains).
pub fn supplement(
    as_built: &Plan,
    design: &Design,
    catalog: &Catalog,
    survey: Option<&Scene>,
    params: &SupplementParams,
) -> Result<Supplement, SupplementError> {
    params.validate().map_err(SupplementError::Params)?;
    let Some(new_type) = catalog.blocks.iter().position(|b| b.name == params.type_name) else {
        return Err(SupplementError::UnknownType {
            name: params.type_name.clone(),
            catalog: catalog.path.display().to_string(),
            known: catalog.blocks.iter().map(|b| b.name.as_str()).collect::<Vec<_>>().join(", "),
        });
    };
    let t = &catalog.blocks[new_type];
    let posed: Vec<PosedBlock> = as_built
        .blocks
        .iter()
        .map(|b| {
            let type_index = catalog.blocks.iter().position(|c| c.name == b.type_name).ok_or_else(|| SupplementError::UnknownAsBuiltType {
                id: b.id,
                name: b.type_name.clone(),
                catalog: catalog.path.display().to_string(),
            })?;
            Ok(PosedBlock { type_index, rotation: b.quaternion(), position: b.position_vec() })
        })
        .collect::<Result<_, SupplementError>>()?;
    if !as_built.blocks.iter().any(|b| design.contains_xy(b.position_vec().truncate())) {
        return Err(SupplementError::OutsideStretch {
            blocks: as_built.blocks.len(),
            chainage: design.chainage,
            offsets: design.offset_range(),
            design: design.path.clone(),
        });
    }

    let grid = Grid::over(design, params.cell_rel * t.diameter);
    let dn2 = t.volume.cbrt().powi(2);
    let tolerance_m = params.tolerance_rel * t.height;
    let thickness = params.layer_thickness_m.unwrap_or(2.0 * LAYER_COEFFICIENT * t.volume.cbrt());
    let max_radius = catalog.blocks.iter().map(ground::bounding_radius).fold(0.0, f64::max);
    let margin = 2.0 * max_radius;

    // The as-built blocks near the grid: they raise the top and hold the new blocks.
    let near: Vec<PosedBlock> = posed
        .into_iter()
        .filter(|b| {
            let (c, o) = design.chainage_offset(b.position.truncate());
            let (lo, hi) = design.offset_range();
            c >= design.chainage.0 - margin && c <= design.chainage.1 + margin && o >= lo - margin && o <= hi + margin
        })
        .collect();

    let mut top = Top::new(&grid, -thickness);
    let spacing = (0.5 * grid.cell_chainage_m.min(grid.cell_offset_m)).max(0.05);
    let mut surface = ground::fallback_surface(design, &grid, thickness, spacing, margin);
    if let Some(width) = params.section_m
        && width < grid.cell_chainage_m
    {
        return Err(SupplementError::Params(format!(
            "section_m ({width} m) must be at least one grid cell along the axis ({:.2} m)",
            grid.cell_chainage_m
        )));
    }
    let mut measured_columns = Vec::new();
    let survey_figures = survey.map(|scene| {
        let (points, looked_at) = ground::unexplained_points(scene, design, &grid, margin, &catalog.blocks, &near, params.explained_m);
        let (cells_measured, measured) = ground::apply_survey_ground(design, &grid, &points, &mut top, &mut surface);
        measured_columns = measured;
        SurveyGround { points_near: looked_at, unexplained: points.len(), cells_measured }
    });
    // Cells where points no block explains already stand within the level tolerance of the
    // design surface hold armour that is on site but not in the plan (or structure that
    // needs none): full by packing.
    let ground_reaches = ground::measured_ground_reaches(&top, &grid, &measured_columns, tolerance_m);
    add_blocks(&mut top, design, &grid, catalog, &near);
    let before = Deficit::of(&top, &grid, tolerance_m).stats();

    let level = design.profile.iter().map(|p| p.1).sum::<f64>() / design.profile.len() as f64;
    let origin = DVec3::new(design.start.x, design.start.y, level);
    let placer = place::Placer::new(design, &grid, &surface, &catalog.blocks, &near, new_type, origin, params.place.clone())
        .map_err(SupplementError::Mesh)?;
    let target = match params.fill {
        Fill::Packing => design.packing.or(t.packing),
        Fill::Level => None,
    };
    let (kept, report, packing_figures) = match target {
        Some(target) => {
            // The blocks' own packing (what the summary reports) and the one the fill works
            // to, where cells the survey shows full count as holding the target.
            let mut as_built_packing = Packing::new(design, &grid, target, params.window_rel * t.diameter);
            for b in &near {
                as_built_packing.add(design, &grid, b.position, catalog.blocks[b.type_index].volume.cbrt().powi(2));
            }
            let mut packing = as_built_packing.clone();
            packing.hold_target(&ground_reaches);
            let ceiling = centre_ceiling_m(design, &near);
            let sections: Option<Vec<usize>> = params.section_m.map(|width| {
                (0..grid.len()).map(|c| design.chainage_bin(grid.centre(c).0, width).unwrap_or(0)).collect()
            });
            let (kept, report) =
                placer.fill_to_packing(&mut top, &mut packing, params.packing_tolerance, tolerance_m, ceiling, sections.as_deref());
            let mut with_new = as_built_packing.clone();
            for b in &kept {
                with_new.add(design, &grid, b.position, dn2);
            }
            (kept, report, Some(PackingFigures { as_built: as_built_packing, with_new, filled_to: packing, ceiling }))
        }
        None => {
            let (kept, report) = placer.fill(&mut top, tolerance_m);
            (kept, report, None)
        }
    };
    let after = Deficit::of(&top, &grid, tolerance_m);

    let first_id = as_built.blocks.iter().map(|b| b.id).max().unwrap_or(0) + 1;
    let mut plan = Plan::new(DVec3::from_array(as_built.origin), as_built.catalog.clone());
    let bins = design.chainage_bins(BIN_M);
    // Blocks and packing are binned alike: by the bin of the cell under the block's centre.
    let bin_of_cell: Vec<Option<usize>> = (0..grid.len()).map(|c| design.chainage_bin(grid.centre(c).0, BIN_M)).collect();
    let mut per_5m: Vec<BinCount> = bins
        .iter()
        .enumerate()
        .map(|(i, &(from_m, to_m))| {
            let cells: Vec<usize> = (0..grid.len()).filter(|&c| bin_of_cell[c] == Some(i)).collect();
            let figures = packing_figures
                .as_ref()
                .filter(|_| !cells.is_empty())
                .map(|p| (p.as_built.packing_over(&cells), p.with_new.packing_over(&cells), p.filled_to.lacking_over(&cells) / dn2));
            BinCount {
                from_m,
                to_m,
                count: 0,
                packing_before: figures.map(|f| f.0),
                packing_after: figures.map(|f| f.1),
                still_lacking: figures.map(|f| f.2.max(0.0)),
            }
        })
        .collect();
    for (k, b) in kept.iter().enumerate() {
        let mut block = Block::new(first_id + k as u32, t.name.clone(), b.position, DMat3::from_quat(b.rotation));
        block.status = Status::Supplemental;
        plan.blocks.push(block);
        let (c, o) = design.chainage_offset(b.position.truncate());
        let bin = grid.cell_of(c, o).and_then(|cell| bin_of_cell[cell]).or_else(|| design.chainage_bin(c, BIN_M));
        if let Some(i) = bin {
            per_5m[i].count += 1;
        }
    }
    let summary = Summary {
        type_name: t.name.clone(),
        count: kept.len(),
        total_mass_t: t.mass_t.map(|m| m * kept.len() as f64),
        per_5m,
        chainage_m: design.chainage,
        cell_m: (grid.cell_chainage_m, grid.cell_offset_m),
        tolerance_m,
        ground: if survey.is_some() { "survey points".into() } else { "design profile − layer thickness".into() },
        layer_thickness_m: thickness,
        survey: survey_figures,
        deficit_before: before,
        remaining_deficit: after.stats(),
        fill: if packing_figures.is_some() { "packing" } else { "level" }.into(),
        packing_before: packing_figures.as_ref().map(|p| p.as_built.stats(params.packing_tolerance)),
        packing_after: packing_figures.as_ref().map(|p| p.with_new.stats(params.packing_tolerance)),
        centre_ceiling_m: packing_figures.map(|p| p.ceiling),
        cells_still_short: after.short_cells().into_iter().map(|c| grid.centre(c)).collect(),
        placement: report,
        seed: params.place.seed,
    };
    Ok(Supplement { plan, summary, blocks: kept })
}

/// The packings of a fill by packing: the as-built blocks', with the new blocks, and the one
/// the fill worked to (cells the survey shows full held at the target); and the centre ceiling (m).
struct PackingFigures {
    as_built: Packing,
    with_new: Packing,
    filled_to: Packing,
    ceiling: f64,
}

/// How high above the design surface (m) a new block's centre may stand: as high as the
/// as-built blocks' centres inside the stretch stand ([`CENTRE_CEILING_QUANTILE`] of their
/// heights above it), the design surface itself when there are none. A block standing higher
/// is on top of the layer, not in it.
pub fn centre_ceiling_m(design: &Design, blocks: &[PosedBlock]) -> f64 {
    let mut heights: Vec<f64> = blocks
        .iter()
        .filter(|b| design.contains_xy(b.position.truncate()))
        .filter_map(|b| design.height_above_profile(b.position))
        .collect();
    if heights.is_empty() {
        return 0.0;
    }
    heights.sort_by(f64::total_cmp);
    heights[((heights.len() - 1) as f64 * CENTRE_CEILING_QUANTILE).round() as usize]
}

/// Share of the as-built blocks' centres that lie no higher than the ceiling of the new ones.
pub const CENTRE_CEILING_QUANTILE: f64 = 0.9;

/// Raises `top` by the posed meshes of `blocks` (their catalog surface samples and vertices).
pub fn add_blocks(top: &mut Top, design: &Design, grid: &Grid, catalog: &Catalog, blocks: &[PosedBlock]) {
    for b in blocks {
        let Some(bt) = catalog.blocks.get(b.type_index) else { continue };
        for p in bt.samples.iter().map(|s| s.0).chain(bt.mesh.vertices.iter().copied()) {
            top.add(design, grid, b.rotation * p.as_dvec3() + b.position);
        }
    }
}

/// The blocks of a plan posed for [`add_blocks`]; blocks of types not in the catalog are left out.
pub fn posed_blocks(plan: &Plan, catalog: &Catalog) -> Vec<PosedBlock> {
    plan.blocks
        .iter()
        .filter_map(|b| {
            let type_index = catalog.blocks.iter().position(|c| c.name == b.type_name)?;
            Some(PosedBlock { type_index, rotation: b.quaternion(), position: b.position_vec() })
        })
        .collect()
}

/// Writes the supplemental plan as `blockscan-plan/1` JSON with the summary as an extra
/// top-level `summary` key (plan readers ignore it), atomically.
pub fn write_supplement(path: &Path, s: &Supplement) -> Result<(), PlanError> {
    let io = |cause| PlanError::Io { path: path.to_path_buf(), cause };
    let mut value = serde_json::to_value(&s.plan).map_err(|e| io(std::io::Error::other(e)))?;
    let summary = serde_json::to_value(&s.summary).map_err(|e| io(std::io::Error::other(e)))?;
    if let Some(obj) = value.as_object_mut() {
        obj.insert("summary".into(), summary);
    }
    let mut text = serde_json::to_string_pretty(&value).map_err(|e| io(std::io::Error::other(e)))?;
    text.push('\n');
    crate::fs::write_bytes_atomic(path, text.as_bytes()).map_err(io)
}
