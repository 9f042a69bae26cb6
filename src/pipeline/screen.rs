//! Type screening: which of the catalog's types a survey holds, decided on its best-seen
//! segments before every segment is fitted.
//!
//! With every catalog type a candidate, each segment is fitted as every type (about five
//! times the work of two types) and a block seen in part has more wrong types to be taken
//! for. A section's armour is built of one or two types, and its biggest segments show
//! them: the [`SCREEN_SEGMENTS`] largest segments of at least [`SCREEN_MIN_POINTS`]
//! points are fitted as every type, each fit of fitness ≥ [`SCREEN_MIN_FITNESS`] votes for
//! its type, and the types with at least [`SCREEN_MIN_SHARE`] of the votes (and
//! [`SCREEN_MIN_TYPE_VOTES`]) are
//! the candidates of the whole job, with every smaller type of their family that has a
//! vote (a section of one family often mixes two sizes, and the bigger blocks fill the
//! largest segments; a part of a big block is taken for a smaller size, not a bigger one).
//! With fewer than [`SCREEN_MIN_VOTES`] votes, or when no type reaches the bar, every type
//! stays. A type used for only a few blocks of a section is missed this way: name the
//! types (`--types`, the app's Block types menu) or turn screening off (`--all-types`).

use crate::pose::batch::{FitOptions, Segment, fit_all};
use crate::pose::PoseModel;

/// At most this many segments are screened.
pub const SCREEN_SEGMENTS: usize = 24;
/// Segments with fewer points are not screened.
pub const SCREEN_MIN_POINTS: usize = 300;
/// A screened fit votes when its fitness is at least this.
pub const SCREEN_MIN_FITNESS: f64 = 0.8;
/// A type stays when it has at least this share of the votes (and [`SCREEN_MIN_TYPE_VOTES`]).
pub const SCREEN_MIN_SHARE: f64 = 0.15;
/// A type stays on its own votes only with at least this many: two partial segments of
/// one family fit well as a small type of another (the bundled sample: DL5 2 of 12).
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
}

impl TypeScreen {
    /// One line for logs: the types kept, the votes, what was left out; `how_to_choose`
    /// tells the reader how to name the types instead.
    pub fn summary(&self, how_to_choose: &str) -> String {
        let votes: Vec<String> = self.votes.iter().filter(|(_, v)| *v > 0).map(|(t, v)| format!("{t} {v}")).collect();
        let dropped = self.votes.len() - self.kept.len();
        format!(
            "types screened on the {} largest segments: {} (votes: {}; {dropped} type(s) left out; {how_to_choose})",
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
        if w.scores.fitness >= SCREEN_MIN_FITNESS
            && let Some(v) = votes.iter_mut().find(|(t, _)| *t == w.type_name)
        {
            v.1 += 1;
        }
    }
    let kept = kept_types(&votes, family_of);
    TypeScreen { votes, screened: chosen.len(), kept }
}

/// The types that stay by their votes (see the module doc): every type when the votes
/// are too few.
pub fn kept_types(votes: &[(String, usize)], family_of: &dyn Fn(&str) -> Option<(String, f64)>) -> Vec<String> {
    let total: usize = votes.iter().map(|(_, v)| v).sum();
    if total < SCREEN_MIN_VOTES {
        return votes.iter().map(|(t, _)| t.clone()).collect();
    }
    let bar = ((SCREEN_MIN_SHARE * total as f64).ceil() as usize).max(SCREEN_MIN_TYPE_VOTES);
    if votes.iter().all(|(_, v)| *v < bar) {
        return votes.iter().map(|(t, _)| t.clone()).collect();
    }
    let strong: Vec<(String, f64)> = votes.iter().filter(|(_, v)| *v >= bar).filter_map(|(t, _)| family_of(t)).collect();
    let smaller_of_strong = |t: &str| family_of(t).is_some_and(|(f, d)| strong.iter().any(|(sf, sd)| *sf == f && *sd > d));
    votes.iter().filter(|(t, v)| *v >= bar || (*v > 0 && smaller_of_strong(t))).map(|(t, _)| t.clone()).collect()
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
    fn types_with_enough_votes_stay_with_the_smaller_voted_sizes_of_their_family() {
        let kept = kept_types(&votes(&[("TP2", 0), ("TP4", 1), ("TP8", 11), ("TP16", 1), ("DL5", 0), ("DL10", 1)]), &family);
        assert_eq!(kept, names(&["TP4", "TP8"]));
        let kept = kept_types(&votes(&[("TP4", 12), ("TP8", 9), ("TP16", 0), ("DL10", 2)]), &family);
        assert_eq!(kept, names(&["TP4", "TP8"]));
    }

    #[test]
    fn another_family_needs_its_own_share() {
        let kept = kept_types(&votes(&[("TP4", 6), ("TP8", 0), ("DL10", 4)]), &family);
        assert_eq!(kept, names(&["TP4", "DL10"]));
    }

    #[test]
    fn two_votes_of_another_family_are_not_enough() {
        let kept = kept_types(&votes(&[("TP4", 5), ("TP8", 5), ("DL5", 2)]), &family);
        assert_eq!(kept, names(&["TP4", "TP8"]));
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
