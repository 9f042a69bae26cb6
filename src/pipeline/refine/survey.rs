//! The survey with its spatial index: which points a posed block explains, which lie
//! inside it or in its free space, and the evidence they add up to.

use crate::pose::model::Side;
use crate::pose::PoseModel;
use glam::{DMat3, DVec3, Vec3};
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use super::params::{BEAM_STEP_REL, RefineParams};
use super::retype::RETYPE_INSIDE_PENALTY;

/// The survey with a spatial index, shared by the refinement steps.
pub struct Survey<'a> {
    /// Points (scene-local).
    pub points: &'a [Vec3],
    /// Sensor code per point (0 UAV, 1 MBES).
    pub sensor: &'a [i32],
    /// Vector from each point back along its beam to the sensor, zero where unknown
    /// ([`Survey::with_beams`]); empty when the survey carries none.
    beams: &'a [Vec3],
    /// Index of the points.
    pub(super) tree: ImmutableKdTree<f32, 3>,
    /// Highest point per plan cell of [`TOP_CELL_M`] (z, and whether it is an MBES
    /// sounding): the observed top surface.
    top: std::collections::HashMap<(i32, i32), (f32, bool)>,
}

/// Plan cell of the observed top surface (m).
pub const TOP_CELL_M: f32 = 0.1;

fn top_cell(p: Vec3) -> (i32, i32) {
    ((p.x / TOP_CELL_M).floor() as i32, (p.y / TOP_CELL_M).floor() as i32)
}

impl<'a> Survey<'a> {
    /// Indexes the points; `None` when the index cannot be built (no points).
    pub fn new(points: &'a [Vec3], sensor: &'a [i32]) -> Option<Survey<'a>> {
        let entries: Vec<[f32; 3]> = points.iter().map(|p| p.to_array()).collect();
        let tree = ImmutableKdTree::new_from_slice(&entries).ok()?;
        let mut top = std::collections::HashMap::new();
        for (i, p) in points.iter().enumerate() {
            let z = top.entry(top_cell(*p)).or_insert((f32::MIN, false));
            if p.z > z.0 {
                *z = (p.z, sensor.get(i) == Some(&1));
            }
        }
        Some(Survey { points, sensor, beams: &[], tree, top })
    }

    /// The survey with each point's beam vector (from the point to the sensor; zero where
    /// unknown): the water a sounding's beam passed through is free, so a posed block
    /// whose solid that beam crosses is not there ([`Self::explained_and_inside`]).
    pub fn with_beams(self, beams: &'a [Vec3]) -> Survey<'a> {
        Survey { beams, ..self }
    }

    /// Whether a beam (model frame: from the point at `x` along the unit `beam` to the
    /// sensor `length` away) runs through the solid, deeper than `tol`, between `start` from
    /// the point and where it leaves the model's bounding sphere; sampled every `step`.
    fn beam_crosses(model: &PoseModel, x: Vec3, beam: Vec3, length: f32, tol: f32, start: f32, step: f32) -> bool {
        let radius = model.radius;
        // |x + t·beam|² = radius², beam of unit length.
        let b = x.dot(beam);
        let disc = b * b - (x.length_squared() - radius * radius);
        if disc <= 0.0 {
            return false;
        }
        let root = disc.sqrt();
        let (enter, exit) = (-b - root, (-b + root).min(length));
        // Samples every `step`, skipping those the clearance shows are not in the solid.
        let mut t = enter.max(start);
        while t < exit {
            let Some(clear) = model.surface.clearance(x + beam * t, tol) else { return true };
            t += step * (clear / step).ceil().max(1.0);
        }
        false
    }

    /// Share of the posed model's surface samples that lie in observed free space: more
    /// than the margin ([`RefineParams::free_space_margin_m`], or the MBES one where the
    /// highest point is a sounding) above the highest survey point of their plan cell and
    /// its eight neighbours. The UAV looks down, so nothing can hide there; a right pose
    /// has next to none, a pose poking out of the surface (a block fitted into the ground,
    /// or turned wrongly) has many. Cells without points say nothing (data gaps).
    pub fn free_space_share(&self, model: &PoseModel, rotation: DMat3, position: DVec3, p: &RefineParams) -> f32 {
        let r = rotation.as_mat3();
        let t = position.as_vec3();
        let (mut free, mut known) = (0usize, 0usize);
        for (s, _) in &model.samples {
            let w = r * *s + t;
            let (cx, cy) = top_cell(w);
            // The highest point of the cell and its eight neighbours: a sparse or noisy
            // survey (MBES) leaves single cells with only a flank point below a top
            // that is there.
            let top = (-1..=1).flat_map(|dx| (-1..=1).map(move |dy| (cx + dx, cy + dy))).filter_map(|c| self.top.get(&c).copied()).reduce(|a, b| if b.0 > a.0 { b } else { a });
            if let Some((z, mbes)) = top {
                known += 1;
                let margin = if mbes { p.free_space_margin_mbes_m } else { p.free_space_margin_m };
                if w.z > z + margin {
                    free += 1;
                }
            }
        }
        free as f32 / known.max(1) as f32
    }

    /// Whether point `i` is an MBES sounding.
    pub(super) fn is_mbes(&self, i: u32) -> bool {
        self.sensor.get(i as usize) == Some(&1)
    }

    /// Whether most of a posed block's `explained` points are MBES soundings.
    pub(super) fn mostly_mbes(&self, explained: &[(u32, f32)]) -> bool {
        explained.iter().filter(|(i, _)| self.is_mbes(*i)).count() * 2 > explained.len()
    }

    pub(super) fn tolerance(&self, i: usize, p: &RefineParams) -> f32 {
        if self.sensor.get(i) == Some(&1) { p.mbes_tolerance_m } else { p.uav_tolerance_m }
    }

    /// Connected components of the points where `mask` is set, linked within `link` (m):
    /// a component id per point (−1 outside the mask), numbered in point order.
    pub fn components(&self, mask: &[bool], link: f32) -> Vec<i32> {
        let n = self.points.len();
        let mut parent: Vec<u32> = (0..n as u32).collect();
        fn root(parent: &mut [u32], mut i: u32) -> u32 {
            while parent[i as usize] != i {
                parent[i as usize] = parent[parent[i as usize] as usize];
                i = parent[i as usize];
            }
            i
        }
        // The links (each once, from the lower index) are found in parallel, in chunks of
        // points; the union is order-free (a component's root is its lowest index), so the
        // result does not depend on the threads.
        use rayon::prelude::*;
        let masked = |i: usize| mask.get(i).copied().unwrap_or(false);
        const CHUNK: usize = 4096;
        let links: Vec<Vec<(u32, u32)>> = (0..n.div_ceil(CHUNK))
            .into_par_iter()
            .map(|c| {
                let mut out = Vec::new();
                for i in (c * CHUNK..((c + 1) * CHUNK).min(n)).filter(|&i| masked(i)) {
                    let found = self.tree.query(&self.points[i].to_array()).within::<SquaredEuclidean<f32>>(link * link).unsorted().execute();
                    out.extend(found.iter().map(|nb| nb.item as usize).filter(|&j| j > i && masked(j)).map(|j| (i as u32, j as u32)));
                }
                out
            })
            .collect();
        for (i, j) in links.into_iter().flatten() {
            let (a, b) = (root(&mut parent, i), root(&mut parent, j));
            if a != b {
                parent[a.max(b) as usize] = a.min(b);
            }
        }
        let mut ids = std::collections::HashMap::new();
        (0..n)
            .map(|i| {
                if !mask.get(i).copied().unwrap_or(false) {
                    return -1;
                }
                let r = root(&mut parent, i as u32);
                let next = ids.len() as i32;
                *ids.entry(r).or_insert(next)
            })
            .collect()
    }

    /// Indices of the points within `radius` of `centre`, ascending.
    pub fn within(&self, centre: Vec3, radius: f32) -> Vec<u32> {
        let found = self.tree.query(&centre.to_array()).within::<SquaredEuclidean<f32>>(radius * radius).unsorted().execute();
        let mut out: Vec<u32> = found.iter().map(|n| n.item).collect();
        out.sort_unstable();
        out
    }

    /// Points within tolerance of the block's posed surface: (index, distance).
    pub(super) fn explained(&self, model: &PoseModel, rotation: DMat3, position: DVec3, p: &RefineParams) -> Vec<(u32, f32)> {
        self.classify(model, rotation, position, p, false).0
    }

    /// How much the survey says a block of a type is where it is posed: each explained
    /// point weighs by how close it lies (1 − (d / tolerance)²), and each point observed
    /// inside the solid takes [`RETYPE_INSIDE_PENALTY`] away (surface cannot be seen inside
    /// a block; a too-big type swallows its neighbours' surface).
    pub fn evidence<'e>(&self, explained: impl IntoIterator<Item = &'e (u32, f32)>, inside: usize, p: &RefineParams) -> f32 {
        let close: f32 = explained.into_iter().map(|&(i, d)| 1.0 - (d / self.tolerance(i as usize, p)).powi(2)).sum();
        close - RETYPE_INSIDE_PENALTY * inside as f32
    }

    /// An upper bound of [`Self::evidence`] of a posed block, without marching beams or
    /// counting points inside: the closeness of every point within tolerance of its
    /// surface. A trial whose bound does not beat a bar cannot win.
    pub fn evidence_bound(&self, model: &PoseModel, rotation: DMat3, position: DVec3, p: &RefineParams) -> f32 {
        let reach = model.radius + p.mbes_tolerance_m.max(p.uav_tolerance_m);
        let rt = rotation.transpose();
        let found = self.tree.query(&position.as_vec3().to_array()).within::<SquaredEuclidean<f32>>(reach * reach).unsorted().execute();
        found
            .iter()
            .map(|n| {
                let i = n.item as usize;
                let tol = self.tolerance(i, p);
                let x = (rt * (self.points[i].as_dvec3() - position)).as_vec3();
                match model.surface.side(x, tol) {
                    Side::Within(d) => 1.0 - (d / tol).powi(2),
                    _ => 0.0,
                }
            })
            .sum()
    }

    /// [`Self::explained`], and the number of points inside the posed solid deeper than
    /// the tolerance: observed surface inside a block means the block is not there (a fit
    /// sunk into the ground or spanning two blocks).
    pub fn explained_and_inside(&self, model: &PoseModel, rotation: DMat3, position: DVec3, p: &RefineParams) -> (Vec<(u32, f32)>, usize) {
        let (out, inside, crossed) = self.explained_inside_crossed(model, rotation, position, p);
        (out, inside + crossed)
    }

    /// [`Self::explained`], the points inside the solid, and the points outside it whose beam crosses it.
    pub fn explained_inside_crossed(&self, model: &PoseModel, rotation: DMat3, position: DVec3, p: &RefineParams) -> (Vec<(u32, f32)>, usize, usize) {
        self.classify(model, rotation, position, p, true)
    }

    /// [`Self::explained_inside_crossed`]; with `count_outside` false the beams of points
    /// beyond the tolerance are not marched (they are neither explained nor inside) and
    /// `crossed` counts only points within it.
    fn classify(&self, model: &PoseModel, rotation: DMat3, position: DVec3, p: &RefineParams, count_outside: bool) -> (Vec<(u32, f32)>, usize, usize) {
        let reach = model.radius + p.mbes_tolerance_m.max(p.uav_tolerance_m);
        let rt = rotation.transpose();
        let found = self.tree.query(&position.as_vec3().to_array()).within::<SquaredEuclidean<f32>>(reach * reach).unsorted().execute();
        let (mut inside, mut crossed) = (0, 0);
        let mut out = Vec::new();
        let rt32 = rt.as_mat3();
        let step = model.diameter * BEAM_STEP_REL;
        for n in &found {
            let i = n.item as usize;
            let tol = self.tolerance(i, p);
            let x = (rt * (self.points[i].as_dvec3() - position)).as_vec3();
            let side = model.surface.side(x, tol);
            match side {
                Side::Inside => {
                    inside += 1;
                    continue;
                }
                Side::Outside if !count_outside => continue,
                _ => {}
            }
            // A point whose beam ran through the solid could not have been seen.
            let beam = self.beams.get(i).copied().unwrap_or(Vec3::ZERO);
            let length = beam.length();
            if length > 0.0 && Self::beam_crosses(model, x, rt32 * (beam / length), length, tol, p.beam_start_tolerances * tol, step) {
                crossed += 1;
                continue;
            }
            if let Side::Within(d) = side {
                out.push((i as u32, d));
            }
        }
        out.sort_by_key(|e| e.0);
        (out, inside, crossed)
    }
}
