//! MBES survey lines aligned to each other, and to the UAV cloud where they meet it, before
//! detection. Swaths of one survey are often a few centimetres off each other (heave, tide,
//! roll residuals); where two overlap, every block they both see is measured twice, a few
//! centimetres apart, and no pose fits both.
//!
//! A sounding's line is known from its beam (the vector to the transducer,
//! [`super::BEAM_FIELDS`]): soundings whose transducer positions link within
//! [`SwathParams::link_m`] in plan are one line. Each line gets one translation (by default
//! vertical only, [`SwathParams::vertical_only`]), found by
//! least squares on the point-to-plane distances between overlapping lines (and the UAV
//! cloud, which stays where it is when the lines meet it; else the lines' mean translation
//! is held at zero, so the survey's datum does not move), reweighted (Huber) and repeated.
//! Clouds without beams are left as they are.

use super::{Scene, Sensor};
use glam::Vec3;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{DMatrix, DVector, Matrix3, SymmetricEigen};
use std::collections::HashMap;
use std::num::NonZero;

/// Settings of [`align_swaths`].
#[derive(Clone, Debug, PartialEq)]
pub struct SwathParams {
    /// Transducer positions fall in plan cells of this size (m); soundings whose cells touch
    /// belong to one line. Lines that cross, or run on through a turn, join into one.
    pub link_m: f32,
    /// Lines with fewer soundings are left as they are.
    pub min_points: usize,
    /// A sounding pairs with the nearest point of another line or the UAV cloud within this (m).
    pub pair_m: f32,
    /// Soundings sampled per line and round.
    pub samples: usize,
    /// Neighbours of the plane a sounding is measured against.
    pub plane_k: usize,
    /// Rounds of pairing and solving.
    pub rounds: usize,
    /// A solution that moves a line further than this is not applied (m).
    pub max_shift_m: f32,
    /// Lines move only up and down (the default): heave, tide and draft errors are
    /// vertical, while the horizontal disagreement of two lines over blocks is mostly the
    /// beam's blur, which differs with the angle each line sees a face at.
    pub vertical_only: bool,
}

impl Default for SwathParams {
    fn default() -> Self {
        SwathParams {
            link_m: 1.0,
            min_points: 300,
            pair_m: 0.25,
            samples: 4000,
            plane_k: 12,
            rounds: 4,
            max_shift_m: 0.5,
            vertical_only: true,
        }
    }
}

/// What [`align_swaths`] found and did.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct SwathReport {
    /// MBES survey lines found (with at least `min_points` soundings).
    pub lines: usize,
    /// Whether the lines were aligned to the UAV cloud (else to their own mean).
    pub to_uav: bool,
    /// Translation found for each line (m), in the order the lines were found; applied
    /// unless `skipped` says why not.
    pub shifts_m: Vec<[f32; 3]>,
    /// Median distance of a sounding to the surface of another line or the UAV cloud near
    /// it, in the first round (m).
    pub gap_before_m: f32,
    /// The same once the lines are moved (pairs made afresh) (m).
    pub gap_after_m: f32,
    /// Why nothing was applied, when nothing was.
    pub skipped: Option<String>,
}

impl SwathReport {
    /// What alignment did, in one line for people.
    pub fn summary(&self) -> String {
        let to = if self.to_uav { "onto the UAV cloud" } else { "onto each other" };
        match &self.skipped {
            Some(why) => format!("swaths: {} MBES lines, not moved: {why}", self.lines),
            None => {
                let shifts: Vec<String> = self.shifts_m.iter().map(|s| format!("({:+.1}, {:+.1}, {:+.1})", 100.0 * s[0], 100.0 * s[1], 100.0 * s[2])).collect();
                format!(
                    "swaths: {} MBES lines moved {to} by {} cm; median gap between overlapping soundings {:.1} → {:.1} cm",
                    self.lines,
                    shifts.join(" "),
                    100.0 * self.gap_before_m,
                    100.0 * self.gap_after_m
                )
            }
        }
    }
}

/// Whether any cloud of the scene carries beams, so that [`align_swaths`] has lines to find.
pub fn has_beams(scene: &Scene) -> bool {
    scene.clouds.iter().any(|c| c.field(super::BEAM_FIELDS[0]).is_some())
}

/// A point of the scene: cloud, index.
type At = (usize, usize);

/// Aligns the scene's MBES survey lines ([module notes](self)); `None` when there is nothing
/// to align (no beams, or one line and no UAV cloud).
pub fn align_swaths(scene: &mut Scene, params: &SwathParams) -> Option<SwathReport> {
    let (lines, uav) = groups(scene, params);
    if lines.is_empty() || (lines.len() < 2 && uav.len() < params.min_points) {
        return None;
    }
    let mut groups: Vec<Vec<At>> = Vec::with_capacity(lines.len() + 1);
    let with_uav = uav.len() >= params.min_points;
    if with_uav {
        groups.push(uav);
    }
    groups.extend(lines);
    let first_line = usize::from(with_uav);
    let mut points: Vec<Vec<Vec3>> = groups.iter().map(|g| g.iter().map(|&(c, i)| scene.clouds[c].points[i]).collect()).collect();
    let mut shifts = vec![Vec3::ZERO; groups.len()];
    let mut gap_before = None;
    let mut gap = 0.0;
    let mut to_uav = false;
    for _ in 0..params.rounds.max(1) {
        let trees: Vec<Option<ImmutableKdTree<f32, 3>>> = points.iter().map(|p| tree(p)).collect();
        let pairs = pairs(&points, &trees, params);
        if pairs.is_empty() && gap_before.is_none() {
            return Some(SwathReport { lines: groups.len() - first_line, skipped: Some("no two lines overlap: left as measured".into()), ..SwathReport::default() });
        }
        gap = median_abs(&pairs);
        gap_before.get_or_insert(gap);
        to_uav = with_uav && pairs.iter().any(|p| p.a == 0 || p.b == 0);
        let Some(step) = solve(&pairs, groups.len(), if to_uav { Some(0) } else { None }, first_line, params.vertical_only) else { break };
        for (k, s) in step.iter().enumerate() {
            // The UAV cloud, once the lines meet it, holds still.
            if to_uav && k == 0 {
                continue;
            }
            shifts[k] += *s;
            for p in &mut points[k] {
                *p += *s;
            }
        }
        if step.iter().all(|s| s.length() < 1e-4) {
            break;
        }
    }
    // The gap after the last step.
    let trees: Vec<Option<ImmutableKdTree<f32, 3>>> = points.iter().map(|p| tree(p)).collect();
    let gap_after = median_abs(&pairs(&points, &trees, params));
    let mut report = SwathReport {
        lines: groups.len() - first_line,
        to_uav,
        shifts_m: shifts[first_line..].iter().map(|s| s.to_array()).collect(),
        gap_before_m: gap_before.unwrap_or(gap),
        gap_after_m: gap_after,
        skipped: None,
    };
    if let Some(s) = shifts.iter().find(|s| s.length() > params.max_shift_m) {
        report.skipped = Some(format!("a line would move {:.2} m (more than {:.2} m): left as measured", s.length(), params.max_shift_m));
        return Some(report);
    }
    if !(gap_after < report.gap_before_m) {
        report.skipped = Some("the lines agree no better once moved: left as measured".into());
        return Some(report);
    }
    for (g, s) in groups.iter().zip(&shifts) {
        for &(c, i) in g {
            scene.clouds[c].points[i] += *s;
        }
    }
    let origin = scene.origin;
    for c in &mut scene.clouds {
        c.recompute_bounds(origin);
    }
    Some(report)
}

/// The MBES lines (soundings with beams, grouped by where their transducer was) and the UAV
/// points of the scene.
fn groups(scene: &Scene, params: &SwathParams) -> (Vec<Vec<At>>, Vec<At>) {
    let mut uav = Vec::new();
    let mut soundings: Vec<(At, (i32, i32))> = Vec::new();
    let cell = params.link_m.max(1e-3);
    for (c, cloud) in scene.clouds.iter().enumerate() {
        for (i, p) in cloud.points.iter().enumerate() {
            let Some(code) = cloud.sensor_code(i) else { continue };
            if code == Sensor::Uav.code() {
                uav.push((c, i));
            } else if code == Sensor::Mbes.code() {
                if let Some(beam) = cloud.beam(i) {
                    let t = *p + beam;
                    soundings.push(((c, i), ((t.x / cell).floor() as i32, (t.y / cell).floor() as i32)));
                }
            }
        }
    }
    // Occupied transducer cells, linked to their eight neighbours: one component per line.
    let mut index: HashMap<(i32, i32), usize> = HashMap::new();
    for (_, key) in &soundings {
        let n = index.len();
        index.entry(*key).or_insert(n);
    }
    let mut parent: Vec<usize> = (0..index.len()).collect();
    fn root(parent: &mut [usize], mut x: usize) -> usize {
        while parent[x] != x {
            parent[x] = parent[parent[x]];
            x = parent[x];
        }
        x
    }
    let cells: Vec<((i32, i32), usize)> = index.iter().map(|(k, v)| (*k, *v)).collect();
    for ((x, y), a) in &cells {
        for (dx, dy) in [(1, -1), (1, 0), (1, 1), (0, 1)] {
            if let Some(&b) = index.get(&(x + dx, y + dy)) {
                let (ra, rb) = (root(&mut parent, *a), root(&mut parent, b));
                if ra != rb {
                    parent[ra.max(rb)] = ra.min(rb);
                }
            }
        }
    }
    let mut by_root: HashMap<usize, Vec<At>> = HashMap::new();
    let mut order: Vec<usize> = Vec::new();
    for (at, key) in &soundings {
        let Some(&cell) = index.get(key) else { continue };
        let r = root(&mut parent, cell);
        by_root.entry(r).or_insert_with(|| {
            order.push(r);
            Vec::new()
        }).push(*at);
    }
    // Lines in the order of their first sounding, so that the report is stable.
    let lines = order.into_iter().filter_map(|r| by_root.remove(&r)).filter(|l| l.len() >= params.min_points).collect();
    (lines, uav)
}

fn tree(points: &[Vec3]) -> Option<ImmutableKdTree<f32, 3>> {
    if points.len() < 3 {
        return None;
    }
    let entries: Vec<[f32; 3]> = points.iter().map(|p| p.to_array()).collect();
    ImmutableKdTree::new_from_slice(&entries).ok()
}

/// A sounding of group `a` against the plane of group `b` around its nearest point:
/// `normal · (p_a − q_b) = gap`.
struct Pair {
    a: usize,
    b: usize,
    normal: Vec3,
    gap: f32,
}

fn pairs(points: &[Vec<Vec3>], trees: &[Option<ImmutableKdTree<f32, 3>>], params: &SwathParams) -> Vec<Pair> {
    use rayon::prelude::*;
    let Some(k) = NonZero::new(params.plane_k.max(3)) else { return Vec::new() };
    let pair2 = params.pair_m * params.pair_m;
    (0..points.len())
        .into_par_iter()
        .flat_map_iter(|a| {
            let stride = points[a].len().div_ceil(params.samples.max(1)).max(1);
            let mut out = Vec::new();
            for p in points[a].iter().step_by(stride) {
                for (b, t) in trees.iter().enumerate() {
                    let Some(t) = t.as_ref().filter(|_| b != a) else { continue };
                    let nn = t.query(&p.to_array()).nearest_one::<SquaredEuclidean<f32>>().execute();
                    if nn.distance > pair2 {
                        continue;
                    }
                    let around = t.query(&p.to_array()).nearest_n::<SquaredEuclidean<f32>>(k).execute();
                    let Some((normal, centre)) = plane(around.iter().filter_map(|r| points[b].get(r.item as usize).copied())) else { continue };
                    out.push(Pair { a, b, normal, gap: normal.dot(*p - centre) });
                }
            }
            out
        })
        .collect()
}

/// The least-squares plane of a neighbourhood: unit normal and centroid.
fn plane(points: impl Iterator<Item = Vec3> + Clone) -> Option<(Vec3, Vec3)> {
    let (sum, n) = points.clone().fold((Vec3::ZERO, 0usize), |(s, n), p| (s + p, n + 1));
    if n < 3 {
        return None;
    }
    let mean = sum / n as f32;
    let mut c = Matrix3::<f32>::zeros();
    for p in points {
        let d = nalgebra::Vector3::new(p.x - mean.x, p.y - mean.y, p.z - mean.z);
        c += d * d.transpose();
    }
    let eig = SymmetricEigen::new(c);
    let (imin, _) = eig.eigenvalues.iter().enumerate().min_by(|a, b| a.1.total_cmp(b.1))?;
    let v = eig.eigenvectors.column(imin);
    Some((Vec3::new(v[0], v[1], v[2]).try_normalize()?, mean))
}

fn median_abs(pairs: &[Pair]) -> f32 {
    let mut g: Vec<f32> = pairs.iter().map(|p| p.gap.abs()).collect();
    if g.is_empty() {
        return 0.0;
    }
    g.sort_by(f32::total_cmp);
    g[g.len() / 2]
}

/// One least-squares step of the groups' translations: minimises Σ w (n · (s_a − s_b) + gap)²
/// with Huber weights; `fixed` holds a group still, else the lines (from `first_line` on)
/// keep a mean step of zero. `None` when the system cannot be solved.
fn solve(pairs: &[Pair], groups: usize, fixed: Option<usize>, first_line: usize, vertical_only: bool) -> Option<Vec<Vec3>> {
    if pairs.is_empty() {
        return None;
    }
    let n = 3 * groups;
    let sigma = (median_abs(pairs) / 0.6745).max(1e-4);
    let huber = 1.5 * sigma;
    let mut ata = DMatrix::<f64>::zeros(n, n);
    let mut atb = DVector::<f64>::zeros(n);
    for p in pairs {
        let w = if p.gap.abs() <= huber { 1.0 } else { f64::from(huber / p.gap.abs()) };
        let nv = [f64::from(p.normal.x), f64::from(p.normal.y), f64::from(p.normal.z)];
        // Row: n · s_a − n · s_b = −gap.
        let mut row: Vec<(usize, f64)> = Vec::with_capacity(6);
        for (axis, v) in nv.iter().enumerate() {
            row.push((3 * p.a + axis, *v));
            row.push((3 * p.b + axis, -*v));
        }
        for &(i, vi) in &row {
            atb[i] += w * vi * -f64::from(p.gap);
            for &(j, vj) in &row {
                ata[(i, j)] += w * vi * vj;
            }
        }
    }
    // A small pull towards no step for directions no pair constrains (a flat bed says
    // nothing about horizontal shifts).
    let scale = ata.diagonal().iter().copied().fold(0.0, f64::max).max(1.0);
    for i in 0..n {
        ata[(i, i)] += 1e-6 * scale;
    }
    let gauge = 1e3 * scale;
    if vertical_only {
        for g in 0..groups {
            for axis in 0..2 {
                ata[(3 * g + axis, 3 * g + axis)] += gauge;
            }
        }
    }
    match fixed {
        Some(g) => {
            for axis in 0..3 {
                ata[(3 * g + axis, 3 * g + axis)] += gauge;
            }
        }
        None => {
            // Σ over the lines of each axis' step = 0.
            for axis in 0..3 {
                for i in first_line..groups {
                    for j in first_line..groups {
                        ata[(3 * i + axis, 3 * j + axis)] += gauge;
                    }
                }
            }
        }
    }
    let x = ata.cholesky()?.solve(&atb);
    Some((0..groups).map(|g| Vec3::new(x[3 * g] as f32, x[3 * g + 1] as f32, x[3 * g + 2] as f32)).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cloud::{Cloud, Field, FieldValues};
    use glam::DVec3;

    /// Soundings of a wavy bed from lines along x at the given y, each moved by its offset.
    fn survey(lines: &[(f32, Vec3)]) -> Scene {
        let mut cloud = Cloud::new(Sensor::Mbes);
        let mut beams: [Vec<f64>; 3] = [Vec::new(), Vec::new(), Vec::new()];
        let surface = |x: f32, y: f32| 0.4 * (x * 1.3).sin() + 0.3 * (y * 0.9).cos() + 0.2 * (x * 0.5 + y * 0.7).sin();
        for &(ty, offset) in lines {
            for i in 0..60 {
                for j in 0..50 {
                    let x = i as f32 * 0.1;
                    let y = ty - 2.5 + j as f32 * 0.1 + 0.013 * i as f32 % 0.05;
                    let p = Vec3::new(x, y, surface(x, y)) + offset;
                    let ship = Vec3::new(x, ty, 10.0);
                    cloud.points.push(p);
                    for (axis, v) in (ship - p).to_array().iter().enumerate() {
                        beams[axis].push(f64::from(*v));
                    }
                }
            }
        }
        for (name, values) in crate::cloud::BEAM_FIELDS.iter().zip(beams) {
            cloud.fields.push(Field { name: name.to_string(), values: FieldValues::Double(values) });
        }
        cloud.recompute_bounds(DVec3::ZERO);
        Scene { origin: DVec3::ZERO, clouds: vec![cloud] }
    }

    #[test]
    fn overlapping_lines_come_together_about_their_mean() {
        // Three lines 3 m apart, each 5 m wide: neighbours overlap by 2 m.
        let offsets = [Vec3::new(0.03, -0.02, 0.04), Vec3::new(-0.01, 0.03, -0.05), Vec3::new(-0.02, -0.01, 0.01)];
        let mut scene = survey(&[(0.0, offsets[0]), (3.0, offsets[1]), (6.0, offsets[2])]);
        let before = scene.clone();
        let r = align_swaths(&mut scene, &SwathParams { vertical_only: false, ..SwathParams::default() }).expect("lines to align");
        assert_eq!(r.lines, 3);
        assert!(!r.to_uav && r.skipped.is_none(), "{r:?}");
        assert!(r.gap_after_m < 0.5 * r.gap_before_m, "{r:?}");
        // Each line moved back by its own offset (the mean offset is zero), to within 1 cm.
        for (k, s) in r.shifts_m.iter().enumerate() {
            let moved = Vec3::from_array(*s);
            assert!((moved + offsets[k]).length() < 0.01, "line {k}: moved {moved:?}, was off by {:?}", offsets[k]);
        }
        let moved = scene.clouds[0].points[0] - before.clouds[0].points[0];
        assert!((moved - Vec3::from_array(r.shifts_m[0])).length() < 1e-6);
    }

    #[test]
    fn by_default_lines_move_only_vertically() {
        let offsets = [Vec3::new(0.03, 0.0, 0.04), Vec3::new(-0.01, 0.0, -0.05), Vec3::new(-0.02, 0.0, 0.01)];
        let mut scene = survey(&[(0.0, offsets[0]), (3.0, offsets[1]), (6.0, offsets[2])]);
        let r = align_swaths(&mut scene, &SwathParams::default()).expect("lines to align");
        for (k, s) in r.shifts_m.iter().enumerate() {
            assert!(s[0].abs() < 1e-3 && s[1].abs() < 1e-3, "line {k} moved sideways: {s:?}");
            assert!((s[2] + offsets[k].z).abs() < 0.01, "line {k}: moved {s:?}, was off by {:?}", offsets[k]);
        }
        assert!(r.summary().contains("3 MBES lines moved onto each other"), "{}", r.summary());
    }

    #[test]
    fn lines_move_onto_the_uav_cloud_which_stays() {
        let offsets = [Vec3::new(0.0, 0.0, 0.06), Vec3::new(0.0, 0.0, 0.02)];
        let mut scene = survey(&[(0.0, offsets[0]), (3.0, offsets[1])]);
        // The UAV saw the same surface where it is, without beams.
        let mut uav = Cloud::new(Sensor::Uav);
        let lines = survey(&[(0.0, Vec3::ZERO), (3.0, Vec3::ZERO)]);
        uav.points = lines.clouds[0].points.iter().step_by(2).copied().collect();
        uav.recompute_bounds(DVec3::ZERO);
        scene.clouds.push(uav);
        let before = scene.clouds[1].points.clone();
        let r = align_swaths(&mut scene, &SwathParams::default()).expect("lines to align");
        assert!(r.to_uav && r.skipped.is_none(), "{r:?}");
        for (k, s) in r.shifts_m.iter().enumerate() {
            assert!((s[2] + offsets[k].z).abs() < 0.01, "line {k}: moved {s:?}, was off by {:?}", offsets[k]);
        }
        assert_eq!(scene.clouds[1].points, before, "the UAV cloud moved");
    }

    #[test]
    fn one_line_or_no_beams_is_left_alone() {
        let mut one = survey(&[(0.0, Vec3::new(0.0, 0.0, 0.05))]);
        assert!(align_swaths(&mut one, &SwathParams::default()).is_none());
        let mut no_beams = survey(&[(0.0, Vec3::ZERO), (3.0, Vec3::new(0.0, 0.0, 0.05))]);
        no_beams.clouds[0].fields.clear();
        let before = no_beams.clone();
        assert!(align_swaths(&mut no_beams, &SwathParams::default()).is_none());
        assert_eq!(no_beams.clouds[0].points, before.clouds[0].points);
    }
}
