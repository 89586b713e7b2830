//! Planner-based guidance: the goal configuration by IK, joint-space and space-time plans, and
//! the time-indexed reference the reward follows.

use nalgebra::{Isometry3, Point3, Vector3};
use rand::Rng;
use veer_collision::{BackAndForth, ObstacleMotion, RobotCollisionModel, Sphere};
use veer_kinematics::Robot;
use veer_rrt::{
    DiscreteMotionValidator, JointSpace, Path, RrtConnect, ShortcutConfig, SpaceTimeConfig,
    SpaceTimeRrt, TimingLimits, Trajectory, shortcut,
};

use crate::config::GuidanceConfig;
use crate::error::{EnvError, Result};

/// A reference sampled at every control step: joint values and the end effector's position.
#[derive(Debug, Clone, PartialEq)]
pub struct Reference {
    dof: usize,
    q_rad: Vec<f64>,
    ee_m: Vec<Vector3<f64>>,
    end_step: usize,
}

impl Reference {
    /// Samples `trajectory` at `t = k dt` for `k = 0..=max_steps`.
    pub(crate) fn sample(
        trajectory: &Trajectory,
        space: &JointSpace,
        robot: &Robot,
        ee_link: usize,
        dt_s: f64,
        max_steps: usize,
    ) -> Result<Reference> {
        let dof = robot.dof();
        let mut q_rad = vec![0.0; dof * (max_steps + 1)];
        let mut ee_m = Vec::with_capacity(max_steps + 1);
        let mut poses = vec![Isometry3::identity(); robot.num_links()];
        for (k, q) in q_rad.chunks_exact_mut(dof).enumerate() {
            trajectory.sample(space, k as f64 * dt_s, q)?;
            robot.fk(q, &mut poses)?;
            ee_m.push(poses[ee_link].translation.vector);
        }
        let end_step = ((trajectory.end_s() / dt_s).ceil() as usize).min(max_steps + 1);
        Ok(Reference {
            dof,
            q_rad,
            ee_m,
            end_step,
        })
    }

    /// The reference joint values at control step `k` (the last ones after the end).
    pub fn q_at(&self, k: usize) -> &[f64] {
        let k = k.min(self.ee_m.len() - 1);
        &self.q_rad[k * self.dof..(k + 1) * self.dof]
    }

    /// The reference end-effector position at step `k`, m.
    pub fn ee_at(&self, k: usize) -> Vector3<f64> {
        self.ee_m[k.min(self.ee_m.len() - 1)]
    }

    /// The first control step at which the reference has ended.
    pub fn end_step(&self) -> usize {
        self.end_step
    }

    /// Every step's end-effector position, m.
    pub fn ee_path_m(&self) -> &[Vector3<f64>] {
        &self.ee_m
    }
}

/// What a plan needs: the robot, its collision model, and the validity threshold.
pub(crate) struct Planning<'a> {
    pub robot: &'a Robot,
    pub model: &'a RobotCollisionModel,
    pub space: &'a JointSpace,
    pub ee_link: usize,
    /// Minimum surface distance a planned state keeps, m (margin plus clearance).
    pub threshold_m: f64,
    pub config: &'a GuidanceConfig,
}

/// Spheres covering an obstacle's whole segment (a capsule of its radius): spacing `r / 2`,
/// radius `sqrt(r^2 + (r/4)^2)`, so the union contains the capsule.
pub(crate) fn swept_spheres(radius_m: f64, motion: &BackAndForth, out: &mut Vec<Sphere>) {
    let len = (motion.end_m - motion.start_m).norm();
    let spacing = 0.5 * radius_m;
    let n = (len / spacing).ceil().max(1.0) as usize;
    let r = (radius_m * radius_m + 0.25 * spacing * spacing).sqrt();
    for i in 0..=n {
        let u = i as f64 / n as f64;
        out.push(Sphere::new(
            motion.start_m + (motion.end_m - motion.start_m) * u,
            r,
        ));
    }
}

impl Planning<'_> {
    fn valid(&self, q: &[f64], spheres: &[Sphere], poses: &mut [Isometry3<f64>]) -> bool {
        self.robot.fk_unchecked(q, poses);
        self.model.min_signed_distance_unchecked(poses, spheres) > self.threshold_m
    }

    /// A goal configuration: IK of `target`, collision-free against every sphere set in `avoid`.
    pub fn goal_configuration(
        &self,
        target_m: &Vector3<f64>,
        start_q: &[f64],
        avoid: &[&[Sphere]],
        rng: &mut impl Rng,
    ) -> Result<Vec<f64>> {
        let mut poses = vec![Isometry3::identity(); self.robot.num_links()];
        let target = Point3::from(*target_m);
        let mut init = start_q.to_vec();
        let mut last_err = None;
        for attempt in 0..self.config.ik_attempts.max(1) {
            if attempt > 0 {
                init = self.robot.sample_q(rng);
            }
            match self
                .robot
                .ik_position(self.ee_link, &target, &init, &self.config.ik, rng)
            {
                Ok(sol) => {
                    if avoid.iter().all(|s| self.valid(&sol.q, s, &mut poses)) {
                        return Ok(sol.q);
                    }
                }
                Err(e) => last_err = Some(e),
            }
        }
        Err(match last_err {
            Some(e) => e.into(),
            None => EnvError::InvalidConfig {
                field: "target_m",
                reason: "no collision-free inverse-kinematics goal found".into(),
            },
        })
    }

    /// RRT-Connect in joint space against static `spheres`, shortcut, time-parameterised from `t0_s`.
    pub fn plan_joint(
        &self,
        start: &[f64],
        goal: &[f64],
        spheres: &[Sphere],
        t0_s: f64,
        rng: &mut impl Rng,
    ) -> Result<Trajectory> {
        let mut poses = vec![Isometry3::identity(); self.robot.num_links()];
        let mut checker = |q: &[f64]| self.valid(q, spheres, &mut poses);
        let mut motion = DiscreteMotionValidator::new(self.config.edge_resolution_rad)?;
        let mut planner = RrtConnect::new(self.config.planner.clone())?;
        let solution = planner.solve(self.space, &mut checker, &mut motion, start, goal, rng)?;
        let mut path: Path = solution.path;
        shortcut(
            &mut path,
            self.space,
            &mut checker,
            &mut motion,
            &ShortcutConfig {
                attempts: self.config.shortcut_attempts,
            },
            rng,
        )?;
        let limits =
            TimingLimits::uniform_velocity(self.robot.dof(), self.config.reference_speed_radps);
        let trajectory = Trajectory::from_path(&path, self.space, &limits)?;
        if t0_s == 0.0 {
            return Ok(trajectory);
        }
        let times = trajectory.times_s().iter().map(|t| t + t0_s).collect();
        Ok(Trajectory::from_timed_path(
            trajectory.path().clone(),
            times,
        )?)
    }

    /// RRT in space-time from `(start, t0_s)` to `goal`, against `obstacles` moving as given.
    pub fn plan_spacetime(
        &self,
        start: &[f64],
        t0_s: f64,
        goal: &[f64],
        obstacles: &[(f64, BackAndForth)],
        rng: &mut impl Rng,
    ) -> Result<Trajectory> {
        let mut poses = vec![Isometry3::identity(); self.robot.num_links()];
        let mut spheres = vec![Sphere::new(Point3::origin(), 0.0); obstacles.len()];
        let mut checker = |q: &[f64], t_s: f64| {
            for (s, (r, m)) in spheres.iter_mut().zip(obstacles) {
                *s = Sphere::new(m.position_at(t_s), *r);
            }
            self.valid(q, &spheres, &mut poses)
        };
        let config = SpaceTimeConfig {
            range: self.config.planner.range,
            max_velocity: vec![self.config.reference_speed_radps; self.robot.dof()],
            horizon_s: self.config.spacetime_horizon_s,
            resolution: self.config.edge_resolution_rad,
            time_resolution_s: 0.02,
            goal_hold_s: 0.5,
            shortcut_attempts: self.config.shortcut_attempts,
            max_iterations: self.config.planner.max_iterations,
            max_time_s: self.config.planner.max_time_s,
            ..SpaceTimeConfig::default()
        };
        let mut planner = SpaceTimeRrt::new(config)?;
        Ok(planner
            .solve(self.space, &mut checker, start, t0_s, goal, rng)?
            .trajectory)
    }
}
