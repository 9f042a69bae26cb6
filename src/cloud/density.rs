//! Mean point density per square metre of plan area.

use super::Cloud;
use std::collections::HashSet;

/// Plan-area density of a cloud.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlanDensity {
    /// Points per m² of occupied plan area.
    pub per_m2: f64,
    /// Occupied plan area in m².
    pub area_m2: f64,
    /// Side of the grid cells used, in metres.
    pub cell_m: f64,
}

/// Points per m² of *occupied* plan area: the XY plane is cut into square cells
/// (1 m, doubled while cells hold fewer than 4 points on average, so sparse
/// clouds are not mistaken for 1 point per cell), and the point count is divided
/// by the area of the cells that hold at least one point. Holes and the area
/// outside an irregular survey outline therefore do not dilute the figure.
pub fn plan_density(cloud: &Cloud) -> PlanDensity {
    let n = cloud.len();
    if n == 0 {
        return PlanDensity { per_m2: 0.0, area_m2: 0.0, cell_m: 1.0 };
    }
    let mut cell = 1.0f64;
    loop {
        let occupied: HashSet<(i64, i64)> = cloud
            .points
            .iter()
            .map(|p| ((p.x as f64 / cell).floor() as i64, (p.y as f64 / cell).floor() as i64))
            .collect();
        let cells = occupied.len().max(1);
        let mean = n as f64 / cells as f64;
        if mean >= 4.0 || cells <= 4 || cell >= 1024.0 {
            let area = cells as f64 * cell * cell;
            return PlanDensity { per_m2: n as f64 / area, area_m2: area, cell_m: cell };
        }
        cell *= 2.0;
    }
}
