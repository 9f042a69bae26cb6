//! Type screening: which of the catalog's types a survey holds, decided on its best-seen
//! segments before every segment is fitted.
//!
//! With every catalog type a candidate, each segment is fitted as every type (about five
//! times the work of two types) and a block seen in part has more wrong types to be taken
//! for. A section's armour is built of one or two types, and its biggest segments show
//! them: the [`SCREEN_SEGMENTS`] largest segments of at least [`SCREEN_MIN_POINTS`]
//! points are fitted as every type, each votes for the type it fits best (whatever that
//! fitness: a noisier survey fits every type worse, and a bar on fitness would silence the
//! votes of a family seen mostly by the noisier sensor), and a *family* stays when its
//! types have together at least [`SCREEN_MIN_SHARE`] of the votes (and [`SCREEN_MIN_TYPE_VOTES`]). Of a family that stays, every size from the
//! one below its smallest voted size up to its largest voted size is a candidate of the whole
//! job: a section of one family often mixes sizes, the bigger blocks fill the largest
//! segments, and the smaller ones may get no vote at all. With fewer than
//! [`SCREEN_MIN_VOTES`] votes, or when no family reaches the bar, every type stays. The
//! summary names every type left out with its family's votes; a family used for only a few
//! blocks of a section is missed this way: name the types (`--types`, the app's Block types
//! menu) or turn screening off (`--all-types`).

use crate::pose::batch::{FitOptions, Segment, fit_all};
use crate::pose::PoseModel;

/// At most this many segments are screened.
pub const SCREEN_SEGMENTS: usize = 24;
/// Segments with fewer points are not screened.
pub const SCREEN_MIN_POINTS: usize = 300;
/// A family stays when its types have at least this share of the votes (and [`SCREEN_MIN_TYPE_VOTES`]).
pub const SCREEN_MIN_SHARE: f64 = 0.15;
/// A family stays only with at least this many votes: two partial segments of one family
/// fit well as a small type of another (the bundled sample: DL5 2 of 12).
pub const SCREEN_MIN_TYPE_VOTES: usize = 3;
/// With fewer votes than this, screening keeps every type.
pub const SCREEN_MIN_VOTES: usize = 4;

/// What screening found.
#[derive(Clone, Debug, PartialEq)]
pub struct TypeScreen {
    /// Votes per candidate type (candidate order; types without votes too).
    pub votes: Vec<(String, usize)>,
    /// Segments fitted.
    pub screened: usize,
    /// The types that stay, in candidate order.
    pub kept: Vec<String>,
    /// Votes per family, in order of first appearance among the candidates.
    pub family_votes: Vec<(String, usize)>,
    /// Votes a family needed to stay (0 when too few votes left every type in).
    pub bar: usize,
}

impl TypeScreen {
    /// One line for logs: the types kept, the votes, what was left out; `how_to_choose`
    /// tells the reader how to name the types instead.
    pub fn summary(&self, how_to_choose: &str) -> String {
        let votes: Vec<String> = self.votes.iter().filter(|(_, v)| *v > 0).map(|(t, v)| format!("{t} {v}")).collect();
        let left_out: Vec<&str> = self.votes.iter().map(|(t, _)| t.as_str()).filter(|t| !self.kept.iter().any(|k| k == t)).collect();
        let families: Vec<String> = self.family_votes.iter().map(|(f, v)| format!("{f} {v}")).collect();
        let why = if left_out.is_empty() {
            "none left out".to_string()
        } else {
            format!("left out: {} (family votes {}, a family needs {})", left_out.join(", "), families.join(", "), self.bar)
        };
        format!(
            "types screened on the {} largest segments: {} (votes: {}; {why}; {how_to_choose})",
            self.screened,
            self.kept.join(", "),
            if votes.is_empty() { "none".to_string() } else { votes.join(", ") }
        )
    }
}

/// Screens `segments` against `candidates` (see the module doc). Deterministic: the
/// segments are taken by size (ties by id) and fitted with `options`' seed; `family_of`
/// gives a type's family and diameter.
pub fn screen_types(segments: &[Segment], candidates: &[&PoseModel], options: &FitOptions, family_of: &dyn Fn(&str) -> Option<(String, f64)>) -> TypeScreen {
    let mut order: Vec<&Segment> = segments.iter().filter(|s| s.points.len() >= SCREEN_MIN_POINTS).collect();
    order.sort_by(|a, b| b.points.len().cmp(&a.points.len()).then(a.id.cmp(&b.id)));
    order.truncate(SCREEN_SEGMENTS);
    let chosen: Vec<Segment> = order.into_iter().cloned().collect();
    let (fits, _) = fit_all(&chosen, candidates, options, false);
    let mut votes: Vec<(String, usize)> = candidates.iter().map(|m| (m.type_name.clone(), 0)).collect();
    for fit in fits.iter().flatten() {
        // The type of the highest fitness, not the fit's winner: the winner's score counts
        // the surface a type should show without modelling occlusion by neighbours, which
        // favours a smaller type inside a big block seen in part.
        let Some(w) = fit.fits.iter().max_by(|a, b| a.scores.fitness.total_cmp(&b.scores.fitness).then(a.scores.score.total_cmp(&b.scores.score))) else { continue };
        if let Some(v) = votes.iter_mut().find(|(t, _)| *t == w.type_name) {
            v.1 += 1;
        }
    }
    let kept = kept_types(&votes, family_of);
    let (family_votes, bar) = families_and_bar(&votes, family_of);
    TypeScreen { votes, screened: chosen.len(), kept, family_votes, bar }
}

/// Votes per family, in order of first appearance, and the bar a family must reach (0 when
/// the votes are too few to screen on).
fn families_and_bar(votes: &[(String, usize)], family_of: &dyn Fn(&str) -> Option<(String, f64)>) -> (Vec<(String, usize)>, usize) {
    let total: usize = votes.iter().map(|(_, v)| v).sum();
    let bar = ((SCREEN_MIN_SHARE * total as f64).ceil() as usize).max(SCREEN_MIN_TYPE_VOTES);
    let mut families: Vec<(String, usize)> = Vec::new();
    for (t, v) in votes {
        let f = family_of(t).map_or_else(|| t.clone(), |(f, _)| f);
        match families.iter_mut().find(|(g, _)| *g == f) {
            Some(e) => e.1 += v,
            None => families.push((f, *v)),
        }
    }
    (families, if total < SCREEN_MIN_VOTES { 0 } else { bar })
}

/// The types that stay by their votes (see the module doc): every type when the votes
/// are too few.
pub fn kept_types(votes: &[(String, usize)], family_of: &dyn Fn(&str) -> Option<(String, f64)>) -> Vec<String> {
    let every = || votes.iter().map(|(t, _)| t.clone()).collect();
    let (families, bar) = families_and_bar(votes, family_of);
    if bar == 0 || families.iter().all(|(_, v)| *v < bar) {
        return every();
    }
    let family = |t: &str| family_of(t).unwrap_or_else(|| (t.to_string(), 0.0));
    // The sizes (diameters) a family that stays keeps: from the one below its smallest voted size to its largest.
    let span = |f: &str| -> Option<(f64, f64)> {
        families.iter().find(|(g, v)| g == f && *v >= bar)?;
        let sizes: Vec<(f64, usize)> = votes.iter().map(|(t, v)| (family(t), *v)).filter(|((g, _), _)| g == f).map(|((_, d), v)| (d, v)).collect();
        let voted = sizes.iter().filter(|(_, v)| *v > 0).map(|(d, _)| *d);
        let smallest = voted.clone().fold(f64::INFINITY, f64::min);
        let largest = voted.fold(f64::NEG_INFINITY, f64::max);
        let below = sizes.iter().map(|(d, _)| *d).filter(|&d| d < smallest).fold(f64::NEG_INFINITY, f64::max);
        Some((if below.is_finite() { below } else { smallest }, largest))
    };
    votes
        .iter()
        .filter(|(t, _)| {
            let (f, d) = family(t);
            span(&f).is_some_and(|(lo, hi)| d >= lo && d <= hi)
        })
        .map(|(t, _)| t.clone())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn votes(v: &[(&str, usize)]) -> Vec<(String, usize)> {
        v.iter().map(|(t, n)| (t.to_string(), *n)).collect()
    }

    fn family(t: &str) -> Option<(String, f64)> {
        let size: f64 = t.trim_start_matches(char::is_alphabetic).parse().ok()?;
        Some((if t.starts_with("TP") { "tetrapod" } else { "dolos" }.to_string(), size))
    }

    fn names(v: &[&str]) -> Vec<String> {
        v.iter().map(|t| t.to_string()).collect()
    }

    #[test]
    fn a_family_that_stays_keeps_its_voted_sizes_and_the_one_below() {
        let kept = kept_types(&votes(&[("TP2", 0), ("TP4", 1), ("TP8", 11), ("TP16", 1), ("DL5", 0), ("DL10", 1)]), &family);
        assert_eq!(kept, names(&["TP2", "TP4", "TP8", "TP16"]));
        let kept = kept_types(&votes(&[("TP2", 0), ("TP4", 12), ("TP8", 9), ("TP16", 0), ("DL10", 2)]), &family);
        assert_eq!(kept, names(&["TP2", "TP4", "TP8"]));
        // The bigger size alone voted: the smaller one competes too.
        let kept = kept_types(&votes(&[("TP4", 0), ("TP8", 10), ("TP16", 0), ("DL5", 0), ("DL10", 0)]), &family);
        assert_eq!(kept, names(&["TP4", "TP8"]));
    }

    #[test]
    fn a_family_stays_on_its_types_votes_together() {
        // TP8 2 + TP16 1 = 3: the family reaches the bar though no size does alone.
        let kept = kept_types(&votes(&[("TP4", 0), ("TP8", 2), ("TP16", 1), ("DL5", 1), ("DL10", 3)]), &family);
        assert_eq!(kept, names(&["TP4", "TP8", "TP16", "DL5", "DL10"]));
    }

    #[test]
    fn two_votes_of_another_family_are_not_enough() {
        let kept = kept_types(&votes(&[("TP4", 5), ("TP8", 5), ("DL5", 2)]), &family);
        assert_eq!(kept, names(&["TP4", "TP8"]));
    }

    #[test]
    fn the_summary_names_what_was_left_out_and_why() {
        let v = votes(&[("TP4", 5), ("TP8", 5), ("DL5", 2)]);
        let kept = kept_types(&v, &family);
        let (family_votes, bar) = families_and_bar(&v, &family);
        let s = TypeScreen { votes: v, screened: 12, kept, family_votes, bar }.summary("x");
        assert!(s.contains("left out: DL5") && s.contains("dolos 2") && s.contains("needs 3"), "{s}");
    }

    #[test]
    fn too_few_votes_keep_every_type() {
        let kept = kept_types(&votes(&[("TP4", 2), ("TP8", 1), ("DL10", 0)]), &family);
        assert_eq!(kept.len(), 3);
        // Votes spread so thin that no type reaches the bar: nothing is ruled out.
        let kept = kept_types(&votes(&[("TP4", 2), ("TP8", 2), ("DL5", 2), ("DL10", 2)]), &family);
        assert_eq!(kept.len(), 4);
    }
}
