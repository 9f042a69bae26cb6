//! Voting: every scene reference point pairs with the scene points within the model
//! diameter; each pair's feature looks up the model pairs with a similar feature and votes
//! for (model reference point, rotation angle θ about the normal). The peak of each
//! reference point's accumulator is one pose hypothesis.
//!
//! Improvements over Drost et al. 2010 (after Hinterstoisser et al. 2016 and Vidal et al.
//! 2018): pairs only within the model diameter (kiddo radius query); votes spread to the
//! neighbouring feature bins the feature lies close to ([`Quantizer::spread_keys`]);
//! duplicate votes suppressed — a scene pair whose (feature bin, planar-angle bin) was
//! already seen from the same reference point casts no votes, since it would repeat the
//! same ones.

use super::model::{PHI_SCALE, PairEntry, PoseModel};

/// log2 of [`PHI_SCALE`].
const PHI_SHIFT: u32 = 10;
use super::ppf::{feature, planar_angle, to_x_frame};
use glam::{DMat3, DVec3, Quat, Vec3};
use kiddo::{ImmutableKdTree, SquaredEuclidean};

/// A pose hypothesis: `point_in_segment = rotation · point_in_block + translation`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hypothesis {
    /// Rotation `world_from_block` (segment frame).
    pub rotation: DMat3,
    /// Translation (segment frame, m).
    pub translation: DVec3,
    /// Votes of the accumulator peak.
    pub votes: u32,
}

/// Counters of one voting run (for the benchmark).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct VoteStats {
    /// Scene pairs formed.
    pub pairs: u64,
    /// Scene pairs skipped as duplicates.
    pub duplicates: u64,
    /// Votes cast.
    pub votes: u64,
}

/// Vote counts of one reference point, per (model reference, planar-angle bin): a low
/// byte per cell, small enough for the first-level cache where the votes land, and a high
/// byte touched only when a low byte wraps. A count reads as `high · 256 + low`, saturating
/// at `u16::MAX` as a `u16` counter would.
struct Accumulator {
    /// Low bytes of the counts.
    low: Vec<u8>,
    /// High bytes of the counts.
    high: Vec<u8>,
    /// Whether any high byte is set since the last [`Accumulator::clear`].
    carried: bool,
    /// The counts as `u16`, when high bytes are set (scratch for [`Accumulator::peak`]).
    joined: Vec<u16>,
}

impl Accumulator {
    fn new(cells: usize) -> Accumulator {
        Accumulator { low: vec![0; cells], high: vec![0; cells], carried: false, joined: Vec::new() }
    }

    fn clear(&mut self) {
        self.low.fill(0);
        if self.carried {
            self.high.fill(0);
            self.carried = false;
        }
    }

    /// One vote per model pair of `entries`, turned by the scene pair's quantised planar
    /// angle `phi_s_q` (`nb` bins). Kept apart from [`vote`] so that its few values stay
    /// in registers: this loop is most of the fitting time.
    #[inline(never)]
    fn cast(&mut self, entries: &[PairEntry], phi_s_q: u32, nb: usize) {
        let nb32 = nb as u32;
        for e in entries {
            // φ_m + nb steps − φ_s lies in (0, 2·nb) steps: one subtraction wraps it.
            let mut b = (u32::from(e.phi_q).wrapping_sub(phi_s_q)) >> PHI_SHIFT;
            if b >= nb32 {
                b -= nb32;
            }
            let i = e.reference as usize * nb + b as usize;
            let Some(cell) = self.low.get_mut(i) else { continue };
            let (v, wrapped) = cell.overflowing_add(1);
            *cell = v;
            if wrapped {
                self.carry(i);
            }
        }
    }

    #[cold]
    fn carry(&mut self, i: usize) {
        self.carried = true;
        match self.high.get_mut(i) {
            Some(h) if *h < u8::MAX => *h += 1,
            // At u16::MAX the count stays there.
            _ => {
                if let Some(l) = self.low.get_mut(i) {
                    *l = u8::MAX;
                }
            }
        }
    }

    /// The first cell with the most votes and its count (0 when there is no vote).
    fn peak(&mut self) -> (usize, u16) {
        if !self.carried {
            let top = self.low.iter().copied().max().unwrap_or(0);
            let at = if top == 0 { 0 } else { self.low.iter().position(|&v| v == top).unwrap_or(0) };
            return (at, u16::from(top));
        }
        self.joined.clear();
        self.joined.extend(self.high.iter().zip(&self.low).map(|(&h, &l)| u16::from(h) << 8 | u16::from(l)));
        let top = self.joined.iter().copied().max().unwrap_or(0);
        (self.joined.iter().position(|&v| v == top).unwrap_or(0), top)
    }
}

/// One hypothesis per reference point (in `references` order; reference points without
/// any vote give none). `points`/`normals` are the subsampled scene, `tree` indexes them.
pub fn vote(
    model: &PoseModel,
    points: &[Vec3],
    normals: &[Vec3],
    tree: &ImmutableKdTree<f32, 3>,
    references: &[usize],
) -> (Vec<Hypothesis>, VoteStats) {
    let q = &model.quantizer;
    let nb = q.alpha_bins as usize;
    let mut acc = Accumulator::new(model.points.len() * nb);
    let mut seen = vec![0u32; q.key_count()];
    let mut touched: Vec<u32> = Vec::new();
    let mut keys = Vec::with_capacity(16);
    let mut stats = VoteStats::default();
    let radius2 = model.diameter * model.diameter;
    let mut out = Vec::with_capacity(references.len());
    for &r in references {
        let (Some(&pr), Some(&nr)) = (points.get(r), normals.get(r)) else { continue };
        let rs = to_x_frame(nr);
        acc.clear();
        let neighbours = tree.query(&pr.to_array()).within::<SquaredEuclidean<f32>>(radius2).unsorted().execute();
        for nbr in &neighbours {
            let j = nbr.item as usize;
            if j == r {
                continue;
            }
            let (Some(&pj), Some(&nj)) = (points.get(j), normals.get(j)) else { continue };
            let Some(f) = feature(pr, nr, pj, nj) else { continue };
            let Some(base) = q.key(f) else { continue };
            stats.pairs += 1;
            let phi_s = planar_angle(pr, rs, pj);
            let sbin = q.alpha_bin(phi_s);
            let bit = 1u32 << sbin;
            let phi_s_q = ((phi_s.rem_euclid(std::f32::consts::TAU) / q.angle_step * PHI_SCALE) as u32).min(nb as u32 * PHI_SCALE as u32 - 1);
            let flags = &mut seen[base as usize];
            if *flags & bit != 0 {
                stats.duplicates += 1;
                continue;
            }
            if *flags == 0 {
                touched.push(base);
            }
            *flags |= bit;
            q.spread_keys(f, &mut keys);
            for &key in &keys {
                let entries = model.pairs(key);
                stats.votes += entries.len() as u64;
                acc.cast(entries, phi_s_q, nb);
            }
        }
        for &k in &touched {
            seen[k as usize] = 0;
        }
        touched.clear();
        // The first maximum: deterministic.
        let best = acc.peak();
        if best.1 == 0 {
            continue;
        }
        let (mi, bin) = (best.0 / nb, (best.0 % nb) as u32);
        let (Some(&pm), Some(&nm)) = (model.points.get(mi), model.normals.get(mi)) else { continue };
        let theta = q.alpha_of_bin(bin);
        let rotation: Quat = rs.inverse() * Quat::from_rotation_x(-theta) * to_x_frame(nm);
        let rotation = DMat3::from_quat(rotation.as_dquat().normalize());
        let translation = pr.as_dvec3() - rotation * pm.as_dvec3();
        out.push(Hypothesis { rotation, translation, votes: u32::from(best.1) });
    }
    (out, stats)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_carry_into_the_high_byte_and_saturate() {
        let mut acc = Accumulator::new(4);
        let e = |reference: u16| PairEntry { reference, phi_q: 2 * PHI_SCALE as u16 };
        // nb = 2 bins; φ_s = 0: φ_m = 2 steps wraps to bin 0.
        let entries: Vec<PairEntry> = (0..300).map(|_| e(1)).chain((0..299).map(|_| e(0))).collect();
        acc.cast(&entries, 0, 2);
        assert_eq!(acc.peak(), (2, 300));
        acc.clear();
        assert_eq!(acc.peak(), (0, 0));
        let many: Vec<PairEntry> = (0..70_000).map(|_| e(0)).collect();
        acc.cast(&many, 0, 2);
        assert_eq!(acc.peak(), (0, u16::MAX));
        acc.clear();
        acc.cast(&[e(1), e(0)], 0, 2);
        assert_eq!(acc.peak(), (0, 1), "the first of equal maxima");
    }
}
