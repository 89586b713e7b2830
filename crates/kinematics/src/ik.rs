//! Inverse kinematics: damped least squares with adaptive damping (Levenberg–Marquardt),
//! within joint limits, with seeded random restarts.

use nalgebra::{DMatrix, DVector, Isometry3, Matrix6xX, Point3};
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::error::{KinematicsError, Result};
use crate::robot::Robot;

/// What the inverse kinematics should reach.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum IkTarget {
    /// A world position (m) for the point.
    Position(Point3<f64>),
    /// A world pose for the link frame, translated to the point.
    Pose(Isometry3<f64>),
}

/// Settings of [`Robot::ik`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IkConfig {
    /// Position tolerance, m. Default `1e-4`.
    pub tolerance_m: f64,
    /// Orientation tolerance for pose targets, rad. Default `1e-3`.
    pub tolerance_rad: f64,
    /// Iterations per attempt. Default `100`.
    pub max_iterations: usize,
    /// Random restarts after the attempt from the initial guess. Default `100`.
    pub restarts: usize,
    /// Initial damping of the least-squares step (m). Default `0.05`.
    pub damping: f64,
    /// Largest change of any joint in one iteration, rad or m. Default `0.5`.
    pub max_step: f64,
    /// Weight of the orientation error against the position error, m per rad. Default `0.2`.
    pub orientation_weight_m_per_rad: f64,
}

impl Default for IkConfig {
    fn default() -> Self {
        IkConfig {
            tolerance_m: 1e-4,
            tolerance_rad: 1e-3,
            max_iterations: 100,
            restarts: 100,
            damping: 0.05,
            max_step: 0.5,
            orientation_weight_m_per_rad: 0.2,
        }
    }
}

/// A converged inverse-kinematics solution.
#[derive(Debug, Clone, PartialEq)]
pub struct IkSolution {
    /// Joint values in movable-joint order, within limits.
    pub q: Vec<f64>,
    /// Remaining position error, m.
    pub error_m: f64,
    /// Remaining orientation error, rad (0 for position targets).
    pub error_rad: f64,
    /// Iterations of the successful attempt.
    pub iterations: usize,
    /// Attempts made, the successful one included.
    pub attempts: usize,
}

struct Workspace {
    poses: Vec<Isometry3<f64>>,
    jac: Matrix6xX<f64>,
}

impl Robot {
    /// Solves for `q` that brings `point_in_link` (a point fixed in `link`, m) to `target`.
    ///
    /// The first attempt starts from `q_init` (clamped into the limits); further attempts start
    /// from configurations drawn from `rng`. Every iterate stays within the joint limits. Returns
    /// [`KinematicsError::IkNotConverged`] with the best error when no attempt reaches the tolerance,
    /// e.g. for a target out of reach.
    pub fn ik(
        &self,
        link: usize,
        point_in_link: &Point3<f64>,
        target: &IkTarget,
        q_init: &[f64],
        config: &IkConfig,
        rng: &mut impl Rng,
    ) -> Result<IkSolution> {
        self.check_link(link)?;
        self.check_q(q_init)?;
        let finite = match target {
            IkTarget::Position(p) => p.iter().all(|v| v.is_finite()),
            IkTarget::Pose(t) => {
                t.translation.vector.iter().all(|v| v.is_finite())
                    && t.rotation.coords.iter().all(|v| v.is_finite())
            }
        } && point_in_link.iter().all(|v| v.is_finite());
        if !finite {
            return Err(KinematicsError::NonFiniteTarget);
        }
        let mut ws = Workspace {
            poses: vec![Isometry3::identity(); self.num_links()],
            jac: Matrix6xX::zeros(self.dof()),
        };
        let mut q = q_init.to_vec();
        self.clamp_q(&mut q)?;
        let (mut best_m, mut best_rad) = (f64::INFINITY, f64::INFINITY);
        for attempt in 0..=config.restarts {
            if attempt > 0 {
                self.sample_q_into(rng, &mut q)?;
            }
            let (iterations, err_m, err_rad) =
                self.ik_attempt(link, point_in_link, target, &mut q, config, &mut ws);
            if err_m <= config.tolerance_m && err_rad <= config.tolerance_rad {
                return Ok(IkSolution {
                    q,
                    error_m: err_m,
                    error_rad: err_rad,
                    iterations,
                    attempts: attempt + 1,
                });
            }
            if err_m + err_rad * config.orientation_weight_m_per_rad
                < best_m + best_rad * config.orientation_weight_m_per_rad
            {
                (best_m, best_rad) = (err_m, err_rad);
            }
        }
        Err(KinematicsError::IkNotConverged {
            best_error_m: best_m,
            best_error_rad: best_rad,
            attempts: config.restarts + 1,
        })
    }

    /// Position-only IK of the origin of `link` (the common case; see [`Robot::ik`]).
    pub fn ik_position(
        &self,
        link: usize,
        target_m: &Point3<f64>,
        q_init: &[f64],
        config: &IkConfig,
        rng: &mut impl Rng,
    ) -> Result<IkSolution> {
        self.ik(
            link,
            &Point3::origin(),
            &IkTarget::Position(*target_m),
            q_init,
            config,
            rng,
        )
    }

    /// The weighted error vector (3 or 6 rows) and its position / orientation norms.
    fn ik_error(
        &self,
        ws: &Workspace,
        link: usize,
        point_in_link: &Point3<f64>,
        target: &IkTarget,
        weight: f64,
    ) -> (DVector<f64>, f64, f64) {
        let pose = &ws.poses[link];
        let p = pose * point_in_link;
        match target {
            IkTarget::Position(t) => {
                let e = t - p;
                (DVector::from_column_slice(e.as_slice()), e.norm(), 0.0)
            }
            IkTarget::Pose(t) => {
                let e = t.translation.vector - p.coords;
                let w = (t.rotation * pose.rotation.inverse()).scaled_axis();
                let mut v = DVector::zeros(6);
                v.fixed_rows_mut::<3>(0).copy_from(&e);
                v.fixed_rows_mut::<3>(3).copy_from(&(w * weight));
                (v, e.norm(), w.norm())
            }
        }
    }

    /// One Levenberg–Marquardt descent from `q`; returns (iterations, error m, error rad).
    fn ik_attempt(
        &self,
        link: usize,
        point_in_link: &Point3<f64>,
        target: &IkTarget,
        q: &mut [f64],
        config: &IkConfig,
        ws: &mut Workspace,
    ) -> (usize, f64, f64) {
        let weight = config.orientation_weight_m_per_rad;
        let rows = match target {
            IkTarget::Position(_) => 3,
            IkTarget::Pose(_) => 6,
        };
        let n = self.dof();
        let mut lambda = config.damping;
        self.fk_unchecked(q, &mut ws.poses);
        let (mut e, mut err_m, mut err_rad) =
            self.ik_error(ws, link, point_in_link, target, weight);
        let mut trial = vec![0.0; n];
        for it in 0..config.max_iterations {
            if err_m <= config.tolerance_m && err_rad <= config.tolerance_rad {
                return (it, err_m, err_rad);
            }
            if self
                .jacobian_from_poses(&ws.poses, link, point_in_link, &mut ws.jac)
                .is_err()
            {
                break;
            }
            let mut j = DMatrix::zeros(rows, n);
            for c in 0..n {
                for r in 0..rows {
                    let s = if r >= 3 { weight } else { 1.0 };
                    j[(r, c)] = ws.jac[(r, c)] * s;
                }
            }
            let jjt = &j * j.transpose() + DMatrix::identity(rows, rows) * (lambda * lambda);
            let Some(chol) = jjt.cholesky() else {
                lambda *= 4.0;
                continue;
            };
            let mut dq = j.transpose() * chol.solve(&e);
            let largest = dq.amax();
            if largest > config.max_step {
                dq *= config.max_step / largest;
            }
            for (t, (&qi, &d)) in trial.iter_mut().zip(q.iter().zip(dq.iter())) {
                *t = qi + d;
            }
            for (v, l) in trial.iter_mut().zip(self.movable_limits()) {
                *v = v.clamp(l.lower, l.upper);
            }
            self.fk_unchecked(&trial, &mut ws.poses);
            let (e2, m2, r2) = self.ik_error(ws, link, point_in_link, target, weight);
            if e2.norm() < e.norm() {
                q.copy_from_slice(&trial);
                (e, err_m, err_rad) = (e2, m2, r2);
                lambda = (lambda * 0.5).max(1e-6);
            } else {
                self.fk_unchecked(q, &mut ws.poses);
                lambda *= 4.0;
                if lambda > 1e3 {
                    break;
                }
            }
        }
        (config.max_iterations, err_m, err_rad)
    }
}
