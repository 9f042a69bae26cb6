use super::{roll_pitch_yaw_deg, Block, Plan, PlanError, Status};
use glam::{DMat3, DQuat, DVec3};
use std::io::Write;
use std::path::Path;

const HEADER: &str = "id,type,x,y,z,qw,qx,qy,qz,roll_deg,pitch_deg,yaw_deg,fitness,rmse,points,status";

/// Writes the plan as CSV, one row per block (see design.md), atomically.
/// Positions have 0.1 mm resolution, quaternions 1e-9; angles are
/// `R = Rz(yaw)·Ry(pitch)·Rx(roll)` in degrees.
pub fn write_plan_csv(path: &Path, plan: &Plan) -> Result<(), PlanError> {
    crate::fs::write_atomic(path, |w| {
        writeln!(w, "{HEADER}")?;
        for b in &plan.blocks {
            let q = b.quaternion();
            let [roll, pitch, yaw] = roll_pitch_yaw_deg(b.rotation_matrix());
            let [x, y, z] = b.position;
            writeln!(
                w,
                "{},{},{x:.4},{y:.4},{z:.4},{:.9},{:.9},{:.9},{:.9},{roll:.4},{pitch:.4},{yaw:.4},{:.4},{:.5},{},{}",
                b.id,
                csv_field(&b.type_name),
                q.w,
                q.x,
                q.y,
                q.z,
                b.fitness,
                b.rmse,
                b.points,
                b.status.name()
            )?;
        }
        Ok(())
    })
    .map_err(|source| PlanError::Io { path: path.to_path_buf(), cause: source })
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) { format!("\"{}\"", s.replace('"', "\"\"")) } else { s.to_string() }
}

/// Reads a plan CSV written by [`write_plan_csv`] (the rotation comes from the quaternion).
pub fn read_plan_csv(path: &Path) -> Result<Plan, PlanError> {
    let text = std::fs::read_to_string(path).map_err(|source| PlanError::Io { path: path.to_path_buf(), cause: source })?;
    let err = |line: usize, message: String| PlanError::Parse { path: path.to_path_buf(), place: format!("line {line}"), message };
    let mut lines = text.lines().enumerate();
    match lines.next() {
        Some((_, h)) if h.trim() == HEADER => {}
        _ => return Err(err(1, format!("expected the header {HEADER:?}"))),
    }
    let mut plan = Plan::new(DVec3::ZERO, "");
    for (i, line) in lines {
        let line_no = i + 1;
        if line.trim().is_empty() {
            continue;
        }
        let cols = split_csv(line);
        if cols.len() != 16 {
            return Err(err(line_no, format!("{} columns, expected 16", cols.len())));
        }
        let num = |k: usize| -> Result<f64, PlanError> {
            cols[k].trim().parse::<f64>().map_err(|_| err(line_no, format!("column {} ({:?}) is not a number", k + 1, cols[k])))
        };
        let id = cols[0].trim().parse::<u32>().map_err(|_| err(line_no, format!("id {:?} is not a whole number", cols[0])))?;
        let q = DQuat::from_xyzw(num(6)?, num(7)?, num(8)?, num(5)?);
        if !(q.length() - 1.0).abs().lt(&1e-3) {
            return Err(err(line_no, "quaternion is not of unit length".into()));
        }
        let mut block = Block::new(id, cols[1].clone(), DVec3::new(num(2)?, num(3)?, num(4)?), DMat3::from_quat(q.normalize()));
        block.fitness = num(12)?;
        block.rmse = num(13)?;
        block.points = cols[14].trim().parse::<u64>().map_err(|_| err(line_no, format!("points {:?} is not a count", cols[14])))?;
        block.status = Status::parse(cols[15].trim()).ok_or_else(|| err(line_no, format!("unknown status {:?}", cols[15])))?;
        plan.blocks.push(block);
    }
    plan.validate().map_err(|message| PlanError::Parse { path: path.to_path_buf(), place: "blocks".into(), message })?;
    Ok(plan)
}

fn split_csv(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut quoted = false;
    let mut chars = line.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            '"' if quoted && chars.peek() == Some(&'"') => {
                cur.push('"');
                chars.next();
            }
            '"' => quoted = !quoted,
            ',' if !quoted => out.push(std::mem::take(&mut cur)),
            _ => cur.push(c),
        }
    }
    out.push(cur);
    out
}
