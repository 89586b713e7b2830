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
//!   to escape within the speed limits) the potential field answers instead, or, with
//!   [`CbfFallback::Relaxed`], the same program with a slack on each barrier, weighted far above
//!   the tracking term: the command that lets the barriers fall least faster than allowed.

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

/// What the control barrier does when its program has no solution.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum CbfFallback {
    /// The potential field answers. Default.
    #[default]
    PotentialField,
    /// The program with a slack on each barrier (weight [`RELAXED_WEIGHT`]): the command within
    /// full speed that violates the barriers least, nearest to the one asked for.
    Relaxed,
}

/// Weight of the squared slack of a barrier against the squared command error, `(rad/s)² / (m/s)²`.
pub const RELAXED_WEIGHT: f64 = 1e4;

/// Settings of the safety layer.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SafetyConfig {
    /// The layer. Default none.
    pub kind: SafetyKind,
    /// Spheres nearer than this (signed distance) act on the command, m, in `[0, 10]`. Default
    /// 0.15.
    pub influence_m: f64,
    /// Potential field: gain of the repulsive speed, m³/s, in `[0, 1000]`. Default 0.002
    /// (0.13 m/s at 5 cm, 0.5 m/s at 3 cm, within the default influence).
    pub gain: f64,
    /// Control barrier: how fast a barrier may fall relative to its value, 1/s, in `[0, 10,000]`.
    /// Default 4.
    pub alpha_per_s: f64,
    /// Control barrier: distance kept beyond the collision margin, m, in `[0, 10]`. Default 0.02.
    pub buffer_m: f64,
    /// Control barrier: what answers when the program has no solution. Default the potential
    /// field.
    pub fallback: CbfFallback,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        SafetyConfig {
            kind: SafetyKind::None,
            influence_m: 0.15,
            gain: 0.002,
            alpha_per_s: 4.0,
            buffer_m: 0.02,
            fallback: CbfFallback::PotentialField,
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
        self.check()?;
        let contacts = self.contacts(env)?;
        match self.kind {
            SafetyKind::None => {}
            SafetyKind::PotentialField => self.repel(&contacts, qdot, vmax),
            SafetyKind::Cbf => {
                if !self.barrier(env, &contacts, qdot, vmax, false) {
                    let relaxed = self.fallback == CbfFallback::Relaxed
                        && self.barrier(env, &contacts, qdot, vmax, true);
                    if !relaxed {
                        self.repel(&contacts, qdot, vmax);
                    }
                }
            }
        }
        Ok(())
    }

    /// Every field finite and in range (influence, gain and buffer in `[0, 10]` m, `[0, 1000]`
    /// m³/s and `[0, 10]` m, alpha in `[0, 10,000]` 1/s), or [`EnvError::InvalidConfig`].
    pub fn check(&self) -> Result<()> {
        crate::config::check_safety(self)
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

    /// The barrier QP, with a slack on each barrier when `relaxed`; false when it has no
    /// solution.
    fn barrier(
        &self,
        env: &ArmEnv,
        contacts: &[Contact],
        qdot: &mut [f64],
        vmax: f64,
        relaxed: bool,
    ) -> bool {
        let dof = qdot.len();
        let k = contacts.len();
        // variables: the command, then (relaxed) one slack per contact
        let n = if relaxed { dof + k } else { dof };
        let margin = env.config().collision_margin_m + self.buffer_m;
        // rows: one per contact, then q <= vmax and -q <= vmax, then (relaxed) -s <= 0
        let m = k + 2 * dof + if relaxed { k } else { 0 };
        let mut dense = vec![vec![0.0; n]; m];
        let mut b = vec![0.0; m];
        for (i, c) in contacts.iter().enumerate() {
            dense[i][..dof].copy_from_slice(&c.row);
            b[i] = c.normal.dot(&c.velocity) + self.alpha_per_s * (c.distance_m - margin);
            if relaxed {
                dense[i][dof + i] = -1.0;
                dense[k + 2 * dof + i][dof + i] = -1.0;
            }
        }
        for j in 0..dof {
            dense[k + 2 * j][j] = 1.0;
            dense[k + 2 * j + 1][j] = -1.0;
            b[k + 2 * j] = vmax;
            b[k + 2 * j + 1] = vmax;
        }
        let a = csc(&dense, n);
        let weights: Vec<f64> = (0..n)
            .map(|i| if i < dof { 1.0 } else { RELAXED_WEIGHT })
            .collect();
        let p = diagonal(&weights);
        let q: Vec<f64> = (0..n)
            .map(|i| if i < dof { -qdot[i] } else { 0.0 })
            .collect();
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

/// A diagonal matrix in compressed sparse columns.
fn diagonal(d: &[f64]) -> CscMatrix<f64> {
    let n = d.len();
    CscMatrix::new(n, n, (0..=n).collect(), (0..n).collect(), d.to_vec())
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{ArmEnvConfig, ObstacleConfig};

    const LINK: usize = 4;

    /// The arm upright at zero, with one sphere of 5 cm coming at link 4's origin along -x at
    /// `speed_mps`, its surface `gap_m` from the arm's nearest link.
    fn closing_sphere(gap_m: f64, speed_mps: f64) -> ArmEnv {
        let mut c = ArmEnvConfig::paper();
        c.randomize_phase = false;
        c.obstacles.clear();
        let env = ArmEnv::new(c.clone()).unwrap();
        let poses = env.robot().fk_vec(env.q()).unwrap();
        let elbow = poses[LINK].translation.vector;
        let gap_at = |s: f64| {
            let centre = Point3::from(elbow + Vector3::x() * s);
            let d = env
                .collision_model()
                .closest(&poses, &Sphere::new(centre, 0.05));
            d.unwrap().unwrap().signed_distance_m
        };
        // the centre's offset along +x that leaves `gap_m`, by bisection
        let (mut lo, mut hi) = (0.0, 1.0);
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if gap_at(mid) < gap_m {
                lo = mid
            } else {
                hi = mid
            }
        }
        let start = elbow + Vector3::x() * hi;
        let end = elbow - Vector3::x() * 0.5;
        c.obstacles.push(ObstacleConfig {
            radius_m: 0.05,
            start_m: [start.x, start.y, start.z],
            end_m: [end.x, end.y, end.z],
            speed_mps,
            phase: 0.0,
        });
        let mut env = ArmEnv::new(c).unwrap();
        env.reset_episode(Some(0)).unwrap();
        env
    }

    fn full_speed(env: &ArmEnv) -> f64 {
        env.config().action.scale * env.config().action.radps_per_unit
    }

    fn rate(c: &Contact, qdot: &[f64]) -> f64 {
        c.row.iter().zip(qdot).map(|(a, b)| a * b).sum()
    }

    #[test]
    fn the_relaxed_barrier_retreats_as_fast_as_the_joints_allow() {
        let cbf = SafetyConfig {
            kind: SafetyKind::Cbf,
            fallback: CbfFallback::Relaxed,
            ..SafetyConfig::default()
        };
        // faster than any retreat the arm's joints allow at the elbow
        let env = closing_sphere(0.03, 3.0);
        let vmax = full_speed(&env);
        let contacts = cbf.contacts(&env).unwrap();
        assert_eq!(contacts.len(), 1);
        let mut strict = vec![0.0; 7];
        assert!(!cbf.barrier(&env, &contacts, &mut strict, vmax, false));
        // the fastest retreat within the speed box, a linear program solved by hand: each joint
        // at full speed against the sign of its entry of nᵀ J
        let fastest: f64 = -vmax * contacts[0].row.iter().map(|v| v.abs()).sum::<f64>();
        assert!(fastest < -0.1, "the elbow retreats at most {fastest} m/s");
        let mut qdot = vec![0.0; 7];
        cbf.filter(&env, &mut qdot, vmax).unwrap();
        assert!(qdot.iter().all(|v| v.abs() <= vmax));
        let r = rate(&contacts[0], &qdot);
        assert!(
            r < 0.97 * fastest,
            "retreats at {r} m/s of the box's {fastest}"
        );
        // the potential field, the default fallback, retreats no faster
        let mut field = vec![0.0; 7];
        SafetyConfig {
            fallback: CbfFallback::PotentialField,
            ..cbf
        }
        .filter(&env, &mut field, vmax)
        .unwrap();
        assert!(rate(&contacts[0], &field) >= r);
    }

    #[test]
    fn out_of_range_settings_are_refused() {
        let env = closing_sphere(0.16, 0.4);
        for bad in [
            SafetyConfig {
                buffer_m: -1.0,
                ..SafetyConfig::default()
            },
            SafetyConfig {
                alpha_per_s: f64::NAN,
                ..SafetyConfig::default()
            },
            SafetyConfig {
                influence_m: f64::INFINITY,
                ..SafetyConfig::default()
            },
        ] {
            let cbf = SafetyConfig {
                kind: SafetyKind::Cbf,
                ..bad
            };
            let mut qdot = vec![0.0; 7];
            assert!(matches!(
                cbf.filter(&env, &mut qdot, 1.0),
                Err(EnvError::InvalidConfig { .. })
            ));
        }
    }
}
