//! The plan of an earlier survey beside the one under review: what changed, block by block
//! ([`crate::change::compare`], the same as `blockscan compare`), kept up to date as the
//! plan is edited; the table of flagged blocks and the arrows from old to new positions.

use super::state::Session;
use super::{App, Command};
use crate::catalog::Catalog;
use crate::change::{BlockChange, Change, ChangeStatus, Thresholds, compare};
use crate::plan::Plan;
use std::collections::HashMap;
use std::path::PathBuf;

/// Displacements at or beyond this colour as the end of the ramp (m).
pub const DISPLACEMENT_RANGE_M: f64 = 0.5;

/// An earlier survey's plan and how the plan under review differs from it.
pub struct Before {
    /// The earlier plan.
    pub plan: Plan,
    /// Its file.
    pub path: PathBuf,
    /// The change from it to the plan under review, or why it could not be worked out.
    pub change: Result<Change, String>,
    /// Change rows by the id of the block under review.
    by_after: HashMap<u32, usize>,
    /// The plan generation the change was worked out for.
    computed_for: u64,
}

impl Before {
    /// An earlier plan, not yet compared.
    pub fn new(plan: Plan, path: PathBuf) -> Before {
        Before { plan, path, change: Err("not compared yet".into()), by_after: HashMap::new(), computed_for: 0 }
    }

    /// Compares again when the plan under review changed since the last time.
    pub fn refresh(&mut self, after: &Plan, catalog: Option<&Catalog>, generation: u64) {
        if self.computed_for == generation {
            return;
        }
        self.computed_for = generation;
        self.change = match catalog {
            None => Err("open a catalog to compare plans".into()),
            Some(c) => compare(&self.plan, after, c, &Thresholds::default()).map_err(|e| e.to_string()),
        };
        self.by_after.clear();
        if let Ok(change) = &self.change {
            for (k, row) in change.blocks.iter().enumerate() {
                if let Some(id) = row.after {
                    self.by_after.insert(id, k);
                }
            }
        }
    }

    /// The change row of the block `id` under review.
    pub fn of_after(&self, id: u32) -> Option<&BlockChange> {
        let change = self.change.as_ref().ok()?;
        self.by_after.get(&id).and_then(|&k| change.blocks.get(k))
    }

    /// The rows that are not `unchanged`, largest displacement first (missing and new last).
    pub fn flagged(&self) -> Vec<&BlockChange> {
        let Ok(change) = &self.change else { return Vec::new() };
        let mut rows: Vec<&BlockChange> = change.blocks.iter().filter(|r| r.status != ChangeStatus::Unchanged).collect();
        rows.sort_by(|a, b| b.displacement_m.unwrap_or(-1.0).total_cmp(&a.displacement_m.unwrap_or(-1.0)).then(a.before.cmp(&b.before)));
        rows
    }
}

/// The colour of a block under review by its displacement since the earlier plan: a ramp
/// from 0 to [`DISPLACEMENT_RANGE_M`], new blocks blue, blocks not compared grey.
pub fn displacement_color(session: &Session, id: u32) -> [u8; 3] {
    let Some(row) = session.before.as_ref().and_then(|b| b.of_after(id)) else { return [150, 150, 150] };
    match (row.status, row.displacement_m) {
        (ChangeStatus::New, _) => [60, 120, 240],
        (_, Some(d)) => super::viewport::colors::ramp((d / DISPLACEMENT_RANGE_M).clamp(0.0, 1.0) as f32),
        _ => [150, 150, 150],
    }
}

/// The "Changes since" section of the inspector: counts per status and the flagged blocks
/// (click a row to select its block).
pub fn changes_ui(app: &mut App, ui: &mut egui::Ui) {
    let Some(before) = &app.session.before else { return };
    let name = before.path.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_default();
    ui.heading(format!("Changes since {name}"));
    let change = match &before.change {
        Ok(c) => c,
        Err(e) => {
            ui.colored_label(egui::Color32::from_rgb(230, 120, 90), e);
            if ui.button("Close before plan").clicked() {
                app.commands.push(Command::CloseBeforePlan);
            }
            return;
        }
    };
    let counts: Vec<String> = ChangeStatus::ALL.iter().map(|&s| format!("{} {}", s.name(), change.summary.count(s))).collect();
    ui.label(counts.join(" · "));
    let mut select = None;
    egui::Grid::new("changes").striped(true).num_columns(6).show(ui, |ui| {
        for h in ["before", "now", "status", "moved m", "sank m", "turned °"] {
            ui.strong(h);
        }
        ui.end_row();
        let figure = |v: Option<f64>, digits: usize| v.map_or("–".to_string(), |x| format!("{x:.digits$}"));
        for row in before.flagged().into_iter().take(200) {
            ui.label(row.before.map_or("–".into(), |i| i.to_string()));
            match row.after {
                Some(id) => {
                    if ui.link(format!("#{id}")).on_hover_text("select this block").clicked() {
                        select = Some(id);
                    }
                }
                None => {
                    ui.label("–");
                }
            }
            ui.label(row.status.name());
            ui.label(figure(row.displacement_m, 2));
            ui.label(figure(row.settlement_m, 2));
            ui.label(figure(row.rotation_deg, 1));
            ui.end_row();
        }
    });
    if ui.button("Close before plan").clicked() {
        app.commands.push(Command::CloseBeforePlan);
    }
    if let Some(id) = select {
        app.commands.push(Command::Select(Some(id)));
    }
}

/// Arrows from the earlier positions to the current ones of the blocks that moved or sank,
/// and a cross where a block went missing, drawn over the viewport.
pub fn arrows(painter: &egui::Painter, session: &Session, to_screen: &dyn Fn(glam::DVec3) -> Option<egui::Pos2>) {
    let Some(before) = &session.before else { return };
    let Ok(change) = &before.change else { return };
    let position = |plan: &Plan, id: Option<u32>| id.and_then(|i| plan.block(i)).map(|b| b.position_vec());
    let orange = egui::Color32::from_rgb(255, 150, 40);
    let red = egui::Color32::from_rgb(235, 60, 60);
    for row in &change.blocks {
        match row.status {
            ChangeStatus::Moved | ChangeStatus::Sunk => {
                let (Some(old), Some(new)) = (position(&before.plan, row.before), position(&session.plan, row.after)) else { continue };
                let (Some(a), Some(b)) = (to_screen(old), to_screen(new)) else { continue };
                let stroke = egui::Stroke::new(2.0, if row.status == ChangeStatus::Sunk { red } else { orange });
                painter.line_segment([a, b], stroke);
                let dir = (b - a).normalized();
                if dir.is_finite() {
                    let side = egui::vec2(-dir.y, dir.x);
                    painter.line_segment([b, b - dir * 9.0 + side * 5.0], stroke);
                    painter.line_segment([b, b - dir * 9.0 - side * 5.0], stroke);
                }
            }
            ChangeStatus::Missing => {
                let Some(p) = position(&before.plan, row.before).and_then(|p| to_screen(p)) else { continue };
                let stroke = egui::Stroke::new(2.0, red);
                painter.line_segment([p + egui::vec2(-6.0, -6.0), p + egui::vec2(6.0, 6.0)], stroke);
                painter.line_segment([p + egui::vec2(-6.0, 6.0), p + egui::vec2(6.0, -6.0)], stroke);
            }
            _ => {}
        }
    }
}
