//! Placement checks of a stacking plan: which blocks touch which (parry, on the posed
//! meshes), whether a block rests on at least two others or the ground, how far each block
//! stands outside the design profile, and the packing density per stretch of chainage
//! against the design's packing (or the catalog's nominal).

use crate::catalog::Catalog;
use crate::design::Design;
use crate::geom::overlap::solid;
use crate::plan::Plan;
use glam::{DVec2, DVec3, Vec3};
use kiddo::ImmutableKdTree;
use parry3d::query::PointQuery;
use std::collections::HashMap;

/// Blocks whose surfaces come this close are in contact (m).
pub const CONTACT_GAP_M: f64 = 0.03;
/// A survey point not on any block within this distance of a block's lower surface is
/// ground the block rests on (m).
pub const GROUND_GAP_M: f64 = 0.10;
/// A block needs at least this many supports (blocks below-ish or the ground) to be stable.
pub const MIN_SUPPORTS: usize = 2;
/// Surface samples of each block used for contacts (every k-th of the catalog's samples).
const SAMPLE_STRIDE: usize = 4;

/// The placement checks of one block.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BlockPlacement {
    /// The block's id.
    pub id: u32,
    /// Ids of the blocks it touches (within [`CONTACT_GAP_M`]).
    pub contacts: Vec<u32>,
    /// Whether survey ground lies within [`GROUND_GAP_M`] of its lower half (`None`: no
    /// survey points were given).
    pub on_ground: Option<bool>,
    /// How far its highest surface point stands above the design profile (m; negative
    /// below it), where a design is given and the block lies within its offsets.
    pub outside_profile_m: Option<f64>,
}

impl BlockPlacement {
    /// Contacts with other blocks plus the ground, when known.
    pub fn supports(&self) -> usize {
        self.contacts.len() + usize::from(self.on_ground == Some(true))
    }

    /// Whether the block has fewer than [`MIN_SUPPORTS`] supports. A block with one block
    /// contact and no survey points to tell the ground counts as stable only when
    /// `on_ground` is unknown and it has a contact (the underlayer beneath it is not seen).
    pub fn unstable(&self) -> bool {
        match self.on_ground {
            Some(_) => self.supports() < MIN_SUPPORTS,
            None => self.contacts.is_empty(),
        }
    }
}

/// Packing in one stretch of chainage.
#[derive(Clone, Debug, PartialEq)]
pub struct PackingBin {
    /// Chainage range (m).
    pub chainage: (f64, f64),
    /// Blocks whose centre lies in the stretch and within the profile's offsets.
    pub blocks: usize,
    /// Armour surface of the stretch along the design profile (m²).
    pub area_m2: f64,
    /// Σ Dn² / area of the blocks found (Dn = volume^(1/3)).
    pub packing: f64,
    /// The packing the design specifies, else the catalog's nominal for those blocks' types
    /// (area-weighted by Dn²) if the catalog gives it for every one.
    pub nominal: Option<f64>,
}

/// The checks of every block of `plan`, in plan order. `ground` are survey points (survey
/// frame) that no block explains; `None` when no clouds are open.
pub fn check_blocks(plan: &Plan, catalog: &Catalog, design: Option<&Design>, ground: Option<&[DVec3]>) -> Vec<BlockPlacement> {
    let solids: HashMap<&str, _> = catalog.blocks.iter().filter_map(|t| solid(&t.mesh.vertices, &t.mesh.triangles).map(|s| (t.name.as_str(), (t, s)))).collect();
    // Points relative to the first one, so that f32 keeps millimetres in survey coordinates.
    let ground_tree = ground.filter(|g| !g.is_empty()).and_then(|g| {
        let origin = g[0];
        let pts: Vec<[f32; 3]> = g.iter().map(|p| (*p - origin).as_vec3().to_array()).collect();
        ImmutableKdTree::<f32, 3>::new_from_slice(&pts).ok().map(|t| (origin, t))
    });
    let posed_samples = |b: &crate::plan::Block| -> Vec<DVec3> {
        let Some((t, _)) = solids.get(b.type_name.as_str()) else { return Vec::new() };
        let (r, p) = (b.rotation_matrix(), b.position_vec());
        t.samples.iter().step_by(SAMPLE_STRIDE).map(|(s, _)| r * s.as_dvec3() + p).collect()
    };
    let radius = |b: &crate::plan::Block| solids.get(b.type_name.as_str()).map_or(0.0, |(t, _)| t.mesh.radius());
    let mut out = Vec::with_capacity(plan.blocks.len());
    for (i, a) in plan.blocks.iter().enumerate() {
        let samples = posed_samples(a);
        let mut placement = BlockPlacement { id: a.id, ..Default::default() };
        for (j, b) in plan.blocks.iter().enumerate() {
            if i == j || a.position_vec().distance(b.position_vec()) > radius(a) + radius(b) + CONTACT_GAP_M {
                continue;
            }
            let Some((_, solid_b)) = solids.get(b.type_name.as_str()) else { continue };
            let (rb_t, pb) = (b.rotation_matrix().transpose(), b.position_vec());
            let touches = samples.iter().any(|s| {
                let q: Vec3 = (rb_t * (*s - pb)).as_vec3();
                let proj = solid_b.project_local_point(q, true);
                f64::from(proj.point.distance(q)) <= CONTACT_GAP_M
            });
            if touches {
                placement.contacts.push(b.id);
            }
        }
        if let Some((origin, tree)) = &ground_tree {
            // The lower half of the block's surface, by height.
            let (lo, hi) = samples.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), s| (l.min(s.z), h.max(s.z)));
            let mid = 0.5 * (lo + hi);
            let near = samples.iter().filter(|s| s.z <= mid).any(|s| {
                let q = (*s - *origin).as_vec3().to_array();
                let n = tree.query(&q).nearest_one::<kiddo::SquaredEuclidean<f32>>().execute();
                f64::from(n.distance.max(0.0)).sqrt() <= GROUND_GAP_M
            });
            placement.on_ground = Some(near);
        }
        if let Some(d) = design {
            placement.outside_profile_m = samples.iter().filter_map(|s| d.height_above_profile(*s)).reduce(f64::max);
        }
        out.push(placement);
    }
    out
}

/// Length of the design profile's armour surface across its offsets (m).
fn profile_length(design: &Design) -> f64 {
    design.profile.windows(2).map(|w| DVec2::new(w[1].0 - w[0].0, w[1].1 - w[0].1).length()).sum()
}

/// Packing density per `width_m` metres of chainage over the design stretch.
pub fn packing_by_chainage(plan: &Plan, catalog: &Catalog, design: &Design, width_m: f64) -> Vec<PackingBin> {
    let bins = design.chainage_bins(width_m);
    let across = profile_length(design);
    let mut sums = vec![(0usize, 0.0f64, 0.0f64, true); bins.len()];
    for b in &plan.blocks {
        let Some(t) = catalog.get(&b.type_name) else { continue };
        let centre = b.position_vec();
        if !design.contains_xy(centre.truncate()) {
            continue;
        }
        let (chainage, _) = design.chainage_offset(centre.truncate());
        let Some(k) = design.chainage_bin(chainage, width_m) else { continue };
        let dn2 = t.volume.cbrt().powi(2);
        let s = &mut sums[k];
        s.0 += 1;
        s.1 += dn2;
        match t.packing {
            Some(p) => s.2 += p * dn2,
            None => s.3 = false,
        }
    }
    bins.into_iter()
        .zip(sums)
        .map(|((from, to), (blocks, dn2, weighted, all_known))| {
            let area = (to - from) * across;
            PackingBin {
                chainage: (from, to),
                blocks,
                area_m2: area,
                packing: if area > 0.0 { dn2 / area } else { 0.0 },
                nominal: design.packing.or_else(|| (blocks > 0 && all_known).then(|| weighted / dn2)),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::Block;
    use glam::DMat3;

    fn catalog() -> Catalog {
        crate::shipped::catalog().expect("built-in catalog")
    }

    fn plan(blocks: &[(u32, DVec3)]) -> Plan {
        let mut p = Plan::new(DVec3::ZERO, "built-in");
        for &(id, at) in blocks {
            p.blocks.push(Block::new(id, "TP4", at, DMat3::IDENTITY));
        }
        p
    }

    #[test]
    fn touching_blocks_are_in_contact_and_far_ones_not() {
        let c = catalog();
        let d = c.get("TP4").expect("TP4").diameter;
        // Two tetrapods side by side, far enough apart that their legs clear, then pushed
        // together until they touch.
        let mut gap = d;
        let touching = loop {
            let p = plan(&[(1, DVec3::ZERO), (2, DVec3::new(gap, 0.0, 0.0))]);
            let checks = check_blocks(&p, &c, None, None);
            if !checks[0].contacts.is_empty() {
                break gap;
            }
            gap -= 0.02;
            assert!(gap > 0.0, "never touched");
        };
        assert!(touching < d);
        let far = plan(&[(1, DVec3::ZERO), (2, DVec3::new(3.0 * d, 0.0, 0.0))]);
        let checks = check_blocks(&far, &c, None, None);
        assert!(checks.iter().all(|b| b.contacts.is_empty() && b.unstable()));
        let near = plan(&[(1, DVec3::ZERO), (2, DVec3::new(touching, 0.0, 0.0))]);
        let checks = check_blocks(&near, &c, None, None);
        assert_eq!(checks[1].contacts, vec![1]);
        // With survey ground under block 1 and none under block 2: 1 rests on ground and 2.
        let low = c.get("TP4").expect("TP4").mesh.bounds().map_or(0.0, |(lo, _)| f64::from(lo.z));
        // A patch of ground just below block 1's feet, on its side away from block 2.
        let ground: Vec<DVec3> = (0..32 * 60).map(|k| DVec3::new(-1.5 + 0.05 * (k % 32) as f64, -1.5 + 0.05 * (k / 32) as f64, low - 0.02)).collect();
        let checks = check_blocks(&near, &c, None, Some(&ground));
        assert_eq!((checks[0].on_ground, checks[0].supports(), checks[0].unstable()), (Some(true), 2, false));
        assert_eq!((checks[1].on_ground, checks[1].unstable()), (Some(false), true));
    }

    #[test]
    fn height_outside_the_profile_and_packing_per_stretch() {
        let c = catalog();
        let design = Design::new(std::path::Path::new("d.toml"), [[0.0, 0.0], [10.0, 0.0]], crate::design::Side::Right, vec![(0.0, 1.0), (4.0, 1.0)], None).expect("design");
        // Offsets to the right of the axis (looking along +x) are at negative y.
        let p = plan(&[(1, DVec3::new(2.0, -2.0, 0.0)), (2, DVec3::new(7.0, -2.0, 3.0))]);
        let checks = check_blocks(&p, &c, Some(&design), None);
        let top = c.get("TP4").expect("TP4").mesh.bounds().map_or(0.0, |(_, hi)| f64::from(hi.z));
        let outside = checks[1].outside_profile_m.expect("inside the offsets");
        assert!((outside - (3.0 + top - 1.0)).abs() < 0.05, "{outside}");
        let bins = packing_by_chainage(&p, &c, &design, 5.0);
        assert_eq!(bins.len(), 2);
        assert_eq!((bins[0].blocks, bins[1].blocks), (1, 1));
        assert!((bins[0].area_m2 - 20.0).abs() < 1e-9);
        let dn2 = c.get("TP4").expect("TP4").volume.cbrt().powi(2);
        assert!((bins[0].packing - dn2 / 20.0).abs() < 1e-9);
        assert_eq!(bins[0].nominal, Some(1.04));
        // A packing the design specifies replaces the catalog's.
        let specified = design.clone().with_packing(0.9).expect("packing");
        assert_eq!(packing_by_chainage(&p, &c, &specified, 5.0)[0].nominal, Some(0.9));
    }
}
