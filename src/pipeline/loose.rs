//! Loose fits: a posed block whose explained points lie much farther from its surface
//! than the points of the survey's well-seen blocks lie from theirs is a wrong pose (a
//! block fitted beside a missed one, or across two), however many points it explains.
//!
//! The scale is the survey's own: per sensor, the median RMS distance of the blocks seen
//! well and mostly by that sensor, so that noisier surveys are not judged by a cleaner
//! one's figures.

/// A posed block's figures as the loose-fit test reads them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FitFigures {
    /// RMS distance of its explained points from its surface (m).
    pub rmse: f64,
    /// Share of its points that are MBES soundings.
    pub mbes_share: f64,
    /// Its points.
    pub points: u64,
}

/// Blocks with at least this many points set a sensor's scale.
pub const REFERENCE_POINTS: u64 = 300;
/// … when this share of their points comes from that sensor.
pub const REFERENCE_SENSOR_SHARE: f64 = 0.8;
/// A sensor's scale needs at least this many such blocks.
pub const REFERENCE_BLOCKS: usize = 5;
/// Only blocks with at least this share of MBES soundings are judged (UAV fits are tight;
/// blocks at the waterline, seen partly by each sensor, fit more loosely).
pub const JUDGED_MBES_SHARE: f64 = 0.5;

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) })
}

/// The survey's scale per sensor (UAV, MBES): the median RMS distance of its well-seen
/// blocks mostly seen by that sensor; `None` where there are fewer than
/// [`REFERENCE_BLOCKS`] of them.
pub fn reference_rmse(blocks: &[FitFigures]) -> [Option<f64>; 2] {
    let of = |mbes: bool| {
        let v: Vec<f64> = blocks
            .iter()
            .filter(|b| b.points >= REFERENCE_POINTS && b.rmse.is_finite())
            .filter(|b| if mbes { b.mbes_share >= REFERENCE_SENSOR_SHARE } else { 1.0 - b.mbes_share >= REFERENCE_SENSOR_SHARE })
            .map(|b| b.rmse)
            .collect();
        if v.len() < REFERENCE_BLOCKS { None } else { median(v) }
    };
    [of(false), of(true)]
}

/// Which of `blocks` are loose: seen mostly by MBES ([`JUDGED_MBES_SHARE`]), with an RMS
/// distance above `max_rel` × the one expected of their mix of sensors (the sensors' scales mixed by their shares of squares). A
/// sensor without a scale of its own takes the other's, times `tolerance_ratio` (its
/// explaining tolerance over the other's, MBES over UAV). Without any scale, none is.
pub fn loose(blocks: &[FitFigures], max_rel: f64, tolerance_ratio: f64) -> Vec<bool> {
    let (uav, mbes) = match reference_rmse(blocks) {
        [Some(u), Some(m)] => (u, m),
        [Some(u), None] => (u, u * tolerance_ratio),
        [None, Some(m)] => (m / tolerance_ratio, m),
        [None, None] => return vec![false; blocks.len()],
    };
    blocks
        .iter()
        .map(|b| {
            let m = b.mbes_share.clamp(0.0, 1.0);
            let expected = (m * mbes * mbes + (1.0 - m) * uav * uav).sqrt();
            m >= JUDGED_MBES_SHARE && b.rmse > max_rel * expected
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn block(rmse: f64, mbes_share: f64, points: u64) -> FitFigures {
        FitFigures { rmse, mbes_share, points }
    }

    #[test]
    fn scales_come_from_well_seen_blocks_of_each_sensor() {
        let mut blocks: Vec<FitFigures> = (0..6).map(|k| block(0.015 + 0.001 * k as f64, 0.0, 1000)).collect();
        blocks.extend((0..5).map(|k| block(0.02 + 0.002 * k as f64, 1.0, 400)));
        // Too few points or mixed sensors: not part of any scale.
        blocks.push(block(0.5, 0.0, 100));
        blocks.push(block(0.5, 0.5, 1000));
        let [uav, mbes] = reference_rmse(&blocks);
        assert!((uav.unwrap() - 0.0175).abs() < 1e-12);
        assert!((mbes.unwrap() - 0.024).abs() < 1e-12);
    }

    #[test]
    fn a_fit_twice_as_loose_as_its_sensors_blocks_is_loose() {
        let mut blocks: Vec<FitFigures> = (0..5).map(|_| block(0.015, 0.0, 1000)).collect();
        blocks.extend((0..5).map(|_| block(0.02, 1.0, 500)));
        // An MBES fit at 0.045 m is loose, a UAV one is not judged; a half-and-half one is
        // judged by the mix (expected 0.0178 m).
        blocks.push(block(0.045, 1.0, 150));
        blocks.push(block(0.029, 0.0, 150));
        blocks.push(block(0.034, 0.5, 150));
        blocks.push(block(0.037, 0.5, 150));
        let flags = loose(&blocks, 2.0, 2.0);
        assert_eq!(&flags[10..], &[true, false, false, true]);
        assert!(flags[..10].iter().all(|&f| !f));
    }

    #[test]
    fn one_sensors_scale_stands_in_for_the_other() {
        let blocks: Vec<FitFigures> = (0..5).map(|_| block(0.01, 0.0, 500)).chain([block(0.045, 1.0, 100), block(0.035, 1.0, 100), block(0.05, 0.0, 100)]).collect();
        // MBES scale 0.02 m from the UAV one and the tolerance ratio; UAV-mostly blocks are
        // not judged.
        assert_eq!(&loose(&blocks, 2.0, 2.0)[5..], &[true, false, false]);
    }

    #[test]
    fn without_well_seen_blocks_nothing_is_loose() {
        let blocks = vec![block(0.05, 1.0, 100), block(0.2, 0.0, 299)];
        assert_eq!(loose(&blocks, 2.0, 2.0), vec![false, false]);
    }
}
