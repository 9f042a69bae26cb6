//! PLY meshes: reads ascii and binary files through `ply-rs` (a `vertex` element with
//! `x y z` of any scalar type, a `face` element with a `vertex_indices` or `vertex_index`
//! list; polygons are fan-triangulated); writes binary little-endian.

use super::{MeshError, TriMesh};
use glam::Vec3;
use ply_rs::ply::{DefaultElement, Property};
use std::io::Write;
use std::path::Path;

/// Reads a PLY mesh file.
pub fn read_ply(path: &Path) -> Result<TriMesh, MeshError> {
    let bytes = std::fs::read(path).map_err(|e| MeshError::io(path, e))?;
    read_ply_bytes(path, &bytes)
}

/// Reads a PLY mesh from bytes; `path` names the file in errors.
pub fn read_ply_bytes(path: &Path, bytes: &[u8]) -> Result<TriMesh, MeshError> {
    let parser = ply_rs::parser::Parser::<DefaultElement>::new();
    let ply = parser
        .read_ply(&mut std::io::Cursor::new(bytes))
        .map_err(|e| ply_rs_error(path, &e.to_string()))?;
    let vertex_rows = ply
        .payload
        .get("vertex")
        .ok_or_else(|| MeshError::parse(path, "header", "no `vertex` element"))?;
    let mut vertices = Vec::with_capacity(vertex_rows.len());
    for (i, row) in vertex_rows.iter().enumerate() {
        let mut p = [0.0_f64; 3];
        for (slot, key) in p.iter_mut().zip(["x", "y", "z"]) {
            *slot = row.get(key).and_then(scalar).ok_or_else(|| {
                MeshError::parse(
                    path,
                    format!("vertex {i}"),
                    format!("missing or non-scalar property `{key}`"),
                )
            })?;
        }
        vertices.push(super::finite_vertex(path, format!("vertex {i}"), p)?);
    }
    let face_rows = ply
        .payload
        .get("face")
        .ok_or_else(|| MeshError::parse(path, "header", "no `face` element"))?;
    let mut triangles = Vec::with_capacity(face_rows.len());
    for (i, row) in face_rows.iter().enumerate() {
        let place = || format!("face {i}");
        let list = row
            .get("vertex_indices")
            .or_else(|| row.get("vertex_index"))
            .ok_or_else(|| {
                MeshError::parse(path, place(), "no `vertex_indices` or `vertex_index` list")
            })?;
        let indices = index_list(list).ok_or_else(|| {
            MeshError::parse(path, place(), "vertex index list is not a list of integers")
        })?;
        let mut polygon = Vec::with_capacity(indices.len());
        for v in indices {
            if v < 0 || v >= vertices.len() as i64 {
                return Err(MeshError::parse(
                    path,
                    place(),
                    format!(
                        "vertex index {v} out of range (the file has {} vertices)",
                        vertices.len()
                    ),
                ));
            }
            polygon.push(v as u32);
        }
        super::fan(path, place(), &polygon, &mut triangles)?;
    }
    if triangles.is_empty() {
        return Err(MeshError::Empty {
            path: path.to_path_buf(),
        });
    }
    Ok(TriMesh {
        vertices,
        triangles,
    })
}

/// ply-rs's multi-line messages ("Line 11: Couln't read element line.\n\tString: '1 x 0'...")
/// condensed to the line number and the offending text.
fn ply_rs_error(path: &Path, message: &str) -> MeshError {
    let first = message.lines().next().unwrap_or("").trim();
    let (place, rest) = match first.strip_prefix("Line ").and_then(|r| r.split_once(':')) {
        Some((n, rest)) => (format!("line {}", n.trim()), rest.trim()),
        None => ("PLY data".to_string(), first),
    };
    let text = message
        .split_once("String: '")
        .and_then(|(_, t)| t.split_once('\''))
        .map(|(t, _)| t.trim().to_string());
    match text {
        Some(t) => MeshError::parse(path, place, format!("cannot parse {t:?}")),
        None => MeshError::parse(path, place, rest.to_string()),
    }
}

fn scalar(p: &Property) -> Option<f64> {
    Some(match *p {
        Property::Char(v) => f64::from(v),
        Property::UChar(v) => f64::from(v),
        Property::Short(v) => f64::from(v),
        Property::UShort(v) => f64::from(v),
        Property::Int(v) => f64::from(v),
        Property::UInt(v) => f64::from(v),
        Property::Float(v) => f64::from(v),
        Property::Double(v) => v,
        _ => return None,
    })
}

fn index_list(p: &Property) -> Option<Vec<i64>> {
    Some(match p {
        Property::ListChar(v) => v.iter().map(|&x| i64::from(x)).collect(),
        Property::ListUChar(v) => v.iter().map(|&x| i64::from(x)).collect(),
        Property::ListShort(v) => v.iter().map(|&x| i64::from(x)).collect(),
        Property::ListUShort(v) => v.iter().map(|&x| i64::from(x)).collect(),
        Property::ListInt(v) => v.iter().map(|&x| i64::from(x)).collect(),
        Property::ListUInt(v) => v.iter().map(|&x| i64::from(x)).collect(),
        _ => return None,
    })
}

/// Writes `mesh` as a binary little-endian PLY (float x y z; uchar/uint `vertex_indices`),
/// atomically.
pub fn write_ply(path: &Path, mesh: &TriMesh) -> Result<(), MeshError> {
    crate::fs::write_atomic(path, |w| {
        write!(
            w,
            "ply\nformat binary_little_endian 1.0\ncomment blockscan block mesh, metres\n\
             element vertex {}\nproperty float x\nproperty float y\nproperty float z\n\
             element face {}\nproperty list uchar uint vertex_indices\nend_header\n",
            mesh.vertices.len(),
            mesh.triangles.len()
        )?;
        for v in &mesh.vertices {
            let Vec3 { x, y, z } = *v;
            for c in [x, y, z] {
                w.write_all(&c.to_le_bytes())?;
            }
        }
        for t in &mesh.triangles {
            w.write_all(&[3u8])?;
            for i in t {
                w.write_all(&i.to_le_bytes())?;
            }
        }
        Ok(())
    })
    .map_err(|e| MeshError::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::super::tests::cube;
    use super::*;

    #[test]
    fn binary_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("cube.ply");
        write_ply(&path, &cube()).unwrap();
        assert_eq!(read_ply(&path).unwrap(), cube());
    }

    #[test]
    fn ascii_with_quads_and_vertex_index() {
        let text = "ply\nformat ascii 1.0\nelement vertex 4\nproperty double x\nproperty double y\n\
                    property double z\nproperty uchar red\nelement face 1\nproperty list uchar int vertex_index\n\
                    end_header\n0 0 0 1\n1 0 0 1\n1 1 0 1\n0 1 0 1\n4 0 1 2 3\n";
        let m = read_ply_bytes(Path::new("q.ply"), text.as_bytes()).unwrap();
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3]]);
    }

    #[test]
    fn bad_index_names_the_face() {
        let text = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n\
                    property float z\nelement face 1\nproperty list uchar int vertex_indices\n\
                    end_header\n0 0 0\n1 0 0\n1 1 0\n3 0 1 7\n";
        let e = read_ply_bytes(Path::new("bad.ply"), text.as_bytes())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("bad.ply") && e.contains("face 0") && e.contains("7"),
            "{e}"
        );
    }

    #[test]
    fn ascii_error_has_the_line() {
        let text = "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n\
                    property float z\nend_header\n0 0 0\n1 oops 0\n";
        let e = read_ply_bytes(Path::new("l.ply"), text.as_bytes())
            .unwrap_err()
            .to_string();
        assert_eq!(e, "l.ply: line 9: cannot parse \"1 oops 0\"");
    }

    #[test]
    fn garbage_is_an_error() {
        let e = read_ply_bytes(Path::new("g.ply"), b"not a ply")
            .unwrap_err()
            .to_string();
        assert!(e.contains("g.ply"), "{e}");
    }
}
