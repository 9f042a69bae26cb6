//! Fitting many segments: the PPF models of the candidate types (built once, cached on
//! disk) and every segment's pose and type, in parallel over segments, in segment order.

use crate::catalog::Catalog;
use crate::cloud::{Scene, Sensor};
use std::collections::BTreeMap;
use super::{FitParams, ModelParams, PoseModel, SegmentFit, StageTimes, fit_segment};
use anyhow::{Context, Result, bail};
use glam::Vec3;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rayon::prelude::*;
use std::path::{Path, PathBuf};

/// One segment to fit.
#[derive(Clone, Debug)]
pub struct Segment {
    /// Instance id (the plan block id).
    pub id: i32,
    /// Its points (relative to the scene origin).
    pub points: Vec<Vec3>,
    /// The sensor most of its points come from.
    pub sensor: Sensor,
    /// Normals of the points (oriented for this segment), when already known; else
    /// they are estimated from the segment.
    pub normals: Option<Vec<Vec3>>,
}

/// Settings of [`fit_all`].
#[derive(Clone, Copy, Debug)]
pub struct FitOptions {
    /// Seed of the random choices.
    pub seed: u64,
    /// Noise σ (m), overriding the sensor's default.
    pub noise: Option<f32>,
    /// Segments with fewer points are skipped.
    pub min_points: usize,
    /// Model parameters (must be those the models were built with).
    pub model: ModelParams,
    /// Voting references per segment and type (default: [`FitParams::default`]).
    pub references: Option<usize>,
}

impl FitOptions {
    /// The fit parameters of a segment of this sensor under these options.
    pub fn params_for(&self, sensor: Sensor) -> FitParams {
        let mut params = FitParams::for_sensor(sensor);
        params.min_points = self.min_points;
        params.model = self.model;
        if let Some(r) = self.references {
            params.max_references = r.max(1);
            params.min_references = params.min_references.min(params.max_references);
        }
        if let Some(n) = self.noise {
            params.noise_m = n;
        }
        params
    }
}

/// The default model cache folder.
pub fn default_cache_dir() -> PathBuf {
    if let Some(x) = std::env::var_os("XDG_CACHE_HOME").filter(|s| !s.is_empty()) {
        return PathBuf::from(x).join("blockscan/ppf");
    }
    match std::env::var_os("HOME").filter(|s| !s.is_empty()) {
        Some(h) => PathBuf::from(h).join(".cache/blockscan/ppf"),
        None => std::env::temp_dir().join("blockscan-ppf"),
    }
}

/// The models of the candidate types (all types when `types` is `None`), in catalog order.
pub fn load_models(catalog: &Catalog, types: Option<&[String]>, params: &ModelParams, cache: &Path) -> Result<Vec<PoseModel>> {
    let chosen: Vec<_> = match types {
        None => catalog.blocks.iter().collect(),
        Some(names) => {
            let mut out = Vec::new();
            for n in names {
                let n = n.trim();
                match catalog.get(n) {
                    Some(b) => out.push(b),
                    None => bail!(
                        "{}: no block type {n:?} (types: {})",
                        catalog.path.display(),
                        catalog.blocks.iter().map(|b| b.name.as_str()).collect::<Vec<_>>().join(", ")
                    ),
                }
            }
            out
        }
    };
    if chosen.is_empty() {
        bail!("no candidate block types");
    }
    chosen
        .par_iter()
        .map(|b| PoseModel::load_or_build(cache, b, params).with_context(|| format!("PPF model of {}", b.name)))
        .collect()
}

/// Fits every segment in parallel (results in segment order), with a progress bar when
/// `progress` and stderr is a terminal. Also returns the stage times summed over segments.
pub fn fit_all(segments: &[Segment], candidates: &[&PoseModel], args: &FitOptions, progress: bool) -> (Vec<Result<SegmentFit, crate::pose::PoseError>>, StageTimes) {
    let bar = if progress {
        ProgressBar::with_draw_target(Some(segments.len() as u64), ProgressDrawTarget::stderr())
    } else {
        ProgressBar::hidden()
    };
    if let Ok(style) = ProgressStyle::with_template("{spinner} fitting {bar:40} {pos}/{len} segments {elapsed} (eta {eta})") {
        bar.set_style(style);
    }
    let fits: Vec<_> = segments
        .par_iter()
        .map(|seg| {
            let params = args.params_for(seg.sensor);
            // Each segment's seed depends on its id only: the plan does not depend on the
            // scheduling or on which other segments exist.
            let seed = args.seed ^ (seg.id as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
            let r = fit_segment(&seg.points, seg.normals.as_deref(), candidates, &params, seed);
            bar.inc(1);
            r
        })
        .collect();
    bar.finish_and_clear();
    let mut times = StageTimes::default();
    for f in fits.iter().flatten() {
        times += f.times;
    }
    (fits, times)
}

/// The segments by instance id (ascending), each with its majority sensor.
pub fn segments_by_label(scene: &Scene, labels: &[i32]) -> Vec<Segment> {
    let mut by_id: BTreeMap<i32, (Vec<Vec3>, [usize; 3])> = BTreeMap::new();
    let mut i = 0usize;
    for c in &scene.clouds {
        // A per-point `sensor` field (as `blockscan synth` writes for merged surveys)
        // overrides the cloud's sensor.
        let per_point = c.field("sensor").map(|f| &f.values);
        for (k, p) in c.points.iter().enumerate() {
            if let Some(&id) = labels.get(i)
                && id >= 0
            {
                let s = per_point
                    .and_then(|v| v.get_f64(k))
                    .and_then(|code| Sensor::from_code(code as i32))
                    .unwrap_or(c.sensor)
                    .code() as usize;
                let e = by_id.entry(id).or_default();
                e.0.push(*p);
                if let Some(n) = e.1.get_mut(s) {
                    *n += 1;
                }
            }
            i += 1;
        }
    }
    by_id
        .into_iter()
        .map(|(id, (points, counts))| {
            let best = (0..3).max_by_key(|&k| (counts[k], std::cmp::Reverse(k))).unwrap_or(0);
            Segment { id, points, sensor: Sensor::from_code(best as i32).unwrap_or(Sensor::Other), normals: None }
        })
        .collect()
}
