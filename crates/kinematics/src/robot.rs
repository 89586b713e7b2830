//! The immutable robot model and its construction from URDF.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};

use crate::error::{KinematicsError, Result};
use crate::scan::{self, LimitAttrs, MAX_URDF_BYTES, Scan, ScannedJoint};
use crate::signature::KinematicSignature;

/// The built-in KUKA LBR iiwa 7 description (kinematics of PyBullet's `kuka_iiwa/model.urdf`,
/// primitive collision shapes).
pub const KUKA_IIWA_URDF: &str = include_str!("../assets/kuka_iiwa.urdf");

/// The largest magnitude of a length accepted from a URDF, m (1 km): each coordinate of a joint
/// or shape `<origin xyz>`, each primitive dimension, each prismatic position limit.
///
/// A link offset or a shape larger than a kilometre is a unit or typing error in any robot
/// description, and a bound keeps every product and sum in forward kinematics and distance
/// queries far from overflow (values near `1e308` would otherwise turn into `inf` and NaN
/// downstream). The collision crate bounds sphere obstacles by the same value.
pub const MAX_LENGTH_M: f64 = 1.0e3;

/// The most links (and so joints) a robot may have: 1,024. Real descriptions have fewer than a
/// hundred; the bound keeps the per-link tables of the crates downstream (pairs of links for
/// self-collision, an `n x n` matrix) small, whatever a file holds.
pub const MAX_LINKS: usize = 1024;

/// The kind of a joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// Rotation about the axis, within limits (rad).
    Revolute,
    /// Rotation about the axis without limits (rad).
    Continuous,
    /// Translation along the axis, within limits (m).
    Prismatic,
    /// No motion.
    Fixed,
}

impl JointKind {
    /// Whether the joint moves (revolute, continuous, prismatic).
    pub fn is_movable(self) -> bool {
        !matches!(self, JointKind::Fixed)
    }
}

/// A mimic relation: `q_joint = multiplier * q_leader + offset`.
#[derive(Debug, Clone, PartialEq)]
pub struct Mimic {
    /// Index of the leader joint in [`Robot::joints`].
    pub leader: usize,
    /// Multiplier (URDF default 1).
    pub multiplier: f64,
    /// Offset in rad or m (URDF default 0).
    pub offset: f64,
}

/// Position and velocity limits of a joint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    /// Lower position limit (rad or m); `-inf` for continuous joints.
    pub lower: f64,
    /// Upper position limit (rad or m); `+inf` for continuous joints.
    pub upper: f64,
    /// Velocity limit (rad/s or m/s); `inf` when the URDF gives none or `0` (read as "no limit",
    /// as MoveIt does).
    pub velocity: f64,
    /// Effort limit (N m or N), as in the URDF (`0` when omitted in URDF 1.0, `inf` in 1.2).
    pub effort: f64,
}

/// A joint of the tree.
#[derive(Debug, Clone)]
pub struct Joint {
    /// URDF name.
    pub name: String,
    /// Kind.
    pub kind: JointKind,
    /// Index of the parent link in [`Robot::links`].
    pub parent_link: usize,
    /// Index of the child link in [`Robot::links`].
    pub child_link: usize,
    /// `parent_from_joint` at zero joint value (URDF `<origin>`).
    pub parent_from_joint: Isometry3<f64>,
    /// Unit axis in the joint frame (URDF `<axis>`, default x).
    pub axis: Unit<Vector3<f64>>,
    /// Limits (continuous joints have infinite position limits).
    pub limits: JointLimits,
    /// Mimic relation, if the joint follows another.
    pub mimic: Option<Mimic>,
    /// Position in the movable-joint order, for independent movable joints.
    pub movable_index: Option<usize>,
}

/// A primitive or mesh shape, in its own frame.
#[derive(Debug, Clone, PartialEq)]
pub enum Geometry {
    /// A sphere centred on the origin.
    Sphere {
        /// Radius, m.
        radius_m: f64,
    },
    /// A box centred on the origin.
    Box {
        /// Full side lengths along x, y, z, m.
        size_m: Vector3<f64>,
    },
    /// A cylinder along z, centred on the origin.
    Cylinder {
        /// Radius, m.
        radius_m: f64,
        /// Length along z, m.
        length_m: f64,
    },
    /// A capsule along z, centred on the origin: a cylinder of `length_m` with hemispherical caps.
    Capsule {
        /// Radius, m.
        radius_m: f64,
        /// Length of the cylindrical part along z, m.
        length_m: f64,
    },
    /// A mesh file (path as written in the URDF; see [`Robot::source_dir`]).
    Mesh {
        /// File name or `package://` URI.
        filename: String,
        /// Scale along x, y, z.
        scale: Vector3<f64>,
    },
}

/// A shape attached to a link (URDF `<collision>` or `<visual>`).
#[derive(Debug, Clone)]
pub struct Shape {
    /// Optional URDF name.
    pub name: Option<String>,
    /// `link_from_shape` (URDF `<origin>`).
    pub link_from_shape: Isometry3<f64>,
    /// The geometry.
    pub geometry: Geometry,
}

/// A link of the tree.
#[derive(Debug, Clone)]
pub struct Link {
    /// URDF name.
    pub name: String,
    /// Index of the joint whose child this link is (`None` for the root).
    pub parent_joint: Option<usize>,
    /// Collision shapes, in the link frame.
    pub collisions: Vec<Shape>,
    /// Visual shapes, in the link frame.
    pub visuals: Vec<Shape>,
}

/// How a non-root link moves relative to its parent (the FK hot-path table).
#[derive(Debug, Clone, Copy)]
pub(crate) enum Motion {
    Fixed,
    /// Revolute about the joint frame's z axis (the common URDF convention), specialised.
    RevoluteZ {
        var: usize,
        multiplier: f64,
        offset: f64,
    },
    Revolute {
        axis: Unit<Vector3<f64>>,
        var: usize,
        multiplier: f64,
        offset: f64,
    },
    Prismatic {
        axis: Unit<Vector3<f64>>,
        var: usize,
        multiplier: f64,
        offset: f64,
    },
}

/// One row of the FK table: `world_from_link = world_from_parent * parent_from_joint * motion(q)`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct FkStep {
    pub(crate) parent: usize,
    pub(crate) parent_from_joint: Isometry3<f64>,
    pub(crate) motion: Motion,
}

/// An immutable kinematic tree loaded from URDF.
///
/// Links are stored parent-before-child, the root first, and the root's frame is the world
/// frame. The independent movable joints (revolute, continuous, prismatic, not mimic) form
/// the joint vector `q`, in the order they appear in the URDF document ([`Robot::movable_joint_names`]).
/// All computation goes through `&self`, so one `Robot` can be shared by many threads.
#[derive(Debug, Clone)]
pub struct Robot {
    name: String,
    links: Vec<Link>,
    joints: Vec<Joint>,
    movable: Vec<usize>,
    link_by_name: HashMap<String, usize>,
    joint_by_name: HashMap<String, usize>,
    /// `steps[i - 1]` computes link `i` (the root has no step).
    pub(crate) steps: Vec<FkStep>,
    source_dir: Option<PathBuf>,
    /// Made by [`Robot::kuka_iiwa`].
    builtin: bool,
}

impl Robot {
    /// The built-in KUKA LBR iiwa 7 (links `lbr_iiwa_link_0..7`, joints `lbr_iiwa_joint_1..7`).
    pub fn kuka_iiwa() -> Robot {
        // The asset is part of the crate and is tested; failing here would be a build defect.
        let robot =
            Robot::from_urdf_str(KUKA_IIWA_URDF).expect("the built-in KUKA iiwa URDF is valid");
        Robot {
            builtin: true,
            ..robot
        }
    }

    /// Whether this robot was made by [`Robot::kuka_iiwa`] (not read from a file, even one with
    /// the same content). Collision models of the built-in iiwa default to its fitted hulls;
    /// a robot from a file keeps the shapes its URDF gives unless asked otherwise.
    pub fn is_builtin_kuka_iiwa(&self) -> bool {
        self.builtin
    }

    /// What identifies the robot's kinematics: its links, and each joint's kind, links, origin,
    /// axis and limits ([`KinematicSignature`]).
    pub fn signature(&self) -> KinematicSignature {
        KinematicSignature::of(self)
    }

    /// Parses a URDF document.
    ///
    /// Before parsing, the text is checked against two bounds: at most [`MAX_URDF_BYTES`] bytes
    /// ([`KinematicsError::UrdfTooLarge`]) and elements nested at most [`MAX_URDF_DEPTH`] levels
    /// deep, `<robot>` being level 1 ([`KinematicsError::UrdfTooDeep`]); real URDFs nest fewer
    /// than 10. Then the model is validated as by [`Robot::from_urdf`], and every revolute and
    /// prismatic joint must have a `<limit>` element ([`KinematicsError::MissingLimit`]) whose
    /// written attributes are finite ([`KinematicsError::InvalidLimit`]).
    ///
    /// [`MAX_URDF_DEPTH`]: crate::MAX_URDF_DEPTH
    pub fn from_urdf_str(urdf: &str) -> Result<Robot> {
        Robot::parse(urdf, None)
    }

    /// Reads and parses a URDF file; relative mesh paths resolve against its folder.
    ///
    /// The same bounds and checks as [`Robot::from_urdf_str`] apply; a file longer than
    /// [`MAX_URDF_BYTES`] is refused before it is read.
    pub fn from_urdf_file(path: impl AsRef<Path>) -> Result<Robot> {
        use std::io::Read;
        let path = path.as_ref();
        let io = |source| KinematicsError::Io {
            path: path.to_path_buf(),
            source,
        };
        let file = std::fs::File::open(path).map_err(io)?;
        let bytes = file.metadata().map_err(io)?.len();
        if bytes > MAX_URDF_BYTES as u64 {
            return Err(KinematicsError::UrdfTooLarge {
                bytes,
                limit: MAX_URDF_BYTES,
            });
        }
        let mut text = String::new();
        // `take`: a file that grows while it is read still cannot exceed the bound by much.
        file.take(MAX_URDF_BYTES as u64 + 1)
            .read_to_string(&mut text)
            .map_err(io)?;
        Robot::parse(&text, path.parent().map(Path::to_path_buf))
    }

    fn parse(text: &str, source_dir: Option<PathBuf>) -> Result<Robot> {
        let facts = scan::scan(text)?;
        let parsed = urdf_rs::read_from_string(text)?;
        // The scan lists the root's `<joint>` children as urdf-rs does; should the two ever
        // disagree, the checks fall back to what the parsed document shows.
        let facts = (facts.joints.len() == parsed.joints.len()).then_some(&facts);
        build(&parsed, source_dir, facts)
    }

    /// Builds the model from an already parsed `urdf_rs::Robot`.
    ///
    /// Every value is validated: origins finite with coordinates within [`MAX_LENGTH_M`]
    /// ([`KinematicsError::NonFiniteValue`], [`KinematicsError::ValueOutOfRange`]), joint axes
    /// finite and non-zero ([`KinematicsError::ZeroAxis`]), limits finite, `lower <= upper`,
    /// effort and velocity `>= 0`, prismatic limits within [`MAX_LENGTH_M`]
    /// ([`KinematicsError::InvalidLimit`], [`KinematicsError::InvalidLimits`]), primitive sizes
    /// positive and within [`MAX_LENGTH_M`] ([`KinematicsError::InvalidGeometry`]).
    ///
    /// The parsed form cannot show what the text left out, so two checks are approximate
    /// here: a revolute or prismatic joint whose limit equals urdf-rs's default for a missing
    /// `<limit>` (all zeros) is taken as having none ([`KinematicsError::MissingLimit`]), and an
    /// infinite effort or velocity is taken as omitted (URDF 1.2), meaning no limit. The
    /// nesting bound of [`Robot::from_urdf_str`] is the parser's to enforce; prefer that
    /// function, which applies all of these checks to the text itself.
    pub fn from_urdf(urdf: &urdf_rs::Robot, source_dir: Option<PathBuf>) -> Result<Robot> {
        build(urdf, source_dir, None)
    }

    /// The robot's URDF name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Links, parent before child; `links()[0]` is the root.
    pub fn links(&self) -> &[Link] {
        &self.links
    }

    /// All joints, ordered by their child link.
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }

    /// Number of links.
    pub fn num_links(&self) -> usize {
        self.links.len()
    }

    /// Number of independent movable joints: the length of `q`.
    pub fn dof(&self) -> usize {
        self.movable.len()
    }

    /// Indices into [`Robot::joints`] of the independent movable joints, in `q` order.
    pub fn movable_joints(&self) -> &[usize] {
        &self.movable
    }

    /// Names of the independent movable joints, in `q` order.
    pub fn movable_joint_names(&self) -> Vec<&str> {
        self.movable
            .iter()
            .map(|&j| self.joints[j].name.as_str())
            .collect()
    }

    /// Limits of the independent movable joints, in `q` order.
    pub fn movable_limits(&self) -> impl ExactSizeIterator<Item = &JointLimits> + '_ {
        self.movable.iter().map(|&j| &self.joints[j].limits)
    }

    /// Index of a link by name.
    pub fn link_index(&self, name: &str) -> Result<usize> {
        self.link_by_name
            .get(name)
            .copied()
            .ok_or_else(|| KinematicsError::UnknownLink { name: name.into() })
    }

    /// Index of a joint by name (into [`Robot::joints`]).
    pub fn joint_index(&self, name: &str) -> Result<usize> {
        self.joint_by_name
            .get(name)
            .copied()
            .ok_or_else(|| KinematicsError::UnknownJoint { name: name.into() })
    }

    /// The last link of the tree (the end effector of a serial chain).
    pub fn last_link(&self) -> usize {
        self.links.len() - 1
    }

    /// Folder of the URDF file this robot was read from, for resolving relative mesh paths.
    pub fn source_dir(&self) -> Option<&Path> {
        self.source_dir.as_deref()
    }

    /// Ancestor links of `link` (the link itself first, the root last).
    pub fn chain_to_root(&self, link: usize) -> Result<Vec<usize>> {
        self.check_link(link)?;
        let mut out = vec![link];
        let mut l = link;
        while let Some(j) = self.links[l].parent_joint {
            l = self.joints[j].parent_link;
            out.push(l);
        }
        Ok(out)
    }

    pub(crate) fn check_link(&self, link: usize) -> Result<()> {
        if link < self.links.len() {
            Ok(())
        } else {
            Err(KinematicsError::LinkIndexOutOfRange {
                index: link,
                count: self.links.len(),
            })
        }
    }

    /// Checks that `q` has `dof()` finite entries.
    pub fn check_q(&self, q: &[f64]) -> Result<()> {
        if q.len() != self.movable.len() {
            return Err(KinematicsError::WrongLength {
                what: "q",
                expected: self.movable.len(),
                got: q.len(),
            });
        }
        if let Some((index, &value)) = q.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(KinematicsError::NonFiniteJoint { index, value });
        }
        Ok(())
    }
}

fn finite3(v: &[f64; 3], element: impl FnOnce() -> String) -> Result<Vector3<f64>> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(Vector3::new(v[0], v[1], v[2]))
    } else {
        Err(KinematicsError::NonFiniteValue { element: element() })
    }
}

/// A finite vector of lengths, each coordinate within [`MAX_LENGTH_M`].
fn length3(v: &[f64; 3], element: impl Fn() -> String) -> Result<Vector3<f64>> {
    let out = finite3(v, &element)?;
    match out.iter().find(|x| x.abs() > MAX_LENGTH_M) {
        Some(&value) => Err(KinematicsError::ValueOutOfRange {
            element: element(),
            value,
            limit: MAX_LENGTH_M,
        }),
        None => Ok(out),
    }
}

/// `v / |v|` without overflow or underflow: scaled by its largest coordinate first (`1e200
/// 1e200 0` has no representable norm); `None` for the zero vector.
fn unit_axis(v: Vector3<f64>) -> Option<Unit<Vector3<f64>>> {
    let m = v.amax();
    (m > 0.0 && m.is_finite()).then(|| Unit::new_normalize(v / m))
}

fn pose(p: &urdf_rs::Pose, element: impl Fn() -> String) -> Result<Isometry3<f64>> {
    let xyz = length3(&p.xyz.0, || format!("the origin xyz of {}", element()))?;
    let rpy = finite3(&p.rpy.0, || format!("the origin rpy of {}", element()))?;
    // URDF rpy: fixed axes x, y, z, i.e. R = Rz(yaw) Ry(pitch) Rx(roll).
    Ok(Isometry3::from_parts(
        Translation3::from(xyz),
        UnitQuaternion::from_euler_angles(rpy.x, rpy.y, rpy.z),
    ))
}

fn geometry(g: &urdf_rs::Geometry, link: &str) -> Result<Geometry> {
    let bad = |reason: String| KinematicsError::InvalidGeometry {
        link: link.into(),
        reason,
    };
    let size = |name: &str, v: f64| {
        if v.is_finite() && v > 0.0 && v <= MAX_LENGTH_M {
            Ok(v)
        } else {
            Err(bad(format!(
                "{name} = {v}; sizes must be positive, finite and at most {MAX_LENGTH_M} m"
            )))
        }
    };
    Ok(match g {
        urdf_rs::Geometry::Sphere { radius } => Geometry::Sphere {
            radius_m: size("sphere radius", *radius)?,
        },
        urdf_rs::Geometry::Box { size: s } => Geometry::Box {
            size_m: Vector3::new(
                size("box x", s.0[0])?,
                size("box y", s.0[1])?,
                size("box z", s.0[2])?,
            ),
        },
        urdf_rs::Geometry::Cylinder { radius, length } => Geometry::Cylinder {
            radius_m: size("cylinder radius", *radius)?,
            length_m: size("cylinder length", *length)?,
        },
        urdf_rs::Geometry::Capsule { radius, length } => Geometry::Capsule {
            radius_m: size("capsule radius", *radius)?,
            length_m: size("capsule length", *length)?,
        },
        urdf_rs::Geometry::Mesh { filename, scale } => {
            let s = scale.as_ref().map_or([1.0; 3], |s| s.0);
            Geometry::Mesh {
                filename: filename.clone(),
                scale: finite3(&s, || format!("mesh scale of link `{link}`"))?,
            }
        }
    })
}

fn shapes<'a>(
    items: impl Iterator<Item = (&'a Option<String>, &'a urdf_rs::Pose, &'a urdf_rs::Geometry)>,
    link: &str,
    what: &str,
) -> Result<Vec<Shape>> {
    items
        .map(|(name, origin, g)| {
            Ok(Shape {
                name: name.clone(),
                link_from_shape: pose(origin, || format!("a {what} shape of link `{link}`"))?,
                geometry: geometry(g, link)?,
            })
        })
        .collect()
}

/// `facts`: what [`scan::scan`] saw of the text, one entry per joint of `urdf` (`None` when
/// only the parsed form is known).
fn build(
    urdf: &urdf_rs::Robot,
    source_dir: Option<PathBuf>,
    facts: Option<&Scan>,
) -> Result<Robot> {
    if urdf.links.is_empty() {
        return Err(KinematicsError::NoLinks);
    }
    let elements = urdf.links.len().max(urdf.joints.len());
    if elements > MAX_LINKS {
        return Err(KinematicsError::TooManyLinks {
            links: elements,
            limit: MAX_LINKS,
        });
    }
    // Names, in document order.
    let mut doc_link: HashMap<&str, usize> = HashMap::new();
    for (i, l) in urdf.links.iter().enumerate() {
        if doc_link.insert(l.name.as_str(), i).is_some() {
            return Err(KinematicsError::DuplicateName {
                element: "link",
                name: l.name.clone(),
            });
        }
    }
    let mut doc_joint: HashMap<&str, usize> = HashMap::new();
    let mut parent_of: Vec<Option<usize>> = vec![None; urdf.links.len()]; // doc link -> doc joint
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); urdf.links.len()]; // doc link -> doc joints
    for (ji, j) in urdf.joints.iter().enumerate() {
        if doc_joint.insert(j.name.as_str(), ji).is_some() {
            return Err(KinematicsError::DuplicateName {
                element: "joint",
                name: j.name.clone(),
            });
        }
        let lookup = |link: &str| {
            doc_link
                .get(link)
                .copied()
                .ok_or_else(|| KinematicsError::JointLinkMissing {
                    joint: j.name.clone(),
                    link: link.into(),
                })
        };
        let p = lookup(&j.parent.link)?;
        let c = lookup(&j.child.link)?;
        if parent_of[c].replace(ji).is_some() {
            return Err(KinematicsError::MultipleParents {
                link: j.child.link.clone(),
            });
        }
        children[p].push(ji);
    }
    // One root, every link reachable from it (breadth first: parent before child).
    let roots: Vec<usize> = (0..urdf.links.len())
        .filter(|&l| parent_of[l].is_none())
        .collect();
    let mut order = Vec::with_capacity(urdf.links.len());
    if roots.len() == 1 {
        order.push(roots[0]);
        let mut head = 0;
        while head < order.len() {
            let l = order[head];
            head += 1;
            for &ji in &children[l] {
                let c = doc_link[urdf.joints[ji].child.link.as_str()];
                order.push(c);
            }
        }
    }
    if roots.len() != 1 || order.len() != urdf.links.len() {
        let mut reached = vec![false; urdf.links.len()];
        for &l in &order {
            reached[l] = true;
        }
        return Err(KinematicsError::NotATree {
            roots: roots.iter().map(|&l| urdf.links[l].name.clone()).collect(),
            unreachable: (0..urdf.links.len())
                .filter(|&l| !reached[l] && !roots.contains(&l))
                .map(|l| urdf.links[l].name.clone())
                .collect(),
        });
    }
    let mut new_link = vec![0; urdf.links.len()];
    for (new, &doc) in order.iter().enumerate() {
        new_link[doc] = new;
    }

    // Joints ordered by child link; independent movable joints numbered in document order.
    let mut new_joint = vec![usize::MAX; urdf.joints.len()];
    for (new, &doc) in order.iter().skip(1).enumerate() {
        new_joint[parent_of[doc].unwrap_or_default()] = new;
    }
    let mut movable_doc = Vec::new();
    for (ji, j) in urdf.joints.iter().enumerate() {
        let kind = joint_kind(j)?;
        if kind.is_movable() && j.mimic.is_none() {
            movable_doc.push(ji);
        }
    }
    let mut joints: Vec<Option<Joint>> = vec![None; urdf.joints.len()];
    for (ji, j) in urdf.joints.iter().enumerate() {
        let kind = joint_kind(j)?;
        let element = || format!("joint `{}`", j.name);
        let axis_v = finite3(&j.axis.xyz.0, || format!("the axis of joint `{}`", j.name))?;
        let axis = match unit_axis(axis_v) {
            Some(a) => a,
            None if kind == JointKind::Fixed => Vector3::x_axis(),
            None => {
                return Err(KinematicsError::ZeroAxis {
                    joint: j.name.clone(),
                });
            }
        };
        let limits = joint_limits(j, kind, facts.map(|f| f.joints[ji]))?;
        let mimic = match (&j.mimic, kind.is_movable()) {
            (Some(m), true) => {
                let leader_doc = *doc_joint.get(m.joint.as_str()).ok_or_else(|| {
                    KinematicsError::MissingMimicLeader {
                        joint: j.name.clone(),
                        leader: m.joint.clone(),
                    }
                })?;
                if !movable_doc.contains(&leader_doc) {
                    return Err(KinematicsError::MimicLeaderNotIndependent {
                        joint: j.name.clone(),
                        leader: m.joint.clone(),
                    });
                }
                let multiplier = m.multiplier.unwrap_or(1.0);
                let offset = m.offset.unwrap_or(0.0);
                if !multiplier.is_finite() || !offset.is_finite() {
                    return Err(KinematicsError::NonFiniteValue {
                        element: format!("mimic of joint `{}`", j.name),
                    });
                }
                Some(Mimic {
                    leader: new_joint[leader_doc],
                    multiplier,
                    offset,
                })
            }
            _ => None,
        };
        joints[new_joint[ji]] = Some(Joint {
            name: j.name.clone(),
            kind,
            parent_link: new_link[doc_link[j.parent.link.as_str()]],
            child_link: new_link[doc_link[j.child.link.as_str()]],
            parent_from_joint: pose(&j.origin, element)?,
            axis,
            limits,
            mimic,
            movable_index: movable_doc.iter().position(|&d| d == ji),
        });
    }
    let joints: Vec<Joint> = joints.into_iter().flatten().collect();
    let movable: Vec<usize> = movable_doc.iter().map(|&d| new_joint[d]).collect();

    let mut links = Vec::with_capacity(order.len());
    for &doc in &order {
        let l = &urdf.links[doc];
        links.push(Link {
            name: l.name.clone(),
            parent_joint: parent_of[doc].map(|ji| new_joint[ji]),
            collisions: shapes(
                l.collision
                    .iter()
                    .map(|c| (&c.name, &c.origin, &c.geometry)),
                &l.name,
                "collision",
            )?,
            visuals: shapes(
                l.visual.iter().map(|v| (&v.name, &v.origin, &v.geometry)),
                &l.name,
                "visual",
            )?,
        });
    }

    let steps = joints
        .iter()
        .map(|j| {
            let (var, multiplier, offset) = match &j.mimic {
                Some(m) => (
                    joints[m.leader].movable_index.unwrap_or_default(),
                    m.multiplier,
                    m.offset,
                ),
                None => (j.movable_index.unwrap_or_default(), 1.0, 0.0),
            };
            let motion = match j.kind {
                JointKind::Fixed => Motion::Fixed,
                JointKind::Revolute | JointKind::Continuous
                    if j.axis.into_inner() == Vector3::z() =>
                {
                    Motion::RevoluteZ {
                        var,
                        multiplier,
                        offset,
                    }
                }
                JointKind::Revolute | JointKind::Continuous => Motion::Revolute {
                    axis: j.axis,
                    var,
                    multiplier,
                    offset,
                },
                JointKind::Prismatic => Motion::Prismatic {
                    axis: j.axis,
                    var,
                    multiplier,
                    offset,
                },
            };
            FkStep {
                parent: j.parent_link,
                parent_from_joint: j.parent_from_joint,
                motion,
            }
        })
        .collect();

    Ok(Robot {
        name: urdf.name.clone(),
        link_by_name: links
            .iter()
            .enumerate()
            .map(|(i, l)| (l.name.clone(), i))
            .collect(),
        joint_by_name: joints
            .iter()
            .enumerate()
            .map(|(i, j)| (j.name.clone(), i))
            .collect(),
        links,
        joints,
        movable,
        steps,
        source_dir,
        builtin: false,
    })
}

fn joint_kind(j: &urdf_rs::Joint) -> Result<JointKind> {
    use urdf_rs::JointType as T;
    let unsupported = |kind| KinematicsError::UnsupportedJoint {
        joint: j.name.clone(),
        kind,
    };
    match j.joint_type {
        T::Revolute => Ok(JointKind::Revolute),
        T::Continuous => Ok(JointKind::Continuous),
        T::Prismatic => Ok(JointKind::Prismatic),
        T::Fixed => Ok(JointKind::Fixed),
        T::Floating => Err(unsupported("floating")),
        T::Planar => Err(unsupported("planar")),
        T::Spherical => Err(unsupported("spherical")),
    }
}

/// The joint's limits, validated. `raw`: what the text showed of its `<limit>` (see
/// [`Robot::from_urdf`] for what is assumed without it).
fn joint_limits(
    j: &urdf_rs::Joint,
    kind: JointKind,
    raw: Option<ScannedJoint>,
) -> Result<JointLimits> {
    let l = &j.limit;
    let bounded = matches!(kind, JointKind::Revolute | JointKind::Prismatic);
    let limit = match raw {
        Some(r) => r.limit,
        // urdf-rs gives a missing `<limit>` its default, all zeros; infinite values are what it
        // writes for omitted attributes of URDF 1.2.
        None => (*l != urdf_rs::JointLimit::default()).then_some(LimitAttrs {
            lower: l.lower != f64::NEG_INFINITY,
            upper: l.upper != f64::INFINITY,
            effort: l.effort != f64::INFINITY,
            velocity: l.velocity != f64::INFINITY,
        }),
    };
    let kind_name = if kind == JointKind::Prismatic {
        "prismatic"
    } else {
        "revolute"
    };
    if kind == JointKind::Fixed {
        return Ok(JointLimits {
            lower: f64::NEG_INFINITY,
            upper: f64::INFINITY,
            velocity: f64::INFINITY,
            effort: 0.0,
        });
    }
    let Some(written) = limit else {
        if bounded {
            return Err(KinematicsError::MissingLimit {
                joint: j.name.clone(),
                kind: kind_name,
            });
        }
        // A continuous joint without `<limit>`.
        return Ok(JointLimits {
            lower: f64::NEG_INFINITY,
            upper: f64::INFINITY,
            velocity: f64::INFINITY,
            effort: l.effort,
        });
    };
    let invalid = |attribute, value, reason| KinematicsError::InvalidLimit {
        joint: j.name.clone(),
        attribute,
        value,
        reason,
    };
    // Every number written must be finite; effort and velocity are magnitudes.
    for (attribute, value, is_written, magnitude) in [
        ("lower", l.lower, written.lower, false),
        ("upper", l.upper, written.upper, false),
        ("effort", l.effort, written.effort, true),
        ("velocity", l.velocity, written.velocity, true),
    ] {
        if value.is_nan() || (is_written && !value.is_finite()) {
            return Err(invalid(attribute, value, "must be a finite number"));
        }
        if magnitude && value < 0.0 {
            return Err(invalid(attribute, value, "must be >= 0"));
        }
    }
    let (lower, upper) = if bounded {
        for (attribute, value) in [("lower", l.lower), ("upper", l.upper)] {
            if !value.is_finite() {
                // Omitted in URDF 1.2, which reads as unbounded.
                return Err(invalid(
                    attribute,
                    value,
                    "revolute and prismatic joints need finite position limits (a continuous joint has none)",
                ));
            }
            if kind == JointKind::Prismatic && value.abs() > MAX_LENGTH_M {
                return Err(invalid(
                    attribute,
                    value,
                    "prismatic limits must be within MAX_LENGTH_M (1000 m)",
                ));
            }
        }
        if l.lower > l.upper {
            return Err(KinematicsError::InvalidLimits {
                joint: j.name.clone(),
                lower: l.lower,
                upper: l.upper,
            });
        }
        (l.lower, l.upper)
    } else {
        (f64::NEG_INFINITY, f64::INFINITY)
    };
    Ok(JointLimits {
        lower,
        upper,
        // 0 reads as "no limit"; infinite only where omitted (URDF 1.2).
        velocity: if l.velocity > 0.0 {
            l.velocity
        } else {
            f64::INFINITY
        },
        effort: l.effort,
    })
}
