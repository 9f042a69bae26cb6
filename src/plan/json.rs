use super::{Plan, PlanError, PLAN_FORMAT};
use std::path::Path;

/// Reads a `blockscan-plan/1` JSON file (unknown keys are ignored) and validates it.
pub fn read_plan(path: &Path) -> Result<Plan, PlanError> {
    let text = std::fs::read_to_string(path).map_err(|source| PlanError::Io { path: path.to_path_buf(), cause: source })?;
    let plan: Plan = serde_json::from_str(&text).map_err(|e| PlanError::Parse {
        path: path.to_path_buf(),
        place: format!("line {}, column {}", e.line(), e.column()),
        message: e.to_string(),
    })?;
    if plan.format != PLAN_FORMAT {
        return Err(PlanError::Parse {
            path: path.to_path_buf(),
            place: "format".into(),
            message: format!("expected {PLAN_FORMAT:?}, found {:?}", plan.format),
        });
    }
    plan.validate().map_err(|message| PlanError::Parse { path: path.to_path_buf(), place: "blocks".into(), message })?;
    Ok(plan)
}

/// Writes a plan as pretty JSON, atomically. Numbers keep full f64 precision.
pub fn write_plan(path: &Path, plan: &Plan) -> Result<(), PlanError> {
    let io = |source| PlanError::Io { path: path.to_path_buf(), cause: source };
    let mut text = serde_json::to_string_pretty(plan).map_err(|e| io(std::io::Error::other(e)))?;
    text.push('\n');
    crate::fs::write_bytes_atomic(path, text.as_bytes()).map_err(io)
}
