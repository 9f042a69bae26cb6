//! After the last round: a block seen mostly by MBES turned half a step about a symmetry
//! axis of its type where the turn explains its points as well and frees the neighbours.

use crate::geom::rotation::rotation_about;
use crate::geom::symmetry::SymmetryGroup;
use crate::pose::PoseModel;
use glam::DMat3;
use rayon::prelude::*;
use std::f64::consts::PI;
use super::Fitted;
use super::penetration::mutual_penetration;
use super::params::RefineParams;
use super::survey::Survey;

/// The half-step turns of `group` (block frame): about each axis of order n ≥ 3, a turn by
/// π/n. For a tetrapod, 60° about each leg: the leg stays and the other three swing into
/// the gaps between them.
pub fn half_turns(group: &SymmetryGroup) -> Vec<DMat3> {
    group.axes().into_iter().filter(|&(_, n)| n >= 3).map(|(axis, n)| rotation_about(axis, PI / f64::from(n))).collect()
}

/// [`RefineParams::untangle`]: each block seen mostly by MBES that one of its
/// [`half_turns`] explains as well (evidence at least [`UNTANGLE_TIE`] × its own, no more
/// observed surface inside than allowed) is turned when the turned solid runs clearly less
/// into the other blocks: by [`UNTANGLE_MARGIN`] less and at most half as much (shares of
/// model points inside, summed over the blocks it enters); of several such turns, the one
/// that enters least. A block seen from above on one leg is explained as well with its
/// hidden legs in the gaps between where they are; its neighbours' solids tell the two
/// apart, not its points.
pub(super) fn untangle(survey: &Survey, models: &[&PoseModel], blocks: &mut [Fitted], p: &RefineParams) {
    let debug = std::env::var_os("BLOCKSCAN_DEBUG_UNTANGLE").is_some();
    // How far a pose of block `k` runs into the other blocks.
    let entering = |blocks: &[Fitted], k: usize, f: &Fitted| -> f32 {
        blocks.iter().enumerate().filter(|&(j, _)| j != k).map(|(_, b)| mutual_penetration(models, f, b, p.penetration_depth_rel)).sum()
    };
    // The turns that explain a block's points as well (its own points only: in parallel).
    let ties: Vec<Vec<Fitted>> = blocks.par_iter().map(|f| tied_turns(survey, models, f, p)).collect();
    // Which turn frees the neighbours: in block order, each decision seeing the earlier ones.
    for (k, turns) in ties.into_iter().enumerate() {
        if turns.is_empty() {
            continue;
        }
        let own_entering = entering(blocks, k, &blocks[k]);
        let mut best: Option<(Fitted, f32)> = None;
        for turned in turns {
            let e = entering(blocks, k, &turned);
            if debug {
                let (w, r) = (blocks[k].position(), turned.rotation());
                eprintln!("untangle: block {} at ({:.2}, {:.2}, {:.2}) entering {own_entering:.3} | turned entering {e:.3} rot {:?}", blocks[k].id, w.x, w.y, w.z, r.to_cols_array());
            }
            let clearly_less = e + UNTANGLE_MARGIN < own_entering && e <= 0.5 * own_entering;
            if clearly_less && best.as_ref().is_none_or(|b| e < b.1) {
                best = Some((turned, e));
            }
        }
        if let Some((turned, _)) = best {
            blocks[k] = turned;
        }
    }
}

/// The [`half_turns`] of a block seen mostly by MBES that explain its points as well:
/// evidence at least [`UNTANGLE_TIE`] × its own, no more observed surface inside than allowed.
fn tied_turns(survey: &Survey, models: &[&PoseModel], f: &Fitted, p: &RefineParams) -> Vec<Fitted> {
    let Some(model) = models.get(f.model) else { return Vec::new() };
    let (own, own_inside) = survey.explained_and_inside(model, f.rotation(), f.position(), p);
    if !survey.mostly_mbes(&own) {
        return Vec::new();
    }
    let own_evidence = survey.evidence(&own, own_inside, p);
    let mut out = Vec::new();
    for h in half_turns(&model.symmetry) {
        let mut turned = f.clone();
        let w = turned.fit.best.min(turned.fit.fits.len().saturating_sub(1));
        let Some(t) = turned.fit.fits.get_mut(w) else { continue };
        t.rotation = model.symmetry.canonical(t.rotation * h);
        let (explained, inside) = survey.explained_and_inside(model, turned.rotation(), turned.position(), p);
        if survey.evidence(&explained, inside, p) >= UNTANGLE_TIE * own_evidence && p.inside_allowed(inside, explained.len()) {
            out.push(turned);
        }
    }
    out
}

/// A turned block explains its points as well when its evidence is at least this share of the block's.
pub const UNTANGLE_TIE: f32 = 0.97;
/// … and it replaces the block when it enters the other blocks by at least this much less (shares of model points).
pub const UNTANGLE_MARGIN: f32 = 0.01;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::symmetry::tetrahedral_axes;

    #[test]
    fn a_tetrapods_half_turns_are_sixty_degrees_about_its_legs() {
        let turns = half_turns(&SymmetryGroup::tetrahedral());
        assert_eq!(turns.len(), 4);
        let legs = tetrahedral_axes();
        for h in &turns {
            let angle = ((h.x_axis.x + h.y_axis.y + h.z_axis.z - 1.0) / 2.0).clamp(-1.0, 1.0).acos();
            assert!((angle.to_degrees() - 60.0).abs() < 1e-6, "{}", angle.to_degrees());
            // One leg stays where it is; no turn is a symmetry of the block.
            assert!(legs.iter().any(|&l| (*h * l).distance(l) < 1e-9));
            assert!(!SymmetryGroup::tetrahedral().contains(*h));
        }
    }

    #[test]
    fn groups_without_axes_of_order_three_have_no_half_turns() {
        assert!(half_turns(&SymmetryGroup::identity()).is_empty());
        assert!(half_turns(&SymmetryGroup::d2()).is_empty());
    }
}
