//! [`KinematicSignature`]: what identifies a robot's kinematics, to check that data made for
//! one robot (fitted hulls, an allowed-collision matrix) is used on that robot.

use serde::{Deserialize, Serialize};

use crate::num::Num;
use crate::robot::{JointKind, Robot};

/// Two numbers of a signature are the same when they differ by at most this (m, rad, or a
/// quaternion component): what survives a round trip through text with 12 significant digits.
pub const SIGNATURE_TOLERANCE: f64 = 1e-9;

/// A robot's links and joints as data: names, kinds, origins, axes and position limits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KinematicSignature {
    /// Link names, in the robot's order (root first).
    pub links: Vec<String>,
    /// Joints, ordered by their child link.
    pub joints: Vec<JointSignature>,
}

/// One joint of a [`KinematicSignature`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointSignature {
    /// URDF name.
    pub name: String,
    /// `revolute`, `continuous`, `prismatic` or `fixed`.
    pub kind: String,
    /// Parent link's name.
    pub parent: String,
    /// Child link's name.
    pub child: String,
    /// Origin translation (`parent_from_joint`), m.
    pub origin_m: [f64; 3],
    /// Origin rotation as a unit quaternion `[x, y, z, w]` with `w >= 0`.
    pub origin_xyzw: [f64; 4],
    /// Unit axis in the joint frame.
    pub axis: [f64; 3],
    /// Lower position limit (rad or m); `None` when unbounded.
    pub lower: Option<f64>,
    /// Upper position limit (rad or m); `None` when unbounded.
    pub upper: Option<f64>,
}

fn kind_name(k: JointKind) -> &'static str {
    match k {
        JointKind::Revolute => "revolute",
        JointKind::Continuous => "continuous",
        JointKind::Prismatic => "prismatic",
        JointKind::Fixed => "fixed",
    }
}

impl KinematicSignature {
    /// The signature of `robot`.
    pub fn of(robot: &Robot) -> Self {
        let links = robot.links();
        let finite = |v: f64| v.is_finite().then_some(v);
        KinematicSignature {
            links: links.iter().map(|l| l.name.clone()).collect(),
            joints: robot
                .joints()
                .iter()
                .map(|j| {
                    let t = j.parent_from_joint.translation.vector;
                    let mut q = *j.parent_from_joint.rotation.quaternion();
                    if q.w < 0.0 {
                        q = -q;
                    }
                    JointSignature {
                        name: j.name.clone(),
                        kind: kind_name(j.kind).to_string(),
                        parent: links[j.parent_link].name.clone(),
                        child: links[j.child_link].name.clone(),
                        origin_m: [t.x, t.y, t.z],
                        origin_xyzw: [q.i, q.j, q.k, q.w],
                        axis: [j.axis.x, j.axis.y, j.axis.z],
                        lower: finite(j.limits.lower),
                        upper: finite(j.limits.upper),
                    }
                })
                .collect(),
        }
    }

    /// What differs between `self` (what data was made for) and `other` (the robot it is
    /// used on), one line each, at most `max` lines plus a count of the rest; empty when they
    /// match within [`SIGNATURE_TOLERANCE`].
    pub fn differences(&self, other: &KinematicSignature, max: usize) -> Vec<String> {
        let mut out = Vec::new();
        if self.links != other.links {
            out.push(format!(
                "links: expected [{}], the robot has [{}]",
                self.links.join(", "),
                other.links.join(", ")
            ));
        }
        if self.joints.len() != other.joints.len() {
            out.push(format!(
                "joints: expected {}, the robot has {}",
                self.joints.len(),
                other.joints.len()
            ));
        }
        for (a, b) in self.joints.iter().zip(&other.joints) {
            let mut field = |what: &str, x: String, y: String| {
                out.push(format!(
                    "joint `{}`: {what} {x} expected, {y} found",
                    a.name
                ));
            };
            if a.name != b.name {
                field("name", a.name.clone(), format!("`{}`", b.name));
                continue;
            }
            if a.kind != b.kind {
                field("kind", a.kind.clone(), b.kind.clone());
            }
            if (&a.parent, &a.child) != (&b.parent, &b.child) {
                field(
                    "links",
                    format!("{} -> {}", a.parent, a.child),
                    format!("{} -> {}", b.parent, b.child),
                );
            }
            if !close(&a.origin_m, &b.origin_m) {
                field("origin", nums(&a.origin_m), nums(&b.origin_m));
            }
            if !close(&a.origin_xyzw, &b.origin_xyzw) {
                field(
                    "origin rotation (xyzw)",
                    nums(&a.origin_xyzw),
                    nums(&b.origin_xyzw),
                );
            }
            if !close(&a.axis, &b.axis) {
                field("axis", nums(&a.axis), nums(&b.axis));
            }
            for (what, x, y) in [
                ("lower limit", a.lower, b.lower),
                ("upper limit", a.upper, b.upper),
            ] {
                let same = match (x, y) {
                    (Some(x), Some(y)) => (x - y).abs() <= SIGNATURE_TOLERANCE,
                    (None, None) => true,
                    _ => false,
                };
                if !same {
                    let show = |v: Option<f64>| v.map_or("none".into(), |v| Num(v).to_string());
                    field(what, show(x), show(y));
                }
            }
        }
        if out.len() > max {
            let rest = out.len() - max;
            out.truncate(max);
            out.push(format!("and {rest} more"));
        }
        out
    }
}

fn close(a: &[f64], b: &[f64]) -> bool {
    a.iter()
        .zip(b)
        .all(|(x, y)| (x - y).abs() <= SIGNATURE_TOLERANCE)
}

fn nums(v: &[f64]) -> String {
    let parts: Vec<String> = v.iter().map(|x| Num(*x).to_string()).collect();
    format!("[{}]", parts.join(", "))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_robot_matches_itself_and_a_changed_limit_is_named() {
        let robot = Robot::kuka_iiwa();
        let sig = robot.signature();
        assert!(sig.differences(&sig, 10).is_empty());
        let wider = crate::KUKA_IIWA_URDF.replacen("lower=\"-2.09439510239\"", "lower=\"-2.5\"", 1);
        assert_ne!(wider, crate::KUKA_IIWA_URDF, "the URDF spells the limit so");
        let other = Robot::from_urdf_str(&wider).unwrap().signature();
        let diff = sig.differences(&other, 10);
        assert_eq!(diff.len(), 1, "{diff:?}");
        assert!(
            diff[0].contains("lbr_iiwa_joint_2") && diff[0].contains("lower limit"),
            "{diff:?}"
        );
    }

    #[test]
    fn the_signature_round_trips_through_json() {
        let sig = Robot::kuka_iiwa().signature();
        let text = serde_json::to_string(&sig).unwrap();
        let back: KinematicSignature = serde_json::from_str(&text).unwrap();
        assert!(sig.differences(&back, 10).is_empty());
    }
}
