//! Collision shapes in a link's frame, with closed-form signed distances to points.

use nalgebra::{Isometry3, Point3, Vector3};
use parry3d_f64::math::Pose;
use parry3d_f64::shape::SharedShape;

use veer_kinematics::Lanes;

use crate::convert;

/// The geometry of one collision shape, in its link's frame (metres).
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum ShapeKind {
    /// A ball.
    Sphere {
        /// Centre in the link frame.
        center_m: Point3<f64>,
        /// Radius.
        radius_m: f64,
    },
    /// All points within `radius_m` of the segment `a_m`–`b_m`.
    Capsule {
        /// First end point of the segment, link frame.
        a_m: Point3<f64>,
        /// Second end point of the segment, link frame.
        b_m: Point3<f64>,
        /// Radius.
        radius_m: f64,
    },
    /// A solid cylinder along the local z axis of `link_from_shape`, centred on its origin.
    Cylinder {
        /// Pose of the cylinder in the link frame.
        link_from_shape: Isometry3<f64>,
        /// Radius.
        radius_m: f64,
        /// Half of the length along z.
        half_length_m: f64,
    },
    /// A solid box centred on the origin of `link_from_shape`.
    Box {
        /// Pose of the box in the link frame.
        link_from_shape: Isometry3<f64>,
        /// Half of the side lengths.
        half_extents_m: Vector3<f64>,
    },
    /// The convex hull of a mesh's vertices (handled by parry's general path).
    ConvexHull {
        /// Pose of the mesh frame in the link frame.
        link_from_shape: Isometry3<f64>,
        /// Number of hull vertices.
        num_vertices: usize,
    },
}

/// Result of a closest-point query between a point and a shape, in the link frame.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Closest {
    /// Signed distance from the point to the solid (negative inside).
    pub sdf: f64,
    /// Nearest point on the shape's surface.
    pub surface: Point3<f64>,
    /// Unit outward normal at `surface`, pointing towards the query point when outside.
    pub normal: Vector3<f64>,
}

/// One collision shape of a link: its closed-form description and the same shape for parry.
#[derive(Clone)]
pub struct CollisionShape {
    kind: ShapeKind,
    parry: SharedShape,
    link_from_parry: Pose,
    bounding_center_m: Point3<f64>,
    bounding_radius_m: f64,
    /// `1 / |b - a|²` of a capsule's segment (0 when it is a point, and for other shapes): the
    /// hot distance query multiplies instead of dividing.
    inv_length_sq: f64,
}

impl std::fmt::Debug for CollisionShape {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CollisionShape")
            .field("kind", &self.kind)
            .field("bounding_radius_m", &self.bounding_radius_m)
            .finish()
    }
}

fn any_perpendicular(v: &Vector3<f64>) -> Vector3<f64> {
    let t = if v.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let p = v.cross(&t);
    let n = p.norm();
    if n > 0.0 { p / n } else { Vector3::x() }
}

/// `1 / x`, or 0 when `x` is not positive.
fn inverse_or_zero(x: f64) -> f64 {
    if x > 0.0 { 1.0 / x } else { 0.0 }
}

impl CollisionShape {
    /// A ball of `radius_m` centred at `center_m` (link frame).
    pub fn sphere(center_m: Point3<f64>, radius_m: f64) -> Self {
        Self {
            kind: ShapeKind::Sphere { center_m, radius_m },
            parry: SharedShape::ball(radius_m),
            link_from_parry: Pose::from_translation(convert::vec_from_point(&center_m)),
            bounding_center_m: center_m,
            bounding_radius_m: radius_m,
            inv_length_sq: 0.0,
        }
    }

    /// A capsule around the segment `a_m`–`b_m` (link frame).
    pub fn capsule(a_m: Point3<f64>, b_m: Point3<f64>, radius_m: f64) -> Self {
        Self {
            kind: ShapeKind::Capsule { a_m, b_m, radius_m },
            parry: SharedShape::capsule(
                convert::vec_from_point(&a_m),
                convert::vec_from_point(&b_m),
                radius_m,
            ),
            link_from_parry: Pose::IDENTITY,
            bounding_center_m: nalgebra::center(&a_m, &b_m),
            bounding_radius_m: radius_m + 0.5 * (b_m - a_m).norm(),
            inv_length_sq: inverse_or_zero((b_m - a_m).norm_squared()),
        }
    }

    /// A cylinder along the z axis of `link_from_shape`, of the given radius and full length.
    pub fn cylinder(link_from_shape: Isometry3<f64>, radius_m: f64, length_m: f64) -> Self {
        let half_length_m = 0.5 * length_m;
        Self {
            kind: ShapeKind::Cylinder {
                link_from_shape,
                radius_m,
                half_length_m,
            },
            parry: SharedShape::cylinder(half_length_m, radius_m),
            link_from_parry: convert::pose_from_isometry(&link_from_shape) * convert::y_to_z(),
            bounding_center_m: Point3::from(link_from_shape.translation.vector),
            bounding_radius_m: radius_m.hypot(half_length_m),
            inv_length_sq: 0.0,
        }
    }

    /// A box of full side lengths `size_m`, centred on the origin of `link_from_shape`.
    pub fn cuboid(link_from_shape: Isometry3<f64>, size_m: Vector3<f64>) -> Self {
        let h = size_m * 0.5;
        Self {
            kind: ShapeKind::Box {
                link_from_shape,
                half_extents_m: h,
            },
            parry: SharedShape::cuboid(h.x, h.y, h.z),
            link_from_parry: convert::pose_from_isometry(&link_from_shape),
            bounding_center_m: Point3::from(link_from_shape.translation.vector),
            bounding_radius_m: h.norm(),
            inv_length_sq: 0.0,
        }
    }

    /// The convex hull of `vertices_m` (in the frame `link_from_shape`), or `None` when the
    /// points are degenerate (fewer than 4, or all in a plane).
    pub fn convex_hull(
        link_from_shape: Isometry3<f64>,
        vertices_m: &[Point3<f64>],
    ) -> Option<Self> {
        let pts: Vec<_> = vertices_m.iter().map(convert::vec_from_point).collect();
        let parry = SharedShape::convex_hull(&pts)?;
        let num_vertices = parry.as_convex_polyhedron()?.points().len();
        let link_pts: Vec<Point3<f64>> = vertices_m.iter().map(|p| link_from_shape * p).collect();
        let (c, r) = bounding_sphere_of_points(&link_pts);
        Some(Self {
            kind: ShapeKind::ConvexHull {
                link_from_shape,
                num_vertices,
            },
            parry,
            link_from_parry: convert::pose_from_isometry(&link_from_shape),
            bounding_center_m: c,
            bounding_radius_m: r,
            inv_length_sq: 0.0,
        })
    }

    /// The shape's geometry.
    pub fn kind(&self) -> &ShapeKind {
        &self.kind
    }

    /// The same shape as a parry shape, placed in the link frame by [`Self::link_from_parry`].
    pub fn parry_shape(&self) -> &SharedShape {
        &self.parry
    }

    /// Pose of the parry shape in the link frame (parry cylinders run along y, URDF ones along z).
    pub fn link_from_parry(&self) -> &Pose {
        &self.link_from_parry
    }

    /// Centre of a sphere enclosing the shape, link frame.
    pub fn bounding_center_m(&self) -> Point3<f64> {
        self.bounding_center_m
    }

    /// Radius of a sphere enclosing the shape.
    pub fn bounding_radius_m(&self) -> f64 {
        self.bounding_radius_m
    }

    /// How far any point of the shape lies from the origin of a frame (`axis: None`) or from the
    /// line through that origin along the unit `axis`, the link placed by `frame_from_link`, m.
    ///
    /// An upper bound: exact for spheres, capsules and boxes (a distance from a point or a line
    /// is convex, so over a convex shape it peaks at a vertex, plus the radius of a rounded one),
    /// the bounding sphere's for convex hulls.
    pub fn max_distance_m(
        &self,
        frame_from_link: &Isometry3<f64>,
        axis: Option<&Vector3<f64>>,
    ) -> f64 {
        self.max_of_distance_m(|p| {
            let v = (frame_from_link * p).coords;
            match axis {
                None => v.norm(),
                Some(a) => (v - a * v.dot(a)).norm(),
            }
        })
    }

    /// An upper bound of `dist` over the shape, for `dist` the distance (m) from a convex set
    /// (a point, a line, a segment) to a point given in the link frame: exact for spheres,
    /// capsules and boxes (such a distance is convex, so over a convex shape it peaks at a
    /// vertex, plus the radius of a rounded one), the bounding sphere's for convex hulls.
    pub(crate) fn max_of_distance_m(&self, dist: impl Fn(&Point3<f64>) -> f64) -> f64 {
        match &self.kind {
            ShapeKind::Sphere { center_m, radius_m } => dist(center_m) + radius_m,
            ShapeKind::Capsule { a_m, b_m, radius_m } => dist(a_m).max(dist(b_m)) + radius_m,
            ShapeKind::Cylinder {
                link_from_shape,
                radius_m,
                half_length_m,
            } => {
                // each end disc lies within its radius of its centre
                let end = |z: f64| dist(&(link_from_shape * Point3::new(0.0, 0.0, z)));
                end(*half_length_m).max(end(-half_length_m)) + radius_m
            }
            ShapeKind::Box {
                link_from_shape,
                half_extents_m: h,
            } => (0..8)
                .map(|k| {
                    let sign = |bit: usize| if k & bit == 0 { 1.0 } else { -1.0 };
                    let corner = Point3::new(sign(1) * h.x, sign(2) * h.y, sign(4) * h.z);
                    dist(&(link_from_shape * corner))
                })
                .fold(0.0, f64::max),
            ShapeKind::ConvexHull { .. } => dist(&self.bounding_center_m) + self.bounding_radius_m,
        }
    }

    /// Signed distance from a point (link frame) to the solid shape; negative inside.
    ///
    /// Spheres and capsules (most robot models' shapes) are computed inline.
    #[inline(always)]
    pub fn signed_distance_to_point(&self, p: &Point3<f64>) -> f64 {
        match &self.kind {
            ShapeKind::Sphere { center_m, radius_m } => (p - center_m).norm() - radius_m,
            ShapeKind::Capsule { a_m, b_m, radius_m } => {
                let ab = b_m - a_m;
                let t = ((p - a_m).dot(&ab) * self.inv_length_sq).clamp(0.0, 1.0);
                (p - (a_m + ab * t)).norm() - radius_m
            }
            _ => self.signed_distance_other(p),
        }
    }

    /// [`Self::signed_distance_to_point`] of `L` points at once (`p[axis][lane]`, link frame):
    /// spheres, capsules and cylinders on vector lanes, other shapes lane by lane.
    #[inline(always)]
    pub(crate) fn signed_distance_lanes<const L: usize>(&self, p: &[Lanes<L>; 3]) -> Lanes<L> {
        match &self.kind {
            ShapeKind::Sphere {
                center_m: c,
                radius_m,
            } => std::array::from_fn(|k| {
                let (x, y, z) = (p[0][k] - c.x, p[1][k] - c.y, p[2][k] - c.z);
                (x * x + y * y + z * z).sqrt() - radius_m
            }),
            ShapeKind::Capsule { a_m, b_m, radius_m } => {
                let ab = b_m - a_m;
                std::array::from_fn(|k| {
                    let (x, y, z) = (p[0][k] - a_m.x, p[1][k] - a_m.y, p[2][k] - a_m.z);
                    let t = ((x * ab.x + y * ab.y + z * ab.z) * self.inv_length_sq).clamp(0.0, 1.0);
                    let (dx, dy, dz) = (x - ab.x * t, y - ab.y * t, z - ab.z * t);
                    (dx * dx + dy * dy + dz * dz).sqrt() - radius_m
                })
            }
            ShapeKind::Cylinder {
                link_from_shape,
                radius_m,
                half_length_m,
            } => {
                // the points in the cylinder's frame: R^T (p - t)
                let m = link_from_shape.rotation.to_rotation_matrix().into_inner();
                let t = link_from_shape.translation.vector;
                std::array::from_fn(|k| {
                    let (x, y, z) = (p[0][k] - t.x, p[1][k] - t.y, p[2][k] - t.z);
                    let lx = m[(0, 0)] * x + m[(1, 0)] * y + m[(2, 0)] * z;
                    let ly = m[(0, 1)] * x + m[(1, 1)] * y + m[(2, 1)] * z;
                    let lz = m[(0, 2)] * x + m[(1, 2)] * y + m[(2, 2)] * z;
                    let dx = (lx * lx + ly * ly).sqrt() - radius_m;
                    let dz = lz.abs() - half_length_m;
                    let (ox, oz) = (dx.max(0.0), dz.max(0.0));
                    dx.max(dz).min(0.0) + (ox * ox + oz * oz).sqrt()
                })
            }
            _ => std::array::from_fn(|k| {
                self.signed_distance_other(&Point3::new(p[0][k], p[1][k], p[2][k]))
            }),
        }
    }

    /// [`Self::signed_distance_to_point`] of the other shapes.
    #[inline(never)]
    fn signed_distance_other(&self, p: &Point3<f64>) -> f64 {
        match &self.kind {
            ShapeKind::Sphere { .. } | ShapeKind::Capsule { .. } => {
                self.signed_distance_to_point(p)
            }
            ShapeKind::Cylinder {
                link_from_shape,
                radius_m,
                half_length_m,
            } => {
                let l = link_from_shape.inverse_transform_point(p);
                // sqrt of the sum, not `hypot`: the inputs are metres (no overflow), and libm's
                // hypot costs several times more on this hot path.
                let dx = (l.x * l.x + l.y * l.y).sqrt() - radius_m;
                let dz = l.z.abs() - half_length_m;
                let (ox, oz) = (dx.max(0.0), dz.max(0.0));
                dx.max(dz).min(0.0) + (ox * ox + oz * oz).sqrt()
            }
            ShapeKind::Box {
                link_from_shape,
                half_extents_m,
            } => {
                let l = link_from_shape.inverse_transform_point(p);
                let q = l.coords.abs() - half_extents_m;
                let outside = q.sup(&Vector3::zeros()).norm();
                outside + q.max().min(0.0)
            }
            ShapeKind::ConvexHull { .. } => self.closest_parry(p).sdf,
        }
    }

    fn closest_parry(&self, p: &Point3<f64>) -> Closest {
        let proj =
            self.parry
                .project_point(&self.link_from_parry, convert::vec_from_point(p), false);
        let s = convert::point_from_vec(proj.point);
        let d = p - s;
        let len = d.norm();
        let (sdf, normal) = if len <= f64::EPSILON {
            (0.0, Vector3::z())
        } else if proj.is_inside {
            (-len, -d / len)
        } else {
            (len, d / len)
        };
        Closest {
            sdf,
            surface: s,
            normal,
        }
    }

    /// Signed distance, nearest surface point and outward normal for a point (link frame).
    pub(crate) fn closest(&self, p: &Point3<f64>) -> Closest {
        match &self.kind {
            ShapeKind::Sphere { center_m, radius_m } => {
                let d = p - center_m;
                let len = d.norm();
                let n = if len > 0.0 { d / len } else { Vector3::z() };
                Closest {
                    sdf: len - radius_m,
                    surface: center_m + n * *radius_m,
                    normal: n,
                }
            }
            ShapeKind::Capsule { a_m, b_m, radius_m } => {
                let ab = b_m - a_m;
                let t = ((p - a_m).dot(&ab) * self.inv_length_sq).clamp(0.0, 1.0);
                let q = a_m + ab * t;
                let d = p - q;
                let len = d.norm();
                let n = if len > 0.0 {
                    d / len
                } else {
                    any_perpendicular(&ab)
                };
                Closest {
                    sdf: len - radius_m,
                    surface: q + n * *radius_m,
                    normal: n,
                }
            }
            ShapeKind::Cylinder {
                link_from_shape,
                radius_m,
                half_length_m,
            } => {
                let l = link_from_shape.inverse_transform_point(p);
                let (r, h) = (*radius_m, *half_length_m);
                let rho = (l.x * l.x + l.y * l.y).sqrt();
                let radial = if rho > 0.0 {
                    Vector3::new(l.x / rho, l.y / rho, 0.0)
                } else {
                    Vector3::x()
                };
                let dx = rho - r;
                let dz = l.z.abs() - h;
                let zs = if l.z >= 0.0 { 1.0 } else { -1.0 };
                let (sdf, surface, normal) = if dx > 0.0 || dz > 0.0 {
                    let rc = rho.min(r);
                    let s = Point3::new(radial.x * rc, radial.y * rc, l.z.clamp(-h, h));
                    let d = l - s;
                    let len = d.norm();
                    let n = if len > 0.0 { d / len } else { radial };
                    (len, s, n)
                } else if dx > dz {
                    (dx, Point3::new(radial.x * r, radial.y * r, l.z), radial)
                } else {
                    (
                        dz,
                        Point3::new(l.x, l.y, zs * h),
                        Vector3::new(0.0, 0.0, zs),
                    )
                };
                Closest {
                    sdf,
                    surface: link_from_shape * surface,
                    normal: link_from_shape * normal,
                }
            }
            ShapeKind::Box {
                link_from_shape,
                half_extents_m,
            } => {
                let l = link_from_shape.inverse_transform_point(p);
                let h = half_extents_m;
                let q = l.coords.abs() - h;
                let (sdf, surface, normal) = if q.x > 0.0 || q.y > 0.0 || q.z > 0.0 {
                    let s = Point3::new(
                        l.x.clamp(-h.x, h.x),
                        l.y.clamp(-h.y, h.y),
                        l.z.clamp(-h.z, h.z),
                    );
                    let d = l - s;
                    let len = d.norm();
                    (len, s, d / len)
                } else {
                    let axis = q.imax();
                    let mut s = l;
                    let sign = if l[axis] >= 0.0 { 1.0 } else { -1.0 };
                    s[axis] = sign * h[axis];
                    let mut n = Vector3::zeros();
                    n[axis] = sign;
                    (q[axis], s, n)
                };
                Closest {
                    sdf,
                    surface: link_from_shape * surface,
                    normal: link_from_shape * normal,
                }
            }
            ShapeKind::ConvexHull { .. } => self.closest_parry(p),
        }
    }
}

/// A sphere (centre, radius) enclosing the points: centre of their bounding box.
pub(crate) fn bounding_sphere_of_points(points: &[Point3<f64>]) -> (Point3<f64>, f64) {
    let Some(first) = points.first() else {
        return (Point3::origin(), 0.0);
    };
    let (mut lo, mut hi) = (first.coords, first.coords);
    for p in points {
        lo = lo.inf(&p.coords);
        hi = hi.sup(&p.coords);
    }
    let c = Point3::from((lo + hi) * 0.5);
    let r = points.iter().map(|p| (p - c).norm()).fold(0.0, f64::max);
    (c, r)
}

/// A sphere enclosing several spheres `(centre, radius)`.
pub(crate) fn bounding_sphere_of_spheres(spheres: &[(Point3<f64>, f64)]) -> (Point3<f64>, f64) {
    let Some(first) = spheres.first() else {
        return (Point3::origin(), 0.0);
    };
    let r0 = Vector3::repeat(first.1);
    let (mut lo, mut hi) = (first.0.coords - r0, first.0.coords + r0);
    for (c, r) in spheres {
        let rv = Vector3::repeat(*r);
        lo = lo.inf(&(c.coords - rv));
        hi = hi.sup(&(c.coords + rv));
    }
    let center = Point3::from((lo + hi) * 0.5);
    let radius = spheres
        .iter()
        .map(|(c, r)| (c - center).norm() + r)
        .fold(0.0, f64::max);
    (center, radius)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The lanes give every shape's signed distance as the one-point query does, at points
    /// inside, outside and on every side.
    #[test]
    fn lanes_match_one_point_at_a_time() {
        let pose = Isometry3::new(Vector3::new(0.1, -0.2, 0.3), Vector3::new(0.4, -0.7, 0.2));
        let cube: Vec<Point3<f64>> = (0..8)
            .map(|k| Point3::new((k & 1) as f64, ((k >> 1) & 1) as f64, (k >> 2) as f64) * 0.2)
            .collect();
        let shapes = [
            CollisionShape::sphere(Point3::new(0.1, 0.0, -0.1), 0.15),
            CollisionShape::capsule(
                Point3::new(0.0, 0.0, 0.0),
                Point3::new(0.1, 0.3, -0.2),
                0.08,
            ),
            CollisionShape::capsule(Point3::new(0.1, 0.1, 0.1), Point3::new(0.1, 0.1, 0.1), 0.05),
            CollisionShape::cylinder(pose, 0.1, 0.4),
            CollisionShape::cuboid(pose, Vector3::new(0.2, 0.3, 0.1)),
            CollisionShape::convex_hull(pose, &cube).unwrap(),
        ];
        for shape in &shapes {
            for i in 0..300 {
                let p: [[f64; 4]; 3] = std::array::from_fn(|axis| {
                    std::array::from_fn(|k| 0.6 * ((7 * i + 3 * k + 11 * axis) as f64 * 0.37).sin())
                });
                let got = shape.signed_distance_lanes(&p);
                for k in 0..4 {
                    let want =
                        shape.signed_distance_to_point(&Point3::new(p[0][k], p[1][k], p[2][k]));
                    assert!(
                        (got[k] - want).abs() < 1e-12,
                        "{:?}: {} vs {want}",
                        shape.kind(),
                        got[k]
                    );
                }
            }
        }
    }
}
