//! How many blocks the armour lacks: its packing density — blocks × Dn² per m² of design
//! surface, the figure armour placement is specified and checked by — counted around every
//! cell of the grid and set against the design's.
//!
//! Each block counts its Dn² in the cell under its centre. A cell's *window* is every cell
//! whose centre lies within [`Packing::window_m`] of its own (in chainage and offset); the
//! window's packing is the Dn² it holds over the design-surface area it covers (the plan
//! area stretched by the profile's slope). Counts add up, so a hole of `n` blocks lowers its
//! window by `n` blocks however the legs of the blocks around it stand; the level of the
//! armour surface (the [`super::deficit`] measure) does not: the legs of the blocks around
//! a hole keep its surface nearly as high as the layer's.

use super::deficit::Grid;
use crate::design::Design;
use glam::DVec3;
use serde::Serialize;

/// The armour's packing over a grid.
#[derive(Clone, Debug, PartialEq)]
pub struct Packing {
    /// Σ Dn² of the block centres in each cell (m²).
    dn2: Vec<f64>,
    /// Design-surface area of each cell (m²).
    surface_m2: Vec<f64>,
    /// The cells of each cell's window.
    windows: Vec<Vec<usize>>,
    /// The packing to reach (blocks × Dn² per m² of design surface).
    pub target: f64,
    /// Radius of a cell's window (m).
    pub window_m: f64,
}

/// Figures of the packing over the grid.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct PackingStats {
    /// The packing to reach (blocks × Dn² per m²).
    pub target: f64,
    /// Radius of the window each cell's packing is counted in (m).
    pub window_m: f64,
    /// The packing of the whole stretch (blocks × Dn² per m²).
    pub stretch: f64,
    /// Cells whose window holds less than the share of the target the tolerance allows.
    pub cells_short: usize,
    /// The lowest share of the target any window holds.
    pub lowest_share: f64,
}

impl Packing {
    /// An empty armour over `grid`, to be packed to `target` in windows of radius `window_m`.
    pub fn new(design: &Design, grid: &Grid, target: f64, window_m: f64) -> Packing {
        let surface_m2 = (0..grid.len())
            .map(|cell| {
                let (_, o) = grid.centre(cell);
                let h = 0.25 * grid.cell_offset_m;
                let slope = match (design.level_at(o - h), design.level_at(o + h)) {
                    (Some(a), Some(b)) => (b - a) / (2.0 * h),
                    _ => 0.0,
                };
                grid.cell_area_m2() * (1.0 + slope * slope).sqrt()
            })
            .collect();
        let windows = (0..grid.len())
            .map(|cell| {
                let (c, o) = grid.centre(cell);
                (0..grid.len())
                    .filter(|&other| {
                        let (c2, o2) = grid.centre(other);
                        (c2 - c).hypot(o2 - o) <= window_m + 1e-9
                    })
                    .collect()
            })
            .collect();
        Packing { dn2: vec![0.0; grid.len()], surface_m2, windows, target, window_m }
    }

    /// Counts a block of nominal diameter² `dn2` (m²) centred at `centre` (survey frame);
    /// returns its cell, `None` outside the grid.
    pub fn add(&mut self, design: &Design, grid: &Grid, centre: DVec3, dn2: f64) -> Option<usize> {
        let (c, o) = design.chainage_offset(centre.truncate());
        let cell = grid.cell_of(c, o)?;
        self.dn2[cell] += dn2;
        Some(cell)
    }

    /// Counts every cell where `full` is true as holding at least the target.
    pub fn hold_target(&mut self, full: &[bool]) {
        for (cell, _) in full.iter().enumerate().filter(|(_, f)| **f) {
            if let (Some(held), Some(area)) = (self.dn2.get_mut(cell), self.surface_m2.get(cell)) {
                *held = held.max(self.target * area);
            }
        }
    }

    /// Σ Dn² the window of `cell` lacks to reach the target (m²; negative when it holds more).
    pub fn lacking_m2(&self, cell: usize) -> f64 {
        let (held, area) = self.window(cell);
        self.target * area - held
    }

    /// Σ Dn² the cells `cells` together lack to reach the target (m²; negative when they
    /// hold more): each block counts once, in the cell under its centre.
    pub fn lacking_over(&self, cells: &[usize]) -> f64 {
        cells.iter().filter(|&&c| c < self.dn2.len()).map(|&c| self.target * self.surface_m2[c] - self.dn2[c]).sum()
    }

    /// The packing of the cells `cells` together (Σ Dn² over their design-surface area;
    /// 0 for none).
    pub fn packing_over(&self, cells: &[usize]) -> f64 {
        let (held, area) = cells
            .iter()
            .filter(|&&c| c < self.dn2.len())
            .fold((0.0, 0.0), |(h, a), &c| (h + self.dn2[c], a + self.surface_m2[c]));
        if area > 0.0 { held / area } else { 0.0 }
    }

    /// The share of the target the window of `cell` holds.
    pub fn share(&self, cell: usize) -> f64 {
        let (held, area) = self.window(cell);
        if area > 0.0 { held / (self.target * area) } else { 1.0 }
    }

    fn window(&self, cell: usize) -> (f64, f64) {
        self.windows.get(cell).map_or((0.0, 0.0), |w| w.iter().fold((0.0, 0.0), |(h, a), &k| (h + self.dn2[k], a + self.surface_m2[k])))
    }

    /// Figures, with a cell short when its window holds less than `1 − tolerance` of the target.
    pub fn stats(&self, tolerance: f64) -> PackingStats {
        let shares: Vec<f64> = (0..self.dn2.len()).map(|c| self.share(c)).collect();
        let area: f64 = self.surface_m2.iter().sum();
        PackingStats {
            target: self.target,
            window_m: self.window_m,
            stretch: if area > 0.0 { self.dn2.iter().sum::<f64>() / area } else { 0.0 },
            cells_short: shares.iter().filter(|&&s| s < 1.0 - tolerance).count(),
            lowest_share: shares.iter().copied().fold(f64::INFINITY, f64::min),
        }
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.dn2.len()
    }

    /// True without cells.
    pub fn is_empty(&self) -> bool {
        self.dn2.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::design::Side;
    use glam::DVec2;
    use std::path::Path;

    fn design() -> Design {
        // A 1:2 slope (offset 0 → 10 m falls 5 m) along a 10 m axis.
        Design::new(Path::new("t.toml"), [[0.0, 0.0], [10.0, 0.0]], Side::Right, vec![(0.0, 5.0), (10.0, 0.0)], None).expect("design")
    }

    #[test]
    fn a_window_counts_its_blocks_against_the_slope_area() {
        let d = design();
        let grid = Grid::over(&d, 1.0);
        let mut p = Packing::new(&d, &grid, 1.0, 0.0);
        let cell = grid.cell_of(2.5, 2.5).expect("cell");
        // One cell alone: 1 m² of plan on a 1:2 slope is √1.25 m² of surface.
        assert!((p.lacking_m2(cell) - 1.25f64.sqrt()).abs() < 1e-9);
        let xy: DVec2 = d.world_xy(2.5, 2.5);
        assert_eq!(p.add(&d, &grid, DVec3::new(xy.x, xy.y, 3.0), 0.5), Some(cell));
        assert!((p.lacking_m2(cell) - (1.25f64.sqrt() - 0.5)).abs() < 1e-9);
        assert!((p.share(cell) - 0.5 / 1.25f64.sqrt()).abs() < 1e-9);
        // Over several cells each block counts once, in the cell under its centre.
        let next = grid.cell_of(3.5, 2.5).expect("cell");
        assert!((p.lacking_over(&[cell, next]) - (2.0 * 1.25f64.sqrt() - 0.5)).abs() < 1e-9);
    }

    #[test]
    fn cells_held_by_points_count_as_full_but_keep_a_surplus() {
        let d = design();
        let grid = Grid::over(&d, 1.0);
        let mut p = Packing::new(&d, &grid, 1.0, 0.0);
        let (a, b) = (grid.cell_of(2.5, 2.5).expect("cell"), grid.cell_of(3.5, 2.5).expect("cell"));
        let xy = d.world_xy(3.5, 2.5);
        p.add(&d, &grid, DVec3::new(xy.x, xy.y, 3.0), 2.0);
        let mut full = vec![false; grid.len()];
        full[a] = true;
        full[b] = true;
        p.hold_target(&full);
        assert!(p.lacking_m2(a).abs() < 1e-9, "an empty cell the points fill lacks nothing");
        assert!((p.lacking_m2(b) - (1.25f64.sqrt() - 2.0)).abs() < 1e-9, "its blocks' surplus stays");
    }

    #[test]
    fn a_hole_of_n_blocks_lowers_its_window_by_n_blocks() {
        let d = design();
        let grid = Grid::over(&d, 0.5);
        let mut full = Packing::new(&d, &grid, 1.0, 1.0);
        let mut holed = full.clone();
        for i in 0..400 {
            let (c, o) = (0.25 + 0.5 * (i % 20) as f64, 0.25 + 0.5 * (i / 20) as f64);
            let xy = d.world_xy(c, o);
            full.add(&d, &grid, DVec3::new(xy.x, xy.y, 0.0), 0.3);
            if (c - 5.0).hypot(o - 5.0) > 0.6 {
                holed.add(&d, &grid, DVec3::new(xy.x, xy.y, 0.0), 0.3);
            }
        }
        let middle = grid.cell_of(5.1, 5.1).expect("cell");
        let taken = 4.0; // the four cell centres within 0.6 m of (5, 5)
        assert!((holed.lacking_m2(middle) - full.lacking_m2(middle) - taken * 0.3).abs() < 1e-9);
        assert!(holed.stats(0.25).cells_short > 0 && full.stats(0.25).cells_short == 0);
    }
}
