//! [`RobotCollisionModel`]: a robot's collision shapes per link, and robot-vs-sphere queries:
//! built from a URDF in `build`, closed-form queries in `queries`, parry's in `parry`, threshold
//! decisions on bounds in `clear`, how fast links move in `rates`.

use nalgebra::{Isometry3, Point3};
use serde::{Deserialize, Serialize};
use veer_kinematics::Robot;

use std::sync::Arc;

use crate::shape::{CollisionShape, bounding_sphere_of_spheres};
use crate::{CollisionError, LinkHull, Result, Sphere};

mod build;
mod clear;
mod parry;
mod queries;
mod rates;
pub use clear::{DECIDE_EPS_M, SphereSet};
pub(crate) use rates::displacement_rates;

/// What to do with a URDF `<mesh>` collision element.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum MeshHandling {
    /// Use the convex hull of the mesh's vertices (STL or OBJ files). Conservative: it encloses the mesh.
    #[default]
    ConvexHull,
    /// Refuse meshes with [`CollisionError::Unsupported`].
    Error,
}

/// Which geometry decides a model's distances.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ModelGeometry {
    /// The URDF's shapes as the broad phase and a lower bound, raised to the fitted hulls'
    /// support-plane and support-map bounds; link pairs whose shapes come close are decided on
    /// the hulls (parry). Conservative, and within millimetres of the meshes the hulls were
    /// fitted to. Needs a [`HullSet`](crate::HullSet) for the robot.
    Fitted,
    /// The URDF's own collision elements only: primitives in closed form, meshes as their
    /// convex hulls ([`MeshHandling`]).
    Primitives,
    /// The fitted convex hulls only, through parry's GJK (exact, slower). Needs a [`HullSet`](crate::HullSet).
    #[serde(rename = "hulls", alias = "convex_hulls")]
    ConvexHulls,
}

impl ModelGeometry {
    /// Every geometry, in the order the command lines list them.
    pub const ALL: [ModelGeometry; 3] = [
        ModelGeometry::Fitted,
        ModelGeometry::Primitives,
        ModelGeometry::ConvexHulls,
    ];

    /// What a model of `robot` gets when no geometry is asked for: [`Self::Fitted`] for the
    /// built-in iiwa ([`Robot::kuka_iiwa`], with [`HullSet::kuka_iiwa`](crate::HullSet::kuka_iiwa)), [`Self::Primitives`]
    /// (the file's own shapes) for any robot read from a URDF.
    pub fn default_for(robot: &Robot) -> Self {
        if robot.is_builtin_kuka_iiwa() {
            ModelGeometry::Fitted
        } else {
            ModelGeometry::Primitives
        }
    }

    /// The name configuration files and command lines use: `fitted`, `primitives`, `hulls`.
    pub fn name(self) -> &'static str {
        match self {
            ModelGeometry::Fitted => "fitted",
            ModelGeometry::Primitives => "primitives",
            ModelGeometry::ConvexHulls => "hulls",
        }
    }

    /// Whether the geometry needs fitted hulls.
    pub fn uses_hulls(self) -> bool {
        self != ModelGeometry::Primitives
    }
}

impl std::fmt::Display for ModelGeometry {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for ModelGeometry {
    type Err = CollisionError;

    /// `fitted`, `primitives`, or `hulls` (also `convex_hulls`).
    fn from_str(s: &str) -> Result<Self> {
        match s.to_ascii_lowercase().replace('-', "_").as_str() {
            "fitted" => Ok(ModelGeometry::Fitted),
            "primitives" => Ok(ModelGeometry::Primitives),
            "hulls" | "convex_hulls" => Ok(ModelGeometry::ConvexHulls),
            _ => Err(CollisionError::InvalidChoice {
                what: "geometry",
                reason: format!("unknown geometry {s:?}: use fitted, primitives or hulls"),
            }),
        }
    }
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
    /// The geometry; `None` (the default) takes the robot's own
    /// ([`ModelGeometry::default_for`]): fitted for the built-in iiwa, primitives for a file.
    pub geometry: Option<ModelGeometry>,
}

impl Default for ModelOptions {
    fn default() -> Self {
        Self {
            merge_capsules: true,
            capsule_tolerance_m: 1e-6,
            mesh: MeshHandling::ConvexHull,
            geometry: None,
        }
    }
}

impl ModelOptions {
    /// The default options with `geometry`.
    pub fn with_geometry(geometry: ModelGeometry) -> Self {
        Self {
            geometry: Some(geometry),
            ..Self::default()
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
    geometry: ModelGeometry,
    /// Built on [`HullSet::kuka_iiwa`](crate::HullSet::kuka_iiwa) (so the iiwa's derived allowed-collision matrix applies).
    builtin_hulls: bool,
    /// Whether every shape's signed distance is closed-form (no mesh hull through parry's
    /// iterative projection): the bounds of [`Self::clear_of_unchecked`] need it.
    closed_form: bool,
}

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

impl RobotCollisionModel {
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
            geometry: ModelGeometry::Primitives,
            builtin_hulls: false,
            closed_form,
        }
    }

    /// The geometry the model was built with ([`ModelGeometry::Primitives`] for
    /// [`Self::from_links`]).
    pub fn geometry(&self) -> ModelGeometry {
        self.geometry
    }

    /// Whether the model carries the built-in iiwa's fitted hulls ([`HullSet::kuka_iiwa`](crate::HullSet::kuka_iiwa)), for
    /// which [`crate::ArmChecker`] uses the derived allowed-collision matrix
    /// ([`crate::AllowedCollisionMatrix::kuka_iiwa`]).
    pub fn uses_builtin_hulls(&self) -> bool {
        self.builtin_hulls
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
}
