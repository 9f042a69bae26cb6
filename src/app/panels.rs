//! The panels around the viewport: menu bar, block table with review queue, inspector with
//! numeric pose entry, legend, progress and log, the gizmo over the viewport, and the
//! recovery dialog. Every action is queued as a [`Command`].

use super::export::ExportKind;
use super::state::Level;
use super::viewport::camera::Preset;
use super::viewport::colors::{self, BlockColor, PointColor};
use super::{App, Command};
use crate::cloud::Input;
use crate::plan::{Block, Status};
use glam::{DVec3, Vec3};

/// Fitness below which a block is flagged for review.
pub const LOW_FITNESS: f64 = 0.5;

/// Table columns.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Column {
    /// Block id.
    Id,
    /// Type name.
    Type,
    /// Fitness.
    Fitness,
    /// RMSE.
    Rmse,
    /// Points.
    Points,
    /// Status.
    Status,
}

/// State of the panels that is not session state.
pub struct PanelState {
    /// Sort column and ascending?
    pub sort: (Column, bool),
    /// Text filter on id, type, status and checks.
    pub filter: String,
    /// Show the review queue: unconfirmed blocks, lowest fitness first.
    pub review_queue: bool,
    /// Numeric entry: step for moves (m) and rotations (deg).
    pub step_m: f64,
    /// Rotation step (deg).
    pub step_deg: f64,
    /// Type of blocks added with the A key (default: the catalog's first type).
    pub new_type: Option<String>,
    checks: (u64, std::collections::HashMap<u32, String>),
    show_log: bool,
}

impl PanelState {
    /// The type a new block gets.
    pub fn new_block_type(&self, session: &super::state::Session) -> Option<String> {
        let names = session.type_names();
        self.new_type.clone().filter(|t| names.contains(t)).or_else(|| names.into_iter().next())
    }
}

impl Default for PanelState {
    fn default() -> Self {
        PanelState {
            sort: (Column::Id, true),
            filter: String::new(),
            review_queue: false,
            step_m: 0.1,
            step_deg: 5.0,
            new_type: None,
            checks: (0, Default::default()),
            show_log: true,
        }
    }
}

/// Blocks reaching deeper than this into a neighbour are flagged (m).
pub const OVERLAP_M: f32 = 0.05;

/// Per-block checks: low fitness, unknown type, near-duplicates (centres closer than a
/// third of the smaller block's diameter), volume overlap with a neighbour (one
/// block's surface more than [`OVERLAP_M`] inside the other's solid, by parry), too few
/// supports (fewer than two blocks or the ground touched) and, with a design section open,
/// standing more than [`OUTSIDE_DESIGN_M`] above its profile.
pub fn block_checks(app: &App) -> std::collections::HashMap<u32, String> {
    use crate::geom::overlap::{penetration_depth, solid};
    let s = &app.session;
    let diameter = |b: &Block| s.catalog.as_ref().and_then(|c| c.get(&b.type_name)).map_or(1.0, |t| t.diameter);
    let mut solids = std::collections::HashMap::new();
    // Bounding spheres about the model origins: blocks farther apart cannot overlap.
    let mut radii = std::collections::HashMap::new();
    if let Some(c) = &s.catalog {
        for t in &c.blocks {
            radii.insert(t.name.as_str(), t.mesh.radius());
            if let Some(m) = solid(&t.mesh.vertices, &t.mesh.triangles) {
                solids.insert(t.name.as_str(), (t, m));
            }
        }
    }
    let radius = |b: &Block| radii.get(b.type_name.as_str()).copied().unwrap_or(0.5);
    let placements = placements(s);
    let mut out = std::collections::HashMap::new();
    for (i, a) in s.plan.blocks.iter().enumerate() {
        let mut flags = Vec::new();
        if a.fitness < LOW_FITNESS {
            flags.push("low fit".to_string());
        }
        if s.catalog.as_ref().is_some_and(|c| c.get(&a.type_name).is_none()) {
            flags.push("unknown type".to_string());
        }
        for (j, b) in s.plan.blocks.iter().enumerate() {
            if i == j {
                continue;
            }
            let d = a.position_vec().distance(b.position_vec());
            if d < diameter(a).min(diameter(b)) / 3.0 {
                flags.push(format!("near {}", b.id));
            } else if d < radius(a) + radius(b)
                && let (Some((ta, _)), Some((_, mb))) = (solids.get(a.type_name.as_str()), solids.get(b.type_name.as_str()))
            {
                // A's samples into B's frame: R_bᵀ (R_a p + t_a − t_b), relative positions in f64.
                let (ra, rb_t) = (a.rotation_matrix(), b.rotation_matrix().transpose());
                let dt = a.position_vec() - b.position_vec();
                let depth = penetration_depth(&ta.samples, |p| (rb_t * (ra * p.as_dvec3() + dt)).as_vec3(), mb);
                if depth > OVERLAP_M {
                    flags.push(format!("overlaps {} by {:.0} cm", b.id, 100.0 * depth));
                }
            }
        }
        if let Some(p) = placements.get(&a.id) {
            if p.unstable() {
                flags.push(format!("unstable ({} support{})", p.supports(), if p.supports() == 1 { "" } else { "s" }));
            }
            if let Some(h) = p.outside_profile_m.filter(|&h| h > OUTSIDE_DESIGN_M) {
                flags.push(format!("{h:.2} m above design"));
            }
        }
        if !flags.is_empty() {
            out.insert(a.id, flags.join(", "));
        }
    }
    out
}

/// Blocks standing more than this above the design profile are flagged (m).
pub const OUTSIDE_DESIGN_M: f64 = 0.10;
/// At most this many survey points stand for the ground in the placement checks.
const GROUND_POINTS: usize = 200_000;

/// The placement checks of every block ([`crate::placement`]) by id: contacts, ground
/// (survey points no block explains, thinned to [`GROUND_POINTS`]), the design profile.
pub fn placements(s: &super::state::Session) -> std::collections::HashMap<u32, crate::placement::BlockPlacement> {
    let Some(catalog) = &s.catalog else { return Default::default() };
    let ground = s.scene.as_ref().and_then(|scene| {
        // Every k-th point of the survey, labelled by the posed blocks; the unlabelled ones are ground.
        let stride = scene.len().div_ceil(GROUND_POINTS).max(1);
        let mut thinned = crate::cloud::Cloud::new(crate::cloud::Sensor::Other);
        thinned.points = scene.clouds.iter().flat_map(|c| c.points.iter().copied()).step_by(stride).collect();
        let sample = crate::cloud::Scene { origin: scene.origin, clouds: vec![thinned] };
        let (cloud, _) = super::export::labelled_cloud(&sample, &s.plan, catalog, super::export::LABEL_DISTANCE_M).ok()?;
        let ids = cloud.field("instance").map(|f| &f.values)?;
        Some(
            cloud
                .points
                .iter()
                .enumerate()
                .filter(|(i, _)| ids.get_f64(*i).is_some_and(|v| v < 0.0))
                .map(|(_, p)| scene.origin + p.as_dvec3())
                .collect::<Vec<_>>(),
        )
    });
    crate::placement::check_blocks(&s.plan, catalog, s.design.as_ref(), ground.as_deref()).into_iter().map(|p| (p.id, p)).collect()
}

fn pick_files(title: &str, filters: &[(&str, &[&str])]) -> Vec<std::path::PathBuf> {
    let mut d = rfd::FileDialog::new().set_title(title);
    for (name, ext) in filters {
        d = d.add_filter(*name, ext);
    }
    d.pick_files().unwrap_or_default()
}

fn save_file(title: &str, name: &str, ext: &[&str]) -> Option<std::path::PathBuf> {
    rfd::FileDialog::new().set_title(title).set_file_name(name).add_filter(title, ext).save_file()
}

const CLOUDS: &[&str] = &["ply", "las", "laz", "xyz", "txt", "csv", "pts"];

/// The menu bar.
pub fn top_ui(app: &mut App, ui: &mut egui::Ui) {
    egui::Panel::top("menu").show(ui, |ui| {
        egui::MenuBar::new().ui(ui, |ui| {
            ui.menu_button("File", |ui| file_menu_ui(app, ui));
            ui.menu_button("Edit", |ui| {
                let s = &app.session;
                let undo = s.history.undo_label().map_or("Undo".to_string(), |l| format!("Undo {l}"));
                if ui.add_enabled(!s.history.undo.is_empty(), egui::Button::new(undo).shortcut_text("Ctrl+Z")).clicked() {
                    app.commands.push(Command::Undo);
                }
                let redo = s.history.redo_label().map_or("Redo".to_string(), |l| format!("Redo {l}"));
                if ui.add_enabled(!s.history.redo.is_empty(), egui::Button::new(redo).shortcut_text("Ctrl+Shift+Z")).clicked() {
                    app.commands.push(Command::Redo);
                }
                ui.separator();
                if let Some(id) = app.session.selection
                    && ui.button(format!("Delete block {id}")).clicked()
                {
                    app.commands.push(Command::Delete(id));
                }
            });
            ui.menu_button("View", |ui| {
                for (p, name) in [(Preset::Top, "Top"), (Preset::Front, "Front"), (Preset::Side, "Side"), (Preset::Oblique, "Oblique")] {
                    if ui.button(name).clicked() {
                        app.commands.push(Command::View(p));
                    }
                }
                if ui.button("Fit view (F)").clicked() {
                    app.commands.push(Command::Fit);
                }
                ui.separator();
                let v = &mut app.viewport;
                ui.checkbox(&mut v.show_points, "Points");
                ui.checkbox(&mut v.show_blocks, "Blocks");
                ui.checkbox(&mut v.transparent, "See-through blocks");
                ui.checkbox(&mut v.wireframe, "Wireframe");
                ui.add(egui::Slider::new(&mut v.point_px, 1.0..=8.0).text("point size (px)"));
                ui.add(egui::Slider::new(&mut v.point_m, 0.0..=0.2).text("splat size (m)"));
                ui.checkbox(&mut app.panels.show_log, "Log");
            });
            ui.menu_button("Pipeline", |ui| {
                if ui.add_enabled(!app.busy() && app.session.scene.is_some(), egui::Button::new("Run pipeline")).clicked() {
                    app.commands.push(Command::RunPipeline);
                }
                if ui.add_enabled(app.busy(), egui::Button::new("Cancel")).clicked() {
                    app.commands.push(Command::Cancel);
                }
                if let Some(catalog) = app.session.catalog.clone() {
                    // Stays open while types are ticked (several are often changed at once).
                    let config = egui::containers::menu::MenuConfig::new().close_behavior(egui::PopupCloseBehavior::CloseOnClickOutside);
                    egui::containers::menu::SubMenuButton::new("Block types").config(config).ui(ui, |ui| {
                        ui.label("types placed on this section");
                        for b in &catalog.blocks {
                            let mut on = !app.session.excluded_types.contains(&b.name);
                            if ui.checkbox(&mut on, &b.name).changed() {
                                if on {
                                    app.session.excluded_types.remove(&b.name);
                                } else {
                                    app.session.excluded_types.insert(b.name.clone());
                                }
                            }
                        }
                    });
                }
                ui.menu_button("Seeded runs", |ui| {
                    ui.label("pose and refinement runs per detection");
                    for (runs, label) in [(1, "1 (fastest)"), (2, "2"), (3, "3 (finds more partly seen blocks, about 1.8 × the time)")] {
                        if ui.radio(app.session.detection_runs == runs, label).clicked() {
                            app.commands.push(Command::DetectRuns(runs));
                        }
                    }
                });
            });
            ui.separator();
            ui.label("points:");
            egui::ComboBox::from_id_salt("point colour").selected_text(app.viewport.point_color.name()).show_ui(ui, |ui| {
                for m in PointColor::ALL {
                    if ui.selectable_label(app.viewport.point_color == m, m.name()).clicked() {
                        app.commands.push(Command::PointColor(m));
                    }
                }
            });
            ui.label("blocks:");
            egui::ComboBox::from_id_salt("block colour").selected_text(app.viewport.block_color.name()).show_ui(ui, |ui| {
                for m in [BlockColor::Type, BlockColor::Fitness, BlockColor::Displacement] {
                    if ui.selectable_label(app.viewport.block_color == m, m.name()).clicked() {
                        app.commands.push(Command::BlockColor(m));
                    }
                }
            });
        });
    });
}

fn file_menu_ui(app: &mut App, ui: &mut egui::Ui) {
    if ui.button("Open clouds…").clicked() {
        let files = pick_files("Open survey clouds", &[("Point clouds", CLOUDS)]);
        if !files.is_empty() {
            app.commands.push(Command::OpenClouds(files.into_iter().map(|path| Input { path, sensor: None }).collect()));
        }
    }
    if ui.button("Open catalog…").clicked()
        && let Some(p) = pick_files("Open block catalog", &[("Catalog", &["toml"])]).into_iter().next()
    {
        app.commands.push(Command::OpenCatalog(p));
    }
    if ui.button("Open plan…").clicked()
        && let Some(p) = pick_files("Open plan", &[("Plan", &["json", "csv"])]).into_iter().next()
    {
        app.commands.push(Command::OpenPlan(p));
    }
    if ui.button("Add blocks from a plan (supplement)…").clicked()
        && let Some(p) = pick_files("Add the blocks of a plan", &[("Plan", &["json", "csv"])]).into_iter().next()
    {
        app.commands.push(Command::ImportBlocks(p));
    }
    if ui.button("Open design section…").clicked()
        && let Some(p) = pick_files("Open the design section", &[("Design", &["toml"])]).into_iter().next()
    {
        app.commands.push(Command::OpenDesign(p));
    }
    if ui.button("Compare with an earlier plan…").clicked()
        && let Some(p) = pick_files("Open the plan of an earlier survey", &[("Plan", &["json", "csv"])]).into_iter().next()
    {
        app.commands.push(Command::OpenBeforePlan(p));
    }
    if ui.button("Open sample").clicked() {
        app.open_sample();
    }
    ui.menu_button("Recent", |ui| {
        if app.recent.entries.is_empty() {
            ui.label("nothing yet");
        }
        for e in app.recent.entries.clone() {
            if ui.button(e.label()).clicked() {
                app.commands.push(match e {
                    super::recent::Entry::Clouds { paths } => {
                        Command::OpenClouds(paths.into_iter().map(|path| Input { path, sensor: None }).collect())
                    }
                    super::recent::Entry::Plan { path } => Command::OpenPlan(path),
                    super::recent::Entry::Session { path } => Command::OpenSession(path),
                });
            }
        }
    });
    ui.separator();
    if ui.button("Open session…").clicked()
        && let Some(p) = pick_files("Open session", &[("Session", &["json"])]).into_iter().next()
    {
        app.commands.push(Command::OpenSession(p));
    }
    if ui.button("Save session…").clicked()
        && let Some(p) = save_file("Save session", "review.session.json", &["json"])
    {
        app.commands.push(Command::SaveSession(p));
    }
    ui.separator();
    for (kind, label, name, ext) in [
        (ExportKind::PlanJson, "Export plan JSON…", "plan.json", "json"),
        (ExportKind::PlanCsv, "Export plan CSV…", "plan.csv", "csv"),
        (ExportKind::LabelledPly, "Export labelled cloud PLY…", "labelled.ply", "ply"),
        (ExportKind::MeshesObj, "Export posed meshes OBJ…", "blocks.obj", "obj"),
    ] {
        if ui.button(label).clicked()
            && let Some(p) = save_file(label, name, &[ext])
        {
            app.commands.push(Command::Export(kind, p));
        }
    }
}

/// Progress bar and log.
pub fn bottom_ui(app: &mut App, ui: &mut egui::Ui) {
    egui::Panel::bottom("log").resizable(true).default_size(140.0).show(ui, |ui| {
        ui.horizontal(|ui| {
            match app.job_progress() {
                Some((name, p, cancelling)) => {
                    let text = format!("{name}: {} ({}/{})", p.stage, p.index + 1, p.count.max(1));
                    ui.add(egui::ProgressBar::new(p.overall()).text(text).desired_width(360.0));
                    if cancelling {
                        ui.label("cancelling…");
                    } else if ui.button("Cancel").clicked() {
                        app.commands.push(Command::Cancel);
                    }
                }
                None => {
                    ui.label("ready");
                }
            }
            if let Some(e) = app.session.last_error() {
                ui.colored_label(egui::Color32::from_rgb(240, 110, 100), format!("last error: {e}"));
            }
        });
        if app.panels.show_log {
            ui.separator();
            egui::ScrollArea::vertical().stick_to_bottom(true).auto_shrink([false, false]).show(ui, |ui| {
                for l in &app.session.log {
                    let color = match l.level {
                        Level::Info => ui.visuals().text_color(),
                        Level::Warn => egui::Color32::from_rgb(230, 190, 80),
                        Level::Error => egui::Color32::from_rgb(240, 110, 100),
                    };
                    ui.colored_label(color, egui::RichText::new(&l.text).monospace());
                }
            });
        }
    });
}

fn sorted_rows(app: &App, checks: &std::collections::HashMap<u32, String>) -> Vec<usize> {
    let p = &app.panels;
    let filter = p.filter.to_ascii_lowercase();
    let blocks = &app.session.plan.blocks;
    let mut rows: Vec<usize> = (0..blocks.len())
        .filter(|&i| {
            let b = &blocks[i];
            (!p.review_queue || b.status != Status::Confirmed)
                && (filter.is_empty()
                    || b.id.to_string() == filter
                    || b.type_name.to_ascii_lowercase().contains(&filter)
                    || b.status.name().contains(&filter)
                    || checks.get(&b.id).is_some_and(|c| c.contains(&filter)))
        })
        .collect();
    let (col, asc) = if p.review_queue { (Column::Fitness, true) } else { p.sort };
    rows.sort_by(|&i, &j| {
        let (a, b) = (&blocks[i], &blocks[j]);
        let o = match col {
            Column::Id => a.id.cmp(&b.id),
            Column::Type => a.type_name.cmp(&b.type_name),
            Column::Fitness => a.fitness.total_cmp(&b.fitness),
            Column::Rmse => a.rmse.total_cmp(&b.rmse),
            Column::Points => a.points.cmp(&b.points),
            Column::Status => a.status.name().cmp(b.status.name()),
        }
        .then(a.id.cmp(&b.id));
        if asc { o } else { o.reverse() }
    });
    rows
}

/// The block table with the review queue.
pub fn left_ui(app: &mut App, ui: &mut egui::Ui) {
    egui::Panel::left("blocks").resizable(true).default_size(430.0).show(ui, |ui| {
        ui.heading(format!("Blocks ({})", app.session.plan.blocks.len()));
        ui.horizontal(|ui| {
            ui.label("filter");
            ui.add(egui::TextEdit::singleline(&mut app.panels.filter).desired_width(120.0));
            ui.checkbox(&mut app.panels.review_queue, "review queue (lowest fitness first)");
        });
        if app.panels.checks.0 != app.session.plan_generation {
            app.panels.checks = (app.session.plan_generation, block_checks(app));
        }
        let checks = app.panels.checks.1.clone();
        let rows = sorted_rows(app, &checks);
        const W: [f32; 7] = [36.0, 46.0, 54.0, 58.0, 52.0, 70.0, 90.0];
        ui.horizontal(|ui| {
            for (i, (col, name)) in [
                (Column::Id, "id"),
                (Column::Type, "type"),
                (Column::Fitness, "fitness"),
                (Column::Rmse, "rmse (m)"),
                (Column::Points, "points"),
                (Column::Status, "status"),
            ]
            .into_iter()
            .enumerate()
            {
                let (c, asc) = app.panels.sort;
                let arrow = if c == col { if asc { " ^" } else { " v" } } else { "" };
                if ui.add_sized([W[i], 18.0], egui::Button::new(format!("{name}{arrow}")).small()).clicked() {
                    app.panels.sort = (col, if c == col { !asc } else { true });
                    app.panels.review_queue = false;
                }
            }
            ui.add_sized([W[6], 18.0], egui::Label::new("checks"));
        });
        ui.separator();
        let row_h = 20.0;
        egui::ScrollArea::vertical().auto_shrink([false, false]).show_rows(ui, row_h, rows.len(), |ui, range| {
            for &i in rows.get(range).unwrap_or_default() {
                let Some(b) = app.session.plan.blocks.get(i) else { continue };
                let selected = app.session.selection == Some(b.id);
                let cells = [
                    b.id.to_string(),
                    b.type_name.clone(),
                    format!("{:.3}", b.fitness),
                    format!("{:.4}", b.rmse),
                    b.points.to_string(),
                    b.status.name().to_string(),
                    checks.get(&b.id).cloned().unwrap_or_default(),
                ];
                let id = b.id;
                let clicked = ui
                    .horizontal(|ui| {
                        let mut clicked = false;
                        for (k, text) in cells.into_iter().enumerate() {
                            if k == 6 {
                                // The checks take the rest of the row, cut to fit (whole on hover and in the
                                // inspector): a long list would otherwise widen the panel over the view.
                                let t = egui::RichText::new(&text).color(egui::Color32::from_rgb(240, 150, 90));
                                let cell = egui::Button::selectable(selected, t).truncate();
                                let r = ui.add_sized([ui.available_width().max(W[k]), row_h - 2.0], cell);
                                clicked |= if text.is_empty() { r } else { r.on_hover_text(text) }.clicked();
                                continue;
                            }
                            clicked |= ui.add_sized([W[k], row_h - 2.0], egui::Button::selectable(selected, egui::RichText::new(text))).clicked();
                        }
                        clicked
                    })
                    .inner;
                if clicked {
                    app.commands.push(Command::Select(if selected { None } else { Some(id) }));
                }
            }
        });
    });
}

/// Inspector of the selected block, and the legend.
pub fn right_ui(app: &mut App, ui: &mut egui::Ui) {
    egui::Panel::right("inspector").resizable(true).default_size(290.0).show(ui, |ui| {
        egui::ScrollArea::vertical().show(ui, |ui| {
            inspector_ui(app, ui);
            ui.separator();
            if app.session.before.is_some() {
                super::compare::changes_ui(app, ui);
                ui.separator();
            }
            if app.session.design.is_some() {
                packing_ui(app, ui);
                ui.separator();
            }
            legend_ui(app, ui);
        });
    });
}

/// Packing density per 5 m of chainage of the design stretch, against the catalog's nominal.
fn packing_ui(app: &mut App, ui: &mut egui::Ui) {
    let s = &app.session;
    let (Some(design), Some(catalog)) = (&s.design, &s.catalog) else { return };
    ui.heading("Packing per 5 m");
    let bins = crate::placement::packing_by_chainage(&s.plan, catalog, design, 5.0);
    egui::Grid::new("packing").striped(true).num_columns(4).show(ui, |ui| {
        for h in ["chainage m", "blocks", "packing", "nominal"] {
            ui.strong(h);
        }
        ui.end_row();
        for b in bins {
            ui.label(format!("{:.0}–{:.0}", b.chainage.0, b.chainage.1));
            ui.label(b.blocks.to_string());
            let short = b.nominal.is_some_and(|n| b.packing < 0.9 * n);
            let text = format!("{:.2}", b.packing);
            if short {
                ui.colored_label(egui::Color32::from_rgb(230, 120, 90), text).on_hover_text("below 90 % of the nominal packing");
            } else {
                ui.label(text);
            }
            ui.label(b.nominal.map_or("–".to_string(), |n| format!("{n:.2}")));
            ui.end_row();
        }
    });
}

fn inspector_ui(app: &mut App, ui: &mut egui::Ui) {
    let Some(b) = app.session.selection.and_then(|id| app.session.plan.block(id)).cloned() else {
        ui.heading("No block selected");
        ui.label("Click a block in the view or a row in the table.");
        ui.horizontal(|ui| {
            ui.label("Add at cursor (A):");
            let current = app.panels.new_block_type(&app.session).unwrap_or_default();
            egui::ComboBox::from_id_salt("new block type").selected_text(&current).show_ui(ui, |ui| {
                for t in app.session.type_names() {
                    if ui.selectable_label(t == current, &t).clicked() {
                        app.panels.new_type = Some(t);
                    }
                }
            });
        });
        return;
    };
    ui.heading(format!("Block {}", b.id));
    let id = b.id;
    ui.horizontal(|ui| {
        ui.label("type");
        egui::ComboBox::from_id_salt("block type").selected_text(&b.type_name).show_ui(ui, |ui| {
            for t in app.session.type_names() {
                if ui.selectable_label(t == b.type_name, &t).clicked() && t != b.type_name {
                    app.commands.push(Command::SetType(id, t));
                }
            }
        });
    });
    ui.label(format!("fitness {:.3} · rmse {:.4} m · {} points · {}", b.fitness, b.rmse, b.points, b.status.name()));
    ui.horizontal(|ui| {
        if ui.button("Snap to points").on_hover_text("ICP from the current pose (also runs after a type change)").clicked() {
            app.commands.push(Command::Snap(id));
        }
    });
    ui.separator();
    ui.label("position (survey, m)");
    let p = b.position_vec();
    let mut q = p;
    egui::Grid::new("position").show(ui, |ui| {
        for (k, name) in ["x", "y", "z"].into_iter().enumerate() {
            ui.label(name);
            ui.add(egui::DragValue::new(&mut q[k]).speed(0.01).fixed_decimals(3));
            ui.end_row();
        }
    });
    if q != p && q.is_finite() {
        app.commands.push(Command::SetPose(id, q, b.rotation_matrix()));
    }
    let [roll, pitch, yaw] = crate::plan::roll_pitch_yaw_deg(b.rotation_matrix());
    ui.label(format!("roll {roll:.1}°  pitch {pitch:.1}°  yaw {yaw:.1}°"));
    ui.horizontal(|ui| {
        ui.label("step");
        ui.add(egui::DragValue::new(&mut app.panels.step_m).speed(0.01).range(0.001..=5.0).suffix(" m"));
        ui.add(egui::DragValue::new(&mut app.panels.step_deg).speed(0.5).range(0.1..=180.0).suffix("°"));
    });
    let (sm, sd) = (app.panels.step_m, app.panels.step_deg);
    egui::Grid::new("nudge").show(ui, |ui| {
        for (axis, name) in [(DVec3::X, "x"), (DVec3::Y, "y"), (DVec3::Z, "z")] {
            ui.label(name);
            if ui.small_button(format!("-{name}")).clicked() {
                app.commands.push(Command::Move(id, -axis * sm));
            }
            if ui.small_button(format!("+{name}")).clicked() {
                app.commands.push(Command::Move(id, axis * sm));
            }
            if ui.small_button(format!("rot+{name}")).clicked() {
                app.commands.push(Command::Rotate(id, axis, sd));
            }
            if ui.small_button(format!("rot-{name}")).clicked() {
                app.commands.push(Command::Rotate(id, axis, -sd));
            }
            ui.end_row();
        }
    });
    ui.separator();
    ui.horizontal(|ui| {
        if ui.button("Confirm").clicked() {
            app.commands.push(Command::Mark(id, Status::Confirmed));
        }
        if ui.button("Delete").clicked() {
            app.commands.push(Command::Delete(id));
        }
        if ui.button("Deselect").clicked() {
            app.commands.push(Command::Select(None));
        }
    });
    if let Some(c) = app.panels.checks.1.get(&id) {
        ui.colored_label(egui::Color32::from_rgb(240, 150, 90), format!("checks: {c}"));
    }
}

fn swatch(ui: &mut egui::Ui, c: [u8; 3], label: &str) {
    ui.horizontal(|ui| {
        let (r, _) = ui.allocate_exact_size(egui::vec2(14.0, 14.0), egui::Sense::hover());
        ui.painter().rect_filled(r, 2.0, egui::Color32::from_rgb(c[0], c[1], c[2]));
        ui.label(label);
    });
}

fn gradient(ui: &mut egui::Ui, f: impl Fn(f32) -> [u8; 3], lo: &str, hi: &str) {
    ui.horizontal(|ui| {
        ui.label(lo);
        let (r, _) = ui.allocate_exact_size(egui::vec2(140.0, 14.0), egui::Sense::hover());
        let n = 28;
        for k in 0..n {
            let c = f(k as f32 / (n - 1) as f32);
            let x0 = r.left() + r.width() * k as f32 / n as f32;
            let x1 = r.left() + r.width() * (k + 1) as f32 / n as f32;
            let cell = egui::Rect::from_min_max(egui::pos2(x0, r.top()), egui::pos2(x1, r.bottom()));
            ui.painter().rect_filled(cell, 0.0, egui::Color32::from_rgb(c[0], c[1], c[2]));
        }
        ui.label(hi);
    });
}

fn legend_ui(app: &App, ui: &mut egui::Ui) {
    ui.heading("Legend");
    let s = &app.session;
    let types = super::viewport::type_indices(s);
    let mut types: Vec<(String, usize)> = types.into_iter().collect();
    types.sort_by_key(|(_, i)| *i);
    let used: std::collections::BTreeSet<&str> = s.plan.blocks.iter().map(|b| b.type_name.as_str()).collect();
    let type_swatches = |ui: &mut egui::Ui| {
        for (name, i) in &types {
            if used.contains(name.as_str()) {
                let n = s.plan.blocks.iter().filter(|b| &b.type_name == name).count();
                swatch(ui, colors::category(*i), &format!("{name} ({n})"));
            }
        }
    };
    ui.label(format!("blocks by {}", app.viewport.block_color.name()));
    match app.viewport.block_color {
        BlockColor::Type => type_swatches(ui),
        BlockColor::Fitness => gradient(ui, |t| colors::fitness(t as f64), "0", "1"),
        BlockColor::Displacement => {
            gradient(ui, colors::ramp, "0 m", &format!("{} m", super::compare::DISPLACEMENT_RANGE_M));
            swatch(ui, [60, 120, 240], "new since the earlier plan");
            if s.before.is_none() {
                ui.label("File ▸ Compare with an earlier plan… to see displacements");
            }
        }
    }
    swatch(ui, colors::SELECTED, "selected");
    if s.plan.blocks.iter().any(|b| b.status == crate::plan::Status::Supplemental) {
        swatch(ui, colors::SUPPLEMENTAL, "supplemental (new blocks)");
    }
    ui.label(format!("points by {}", app.viewport.point_color.name()));
    match app.viewport.point_color {
        PointColor::Rgb => {
            ui.label("colours from the files");
        }
        PointColor::Height => {
            let (lo, hi) = s.scene.as_ref().map_or((0.0, 0.0), |sc| {
                let b = sc.bounds();
                (b.min.z, b.max.z)
            });
            gradient(ui, colors::ramp, &format!("{lo:.1} m"), &format!("{hi:.1} m"));
        }
        PointColor::Sensor => {
            swatch(ui, colors::category(0), "UAV");
            swatch(ui, colors::category(1), "MBES");
            swatch(ui, colors::category(7), "other");
        }
        PointColor::Instance => {
            ui.label("a colour per instance id");
            swatch(ui, colors::UNLABELLED, "no block");
        }
        PointColor::Type => {
            type_swatches(ui);
            swatch(ui, colors::UNLABELLED, "no block");
        }
        PointColor::Fitness => {
            gradient(ui, |t| colors::fitness(t as f64), "0", "1");
            swatch(ui, colors::UNLABELLED, "no block");
        }
        PointColor::Distance => {
            ui.label("distance to the nearest posed block surface");
            gradient(ui, colors::ramp, "0", &format!("≥ {:.0} cm", colors::DISTANCE_RANGE_M * 100.0));
        }
    }
}

/// The move/rotate gizmo over the selected block: an arrow per axis (drag to move along it)
/// and a ring about each axis (drag its knob to turn). One edit per drag, made when the drag
/// ends.
pub fn gizmo_ui(app: &mut App, ui: &mut egui::Ui) {
    let Some(b) = app.session.selection.and_then(|id| app.session.plan.block(id)) else { return };
    let rect = ui.max_rect();
    let origin = app.session.origin();
    let centre: Vec3 = (b.position_vec() - origin).as_vec3();
    let v = &app.viewport;
    let Some(c) = v.to_screen(rect, centre) else { return };
    if !rect.contains(c) {
        return;
    }
    let id = b.id;
    let len = v.camera.distance * 0.12;
    let painter = ui.painter_at(rect);
    let axes = [
        (DVec3::X, egui::Color32::from_rgb(235, 70, 70)),
        (DVec3::Y, egui::Color32::from_rgb(80, 210, 80)),
        (DVec3::Z, egui::Color32::from_rgb(80, 140, 250)),
    ];
    let mut command = None;
    for (k, (axis, color)) in axes.into_iter().enumerate() {
        let Some(tip) = v.to_screen(rect, centre + axis.as_vec3() * len) else { continue };
        let screen_axis = tip - c;
        if screen_axis.length() < 4.0 {
            continue;
        }
        let handle = egui::Rect::from_center_size(tip, egui::vec2(18.0, 18.0));
        let r = ui.interact(handle, ui.scope_id().with(("gizmo axis", k)), egui::Sense::drag());
        let drag_id = ui.scope_id().with(("gizmo drag", k));
        let mut total: egui::Vec2 = ui.data(|d| d.get_temp(drag_id)).unwrap_or_default();
        if r.dragged() {
            total += r.drag_delta();
            ui.data_mut(|d| d.insert_temp(drag_id, total));
        }
        // Metres along the axis for the drag so far: the drag projected on the screen axis.
        let metres = (total.dot(screen_axis) / screen_axis.length_sq()) as f64 * len as f64;
        let shown = if r.dragged() { tip + screen_axis * (metres / len as f64) as f32 } else { tip };
        let stroke = egui::Stroke::new(if r.hovered() || r.dragged() { 4.0 } else { 2.5 }, color);
        painter.line_segment([c, shown], stroke);
        painter.circle_filled(shown, 6.0, color);
        if r.dragged() {
            painter.text(shown + egui::vec2(10.0, -10.0), egui::Align2::LEFT_BOTTOM, format!("{metres:+.3} m"), egui::FontId::monospace(12.0), color);
        }
        if r.drag_stopped() {
            ui.data_mut(|d| d.remove::<egui::Vec2>(drag_id));
            if metres.abs() > 1e-4 {
                command = Some(Command::Move(id, axis * metres));
            }
        }
    }
    // A ring about each axis, drawn as the projected circle; a knob on it turns the block.
    let ring_r = len * 0.8;
    for (k, (axis, u, w)) in [(DVec3::X, Vec3::Y, Vec3::Z), (DVec3::Y, Vec3::Z, Vec3::X), (DVec3::Z, Vec3::X, Vec3::Y)].into_iter().enumerate() {
        let ring_color = axes[k].1.gamma_multiply(0.8);
        let pts: Vec<egui::Pos2> = (0..=48)
            .filter_map(|i| {
                let a = i as f32 / 48.0 * std::f32::consts::TAU;
                v.to_screen(rect, centre + (u * a.cos() + w * a.sin()) * ring_r)
            })
            .collect();
        painter.add(egui::Shape::line(pts, egui::Stroke::new(1.5, ring_color)));
        let knob_id = ui.scope_id().with(("gizmo ring", k));
        let angle: f32 = ui.data(|d| d.get_temp(knob_id)).unwrap_or(0.0);
        let a0 = -std::f32::consts::FRAC_PI_4;
        let Some(knob) = v.to_screen(rect, centre + (u * (a0 + angle).cos() + w * (a0 + angle).sin()) * ring_r) else { continue };
        let r = ui.interact(egui::Rect::from_center_size(knob, egui::vec2(18.0, 18.0)), knob_id.with("h"), egui::Sense::drag());
        painter.circle_filled(knob, if r.hovered() || r.dragged() { 7.0 } else { 5.0 }, ring_color);
        if r.dragged()
            && let Some(p) = r.interact_pointer_pos()
        {
            let before = (knob - c).angle();
            let after = (p - c).angle();
            let mut d = after - before;
            if d > std::f32::consts::PI {
                d -= std::f32::consts::TAU;
            } else if d < -std::f32::consts::PI {
                d += std::f32::consts::TAU;
            }
            // Screen y points down: a clockwise screen turn is positive here; seen from the
            // axis' tip that is a negative turn about the axis.
            let facing = v.camera.back().dot(axis.as_vec3()) > 0.0;
            let sign = if facing { -1.0 } else { 1.0 };
            ui.data_mut(|dd| dd.insert_temp(knob_id, angle + sign * d));
            painter.text(knob + egui::vec2(10.0, -10.0), egui::Align2::LEFT_BOTTOM, format!("{:+.1}°", angle.to_degrees()), egui::FontId::monospace(12.0), ring_color);
        }
        if r.drag_stopped() {
            ui.data_mut(|dd| dd.remove::<f32>(knob_id));
            if angle.abs() > 1e-3 {
                command = Some(Command::Rotate(id, axis, angle.to_degrees() as f64));
            }
        }
    }
    if let Some(cmd) = command {
        app.commands.push(cmd);
    }
}

/// The recovery offer after a crash.
pub fn recovery_ui(app: &mut App, ui: &mut egui::Ui) {
    let Some(f) = &app.recovery else { return };
    let summary = format!(
        "blockscan did not exit cleanly last time. Recover the autosaved session ({} blocks, {} edits)?",
        f.plan.blocks.len(),
        f.history.undo.len()
    );
    let mut choice = None;
    egui::Modal::new(egui::Id::unique("recovery")).show(ui.ctx(), |ui| {
        ui.heading("Recover session?");
        ui.label(summary);
        ui.horizontal(|ui| {
            if ui.button("Recover").clicked() {
                choice = Some(true);
            }
            if ui.button("Discard").clicked() {
                choice = Some(false);
            }
        });
    });
    match choice {
        Some(true) => {
            if let Some(f) = app.recovery.take() {
                app.pending.clear();
                app.restore(f);
            }
        }
        Some(false) => {
            app.recovery = None;
            if let Some(a) = &app.autosave
                && let Err(e) = a.clear()
            {
                app.session.log(Level::Error, format!("could not remove {}: {e}", a.path.display()));
            }
        }
        None => {}
    }
}
