//! [`RobotCollisionModel`]: a robot's collision shapes per link, and robot-vs-sphere queries.

use nalgebra::{Isometry3, Point3};
use parry3d_f64::math::Pose;
use parry3d_f64::query;
use parry3d_f64::shape::Ball;
use serde::{Deserialize, Serialize};
use veer_kinematics::{Geometry, Lanes, PoseLanes, Robot};

use crate::shape::{CollisionShape, bounding_sphere_of_spheres};
use crate::{CollisionError, Result, Sphere, convert, mesh};

/// What to do with a URDF `<mesh>` collision element.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum MeshHandling {
    /// Use the convex hull of the mesh's vertices (STL or OBJ files). Conservative: it encloses the mesh.
    #[default]
    ConvexHull,
    /// Refuse meshes with [`CollisionError::Unsupported`].
    Error,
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
}

impl Default for ModelOptions {
    fn default() -> Self {
        Self {
            merge_capsules: true,
            capsule_tolerance_m: 1e-6,
            mesh: MeshHandling::ConvexHull,
        }
    }
}

/// The collision shapes of one link, with a sphere enclosing them all.
#[derive(Debug, Clone)]
pub struct CollisionLink {
    name: String,
    shapes: Vec<CollisionShape>,
    bounding_center_m: Point3<f64>,
    bounding_radius_m: f64,
}

impl CollisionLink {
    /// Builds a link from shapes (link frame).
    pub fn new(name: impl Into<String>, shapes: Vec<CollisionShape>) -> Self {
        let spheres: Vec<_> = shapes
            .iter()
            .map(|s| (s.bounding_center_m(), s.bounding_radius_m()))
            .collect();
        let (c, r) = bounding_sphere_of_spheres(&spheres);
        Self {
            name: name.into(),
            shapes,
            bounding_center_m: c,
            bounding_radius_m: r,
        }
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

    /// Signed distance from a point in the link frame to the union of the shapes (`+inf` without shapes).
    #[inline]
    pub fn signed_distance_to_point(&self, p_link: &Point3<f64>) -> f64 {
        let mut best = f64::INFINITY;
        for s in &self.shapes {
            best = best.min(s.signed_distance_to_point(p_link));
        }
        best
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
}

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
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(CollisionError::Unsupported {
            link: link.to_string(),
            what: format!("{name} = {v}"),
            hint: "shape dimensions must be finite and non-negative",
        })
    }
}

impl RobotCollisionModel {
    /// Builds the model from the robot's URDF `<collision>` elements with default options.
    pub fn from_robot(robot: &Robot) -> Result<Self> {
        Self::from_robot_with(robot, &ModelOptions::default())
    }

    /// Builds the model from the robot's URDF `<collision>` elements.
    pub fn from_robot_with(robot: &Robot, options: &ModelOptions) -> Result<Self> {
        let mut links = Vec::with_capacity(robot.num_links());
        for link in robot.links() {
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
        Ok(Self::from_links(links))
    }

    /// Builds a model directly from links (index `i` must match the pose index `i` of the queries).
    pub fn from_links(links: Vec<CollisionLink>) -> Self {
        let active = (0..links.len())
            .filter(|&i| !links[i].shapes.is_empty())
            .collect();
        Self { links, active }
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
        let mut best: Option<(usize, usize, f64)> = None;
        for &l in &self.active {
            let link = &self.links[l];
            let p = poses[l].inverse_transform_point(&sphere.center_m);
            if let Some((_, _, d)) = best {
                if (p - link.bounding_center_m).norm() - link.bounding_radius_m >= d {
                    continue;
                }
            }
            for (k, s) in link.shapes.iter().enumerate() {
                let d = s.signed_distance_to_point(&p);
                if best.is_none_or(|(_, _, b)| d < b) {
                    best = Some((l, k, d));
                }
            }
        }
        Ok(best.map(|(l, k, _)| {
            let p = poses[l].inverse_transform_point(&sphere.center_m);
            let c = self.links[l].shapes[k].closest(&p);
            let n_world = poses[l] * c.normal;
            LinkDistance {
                link: l,
                signed_distance_m: c.sdf - sphere.radius_m,
                point_on_link_m: poses[l] * c.surface,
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
        let mut best = f64::INFINITY;
        for &l in &self.active {
            let link = &self.links[l];
            let pose = &poses[l];
            for s in spheres {
                let p = pose.inverse_transform_point(&s.center_m);
                let lb = (p - link.bounding_center_m).norm() - link.bounding_radius_m - s.radius_m;
                if lb >= best {
                    continue;
                }
                best = best.min(link.signed_distance_to_point(&p) - s.radius_m);
            }
        }
        best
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
        for (s, o) in spheres.iter().zip(out.iter_mut()) {
            let mut best = f64::INFINITY;
            for &l in &self.active {
                let link = &self.links[l];
                let p = poses[l].inverse_transform_point(&s.center_m);
                let lb = (p - link.bounding_center_m).norm() - link.bounding_radius_m - s.radius_m;
                if lb >= best {
                    continue;
                }
                best = best.min(link.signed_distance_to_point(&p) - s.radius_m);
            }
            *o = best;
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
        let mut best = [f64::INFINITY; L];
        for s in spheres {
            let p = pose.inverse_transform_point(&s.center_m);
            for shape in &self.links[l].shapes {
                let d = shape.signed_distance_lanes(&p);
                for k in 0..L {
                    best[k] = best[k].min(d[k] - s.radius_m);
                }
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
                if link.signed_distance_to_point(&p) - s.radius_m < margin_m {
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
        for s in &self.links[link].shapes {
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
            for s in &self.links[l].shapes {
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
                    if best.is_none_or(|b| c.dist < b.signed_distance_m) {
                        best = Some(LinkDistance {
                            link: l,
                            signed_distance_m: c.dist,
                            point_on_link_m: convert::point_from_vec(c.point1),
                            point_on_sphere_m: convert::point_from_vec(c.point2),
                        });
                    }
                }
            }
        }
        Ok(best)
    }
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
