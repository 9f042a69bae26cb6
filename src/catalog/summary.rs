//! A plain-text table of a catalog's block types (for `blockscan blocks info`).

use super::Catalog;

/// One line per block type: name, family, mass, height, volume, diameter, symmetry, triangles.
pub fn summary_table(catalog: &Catalog) -> String {
    let mut rows = vec![[
        "name".to_string(),
        "family".into(),
        "mass_t".into(),
        "height_m".into(),
        "volume_m3".into(),
        "diameter_m".into(),
        "symmetry".into(),
        "order".into(),
        "triangles".into(),
    ]];
    for b in &catalog.blocks {
        rows.push([
            b.name.clone(),
            if b.family.is_empty() {
                "-".into()
            } else {
                b.family.clone()
            },
            b.mass_t.map_or("-".into(), |m| format!("{m:.1}")),
            format!("{:.3}", b.height),
            format!("{:.3}", b.volume),
            format!("{:.3}", b.diameter),
            format!(
                "{}{}",
                b.symmetry.name,
                if b.symmetry_declared { "" } else { " (found)" }
            ),
            b.symmetry.order().to_string(),
            b.mesh.triangles.len().to_string(),
        ]);
    }
    let mut widths = [0usize; 9];
    for row in &rows {
        for (w, cell) in widths.iter_mut().zip(row) {
            *w = (*w).max(cell.chars().count());
        }
    }
    let mut out = String::new();
    for row in &rows {
        let mut line = String::new();
        for (k, (cell, w)) in row.iter().zip(widths).enumerate() {
            // Text columns left-aligned, numbers right-aligned.
            if k <= 1 || k == 6 {
                line.push_str(&format!("{cell:<w$}  "));
            } else {
                line.push_str(&format!("{cell:>w$}  "));
            }
        }
        out.push_str(line.trim_end());
        out.push('\n');
    }
    for b in catalog.blocks.iter().filter(|b| !b.repair.is_empty()) {
        out.push_str(&format!("{}: mesh repaired on loading: {}\n", b.name, b.repair));
    }
    out
}
