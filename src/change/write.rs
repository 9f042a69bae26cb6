//! `blockscan-change/1` files: JSON (pretty, with the thresholds and a summary) and CSV
//! (one row per block, the same columns), both written atomically.

use super::{CHANGE_FORMAT, Change, ChangeError};
use std::io::Write;
use std::path::Path;

/// The CSV header: the JSON block keys in their order, `type_after` last (empty unless the
/// type changed). Empty cells stand for JSON nulls.
pub const CSV_HEADER: &str = "before,after,type,status,displacement_m,settlement_m,rotation_deg,type_after";

/// Writes the change as pretty JSON, atomically.
pub fn write_change_json(path: &Path, change: &Change) -> Result<(), ChangeError> {
    let io = |cause| ChangeError::Io { path: path.to_path_buf(), cause };
    let mut text = serde_json::to_string_pretty(change).map_err(|e| io(std::io::Error::other(e)))?;
    text.push('\n');
    crate::fs::write_bytes_atomic(path, text.as_bytes()).map_err(io)
}

/// Writes the change as CSV, one row per block in the JSON's order, atomically.
/// Metres with 0.1 mm resolution, degrees with 0.001°.
pub fn write_change_csv(path: &Path, change: &Change) -> Result<(), ChangeError> {
    let id = |v: Option<u32>| v.map(|x| x.to_string()).unwrap_or_default();
    let metres = |v: Option<f64>| v.map(|x| format!("{x:.4}")).unwrap_or_default();
    let degrees = |v: Option<f64>| v.map(|x| format!("{x:.3}")).unwrap_or_default();
    crate::fs::write_atomic(path, |w| {
        writeln!(w, "{CSV_HEADER}")?;
        for b in &change.blocks {
            writeln!(
                w,
                "{},{},{},{},{},{},{},{}",
                id(b.before),
                id(b.after),
                csv_field(&b.type_name),
                b.status.name(),
                metres(b.displacement_m),
                metres(b.settlement_m),
                degrees(b.rotation_deg),
                b.type_after.as_deref().map(csv_field).unwrap_or_default()
            )?;
        }
        Ok(())
    })
    .map_err(|cause| ChangeError::Io { path: path.to_path_buf(), cause })
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) { format!("\"{}\"", s.replace('"', "\"\"")) } else { s.to_string() }
}

/// Reads a `blockscan-change/1` JSON file (unknown keys are ignored).
pub fn read_change(path: &Path) -> Result<Change, ChangeError> {
    let text = std::fs::read_to_string(path).map_err(|cause| ChangeError::Io { path: path.to_path_buf(), cause })?;
    let change: Change = serde_json::from_str(&text).map_err(|e| ChangeError::Parse {
        path: path.to_path_buf(),
        place: format!("line {}, column {}", e.line(), e.column()),
        message: e.to_string(),
    })?;
    if change.format != CHANGE_FORMAT {
        return Err(ChangeError::Parse {
            path: path.to_path_buf(),
            place: "format".into(),
            message: format!("expected {CHANGE_FORMAT:?}, found {:?}", change.format),
        });
    }
    Ok(change)
}
