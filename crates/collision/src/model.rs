//! [`RobotCollisionModel`]: a robot's collision shapes per link, and robot-vs-sphere queries.

use nalgebra::{Isometry3, Point3, Vector3};
use parry3d_f64::math::Pose;
use parry3d_f64::query;
use parry3d_f64::shape::Ball;
use serde::{Deserialize, Serialize};
use veer_kinematics::{Geometry, Lanes, PoseLanes, Robot};

use std::sync::Arc;

use crate::obstacle::bounded;
use crate::shape::{CollisionShape, bounding_sphere_of_spheres};
use crate::{CollisionError, HullSet, LinkHull, Result, Sphere, convert, mesh};

/// Most active links the nearest-link search orders by their enclosing capsules (on the stack).
const NEAREST_FIRST_MAX: usize = 16;

/// How much the search lowers a world-frame capsule bound to keep it below the link-frame
/// distance despite rounding (about 1e-15 m), m.
const BOUND_MARGIN_M: f64 = 1e-9;

/// Per active link, a world-frame capsule segment (start, start to end): see
/// [`RobotCollisionModel::world_capsules`].
type WorldCapsules = [(Point3<f64>, Vector3<f64>); NEAREST_FIRST_MAX];

mod clear;
pub use clear::{DECIDE_EPS_M, SphereSet};

/// What to do with a URDF `<mesh>` collision element.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum MeshHandling {
    /// Use the convex hull of the mesh's vertices (STL or OBJ files). Conservative: it encloses the mesh.
    #[default]
    ConvexHull,
    /// Refuse meshes with [`CollisionError::Unsupported`].
    Error,
}

/// Which geometry a model gives the links that have fitted hull data ([`HullSet::kuka_iiwa`]:
/// the built-in iiwa, recognised by its link names and primitives).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ModelGeometry {
    /// The URDF's primitives bound the distance from below, and so do the fitted hull's support
    /// planes; the larger bound wins. Link pairs whose primitives come close are decided on the
    /// hulls (parry). Conservative, and within millimetres of the meshes. The default.
    #[default]
    Fitted,
    /// The URDF's primitives only (closed form; enclosing, centimetres loose on the iiwa).
    Primitives,
    /// The fitted convex hulls only, through parry's GJK (exact, slower).
    ConvexHulls,
}

/// How a [`RobotCollisionModel`] is built from a URDF.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ModelOptions {
    /// Recognise a `<cylinder>` with two `<sphere>`s of the same radius on its end faces as one
    /// capsule (default `true`). The capsule's signed distance differs from the minimum over the
    /// three primitives only for points inside the cylinder nearer a flat face than the wall.
    pub merge_capsules: bool,
    /// Tolerance for recognising a capsule: sphere centres and radii within this of the
    /// cylinder's end-face centres and radius, m (default 1e-6).
    pub capsule_tolerance_m: f64,
    /// What to do with meshes (default: convex hull).
    pub mesh: MeshHandling,
    /// Fitted hulls or primitives, where fitted data exists (default: fitted).
    pub geometry: ModelGeometry,
}

impl Default for ModelOptions {
    fn default() -> Self {
        Self {
            merge_capsules: true,
            capsule_tolerance_m: 1e-6,
            mesh: MeshHandling::ConvexHull,
            geometry: ModelGeometry::Fitted,
        }
    }
}

/// The collision shapes of one link, with a sphere enclosing them all, and optionally the
/// fitted hull that refines them ([`ModelGeometry::Fitted`]).
#[derive(Debug, Clone)]
pub struct CollisionLink {
    name: String,
    shapes: Vec<CollisionShape>,
    bounding_center_m: Point3<f64>,
    bounding_radius_m: f64,
    hull: Option<Arc<LinkHull>>,
    /// How far the hull pokes out of the shapes (m, 0 when they enclose it): their distances
    /// are lowered by it, so that they stay lower bounds of the hull's.
    hull_excess_m: f64,
    /// A capsule enclosing the shapes (segment ends, link frame), grown by the hull's excess
    /// like the bounding sphere: a tighter bound than the sphere for elongated links
    /// ([`RobotCollisionModel::clear_of_unchecked`]).
    capsule_m: [Point3<f64>; 2],
    /// Its radius, m.
    capsule_radius_m: f64,
}

/// A capsule enclosing `shapes`: along the longest capsule or cylinder among them, its radius
/// the farthest any shape reaches from that segment; the bounding sphere (`center`, `radius`)
/// as a capsule of zero length where that is no narrower.
fn enclosing_capsule(
    shapes: &[CollisionShape],
    center: Point3<f64>,
    radius: f64,
) -> ([Point3<f64>; 2], f64) {
    use crate::ShapeKind;
    let axis = |s: &CollisionShape| match s.kind() {
        ShapeKind::Capsule { a_m, b_m, .. } => Some([*a_m, *b_m]),
        ShapeKind::Cylinder {
            link_from_shape,
            half_length_m,
            ..
        } => Some([
            link_from_shape * Point3::new(0.0, 0.0, -half_length_m),
            link_from_shape * Point3::new(0.0, 0.0, *half_length_m),
        ]),
        _ => None,
    };
    let Some([a, b]) = shapes
        .iter()
        .filter_map(axis)
        .max_by(|x, y| (x[1] - x[0]).norm().total_cmp(&(y[1] - y[0]).norm()))
    else {
        return ([center; 2], radius);
    };
    let ab = b - a;
    let reach = shapes
        .iter()
        .map(|s| s.max_of_distance_m(|p| clear::point_segment_distance(p, &a, &ab)))
        .fold(0.0, f64::max);
    let reach = reach * (1.0 + 1e-12) + 1e-12;
    if reach < radius {
        ([a, b], reach)
    } else {
        ([center; 2], radius)
    }
}

impl CollisionLink {
    /// Builds a link from shapes (link frame).
    pub fn new(name: impl Into<String>, shapes: Vec<CollisionShape>) -> Self {
        let spheres: Vec<_> = shapes
            .iter()
            .map(|s| (s.bounding_center_m(), s.bounding_radius_m()))
            .collect();
        let (c, r) = bounding_sphere_of_spheres(&spheres);
        let (capsule_m, capsule_radius_m) = enclosing_capsule(&shapes, c, r);
        Self {
            name: name.into(),
            shapes,
            bounding_center_m: c,
            bounding_radius_m: r,
            hull: None,
            hull_excess_m: 0.0,
            capsule_m,
            capsule_radius_m,
        }
    }

    /// The link refined by a fitted hull: its shapes must enclose the hull (they remain the
    /// broad phase and a lower bound; see [`ModelGeometry::Fitted`]).
    pub fn with_hull(mut self, hull: Arc<LinkHull>) -> Self {
        self.hull_excess_m = hull
            .vertices_m()
            .iter()
            .map(|v| {
                self.shapes
                    .iter()
                    .map(|s| s.signed_distance_to_point(v))
                    .fold(f64::INFINITY, f64::min)
            })
            .fold(0.0, f64::max);
        self.bounding_radius_m += self.hull_excess_m;
        self.capsule_radius_m += self.hull_excess_m;
        self.hull = Some(hull);
        self
    }

    /// How far the fitted hull pokes out of the shapes, m (0 without a hull).
    pub(crate) fn hull_excess_m(&self) -> f64 {
        self.hull_excess_m
    }

    /// The shapes parry's queries use: the fitted hull where there is one, else the shapes.
    fn parry_shapes(&self) -> &[CollisionShape] {
        match &self.hull {
            Some(h) => std::slice::from_ref(h.shape()),
            None => &self.shapes,
        }
    }

    /// The fitted hull refining the shapes, if any.
    pub fn hull(&self) -> Option<&LinkHull> {
        self.hull.as_deref()
    }

    /// The link's name (as in the URDF).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The link's shapes (empty for links without collision geometry).
    pub fn shapes(&self) -> &[CollisionShape] {
        &self.shapes
    }

    /// Centre of a sphere enclosing all shapes, link frame.
    pub fn bounding_center_m(&self) -> Point3<f64> {
        self.bounding_center_m
    }

    /// Radius of a sphere enclosing all shapes (0 for a link without shapes).
    pub fn bounding_radius_m(&self) -> f64 {
        self.bounding_radius_m
    }

    /// Signed distance from a point in the link frame to the union of the shapes (`+inf` without
    /// shapes), raised to the fitted hull's support-plane bound where there is one: a lower
    /// bound of the distance to the hull, exact on its faces.
    #[inline]
    pub fn signed_distance_to_point(&self, p_link: &Point3<f64>) -> f64 {
        self.signed_distance_refined_below(p_link, f64::INFINITY)
    }

    /// [`Self::signed_distance_to_point`], with the hull consulted only when the shapes' distance
    /// is below `refine_below` (above it, the shapes' lower bound is returned).
    #[inline]
    pub(crate) fn signed_distance_refined_below(
        &self,
        p_link: &Point3<f64>,
        refine_below: f64,
    ) -> f64 {
        let mut best = f64::INFINITY;
        for s in &self.shapes {
            best = best.min(s.signed_distance_to_point(p_link));
        }
        match &self.hull {
            Some(h) if best < refine_below => h.lower_bound(p_link, best - self.hull_excess_m),
            _ => best - self.hull_excess_m,
        }
    }
}

/// Distance between one link and one sphere, with witness points (world frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkDistance {
    /// Index of the link (same as in [`Robot::links`]).
    pub link: usize,
    /// Signed distance between the link's surface and the sphere's surface, m: negative when they
    /// overlap (then minus the penetration depth).
    pub signed_distance_m: f64,
    /// Witness point on the link's surface, world frame.
    pub point_on_link_m: Point3<f64>,
    /// Witness point on the sphere's surface, world frame.
    pub point_on_sphere_m: Point3<f64>,
}

/// A robot's collision geometry, one [`CollisionLink`] per robot link.
///
/// Queries take the world poses of all links (`world_from_link`, as written by
/// [`Robot::fk`]), so they compose with any forward kinematics and run on many threads.
#[derive(Debug, Clone)]
pub struct RobotCollisionModel {
    links: Vec<CollisionLink>,
    active: Vec<usize>,
    fitted_iiwa: bool,
    /// Whether every shape's signed distance is closed-form (no mesh hull through parry's
    /// iterative projection): the bounds of [`Self::clear_of_unchecked`] need it.
    closed_form: bool,
}

/// The certified motion check consults a link's fitted hull when its primitives come closer to
/// a sphere than this (m); farther away their looser bound costs it little.
const LANE_REFINE_BELOW_M: f64 = 0.05;

/// Prediction distance passed to parry so that it always reports a contact (m).
const PARRY_PREDICTION_M: f64 = 1.0e6;

pub(crate) fn check_poses(poses: &[Isometry3<f64>], n: usize) -> Result<()> {
    if poses.len() != n {
        return Err(CollisionError::WrongLength {
            what: "link poses",
            expected: n,
            got: poses.len(),
        });
    }
    for (link, p) in poses.iter().enumerate() {
        let t = &p.translation.vector;
        let q = p.rotation.quaternion();
        if !(t.x.is_finite()
            && t.y.is_finite()
            && t.z.is_finite()
            && q.i.is_finite()
            && q.j.is_finite()
            && q.k.is_finite()
            && q.w.is_finite())
        {
            return Err(CollisionError::NonFinitePose { link });
        }
    }
    Ok(())
}

pub(crate) fn check_spheres(spheres: &[Sphere]) -> Result<()> {
    for (index, s) in spheres.iter().enumerate() {
        s.check(index)?;
    }
    Ok(())
}

fn check_dim(link: &str, name: &'static str, v: f64) -> Result<()> {
    if v > 0.0 && bounded(v) {
        Ok(())
    } else {
        Err(CollisionError::Unsupported {
            link: link.to_string(),
            what: format!("{name} = {v}"),
            hint: "shape dimensions must be positive, finite and at most MAX_LENGTH_M (1000 m)",
        })
    }
}

/// Checks that a point (a shape's origin, a mesh vertex) is finite and within [`MAX_LENGTH_M`]
/// of the link frame's origin in every coordinate.
///
/// [`MAX_LENGTH_M`]: crate::MAX_LENGTH_M
fn check_point(link: &str, what: impl FnOnce() -> String, p: &Point3<f64>) -> Result<()> {
    if p.iter().all(|v| bounded(*v)) {
        Ok(())
    } else {
        Err(CollisionError::Unsupported {
            link: link.to_string(),
            what: format!("{} at {:?}", what(), [p.x, p.y, p.z]),
            hint: "coordinates must be finite and within MAX_LENGTH_M (1000 m)",
        })
    }
}

impl RobotCollisionModel {
    /// Builds the model from the robot's URDF `<collision>` elements with default options.
    pub fn from_robot(robot: &Robot) -> Result<Self> {
        Self::from_robot_with(robot, &ModelOptions::default())
    }

    /// Builds the model from the robot's URDF `<collision>` elements.
    ///
    /// Every shape must have an origin whose coordinates are finite and within
    /// [`crate::MAX_LENGTH_M`], and primitive dimensions that are positive, finite and at most
    /// [`crate::MAX_LENGTH_M`]; so must every (scaled) vertex of a mesh. Otherwise the result
    /// is [`CollisionError::Unsupported`] naming the link.
    pub fn from_robot_with(robot: &Robot, options: &ModelOptions) -> Result<Self> {
        let mut links = Vec::with_capacity(robot.num_links());
        for link in robot.links() {
            for s in &link.collisions {
                check_point(
                    &link.name,
                    || "a collision origin".into(),
                    &Point3::from(s.link_from_shape.translation.vector),
                )?;
            }
            let mut shapes = Vec::new();
            let mut used = vec![false; link.collisions.len()];
            if options.merge_capsules {
                merge_capsules(link, options.capsule_tolerance_m, &mut used, &mut shapes)?;
            }
            for (i, s) in link.collisions.iter().enumerate() {
                if used[i] {
                    continue;
                }
                let iso = s.link_from_shape;
                let shape = match &s.geometry {
                    Geometry::Sphere { radius_m } => {
                        check_dim(&link.name, "sphere radius", *radius_m)?;
                        CollisionShape::sphere(Point3::from(iso.translation.vector), *radius_m)
                    }
                    Geometry::Box { size_m } => {
                        for v in size_m.iter() {
                            check_dim(&link.name, "box size", *v)?;
                        }
                        CollisionShape::cuboid(iso, *size_m)
                    }
                    Geometry::Cylinder { radius_m, length_m } => {
                        check_dim(&link.name, "cylinder radius", *radius_m)?;
                        check_dim(&link.name, "cylinder length", *length_m)?;
                        CollisionShape::cylinder(iso, *radius_m, *length_m)
                    }
                    Geometry::Capsule { radius_m, length_m } => {
                        check_dim(&link.name, "capsule radius", *radius_m)?;
                        check_dim(&link.name, "capsule length", *length_m)?;
                        let h = 0.5 * length_m;
                        CollisionShape::capsule(
                            iso * Point3::new(0.0, 0.0, -h),
                            iso * Point3::new(0.0, 0.0, h),
                            *radius_m,
                        )
                    }
                    Geometry::Mesh { filename, scale } => {
                        if options.mesh == MeshHandling::Error {
                            return Err(CollisionError::Unsupported {
                                link: link.name.clone(),
                                what: format!("mesh `{filename}`"),
                                hint: "set ModelOptions::mesh = MeshHandling::ConvexHull, or replace the mesh with primitives",
                            });
                        }
                        let path = mesh::resolve(&link.name, filename, robot.source_dir())?;
                        let verts: Vec<Point3<f64>> = mesh::read_vertices(&link.name, &path)?
                            .into_iter()
                            .map(|p| Point3::from(p.coords.component_mul(scale)))
                            .collect();
                        for v in &verts {
                            check_point(
                                &link.name,
                                || format!("a vertex of mesh `{filename}`"),
                                v,
                            )?;
                        }
                        CollisionShape::convex_hull(iso, &verts).ok_or_else(|| {
                            CollisionError::Unsupported {
                                link: link.name.clone(),
                                what: format!("mesh `{filename}` has a degenerate convex hull"),
                                hint: "a mesh needs at least four vertices not in one plane; use a primitive instead",
                            }
                        })?
                    }
                };
                shapes.push(shape);
            }
            links.push(CollisionLink::new(link.name.clone(), shapes));
        }
        let fitted_iiwa = options.geometry != ModelGeometry::Primitives
            && attach_fitted(&mut links, options.geometry)? == links.len()
            && links.len() == HullSet::kuka_iiwa().links().len();
        Ok(Self {
            fitted_iiwa,
            ..Self::from_links(links)
        })
    }

    /// Builds a model directly from links (index `i` must match the pose index `i` of the queries).
    pub fn from_links(links: Vec<CollisionLink>) -> Self {
        let active = (0..links.len())
            .filter(|&i| !links[i].shapes.is_empty())
            .collect();
        let closed_form = links
            .iter()
            .flat_map(|l| &l.shapes)
            .all(|s| !matches!(s.kind(), crate::ShapeKind::ConvexHull { .. }));
        Self {
            links,
            active,
            fitted_iiwa: false,
            closed_form,
        }
    }

    /// Whether this is the built-in iiwa on its fitted hulls (every link recognised), which
    /// [`crate::ArmChecker`] gives its derived allowed-collision matrix.
    pub fn is_fitted_iiwa(&self) -> bool {
        self.fitted_iiwa
    }

    /// All links, in robot order (some may have no shapes).
    pub fn links(&self) -> &[CollisionLink] {
        &self.links
    }

    /// Number of links (the length the pose slices must have).
    pub fn num_links(&self) -> usize {
        self.links.len()
    }

    /// Indices of the links that have at least one shape.
    pub fn active_links(&self) -> &[usize] {
        &self.active
    }

    /// Index of the link called `name`.
    pub fn link_index(&self, name: &str) -> Result<usize> {
        self.links
            .iter()
            .position(|l| l.name == name)
            .ok_or_else(|| CollisionError::UnknownLink(name.to_string()))
    }

    fn check_link(&self, link: usize) -> Result<()> {
        if link < self.links.len() {
            Ok(())
        } else {
            Err(CollisionError::LinkOutOfRange {
                index: link,
                num_links: self.links.len(),
            })
        }
    }

    /// Signed distance between link `link` and a sphere (closed form), m; `+inf` for a link without shapes.
    pub fn link_signed_distance(
        &self,
        poses: &[Isometry3<f64>],
        link: usize,
        sphere: &Sphere,
    ) -> Result<f64> {
        check_poses(poses, self.links.len())?;
        self.check_link(link)?;
        sphere.check(0)?;
        let p = poses[link].inverse_transform_point(&sphere.center_m);
        Ok(self.links[link].signed_distance_to_point(&p) - sphere.radius_m)
    }

    /// Signed distance of every link to a sphere (closed form), written to `out` (one per link, m).
    pub fn link_distances(
        &self,
        poses: &[Isometry3<f64>],
        sphere: &Sphere,
        out: &mut [f64],
    ) -> Result<()> {
        check_poses(poses, self.links.len())?;
        sphere.check(0)?;
        if out.len() != self.links.len() {
            return Err(CollisionError::WrongLength {
                what: "out",
                expected: self.links.len(),
                got: out.len(),
            });
        }
        for (i, (link, o)) in self.links.iter().zip(out.iter_mut()).enumerate() {
            let p = poses[i].inverse_transform_point(&sphere.center_m);
            *o = link.signed_distance_to_point(&p) - sphere.radius_m;
        }
        Ok(())
    }

    /// The link nearest to a sphere, with the signed distance and witness points (closed form).
    ///
    /// Returns `None` when no link has a shape.
    pub fn closest(
        &self,
        poses: &[Isometry3<f64>],
        sphere: &Sphere,
    ) -> Result<Option<LinkDistance>> {
        check_poses(poses, self.links.len())?;
        sphere.check(0)?;
        let mut best: Option<(usize, f64)> = None;
        for &l in &self.active {
            let link = &self.links[l];
            let p = poses[l].inverse_transform_point(&sphere.center_m);
            let bound = best.map_or(f64::INFINITY, |(_, d)| d);
            if (p - link.bounding_center_m).norm() - link.bounding_radius_m >= bound {
                continue;
            }
            let d = link.signed_distance_refined_below(&p, bound);
            if d < bound {
                best = Some((l, d));
            }
        }
        Ok(best.map(|(l, sdf)| {
            let link = &self.links[l];
            let p = poses[l].inverse_transform_point(&sphere.center_m);
            // the witness of whichever bound gave the distance: a support plane, or a shape
            let (surface, normal) = match link.hull() {
                Some(h) if sdf > link.signed_distance_refined_below(&p, f64::NEG_INFINITY) => {
                    let (v, n) = h.lower_bound_witness(&p);
                    (p - n * v, n)
                }
                _ => {
                    let c = link
                        .shapes
                        .iter()
                        .map(|s| s.closest(&p))
                        .min_by(|a, b| a.sdf.total_cmp(&b.sdf))
                        .unwrap_or(crate::shape::Closest {
                            sdf,
                            surface: p,
                            normal: nalgebra::Vector3::z(),
                        });
                    (c.surface, c.normal)
                }
            };
            let n_world = poses[l] * normal;
            LinkDistance {
                link: l,
                signed_distance_m: sdf - sphere.radius_m,
                point_on_link_m: poses[l] * surface,
                point_on_sphere_m: sphere.center_m - n_world * sphere.radius_m,
            }
        }))
    }

    /// Minimum signed distance between the arm and any of `spheres`, m (`+inf` when there is
    /// nothing to compare). Bounding spheres skip links that cannot be nearer than the best so far.
    pub fn min_signed_distance(&self, poses: &[Isometry3<f64>], spheres: &[Sphere]) -> Result<f64> {
        check_poses(poses, self.links.len())?;
        check_spheres(spheres)?;
        Ok(self.min_signed_distance_unchecked(poses, spheres))
    }

    /// [`Self::min_signed_distance`] without validating the inputs (they must be finite and of the right length).
    #[inline]
    pub fn min_signed_distance_unchecked(
        &self,
        poses: &[Isometry3<f64>],
        spheres: &[Sphere],
    ) -> f64 {
        let capsules = self.world_capsules(poses);
        spheres.iter().fold(f64::INFINITY, |best, s| {
            self.sphere_min_below(poses, &capsules, s, best)
        })
    }

    /// For each sphere `i`, the minimum signed distance between the arm and it, written to `out[i]` (m).
    pub fn per_sphere_min_signed_distance(
        &self,
        poses: &[Isometry3<f64>],
        spheres: &[Sphere],
        out: &mut [f64],
    ) -> Result<()> {
        check_poses(poses, self.links.len())?;
        check_spheres(spheres)?;
        if out.len() != spheres.len() {
            return Err(CollisionError::WrongLength {
                what: "out",
                expected: spheres.len(),
                got: out.len(),
            });
        }
        self.per_sphere_min_signed_distance_unchecked(poses, spheres, out);
        Ok(())
    }

    /// [`Self::per_sphere_min_signed_distance`] without validation (`out.len() >= spheres.len()`).
    #[inline]
    pub fn per_sphere_min_signed_distance_unchecked(
        &self,
        poses: &[Isometry3<f64>],
        spheres: &[Sphere],
        out: &mut [f64],
    ) {
        let capsules = self.world_capsules(poses);
        for (s, o) in spheres.iter().zip(out.iter_mut()) {
            *o = self.sphere_min_below(poses, &capsules, s, f64::INFINITY);
        }
    }

    /// The world-frame enclosing capsules (segment start, segment) of the first
    /// [`NEAREST_FIRST_MAX`] active links, shared by the spheres of one query.
    #[inline]
    fn world_capsules(&self, poses: &[Isometry3<f64>]) -> WorldCapsules {
        let mut c = [(Point3::origin(), Vector3::zeros()); NEAREST_FIRST_MAX];
        for (c, &l) in c.iter_mut().zip(&self.active) {
            let [a, b] = self.links[l].capsule_m;
            let a = poses[l] * a;
            *c = (a, poses[l] * b - a);
        }
        c
    }

    /// The arm's minimum signed distance to sphere `s`, or `best` when nothing is nearer (m):
    /// exactly the least over the active links of their values (the primitives' distance, raised
    /// by the fitted hull's bounds where there is one).
    ///
    /// The links are visited nearest enclosing capsule first (world frame, `capsules`), and the
    /// search stops at the first whose capsule is no nearer than the best so far: the capsule
    /// encloses the primitives, grown by the hull's excess, so a link's value is never below its
    /// bound. Usually one or two links are evaluated. With more active links than
    /// [`NEAREST_FIRST_MAX`], the rest are visited in order after them.
    #[inline]
    fn sphere_min_below(
        &self,
        poses: &[Isometry3<f64>],
        capsules: &WorldCapsules,
        s: &Sphere,
        mut best: f64,
    ) -> f64 {
        let n = self.active.len().min(NEAREST_FIRST_MAX);
        let mut bound = [f64::INFINITY; NEAREST_FIRST_MAX];
        for ((b, (a, ab)), &l) in bound.iter_mut().zip(capsules).zip(&self.active[..n]) {
            // the world-frame bound differs from the link frame's by rounding: lowered by a
            // margin far above it, it stays a lower bound
            *b = clear::point_segment_distance(&s.center_m, a, ab)
                - self.links[l].capsule_radius_m
                - s.radius_m
                - BOUND_MARGIN_M;
        }
        loop {
            let (i, b) = bound[..n]
                .iter()
                .enumerate()
                .fold(
                    (0, f64::INFINITY),
                    |a, (i, &b)| if b < a.1 { (i, b) } else { a },
                );
            if b >= best {
                break;
            }
            bound[i] = f64::INFINITY;
            best = self.link_value_below(poses, self.active[i], s, best);
        }
        for &l in &self.active[n..] {
            let link = &self.links[l];
            let p = poses[l].inverse_transform_point(&s.center_m);
            if (p - link.bounding_center_m).norm() - link.bounding_radius_m - s.radius_m < best {
                best = self.link_value_below(poses, l, s, best);
            }
        }
        best
    }

    /// The least of `best` and link `l`'s value for sphere `s` (m). The value is at least the
    /// primitives' distance lowered by the hull's excess (`d`), and the hull's map is consulted
    /// only where its planes' bound is below `best`: neither step can change the least.
    #[inline]
    fn link_value_below(&self, poses: &[Isometry3<f64>], l: usize, s: &Sphere, best: f64) -> f64 {
        let link = &self.links[l];
        let p = poses[l].inverse_transform_point(&s.center_m);
        let d = link.signed_distance_refined_below(&p, f64::NEG_INFINITY) - s.radius_m;
        if d >= best {
            return best;
        }
        match &link.hull {
            None => d,
            Some(h) => {
                let known = d + s.radius_m;
                let b = h.planes_bound(&p, known);
                if b - s.radius_m < best {
                    best.min(h.map_bound(&p, known, b) - s.radius_m)
                } else {
                    best
                }
            }
        }
    }

    /// Minimum signed distance of link `l` to any of `spheres` (m) in each of `L` poses of it
    /// (`+inf` without shapes or spheres).
    #[inline(always)]
    pub(crate) fn link_min_lanes<const L: usize>(
        &self,
        pose: &PoseLanes<L>,
        l: usize,
        spheres: &[Sphere],
    ) -> Lanes<L> {
        let link = &self.links[l];
        let mut best = [f64::INFINITY; L];
        for s in spheres {
            let p = pose.inverse_transform_point(&s.center_m);
            let mut d = [f64::INFINITY; L];
            for shape in &link.shapes {
                let ds = shape.signed_distance_lanes(&p);
                for k in 0..L {
                    d[k] = d[k].min(ds[k]);
                }
            }
            if let Some(h) = &link.hull {
                for d in d.iter_mut() {
                    *d -= link.hull_excess_m;
                }
                if (0..L).any(|k| d[k] - s.radius_m < LANE_REFINE_BELOW_M) {
                    d = h.lower_bound_lanes(&p, &d);
                }
            }
            for k in 0..L {
                best[k] = best[k].min(d[k] - s.radius_m);
            }
        }
        best
    }

    /// The paper's collision rule (eq. 11): is the minimum signed distance to any sphere below `margin_m`?
    ///
    /// Stops at the first link and sphere closer than the margin.
    pub fn in_collision(
        &self,
        poses: &[Isometry3<f64>],
        spheres: &[Sphere],
        margin_m: f64,
    ) -> Result<bool> {
        check_poses(poses, self.links.len())?;
        check_spheres(spheres)?;
        if !margin_m.is_finite() {
            return Err(CollisionError::InvalidParameter {
                name: "margin_m",
                value: margin_m,
                reason: "must be finite",
            });
        }
        for &l in &self.active {
            let link = &self.links[l];
            for s in spheres {
                let p = poses[l].inverse_transform_point(&s.center_m);
                let lb = (p - link.bounding_center_m).norm() - link.bounding_radius_m - s.radius_m;
                if lb >= margin_m {
                    continue;
                }
                if link.signed_distance_refined_below(&p, margin_m + s.radius_m) - s.radius_m
                    < margin_m
                {
                    return Ok(true);
                }
            }
        }
        Ok(false)
    }

    /// Signed distance between link `link` and a sphere through parry's generic query dispatch
    /// (`parry3d_f64::query::contact`), for any shape parry supports.
    pub fn link_signed_distance_parry(
        &self,
        poses: &[Isometry3<f64>],
        link: usize,
        sphere: &Sphere,
    ) -> Result<f64> {
        check_poses(poses, self.links.len())?;
        self.check_link(link)?;
        sphere.check(0)?;
        let world_from_link = convert::pose_from_isometry(&poses[link]);
        let ball = Ball::new(sphere.radius_m);
        let ball_pose = Pose::from_translation(convert::vec_from_point(&sphere.center_m));
        let mut best = f64::INFINITY;
        for s in self.links[link].parry_shapes() {
            let pose = world_from_link * *s.link_from_parry();
            let c = query::contact(
                &pose,
                s.parry_shape().as_ref(),
                &ball_pose,
                &ball,
                PARRY_PREDICTION_M,
            )
            .map_err(|_| CollisionError::ParryUnsupported)?;
            if let Some(c) = c {
                best = best.min(c.dist);
            }
        }
        Ok(best)
    }

    /// The nearest link to a sphere through parry's generic dispatch, with witness points.
    pub fn closest_parry(
        &self,
        poses: &[Isometry3<f64>],
        sphere: &Sphere,
    ) -> Result<Option<LinkDistance>> {
        check_poses(poses, self.links.len())?;
        sphere.check(0)?;
        let ball = Ball::new(sphere.radius_m);
        let ball_pose = Pose::from_translation(convert::vec_from_point(&sphere.center_m));
        let mut best: Option<LinkDistance> = None;
        for &l in &self.active {
            let world_from_link = convert::pose_from_isometry(&poses[l]);
            for s in self.links[l].parry_shapes() {
                let pose = world_from_link * *s.link_from_parry();
                let c = query::contact(
                    &pose,
                    s.parry_shape().as_ref(),
                    &ball_pose,
                    &ball,
                    PARRY_PREDICTION_M,
                )
                .map_err(|_| CollisionError::ParryUnsupported)?;
                if let Some(c) = c
                    && best.is_none_or(|b| c.dist < b.signed_distance_m)
                {
                    best = Some(LinkDistance {
                        link: l,
                        signed_distance_m: c.dist,
                        point_on_link_m: convert::point_from_vec(c.point1),
                        point_on_sphere_m: convert::point_from_vec(c.point2),
                    });
                }
            }
        }
        Ok(best)
    }
}

/// Gives the links of the built-in iiwa their fitted hulls ([`HullSet::kuka_iiwa`]): a link is
/// recognised by its name and by primitives equal to the built-in ones (a changed link, a tool on
/// the flange, keeps its own shapes).
fn attach_fitted(links: &mut [CollisionLink], geometry: ModelGeometry) -> Result<usize> {
    static BUILTIN: std::sync::OnceLock<Vec<CollisionLink>> = std::sync::OnceLock::new();
    let builtin = match BUILTIN.get() {
        Some(b) => b,
        None => {
            let primitives = ModelOptions {
                geometry: ModelGeometry::Primitives,
                ..ModelOptions::default()
            };
            let m = RobotCollisionModel::from_robot_with(&Robot::kuka_iiwa(), &primitives)?;
            BUILTIN.get_or_init(|| m.links)
        }
    };
    let set = HullSet::kuka_iiwa();
    // the built-in links with their hulls, built once per process (`with_hull` measures how
    // far the primitives reach beyond the hull, thousands of exact distances)
    static FITTED: std::sync::OnceLock<Vec<Option<CollisionLink>>> = std::sync::OnceLock::new();
    let fitted = FITTED.get_or_init(|| {
        builtin
            .iter()
            .map(|b| {
                set.get(&b.name)
                    .map(|h| b.clone().with_hull(Arc::new(h.clone())))
            })
            .collect()
    });
    let mut matched = 0;
    for link in links.iter_mut() {
        let Some(k) = builtin.iter().position(|b| b.name == link.name) else {
            continue;
        };
        let (Some(hull), Some(with_hull), reference) =
            (set.get(&link.name), &fitted[k], &builtin[k])
        else {
            continue;
        };
        let same = link.shapes.len() == reference.shapes.len()
            && link
                .shapes
                .iter()
                .zip(&reference.shapes)
                .all(|(a, b)| a.kind() == b.kind());
        if !same {
            continue;
        }
        *link = match geometry {
            ModelGeometry::Fitted => with_hull.clone(),
            ModelGeometry::ConvexHulls => {
                CollisionLink::new(link.name.clone(), vec![hull.shape().clone()])
            }
            ModelGeometry::Primitives => continue,
        };
        matched += 1;
    }
    Ok(matched)
}

/// Recognises cylinder + two end spheres of the same radius as one capsule.
fn merge_capsules(
    link: &veer_kinematics::Link,
    tol: f64,
    used: &mut [bool],
    shapes: &mut Vec<CollisionShape>,
) -> Result<()> {
    let cols = &link.collisions;
    for (i, c) in cols.iter().enumerate() {
        let Geometry::Cylinder { radius_m, length_m } = c.geometry else {
            continue;
        };
        if used[i] {
            continue;
        }
        let h = 0.5 * length_m;
        let ends = [
            c.link_from_shape * Point3::new(0.0, 0.0, -h),
            c.link_from_shape * Point3::new(0.0, 0.0, h),
        ];
        let mut found = [None, None];
        for (e, end) in ends.iter().enumerate() {
            for (j, s) in cols.iter().enumerate() {
                if used[j] || j == i || found.contains(&Some(j)) {
                    continue;
                }
                if let Geometry::Sphere { radius_m: rs } = s.geometry {
                    let centre = Point3::from(s.link_from_shape.translation.vector);
                    if (rs - radius_m).abs() <= tol && (centre - end).norm() <= tol {
                        found[e] = Some(j);
                        break;
                    }
                }
            }
        }
        if let [Some(a), Some(b)] = found {
            check_dim(&link.name, "capsule radius", radius_m)?;
            used[i] = true;
            used[a] = true;
            used[b] = true;
            let pa = Point3::from(cols[a].link_from_shape.translation.vector);
            let pb = Point3::from(cols[b].link_from_shape.translation.vector);
            shapes.push(CollisionShape::capsule(pa, pb, radius_m));
        }
    }
    Ok(())
}
