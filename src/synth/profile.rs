//! Sensor profiles: every parameter of the UAV and MBES simulations, with units, in TOML.
//!
//! A profile file may hold a `[uav]` table, an `[mbes]` table or both; keys left out keep
//! their defaults ([`UavProfile::default`], [`MbesProfile::default`]). The defaults are the
//! named profiles `uav` and `mbes`; `blockscan synth --print-profile` writes them out.

use serde::{Deserialize, Serialize};
use std::path::Path;

/// UAV photogrammetry simulation parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct UavProfile {
    /// Target mean point density, points per m² of occupied plan area.
    pub density_per_m2: f64,
    /// Standard deviation of the isotropic Gaussian position noise (m).
    pub noise_sigma_m: f64,
    /// Share of points that are mismatches, displaced along the viewing ray.
    pub outlier_fraction: f64,
    /// Largest displacement of an outlier along its viewing ray (m).
    pub outlier_range_m: f64,
    /// Flying height of the camera stations above the water level (m).
    pub altitude_m: f64,
    /// Nadir stations on a grid over the area: this many along each plan axis.
    pub nadir_grid: u32,
    /// Oblique stations on a ring around the area.
    pub oblique_stations: u32,
    /// Tilt of the oblique views from the vertical (degrees).
    pub oblique_tilt_deg: f64,
    /// A surface is matched only where it faces a station by more than this angle
    /// from grazing (degrees): 90 = head-on only, 0 = any.
    pub min_view_elevation_deg: f64,
    /// Stations that must see a point for it to be reconstructed.
    pub min_views: u32,
    /// Rays cast per target point before thinning to the density.
    pub oversample: f64,
    /// Share of the area where stereo matching fails: round holes without points.
    pub hole_fraction: f64,
    /// Mean radius of a hole (m; each is 0.5–1.5 × this).
    pub hole_radius_m: f64,
    /// Share of points floating off the surface along its normal, by up to `outlier_range_m`.
    pub floating_fraction: f64,
}

impl Default for UavProfile {
    fn default() -> Self {
        UavProfile {
            density_per_m2: 500.0,
            noise_sigma_m: 0.015,
            outlier_fraction: 0.02,
            outlier_range_m: 0.3,
            altitude_m: 35.0,
            nadir_grid: 3,
            oblique_stations: 6,
            oblique_tilt_deg: 40.0,
            min_view_elevation_deg: 10.0,
            min_views: 2,
            oversample: 2.0,
            hole_fraction: 0.0,
            hole_radius_m: 0.5,
            floating_fraction: 0.0,
        }
    }
}

/// Multibeam echo-sounder simulation parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MbesProfile {
    /// Target mean point density, points per m² of occupied plan area.
    pub density_per_m2: f64,
    /// Position noise at the water surface (m, standard deviation, isotropic).
    pub noise_sigma_m: f64,
    /// Growth of the noise with depth below the water level (m per m of depth):
    /// σ(d) = noise_sigma_m + noise_per_depth · d, 0.01 + 0.003 · 10 = 0.04 m at 10 m.
    pub noise_per_depth: f64,
    /// Share of points that are spikes (multipath, fish, bubbles).
    pub outlier_fraction: f64,
    /// Largest range error of a spike (m).
    pub outlier_range_m: f64,
    /// Half opening of the swath about the head's axis (degrees).
    pub swath_half_angle_deg: f64,
    /// Tilt of the head towards the breakwater (+y) from the vertical (degrees), so that
    /// the swath reaches up the slope towards the water line, as breakwater surveys do.
    pub head_tilt_deg: f64,
    /// Beam width (degrees): each sounding is the centroid of the returns in its footprint.
    pub beam_width_deg: f64,
    /// Rays per sounding whose returns are averaged to model the footprint.
    pub footprint_rays: u32,
    /// Transducer depth below the water level (m).
    pub draft_m: f64,
    /// Ship tracks run along the breakwater (x) where the water is at least this deep (m).
    pub min_track_depth_m: f64,
    /// Spacing of the ship tracks across the breakwater (m).
    pub track_spacing_m: f64,
    /// Number of ship tracks.
    pub tracks: u32,
    /// Soundings cast per target point before thinning to the density.
    pub oversample: f64,
    /// Misalignment of the swaths against each other: each track's soundings are shifted by
    /// one offset drawn per track, this standard deviation per axis (m), less the mean offset
    /// of all tracks (the survey as a whole is georeferenced).
    pub track_offset_m: f64,
}

impl Default for MbesProfile {
    fn default() -> Self {
        MbesProfile {
            density_per_m2: 300.0,
            noise_sigma_m: 0.01,
            noise_per_depth: 0.003,
            outlier_fraction: 0.01,
            outlier_range_m: 0.5,
            swath_half_angle_deg: 60.0,
            head_tilt_deg: 25.0,
            beam_width_deg: 0.5,
            footprint_rays: 3,
            draft_m: 0.5,
            min_track_depth_m: 2.0,
            track_spacing_m: 4.0,
            tracks: 3,
            oversample: 2.0,
            track_offset_m: 0.0,
        }
    }
}

impl MbesProfile {
    /// Noise σ (m) at `depth` metres below the water level.
    pub fn sigma_at_depth(&self, depth: f64) -> f64 {
        self.noise_sigma_m + self.noise_per_depth * depth.max(0.0)
    }
}

/// Both sensors' parameters and the water level.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SensorProfile {
    /// Water level, scene z (m). UAV points lie above it, MBES points below.
    pub water_level_m: f64,
    /// UAV photogrammetry.
    pub uav: UavProfile,
    /// Multibeam echo-sounder.
    pub mbes: MbesProfile,
}

/// A profile file that could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ProfileError {
    /// Unreadable file.
    #[error("{path}: {cause}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        cause: std::io::Error,
    },
    /// Bad TOML or an unknown key.
    #[error("{path}: {message}")]
    Parse {
        /// The file.
        path: String,
        /// What toml said.
        message: String,
    },
    /// A value out of its range.
    #[error("{path}: {message}")]
    Range {
        /// The file.
        path: String,
        /// Which value and why.
        message: String,
    },
}

impl SensorProfile {
    /// Reads a profile file; keys left out keep their defaults.
    pub fn read(path: &Path) -> Result<SensorProfile, ProfileError> {
        let text = std::fs::read_to_string(path)
            .map_err(|cause| ProfileError::Io { path: path.display().to_string(), cause })?;
        let profile: SensorProfile = toml::from_str(&text)
            .map_err(|e| ProfileError::Parse { path: path.display().to_string(), message: e.to_string() })?;
        profile
            .validate()
            .map_err(|message| ProfileError::Range { path: path.display().to_string(), message })?;
        Ok(profile)
    }

    /// Checks every value is in its range; `Err` names the key.
    pub fn validate(&self) -> Result<(), String> {
        let u = &self.uav;
        let m = &self.mbes;
        let positive = [
            ("uav.density_per_m2", u.density_per_m2),
            ("uav.altitude_m", u.altitude_m),
            ("uav.oversample", u.oversample),
            ("mbes.density_per_m2", m.density_per_m2),
            ("mbes.beam_width_deg", m.beam_width_deg),
            ("mbes.track_spacing_m", m.track_spacing_m),
            ("mbes.oversample", m.oversample),
        ];
        for (key, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{key} must be a positive number, not {v}"));
            }
        }
        let non_negative = [
            ("uav.noise_sigma_m", u.noise_sigma_m),
            ("uav.outlier_range_m", u.outlier_range_m),
            ("mbes.noise_sigma_m", m.noise_sigma_m),
            ("mbes.noise_per_depth", m.noise_per_depth),
            ("mbes.outlier_range_m", m.outlier_range_m),
            ("mbes.draft_m", m.draft_m),
            ("mbes.min_track_depth_m", m.min_track_depth_m),
            ("uav.hole_radius_m", u.hole_radius_m),
            ("mbes.track_offset_m", m.track_offset_m),
        ];
        for (key, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{key} must be ≥ 0, not {v}"));
            }
        }
        let shares = [
            ("uav.outlier_fraction", u.outlier_fraction),
            ("mbes.outlier_fraction", m.outlier_fraction),
            ("uav.hole_fraction", u.hole_fraction),
            ("uav.floating_fraction", u.floating_fraction),
        ];
        for (key, v) in shares {
            if !(0.0..0.5).contains(&v) {
                return Err(format!("{key} must be in [0, 0.5), not {v}"));
            }
        }
        if !(0.0..90.0).contains(&u.oblique_tilt_deg) {
            return Err(format!("uav.oblique_tilt_deg must be in [0, 90), not {}", u.oblique_tilt_deg));
        }
        if !(0.0..90.0).contains(&u.min_view_elevation_deg) {
            return Err(format!("uav.min_view_elevation_deg must be in [0, 90), not {}", u.min_view_elevation_deg));
        }
        if !(0.0 < m.swath_half_angle_deg && m.swath_half_angle_deg < 85.0) {
            return Err(format!("mbes.swath_half_angle_deg must be in (0, 85), not {}", m.swath_half_angle_deg));
        }
        if !(0.0..=45.0).contains(&m.head_tilt_deg) {
            return Err(format!("mbes.head_tilt_deg must be in [0, 45], not {}", m.head_tilt_deg));
        }
        if u.nadir_grid == 0 && u.oblique_stations == 0 {
            return Err("uav needs at least one station (nadir_grid or oblique_stations)".into());
        }
        if u.min_views == 0 || u.min_views as usize > (u.nadir_grid * u.nadir_grid + u.oblique_stations) as usize {
            return Err(format!("uav.min_views must be between 1 and the number of stations, not {}", u.min_views));
        }
        if m.tracks == 0 || m.footprint_rays == 0 {
            return Err("mbes.tracks and mbes.footprint_rays must be at least 1".into());
        }
        if !self.water_level_m.is_finite() {
            return Err("water_level_m must be finite".into());
        }
        Ok(())
    }

    /// The profile as TOML, every key with its meaning and unit as a comment.
    pub fn to_toml(&self) -> String {
        let body = toml::to_string_pretty(self).unwrap_or_default();
        let mut out = String::from(
            "# blockscan sensor profile (`blockscan synth --profile FILE`). Keys left out keep the\n\
             # defaults shown here (`blockscan synth --print-profile`). Densities are points per m² of\n\
             # occupied plan area (1 m cells), as `blockscan info` reports them.\n",
        );
        let mut section = "";
        for line in body.lines() {
            if let Some(name) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
                section = if name == "uav" { "uav" } else { "mbes" };
                out.push_str(&format!("\n{line}  # {}\n", if section == "uav" { "UAV photogrammetry (above the water level)" } else { "multibeam echo-sounder (below the water level)" }));
                continue;
            }
            let key = line.split('=').next().unwrap_or("").trim();
            match KEY_DOCS.iter().find(|(sec, k, _)| *k == key && (sec.is_empty() || *sec == section)) {
                Some((_, _, doc)) if !key.is_empty() => out.push_str(&format!("{line:<32} # {doc}\n")),
                _ if line.trim().is_empty() => {}
                _ => {
                    out.push_str(line);
                    out.push('\n');
                }
            }
        }
        out
    }
}

/// One-line meaning and unit of every profile key, for [`SensorProfile::to_toml`].
const KEY_DOCS: &[(&str, &str, &str)] = &[
    ("", "water_level_m", "water level, scene z (m)"),
    ("uav", "density_per_m2", "target mean density (points/m²)"),
    ("uav", "noise_sigma_m", "σ of the isotropic Gaussian noise (m)"),
    ("uav", "outlier_fraction", "share of mismatched points"),
    ("uav", "outlier_range_m", "largest mismatch along the viewing ray (m)"),
    ("uav", "altitude_m", "flying height above the water level (m)"),
    ("uav", "nadir_grid", "nadir stations per plan axis (grid)"),
    ("uav", "oblique_stations", "oblique stations on a ring"),
    ("uav", "oblique_tilt_deg", "tilt of the oblique views from the vertical (°)"),
    ("uav", "min_view_elevation_deg", "smallest angle between a view ray and the surface (°)"),
    ("uav", "min_views", "stations that must see a point"),
    ("uav", "oversample", "rays cast per kept point before thinning"),
    ("uav", "hole_fraction", "share of the area where stereo fails (no points)"),
    ("uav", "hole_radius_m", "mean radius of a stereo hole (m)"),
    ("uav", "floating_fraction", "share of points floating off the surface along its normal"),
    ("mbes", "density_per_m2", "target mean density (points/m²)"),
    ("mbes", "noise_sigma_m", "σ of the noise at the surface (m)"),
    ("mbes", "noise_per_depth", "growth of σ per metre of depth (m/m)"),
    ("mbes", "outlier_fraction", "share of spikes"),
    ("mbes", "outlier_range_m", "largest spike along the beam (m)"),
    ("mbes", "swath_half_angle_deg", "half opening of the swath about the head axis (°)"),
    ("mbes", "head_tilt_deg", "head tilt towards the breakwater (°)"),
    ("mbes", "beam_width_deg", "beam width (°); soundings average their footprint"),
    ("mbes", "footprint_rays", "returns averaged per sounding"),
    ("mbes", "draft_m", "transducer depth below the water level (m)"),
    ("mbes", "min_track_depth_m", "ship tracks only where the water is this deep (m)"),
    ("mbes", "track_spacing_m", "spacing of the ship tracks (m)"),
    ("mbes", "tracks", "number of ship tracks"),
    ("mbes", "oversample", "soundings cast per kept point before thinning"),
    ("mbes", "track_offset_m", "σ per axis of each swath's misalignment against the others (m)"),
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_profile_is_the_default_and_documents_every_key() {
        let text = SensorProfile::default().to_toml();
        let parsed: SensorProfile = toml::from_str(&text).expect("parses");
        assert_eq!(parsed, SensorProfile::default());
        for line in text.lines().filter(|l| l.contains('=') && !l.starts_with('#')) {
            assert!(line.contains('#'), "undocumented: {line}");
        }
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/profiles/default.toml");
        if std::env::var_os("BLOCKSCAN_BLESS").is_some() {
            std::fs::write(path, &text).expect("bless");
        }
        let shipped = std::fs::read_to_string(path).expect("assets/profiles/default.toml");
        assert_eq!(shipped, text, "regenerate with BLOCKSCAN_BLESS=1 cargo test --lib profile");
    }
}
