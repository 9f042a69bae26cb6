//! STL meshes, ascii and binary. STL stores each triangle's corners separately; corners
//! at exactly the same position are welded into one vertex so the mesh is indexed.

use super::{MeshError, TriMesh};
use glam::Vec3;
use std::collections::HashMap;
use std::path::Path;

const HEADER: usize = 84;
const RECORD: usize = 50;

/// Reads an STL mesh file.
pub fn read_stl(path: &Path) -> Result<TriMesh, MeshError> {
    let bytes = std::fs::read(path).map_err(|e| MeshError::io(path, e))?;
    read_stl_bytes(path, &bytes)
}

/// Reads an STL mesh from bytes; `path` names the file in errors. A file is binary when
/// its size matches the triangle count in its header, ascii when it starts with `solid`,
/// and otherwise binary (and then reported as truncated if too short).
pub fn read_stl_bytes(path: &Path, bytes: &[u8]) -> Result<TriMesh, MeshError> {
    let declared = binary_count(bytes);
    let exact_binary =
        declared.is_some_and(|n| HEADER as u64 + RECORD as u64 * n as u64 == bytes.len() as u64);
    let looks_ascii = bytes.trim_ascii_start().starts_with(b"solid");
    let mut welder = Welder::default();
    if !exact_binary && looks_ascii {
        read_ascii(path, bytes, &mut welder)?;
    } else {
        read_binary(path, bytes, &mut welder)?;
    }
    if welder.triangles.is_empty() {
        return Err(MeshError::Empty {
            path: path.to_path_buf(),
        });
    }
    Ok(TriMesh {
        vertices: welder.vertices,
        triangles: welder.triangles,
    })
}

fn binary_count(bytes: &[u8]) -> Option<u32> {
    let b: [u8; 4] = bytes.get(80..84)?.try_into().ok()?;
    Some(u32::from_le_bytes(b))
}

fn read_binary(path: &Path, bytes: &[u8], welder: &mut Welder) -> Result<(), MeshError> {
    let Some(count) = binary_count(bytes) else {
        return Err(MeshError::parse(
            path,
            "header",
            format!(
                "truncated: {} bytes, shorter than the 84-byte binary STL header",
                bytes.len()
            ),
        ));
    };
    let needed = HEADER as u64 + RECORD as u64 * u64::from(count);
    if (bytes.len() as u64) < needed {
        return Err(MeshError::parse(
            path,
            format!("byte {}", bytes.len()),
            format!(
                "truncated: the header announces {count} triangles ({needed} bytes) but the file has {} bytes",
                bytes.len()
            ),
        ));
    }
    for (t, record) in bytes[HEADER..]
        .chunks_exact(RECORD)
        .take(count as usize)
        .enumerate()
    {
        let mut corners = [[0.0_f64; 3]; 3];
        for (k, corner) in corners.iter_mut().enumerate() {
            for (c, slot) in corner.iter_mut().enumerate() {
                let at = 12 + 12 * k + 4 * c;
                let mut b = [0u8; 4];
                b.copy_from_slice(&record[at..at + 4]);
                *slot = f64::from(f32::from_le_bytes(b));
            }
        }
        welder.triangle(path, format!("triangle {t}"), corners)?;
    }
    Ok(())
}

fn read_ascii(path: &Path, bytes: &[u8], welder: &mut Welder) -> Result<(), MeshError> {
    let text = std::str::from_utf8(bytes)
        .map_err(|_| MeshError::parse(path, "ascii STL", "not UTF-8 text"))?;
    let mut corners: Vec<[f64; 3]> = Vec::with_capacity(3);
    for (number, raw) in text.lines().enumerate() {
        let place = || format!("line {}", number + 1);
        let mut words = raw.split_whitespace();
        match words.next() {
            Some("vertex") => {
                let mut p = [0.0_f64; 3];
                for slot in &mut p {
                    let word = words
                        .next()
                        .ok_or_else(|| MeshError::parse(path, place(), "`vertex` needs x y z"))?;
                    *slot = word.parse().map_err(|_| {
                        MeshError::parse(path, place(), format!("bad coordinate {word:?}"))
                    })?;
                }
                corners.push(p);
            }
            Some("endfacet") => {
                let [a, b, c] = corners[..] else {
                    return Err(MeshError::parse(
                        path,
                        place(),
                        format!("a facet needs 3 vertices, this one has {}", corners.len()),
                    ));
                };
                welder.triangle(path, place(), [a, b, c])?;
                corners.clear();
            }
            _ => {}
        }
    }
    if !corners.is_empty() {
        return Err(MeshError::parse(
            path,
            "end of file",
            "truncated: the last facet has no `endfacet`",
        ));
    }
    Ok(())
}

/// Merges corners at bit-identical positions into shared vertices.
#[derive(Default)]
struct Welder {
    index: HashMap<[u32; 3], u32>,
    vertices: Vec<Vec3>,
    triangles: Vec<[u32; 3]>,
}

impl Welder {
    fn triangle(
        &mut self,
        path: &Path,
        place: String,
        corners: [[f64; 3]; 3],
    ) -> Result<(), MeshError> {
        let mut tri = [0u32; 3];
        for (slot, p) in tri.iter_mut().zip(corners) {
            let v = super::finite_vertex(path, place.clone(), p)? + Vec3::ZERO; // -0.0 → 0.0
            let key = [v.x.to_bits(), v.y.to_bits(), v.z.to_bits()];
            let next = self.vertices.len() as u32;
            *slot = *self.index.entry(key).or_insert_with(|| {
                self.vertices.push(v);
                next
            });
        }
        self.triangles.push(tri);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::cube;
    use super::*;

    fn binary(mesh: &TriMesh) -> Vec<u8> {
        let mut out = vec![0u8; 80];
        out.extend_from_slice(&(mesh.triangles.len() as u32).to_le_bytes());
        for t in &mesh.triangles {
            out.extend_from_slice(&[0u8; 12]);
            for &i in t {
                for c in mesh.vertices[i as usize].to_array() {
                    out.extend_from_slice(&c.to_le_bytes());
                }
            }
            out.extend_from_slice(&[0u8; 2]);
        }
        out
    }

    #[test]
    fn binary_is_welded() {
        let m = read_stl_bytes(Path::new("c.stl"), &binary(&cube())).unwrap();
        assert_eq!(m.vertices.len(), 8);
        assert_eq!(m.triangles.len(), 12);
        assert!(m.watertight());
        assert!((m.volume() - 1.0).abs() < 1e-9);
    }

    #[test]
    fn binary_with_solid_in_header_is_binary() {
        let mut b = binary(&cube());
        b[..5].copy_from_slice(b"solid");
        assert_eq!(
            read_stl_bytes(Path::new("c.stl"), &b)
                .unwrap()
                .triangles
                .len(),
            12
        );
    }

    #[test]
    fn ascii() {
        let c = cube();
        let mut text = String::from("solid cube\n");
        for t in &c.triangles {
            text.push_str("  facet normal 0 0 0\n    outer loop\n");
            for &i in t {
                let v = c.vertices[i as usize];
                text.push_str(&format!("      vertex {} {} {}\n", v.x, v.y, v.z));
            }
            text.push_str("    endloop\n  endfacet\n");
        }
        text.push_str("endsolid cube\n");
        let m = read_stl_bytes(Path::new("c.stl"), text.as_bytes()).unwrap();
        assert!(m.watertight());
        let bad = text.replacen("vertex 0 0 0", "vertex 0 x 0", 1);
        let e = read_stl_bytes(Path::new("c.stl"), bad.as_bytes())
            .unwrap_err()
            .to_string();
        assert!(e.contains("line "), "{e}");
    }

    #[test]
    fn truncated_binary() {
        let b = binary(&cube());
        let e = read_stl_bytes(Path::new("t.stl"), &b[..b.len() - 30])
            .unwrap_err()
            .to_string();
        assert!(e.contains("t.stl") && e.contains("truncated"), "{e}");
        let e = read_stl_bytes(Path::new("t.stl"), &b[..40])
            .unwrap_err()
            .to_string();
        assert!(e.contains("truncated"), "{e}");
    }
}
