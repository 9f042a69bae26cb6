//! Segmentation network: training runs, checkpoints, resumes; tiles and clustering.
#![cfg(feature = "learn")]

use blockscan::catalog::Catalog;
use blockscan::segment::SegmentConfig;
use blockscan::segment::infer::Segmenter;
use std::sync::atomic::AtomicBool;
use blockscan::segment::train::{STATE_FILE, TrainOptions, TrainState, WEIGHTS_FILE, train};
use blockscan::synth::write::{MANIFEST_FORMAT, Manifest, WriteOptions, write_manifest, write_scene};
use blockscan::synth::{SynthConfig, make_scene};
use std::path::Path;

fn tiny_set(dir: &Path) {
    let cat = Catalog::load(Path::new("assets/blocks/catalog.toml")).expect("catalog");
    let cfg = SynthConfig { blocks: 8, ..SynthConfig::default() };
    let mut scenes = Vec::new();
    for i in 0..3u64 {
        let s = make_scene(&cat, &cfg, 40 + i).expect("scene");
        scenes.push(write_scene(&s, &cat, "catalog.toml", dir, &format!("s{i}"), glam::DVec3::ZERO, WriteOptions::default()).expect("write"));
    }
    let m = Manifest {
        format: MANIFEST_FORMAT.into(),
        command: "test".into(),
        catalog: "catalog.toml".into(),
        type_names: cat.blocks.iter().map(|b| b.name.clone()).collect(),
        config: cfg,
        scenes,
    };
    write_manifest(&dir.join("manifest.json"), &m).expect("manifest");
}

/// The first scene of the set in `dir`, with its truth.
fn first_scene(dir: &Path) -> blockscan::segment::dataset::LabelledScene {
    let (manifest, _) = blockscan::synth::write::read_manifest(&dir.join("manifest.json")).expect("manifest");
    blockscan::segment::dataset::read_scene(dir, &manifest.scenes[0]).expect("scene")
}

#[test]
fn training_lowers_the_loss_checkpoints_and_resumes() {
    let data = tempfile::tempdir().expect("tmp");
    tiny_set(data.path());
    let out = tempfile::tempdir().expect("tmp");
    let config = SegmentConfig { points_per_tile: 256, width: 16, embed_dim: 8, k: 8, ref_height_m: 2.0, ..SegmentConfig::default() };
    let options = TrainOptions { data: vec![data.path().to_path_buf()], epochs: 3, batch: 2, lr: 3e-3, seed: 1, val_fraction: 0.34, max_tiles: 0, init: None, offset_balance: false };
    let mut lines = Vec::new();
    let state = train(&config, &options, out.path(), false, &mut |l| lines.push(l.to_string())).expect("train");
    assert_eq!(state.history.len(), 3);
    assert!(state.tiles.0 > 0 && state.tiles.1 > 0, "train and validation tiles: {:?}", state.tiles);
    let first = state.history[0].loss;
    let last = state.history[2].loss;
    assert!(last.is_finite() && last < first, "loss {first} → {last}");
    assert!(out.path().join(WEIGHTS_FILE).exists() && out.path().join("config.json").exists());
    // Resume to 4 epochs: continues from the saved state.
    let more = TrainOptions { epochs: 4, ..options.clone() };
    let resumed = train(&config, &more, out.path(), true, &mut |_| {}).expect("resume");
    assert_eq!(resumed.history.len(), 4);
    let saved: TrainState = serde_json::from_str(&std::fs::read_to_string(out.path().join(STATE_FILE)).expect("state")).expect("json");
    assert_eq!(saved.history.len(), 4);
    assert_eq!(saved.history[..3].iter().map(|r| r.loss).collect::<Vec<_>>(), state.history.iter().map(|r| r.loss).collect::<Vec<_>>());

    // Fine-tuning starts from the saved weights and config: its first epoch beats a fresh start's.
    let tuned = tempfile::tempdir().expect("tmp");
    let fine = TrainOptions { epochs: 1, init: Some(out.path().to_path_buf()), offset_balance: true, ..options.clone() };
    let other = SegmentConfig { width: 8, ..config.clone() };
    let f = train(&other, &fine, tuned.path(), false, &mut |_| {}).expect("fine-tune");
    assert!(f.history[0].loss < first, "fine-tuned first epoch {} vs fresh {first}", f.history[0].loss);
    let cfg: SegmentConfig = serde_json::from_str(&std::fs::read_to_string(tuned.path().join("config.json")).expect("config")).expect("json");
    assert_eq!(cfg.width, config.width, "the init folder's architecture wins");
    assert!(cfg.offset_balance && !config.offset_balance, "--offset-balance is saved over the init folder's config");

    // The saved model segments a whole scene: one label per point, deterministic.
    let seg = Segmenter::load(out.path()).expect("load");
    let scene = first_scene(data.path());
    let cancel = AtomicBool::new(false);
    let a = seg.segment(&scene.points, &scene.sensor, 1, &|_| {}, &cancel).expect("segment");
    let b = seg.segment(&scene.points, &scene.sensor, 1, &|_| {}, &cancel).expect("segment");
    assert_eq!(a.labels.len(), scene.points.len());
    assert_eq!(a, b);
    assert!(a.tiles >= 1);
    cancel.store(true, std::sync::atomic::Ordering::Relaxed);
    assert!(seg.segment(&scene.points, &scene.sensor, 1, &|_| {}, &cancel).is_err(), "cancel stops it");
    // A folder without weights is an error naming it.
    let empty = tempfile::tempdir().expect("tmp");
    std::fs::copy(out.path().join("config.json"), empty.path().join("config.json")).expect("copy");
    let Err(e) = Segmenter::load(empty.path()) else { panic!("no error") };
    assert!(format!("{e:#}").contains("model.bpk"), "{e:#}");
}

#[test]
fn a_model_with_normal_inputs_trains_saves_and_segments() {
    let data = tempfile::tempdir().expect("tmp");
    tiny_set(data.path());
    let out = tempfile::tempdir().expect("tmp");
    let config = SegmentConfig { points_per_tile: 256, width: 16, embed_dim: 8, k: 8, ref_height_m: 2.0, normals: true, ..SegmentConfig::default() };
    let options = TrainOptions { data: vec![data.path().to_path_buf()], epochs: 1, batch: 2, lr: 3e-3, seed: 1, val_fraction: 0.34, max_tiles: 0, init: None, offset_balance: false };
    train(&config, &options, out.path(), false, &mut |_| {}).expect("train");
    let seg = Segmenter::load(out.path()).expect("load");
    assert!(seg.config.normals, "the input choice is saved in config.json");
    let scene = first_scene(data.path());
    let cancel = AtomicBool::new(false);
    let a = seg.segment(&scene.points, &scene.sensor, 1, &|_| {}, &cancel).expect("segment");
    assert_eq!(a.labels.len(), scene.points.len());
    assert_eq!(a, seg.segment(&scene.points, &scene.sensor, 1, &|_| {}, &cancel).expect("segment"));
    // A config written before the option existed loads as a model without normals.
    let old: SegmentConfig = serde_json::from_str(r#"{"backbone": "edgeconv", "width": 16}"#).expect("json");
    assert!(!old.normals && old.inputs() == SegmentConfig::INPUTS);
}

#[test]
fn training_on_a_missing_set_names_it() {
    let out = tempfile::tempdir().expect("tmp");
    let options = TrainOptions { data: vec!["/nonexistent/set".into()], epochs: 1, batch: 1, lr: 1e-3, seed: 1, val_fraction: 0.1, max_tiles: 0, init: None, offset_balance: false };
    let Err(e) = train(&SegmentConfig::default(), &options, out.path(), false, &mut |_| {}) else { panic!("no error") };
    assert!(format!("{e:#}").contains("/nonexistent/set"), "{e:#}");
}
