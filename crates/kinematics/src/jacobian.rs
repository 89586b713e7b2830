//! Geometric Jacobians, world-aligned.

use nalgebra::{Isometry3, Matrix6xX, Point3, Vector3};

use crate::error::{KinematicsError, Result};
use crate::robot::{Motion, Robot};

impl Robot {
    /// Geometric Jacobian of a point fixed in `link`, given the link poses from [`Robot::fk`].
    ///
    /// `point_in_link` is in the link frame (m). Rows are `[vx, vy, vz, wx, wy, wz]` in world
    /// axes (the point's linear velocity and the link's angular velocity); columns follow the
    /// movable-joint order. Mimic joints add `multiplier` times their column to their leader's.
    /// `out` must be `6 x dof()`; it is overwritten. Does not allocate.
    pub fn jacobian_from_poses(
        &self,
        poses: &[Isometry3<f64>],
        link: usize,
        point_in_link: &Point3<f64>,
        out: &mut Matrix6xX<f64>,
    ) -> Result<()> {
        self.check_link(link)?;
        if poses.len() != self.num_links() {
            return Err(KinematicsError::WrongLength {
                what: "poses",
                expected: self.num_links(),
                got: poses.len(),
            });
        }
        if out.ncols() != self.dof() {
            return Err(KinematicsError::WrongLength {
                what: "jacobian columns",
                expected: self.dof(),
                got: out.ncols(),
            });
        }
        out.fill(0.0);
        let p = poses[link] * point_in_link;
        let mut l = link;
        while l != 0 {
            let step = &self.steps[l - 1];
            let world_from_joint = &poses[l];
            match step.motion {
                Motion::Fixed => {}
                Motion::RevoluteZ {
                    var, multiplier, ..
                } => {
                    let z = world_from_joint.rotation * Vector3::z();
                    let v = z.cross(&(p.coords - world_from_joint.translation.vector));
                    add_column(out, var, multiplier, &v, &z);
                }
                Motion::Revolute {
                    axis,
                    var,
                    multiplier,
                    ..
                } => {
                    let z = world_from_joint.rotation * axis.into_inner();
                    let v = z.cross(&(p.coords - world_from_joint.translation.vector));
                    add_column(out, var, multiplier, &v, &z);
                }
                Motion::Prismatic {
                    axis,
                    var,
                    multiplier,
                    ..
                } => {
                    let z = world_from_joint.rotation * axis.into_inner();
                    add_column(out, var, multiplier, &z, &Vector3::zeros());
                }
            }
            l = step.parent;
        }
        Ok(())
    }

    /// Geometric Jacobian of the origin of `link` at `q` (convenience; allocates).
    pub fn jacobian(&self, q: &[f64], link: usize) -> Result<Matrix6xX<f64>> {
        self.jacobian_of_point(q, link, &Point3::origin())
    }

    /// Geometric Jacobian of a point fixed in `link` at `q` (convenience; allocates).
    pub fn jacobian_of_point(
        &self,
        q: &[f64],
        link: usize,
        point_in_link: &Point3<f64>,
    ) -> Result<Matrix6xX<f64>> {
        let poses = self.fk_vec(q)?;
        let mut out = Matrix6xX::zeros(self.dof());
        self.jacobian_from_poses(&poses, link, point_in_link, &mut out)?;
        Ok(out)
    }
}

fn add_column(
    out: &mut Matrix6xX<f64>,
    col: usize,
    k: f64,
    linear: &Vector3<f64>,
    angular: &Vector3<f64>,
) {
    for r in 0..3 {
        out[(r, col)] += k * linear[r];
        out[(r + 3, col)] += k * angular[r];
    }
}
