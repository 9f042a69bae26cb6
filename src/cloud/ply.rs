//! PLY point clouds: ascii and binary (little and big endian), any scalar type for
//! any property, properties in any order. Normals (`nx ny nz`) and colours
//! (`red green blue` as uchar, ushort or float) are recognised; every other scalar
//! vertex property is kept as a named field. Elements other than `vertex` (faces,
//! edges) are skipped. Binary bodies are memory-mapped and decoded in parallel.

use super::{origin_near, Cloud, CloudError, Field, FieldValues, Format, PointsBuilder, Sensor};
use glam::{DVec3, Vec3};
use rayon::prelude::*;
use std::io::Write;
use std::path::Path;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Encoding {
    Ascii,
    BinaryLittle,
    BinaryBig,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum ScalarType {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl ScalarType {
    fn parse(s: &str) -> Option<ScalarType> {
        Some(match s {
            "char" | "int8" => ScalarType::I8,
            "uchar" | "uint8" => ScalarType::U8,
            "short" | "int16" => ScalarType::I16,
            "ushort" | "uint16" => ScalarType::U16,
            "int" | "int32" => ScalarType::I32,
            "uint" | "uint32" => ScalarType::U32,
            "float" | "float32" => ScalarType::F32,
            "double" | "float64" => ScalarType::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            ScalarType::I8 | ScalarType::U8 => 1,
            ScalarType::I16 | ScalarType::U16 => 2,
            ScalarType::I32 | ScalarType::U32 | ScalarType::F32 => 4,
            ScalarType::F64 => 8,
        }
    }

    /// Decodes one value; `b` has at least `size()` bytes.
    #[inline(always)]
    fn decode(self, b: &[u8], big: bool) -> f64 {
        macro_rules! num {
            ($t:ty, $n:expr) => {{
                let mut a = [0u8; $n];
                a.copy_from_slice(&b[..$n]);
                (if big { <$t>::from_be_bytes(a) } else { <$t>::from_le_bytes(a) }) as f64
            }};
        }
        match self {
            ScalarType::I8 => b[0] as i8 as f64,
            ScalarType::U8 => b[0] as f64,
            ScalarType::I16 => num!(i16, 2),
            ScalarType::U16 => num!(u16, 2),
            ScalarType::I32 => num!(i32, 4),
            ScalarType::U32 => num!(u32, 4),
            ScalarType::F32 => num!(f32, 4),
            ScalarType::F64 => num!(f64, 8),
        }
    }
}

#[derive(Clone, Copy, Debug)]
enum PropKind {
    Scalar(ScalarType),
    List { count: ScalarType, item: ScalarType },
}

#[derive(Clone, Debug)]
struct Property {
    name: String,
    kind: PropKind,
}

#[derive(Clone, Debug)]
struct Element {
    name: String,
    count: usize,
    props: Vec<Property>,
}

impl Element {
    /// Row size in bytes when every property is a scalar.
    fn fixed_stride(&self) -> Option<usize> {
        self.props
            .iter()
            .map(|p| match p.kind {
                PropKind::Scalar(t) => Some(t.size()),
                PropKind::List { .. } => None,
            })
            .sum()
    }
}

struct Header {
    encoding: Encoding,
    elements: Vec<Element>,
    /// Byte offset of the body.
    body: usize,
    /// Number of header lines (the body's first line is `lines + 1`).
    lines: usize,
}

fn parse_header(path: &Path, bytes: &[u8]) -> Result<Header, CloudError> {
    if !bytes.starts_with(b"ply") {
        return Err(CloudError::parse(path, "byte 0", "not a PLY file: it does not start with \"ply\""));
    }
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    let mut pos = 0usize;
    let mut line_no = 0usize;
    loop {
        if pos >= bytes.len() {
            return Err(CloudError::parse(path, format!("line {line_no}"), "header has no end_header line"));
        }
        let end = match bytes[pos..].iter().position(|&c| c == b'\n') {
            Some(i) => pos + i,
            None => bytes.len(),
        };
        line_no += 1;
        if line_no > 10_000 {
            return Err(CloudError::parse(path, format!("line {line_no}"), "header longer than 10000 lines"));
        }
        let raw = &bytes[pos..end];
        pos = (end + 1).min(bytes.len());
        let line = std::str::from_utf8(raw)
            .map_err(|_| CloudError::parse(path, format!("line {line_no}"), "header line is not text"))?
            .trim();
        let place = || format!("line {line_no}");
        let mut tok = line.split_ascii_whitespace();
        match tok.next() {
            None | Some("comment") | Some("obj_info") => {}
            Some("ply") if line_no == 1 => {}
            Some("format") => {
                encoding = Some(match tok.next() {
                    Some("ascii") => Encoding::Ascii,
                    Some("binary_little_endian") => Encoding::BinaryLittle,
                    Some("binary_big_endian") => Encoding::BinaryBig,
                    other => {
                        return Err(CloudError::parse(path, place(), format!("unknown PLY format {:?}", other.unwrap_or(""))));
                    }
                });
            }
            Some("element") => {
                let name = tok.next().ok_or_else(|| CloudError::parse(path, place(), "element without a name"))?;
                let count = tok
                    .next()
                    .and_then(|c| c.parse::<usize>().ok())
                    .ok_or_else(|| CloudError::parse(path, place(), format!("element {name} has no valid count")))?;
                elements.push(Element { name: name.to_string(), count, props: Vec::new() });
            }
            Some("property") => {
                let elem = elements
                    .last_mut()
                    .ok_or_else(|| CloudError::parse(path, place(), "property before any element"))?;
                let words: Vec<&str> = tok.collect();
                let bad = || CloudError::parse(path, place(), format!("malformed property line {line:?}"));
                let prop = match words.as_slice() {
                    ["list", count, item, name] => Property {
                        name: name.to_string(),
                        kind: PropKind::List {
                            count: ScalarType::parse(count).ok_or_else(bad)?,
                            item: ScalarType::parse(item).ok_or_else(bad)?,
                        },
                    },
                    [ty, name] => Property {
                        name: name.to_string(),
                        kind: PropKind::Scalar(ScalarType::parse(ty).ok_or_else(|| {
                            CloudError::parse(path, place(), format!("unknown property type {ty:?}"))
                        })?),
                    },
                    _ => return Err(bad()),
                };
                elem.props.push(prop);
            }
            Some("end_header") => break,
            Some(other) => {
                return Err(CloudError::parse(path, place(), format!("unexpected header keyword {other:?}")));
            }
        }
    }
    let encoding = encoding.ok_or_else(|| CloudError::parse(path, "header", "no format line"))?;
    Ok(Header { encoding, elements, body: pos, lines: line_no })
}

/// How colour values map to 0..=255.
#[derive(Clone, Copy)]
enum ColorScale {
    Byte,
    Short,
    Unit,
}

/// Which vertex properties feed which part of the cloud.
struct VertexLayout {
    xyz: [usize; 3],
    normals: Option<[usize; 3]>,
    colors: Option<([usize; 3], ColorScale)>,
    fields: Vec<(usize, String, FieldKind)>,
}

#[derive(Clone, Copy)]
enum FieldKind {
    Int,
    Float,
    Double,
}

impl VertexLayout {
    fn new(path: &Path, elem: &Element) -> Result<VertexLayout, CloudError> {
        let find = |names: &[&str]| -> Option<usize> {
            elem.props.iter().position(|p| names.contains(&p.name.as_str()) && matches!(p.kind, PropKind::Scalar(_)))
        };
        let need = |n: &str| {
            find(&[n]).ok_or_else(|| CloudError::parse(path, "header", format!("vertex element has no scalar property {n:?}")))
        };
        let xyz = [need("x")?, need("y")?, need("z")?];
        let normals = match (find(&["nx", "normal_x"]), find(&["ny", "normal_y"]), find(&["nz", "normal_z"])) {
            (Some(a), Some(b), Some(c)) => Some([a, b, c]),
            _ => None,
        };
        let colors = match (
            find(&["red", "r", "diffuse_red"]),
            find(&["green", "g", "diffuse_green"]),
            find(&["blue", "b", "diffuse_blue"]),
        ) {
            (Some(r), Some(g), Some(b)) => {
                let scale = match elem.props[r].kind {
                    PropKind::Scalar(ScalarType::U8) | PropKind::Scalar(ScalarType::I8) => ColorScale::Byte,
                    PropKind::Scalar(ScalarType::U16) | PropKind::Scalar(ScalarType::I16) => ColorScale::Short,
                    PropKind::Scalar(ScalarType::F32) | PropKind::Scalar(ScalarType::F64) => ColorScale::Unit,
                    _ => ColorScale::Byte,
                };
                Some(([r, g, b], scale))
            }
            _ => None,
        };
        let mut used: Vec<usize> = xyz.to_vec();
        used.extend(normals.iter().flatten());
        used.extend(colors.iter().flat_map(|(c, _)| c.iter()));
        let fields = elem
            .props
            .iter()
            .enumerate()
            .filter(|(i, _)| !used.contains(i))
            .filter_map(|(i, p)| match p.kind {
                PropKind::Scalar(t) => Some((
                    i,
                    p.name.clone(),
                    match t {
                        ScalarType::F32 => FieldKind::Float,
                        ScalarType::F64 => FieldKind::Double,
                        ScalarType::U32 => FieldKind::Double,
                        _ => FieldKind::Int,
                    },
                )),
                PropKind::List { .. } => None,
            })
            .collect();
        Ok(VertexLayout { xyz, normals, colors, fields })
    }
}

/// Points plus fields decoded from a run of vertex rows.
struct Chunk {
    pts: PointsBuilder,
    fields: Vec<FieldValues>,
}

impl Chunk {
    fn new(layout: &VertexLayout, n: usize) -> Chunk {
        Chunk {
            pts: PointsBuilder::with_capacity(n, layout.normals.is_some(), layout.colors.is_some()),
            fields: layout
                .fields
                .iter()
                .map(|(_, _, k)| match k {
                    FieldKind::Int => FieldValues::Int(Vec::with_capacity(n)),
                    FieldKind::Float => FieldValues::Float(Vec::with_capacity(n)),
                    FieldKind::Double => FieldValues::Double(Vec::with_capacity(n)),
                })
                .collect(),
        }
    }

    /// Adds one row; `get(i)` is the value of property `i`.
    #[inline(always)]
    fn push_row(&mut self, layout: &VertexLayout, origin: DVec3, get: impl Fn(usize) -> f64) {
        let p = DVec3::new(get(layout.xyz[0]), get(layout.xyz[1]), get(layout.xyz[2]));
        if !self.pts.push(p, origin) {
            return;
        }
        if let Some(n) = layout.normals {
            self.pts.normals.push(Vec3::new(get(n[0]) as f32, get(n[1]) as f32, get(n[2]) as f32));
        }
        if let Some((c, scale)) = layout.colors {
            self.pts.colors.push([color_byte(get(c[0]), scale), color_byte(get(c[1]), scale), color_byte(get(c[2]), scale)]);
        }
        for ((i, _, _), values) in layout.fields.iter().zip(self.fields.iter_mut()) {
            let v = get(*i);
            match values {
                FieldValues::Int(vs) => vs.push(v as i32),
                FieldValues::Float(vs) => vs.push(v as f32),
                FieldValues::Double(vs) => vs.push(v),
            }
        }
    }

    /// Adds a row of decoded property values; when no origin is set yet, the
    /// first finite point fixes it.
    fn push_values(&mut self, layout: &VertexLayout, origin: &mut Option<DVec3>, values: &[f64]) {
        let p = DVec3::new(values[layout.xyz[0]], values[layout.xyz[1]], values[layout.xyz[2]]);
        let o = match *origin {
            Some(o) => o,
            None if p.is_finite() => *origin.insert(origin_near(p)),
            None => DVec3::ZERO, // the row is skipped as non-finite
        };
        self.push_row(layout, o, |i| values[i]);
    }

    fn append(&mut self, other: Chunk) {
        self.pts.append(other.pts);
        for (a, b) in self.fields.iter_mut().zip(other.fields) {
            match (a, b) {
                (FieldValues::Int(a), FieldValues::Int(mut b)) => a.append(&mut b),
                (FieldValues::Float(a), FieldValues::Float(mut b)) => a.append(&mut b),
                (FieldValues::Double(a), FieldValues::Double(mut b)) => a.append(&mut b),
                _ => {}
            }
        }
    }

    fn into_cloud(self, path: &Path, layout: &VertexLayout) -> Cloud {
        let has_normals = layout.normals.is_some();
        let has_colors = layout.colors.is_some();
        let mut cloud = Cloud::new(Sensor::Other);
        cloud.path = path.to_path_buf();
        cloud.format = Format::Ply;
        cloud.bounds = self.pts.bounds.unwrap_or_else(super::Bounds::empty);
        cloud.skipped_non_finite = self.pts.skipped;
        cloud.points = self.pts.points;
        cloud.normals = has_normals.then_some(self.pts.normals);
        cloud.colors = has_colors.then_some(self.pts.colors);
        cloud.fields = layout
            .fields
            .iter()
            .zip(self.fields)
            .map(|((_, name, _), values)| Field { name: name.clone(), values })
            .collect();
        cloud
    }
}

/// Reads a PLY cloud from a file (memory-mapped). See [`read_ply_bytes`].
pub fn read_ply(path: &Path, origin: Option<DVec3>) -> Result<(Cloud, DVec3), CloudError> {
    let file = std::fs::File::open(path).map_err(|e| CloudError::io(path, e))?;
    // SAFETY: the map is read-only and lives only for this call; a file truncated by
    // another process while we read it is outside what we can defend against.
    let map = unsafe { memmap2::Mmap::map(&file) }.map_err(|e| CloudError::io(path, e))?;
    read_ply_bytes(path, &map, origin)
}

/// Reads a PLY cloud from bytes; `path` is used in messages only.
/// `origin`: the scene origin, or `None` to take one near the first point.
pub fn read_ply_bytes(path: &Path, bytes: &[u8], origin: Option<DVec3>) -> Result<(Cloud, DVec3), CloudError> {
    let header = parse_header(path, bytes)?;
    let vertex_index = header
        .elements
        .iter()
        .position(|e| e.name == "vertex")
        .ok_or_else(|| CloudError::parse(path, "header", "no vertex element"))?;
    let vertex = &header.elements[vertex_index];
    let layout = VertexLayout::new(path, vertex)?;
    match header.encoding {
        Encoding::Ascii => read_ascii_body(path, bytes, &header, vertex_index, &layout, origin),
        Encoding::BinaryLittle | Encoding::BinaryBig => {
            read_binary_body(path, bytes, &header, vertex_index, &layout, origin)
        }
    }
}

fn read_binary_body(
    path: &Path,
    bytes: &[u8],
    header: &Header,
    vertex_index: usize,
    layout: &VertexLayout,
    origin: Option<DVec3>,
) -> Result<(Cloud, DVec3), CloudError> {
    let big = header.encoding == Encoding::BinaryBig;
    let mut offset = header.body;
    for elem in &header.elements[..vertex_index] {
        offset = skip_binary_element(path, bytes, offset, elem, big)?;
    }
    let vertex = &header.elements[vertex_index];
    let Some(stride) = vertex.fixed_stride() else {
        return read_binary_vertex_rows(path, bytes, offset, vertex, layout, origin, big);
    };
    let needed = vertex.count.saturating_mul(stride);
    let available = bytes.len().saturating_sub(offset);
    if needed > available {
        let rows = available / stride.max(1);
        return Err(CloudError::parse(
            path,
            format!("byte {}", offset + rows * stride),
            format!(
                "truncated: header declares {} vertices of {stride} bytes ({needed} bytes from byte {offset}) but the file ends after {rows} complete vertices",
                vertex.count
            ),
        ));
    }
    let body = &bytes[offset..offset + needed];
    // Byte offset and type of each property inside a row.
    let mut prop_at = Vec::with_capacity(vertex.props.len());
    let mut at = 0usize;
    for p in &vertex.props {
        if let PropKind::Scalar(t) = p.kind {
            prop_at.push((at, t));
            at += t.size();
        }
    }
    let get_in = |row: &[u8], i: usize| -> f64 {
        let (at, t) = prop_at[i];
        t.decode(&row[at..], big)
    };
    let origin = match origin {
        Some(o) => o,
        None => body
            .chunks_exact(stride)
            .map(|row| DVec3::new(get_in(row, layout.xyz[0]), get_in(row, layout.xyz[1]), get_in(row, layout.xyz[2])))
            .find(|p| p.is_finite())
            .map(origin_near)
            .unwrap_or(DVec3::ZERO),
    };
    const ROWS_PER_TASK: usize = 1 << 16;
    let chunks: Vec<Chunk> = body
        .par_chunks(ROWS_PER_TASK * stride)
        .map(|part| decode_fixed_rows(part, stride, &prop_at, big, layout, origin))
        .collect();
    let mut all = Chunk::new(layout, 0);
    all.pts.points.reserve(vertex.count);
    for c in chunks {
        all.append(c);
    }
    Ok((all.into_cloud(path, layout), origin))
}

/// Decodes one property of every row into f64, column by column: the type
/// dispatch happens once per column, not once per value.
fn decode_column(rows: &[u8], stride: usize, (at, ty): (usize, ScalarType), big: bool, out: &mut Vec<f64>) {
    out.clear();
    macro_rules! column {
        ($t:ty, $n:expr) => {
            out.extend(rows.chunks_exact(stride).map(|r| {
                let mut a = [0u8; $n];
                a.copy_from_slice(&r[at..at + $n]);
                (if big { <$t>::from_be_bytes(a) } else { <$t>::from_le_bytes(a) }) as f64
            }))
        };
    }
    match ty {
        ScalarType::I8 => out.extend(rows.chunks_exact(stride).map(|r| r[at] as i8 as f64)),
        ScalarType::U8 => out.extend(rows.chunks_exact(stride).map(|r| r[at] as f64)),
        ScalarType::I16 => column!(i16, 2),
        ScalarType::U16 => column!(u16, 2),
        ScalarType::I32 => column!(i32, 4),
        ScalarType::U32 => column!(u32, 4),
        ScalarType::F32 => column!(f32, 4),
        ScalarType::F64 => column!(f64, 8),
    }
}

/// Decodes a run of fixed-size rows column by column.
fn decode_fixed_rows(
    part: &[u8],
    stride: usize,
    prop_at: &[(usize, ScalarType)],
    big: bool,
    layout: &VertexLayout,
    origin: DVec3,
) -> Chunk {
    let rows = part.len() / stride;
    let mut chunk = Chunk::new(layout, rows);
    let mut cols: Vec<Vec<f64>> = (0..3).map(|_| Vec::with_capacity(rows)).collect();
    for (k, col) in cols.iter_mut().enumerate() {
        decode_column(part, stride, prop_at[layout.xyz[k]], big, col);
    }
    // Rows kept (all unless some coordinate is NaN or infinite).
    let mut kept: Vec<usize> = Vec::new();
    let mut skipping = false;
    for (r, ((&x, &y), &z)) in cols[0].iter().zip(&cols[1]).zip(&cols[2]).enumerate() {
        let ok = chunk.pts.push(DVec3::new(x, y, z), origin);
        if !ok && !skipping {
            skipping = true;
            kept.extend(0..r);
        } else if ok && skipping {
            kept.push(r);
        }
    }
    let kept = (chunk.pts.skipped > 0).then_some(kept.as_slice());
    let mut col = std::mem::take(&mut cols[0]);
    if let Some(n) = layout.normals {
        let mut normals = vec![Vec3::ZERO; chunk.pts.points.len()];
        for k in 0..3 {
            decode_column(part, stride, prop_at[n[k]], big, &mut col);
            for_kept(&col, kept, normals.iter_mut(), |v, out| out[k] = v as f32);
        }
        chunk.pts.normals = normals;
    }
    if let Some((c, scale)) = layout.colors {
        let mut colors = vec![[0u8; 3]; chunk.pts.points.len()];
        for k in 0..3 {
            decode_column(part, stride, prop_at[c[k]], big, &mut col);
            for_kept(&col, kept, colors.iter_mut(), |v, out| out[k] = color_byte(v, scale));
        }
        chunk.pts.colors = colors;
    }
    for ((i, _, _), values) in layout.fields.iter().zip(chunk.fields.iter_mut()) {
        decode_column(part, stride, prop_at[*i], big, &mut col);
        let n = chunk.pts.points.len();
        match values {
            FieldValues::Int(vs) => {
                vs.resize(n, 0);
                for_kept(&col, kept, vs.iter_mut(), |v, out| *out = v as i32);
            }
            FieldValues::Float(vs) => {
                vs.resize(n, 0.0);
                for_kept(&col, kept, vs.iter_mut(), |v, out| *out = v as f32);
            }
            FieldValues::Double(vs) => {
                vs.resize(n, 0.0);
                for_kept(&col, kept, vs.iter_mut(), |v, out| *out = v);
            }
        }
    }
    chunk
}

/// Writes `col[r]` for each kept row `r` (all rows when `kept` is `None`) into the outputs in order.
#[inline]
fn for_kept<'a, T: 'a>(col: &[f64], kept: Option<&[usize]>, outs: impl Iterator<Item = &'a mut T>, put: impl Fn(f64, &mut T)) {
    match kept {
        None => col.iter().zip(outs).for_each(|(&v, o)| put(v, o)),
        Some(rows) => rows.iter().zip(outs).for_each(|(&r, o)| put(col[r], o)),
    }
}

fn color_byte(v: f64, scale: ColorScale) -> u8 {
    let v = match scale {
        ColorScale::Byte => v,
        ColorScale::Short => v / 257.0,
        ColorScale::Unit => v * 255.0,
    };
    v.round().clamp(0.0, 255.0) as u8
}

/// Skips one binary element (rows may hold lists); returns the offset after it.
fn skip_binary_element(path: &Path, bytes: &[u8], mut offset: usize, elem: &Element, big: bool) -> Result<usize, CloudError> {
    if let Some(stride) = elem.fixed_stride() {
        let end = elem.count.checked_mul(stride).and_then(|n| n.checked_add(offset));
        return match end {
            Some(end) if end <= bytes.len() => Ok(end),
            _ => Err(CloudError::parse(path, format!("byte {offset}"), format!("truncated inside element {:?}", elem.name))),
        };
    }
    for _ in 0..elem.count {
        for p in &elem.props {
            offset = skip_property(path, bytes, offset, p, big)?;
        }
    }
    Ok(offset)
}

fn skip_property(path: &Path, bytes: &[u8], offset: usize, p: &Property, big: bool) -> Result<usize, CloudError> {
    let truncated = || CloudError::parse(path, format!("byte {offset}"), format!("truncated inside property {:?}", p.name));
    match p.kind {
        PropKind::Scalar(t) => {
            let end = offset + t.size();
            if end > bytes.len() {
                return Err(truncated());
            }
            Ok(end)
        }
        PropKind::List { count, item } => {
            let head_end = offset + count.size();
            let head = bytes.get(offset..head_end).ok_or_else(truncated)?;
            let n = count.decode(head, big);
            if !(0.0..=1e9).contains(&n) {
                return Err(CloudError::parse(path, format!("byte {offset}"), format!("invalid list length {n}")));
            }
            let end = head_end + n as usize * item.size();
            if end > bytes.len() {
                return Err(truncated());
            }
            Ok(end)
        }
    }
}

/// Slow path for binary vertex rows that contain list properties.
fn read_binary_vertex_rows(
    path: &Path,
    bytes: &[u8],
    mut offset: usize,
    vertex: &Element,
    layout: &VertexLayout,
    origin: Option<DVec3>,
    big: bool,
) -> Result<(Cloud, DVec3), CloudError> {
    let mut chunk = Chunk::new(layout, vertex.count.min(bytes.len() / 4));
    let mut origin = origin;
    let mut values = vec![f64::NAN; vertex.props.len()];
    for _ in 0..vertex.count {
        for (i, p) in vertex.props.iter().enumerate() {
            let next = skip_property(path, bytes, offset, p, big)?;
            if let PropKind::Scalar(t) = p.kind {
                values[i] = t.decode(&bytes[offset..next], big);
            }
            offset = next;
        }
        chunk.push_values(layout, &mut origin, &values);
    }
    let origin = origin.unwrap_or(DVec3::ZERO);
    Ok((chunk.into_cloud(path, layout), origin))
}

fn read_ascii_body(
    path: &Path,
    bytes: &[u8],
    header: &Header,
    vertex_index: usize,
    layout: &VertexLayout,
    origin: Option<DVec3>,
) -> Result<(Cloud, DVec3), CloudError> {
    let body = &bytes[header.body..];
    let mut lines = body.split(|&c| c == b'\n').enumerate().map(|(i, l)| (header.lines + 1 + i, l)).filter(|(_, l)| {
        l.iter().any(|c| !c.is_ascii_whitespace())
    });
    for elem in &header.elements[..vertex_index] {
        for k in 0..elem.count {
            if lines.next().is_none() {
                return Err(CloudError::parse(
                    path,
                    "end of file",
                    format!("file ends after {k} of {} {:?} rows (header/body mismatch)", elem.count, elem.name),
                ));
            }
        }
    }
    let vertex = &header.elements[vertex_index];
    let mut chunk = Chunk::new(layout, vertex.count.min(body.len() / 6));
    let mut origin = origin;
    let mut values = vec![f64::NAN; vertex.props.len()];
    let mut last_line = header.lines;
    for k in 0..vertex.count {
        let Some((line_no, line)) = lines.next() else {
            return Err(CloudError::parse(
                path,
                format!("line {}", last_line + 1),
                format!("file ends after {k} of {} vertices (header/body mismatch)", vertex.count),
            ));
        };
        last_line = line_no;
        let place = || format!("line {line_no}");
        let text = std::str::from_utf8(line).map_err(|_| CloudError::parse(path, place(), "not text"))?;
        let mut tokens = text.split_ascii_whitespace();
        let mut next_number = |what: &str| -> Result<f64, CloudError> {
            let t = tokens
                .next()
                .ok_or_else(|| CloudError::parse(path, place(), format!("row ends before property {what:?}")))?;
            parse_number(t).ok_or_else(|| CloudError::parse(path, place(), format!("{t:?} is not a number (property {what:?})")))
        };
        for (i, p) in vertex.props.iter().enumerate() {
            match p.kind {
                PropKind::Scalar(_) => values[i] = next_number(&p.name)?,
                PropKind::List { .. } => {
                    let n = next_number(&p.name)?;
                    if !(0.0..=1e6).contains(&n) {
                        return Err(CloudError::parse(path, place(), format!("invalid list length {n}")));
                    }
                    for _ in 0..n as usize {
                        next_number(&p.name)?;
                    }
                }
            }
        }
        if tokens.next().is_some() {
            return Err(CloudError::parse(
                path,
                place(),
                format!("more values than the {} properties the header declares", vertex.props.len()),
            ));
        }
        chunk.push_values(layout, &mut origin, &values);
    }
    let origin = origin.unwrap_or(DVec3::ZERO);
    Ok((chunk.into_cloud(path, layout), origin))
}

/// Parses a number, accepting `nan`, `inf` and `-inf` in any case.
pub(crate) fn parse_number(t: &str) -> Option<f64> {
    t.parse::<f64>().ok().or_else(|| match t.to_ascii_lowercase().as_str() {
        "nan" | "-nan" | "+nan" => Some(f64::NAN),
        "inf" | "+inf" | "infinity" => Some(f64::INFINITY),
        "-inf" | "-infinity" => Some(f64::NEG_INFINITY),
        _ => None,
    })
}

/// Writes a binary little-endian PLY: `double x y z` in the survey frame
/// (`origin + point`), `float nx ny nz` and `uchar red green blue` when present,
/// then every field (`int`, `float` or `double`). Atomic (temporary file + rename).
pub fn write_ply(path: &Path, origin: DVec3, cloud: &Cloud) -> Result<(), CloudError> {
    let n = cloud.len();
    for f in &cloud.fields {
        if f.values.len() != n {
            return Err(CloudError::parse(path, "writing", format!("field {:?} has {} values for {n} points", f.name, f.values.len())));
        }
    }
    let normals = cloud.normals.as_ref().filter(|v| v.len() == n);
    let colors = cloud.colors.as_ref().filter(|v| v.len() == n);
    crate::fs::write_atomic(path, |w| {
        writeln!(w, "ply\nformat binary_little_endian 1.0\ncomment written by blockscan {}", env!("CARGO_PKG_VERSION"))?;
        writeln!(w, "comment sensor {}", cloud.sensor)?;
        writeln!(w, "element vertex {n}\nproperty double x\nproperty double y\nproperty double z")?;
        if normals.is_some() {
            writeln!(w, "property float nx\nproperty float ny\nproperty float nz")?;
        }
        if colors.is_some() {
            writeln!(w, "property uchar red\nproperty uchar green\nproperty uchar blue")?;
        }
        for f in &cloud.fields {
            let ty = match f.values {
                FieldValues::Int(_) => "int",
                FieldValues::Float(_) => "float",
                FieldValues::Double(_) => "double",
            };
            writeln!(w, "property {ty} {}", f.name)?;
        }
        writeln!(w, "end_header")?;
        let mut row = Vec::with_capacity(64);
        for i in 0..n {
            row.clear();
            let p = origin + cloud.points[i].as_dvec3();
            for c in [p.x, p.y, p.z] {
                row.extend_from_slice(&c.to_le_bytes());
            }
            if let Some(nv) = normals {
                for c in nv[i].to_array() {
                    row.extend_from_slice(&c.to_le_bytes());
                }
            }
            if let Some(cv) = colors {
                row.extend_from_slice(&cv[i]);
            }
            for f in &cloud.fields {
                match &f.values {
                    FieldValues::Int(v) => row.extend_from_slice(&v[i].to_le_bytes()),
                    FieldValues::Float(v) => row.extend_from_slice(&v[i].to_le_bytes()),
                    FieldValues::Double(v) => row.extend_from_slice(&v[i].to_le_bytes()),
                }
            }
            w.write_all(&row)?;
        }
        Ok(())
    })
    .map_err(|e| CloudError::io(path, e))
}
