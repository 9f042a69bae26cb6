//! Survey point clouds: the [`Scene`] (an f64 origin plus f32 points relative to it),
//! readers and writers for PLY, LAS/LAZ and XYZ/CSV, and plan-area density.
//!
//! Coordinates: every reader decodes coordinates in f64, checks them, and stores
//! `point - origin` as f32. With the origin inside the survey area this keeps
//! sub-millimetre precision for areas up to several kilometres across, while the
//! absolute survey coordinates (1e5–1e7 m) stay exact in the f64 origin.
//!
//! Non-finite coordinates (NaN, ±inf) are **skipped and counted**
//! ([`Cloud::skipped_non_finite`]); `blockscan info` reports the count. Some
//! MBES and photogrammetry exports mark missing returns that way, so rejecting
//! the whole file would be unhelpful. All other problems are errors.

mod density;
mod error;
mod las;
mod ply;
mod xyz;
pub mod smooth;
pub mod swath;

pub use density::{plan_density, PlanDensity};
pub use error::CloudError;
pub use las::{read_las, write_las};
pub use ply::{read_ply, read_ply_bytes, write_ply};
pub use xyz::{read_xyz, read_xyz_bytes};

use glam::{DVec3, Vec3};
use std::path::{Path, PathBuf};

/// The sensor that measured a cloud.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Sensor {
    /// UAV photogrammetry (above water).
    Uav,
    /// Multibeam echo-sounder (below water).
    Mbes,
    /// Anything else (terrestrial laser scan, merged clouds, ...).
    Other,
}

impl Sensor {
    /// The integer code written to the `sensor` field of clouds: 0 UAV, 1 MBES, 2 other.
    pub fn code(self) -> i32 {
        match self {
            Sensor::Uav => 0,
            Sensor::Mbes => 1,
            Sensor::Other => 2,
        }
    }

    /// Inverse of [`Sensor::code`].
    pub fn from_code(code: i32) -> Option<Sensor> {
        match code {
            0 => Some(Sensor::Uav),
            1 => Some(Sensor::Mbes),
            2 => Some(Sensor::Other),
            _ => None,
        }
    }

    /// Parses "uav", "mbes" or "other" (case-insensitive).
    pub fn parse(s: &str) -> Option<Sensor> {
        match s.to_ascii_lowercase().as_str() {
            "uav" | "drone" | "photogrammetry" => Some(Sensor::Uav),
            "mbes" | "multibeam" | "sonar" => Some(Sensor::Mbes),
            "other" => Some(Sensor::Other),
            _ => None,
        }
    }

    /// Guesses the sensor from a file name: `uav`, `drone`, `photo`, `dji` mean UAV;
    /// `mbes`, `multibeam`, `sonar`, `bathy`, `echo` mean MBES. `None` when nothing matches.
    pub fn guess_from_path(path: &Path) -> Option<Sensor> {
        let name = path.file_name()?.to_string_lossy().to_ascii_lowercase();
        const UAV: [&str; 5] = ["uav", "drone", "photo", "dji", "uas"];
        const MBES: [&str; 5] = ["mbes", "multibeam", "sonar", "bathy", "echo"];
        if MBES.iter().any(|k| name.contains(k)) {
            Some(Sensor::Mbes)
        } else if UAV.iter().any(|k| name.contains(k)) {
            Some(Sensor::Uav)
        } else {
            None
        }
    }

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Sensor::Uav => "uav",
            Sensor::Mbes => "mbes",
            Sensor::Other => "other",
        }
    }
}

impl std::fmt::Display for Sensor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The file format a cloud came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Format {
    /// Stanford PLY (ascii or binary).
    Ply,
    /// ASPRS LAS.
    Las,
    /// LASzip-compressed LAS.
    Laz,
    /// Delimited text: XYZ, TXT, CSV.
    Xyz,
}

impl Format {
    /// Format from a file extension (case-insensitive).
    pub fn from_path(path: &Path) -> Option<Format> {
        let ext = path.extension()?.to_string_lossy().to_ascii_lowercase();
        match ext.as_str() {
            "ply" => Some(Format::Ply),
            "las" => Some(Format::Las),
            "laz" => Some(Format::Laz),
            "xyz" | "txt" | "csv" | "pts" | "asc" => Some(Format::Xyz),
            _ => None,
        }
    }

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Format::Ply => "ply",
            Format::Las => "las",
            Format::Laz => "laz",
            Format::Xyz => "xyz",
        }
    }
}

/// Values of one per-point field.
#[derive(Clone, Debug, PartialEq)]
pub enum FieldValues {
    /// Integer values (instance ids, classes, counts).
    Int(Vec<i32>),
    /// Single-precision values (intensity, scores).
    Float(Vec<f32>),
    /// Double-precision values (GPS time).
    Double(Vec<f64>),
}

impl FieldValues {
    /// Number of values.
    pub fn len(&self) -> usize {
        match self {
            FieldValues::Int(v) => v.len(),
            FieldValues::Float(v) => v.len(),
            FieldValues::Double(v) => v.len(),
        }
    }

    /// True when there are no values.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Value `i` as f64, if present.
    pub fn get_f64(&self, i: usize) -> Option<f64> {
        match self {
            FieldValues::Int(v) => v.get(i).map(|&x| x as f64),
            FieldValues::Float(v) => v.get(i).map(|&x| x as f64),
            FieldValues::Double(v) => v.get(i).copied(),
        }
    }
}

/// A named per-point field besides coordinates, normals and colours.
#[derive(Clone, Debug, PartialEq)]
pub struct Field {
    /// Field name as in the file (`intensity`, `instance`, ...).
    pub name: String,
    /// One value per point.
    pub values: FieldValues,
}

/// Names of the optional per-point fields holding the vector from a point back along the
/// beam that measured it to the sensor (x, y, z; m): MBES soundings exported with their beam
/// geometry (the transducer's position at the ping less the sounding's). Zero, or absent,
/// where unknown.
pub const BEAM_FIELDS: [&str; 3] = ["beam_x", "beam_y", "beam_z"];

/// One survey file's points, relative to the scene origin.
#[derive(Clone, Debug)]
pub struct Cloud {
    /// Where the cloud was read from (empty for clouds made in memory).
    pub path: PathBuf,
    /// The format it was read from.
    pub format: Format,
    /// The sensor that measured it.
    pub sensor: Sensor,
    /// Points relative to the scene origin (`point_in_survey = origin + point`).
    pub points: Vec<Vec3>,
    /// Unit normals, when the file had them.
    pub normals: Option<Vec<Vec3>>,
    /// RGB colours, when the file had them.
    pub colors: Option<Vec<[u8; 3]>>,
    /// Other per-point fields, by name.
    pub fields: Vec<Field>,
    /// Exact bounds of the points in the survey frame.
    pub bounds: Bounds,
    /// Points skipped because a coordinate was NaN or infinite.
    pub skipped_non_finite: usize,
}

impl Cloud {
    /// An empty cloud of the given sensor, for building clouds in memory.
    pub fn new(sensor: Sensor) -> Cloud {
        Cloud {
            path: PathBuf::new(),
            format: Format::Ply,
            sensor,
            points: Vec::new(),
            normals: None,
            colors: None,
            fields: Vec::new(),
            bounds: Bounds::empty(),
            skipped_non_finite: 0,
        }
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// True when the cloud has no points.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The field with this name.
    pub fn field(&self, name: &str) -> Option<&Field> {
        self.fields.iter().find(|f| f.name == name)
    }

    /// The sensor code ([`Sensor::code`]) of point `i`: its own `sensor` field where the
    /// cloud has one (`None` where that value is missing or not finite), else the cloud's.
    pub fn sensor_code(&self, i: usize) -> Option<i32> {
        match self.field("sensor") {
            Some(f) => f.values.get_f64(i).filter(|v| v.is_finite()).map(|v| v as i32),
            None => Some(self.sensor.code()),
        }
    }

    /// The beam vector of point `i` ([`BEAM_FIELDS`]); `None` where the cloud has no such
    /// fields or the point's is zero or not finite.
    pub fn beam(&self, i: usize) -> Option<Vec3> {
        let mut v = [0.0f32; 3];
        for (axis, name) in BEAM_FIELDS.iter().enumerate() {
            v[axis] = self.field(name)?.values.get_f64(i)? as f32;
        }
        let v = Vec3::from_array(v);
        (v.is_finite() && v != Vec3::ZERO).then_some(v)
    }

    /// Names of all per-point properties, coordinates first (`x y z nx ny nz red green blue ...`).
    pub fn field_names(&self) -> Vec<String> {
        let mut names: Vec<String> = ["x", "y", "z"].iter().map(|s| s.to_string()).collect();
        if self.normals.is_some() {
            names.extend(["nx", "ny", "nz"].iter().map(|s| s.to_string()));
        }
        if self.colors.is_some() {
            names.extend(["red", "green", "blue"].iter().map(|s| s.to_string()));
        }
        names.extend(self.fields.iter().map(|f| f.name.clone()));
        names
    }

    /// Recomputes [`Cloud::bounds`] from the points and the given origin.
    pub fn recompute_bounds(&mut self, origin: DVec3) {
        let mut b = Bounds::empty();
        for p in &self.points {
            b.extend(origin + p.as_dvec3());
        }
        self.bounds = b;
    }
}

/// An axis-aligned box in f64 (survey frame).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bounds {
    /// Lower corner.
    pub min: DVec3,
    /// Upper corner.
    pub max: DVec3,
}

impl Bounds {
    /// The empty box (min = +inf, max = -inf).
    pub fn empty() -> Bounds {
        Bounds { min: DVec3::splat(f64::INFINITY), max: DVec3::splat(f64::NEG_INFINITY) }
    }

    /// True when no point was added.
    pub fn is_empty(&self) -> bool {
        self.min.x > self.max.x
    }

    /// Grows the box to contain `p`.
    pub fn extend(&mut self, p: DVec3) {
        self.min = self.min.min(p);
        self.max = self.max.max(p);
    }

    /// The smallest box containing both.
    pub fn union(&self, other: &Bounds) -> Bounds {
        Bounds { min: self.min.min(other.min), max: self.max.max(other.max) }
    }
}

/// Everything loaded for one job: an f64 origin and clouds relative to it.
#[derive(Clone, Debug)]
pub struct Scene {
    /// Survey-frame origin; every cloud's points are relative to it.
    pub origin: DVec3,
    /// The clouds, one per input file.
    pub clouds: Vec<Cloud>,
}

/// How the sensor of an input file was decided.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SensorSource {
    /// Given on the command line or in the app.
    Given,
    /// Guessed from the file name.
    Guessed,
    /// Neither: [`Sensor::Other`].
    Default,
}

impl SensorSource {
    /// Why a file has its sensor, in words for messages.
    pub fn describe(self) -> &'static str {
        match self {
            SensorSource::Given => "given",
            SensorSource::Guessed => "guessed from the file name",
            SensorSource::Default => "not given and not guessable from the name; tag it uav:FILE or mbes:FILE",
        }
    }
}

/// One input file with its sensor, for [`Scene::read`].
#[derive(Clone, Debug)]
pub struct Input {
    /// The file.
    pub path: PathBuf,
    /// The sensor, if the user said.
    pub sensor: Option<Sensor>,
}

impl Scene {
    /// Reads several files into one scene. The origin is taken from the first file
    /// (its first point, rounded to whole metres); later files are read relative to it.
    /// Each file's sensor is the given one, else guessed from its name, else `Other`;
    /// the returned list says which.
    pub fn read(inputs: &[Input]) -> Result<(Scene, Vec<SensorSource>), CloudError> {
        let mut origin: Option<DVec3> = None;
        let mut clouds = Vec::with_capacity(inputs.len());
        let mut sources = Vec::with_capacity(inputs.len());
        for input in inputs {
            let (mut cloud, used_origin) = read_cloud(&input.path, origin)?;
            origin.get_or_insert(used_origin);
            let (sensor, source) = match input.sensor {
                Some(s) => (s, SensorSource::Given),
                None => match Sensor::guess_from_path(&input.path) {
                    Some(s) => (s, SensorSource::Guessed),
                    None => (Sensor::Other, SensorSource::Default),
                },
            };
            cloud.sensor = sensor;
            clouds.push(cloud);
            sources.push(source);
        }
        Ok((Scene { origin: origin.unwrap_or(DVec3::ZERO), clouds }, sources))
    }

    /// Bounds of all clouds (survey frame).
    pub fn bounds(&self) -> Bounds {
        self.clouds.iter().fold(Bounds::empty(), |b, c| b.union(&c.bounds))
    }

    /// Total number of points.
    pub fn len(&self) -> usize {
        self.clouds.iter().map(Cloud::len).sum()
    }

    /// True when the scene holds no points.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Reads one cloud file, choosing the reader from the extension (or the content
/// for PLY/LAS magic bytes). `origin`: the scene origin to store points against;
/// `None` picks one from the file. Returns the cloud and the origin used.
pub fn read_cloud(path: &Path, origin: Option<DVec3>) -> Result<(Cloud, DVec3), CloudError> {
    let format = sniff_format(path)?;
    let (cloud, origin) = match format {
        Format::Ply => read_ply(path, origin)?,
        Format::Las | Format::Laz => read_las(path, origin)?,
        Format::Xyz => read_xyz(path, origin)?,
    };
    if cloud.is_empty() {
        return Err(CloudError::Empty { path: path.to_path_buf(), skipped: cloud.skipped_non_finite });
    }
    Ok((cloud, origin))
}

/// Decides the format of a file from its first bytes, falling back to the extension.
fn sniff_format(path: &Path) -> Result<Format, CloudError> {
    use std::io::Read;
    let mut head = [0u8; 4];
    let mut file = std::fs::File::open(path).map_err(|e| CloudError::io(path, e))?;
    let n = file.read(&mut head).map_err(|e| CloudError::io(path, e))?;
    let by_ext = Format::from_path(path);
    if n == 0 {
        return Err(CloudError::Empty { path: path.to_path_buf(), skipped: 0 });
    }
    if head[..n].starts_with(b"ply") {
        return Ok(Format::Ply);
    }
    if head[..n].starts_with(b"LASF") {
        return Ok(if by_ext == Some(Format::Laz) { Format::Laz } else { Format::Las });
    }
    match by_ext {
        Some(Format::Ply) => Err(CloudError::parse(path, "byte 0", "not a PLY file: it does not start with \"ply\"")),
        Some(Format::Las) | Some(Format::Laz) => {
            Err(CloudError::parse(path, "byte 0", "not a LAS/LAZ file: it does not start with \"LASF\""))
        }
        Some(f) => Ok(f),
        None => Err(CloudError::UnknownFormat { path: path.to_path_buf() }),
    }
}

/// Picks an origin for a file from its first finite point: whole metres, so that
/// origin arithmetic stays exact.
pub(crate) fn origin_near(p: DVec3) -> DVec3 {
    DVec3::new(p.x.round(), p.y.round(), p.z.round())
}

/// Shared result of decoding a chunk of points: used by all readers.
#[derive(Default)]
pub(crate) struct PointsBuilder {
    pub points: Vec<Vec3>,
    pub normals: Vec<Vec3>,
    pub colors: Vec<[u8; 3]>,
    pub bounds: Option<Bounds>,
    pub skipped: usize,
}

impl PointsBuilder {
    pub fn with_capacity(n: usize, normals: bool, colors: bool) -> Self {
        PointsBuilder {
            points: Vec::with_capacity(n),
            normals: if normals { Vec::with_capacity(n) } else { Vec::new() },
            colors: if colors { Vec::with_capacity(n) } else { Vec::new() },
            bounds: None,
            skipped: 0,
        }
    }

    /// Adds a point in the survey frame; returns false (and counts it) if not finite.
    #[inline]
    pub fn push(&mut self, p: DVec3, origin: DVec3) -> bool {
        if !p.is_finite() {
            self.skipped += 1;
            return false;
        }
        let b = self.bounds.get_or_insert(Bounds { min: p, max: p });
        b.min = b.min.min(p);
        b.max = b.max.max(p);
        self.points.push((p - origin).as_vec3());
        true
    }

    pub fn append(&mut self, mut other: PointsBuilder) {
        self.points.append(&mut other.points);
        self.normals.append(&mut other.normals);
        self.colors.append(&mut other.colors);
        self.skipped += other.skipped;
        self.bounds = match (self.bounds, other.bounds) {
            (Some(a), Some(b)) => Some(a.union(&b)),
            (a, b) => a.or(b),
        };
    }
}

/// Input files with an optional sensor each: `--sensor` applies to all files, or
/// a file can be written `uav:PATH` / `mbes:PATH` / `other:PATH`.
pub fn parse_inputs(files: &[PathBuf], sensor: Option<Sensor>) -> Vec<Input> {
    files
        .iter()
        .map(|f| {
            let s = f.to_string_lossy();
            if let Some((prefix, rest)) = s.split_once(':')
                && let Some(tagged) = Sensor::parse(prefix)
                && !rest.is_empty()
            {
                return Input { path: PathBuf::from(rest), sensor: Some(tagged) };
            }
            Input { path: f.clone(), sensor }
        })
        .collect()
}


/// The integer ids of field `name` in `cloud` (floats must be whole numbers).
pub fn instance_ids(cloud: &Cloud, path: &Path, name: &str) -> anyhow::Result<Vec<i32>> {
    let Some(field) = cloud.field(name) else {
        anyhow::bail!("{}: no per-point field {name:?} (fields: {})", path.display(), cloud.field_names().join(" "));
    };
    let whole = |i: usize, v: f64| -> anyhow::Result<i32> {
        if v.fract() == 0.0 && v >= f64::from(i32::MIN) && v <= f64::from(i32::MAX) {
            Ok(v as i32)
        } else {
            anyhow::bail!("{}: point {i}: field {name:?} is {v}, not an instance id", path.display())
        }
    };
    match &field.values {
        FieldValues::Int(v) => Ok(v.clone()),
        FieldValues::Float(v) => v.iter().enumerate().map(|(i, &x)| whole(i, f64::from(x))).collect(),
        FieldValues::Double(v) => v.iter().enumerate().map(|(i, &x)| whole(i, x)).collect(),
    }
}

