//! The design section of a breakwater (`blockscan-design/1` TOML) and its geometry:
//! survey plan coordinates to chainage and offset along the breakwater axis, and the
//! design level of the outer armour surface at an offset.
//!
//! ```toml
//! format = "blockscan-design/1"
//! axis = [[x0, y0], [x1, y1]]   # the breakwater axis in plan (survey frame, m); chainage runs from the first point
//! seaward = "right"             # side of the axis (looking from the first point to the second) the offsets go
//! profile = [[-4.0, 11.2], [0.0, 11.2], [10.0, 4.5], [12.0, 4.5]]  # outer armour surface: [offset (m), level (m)]
//! chainage = [0.0, 12.0]        # the stretch to plan (m along the axis); default the whole axis
//! ```
//!
//! Chainage is measured along the axis from its first point (m); offset is the signed
//! horizontal distance from the axis line (m), positive on the `seaward` side. Levels are
//! survey z (m). The profile is the same at every chainage (a prismatic section).
//!
//! This module depends on nothing else in the crate, so that supplemental works
//! ([`crate::supplement`]) and placement checks share one definition.

use glam::DVec2;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The format tag of design files this version reads and writes.
pub const DESIGN_FORMAT: &str = "blockscan-design/1";

/// The side of the axis the offsets go, looking from its first point to its second.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    /// Offsets grow to the right of the axis.
    Right,
    /// Offsets grow to the left of the axis.
    Left,
}

impl Side {
    /// Lower-case name as in the file.
    pub fn name(self) -> &'static str {
        match self {
            Side::Right => "right",
            Side::Left => "left",
        }
    }
}

/// The file as written, before validation (unknown keys are refused).
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct DesignFile {
    format: String,
    axis: [[f64; 2]; 2],
    seaward: Side,
    profile: Vec<[f64; 2]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    chainage: Option<[f64; 2]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    packing: Option<f64>,
}

/// Why a design file could not be used. Every message names the file and, where it
/// applies, the field.
#[derive(Debug, thiserror::Error)]
pub enum DesignError {
    /// The file could not be read.
    #[error("{}: {cause}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        cause: std::io::Error,
    },
    /// Not valid TOML, a missing or unknown key, or a value of the wrong kind.
    #[error("{}: {message}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// What the TOML reader said (with line and column).
        message: String,
    },
    /// A field whose value is out of range or inconsistent.
    #[error("{}: {field}: {message}", path.display())]
    Field {
        /// The file.
        path: PathBuf,
        /// The field, e.g. `profile` or `chainage`.
        field: &'static str,
        /// What is wrong.
        message: String,
    },
}

/// A validated design section.
#[derive(Clone, Debug, PartialEq)]
pub struct Design {
    /// The file it came from (for messages; empty for a design made in memory).
    pub path: PathBuf,
    /// First axis point, survey plan coordinates (m): chainage 0.
    pub start: DVec2,
    /// Second axis point (m).
    pub end: DVec2,
    /// The side the offsets go.
    pub seaward: Side,
    /// The outer armour surface: (offset m, level m), offsets strictly increasing, at least two.
    pub profile: Vec<(f64, f64)>,
    /// The stretch to plan: (from, to) chainage (m), `0 ≤ from < to ≤` axis length.
    pub chainage: (f64, f64),
    /// The packing density the armour is specified at (blocks × Dn² per m² of armour
    /// surface); `None`: the catalog's nominal for the type.
    pub packing: Option<f64>,
    /// Unit vector along the axis.
    along: DVec2,
    /// Unit vector towards positive offsets.
    across: DVec2,
}

impl Design {
    /// A design from its parts, validated; `path` only names it in errors.
    pub fn new(
        path: &Path,
        axis: [[f64; 2]; 2],
        seaward: Side,
        profile: Vec<(f64, f64)>,
        chainage: Option<(f64, f64)>,
    ) -> Result<Design, DesignError> {
        let field = |field: &'static str, message: String| DesignError::Field { path: path.to_path_buf(), field, message };
        if !axis.iter().flatten().all(|v| v.is_finite()) {
            return Err(field("axis", format!("every coordinate must be a finite number, not {axis:?}")));
        }
        let start = DVec2::from_array(axis[0]);
        let end = DVec2::from_array(axis[1]);
        let length = start.distance(end);
        // Survey coordinates reach 1e7 m; a millimetre is the smallest meaningful axis.
        if length < 1e-3 {
            return Err(field("axis", format!("the two points {:?} and {:?} are {length:.4} m apart: the axis has no direction", axis[0], axis[1])));
        }
        if profile.len() < 2 {
            return Err(field("profile", format!("needs at least 2 points [offset, level], found {}", profile.len())));
        }
        for (i, &(o, z)) in profile.iter().enumerate() {
            if !(o.is_finite() && z.is_finite()) {
                return Err(field("profile", format!("point {} [{o}, {z}] is not a pair of finite numbers", i + 1)));
            }
        }
        for (i, w) in profile.windows(2).enumerate() {
            if w[1].0 <= w[0].0 {
                return Err(field(
                    "profile",
                    format!(
                        "offsets must strictly increase (the level must be a function of the offset): point {} has offset {} after {}",
                        i + 2,
                        w[1].0,
                        w[0].0
                    ),
                ));
            }
        }
        let chainage = match chainage {
            None => (0.0, length),
            Some((a, b)) => {
                if !(a.is_finite() && b.is_finite()) {
                    return Err(field("chainage", format!("[{a}, {b}] must be finite numbers")));
                }
                if a >= b {
                    return Err(field("chainage", format!("[{a}, {b}]: the first must be smaller than the second")));
                }
                // A millimetre of slack for axis lengths computed from rounded coordinates.
                if a < -1e-3 || b > length + 1e-3 {
                    return Err(field("chainage", format!("[{a}, {b}] lies outside the axis, which runs from 0 to {length:.3} m")));
                }
                (a.max(0.0), b.min(length))
            }
        };
        let along = (end - start) / length;
        let right = DVec2::new(along.y, -along.x);
        let across = match seaward {
            Side::Right => right,
            Side::Left => -right,
        };
        Ok(Design { path: path.to_path_buf(), start, end, seaward, profile, chainage, packing: None, along, across })
    }

    /// The design with a specified packing density (blocks × Dn² per m²); `Err` when it is
    /// not a positive number.
    pub fn with_packing(mut self, packing: f64) -> Result<Design, DesignError> {
        if !(packing.is_finite() && packing > 0.0) {
            return Err(DesignError::Field {
                path: self.path.clone(),
                field: "packing",
                message: format!("must be a positive number (blocks × Dn² per m²), not {packing}"),
            });
        }
        self.packing = Some(packing);
        Ok(self)
    }

    /// Parses the TOML text of a design file; `path` names it in errors.
    pub fn from_toml_str(text: &str, path: &Path) -> Result<Design, DesignError> {
        let file: DesignFile =
            toml::from_str(text).map_err(|e| DesignError::Parse { path: path.to_path_buf(), message: e.to_string() })?;
        if file.format != DESIGN_FORMAT {
            return Err(DesignError::Field {
                path: path.to_path_buf(),
                field: "format",
                message: format!("expected {DESIGN_FORMAT:?}, found {:?}", file.format),
            });
        }
        let profile = file.profile.iter().map(|p| (p[0], p[1])).collect();
        let design = Design::new(path, file.axis, file.seaward, profile, file.chainage.map(|c| (c[0], c[1])))?;
        match file.packing {
            Some(p) => design.with_packing(p),
            None => Ok(design),
        }
    }

    /// Reads and validates a design file.
    pub fn read(path: &Path) -> Result<Design, DesignError> {
        let text = std::fs::read_to_string(path).map_err(|cause| DesignError::Io { path: path.to_path_buf(), cause })?;
        Design::from_toml_str(&text, path)
    }

    /// The design as `blockscan-design/1` TOML (what [`Design::from_toml_str`] reads back).
    pub fn to_toml(&self) -> String {
        let file = DesignFile {
            format: DESIGN_FORMAT.to_string(),
            axis: [self.start.to_array(), self.end.to_array()],
            seaward: self.seaward,
            profile: self.profile.iter().map(|&(o, z)| [o, z]).collect(),
            chainage: Some([self.chainage.0, self.chainage.1]),
            packing: self.packing,
        };
        // Serialising plain numbers and strings cannot fail; an empty string would be refused on reading.
        toml::to_string(&file).unwrap_or_default()
    }

    /// Length of the axis in plan (m).
    pub fn axis_length(&self) -> f64 {
        self.start.distance(self.end)
    }

    /// Unit vector along the axis (direction of growing chainage), plan.
    pub fn along(&self) -> DVec2 {
        self.along
    }

    /// Unit vector towards growing offsets (the seaward side), plan.
    pub fn across(&self) -> DVec2 {
        self.across
    }

    /// (chainage m, offset m) of a survey plan point. Points beyond the axis ends get
    /// chainages below 0 or above the axis length.
    pub fn chainage_offset(&self, world_xy: DVec2) -> (f64, f64) {
        let d = world_xy - self.start;
        (d.dot(self.along), d.dot(self.across))
    }

    /// The survey plan point at (chainage m, offset m); the inverse of [`Design::chainage_offset`].
    pub fn world_xy(&self, chainage: f64, offset: f64) -> DVec2 {
        self.start + self.along * chainage + self.across * offset
    }

    /// The offsets the profile covers: (first, last) (m).
    pub fn offset_range(&self) -> (f64, f64) {
        // `new` guarantees at least two points.
        (self.profile[0].0, self.profile[self.profile.len() - 1].0)
    }

    /// Design level of the armour surface at `offset` (m, survey z), linear between
    /// profile points; `None` outside the profile's offsets.
    pub fn level_at(&self, offset: f64) -> Option<f64> {
        let (lo, hi) = self.offset_range();
        if !(offset >= lo && offset <= hi) {
            return None;
        }
        let k = self.profile.partition_point(|p| p.0 <= offset).clamp(1, self.profile.len() - 1);
        let (o0, z0) = self.profile[k - 1];
        let (o1, z1) = self.profile[k];
        let t = (offset - o0) / (o1 - o0);
        Some(z0 + t * (z1 - z0))
    }

    /// How far a survey point lies above the design surface (m; negative below it), or
    /// `None` where its offset is outside the profile.
    pub fn height_above_profile(&self, world: glam::DVec3) -> Option<f64> {
        let (_, offset) = self.chainage_offset(world.truncate());
        self.level_at(offset).map(|z| world.z - z)
    }

    /// Whether a chainage (m) lies in the stretch to plan (ends included).
    pub fn in_stretch(&self, chainage: f64) -> bool {
        chainage >= self.chainage.0 && chainage <= self.chainage.1
    }

    /// Whether a plan point lies inside the stretch and the profile's offsets.
    pub fn contains_xy(&self, world_xy: DVec2) -> bool {
        let (c, o) = self.chainage_offset(world_xy);
        let (lo, hi) = self.offset_range();
        self.in_stretch(c) && o >= lo && o <= hi
    }

    /// Bins of `width_m` metres of chainage over the stretch, from its start: (from, to)
    /// of each; the last is shorter when the stretch is not a multiple of the width.
    pub fn chainage_bins(&self, width_m: f64) -> Vec<(f64, f64)> {
        let (a, b) = self.chainage;
        if !(width_m.is_finite() && width_m > 0.0) {
            return vec![(a, b)];
        }
        let n = (((b - a) / width_m) - 1e-9).ceil().max(1.0) as usize;
        (0..n).map(|i| (a + i as f64 * width_m, (a + (i + 1) as f64 * width_m).min(b))).collect()
    }

    /// Index into [`Design::chainage_bins`] of a chainage inside the stretch.
    pub fn chainage_bin(&self, chainage: f64, width_m: f64) -> Option<usize> {
        if !self.in_stretch(chainage) || !width_m.is_finite() || width_m <= 0.0 {
            return None;
        }
        let (a, b) = self.chainage;
        let bins = (((b - a) / width_m) - 1e-9).ceil().max(1.0);
        Some(((chainage - a) / width_m).floor().clamp(0.0, bins - 1.0) as usize)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"
format = "blockscan-design/1"
axis = [[100.0, 200.0], [100.0, 230.0]]
seaward = "right"
profile = [[-4.0, 11.2], [0.0, 11.2], [10.0, 4.5], [12.0, 4.5]]
chainage = [0.0, 12.0]
"#;

    fn parse(text: &str) -> Result<Design, DesignError> {
        Design::from_toml_str(text, Path::new("site/DESIGN.toml"))
    }

    fn error(text: &str) -> String {
        match parse(text) {
            Ok(_) => panic!("accepted: {text}"),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn geometry_round_trips_and_interpolates() {
        let d = parse(GOOD).expect("good design");
        assert_eq!(d.axis_length(), 30.0);
        // Axis runs north (+y); right of it is east (+x).
        let (c, o) = d.chainage_offset(DVec2::new(103.0, 205.0));
        assert!((c - 5.0).abs() < 1e-12 && (o - 3.0).abs() < 1e-12, "{c} {o}");
        let back = d.world_xy(c, o);
        assert!(back.distance(DVec2::new(103.0, 205.0)) < 1e-9);
        assert_eq!(d.level_at(-4.0), Some(11.2));
        assert!((d.level_at(5.0).expect("inside") - (11.2 - 0.5 * 6.7)).abs() < 1e-12);
        assert_eq!(d.level_at(12.0), Some(4.5));
        assert_eq!(d.level_at(12.5), None);
        assert_eq!(d.level_at(f64::NAN), None);
        let above = d.height_above_profile(glam::DVec3::new(110.0, 210.0, 5.0)).expect("inside");
        assert!((above - 0.5).abs() < 1e-12);
        // Left: offsets grow to the west.
        let left = parse(&GOOD.replace("\"right\"", "\"left\"")).expect("left");
        assert!((left.chainage_offset(DVec2::new(103.0, 205.0)).1 + 3.0).abs() < 1e-12);
        assert!(d.contains_xy(DVec2::new(101.0, 211.0)) && !d.contains_xy(DVec2::new(101.0, 213.0)));
    }

    #[test]
    fn chainage_defaults_to_the_axis_and_bins_cover_it() {
        let d = parse(&GOOD.replace("chainage = [0.0, 12.0]\n", "")).expect("no chainage");
        assert_eq!(d.chainage, (0.0, 30.0));
        let bins = parse(GOOD).expect("good").chainage_bins(5.0);
        assert_eq!(bins, vec![(0.0, 5.0), (5.0, 10.0), (10.0, 12.0)]);
        let g = parse(GOOD).expect("good");
        assert_eq!(g.chainage_bin(12.0, 5.0), Some(2));
        assert_eq!(g.chainage_bin(4.99, 5.0), Some(0));
        assert_eq!(g.chainage_bin(12.01, 5.0), None);
    }

    #[test]
    fn to_toml_reads_back() {
        let d = parse(GOOD).expect("good");
        let again = parse(&d.to_toml()).expect("round trip");
        assert_eq!(again, d);
        let packed = parse(&format!("{GOOD}packing = 0.95\n")).expect("with packing");
        assert_eq!(packed.packing, Some(0.95));
        assert_eq!(parse(&packed.to_toml()).expect("round trip"), packed);
    }

    #[test]
    fn bad_designs_name_the_file_and_the_field() {
        let cases: &[(&str, &str, &str)] = &[
            ("profile = [[-4.0, 11.2], [0.0, 11.2], [10.0, 4.5], [12.0, 4.5]]", "profile = [[-4.0, 11.2], [10.0, 4.5], [5.0, 6.0]]", "profile: offsets must strictly increase"),
            ("profile = [[-4.0, 11.2], [0.0, 11.2], [10.0, 4.5], [12.0, 4.5]]", "profile = [[0.0, 11.2], [0.0, 4.5]]", "profile: offsets must strictly increase"),
            ("profile = [[-4.0, 11.2], [0.0, 11.2], [10.0, 4.5], [12.0, 4.5]]", "profile = [[0.0, 11.2]]", "profile: needs at least 2 points"),
            ("profile = [[-4.0, 11.2], [0.0, 11.2], [10.0, 4.5], [12.0, 4.5]]", "profile = [[-4.0, nan], [0.0, 11.2]]", "profile: point 1"),
            ("axis = [[100.0, 200.0], [100.0, 230.0]]", "axis = [[100.0, 200.0], [100.0, 200.0]]", "axis: the two points"),
            ("axis = [[100.0, 200.0], [100.0, 230.0]]", "axis = [[100.0, nan], [100.0, 230.0]]", "axis: every coordinate must be a finite number"),
            ("chainage = [0.0, 12.0]", "chainage = [0.0, 31.0]", "chainage: [0, 31] lies outside the axis"),
            ("chainage = [0.0, 12.0]", "chainage = [-2.0, 12.0]", "chainage: [-2, 12] lies outside the axis"),
            ("chainage = [0.0, 12.0]", "chainage = [8.0, 2.0]", "chainage: [8, 2]: the first must be smaller"),
            ("chainage = [0.0, 12.0]", "chainage = [nan, 2.0]", "chainage: [NaN, 2] must be finite"),
            ("format = \"blockscan-design/1\"", "format = \"blockscan-design/2\"", "format: expected \"blockscan-design/1\""),
            ("seaward = \"right\"", "seaward = \"east\"", "unknown variant `east`"),
            ("chainage = [0.0, 12.0]", "chainage = [0.0, 12.0]\nslope = 1.5", "unknown field `slope`"),
            ("seaward = \"right\"\n", "", "missing field `seaward`"),
            ("chainage = [0.0, 12.0]", "chainage = [0.0, 12.0]\npacking = -1.0", "packing: must be a positive number"),
            ("chainage = [0.0, 12.0]", "chainage = [0.0, 12.0]\npacking = nan", "packing: must be a positive number"),
        ];
        for (from, to, expected) in cases {
            assert!(GOOD.contains(from), "case setup: {from}");
            let msg = error(&GOOD.replace(from, to));
            assert!(msg.starts_with("site/DESIGN.toml: "), "no file in {msg:?}");
            assert!(msg.contains(expected), "{to:?}: expected {expected:?} in {msg:?}");
        }
    }

    #[test]
    fn a_missing_file_is_named() {
        let msg = Design::read(Path::new("/nonexistent/DESIGN.toml")).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(msg.starts_with("/nonexistent/DESIGN.toml: "), "{msg}");
    }
}
