//! Delimited text clouds (XYZ, TXT, CSV): columns `x y z` then anything numeric.
//!
//! The delimiter (comma, semicolon, tab or whitespace) is found from the first
//! data line. A first line whose first value is not a number is a header and
//! names the columns; without one, extra columns are named `col4`, `col5`, ...
//! Columns named `nx ny nz` become normals and `red green blue` (or `r g b`)
//! colours; other extra columns become float fields. Lines starting with `#` or
//! `//` are comments. Rows are parsed in parallel.

use super::ply::parse_number;
use super::{origin_near, Bounds, Cloud, CloudError, Field, FieldValues, Format, PointsBuilder, Sensor};
use glam::{DVec3, Vec3};
use rayon::prelude::*;
use std::path::Path;

#[derive(Clone, Copy, Debug, PartialEq)]
enum Delimiter {
    Comma,
    Semicolon,
    Tab,
    Whitespace,
}

impl Delimiter {
    fn detect(line: &str) -> Delimiter {
        if line.contains(';') {
            Delimiter::Semicolon
        } else if line.contains(',') {
            Delimiter::Comma
        } else if line.contains('\t') && !line.trim().contains(' ') {
            Delimiter::Tab
        } else {
            Delimiter::Whitespace
        }
    }

    fn split<'a>(self, line: &'a str) -> Box<dyn Iterator<Item = &'a str> + 'a> {
        match self {
            Delimiter::Comma => Box::new(line.split(',').map(str::trim)),
            Delimiter::Semicolon => Box::new(line.split(';').map(str::trim)),
            Delimiter::Tab => Box::new(line.split('\t').map(str::trim)),
            Delimiter::Whitespace => Box::new(line.split_ascii_whitespace()),
        }
    }
}

/// Reads a delimited text cloud from a file. See the module docs.
pub fn read_xyz(path: &Path, origin: Option<DVec3>) -> Result<(Cloud, DVec3), CloudError> {
    let bytes = std::fs::read(path).map_err(|e| CloudError::io(path, e))?;
    read_xyz_bytes(path, &bytes, origin)
}

fn is_comment(line: &str) -> bool {
    let t = line.trim_start();
    t.is_empty() || t.starts_with('#') || t.starts_with("//")
}

/// Reads a delimited text cloud from bytes; `path` is used in messages only.
pub fn read_xyz_bytes(path: &Path, bytes: &[u8], origin: Option<DVec3>) -> Result<(Cloud, DVec3), CloudError> {
    let text = std::str::from_utf8(bytes).map_err(|e| {
        let line = 1 + bytes[..e.valid_up_to()].iter().filter(|&&c| c == b'\n').count();
        CloudError::parse(path, format!("line {line}"), "not UTF-8 text (is this a binary file?)")
    })?;
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let lines: Vec<&str> = text.lines().collect();
    let Some(first) = lines.iter().position(|l| !is_comment(l)) else {
        return Err(CloudError::Empty { path: path.to_path_buf(), skipped: 0 });
    };
    let delim = Delimiter::detect(lines[first]);
    let first_tokens: Vec<&str> = delim.split(lines[first]).collect();
    let has_header = first_tokens.first().is_some_and(|t| parse_number(t).is_none());
    let columns: Vec<String> = if has_header {
        first_tokens.iter().map(|t| t.trim_matches('"').trim().to_ascii_lowercase()).collect()
    } else {
        (0..first_tokens.len()).map(|i| ["x", "y", "z"].get(i).map_or(format!("col{}", i + 1), |s| s.to_string())).collect()
    };
    let ncols = columns.len();
    if ncols < 3 {
        return Err(CloudError::parse(
            path,
            format!("line {}", first + 1),
            format!("need at least 3 columns (x y z), found {ncols}"),
        ));
    }
    let find = |names: &[&str]| columns.iter().position(|c| names.contains(&c.as_str()));
    let xyz = match (find(&["x", "easting", "e"]), find(&["y", "northing", "n"]), find(&["z", "height", "depth", "elevation", "h"])) {
        (Some(a), Some(b), Some(c)) if has_header => [a, b, c],
        _ => [0, 1, 2],
    };
    let normals = match (find(&["nx"]), find(&["ny"]), find(&["nz"])) {
        (Some(a), Some(b), Some(c)) => Some([a, b, c]),
        _ => None,
    };
    let colors = match (find(&["red", "r"]), find(&["green", "g"]), find(&["blue", "b"])) {
        (Some(a), Some(b), Some(c)) => Some([a, b, c]),
        _ => None,
    };
    let mut used = xyz.to_vec();
    used.extend(normals.iter().flatten());
    used.extend(colors.iter().flatten());
    let extra: Vec<usize> = (0..ncols).filter(|i| !used.contains(i)).collect();
    let data_start = if has_header { first + 1 } else { first };
    let data = &lines[data_start..];

    let parse_row = |line_no: usize, line: &str, values: &mut Vec<f64>| -> Result<(), CloudError> {
        values.clear();
        for (col, t) in delim.split(line).enumerate() {
            if col >= ncols {
                if t.is_empty() {
                    continue; // trailing delimiter
                }
                return Err(CloudError::parse(
                    path,
                    format!("line {line_no}"),
                    format!("{} values, expected {ncols}", delim.split(line).filter(|t| !t.is_empty()).count()),
                ));
            }
            let v = parse_number(t).ok_or_else(|| {
                CloudError::parse(path, format!("line {line_no}, column {}", col + 1), format!("{t:?} is not a number"))
            })?;
            values.push(v);
        }
        if values.len() < ncols {
            return Err(CloudError::parse(path, format!("line {line_no}"), format!("{} values, expected {ncols}", values.len())));
        }
        Ok(())
    };

    let origin = match origin {
        Some(o) => o,
        None => {
            let mut values = Vec::with_capacity(ncols);
            let mut found = DVec3::ZERO;
            for (i, line) in data.iter().enumerate() {
                if is_comment(line) {
                    continue;
                }
                parse_row(data_start + i + 1, line, &mut values)?;
                let p = DVec3::new(values[xyz[0]], values[xyz[1]], values[xyz[2]]);
                if p.is_finite() {
                    found = origin_near(p);
                    break;
                }
            }
            found
        }
    };

    const LINES_PER_TASK: usize = 1 << 15;
    /// Points of a run of lines plus their extra columns.
    type Part = (PointsBuilder, Vec<Vec<f32>>);
    let parts: Vec<Result<Part, CloudError>> = data
        .par_chunks(LINES_PER_TASK)
        .enumerate()
        .map(|(chunk_index, chunk)| {
            let mut pts = PointsBuilder::with_capacity(chunk.len(), normals.is_some(), colors.is_some());
            let mut fields: Vec<Vec<f32>> = extra.iter().map(|_| Vec::with_capacity(chunk.len())).collect();
            let mut values = Vec::with_capacity(ncols);
            for (i, line) in chunk.iter().enumerate() {
                if is_comment(line) {
                    continue;
                }
                let line_no = data_start + chunk_index * LINES_PER_TASK + i + 1;
                parse_row(line_no, line, &mut values)?;
                let p = DVec3::new(values[xyz[0]], values[xyz[1]], values[xyz[2]]);
                if !pts.push(p, origin) {
                    continue;
                }
                if let Some(n) = normals {
                    pts.normals.push(Vec3::new(values[n[0]] as f32, values[n[1]] as f32, values[n[2]] as f32));
                }
                if let Some(c) = colors {
                    let byte = |v: f64| v.round().clamp(0.0, 255.0) as u8;
                    pts.colors.push([byte(values[c[0]]), byte(values[c[1]]), byte(values[c[2]])]);
                }
                for (f, &col) in fields.iter_mut().zip(&extra) {
                    f.push(values[col] as f32);
                }
            }
            Ok((pts, fields))
        })
        .collect();

    let mut all = PointsBuilder::with_capacity(data.len(), normals.is_some(), colors.is_some());
    let mut all_fields: Vec<Vec<f32>> = extra.iter().map(|_| Vec::with_capacity(data.len())).collect();
    for part in parts {
        let (pts, fields) = part?;
        all.append(pts);
        for (a, mut b) in all_fields.iter_mut().zip(fields) {
            a.append(&mut b);
        }
    }
    let mut cloud = Cloud::new(Sensor::Other);
    cloud.path = path.to_path_buf();
    cloud.format = Format::Xyz;
    cloud.bounds = all.bounds.unwrap_or_else(Bounds::empty);
    cloud.skipped_non_finite = all.skipped;
    cloud.points = all.points;
    cloud.normals = normals.map(|_| all.normals);
    cloud.colors = colors.map(|_| all.colors);
    cloud.fields = extra
        .iter()
        .zip(all_fields)
        .map(|(&col, values)| Field { name: columns[col].clone(), values: FieldValues::Float(values) })
        .collect();
    Ok((cloud, origin))
}
