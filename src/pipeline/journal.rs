//! The record of finished tiles ([`super::tiles`]): a journal beside the output that a
//! stopped run resumes from, and the share plans of `detect --tiles-of N --tile K` that
//! `blockscan merge` joins.
//!
//! Both carry a fingerprint of what the tiles were detected from (the survey's points,
//! the options, the tiling and the catalog), so that tiles of different surveys or runs
//! are never joined. A journal is JSON lines: a header, then one [`TileResult`] per
//! finished tile, each line written and synced before the next tile is recorded; a line
//! cut short by a kill is ignored on resume. A share is a `blockscan-plan/1` plan of its
//! tiles (readable by every plan reader) with a `tiles` key holding its tile results.

use super::DetectOptions;
use super::tiles::{TileResult, Tiling, merge_tiles};
use crate::catalog::Catalog;
use crate::cloud::Scene;
use crate::plan::{PLAN_FORMAT, Plan};
use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// Format tag of a journal's header line.
pub const JOURNAL_FORMAT: &str = "blockscan-tile-journal/1";
/// Format tag of a share plan's `tiles` key.
pub const SHARE_FORMAT: &str = "blockscan-tiles/1";

/// What a set of tile results was detected from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TileHeader {
    /// [`JOURNAL_FORMAT`] or [`SHARE_FORMAT`].
    pub format: String,
    /// blake3 (hex) of the survey's points and sensors, the detection options, the tiling
    /// and the catalog's types and meshes.
    pub fingerprint: String,
    /// Tiles of the whole survey.
    pub tiles: usize,
    /// The tiling.
    pub tiling: Tiling,
    /// Survey points.
    pub points: usize,
}

/// The fingerprint of a tiled detection (see [`TileHeader::fingerprint`]). The PPF model
/// cache folder does not count (machines of a cluster keep their own).
pub fn fingerprint(scene: &Scene, options: &DetectOptions, tiling: &Tiling, catalog: &Catalog) -> String {
    let mut h = blake3::Hasher::new();
    for v in scene.origin.to_array() {
        h.update(&v.to_le_bytes());
    }
    for c in &scene.clouds {
        h.update(&(c.points.len() as u64).to_le_bytes());
        for p in &c.points {
            for v in p.to_array() {
                h.update(&v.to_le_bytes());
            }
        }
        h.update(&c.sensor.code().to_le_bytes());
        if let Some(f) = c.field("sensor") {
            for i in 0..f.values.len() {
                h.update(&f.values.get_f64(i).unwrap_or(-1.0).to_le_bytes());
            }
        }
    }
    let o = options;
    let text = format!(
        "{:?}|{:?}|{}|{}|{}|{:?}|{:?}|{}|{:?}",
        o.segmentation, o.types, o.screen_types, o.seed, o.min_points, o.refine, o.clustering, o.runs, tiling
    );
    h.update(text.as_bytes());
    for b in &catalog.blocks {
        h.update(b.name.as_bytes());
        h.update(&b.mesh_hash);
    }
    h.finalize().to_hex().to_string()
}

/// The journal of a run writing `out`: `out` with `.tiles.jsonl` appended.
pub fn journal_path(out: &Path) -> PathBuf {
    let mut name = out.file_name().map(|n| n.to_os_string()).unwrap_or_default();
    name.push(".tiles.jsonl");
    out.with_file_name(name)
}

/// An open journal: finished tiles are appended as they come.
pub struct Journal {
    path: PathBuf,
    file: Mutex<std::fs::File>,
}

impl Journal {
    /// Starts a journal at `path` afresh (an older one there is replaced).
    pub fn create(path: &Path, header: &TileHeader) -> Result<Journal> {
        let mut file = std::fs::File::create(path).with_context(|| format!("{}: cannot create the tile journal", path.display()))?;
        let line = serde_json::to_string(header).with_context(|| format!("{}: header", path.display()))?;
        writeln!(file, "{line}").and_then(|_| file.sync_data()).with_context(|| format!("{}: writing", path.display()))?;
        Ok(Journal { path: path.to_path_buf(), file: Mutex::new(file) })
    }

    /// Opens the journal at `path` to go on with it: its finished tiles, when its header
    /// matches `header`; a journal of another survey or other options is an error, and a
    /// missing one starts afresh.
    pub fn resume(path: &Path, header: &TileHeader) -> Result<(Journal, Vec<TileResult>)> {
        let text = match std::fs::read_to_string(path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok((Journal::create(path, header)?, Vec::new())),
            Err(e) => return Err(e).with_context(|| format!("{}: cannot read the tile journal", path.display())),
        };
        let mut lines = text.lines();
        let first = lines.next().unwrap_or_default();
        let found: TileHeader = serde_json::from_str(first).with_context(|| format!("{}: line 1: not a tile journal header", path.display()))?;
        if found.format != JOURNAL_FORMAT {
            bail!("{}: line 1: expected format {JOURNAL_FORMAT:?}, found {:?}", path.display(), found.format);
        }
        if found.fingerprint != header.fingerprint {
            bail!("{}: the journal is of another survey, other options or another tiling (fingerprint {} here, {} in the journal); run without --resume to start afresh", path.display(), &header.fingerprint[..16.min(header.fingerprint.len())], &found.fingerprint[..16.min(found.fingerprint.len())]);
        }
        let mut done: Vec<TileResult> = Vec::new();
        let mut good = first.len() + 1;
        for line in lines {
            // A line cut short by a kill ends the journal; it is rewritten without it.
            let Ok(r) = serde_json::from_str::<TileResult>(line) else { break };
            good += line.len() + 1;
            if r.tile < header.tiles && !done.iter().any(|d| d.tile == r.tile) {
                done.push(r);
            }
        }
        let file = std::fs::OpenOptions::new().write(true).open(path).with_context(|| format!("{}: cannot open the tile journal", path.display()))?;
        file.set_len(good.min(text.len()) as u64).with_context(|| format!("{}: cannot cut the unfinished line", path.display()))?;
        let mut file = file;
        use std::io::Seek;
        file.seek(std::io::SeekFrom::End(0)).with_context(|| format!("{}: seek", path.display()))?;
        Ok((Journal { path: path.to_path_buf(), file: Mutex::new(file) }, done))
    }

    /// Appends a finished tile and syncs it to disk.
    pub fn record(&self, r: &TileResult) -> Result<()> {
        let line = serde_json::to_string(r).with_context(|| format!("{}: tile {}", self.path.display(), r.tile))?;
        let mut f = self.file.lock().map_err(|_| anyhow::anyhow!("{}: journal lock poisoned", self.path.display()))?;
        writeln!(f, "{line}").and_then(|_| f.sync_data()).with_context(|| format!("{}: writing tile {}", self.path.display(), r.tile))
    }

    /// Where the journal is.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// A share plan: `plan` (its tiles joined) with a `tiles` key holding `header` and the
/// tile results. Written atomically.
pub fn write_share(path: &Path, plan: &Plan, header: &TileHeader, results: &[TileResult]) -> Result<()> {
    let mut value = serde_json::to_value(plan).with_context(|| format!("{}: plan", path.display()))?;
    let header = TileHeader { format: SHARE_FORMAT.into(), ..header.clone() };
    let tiles = serde_json::json!({ "header": header, "results": results });
    if let Some(map) = value.as_object_mut() {
        map.insert("tiles".into(), tiles);
    }
    let mut text = serde_json::to_string_pretty(&value).with_context(|| format!("{}: plan", path.display()))?;
    text.push('\n');
    crate::fs::write_bytes_atomic(path, text.as_bytes()).with_context(|| format!("{}: cannot write", path.display()))
}

#[derive(Deserialize)]
struct ShareTiles {
    header: TileHeader,
    results: Vec<TileResult>,
}

#[derive(Deserialize)]
struct ShareFile {
    format: String,
    origin: [f64; 3],
    #[serde(default)]
    catalog: String,
    tiles: Option<ShareTiles>,
}

/// A share plan's header, tile results, origin and catalog reference.
pub fn read_share(path: &Path) -> Result<(TileHeader, Vec<TileResult>, [f64; 3], String)> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}: cannot read", path.display()))?;
    let f: ShareFile = serde_json::from_str(&text).map_err(|e| anyhow::anyhow!("{}: line {}, column {}: {e}", path.display(), e.line(), e.column()))?;
    if f.format != PLAN_FORMAT {
        bail!("{}: expected format {PLAN_FORMAT:?}, found {:?}", path.display(), f.format);
    }
    let Some(tiles) = f.tiles else { bail!("{}: a plan without tiles (write shares with `detect --tiles-of N --tile K`)", path.display()) };
    if tiles.header.format != SHARE_FORMAT {
        bail!("{}: tiles: expected format {SHARE_FORMAT:?}, found {:?}", path.display(), tiles.header.format);
    }
    Ok((tiles.header, tiles.results, f.origin, f.catalog))
}

/// The shares at `paths` joined into one plan by the rules of [`merge_tiles`]: they must
/// be of one survey and run (the same fingerprint) and together hold every tile; a tile
/// in two shares must be the same in both.
pub fn merge_shares(paths: &[PathBuf], catalog: &Catalog) -> Result<Plan> {
    let mut header: Option<(TileHeader, PathBuf)> = None;
    let mut results: Vec<TileResult> = Vec::new();
    let mut origin = [0.0; 3];
    let mut catalog_ref = String::new();
    for path in paths {
        let (h, rs, o, c) = read_share(path)?;
        match &header {
            None => {
                header = Some((h, path.clone()));
                origin = o;
                catalog_ref = c;
            }
            Some((first, first_path)) if first.fingerprint != h.fingerprint => {
                bail!("{}: tiles of another survey or other options than {} (fingerprint {} against {})", path.display(), first_path.display(), &h.fingerprint[..16.min(h.fingerprint.len())], &first.fingerprint[..16.min(first.fingerprint.len())])
            }
            Some(_) => {}
        }
        for r in rs {
            match results.iter().find(|x| x.tile == r.tile) {
                Some(x) if x.blocks != r.blocks => bail!("{}: tile {} differs from the same tile in an earlier share", path.display(), r.tile),
                Some(_) => {}
                None => results.push(r),
            }
        }
    }
    let Some((header, _)) = header else { bail!("no shares to merge") };
    let missing: Vec<String> = (0..header.tiles).filter(|t| !results.iter().any(|r| r.tile == *t)).map(|t| t.to_string()).collect();
    if !missing.is_empty() {
        bail!("{} of {} tiles are in none of the shares: {} (run the shares that hold them)", missing.len(), header.tiles, missing.join(", "));
    }
    results.sort_by_key(|r| r.tile);
    Ok(merge_tiles(&results, catalog, glam::DVec3::from_array(origin), &catalog_ref).0)
}

/// How [`detect_survey`] runs.
pub struct SurveyRun<'a> {
    /// How the survey is cut.
    pub tiling: Tiling,
    /// Which tiles run.
    pub choice: super::tiles::TileChoice,
    /// The journal to keep (`None`: none); it is kept only where the survey has more than
    /// one tile or a share or resume is asked for.
    pub journal: Option<PathBuf>,
    /// Go on from the journal's finished tiles instead of starting afresh.
    pub resume: bool,
    /// Keep per-point labels (not possible with tiles resumed from a journal).
    pub labels: bool,
    /// Tiles detected at once (0: as many as rayon has threads).
    pub parallel_tiles: usize,
    /// Called after every tile.
    pub progress: &'a (dyn Fn(super::tiles::TileProgress) + Sync),
}

/// What [`detect_survey`] did.
pub struct SurveyDetection {
    /// The tiles' detection joined.
    pub detection: super::tiles::TiledDetection,
    /// What it was detected from.
    pub header: TileHeader,
    /// The journal kept, if any.
    pub journal: Option<PathBuf>,
    /// Tiles taken from the journal rather than detected.
    pub resumed: usize,
}

/// A tiled detection ([`super::tiles::detect_tiled`]) that records each finished tile in a
/// journal and, with `resume`, goes on from the tiles a journal holds. Cancelled (Ctrl-C),
/// it returns an error saying how many tiles the journal keeps.
pub fn detect_survey(scene: &Scene, catalog: &Catalog, catalog_ref: &str, options: &DetectOptions, run: SurveyRun, cancel: &std::sync::atomic::AtomicBool) -> Result<SurveyDetection> {
    let points = super::tiles::scene_points(scene);
    let count = run.tiling.tiles(&points).len();
    drop(points);
    let header = TileHeader { format: JOURNAL_FORMAT.into(), fingerprint: fingerprint(scene, options, &run.tiling, catalog), tiles: count, tiling: run.tiling, points: scene.len() };
    let keep = count > 1 || run.resume || run.choice != super::tiles::TileChoice::All;
    let (journal, finished) = match (&run.journal, keep) {
        (Some(path), true) if run.resume => {
            let (j, done) = Journal::resume(path, &header)?;
            (Some(j), done)
        }
        (Some(path), true) => (Some(Journal::create(path, &header)?), Vec::new()),
        _ => (None, Vec::new()),
    };
    let resumed = finished.iter().filter(|r| run.choice.contains(r.tile)).count();
    if run.labels && resumed > 0 {
        bail!("{} tile(s) come from the journal, which keeps no point labels: run without --labels, or without --resume", resumed);
    }
    let record = |r: &TileResult| journal.as_ref().map_or(Ok(()), |j| j.record(r));
    let tiled = super::tiles::TiledRun { tiling: run.tiling, choice: run.choice, finished, on_tile: &record, progress: run.progress, labels: run.labels, parallel_tiles: run.parallel_tiles };
    match super::tiles::detect_tiled(scene, catalog, catalog_ref, options, tiled, cancel) {
        Ok(detection) => Ok(SurveyDetection { detection, header, journal: journal.map(|j| j.path.clone()), resumed }),
        Err(e) if cancel.load(std::sync::atomic::Ordering::Relaxed) => match &journal {
            Some(j) => {
                let kept = std::fs::read_to_string(&j.path).map(|t| t.lines().count().saturating_sub(1)).unwrap_or(0);
                bail!("stopped: {kept} of {count} tiles are finished and kept in {}; run the same command with --resume to go on", j.path.display())
            }
            None => Err(e),
        },
        Err(e) => Err(e),
    }
}
