//! [`ArmEnv`]: the paper's scene behind a Gymnasium-style step API. The episode's guidance
//! (planning, re-planning, the reference's targets, tracking) is in `guide`, the checks
//! [`ArmEnv::new`] makes of a scenario in `feasibility`.

mod feasibility;
mod guide;

use feasibility::{check_reach, check_start};

use nalgebra::{Isometry3, Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};
use veer_collision::{BackAndForth, ModelOptions, ObstacleMotion, RobotCollisionModel, Sphere};

use crate::motion_model::MotionModel;
use crate::safety::SafetyKind;
use crate::scene::{DrawnScene, SceneContext, SphereMotion};
use veer_kinematics::Robot;
use veer_rl::{BoxSpace, Environment, InfoMap, Step};
use veer_rrt::JointSpace;

use crate::config::{
    ArmEnvConfig, GuidanceMode, ObservationMode, PositionShaping, Prediction, RobotSource,
};
use crate::error::{EnvError, Result};
use crate::guidance::Reference;
use crate::reward::{
    RewardTerms, direction_reward, obstacle_reward, position_reward, posture_reward,
    smoothness_reward,
};

/// Named random streams split from one episode seed.
const STREAM_PHASE: u64 = 1;
const STREAM_ACTION_NOISE: u64 = 2;
const STREAM_EXPLORATION: u64 = 3;
const STREAM_PLANNER: u64 = 4;
const STREAM_EPISODES: u64 = 5;
const STREAM_SCENE: u64 = 6;

/// Most joints of a robot in residual mode (the tracker's command is a stack array).
const MAX_RESIDUAL_DOF: usize = 16;

/// How an episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// Still running.
    Running,
    /// The end effector reached the target.
    Success,
    /// The arm came within the margin of an obstacle (eq. 11).
    Collision,
    /// The time limit was reached.
    Timeout,
}

/// What one step did, beyond the reward: every reward term and the geometry behind them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepInfo {
    /// Control step index after the step (1 after the first step).
    pub step: usize,
    /// Every reward term (their sum is the reward).
    pub terms: RewardTerms,
    /// The joint velocity command after eq. 3 (noise included; plus the tracker in residual mode), rad/s.
    pub a_hat: Vec<f64>,
    /// Arm-to-sphere-surface signed distance of each obstacle, m.
    pub obstacle_distances_m: Vec<f64>,
    /// The smallest of them, m.
    pub min_distance_m: f64,
    /// Eq. 11 held on this step.
    pub collision: bool,
    /// The end effector is within the success radius of the target.
    pub success: bool,
    /// End-effector position, m.
    pub ee_m: [f64; 3],
    /// The reward's current target (the reference's, or the final target), m.
    pub reference_target_m: [f64; 3],
    /// Distance of the end effector to the final target, m.
    pub target_distance_m: f64,
    /// How the episode stands after this step.
    pub outcome: Outcome,
}

/// Per-episode summary, reported through [`Environment::episode_info`].
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct EpisodeSummary {
    /// Sum of rewards.
    pub episode_return: f64,
    /// Steps taken.
    pub steps: usize,
    /// Ended in success.
    pub success: bool,
    /// Ended in a collision.
    pub collision: bool,
    /// Smallest arm-to-obstacle distance over the episode, m.
    pub min_distance_m: f64,
    /// Length of the end effector's path, m.
    pub ee_path_length_m: f64,
    /// Whether guidance produced a plan at reset (true when guidance is off).
    pub plan_ok: bool,
    /// Re-plans made (`replan` mode, or every `replan_period_s`).
    pub replans: usize,
    /// Re-plans that failed (the reference was kept).
    pub replan_failures: usize,
    /// A family's scene met every condition of its draw (true for a fixed scene); false marks
    /// an episode that may be unsolvable.
    pub scene_ok: bool,
    /// Draws the family's scene took (0 for a fixed scene).
    pub scene_draws: usize,
}

/// The KUKA iiwa reaching a fixed target while spheres sweep across its way.
///
/// Kinematic: each step integrates the joint velocity command over `dt_s` and clamps the
/// positions to the joint limits; there are no dynamics. Deterministic given the seed passed to
/// [`ArmEnv::reset`] and the actions. A clone is a snapshot: it steps on from the same state
/// without touching the original.
#[derive(Clone)]
pub struct ArmEnv {
    config: ArmEnvConfig,
    robot: Robot,
    model: RobotCollisionModel,
    /// [`RobotCollisionModel::displacement_rates`] (the planner's certificates).
    rates: Vec<f64>,
    space: JointSpace,
    ee_link: usize,
    lower: Vec<f64>,
    upper: Vec<f64>,
    target: Vector3<f64>,
    obs_space: BoxSpace,
    act_space: BoxSpace,
    /// The learned motion model of `prediction = "learned"`, read at construction, and the
    /// index of `motion_quantile` among its quantiles.
    motion_model: Option<(std::sync::Arc<MotionModel>, usize)>,
    // Episode state.
    motions: Vec<(f64, SphereMotion)>,
    /// The step of the last plan (periodic re-planning).
    planned_k: usize,
    q: Vec<f64>,
    k: usize,
    ee: Vector3<f64>,
    /// The end effector at the episode's start, m (one end of a family's way to the target).
    start_ee: Vector3<f64>,
    reference: Option<Reference>,
    /// `Waypoint` guidance: the reference's thinned end-effector path, and the next one's index.
    waypoints: Vec<Vector3<f64>>,
    waypoint: usize,
    /// Potential shaping: eq. 5 at the current state.
    potential: f64,
    goal_q: Option<Vec<f64>>,
    outcome: Outcome,
    summary: EpisodeSummary,
    info: StepInfo,
    rng_noise: ChaCha8Rng,
    rng_explore: ChaCha8Rng,
    rng_plan: ChaCha8Rng,
    rng_episodes: ChaCha8Rng,
    started: bool,
    // Scratch.
    poses: Vec<Isometry3<f64>>,
    spheres: Vec<Sphere>,
    dists: Vec<f64>,
    /// Sphere indices, nearest to the arm first (the `dynamic` observation).
    order: Vec<usize>,
    /// The tracker's command (the `dynamic_command` observation), rad/s.
    command: Vec<f64>,
    obs: Vec<f32>,
}

fn stream(seed: u64, id: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(id);
    rng
}

fn arr(v: &Vector3<f64>) -> [f64; 3] {
    [v.x, v.y, v.z]
}

impl ArmEnv {
    /// The paper's scenario ([`ArmEnvConfig::paper`]) without guidance.
    pub fn paper() -> ArmEnv {
        // The preset is valid by construction and tested.
        ArmEnv::new(ArmEnvConfig::paper()).expect("the paper preset is valid")
    }

    /// Builds the environment; call [`ArmEnv::reset`] before stepping.
    ///
    /// Beyond [`ArmEnvConfig::validate`], checks what needs the robot, without drawing from the
    /// env's random streams or changing anything an episode computes:
    ///
    /// - `start_q_rad` has one entry per joint, within the limits
    ///   ([`EnvError::InvalidConfig`], [`EnvError::Kinematics`]);
    /// - it is not in collision (signed distance below `collision_margin_m`) at `t = 0` in every
    ///   episode with some obstacle: one whose position at reset never varies (a degenerate
    ///   segment, or `randomize_phase = false`), or one that covers the start wherever on its
    ///   segment the random phase puts it ([`EnvError::StartInCollision`]);
    /// - with guidance, the planner can start from it in some episode: it is farther than
    ///   `collision_margin_m + guidance.clearance_m` from the swept segments (joint-space plans
    ///   against `swept` obstacles) or from every obstacle that is there at `t = 0` in every
    ///   episode (snapshot and space-time plans) ([`EnvError::PlanStartBlocked`]);
    /// - `target_m` is within reach: inverse kinematics from `start_q_rad` (`guidance.ik`,
    ///   `guidance.ik_attempts` starts, a fixed seed of its own) brings the end effector within
    ///   `guidance.ik.tolerance_m` when guidance plans, within `success_radius_m` otherwise
    ///   ([`EnvError::TargetUnreachable`]: without it every plan fails, or success is
    ///   impossible);
    /// - residual guidance has at most 16 joints to track ([`EnvError::InvalidConfig`]);
    /// - `guidance.prediction = "learned"`: the model file reads as a [`MotionModel`] that has
    ///   the quantile `guidance.motion_quantile` ([`EnvError::InvalidConfig`]).
    ///
    /// Episodes in which a random phase puts a sphere on the start collide on their first step
    /// and count as collisions; episodes whose plan fails run unguided (`plan_ok = 0`).
    pub fn new(config: ArmEnvConfig) -> Result<ArmEnv> {
        config.validate()?;
        let robot = match &config.robot {
            RobotSource::KukaIiwa => Robot::kuka_iiwa(),
            RobotSource::Urdf { path } => Robot::from_urdf_file(path)?,
        };
        let ee_link = match &config.ee_link {
            Some(name) => robot.link_index(name)?,
            None => robot.last_link(),
        };
        let dof = robot.dof();
        if config.start_q_rad.len() != dof {
            return Err(EnvError::InvalidConfig {
                field: "start_q_rad",
                reason: format!(
                    "has {} entries, the robot has {dof} joints",
                    config.start_q_rad.len()
                ),
            });
        }
        robot.check_limits(&config.start_q_rad)?;
        if config.guidance.mode == GuidanceMode::Residual && dof > MAX_RESIDUAL_DOF {
            return Err(EnvError::InvalidConfig {
                field: "guidance.mode",
                reason: format!(
                    "residual guidance supports at most {MAX_RESIDUAL_DOF} joints, the robot has {dof}"
                ),
            });
        }
        let model = RobotCollisionModel::from_robot_with(
            &robot,
            &ModelOptions::with_geometry(config.resolved_geometry()),
        )?;
        check_start(&config, &robot, &model)?;
        if config.family.is_none() {
            check_reach(&config, &robot, ee_link)?;
        }
        let lower = robot.lower_limits();
        let upper = robot.upper_limits();
        let bounded = |v: &[f64], d: f64| {
            v.iter()
                .map(|x| if x.is_finite() { *x } else { d })
                .collect::<Vec<_>>()
        };
        let (lo, hi) = (
            bounded(&lower, -std::f64::consts::PI),
            bounded(&upper, std::f64::consts::PI),
        );
        let space = JointSpace::new(lo.clone(), hi.clone())?;
        let n_obs = config.obstacles.len();
        let mut obs_lo: Vec<f32> = lo.iter().map(|v| *v as f32).collect();
        let mut obs_hi: Vec<f32> = hi.iter().map(|v| *v as f32).collect();
        obs_lo.push(0.0);
        obs_hi.push(1.0);
        if config.observation.is_dynamic() {
            // no time in this observation; mask slots are in [0, 1]
            obs_lo.pop();
            obs_hi.pop();
            obs_lo.extend(std::iter::repeat_n(-10.0, 6));
            obs_hi.extend(std::iter::repeat_n(10.0, 6));
            for _ in 0..config.sphere_slots() {
                obs_lo.push(0.0);
                obs_hi.push(1.0);
                obs_lo.extend(std::iter::repeat_n(-10.0, 6));
                obs_hi.extend(std::iter::repeat_n(10.0, 6));
            }
            if config.observation == ObservationMode::DynamicCommand {
                let v = (config.action.scale * config.action.radps_per_unit) as f32;
                obs_lo.extend(std::iter::repeat_n(-v, lo.len()));
                obs_hi.extend(std::iter::repeat_n(v, lo.len()));
            }
        } else {
            let extra = match config.observation {
                ObservationMode::Extended => 6 * n_obs + 9,
                _ => 3 * n_obs,
            };
            obs_lo.extend(std::iter::repeat_n(-10.0, extra));
            obs_hi.extend(std::iter::repeat_n(10.0, extra));
        }
        let obs_space = BoxSpace::new(obs_lo, obs_hi).map_err(|e| EnvError::InvalidConfig {
            field: "observation",
            reason: e.to_string(),
        })?;
        let act_space = BoxSpace::uniform(dof, -1.0, 1.0).map_err(|e| EnvError::InvalidConfig {
            field: "action",
            reason: e.to_string(),
        })?;
        let target = Vector3::from(config.target_m);
        let motion_model = match (&config.guidance.motion_model, config.guidance.prediction) {
            (Some(path), Prediction::Learned) => {
                let m = MotionModel::load(path)?;
                let index = m.quantile_index(config.guidance.motion_quantile)?;
                Some((std::sync::Arc::new(m), index))
            }
            _ => None,
        };
        Ok(ArmEnv {
            motion_model,
            q: config.start_q_rad.clone(),
            motions: Vec::new(),
            planned_k: 0,
            k: 0,
            ee: Vector3::zeros(),
            start_ee: Vector3::zeros(),
            reference: None,
            waypoints: Vec::new(),
            waypoint: 0,
            potential: 0.0,
            goal_q: None,
            outcome: Outcome::Running,
            summary: EpisodeSummary::default(),
            info: StepInfo {
                step: 0,
                terms: RewardTerms::default(),
                a_hat: vec![0.0; dof],
                obstacle_distances_m: vec![0.0; n_obs],
                min_distance_m: f64::INFINITY,
                collision: false,
                success: false,
                ee_m: [0.0; 3],
                reference_target_m: config.target_m,
                target_distance_m: 0.0,
                outcome: Outcome::Running,
            },
            rng_noise: stream(0, STREAM_ACTION_NOISE),
            rng_explore: stream(0, STREAM_EXPLORATION),
            rng_plan: stream(0, STREAM_PLANNER),
            rng_episodes: stream(0, STREAM_EPISODES),
            started: false,
            poses: vec![Isometry3::identity(); robot.num_links()],
            spheres: vec![Sphere::new(Point3::origin(), 0.0); n_obs],
            dists: vec![0.0; n_obs],
            order: Vec::new(),
            command: Vec::new(),
            obs: Vec::with_capacity(obs_space_dim(dof, &config)),
            obs_space,
            act_space,
            rates: model.displacement_rates(&robot),
            robot,
            model,
            space,
            ee_link,
            lower,
            upper,
            target,
            config,
        })
    }

    /// The scenario.
    pub fn config(&self) -> &ArmEnvConfig {
        &self.config
    }

    /// The robot.
    pub fn robot(&self) -> &Robot {
        &self.robot
    }

    /// The robot's collision model.
    pub fn collision_model(&self) -> &RobotCollisionModel {
        &self.model
    }

    /// Index of the end-effector link.
    pub fn ee_link(&self) -> usize {
        self.ee_link
    }

    /// Current joint values, rad.
    pub fn q(&self) -> &[f64] {
        &self.q
    }

    /// Current control step (0 after reset).
    pub fn step_index(&self) -> usize {
        self.k
    }

    /// Current time, s.
    pub fn time_s(&self) -> f64 {
        self.k as f64 * self.config.dt_s
    }

    /// The final target, m.
    pub fn target_m(&self) -> Vector3<f64> {
        self.target
    }

    /// Current end-effector position, m.
    pub fn ee_m(&self) -> Vector3<f64> {
        self.ee
    }

    /// The guidance reference of this episode, if any.
    pub fn reference(&self) -> Option<&Reference> {
        self.reference.as_ref()
    }

    /// The collision-free IK goal configuration, when guidance (or [`ArmEnv::ik_goal`]) computed one.
    pub fn goal_q(&self) -> Option<&[f64]> {
        self.goal_q.as_deref()
    }

    /// What the last step did.
    pub fn info(&self) -> &StepInfo {
        &self.info
    }

    /// The episode so far.
    pub fn summary(&self) -> &EpisodeSummary {
        &self.summary
    }

    /// How the episode stands.
    pub fn outcome(&self) -> Outcome {
        self.outcome
    }

    /// The obstacles' centres at time `t_s` of this episode, m.
    pub fn obstacle_positions_at(&self, t_s: f64) -> Vec<Point3<f64>> {
        self.motions
            .iter()
            .map(|(_, m)| m.position_at(t_s))
            .collect()
    }

    /// The obstacles of this episode: radius (m) and motion (phase applied).
    pub fn obstacles(&self) -> &[(f64, SphereMotion)] {
        &self.motions
    }

    /// The obstacles' velocities at time `t_s` of this episode, m/s.
    pub fn obstacle_velocities_at(&self, t_s: f64) -> Vec<Vector3<f64>> {
        self.motions
            .iter()
            .map(|(_, m)| m.velocity_at(t_s))
            .collect()
    }

    /// The scene a family draws for the episode of `seed` (what `reset_episode(Some(seed))`
    /// starts), without planning or changing the env; `None` without a family.
    pub fn draw_scene(&self, seed: u64) -> Option<DrawnScene> {
        let family = self.config.family.as_ref()?;
        let ik = veer_kinematics::IkConfig {
            tolerance_m: family.target_tolerance_m,
            ..self.config.guidance.ik.clone()
        };
        let cx = SceneContext {
            robot: &self.robot,
            model: &self.model,
            ee_link: self.ee_link,
            ik: &ik,
            start_q_rad: &self.config.start_q_rad,
            horizon_s: self.config.max_steps as f64 * self.config.dt_s,
            margin_m: self.config.collision_margin_m,
        };
        Some(family.draw(&cx, &mut stream(seed, STREAM_SCENE)))
    }

    /// Starts an episode. `Some(seed)` reseeds every random stream (obstacle phase or a
    /// family's scene, eq. 3 noise, eq. 10 noise, planner); `None` draws the next seed from the
    /// current streams.
    pub fn reset_episode(&mut self, seed: Option<u64>) -> Result<&[f32]> {
        let seed = seed.unwrap_or_else(|| self.rng_episodes.random());
        let mut rng_phase = stream(seed, STREAM_PHASE);
        self.rng_noise = stream(seed, STREAM_ACTION_NOISE);
        self.rng_explore = stream(seed, STREAM_EXPLORATION);
        self.rng_plan = stream(
            self.config.guidance.plan_seed.unwrap_or(seed),
            STREAM_PLANNER,
        );
        self.rng_episodes = stream(seed, STREAM_EPISODES);
        let common = if self.config.randomize_phase {
            rng_phase.random::<f64>()
        } else {
            0.0
        };
        self.motions = self
            .config
            .obstacles
            .iter()
            .map(|o| {
                (
                    o.radius_m,
                    SphereMotion::BackAndForth(BackAndForth {
                        start_m: Point3::from(o.start_m),
                        end_m: Point3::from(o.end_m),
                        speed_mps: o.speed_mps,
                        phase: (o.phase + common).rem_euclid(1.0),
                    }),
                )
            })
            .collect();
        self.q.copy_from_slice(&self.config.start_q_rad);
        self.summary = EpisodeSummary {
            min_distance_m: f64::INFINITY,
            plan_ok: true,
            scene_ok: true,
            ..EpisodeSummary::default()
        };
        if let Some(scene) = self.draw_scene(seed) {
            self.q.copy_from_slice(&scene.start_q_rad);
            self.target = scene.target_m.coords;
            self.motions = scene.spheres;
            self.summary.scene_ok = scene.ok;
            self.summary.scene_draws = scene.draws;
        }
        self.robot.fk_unchecked(&self.q, &mut self.poses);
        self.ee = self.poses[self.ee_link].translation.vector;
        self.start_ee = self.ee;
        let n = self.motions.len();
        self.spheres.resize(n, Sphere::new(Point3::origin(), 0.0));
        self.dists.resize(n, 0.0);
        self.info.obstacle_distances_m.resize(n, 0.0);
        self.k = 0;
        self.planned_k = 0;
        self.goal_q = None;
        self.reference = None;
        self.outcome = Outcome::Running;
        if self.config.guidance.mode != GuidanceMode::None {
            match self.plan() {
                Ok(r) => self.reference = Some(r),
                Err(_) => self.summary.plan_ok = false,
            }
        }
        self.set_waypoints();
        self.advance_waypoint();
        self.potential = position_reward(
            &self.config.reward,
            (self.current_target(0) - self.ee).norm(),
        );
        self.update_spheres();
        self.model.per_sphere_min_signed_distance_unchecked(
            &self.poses,
            &self.spheres,
            &mut self.dists,
        );
        self.info.step = 0;
        self.info.terms = RewardTerms::default();
        self.info.a_hat.fill(0.0);
        self.info.obstacle_distances_m.copy_from_slice(&self.dists);
        self.info.min_distance_m = self.dists.iter().copied().fold(f64::INFINITY, f64::min);
        self.info.collision = false;
        self.info.success = false;
        self.info.ee_m = arr(&self.ee);
        self.info.reference_target_m = arr(&self.current_target(0));
        self.info.target_distance_m = (self.target - self.ee).norm();
        self.info.outcome = Outcome::Running;
        self.started = true;
        self.write_obs();
        Ok(&self.obs)
    }

    fn update_spheres(&mut self) {
        let t = self.time_s();
        for (s, (r, m)) in self.spheres.iter_mut().zip(&self.motions) {
            *s = Sphere::new(m.position_at(t), *r);
        }
    }

    fn write_obs(&mut self) {
        self.obs.clear();
        self.obs.extend(self.q.iter().map(|v| *v as f32));
        if self.config.observation.is_dynamic() {
            self.write_dynamic_obs();
            if self.config.observation == ObservationMode::DynamicCommand {
                let mut v = std::mem::take(&mut self.command);
                v.resize(self.q.len(), 0.0);
                self.tracking_velocity(&mut v);
                self.obs.extend(v.iter().map(|x| *x as f32));
                self.command = v;
            }
            return;
        }
        self.obs
            .push((self.k as f64 / self.config.max_steps as f64) as f32);
        for s in &self.spheres {
            self.obs.extend(s.center_m.iter().map(|v| *v as f32));
        }
        if self.config.observation == ObservationMode::Extended {
            self.obs.extend(self.ee.iter().map(|v| *v as f32));
            self.obs.extend(self.target.iter().map(|v| *v as f32));
            let r = self.current_target(self.k);
            self.obs.extend(r.iter().map(|v| *v as f32));
            let t = self.time_s();
            let h = 1e-3;
            for (_, m) in &self.motions {
                let v = (m.position_at(t + h) - m.position_at(t - h)) / (2.0 * h);
                self.obs.extend(v.iter().map(|x| *x as f32));
            }
        }
    }

    /// The `dynamic` observation after `q`: the target, the reference's next point, then the
    /// sphere slots, nearest to the arm first (mask, centre, velocity; zeros when empty).
    fn write_dynamic_obs(&mut self) {
        self.obs.extend(self.target.iter().map(|v| *v as f32));
        let next = self.reference_point(self.k + 1);
        self.obs.extend(next.iter().map(|v| *v as f32));
        self.order.clear();
        self.order.extend(0..self.motions.len());
        let d = &self.dists;
        self.order
            .sort_by(|&a, &b| d[a].total_cmp(&d[b]).then(a.cmp(&b)));
        let t = self.time_s();
        for slot in 0..self.config.sphere_slots() {
            match self.order.get(slot) {
                Some(&i) => {
                    self.obs.push(1.0);
                    self.obs
                        .extend(self.spheres[i].center_m.iter().map(|v| *v as f32));
                    let v = self.motions[i].1.velocity_at(t);
                    self.obs.extend(v.iter().map(|x| *x as f32));
                }
                None => self.obs.extend([0.0f32; 7]),
            }
        }
    }

    /// The observation's parts in order, with their units and lengths.
    pub fn observation_fields(&self) -> Vec<ObservationField> {
        observation_fields(self.q.len(), &self.config)
    }

    /// The current observation.
    pub fn observation(&self) -> &[f32] {
        &self.obs
    }

    /// Advances one control period. A wrong-length or non-finite action is an error and leaves
    /// the state unchanged. Returns the reward, `terminated` and `truncated`; the observation is
    /// [`ArmEnv::observation`] and the details [`ArmEnv::info`].
    pub fn step_in_place(&mut self, action: &[f32]) -> Result<(f64, bool, bool)> {
        let dof = self.q.len();
        if action.len() != dof {
            return Err(EnvError::ActionLength {
                expected: dof,
                got: action.len(),
            });
        }
        if let Some((index, &value)) = action.iter().enumerate().find(|(_, a)| !a.is_finite()) {
            return Err(EnvError::NonFiniteAction { index, value });
        }
        if !self.started || self.outcome != Outcome::Running {
            return Err(EnvError::NeedsReset);
        }
        let c = &self.config;
        let dt = c.dt_s;
        // Eq. 3: a_hat = clip(a, -1, 1) * scale + N(0, std), then to rad/s.
        let residual = c.guidance.mode == GuidanceMode::Residual && self.reference.is_some();
        let mut track = [0.0f64; MAX_RESIDUAL_DOF];
        if residual && dof <= track.len() {
            self.tracking_velocity(&mut track[..dof]);
        }
        let unit = c.action.radps_per_unit
            * if residual {
                c.guidance.residual_scale
            } else {
                1.0
            };
        for (i, &a) in action.iter().enumerate() {
            let noise: f64 = if c.action.noise_std > 0.0 {
                c.action.noise_std * self.rng_noise.sample::<f64, _>(StandardNormal)
            } else {
                0.0
            };
            let a_hat = (a as f64).clamp(-1.0, 1.0) * c.action.scale + noise;
            self.info.a_hat[i] = a_hat * unit + track.get(i).copied().unwrap_or(0.0);
        }
        if c.safety.kind != SafetyKind::None {
            let mut cmd = std::mem::take(&mut self.info.a_hat);
            let full = c.action.scale * c.action.radps_per_unit;
            let filtered = c.safety.filter(self, &mut cmd, full);
            self.info.a_hat = cmd;
            filtered?;
        }
        for i in 0..dof {
            self.q[i] = (self.q[i] + self.info.a_hat[i] * dt).clamp(self.lower[i], self.upper[i]);
        }
        self.k += 1;
        let ee_before = self.ee;
        self.robot.fk_unchecked(&self.q, &mut self.poses);
        self.ee = self.poses[self.ee_link].translation.vector;
        self.update_spheres();
        self.model.per_sphere_min_signed_distance_unchecked(
            &self.poses,
            &self.spheres,
            &mut self.dists,
        );
        if self.config.guidance.mode == GuidanceMode::Replan {
            self.maybe_replan();
        } else if self.replan_due() {
            self.replan_now();
        }
        self.advance_waypoint();
        let c = &self.config;
        let min_d = self.dists.iter().copied().fold(f64::INFINITY, f64::min);
        let collision = min_d < c.collision_margin_m;
        let goal = self.current_target(self.k);
        let to_goal = goal - self.ee;
        let target_distance = (self.target - self.ee).norm();
        let success = !collision && target_distance <= c.success_radius_m;
        let r = &c.reward;
        let terminal = collision || success;
        let (position, potential) = match r.position_shaping {
            PositionShaping::None => (position_reward(r, to_goal.norm()), 0.0),
            PositionShaping::Potential => {
                let phi = if terminal {
                    0.0
                } else {
                    position_reward(r, to_goal.norm())
                };
                (r.shaping_gamma * phi - self.potential, phi)
            }
        };
        let terms = RewardTerms {
            position,
            direction: direction_reward(r, &to_goal, &(self.ee - ee_before)),
            obstacle: obstacle_reward(r, &self.dists),
            smoothness: smoothness_reward(r, &self.info.a_hat),
            posture: posture_reward(r, &self.q),
            exploration: if r.exploration_std > 0.0 {
                r.exploration_std * self.rng_explore.sample::<f64, _>(StandardNormal)
            } else {
                0.0
            },
            collision: if collision { r.collision_penalty } else { 0.0 },
            success: if success { r.success_bonus } else { 0.0 },
        };
        let reward = terms.total();
        let terminated = collision || success;
        let truncated = !terminated && self.k >= c.max_steps;
        self.outcome = if collision {
            Outcome::Collision
        } else if success {
            Outcome::Success
        } else if truncated {
            Outcome::Timeout
        } else {
            Outcome::Running
        };
        self.potential = potential;
        let s = &mut self.summary;
        s.episode_return += reward;
        s.steps = self.k;
        s.success = success;
        s.collision = collision;
        s.min_distance_m = s.min_distance_m.min(min_d);
        s.ee_path_length_m += (self.ee - ee_before).norm();
        let info = &mut self.info;
        info.step = self.k;
        info.terms = terms;
        info.obstacle_distances_m.copy_from_slice(&self.dists);
        info.min_distance_m = min_d;
        info.collision = collision;
        info.success = success;
        info.ee_m = arr(&self.ee);
        info.reference_target_m = arr(&goal);
        info.target_distance_m = target_distance;
        info.outcome = self.outcome;
        self.write_obs();
        Ok((reward, terminated, truncated))
    }
}

fn obs_space_dim(dof: usize, config: &ArmEnvConfig) -> usize {
    observation_fields(dof, config).iter().map(|f| f.len).sum()
}

/// One named part of the observation vector.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ObservationField {
    /// What it is, e.g. `q`, `sphere_1.velocity`.
    pub name: String,
    /// Its unit: `rad`, `m`, `m/s`, `1` (a ratio or a mask).
    pub unit: String,
    /// Its length.
    pub len: usize,
}

/// The observation's parts in order, for a robot of `dof` joints (what `write_obs` writes).
fn observation_fields(dof: usize, config: &ArmEnvConfig) -> Vec<ObservationField> {
    let f = |name: String, unit: &str, len| ObservationField {
        name,
        unit: unit.into(),
        len,
    };
    let mut out = vec![f("q".into(), "rad", dof)];
    if config.observation.is_dynamic() {
        out.push(f("target".into(), "m", 3));
        out.push(f("reference_next".into(), "m", 3));
        for slot in 1..=config.sphere_slots() {
            out.push(f(format!("sphere_{slot}.mask"), "1", 1));
            out.push(f(format!("sphere_{slot}.centre"), "m", 3));
            out.push(f(format!("sphere_{slot}.velocity"), "m/s", 3));
        }
        if config.observation == ObservationMode::DynamicCommand {
            out.push(f("tracker_command".into(), "rad/s", dof));
        }
        return out;
    }
    out.push(f("t_over_t_max".into(), "1", 1));
    let n = config.obstacles.len();
    for i in 1..=n {
        out.push(f(format!("obstacle_{i}.centre"), "m", 3));
    }
    if config.observation == ObservationMode::Extended {
        out.push(f("end_effector".into(), "m", 3));
        out.push(f("target".into(), "m", 3));
        out.push(f("reference_target".into(), "m", 3));
        for i in 1..=n {
            out.push(f(format!("obstacle_{i}.velocity"), "m/s", 3));
        }
    }
    out
}

impl Environment for ArmEnv {
    type Error = EnvError;

    fn observation_space(&self) -> &BoxSpace {
        &self.obs_space
    }

    fn action_space(&self) -> &BoxSpace {
        &self.act_space
    }

    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f32>> {
        Ok(self.reset_episode(seed)?.to_vec())
    }

    fn step(&mut self, action: &[f32]) -> Result<Step> {
        let (reward, terminated, truncated) = self.step_in_place(action)?;
        Ok(Step {
            obs: self.obs.clone(),
            reward,
            terminated,
            truncated,
        })
    }

    fn episode_info(&self) -> InfoMap {
        let s = &self.summary;
        let b = |v: bool| if v { 1.0 } else { 0.0 };
        InfoMap::from([
            ("success".to_string(), b(s.success)),
            ("collision".to_string(), b(s.collision)),
            ("timeout".to_string(), b(!s.success && !s.collision)),
            ("min_distance_m".to_string(), s.min_distance_m),
            ("ee_path_length_m".to_string(), s.ee_path_length_m),
            ("plan_ok".to_string(), b(s.plan_ok)),
            ("replans".to_string(), s.replans as f64),
            ("scene_ok".to_string(), b(s.scene_ok)),
        ])
    }

    fn name(&self) -> &str {
        "veer-arm"
    }
}
