//! Detection tile by tile: the survey cut in plan into overlapping square tiles, each
//! detected on its own ([`super::detect`] on the tile's points) and the tiles' blocks
//! joined by the rules that join segmentation tiles ([`crate::segment::infer`]): a tile
//! keeps the blocks whose centre lies in its core (the tile less half the overlap on each
//! inner side, grown by [`OWN_SLACK_DIAMETERS`] so that a block on a core's edge is kept
//! by both tiles rather than by neither), and of blocks two tiles kept, the one with more
//! points stays ([`merge_tiles`]). Each tile is deterministic on its own, so the plan does
//! not depend on which tiles run together, in which order, in how many processes
//! ([`TileResult`]s from `detect --tiles-of N --tile K` shares join the same way) or after
//! a resume from a journal ([`super::journal`]).
//!
//! A survey that fits in one tile is detected whole, exactly as [`super::detect`] does.

use super::{DetectOptions, Detection, detect};
use crate::catalog::Catalog;
use crate::cloud::{Cloud, FieldValues, Scene};
use crate::plan::{Block, Plan};
use crate::segment::tiles::{Tile, tiles};
use anyhow::{Result, bail};
use glam::{DVec3, Vec3};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// Default side of a tile, in diameters of the largest candidate type (56.8 m for TP8).
/// The overlap is detected twice: at 14 diameters it cost 17–23 % more CPU on a 1 M-point
/// strip (5 tiles), at 20 about 11 % (3 tiles), for the same plan within seed noise and
/// about twice the working data per tile (issue 44, `docs/experiments.md`).
pub const TILE_SIDE_DIAMETERS: f32 = 20.0;
/// Default overlap of neighbouring tiles, in diameters of the largest candidate type:
/// half of it on each side of a core is the context a core block sees (its own points
/// within half a diameter, the balls and bigger-type fits around it, its neighbours).
pub const TILE_OVERLAP_DIAMETERS: f32 = 3.0;
/// A tile also keeps blocks whose centre lies this many diameters (of the block's type)
/// outside its core.
pub const OWN_SLACK_DIAMETERS: f64 = 0.25;
/// Blocks of two tiles whose centres lie closer than this many diameters (of the smaller
/// type) are one block.
pub const DUPLICATE_DIAMETERS: f64 = 0.3;

/// How a survey is cut into tiles.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Tiling {
    /// Side of a tile in plan, overlap included (m); a survey no larger is one tile.
    pub size_m: f32,
    /// Overlap of neighbouring tiles (m).
    pub overlap_m: f32,
}

impl Tiling {
    /// The default tiling for blocks of at most `diameter` (m): [`TILE_SIDE_DIAMETERS`] and
    /// [`TILE_OVERLAP_DIAMETERS`].
    pub fn for_diameter(diameter: f64) -> Tiling {
        let d = diameter.max(0.1) as f32;
        Tiling { size_m: TILE_SIDE_DIAMETERS * d, overlap_m: TILE_OVERLAP_DIAMETERS * d }
    }

    /// [`Tiling::for_diameter`] of the largest of `types` in the catalog (every type when `None`).
    pub fn for_types(catalog: &Catalog, types: Option<&[String]>) -> Tiling {
        let d = catalog.blocks.iter().filter(|b| types.is_none_or(|t| t.contains(&b.name))).map(|b| b.diameter).fold(0.0, f64::max);
        Tiling::for_diameter(d)
    }

    /// The tiles of a survey's points (scene-local), in a fixed order: one tile holding
    /// every point when the survey's plan extent fits in one.
    pub fn tiles(&self, points: &[Vec3]) -> Vec<Tile> {
        let (mut lo, mut hi) = (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN));
        for p in points {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
        let fits = hi.x - lo.x <= self.size_m && hi.y - lo.y <= self.size_m;
        // A size no larger than the overlap (or NaN) leaves no core: one tile.
        let no_core = self.size_m.partial_cmp(&self.overlap_m) != Some(std::cmp::Ordering::Greater);
        if points.is_empty() || no_core || fits {
            if points.is_empty() {
                return Vec::new();
            }
            return vec![Tile { lo: [lo.x, lo.y], hi: [hi.x, hi.y], points: (0..points.len() as u32).collect(), at_edge: [true; 4] }];
        }
        tiles(points, self.size_m, self.overlap_m)
    }
}

/// Which tiles of a survey to run.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum TileChoice {
    /// Every tile.
    All,
    /// Share `share` (0-based) of `shares`: the tiles whose index modulo `shares` is `share`.
    Share {
        /// How many shares the tiles are dealt into.
        shares: usize,
        /// This share (0-based).
        share: usize,
    },
}

impl TileChoice {
    /// Whether tile `t` is in the choice.
    pub fn contains(&self, t: usize) -> bool {
        match *self {
            TileChoice::All => true,
            TileChoice::Share { shares, share } => t % shares.max(1) == share,
        }
    }
}

/// What one tile gave: the blocks it owns, in the survey frame, with the tile's own ids.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TileResult {
    /// Tile index (the order of [`Tiling::tiles`]).
    pub tile: usize,
    /// Blocks whose centre lies in the tile's core (grown by [`OWN_SLACK_DIAMETERS`]), ids as
    /// the tile's detection numbered them.
    pub blocks: Vec<Block>,
    /// Every block the tile found (owned or not): (tile id, centre in the survey frame),
    /// so that the tile's point labels can be carried to the joined plan.
    #[serde(default)]
    pub found: Vec<(u32, [f64; 3])>,
    /// Points in the tile, overlap included.
    pub points: usize,
    /// Segments the tile's segmentation found.
    pub segments: usize,
    /// Segments that gave no block, and why (owned or not).
    #[serde(default)]
    pub skipped: Vec<String>,
    /// Wall-clock time of the tile (s).
    #[serde(default)]
    pub seconds: f64,
}

/// The points of `scene` at the (ascending) global indices `idx`, clouds and fields kept.
pub fn sub_scene(scene: &Scene, idx: &[u32]) -> Scene {
    let mut out = Scene { origin: scene.origin, clouds: Vec::with_capacity(scene.clouds.len()) };
    let mut start = 0usize;
    let mut k = 0usize;
    for c in &scene.clouds {
        let end = start + c.len();
        let mut local: Vec<usize> = Vec::new();
        while k < idx.len() && (idx[k] as usize) < end {
            if idx[k] as usize >= start {
                local.push(idx[k] as usize - start);
            }
            k += 1;
        }
        let pick = |v: &[Vec3]| local.iter().map(|&i| v[i]).collect::<Vec<_>>();
        let mut cloud = Cloud { points: pick(&c.points), normals: c.normals.as_deref().map(pick), colors: c.colors.as_ref().map(|v| local.iter().map(|&i| v[i]).collect()), fields: Vec::with_capacity(c.fields.len()), ..Cloud::new(c.sensor) };
        cloud.path = c.path.clone();
        cloud.format = c.format;
        for f in &c.fields {
            let values = match &f.values {
                FieldValues::Int(v) => FieldValues::Int(local.iter().map(|&i| v.get(i).copied().unwrap_or(0)).collect()),
                FieldValues::Float(v) => FieldValues::Float(local.iter().map(|&i| v.get(i).copied().unwrap_or(0.0)).collect()),
                FieldValues::Double(v) => FieldValues::Double(local.iter().map(|&i| v.get(i).copied().unwrap_or(0.0)).collect()),
            };
            cloud.fields.push(crate::cloud::Field { name: f.name.clone(), values });
        }
        cloud.recompute_bounds(scene.origin);
        out.clouds.push(cloud);
        start = end;
    }
    out
}

/// Every point of a scene, clouds in order (scene-local).
pub fn scene_points(scene: &Scene) -> Vec<Vec3> {
    scene.clouds.iter().flat_map(|c| c.points.iter().copied()).collect()
}

/// The diameter of a block's type (0 when the catalog lacks it).
fn diameter(catalog: &Catalog, b: &Block) -> f64 {
    catalog.get(&b.type_name).map_or(0.0, |t| t.diameter)
}

/// Whether a block's centre (survey frame) lies in the tile's core, grown by
/// [`OWN_SLACK_DIAMETERS`] of its type's diameter.
fn owns(tile: &Tile, tiling: &Tiling, origin: DVec3, b: &Block, d: f64) -> bool {
    let c = (b.position_vec() - origin).as_vec3();
    tile.core_contains(c, (0.5 * tiling.overlap_m - (OWN_SLACK_DIAMETERS * d) as f32).max(0.0))
}

/// One tile detected: the blocks it owns and its detection (for the labels).
#[allow(clippy::too_many_arguments)]
pub fn detect_tile(scene: &Scene, tile: &Tile, t: usize, tiling: &Tiling, catalog: &Catalog, catalog_ref: &str, options: &DetectOptions, cancel: &AtomicBool) -> Result<(TileResult, Detection)> {
    let started = Instant::now();
    let whole = tile.at_edge == [true; 4];
    let owned_scene;
    let part = if whole {
        scene
    } else {
        owned_scene = sub_scene(scene, &tile.points);
        &owned_scene
    };
    let d = detect(part, catalog, catalog_ref, options, &|_, _| {}, cancel)?;
    let blocks: Vec<Block> = d.plan.blocks.iter().filter(|b| whole || owns(tile, tiling, scene.origin, b, diameter(catalog, b))).cloned().collect();
    let found = d.plan.blocks.iter().map(|b| (b.id, b.position)).collect();
    let r = TileResult { tile: t, blocks, found, points: tile.points.len(), segments: d.segments, skipped: d.skipped.clone(), seconds: started.elapsed().as_secs_f64() };
    Ok((r, d))
}

/// Centres on a plan grid, for finding blocks near a point.
struct CentreGrid {
    cell: f64,
    cells: HashMap<(i64, i64), Vec<usize>>,
}

impl CentreGrid {
    fn new(cell: f64) -> CentreGrid {
        CentreGrid { cell: cell.max(1e-3), cells: HashMap::new() }
    }
    fn key(&self, p: DVec3) -> (i64, i64) {
        ((p.x / self.cell).floor() as i64, (p.y / self.cell).floor() as i64)
    }
    fn insert(&mut self, p: DVec3, k: usize) {
        let key = self.key(p);
        self.cells.entry(key).or_default().push(k);
    }
    /// Entries in the cells around `p` (within one cell).
    fn near(&self, p: DVec3) -> impl Iterator<Item = usize> + '_ {
        let (x, y) = self.key(p);
        (-1..=1).flat_map(move |dx| (-1..=1).map(move |dy| (x + dx, y + dy))).flat_map(|c| self.cells.get(&c).into_iter().flatten().copied())
    }
}

/// The tiles' blocks joined into one plan (see the module notes): every tile's owned
/// blocks, most points first (ties: tile, then id), each dropped when a block already kept
/// has its centre within [`DUPLICATE_DIAMETERS`] of the smaller diameter; then numbered
/// 1, 2, … by tile and the tile's id. Also returns, per tile, the plan id each of the
/// tile's found blocks became (the kept block at its place; absent where none is).
pub fn merge_tiles(results: &[TileResult], catalog: &Catalog, origin: DVec3, catalog_ref: &str) -> (Plan, Vec<HashMap<u32, u32>>) {
    let max_d = catalog.blocks.iter().map(|b| b.diameter).fold(0.0, f64::max);
    let mut order: Vec<(usize, usize)> = results.iter().enumerate().flat_map(|(r, t)| (0..t.blocks.len()).map(move |k| (r, k))).collect();
    let block = |&(r, k): &(usize, usize)| &results[r].blocks[k];
    order.sort_by(|a, b| block(b).points.cmp(&block(a).points).then(results[a.0].tile.cmp(&results[b.0].tile)).then(block(a).id.cmp(&block(b).id)));
    let mut grid = CentreGrid::new(max_d);
    let mut kept: Vec<(usize, usize)> = Vec::new();
    // The kept block of another tile than `r` (any tile: `None`) whose centre is within
    // the duplicate distance of `p` (a block of diameter `d`).
    let near = |grid: &CentreGrid, kept: &[(usize, usize)], p: DVec3, d: f64, r: Option<usize>| -> Option<usize> {
        grid.near(p).find(|&j| {
            let other = block(&kept[j]);
            Some(kept[j].0) != r && other.position_vec().distance(p) < DUPLICATE_DIAMETERS * d.min(diameter(catalog, other))
        })
    };
    for rk in order {
        let b = block(&rk);
        let p = b.position_vec();
        if near(&grid, &kept, p, diameter(catalog, b), Some(rk.0)).is_some() {
            continue;
        }
        grid.insert(p, kept.len());
        kept.push(rk);
    }
    // Numbered by tile, then the tile's id.
    let mut numbered: Vec<usize> = (0..kept.len()).collect();
    numbered.sort_by_key(|&j| (results[kept[j].0].tile, block(&kept[j]).id));
    let mut plan = Plan::new(origin, catalog_ref);
    let mut plan_id = vec![0u32; kept.len()];
    for (n, &j) in numbered.iter().enumerate() {
        let mut b = block(&kept[j]).clone();
        b.id = n as u32 + 1;
        plan_id[j] = b.id;
        plan.blocks.push(b);
    }
    let kept_at: HashMap<(usize, u32), usize> = kept.iter().enumerate().map(|(j, &(r, k))| ((r, results[r].blocks[k].id), j)).collect();
    // Each tile's found blocks → the plan block they became, or the one at their place.
    let ids = results
        .iter()
        .enumerate()
        .map(|(r, t)| {
            t.found
                .iter()
                .filter_map(|&(id, c)| {
                    if let Some(&j) = kept_at.get(&(r, id)) {
                        return Some((id, plan_id[j]));
                    }
                    let d = t.blocks.iter().find(|b| b.id == id).map_or(max_d, |b| diameter(catalog, b));
                    near(&grid, &kept, DVec3::from_array(c), d, None).map(|j| (id, plan_id[j]))
                })
                .collect()
        })
        .collect();
    (plan, ids)
}

/// What a tiled detection reports as tiles finish.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TileProgress {
    /// Tiles of this run finished (resumed ones included).
    pub done: usize,
    /// Tiles of this run.
    pub total: usize,
    /// Blocks owned by the finished tiles.
    pub blocks: usize,
    /// Wall-clock time since the run started.
    pub elapsed: Duration,
    /// Estimated time left: the mean time per tile finished here × the tiles left ÷ the tiles run at once.
    pub left: Option<Duration>,
}

/// A tiled detection's result.
pub struct TiledDetection {
    /// The joined plan of the tiles run (all of them, or a share).
    pub plan: Plan,
    /// Every tile's result, in tile order (the tiles run, resumed ones included).
    pub results: Vec<TileResult>,
    /// Plan block id of every input point (clouds in order; −1 none), when asked for and
    /// every tile ran here (none came from a journal).
    pub labels: Option<Vec<i32>>,
    /// Tiles of the whole survey.
    pub tiles: usize,
    /// The sum of the tiles' detections' times per stage (tiles run at once overlap).
    pub times: super::DetectTimes,
    /// Time per step of refinement, summed over the tiles.
    pub refine_steps: Vec<super::refine::StepTime>,
    /// The type screening of the first tile that screened, when one did.
    pub screen: Option<super::screen::TypeScreen>,
}

/// Options of [`detect_tiled`] besides [`DetectOptions`].
pub struct TiledRun<'a> {
    /// How the survey is cut.
    pub tiling: Tiling,
    /// Which tiles run.
    pub choice: TileChoice,
    /// Tiles already finished (from a journal): they are not run again.
    pub finished: Vec<TileResult>,
    /// Called with every tile finished here, before the next starts (a journal writes it).
    pub on_tile: &'a (dyn Fn(&TileResult) -> Result<()> + Sync),
    /// Called after every tile.
    pub progress: &'a (dyn Fn(TileProgress) + Sync),
    /// Keep per-point labels (memory: one i32 per survey point).
    pub labels: bool,
    /// Tiles detected at once (each uses every core for its parallel steps); 0: as many as
    /// rayon has threads.
    pub parallel_tiles: usize,
}

/// Detects the tiles `run.choice` picks (see the module notes), `run.parallel_tiles` at
/// once, and joins them. Stops with an error at the next tile when `cancel` is set; the
/// tiles finished by then have gone to `run.on_tile`.
pub fn detect_tiled(scene: &Scene, catalog: &Catalog, catalog_ref: &str, options: &DetectOptions, run: TiledRun, cancel: &AtomicBool) -> Result<TiledDetection> {
    // The tiles' point lists stay; the points themselves are the scene's.
    let tiles = run.tiling.tiles(&scene_points(scene));
    if tiles.is_empty() {
        bail!("the scene has no points");
    }
    let todo: Vec<usize> = (0..tiles.len()).filter(|&t| run.choice.contains(t) && !run.finished.iter().any(|r| r.tile == t)).collect();
    let wanted = (0..tiles.len()).filter(|&t| run.choice.contains(t)).count();
    let started = Instant::now();
    let results: Mutex<Vec<TileResult>> = Mutex::new(run.finished.iter().filter(|r| run.choice.contains(r.tile)).cloned().collect());
    let resumed = results.lock().map(|r| r.len()).unwrap_or(0);
    let detections: Mutex<Vec<(usize, Detection)>> = Mutex::new(Vec::new());
    let next = AtomicUsize::new(0);
    let finished_here = AtomicUsize::new(0);
    let failure: Mutex<Option<anyhow::Error>> = Mutex::new(None);
    let workers = if run.parallel_tiles == 0 { rayon::current_num_threads() } else { run.parallel_tiles }.clamp(1, todo.len().max(1));
    let stop = AtomicBool::new(false);
    std::thread::scope(|s| {
        for _ in 0..workers {
            s.spawn(|| {
                loop {
                    if cancel.load(Ordering::Relaxed) || stop.load(Ordering::Relaxed) {
                        return;
                    }
                    let k = next.fetch_add(1, Ordering::Relaxed);
                    let Some(&t) = todo.get(k) else { return };
                    let outcome = detect_tile(scene, &tiles[t], t, &run.tiling, catalog, catalog_ref, options, cancel).and_then(|(r, d)| {
                        (run.on_tile)(&r)?;
                        Ok((r, d))
                    });
                    match outcome {
                        Ok((r, d)) => {
                            let here = finished_here.fetch_add(1, Ordering::Relaxed) + 1;
                            let (done, blocks) = match results.lock() {
                                Ok(mut all) => {
                                    all.push(r);
                                    (all.len(), all.iter().map(|x| x.blocks.len()).sum())
                                }
                                Err(_) => (0, 0),
                            };
                            if let Ok(mut ds) = detections.lock() {
                                ds.push((t, keep_for_labels(d, run.labels)));
                            }
                            let elapsed = started.elapsed();
                            let remaining = wanted.saturating_sub(done);
                            let left = (here > 0).then(|| elapsed.mul_f64(remaining as f64 / here as f64));
                            (run.progress)(TileProgress { done, total: wanted, blocks, elapsed, left });
                        }
                        Err(e) => {
                            stop.store(true, Ordering::Relaxed);
                            if let Ok(mut f) = failure.lock() {
                                f.get_or_insert(e);
                            }
                            return;
                        }
                    }
                }
            });
        }
    });
    if let Some(e) = failure.into_inner().ok().flatten() {
        return Err(e);
    }
    if cancel.load(Ordering::Relaxed) {
        bail!("cancelled");
    }
    let mut results = results.into_inner().unwrap_or_default();
    results.sort_by_key(|r| r.tile);
    let mut detections = detections.into_inner().unwrap_or_default();
    detections.sort_by_key(|d| d.0);
    let (plan, ids) = merge_tiles(&results, catalog, scene.origin, catalog_ref);
    let mut times = super::DetectTimes::default();
    let steps = super::refine::StepTimes::new();
    for (_, d) in &detections {
        let t = &d.times;
        times.segment += t.segment;
        times.models += t.models;
        times.pose += t.pose;
        times.refine += t.refine;
        times.plan += t.plan;
        times.cpu.segment += t.cpu.segment;
        times.cpu.models += t.cpu.models;
        times.cpu.pose += t.cpu.pose;
        times.cpu.refine += t.cpu.refine;
        times.cpu.plan += t.cpu.plan;
        steps.add(&d.refine_steps);
    }
    let screen = detections.iter().find_map(|(_, d)| d.screen.clone());
    let labels = (run.labels && resumed == 0).then(|| {
        let points = scene_points(scene);
        let mut labels = vec![-1i32; points.len()];
        for (t, d) in &detections {
            let Some(k) = results.iter().position(|r| r.tile == *t) else { continue };
            let tile = &tiles[*t];
            let whole = tile.at_edge == [true; 4];
            for (j, &gi) in tile.points.iter().enumerate() {
                let local = d.labels.get(j).copied().unwrap_or(-1);
                if local < 0 || !(whole || tile.core_contains(points[gi as usize], 0.5 * run.tiling.overlap_m)) {
                    continue;
                }
                if let Some(&id) = ids[k].get(&(local as u32)) {
                    labels[gi as usize] = id as i32;
                }
            }
        }
        labels
    });
    Ok(TiledDetection { plan, results, labels, tiles: tiles.len(), times, refine_steps: steps.snapshot(), screen })
}

/// A tile's detection with its labels dropped unless they are wanted (memory).
fn keep_for_labels(mut d: Detection, labels: bool) -> Detection {
    if !labels {
        d.labels = Vec::new();
    }
    d.plan.blocks.clear();
    d
}

#[cfg(test)]
mod tests {
    use super::*;

    fn block(id: u32, x: f64, points: u64) -> Block {
        let mut b = Block::new(id, "TP4", DVec3::new(x, 0.0, 0.0), glam::DMat3::IDENTITY);
        b.points = points;
        b
    }

    fn result(tile: usize, blocks: Vec<Block>) -> TileResult {
        let found = blocks.iter().map(|b| (b.id, b.position)).collect();
        TileResult { tile, blocks, found, points: 0, segments: 0, skipped: Vec::new(), seconds: 0.0 }
    }

    #[test]
    fn a_block_two_tiles_keep_is_kept_once_with_the_more_points() {
        let catalog = crate::shipped::load_catalog(None).expect("built-in catalog");
        let d = catalog.get("TP4").expect("TP4").diameter;
        // Tile 0 and 1 both keep the block at x = 10 (0.1 D apart); tile 1's has more points.
        let a = result(0, vec![block(1, 0.0, 500), block(2, 10.0, 300)]);
        let b = result(1, vec![block(1, 10.0 + 0.1 * d, 400), block(2, 20.0, 500)]);
        let (plan, ids) = merge_tiles(&[a.clone(), b.clone()], &catalog, DVec3::ZERO, "built-in");
        let xs: Vec<f64> = plan.blocks.iter().map(|b| b.position[0]).collect();
        assert_eq!(xs, vec![0.0, 10.0 + 0.1 * d, 20.0]);
        assert_eq!(plan.blocks.iter().map(|b| b.id).collect::<Vec<_>>(), vec![1, 2, 3]);
        // Tile 0's copy carries its points' labels to the block kept.
        assert_eq!(ids[0].get(&2), Some(&2));
        assert_eq!(ids[1].get(&2), Some(&3));
        // Blocks of one tile are never joined, however close (the tile's own detection
        // judged them), and the order of the results does not matter.
        let c = result(0, vec![block(1, 0.0, 500), block(2, 0.05 * d, 300)]);
        assert_eq!(merge_tiles(&[c], &catalog, DVec3::ZERO, "built-in").0.blocks.len(), 2);
        assert_eq!(merge_tiles(&[b, a], &catalog, DVec3::ZERO, "built-in").0.blocks.len(), 3);
    }

    #[test]
    fn shares_deal_every_tile_once_and_a_small_survey_is_one_tile() {
        let shares: Vec<TileChoice> = (0..3).map(|k| TileChoice::Share { shares: 3, share: k }).collect();
        for t in 0..10 {
            assert_eq!(shares.iter().filter(|s| s.contains(t)).count(), 1);
        }
        let points: Vec<Vec3> = (0..100).map(|i| Vec3::new(i as f32 * 0.3, (i % 7) as f32, 0.0)).collect();
        let tiling = Tiling { size_m: 40.0, overlap_m: 5.0 };
        let one = tiling.tiles(&points);
        assert_eq!(one.len(), 1);
        assert_eq!(one[0].points.len(), 100);
        assert_eq!(one[0].at_edge, [true; 4]);
        let many = Tiling { size_m: 12.0, overlap_m: 4.0 }.tiles(&points);
        assert!(many.len() >= 3, "{} tiles", many.len());
        // Every point lies in exactly one tile's core.
        for p in &points {
            assert_eq!(many.iter().filter(|t| t.core_contains(*p, 2.0)).count(), 1, "{p:?}");
        }
    }
}
