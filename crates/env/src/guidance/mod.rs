//! Planner-based guidance: the goal configuration by IK, joint-space and space-time plans, and
//! the time-indexed reference the reward follows. The planners' validity checks are
//! `certified`'s.

mod certified;

use certified::CertifiedChecker;

use nalgebra::{Isometry3, Point3, Vector3};
use rand::Rng;
use veer_collision::{BackAndForth, RobotCollisionModel, Sphere, SphereSet};
use veer_kinematics::Robot;
use veer_rrt::{
    DiscreteMotionValidator, JointSpace, Path, RrtConnect, ShortcutConfig, SpaceTimeConfig,
    SpaceTimeRrt, TimingLimits, Trajectory, shortcut,
};

use crate::config::GuidanceConfig;
use crate::error::{EnvError, Result};
use crate::scene::SphereMotion;

/// How long a space-time plan's goal must stay clear after its arrival, s.
pub(crate) const GOAL_HOLD_S: f64 = 0.5;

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
    /// [`RobotCollisionModel::displacement_rates`] of the robot.
    pub rates: &'a [f64],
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

/// Where a goal region's points lie from the target: the axes and the cube's diagonals
/// (unnormalised).
const GOAL_DIRECTIONS: [[f64; 3]; 14] = [
    [1.0, 0.0, 0.0],
    [-1.0, 0.0, 0.0],
    [0.0, 1.0, 0.0],
    [0.0, -1.0, 0.0],
    [0.0, 0.0, 1.0],
    [0.0, 0.0, -1.0],
    [1.0, 1.0, 1.0],
    [-1.0, 1.0, 1.0],
    [1.0, -1.0, 1.0],
    [-1.0, -1.0, 1.0],
    [1.0, 1.0, -1.0],
    [-1.0, 1.0, -1.0],
    [1.0, -1.0, -1.0],
    [-1.0, -1.0, -1.0],
];

impl Planning<'_> {
    /// Whether the arm at `q` keeps more than the threshold from every sphere of `set`: the
    /// collision query's minimum compared with the threshold (decided by its bounds where they
    /// suffice, see [`RobotCollisionModel::clear_of_unchecked`]).
    fn valid(&self, q: &[f64], set: &SphereSet, poses: &mut [Isometry3<f64>]) -> bool {
        self.robot.fk_unchecked(q, poses);
        self.model
            .clear_of_unchecked(poses, set, self.threshold_m, None)
    }

    /// Whether `q` keeps the threshold from every sphere of `spheres`.
    pub fn is_valid(&self, q: &[f64], spheres: &[Sphere]) -> bool {
        let mut poses = vec![Isometry3::identity(); self.robot.num_links()];
        self.valid(q, &SphereSet::new(spheres), &mut poses)
    }

    /// A goal configuration: IK of `target`, collision-free against every sphere set in `avoid`.
    pub fn goal_configuration(
        &self,
        target_m: &Vector3<f64>,
        start_q: &[f64],
        avoid: &[&[Sphere]],
        rng: &mut impl Rng,
    ) -> Result<Vec<f64>> {
        let avoid: Vec<SphereSet> = avoid.iter().map(|s| SphereSet::new(s)).collect();
        self.goal_search(
            target_m,
            start_q,
            &avoid,
            self.config.ik_attempts.max(1),
            rng,
        )
    }

    /// IK of `target_m` from `start_q`, then from random configurations ([`Self::restart`]),
    /// `attempts` in all: the first solution clear of every set of `avoid` or, with
    /// `goal_nearest` when the first attempt's is not, the clear one nearest to `start_q` (the
    /// largest joint difference).
    fn goal_search(
        &self,
        target_m: &Vector3<f64>,
        start_q: &[f64],
        avoid: &[SphereSet],
        attempts: usize,
        rng: &mut impl Rng,
    ) -> Result<Vec<f64>> {
        let mut poses = vec![Isometry3::identity(); self.robot.num_links()];
        let target = Point3::from(*target_m);
        let mut init = start_q.to_vec();
        let mut last_err = None;
        let mut nearest: Option<(f64, Vec<f64>)> = None;
        for attempt in 0..attempts {
            if attempt > 0 {
                init = self.restart(start_q, attempt, rng);
            }
            match self
                .robot
                .ik_position(self.ee_link, &target, &init, &self.config.ik, rng)
            {
                Ok(sol) => {
                    if avoid.iter().all(|s| self.valid(&sol.q, s, &mut poses)) {
                        if attempt == 0 || !self.config.goal_nearest {
                            return Ok(sol.q);
                        }
                        let d = sol
                            .q
                            .iter()
                            .zip(start_q)
                            .map(|(a, b)| (a - b).abs())
                            .fold(0.0, f64::max);
                        if nearest.as_ref().is_none_or(|(best, _)| d < *best) {
                            nearest = Some((d, sol.q));
                        }
                    }
                }
                Err(e) => last_err = Some(e),
            }
        }
        if let Some((_, q)) = nearest {
            return Ok(q);
        }
        Err(match last_err {
            Some(e) => e.into(),
            None => EnvError::InvalidConfig {
                field: "target_m",
                reason: "no collision-free inverse-kinematics goal found".into(),
            },
        })
    }

    /// The initial configuration of IK restart `attempt` (from 1): uniform over the joint
    /// limits or, with `goal_restart_spread_rad`, uniform within `attempt` times it of
    /// `start_q` in each joint, within the limits.
    fn restart(&self, start_q: &[f64], attempt: usize, rng: &mut impl Rng) -> Vec<f64> {
        let spread = self.config.goal_restart_spread_rad;
        if spread <= 0.0 {
            return self.robot.sample_q(rng);
        }
        let half = spread * attempt as f64;
        start_q
            .iter()
            .zip(self.robot.movable_limits())
            .map(|(q, l)| {
                let (lo, hi) = ((q - half).max(l.lower), (q + half).min(l.upper));
                if hi > lo {
                    rng.random_range(lo..=hi)
                } else {
                    *q
                }
            })
            .collect()
    }

    /// [`goal_configuration`](Self::goal_configuration) of `target_m` or, when it has none, of
    /// the first point up to `radius_m` from it that has one: points on 14 directions (the
    /// axes and the cube's diagonals) at half and all of the radius, tried farthest from the
    /// spheres of `avoid` first, the eight farthest at most. With `goal_nearest`, the target
    /// and those points are first tried each by IK from `start_q` alone.
    pub fn goal_configuration_near(
        &self,
        target_m: &Vector3<f64>,
        radius_m: f64,
        start_q: &[f64],
        avoid: &[&[Sphere]],
        rng: &mut impl Rng,
    ) -> Result<Vec<f64>> {
        if self.config.goal_nearest && radius_m > 0.0 {
            let sets: Vec<SphereSet> = avoid.iter().map(|s| SphereSet::new(s)).collect();
            let points = region_points(target_m, radius_m, avoid);
            for p in std::iter::once(target_m).chain(&points) {
                if let Ok(g) = self.goal_search(p, start_q, &sets, 1, rng) {
                    return Ok(g);
                }
            }
        }
        let exact = self.goal_configuration(target_m, start_q, avoid, rng);
        if exact.is_ok() || radius_m <= 0.0 {
            return exact;
        }
        let mut last = exact;
        for p in &region_points(target_m, radius_m, avoid) {
            last = self.goal_configuration(p, start_q, avoid, rng);
            if last.is_ok() {
                return last;
            }
        }
        last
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
        let mut checker = CertifiedChecker::new(self, spheres, None);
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
        obstacles: &[(f64, SphereMotion)],
        rng: &mut impl Rng,
    ) -> Result<Trajectory> {
        let spheres = vec![Sphere::new(Point3::origin(), 0.0); obstacles.len()];
        let mut checker = CertifiedChecker::new(self, &spheres, Some(obstacles));
        let config = SpaceTimeConfig {
            range: self.config.planner.range,
            max_velocity: vec![self.config.reference_speed_radps; self.robot.dof()],
            horizon_s: self.config.spacetime_horizon_s,
            resolution: self.config.edge_resolution_rad,
            time_resolution_s: 0.02,
            goal_hold_s: GOAL_HOLD_S,
            shortcut_attempts: self.config.shortcut_attempts,
            sooner_goal_checks: self.config.spacetime_sooner_goal_checks,
            max_iterations: self.config.planner.max_iterations,
            max_time_s: self.config.planner.max_time_s,
            nearest: self.config.planner.nearest,
            ..SpaceTimeConfig::default()
        };
        let mut planner = SpaceTimeRrt::new(config)?;
        Ok(planner
            .solve(self.space, &mut checker, start, t0_s, goal, rng)?
            .trajectory)
    }
}

/// The points a goal region tries, up to `radius_m` from `target_m`: on the 14 directions of
/// `GOAL_DIRECTIONS` at half and all of the radius, the eight farthest from the spheres of
/// `avoid`, farthest first (the listed order among ties).
fn region_points(target_m: &Vector3<f64>, radius_m: f64, avoid: &[&[Sphere]]) -> Vec<Vector3<f64>> {
    let clearance = |p: &Vector3<f64>| {
        avoid
            .iter()
            .flat_map(|s| s.iter())
            .map(|s| (p - s.center_m.coords).norm() - s.radius_m)
            .fold(f64::INFINITY, f64::min)
    };
    let mut points: Vec<(f64, Vector3<f64>)> = Vec::with_capacity(28);
    for ring in [0.5 * radius_m, radius_m] {
        for d in GOAL_DIRECTIONS {
            let d = Vector3::from(d);
            let p = target_m + d / d.norm() * ring;
            points.push((clearance(&p), p));
        }
    }
    points.sort_by(|a, b| b.0.total_cmp(&a.0));
    points.into_iter().take(8).map(|(_, p)| p).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use veer_collision::ObstacleMotion;
    use veer_rrt::ConfigurationSpace;
    use veer_rrt::{StateValidityChecker, TimedValidityChecker};

    use crate::config::ArmEnvConfig;

    /// The paper's scene: the robot, its model, and the obstacles with a phase.
    struct Scene {
        robot: Robot,
        model: RobotCollisionModel,
        space: JointSpace,
        config: GuidanceConfig,
        rates: Vec<f64>,
        obstacles: Vec<(f64, SphereMotion)>,
    }

    impl Scene {
        fn paper(phase: f64) -> Scene {
            let c = ArmEnvConfig::paper();
            let robot = Robot::kuka_iiwa();
            let model = RobotCollisionModel::from_robot(&robot).unwrap();
            let space = JointSpace::new(robot.lower_limits(), robot.upper_limits()).unwrap();
            let obstacles = c
                .obstacles
                .iter()
                .map(|o| {
                    let m = BackAndForth {
                        start_m: Point3::from(o.start_m),
                        end_m: Point3::from(o.end_m),
                        speed_mps: o.speed_mps,
                        phase,
                    };
                    (o.radius_m, SphereMotion::BackAndForth(m))
                })
                .collect();
            Scene {
                rates: model.displacement_rates(&robot),
                robot,
                model,
                space,
                config: c.guidance,
                obstacles,
            }
        }

        fn planning(&self) -> Planning<'_> {
            Planning {
                robot: &self.robot,
                model: &self.model,
                space: &self.space,
                ee_link: self.robot.last_link(),
                threshold_m: 0.03,
                config: &self.config,
                rates: &self.rates,
            }
        }

        /// The full query's answer.
        fn valid(&self, q: &[f64], spheres: &[Sphere]) -> bool {
            let mut poses = vec![Isometry3::identity(); self.robot.num_links()];
            self.robot.fk_unchecked(q, &mut poses);
            self.model.min_signed_distance_unchecked(&poses, spheres) > 0.03
        }
    }

    /// Walks of states 0.02 rad apart along random segments (as the motion validator asks),
    /// each at its own time for space-time checks.
    fn walks(space: &JointSpace, seed: u64, mut visit: impl FnMut(&[f64], f64)) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let d = space.dimension();
        let (mut a, mut b, mut q) = (vec![0.0; d], vec![0.0; d], vec![0.0; d]);
        for _ in 0..150 {
            space.sample_uniform(&mut rng, &mut a);
            space.sample_uniform(&mut rng, &mut b);
            // mostly short motions near the arm's upright start, where the spheres are
            for (x, y) in a.iter_mut().zip(b.iter_mut()) {
                *x *= 0.4;
                *y = *x + 0.3 * (*y - *x);
            }
            let n = (space.distance(&a, &b) / 0.02).ceil().max(1.0) as usize;
            let t0 = rng.random::<f64>() * 4.0;
            for j in 0..=n {
                let f = j as f64 / n as f64;
                space.interpolate(&a, &b, f, &mut q);
                visit(&q, t0 + 0.5 * f);
            }
        }
    }

    /// The certified checker answers as the full query does, against swept and snapshot
    /// spheres and against the moving spheres in time, and skips many queries doing so.
    #[test]
    fn certified_checks_give_the_full_querys_answers() {
        for phase in [0.0, 0.3, 0.7] {
            let scene = Scene::paper(phase);
            let planning = scene.planning();
            let mut swept = Vec::new();
            for (r, m) in &scene.obstacles {
                swept_spheres(*r, m.as_back_and_forth().unwrap(), &mut swept);
            }
            let snapshot: Vec<Sphere> = scene
                .obstacles
                .iter()
                .map(|(r, m)| Sphere::new(m.position_at(0.0), *r))
                .collect();
            for spheres in [&swept, &snapshot] {
                let mut checker = CertifiedChecker::new(&planning, spheres, None);
                let (mut checks, mut valid) = (0, 0);
                walks(&scene.space, 1, |q, _| {
                    let want = scene.valid(q, spheres);
                    assert_eq!(checker.is_valid(q), want, "{q:?}");
                    checks += 1;
                    valid += usize::from(want);
                });
                assert!(valid > checks / 4 && valid < checks, "{valid} of {checks}");
                assert!(
                    checker.queries < checks * 3 / 4,
                    "{} of {checks}",
                    checker.queries
                );
            }
            let mut checker = CertifiedChecker::new(&planning, &snapshot, Some(&scene.obstacles));
            let mut checks = 0;
            walks(&scene.space, 2, |q, t| {
                let spheres: Vec<Sphere> = scene
                    .obstacles
                    .iter()
                    .map(|(r, m)| Sphere::new(m.position_at(t), *r))
                    .collect();
                assert_eq!(
                    checker.is_valid_at(q, t),
                    scene.valid(q, &spheres),
                    "{q:?} at {t}"
                );
                checks += 1;
            });
            assert!(
                checker.queries < checks * 3 / 4,
                "{} of {checks}",
                checker.queries
            );
        }
    }

    /// With the target covered by a sphere, its own goal configuration fails and a goal
    /// region's search finds one whose end effector is within the radius of the target and
    /// whose arm is clear of the sphere (both checked by forward kinematics and the full
    /// collision query).
    #[test]
    fn a_goal_region_finds_a_free_goal_beside_a_covered_target() {
        let scene = Scene::paper(0.0);
        let planning = scene.planning();
        let target = Vector3::from(ArmEnvConfig::paper().target_m);
        let start = vec![0.0; scene.robot.dof()];
        let sphere = [Sphere::new(
            Point3::from(target + Vector3::new(0.01, 0.0, 0.0)),
            0.01,
        )];
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        assert!(
            planning
                .goal_configuration(&target, &start, &[&sphere], &mut rng)
                .is_err()
        );
        assert!(
            planning
                .goal_configuration_near(&target, 0.0, &start, &[&sphere], &mut rng)
                .is_err()
        );
        let radius = 0.09;
        let q = planning
            .goal_configuration_near(&target, radius, &start, &[&sphere], &mut rng)
            .unwrap();
        let mut poses = vec![Isometry3::identity(); scene.robot.num_links()];
        scene.robot.fk(&q, &mut poses).unwrap();
        let ee = poses[scene.robot.last_link()].translation.vector;
        let tolerance = scene.config.ik.tolerance_m;
        assert!((ee - target).norm() <= radius + tolerance, "{ee:?}");
        assert!(scene.valid(&q, &sphere));
    }

    /// The paper's scene, its target, a start, and a sphere on the elbow of the first goal
    /// that IK finds from that start (which it blocks).
    fn elbow_blocked() -> (Scene, Vector3<f64>, Vec<f64>, [Sphere; 1]) {
        let scene = Scene::paper(0.0);
        let target = Vector3::from(ArmEnvConfig::paper().target_m);
        let start = vec![0.3, 0.4, 0.0, -1.0, 0.0, 0.8, 0.0];
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let q0 = scene
            .planning()
            .goal_configuration(&target, &start, &[], &mut rng)
            .unwrap();
        let mut poses = vec![Isometry3::identity(); scene.robot.num_links()];
        scene.robot.fk(&q0, &mut poses).unwrap();
        let sphere = [Sphere::new(Point3::from(poses[4].translation.vector), 0.08)];
        assert!(!scene.valid(&q0, &sphere));
        (scene, target, start, sphere)
    }

    /// The largest joint difference between `a` and `b`, rad.
    fn joint_distance(a: &[f64], b: &[f64]) -> f64 {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max)
    }

    /// With `goal_nearest`, a goal search whose first inverse kinematics is blocked (a sphere on
    /// that solution's elbow) returns, from the same random restarts, a clear goal at the target
    /// that is never farther from the start than the first clear one, and nearer for some seeds.
    #[test]
    fn the_nearest_goal_is_no_farther_than_the_first() {
        let (mut scene, target, start, sphere) = elbow_blocked();
        let mut poses = vec![Isometry3::identity(); scene.robot.num_links()];
        let far = |q: &[f64]| joint_distance(q, &start);
        let mut nearer = 0;
        for seed in 0..8 {
            let mut goal = |nearest| {
                scene.config.goal_nearest = nearest;
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                scene
                    .planning()
                    .goal_configuration(&target, &start, &[&sphere], &mut rng)
                    .unwrap()
            };
            let (first, nearest) = (goal(false), goal(true));
            assert!(far(&nearest) <= far(&first), "seed {seed}");
            nearer += usize::from(far(&nearest) < far(&first) - 1e-6);
            scene.robot.fk(&nearest, &mut poses).unwrap();
            let ee = poses[scene.robot.last_link()].translation.vector;
            assert!(
                (ee - target).norm() <= scene.config.ik.tolerance_m,
                "{ee:?}"
            );
            assert!(scene.valid(&nearest, &sphere));
        }
        assert!(nearer >= 2, "nearer for {nearer} of 8 seeds");
    }

    /// With `goal_restart_spread_rad`, the restarts start near the arm first: in the blocked
    /// scene above, the nearest clear goal found lies nearer to the start, over 8 seeds in all,
    /// than with restarts drawn over the whole joint range, and stays clear and at the target.
    #[test]
    fn restarts_near_the_arm_find_nearer_goals() {
        let (mut scene, target, start, sphere) = elbow_blocked();
        scene.config.goal_nearest = true;
        let mut poses = vec![Isometry3::identity(); scene.robot.num_links()];
        let far = |q: &[f64]| joint_distance(q, &start);
        let (mut uniform, mut local) = (0.0, 0.0);
        for seed in 0..8 {
            let mut goal = |spread| {
                scene.config.goal_restart_spread_rad = spread;
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                scene
                    .planning()
                    .goal_configuration(&target, &start, &[&sphere], &mut rng)
                    .unwrap()
            };
            let (u, l) = (goal(0.0), goal(0.15));
            uniform += far(&u);
            local += far(&l);
            scene.robot.fk(&l, &mut poses).unwrap();
            let ee = poses[scene.robot.last_link()].translation.vector;
            assert!((ee - target).norm() <= scene.config.ik.tolerance_m);
            assert!(scene.valid(&l, &sphere));
            for (q, limit) in l.iter().zip(scene.robot.movable_limits()) {
                assert!(limit.lower <= *q && *q <= limit.upper);
            }
        }
        assert!(
            local < 0.8 * uniform,
            "mean {} rad near, {} uniform",
            local / 8.0,
            uniform / 8.0
        );
    }
}
