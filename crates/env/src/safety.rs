//! A reactive safety layer on joint velocity commands: what a roboticist puts behind a
//! tracker when obstacles move. It sees the present only (the spheres' centres and
//! velocities now), and uses the collision model's distances and witness points with the
//! kinematics' Jacobians.
//!
//! For each sphere, its nearest link gives the signed distance `d`, the link's outward normal
//! `n` at the witness point `p` (pointing at the sphere) and the Jacobian `J` of `p`, so that
//! `d` changes at `-nᵀ J q̇ + n · v` for a sphere moving at `v`.
//!
//! - [`SafetyKind::PotentialField`]: adds, for each sphere closer than `influence_m`, the
//!   joint velocity that moves `p` away along `-n` at `gain (1/d - 1/d0) / d²` m/s (Khatib's
//!   repulsive field, through the damped pseudo-inverse of `J`), then clamps to full speed.
//! - [`SafetyKind::Cbf`]: the command nearest to the tracker's (least squares) that keeps each
//!   barrier `h = d - margin - buffer` from falling faster than `alpha h`:
//!   `nᵀ J q̇ <= n · v + alpha h`, within each joint's full speed; a quadratic program solved by
//!   Clarabel (an interior point solver in Rust). When it has no solution (a sphere too fast
//!   to escape within the speed limits) the potential field answers instead.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus,
};
use nalgebra::{Matrix3, Matrix6xX, Point3, Vector3};
use serde::{Deserialize, Serialize};
use veer_collision::Sphere;

use crate::arm_env::ArmEnv;
use crate::error::{EnvError, Result};

/// Which safety layer filters the command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SafetyKind {
    /// None: the command as it is. Default.
    #[default]
    None,
    /// A repulsive potential field added to the command.
    PotentialField,
    /// A control-barrier-function quadratic program.
    Cbf,
}

/// Settings of the safety layer.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SafetyConfig {
    /// The layer. Default none.
    pub kind: SafetyKind,
    /// Spheres nearer than this (signed distance) act on the command, m. Default 0.15.
    pub influence_m: f64,
    /// Potential field: gain of the repulsive speed, m³/s. Default 0.002 (0.13 m/s at 5 cm,
    /// 0.5 m/s at 3 cm, within the default influence).
    pub gain: f64,
    /// Control barrier: how fast a barrier may fall relative to its value, 1/s. Default 4.
    pub alpha_per_s: f64,
    /// Control barrier: distance kept beyond the collision margin, m. Default 0.02.
    pub buffer_m: f64,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        SafetyConfig {
            kind: SafetyKind::None,
            influence_m: 0.15,
            gain: 0.002,
            alpha_per_s: 4.0,
            buffer_m: 0.02,
        }
    }
}

/// One sphere's nearest link as the layer sees it: distance, normal, and the row `nᵀ J`.
struct Contact {
    distance_m: f64,
    /// The link's outward normal at the witness point, towards the sphere.
    normal: Vector3<f64>,
    /// `nᵀ J_v` of the witness point (1 x dof).
    row: Vec<f64>,
    /// The position Jacobian of the witness point (3 x dof).
    jv: Vec<[f64; 3]>,
    /// The sphere's velocity, m/s.
    velocity: Vector3<f64>,
}

impl SafetyConfig {
    /// Filters the joint velocity command `qdot` (rad/s) in place for `env`'s current state;
    /// `vmax` is each joint's full speed (rad/s).
    pub fn filter(&self, env: &ArmEnv, qdot: &mut [f64], vmax: f64) -> Result<()> {
        if self.kind == SafetyKind::None {
            return Ok(());
        }
        let contacts = self.contacts(env)?;
        match self.kind {
            SafetyKind::None => {}
            SafetyKind::PotentialField => self.repel(&contacts, qdot, vmax),
            SafetyKind::Cbf => {
                if !self.barrier(env, &contacts, qdot, vmax) {
                    self.repel(&contacts, qdot, vmax);
                }
            }
        }
        Ok(())
    }

    /// The nearest link of every sphere within `influence_m`.
    fn contacts(&self, env: &ArmEnv) -> Result<Vec<Contact>> {
        let robot = env.robot();
        let model = env.collision_model();
        let poses = robot.fk_vec(env.q())?;
        let t = env.time_s();
        let dof = robot.dof();
        let mut jac = Matrix6xX::zeros(dof);
        let mut out = Vec::new();
        for ((r, m), v) in env.obstacles().iter().zip(env.obstacle_velocities_at(t)) {
            let c = veer_collision::ObstacleMotion::position_at(m, t);
            let Some(ld) = model.closest(&poses, &Sphere::new(c, *r))? else {
                continue;
            };
            if ld.signed_distance_m >= self.influence_m {
                continue;
            }
            let normal = (c - ld.point_on_sphere_m)
                .try_normalize(1e-12)
                .unwrap_or_else(Vector3::z);
            let p_link: Point3<f64> = poses[ld.link].inverse_transform_point(&ld.point_on_link_m);
            robot
                .jacobian_from_poses(&poses, ld.link, &p_link, &mut jac)
                .map_err(EnvError::from)?;
            let jv: Vec<[f64; 3]> = (0..dof)
                .map(|j| [jac[(0, j)], jac[(1, j)], jac[(2, j)]])
                .collect();
            let row = jv
                .iter()
                .map(|c| normal.x * c[0] + normal.y * c[1] + normal.z * c[2])
                .collect();
            out.push(Contact {
                distance_m: ld.signed_distance_m,
                normal,
                row,
                jv,
                velocity: v,
            });
        }
        Ok(out)
    }

    /// Adds the repulsive field's joint velocity, then clamps.
    fn repel(&self, contacts: &[Contact], qdot: &mut [f64], vmax: f64) {
        let d0 = self.influence_m;
        for c in contacts {
            let d = c.distance_m.max(1e-3);
            let speed = self.gain * (1.0 / d - 1.0 / d0).max(0.0) / (d * d);
            let v = -c.normal * speed;
            // damped pseudo-inverse: Jᵀ (J Jᵀ + λ² I)⁻¹ v
            let mut jjt = Matrix3::identity() * 1e-4;
            for col in &c.jv {
                let u = Vector3::from(*col);
                jjt += u * u.transpose();
            }
            let Some(y) = jjt.try_inverse().map(|m| m * v) else {
                continue;
            };
            for (q, col) in qdot.iter_mut().zip(&c.jv) {
                *q += col[0] * y.x + col[1] * y.y + col[2] * y.z;
            }
        }
        for q in qdot.iter_mut() {
            *q = q.clamp(-vmax, vmax);
        }
    }

    /// The barrier QP; false when it has no solution.
    fn barrier(&self, env: &ArmEnv, contacts: &[Contact], qdot: &mut [f64], vmax: f64) -> bool {
        let dof = qdot.len();
        let margin = env.config().collision_margin_m + self.buffer_m;
        // rows: one per contact, then q <= vmax and -q <= vmax
        let m = contacts.len() + 2 * dof;
        let mut dense = vec![vec![0.0; dof]; m];
        let mut b = vec![0.0; m];
        for (i, c) in contacts.iter().enumerate() {
            dense[i].copy_from_slice(&c.row);
            b[i] = c.normal.dot(&c.velocity) + self.alpha_per_s * (c.distance_m - margin);
        }
        for j in 0..dof {
            let k = contacts.len();
            dense[k + 2 * j][j] = 1.0;
            dense[k + 2 * j + 1][j] = -1.0;
            b[k + 2 * j] = vmax;
            b[k + 2 * j + 1] = vmax;
        }
        let a = csc(&dense, dof);
        let p = CscMatrix::identity(dof);
        let q: Vec<f64> = qdot.iter().map(|v| -v).collect();
        let Ok(settings) = DefaultSettingsBuilder::default()
            .verbose(false)
            .max_iter(50)
            .build()
        else {
            return false;
        };
        let cones = [NonnegativeConeT(m)];
        let Ok(mut solver) = DefaultSolver::new(&p, &q, &a, &b, &cones, settings) else {
            return false;
        };
        solver.solve();
        let ok = matches!(
            solver.solution.status,
            SolverStatus::Solved | SolverStatus::AlmostSolved
        );
        if ok {
            for (o, x) in qdot.iter_mut().zip(&solver.solution.x) {
                *o = x.clamp(-vmax, vmax);
            }
        }
        ok
    }
}

/// A dense `rows x cols` matrix in compressed sparse columns.
fn csc(dense: &[Vec<f64>], cols: usize) -> CscMatrix<f64> {
    let mut colptr = vec![0];
    let (mut rowval, mut nzval) = (Vec::new(), Vec::new());
    for j in 0..cols {
        for (i, row) in dense.iter().enumerate() {
            if row[j] != 0.0 {
                rowval.push(i);
                nzval.push(row[j]);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(dense.len(), cols, colptr, rowval, nzval)
}
