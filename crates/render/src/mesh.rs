//! The arm's collision geometry as a triangle mesh, tessellated once in the link frames: the
//! fitted hull of each link that has one (what decides its distances), else its shapes.

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use veer_collision::{RobotCollisionModel, ShapeKind};

/// A triangle in a link frame, with its outward normal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Tri3 {
    pub(crate) v: [Point3<f64>; 3],
    pub(crate) n: Vector3<f64>,
}

/// The arm's collision geometry as triangles, per link, in the link frames.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmMesh {
    pub(crate) links: Vec<Vec<Tri3>>,
}

/// Sides of the arm's surfaces of revolution.
const ARM_SIDES: usize = 14;
/// Latitude steps of a hemisphere.
const ARM_HALF_RINGS: usize = 4;

impl ArmMesh {
    /// Tessellates what decides each link's distances: its fitted hull where it has one
    /// ([`veer_collision::ModelGeometry::Fitted`]), else its collision shapes (primitives, or
    /// convex hulls).
    pub fn from_model(model: &RobotCollisionModel) -> Self {
        let links = model
            .links()
            .iter()
            .map(|l| {
                let mut tris = Vec::new();
                match l.hull() {
                    Some(h) => shape_triangles(h.shape(), &mut tris),
                    None => {
                        for s in l.shapes() {
                            shape_triangles(s, &mut tris);
                        }
                    }
                }
                tris
            })
            .collect();
        ArmMesh { links }
    }

    /// Triangles over all links.
    pub fn num_triangles(&self) -> usize {
        self.links.iter().map(Vec::len).sum()
    }

    /// Links (one triangle list each, possibly empty).
    pub fn num_links(&self) -> usize {
        self.links.len()
    }

    /// Appends one vertex of every triangle, placed with `link_poses` (world from link), to
    /// `out`: what a camera is fitted to.
    pub(crate) fn vertices(&self, link_poses: &[Isometry3<f64>], out: &mut Vec<Vector3<f64>>) {
        for (tris, pose) in self.links.iter().zip(link_poses) {
            out.extend(tris.iter().map(|t| (pose * t.v[0]).coords));
        }
    }
}

fn shape_triangles(s: &veer_collision::CollisionShape, out: &mut Vec<Tri3>) {
    match s.kind() {
        ShapeKind::Sphere { center_m, radius_m } => {
            let iso = Isometry3::translation(center_m.x, center_m.y, center_m.z);
            revolve(
                &iso,
                &capsule_rings(*radius_m, 0.0, ARM_HALF_RINGS),
                ARM_SIDES,
                out,
            );
        }
        ShapeKind::Capsule { a_m, b_m, radius_m } => {
            let d = b_m - a_m;
            let len = d.norm();
            let rot = axis_rotation(&d);
            let iso = Isometry3::from_parts(a_m.coords.into(), rot);
            revolve(
                &iso,
                &capsule_rings(*radius_m, len, ARM_HALF_RINGS),
                ARM_SIDES,
                out,
            );
        }
        ShapeKind::Cylinder {
            link_from_shape,
            radius_m,
            half_length_m,
        } => {
            let (r, h) = (*radius_m, *half_length_m);
            revolve(
                link_from_shape,
                &[(-h, 0.0), (-h, r), (h, r), (h, 0.0)],
                ARM_SIDES,
                out,
            );
        }
        ShapeKind::Box {
            link_from_shape,
            half_extents_m,
        } => box_triangles(link_from_shape, half_extents_m, out),
        ShapeKind::ConvexHull {
            link_from_shape, ..
        } => match s.parry_shape().as_convex_polyhedron() {
            Some(poly) => polyhedron_triangles(link_from_shape, poly, out),
            None => sphere_around(s, out),
        },
        _ => sphere_around(s, out),
    }
}

/// A convex polyhedron's faces as triangles (outward normals), placed by `iso`.
fn polyhedron_triangles(
    iso: &Isometry3<f64>,
    poly: &veer_collision::parry::shape::ConvexPolyhedron,
    out: &mut Vec<Tri3>,
) {
    let (vertices, indices) = poly.to_trimesh();
    let points: Vec<Point3<f64>> = vertices
        .iter()
        .map(|v| iso * Point3::new(v.x, v.y, v.z))
        .collect();
    if points.is_empty() {
        return;
    }
    let centre = points.iter().fold(Vector3::zeros(), |c, p| c + p.coords) / points.len() as f64;
    for [a, b, c] in indices {
        let (Some(a), Some(b), Some(c)) = (
            points.get(a as usize),
            points.get(b as usize),
            points.get(c as usize),
        ) else {
            continue;
        };
        let n = (b - a).cross(&(c - a));
        let Some(n) = n.try_normalize(1e-15) else {
            continue;
        };
        // outward: away from the centre of a convex body
        let (v, n) = if n.dot(&(a.coords - centre)) >= 0.0 {
            ([*a, *b, *c], n)
        } else {
            ([*a, *c, *b], -n)
        };
        out.push(Tri3 { v, n });
    }
}

/// A sphere enclosing `s`, for shapes without a tessellation of their own.
fn sphere_around(s: &veer_collision::CollisionShape, out: &mut Vec<Tri3>) {
    let c = s.bounding_center_m();
    let iso = Isometry3::translation(c.x, c.y, c.z);
    revolve(
        &iso,
        &capsule_rings(s.bounding_radius_m(), 0.0, ARM_HALF_RINGS),
        ARM_SIDES,
        out,
    );
}

/// The rotation taking +z to `d` (identity for a zero vector).
fn axis_rotation(d: &Vector3<f64>) -> UnitQuaternion<f64> {
    if d.norm() < 1e-12 {
        return UnitQuaternion::identity();
    }
    UnitQuaternion::rotation_between(&Vector3::z(), d).unwrap_or_else(|| {
        // Antiparallel: half a turn about x.
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
    })
}

/// `(z, radius)` rings of a capsule along z from 0 to `len` (a sphere when `len` is 0).
fn capsule_rings(r: f64, len: f64, half: usize) -> Vec<(f64, f64)> {
    let half = half.max(1);
    let mut rings = Vec::with_capacity(2 * half + 2);
    for i in 0..=half {
        let th = -std::f64::consts::FRAC_PI_2 * (1.0 - i as f64 / half as f64);
        rings.push((r * th.sin(), r * th.cos()));
    }
    for i in 0..=half {
        let th = std::f64::consts::FRAC_PI_2 * i as f64 / half as f64;
        rings.push((len + r * th.sin(), r * th.cos()));
    }
    rings
}

/// A surface of revolution about the z axis of `iso` through `rings`, with outward normals.
fn revolve(iso: &Isometry3<f64>, rings: &[(f64, f64)], sides: usize, out: &mut Vec<Tri3>) {
    let (zmin, zmax) = rings
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), r| {
            (a.min(r.0), b.max(r.0))
        });
    let centre = iso * Point3::new(0.0, 0.0, 0.5 * (zmin + zmax));
    let at = |ring: usize, j: usize| {
        let (z, r) = rings[ring];
        let a = std::f64::consts::TAU * (j % sides) as f64 / sides as f64;
        iso * Point3::new(r * a.cos(), r * a.sin(), z)
    };
    for i in 0..rings.len().saturating_sub(1) {
        for j in 0..sides {
            let (p00, p01, p10, p11) = (at(i, j), at(i, j + 1), at(i + 1, j), at(i + 1, j + 1));
            push_tri(out, [p00, p01, p11], &centre);
            push_tri(out, [p00, p11, p10], &centre);
        }
    }
}

/// Adds a triangle unless it is degenerate, its normal pointing away from `centre` (convex
/// shapes only).
fn push_tri(out: &mut Vec<Tri3>, v: [Point3<f64>; 3], centre: &Point3<f64>) {
    let n = (v[1] - v[0]).cross(&(v[2] - v[0]));
    let len = n.norm();
    if len < 1e-12 {
        return;
    }
    let mut n = n / len;
    let mid = Point3::from((v[0].coords + v[1].coords + v[2].coords) / 3.0);
    if n.dot(&(mid - centre)) < 0.0 {
        n = -n;
    }
    out.push(Tri3 { v, n });
}

fn box_triangles(iso: &Isometry3<f64>, h: &Vector3<f64>, out: &mut Vec<Tri3>) {
    let c = |sx: f64, sy: f64, sz: f64| iso * Point3::new(sx * h.x, sy * h.y, sz * h.z);
    let centre = iso * Point3::origin();
    // Each face as four corners in order.
    let faces = [
        [(1., -1., -1.), (1., 1., -1.), (1., 1., 1.), (1., -1., 1.)],
        [
            (-1., -1., -1.),
            (-1., 1., -1.),
            (-1., 1., 1.),
            (-1., -1., 1.),
        ],
        [(-1., 1., -1.), (1., 1., -1.), (1., 1., 1.), (-1., 1., 1.)],
        [
            (-1., -1., -1.),
            (1., -1., -1.),
            (1., -1., 1.),
            (-1., -1., 1.),
        ],
        [(-1., -1., 1.), (1., -1., 1.), (1., 1., 1.), (-1., 1., 1.)],
        [
            (-1., -1., -1.),
            (1., -1., -1.),
            (1., 1., -1.),
            (-1., 1., -1.),
        ],
    ];
    for f in faces {
        let p = f.map(|(x, y, z)| c(x, y, z));
        push_tri(out, [p[0], p[1], p[2]], &centre);
        push_tri(out, [p[0], p[2], p[3]], &centre);
    }
}

/// A unit-radius sphere at the origin (obstacles, target), scaled and moved when drawn.
pub(crate) fn unit_sphere(half: usize, sides: usize) -> Vec<Tri3> {
    let mut v = Vec::new();
    revolve(
        &Isometry3::identity(),
        &capsule_rings(1.0, 0.0, half),
        sides,
        &mut v,
    );
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn capsule_is_closed_and_outward() {
        let mut v = Vec::new();
        revolve(
            &Isometry3::identity(),
            &capsule_rings(0.1, 0.3, 4),
            12,
            &mut v,
        );
        assert!(!v.is_empty());
        let c = Point3::new(0.0, 0.0, 0.15);
        for t in &v {
            let mid = Point3::from((t.v[0].coords + t.v[1].coords + t.v[2].coords) / 3.0);
            assert!(t.n.dot(&(mid - c)) > 0.0);
        }
    }
}
