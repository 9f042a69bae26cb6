//! Where the as-built armour falls short of the design profile: a grid of cells over
//! (chainage, offset), the highest armour point of each cell measured against the design
//! level at that point's own offset, and the deficit that leaves.
//!
//! Each point contributes `z − level_at(offset)` (m; its height above the design surface).
//! Every cell is split into [`SUB`] × [`SUB`] columns; a column's top is its largest
//! contribution (the highest armour point in it), and a cell's *top* the mean of its
//! columns' tops: the mean height of the armour surface over the cell. (The highest point of
//! the whole cell is too lenient a measure: the legs of one block reach into three or four
//! cells of half a diameter, so a hole would count as filled with about half the blocks
//! taken out of it.) Measuring every point against the level at its own offset (rather
//! than at the cell centre) keeps the top unbiased on a slope, where the level changes by
//! `cell / slope_run` across one cell. The cell's *deficit* is `−top`: how far (m) the
//! armour surface lies below the design surface there on average.

use crate::design::Design;
use glam::DVec3;
use serde::Serialize;

/// Cells over the stretch and the profile's offsets. Cell `i` is
/// `(i / offsets, i % offsets)` in (chainage, offset) order.
#[derive(Clone, Debug, PartialEq)]
pub struct Grid {
    /// Chainage of the first cell's lower edge (m).
    pub chainage0: f64,
    /// Offset of the first cell's lower edge (m).
    pub offset0: f64,
    /// Cell size along the axis (m); the stretch is an exact number of cells.
    pub cell_chainage_m: f64,
    /// Cell size across the axis (m); the profile's offsets are an exact number of cells.
    pub cell_offset_m: f64,
    /// Cells along the axis.
    pub chainages: usize,
    /// Cells across the axis.
    pub offsets: usize,
}

impl Grid {
    /// Cells of about `cell_m` (m) each way covering the design's stretch and profile
    /// (sizes adjusted so that whole cells fit).
    pub fn over(design: &Design, cell_m: f64) -> Grid {
        let (a, b) = design.chainage;
        let (lo, hi) = design.offset_range();
        let cell_m = if cell_m.is_finite() && cell_m > 0.0 { cell_m } else { (b - a).max(hi - lo) };
        let chainages = ((b - a) / cell_m).round().max(1.0) as usize;
        let offsets = ((hi - lo) / cell_m).round().max(1.0) as usize;
        Grid {
            chainage0: a,
            offset0: lo,
            cell_chainage_m: (b - a) / chainages as f64,
            cell_offset_m: (hi - lo) / offsets as f64,
            chainages,
            offsets,
        }
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.chainages * self.offsets
    }

    /// True when the grid has no cells (never, for a grid made by [`Grid::over`]).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Plan area of one cell (m²).
    pub fn cell_area_m2(&self) -> f64 {
        self.cell_chainage_m * self.cell_offset_m
    }

    /// The cell holding (chainage, offset), `None` outside the grid (edges included).
    pub fn cell_of(&self, chainage: f64, offset: f64) -> Option<usize> {
        let fc = (chainage - self.chainage0) / self.cell_chainage_m;
        let fo = (offset - self.offset0) / self.cell_offset_m;
        if !(fc >= 0.0 && fo >= 0.0 && fc <= self.chainages as f64 && fo <= self.offsets as f64) {
            return None;
        }
        let ic = (fc.floor() as usize).min(self.chainages - 1);
        let io = (fo.floor() as usize).min(self.offsets - 1);
        Some(ic * self.offsets + io)
    }

    /// The connected parts (cells sharing an edge or a corner) of the cells where `mask`
    /// is true, each in increasing cell order, ordered by their first cell.
    pub fn components(&self, mask: &[bool]) -> Vec<Vec<usize>> {
        let mut part = vec![usize::MAX; self.len()];
        let mut parts = Vec::new();
        for start in 0..self.len() {
            if !mask.get(start).copied().unwrap_or(false) || part[start] != usize::MAX {
                continue;
            }
            let k = parts.len();
            let mut cells = vec![start];
            part[start] = k;
            let mut i = 0;
            while i < cells.len() {
                let (ic, io) = ((cells[i] / self.offsets) as i64, (cells[i] % self.offsets) as i64);
                for (dc, dof) in [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)] {
                    let (nc, no) = (ic + dc, io + dof);
                    if nc < 0 || no < 0 || nc >= self.chainages as i64 || no >= self.offsets as i64 {
                        continue;
                    }
                    let n = nc as usize * self.offsets + no as usize;
                    if mask.get(n).copied().unwrap_or(false) && part[n] == usize::MAX {
                        part[n] = k;
                        cells.push(n);
                    }
                }
                i += 1;
            }
            cells.sort_unstable();
            parts.push(cells);
        }
        parts
    }

    /// `mask` grown by one cell: true where a cell or one of its eight neighbours is.
    pub fn dilated(&self, mask: &[bool]) -> Vec<bool> {
        (0..self.len())
            .map(|cell| {
                let (ic, io) = ((cell / self.offsets) as i64, (cell % self.offsets) as i64);
                (-1..=1).any(|dc| {
                    (-1..=1).any(|dof| {
                        let (nc, no) = (ic + dc, io + dof);
                        nc >= 0
                            && no >= 0
                            && nc < self.chainages as i64
                            && no < self.offsets as i64
                            && mask.get(nc as usize * self.offsets + no as usize).copied().unwrap_or(false)
                    })
                })
            })
            .collect()
    }

    /// (chainage, offset) of a cell's centre (m).
    pub fn centre(&self, cell: usize) -> (f64, f64) {
        let (ic, io) = (cell / self.offsets, cell % self.offsets);
        (
            self.chainage0 + (ic as f64 + 0.5) * self.cell_chainage_m,
            self.offset0 + (io as f64 + 0.5) * self.cell_offset_m,
        )
    }
}

/// Columns per cell side: a cell's top is the mean over its `SUB × SUB` columns.
pub const SUB: usize = 3;

/// The armour surface over the grid, as height above the design surface (m): the highest
/// point of every column ([`SUB`] × [`SUB`] columns per cell), and per cell their mean.
#[derive(Clone, Debug, PartialEq)]
pub struct Top {
    /// Per column: the largest `z − level_at(offset)` of the points added (m), or the floor.
    /// Column `(jc, jo)` (in column units over the whole grid) is at `jc * offsets · SUB + jo`.
    pub columns_m: Vec<f64>,
    /// Columns along the axis.
    chainages: usize,
    /// Columns across the axis.
    offsets: usize,
}

impl Top {
    /// Every column starts at `floor_m` (m above the design surface; minus the layer
    /// thickness for the fallback ground).
    pub fn new(grid: &Grid, floor_m: f64) -> Top {
        let (chainages, offsets) = (grid.chainages * SUB, grid.offsets * SUB);
        Top { columns_m: vec![floor_m; chainages * offsets], chainages, offsets }
    }

    /// The column holding (chainage, offset), `None` outside the grid.
    pub fn column_of(&self, grid: &Grid, chainage: f64, offset: f64) -> Option<usize> {
        let fc = (chainage - grid.chainage0) / grid.cell_chainage_m * SUB as f64;
        let fo = (offset - grid.offset0) / grid.cell_offset_m * SUB as f64;
        if !(fc >= 0.0 && fo >= 0.0 && fc <= self.chainages as f64 && fo <= self.offsets as f64) {
            return None;
        }
        let jc = (fc.floor() as usize).min(self.chainages - 1);
        let jo = (fo.floor() as usize).min(self.offsets - 1);
        Some(jc * self.offsets + jo)
    }

    /// The cell a column belongs to.
    pub fn cell_of_column(&self, grid: &Grid, column: usize) -> usize {
        let (jc, jo) = (column / self.offsets, column % self.offsets);
        (jc / SUB) * grid.offsets + jo / SUB
    }

    /// Adds one survey-frame point; returns the column it raised, if any.
    pub fn add(&mut self, design: &Design, grid: &Grid, world: DVec3) -> Option<usize> {
        let (c, o) = design.chainage_offset(world.truncate());
        let column = self.column_of(grid, c, o)?;
        let level = design.level_at(o)?;
        let h = world.z - level;
        let slot = &mut self.columns_m[column];
        if h > *slot {
            *slot = h;
            Some(column)
        } else {
            None
        }
    }

    /// Per cell: the mean of its columns' tops (m above the design surface).
    pub fn cells(&self, grid: &Grid) -> Vec<f64> {
        let mut sum = vec![0.0; grid.len()];
        for (column, v) in self.columns_m.iter().enumerate() {
            sum[self.cell_of_column(grid, column)] += v;
        }
        sum.iter().map(|s| s / (SUB * SUB) as f64).collect()
    }
}

/// Figures of a deficit over the grid.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct DeficitStats {
    /// Cells of the grid.
    pub cells: usize,
    /// Cells whose highest point lies more than the tolerance below the design surface.
    pub cells_short: usize,
    /// Volume below the design surface beyond the tolerance, summed over the short cells:
    /// Σ (deficit − tolerance) × cell plan area (m³). Zero when every cell is within tolerance.
    pub volume_m3: f64,
    /// The largest deficit of any cell (m; negative when every cell reaches above the profile).
    pub max_m: f64,
}

/// The deficit of every cell: the design level minus the armour top (m, positive = short).
#[derive(Clone, Debug, PartialEq)]
pub struct Deficit {
    /// Per cell (m).
    pub per_cell_m: Vec<f64>,
    /// A cell is short when its deficit exceeds this (m).
    pub tolerance_m: f64,
    /// Plan area of a cell (m²).
    pub cell_area_m2: f64,
}

impl Deficit {
    /// The deficit left by a top.
    pub fn of(top: &Top, grid: &Grid, tolerance_m: f64) -> Deficit {
        Deficit {
            per_cell_m: top.cells(grid).iter().map(|t| -t).collect(),
            tolerance_m,
            cell_area_m2: grid.cell_area_m2(),
        }
    }

    /// Whether a cell is short (deficit beyond the tolerance).
    pub fn is_short(&self, cell: usize) -> bool {
        self.per_cell_m.get(cell).is_some_and(|d| *d > self.tolerance_m)
    }

    /// The short cells, deepest first (ties by cell index).
    pub fn short_cells(&self) -> Vec<usize> {
        let mut cells: Vec<usize> = (0..self.per_cell_m.len()).filter(|&i| self.is_short(i)).collect();
        cells.sort_by(|&a, &b| self.per_cell_m[b].total_cmp(&self.per_cell_m[a]).then(a.cmp(&b)));
        cells
    }

    /// Σ (deficit − tolerance) × cell area over the short cells (m³).
    pub fn volume_m3(&self) -> f64 {
        self.per_cell_m.iter().map(|d| (d - self.tolerance_m).max(0.0) * self.cell_area_m2).sum()
    }

    /// The volume still to place (m³) for works on the cells marked in `works`: up to the
    /// design surface there, Σ max(deficit, 0) × cell area, and beyond the tolerance
    /// elsewhere (as [`Deficit::volume_m3`]).
    pub fn works_volume_m3(&self, works: &[bool]) -> f64 {
        self.per_cell_m
            .iter()
            .enumerate()
            .map(|(i, d)| {
                let allowed = if works.get(i).copied().unwrap_or(false) { 0.0 } else { self.tolerance_m };
                (d - allowed).max(0.0) * self.cell_area_m2
            })
            .sum()
    }

    /// Counts and volume.
    pub fn stats(&self) -> DeficitStats {
        DeficitStats {
            cells: self.per_cell_m.len(),
            cells_short: (0..self.per_cell_m.len()).filter(|&i| self.is_short(i)).count(),
            volume_m3: self.volume_m3(),
            max_m: self.per_cell_m.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn design() -> Design {
        // Axis along +x; offsets to the right (−y). Level 2 m on offsets 0..4, down to 0 m at 8.
        crate::design::Design::new(
            Path::new("test"),
            [[0.0, 0.0], [10.0, 0.0]],
            crate::design::Side::Right,
            vec![(0.0, 2.0), (4.0, 2.0), (8.0, 0.0)],
            Some((0.0, 6.0)),
        )
        .expect("design")
    }

    #[test]
    fn components_join_cells_sharing_an_edge_or_a_corner() {
        let g = Grid::over(&design(), 2.0); // 3 × 4 cells
        assert_eq!((g.chainages, g.offsets), (3, 4));
        let mut mask = vec![false; g.len()];
        // (0,0) and (1,1) touch at a corner; (0,3) and (2,3) stand alone.
        for (ic, io) in [(0, 0), (1, 1), (0, 3), (2, 3)] {
            mask[ic * g.offsets + io] = true;
        }
        let parts = g.components(&mask);
        assert_eq!(parts, vec![vec![0, 5], vec![3], vec![11]]);
        assert!(g.components(&vec![false; g.len()]).is_empty());
        assert_eq!(g.components(&vec![true; g.len()]), vec![(0..g.len()).collect::<Vec<_>>()]);
    }

    #[test]
    fn dilation_grows_a_mask_by_one_cell_each_way_within_the_grid() {
        let g = Grid::over(&design(), 2.0); // 3 × 4 cells
        let mut mask = vec![false; g.len()];
        mask[0] = true; // the corner (0, 0)
        let grown = g.dilated(&mask);
        let on: Vec<usize> = (0..g.len()).filter(|&c| grown[c]).collect();
        assert_eq!(on, vec![0, 1, 4, 5]);
        assert_eq!(g.dilated(&vec![false; g.len()]), vec![false; g.len()]);
        assert_eq!(g.dilated(&vec![true; g.len()]), vec![true; g.len()]);
    }

    #[test]
    fn cells_cover_the_stretch_and_the_profile() {
        let d = design();
        let g = Grid::over(&d, 1.1);
        assert_eq!((g.chainages, g.offsets), (5, 7));
        assert!((g.cell_chainage_m - 1.2).abs() < 1e-12 && (g.cell_offset_m - 8.0 / 7.0).abs() < 1e-12);
        assert_eq!(g.cell_of(0.0, 0.0), Some(0));
        assert_eq!(g.cell_of(6.0, 8.0), Some(g.len() - 1));
        assert_eq!(g.cell_of(6.01, 1.0), None);
        let (c, o) = g.centre(8);
        assert_eq!(g.cell_of(c, o), Some(8));
    }

    #[test]
    fn the_top_is_measured_against_the_level_at_each_point() {
        let d = design();
        let g = Grid::over(&d, 2.0);
        let mut top = Top::new(&g, -1.0);
        // On the slope (offset 6, level 1): points 0.2 m below the surface in every column of one cell.
        let mut cell = None;
        for i in 0..SUB {
            for j in 0..SUB {
                let (c, o) = (0.01 + (i as f64 + 0.5) * 2.0 / SUB as f64, 4.0 + (j as f64 + 0.5) * 2.0 / SUB as f64);
                let p = d.world_xy(c, o);
                let level = d.level_at(o).expect("level");
                let column = top.add(&d, &g, DVec3::new(p.x, p.y, level - 0.2)).expect("raised");
                cell = Some(top.cell_of_column(&g, column));
                // A lower point in the same column does not lower it.
                assert_eq!(top.add(&d, &g, DVec3::new(p.x, p.y, level - 0.9)), None);
            }
        }
        let cell = cell.expect("a cell");
        assert!((top.cells(&g)[cell] + 0.2).abs() < 1e-12);
        let deficit = Deficit::of(&top, &g, 0.5);
        assert!(!deficit.is_short(cell), "0.2 m is within 0.5 m");
        let stats = deficit.stats();
        assert_eq!(stats.cells, g.len());
        assert_eq!(stats.cells_short, g.len() - 1, "the floor of −1 m is short everywhere else");
        assert!((stats.volume_m3 - (g.len() - 1) as f64 * 0.5 * g.cell_area_m2()).abs() < 1e-9);
        assert_eq!(deficit.short_cells().len(), g.len() - 1);
    }
}
