//! Self-collision between links, filtered by an allowed-collision matrix.

use nalgebra::{Isometry3, Point3};
use parry3d_f64::query;
use veer_kinematics::{KinematicSignature, Robot};

use crate::model::check_poses;
use crate::shape::{CollisionShape, ShapeKind};
use crate::{CollisionError, Result, RobotCollisionModel, convert};

/// Which link pairs are allowed to touch (and so are never checked for self-collision).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AllowedCollisionMatrix {
    n: usize,
    allowed: Vec<bool>,
}

impl AllowedCollisionMatrix {
    /// No pair allowed: every pair of distinct links is checked.
    pub fn none(num_links: usize) -> Self {
        Self {
            n: num_links,
            allowed: vec![false; num_links * num_links],
        }
    }

    /// Pairs joined by a joint (parent and child link) allowed, as their shapes usually overlap;
    /// so is a link with its nearest ancestor that has collision shapes, across links without
    /// any (a flange frame between a wrist and a hand), as MoveIt's setup assistant does.
    pub fn adjacent(robot: &Robot) -> Self {
        let mut m = Self::none(robot.num_links());
        let links = robot.links();
        for j in robot.joints() {
            m.set(j.parent_link, j.child_link, true);
            let mut parent = j.parent_link;
            while links[parent].collisions.is_empty() {
                let Some(up) = links[parent].parent_joint else {
                    break;
                };
                parent = robot.joints()[up].parent_link;
                m.set(parent, j.child_link, true);
            }
        }
        m
    }

    /// Number of links.
    pub fn num_links(&self) -> usize {
        self.n
    }

    /// Derives the matrix as MoveIt's setup assistant does: joint-adjacent pairs are allowed,
    /// and so is every other pair of links that never came within `clearance_m` of each other in
    /// `samples` configurations drawn uniformly within the joint limits (`seed`). Returns the
    /// matrix and each pair's smallest sampled signed distance.
    pub fn derive(
        robot: &Robot,
        model: &RobotCollisionModel,
        samples: usize,
        seed: u64,
        clearance_m: f64,
    ) -> Result<(Self, Vec<PairReach>)> {
        let mut m = Self::adjacent(robot);
        let act = model.active_links().to_vec();
        let mut reach = Vec::new();
        for (i, &a) in act.iter().enumerate() {
            for &b in &act[i + 1..] {
                if !m.is_allowed(a, b) {
                    reach.push(PairReach {
                        link_a: model.links()[a].name().to_string(),
                        link_b: model.links()[b].name().to_string(),
                        min_distance_m: f64::INFINITY,
                        allowed: false,
                    });
                }
            }
        }
        let mut rng = crate::hull::SplitMix::new(seed);
        let limits: Vec<(f64, f64)> = robot
            .movable_limits()
            .map(|l| {
                (
                    l.lower.max(-std::f64::consts::PI),
                    l.upper.min(std::f64::consts::PI),
                )
            })
            .collect();
        let mut poses = vec![Isometry3::identity(); robot.num_links()];
        let mut q = vec![0.0; limits.len()];
        for _ in 0..samples {
            for (v, (lo, hi)) in q.iter_mut().zip(&limits) {
                *v = lo + (hi - lo) * rng.next_f64();
            }
            robot.fk(&q, &mut poses)?;
            for r in reach.iter_mut() {
                let (a, b) = (model.link_index(&r.link_a)?, model.link_index(&r.link_b)?);
                let d =
                    model.link_pair_distance(&poses, a, b, r.min_distance_m, r.min_distance_m)?;
                r.min_distance_m = r.min_distance_m.min(d);
            }
        }
        for r in reach.iter_mut() {
            r.allowed = r.min_distance_m >= clearance_m;
            if r.allowed {
                m.allow(model, &r.link_a, &r.link_b)?;
            }
        }
        Ok((m, reach))
    }

    /// The matrix of a derivation ([`DerivedAcm::derive`]), for the robot it was derived for:
    /// `robot` must have the same links, joints and limits ([`DerivedAcm::kinematics`]; wider
    /// limits reach configurations the samples never saw), else
    /// [`CollisionError::HullsMismatch`] lists what differs.
    pub fn from_derived(
        data: &DerivedAcm,
        robot: &Robot,
        model: &RobotCollisionModel,
    ) -> Result<Self> {
        let differences = data.kinematics.differences(&robot.signature(), 8);
        if !differences.is_empty() {
            return Err(CollisionError::HullsMismatch {
                hulls: "the allowed-collision matrix".into(),
                robot: robot.name().to_string(),
                differences,
            });
        }
        let mut m = Self::none(model.num_links());
        for r in data.pairs.iter().filter(|r| r.allowed) {
            m.allow(model, &r.link_a, &r.link_b)?;
        }
        for a in data.adjacent.iter() {
            m.allow(model, &a[0], &a[1])?;
        }
        Ok(m)
    }

    /// The built-in iiwa's derived matrix (`data/kuka_iiwa_acm.json`, written by the `fit_iiwa`
    /// example with [`DerivedAcm::derive`] on the fitted hulls): adjacent pairs, and the pairs
    /// that never came within reach. `robot` must match the built-in iiwa's kinematics.
    pub fn kuka_iiwa(robot: &Robot, model: &RobotCollisionModel) -> Result<Self> {
        Self::from_derived(DerivedAcm::kuka_iiwa(), robot, model)
    }

    fn set(&mut self, a: usize, b: usize, v: bool) {
        self.allowed[a * self.n + b] = v;
        self.allowed[b * self.n + a] = v;
    }

    /// Allows (`true`) or forbids (`false`) contact between links `a` and `b` by index.
    pub fn set_by_index(&mut self, a: usize, b: usize, allowed: bool) -> Result<()> {
        for i in [a, b] {
            if i >= self.n {
                return Err(CollisionError::LinkOutOfRange {
                    index: i,
                    num_links: self.n,
                });
            }
        }
        self.set(a, b, allowed);
        Ok(())
    }

    /// Allows contact between the links named `a` and `b`.
    pub fn allow(&mut self, model: &RobotCollisionModel, a: &str, b: &str) -> Result<()> {
        let (ia, ib) = (model.link_index(a)?, model.link_index(b)?);
        self.set_by_index(ia, ib, true)
    }

    /// Forbids contact between the links named `a` and `b` (they will be checked).
    pub fn disallow(&mut self, model: &RobotCollisionModel, a: &str, b: &str) -> Result<()> {
        let (ia, ib) = (model.link_index(a)?, model.link_index(b)?);
        self.set_by_index(ia, ib, false)
    }

    /// Whether contact between links `a` and `b` is allowed (a link with itself always is;
    /// out-of-range indices count as allowed).
    pub fn is_allowed(&self, a: usize, b: usize) -> bool {
        a == b || a >= self.n || b >= self.n || self.allowed[a * self.n + b]
    }
}

/// How close a link pair came in [`AllowedCollisionMatrix::derive`]'s samples.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PairReach {
    /// First link's name.
    pub link_a: String,
    /// Second link's name.
    pub link_b: String,
    /// Smallest sampled signed distance, m.
    pub min_distance_m: f64,
    /// Whether the pair is allowed (never within the clearance).
    pub allowed: bool,
}

/// The data file of a derived matrix.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DerivedAcm {
    /// Configurations sampled.
    pub samples: usize,
    /// Their seed.
    pub seed: u64,
    /// Pairs never closer than this are allowed, m.
    pub clearance_m: f64,
    /// The kinematics (and so the joint limits sampled within) of the robot it was derived for.
    pub kinematics: KinematicSignature,
    /// Joint-adjacent pairs (allowed).
    pub adjacent: Vec<[String; 2]>,
    /// Every other pair, with its smallest sampled signed distance.
    pub pairs: Vec<PairReach>,
}

impl DerivedAcm {
    /// Derives the matrix of `robot` on `model` ([`AllowedCollisionMatrix::derive`]) as data to
    /// keep ([`AllowedCollisionMatrix::from_derived`] reads it back).
    pub fn derive(
        robot: &Robot,
        model: &RobotCollisionModel,
        samples: usize,
        seed: u64,
        clearance_m: f64,
    ) -> Result<Self> {
        let (_, pairs) = AllowedCollisionMatrix::derive(robot, model, samples, seed, clearance_m)?;
        let near = AllowedCollisionMatrix::adjacent(robot);
        let n = robot.num_links();
        let name = |i: usize| robot.links()[i].name.clone();
        let adjacent = (0..n)
            .flat_map(|a| (a + 1..n).map(move |b| (a, b)))
            .filter(|&(a, b)| near.is_allowed(a, b))
            .map(|(a, b)| [name(a), name(b)])
            .collect();
        Ok(DerivedAcm {
            samples,
            seed,
            clearance_m,
            kinematics: robot.signature(),
            adjacent,
            pairs,
        })
    }

    /// The built-in iiwa's derivation (`data/kuka_iiwa_acm.json`).
    pub fn kuka_iiwa() -> &'static DerivedAcm {
        static DATA: std::sync::OnceLock<DerivedAcm> = std::sync::OnceLock::new();
        #[allow(clippy::expect_used)]
        DATA.get_or_init(|| {
            serde_json::from_str(include_str!("../data/kuka_iiwa_acm.json"))
                .expect("the built-in allowed-collision data is valid")
        })
    }
}

/// The result of a self-collision query: a pair of links and their signed distance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SelfCollision {
    /// First link (lower index).
    pub link_a: usize,
    /// Second link.
    pub link_b: usize,
    /// Signed distance between their shapes, m (negative when they overlap).
    pub signed_distance_m: f64,
}

/// Distance between segments `p1 q1` and `p2 q2`, m.
pub(crate) fn segment_segment_distance(
    p1: &Point3<f64>,
    q1: &Point3<f64>,
    p2: &Point3<f64>,
    q2: &Point3<f64>,
) -> f64 {
    segment_segment_closest(p1, q1, p2, q2).2
}

/// Closest points between segments `p1 q1` and `p2 q2` (Ericson, Real-Time Collision
/// Detection, 5.1.9): the fraction `s` along the first, `t` along the second (each in
/// `[0, 1]`), and their distance, m.
pub fn segment_segment_closest(
    p1: &Point3<f64>,
    q1: &Point3<f64>,
    p2: &Point3<f64>,
    q2: &Point3<f64>,
) -> (f64, f64, f64) {
    let d1 = q1 - p1;
    let d2 = q2 - p2;
    let r = p1 - p2;
    let a = d1.norm_squared();
    let e = d2.norm_squared();
    let f = d2.dot(&r);
    let eps = 1e-300;
    let (s, t);
    if a <= eps && e <= eps {
        return (0.0, 0.0, r.norm());
    }
    if a <= eps {
        s = 0.0;
        t = (f / e).clamp(0.0, 1.0);
    } else {
        let c = d1.dot(&r);
        if e <= eps {
            t = 0.0;
            s = (-c / a).clamp(0.0, 1.0);
        } else {
            let b = d1.dot(&d2);
            let denom = a * e - b * b;
            let mut s0 = if denom > 0.0 {
                ((b * f - c * e) / denom).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let mut t0 = (b * s0 + f) / e;
            if t0 < 0.0 {
                t0 = 0.0;
                s0 = (-c / a).clamp(0.0, 1.0);
            } else if t0 > 1.0 {
                t0 = 1.0;
                s0 = ((b - c) / a).clamp(0.0, 1.0);
            }
            s = s0;
            t = t0;
        }
    }
    (s, t, ((p1 + d1 * s) - (p2 + d2 * t)).norm())
}

/// A sphere or capsule as a world segment and radius.
fn as_segment(
    s: &CollisionShape,
    pose: &Isometry3<f64>,
) -> Option<(Point3<f64>, Point3<f64>, f64)> {
    match s.kind() {
        ShapeKind::Sphere { center_m, radius_m } => {
            let c = pose * center_m;
            Some((c, c, *radius_m))
        }
        ShapeKind::Capsule { a_m, b_m, radius_m } => Some((pose * a_m, pose * b_m, *radius_m)),
        _ => None,
    }
}

/// Signed distance between two shapes placed in the world (closed form for spheres and capsules,
/// parry's generic contact query otherwise).
pub(crate) fn shape_shape_signed_distance(
    a: &CollisionShape,
    pose_a: &Isometry3<f64>,
    b: &CollisionShape,
    pose_b: &Isometry3<f64>,
) -> Result<f64> {
    if let (Some((p1, q1, r1)), Some((p2, q2, r2))) = (as_segment(a, pose_a), as_segment(b, pose_b))
    {
        return Ok(segment_segment_distance(&p1, &q1, &p2, &q2) - r1 - r2);
    }
    let pa = convert::pose_from_isometry(pose_a) * *a.link_from_parry();
    let pb = convert::pose_from_isometry(pose_b) * *b.link_from_parry();
    let c = query::contact(
        &pa,
        a.parry_shape().as_ref(),
        &pb,
        b.parry_shape().as_ref(),
        1.0e6,
    )
    .map_err(|_| CollisionError::ParryUnsupported)?;
    Ok(c.map_or(f64::INFINITY, |c| c.dist))
}

impl RobotCollisionModel {
    /// The pair's signed distance: the bounding-sphere bound when that is at least `stop_below`;
    /// else the shapes' distance; and where both links have fitted hulls and the shapes come
    /// closer than `refine_below`, the hulls' exact distance (parry), which the shapes enclose.
    pub(crate) fn link_pair_distance(
        &self,
        poses: &[Isometry3<f64>],
        a: usize,
        b: usize,
        stop_below: f64,
        refine_below: f64,
    ) -> Result<f64> {
        let (la, lb) = (&self.links()[a], &self.links()[b]);
        let ca = poses[a] * la.bounding_center_m();
        let cb = poses[b] * lb.bounding_center_m();
        let lower = (ca - cb).norm() - la.bounding_radius_m() - lb.bounding_radius_m();
        if lower >= stop_below {
            return Ok(lower);
        }
        let mut best = f64::INFINITY;
        for sa in la.shapes() {
            for sb in lb.shapes() {
                best = best.min(shape_shape_signed_distance(sa, &poses[a], sb, &poses[b])?);
            }
        }
        best -= la.hull_excess_m() + lb.hull_excess_m();
        if best < refine_below.min(stop_below)
            && let (Some(ha), Some(hb)) = (la.hull(), lb.hull())
        {
            let exact = shape_shape_signed_distance(ha.shape(), &poses[a], hb.shape(), &poses[b])?;
            best = best.max(exact);
        }
        Ok(best)
    }

    /// Signed distance between links `a` and `b` (m, negative when they overlap), on the fitted
    /// hulls where the model has them.
    pub fn link_pair_signed_distance(
        &self,
        poses: &[Isometry3<f64>],
        a: usize,
        b: usize,
    ) -> Result<f64> {
        check_poses(poses, self.num_links())?;
        for l in [a, b] {
            if l >= self.num_links() {
                return Err(CollisionError::LinkOutOfRange {
                    index: l,
                    num_links: self.num_links(),
                });
            }
        }
        self.link_pair_distance(poses, a, b, f64::INFINITY, f64::INFINITY)
    }

    /// A lower bound on the pair's signed distance (used by the certified motion check): the
    /// bounding-sphere bound when it is at least 0.1 m, the shapes' when they are 1 cm apart or
    /// more, the exact value otherwise.
    pub(crate) fn link_pair_lower_or_exact(
        &self,
        poses: &[Isometry3<f64>],
        a: usize,
        b: usize,
    ) -> Result<f64> {
        self.link_pair_distance(poses, a, b, 0.1, 0.01)
    }

    /// The first pair of links (not allowed by `acm`) whose signed distance is below `margin_m`, if any.
    pub fn self_collision(
        &self,
        poses: &[Isometry3<f64>],
        acm: &AllowedCollisionMatrix,
        margin_m: f64,
    ) -> Result<Option<SelfCollision>> {
        check_poses(poses, self.num_links())?;
        self.check_acm(acm)?;
        self.self_collision_unchecked(poses, acm, margin_m)
    }

    pub(crate) fn check_acm(&self, acm: &AllowedCollisionMatrix) -> Result<()> {
        if acm.num_links() != self.num_links() {
            return Err(CollisionError::WrongLength {
                what: "allowed-collision matrix",
                expected: self.num_links(),
                got: acm.num_links(),
            });
        }
        Ok(())
    }

    pub(crate) fn self_collision_unchecked(
        &self,
        poses: &[Isometry3<f64>],
        acm: &AllowedCollisionMatrix,
        margin_m: f64,
    ) -> Result<Option<SelfCollision>> {
        let act = self.active_links();
        for (i, &a) in act.iter().enumerate() {
            for &b in &act[i + 1..] {
                if acm.is_allowed(a, b) {
                    continue;
                }
                let d = self.link_pair_distance(poses, a, b, margin_m, margin_m)?;
                if d < margin_m {
                    return Ok(Some(SelfCollision {
                        link_a: a,
                        link_b: b,
                        signed_distance_m: d,
                    }));
                }
            }
        }
        Ok(None)
    }

    /// The minimum signed distance over all link pairs not allowed by `acm` (`None` without such pairs).
    pub fn min_self_distance(
        &self,
        poses: &[Isometry3<f64>],
        acm: &AllowedCollisionMatrix,
    ) -> Result<Option<SelfCollision>> {
        check_poses(poses, self.num_links())?;
        self.check_acm(acm)?;
        self.min_self_distance_unchecked(poses, acm)
    }

    pub(crate) fn min_self_distance_unchecked(
        &self,
        poses: &[Isometry3<f64>],
        acm: &AllowedCollisionMatrix,
    ) -> Result<Option<SelfCollision>> {
        let act = self.active_links();
        let mut best: Option<SelfCollision> = None;
        for (i, &a) in act.iter().enumerate() {
            for &b in &act[i + 1..] {
                if acm.is_allowed(a, b) {
                    continue;
                }
                let stop = best.map_or(f64::INFINITY, |s| s.signed_distance_m);
                let d = self.link_pair_distance(poses, a, b, stop, stop)?;
                if d < stop {
                    best = Some(SelfCollision {
                        link_a: a,
                        link_b: b,
                        signed_distance_m: d,
                    });
                }
            }
        }
        Ok(best)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segments() {
        let o = Point3::origin();
        let x = Point3::new(1.0, 0.0, 0.0);
        let d = segment_segment_distance(
            &o,
            &x,
            &Point3::new(0.5, 1.0, -1.0),
            &Point3::new(0.5, 1.0, 1.0),
        );
        assert!((d - 1.0).abs() < 1e-15);
        // parallel
        let d = segment_segment_distance(
            &o,
            &x,
            &Point3::new(2.0, 1.0, 0.0),
            &Point3::new(3.0, 1.0, 0.0),
        );
        assert!((d - 2f64.sqrt()).abs() < 1e-15);
    }
}
