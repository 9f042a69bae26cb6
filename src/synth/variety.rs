//! Scene variety: ranges of ground, block-shape and sensor variation, read from a TOML file
//! (`blockscan synth --variety FILE`); each scene draws one value from every range with its
//! seed ([`Variety::draw`]), so that a set spans a family of worlds instead of one.
//!
//! ```toml
//! [bed]
//! kind = "rubble"              # "waves" (smooth plane waves, the default) or "rubble" (stones)
//! stone_size_h = [0.05, 0.35]  # median stone size, a fraction of the tallest block's height
//! crest_cap_m = [0.2, 0.5]     # height of a flat concrete cap on the crest (m); 0 = none
//! berm_width_h = [1.0, 2.0]    # width of a berm halfway up the slope, in block heights; 0 = none
//!
//! [shape]
//! proportion_jitter = 0.10     # each proportion of a parametric block × a factor in 1 ± this
//! wear_h = [0.0, 0.02]         # edges worn by up to this depth (fraction of the height)
//! defects = [0, 3]             # casting defects (dents) per block
//! defect_depth_h = [0.005, 0.02]
//!
//! [sensor]                     # any key of the sensor profile, "table.key" = [low, high]
//! "uav.noise_sigma_m" = [0.005, 0.03]
//! "mbes.beam_width_deg" = [0.5, 3.0]
//! ```

use super::profile::SensorProfile;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// What the under-layer is made of.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BedKind {
    /// Smooth plane waves of the section's roughness amplitude.
    #[default]
    Waves,
    /// Faceted stones on the section's profile.
    Rubble,
}

/// Ranges of the ground.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BedVariety {
    /// Under-layer kind.
    pub kind: BedKind,
    /// Median stone size of a rubble bed, as a fraction of the tallest block's height.
    pub stone_size_h: [f64; 2],
    /// Height of a flat concrete cap on the crest (m); 0 = no cap.
    pub crest_cap_m: [f64; 2],
    /// Width of a berm halfway up the slope, in heights of the tallest block; 0 = no berm.
    pub berm_width_h: [f64; 2],
}

impl Default for BedVariety {
    fn default() -> Self {
        BedVariety { kind: BedKind::Waves, stone_size_h: [0.15, 0.15], crest_cap_m: [0.0, 0.0], berm_width_h: [0.0, 0.0] }
    }
}

/// Ranges of the blocks' shapes (the catalog's types as cast, not as drawn).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ShapeVariety {
    /// Each proportion of a parametric family (tetrapod, dolos) is multiplied by a factor
    /// drawn in 1 ± this, once per type and scene (one mould per site).
    pub proportion_jitter: f64,
    /// Depth to which edges are worn (fraction of the block height), per type and scene.
    pub wear_h: [f64; 2],
    /// Casting defects (smooth dents) per block.
    pub defects: [u32; 2],
    /// Depth of a defect (fraction of the block height).
    pub defect_depth_h: [f64; 2],
}

/// Ranges of every kind of variation; every range defaults to "none".
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Variety {
    /// Ground.
    pub bed: BedVariety,
    /// Block shapes.
    pub shape: ShapeVariety,
    /// Sensor profile keys (`"uav.noise_sigma_m"`, `"water_level_m"`) with the range each
    /// scene draws its value from, uniformly; integer keys are rounded.
    pub sensor: BTreeMap<String, [f64; 2]>,
}

/// A variety file that could not be used.
#[derive(Debug, thiserror::Error)]
pub enum VarietyError {
    /// Unreadable file.
    #[error("{path}: {cause}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        cause: std::io::Error,
    },
    /// Bad TOML, an unknown key or a value out of range.
    #[error("{path}: {message}")]
    Invalid {
        /// The file.
        path: String,
        /// What is wrong, naming the key.
        message: String,
    },
}

/// One scene's draw from a [`Variety`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct VarietyDraw {
    /// Under-layer kind.
    pub bed: BedKind,
    /// Median stone size (fraction of the tallest block's height).
    pub stone_size_h: f64,
    /// Crest cap height (m; 0 none).
    pub crest_cap_m: f64,
    /// Berm width (block heights; 0 none).
    pub berm_width_h: f64,
    /// Proportion factors of the parametric blocks, per configured type, in order.
    pub proportions: Vec<Vec<f64>>,
    /// Edge wear depth per configured type (fraction of the height).
    pub wear_h: Vec<f64>,
    /// Defects per block: count range and depth range, drawn per block at casting.
    pub defects: [u32; 2],
    /// Defect depth range (fraction of the height).
    pub defect_depth_h: [f64; 2],
    /// The sensor values drawn, by key.
    pub sensor: BTreeMap<String, f64>,
}

/// Number of proportion factors drawn per type (the most any parametric family uses).
pub const PROPORTION_FACTORS: usize = 4;

fn draw_range(rng: &mut ChaCha8Rng, [a, b]: [f64; 2]) -> f64 {
    if b > a { rng.random_range(a..b) } else { a }
}

impl Variety {
    /// Reads a variety file and checks every value.
    pub fn read(path: &Path) -> Result<Variety, VarietyError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|cause| VarietyError::Io { path: name.clone(), cause })?;
        let variety: Variety =
            toml::from_str(&text).map_err(|e| VarietyError::Invalid { path: name.clone(), message: e.to_string() })?;
        variety.validate().map_err(|message| VarietyError::Invalid { path: name, message })?;
        Ok(variety)
    }

    /// True when nothing varies (the scenes are those of the plain configuration).
    pub fn is_none(&self) -> bool {
        *self == Variety::default()
    }

    /// Checks the ranges; `Err` names the key.
    pub fn validate(&self) -> Result<(), String> {
        let ranges = [
            ("bed.stone_size_h", self.bed.stone_size_h, 0.01, 1.0),
            ("bed.crest_cap_m", self.bed.crest_cap_m, 0.0, 5.0),
            ("bed.berm_width_h", self.bed.berm_width_h, 0.0, 10.0),
            ("shape.wear_h", self.shape.wear_h, 0.0, 0.1),
            ("shape.defect_depth_h", self.shape.defect_depth_h, 0.0, 0.1),
        ];
        for (key, [a, b], lo, hi) in ranges {
            if !(a.is_finite() && b.is_finite() && a >= lo && b <= hi && a <= b) {
                return Err(format!("{key} = [{a}, {b}] must be an increasing range within [{lo}, {hi}]"));
            }
        }
        let j = self.shape.proportion_jitter;
        if !(j.is_finite() && (0.0..=0.3).contains(&j)) {
            return Err(format!("shape.proportion_jitter = {j} must be within [0, 0.3]"));
        }
        let [d0, d1] = self.shape.defects;
        if d0 > d1 || d1 > 20 {
            return Err(format!("shape.defects = [{d0}, {d1}] must be an increasing range within [0, 20]"));
        }
        let base = SensorProfile::default();
        for (key, &[a, b]) in &self.sensor {
            if !(a.is_finite() && b.is_finite() && a <= b) {
                return Err(format!("sensor.\"{key}\" = [{a}, {b}] must be an increasing range"));
            }
            for v in [a, b] {
                let mut p = base.clone();
                set_profile_key(&mut p, key, v).map_err(|m| format!("sensor.\"{key}\": {m}"))?;
                p.validate().map_err(|m| format!("sensor.\"{key}\" = [{a}, {b}]: {m}"))?;
            }
        }
        Ok(())
    }

    /// The draw of the scene with this seed, for `types` configured types; `profile` gets
    /// the drawn sensor values.
    pub fn draw(&self, seed: u64, types: usize, profile: &mut SensorProfile) -> Result<VarietyDraw, String> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x7A21_E7E5);
        let j = self.shape.proportion_jitter;
        let proportions = (0..types)
            .map(|_| (0..PROPORTION_FACTORS).map(|_| if j > 0.0 { rng.random_range(1.0 - j..1.0 + j) } else { 1.0 }).collect())
            .collect();
        let wear_h = (0..types).map(|_| draw_range(&mut rng, self.shape.wear_h)).collect();
        let draw = VarietyDraw {
            bed: self.bed.kind,
            stone_size_h: draw_range(&mut rng, self.bed.stone_size_h),
            crest_cap_m: draw_range(&mut rng, self.bed.crest_cap_m),
            berm_width_h: draw_range(&mut rng, self.bed.berm_width_h),
            proportions,
            wear_h,
            defects: self.shape.defects,
            defect_depth_h: self.shape.defect_depth_h,
            sensor: self.sensor.iter().map(|(k, &r)| (k.clone(), draw_range(&mut rng, r))).collect(),
        };
        for (key, &v) in &draw.sensor {
            set_profile_key(profile, key, v)?;
        }
        profile.validate()?;
        Ok(draw)
    }
}

impl VarietyDraw {
    /// True when the blocks are cast exactly as the catalog draws them.
    pub fn shapes_nominal(&self) -> bool {
        self.proportions.iter().flatten().all(|&f| f == 1.0) && self.wear_h.iter().all(|&w| w == 0.0) && self.defects[1] == 0
    }
}

/// Sets one key (`"uav.noise_sigma_m"`, `"water_level_m"`) of a sensor profile.
pub fn set_profile_key(profile: &mut SensorProfile, key: &str, value: f64) -> Result<(), String> {
    let mut root = toml::Value::try_from(&*profile).map_err(|e| e.to_string())?;
    let mut slot = &mut root;
    for part in key.split('.') {
        slot = slot
            .as_table_mut()
            .and_then(|t| t.get_mut(part))
            .ok_or_else(|| format!("{key:?} is not a key of the sensor profile (see `blockscan synth --print-profile`)"))?;
    }
    *slot = match slot {
        toml::Value::Integer(_) => toml::Value::Integer(value.round().max(0.0) as i64),
        toml::Value::Float(_) => toml::Value::Float(value),
        _ => return Err(format!("{key:?} is a table, not a number")),
    };
    *profile = root.try_into().map_err(|e: toml::de::Error| e.to_string())?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_draw_is_seeded_and_sets_the_profile() {
        let v: Variety = toml::from_str(
            "[bed]\nkind = \"rubble\"\nstone_size_h = [0.05, 0.35]\n[shape]\nproportion_jitter = 0.1\n[sensor]\n\"uav.noise_sigma_m\" = [0.005, 0.03]\n\"mbes.tracks\" = [2, 4]\n",
        )
        .expect("parses");
        v.validate().expect("valid");
        let mut a = SensorProfile::default();
        let mut b = SensorProfile::default();
        let da = v.draw(7, 2, &mut a).expect("draws");
        let db = v.draw(7, 2, &mut b).expect("draws");
        assert_eq!(da, db);
        assert_eq!(a, b);
        assert!((0.005..0.03).contains(&a.uav.noise_sigma_m));
        assert!((2..=4).contains(&a.mbes.tracks));
        assert!((0.05..0.35).contains(&da.stone_size_h));
        assert_eq!(da.proportions.len(), 2);
        assert!(da.proportions.iter().flatten().all(|f| (0.9..1.1).contains(f)));
        assert!(!da.shapes_nominal());
    }

    #[test]
    fn bad_keys_and_ranges_are_named() {
        let v: Variety = toml::from_str("[sensor]\n\"uav.noise\" = [0.0, 1.0]\n").expect("parses");
        assert!(v.validate().unwrap_err().contains("uav.noise"));
        let v: Variety = toml::from_str("[sensor]\n\"uav.density_per_m2\" = [-5.0, 1.0]\n").expect("parses");
        assert!(v.validate().unwrap_err().contains("density_per_m2"));
        let v: Variety = toml::from_str("[bed]\nstone_size_h = [0.3, 0.1]\n").expect("parses");
        assert!(v.validate().unwrap_err().contains("bed.stone_size_h"));
        assert!(toml::from_str::<Variety>("[bed]\nstones = 3\n").is_err());
        assert!(Variety::default().is_none());
    }
}
