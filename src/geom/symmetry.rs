//! Rotational symmetry groups of block shapes, and pose distances that respect them.
//!
//! A group holds the rotations `g` (about the model origin) that map a block onto itself:
//! the poses `world_from_block` and `world_from_block * g` look identical. The standard
//! groups are built about the model-frame axes the parametric blocks use
//! (see [`tetrahedral_axes`] and `catalog::parametric`).

use super::rotation::{
    max_abs_diff, orthonormalize, rotation_angle, rotation_angle_deg, rotation_axis,
};
use glam::{DMat3, DVec3};
use std::f64::consts::{PI, TAU};

/// Two rotations closer than this (largest entry difference) are the same element.
const SAME_ROTATION: f64 = 1e-6;
/// Closure of generators stops (and fails) beyond this many elements.
const MAX_ORDER: usize = 128;

/// A finite group of rotations about the model origin; always contains the identity (first).
#[derive(Clone, Debug, PartialEq)]
pub struct SymmetryGroup {
    /// Catalog name: "none", "c2".."cN", "d2".."dN", "tetrahedral", "octahedral", "icosahedral".
    pub name: String,
    /// The rotations `g` with `mesh ∘ g = mesh`, identity first.
    pub rotations: Vec<DMat3>,
}

/// A symmetry name that [`SymmetryGroup::from_name`] does not know.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("unknown symmetry {name:?} (expected none, c2..c64, d2..d64, tetrahedral or octahedral)")]
pub struct UnknownSymmetry {
    /// The name as given.
    pub name: String,
}

/// The four leg directions of the parametric tetrapod: leg 0 along +z, leg 1 in the
/// xz-plane towards +x (pointing down at cos = -1/3), legs 2 and 3 at ±120° about z.
pub fn tetrahedral_axes() -> [DVec3; 4] {
    let s = (8.0_f64 / 9.0).sqrt();
    let leg1 = DVec3::new(s, 0.0, -1.0 / 3.0);
    let rz = DMat3::from_rotation_z(TAU / 3.0);
    [DVec3::Z, leg1, rz * leg1, rz * rz * leg1]
}

impl SymmetryGroup {
    /// The trivial group {identity} ("none"): no rotation maps the block onto itself.
    pub fn identity() -> Self {
        SymmetryGroup {
            name: "none".into(),
            rotations: vec![DMat3::IDENTITY],
        }
    }

    /// The cyclic group C_n: rotations by multiples of 360°/n about the model z-axis.
    /// `n <= 1` gives the trivial group.
    pub fn cyclic(n: u32) -> Self {
        if n <= 1 {
            return Self::identity();
        }
        let rotations = (0..n)
            .map(|k| DMat3::from_rotation_z(TAU * f64::from(k) / f64::from(n)))
            .collect();
        SymmetryGroup {
            name: format!("c{n}"),
            rotations,
        }
    }

    /// The dihedral group D_n (order 2n): C_n about z plus n half-turns about axes in the
    /// xy-plane at angles k·180°/n from +x. `dihedral(2)` has half-turns about x, y and z.
    /// `n == 0` gives the trivial group.
    pub fn dihedral(n: u32) -> Self {
        if n == 0 {
            return Self::identity();
        }
        let mut rotations = Self::cyclic(n).rotations;
        for k in 0..n {
            let a = PI * f64::from(k) / f64::from(n);
            rotations.push(DMat3::from_axis_angle(
                DVec3::new(a.cos(), a.sin(), 0.0),
                PI,
            ));
        }
        SymmetryGroup {
            name: format!("d{n}"),
            rotations,
        }
    }

    /// D2 (order 4, the Dolos): half-turns about the model x, y and z axes.
    pub fn d2() -> Self {
        Self::dihedral(2)
    }

    /// The rotations of a regular tetrahedron (order 12) whose vertex directions are
    /// [`tetrahedral_axes`]: 3-fold turns about each leg, half-turns about the axes through
    /// the midpoints of opposite edges. Matches `catalog::parametric::tetrapod`.
    pub fn tetrahedral() -> Self {
        let legs = tetrahedral_axes();
        let gens = [
            DMat3::from_axis_angle(legs[0], TAU / 3.0),
            DMat3::from_axis_angle(legs[1], TAU / 3.0),
        ];
        Self::closure("tetrahedral", &gens).unwrap_or_else(Self::identity)
    }

    /// The rotations of a cube with faces normal to the model axes (order 24).
    pub fn octahedral() -> Self {
        let gens = [
            DMat3::from_rotation_z(PI / 2.0),
            DMat3::from_rotation_x(PI / 2.0),
        ];
        Self::closure("octahedral", &gens).unwrap_or_else(Self::identity)
    }

    /// Parses a catalog name: "none" (also "identity", "c1"), "cN", "dN" (N in 2..=64),
    /// "tetrahedral", "octahedral". Case and surrounding spaces are ignored.
    pub fn from_name(name: &str) -> Result<Self, UnknownSymmetry> {
        let unknown = || UnknownSymmetry {
            name: name.to_string(),
        };
        let key = name.trim().to_ascii_lowercase();
        match key.as_str() {
            "none" | "identity" | "c1" => return Ok(Self::identity()),
            "tetrahedral" => return Ok(Self::tetrahedral()),
            "octahedral" => return Ok(Self::octahedral()),
            _ => {}
        }
        let (kind, digits) = key.split_at_checked(1).ok_or_else(unknown)?;
        let n: u32 = digits.parse().map_err(|_| unknown())?;
        if !(2..=64).contains(&n) {
            return Err(unknown());
        }
        match kind {
            "c" => Ok(Self::cyclic(n)),
            "d" => Ok(Self::dihedral(n)),
            _ => Err(unknown()),
        }
    }

    /// The group generated by `generators` (closure under products), named `name`;
    /// `None` when the generators do not close within 128 elements (not a finite group,
    /// or generators too inexact). Elements closer than 1e-6 count as one.
    pub fn closure(name: &str, generators: &[DMat3]) -> Option<Self> {
        let mut rotations = vec![DMat3::IDENTITY];
        let mut next = 0;
        while next < rotations.len() {
            let e = rotations[next];
            next += 1;
            for &g in generators {
                let p = orthonormalize(e * g);
                if !rotations
                    .iter()
                    .any(|&r| max_abs_diff(r, p) < SAME_ROTATION)
                {
                    if rotations.len() >= MAX_ORDER {
                        return None;
                    }
                    rotations.push(p);
                }
            }
        }
        Some(SymmetryGroup {
            name: name.to_string(),
            rotations,
        })
    }

    /// The number of rotations in the group.
    pub fn order(&self) -> usize {
        self.rotations.len()
    }

    /// Whether `r` is (within 1e-6 per entry) an element of the group.
    pub fn contains(&self, r: DMat3) -> bool {
        self.rotations
            .iter()
            .any(|&g| max_abs_diff(g, r) < SAME_ROTATION)
    }

    /// The same group with its axes carried by `frame`: elements `frame · g · frameᵀ`.
    pub fn in_frame(&self, frame: DMat3) -> Self {
        let rotations = self
            .rotations
            .iter()
            .map(|&g| orthonormalize(frame * g * frame.transpose()))
            .collect();
        SymmetryGroup {
            name: self.name.clone(),
            rotations,
        }
    }

    /// The angle in degrees between two poses of this block type, minimised over the group:
    /// `min_g angle(aᵀ · b · g)`. Symmetric equivalents (`b = a · g`) have distance 0.
    pub fn rotation_distance_deg(&self, a: DMat3, b: DMat3) -> f64 {
        let rel = a.transpose() * b;
        self.rotations
            .iter()
            .map(|&g| rotation_angle_deg(rel * g))
            .fold(f64::INFINITY, f64::min)
    }

    /// A deterministic representative of the poses `world_from_block · g`: the one closest to
    /// the identity (largest trace); near-ties (1e-9) are broken by the lexicographically
    /// largest column-major entries. `canonical(r · g) == canonical(r)` for every g.
    pub fn canonical(&self, world_from_block: DMat3) -> DMat3 {
        let mut best = world_from_block;
        let mut best_key = f64::NEG_INFINITY;
        for &g in &self.rotations {
            let c = world_from_block * g;
            let key = c.x_axis.x + c.y_axis.y + c.z_axis.z;
            if key > best_key + 1e-9
                || ((key - best_key).abs() <= 1e-9 && lexicographically_greater(c, best))
            {
                best = c;
                best_key = best_key.max(key);
            }
        }
        best
    }

    /// The rotation axes of the group's elements with their orders (n for a 2π/n turn),
    /// one entry per axis (up to sign), highest order first.
    pub fn axes(&self) -> Vec<(DVec3, u32)> {
        let mut out: Vec<(DVec3, u32)> = Vec::new();
        for &g in &self.rotations {
            let Some(axis) = rotation_axis(g) else {
                continue;
            };
            let n = (TAU / rotation_angle(g)).round().max(2.0) as u32;
            match out.iter_mut().find(|(a, _)| a.dot(axis).abs() > 1.0 - 1e-6) {
                Some(entry) => entry.1 = entry.1.max(n),
                None => out.push((axis, n)),
            }
        }
        out.sort_by_key(|a| std::cmp::Reverse(a.1));
        out
    }
}

fn lexicographically_greater(a: DMat3, b: DMat3) -> bool {
    for (x, y) in a.to_cols_array().iter().zip(b.to_cols_array().iter()) {
        if (x - y).abs() > 1e-9 {
            return x > y;
        }
    }
    false
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::rotation::rotation_about;

    fn all_groups() -> Vec<SymmetryGroup> {
        let mut v = vec![
            SymmetryGroup::identity(),
            SymmetryGroup::d2(),
            SymmetryGroup::tetrahedral(),
            SymmetryGroup::octahedral(),
        ];
        for n in 2..=6 {
            v.push(SymmetryGroup::cyclic(n));
            v.push(SymmetryGroup::dihedral(n));
        }
        v
    }

    /// A few fixed "random" rotations.
    fn poses() -> Vec<DMat3> {
        vec![
            DMat3::IDENTITY,
            rotation_about(DVec3::new(0.3, -1.2, 0.7), 1.1),
            rotation_about(DVec3::new(-2.0, 0.1, 0.4), 2.9),
            rotation_about(DVec3::new(0.0, 0.0, 1.0), 0.2),
            rotation_about(DVec3::new(1.0, 1.0, 1.0), PI),
        ]
    }

    #[test]
    fn orders() {
        assert_eq!(SymmetryGroup::identity().order(), 1);
        assert_eq!(SymmetryGroup::d2().order(), 4);
        assert_eq!(SymmetryGroup::tetrahedral().order(), 12);
        assert_eq!(SymmetryGroup::octahedral().order(), 24);
        for n in 2..=8 {
            assert_eq!(SymmetryGroup::cyclic(n).order(), n as usize);
            assert_eq!(SymmetryGroup::dihedral(n).order(), 2 * n as usize);
        }
    }

    #[test]
    fn groups_are_closed_and_contain_identity() {
        for g in all_groups() {
            assert!(
                max_abs_diff(g.rotations[0], DMat3::IDENTITY) < 1e-12,
                "{}",
                g.name
            );
            for &a in &g.rotations {
                assert!((a.determinant() - 1.0).abs() < 1e-9, "{}", g.name);
                assert!(g.contains(a.transpose()), "{}: inverse missing", g.name);
                for &b in &g.rotations {
                    assert!(g.contains(a * b), "{}: product not in group", g.name);
                }
            }
            // No duplicates.
            for (i, &a) in g.rotations.iter().enumerate() {
                for &b in &g.rotations[i + 1..] {
                    assert!(max_abs_diff(a, b) > 1e-3, "{}: duplicate element", g.name);
                }
            }
        }
    }

    #[test]
    fn tetrahedral_permutes_the_legs() {
        let legs = tetrahedral_axes();
        for i in 0..4 {
            for j in i + 1..4 {
                assert!((legs[i].dot(legs[j]) + 1.0 / 3.0).abs() < 1e-12);
            }
        }
        for &g in &SymmetryGroup::tetrahedral().rotations {
            for &l in &legs {
                let m = g * l;
                assert!(legs.iter().any(|&k| k.distance(m) < 1e-9));
            }
        }
        let axes = SymmetryGroup::tetrahedral().axes();
        assert_eq!(axes.iter().filter(|a| a.1 == 3).count(), 4);
        assert_eq!(axes.iter().filter(|a| a.1 == 2).count(), 3);
    }

    #[test]
    fn symmetric_equivalents_have_distance_zero() {
        for g in all_groups() {
            for &a in &poses() {
                for &s in &g.rotations {
                    assert!(g.rotation_distance_deg(a, a * s) < 1e-6, "{}", g.name);
                }
                let turned = rotation_about(DVec3::new(0.2, 0.9, -0.4), 7f64.to_radians());
                let d = g.rotation_distance_deg(a, turned * a);
                assert!(d <= 7.0 + 1e-6, "{}: {d}", g.name);
            }
        }
        // Without symmetry a 7° turn is 7°.
        let id = SymmetryGroup::identity();
        let r = rotation_about(DVec3::X, 7f64.to_radians());
        assert!((id.rotation_distance_deg(DMat3::IDENTITY, r) - 7.0).abs() < 1e-9);
    }

    #[test]
    fn canonical_is_idempotent_and_invariant() {
        for g in all_groups() {
            for &a in &poses() {
                let c = g.canonical(a);
                assert!(
                    max_abs_diff(g.canonical(c), c) < 1e-9,
                    "{}: not idempotent",
                    g.name
                );
                assert!(
                    g.rotation_distance_deg(a, c) < 1e-6,
                    "{}: not equivalent",
                    g.name
                );
                for &s in &g.rotations {
                    assert!(
                        max_abs_diff(g.canonical(a * s), c) < 1e-9,
                        "{}: not invariant",
                        g.name
                    );
                }
            }
        }
    }

    #[test]
    fn names_round_trip() {
        for name in [
            "none",
            "tetrahedral",
            "d2",
            "c2",
            "c3",
            "c4",
            "d3",
            "d4",
            "octahedral",
        ] {
            let g = SymmetryGroup::from_name(name).unwrap();
            assert_eq!(g.name, name);
        }
        assert_eq!(SymmetryGroup::from_name(" D2 ").unwrap().order(), 4);
        for bad in ["", "x", "c", "c0", "c1000", "dd2", "tetra"] {
            assert!(SymmetryGroup::from_name(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn in_frame_conjugates() {
        let frame = rotation_about(DVec3::new(1.0, 2.0, 0.5), 0.8);
        let g = SymmetryGroup::cyclic(3).in_frame(frame);
        let axes = g.axes();
        assert_eq!(axes.len(), 1);
        assert!(axes[0].0.dot(frame * DVec3::Z).abs() > 1.0 - 1e-9);
    }
}
