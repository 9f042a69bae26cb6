//! Reading clouds written by other tools, round trips at survey-size coordinates,
//! and clear errors on bad input.

use blockscan::cloud::{read_cloud, read_ply_bytes, read_xyz_bytes, write_las, write_ply, Cloud, CloudError, Field, FieldValues, Input, Scene, Sensor};
use glam::{DVec3, Vec3};
use std::path::{Path, PathBuf};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures").join(name)
}

/// Every fixture made by open3d, plyfile, laspy and numpy (scripts/make_fixtures.py)
/// reads with the right count and bounds.
#[test]
fn fixtures_from_other_tools_match_their_expected_counts_and_bounds() {
    let text = std::fs::read_to_string(fixture("expected.json")).unwrap();
    let expected: serde_json::Value = serde_json::from_str(&text).unwrap();
    let files = expected["files"].as_array().unwrap();
    assert!(files.len() >= 10);
    for f in files {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(f["path"].as_str().unwrap());
        let (cloud, _) = read_cloud(&path, None).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(cloud.len() as u64, f["points"].as_u64().unwrap(), "{}", path.display());
        assert_eq!(cloud.format.name(), f["format"].as_str().unwrap(), "{}", path.display());
        for k in 0..3 {
            let (lo, hi) = (f["min"][k].as_f64().unwrap(), f["max"][k].as_f64().unwrap());
            assert!((cloud.bounds.min[k] - lo).abs() < 5e-4, "{} min[{k}] {} vs {lo}", path.display(), cloud.bounds.min[k]);
            assert!((cloud.bounds.max[k] - hi).abs() < 5e-4, "{} max[{k}] {} vs {hi}", path.display(), cloud.bounds.max[k]);
        }
    }
}

#[test]
fn ply_properties_in_any_order_keep_colours_and_scalars() {
    let (cloud, _) = read_cloud(&fixture("plyfile_float_le.ply"), None).unwrap();
    assert!(cloud.colors.is_some());
    let intensity = cloud.field("intensity").expect("intensity kept");
    assert!(matches!(intensity.values, FieldValues::Float(_)));
    assert_eq!(intensity.values.len(), cloud.len());
    let (o3d, _) = read_cloud(&fixture("o3d_binary.ply"), None).unwrap();
    assert!(o3d.normals.is_some() && o3d.colors.is_some());
    let n = o3d.normals.as_ref().unwrap()[0];
    assert!((n.length() - 1.0).abs() < 1e-3);
}

#[test]
fn las_fields_and_text_headers_are_kept() {
    let (las, _) = read_cloud(&fixture("laspy_v12.las"), None).unwrap();
    assert!(las.colors.is_some());
    assert!(las.field("intensity").is_some() && las.field("classification").is_some());
    let (csv, _) = read_cloud(&fixture("numpy_comma.csv"), None).unwrap();
    assert!(csv.field("intensity").is_some());
    let (txt, _) = read_cloud(&fixture("numpy_semicolon.txt"), None).unwrap();
    assert!(txt.field("intensity").is_some());
    let (xyz, _) = read_cloud(&fixture("numpy_space.xyz"), None).unwrap();
    assert!(xyz.fields.is_empty());
}

/// A cloud at survey-size coordinates (up to 1e7 m) on a millimetre grid.
fn survey_cloud(origin: DVec3) -> (Cloud, Vec<DVec3>) {
    let mut truth = Vec::new();
    let mut cloud = Cloud::new(Sensor::Mbes);
    let mut instance = Vec::new();
    for i in 0..500 {
        let p = DVec3::new(
            origin.x + 0.001 * (i as f64 * 7919.0 % 250_000.0),
            origin.y + 0.001 * (i as f64 * 104_729.0 % 180_000.0),
            origin.z - 0.001 * (i as f64 * 1237.0 % 20_000.0),
        );
        truth.push(p);
        cloud.points.push((p - origin).as_vec3());
        instance.push(i % 17 - 1);
    }
    cloud.fields.push(Field { name: "instance".into(), values: FieldValues::Int(instance) });
    cloud.recompute_bounds(origin);
    (cloud, truth)
}

fn assert_survives(path: &Path, truth: &[DVec3]) {
    let (back, origin) = read_cloud(path, None).unwrap();
    assert_eq!(back.len(), truth.len());
    for (p, t) in back.points.iter().zip(truth) {
        let q = origin + p.as_dvec3();
        assert!((q - *t).abs().max_element() < 1e-3, "{}: {q} vs {t}", path.display());
    }
    let inst = back.field("instance").expect("instance field survives");
    assert_eq!(inst.values.get_f64(3), Some(2.0));
    assert!(matches!(inst.values, FieldValues::Int(_)));
}

#[test]
fn survey_coordinates_survive_ply_las_and_laz_round_trips_to_a_millimetre() {
    let dir = tempfile::tempdir().unwrap();
    for origin in [DVec3::new(531_250.0, 3_912_480.0, 0.0), DVec3::new(9_876_543.0, 9_999_000.0, -30.0)] {
        let (cloud, truth) = survey_cloud(origin);
        for ext in ["ply", "las", "laz"] {
            let path = dir.path().join(format!("survey.{ext}"));
            if ext == "ply" { write_ply(&path, origin, &cloud) } else { write_las(&path, origin, &cloud) }.unwrap();
            assert_survives(&path, &truth);
        }
    }
}

#[test]
fn several_files_share_one_origin_and_sensors_are_tagged_or_guessed() {
    let inputs = vec![
        Input { path: fixture("laspy_v12.las"), sensor: None },
        Input { path: fixture("laspy_v14.laz"), sensor: Some(Sensor::Mbes) },
    ];
    let (scene, sources) = Scene::read(&inputs).unwrap();
    assert_eq!(scene.clouds.len(), 2);
    assert_eq!(scene.clouds[1].sensor, Sensor::Mbes);
    assert_eq!(scene.clouds[0].sensor, Sensor::Other);
    assert_eq!(sources[1], blockscan::cloud::SensorSource::Given);
    // Points of both files are relative to the same origin: their survey coordinates are exact.
    for c in &scene.clouds {
        let b = c.bounds;
        let lo = c.points.iter().fold(Vec3::splat(f32::MAX), |m, p| m.min(*p)).as_dvec3() + scene.origin;
        assert!((lo - b.min).abs().max_element() < 1e-3);
    }
    assert_eq!(Sensor::guess_from_path(Path::new("site3_UAV_2024.las")), Some(Sensor::Uav));
    assert_eq!(Sensor::guess_from_path(Path::new("harbour-mbes.xyz")), Some(Sensor::Mbes));
}

// ---- bad input: each gets an error naming the file and the place, never a panic ----

fn message(r: Result<(Cloud, DVec3), CloudError>) -> String {
    match r {
        Ok((c, _)) => panic!("expected an error, read {} points", c.len()),
        Err(e) => e.to_string(),
    }
}

#[test]
fn truncated_binary_ply_names_file_and_byte_offset() {
    let bytes = std::fs::read(fixture("o3d_binary.ply")).unwrap();
    let cut = &bytes[..bytes.len() - 1000];
    let m = message(read_ply_bytes(Path::new("cut.ply"), cut, None));
    assert!(m.contains("cut.ply") && m.contains("truncated") && m.contains("byte"), "{m}");
}

#[test]
fn ascii_ply_with_fewer_rows_than_declared_names_the_line() {
    let text = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n4 5 6\n";
    let m = message(read_ply_bytes(Path::new("short.ply"), text.as_bytes(), None));
    assert!(m.contains("short.ply") && m.contains("line 10") && m.contains("2 of 3"), "{m}");
    let bad = text.replace("4 5 6", "4 five 6");
    let m = message(read_ply_bytes(Path::new("word.ply"), bad.as_bytes(), None));
    assert!(m.contains("line 9") && m.contains("\"five\""), "{m}");
}

#[test]
fn ply_without_xyz_or_with_a_bad_header_is_rejected() {
    let text = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float a\nend_header\n1\n";
    let m = message(read_ply_bytes(Path::new("noxyz.ply"), text.as_bytes(), None));
    assert!(m.contains("\"x\""), "{m}");
    let text = "ply\nformat ascii 1.0\nelement vertex 1\nproperty quaternion x\nend_header\n1\n";
    let m = message(read_ply_bytes(Path::new("type.ply"), text.as_bytes(), None));
    assert!(m.contains("line 4"), "{m}");
    let m = message(read_ply_bytes(Path::new("noend.ply"), b"ply\nformat ascii 1.0\nelement vertex 1\n", None));
    assert!(m.contains("end_header"), "{m}");
}

#[test]
fn non_numeric_xyz_field_names_line_and_column() {
    let text = "x,y,z\n1,2,3\n4,oops,6\n";
    let m = message(read_xyz_bytes(Path::new("bad.csv"), text.as_bytes(), None));
    assert!(m.contains("bad.csv") && m.contains("line 3, column 2") && m.contains("oops"), "{m}");
    let m = message(read_xyz_bytes(Path::new("cols.xyz"), b"1 2 3\n4 5\n", None));
    assert!(m.contains("line 2") && m.contains("expected 3"), "{m}");
    let m = message(read_xyz_bytes(Path::new("bin.xyz"), &[0xff, 0xfe, 0x00, 0x41], None));
    assert!(m.contains("not UTF-8"), "{m}");
}

#[test]
fn non_finite_coordinates_are_skipped_and_counted() {
    let (c, _) = read_xyz_bytes(Path::new("nan.xyz"), b"1 2 3\nnan 2 3\n4 inf 6\n7 8 9\n", None).unwrap();
    assert_eq!((c.len(), c.skipped_non_finite), (2, 2));
    let text = "ply\nformat ascii 1.0\nelement vertex 3\nproperty double x\nproperty double y\nproperty double z\nproperty int instance\nend_header\n1 2 3 7\nNaN 0 0 8\n4 5 6 9\n";
    let (c, _) = read_ply_bytes(Path::new("nan.ply"), text.as_bytes(), None).unwrap();
    assert_eq!((c.len(), c.skipped_non_finite), (2, 1));
    // Fields stay aligned with the points that were kept.
    assert_eq!(c.field("instance").unwrap().values, FieldValues::Int(vec![7, 9]));
    // The same in a binary PLY (the parallel column decoder), with NaN rows first and inside.
    let dir = tempfile::tempdir().unwrap();
    let bin = dir.path().join("nan_binary.ply");
    let mut cloud = Cloud::new(Sensor::Uav);
    cloud.points = vec![Vec3::NAN, Vec3::new(1.0, 2.0, 3.0), Vec3::new(f32::INFINITY, 0.0, 0.0), Vec3::new(4.0, 5.0, 6.0)];
    cloud.normals = Some(vec![Vec3::X, Vec3::Y, Vec3::Z, -Vec3::X]);
    cloud.fields.push(Field { name: "instance".into(), values: FieldValues::Int(vec![7, 8, 9, 10]) });
    write_ply(&bin, DVec3::new(531_250.0, 3_912_480.0, 0.0), &cloud).unwrap();
    let (c, _) = read_cloud(&bin, None).unwrap();
    assert_eq!((c.len(), c.skipped_non_finite), (2, 2));
    assert_eq!(c.field("instance").unwrap().values, FieldValues::Int(vec![8, 10]));
    assert_eq!(c.normals.as_ref().unwrap(), &vec![Vec3::Y, -Vec3::X]);
    // A leading NaN row does not pull the origin to zero: survey coordinates stay exact.
    let text = "ply\nformat ascii 1.0\nelement vertex 2\nproperty double x\nproperty double y\nproperty double z\nend_header\nnan nan nan\n9876543.2105 3912480.1234 -12.3456\n";
    let (c, origin) = read_ply_bytes(Path::new("lead.ply"), text.as_bytes(), None).unwrap();
    let q = origin + c.points[0].as_dvec3();
    assert!((q - DVec3::new(9876543.2105, 3912480.1234, -12.3456)).abs().max_element() < 1e-4, "{q}");
    // A file with only non-finite points is empty, and says why.
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("allnan.xyz");
    std::fs::write(&p, "nan nan nan\n").unwrap();
    let m = message(read_cloud(&p, None));
    assert!(m.contains("allnan.xyz") && m.contains("no points") && m.contains("1 skipped"), "{m}");
}

#[test]
fn empty_and_unknown_files_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["empty.ply", "empty.las", "empty.xyz"] {
        let p = dir.path().join(name);
        std::fs::write(&p, b"").unwrap();
        let m = message(read_cloud(&p, None));
        assert!(m.contains(name) && m.contains("no points"), "{m}");
    }
    let p = dir.path().join("header_only.ply");
    std::fs::write(&p, "ply\nformat binary_little_endian 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nend_header\n").unwrap();
    assert!(message(read_cloud(&p, None)).contains("no points"));
    let p = dir.path().join("cloud.e57");
    std::fs::write(&p, b"whatever").unwrap();
    assert!(message(read_cloud(&p, None)).contains("unknown point-cloud format"));
    let p = dir.path().join("fake.las");
    std::fs::write(&p, b"this is not a las file at all").unwrap();
    assert!(message(read_cloud(&p, None)).contains("LASF"));
    let m = message(read_cloud(&dir.path().join("missing.ply"), None));
    assert!(m.contains("missing.ply"), "{m}");
}

#[test]
fn truncated_las_and_laz_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["laspy_v12.las", "laspy_v14.laz"] {
        let bytes = std::fs::read(fixture(name)).unwrap();
        let p = dir.path().join(name);
        std::fs::write(&p, &bytes[..bytes.len() * 2 / 3]).unwrap();
        let m = message(read_cloud(&p, None));
        assert!(m.contains(name), "{m}");
    }
}

/// Deterministic mutation of real files: flipped, cut and inserted bytes must give
/// an error or a cloud, never a panic (the cargo-fuzz targets go further).
#[test]
fn mutated_fixtures_never_panic() {
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    for name in ["o3d_binary.ply", "plyfile_double_be.ply", "plyfile_ascii_faces.ply", "o3d_ascii.ply", "numpy_comma.csv", "numpy_space.xyz"] {
        let original = std::fs::read(fixture(name)).unwrap();
        for _ in 0..300 {
            let mut bytes = original.clone();
            for _ in 0..(1 + next() % 8) {
                let at = (next() as usize) % bytes.len().max(1);
                match next() % 3 {
                    0 => bytes[at] = next() as u8,
                    1 => bytes.truncate(at),
                    _ => bytes.insert(at, b"0123456789 -.\nenan"[(next() % 18) as usize]),
                }
                if bytes.is_empty() {
                    break;
                }
            }
            let path = Path::new(name);
            let _ = if name.ends_with(".ply") { read_ply_bytes(path, &bytes, None) } else { read_xyz_bytes(path, &bytes, None) };
        }
    }
}

/// Our parallel record decoder agrees with the `las` crate's own point decoding.
#[test]
fn las_fields_agree_with_the_las_crate() {
    for name in ["laspy_v12.las", "laspy_v14.las", "laspy_v14.laz"] {
        let path = fixture(name);
        let (cloud, origin) = read_cloud(&path, None).unwrap();
        let mut reader = las::Reader::from_path(&path).unwrap();
        let points: Vec<las::Point> = reader.read_all().unwrap().points().map(|p| p.unwrap()).collect();
        assert_eq!(points.len(), cloud.len());
        let get = |field: &str, i: usize| cloud.field(field).and_then(|f| f.values.get_f64(i));
        for (i, p) in points.iter().enumerate() {
            let q = origin + cloud.points[i].as_dvec3();
            assert!((q - DVec3::new(p.x, p.y, p.z)).abs().max_element() < 1e-3, "{name} point {i}");
            assert_eq!(get("intensity", i), Some(p.intensity as f64), "{name} intensity {i}");
            assert_eq!(get("classification", i), Some(u8::from(p.classification) as f64), "{name} class {i}");
            assert_eq!(get("gps_time", i), p.gps_time, "{name} gps_time {i}");
            if let (Some(c), Some(colors)) = (p.color, &cloud.colors) {
                // 16-bit colour comes back as its high byte; 8-bit colour stored in 16-bit slots as is.
                let ours = colors[i];
                assert!(ours[0] as u16 == c.red >> 8 || ours[0] as u16 == c.red, "{name} red {i}");
            }
        }
    }
}
