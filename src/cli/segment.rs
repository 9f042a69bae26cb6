//! `blockscan segment FILES... --model DIR --out labels.ply`: instance segmentation of
//! survey clouds with a trained model; prints precision / recall at IoU 0.5 when the
//! input carries truth labels (an `instance` field, as `synth` writes).

use crate::cloud::{Cloud, Field, FieldValues, Scene, Sensor, write_ply};
use crate::eval::segmentation::evaluate_segmentation;
use anyhow::Result;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

/// Arguments of `blockscan segment`.
#[derive(clap::Args, Debug)]
pub struct SegmentArgs {
    /// Cloud files (`uav:`/`mbes:` prefixes as elsewhere).
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// Model folder (config.json + model.bpk); default: the network built into blockscan.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Labelled cloud to write: the input points with `instance` (−1 none) and, when the
    /// input had truth labels, `truth_instance`; `block` is the network's block (1) / ground (0) call.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Name of the truth field in the input.
    #[arg(long, default_value = "instance")]
    pub truth_field: String,
    /// Seed of the tile sampling.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Form instances this way instead of the model's own (its `config.json`).
    #[arg(long, value_enum)]
    pub clustering: Option<crate::segment::Clustering>,
}

/// Runs `blockscan segment`.
pub fn run(args: SegmentArgs) -> Result<()> {
    let mut segmenter = crate::shipped::ModelSource::from_option(args.model.as_deref()).load()?;
    if let Some(c) = args.clustering {
        segmenter.config.clustering = c;
    }
    let inputs = crate::cloud::parse_inputs(&args.files, None);
    let (scene, _) = Scene::read(&inputs)?;
    let mut points = Vec::new();
    let mut sensor = Vec::new();
    let mut truth: Vec<i32> = Vec::new();
    let mut has_truth = true;
    for cloud in &scene.clouds {
        let sens = cloud.field("sensor");
        let t = cloud.field(&args.truth_field);
        has_truth &= t.is_some();
        for (i, p) in cloud.points.iter().enumerate() {
            points.push(*p);
            sensor.push(sens.and_then(|f| f.values.get_f64(i)).map(|v| v as i32).unwrap_or(cloud.sensor.code()));
            truth.push(t.and_then(|f| f.values.get_f64(i)).map(|v| v as i32).unwrap_or(-1));
        }
    }
    let bar = ProgressBar::new(1000);
    bar.set_style(ProgressStyle::with_template("segment {bar:40} {percent}%  {elapsed}").unwrap_or_else(|_| ProgressStyle::default_bar()));
    let t = Instant::now();
    let cancel = AtomicBool::new(false);
    let seg = segmenter.segment(&points, &sensor, args.seed, &|f| bar.set_position((f * 1000.0) as u64), &cancel)?;
    bar.finish_and_clear();
    let secs = t.elapsed().as_secs_f64();
    println!(
        "{} points, {} tiles → {} centres → {} instances in {secs:.2} s (highest centre score {:.2}, {:.0} % block points)",
        points.len(),
        seg.tiles,
        seg.centres,
        seg.instances,
        seg.max_score,
        100.0 * seg.block_share
    );
    if has_truth {
        let r = evaluate_segmentation(&truth, &seg.labels)?;
        println!(
            "segmentation at IoU 0.5: precision {} recall {} ({} of {} blocks with ≥ 50 points; {} predicted)",
            r.precision.map(|p| format!("{:.1} %", 100.0 * p)).unwrap_or("–".into()),
            r.recall.map(|p| format!("{:.1} %", 100.0 * p)).unwrap_or("–".into()),
            r.true_positives,
            r.truth_instances,
            r.predicted_instances
        );
    }
    if has_truth {
        // The block/ground call per sensor: how much of each the network gets right.
        for (code, name) in [(0, "UAV"), (1, "MBES")] {
            let mut n = [[0usize; 2]; 2]; // [truth is block][called block]
            for i in 0..points.len() {
                if sensor.get(i) == Some(&code) {
                    let t = truth.get(i).is_some_and(|&t| t >= 0);
                    let c = seg.foreground.get(i).copied().unwrap_or(false);
                    n[t as usize][c as usize] += 1;
                }
            }
            let share = |a: usize, b: usize| if a + b == 0 { "–".to_string() } else { format!("{:.1} %", 100.0 * b as f64 / (a + b) as f64) };
            if n[0][0] + n[0][1] + n[1][0] + n[1][1] > 0 {
                println!("{name} points: block points called block {}, ground points called block {}", share(n[1][0], n[1][1]), share(n[0][0], n[0][1]));
            }
        }
    }
    if let Some(out) = &args.out {
        let mut cloud = Cloud::new(Sensor::Other);
        cloud.points = points;
        cloud.fields.push(Field { name: "instance".into(), values: FieldValues::Int(seg.labels) });
        cloud.fields.push(Field { name: "block".into(), values: FieldValues::Int(seg.foreground.iter().map(|&f| f as i32).collect()) });
        cloud.fields.push(Field { name: "sensor".into(), values: FieldValues::Int(sensor) });
        if has_truth {
            cloud.fields.push(Field { name: "truth_instance".into(), values: FieldValues::Int(truth) });
        }
        write_ply(out, scene.origin, &cloud)?;
        println!("→ {}", out.display());
    }
    Ok(())
}
