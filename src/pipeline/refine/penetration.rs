//! How far two posed blocks run into each other's solids.

use crate::pose::model::Side;
use crate::pose::PoseModel;
use super::Fitted;

/// The larger of the shares of `a`'s model points inside `b`'s posed solid and of `b`'s
/// inside `a`'s, deeper than `depth_rel` × the diameter of the block entered; 0 for blocks
/// too far apart to touch.
pub fn mutual_penetration(models: &[&PoseModel], a: &Fitted, b: &Fitted, depth_rel: f32) -> f32 {
    let (Some(ma), Some(mb)) = (models.get(a.model), models.get(b.model)) else { return 0.0 };
    if a.position().distance(b.position()) as f32 > ma.radius + mb.radius {
        return 0.0;
    }
    penetration(ma, a, mb, b, depth_rel).max(penetration(mb, b, ma, a, depth_rel))
}

/// Share of `a`'s model points (posed) inside `b`'s posed solid deeper than `depth_rel` ×
/// `b`'s diameter.
pub(super) fn penetration(ma: &PoseModel, a: &Fitted, mb: &PoseModel, b: &Fitted, depth_rel: f32) -> f32 {
    if ma.points.is_empty() {
        return 0.0;
    }
    let (ra, ta) = (a.rotation(), a.position());
    let (rb_t, tb) = (b.rotation().transpose(), b.position());
    let depth = depth_rel * mb.diameter;
    let inside = ma
        .points
        .iter()
        .filter(|&&q| {
            let world = ra * q.as_dvec3() + ta;
            let in_b = (rb_t * (world - tb)).as_vec3();
            mb.surface.side(in_b, depth) == Side::Inside
        })
        .count();
    inside as f32 / ma.points.len() as f32
}
