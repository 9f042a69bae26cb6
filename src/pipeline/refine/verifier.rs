//! Step 2's learned decision: the probability that a judged block is a real block at its
//! position, from what step 2 measures of it — a logistic regression trained on synthetic
//! fits labelled by the truth (`scripts/verifier_data.py`, `scripts/fit_verifier.py`).
//! Where [`super::RefineParams::verify`] is set it stands in for the hand rules on free
//! space, points inside, flatness and the segmentation's block call; the rules on
//! duplicates and interpenetration stay.

use serde::Deserialize;
use std::path::Path;
use std::sync::OnceLock;

/// The format tag of verifier files.
pub const VERIFIER_FORMAT: &str = "blockscan-verifier/1";

/// The verifier built into blockscan.
const BUILTIN: &str = include_str!("../../../assets/models/verifier.toml");

/// What step 2 measures of a judged block, as the verifier reads it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Evidence {
    /// The pose fit's fitness (share of the model's visible samples with a survey point near).
    pub fitness: f64,
    /// Thickness of the explained points (× the block's flatness scale).
    pub thickness: f64,
    /// Observed points inside the solid per explained point.
    pub inside_share: f64,
    /// Share of the surface in observed free space.
    pub free: f64,
    /// Share of the explained points the segmentation calls block points.
    pub foreground_share: f64,
    /// Share of the explained points that are MBES soundings.
    pub mbes_share: f64,
}

impl Evidence {
    fn feature(&self, name: &str) -> Option<f64> {
        Some(match name {
            "fitness" => self.fitness,
            "log_thickness" => (self.thickness.max(0.0) + 0.005).ln(),
            "inside" => self.inside_share,
            "free" => self.free,
            "foreground" => self.foreground_share,
            "mbes" => self.mbes_share,
            _ => return None,
        })
    }
}

/// A logistic regression over standardised [`Evidence`] features.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Verifier {
    /// Always [`VERIFIER_FORMAT`].
    pub format: String,
    /// Feature names, in the order of the vectors below.
    pub features: Vec<String>,
    /// Mean of each feature over the training candidates.
    pub mean: Vec<f64>,
    /// Standard deviation of each feature over the training candidates.
    pub scale: Vec<f64>,
    /// Weight of each standardised feature.
    pub weights: Vec<f64>,
    /// Intercept.
    pub bias: f64,
    /// A block is accepted when its probability is at least this.
    pub threshold: f64,
}

impl Verifier {
    /// Parses and checks a verifier; `name` names the source in errors.
    pub fn parse(text: &str, name: &str) -> Result<Verifier, String> {
        let v: Verifier = toml::from_str(text).map_err(|e| format!("{name}: {e}"))?;
        if v.format != VERIFIER_FORMAT {
            return Err(format!("{name}: format {:?} is not {VERIFIER_FORMAT:?}", v.format));
        }
        let n = v.features.len();
        if v.mean.len() != n || v.scale.len() != n || v.weights.len() != n {
            return Err(format!("{name}: mean, scale and weights must have one value per feature ({n})"));
        }
        if let Some(f) = v.features.iter().find(|f| Evidence::default().feature(f).is_none()) {
            return Err(format!("{name}: unknown feature {f:?}"));
        }
        let numbers = v.mean.iter().chain(&v.weights).chain([&v.bias, &v.threshold]);
        if numbers.into_iter().any(|x| !x.is_finite()) || v.scale.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
            return Err(format!("{name}: every number must be finite and every scale positive"));
        }
        Ok(v)
    }

    /// Reads a verifier file.
    pub fn read(path: &Path) -> Result<Verifier, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        Verifier::parse(&text, &path.display().to_string())
    }

    /// The verifier built into blockscan, or the file `BLOCKSCAN_VERIFIER` names (for
    /// experiments; a bad file falls back to the built-in one, saying so once).
    pub fn builtin() -> &'static Verifier {
        static VERIFIER: OnceLock<Verifier> = OnceLock::new();
        VERIFIER.get_or_init(|| {
            let builtin = || Verifier::parse(BUILTIN, "built-in verifier").unwrap_or_else(|_| Verifier::permissive());
            match std::env::var_os("BLOCKSCAN_VERIFIER") {
                Some(p) => Verifier::read(Path::new(&p)).unwrap_or_else(|e| {
                    eprintln!("warning: {e}; using the built-in verifier");
                    builtin()
                }),
                None => builtin(),
            }
        })
    }

    /// A verifier that accepts everything (what a build with a broken built-in file falls back to).
    fn permissive() -> Verifier {
        Verifier { format: VERIFIER_FORMAT.into(), features: vec![], mean: vec![], scale: vec![], weights: vec![], bias: 10.0, threshold: 0.5 }
    }

    /// Probability that the judged block is real.
    pub fn probability(&self, e: &Evidence) -> f64 {
        let z = self.features.iter().enumerate().fold(self.bias, |z, (k, f)| {
            let x = e.feature(f).unwrap_or(0.0);
            z + self.weights[k] * (x - self.mean[k]) / self.scale[k]
        });
        1.0 / (1.0 + (-z).exp())
    }

    /// Whether the judged block is accepted.
    pub fn accepts(&self, e: &Evidence) -> bool {
        self.probability(e) >= self.threshold
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_built_in_verifier_parses_and_separates_a_block_from_a_flat_fit() {
        let v = Verifier::parse(BUILTIN, "built-in").expect("valid");
        let block = Evidence { fitness: 0.8, thickness: 0.22, inside_share: 0.006, free: 0.0, foreground_share: 1.0, mbes_share: 0.0 };
        let flat = Evidence { fitness: 0.35, thickness: 0.03, inside_share: 0.04, free: 0.0, foreground_share: 1.0, mbes_share: 0.0 };
        assert!(v.accepts(&block), "{}", v.probability(&block));
        assert!(!v.accepts(&flat), "{}", v.probability(&flat));
    }

    #[test]
    fn bad_files_are_named() {
        assert!(Verifier::parse("format = \"x\"", "f.toml").unwrap_err().contains("f.toml"));
        let text = BUILTIN.replace("\"fitness\"", "\"colour\"");
        assert!(Verifier::parse(&text, "g.toml").unwrap_err().contains("colour"));
    }
}
