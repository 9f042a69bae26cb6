//! Numerical rotational symmetry of a mesh: [`verify`] that a group maps the mesh onto
//! itself, and [`find_symmetry`] to discover its group.
//!
//! A rotation g (about the model origin) is a symmetry when every vertex, rotated by g,
//! lies within a tolerance of the original surface (point-to-triangle distance via
//! parry3d). Meshes with more than 20 000 vertices are checked on an evenly strided subset.
//! Symmetry axes pass through the model origin: a mesh whose centre of mass is off the
//! origin can only have the trivial group.

use super::TriMesh;
use crate::geom::SymmetryGroup;
use crate::geom::rotation::{rotation_angle_deg, rotation_axis};
use crate::geom::symmetry::tetrahedral_axes;
use glam::{DMat3, DVec3, Vec3};
use parry3d::query::PointQuery;
use std::f64::consts::TAU;

/// The default tolerance, as a fraction of the mesh diameter.
pub const RELATIVE_TOLERANCE: f64 = 5e-3;
/// At most this many vertices are tested per rotation.
const MAX_TEST_VERTICES: usize = 20_000;
/// Rotation orders tried about each candidate axis.
const ORDERS: [u32; 6] = [2, 3, 4, 5, 6, 8];

/// A group that does not map the mesh onto itself.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error(
    "symmetry {group} does not hold: a {angle_deg:.1}° turn about ({:.3}, {:.3}, {:.3}) moves the surface by up to {deviation_m:.4} m (tolerance {tolerance_m:.4} m)",
    axis.x, axis.y, axis.z
)]
pub struct SymmetryMismatch {
    /// The group's name.
    pub group: String,
    /// The largest vertex-to-surface distance found, over all elements (m).
    pub deviation_m: f64,
    /// The tolerance it was held to (m).
    pub tolerance_m: f64,
    /// Angle of the worst element (degrees).
    pub angle_deg: f64,
    /// Axis of the worst element.
    pub axis: DVec3,
}

/// Distances from points to a mesh's surface.
pub struct SurfaceDistance {
    shape: parry3d::shape::TriMesh,
}

impl SurfaceDistance {
    /// The surface of `mesh`; `None` when it has no (valid) triangles.
    pub fn new(mesh: &TriMesh) -> Option<SurfaceDistance> {
        mesh.check_indices().ok()?;
        let shape =
            parry3d::shape::TriMesh::new(mesh.vertices.clone(), mesh.triangles.clone()).ok()?;
        Some(SurfaceDistance { shape })
    }

    /// Distance (m) from `p` to the nearest point of the surface.
    pub fn distance(&self, p: Vec3) -> f64 {
        let proj = self.shape.project_local_point(p, false);
        f64::from(p.distance(proj.point))
    }
}

/// Rotation tests of one mesh: its surface plus the vertices to move (farthest first, so
/// that non-symmetries fail fast).
struct Tester {
    surface: SurfaceDistance,
    points: Vec<DVec3>,
}

impl Tester {
    fn new(mesh: &TriMesh) -> Option<Tester> {
        let surface = SurfaceDistance::new(mesh)?;
        let stride = mesh.vertices.len().div_ceil(MAX_TEST_VERTICES).max(1);
        let mut points: Vec<DVec3> = mesh
            .vertices
            .iter()
            .step_by(stride)
            .map(|v| v.as_dvec3())
            .collect();
        points.sort_by(|a, b| b.length_squared().total_cmp(&a.length_squared()));
        Some(Tester { surface, points })
    }

    /// The largest distance from a rotated vertex to the surface; stops early (returning a
    /// value above `limit`) as soon as one exceeds `limit`.
    fn deviation(&self, r: DMat3, limit: f64) -> f64 {
        let mut worst = 0.0_f64;
        for &p in &self.points {
            let d = self.surface.distance((r * p).as_vec3());
            worst = worst.max(d);
            if worst > limit {
                break;
            }
        }
        worst
    }
}

/// The default tolerance for `mesh`: [`RELATIVE_TOLERANCE`] × diameter (m).
pub fn default_tolerance(mesh: &TriMesh) -> f64 {
    RELATIVE_TOLERANCE * mesh.diameter()
}

/// Checks that every rotation of `group` maps `mesh` onto itself within `tolerance_m`;
/// returns the largest deviation found (m).
pub fn verify(
    group: &SymmetryGroup,
    mesh: &TriMesh,
    tolerance_m: f64,
) -> Result<f64, SymmetryMismatch> {
    let mismatch = |deviation_m: f64, r: DMat3| SymmetryMismatch {
        group: group.name.clone(),
        deviation_m,
        tolerance_m,
        angle_deg: rotation_angle_deg(r),
        axis: rotation_axis(r).unwrap_or(DVec3::Z),
    };
    let Some(tester) = Tester::new(mesh) else {
        return if group.order() <= 1 {
            Ok(0.0)
        } else {
            Err(mismatch(f64::INFINITY, group.rotations[group.order() - 1]))
        };
    };
    let mut worst = (0.0_f64, DMat3::IDENTITY);
    for &g in &group.rotations {
        let d = tester.deviation(g, f64::INFINITY);
        if d > worst.0 {
            worst = (d, g);
        }
    }
    if worst.0 <= tolerance_m {
        Ok(worst.0)
    } else {
        Err(mismatch(worst.0, worst.1))
    }
}

/// Finds the rotational symmetry group of `mesh` about the model origin, within
/// `tolerance_m`, among the cyclic, dihedral, tetrahedral and octahedral groups.
///
/// Candidate axes: the principal axes of inertia, the model axes, the mean directions of
/// the clusters of farthest vertices (leg tips, fluke ends), and their pairwise sums,
/// differences and cross products. Each is tried with turns of 360°/n for n in 2, 3, 4, 5,
/// 6, 8. The accepted turns decide the group type; the ideal group is then built in the
/// frame of the found axes and verified as a whole (falling back to smaller groups).
/// The result's rotations are in the mesh's own frame.
pub fn find_symmetry(mesh: &TriMesh, tolerance_m: f64) -> SymmetryGroup {
    let Some(tester) = Tester::new(mesh) else {
        return SymmetryGroup::identity();
    };
    let mut found: Vec<(DVec3, u32)> = Vec::new();
    for axis in candidate_axes(mesh, &tester.points) {
        let mut best = 0;
        for &n in &ORDERS {
            let r = DMat3::from_axis_angle(axis, TAU / f64::from(n));
            if tester.deviation(r, tolerance_m) <= tolerance_m {
                best = best.max(n);
            }
        }
        if best >= 2 {
            found.push((axis, best));
        }
    }
    found.sort_by_key(|a| std::cmp::Reverse(a.1));
    for group in groups_from_axes(&found) {
        let ok = group
            .rotations
            .iter()
            .all(|&g| tester.deviation(g, tolerance_m) <= tolerance_m);
        if ok {
            return group;
        }
    }
    SymmetryGroup::identity()
}

/// Possible groups for the accepted (axis, order) pairs, largest first.
fn groups_from_axes(found: &[(DVec3, u32)]) -> Vec<SymmetryGroup> {
    let mut out = Vec::new();
    let with_order = |n: u32| found.iter().filter(move |a| a.1 == n).map(|a| a.0);
    let fours: Vec<DVec3> = with_order(4).chain(with_order(8)).collect();
    let threes: Vec<DVec3> = with_order(3).chain(with_order(6)).collect();
    // Octahedral: two perpendicular 4-fold axes.
    if let Some((a, b)) = pair_at(&fours, 0.0) {
        out.push(SymmetryGroup::octahedral().in_frame(frame(a, b)));
    }
    // Tetrahedral: two 3-fold axes at 109.47° (or 70.53°; flip one).
    if let Some((a, b)) =
        pair_at(&threes, -1.0 / 3.0).or_else(|| pair_at(&threes, 1.0 / 3.0).map(|(a, b)| (a, -b)))
    {
        let legs = tetrahedral_axes();
        // Frame taking leg 0 to a and leg 1's direction to b.
        let ideal = frame(legs[0], legs[1]);
        out.push(SymmetryGroup::tetrahedral().in_frame(frame(a, b) * ideal.transpose()));
    }
    // Dihedral or cyclic about the highest-order axis.
    if let Some(&(main, n)) = found.first() {
        let perpendicular_two = found
            .iter()
            .find(|(a, k)| *k % 2 == 0 && a.dot(main).abs() < 1e-3)
            .map(|a| a.0);
        if n >= 2 {
            if let Some(b) = perpendicular_two {
                out.push(SymmetryGroup::dihedral(n).in_frame(frame(main, b)));
            }
            out.push(SymmetryGroup::cyclic(n).in_frame(frame(main, main.any_orthonormal_vector())));
            if n % 2 == 0 && n > 2 {
                out.push(
                    SymmetryGroup::cyclic(2).in_frame(frame(main, main.any_orthonormal_vector())),
                );
            }
        }
        // A 2-fold axis alone (when the main axis failed as a whole group).
        for &(a, k) in found.iter().skip(1) {
            if k >= 2 {
                out.push(SymmetryGroup::cyclic(k).in_frame(frame(a, a.any_orthonormal_vector())));
            }
        }
    }
    out
}

/// The first pair of axes with the given cosine between them (within 1e-3).
fn pair_at(axes: &[DVec3], cosine: f64) -> Option<(DVec3, DVec3)> {
    for (i, &a) in axes.iter().enumerate() {
        for &b in &axes[i + 1..] {
            if (a.dot(b) - cosine).abs() < 1e-3 {
                return Some((a, b));
            }
        }
    }
    None
}

/// The rotation whose z-axis is `z` and whose x-axis is `x` made perpendicular to it.
fn frame(z: DVec3, x: DVec3) -> DMat3 {
    let z = z.normalize();
    let x = (x - z * z.dot(x)).normalize_or(z.any_orthonormal_vector());
    DMat3::from_cols(x, z.cross(x), z)
}

/// Candidate symmetry axes (unit, deduplicated up to sign).
fn candidate_axes(mesh: &TriMesh, far_first: &[DVec3]) -> Vec<DVec3> {
    let mut base: Vec<DVec3> = vec![DVec3::X, DVec3::Y, DVec3::Z];
    base.extend(principal_axes(mesh));
    // Clusters of the farthest vertices (within 5 % of the largest distance), linked when
    // less than 15° apart (single linkage), so a ring of rim vertices forms one cluster.
    let max = far_first.first().map_or(0.0, |p| p.length());
    let far: Vec<DVec3> = far_first
        .iter()
        .take_while(|p| p.length() >= 0.95 * max)
        .take(2000)
        .filter_map(|p| p.try_normalize())
        .collect();
    let link = 15f64.to_radians().cos();
    let mut cluster_of = vec![usize::MAX; far.len()];
    let mut means: Vec<DVec3> = Vec::new();
    for start in 0..far.len() {
        if cluster_of[start] != usize::MAX {
            continue;
        }
        let id = means.len();
        let mut sum = DVec3::ZERO;
        let mut stack = vec![start];
        cluster_of[start] = id;
        while let Some(i) = stack.pop() {
            sum += far[i];
            for j in 0..far.len() {
                if cluster_of[j] == usize::MAX && far[i].dot(far[j]) > link {
                    cluster_of[j] = id;
                    stack.push(j);
                }
            }
        }
        means.extend(sum.try_normalize());
        if means.len() >= 24 {
            break;
        }
    }
    base.extend(&means);
    for (i, &a) in means.iter().enumerate() {
        for &b in &means[i + 1..] {
            base.extend(
                [a + b, a - b, a.cross(b)]
                    .iter()
                    .filter_map(|v| v.try_normalize()),
            );
        }
    }
    let mut out: Vec<DVec3> = Vec::new();
    for a in base {
        if a.is_finite() && !out.iter().any(|b| b.dot(a).abs() > 1.0 - 1e-9) {
            out.push(a);
        }
    }
    out
}

/// Eigenvectors of the second moment of the volume about the origin.
fn principal_axes(mesh: &TriMesh) -> Vec<DVec3> {
    let m = mesh.second_moments(DVec3::ZERO);
    let mat = nalgebra::Matrix3::from_fn(|i, j| m[i][j]);
    if !mat.iter().all(|v| v.is_finite()) {
        return Vec::new();
    }
    let eig = mat.symmetric_eigen();
    (0..3)
        .filter_map(|k| {
            let c = eig.eigenvectors.column(k);
            DVec3::new(c[0], c[1], c[2]).try_normalize()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::catalog::parametric::{dolos, tetrapod};
    use crate::geom::rotation::rotation_about;

    #[test]
    fn tetrapod_is_tetrahedral() {
        let m = tetrapod(2.0);
        let tol = default_tolerance(&m);
        let dev = verify(&SymmetryGroup::tetrahedral(), &m, tol).unwrap();
        assert!(dev < 1e-4, "{dev}");
        let g = find_symmetry(&m, tol);
        assert_eq!((g.name.as_str(), g.order()), ("tetrahedral", 12));
        for &r in &g.rotations {
            assert!(SymmetryGroup::tetrahedral().contains(r));
        }
        let e = verify(&SymmetryGroup::cyclic(4), &m, tol).unwrap_err();
        assert!(e.deviation_m > 10.0 * tol, "{e}");
        assert!(verify(&SymmetryGroup::d2(), &m, tol).is_err());
    }

    #[test]
    fn dolos_is_d2() {
        let m = dolos(2.0);
        let tol = default_tolerance(&m);
        assert!(verify(&SymmetryGroup::d2(), &m, tol).unwrap() < 1e-4);
        let g = find_symmetry(&m, tol);
        assert_eq!((g.name.as_str(), g.order()), ("d2", 4));
        assert!(verify(&SymmetryGroup::tetrahedral(), &m, tol).is_err());
        assert!(verify(&SymmetryGroup::dihedral(4), &m, tol).is_err());
    }

    #[test]
    fn found_in_any_orientation() {
        let frame = rotation_about(DVec3::new(0.4, -0.3, 0.9), 1.3);
        let mut m = tetrapod(1.0);
        for v in &mut m.vertices {
            *v = (frame * v.as_dvec3()).as_vec3();
        }
        let g = find_symmetry(&m, default_tolerance(&m));
        assert_eq!((g.name.as_str(), g.order()), ("tetrahedral", 12));
        assert!(verify(&SymmetryGroup::tetrahedral(), &m, default_tolerance(&m)).is_err());
    }

    #[test]
    fn cube_is_octahedral_and_box_is_d2() {
        let cube = crate::catalog::mesh::tests::cube().translated(Vec3::splat(-0.5));
        let g = find_symmetry(&cube, default_tolerance(&cube));
        assert_eq!((g.name.as_str(), g.order()), ("octahedral", 24));
        let mut brick = cube.clone();
        for v in &mut brick.vertices {
            *v *= Vec3::new(1.0, 2.0, 3.0);
        }
        let g = find_symmetry(&brick, default_tolerance(&brick));
        assert_eq!((g.name.as_str(), g.order()), ("d2", 4));
        let off_centre = cube.translated(Vec3::new(0.3, 0.2, 0.1));
        assert_eq!(
            find_symmetry(&off_centre, default_tolerance(&off_centre)).order(),
            1
        );
    }
}
