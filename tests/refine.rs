//! Fit-driven refinement: from one fitted block and a segmentation that merged four
//! blocks into one segment, refinement finds all four, gives every point to the block it
//! lies on, and drops a fit sunk into the ground.

use blockscan::catalog::Catalog;
use blockscan::pipeline::refine::{Fitted, RETYPE_INSIDE_PENALTY, RefineParams, Survey, choose_segment_pose, flatness_scale, half_turns, mutual_penetration, refine, refine_around_settled};
use blockscan::pose::simulate::{Placed, SensorSim, random_rotation, simulate};
use blockscan::pose::model::Side;
use blockscan::pose::score::Scores;
use blockscan::pose::{FitParams, ModelParams, PoseModel, SegmentFit, TypeFit, fit_segment};
use glam::{DMat3, DVec3, Vec3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::path::Path;

const UAV: SensorSim = SensorSim { density_per_m2: 500.0, noise_m: 0.015, view: DVec3::Z };
/// A sparse MBES swath over a block.
const SPARSE_MBES: SensorSim = SensorSim { density_per_m2: 150.0, noise_m: 0.02, view: DVec3::Z };

/// The shipped block catalog.
fn shipped_catalog() -> Catalog {
    Catalog::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/blocks/catalog.toml")).unwrap()
}

/// The pose model of a block type, default parameters.
fn model_of(block: &blockscan::catalog::BlockType) -> PoseModel {
    PoseModel::build(block, &ModelParams::default()).unwrap()
}

/// Refinement's `refit`: PPF + ICP on the given survey points, the winner's model index
/// looked up by type.
fn refit_on<'a>(points: &'a [Vec3], models: &'a [&'a PoseModel], params: &'a FitParams) -> impl Fn(&[u32], i32, Option<&[usize]>) -> Vec<Fitted> + Sync + 'a {
    move |idx: &[u32], id: i32, types: Option<&[usize]>| {
        let pts: Vec<Vec3> = idx.iter().map(|&i| points[i as usize]).collect();
        let chosen: Vec<&PoseModel> = match types {
            Some(k) => k.iter().map(|&k| models[k]).collect(),
            None => models.to_vec(),
        };
        let fit = fit_segment(&pts, None, &chosen, params, id as u64).ok();
        fit.map(|fit| Fitted { id, model: models.iter().position(|m| m.type_name == fit.winner().type_name).unwrap_or(0), fit }).into_iter().collect()
    }
}

/// Refinement of a survey whose segmentation merged every point into one segment (all
/// foreground), from one fit of the points of truth block 0 (UAV, default parameters).
fn refined_from_first_block(model: &PoseModel, points: &[Vec3], truth: &[i32]) -> (Vec<Fitted>, Vec<i32>) {
    let models = [model];
    let sensor = vec![0; points.len()];
    let survey = Survey::new(points, &sensor).unwrap();
    let first: Vec<Vec3> = points.iter().zip(truth).filter(|(_, t)| **t == 0).map(|(p, _)| *p).collect();
    let params = FitParams::default();
    let fit = fit_segment(&first, None, &models, &params, 1).unwrap();
    let refit = refit_on(points, &models, &params);
    refine(&survey, &models, vec![Fitted { id: 1, model: 0, fit }], &vec![0; points.len()], &vec![true; points.len()], &RefineParams::default(), &refit)
}

/// Four TP4 in a row, their bounding spheres touching (one region holds them all), seen
/// by the UAV: the model, the points with their truth block, the blocks' positions and
/// the spacing of the row.
fn four_in_a_row() -> (PoseModel, Vec<Vec3>, Vec<i32>, Vec<DVec3>, f64) {
    let catalog = shipped_catalog();
    let tp4 = catalog.get("TP4").unwrap();
    let model = PoseModel::build(tp4, &ModelParams::default()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let step = 1.0 * tp4.diameter;
    let placed: Vec<Placed> =
        (0..4).map(|i| Placed { block: tp4, rotation: random_rotation(&mut rng), position: DVec3::new(i as f64 * step, 0.0, 0.0) }).collect();
    let (points, truth) = simulate(&placed, &UAV, 11).unwrap();
    (model, points, truth, placed.iter().map(|p| p.position).collect(), step)
}

#[test]
fn refinement_recovers_blocks_of_a_merged_segment() {
    let (model, points, truth, positions, _) = four_in_a_row();
    let (found, labels) = refined_from_first_block(&model, &points, &truth);
    assert_eq!(found.len(), 4, "blocks found: {:?}", found.iter().map(|f| f.fit.winner().position).collect::<Vec<_>>());
    for p in &positions {
        let nearest = found.iter().map(|f| f.fit.winner().position.distance(*p)).fold(f64::INFINITY, f64::min);
        assert!(nearest < 0.02, "a block at {p:?} was found {nearest:.3} m away");
    }
    // Points go to the block they lie on: the label of each truth block is one id.
    let mut agree = 0;
    for t in 0..4 {
        let ids: Vec<i32> = labels.iter().zip(&truth).filter(|(_, tt)| **tt == t).map(|(l, _)| *l).collect();
        let mut counts = std::collections::HashMap::new();
        for &l in &ids {
            *counts.entry(l).or_insert(0usize) += 1;
        }
        let (&top, &n) = counts.iter().max_by_key(|(_, n)| **n).unwrap();
        assert!(top >= 0);
        agree += n;
    }
    assert!(agree as f64 > 0.95 * points.len() as f64, "{agree} of {} points on their block", points.len());

    // A pose sunk half into the blocks (0.6 m down) has observed surface inside it: dropped.
    let mut sunk = found[0].clone();
    let w = sunk.fit.best;
    sunk.fit.fits[w].position.z -= 0.6;
    sunk.id = 99;
    let models = [&model];
    let sensor = vec![0; points.len()];
    let survey = Survey::new(&points, &sensor).unwrap();
    let params = FitParams::default();
    let refit = refit_on(&points, &models, &params);
    let (again, _) = refine(&survey, &models, vec![sunk], &vec![0; points.len()], &vec![false; points.len()], &RefineParams::default(), &refit);
    assert!(again.is_empty(), "the sunk block was kept");
}

/// Free space: a block floating 1 m above a flat survey pokes into space the UAV saw
/// through; where the survey is MBES (oblique beams reach under overhangs) nothing is said.
#[test]
fn free_space_is_observed_by_uav_not_by_mbes() {
    let catalog = shipped_catalog();
    let model = PoseModel::build(catalog.get("TP4").unwrap(), &ModelParams::default()).unwrap();
    // A flat patch 4 m × 4 m at z = 0, 5 cm spacing.
    let points: Vec<Vec3> = (0..80).flat_map(|i| (0..80).map(move |j| Vec3::new(i as f32 * 0.05 - 2.0, j as f32 * 0.05 - 2.0, 0.0))).collect();
    let at = DVec3::new(0.0, 0.0, 1.0 + 0.5 * model.diameter as f64);
    let p = RefineParams::default();
    let uav = vec![0; points.len()];
    let survey = Survey::new(&points, &uav).unwrap();
    assert!(survey.free_space_share(&model, glam::DMat3::IDENTITY, at, &p) > 0.9);
    // Sunk 2 m below the surface, nothing of it is in free space.
    assert_eq!(survey.free_space_share(&model, glam::DMat3::IDENTITY, DVec3::new(0.0, 0.0, -2.0 - 0.5 * model.diameter as f64), &p), 0.0);
    let mbes = vec![1; points.len()];
    let survey = Survey::new(&points, &mbes).unwrap();
    assert_eq!(survey.free_space_share(&model, glam::DMat3::IDENTITY, at, &p), 0.0);
}

/// Connected components of a masked point set: two clusters 1 m apart, linked within 0.3 m.
#[test]
fn components_split_clusters_apart_and_skip_masked_points() {
    let mut points: Vec<Vec3> = (0..10).map(|i| Vec3::new(i as f32 * 0.1, 0.0, 0.0)).collect();
    points.extend((0..10).map(|i| Vec3::new(2.0 + i as f32 * 0.1, 0.0, 0.0)));
    let sensor = vec![0; points.len()];
    let survey = Survey::new(&points, &sensor).unwrap();
    let mut mask = vec![true; points.len()];
    mask[5] = false;
    let c = survey.components(&mask, 0.3);
    assert_eq!(c[5], -1);
    assert!(c[..5].iter().chain(&c[6..10]).all(|&k| k == c[0]), "{c:?}");
    assert!(c[10..].iter().all(|&k| k == c[10]) && c[10] != c[0], "{c:?}");
}

/// A ball's fit offers alternatives; refinement keeps the one the survey supports, not
/// simply the first: with a wrong pose offered first (the right one shifted along the row
/// into empty space), all four blocks of a merged segment are still found.
#[test]
fn the_survey_picks_among_a_balls_alternatives() {
    let (model, points, truth, _, step) = four_in_a_row();
    let models = [&model];
    let sensor = vec![0; points.len()];
    let survey = Survey::new(&points, &sensor).unwrap();
    let segments = vec![0; points.len()];
    let foreground = vec![true; points.len()];
    let first: Vec<Vec3> = points.iter().zip(&truth).filter(|(_, t)| **t == 0).map(|(p, _)| *p).collect();
    let params = FitParams::default();
    let blocks = vec![Fitted { id: 1, model: 0, fit: fit_segment(&first, None, &models, &params, 1).unwrap() }];
    let shifted = |f: &Fitted| {
        let mut wrong = f.clone();
        let w = wrong.fit.best;
        wrong.fit.fits[w].position.y += 3.0 * step;
        wrong
    };
    let fit_ball = |idx: &[u32], id: i32| -> Option<Fitted> {
        let pts: Vec<Vec3> = idx.iter().map(|&i| points[i as usize]).collect();
        fit_segment(&pts, None, &models, &params, id as u64).ok().map(|fit| Fitted { id, model: 0, fit })
    };
    let wrong_then_right = |idx: &[u32], id: i32, _: Option<&[usize]>| -> Vec<Fitted> { fit_ball(idx, id).map(|right| vec![shifted(&right), right]).unwrap_or_default() };
    let wrong_only = |idx: &[u32], id: i32, _: Option<&[usize]>| -> Vec<Fitted> { fit_ball(idx, id).map(|right| vec![shifted(&right)]).unwrap_or_default() };
    let (found, _) = refine(&survey, &models, blocks.clone(), &segments, &foreground, &RefineParams::default(), &wrong_then_right);
    assert_eq!(found.len(), 4, "blocks found: {:?}", found.iter().map(|f| f.fit.winner().position).collect::<Vec<_>>());
    // Offered only the wrong pose, refinement keeps what it can explain: block 0 alone.
    let (alone, _) = refine(&survey, &models, blocks, &segments, &foreground, &RefineParams::default(), &wrong_only);
    assert_eq!(alone.len(), 1, "wrong poses were kept: {:?}", alone.iter().map(|f| f.fit.winner().position).collect::<Vec<_>>());
}

#[test]
fn the_survey_picks_among_a_segments_poses() {
    let (model, points, truth, placed, _) = four_in_a_row();
    let models = [&model];
    let sensor = vec![0; points.len()];
    let survey = Survey::new(&points, &sensor).unwrap();
    let foreground = vec![true; points.len()];
    let first: Vec<Vec3> = points.iter().zip(&truth).filter(|(_, t)| **t == 0).map(|(p, _)| *p).collect();
    let right = Fitted { id: 1, model: 0, fit: fit_segment(&first, None, &models, &FitParams::default(), 1).unwrap() };
    assert!(right.fit.winner().position.distance(placed[0]) < 0.05, "the segment's own fit is off");
    // A pose turned a quarter about the vertical through the centre: it explains a few of
    // the points, as the pose from part of a block does.
    // It is offered as the fit's own choice, the right pose as an alternative.
    let mut turned = right.clone();
    let w = turned.fit.best;
    turned.fit.fits[w].rotation = DMat3::from_rotation_z(std::f64::consts::FRAC_PI_2) * turned.fit.fits[w].rotation;
    let p = RefineParams::default();
    let chosen = choose_segment_pose(&survey, &models, vec![turned.clone(), right.clone()], &foreground, &p).unwrap();
    assert!(chosen.fit.winner().position.distance(placed[0]) < 0.05 && chosen.fit.winner().rotation.abs_diff_eq(right.fit.winner().rotation, 1e-9), "the turned pose was kept");
    // A pose off in empty air explains nothing: the fit's own choice stays.
    let mut away = right.clone();
    away.fit.fits[w].position.z += 10.0;
    let kept = choose_segment_pose(&survey, &models, vec![right.clone(), away], &foreground, &p).unwrap();
    assert!(kept.fit.winner().position.distance(placed[0]) < 0.05);
}

/// A block seen by only about a hundred points (a sparse MBES swath) and found by no
/// segment is fitted from its leftovers: a ball needs [`RefineParams::min_ball_points`]
/// unexplained points, not twice a block's minimum.
#[test]
fn a_sparsely_seen_block_is_fitted_from_its_leftovers() {
    let catalog = shipped_catalog();
    // Both types, as in a survey: a ball's radius is half the largest block's diameter.
    let tp4 = PoseModel::build(catalog.get("TP4").unwrap(), &ModelParams::default()).unwrap();
    let tp8 = PoseModel::build(catalog.get("TP8").unwrap(), &ModelParams::default()).unwrap();
    let models = [&tp4, &tp8];
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let placed = [Placed { block: catalog.get("TP4").unwrap(), rotation: random_rotation(&mut rng), position: DVec3::new(1.0, 2.0, 0.0) }];
    let sparse = SensorSim { density_per_m2: SPARSE_DENSITY, noise_m: 0.01, view: DVec3::Z };
    let (points, _) = simulate(&placed, &sparse, 5).unwrap();
    assert!((80..120).contains(&points.len()), "{} points: the premise is a block below 2 × min_points", points.len());
    let sensor = vec![0; points.len()];
    let survey = Survey::new(&points, &sensor).unwrap();
    let segments = vec![-1; points.len()];
    let foreground = vec![true; points.len()];
    let params = FitParams::default();
    let refit = refit_on(&points, &models, &params);
    let (found, _) = refine(&survey, &models, Vec::new(), &segments, &foreground, &RefineParams::default(), &refit);
    assert_eq!(found.len(), 1, "blocks found: {:?}", found.iter().map(|f| f.fit.winner().position).collect::<Vec<_>>());
    let w = found[0].fit.winner();
    assert!(w.type_name == "TP4" && w.position.distance(placed[0].position) < 0.05, "found a {} at {:?}", w.type_name, w.position);
    // With the old bar of twice the minimum the block stays missed.
    let strict = RefineParams { min_ball_points: 2 * RefineParams::default().min_points, ..RefineParams::default() };
    let (none, _) = refine(&survey, &models, Vec::new(), &segments, &foreground, &strict, &refit);
    assert!(none.is_empty());
}

/// Points per m² of plan that show one TP4 with about a hundred points.
const SPARSE_DENSITY: f64 = 25.0;

/// Ground: a fit whose explained points lie nearly on one plane is ground (seabed or
/// underlayer fitted by part of a block's surface); a flattish one is ground too when the
/// segmentation calls much of it ground, and a thick one never is.
#[test]
fn flattish_fits_on_points_called_ground_are_ground() {
    let p = RefineParams::default();
    // Thinner than the bar for every fit: ground whatever the segmentation says.
    assert!(p.ground_like(0.5 * p.min_thickness_rel, 100, 100));
    // Flattish: a block when the segmentation calls (nearly) all of it block points,
    // ground when it calls a third of it ground.
    let flattish = 0.5 * (p.min_thickness_rel + p.ground_thickness_rel);
    assert!(!p.ground_like(flattish, 100, 100));
    assert!(p.ground_like(flattish, 66, 100));
    // A block showing its full thickness is never ground by this test (the foreground
    // share has its own bar, [`RefineParams::min_foreground_share`]).
    assert!(!p.ground_like(2.0 * p.ground_thickness_rel, 66, 100));
}

/// Flatness is judged against the next smaller type of a block's family: a TP8 fitted to
/// points is as flat as a TP4 fitted to the same points; a type with no smaller one within
/// the re-typing size ratio among the candidates, or of another family, keeps its own
/// diameter, and so does every type with the option off.
#[test]
fn flatness_is_judged_against_the_next_smaller_type_of_the_family() {
    let catalog = shipped_catalog();
    let built: Vec<PoseModel> = ["TP2", "TP4", "TP8", "DL5"].iter().map(|n| model_of(catalog.get(n).unwrap())).collect();
    let (tp2, tp4, tp8, dl5) = (&built[0], &built[1], &built[2], &built[3]);
    let p = RefineParams::default();
    assert!(p.flatness_by_family);
    let candidates = [tp4, tp8, dl5];
    assert_eq!(flatness_scale(&candidates, tp8, &p), tp4.diameter);
    assert_eq!(flatness_scale(&candidates, tp4, &p), tp4.diameter);
    assert_eq!(flatness_scale(&candidates, dl5, &p), dl5.diameter);
    // TP2 is about 1.6 × smaller than TP8: too far to be confused with it.
    assert_eq!(flatness_scale(&[tp2, tp8], tp8, &p), tp8.diameter);
    assert_eq!(flatness_scale(&[tp2, tp4, tp8], tp8, &p), tp4.diameter);
    let own = RefineParams { flatness_by_family: false, ..p };
    assert_eq!(flatness_scale(&candidates, tp8, &own), tp8.diameter);
}

/// Re-typing weighs evidence, not counts: on a TP4's soundings, the TP4 at its pose has
/// nearly one unit of evidence per point, while a TP8 put at the same pose swallows the
/// soundings into its solid and has less than none; loose points weigh less than close
/// ones, and a point inside costs [`RETYPE_INSIDE_PENALTY`].
#[test]
fn type_evidence_weighs_closeness_and_surface_inside() {
    const MBES: SensorSim = SensorSim { density_per_m2: 300.0, noise_m: 0.01, view: DVec3::Z };
    let catalog = shipped_catalog();
    let (tp4, tp8) = (catalog.get("TP4").unwrap(), catalog.get("TP8").unwrap());
    let (m4, m8) = (model_of(tp4), model_of(tp8));
    let rotation = random_rotation(&mut ChaCha8Rng::seed_from_u64(3));
    let position = DVec3::new(0.0, 0.0, 1.0);
    let (points, _) = simulate(&[Placed { block: tp4, rotation, position }], &MBES, 5).unwrap();
    let sensor = vec![1; points.len()];
    let survey = Survey::new(&points, &sensor).unwrap();
    let p = RefineParams::default();
    let (own, own_inside) = survey.explained_and_inside(&m4, rotation, position, &p);
    let right = survey.evidence(&own, own_inside, &p);
    assert!(own.len() as f32 > 0.95 * points.len() as f32, "{} of {}", own.len(), points.len());
    assert!(right > 0.8 * own.len() as f32 && right <= own.len() as f32, "{right} for {} points", own.len());
    let (big, big_inside) = survey.explained_and_inside(&m8, rotation, position, &p);
    assert!(big_inside > 0);
    assert!(survey.evidence(&big, big_inside, &p) < 0.5 * right);
    // One point at the tolerance weighs nothing, one on the surface one; one inside costs the penalty.
    let d = p.mbes_tolerance_m;
    assert!((survey.evidence(&[(0, 0.0), (1, d)], 0, &p) - 1.0).abs() < 1e-5);
    assert!((survey.evidence(&[(0, 0.0)], 1, &p) - (1.0 - RETYPE_INSIDE_PENALTY)).abs() < 1e-5);
}

/// A big block seen in part by MBES and fitted as a small one, placed wrongly, gets a
/// bigger type's fit on the wider ball around it ([`RefineParams::rehypothesise_bigger`]),
/// which replaces it: refinement ends with the TP8 where it lies.
#[test]
fn a_big_block_fitted_as_a_small_one_is_refitted_big() {
    let catalog = shipped_catalog();
    let (tp4, tp8) = (catalog.get("TP4").unwrap(), catalog.get("TP8").unwrap());
    let (m4, m8) = (model_of(tp4), model_of(tp8));
    let models = [&m4, &m8];
    let mut found_right = Vec::new();
    for seed in 0..4u64 {
        let rotation = random_rotation(&mut ChaCha8Rng::seed_from_u64(seed));
        let position = DVec3::new(0.0, 0.0, 1.0);
        // Seen in part: the soundings of one half are lost (shadowed by neighbours).
        let (points, _) = simulate(&[Placed { block: tp8, rotation, position }], &SPARSE_MBES, 5 + seed).unwrap();
        let points: Vec<Vec3> = points.into_iter().filter(|q| q.x > 0.0).collect();
        let sensor = vec![1; points.len()];
        let survey = Survey::new(&points, &sensor).unwrap();
        // Only the small type was fitted.
        let params = FitParams::default();
        let Ok(fit) = fit_segment(&points, None, &[&m4], &params, 1) else { continue };
        assert!(fit.winner().position.distance(position) > 0.1, "the premise is a TP4 placed wrongly");
        let blocks = vec![Fitted { id: 1, model: 0, fit }];
        let refit = refit_on(&points, &models, &params);
        let right = |p: &RefineParams| {
            let (found, _) = refine(&survey, &models, blocks.clone(), &vec![1; points.len()], &vec![true; points.len()], p, &refit);
            found.iter().any(|f| f.fit.winner().type_name == "TP8" && f.fit.winner().position.distance(position) < 0.1)
        };
        // The other ways to the TP8 off (re-typing from the wrong pose, the ball of all
        // points around the block), and the hand rules judging, which keep the wrong TP4
        // (the learned verifier drops it, which opens other ways): only the bigger type's
        // fit can find it.
        let alone = RefineParams { retype: false, rehypothesise_mbes: false, rehypothesise_unexplained: 1.0, verify: false, ..RefineParams::default() };
        found_right.push((right(&RefineParams::default()), right(&alone), right(&RefineParams { rehypothesise_bigger: false, ..alone })));
    }
    eprintln!("(default, bigger fit alone, neither) per seed: {found_right:?}");
    assert!(found_right.len() >= 3);
    assert!(found_right.iter().all(|r| r.0 && r.1), "per seed (default, bigger fit alone, neither): {found_right:?}");
    // Without it the TP8 is found on fewer than half the seeds (one of four since a block's
    // points are looked for in its bounding sphere).
    assert!(found_right.iter().filter(|r| r.2).count() * 2 < found_right.len(), "per seed (default, bigger fit alone, neither): {found_right:?}");
}

/// Re-typing starts a bigger type also from the small fit scaled about the points it
/// explains ([`RefineParams::retype_about_seen`]): a TP8 seen in part by MBES and fitted as
/// a TP4 that sits in the seen part (the tops of its legs) is re-typed to the TP8 where it
/// lies; grown about the TP4's origin alone, the TP8 moves the seen surface too far for the
/// trial's polish to bring it back.
#[test]
fn retyping_grows_a_small_fit_about_the_points_it_explains() {
    let catalog = shipped_catalog();
    let (tp4, tp8) = (catalog.get("TP4").unwrap(), catalog.get("TP8").unwrap());
    let (m4, m8) = (model_of(tp4), model_of(tp8));
    let models = [&m4, &m8];
    // Only re-typing can find the TP8: no balls around accepted blocks, no bigger-type fit.
    let only_retype = RefineParams { rehypothesise_bigger: false, rehypothesise_mbes: false, rehypothesise_unexplained: 1.0, ..RefineParams::default() };
    let mut found = Vec::new();
    for seed in 0..6u64 {
        let rotation = random_rotation(&mut ChaCha8Rng::seed_from_u64(100 + seed));
        let position = DVec3::new(0.0, 0.0, 1.0);
        // Seen from above among neighbours: only the soundings more than 0.6 m above the
        // block's centre (the tops of its upper legs).
        let (points, _) = simulate(&[Placed { block: tp8, rotation, position }], &SPARSE_MBES, 30 + seed).unwrap();
        let points: Vec<Vec3> = points.into_iter().filter(|q| q.z > position.z as f32 + 0.6).collect();
        let sensor = vec![1; points.len()];
        let survey = Survey::new(&points, &sensor).unwrap();
        let params = FitParams::default();
        let Ok(fit) = fit_segment(&points, None, &[&m4], &params, 1) else { continue };
        let blocks = vec![Fitted { id: 1, model: 0, fit }];
        let refit = refit_on(&points, &models, &params);
        let right = |p: &RefineParams| {
            let (found, _) = refine(&survey, &models, blocks.clone(), &vec![1; points.len()], &vec![true; points.len()], p, &refit);
            found.iter().any(|f| f.fit.winner().type_name == "TP8" && f.fit.winner().position.distance(position) < 0.1)
        };
        found.push((right(&only_retype), right(&RefineParams { retype_about_seen: false, ..only_retype })));
    }
    eprintln!("(both starts, the origin alone) per seed: {found:?}");
    assert!(found.len() >= 5);
    let (seen, origin) = (found.iter().filter(|r| r.0).count(), found.iter().filter(|r| r.1).count());
    assert!(seen > origin && seen * 2 > found.len(), "per seed (both starts, the origin alone): {found:?}");
}

#[test]
fn of_two_blocks_that_run_into_each_other_the_better_one_stays() {
    let catalog = shipped_catalog();
    let tp4 = catalog.get("TP4").unwrap();
    let model = PoseModel::build(tp4, &ModelParams::default()).unwrap();
    let models = [&model];
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let d = tp4.diameter;
    let (ra, rb) = (random_rotation(&mut rng), random_rotation(&mut rng));
    // Spheres touching, then the second moved to a quarter of the diameter from the first.
    let (pa, pb) = (DVec3::ZERO, DVec3::new(d, 0.0, 0.0));
    let placed = |pb: DVec3| [Placed { block: tp4, rotation: ra, position: pa }, Placed { block: tp4, rotation: rb, position: pb }];
    let depth = RefineParams::default().penetration_depth_rel;
    let as_fitted = |id: i32, r: DMat3, p: DVec3| {
        let own = [TypeFit { type_name: "TP4".into(), rotation: r, position: p, scores: Scores { fitness: 0.9, ..Scores::default() }, votes: 0 }];
        Fitted { id, model: 0, fit: SegmentFit { best: 0, fits: own.to_vec(), points: 0, times: Default::default() } }
    };
    let (a, touching) = (as_fitted(1, ra, pa), as_fitted(2, rb, pb));
    assert_eq!(mutual_penetration(&models, &a, &touching, depth), 0.0, "blocks whose bounding spheres touch cannot run into each other");
    let pb = DVec3::new(0.25 * d, 0.0, 0.0);
    let into = as_fitted(2, rb, pb);
    let share = mutual_penetration(&models, &a, &into, depth);
    assert!(share > RefineParams::default().max_penetration, "{share:.3} of the model points inside");
    // Each seen alone, less the surface that lies inside the other (hidden there, as under
    // a neighbour on a pile): no observed point tells that they overlap, only their solids.
    let placed = placed(pb);
    let mut points = Vec::new();
    for (k, one) in placed.iter().enumerate() {
        let other = &placed[1 - k];
        let (seen, _) = simulate(std::slice::from_ref(one), &UAV, 3 + k as u64).unwrap();
        points.extend(seen.into_iter().filter(|q| {
            let local = (other.rotation.transpose() * (q.as_dvec3() - other.position)).as_vec3();
            model.surface.side(local, 0.1) != Side::Inside
        }));
    }
    let sensor = vec![0; points.len()];
    let survey = Survey::new(&points, &sensor).unwrap();
    let none = |_: &[u32], _: i32, _: Option<&[usize]>| Vec::new();
    let kept = |p: &RefineParams| refine(&survey, &models, vec![a.clone(), into.clone()], &vec![0; points.len()], &vec![true; points.len()], p, &none).0.len();
    // Without the test both stay; with it, the one accepted second is dropped.
    assert_eq!(kept(&RefineParams { max_penetration: 1.0, ..RefineParams::default() }), 2);
    assert_eq!(kept(&RefineParams::default()), 1);
}

/// A TP4 seen from above on its upward leg alone fits as well turned 60° about that leg,
/// its hidden legs swung into the gaps ([`half_turns`]). Where a turned leg runs into a
/// well-seen neighbour, refinement turns the block back ([`RefineParams::untangle`]);
/// without it the wrong turn stays.
#[test]
fn a_block_seen_on_one_leg_is_turned_out_of_its_neighbour() {
    let catalog = shipped_catalog();
    let tp4 = catalog.get("TP4").unwrap();
    let model = model_of(tp4);
    let models = [&model];
    let p = RefineParams::default();
    // B stands on three legs, one up (the model's z axis); its wrong pose is the half turn
    // that keeps that leg.
    let (rb, pb) = (DMat3::IDENTITY, DVec3::new(0.0, 0.0, 1.0));
    let turn = half_turns(&model.symmetry).into_iter().find(|h| (*h * DVec3::Z).distance(DVec3::Z) < 1e-9).unwrap();
    let wrong = rb * turn;
    assert!(model.symmetry.rotation_distance_deg(rb, wrong) > 50.0);
    let as_fitted = |id: i32, r: DMat3, at: DVec3| {
        let own = [TypeFit { type_name: "TP4".into(), rotation: r, position: at, scores: Scores { fitness: 0.9, ..Scores::default() }, votes: 0 }];
        Fitted { id, model: 0, fit: SegmentFit { best: 0, fits: own.to_vec(), points: 0, times: Default::default() } }
    };
    // A, beside B along one of the wrong pose's lower legs: clear of B, but entered by the
    // wrong pose's leg (less than step 2 refuses).
    let leg = wrong * DVec3::new((8.0f64 / 9.0).sqrt(), 0.0, -1.0 / 3.0);
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut found = None;
    'search: for _ in 0..20 {
        let ra = random_rotation(&mut rng);
        for k in 0..40 {
            let pa = pb + leg * (0.8 + 0.02 * f64::from(k)) * tp4.diameter;
            let a = as_fitted(1, ra, pa);
            let (right, turned) = (mutual_penetration(&models, &a, &as_fitted(2, rb, pb), 0.0), mutual_penetration(&models, &a, &as_fitted(2, wrong, pb), p.penetration_depth_rel));
            if right == 0.0 && (0.03..0.08).contains(&turned) {
                found = Some((ra, pa));
                break 'search;
            }
        }
    }
    let (ra, pa) = found.expect("a neighbour clear of the block that its wrong pose enters");
    // MBES from above: A, less its surface around where the wrong pose's leg would enter
    // it (hidden there under other blocks, as in a pile: no sounding tells the poses
    // apart), and B only on its upward leg, more than 0.4 m above its centre.
    let (mut points, _) = simulate(&[Placed { block: tp4, rotation: ra, position: pa }], &SPARSE_MBES, 21).unwrap();
    points.retain(|q| model.surface.side((wrong.transpose() * (q.as_dvec3() - pb)).as_vec3(), 0.3) == Side::Outside);
    let (top, _) = simulate(&[Placed { block: tp4, rotation: rb, position: pb }], &SPARSE_MBES, 22).unwrap();
    points.extend(top.into_iter().filter(|q| q.z > pb.z as f32 + 0.4));
    let sensor = vec![1; points.len()];
    let survey = Survey::new(&points, &sensor).unwrap();
    let none = |_: &[u32], _: i32, _: Option<&[usize]>| Vec::new();
    let blocks = vec![as_fitted(1, ra, pa), as_fitted(2, wrong, pb)];
    let b_after = |p: &RefineParams| {
        let (found, _) = refine(&survey, &models, blocks.clone(), &vec![0; points.len()], &vec![true; points.len()], p, &none);
        let b = found.iter().find(|f| f.id == 2).expect("block B kept");
        model.symmetry.rotation_distance_deg(b.fit.winner().rotation, rb)
    };
    let (with, without) = (b_after(&p), b_after(&RefineParams { untangle: false, ..p }));
    assert!(with < 5.0, "turned back to within {with:.1}° (without: {without:.1}°)");
    assert!(without > 40.0, "the wrong turn stays without it ({without:.1}°)");
}

/// Beams: a block floating just over a seabed seen from a transducer above stands in the
/// water the soundings under it were measured through, which says it is not there; a
/// transducer between the seabed and the block says nothing about it, nor does a survey
/// without beams.
#[test]
fn beams_refute_a_block_standing_in_the_water_they_crossed() {
    let catalog = shipped_catalog();
    let model = PoseModel::build(catalog.get("TP4").unwrap(), &ModelParams::default()).unwrap();
    let points: Vec<Vec3> = (0..80).flat_map(|i| (0..80).map(move |j| Vec3::new(i as f32 * 0.05 - 2.0, j as f32 * 0.05 - 2.0, 0.0))).collect();
    let mbes = vec![1; points.len()];
    let lowest = model.points.iter().map(|q| q.z).fold(f32::INFINITY, f32::min);
    // Its lowest point 0.2 m over the seabed: nothing within tolerance, nothing inside.
    let at = DVec3::new(0.0, 0.0, (0.2 - lowest) as f64);
    let p = RefineParams::default();
    let plain = Survey::new(&points, &mbes).unwrap();
    assert_eq!(plain.explained_and_inside(&model, DMat3::IDENTITY, at, &p), (Vec::new(), 0));
    let up = vec![Vec3::new(0.0, 0.0, 5.0); points.len()];
    let (explained, inside, crossed) = Survey::new(&points, &mbes).unwrap().with_beams(&up).explained_inside_crossed(&model, DMat3::IDENTITY, at, &p);
    assert!(explained.is_empty() && inside == 0);
    assert!(crossed > 100, "{crossed} soundings seen through the block");
    assert_eq!(Survey::new(&points, &mbes).unwrap().with_beams(&up).explained_and_inside(&model, DMat3::IDENTITY, at, &p).1, crossed);
    let short = vec![Vec3::new(0.0, 0.0, 0.15); points.len()];
    assert_eq!(Survey::new(&points, &mbes).unwrap().with_beams(&short).explained_inside_crossed(&model, DMat3::IDENTITY, at, &p).2, 0);
}

/// Refinement's second segmentation: in round [`RefineParams::resegment_round`] the
/// unexplained block points are segmented afresh and each instance is fitted, even where
/// no leftover ball would be (here balls need more points than the block shows).
#[test]
fn leftovers_segmented_afresh_are_fitted_in_their_round() {
    let catalog = shipped_catalog();
    let tp4 = PoseModel::build(catalog.get("TP4").unwrap(), &ModelParams::default()).unwrap();
    let models = [&tp4];
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let placed = [Placed { block: catalog.get("TP4").unwrap(), rotation: random_rotation(&mut rng), position: DVec3::new(1.0, 2.0, 0.0) }];
    let (points, _) = simulate(&placed, &UAV, 5).unwrap();
    let sensor = vec![0; points.len()];
    let survey = Survey::new(&points, &sensor).unwrap();
    let segments = vec![-1; points.len()];
    let foreground = vec![true; points.len()];
    let params = FitParams::default();
    let refit = refit_on(&points, &models, &params);
    let no_balls = RefineParams { min_ball_points: 10 * points.len(), ..RefineParams::default() };
    // The fresh segmentation: every point it is given, one instance; the round it ran in.
    let calls = std::sync::Mutex::new(Vec::new());
    let resegment = |mask: &[bool]| -> Vec<Vec<u32>> {
        calls.lock().unwrap().push(mask.iter().filter(|&&m| m).count());
        vec![(0..mask.len() as u32).filter(|&i| mask[i as usize]).collect()]
    };
    for round in [0, 1, 2] {
        calls.lock().unwrap().clear();
        let p = RefineParams { resegment_round: Some(round), ..no_balls };
        let (found, labels) = refine_around_settled(&survey, &models, Vec::new(), &segments, &foreground, &p, &refit, Some(&resegment), &Default::default());
        assert_eq!(found.len(), 1, "round {round}");
        assert!(found[0].fit.winner().position.distance(placed[0].position) < 0.05);
        assert!(labels.iter().filter(|&&l| l == found[0].id).count() * 10 > points.len() * 9);
        // Called once, with every point unexplained.
        assert_eq!(*calls.lock().unwrap(), vec![points.len()], "round {round}");
    }
    // Without a round for it, or without a segmenter, nothing finds the block.
    calls.lock().unwrap().clear();
    let p = RefineParams { resegment_round: None, ..no_balls };
    assert!(refine_around_settled(&survey, &models, Vec::new(), &segments, &foreground, &p, &refit, Some(&resegment), &Default::default()).0.is_empty());
    assert!(calls.lock().unwrap().is_empty());
    assert!(refine(&survey, &models, Vec::new(), &segments, &foreground, &no_balls, &refit).0.is_empty());
}

/// `blocks` but the one within 5 cm of `at`, each moved 5 mm along x, and the id of the
/// one left out.
fn moved_without(blocks: &[Fitted], at: DVec3) -> (Vec<Fitted>, i32) {
    let last = blocks.iter().position(|f| f.fit.winner().position.distance(at) < 0.05).unwrap();
    let mut moved: Vec<Fitted> = blocks.to_vec();
    let left_out = moved.remove(last).id;
    for f in &mut moved {
        let w = f.fit.best;
        f.fit.fits[w].position.x += 0.005;
    }
    (moved, left_out)
}

/// Seeded runs merged: blocks both runs found stay once each (ids unique, every point
/// given to one of them); a block only one run found stays when that run gave it enough
/// points, and goes when it did not.
#[test]
fn merged_runs_keep_what_the_runs_agree_on() {
    use blockscan::pipeline::refine::{MergeRule, merge_runs};
    let (model, points, truth, positions, _) = four_in_a_row();
    let models = [&model];
    let sensor = vec![0; points.len()];
    let survey = Survey::new(&points, &sensor).unwrap();
    let foreground = vec![true; points.len()];
    let p = RefineParams::default();
    let (a, a_labels) = refined_from_first_block(&model, &points, &truth);
    assert_eq!(a.len(), 4);
    // The second run: the same blocks 5 mm off, but the last one is missing.
    let nearest = |f: &Fitted, q: DVec3| f.fit.winner().position.distance(q);
    let (b, lone_id) = moved_without(&a, positions[3]);
    let b_labels: Vec<i32> = a_labels.iter().map(|&l| if l == lone_id { -1 } else { l }).collect();
    let rule = MergeRule::majority(2);
    assert_eq!(rule.min_votes, 2);
    let lone_points = a_labels.iter().filter(|&&l| l == lone_id).count();
    assert!(lone_points >= rule.alone_min_points, "the lone block has {lone_points} points");

    // Enough points alone: all four blocks, once each.
    let (merged, labels) = merge_runs(&survey, &models, vec![(a.clone(), a_labels.clone()), (b.clone(), b_labels.clone())], &foreground, &p, &rule, &Default::default());
    assert_eq!(merged.len(), 4, "{:?}", merged.iter().map(|f| f.fit.winner().position).collect::<Vec<_>>());
    for q in &positions {
        assert!(merged.iter().any(|f| nearest(f, *q) < 0.02), "no block at {q:?}");
    }
    let ids: std::collections::HashSet<i32> = merged.iter().map(|f| f.id).collect();
    assert_eq!(ids.len(), 4);
    let given = labels.iter().filter(|l| ids.contains(l)).count();
    assert!(given as f64 > 0.95 * points.len() as f64, "{given} of {} points given to a block", points.len());

    // A lone block needs more points than it has: it goes, the three both runs found stay.
    let strict = MergeRule { alone_min_points: lone_points + 1, ..rule };
    let (merged, _) = merge_runs(&survey, &models, vec![(a, a_labels), (b, b_labels)], &foreground, &p, &strict, &Default::default());
    assert_eq!(merged.len(), 3);
    assert!(merged.iter().all(|f| nearest(f, positions[3]) > 0.5));
}

/// A later seeded run that takes over the first run's well-seen blocks: they stay as they
/// were (not polished or re-fitted again), and the work goes to the rest, where the
/// block the first run missed is found from the leftovers. Merged, the settled blocks
/// are there once each.
#[test]
fn settled_blocks_are_kept_and_the_rest_is_refined() {
    use blockscan::pipeline::refine::{MergeRule, merge_runs};
    let (model, points, truth, positions, _) = four_in_a_row();
    let models = [&model];
    let sensor = vec![0; points.len()];
    let survey = Survey::new(&points, &sensor).unwrap();
    let foreground = vec![true; points.len()];
    let p = RefineParams::default();
    let (first, first_labels) = refined_from_first_block(&model, &points, &truth);
    assert_eq!(first.len(), 4);
    let nearest = |f: &Fitted, q: DVec3| f.fit.winner().position.distance(q);
    // Three settled, each 5 mm off (polishing would move them back); the fourth missing.
    let (settled, _) = moved_without(&first, positions[3]);
    let settled_ids: std::collections::HashSet<i32> = settled.iter().map(|f| f.id).collect();
    let params = FitParams::default();
    let refit = refit_on(&points, &models, &params);
    let segments = vec![-1; points.len()];
    let (found, labels) = refine_around_settled(&survey, &models, settled.clone(), &segments, &foreground, &p, &refit, None, &settled_ids);
    assert_eq!(found.len(), 4, "{:?}", found.iter().map(|f| f.fit.winner().position).collect::<Vec<_>>());
    for s in &settled {
        let kept = found.iter().find(|f| f.id == s.id).expect("a settled block was dropped");
        assert_eq!(kept.fit.winner().position, s.fit.winner().position);
    }
    let new = found.iter().find(|f| !settled_ids.contains(&f.id)).unwrap();
    assert!(nearest(new, positions[3]) < 0.02, "the missed block found {:.3} m away", nearest(new, positions[3]));
    assert!(labels.iter().filter(|&&l| l == new.id).count() > 100);

    // Merged with the first run: four blocks, the settled ones not twice.
    let rule = MergeRule::majority(2);
    let (merged, _) = merge_runs(&survey, &models, vec![(first, first_labels), (found, labels)], &foreground, &p, &rule, &settled_ids);
    assert_eq!(merged.len(), 4);
    for q in &positions {
        assert!(merged.iter().any(|f| nearest(f, *q) < 0.02), "no block at {q:?}");
    }
}
