//! How fast each link's shapes can move per unit joint speed: the bound behind the certified
//! motion check and the planners' certificates.

use nalgebra::{Isometry3, Point3, Vector3};
use veer_kinematics::{JointKind, Robot};

use super::RobotCollisionModel;

impl RobotCollisionModel {
    /// How fast the links' shapes can move: `rates[link * dof + joint]` bounds the speed of any
    /// point of link `link`'s shapes per unit speed of movable joint `joint` (m/rad, or m/m for
    /// a prismatic joint), in any configuration; 0 for links without shapes. So along a joint
    /// motion `dq` no point of link `l` moves farther than `sum_j rates[l * dof + j] |dq_j|`.
    /// `robot` must be the robot the model was built from.
    pub fn displacement_rates(&self, robot: &Robot) -> Vec<f64> {
        displacement_rates(robot, self)
    }
}

/// `rates[l * dof + v]`: bound on the displacement of any point of link `l` per unit change of
/// joint variable `v` (see [`ArmChecker`]).
pub(crate) fn displacement_rates(robot: &Robot, model: &RobotCollisionModel) -> Vec<f64> {
    let dof = robot.dof();
    let nl = robot.num_links();
    let joints = robot.joints();
    let mut rates = vec![0.0; nl * dof];
    for l in 0..nl {
        let shapes = model.links()[l].shapes();
        if shapes.is_empty() {
            continue;
        }
        // The farthest any point of the link lies from the current frame's origin or a line
        // through it, while only fixed joints separate the link from that frame.
        let reach = |frame_from_link: &Isometry3<f64>, axis: Option<&Vector3<f64>>| {
            shapes
                .iter()
                .map(|s| s.max_distance_m(frame_from_link, axis))
                .fold(0.0, f64::max)
        };
        let mut frame_from_link = Isometry3::identity();
        // Past a movable joint: its origin in the current frame and a bound on the distance of
        // any point of the link from it.
        let mut below: Option<(Point3<f64>, f64)> = None;
        let mut cur = l;
        while let Some(j) = robot.links()[cur].parent_joint {
            let joint = &joints[j];
            // The current frame is the joint's child frame; its axis runs through the origin.
            let from_origin = match below {
                None => reach(&frame_from_link, None),
                Some((o, lever)) => o.coords.norm() + lever,
            };
            let (var, mult) = match (&joint.mimic, joint.movable_index) {
                (Some(m), _) => (joints[m.leader].movable_index, m.multiplier),
                (None, v) => (v, 1.0),
            };
            let per_unit = match joint.kind {
                JointKind::Revolute | JointKind::Continuous => {
                    let axis = joint.axis.into_inner();
                    let from_axis = match below {
                        None => reach(&frame_from_link, Some(&axis)),
                        Some((o, lever)) => (o.coords - axis * o.coords.dot(&axis)).norm() + lever,
                    };
                    from_axis.min(from_origin)
                }
                JointKind::Prismatic => 1.0,
                JointKind::Fixed => 0.0,
            };
            if let Some(v) = var {
                rates[l * dof + v] += per_unit * mult.abs();
            }
            if joint.kind == JointKind::Fixed {
                match &mut below {
                    None => frame_from_link = joint.parent_from_joint * frame_from_link,
                    Some((o, _)) => *o = joint.parent_from_joint * *o,
                }
            } else {
                // Seen from the parent frame, the joint's origin (at zero extension) is fixed,
                // and a prismatic joint adds its extension to the distance.
                let ext = if joint.kind == JointKind::Prismatic {
                    let ext = joint.limits.lower.abs().max(joint.limits.upper.abs());
                    let (m, off) = joint
                        .mimic
                        .as_ref()
                        .map_or((1.0, 0.0), |m| (m.multiplier, m.offset));
                    let reach = ext * m.abs() + off.abs();
                    if reach.is_finite() {
                        reach
                    } else {
                        f64::INFINITY
                    }
                } else {
                    0.0
                };
                below = Some((
                    Point3::from(joint.parent_from_joint.translation.vector),
                    from_origin + ext,
                ));
            }
            cur = joint.parent_link;
        }
    }
    rates
}
