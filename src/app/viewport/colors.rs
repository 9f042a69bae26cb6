//! Colour maps of the viewport and its legend.

/// What the points are coloured by.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PointColor {
    /// The file's RGB, where it has them (grey otherwise).
    Rgb,
    /// Height (z), over the scene's range.
    Height,
    /// The sensor that measured the point.
    Sensor,
    /// The `instance` field (block id), a colour per block.
    Instance,
    /// The type of the plan block the point belongs to (via `instance`).
    Type,
    /// The fitness of the plan block the point belongs to (via `instance`).
    Fitness,
    /// Distance to the nearest posed block surface (0 to [`DISTANCE_RANGE_M`]).
    Distance,
}

/// Distances at or beyond this colour as the end of the ramp (m).
pub const DISTANCE_RANGE_M: f32 = 0.10;

impl PointColor {
    /// All modes, in menu order.
    pub const ALL: [PointColor; 7] = [
        PointColor::Rgb,
        PointColor::Height,
        PointColor::Sensor,
        PointColor::Instance,
        PointColor::Type,
        PointColor::Fitness,
        PointColor::Distance,
    ];

    /// Name for menus and scripts.
    pub fn name(self) -> &'static str {
        match self {
            PointColor::Rgb => "rgb",
            PointColor::Height => "height",
            PointColor::Sensor => "sensor",
            PointColor::Instance => "instance",
            PointColor::Type => "type",
            PointColor::Fitness => "fitness",
            PointColor::Distance => "distance",
        }
    }

    /// Parses [`Self::name`].
    pub fn parse(s: &str) -> Option<PointColor> {
        PointColor::ALL.into_iter().find(|m| m.name() == s)
    }
}

/// What the block meshes are coloured by.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BlockColor {
    /// A colour per block type.
    Type,
    /// Fitness, red (0) to green (1).
    Fitness,
    /// Displacement since the earlier plan being compared with (File ▸ Compare with).
    Displacement,
}

impl BlockColor {
    /// Name for menus and scripts.
    pub fn name(self) -> &'static str {
        match self {
            BlockColor::Type => "type",
            BlockColor::Fitness => "fitness",
            BlockColor::Displacement => "displacement",
        }
    }

    /// Parses [`Self::name`].
    pub fn parse(s: &str) -> Option<BlockColor> {
        match s {
            "type" => Some(BlockColor::Type),
            "fitness" => Some(BlockColor::Fitness),
            "displacement" => Some(BlockColor::Displacement),
            _ => None,
        }
    }
}

/// Blocks of supplemental works (status `supplemental`), in every colouring but displacement.
pub const SUPPLEMENTAL: [u8; 3] = [235, 70, 200];

/// Distinct colours for categories (types, sensors); Okabe–Ito-like, readable on dark grey.
pub const CATEGORY: [[u8; 3]; 8] = [
    [230, 159, 0],
    [86, 180, 233],
    [0, 158, 115],
    [240, 228, 66],
    [204, 121, 167],
    [213, 94, 0],
    [0, 114, 178],
    [170, 170, 170],
];

/// The colour of category `i`.
pub fn category(i: usize) -> [u8; 3] {
    CATEGORY[i % CATEGORY.len()]
}

/// Colour of points that belong to no block.
pub const UNLABELLED: [u8; 3] = [95, 95, 100];
/// Highlight of the selected block.
pub const SELECTED: [u8; 3] = [255, 235, 60];

/// A perceptual-ish ramp (dark blue → teal → yellow) for `t` in 0..=1.
pub fn ramp(t: f32) -> [u8; 3] {
    const STOPS: [[f32; 3]; 5] =
        [[48.0, 18.0, 110.0], [33.0, 102.0, 172.0], [32.0, 163.0, 134.0], [142.0, 203.0, 57.0], [250.0, 230.0, 35.0]];
    let t = if t.is_finite() { t.clamp(0.0, 1.0) } else { 0.0 } * (STOPS.len() - 1) as f32;
    let i = (t.floor() as usize).min(STOPS.len() - 2);
    let f = t - i as f32;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    [0, 1, 2].map(|k| (a[k] + (b[k] - a[k]) * f).round() as u8)
}

/// Red (poor fit) → amber → green (good fit) for fitness in 0..=1.
pub fn fitness(f: f64) -> [u8; 3] {
    let t = if f.is_finite() { f.clamp(0.0, 1.0) as f32 } else { 0.0 };
    let (a, b, u) = if t < 0.5 { ([215.0, 48.0, 39.0], [254.0, 196.0, 79.0], t * 2.0) } else {
        ([254.0, 196.0, 79.0], [26.0, 152.0, 80.0], (t - 0.5) * 2.0)
    };
    [0, 1, 2].map(|k: usize| (a[k] + (b[k] - a[k]) * u).round() as u8)
}

/// A colour per instance id (hashing, so neighbours differ); `UNLABELLED` for negatives.
pub fn instance(id: i64) -> [u8; 3] {
    if id < 0 {
        return UNLABELLED;
    }
    let h = (id as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    let hue = (h >> 40) as f32 / (1u64 << 24) as f32;
    hsv(hue, 0.65, 0.95)
}

fn hsv(h: f32, s: f32, v: f32) -> [u8; 3] {
    let i = (h * 6.0).floor();
    let f = h * 6.0 - i;
    let (p, q, t) = (v * (1.0 - s), v * (1.0 - f * s), v * (1.0 - (1.0 - f) * s));
    let (r, g, b) = match (i as i32).rem_euclid(6) {
        0 => (v, t, p),
        1 => (q, v, p),
        2 => (p, v, t),
        3 => (p, q, v),
        4 => (t, p, v),
        _ => (v, p, q),
    };
    [r, g, b].map(|c| (c * 255.0).round() as u8)
}

/// Mixes two colours, `t` = share of `b`.
pub fn mix(a: [u8; 3], b: [u8; 3], t: f32) -> [u8; 3] {
    [0, 1, 2].map(|k| (a[k] as f32 + (b[k] as f32 - a[k] as f32) * t).round() as u8)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ramps_are_total() {
        assert_eq!(ramp(f32::NAN), ramp(0.0));
        assert_eq!(ramp(2.0), [250, 230, 35]);
        assert_eq!(fitness(1.0), [26, 152, 80]);
        assert_eq!(fitness(-1.0), [215, 48, 39]);
        assert_eq!(instance(-1), UNLABELLED);
        assert_ne!(instance(1), instance(2));
        assert_eq!(PointColor::parse("height"), Some(PointColor::Height));
    }
}
