//! The model side of PPF matching: a block type's surface samples, subsampled with
//! normals, and the hash table of all their point pairs.
//!
//! The table is stored compactly (CSR): `offsets[key]..offsets[key + 1]` index `entries`,
//! each entry the model reference point and the pair's planar angle φ. Models are built
//! once per (mesh hash, parameters) and cached on disk ([`PoseModel::load_or_build`]).

use super::ppf::{Quantizer, feature, planar_angle, to_x_frame};
use super::closest_grid::{ClosestGrid, Nearest, Within};
use super::subsample::subsample;
use super::{ModelParams, PoseError};
use crate::catalog::BlockType;
use crate::geom::SymmetryGroup;
use glam::Vec3;
use std::path::{Path, PathBuf};

/// Magic and version of cache files.
const CACHE_MAGIC: &[u8; 8] = b"BSPPF03\0";

/// Sub-steps of the stored planar angle (alpha_bins ≤ 32, so 2·32·1024 fits u16).
pub const PHI_SCALE: f32 = 1024.0;
/// Most model points (the reference index is a u16).
pub const MAX_MODEL_POINTS: usize = 65_535;

/// One table entry: a model pair seen from its reference point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairEntry {
    /// Index of the reference model point.
    pub reference: u16,
    /// Planar angle φ of the pair in units of 1/[`PHI_SCALE`] angle step, shifted into
    /// `[alpha_bins, 2·alpha_bins)` steps so that voting needs only integer arithmetic.
    pub phi_q: u16,
}

/// Everything PPF matching needs of one block type.
pub struct PoseModel {
    /// Catalog name of the type.
    pub type_name: String,
    /// Largest extent of the mesh (m).
    pub diameter: f32,
    /// Largest distance of the surface from the model origin (m): the bounding sphere.
    pub radius: f32,
    /// Height of the type (m), used by the scores' reports.
    pub height: f64,
    /// The quantiser of features.
    pub quantizer: Quantizer,
    /// Subsampled model points (model frame).
    pub points: Vec<Vec3>,
    /// Their outward unit normals.
    pub normals: Vec<Vec3>,
    /// CSR offsets, `quantizer.key_count() + 1` long.
    pub offsets: Vec<u32>,
    /// CSR entries.
    pub entries: Vec<PairEntry>,
    /// Dense surface samples (model frame) with normals, for the visibility score.
    pub samples: Vec<(Vec3, Vec3)>,
    /// The exact mesh surface (closest points for ICP and the scores).
    pub surface: MeshSurface,
    /// The symmetry group of the type.
    pub symmetry: SymmetryGroup,
    /// The parameters it was built with.
    pub params: ModelParams,
}

/// Band around the surface within which closest-point answers come from the grid, ×
/// the block's diameter (ICP's widest trimming distance is 0.1 ×).
pub const GRID_BAND_REL: f32 = 0.15;
/// Edge of a grid cell, × the block's diameter.
pub const GRID_CELL_REL: f32 = 1.0 / 32.0;

/// The block mesh as a [`ClosestGrid`]: candidate triangles for closest points near the
/// surface, parry's shape for rays and points far from it, triangle normals.
pub struct MeshSurface {
    grid: ClosestGrid,
}

/// Where a point lies against a block's surface ([`MeshSurface::side`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Side {
    /// Within the asked distance of the surface, at this distance.
    Within(f32),
    /// Farther, inside the solid.
    Inside,
    /// Farther, outside.
    Outside,
}

impl MeshSurface {
    /// The surface of a block type; errors when the mesh has no valid triangles.
    pub fn new(block: &BlockType) -> Result<MeshSurface, PoseError> {
        let no_surface = || PoseError::NoSurface { type_name: block.name.clone() };
        // The grid checks the indices and vertices (None for an unusable mesh).
        let normals: Vec<Vec3> = (0..block.mesh.triangles.len()).map(|t| block.mesh.triangle_normal(t)).collect();
        let d = block.diameter as f32;
        let grid = ClosestGrid::new(&block.mesh.vertices, &block.mesh.triangles, &normals, GRID_BAND_REL * d, GRID_CELL_REL * d)
            .ok_or_else(no_surface)?;
        Ok(MeshSurface { grid })
    }

    /// The closest surface point to `p` (model frame) and the normal there, if closer
    /// than `max_dist`.
    #[inline]
    pub fn closest(&self, p: Vec3, max_dist: f32) -> Option<(Vec3, Vec3)> {
        match self.grid.nearest_within(p, max_dist) {
            Within::Surface { point, triangle } => return Some((point, self.normal(triangle))),
            Within::Clear { .. } => return None,
            Within::Unknown => {}
        }
        match self.grid.nearest(p) {
            Nearest::Surface { point, triangle } => {
                (point.distance_squared(p) <= max_dist * max_dist).then(|| (point, self.normal(triangle)))
            }
            Nearest::Far { .. } if max_dist <= self.grid.band() => None,
            Nearest::Far { .. } => self.closest_far(p, max_dist),
        }
    }

    /// Distance from `p` (model frame) to the surface.
    #[inline]
    pub fn distance(&self, p: Vec3) -> f32 {
        match self.grid.nearest(p) {
            Nearest::Surface { point, .. } => point.distance(p),
            Nearest::Far { .. } => self.closest_far(p, f32::MAX).map_or(f32::INFINITY, |(c, _)| c.distance(p)),
        }
    }

    /// Whether `p` (model frame) is within `max_dist` of the surface, and if not, on which
    /// side (by the normal of the closest triangle).
    #[inline]
    pub fn side(&self, p: Vec3, max_dist: f32) -> Side {
        let near = |c: Vec3, n: Vec3| {
            let d = c.distance(p);
            if d <= max_dist {
                Side::Within(d)
            } else if (p - c).dot(n) < 0.0 {
                Side::Inside
            } else {
                Side::Outside
            }
        };
        match self.grid.nearest_within(p, max_dist) {
            Within::Surface { point, .. } => return Side::Within(point.distance(p)),
            Within::Clear { inside: Some(inside) } => return if inside { Side::Inside } else { Side::Outside },
            Within::Clear { inside: None } | Within::Unknown => {}
        }
        match self.grid.nearest(p) {
            Nearest::Surface { point, triangle } => near(point, self.normal(triangle)),
            Nearest::Far { inside, .. } if max_dist < self.grid.band() => if inside { Side::Inside } else { Side::Outside },
            Nearest::Far { .. } => self.closest_far(p, f32::MAX).map_or(Side::Outside, |(c, n)| near(c, n)),
        }
    }

    /// How far from `p` (model frame) the solid surely holds no point deeper than `depth`
    /// inside it; None when `p` itself is such a point ([`Side::Inside`] of
    /// [`Self::side`] with `max_dist = depth`). A point outside at distance D is D + depth
    /// from any such point, one inside at depth d < `depth` at least `depth` − d.
    #[inline]
    pub fn clearance(&self, p: Vec3, depth: f32) -> Option<f32> {
        match self.grid.nearest(p) {
            Nearest::Surface { point, triangle } => {
                let d = point.distance(p);
                if (p - point).dot(self.normal(triangle)) >= 0.0 {
                    Some(d + depth)
                } else if d <= depth {
                    Some(depth - d)
                } else {
                    None
                }
            }
            Nearest::Far { inside, clear } if depth < self.grid.band() => (!inside).then_some(clear + depth),
            Nearest::Far { .. } => match self.side(p, depth) {
                Side::Inside => None,
                Side::Within(d) => Some(depth - d),
                Side::Outside => Some(depth),
            },
        }
    }

    #[inline]
    fn normal(&self, triangle: u32) -> Vec3 {
        self.grid.normal(triangle)
    }

    /// The full BVH search, for points beyond the grid's band.
    fn closest_far(&self, p: Vec3, max_dist: f32) -> Option<(Vec3, Vec3)> {
        use parry3d::query::PointQuery;
        let proj = self.grid.shape().project_local_point_with_max_dist(p, false, max_dist)?;
        Some((proj.point, self.normal(proj.subshape)))
    }

    /// Whether the ray from `origin` along unit `dir` hits the surface within `max_t`.
    #[inline]
    pub fn ray_hits(&self, origin: Vec3, dir: Vec3, max_t: f32) -> bool {
        use parry3d::query::RayCast;
        let ray = parry3d::query::Ray::new(origin, dir);
        self.grid.shape().intersects_local_ray(&ray, max_t)
    }
}

impl PoseModel {
    /// Builds the model of `block` (no cache).
    pub fn build(block: &BlockType, params: &ModelParams) -> Result<PoseModel, PoseError> {
        let (points, normals) = model_points(block, params)?;
        let quantizer = model_quantizer(block, params);
        let (offsets, entries) = build_table(&quantizer, &points, &normals);
        Self::assemble(block, params, quantizer, points, normals, offsets, entries)
    }

    fn assemble(
        block: &BlockType,
        params: &ModelParams,
        quantizer: Quantizer,
        points: Vec<Vec3>,
        normals: Vec<Vec3>,
        offsets: Vec<u32>,
        entries: Vec<PairEntry>,
    ) -> Result<PoseModel, PoseError> {
        let radius = block.samples.iter().map(|(q, _)| q).chain(&points).map(|q| q.length()).fold(0.0, f32::max);
        Ok(PoseModel {
            type_name: block.name.clone(),
            diameter: block.diameter as f32,
            radius,
            height: block.height,
            quantizer,
            points,
            normals,
            offsets,
            entries,
            samples: block.samples.clone(),
            surface: MeshSurface::new(block)?,
            symmetry: block.symmetry.clone(),
            params: *params,
        })
    }

    /// The table entries of `key`.
    #[inline]
    pub fn pairs(&self, key: u32) -> &[PairEntry] {
        let k = key as usize;
        match (self.offsets.get(k), self.offsets.get(k + 1)) {
            (Some(&a), Some(&b)) => self.entries.get(a as usize..b as usize).unwrap_or(&[]),
            _ => &[],
        }
    }

    /// The cache file of `block` with `params` inside `dir`: named by the blake3 of the
    /// mesh hash and the parameters.
    pub fn cache_path(dir: &Path, block: &BlockType, params: &ModelParams) -> PathBuf {
        let mut h = blake3::Hasher::new();
        h.update(&block.mesh_hash);
        h.update(&params.distance_step_rel.to_le_bytes());
        h.update(&params.angle_bins.to_le_bytes());
        h.update(&params.normal_angle_deg.to_le_bytes());
        h.update(CACHE_MAGIC);
        let hex = h.finalize().to_hex();
        dir.join(format!("{}-{}.ppf", sanitize(&block.name), &hex.as_str()[..24]))
    }

    /// Loads the model from the cache in `dir`, or builds it and writes the cache (a cache
    /// that cannot be read or written is rebuilt and reported through `Err` only when the
    /// build itself fails: the cache is an optimisation).
    pub fn load_or_build(dir: &Path, block: &BlockType, params: &ModelParams) -> Result<PoseModel, PoseError> {
        let path = Self::cache_path(dir, block, params);
        if let Ok(bytes) = std::fs::read(&path)
            && let Some((points, normals, offsets, entries)) = decode_cache(&bytes)
        {
            let quantizer = model_quantizer(block, params);
            if offsets.len() == quantizer.key_count() + 1
                && offsets.last().copied() == Some(entries.len() as u32)
                && entries.iter().all(|e| {
                    (e.reference as usize) < points.len() && u32::from(e.phi_q) >= quantizer.alpha_bins * PHI_SCALE as u32
                })
            {
                return Self::assemble(block, params, quantizer, points, normals, offsets, entries);
            }
        }
        let model = Self::build(block, params)?;
        if std::fs::create_dir_all(dir).is_ok() {
            let _ = crate::fs::write_bytes_atomic(&path, &encode_cache(&model));
        }
        Ok(model)
    }
}

fn sanitize(name: &str) -> String {
    name.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' { c } else { '_' }).collect()
}

fn model_quantizer(block: &BlockType, params: &ModelParams) -> Quantizer {
    let d = block.diameter as f32;
    Quantizer::new(d, params.distance_step_rel * d, params.angle_bins)
}

fn model_points(block: &BlockType, params: &ModelParams) -> Result<(Vec<Vec3>, Vec<Vec3>), PoseError> {
    if block.samples.is_empty() || block.diameter.is_nan() || block.diameter <= 0.0 {
        return Err(PoseError::NoSurface { type_name: block.name.clone() });
    }
    let pts: Vec<Vec3> = block.samples.iter().map(|s| s.0).collect();
    let nrm: Vec<Vec3> = block.samples.iter().map(|s| s.1).collect();
    let cell = params.distance_step_rel * block.diameter as f32;
    let mut kept = subsample(&pts, &nrm, cell, params.normal_angle_deg.to_radians());
    kept.truncate(MAX_MODEL_POINTS);
    Ok((kept.iter().map(|&i| pts[i]).collect(), kept.iter().map(|&i| nrm[i]).collect()))
}

fn build_table(q: &Quantizer, points: &[Vec3], normals: &[Vec3]) -> (Vec<u32>, Vec<PairEntry>) {
    let mut keyed: Vec<(u32, PairEntry)> = Vec::with_capacity(points.len() * points.len());
    for (i, (&p1, &n1)) in points.iter().zip(normals).enumerate() {
        let r1 = to_x_frame(n1);
        for (j, (&p2, &n2)) in points.iter().zip(normals).enumerate() {
            if i == j {
                continue;
            }
            let Some(f) = feature(p1, n1, p2, n2) else { continue };
            let Some(key) = q.key(f) else { continue };
            let phi = planar_angle(p1, r1, p2).rem_euclid(std::f32::consts::TAU) / q.angle_step;
            let phi_q = ((phi + q.alpha_bins as f32) * PHI_SCALE).min(2.0 * q.alpha_bins as f32 * PHI_SCALE - 1.0) as u16;
            keyed.push((key, PairEntry { reference: i as u16, phi_q }));
        }
    }
    keyed.sort_by_key(|e| e.0);
    let mut offsets = vec![0u32; q.key_count() + 1];
    for (k, _) in &keyed {
        offsets[*k as usize + 1] += 1;
    }
    for k in 0..q.key_count() {
        offsets[k + 1] += offsets[k];
    }
    (offsets, keyed.into_iter().map(|e| e.1).collect())
}

fn encode_cache(m: &PoseModel) -> Vec<u8> {
    let mut out = Vec::with_capacity(16 + m.points.len() * 24 + m.offsets.len() * 4 + m.entries.len() * 8);
    out.extend_from_slice(CACHE_MAGIC);
    let push_u32 = |out: &mut Vec<u8>, v: u32| out.extend_from_slice(&v.to_le_bytes());
    push_u32(&mut out, m.points.len() as u32);
    push_u32(&mut out, m.offsets.len() as u32);
    push_u32(&mut out, m.entries.len() as u32);
    for (p, n) in m.points.iter().zip(&m.normals) {
        for v in p.to_array().into_iter().chain(n.to_array()) {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    for &o in &m.offsets {
        push_u32(&mut out, o);
    }
    for e in &m.entries {
        out.extend_from_slice(&e.reference.to_le_bytes());
        out.extend_from_slice(&e.phi_q.to_le_bytes());
    }
    out
}

type Decoded = (Vec<Vec3>, Vec<Vec3>, Vec<u32>, Vec<PairEntry>);

struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl Reader<'_> {
    fn take4(&mut self) -> Option<[u8; 4]> {
        let s = self.bytes.get(self.pos..self.pos + 4)?;
        self.pos += 4;
        s.try_into().ok()
    }
    fn u32(&mut self) -> Option<u32> {
        self.take4().map(u32::from_le_bytes)
    }
    fn f32(&mut self) -> Option<f32> {
        self.take4().map(f32::from_le_bytes)
    }
}

fn decode_cache(bytes: &[u8]) -> Option<Decoded> {
    if bytes.get(..8)? != CACHE_MAGIC {
        return None;
    }
    let mut r = Reader { bytes, pos: 8 };
    let np = r.u32()? as usize;
    let no = r.u32()? as usize;
    let ne = r.u32()? as usize;
    // The sizes must match the file length exactly before anything is allocated.
    if bytes.len() != 20 + np * 24 + no * 4 + ne * 4 {
        return None;
    }
    let mut points = Vec::with_capacity(np);
    let mut normals = Vec::with_capacity(np);
    for _ in 0..np {
        let mut v = [0f32; 6];
        for x in &mut v {
            *x = r.f32()?;
        }
        points.push(Vec3::new(v[0], v[1], v[2]));
        normals.push(Vec3::new(v[3], v[4], v[5]));
    }
    let mut offsets = Vec::with_capacity(no);
    for _ in 0..no {
        offsets.push(r.u32()?);
    }
    if offsets.windows(2).any(|w| w[0] > w[1]) {
        return None;
    }
    let mut entries = Vec::with_capacity(ne);
    for _ in 0..ne {
        let v = r.u32()?;
        entries.push(PairEntry { reference: (v & 0xFFFF) as u16, phi_q: (v >> 16) as u16 });
    }
    Some((points, normals, offsets, entries))
}
