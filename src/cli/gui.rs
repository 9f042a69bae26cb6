//! `blockscan gui`: the desktop app, or its headless mode for tests and screenshots.

use crate::app::{self, OpenOptions};
use anyhow::{Context, Result, bail};
use clap::Args;
use std::path::PathBuf;

/// Arguments of `blockscan gui`.
#[derive(Args, Debug, Default)]
pub struct GuiArgs {
    /// Survey clouds to open (PLY, LAS, LAZ, XYZ); prefix `uav:` / `mbes:` to set the sensor.
    #[arg(long, num_args = 1..)]
    pub open: Vec<PathBuf>,
    /// Block catalog (TOML).
    #[arg(long)]
    pub catalog: Option<PathBuf>,
    /// Plan to review (JSON or CSV).
    #[arg(long)]
    pub plan: Option<PathBuf>,
    /// A saved session instead.
    #[arg(long, conflicts_with_all = ["open", "catalog", "plan"])]
    pub session: Option<PathBuf>,
    /// Run offscreen (no window, no display needed): apply `--script`, write `--screenshot`,
    /// `--export` and `--report`.
    #[arg(long)]
    pub headless: bool,
    /// JSON array of actions, applied in order (headless, or in the window when no job runs).
    #[arg(long)]
    pub script: Option<PathBuf>,
    /// Write the final frame as PNG (headless).
    #[arg(long, requires = "headless")]
    pub screenshot: Option<PathBuf>,
    /// Export the plan at the end (.json, .csv; .ply labelled cloud; .obj posed meshes) (headless).
    #[arg(long, requires = "headless")]
    pub export: Option<PathBuf>,
    /// Write a JSON report of the session at the end (headless, or when the window's script is done).
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Close the window when its script is done (scripted tests of the real window).
    #[arg(long, requires = "script", conflicts_with = "headless")]
    pub exit_when_done: bool,
    /// Window size in points, WxH (headless).
    #[arg(long, default_value = "1280x800", requires = "headless")]
    pub size: String,
    /// Autosave file for the headless run (the window autosaves to the user's state folder).
    #[arg(long, requires = "headless")]
    pub autosave: Option<PathBuf>,
    /// Exit with status 0 even when the session logged errors (headless).
    #[arg(long, requires = "headless")]
    pub allow_errors: bool,
}

fn parse_size(s: &str) -> Result<[f32; 2]> {
    let (w, h) = s.split_once('x').with_context(|| format!("--size {s:?}: expected WxH"))?;
    let w: f32 = w.trim().parse().with_context(|| format!("--size {s:?}"))?;
    let h: f32 = h.trim().parse().with_context(|| format!("--size {s:?}"))?;
    if !(64.0..=8192.0).contains(&w) || !(64.0..=8192.0).contains(&h) {
        bail!("--size {s:?}: each side must be 64..8192");
    }
    Ok([w, h])
}

/// Runs `blockscan gui`.
pub fn run(a: GuiArgs) -> Result<()> {
    let open = OpenOptions {
        clouds: crate::cloud::parse_inputs(&a.open, None),
        catalog: a.catalog.clone(),
        plan: a.plan.clone(),
        session: a.session.clone(),
        sample_if_empty: true,
    };
    let actions = match &a.script {
        Some(p) => app::headless::read_script(p)?,
        None => Vec::new(),
    };
    if !a.headless {
        let script = (a.script.is_some() || a.report.is_some())
            .then(|| app::WindowScript::new(actions, a.report.clone(), a.exit_when_done));
        return app::run_window(open, script);
    }
    let errors = app::headless::run(app::headless::HeadlessOptions {
        open,
        actions,
        screenshot: a.screenshot,
        export: a.export,
        report: a.report,
        size: parse_size(&a.size)?,
        autosave: a.autosave,
    })?;
    if errors > 0 && !a.allow_errors {
        bail!("the session logged {errors} error(s) (see above)");
    }
    Ok(())
}
