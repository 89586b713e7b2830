//! Building a [`RobotCollisionModel`] from a robot's URDF `<collision>` elements, refined by
//! fitted hulls ([`ModelGeometry`]).

use std::sync::Arc;

use nalgebra::Point3;
use veer_kinematics::{Geometry, Robot};

use super::{CollisionLink, MeshHandling, ModelGeometry, ModelOptions, RobotCollisionModel};
use crate::obstacle::bounded;
use crate::shape::CollisionShape;
use crate::{CollisionError, HullSet, Result, mesh};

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
    /// Builds the model with default options: the built-in iiwa on its fitted hulls, a robot
    /// from a file on its URDF's own shapes ([`ModelGeometry::default_for`]).
    pub fn from_robot(robot: &Robot) -> Result<Self> {
        Self::from_robot_with(robot, &ModelOptions::default())
    }

    /// Builds the model from the robot's URDF `<collision>` elements and, for
    /// [`ModelGeometry::Fitted`] and [`ModelGeometry::ConvexHulls`], the built-in iiwa's fitted
    /// hulls ([`HullSet::kuka_iiwa`]), which the robot must match
    /// ([`Self::from_robot_with_hulls`]).
    ///
    /// Every shape must have an origin whose coordinates are finite and within
    /// [`crate::MAX_LENGTH_M`], and primitive dimensions that are positive, finite and at most
    /// [`crate::MAX_LENGTH_M`]; so must every (scaled) vertex of a mesh. Otherwise the result
    /// is [`CollisionError::Unsupported`] naming the link.
    pub fn from_robot_with(robot: &Robot, options: &ModelOptions) -> Result<Self> {
        let geometry = options
            .geometry
            .unwrap_or_else(|| ModelGeometry::default_for(robot));
        let links = urdf_links(robot, options)?;
        if !geometry.uses_hulls() {
            return Ok(Self::from_links(links));
        }
        let mut model = Self::with_hulls(robot, links, HullSet::kuka_iiwa(), geometry)?;
        model.builtin_hulls = true;
        Ok(model)
    }

    /// Builds the model from the robot's URDF `<collision>` elements refined by `hulls` (a
    /// user's own [`HullSet`], fitted with [`HullSet::fit`]): each link the set names gets its
    /// hull. With [`ModelGeometry::Fitted`], a link whose URDF gives meshes only (or nothing)
    /// gets a capsule enclosing its hull as the broad phase
    /// ([`crate::enclosing_capsule`]). `options.geometry` must be [`ModelGeometry::Fitted`] (also when `None`) or
    /// [`ModelGeometry::ConvexHulls`].
    ///
    /// The set must have been fitted for this robot: the same links, and joints with the same
    /// kinds, origins, axes and limits ([`HullSet::kinematics`]); otherwise
    /// [`CollisionError::HullsMismatch`] lists what differs.
    pub fn from_robot_with_hulls(
        robot: &Robot,
        options: &ModelOptions,
        hulls: &HullSet,
    ) -> Result<Self> {
        let geometry = options.geometry.unwrap_or(ModelGeometry::Fitted);
        if !geometry.uses_hulls() {
            return Err(CollisionError::InvalidChoice {
                what: "geometry",
                reason: "primitives use no hulls: build the model with from_robot_with".into(),
            });
        }
        Self::with_hulls(robot, urdf_links(robot, options)?, hulls, geometry)
    }

    fn with_hulls(
        robot: &Robot,
        mut links: Vec<CollisionLink>,
        hulls: &HullSet,
        geometry: ModelGeometry,
    ) -> Result<Self> {
        let differences = hulls.kinematics().differences(&robot.signature(), 8);
        if !differences.is_empty() {
            return Err(CollisionError::HullsMismatch {
                hulls: hulls.robot().to_string(),
                robot: robot.name().to_string(),
                differences,
            });
        }
        for link in links.iter_mut() {
            let Some(hull) = hulls.get(link.name()) else {
                continue;
            };
            *link = match geometry {
                ModelGeometry::Fitted => {
                    // meshes only (or nothing): a capsule around the hull is the broad phase
                    let primitives = !link.shapes.is_empty()
                        && link
                            .shapes
                            .iter()
                            .all(|s| !matches!(s.kind(), crate::ShapeKind::ConvexHull { .. }));
                    let shapes = if primitives {
                        std::mem::take(&mut link.shapes)
                    } else {
                        vec![crate::enclosing_capsule(&hull.vertices_m())]
                    };
                    CollisionLink::new(link.name.clone(), shapes).with_hull(Arc::clone(hull))
                }
                _ => CollisionLink::new(link.name.clone(), vec![hull.shape().clone()]),
            };
        }
        Ok(Self {
            geometry,
            ..Self::from_links(links)
        })
    }
}

/// Each link of `robot` with the shapes of its URDF `<collision>` elements.
fn urdf_links(robot: &Robot, options: &ModelOptions) -> Result<Vec<CollisionLink>> {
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
                        check_point(&link.name, || format!("a vertex of mesh `{filename}`"), v)?;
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
    Ok(links)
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
