//! LAS 1.0–1.4 and LAZ clouds through the `las` crate (LAZ via laz-rs, decoded in
//! parallel). Scale and offset are applied in f64. Intensity, classification, GPS
//! time and colour are kept; LAS 1.4 "extra bytes" fields are read and written,
//! so a labelled cloud (`instance`, `type`, `sensor`) survives a LAS round trip.

use super::{origin_near, Bounds, Cloud, CloudError, Field, FieldValues, Format, PointsBuilder, Sensor};
use glam::DVec3;
use rayon::prelude::*;
use std::path::Path;

const EXTRA_BYTES_USER: &str = "LASF_Spec";
const EXTRA_BYTES_RECORD: u16 = 4;
const DESCRIPTOR_LEN: usize = 192;

/// One extra-bytes field as described by the LAS 1.4 extra-bytes VLR.
#[derive(Clone, Debug)]
struct ExtraField {
    name: String,
    data_type: u8,
    scale: Option<f64>,
    offset: Option<f64>,
}

fn extra_type_size(t: u8) -> Option<usize> {
    Some(match t {
        1 | 2 => 1,
        3 | 4 => 2,
        5 | 6 | 9 => 4,
        7 | 8 | 10 => 8,
        _ => return None,
    })
}

fn decode_extra(t: u8, b: &[u8]) -> f64 {
    let arr = |n: usize| -> [u8; 8] {
        let mut a = [0u8; 8];
        a[..n].copy_from_slice(&b[..n]);
        a
    };
    match t {
        1 => b[0] as f64,
        2 => b[0] as i8 as f64,
        3 => u16::from_le_bytes([b[0], b[1]]) as f64,
        4 => i16::from_le_bytes([b[0], b[1]]) as f64,
        5 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
        6 => i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
        7 => u64::from_le_bytes(arr(8)) as f64,
        8 => i64::from_le_bytes(arr(8)) as f64,
        9 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
        10 => f64::from_le_bytes(arr(8)),
        _ => f64::NAN,
    }
}

fn parse_extra_vlr(data: &[u8]) -> Vec<ExtraField> {
    data.chunks_exact(DESCRIPTOR_LEN)
        .map(|d| {
            let name_bytes = &d[4..36];
            let end = name_bytes.iter().position(|&c| c == 0).unwrap_or(name_bytes.len());
            let options = d[3];
            let f64_at = |at: usize| {
                let mut a = [0u8; 8];
                a.copy_from_slice(&d[at..at + 8]);
                f64::from_le_bytes(a)
            };
            ExtraField {
                name: String::from_utf8_lossy(&name_bytes[..end]).trim().to_string(),
                data_type: d[2],
                scale: (options & 0b01000 != 0).then(|| f64_at(112)),
                offset: (options & 0b10000 != 0).then(|| f64_at(136)),
            }
        })
        .collect()
}

/// Byte offsets of the fields we keep inside a point record (LAS 1.4 R15, table 7–17).
struct RecordSlots {
    classification: usize,
    classification_mask: u8,
    gps_time: Option<usize>,
    rgb: Option<usize>,
}

impl RecordSlots {
    fn of(format: &las::point::Format) -> RecordSlots {
        let gps_time = format.has_gps_time.then_some(if format.is_extended { 22 } else { 20 });
        let rgb = format.has_color.then_some(if format.is_extended {
            30
        } else if format.has_gps_time {
            28
        } else {
            20
        });
        let (classification, classification_mask) = if format.is_extended { (16, 0xff) } else { (15, 0x1f) };
        RecordSlots { classification, classification_mask, gps_time, rgb }
    }
}

/// Points and kept fields decoded from a run of records.
#[derive(Default)]
struct LasChunk {
    pts: PointsBuilder,
    intensity: Vec<i32>,
    classification: Vec<i32>,
    gps_time: Vec<f64>,
    rgb: Vec<[u16; 3]>,
}

impl LasChunk {
    fn append(&mut self, mut o: LasChunk) {
        self.pts.append(o.pts);
        self.intensity.append(&mut o.intensity);
        self.classification.append(&mut o.classification);
        self.gps_time.append(&mut o.gps_time);
        self.rgb.append(&mut o.rgb);
    }
}

fn decode_records(part: &[u8], rec: usize, slots: &RecordSlots, t: &las::Vector<las::Transform>, origin: DVec3) -> LasChunk {
    let n = part.len() / rec;
    let mut c = LasChunk {
        pts: PointsBuilder::with_capacity(n, false, false),
        intensity: Vec::with_capacity(n),
        classification: Vec::with_capacity(n),
        gps_time: Vec::with_capacity(if slots.gps_time.is_some() { n } else { 0 }),
        rgb: Vec::with_capacity(if slots.rgb.is_some() { n } else { 0 }),
    };
    let u16_at = |r: &[u8], at: usize| u16::from_le_bytes([r[at], r[at + 1]]);
    for r in part.chunks_exact(rec) {
        let i32_at = |at: usize| i32::from_le_bytes([r[at], r[at + 1], r[at + 2], r[at + 3]]) as f64;
        c.pts.push(
            DVec3::new(
                i32_at(0) * t.x.scale + t.x.offset,
                i32_at(4) * t.y.scale + t.y.offset,
                i32_at(8) * t.z.scale + t.z.offset,
            ),
            origin,
        );
        c.intensity.push(i32::from(u16_at(r, 12)));
        c.classification.push(i32::from(r[slots.classification] & slots.classification_mask));
        if let Some(at) = slots.gps_time {
            let mut b = [0u8; 8];
            b.copy_from_slice(&r[at..at + 8]);
            c.gps_time.push(f64::from_le_bytes(b));
        }
        if let Some(at) = slots.rgb {
            c.rgb.push([u16_at(r, at), u16_at(r, at + 2), u16_at(r, at + 4)]);
        }
    }
    c
}

fn las_error(path: &Path, e: las::Error) -> CloudError {
    CloudError::Las { path: path.to_path_buf(), message: e.to_string() }
}

/// Reads a LAS or LAZ file. `origin`: the scene origin, or `None` to take one near
/// the file's minimum corner.
pub fn read_las(path: &Path, origin: Option<DVec3>) -> Result<(Cloud, DVec3), CloudError> {
    let file_len = std::fs::metadata(path).map_err(|e| CloudError::io(path, e))?.len();
    let mut reader = las::Reader::from_path(path).map_err(|e| las_error(path, e))?;
    let header = reader.header().clone();
    let format = *header.point_format();
    let n = header.number_of_points();
    let record_len = format.len() as u64;
    if !format.is_compressed {
        let needed = n.saturating_mul(record_len);
        if needed > file_len {
            return Err(CloudError::parse(
                path,
                "header",
                format!("truncated: header declares {n} points of {record_len} bytes ({needed} bytes) but the file has {file_len} bytes"),
            ));
        }
    } else if n > file_len.saturating_mul(64) {
        return Err(CloudError::parse(path, "header", format!("header declares {n} points, impossible for a {file_len}-byte LAZ file")));
    }
    let data = reader.read_all().map_err(|e| las_error(path, e))?;
    let t = header.transforms();
    let rec = data.record_len();
    let raw = data.raw_bytes();
    // The first point, not the header bounds, fixes the origin: some writers leave
    // the bounds at zero, which would cost f32 precision at survey coordinates.
    let origin = origin.unwrap_or_else(|| match raw.get(..12) {
        Some(r) => {
            let at = |k: usize| i32::from_le_bytes([r[k], r[k + 1], r[k + 2], r[k + 3]]) as f64;
            origin_near(DVec3::new(
                at(0) * t.x.scale + t.x.offset,
                at(4) * t.y.scale + t.y.offset,
                at(8) * t.z.scale + t.z.offset,
            ))
        }
        None => DVec3::ZERO,
    });
    let slots = RecordSlots::of(&format);
    let parts: Vec<LasChunk> = raw
        .par_chunks(rec * (1 << 16))
        .map(|part| decode_records(part, rec, &slots, t, origin))
        .collect();
    let mut all = LasChunk::default();
    all.pts.points.reserve(data.len());
    for p in parts {
        all.append(p);
    }
    // LAS coordinates are scaled integers: they are always finite.
    debug_assert_eq!(all.pts.skipped, 0);
    let mut fields = vec![
        Field { name: "intensity".into(), values: FieldValues::Int(all.intensity) },
        Field { name: "classification".into(), values: FieldValues::Int(all.classification) },
    ];
    if slots.gps_time.is_some() {
        fields.push(Field { name: "gps_time".into(), values: FieldValues::Double(all.gps_time) });
    }
    let colors = slots.rgb.map(|_| {
        // Some writers store 8-bit colour in 16-bit slots: detect by the maximum.
        let max = all.rgb.iter().map(|c| c[0].max(c[1]).max(c[2])).max().unwrap_or(0);
        let shift = if max > 255 { 8 } else { 0 };
        all.rgb.iter().map(|c| [(c[0] >> shift) as u8, (c[1] >> shift) as u8, (c[2] >> shift) as u8]).collect()
    });
    let mut all_pts = all.pts;
    if format.extra_bytes > 0 {
        let extras = header
            .all_vlrs()
            .find(|v| v.user_id.trim_end_matches('\0') == EXTRA_BYTES_USER && v.record_id == EXTRA_BYTES_RECORD)
            .map(|v| parse_extra_vlr(&v.data))
            .unwrap_or_default();
        let mut at = rec - format.extra_bytes as usize;
        for ef in extras {
            let Some(size) = extra_type_size(ef.data_type) else { break };
            if at + size > rec {
                break;
            }
            let scaled = ef.scale.is_some() || ef.offset.is_some();
            let (scale, offset) = (ef.scale.unwrap_or(1.0), ef.offset.unwrap_or(0.0));
            let decode = |r: &[u8]| decode_extra(ef.data_type, &r[at..at + size]) * scale + offset;
            let values = match ef.data_type {
                _ if scaled => FieldValues::Double(raw.chunks_exact(rec).map(decode).collect()),
                1..=6 => FieldValues::Int(raw.chunks_exact(rec).map(|r| decode(r) as i32).collect()),
                9 => FieldValues::Float(raw.chunks_exact(rec).map(|r| decode(r) as f32).collect()),
                _ => FieldValues::Double(raw.chunks_exact(rec).map(decode).collect()),
            };
            fields.push(Field { name: ef.name, values });
            at += size;
        }
    }
    let mut cloud = Cloud::new(Sensor::Other);
    cloud.path = path.to_path_buf();
    cloud.format = if format.is_compressed { Format::Laz } else { Format::Las };
    cloud.bounds = all_pts.bounds.take().unwrap_or_else(Bounds::empty);
    cloud.points = std::mem::take(&mut all_pts.points);
    cloud.colors = colors;
    cloud.fields = fields;
    Ok((cloud, origin))
}

fn extra_descriptor(name: &str, data_type: u8) -> [u8; DESCRIPTOR_LEN] {
    let mut d = [0u8; DESCRIPTOR_LEN];
    d[2] = data_type;
    let bytes = name.as_bytes();
    let n = bytes.len().min(31);
    d[4..4 + n].copy_from_slice(&bytes[..n]);
    let desc = b"written by blockscan";
    d[160..160 + desc.len()].copy_from_slice(desc);
    d
}

/// Writes LAS (or LAZ when the path ends in `.laz`) 1.4, point format 6 (7 with
/// colour), scale 0.1 mm (1 mm for extents beyond 200 km), offset at the scene
/// origin. `intensity`, `classification` and `gps_time` fields go to their LAS
/// slots; every other field is written as extra bytes. Atomic.
pub fn write_las(path: &Path, origin: DVec3, cloud: &Cloud) -> Result<(), CloudError> {
    let n = cloud.len();
    let compress = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("laz"));
    let builtin = ["intensity", "classification", "gps_time"];
    let extras: Vec<&Field> = cloud.fields.iter().filter(|f| !builtin.contains(&f.name.as_str())).collect();
    for f in &cloud.fields {
        if f.values.len() != n {
            return Err(CloudError::parse(path, "writing", format!("field {:?} has {} values for {n} points", f.name, f.values.len())));
        }
    }
    let extra_len: usize = extras
        .iter()
        .map(|f| match f.values {
            FieldValues::Int(_) | FieldValues::Float(_) => 4,
            FieldValues::Double(_) => 8,
        })
        .sum();
    let colors = cloud.colors.as_ref().filter(|c| c.len() == n);
    let mut format = las::point::Format::new(if colors.is_some() { 7 } else { 6 }).map_err(|e| las_error(path, e))?;
    format.extra_bytes = extra_len as u16;
    format.is_compressed = compress;
    let reach = cloud
        .points
        .iter()
        .fold(0f32, |m, p| m.max(p.abs().max_element()))
        .max((cloud.bounds.max - origin).abs().max_element() as f32);
    let scale = if reach < 2.0e5 { 1e-4 } else { 1e-3 };
    let mut builder = las::Builder::from((1, 4));
    builder.point_format = format;
    builder.generating_software = format!("blockscan {}", env!("CARGO_PKG_VERSION"));
    builder.transforms = las::Vector {
        x: las::Transform { scale, offset: origin.x },
        y: las::Transform { scale, offset: origin.y },
        z: las::Transform { scale, offset: origin.z },
    };
    if !extras.is_empty() {
        let mut vlr_data = Vec::with_capacity(extras.len() * DESCRIPTOR_LEN);
        for f in &extras {
            let t = match f.values {
                FieldValues::Int(_) => 6,
                FieldValues::Float(_) => 9,
                FieldValues::Double(_) => 10,
            };
            vlr_data.extend_from_slice(&extra_descriptor(&f.name, t));
        }
        builder.vlrs.push(las::Vlr {
            user_id: EXTRA_BYTES_USER.into(),
            record_id: EXTRA_BYTES_RECORD,
            description: "Extra bytes".into(),
            data: vlr_data,
        });
    }
    let header = builder.into_header().map_err(|e| las_error(path, e))?;
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let tmp = tempfile::Builder::new().prefix(".blockscan-").suffix(".tmp").tempfile_in(dir).map_err(|e| CloudError::io(path, e))?;
    let file = tmp.reopen().map_err(|e| CloudError::io(path, e))?;
    let mut writer = las::Writer::new(std::io::BufWriter::with_capacity(1 << 20, file), header).map_err(|e| las_error(path, e))?;
    let field = |name: &str| cloud.field(name).map(|f| &f.values);
    let (intensity, class, time) = (field("intensity"), field("classification"), field("gps_time"));
    for i in 0..n {
        let p = origin + cloud.points[i].as_dvec3();
        let mut extra_bytes = Vec::with_capacity(extra_len);
        for f in &extras {
            match &f.values {
                FieldValues::Int(v) => extra_bytes.extend_from_slice(&v[i].to_le_bytes()),
                FieldValues::Float(v) => extra_bytes.extend_from_slice(&v[i].to_le_bytes()),
                FieldValues::Double(v) => extra_bytes.extend_from_slice(&v[i].to_le_bytes()),
            }
        }
        let classification = class
            .and_then(|v| v.get_f64(i))
            .and_then(|c| las::point::Classification::new(c.clamp(0.0, 255.0) as u8).ok())
            .unwrap_or_default();
        let point = las::Point {
            x: p.x,
            y: p.y,
            z: p.z,
            intensity: intensity.and_then(|v| v.get_f64(i)).map_or(0, |v| v.clamp(0.0, 65535.0) as u16),
            classification,
            gps_time: Some(time.and_then(|v| v.get_f64(i)).unwrap_or(0.0)),
            color: colors.map(|c| {
                let [r, g, b] = c[i];
                las::Color::new(u16::from(r) * 257, u16::from(g) * 257, u16::from(b) * 257)
            }),
            extra_bytes,
            ..Default::default()
        };
        writer.write_point(point).map_err(|e| las_error(path, e))?;
    }
    writer.close().map_err(|e| las_error(path, e))?;
    drop(writer);
    crate::fs::persist(tmp, path).map_err(|e| CloudError::io(path, e))
}
