//! Pose clustering: hypotheses that agree (centre closer than a distance, rotation closer
//! than an angle *up to the block's symmetry*) are merged and their votes summed.
//!
//! Greedy leader clustering in order of votes (Drost et al. 2010); the symmetry-aware
//! rotation distance makes the 12 equivalent poses of a tetrapod one cluster. A cluster's
//! pose is the vote-weighted mean of its members, each first turned by the symmetry
//! element that brings it closest to the leader.

use super::vote::Hypothesis;
use crate::geom::SymmetryGroup;
use crate::geom::rotation::rotation_angle_deg;
use glam::{DMat3, DQuat, DVec3};

/// A merged pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseCluster {
    /// Rotation `world_from_block` (segment frame).
    pub rotation: DMat3,
    /// Translation (segment frame).
    pub translation: DVec3,
    /// Summed votes.
    pub votes: u32,
    /// Hypotheses merged.
    pub members: usize,
}

/// Clusters `hypotheses`, best (most votes) first; ties keep input order.
pub fn cluster(hypotheses: &[Hypothesis], symmetry: &SymmetryGroup, max_distance: f64, max_angle_deg: f64) -> Vec<PoseCluster> {
    let mut order: Vec<usize> = (0..hypotheses.len()).collect();
    order.sort_by_key(|&i| std::cmp::Reverse(hypotheses[i].votes));
    // (leader index, members with their aligned rotation)
    let mut groups: Vec<(usize, Vec<(usize, DMat3)>)> = Vec::new();
    for &i in &order {
        let h = &hypotheses[i];
        let mut joined = false;
        for (leader, members) in groups.iter_mut() {
            let l = &hypotheses[*leader];
            if l.translation.distance(h.translation) > max_distance {
                continue;
            }
            if let Some(aligned) = aligned_within(symmetry, l.rotation, h.rotation, max_angle_deg) {
                members.push((i, aligned));
                joined = true;
                break;
            }
        }
        if !joined {
            groups.push((i, vec![(i, h.rotation)]));
        }
    }
    let mut out: Vec<PoseCluster> = groups
        .iter()
        .map(|(leader, members)| {
            let lq = DQuat::from_mat3(&hypotheses[*leader].rotation);
            let mut qsum = [0.0f64; 4];
            let mut tsum = DVec3::ZERO;
            let mut votes = 0u32;
            for &(i, r) in members {
                let w = f64::from(hypotheses[i].votes.max(1));
                let mut q = DQuat::from_mat3(&r);
                if q.dot(lq) < 0.0 {
                    q = -q;
                }
                for (s, v) in qsum.iter_mut().zip(q.to_array()) {
                    *s += w * v;
                }
                tsum += w * hypotheses[i].translation;
                votes = votes.saturating_add(hypotheses[i].votes);
            }
            let wsum: f64 = members.iter().map(|&(i, _)| f64::from(hypotheses[i].votes.max(1))).sum();
            let q = DQuat::from_array(qsum);
            let q = if q.length() > 1e-9 { q.normalize() } else { lq };
            PoseCluster { rotation: DMat3::from_quat(q), translation: tsum / wsum, votes, members: members.len() }
        })
        .collect();
    // Stable: equal votes keep the leaders' order.
    out.sort_by_key(|c| std::cmp::Reverse(c.votes));
    out
}

/// `b · g` for the symmetry element g that brings b closest to `a`, when within `max_deg`.
fn aligned_within(symmetry: &SymmetryGroup, a: DMat3, b: DMat3, max_deg: f64) -> Option<DMat3> {
    let mut best: Option<(f64, DMat3)> = None;
    for &g in &symmetry.rotations {
        let bg = b * g;
        let d = rotation_angle_deg(a.transpose() * bg);
        if d <= max_deg && best.is_none_or(|(bd, _)| d < bd) {
            best = Some((d, bg));
        }
    }
    best.map(|(_, r)| r)
}
