//! What the new blocks rest on where no as-built block is: the survey points that no
//! posed as-built block explains (when clouds are given), else the design profile lowered
//! by the armour layer thickness (the under-layer the armour was designed to lie on).

use super::deficit::{Grid, Top, SUB};
use crate::catalog::BlockType;
use crate::cloud::Scene;
use crate::design::Design;
use crate::geom::overlap::solid;
use glam::{DQuat, DVec3, Vec3};
use parry3d::query::PointQuery;
use rayon::prelude::*;
use std::collections::HashMap;

/// A column (or ground node) takes its height from the unexplained points in it when it holds at least this many.
pub const MIN_GROUND_POINTS: usize = 3;

/// Quantile of the unexplained points' heights taken as a cell's highest ground (robust to
/// the spikes and mismatches of real surveys, which a maximum would take).
pub const GROUND_TOP_QUANTILE: f64 = 0.9;

/// One as-built block, posed in the survey frame.
#[derive(Clone, Debug)]
pub struct PosedBlock {
    /// Index into the catalog's blocks.
    pub type_index: usize,
    /// Rotation of `world_from_block`.
    pub rotation: DQuat,
    /// Position of the model origin, survey frame (m).
    pub position: DVec3,
}

/// The ground surface: heights (survey z, m) on the nodes of a (chainage, offset) lattice.
#[derive(Clone, Debug)]
pub struct GroundSurface {
    /// Chainage of node 0 (m).
    pub chainage0: f64,
    /// Offset of node 0 (m).
    pub offset0: f64,
    /// Node spacing both ways (m).
    pub spacing_m: f64,
    /// Nodes along the axis.
    pub chainages: usize,
    /// Nodes across the axis.
    pub offsets: usize,
    /// Height of node `(ic, io)` at `ic * offsets + io` (survey z, m).
    pub z: Vec<f64>,
    /// Nodes whose height came from survey points (the others from the fallback).
    pub measured_nodes: usize,
}

impl GroundSurface {
    /// Ground height at (chainage, offset), bilinear between nodes, clamped at the edges.
    pub fn height(&self, chainage: f64, offset: f64) -> f64 {
        let fc = ((chainage - self.chainage0) / self.spacing_m).clamp(0.0, (self.chainages - 1) as f64 - 1e-9);
        let fo = ((offset - self.offset0) / self.spacing_m).clamp(0.0, (self.offsets - 1) as f64 - 1e-9);
        let (i, j) = (fc.floor() as usize, fo.floor() as usize);
        let (tc, to) = (fc - i as f64, fo - j as f64);
        let z = |i: usize, j: usize| self.z[i * self.offsets + j];
        let a = z(i, j) * (1.0 - to) + z(i, j + 1) * to;
        let b = z(i + 1, j) * (1.0 - to) + z(i + 1, j + 1) * to;
        a * (1.0 - tc) + b * tc
    }

    /// The surface as triangles in a local frame (`world − origin`), normals up.
    pub fn mesh(&self, design: &Design, origin: DVec3) -> (Vec<Vec3>, Vec<[u32; 3]>) {
        let mut vertices = Vec::with_capacity(self.z.len());
        for ic in 0..self.chainages {
            for io in 0..self.offsets {
                let (c, o) = (self.chainage0 + ic as f64 * self.spacing_m, self.offset0 + io as f64 * self.spacing_m);
                let xy = design.world_xy(c, o);
                vertices.push((DVec3::new(xy.x, xy.y, self.z[ic * self.offsets + io]) - origin).as_vec3());
            }
        }
        // (along, across) is a right-handed plan frame when across is left of along.
        let right_handed = design.along().perp_dot(design.across()) > 0.0;
        let mut triangles = Vec::with_capacity(2 * (self.chainages - 1) * (self.offsets - 1));
        for ic in 0..self.chainages - 1 {
            for io in 0..self.offsets - 1 {
                let a = (ic * self.offsets + io) as u32;
                let b = a + self.offsets as u32; // next chainage
                let c = a + 1; // next offset
                let d = b + 1;
                if right_handed {
                    triangles.push([a, b, d]);
                    triangles.push([a, d, c]);
                } else {
                    triangles.push([a, d, b]);
                    triangles.push([a, c, d]);
                }
            }
        }
        (vertices, triangles)
    }
}

/// The fallback ground: the design level at each offset (clamped to the profile's ends)
/// lowered by `thickness_m`, on nodes `spacing_m` apart over the grid widened by `margin_m`.
pub fn fallback_surface(design: &Design, grid: &Grid, thickness_m: f64, spacing_m: f64, margin_m: f64) -> GroundSurface {
    let c0 = grid.chainage0 - margin_m;
    let o0 = grid.offset0 - margin_m;
    let c_len = grid.chainages as f64 * grid.cell_chainage_m + 2.0 * margin_m;
    let o_len = grid.offsets as f64 * grid.cell_offset_m + 2.0 * margin_m;
    let chainages = (c_len / spacing_m).ceil() as usize + 1;
    let offsets = (o_len / spacing_m).ceil() as usize + 1;
    let (lo, hi) = design.offset_range();
    let mut z = Vec::with_capacity(chainages * offsets);
    for _ in 0..chainages {
        for io in 0..offsets {
            let o = (o0 + io as f64 * spacing_m).clamp(lo, hi);
            z.push(design.level_at(o).unwrap_or(design.profile[0].1) - thickness_m);
        }
    }
    GroundSurface { chainage0: c0, offset0: o0, spacing_m, chainages, offsets, z, measured_nodes: 0 }
}

/// What the survey points said.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct SurveyGround {
    /// Survey points inside the grid (widened by the margin) that were looked at.
    pub points_near: usize,
    /// Those farther than the explained distance from every as-built block's surface.
    pub unexplained: usize,
    /// Grid cells whose highest ground came from unexplained points.
    pub cells_measured: usize,
}

/// The unexplained points of `scene` near the grid (survey frame): farther than
/// `explained_m` (m) from the surface of every posed as-built block and outside them.
pub fn unexplained_points(
    scene: &Scene,
    design: &Design,
    grid: &Grid,
    margin_m: f64,
    types: &[BlockType],
    blocks: &[PosedBlock],
    explained_m: f64,
) -> (Vec<DVec3>, usize) {
    let solids: HashMap<usize, parry3d::shape::TriMesh> = blocks
        .iter()
        .map(|b| b.type_index)
        .filter_map(|t| Some((t, solid(&types.get(t)?.mesh.vertices, &types.get(t)?.mesh.triangles)?)))
        .collect();
    let radius: Vec<f64> = types.iter().map(bounding_radius).collect();
    // Blocks binned by plan position for the neighbour search.
    let bin = radius.iter().copied().fold(0.5, f64::max) * 2.0;
    let mut bins: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
    for (k, b) in blocks.iter().enumerate() {
        bins.entry(((b.position.x / bin).floor() as i64, (b.position.y / bin).floor() as i64)).or_default().push(k);
    }
    let (c_lo, c_hi) = (grid.chainage0 - margin_m, grid.chainage0 + grid.chainages as f64 * grid.cell_chainage_m + margin_m);
    let (o_lo, o_hi) = (grid.offset0 - margin_m, grid.offset0 + grid.offsets as f64 * grid.cell_offset_m + margin_m);
    let near: Vec<DVec3> = scene
        .clouds
        .iter()
        .flat_map(|c| c.points.iter().map(|p| scene.origin + p.as_dvec3()))
        .filter(|p| {
            let (c, o) = design.chainage_offset(p.truncate());
            c >= c_lo && c <= c_hi && o >= o_lo && o <= o_hi
        })
        .collect();
    let count = near.len();
    let unexplained = near
        .into_par_iter()
        .filter(|p| {
            let (bx, by) = ((p.x / bin).floor() as i64, (p.y / bin).floor() as i64);
            for dx in -1..=1 {
                for dy in -1..=1 {
                    let Some(list) = bins.get(&(bx + dx, by + dy)) else { continue };
                    for &k in list {
                        let b = &blocks[k];
                        let r = radius.get(b.type_index).copied().unwrap_or(0.0);
                        if p.distance(b.position) > r + explained_m {
                            continue;
                        }
                        let Some(mesh) = solids.get(&b.type_index) else { continue };
                        let q = (b.rotation.inverse() * (*p - b.position)).as_vec3();
                        let proj = mesh.project_local_point(q, false);
                        if proj.is_inside || (proj.point.distance(q) as f64) <= explained_m {
                            return false;
                        }
                    }
                }
            }
            true
        })
        .collect();
    (unexplained, count)
}

/// The ground from unexplained points: per column of `top` with at least
/// [`MIN_GROUND_POINTS`], the [`GROUND_TOP_QUANTILE`] of their heights above the design
/// surface replaces the floor; per lattice node of `surface` with enough points within half a
/// spacing, their median height replaces the fallback height. Call before blocks are added
/// to `top`. Returns the number of grid cells with at least one measured column, and which
/// columns were measured.
pub fn apply_survey_ground(design: &Design, grid: &Grid, points: &[DVec3], top: &mut Top, surface: &mut GroundSurface) -> (usize, Vec<bool>) {
    let mut per_column: Vec<Vec<f64>> = vec![Vec::new(); top.columns_m.len()];
    let mut per_node: Vec<Vec<f64>> = vec![Vec::new(); surface.z.len()];
    for p in points {
        let (c, o) = design.chainage_offset(p.truncate());
        if let (Some(column), Some(level)) = (top.column_of(grid, c, o), design.level_at(o)) {
            per_column[column].push(p.z - level);
        }
        let ic = ((c - surface.chainage0) / surface.spacing_m).round();
        let io = ((o - surface.offset0) / surface.spacing_m).round();
        if ic >= 0.0 && io >= 0.0 && (ic as usize) < surface.chainages && (io as usize) < surface.offsets {
            per_node[ic as usize * surface.offsets + io as usize].push(p.z);
        }
    }
    let mut cells = vec![false; grid.len()];
    let mut measured = vec![false; top.columns_m.len()];
    for (column, mut h) in per_column.into_iter().enumerate() {
        if h.len() >= MIN_GROUND_POINTS {
            top.columns_m[column] = quantile(&mut h, GROUND_TOP_QUANTILE);
            cells[top.cell_of_column(grid, column)] = true;
            measured[column] = true;
        }
    }
    for (node, mut z) in per_node.into_iter().enumerate() {
        if z.len() >= MIN_GROUND_POINTS {
            surface.z[node] = quantile(&mut z, 0.5);
            surface.measured_nodes += 1;
        }
    }
    (cells.iter().filter(|&&m| m).count(), measured)
}

/// Per cell of `grid`: whether the ground the survey measured (`measured` columns of `top`,
/// before any block is added) covers at least half the cell and stands on average within
/// `tolerance_m` of the design surface or above it: armour on site that no planned block
/// explains, or structure.
pub fn measured_ground_reaches(top: &Top, grid: &Grid, measured: &[bool], tolerance_m: f64) -> Vec<bool> {
    let mut sum = vec![0.0; grid.len()];
    let mut count = vec![0usize; grid.len()];
    for (column, &m) in measured.iter().enumerate() {
        if let (true, Some(&h)) = (m, top.columns_m.get(column)) {
            let cell = top.cell_of_column(grid, column);
            sum[cell] += h;
            count[cell] += 1;
        }
    }
    let columns = SUB * SUB;
    (0..grid.len()).map(|c| 2 * count[c] >= columns && sum[c] / count[c] as f64 >= -tolerance_m).collect()
}

fn quantile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    let k = ((v.len() - 1) as f64 * q).round() as usize;
    v[k.min(v.len() - 1)]
}

/// Largest distance of a mesh vertex from the model origin (m).
pub fn bounding_radius(t: &BlockType) -> f64 {
    t.mesh.vertices.iter().map(|v| v.length() as f64).fold(0.0, f64::max)
}
