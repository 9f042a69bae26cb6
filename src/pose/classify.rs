//! Type classification: every candidate type is fitted; the best score wins (ties: higher
//! fitness, then lower RMSE, then the earlier candidate). All scores are kept.

use super::TypeFit;

/// Index of the winning fit in `fits`, `None` when empty.
pub fn best_type(fits: &[TypeFit]) -> Option<usize> {
    let mut best: Option<usize> = None;
    for (i, f) in fits.iter().enumerate() {
        let better = match best.and_then(|b| fits.get(b)) {
            None => true,
            Some(b) => {
                f.scores.score > b.scores.score + 1e-12
                    || ((f.scores.score - b.scores.score).abs() <= 1e-12
                        && (f.scores.fitness > b.scores.fitness + 1e-12
                            || ((f.scores.fitness - b.scores.fitness).abs() <= 1e-12 && f.scores.rmse < b.scores.rmse)))
            }
        };
        if better {
            best = Some(i);
        }
    }
    best
}
