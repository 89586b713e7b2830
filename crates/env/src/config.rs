//! The scenario: every constant of the environment as a documented config field.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use veer_collision::ModelGeometry;
use veer_kinematics::{IkConfig, Num};
use veer_rrt::PlannerConfig;

use crate::error::{EnvError, Result};

/// Which robot the environment loads.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum RobotSource {
    /// The built-in KUKA LBR iiwa (`veer_kinematics::Robot::kuka_iiwa`). Default.
    #[default]
    KukaIiwa,
    /// A URDF file; the end effector is its last link unless `ee_link` is set.
    Urdf {
        /// Path to the URDF.
        path: PathBuf,
    },
}

/// One sphere moving back and forth along a straight segment at constant speed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleConfig {
    /// Radius, m, in `(0, 10]`; at least a 5000th of the segment's length (the planner covers
    /// the segment with spheres spaced radius / 2, at most 10,000 of them).
    pub radius_m: f64,
    /// Segment start, world frame, m; each coordinate in `[-10, 10]` (the observation space's bounds).
    pub start_m: [f64; 3],
    /// Segment end, world frame, m; each coordinate in `[-10, 10]`.
    pub end_m: [f64; 3],
    /// Speed along the segment, m/s, in `[0, 10]` (the extended observation's velocity bounds).
    pub speed_mps: f64,
    /// Phase at `t = 0` as a fraction of the period in `[0, 1)` (0: at `start_m` heading to
    /// `end_m`), before the common random phase drawn at reset is added. With speed 0 the
    /// sphere stands still at that point of its segment (at a random one with `randomize_phase`).
    #[serde(default)]
    pub phase: f64,
}

/// Eq. 3: how the policy's action becomes a joint velocity.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ActionConfig {
    /// Factor on the clipped action (eq. 3: 0.5), in `[0, 10]`. Default 0.5.
    pub scale: f64,
    /// Standard deviation of the Gaussian added to the scaled action (eq. 3: 0.1); 0 turns it off.
    /// In `[0, 10]`. Default 0.1.
    pub noise_std: f64,
    /// Joint velocity per unit of `a_hat`, rad/s (the paper's action is a velocity command; 1 means
    /// `a_hat` is in rad/s), in `(0, 10]`. Default 1.0.
    pub radps_per_unit: f64,
}

impl Default for ActionConfig {
    fn default() -> Self {
        ActionConfig {
            scale: 0.5,
            noise_std: 0.1,
            radps_per_unit: 1.0,
        }
    }
}

/// The norm used by the smoothness term (eq. 8).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SmoothnessNorm {
    /// `sum |a_hat_i|` (the paper writes `|a_hat|`, not `||a_hat||`). Default.
    #[default]
    L1,
    /// `||a_hat||_2`.
    L2,
}

/// How eq. 5's position term enters the reward.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum PositionShaping {
    /// Eq. 5 is paid on every step (the paper). Default.
    #[default]
    None,
    /// Eq. 5 is a potential `Phi`, and the step pays `gamma Phi(s') - Phi(s)` (Ng, Harada and
    /// Russell 1999), with `Phi = 0` at termination: the optimal policies are those of the
    /// reward without the term, so hovering near the target earns nothing and only arriving pays.
    Potential,
}

/// Eqs. 4–10 and the terminal rewards. Every constant of the paper is a field.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RewardConfig {
    /// Eq. 5: weight of `exp(-decay D)`, in `[0, 1e9]`. Default 200.
    pub position_weight: f64,
    /// Eq. 5: decay rate, 1/m, in `[0, 1000]`. Default 10.
    pub position_decay_per_m: f64,
    /// Eq. 5: numerator of the near term `k / D`, m, in `[0, 1e9]`. Default 25.
    pub near_numerator_m: f64,
    /// Eq. 5: the near term applies when `D <= near_radius_m`, m, in `[0, 10]`. Default 0.2.
    pub near_radius_m: f64,
    /// Eq. 5: `D` is floored at this value in `k / D`, m, in `[1e-6, 10]`. Default 1e-3.
    pub min_distance_m: f64,
    /// How eq. 5 enters the reward. Default none (paid every step).
    pub position_shaping: PositionShaping,
    /// The discount of potential-based shaping (the learner's gamma), in `[0, 1]`. Default 0.99.
    pub shaping_gamma: f64,
    /// Eq. 6: weight of the clipped projection, in `[0, 1e9]`. Default 2.
    pub direction_weight: f64,
    /// Eq. 6: clip bound of `(p_target - p_ee) . n`, m, in `[0, 10]`. Default 2.
    pub direction_clip_m: f64,
    /// Eq. 7: divisor of `-sum 1 / (1 + max(d_i, 0))`, in `[1e-6, 1e9]`. Default 50.
    pub obstacle_divisor: f64,
    /// Eq. 8: weight of `-|a_hat|`, in `[0, 1e9]`. Default 1.
    pub smoothness_weight: f64,
    /// Eq. 8: the norm of `a_hat`. Default L1.
    pub smoothness_norm: SmoothnessNorm,
    /// Eq. 9: divisor of `-||q||`, in `[1e-6, 1e9]`. Default 100.
    pub posture_divisor: f64,
    /// Eq. 10: standard deviation of the exploration reward, in `[0, 1e9]`; 0 turns it off.
    /// Default 0.1.
    pub exploration_std: f64,
    /// Added on the step that collides (eq. 11; the episode terminates), in `[-1e9, 0]`.
    /// Default -1000.
    pub collision_penalty: f64,
    /// Added on the step that succeeds (the episode terminates), in `[0, 1e9]`. Default 40,000:
    /// more than the about 324 / (1 - 0.99) = 32,400 that hovering just outside the success
    /// radius earns, so arriving pays more than hovering (see docs/environment.md).
    pub success_bonus: f64,
}

impl Default for RewardConfig {
    fn default() -> Self {
        RewardConfig {
            position_weight: 200.0,
            position_decay_per_m: 10.0,
            near_numerator_m: 25.0,
            near_radius_m: 0.2,
            min_distance_m: 1e-3,
            position_shaping: PositionShaping::None,
            shaping_gamma: 0.99,
            direction_weight: 2.0,
            direction_clip_m: 2.0,
            obstacle_divisor: 50.0,
            smoothness_weight: 1.0,
            smoothness_norm: SmoothnessNorm::L1,
            posture_divisor: 100.0,
            exploration_std: 0.1,
            collision_penalty: -1000.0,
            success_bonus: 40_000.0,
        }
    }
}

/// What the observation holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ObservationMode {
    /// The paper's 14-D state: `q` (7, rad), `t / t_max` (eq. 2), both obstacle centres (2 x 3, m). Default.
    #[default]
    Paper,
    /// The paper's state, then the end-effector position (3), the final target (3), the current
    /// reference target (3) and the obstacles' velocities (3 each, m/s).
    Extended,
    /// What a policy needs in a scene it cannot foresee, and no more: `q` (7, rad), the target
    /// (3, m), the reference's next point (3, m; the target without guidance), then
    /// `observation_slots` spheres, nearest to the arm first, each as a mask (1 for a sphere, 0
    /// for an empty slot), its centre (3, m) and its velocity (3, m/s).
    Dynamic,
    /// The `dynamic` observation, then the tracker's command (7, rad/s: the guidance's tracking
    /// velocity towards the reference's next step, zeros without a reference), which a residual
    /// adds to.
    DynamicCommand,
}

impl ObservationMode {
    /// Whether it is a `dynamic` layout (sphere slots, no time).
    pub fn is_dynamic(self) -> bool {
        matches!(self, Self::Dynamic | Self::DynamicCommand)
    }
}

/// What the planners know of the spheres' motion.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Prediction {
    /// Their whole motion, which the paper's periodic spheres make known. Default.
    #[default]
    Known,
    /// The present only: each sphere's position and velocity now, extrapolated at constant
    /// velocity (what a robot's perception gives).
    ConstantVelocity,
    /// The present as `ConstantVelocity`, held where the sphere would leave a family's sphere
    /// box (`family.sphere_min_m`..`sphere_max_m`), in which every run of a family's sphere
    /// ends: the sphere's path to the box's wall, not through it. What a planner that knows
    /// the spheres' workspace predicts; on a scene without a family, `ConstantVelocity`.
    ConstantVelocityInBox,
    /// `ConstantVelocityInBox`, held instead where the sphere's run passes closest to the way
    /// from the start's end effector to the target, when it passes within the family's
    /// `crossing_jitter_m` (times sqrt 3) of it: where half of a family's waypoints lie, so where
    /// a sphere heading across the way most often turns. A prior on the family's motion that a
    /// learner could acquire from experience, written by hand; not for the paper's scene.
    ConstantVelocityToWay,
    /// `ConstantVelocityInBox`, held instead where a learned model of the family's motion
    /// (`guidance.motion_model`, a [`MotionModel`](crate::MotionModel) trained on the family's
    /// simulated spheres) puts the sphere's next turn, at its quantile `guidance.motion_quantile`:
    /// the present, and the statistics of the family's turns learned from experience.
    Learned,
    /// A family's whole future as the simulator drew it at reset, every turn to come:
    /// knowledge no robot has. For an upper reference of what planning could reach on a
    /// family (the `oracle_spacetime` baseline), not for a controller to be compared with.
    Oracle,
}

/// How RRT guides the agent (SPEC §4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum GuidanceMode {
    /// No planner: the reward's target is the final target. Default.
    #[default]
    None,
    /// The paper's: RRT-Connect in joint space at reset, shortcut, time-parameterised; the reward's
    /// target is the end effector on that reference at the current time.
    Rrt,
    /// Like `Rrt`, but planned in space-time against the obstacles' known motion.
    SpaceTime,
    /// `Rrt` (against the obstacles at reset), re-planned in space-time whenever the reference
    /// ahead collides with the moving obstacles.
    Replan,
    /// Residual control: a feed-forward tracker follows the reference (planned as
    /// `residual_reference`), and the action corrects it.
    Residual,
}

/// Which reference the residual controller tracks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ReferenceKind {
    /// Joint-space RRT-Connect (against `plan_obstacles`). Default: with swept obstacles the
    /// tracker alone reaches the target in every one of 50 seeded episodes.
    #[default]
    Rrt,
    /// Space-time RRT against the obstacles' motion (the tracker alone: 36% success, the rest
    /// time-outs, as the plan's timing is tight).
    SpaceTime,
}

/// What the joint-space planner avoids.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum PlanObstacles {
    /// Each obstacle's whole segment (spheres along it): the path is valid at every time. Default.
    #[default]
    Swept,
    /// The obstacles where they are at reset (the paper's literal reading).
    Snapshot,
}

/// Which point of the reference the reward's target is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ReferenceTarget {
    /// The end effector on the time-parameterised reference at the current time. Default.
    #[default]
    Timed,
    /// The next waypoint of the reference's end-effector path, thinned to `waypoint_spacing_m`,
    /// advancing when the end effector comes within `waypoint_tolerance_m` (the reading of
    /// `shared/baselines/paper_env.py`); the last waypoint is the target.
    Waypoint,
    /// The final target: the reference guides through the observation, the residual tracker
    /// and the demonstrations only. For a reference re-planned from the arm's own position
    /// (every `replan_period_s`), whose point at the current time is the end effector itself
    /// after each re-plan, so that eq. 5's `25 / D` would pay up to 25,000 per step whatever
    /// the policy does.
    Final,
}

/// Settings of the planner-based guidance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GuidanceConfig {
    /// The mode. Default none.
    pub mode: GuidanceMode,
    /// What joint-space planning avoids. Default swept.
    pub plan_obstacles: PlanObstacles,
    /// Extra clearance the plan keeps beyond the collision margin, m, in `[0, 10]`. Default 0.02.
    pub clearance_m: f64,
    /// Joint speed of the time-parameterised reference, rad/s (below the agent's 0.5), in
    /// `[1e-3, 100]`. Default 0.35.
    pub reference_speed_radps: f64,
    /// RRT-Connect settings (range in rad). Default range 0.5, 10,000 iterations and, in effect, no
    /// wall-time budget (1e9 s; JSON has no infinity): a budget in seconds would make a seeded run
    /// depend on how busy the machine is. Ranges: `range` in `[1e-4, 100]` rad, `goal_bias` in
    /// `[0, 1]`, `max_iterations` in `[1, 1,000,000]` (each may add a tree vertex), `max_time_s`
    /// finite in `(0, 1e9]`.
    pub planner: PlannerConfig,
    /// Random shortcut attempts on the found path, in `[0, 100,000]`. Default 100.
    pub shortcut_attempts: usize,
    /// Joint-space resolution of edge checks, rad (max-norm), in `[1e-5, 10]`. Default 0.02.
    pub edge_resolution_rad: f64,
    /// Inverse kinematics of the goal configuration. Ranges: `tolerance_m` in `(0, 10]`,
    /// `tolerance_rad` in `(0, pi]`, `max_iterations` in `[1, 100,000]`, `restarts` in
    /// `[0, 100,000]`, `damping` in `(0, 1000]`, `max_step` in `(0, 100]`,
    /// `orientation_weight_m_per_rad` in `[0, 100]`.
    pub ik: IkConfig,
    /// Collision-free IK goals tried before giving up, in `[1, 10,000]`. Default 20.
    pub ik_attempts: usize,
    /// Seed of the planner (IK goal, RRT, shortcuts) at every reset; `None` seeds it from the
    /// episode's seed, so every episode draws its own path. With a seed and swept obstacles the
    /// reference is the same path in every episode, a function of time alone, which the paper's
    /// observation (`t / t_max`) then shows. Default `None`.
    pub plan_seed: Option<u64>,
    /// Which point of the reference the reward aims at. Default timed.
    pub reference_target: ReferenceTarget,
    /// `Waypoint`: least end-effector distance between consecutive waypoints, m, in `(0, 10]`.
    /// Default 0.15.
    pub waypoint_spacing_m: f64,
    /// `Waypoint`: the next waypoint is taken when the end effector is this close, m, in
    /// `[0, 10]`. Default 0.1.
    pub waypoint_tolerance_m: f64,
    /// Latest arrival of a space-time plan, s after its start, in `(0, 3600]`. Default 6.
    pub spacetime_horizon_s: f64,
    /// Space-time plans: once a path is found, the edges to the goal at full speed from up to
    /// this many other tree vertices that would arrive sooner are tried, soonest first, and the
    /// first valid one ends the path instead, in `[0, 100,000]`. Default 0 (the first path found).
    pub spacetime_sooner_goal_checks: usize,
    /// `Replan`: how far ahead the reference is checked against the moving obstacles, s, in
    /// `[0, 3600]`. Default 0.5.
    pub replan_lookahead_s: f64,
    /// `Replan`: most re-plans per episode, in `[0, 100,000]`. Default 4.
    pub replan_max: usize,
    /// `Residual`: the reference the feed-forward tracker follows. Default RRT.
    pub residual_reference: ReferenceKind,
    /// `Residual`: joint velocity per unit of `a_hat` added to the tracker, as a fraction of
    /// `action.radps_per_unit`, in `[0, 10]`. Default 0.5.
    pub residual_scale: f64,
    /// Proportional gain of the tracker on the position error, 1/s, in `[0, 10,000]`. Default 4.
    pub tracking_gain_per_s: f64,
    /// What the planners know of the spheres' motion. Default known.
    pub prediction: Prediction,
    /// `rrt`, `space_time` and `residual`: plan again from the current state every this long,
    /// against what the planners know then, s, in `[0, 3600]`; 0 plans once, at reset. A failed
    /// re-plan keeps the reference. Default 0.
    pub replan_period_s: f64,
    /// With `replan_period_s`: a due re-plan keeps the current reference while it stays clear of
    /// the spheres as the planners know them (the collision margin over `replan_lookahead_s`)
    /// and its goal stays free, instead of drawing a new random path each period. Default false.
    pub replan_keep_valid: bool,
    /// With `replan_period_s`: a due re-plan's new plan replaces the current reference only
    /// when it arrives sooner, or when the current one no longer suits: its goal changed, the
    /// arm is more than 0.05 rad from it, or it is not clear (by the planning threshold) of the
    /// spheres as the planners know them now, from now until 0.5 s after its end. Default false.
    pub replan_keep_earlier: bool,
    /// With `replan_period_s`: plans each due re-plan draws from the same state, one after the
    /// other on the planner's random stream; the one that arrives soonest is taken, and the
    /// re-plan fails only when every draw does. In `[1, 16]`. Default 1.
    pub replan_draws: usize,
    /// A goal search whose first inverse kinematics (from the current configuration) is blocked
    /// takes, of the collision-free solutions its restarts find, the one nearest to the current
    /// configuration (the largest joint difference) instead of the first; with a goal region,
    /// the target and the region's points are each tried from the current configuration before
    /// any restart. A new goal then stays on the arm's side. Default false.
    pub goal_nearest: bool,
    /// Goal searches: restart `a` (from 1) of the inverse kinematics starts uniformly within
    /// `a` times this of the current configuration in each joint (within the limits), so that
    /// the first restarts stay near the arm and the later ones reach across its range, rad, in
    /// `[0, 10]`; 0 starts every restart uniformly over the limits. Default 0.
    pub goal_restart_spread_rad: f64,
    /// `prediction = "learned"`: the [`MotionModel`](crate::MotionModel) file (JSON), a path
    /// relative to the working directory. Default none.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub motion_model: Option<PathBuf>,
    /// `prediction = "learned"`: which of the model's quantiles of the turn to hold the
    /// prediction at, one of the model's own, in `(0, 1)`. Default 0.5 (the median).
    pub motion_quantile: f64,
    /// Re-plans of a family's scene: 0 aims every plan at the target itself, with a goal
    /// configuration free of the spheres where they are. Above 0, the goal is sought free of
    /// them both where they are and where the planners predict them at the plan's horizon
    /// (`spacetime_horizon_s` ahead), at the target or, when none is, at points up to this far
    /// from it (in m, below `success_radius_m`, so arriving there is a success). Default 0.
    pub goal_radius_m: f64,
    /// Space-time re-plans: when a re-plan to the target fails, plan instead to a staging goal
    /// up to this far from the target (m; 0: none, the old reference is kept), free of the
    /// spheres where they are and where they are predicted to rest (sought as `goal_radius_m`
    /// seeks one), and wait there; the next re-plan aims at the target again. In `[0, 10]`.
    /// Default 0.
    pub staging_radius_m: f64,
}

impl GuidanceConfig {
    /// The reference the mode plans: space-time for `space_time`, `residual_reference` for
    /// `residual`, joint-space RRT otherwise.
    pub fn reference_kind(&self) -> ReferenceKind {
        match self.mode {
            GuidanceMode::SpaceTime => ReferenceKind::SpaceTime,
            GuidanceMode::Residual => self.residual_reference,
            _ => ReferenceKind::Rrt,
        }
    }

    /// What a joint-space plan at reset avoids: the obstacles where they are in `replan` mode
    /// (the plan is mended as they move), `plan_obstacles` otherwise.
    pub fn joint_plan_obstacles(&self) -> PlanObstacles {
        if self.mode == GuidanceMode::Replan {
            PlanObstacles::Snapshot
        } else {
            self.plan_obstacles
        }
    }
}

impl Default for GuidanceConfig {
    fn default() -> Self {
        GuidanceConfig {
            mode: GuidanceMode::None,
            plan_obstacles: PlanObstacles::Swept,
            clearance_m: 0.02,
            reference_speed_radps: 0.35,
            planner: PlannerConfig {
                max_iterations: 10_000,
                max_time_s: 1e9,
                ..PlannerConfig::default()
            },
            shortcut_attempts: 100,
            edge_resolution_rad: 0.02,
            ik: IkConfig::default(),
            ik_attempts: 20,
            plan_seed: None,
            reference_target: ReferenceTarget::Timed,
            waypoint_spacing_m: 0.15,
            waypoint_tolerance_m: 0.1,
            spacetime_horizon_s: 6.0,
            spacetime_sooner_goal_checks: 0,
            replan_lookahead_s: 0.5,
            prediction: Prediction::Known,
            replan_period_s: 0.0,
            replan_keep_valid: false,
            replan_keep_earlier: false,
            replan_draws: 1,
            goal_nearest: false,
            goal_restart_spread_rad: 0.0,
            motion_model: None,
            motion_quantile: 0.5,
            goal_radius_m: 0.0,
            staging_radius_m: 0.0,
            replan_max: 4,
            residual_reference: ReferenceKind::Rrt,
            residual_scale: 0.5,
            tracking_gain_per_s: 4.0,
        }
    }
}

/// The whole scenario. Load it with [`ArmEnvConfig::from_file`] (TOML or JSON) or start from
/// [`ArmEnvConfig::paper`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ArmEnvConfig {
    /// The robot. Default the built-in iiwa.
    pub robot: RobotSource,
    /// The collision geometry that decides distances and collisions: `fitted` (the URDF's
    /// shapes refined by the built-in iiwa's hulls, fitted to its meshes), `primitives` (the
    /// URDF's own shapes) or `hulls` (the hulls alone, exact and slower). Unset, the robot's
    /// own: fitted for the built-in iiwa, primitives for a URDF file
    /// ([`Self::resolved_geometry`]; runs and the Python env record the resolved value). Fitted
    /// hulls need a robot with the built-in iiwa's links, joints and limits. Default unset.
    pub geometry: Option<ModelGeometry>,
    /// The end-effector link; default the robot's last link (`lbr_iiwa_link_7` for the iiwa).
    pub ee_link: Option<String>,
    /// Start configuration, rad, movable-joint order: one finite value per joint, within the
    /// joint limits, and clear of the obstacles (see [`crate::ArmEnv::new`]). Default all zeros
    /// (the iiwa upright).
    pub start_q_rad: Vec<f64>,
    /// The fixed target of the end effector, world frame, m: each coordinate in `[-10, 10]`, and
    /// within the arm's reach (see [`crate::ArmEnv::new`]). Default (0.5, 0, 0.4).
    pub target_m: [f64; 3],
    /// The moving spheres, at most 64.
    pub obstacles: Vec<ObstacleConfig>,
    /// Draw a common phase in `[0, 1)` for all obstacles at every reset (seeded). Default true.
    pub randomize_phase: bool,
    /// Control period, s, in `[1e-4, 1]`. Default 1/24 (PyBullet's 10 x 1/240 s).
    pub dt_s: f64,
    /// Episode length in control steps (`t_max = max_steps * dt_s`), in `[1, 100,000]` (the
    /// guidance's reference holds one configuration per step); reaching it truncates. Default 200.
    pub max_steps: usize,
    /// Eq. 3.
    pub action: ActionConfig,
    /// Eqs. 4–10 and terminal rewards.
    pub reward: RewardConfig,
    /// Eq. 11: collision when the arm-to-sphere surface distance is below this, m, in `[0, 10]`.
    /// Default 0.01.
    pub collision_margin_m: f64,
    /// Success when the end effector is within this distance of the target, m, in `(0, 10]`.
    /// Default 0.1.
    pub success_radius_m: f64,
    /// What the observation holds. Default paper.
    pub observation: ObservationMode,
    /// `dynamic` observation: the sphere slots, in `[1, 64]`; unset, the most spheres the scene
    /// has (`family.spheres[1]`, or `obstacles`). With fewer slots than spheres the nearest are
    /// shown (a policy evaluated on a family with more spheres than it trained with).
    pub observation_slots: Option<usize>,
    /// RRT guidance.
    pub guidance: GuidanceConfig,
    /// A safety layer on every joint velocity command before it is integrated (the policy's
    /// after eq. 3, with the residual tracker's): a shield that sees only the present
    /// ([`crate::SafetyConfig`]). Default none.
    pub safety: crate::SafetyConfig,
    /// A family of scenes drawn at every reset from the episode's seed (target, start,
    /// spheres and their paths); unset, the fixed scene of `target_m`, `start_q_rad` and
    /// `obstacles` (the paper's). See [`ArmEnvConfig::dynamic`].
    pub family: Option<SceneFamily>,
}

/// A family of scenes no plan at reset can foresee (the `dynamic` preset's defaults).
///
/// At every reset, from the episode's seed: the start (the fixed `start_q_rad`, or drawn), a
/// target in a box in front of the arm, reachable and away from the start's end effector, and
/// 1 to 4 spheres that start clear of the arm and travel in straight runs between waypoints
/// drawn in a box covering the way from the arm to the target (half of them near that way),
/// turning at every waypoint. A scene for which `max_draws` draws could not meet every
/// condition is used as drawn and flagged (`EpisodeSummary::scene_ok`), never dropped.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SceneFamily {
    /// Lower corner of the box the target is drawn in, world frame, m. Default (0.35, -0.45, 0.2).
    pub target_min_m: [f64; 3],
    /// Upper corner of the target box, m. Default (0.70, 0.45, 0.75).
    pub target_max_m: [f64; 3],
    /// Least distance of the target from the start's end effector, m, in `[0, 10]`. Default 0.3.
    pub min_target_distance_m: f64,
    /// The target must be reached by inverse kinematics within this, m, in `(0, 1]` (the
    /// success radius is 0.1 m). Default 0.01.
    pub target_tolerance_m: f64,
    /// Draw the start configuration too (else `start_q_rad`). Default false.
    pub random_start: bool,
    /// A drawn start lies within this fraction of each joint's range around its middle, in
    /// `[0, 1]`. Default 0.5.
    pub start_range_fraction: f64,
    /// Least and most spheres, in `[0, 16]`, least <= most. Default [1, 4].
    pub spheres: [usize; 2],
    /// Radius range, m, in `[0.01, 1]`. Default [0.05, 0.10].
    pub radius_m: [f64; 2],
    /// Speed range, m/s, in `[0, 5]`. Default [0.1, 0.4].
    pub speed_mps: [f64; 2],
    /// Lower corner of the box the spheres start and turn in, m: in front of the arm's fixed
    /// base, so that no sphere can strike a link that cannot move away. Default (0.25, -0.5, 0.15).
    pub sphere_min_m: [f64; 3],
    /// Upper corner of the sphere box, m. Default (0.85, 0.5, 1.2).
    pub sphere_max_m: [f64; 3],
    /// Least clearance of every sphere from the arm at the start, beyond the collision margin,
    /// m, in `[0, 10]`. Default 0.1.
    pub start_clearance_m: f64,
    /// Shortest straight run between two waypoints, m, in `(0, 10]`. Default 0.15.
    pub min_run_m: f64,
    /// Waypoints near the way to the target lie within this of it in each coordinate, m, in
    /// `[0, 10]`. Default 0.1.
    pub crossing_jitter_m: f64,
    /// Draws of a scene before it is used as it is and flagged, in `[1, 10,000]`. Default 100.
    pub max_draws: usize,
}

impl Default for SceneFamily {
    fn default() -> Self {
        SceneFamily {
            target_min_m: [0.35, -0.45, 0.2],
            target_max_m: [0.70, 0.45, 0.75],
            min_target_distance_m: 0.3,
            target_tolerance_m: 0.01,
            random_start: false,
            start_range_fraction: 0.5,
            spheres: [1, 4],
            radius_m: [0.05, 0.10],
            speed_mps: [0.1, 0.4],
            sphere_min_m: [0.25, -0.5, 0.15],
            sphere_max_m: [0.85, 0.5, 1.2],
            start_clearance_m: 0.1,
            min_run_m: 0.15,
            crossing_jitter_m: 0.1,
            max_draws: 100,
        }
    }
}

impl Default for ArmEnvConfig {
    fn default() -> Self {
        ArmEnvConfig::paper()
    }
}

impl ArmEnvConfig {
    /// The paper's scene, hard in SPEC §1's sense: two spheres of 0.08 m sweep at 0.25 m/s, in
    /// opposite directions, across the region between the upright arm and the target
    /// (0.5, 0, 0.4), so that moving straight in joint space collides in most phases.
    pub fn paper() -> Self {
        ArmEnvConfig {
            robot: RobotSource::KukaIiwa,
            geometry: None,
            ee_link: None,
            start_q_rad: vec![0.0; 7],
            target_m: [0.5, 0.0, 0.4],
            obstacles: vec![
                ObstacleConfig {
                    radius_m: 0.08,
                    start_m: [0.45, -0.4, 0.95],
                    end_m: [0.45, 0.4, 0.95],
                    speed_mps: 0.25,
                    phase: 0.0,
                },
                ObstacleConfig {
                    radius_m: 0.08,
                    start_m: [0.60, 0.4, 0.70],
                    end_m: [0.60, -0.4, 0.70],
                    speed_mps: 0.25,
                    phase: 0.0,
                },
            ],
            randomize_phase: true,
            dt_s: 1.0 / 24.0,
            max_steps: 200,
            action: ActionConfig::default(),
            reward: RewardConfig::default(),
            collision_margin_m: 0.01,
            success_radius_m: 0.1,
            observation: ObservationMode::Paper,
            observation_slots: None,
            guidance: GuidanceConfig::default(),
            safety: crate::SafetyConfig::default(),
            family: None,
        }
    }

    /// The `dynamic` family ([`SceneFamily::default`]): random targets, 1 to 4 spheres on
    /// paths no plan at reset foresees, the `dynamic` observation, and planners that see only
    /// the present (constant-velocity predictions, snapshot plans re-planned every 0.25 s when
    /// guided), the reward aimed at the final target (`ReferenceTarget::Final`), and 300 steps (12.5 s: a tracker that waits for a sphere to pass still
    /// arrives). The rest is the paper's (reward, action, margins).
    pub fn dynamic() -> Self {
        let mut c = ArmEnvConfig::paper();
        c.max_steps = 300;
        c.obstacles.clear();
        c.randomize_phase = false;
        c.observation = ObservationMode::Dynamic;
        c.family = Some(SceneFamily::default());
        c.guidance.plan_obstacles = PlanObstacles::Snapshot;
        c.guidance.prediction = Prediction::ConstantVelocity;
        c.guidance.replan_period_s = 0.25;
        c.guidance.reference_target = ReferenceTarget::Final;
        c
    }

    /// The named presets: `paper` ([`Self::paper`]) and `dynamic` ([`Self::dynamic`]).
    pub const PRESETS: [&'static str; 2] = ["paper", "dynamic"];

    /// The preset called `name`, if there is one.
    pub fn preset(name: &str) -> Option<Self> {
        match name {
            "paper" => Some(ArmEnvConfig::paper()),
            "dynamic" => Some(ArmEnvConfig::dynamic()),
            _ => None,
        }
    }

    /// A preset by name ([`Self::PRESETS`]), else a scenario file ([`Self::from_file`]).
    pub fn from_name_or_file(name_or_path: &str) -> Result<Self> {
        match Self::preset(name_or_path) {
            Some(c) if !Path::new(name_or_path).exists() => Ok(c),
            _ => Self::from_file(name_or_path),
        }
    }

    /// The most spheres an episode has: the family's most, or the fixed obstacles.
    pub fn max_spheres(&self) -> usize {
        match &self.family {
            Some(f) => f.spheres[1],
            None => self.obstacles.len(),
        }
    }

    /// The `dynamic` observation's sphere slots ([`Self::observation_slots`], or
    /// [`Self::max_spheres`]).
    pub fn sphere_slots(&self) -> usize {
        self.observation_slots.unwrap_or_else(|| self.max_spheres())
    }

    /// The geometry the environment uses: `geometry`, or the robot's default when unset
    /// (fitted for the built-in iiwa, the URDF's own primitives for a file).
    pub fn resolved_geometry(&self) -> ModelGeometry {
        self.geometry.unwrap_or(match self.robot {
            RobotSource::KukaIiwa => ModelGeometry::Fitted,
            RobotSource::Urdf { .. } => ModelGeometry::Primitives,
        })
    }

    /// Sets `geometry` to [`Self::resolved_geometry`], so that the configuration names it.
    pub fn resolve_geometry(&mut self) {
        self.geometry = Some(self.resolved_geometry());
    }

    /// The same scenario with another guidance mode.
    pub fn with_guidance(mut self, mode: GuidanceMode) -> Self {
        self.guidance.mode = mode;
        self
    }

    /// Reads a scenario from a `.toml` or `.json` file (fields not given keep the paper's values).
    pub fn from_file(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let err = |reason: String| EnvError::Scenario {
            path: path.to_path_buf(),
            reason,
        };
        let text = std::fs::read_to_string(path).map_err(|e| err(e.to_string()))?;
        let config: ArmEnvConfig = if path.extension().is_some_and(|e| e == "json") {
            serde_json::from_str(&text).map_err(|e| err(e.to_string()))?
        } else {
            toml::from_str(&text).map_err(|e| err(e.to_string()))?
        };
        config.validate()?;
        Ok(config)
    }

    /// Checks every numeric field, nested ones included: finite and within the range its doc
    /// gives. The error names the field as a scenario file spells it (`reward.success_bonus`,
    /// `guidance.planner.max_iterations`; for an obstacle, `obstacles.radius_m` with the index
    /// in the reason). Sizes that allocate or loop (`max_steps`, the number of obstacles, the
    /// planner's and IK's iteration limits) are bounded so that no value can exhaust memory.
    ///
    /// Checks that need the robot (the start configuration's length, limits and clearance, the
    /// target's reach) are made by [`crate::ArmEnv::new`].
    pub fn validate(&self) -> Result<()> {
        // The extent of the scene: positions within +-SCENE_M (the observation space's bounds on
        // the obstacle centres and, in the extended observation, the target), lengths up to it.
        const SCENE_M: f64 = 10.0;
        // Magnitude of any reward weight or terminal reward.
        const REWARD_MAX: f64 = 1e9;
        // Smallest divisor or distance floor in the reward (keeps every term finite).
        const REWARD_FLOOR: f64 = 1e-6;
        // Longest time span of guidance settings, s.
        const HOUR_S: f64 = 3600.0;
        self.safety.check()?;
        let r = &self.reward;
        let g = &self.guidance;
        let p = &g.planner;
        let ik = &g.ik;
        for (i, v) in self.start_q_rad.iter().enumerate() {
            if !v.is_finite() {
                return Err(invalid(
                    "start_q_rad",
                    format!("entry {i} must be finite, got {}", Num(*v)),
                ));
            }
        }
        position("target_m", None, &self.target_m, SCENE_M)?;
        if self.obstacles.len() > MAX_OBSTACLES {
            return Err(invalid(
                "obstacles",
                format!(
                    "at most {MAX_OBSTACLES} obstacles, got {}",
                    self.obstacles.len()
                ),
            ));
        }
        for (i, o) in self.obstacles.iter().enumerate() {
            let at = |e: EnvError| match e {
                EnvError::InvalidConfig { field, reason } => EnvError::InvalidConfig {
                    field,
                    reason: format!("obstacles[{i}]: {reason}"),
                },
                e => e,
            };
            check("obstacles.radius_m", o.radius_m, Range::above(0.0, SCENE_M)).map_err(at)?;
            position("obstacles.start_m", Some(i), &o.start_m, SCENE_M)?;
            position("obstacles.end_m", Some(i), &o.end_m, SCENE_M)?;
            check(
                "obstacles.speed_mps",
                o.speed_mps,
                Range::closed(0.0, SCENE_M),
            )
            .map_err(at)?;
            check("obstacles.phase", o.phase, Range::half_open(0.0, 1.0)).map_err(at)?;
            // The planner covers the segment with spheres spaced radius / 2 (`swept_spheres`).
            let len = (0..3)
                .map(|k| (o.end_m[k] - o.start_m[k]).powi(2))
                .sum::<f64>()
                .sqrt();
            let swept = (len / (0.5 * o.radius_m)).ceil();
            if swept > MAX_SWEPT_SPHERES as f64 {
                return Err(invalid(
                    "obstacles.radius_m",
                    format!(
                        "obstacles[{i}]: its {len} m segment needs {swept} planning spheres at \
                         radius / 2 spacing, more than {MAX_SWEPT_SPHERES}: the radius must be \
                         at least segment length / {}",
                        MAX_SWEPT_SPHERES / 2
                    ),
                ));
            }
        }
        check("dt_s", self.dt_s, Range::closed(1e-4, 1.0))?;
        count("max_steps", self.max_steps as u64, 1, MAX_STEPS as u64)?;
        check("action.scale", self.action.scale, Range::closed(0.0, 10.0))?;
        check(
            "action.noise_std",
            self.action.noise_std,
            Range::closed(0.0, 10.0),
        )?;
        check(
            "action.radps_per_unit",
            self.action.radps_per_unit,
            Range::above(0.0, 10.0),
        )?;
        let weight = Range::closed(0.0, REWARD_MAX);
        check("reward.position_weight", r.position_weight, weight)?;
        check(
            "reward.position_decay_per_m",
            r.position_decay_per_m,
            Range::closed(0.0, 1e3),
        )?;
        check("reward.near_numerator_m", r.near_numerator_m, weight)?;
        check(
            "reward.near_radius_m",
            r.near_radius_m,
            Range::closed(0.0, SCENE_M),
        )?;
        check(
            "reward.min_distance_m",
            r.min_distance_m,
            Range::closed(REWARD_FLOOR, SCENE_M),
        )?;
        check(
            "reward.shaping_gamma",
            r.shaping_gamma,
            Range::closed(0.0, 1.0),
        )?;
        check("reward.direction_weight", r.direction_weight, weight)?;
        check(
            "reward.direction_clip_m",
            r.direction_clip_m,
            Range::closed(0.0, SCENE_M),
        )?;
        let divisor = Range::closed(REWARD_FLOOR, REWARD_MAX);
        check("reward.obstacle_divisor", r.obstacle_divisor, divisor)?;
        check("reward.smoothness_weight", r.smoothness_weight, weight)?;
        check("reward.posture_divisor", r.posture_divisor, divisor)?;
        check("reward.exploration_std", r.exploration_std, weight)?;
        check(
            "reward.collision_penalty",
            r.collision_penalty,
            Range::closed(-REWARD_MAX, 0.0),
        )?;
        check("reward.success_bonus", r.success_bonus, weight)?;
        check(
            "collision_margin_m",
            self.collision_margin_m,
            Range::closed(0.0, SCENE_M),
        )?;
        check(
            "success_radius_m",
            self.success_radius_m,
            Range::above(0.0, SCENE_M),
        )?;
        check(
            "guidance.clearance_m",
            g.clearance_m,
            Range::closed(0.0, SCENE_M),
        )?;
        check(
            "guidance.reference_speed_radps",
            g.reference_speed_radps,
            Range::closed(1e-3, 100.0),
        )?;
        check(
            "guidance.planner.range",
            p.range,
            Range::closed(1e-4, 100.0),
        )?;
        check(
            "guidance.planner.goal_bias",
            p.goal_bias,
            Range::closed(0.0, 1.0),
        )?;
        count(
            "guidance.planner.max_iterations",
            p.max_iterations,
            1,
            MAX_PLANNER_ITERATIONS,
        )?;
        check(
            "guidance.planner.max_time_s",
            p.max_time_s,
            Range::above(0.0, 1e9),
        )?;
        count(
            "guidance.shortcut_attempts",
            g.shortcut_attempts as u64,
            0,
            MAX_LOOP_COUNT,
        )?;
        check(
            "guidance.edge_resolution_rad",
            g.edge_resolution_rad,
            Range::closed(1e-5, 10.0),
        )?;
        check(
            "guidance.ik.tolerance_m",
            ik.tolerance_m,
            Range::above(0.0, SCENE_M),
        )?;
        check(
            "guidance.ik.tolerance_rad",
            ik.tolerance_rad,
            Range::above(0.0, std::f64::consts::PI),
        )?;
        count(
            "guidance.ik.max_iterations",
            ik.max_iterations as u64,
            1,
            MAX_LOOP_COUNT,
        )?;
        count(
            "guidance.ik.restarts",
            ik.restarts as u64,
            0,
            MAX_LOOP_COUNT,
        )?;
        check("guidance.ik.damping", ik.damping, Range::above(0.0, 1e3))?;
        check(
            "guidance.ik.max_step",
            ik.max_step,
            Range::above(0.0, 100.0),
        )?;
        check(
            "guidance.ik.orientation_weight_m_per_rad",
            ik.orientation_weight_m_per_rad,
            Range::closed(0.0, 100.0),
        )?;
        count(
            "guidance.ik_attempts",
            g.ik_attempts as u64,
            1,
            MAX_IK_ATTEMPTS,
        )?;
        check(
            "guidance.waypoint_spacing_m",
            g.waypoint_spacing_m,
            Range::above(0.0, SCENE_M),
        )?;
        check(
            "guidance.waypoint_tolerance_m",
            g.waypoint_tolerance_m,
            Range::closed(0.0, SCENE_M),
        )?;
        check(
            "guidance.spacetime_horizon_s",
            g.spacetime_horizon_s,
            Range::above(0.0, HOUR_S),
        )?;
        check(
            "guidance.replan_lookahead_s",
            g.replan_lookahead_s,
            Range::closed(0.0, HOUR_S),
        )?;
        count("guidance.replan_draws", g.replan_draws as u64, 1, 16)?;
        count(
            "guidance.spacetime_sooner_goal_checks",
            g.spacetime_sooner_goal_checks as u64,
            0,
            100_000,
        )?;
        count(
            "guidance.replan_max",
            g.replan_max as u64,
            0,
            MAX_STEPS as u64,
        )?;
        check(
            "guidance.residual_scale",
            g.residual_scale,
            Range::closed(0.0, 10.0),
        )?;
        check(
            "guidance.tracking_gain_per_s",
            g.tracking_gain_per_s,
            Range::closed(0.0, 1e4),
        )?;
        check(
            "guidance.replan_period_s",
            g.replan_period_s,
            Range::closed(0.0, HOUR_S),
        )?;
        check(
            "guidance.motion_quantile",
            g.motion_quantile,
            Range::open(0.0, 1.0),
        )?;
        check(
            "guidance.staging_radius_m",
            g.staging_radius_m,
            Range::closed(0.0, SCENE_M),
        )?;
        check(
            "guidance.goal_restart_spread_rad",
            g.goal_restart_spread_rad,
            Range::closed(0.0, 10.0),
        )?;
        // arriving at the goal is a success: below the success radius
        check(
            "guidance.goal_radius_m",
            g.goal_radius_m,
            Range::half_open(0.0, self.success_radius_m),
        )?;
        if g.prediction == Prediction::Learned && g.motion_model.is_none() {
            return Err(invalid(
                "guidance.motion_model",
                "prediction = \"learned\" needs a model file (`veer motion-model` trains one)"
                    .into(),
            ));
        }
        if let Some(n) = self.observation_slots {
            count("observation_slots", n as u64, 1, MAX_OBSTACLES as u64)?;
        }
        if let Some(f) = &self.family {
            f.validate(SCENE_M)?;
            if !self.observation.is_dynamic() {
                return Err(invalid(
                    "observation",
                    "a family's sphere count varies by episode: use the dynamic observation".into(),
                ));
            }
            if g.mode != GuidanceMode::None && g.prediction == Prediction::Known {
                return Err(invalid(
                    "guidance.prediction",
                    "a family's spheres turn at random times, so planners can know only the \
                     present: use constant_velocity (or oracle, knowingly)"
                        .into(),
                ));
            }
            if g.mode != GuidanceMode::None && g.joint_plan_obstacles() == PlanObstacles::Swept {
                return Err(invalid(
                    "guidance.plan_obstacles",
                    "a family's spheres have no segment to sweep: use snapshot".into(),
                ));
            }
        }
        // The planner's own checks (all implied by the ones above).
        p.validate()?;
        Ok(())
    }
}

impl SceneFamily {
    /// Checks every field against the range its doc gives (the error names it as
    /// `family.FIELD`); positions within `[-scene_m, scene_m]`.
    fn validate(&self, scene_m: f64) -> Result<()> {
        for (field, lo, hi) in [
            (
                "family.target_min_m",
                &self.target_min_m,
                &self.target_max_m,
            ),
            (
                "family.sphere_min_m",
                &self.sphere_min_m,
                &self.sphere_max_m,
            ),
        ] {
            position(field, None, lo, scene_m)?;
            position(field, None, hi, scene_m)?;
            if (0..3).any(|k| lo[k] > hi[k]) {
                return Err(invalid(
                    field,
                    format!("the lower corner {lo:?} must not be above the upper one {hi:?}"),
                ));
            }
        }
        check(
            "family.min_target_distance_m",
            self.min_target_distance_m,
            Range::closed(0.0, scene_m),
        )?;
        check(
            "family.target_tolerance_m",
            self.target_tolerance_m,
            Range::above(0.0, 1.0),
        )?;
        check(
            "family.start_range_fraction",
            self.start_range_fraction,
            Range::closed(0.0, 1.0),
        )?;
        let [lo, hi] = self.spheres;
        count("family.spheres", hi as u64, 0, MAX_FAMILY_SPHERES as u64)?;
        if lo > hi {
            return Err(invalid(
                "family.spheres",
                format!("the least ({lo}) must not exceed the most ({hi})"),
            ));
        }
        for (field, [a, b], range) in [
            ("family.radius_m", self.radius_m, Range::closed(0.01, 1.0)),
            ("family.speed_mps", self.speed_mps, Range::closed(0.0, 5.0)),
        ] {
            check(field, a, range)?;
            check(field, b, range)?;
            if a > b {
                return Err(invalid(
                    field,
                    format!("the least ({a}) must not exceed the most ({b})"),
                ));
            }
        }
        check(
            "family.start_clearance_m",
            self.start_clearance_m,
            Range::closed(0.0, scene_m),
        )?;
        check(
            "family.min_run_m",
            self.min_run_m,
            Range::above(0.0, scene_m),
        )?;
        check(
            "family.crossing_jitter_m",
            self.crossing_jitter_m,
            Range::closed(0.0, scene_m),
        )?;
        count("family.max_draws", self.max_draws as u64, 1, 10_000)?;
        Ok(())
    }
}

/// Most spheres of a family (`family.spheres`).
const MAX_FAMILY_SPHERES: usize = 16;

/// Most control steps per episode (`max_steps`): the guidance's reference holds one
/// configuration per step.
const MAX_STEPS: usize = 100_000;
/// Most obstacles (`obstacles`).
const MAX_OBSTACLES: usize = 64;
/// Most spheres covering one obstacle's segment for planning (`swept_spheres`).
const MAX_SWEPT_SPHERES: usize = 10_000;
/// Most planner iterations (`guidance.planner.max_iterations`): each may add a tree vertex.
const MAX_PLANNER_ITERATIONS: u64 = 1_000_000;
/// Most repetitions of a loop the guidance runs at reset (shortcuts, IK iterations, restarts).
const MAX_LOOP_COUNT: u64 = 100_000;
/// Most IK goals tried per plan (`guidance.ik_attempts`).
const MAX_IK_ATTEMPTS: u64 = 10_000;

fn invalid(field: &'static str, reason: String) -> EnvError {
    EnvError::InvalidConfig { field, reason }
}

/// An interval of allowed values.
#[derive(Clone, Copy)]
struct Range {
    lo: f64,
    lo_open: bool,
    hi: f64,
    hi_open: bool,
}

impl Range {
    /// `[lo, hi]`.
    const fn closed(lo: f64, hi: f64) -> Range {
        Range {
            lo,
            lo_open: false,
            hi,
            hi_open: false,
        }
    }

    /// `(lo, hi]`.
    const fn above(lo: f64, hi: f64) -> Range {
        Range {
            lo,
            lo_open: true,
            hi,
            hi_open: false,
        }
    }

    /// `(lo, hi)`.
    const fn open(lo: f64, hi: f64) -> Range {
        Range {
            lo,
            lo_open: true,
            hi,
            hi_open: true,
        }
    }

    /// `[lo, hi)`.
    const fn half_open(lo: f64, hi: f64) -> Range {
        Range {
            lo,
            lo_open: false,
            hi,
            hi_open: true,
        }
    }

    fn contains(&self, v: f64) -> bool {
        v.is_finite()
            && if self.lo_open {
                v > self.lo
            } else {
                v >= self.lo
            }
            && if self.hi_open {
                v < self.hi
            } else {
                v <= self.hi
            }
    }
}

impl std::fmt::Display for Range {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (l, h) = (
            if self.lo_open { '(' } else { '[' },
            if self.hi_open { ')' } else { ']' },
        );
        write!(f, "{l}{}, {}{h}", Num(self.lo), Num(self.hi))
    }
}

/// The safety layer's settings in range (`safety.*`): influence, gain and buffer in
/// `[0, 10]`, `[0, 1000]` and `[0, 10]`, alpha in `[0, 10,000]` 1/s.
pub(crate) fn check_safety(s: &crate::SafetyConfig) -> Result<()> {
    check(
        "safety.influence_m",
        s.influence_m,
        Range::closed(0.0, 10.0),
    )?;
    check("safety.gain", s.gain, Range::closed(0.0, 1e3))?;
    check("safety.alpha_per_s", s.alpha_per_s, Range::closed(0.0, 1e4))?;
    check("safety.buffer_m", s.buffer_m, Range::closed(0.0, 10.0))
}

/// `v` is finite and in `range`.
fn check(field: &'static str, v: f64, range: Range) -> Result<()> {
    if range.contains(v) {
        Ok(())
    } else {
        Err(invalid(
            field,
            format!("must be finite and in {range}, got {}", Num(v)),
        ))
    }
}

/// `v` is in `[lo, hi]`.
fn count(field: &'static str, v: u64, lo: u64, hi: u64) -> Result<()> {
    if (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(invalid(field, format!("must be in [{lo}, {hi}], got {v}")))
    }
}

/// Every coordinate of `p` is finite and within `[-bound, bound]`; `index` names the obstacle.
fn position(field: &'static str, index: Option<usize>, p: &[f64; 3], bound: f64) -> Result<()> {
    if p.iter().all(|v| v.is_finite() && v.abs() <= bound) {
        return Ok(());
    }
    let prefix = index.map_or(String::new(), |i| format!("obstacles[{i}]: "));
    Err(invalid(
        field,
        format!(
            "{prefix}every coordinate must be finite and in [-{bound}, {bound}] m, got [{}, {}, {}]",
            Num(p[0]),
            Num(p[1]),
            Num(p[2])
        ),
    ))
}
