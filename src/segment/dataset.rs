//! Training tiles from `blockscan synth` scenes: each tile's sample with its targets —
//! the instance of every point, the centre score s* = clip(1 − (d/r)², 0, 1) and the
//! block/ground flag and the offset to the block centre.

use super::SegmentConfig;
use super::tiles::{TileSample, sample_tile, tile_indices};
use crate::cloud::{Input, Scene};
use crate::plan::read_plan;
use crate::synth::write::{SceneEntry, read_manifest};
use anyhow::{Context, Result, bail};
use glam::Vec3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use std::collections::HashMap;
use std::path::Path;

/// One tile with its targets.
#[derive(Clone, Debug)]
pub struct TrainTile {
    /// The sample (inputs, kNN graph).
    pub sample: TileSample,
    /// Truth instance of each sampled point (block id; −1 ground).
    pub instance: Vec<i32>,
    /// Centre-score target of each sampled point.
    pub score: Vec<f32>,
    /// Offset (x, y, z) from each sampled point to its block centre, / reference height;
    /// zero for ground.
    pub offset: Vec<f32>,
}

/// The points of one scene with their truth, in scene-local coordinates.
pub struct LabelledScene {
    /// Points relative to the scene origin.
    pub points: Vec<Vec3>,
    /// Sensor code per point (0 UAV, 1 MBES).
    pub sensor: Vec<i32>,
    /// Truth instance per point.
    pub instance: Vec<i32>,
    /// Block centre (scene-local) by block id.
    pub centres: HashMap<i32, Vec3>,
}

impl LabelledScene {
    /// The network's input normals where `config` asks for them, else none.
    pub fn normals_for(&self, config: &SegmentConfig) -> Vec<Vec3> {
        if config.normals { super::config::input_normals(&self.points) } else { Vec::new() }
    }
}

/// Reads a scene of a manifest, conditioned as `detect` conditions a survey
/// ([`crate::pipeline::condition_survey`]: MBES lines aligned, soundings smoothed), so that
/// the network learns from what it will be shown.
pub fn read_scene(base: &Path, entry: &SceneEntry) -> Result<LabelledScene> {
    let inputs: Vec<Input> = entry.clouds.iter().map(|c| Input { path: base.join(c), sensor: None }).collect();
    let (mut scene, _) = Scene::read(&inputs)?;
    crate::pipeline::condition_survey(&mut scene, crate::pipeline::Conditioning::default());
    let plan = read_plan(&base.join(&entry.truth))?;
    let mut out = LabelledScene { points: Vec::new(), sensor: Vec::new(), instance: Vec::new(), centres: HashMap::new() };
    for cloud in &scene.clouds {
        let inst = cloud.field("instance").with_context(|| format!("{}: no instance field", cloud.path.display()))?;
        let sens = cloud.field("sensor");
        for (i, p) in cloud.points.iter().enumerate() {
            out.points.push(*p);
            out.instance.push(inst.values.get_f64(i).unwrap_or(-1.0) as i32);
            out.sensor.push(sens.and_then(|f| f.values.get_f64(i)).map(|v| v as i32).unwrap_or(cloud.sensor.code()));
        }
    }
    for b in &plan.blocks {
        let c = b.position_vec() - scene.origin;
        out.centres.insert(b.id as i32, c.as_vec3());
    }
    Ok(out)
}

/// Cuts a labelled scene into training tiles.
pub fn scene_tiles(scene: &LabelledScene, config: &SegmentConfig, seed: u64) -> Vec<TrainTile> {
    let h = config.ref_height_m as f32;
    let tiles = tile_indices(&scene.points, config.tile_size_h as f32 * h, config.tile_overlap_h as f32 * h);
    let r = config.score_radius_h as f32 * h;
    let normals = scene.normals_for(config);
    tiles
        .iter()
        .enumerate()
        .filter(|(_, t)| t.len() >= config.points_per_tile / 4)
        .map(|(ti, t)| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed ^ (ti as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
            let sample = sample_tile(&scene.points, &normals, &|i| scene.sensor[i], t, config.points_per_tile, config.k * config.dilation.max(1), h, &mut rng);
            let instance: Vec<i32> = sample.source.iter().map(|&i| scene.instance[i as usize]).collect();
            let score = sample
                .source
                .iter()
                .zip(&instance)
                .map(|(&i, &id)| match scene.centres.get(&id) {
                    Some(c) if id > 0 => {
                        let d = scene.points[i as usize].distance(*c);
                        (1.0 - (d / r).powi(2)).clamp(0.0, 1.0)
                    }
                    _ => 0.0,
                })
                .collect();
            let mut offset = Vec::with_capacity(3 * instance.len());
            for (&i, &id) in sample.source.iter().zip(&instance) {
                let d = match scene.centres.get(&id) {
                    Some(c) if id > 0 => (*c - scene.points[i as usize]) / h,
                    _ => Vec3::ZERO,
                };
                offset.extend_from_slice(&[d.x, d.y, d.z]);
            }
            TrainTile { sample, instance, score, offset }
        })
        .collect()
}

/// Training and validation tiles of a synth set: scenes whose index is a multiple of
/// `1 / val_fraction` go to validation.
pub fn load_set(manifest: &Path, config: &SegmentConfig, val_fraction: f64, seed: u64) -> Result<(Vec<TrainTile>, Vec<TrainTile>, usize)> {
    let (m, base) = read_manifest(manifest)?;
    if m.scenes.is_empty() {
        bail!("{}: no scenes", manifest.display());
    }
    let every = if val_fraction > 0.0 { (1.0 / val_fraction).round().max(2.0) as usize } else { usize::MAX };
    let per_scene: Vec<Result<(bool, Vec<TrainTile>)>> = m
        .scenes
        .par_iter()
        .enumerate()
        .map(|(i, e)| {
            let scene = read_scene(&base, e)?;
            Ok((i % every == every - 1, scene_tiles(&scene, config, seed ^ e.seed)))
        })
        .collect();
    let (mut train, mut val) = (Vec::new(), Vec::new());
    for r in per_scene {
        let (is_val, tiles) = r?;
        if is_val { val.extend(tiles) } else { train.extend(tiles) }
    }
    Ok((train, val, m.scenes.len()))
}
