//! Forward kinematics: the world pose of every link frame.

use nalgebra::{Isometry3, Translation3, UnitQuaternion};

use crate::error::{KinematicsError, Result};
use crate::robot::{Motion, Robot};

impl Robot {
    /// Writes `world_from_link` for every link (in [`Robot::links`] order) into `poses`.
    ///
    /// `q` holds the independent joint values in movable-joint order (rad or m). The root's frame
    /// is the world frame. Does not allocate.
    pub fn fk(&self, q: &[f64], poses: &mut [Isometry3<f64>]) -> Result<()> {
        self.check_q(q)?;
        if poses.len() != self.num_links() {
            return Err(KinematicsError::WrongLength {
                what: "poses",
                expected: self.num_links(),
                got: poses.len(),
            });
        }
        self.fk_unchecked(q, poses);
        Ok(())
    }

    /// [`Robot::fk`] without validating `q` or `poses`.
    ///
    /// For hot loops whose inputs are already checked. Panics if a slice is too short.
    pub fn fk_unchecked(&self, q: &[f64], poses: &mut [Isometry3<f64>]) {
        self.fk_first_unchecked(q, poses, self.num_links());
    }

    /// [`Robot::fk_unchecked`] of the first `links` links only (parents come before children, so
    /// their poses need no other link); `poses[links..]` is left as it was.
    ///
    /// For hot loops that need the links near the root only. Panics if a slice is too short.
    pub fn fk_first_unchecked(&self, q: &[f64], poses: &mut [Isometry3<f64>], links: usize) {
        if links == 0 {
            return;
        }
        poses[0] = Isometry3::identity();
        for (i, step) in self.steps[..links - 1].iter().enumerate() {
            // parent_from_link first: it does not depend on the parent's pose, so only one
            // isometry product per joint is on the chain from the root.
            let fixed = step.parent_from_joint;
            let parent_from_link = match step.motion {
                Motion::Fixed => fixed,
                Motion::RevoluteZ {
                    var,
                    multiplier,
                    offset,
                } => {
                    // fixed * (cos(a/2), 0, 0, sin(a/2)), written out.
                    let (s, c) = crate::trig::sin_cos(0.5 * (multiplier * q[var] + offset));
                    let p = fixed.rotation.quaternion();
                    let r = nalgebra::Quaternion::new(
                        p.w * c - p.k * s,
                        p.i * c + p.j * s,
                        p.j * c - p.i * s,
                        p.k * c + p.w * s,
                    );
                    Isometry3::from_parts(fixed.translation, UnitQuaternion::new_unchecked(r))
                }
                Motion::Revolute {
                    axis,
                    var,
                    multiplier,
                    offset,
                } => {
                    let angle = multiplier * q[var] + offset;
                    let (s, c) = crate::trig::sin_cos(0.5 * angle);
                    let r = UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(
                        c,
                        axis.x * s,
                        axis.y * s,
                        axis.z * s,
                    ));
                    Isometry3::from_parts(fixed.translation, fixed.rotation * r)
                }
                Motion::Prismatic {
                    axis,
                    var,
                    multiplier,
                    offset,
                } => {
                    let d = multiplier * q[var] + offset;
                    fixed * Translation3::from(axis.into_inner() * d)
                }
            };
            poses[i + 1] = poses[step.parent] * parent_from_link;
        }
    }

    /// Forward kinematics into a new vector (convenience; allocates).
    pub fn fk_vec(&self, q: &[f64]) -> Result<Vec<Isometry3<f64>>> {
        let mut poses = vec![Isometry3::identity(); self.num_links()];
        self.fk(q, &mut poses)?;
        Ok(poses)
    }

    /// `world_from_link` of one link, by name.
    pub fn link_pose(&self, q: &[f64], link: &str) -> Result<Isometry3<f64>> {
        let index = self.link_index(link)?;
        Ok(self.fk_vec(q)?[index])
    }
}
