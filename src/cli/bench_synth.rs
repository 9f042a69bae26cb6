//! `blockscan bench synth`: time per stage of synthetic scenes, throughput of a
//! training set, and density / noise measured back from the written files.

use crate::synth::check::{SensorCheck, check_scene};
use crate::synth::write::{WriteOptions, write_scene};
use crate::synth::{Placement, SynthConfig, make_scene};
use anyhow::{Context, Result};
use rayon::prelude::*;
use serde::Serialize;
use std::path::PathBuf;
use std::time::Instant;

/// What to run.
pub struct Options {
    /// Blocks per scene.
    pub blocks: usize,
    /// Scenes.
    pub scenes: usize,
    /// Seed.
    pub seed: u64,
    /// Catalog.
    pub catalog: PathBuf,
    /// Types.
    pub types: String,
    /// Placement.
    pub placement: Placement,
    /// Sensor profile file.
    pub profile: Option<PathBuf>,
    /// Where to keep the scenes.
    pub keep: Option<PathBuf>,
    /// JSON output.
    pub json: bool,
}

#[derive(Serialize)]
struct SceneTiming {
    seed: u64,
    blocks: usize,
    points: usize,
    stack_s: f64,
    measure_s: f64,
    write_s: f64,
    total_s: f64,
    steps: usize,
    unsettled_batches: usize,
    lost: usize,
    max_interpenetration_mm: f64,
}

/// Runs the benchmark.
pub fn run(o: Options) -> Result<()> {
    let catalog = crate::shipped::load_catalog(Some(&o.catalog))?;
    let tmp;
    let dir = match &o.keep {
        Some(d) => {
            std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
            d.clone()
        }
        None => {
            tmp = tempfile::tempdir()?;
            tmp.path().to_path_buf()
        }
    };
    let config = SynthConfig {
        types: super::synth::parse_types(&o.types)?,
        blocks: o.blocks,
        placement: o.placement,
        profile: match &o.profile {
            Some(p) => crate::synth::SensorProfile::read(p)?,
            None => crate::synth::SensorProfile::default(),
        },
        ..SynthConfig::default()
    };
    let cref = o.catalog.display().to_string();
    // Collider decomposition is done once per type and process; time it apart.
    let t = Instant::now();
    for (name, _) in &config.types {
        if let Some(b) = catalog.get(name) {
            crate::synth::collider::block_collider(b);
        }
    }
    let decompose_s = t.elapsed().as_secs_f64();

    let mut timings = Vec::new();
    let mut checks: Vec<Vec<SensorCheck>> = Vec::new();
    for i in 0..o.scenes {
        let seed = super::synth::scene_seed(o.seed, i as u64);
        let t0 = Instant::now();
        let scene = make_scene(&catalog, &config, seed)?;
        let name = format!("bench_{i:04}");
        let t1 = Instant::now();
        let entry = write_scene(&scene, &catalog, &cref, &dir, &name, glam::DVec3::ZERO, WriteOptions::default())?;
        let write_s = t1.elapsed().as_secs_f64();
        let total_s = t0.elapsed().as_secs_f64();
        let types: Vec<&crate::catalog::BlockType> =
            config.types.iter().filter_map(|(n, _)| catalog.get(n)).collect();
        let (pen, _) = crate::synth::check::max_interpenetration(&types, &scene.blocks)?;
        timings.push(SceneTiming {
            seed,
            blocks: scene.blocks.len(),
            points: scene.points.len(),
            stack_s: scene.times.stack_s,
            measure_s: scene.times.measure_s,
            write_s,
            total_s,
            steps: scene.stack.steps,
            unsettled_batches: scene.stack.unsettled_batches,
            lost: scene.stack.lost,
            max_interpenetration_mm: pen * 1e3,
        });
        let clouds: Vec<PathBuf> = entry.clouds.iter().map(|c| dir.join(c)).collect();
        let refs: Vec<&std::path::Path> = clouds.iter().map(|p| p.as_path()).collect();
        checks.push(check_scene(&catalog, &refs, &dir.join(&entry.truth), &config.profile)?);
    }
    // Throughput of a training set: scenes in parallel (as `blockscan synth` runs them).
    let t = Instant::now();
    (0..o.scenes).into_par_iter().try_for_each(|i| -> Result<()> {
        let seed = super::synth::scene_seed(o.seed ^ 0xBE7C, i as u64);
        let scene = make_scene(&catalog, &config, seed)?;
        write_scene(&scene, &catalog, &cref, &dir, &format!("par_{i:04}"), glam::DVec3::ZERO, WriteOptions::default())?;
        Ok(())
    })?;
    let parallel_s = t.elapsed().as_secs_f64();
    let per_hour = o.scenes as f64 / parallel_s * 3600.0;

    if o.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "decompose_s": decompose_s, "scenes": timings, "checks": checks,
                "parallel_s": parallel_s, "scenes_per_hour": per_hour, "threads": rayon::current_num_threads(),
            }))?
        );
        return Ok(());
    }
    println!("collider decomposition (once per type and process): {decompose_s:.2} s\n");
    println!("| scene seed | blocks | points | stack s | measure s | write s | total s | steps | unsettled | lost | max overlap mm |");
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for t in &timings {
        println!(
            "| {} | {} | {} | {:.2} | {:.2} | {:.2} | {:.2} | {} | {} | {} | {:.1} |",
            t.seed, t.blocks, t.points, t.stack_s, t.measure_s, t.write_s, t.total_s, t.steps, t.unsettled_batches, t.lost,
            t.max_interpenetration_mm
        );
    }
    println!(
        "\n{} scenes in parallel on {} threads: {parallel_s:.1} s → {per_hour:.0} scenes/hour ({:.1} h for 500)\n",
        o.scenes,
        rayon::current_num_threads(),
        500.0 / per_hour
    );
    println!("| scene | sensor | points | density /m² | profile | Δ | depth m | noise σ mm | profile σ mm | Δ |");
    println!("|---:|---|---:|---:|---:|---:|---|---:|---:|---:|");
    for (i, scene) in checks.iter().enumerate() {
        for c in scene {
            let dd = 100.0 * (c.density_per_m2 / c.profile_density_per_m2 - 1.0);
            for (k, n) in c.noise.iter().enumerate() {
                let (d, p, dv) = if k == 0 {
                    (format!("{:.0}", c.density_per_m2), format!("{:.0}", c.profile_density_per_m2), format!("{dd:+.1} %"))
                } else {
                    (String::new(), String::new(), String::new())
                };
                let depth = if c.sensor == "mbes" { format!("{:.0}–{:.0}", n.depth_m.0, n.depth_m.1) } else { "above water".into() };
                println!(
                    "| {i} | {} | {} | {d} | {p} | {dv} | {depth} | {:.1} | {:.1} | {:+.1} % |",
                    c.sensor,
                    if k == 0 { c.points.to_string() } else { String::new() },
                    1e3 * n.measured_sigma_m,
                    1e3 * n.profile_sigma_m,
                    100.0 * (n.measured_sigma_m / n.profile_sigma_m - 1.0)
                );
            }
        }
    }
    Ok(())
}
