//! Supplemental-works cases made from synthetic scenes ([`crate::synth`]), for the tests,
//! `blockscan bench supplement` and the README pictures: the design section of a synthetic
//! breakwater section, a patch of top-layer blocks to take out, and the survey of what is
//! left.

use crate::catalog::TriMesh;
use crate::cloud::{Cloud, Scene, Sensor};
use crate::design::{Design, Side};
use crate::synth::scene_mesh::SceneMesh;
use crate::synth::sensor::{Area, SimPoint};
use crate::synth::{PlacedBlock, Section, SynthConfig, SynthScene, mbes, uav};
use glam::{DVec3, Vec3};
use std::path::Path;

/// The design section of a synthetic scene: its ground (toe berm, slope, crest, without the
/// roughness) raised by `thickness_m` normal to each face, in survey coordinates
/// (`origin` + scene frame). The axis runs along the landward edge of the scene (scene
/// y = width) in +x, so offsets grow seaward, to the right. The stretch and the profile's
/// offsets keep `margin_m` off the scene's edges.
pub fn design_of_section(section: &Section, thickness_m: f64, margin_m: f64, origin: DVec3) -> Result<Design, String> {
    let w = section.width_m();
    let (run, tw, t) = (section.slope_run, section.toe_width_m, thickness_m);
    // Raising a face of slope 1:run by t along its normal raises it by t·√(1+run²)/run.
    let k = (1.0 + run * run).sqrt();
    let y_toe = tw + t * run - t * k;
    let y_crest = tw + (section.crest_z - section.toe_z) * run + t * run - t * k;
    let (crest, toe) = (section.crest_z + t, section.toe_z + t);
    let full = [(0.0, crest), (w - y_crest, crest), (w - y_toe, toe), (w, toe)];
    let level = |o: f64| {
        let i = full.windows(2).position(|s| o <= s[1].0).unwrap_or(full.len() - 2);
        let ((o0, z0), (o1, z1)) = (full[i], full[i + 1]);
        if o1 > o0 { z0 + (o - o0) / (o1 - o0) * (z1 - z0) } else { z1 }
    };
    let (lo, hi) = (margin_m, w - margin_m);
    if !(hi > lo && section.length_m > 2.0 * margin_m) {
        return Err(format!("a margin of {margin_m:.2} m leaves nothing of a {:.2} × {w:.2} m scene", section.length_m));
    }
    let mut profile = vec![(lo, level(lo))];
    profile.extend(full.iter().copied().filter(|&(o, _)| o > lo + 1e-6 && o < hi - 1e-6));
    profile.push((hi, level(hi)));
    profile.dedup_by(|a, b| (a.0 - b.0).abs() < 1e-9);
    let axis = [[origin.x, origin.y + w], [origin.x + section.length_m, origin.y + w]];
    Design::new(Path::new("synthetic design"), axis, Side::Right, profile, Some((margin_m, section.length_m - margin_m)))
        .map_err(|e| e.to_string())
}

/// Share of the cells of a complete synthetic armour whose mean surface lies below the
/// design made by [`design_at_armour_top`] (the lower quartile).
pub const ARMOUR_TOP_QUANTILE: f64 = 0.25;

/// The design section at the top of a synthetic armour: the section's shape raised by the
/// armour's own thickness, measured on the blocks of `truth` with the grid `supplement` uses
/// for `type_name`: the [`ARMOUR_TOP_QUANTILE`] of the cells' mean surface heights above the
/// ground profile, so that three cells in four of the complete armour reach the design.
/// (Random drops leave the synthetic layer uneven, thicker against the scene's walls than
/// in the middle, so the nominal `2 × kΔ × Dn` is only the starting point.) Returns the
/// design and the thickness (m).
pub fn design_at_armour_top(
    section: &Section,
    truth: &crate::plan::Plan,
    catalog: &crate::catalog::Catalog,
    type_name: &str,
    origin: DVec3,
) -> Result<(Design, f64), String> {
    use super::deficit::{Grid, Top};
    let t = catalog.get(type_name).ok_or_else(|| format!("type {type_name:?} is not in the catalog"))?;
    let margin = 0.5 * t.diameter;
    let nominal = 2.0 * super::LAYER_COEFFICIENT * t.volume.cbrt();
    let first = design_of_section(section, nominal, margin, origin)?;
    let grid = Grid::over(&first, super::SupplementParams::new(type_name, 0).cell_rel * t.diameter);
    let mut top = Top::new(&grid, -nominal);
    super::add_blocks(&mut top, &first, &grid, catalog, &super::posed_blocks(truth, catalog));
    let mut above = top.cells(&grid);
    above.sort_by(f64::total_cmp);
    let quartile = above.get(((above.len() - 1) as f64 * ARMOUR_TOP_QUANTILE).round() as usize).copied().unwrap_or(0.0);
    let thickness = nominal + quartile;
    Ok((design_of_section(section, thickness, margin, origin)?, thickness))
}

/// The packing (blocks × Dn² per m² of design surface) of the blocks of `truth` over the
/// stretch of `design`: what a complete synthetic armour is specified at, so that "complete"
/// means the same in a test case as on site.
pub fn armour_packing(
    design: &Design,
    truth: &crate::plan::Plan,
    catalog: &crate::catalog::Catalog,
    type_name: &str,
) -> Result<f64, String> {
    use super::packing::Packing;
    let t = catalog
        .get(type_name)
        .ok_or_else(|| format!("type {type_name:?} is not in the catalog"))?;
    let grid = super::deficit::Grid::over(
        design,
        super::SupplementParams::new(type_name, 0).cell_rel * t.diameter,
    );
    let mut packing = Packing::new(design, &grid, 1.0, 0.0);
    for b in &truth.blocks {
        if let Some(bt) = catalog.get(&b.type_name) {
            packing.add(design, &grid, b.position_vec(), bt.volume.cbrt().powi(2));
        }
    }
    Ok(packing.stats(0.0).stretch)
}

/// Indices (into `scene.blocks`) of `n` top-layer blocks in one patch: among the blocks
/// lying higher above the ground than the median, inside the design's stretch, the nearest
/// to the middle of the slope. Fewer when the scene has fewer.
pub fn top_layer_patch(scene: &SynthScene, design: &Design, origin: DVec3, n: usize) -> Vec<usize> {
    let s = &scene.section;
    let height = |b: &PlacedBlock| b.translation.z as f64 - s.profile_z(b.translation.y as f64);
    let mut heights: Vec<f64> = scene.blocks.iter().map(height).collect();
    heights.sort_by(f64::total_cmp);
    let Some(&median) = heights.get(heights.len() / 2) else { return Vec::new() };
    let middle = Vec3::new(0.5 * s.length_m as f32, (s.toe_width_m + 0.5 * s.slope_width_m()) as f32, 0.0);
    let mut top: Vec<usize> = (0..scene.blocks.len())
        .filter(|&i| height(&scene.blocks[i]) > median)
        .filter(|&i| design.contains_xy((origin + scene.blocks[i].translation.as_dvec3()).truncate()))
        .collect();
    let d = |i: usize| scene.blocks[i].translation.truncate().distance(middle.truncate());
    top.sort_by(|&a, &b| d(a).total_cmp(&d(b)).then(a.cmp(&b)));
    top.truncate(n);
    top
}

/// The scene with only the blocks at `keep`, measured again by the sensors of `config`
/// (the ground of the same seed; sensor seeds derived from `seed`). Block instance ids are
/// renumbered `1..` in `keep` order.
pub fn measured_without(
    scene: &SynthScene,
    config: &SynthConfig,
    meshes: &[&TriMesh],
    keep: &[usize],
    seed: u64,
) -> Result<SynthScene, String> {
    let ground = scene.section.mesh(0.25, 1.0);
    let blocks: Vec<PlacedBlock> = keep.iter().filter_map(|&i| scene.blocks.get(i).copied()).collect();
    let posed: Vec<(i32, &TriMesh, PlacedBlock)> = blocks
        .iter()
        .enumerate()
        .filter_map(|(k, b)| Some((k as i32 + 1, *meshes.get(b.type_index)?, *b)))
        .collect();
    let mesh = SceneMesh::new(&ground.mesh, &posed)?;
    let area = Area { min: [0.0, 0.0], max: [scene.section.length_m as f32, scene.section.width_m() as f32] };
    let water = config.profile.water_level_m as f32;
    let mut points: Vec<SimPoint> = Vec::new();
    if config.sensors.uav() {
        let aim = |x: f32, y: f32| ground.height(x as f64, y as f64) as f32;
        points.extend(uav::simulate(&mesh, &area, &config.profile.uav, water, &aim, seed ^ 0x0A0A));
    }
    if config.sensors.mbes() {
        let depth = |y: f32| water - scene.section.profile_z(y as f64) as f32;
        let tracks = mbes::tracks(&config.profile.mbes, &area, &depth);
        points.extend(mbes::simulate(&mesh, &area, &config.profile.mbes, water, &tracks, seed ^ 0x0B0B));
    }
    Ok(SynthScene {
        seed: scene.seed,
        section: scene.section.clone(),
        type_codes: keep.iter().filter_map(|&i| scene.type_codes.get(i).copied()).collect(),
        blocks,
        points,
        stack: scene.stack.clone(),
        times: scene.times,
        variety: scene.variety.clone(),
    })
}

/// A synthetic scene's points as a survey (one cloud per sensor, survey frame `origin` + scene).
pub fn survey_of(scene: &SynthScene, origin: DVec3) -> Scene {
    let mut clouds = Vec::new();
    for sensor in [Sensor::Uav, Sensor::Mbes] {
        let mut cloud = Cloud::new(sensor);
        cloud.points = scene.points.iter().filter(|p| p.sensor == sensor).map(|p| p.point).collect();
        if !cloud.points.is_empty() {
            cloud.recompute_bounds(origin);
            clouds.push(cloud);
        }
    }
    Scene { origin, clouds }
}
