//! Exports of the reviewed plan: plan JSON and CSV, the clouds labelled by the plan, and
//! the posed block meshes for CAD. Every file is written atomically.

use super::state::Session;
use crate::catalog::Catalog;
use crate::cloud::{Cloud, Field, FieldValues, Scene};
use crate::plan::Plan;
use anyhow::{Context, Result, bail};
use glam::DVec3;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use std::io::Write;
use std::path::Path;

/// What to export.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ExportKind {
    /// `blockscan-plan/1` JSON.
    PlanJson,
    /// Plan CSV.
    PlanCsv,
    /// All clouds merged into one PLY with an `instance` field from the plan.
    LabelledPly,
    /// The posed meshes of every block, one OBJ object per block, survey coordinates.
    MeshesObj,
}

impl ExportKind {
    /// The kind a file name suggests: .json, .csv, .ply (labelled cloud), .obj.
    pub fn from_path(path: &Path) -> Option<ExportKind> {
        match path.extension()?.to_str()?.to_ascii_lowercase().as_str() {
            "json" => Some(ExportKind::PlanJson),
            "csv" => Some(ExportKind::PlanCsv),
            "ply" => Some(ExportKind::LabelledPly),
            "obj" => Some(ExportKind::MeshesObj),
            _ => None,
        }
    }
}

/// Writes one export of the session.
pub fn export(session: &Session, kind: ExportKind, path: &Path) -> Result<String> {
    match kind {
        ExportKind::PlanJson => {
            crate::plan::write_plan(path, &session.plan)?;
            Ok(format!("wrote plan ({} blocks) to {}", session.plan.blocks.len(), path.display()))
        }
        ExportKind::PlanCsv => {
            crate::plan::write_plan_csv(path, &session.plan)?;
            Ok(format!("wrote plan CSV ({} blocks) to {}", session.plan.blocks.len(), path.display()))
        }
        ExportKind::LabelledPly => {
            let Some(scene) = &session.scene else { bail!("no clouds open to label") };
            let Some(catalog) = &session.catalog else { bail!("no catalog: block shapes are needed to label points") };
            let (cloud, labelled) = labelled_cloud(scene, &session.plan, catalog, LABEL_DISTANCE_M)?;
            crate::cloud::write_ply(path, scene.origin, &cloud)?;
            Ok(format!("wrote {} points ({} on blocks) to {}", cloud.len(), labelled, path.display()))
        }
        ExportKind::MeshesObj => {
            let Some(catalog) = &session.catalog else { bail!("no catalog: block shapes are needed") };
            let n = write_posed_obj(path, &session.plan, catalog)?;
            Ok(format!("wrote {n} posed block meshes to {}", path.display()))
        }
    }
}

/// A point is labelled with a block when it lies this close to the block's posed surface samples.
pub const LABEL_DISTANCE_M: f64 = 0.10;

/// All clouds in input order, with `instance` = the id of the plan block whose posed surface
/// (catalog samples) is nearest, when within `max_distance`, else -1. Returns the number labelled.
pub fn labelled_cloud(scene: &Scene, plan: &Plan, catalog: &Catalog, max_distance: f64) -> Result<(Cloud, usize)> {
    let mut samples: Vec<[f64; 3]> = Vec::new();
    let mut owner: Vec<u32> = Vec::new();
    for b in &plan.blocks {
        let Some(t) = catalog.get(&b.type_name) else { continue };
        for (s, _) in &t.samples {
            samples.push((b.world_from_block(s.as_dvec3()) - scene.origin).to_array());
            owner.push(b.id);
        }
    }
    let mut out = Cloud::new(crate::cloud::Sensor::Other);
    out.path = "labelled".into();
    let mut instance = Vec::with_capacity(scene.len());
    let tree = if samples.is_empty() {
        None
    } else {
        Some(ImmutableKdTree::<f64, 3>::new_from_slice(&samples).map_err(|e| anyhow::anyhow!("sample tree: {e:?}"))?)
    };
    let max2 = max_distance * max_distance;
    let mut labelled = 0;
    let mut colors = Vec::new();
    let all_colors = scene.clouds.iter().all(|c| c.colors.is_some());
    for c in &scene.clouds {
        out.points.extend_from_slice(&c.points);
        if all_colors && let Some(cc) = &c.colors {
            colors.extend_from_slice(cc);
        }
        for p in &c.points {
            let id = tree.as_ref().and_then(|t| {
                let n = t.query(&p.as_dvec3().to_array()).nearest_one::<SquaredEuclidean<f64>>().execute();
                (n.distance <= max2).then(|| owner.get(n.item as usize).copied()).flatten()
            });
            if id.is_some() {
                labelled += 1;
            }
            instance.push(id.map_or(-1, |i| i as i32));
        }
    }
    if all_colors {
        out.colors = Some(colors);
    }
    out.fields.push(Field { name: "instance".into(), values: FieldValues::Int(instance) });
    out.recompute_bounds(scene.origin);
    Ok((out, labelled))
}

/// Writes the posed meshes as OBJ, one object `block_<id>_<type>` each, vertices in survey
/// coordinates with millimetre-exact decimals. Returns the number of blocks written.
pub fn write_posed_obj(path: &Path, plan: &Plan, catalog: &Catalog) -> Result<usize> {
    let mut n = 0;
    let mut missing = Vec::new();
    crate::fs::write_atomic(path, |w| {
        writeln!(w, "# blockscan posed blocks, survey frame (m)")?;
        let mut base = 1usize;
        for b in &plan.blocks {
            let Some(t) = catalog.get(&b.type_name) else {
                missing.push(b.id);
                continue;
            };
            writeln!(w, "o block_{}_{}", b.id, b.type_name)?;
            for v in &t.mesh.vertices {
                let p: DVec3 = b.world_from_block(v.as_dvec3());
                writeln!(w, "v {:.4} {:.4} {:.4}", p.x, p.y, p.z)?;
            }
            for tri in &t.mesh.triangles {
                writeln!(w, "f {} {} {}", base + tri[0] as usize, base + tri[1] as usize, base + tri[2] as usize)?;
            }
            base += t.mesh.vertices.len();
            n += 1;
        }
        Ok(())
    })
    .with_context(|| format!("{}", path.display()))?;
    if !missing.is_empty() {
        bail!("wrote {n} blocks to {}, but blocks {missing:?} have types not in the catalog", path.display());
    }
    Ok(n)
}
