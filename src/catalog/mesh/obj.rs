//! Wavefront OBJ meshes: `v` and `f` statements (`f a`, `a/b`, `a/b/c`, `a//c`, negative
//! indices relative to the vertices so far); polygons are fan-triangulated; every other
//! statement (normals, texture coordinates, groups, materials) is ignored.

use super::{MeshError, TriMesh};
use std::io::Write;
use std::path::Path;

/// Reads an OBJ mesh file.
pub fn read_obj(path: &Path) -> Result<TriMesh, MeshError> {
    let bytes = std::fs::read(path).map_err(|e| MeshError::io(path, e))?;
    read_obj_bytes(path, &bytes)
}

/// Reads an OBJ mesh from bytes; `path` names the file in errors (with line numbers).
pub fn read_obj_bytes(path: &Path, bytes: &[u8]) -> Result<TriMesh, MeshError> {
    let text = std::str::from_utf8(bytes).map_err(|e| {
        let line = bytes[..e.valid_up_to()]
            .iter()
            .filter(|&&b| b == b'\n')
            .count()
            + 1;
        MeshError::parse(path, format!("line {line}"), "not UTF-8 text")
    })?;
    let mut vertices = Vec::new();
    // (line number, absolute 0-based indices) of each face; checked once all vertices are known.
    let mut faces: Vec<(usize, Vec<i64>)> = Vec::new();
    for (number, raw) in text.lines().enumerate() {
        let line_no = number + 1;
        let place = || format!("line {line_no}");
        let line = raw.split('#').next().unwrap_or("").trim();
        let mut words = line.split_whitespace();
        match words.next() {
            Some("v") => {
                let mut p = [0.0_f64; 3];
                for slot in &mut p {
                    let word = words
                        .next()
                        .ok_or_else(|| MeshError::parse(path, place(), "`v` needs x y z"))?;
                    *slot = word.parse().map_err(|_| {
                        MeshError::parse(path, place(), format!("bad coordinate {word:?}"))
                    })?;
                }
                vertices.push(super::finite_vertex(path, place(), p)?);
            }
            Some("f") => {
                let mut polygon = Vec::new();
                for word in words {
                    let first = word.split('/').next().unwrap_or("");
                    let i: i64 = first.parse().map_err(|_| {
                        MeshError::parse(path, place(), format!("bad vertex reference {word:?}"))
                    })?;
                    let absolute = match i {
                        0 => {
                            return Err(MeshError::parse(
                                path,
                                place(),
                                "vertex index 0 (OBJ counts from 1)",
                            ));
                        }
                        i if i < 0 => vertices.len() as i64 + i,
                        i => i - 1,
                    };
                    polygon.push(absolute);
                }
                faces.push((line_no, polygon));
            }
            _ => {}
        }
    }
    let mut triangles = Vec::with_capacity(faces.len());
    for (line_no, polygon) in faces {
        let mut checked = Vec::with_capacity(polygon.len());
        for i in polygon {
            if i < 0 || i >= vertices.len() as i64 {
                return Err(MeshError::parse(
                    path,
                    format!("line {line_no}"),
                    format!(
                        "face refers to vertex {} but the file has {} vertices",
                        i + 1,
                        vertices.len()
                    ),
                ));
            }
            checked.push(i as u32);
        }
        super::fan(path, format!("line {line_no}"), &checked, &mut triangles)?;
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

/// Writes `mesh` as OBJ text (`v` and 1-based `f` lines), atomically.
pub fn write_obj(path: &Path, mesh: &TriMesh) -> Result<(), MeshError> {
    crate::fs::write_atomic(path, |w| {
        writeln!(w, "# blockscan block mesh, metres")?;
        for v in &mesh.vertices {
            writeln!(w, "v {:?} {:?} {:?}", v.x, v.y, v.z)?;
        }
        for t in &mesh.triangles {
            writeln!(w, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1)?;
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
    fn round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("cube.obj");
        write_obj(&path, &cube()).unwrap();
        assert_eq!(read_obj(&path).unwrap(), cube());
    }

    #[test]
    fn slashes_negative_indices_and_polygons() {
        let text = "# quad\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvn 0 0 1\nvt 0 0\ng quad\n\
                    f -4/1/1 -3/1/1 -2//1 4/1\n";
        let m = read_obj_bytes(Path::new("q.obj"), text.as_bytes()).unwrap();
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3]]);
    }

    #[test]
    fn garbled_line_has_its_number() {
        let text = "v 0 0 0\nv 1 0 0\nv 1 zz 0\nf 1 2 3\n";
        let e = read_obj_bytes(Path::new("g.obj"), text.as_bytes())
            .unwrap_err()
            .to_string();
        assert!(e.contains("g.obj") && e.contains("line 3"), "{e}");
        let text = "v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 9\n";
        let e = read_obj_bytes(Path::new("g.obj"), text.as_bytes())
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 4") && e.contains("vertex 9"), "{e}");
    }
}
