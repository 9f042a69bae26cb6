//! `blockscan render FILES... --out view.png`: an offscreen picture of clouds (top or
//! oblique view, coloured by height, instance, type or sensor) — for previews and
//! the screenshots of synthetic scenes.

use crate::cloud::{Scene, Sensor};
use crate::preview::{RenderOptions, View, height_color, instance_color, render};
use anyhow::{Context, Result, bail};
use std::path::PathBuf;

/// What colours the points.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ColorBy {
    /// Height (blue low, red high).
    Height,
    /// The `instance` field: one colour per block, grey for -1.
    Instance,
    /// The `type` field.
    Type,
    /// The sensor of each point (UAV orange, MBES blue).
    Sensor,
}

/// Arguments of `blockscan render`.
#[derive(clap::Args, Debug)]
pub struct RenderArgs {
    /// Cloud files (`uav:`/`mbes:` prefixes as elsewhere).
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// Output PNG.
    #[arg(long)]
    pub out: PathBuf,
    /// View direction.
    #[arg(long, value_enum, default_value_t = View::Top)]
    pub view: View,
    /// Colouring.
    #[arg(long, value_enum, default_value_t = ColorBy::Height)]
    pub color: ColorBy,
    /// Image size `WxH`.
    #[arg(long, default_value = "1200x900")]
    pub size: String,
    /// Splat side in pixels (0 = from the density).
    #[arg(long, default_value_t = 0)]
    pub point_px: u32,
}

/// Runs `blockscan render`.
pub fn run(args: RenderArgs) -> Result<()> {
    let (w, h) = args
        .size
        .split_once('x')
        .and_then(|(a, b)| Some((a.parse::<u32>().ok()?, b.parse::<u32>().ok()?)))
        .filter(|(a, b)| (16..=8192).contains(a) && (16..=8192).contains(b))
        .with_context(|| format!("--size wants WxH between 16 and 8192, got {:?}", args.size))?;
    let inputs = crate::cloud::parse_inputs(&args.files, None);
    let (scene, _) = Scene::read(&inputs)?;
    let (mut points, mut colors) = (Vec::new(), Vec::new());
    let b = scene.bounds();
    let (zlo, zhi) = (b.min.z - scene.origin.z, b.max.z - scene.origin.z);
    for cloud in &scene.clouds {
        let field = match args.color {
            ColorBy::Instance => Some("instance"),
            ColorBy::Type => Some("type"),
            ColorBy::Sensor => cloud.field("sensor").map(|_| "sensor"),
            ColorBy::Height => None,
        };
        let values = match field {
            Some(name) => match cloud.field(name) {
                Some(f) => Some(&f.values),
                None => bail!("{}: no {name:?} field to colour by", cloud.path.display()),
            },
            None => None,
        };
        for (i, p) in cloud.points.iter().enumerate() {
            let v = values.and_then(|v| v.get_f64(i));
            let c = match args.color {
                ColorBy::Height => height_color(p.z as f64, zlo, zhi),
                ColorBy::Instance => instance_color(v.unwrap_or(-1.0) as i64),
                ColorBy::Type => match v.map(|x| x as i64) {
                    Some(t) if t >= 0 => instance_color(t * 3 + 2),
                    _ => [150, 146, 140],
                },
                ColorBy::Sensor => {
                    let s = v.and_then(|x| Sensor::from_code(x as i32)).unwrap_or(cloud.sensor);
                    match s {
                        Sensor::Uav => [230, 140, 40],
                        Sensor::Mbes => [40, 110, 220],
                        Sensor::Other => [120, 120, 120],
                    }
                }
            };
            points.push(*p);
            colors.push(c);
        }
    }
    let image = render(&points, &colors, &RenderOptions { width: w, height: h, view: args.view, point_px: args.point_px });
    let mut bytes = Vec::new();
    image
        .write_to(&mut std::io::Cursor::new(&mut bytes), image::ImageFormat::Png)
        .context("encoding the PNG")?;
    crate::fs::write_bytes_atomic(&args.out, &bytes).with_context(|| format!("writing {}", args.out.display()))?;
    println!("{} points → {}", points.len(), args.out.display());
    Ok(())
}
