//! The shipped block catalog, and catalog errors on bad inputs.

use blockscan::catalog::generate::{self, CONCRETE_DENSITY_T_M3};
use blockscan::catalog::mesh::{self, TriMesh};
use blockscan::catalog::parametric::{dolos, tetrapod};
use blockscan::catalog::symmetry_check::{default_tolerance, find_symmetry, verify};
use blockscan::catalog::{Catalog, CatalogError};
use blockscan::geom::SymmetryGroup;
use std::path::{Path, PathBuf};

fn shipped() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/blocks/catalog.toml")
}

#[test]
fn shipped_catalog_loads_and_is_sound() {
    let catalog = Catalog::load(&shipped()).unwrap();
    assert!(catalog.blocks.len() >= 7);
    for b in &catalog.blocks {
        assert_eq!(b.mesh.check_watertight(), Ok(()), "{}", b.name);
        assert!(b.volume > 0.0, "{}", b.name);
        assert_eq!(b.samples.len(), blockscan::catalog::SAMPLE_COUNT);
        assert!(b.symmetry_declared, "{}", b.name);
        assert!(
            b.mesh.centroid().length() < 1e-3 * b.height,
            "{}: centroid off the origin",
            b.name
        );
        let mass = b.mass_t.unwrap();
        let from_volume = b.volume * CONCRETE_DENSITY_T_M3;
        assert!(
            (from_volume / mass - 1.0).abs() < 0.01,
            "{}: {mass} t vs {from_volume} t from the volume",
            b.name
        );
        verify(&b.symmetry, &b.mesh, default_tolerance(&b.mesh)).unwrap();
        match b.family.as_str() {
            "tetrapod" => {
                let ratio = b.volume / b.height.powi(3);
                assert!(
                    (ratio / 0.28 - 1.0).abs() < 0.10,
                    "{}: volume {ratio} H³",
                    b.name
                );
                assert_eq!(b.symmetry.order(), 12);
            }
            "dolos" => assert_eq!(b.symmetry.order(), 4),
            other => panic!("unexpected family {other}"),
        }
    }
    // Two types of one family about 20-30 % apart in size.
    let h4 = catalog.get("TP4").unwrap().height;
    let h8 = catalog.get("TP8").unwrap().height;
    assert!((1.2..1.3).contains(&(h8 / h4)), "{}", h8 / h4);
}

#[test]
fn numerically_found_groups() {
    let catalog = Catalog::load(&shipped()).unwrap();
    for b in &catalog.blocks {
        let g = find_symmetry(&b.mesh, default_tolerance(&b.mesh));
        let expected = if b.family == "tetrapod" {
            ("tetrahedral", 12)
        } else {
            ("d2", 4)
        };
        assert_eq!((g.name.as_str(), g.order()), expected, "{}", b.name);
    }
}

#[test]
fn shipped_catalog_is_what_generate_writes() {
    let dir = tempfile::tempdir().unwrap();
    let fresh = generate::write_standard_catalog(dir.path()).unwrap();
    if std::env::var_os("BLOCKSCAN_BLESS").is_some() {
        generate::write_standard_catalog(shipped().parent().unwrap()).unwrap();
    }
    let text = |p: &Path| std::fs::read_to_string(p).unwrap();
    assert_eq!(
        text(&fresh),
        text(&shipped()),
        "catalog.toml differs: run `blockscan blocks generate`"
    );
    for b in generate::standard_blocks() {
        let a = mesh::read_ply(&dir.path().join(&b.mesh_file)).unwrap();
        let s = mesh::read_ply(&shipped().parent().unwrap().join(&b.mesh_file)).unwrap();
        assert_eq!(a.triangles, s.triangles, "{}", b.name);
        let worst = a
            .vertices
            .iter()
            .zip(&s.vertices)
            .map(|(x, y)| x.distance(*y))
            .fold(0.0_f32, f32::max);
        assert!(worst < 1e-5, "{}: vertices differ by {worst} m", b.name);
    }
}

/// A folder with one mesh file and a catalog naming it.
struct Fixture {
    dir: tempfile::TempDir,
}

impl Fixture {
    fn new() -> Fixture {
        Fixture {
            dir: tempfile::tempdir().unwrap(),
        }
    }

    fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }

    fn catalog(&self, blocks: &str) -> PathBuf {
        let p = self.path("catalog.toml");
        std::fs::write(&p, blocks).unwrap();
        p
    }

    fn load(&self, blocks: &str) -> Result<Catalog, CatalogError> {
        Catalog::load(&self.catalog(blocks))
    }
}

fn entry(name: &str, mesh: &str, extra: &str) -> String {
    format!("[[block]]\nname = \"{name}\"\nmesh = \"{mesh}\"\nfamily = \"test\"\n{extra}\n")
}

#[test]
fn loads_all_formats_and_millimetres() {
    let f = Fixture::new();
    let m = tetrapod(1.5);
    mesh::write_ply(&f.path("a.ply"), &m).unwrap();
    mesh::write_obj(&f.path("b.obj"), &m.clone().scaled(1000.0)).unwrap();
    std::fs::write(f.path("c.stl"), binary_stl(&m)).unwrap();
    let text = [
        entry("A", "a.ply", "symmetry = \"tetrahedral\""),
        entry("B", "b.obj", "units = \"mm\""),
        entry("C", f.path("c.stl").to_str().unwrap(), "mass_t = 3.2"),
    ]
    .concat();
    let c = f.load(&text).unwrap();
    for b in &c.blocks {
        assert!(
            (b.volume - m.volume()).abs() < 1e-3 * m.volume(),
            "{}",
            b.name
        );
        assert!((b.height - 1.5).abs() < 1e-4, "{}", b.name);
        assert_eq!(b.symmetry.order(), 12, "{}", b.name);
    }
    assert!(!c.get("B").unwrap().symmetry_declared);
    assert_ne!(c.get("A").unwrap().mesh_hash, c.get("B").unwrap().mesh_hash);
}

#[test]
fn declared_group_about_other_axes_is_found() {
    let f = Fixture::new();
    let turn = glam::DMat3::from_axis_angle(glam::DVec3::new(0.3, 0.5, 0.8).normalize(), 0.9);
    let mut m = tetrapod(1.0);
    for v in &mut m.vertices {
        *v = (turn * v.as_dvec3()).as_vec3();
    }
    mesh::write_ply(&f.path("t.ply"), &m).unwrap();
    let c = f
        .load(&entry("T", "t.ply", "symmetry = \"tetrahedral\""))
        .unwrap();
    let g = &c.blocks[0].symmetry;
    assert_eq!(g.order(), 12);
    assert!(g.contains(turn * SymmetryGroup::tetrahedral().rotations[5] * turn.transpose()));
}

#[test]
fn missing_mesh_names_the_path() {
    let f = Fixture::new();
    let e = f.load(&entry("TP9", "meshes/nowhere.ply", "")).unwrap_err();
    assert!(matches!(e, CatalogError::MissingMesh { .. }), "{e:?}");
    let msg = e.to_string();
    assert!(
        msg.contains("meshes/nowhere.ply") && msg.contains("TP9") && msg.contains("catalog.toml"),
        "{msg}"
    );
}

#[test]
fn non_watertight_mesh_names_the_file() {
    let f = Fixture::new();
    let mut m = tetrapod(1.0);
    m.triangles.remove(17);
    mesh::write_ply(&f.path("holey.ply"), &m).unwrap();
    let e = f.load(&entry("H", "holey.ply", "")).unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, CatalogError::NotWatertight { .. }), "{e:?}");
    assert!(
        msg.contains("holey.ply") && msg.contains("3 boundary edges"),
        "{msg}"
    );
}

#[test]
fn inward_mesh_is_turned_outward() {
    let f = Fixture::new();
    let m = dolos(1.0);
    let mut inward = m.clone();
    for t in &mut inward.triangles {
        t.swap(1, 2);
    }
    mesh::write_ply(&f.path("inside_out.ply"), &inward).unwrap();
    let c = f.load(&entry("I", "inside_out.ply", "")).unwrap();
    let b = &c.blocks[0];
    assert!(b.repair.reversed, "{}", b.repair);
    assert!((b.volume - m.volume()).abs() < 1e-9 * m.volume().max(1.0));
}

/// Meshes as real tools write them (tests/fixtures/meshes, from
/// scripts/make_mesh_fixtures.py): each loads, with what was repaired, and keeps its shape.
#[test]
fn meshes_from_real_tools_are_repaired() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/meshes/catalog.toml");
    let c = Catalog::load(&path).unwrap_or_else(|e| panic!("{e}"));
    let union_volume = 0.347_488;
    let get = |n: &str| c.get(n).unwrap_or_else(|| panic!("{n}"));
    // The boolean union: a soup of per-face corners with float noise and 24 T-junctions
    // closed by zero-area slivers.
    let u = get("UNION");
    assert!(u.repair.merged_vertices > 0 && u.repair.flipped_slivers == 24 && u.repair.remaining_slivers == 0, "{}", u.repair);
    assert!((u.volume / union_volume - 1.0).abs() < 1e-4, "{}", u.volume);
    assert_eq!(u.mesh.vertices.len(), 122 + 24);
    // STL with per-face vertices that differ by float noise.
    let s = get("SOUP");
    assert!(s.repair.merged_vertices > 0, "{}", s.repair);
    assert_eq!(s.mesh.vertices.len(), 122);
    assert!((s.volume / union_volume - 1.0).abs() < 1e-4, "{}", s.volume);
    // OBJ of quads with normals: nothing to repair.
    let q = get("QUADS");
    assert!(q.repair.is_empty(), "{}", q.repair);
    assert!((q.volume - 0.576).abs() < 1e-6, "{}", q.volume);
    // Millimetres.
    let m = get("MM");
    assert!((m.volume / union_volume - 1.0).abs() < 1e-4, "{}", m.volume);
    let table = blockscan::catalog::summary::summary_table(&c);
    assert!(table.contains("UNION: mesh repaired on loading") && table.contains("24 zero-area slivers flipped away"), "{table}");
}

#[test]
fn garbled_obj_line_has_its_number() {
    let f = Fixture::new();
    mesh::write_obj(&f.path("g.obj"), &tetrapod(1.0)).unwrap();
    let text = std::fs::read_to_string(f.path("g.obj")).unwrap();
    let mut lines: Vec<&str> = text.lines().collect();
    lines[41] = "v 0.1 oops 0.3";
    std::fs::write(f.path("g.obj"), lines.join("\n")).unwrap();
    let e = f.load(&entry("G", "g.obj", "")).unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, CatalogError::Mesh { .. }), "{e:?}");
    assert!(msg.contains("g.obj") && msg.contains("line 42"), "{msg}");
}

#[test]
fn truncated_binary_stl() {
    let f = Fixture::new();
    let bytes = binary_stl(&dolos(1.0));
    std::fs::write(f.path("cut.stl"), &bytes[..bytes.len() / 2]).unwrap();
    let e = f.load(&entry("S", "cut.stl", "")).unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("cut.stl") && msg.contains("truncated"),
        "{msg}"
    );
}

#[test]
fn wrong_declared_symmetry() {
    let f = Fixture::new();
    mesh::write_ply(&f.path("d.ply"), &dolos(2.0)).unwrap();
    let e = f
        .load(&entry("DL", "d.ply", "symmetry = \"tetrahedral\""))
        .unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, CatalogError::SymmetryMismatch { .. }), "{e:?}");
    assert!(
        msg.contains("\"DL\"") && msg.contains("tetrahedral") && msg.contains("d2 (order 4)"),
        "{msg}"
    );
    let e = f
        .load(&entry("DL", "d.ply", "symmetry = \"c4\""))
        .unwrap_err();
    assert!(matches!(e, CatalogError::SymmetryMismatch { .. }), "{e:?}");
}

#[test]
fn entry_errors() {
    let f = Fixture::new();
    mesh::write_ply(&f.path("d.ply"), &dolos(1.0)).unwrap();
    let dup = [entry("A", "d.ply", ""), entry("A", "d.ply", "")].concat();
    assert!(matches!(
        f.load(&dup),
        Err(CatalogError::DuplicateName { .. })
    ));
    let e = f.load(&entry("A", "d.ply", "units = \"ft\"")).unwrap_err();
    assert!(
        matches!(e, CatalogError::UnknownUnits { .. }) && e.to_string().contains("ft"),
        "{e}"
    );
    let e = f
        .load(&entry("A", "d.ply", "symmetry = \"d0\""))
        .unwrap_err();
    assert!(matches!(e, CatalogError::UnknownSymmetry { .. }), "{e}");
    let e = f.load(&entry("A", "d.ply", "mass_t = -1.0")).unwrap_err();
    assert!(matches!(e, CatalogError::InvalidEntry { .. }), "{e}");
    assert!(matches!(f.load(""), Err(CatalogError::Empty { .. })));
    assert!(matches!(
        f.load("[[block]]\nname = 3\n"),
        Err(CatalogError::Parse { .. })
    ));
    assert!(matches!(
        Catalog::load(&f.path("absent.toml")),
        Err(CatalogError::Read { .. })
    ));
}

fn binary_stl(m: &TriMesh) -> Vec<u8> {
    let mut out = vec![0u8; 80];
    out.extend_from_slice(&(m.triangles.len() as u32).to_le_bytes());
    for t in &m.triangles {
        out.extend_from_slice(&[0u8; 12]);
        for &i in t {
            for c in m.vertices[i as usize].to_array() {
                out.extend_from_slice(&c.to_le_bytes());
            }
        }
        out.extend_from_slice(&[0u8; 2]);
    }
    out
}

#[test]
fn a_tetrapods_bounding_radius_exceeds_half_its_diameter() {
    // Four legs along tetrahedral directions: two tips are closer to each other than twice
    // their distance from the centre (sqrt(8/3) ≈ 1.63 tip radii for points; the rounded
    // tips of the shipped mesh give about 1.85).
    let catalog = Catalog::load(&shipped()).unwrap();
    let t = catalog.blocks.iter().find(|b| b.family == "tetrapod").expect("a tetrapod in the shipped catalog");
    let ratio = t.mesh.radius() / (0.5 * t.diameter);
    assert!(ratio > 1.05 && ratio < 1.25, "{}: radius {:.3} m, diameter {:.3} m", t.name, t.mesh.radius(), t.diameter);
}
