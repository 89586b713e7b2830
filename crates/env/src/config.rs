//! The scenario: every constant of the environment as a documented config field.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use veer_kinematics::IkConfig;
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
    /// Radius, m.
    pub radius_m: f64,
    /// Segment start, world frame, m.
    pub start_m: [f64; 3],
    /// Segment end, world frame, m.
    pub end_m: [f64; 3],
    /// Speed along the segment, m/s.
    pub speed_mps: f64,
    /// Phase at `t = 0` as a fraction of the period in `[0, 1)` (0: at `start_m` heading to
    /// `end_m`), before the common random phase drawn at reset is added.
    #[serde(default)]
    pub phase: f64,
}

/// Eq. 3: how the policy's action becomes a joint velocity.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ActionConfig {
    /// Factor on the clipped action (eq. 3: 0.5). Default 0.5.
    pub scale: f64,
    /// Standard deviation of the Gaussian added to the scaled action (eq. 3: 0.1); 0 turns it off.
    /// Default 0.1.
    pub noise_std: f64,
    /// Joint velocity per unit of `a_hat`, rad/s (the paper's action is a velocity command; 1 means
    /// `a_hat` is in rad/s). Default 1.0.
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
    /// Eq. 5: weight of `exp(-decay D)`. Default 200.
    pub position_weight: f64,
    /// Eq. 5: decay rate, 1/m. Default 10.
    pub position_decay_per_m: f64,
    /// Eq. 5: numerator of the near term `k / D`, m. Default 25.
    pub near_numerator_m: f64,
    /// Eq. 5: the near term applies when `D <= near_radius_m`. Default 0.2.
    pub near_radius_m: f64,
    /// Eq. 5: `D` is floored at this value in `k / D`, m. Default 1e-3.
    pub min_distance_m: f64,
    /// How eq. 5 enters the reward. Default none (paid every step).
    pub position_shaping: PositionShaping,
    /// The discount of potential-based shaping (the learner's gamma). Default 0.99.
    pub shaping_gamma: f64,
    /// Eq. 6: weight of the clipped projection. Default 2.
    pub direction_weight: f64,
    /// Eq. 6: clip bound of `(p_target - p_ee) . n`, m. Default 2.
    pub direction_clip_m: f64,
    /// Eq. 7: divisor of `-sum 1 / (1 + max(d_i, 0))`. Default 50.
    pub obstacle_divisor: f64,
    /// Eq. 8: weight of `-|a_hat|`. Default 1.
    pub smoothness_weight: f64,
    /// Eq. 8: the norm of `a_hat`. Default L1.
    pub smoothness_norm: SmoothnessNorm,
    /// Eq. 9: divisor of `-||q||`. Default 100.
    pub posture_divisor: f64,
    /// Eq. 10: standard deviation of the exploration reward; 0 turns it off. Default 0.1.
    pub exploration_std: f64,
    /// Added on the step that collides (eq. 11; the episode terminates). Default -1000.
    pub collision_penalty: f64,
    /// Added on the step that succeeds (the episode terminates). Default 40,000: more than the
    /// about 324 / (1 - 0.99) = 32,400 that hovering just outside the success radius earns, so
    /// arriving pays more than hovering (see docs/environment.md).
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
}

/// Settings of the planner-based guidance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GuidanceConfig {
    /// The mode. Default none.
    pub mode: GuidanceMode,
    /// What joint-space planning avoids. Default swept.
    pub plan_obstacles: PlanObstacles,
    /// Extra clearance the plan keeps beyond the collision margin, m. Default 0.02.
    pub clearance_m: f64,
    /// Joint speed of the time-parameterised reference, rad/s (below the agent's 0.5). Default 0.35.
    pub reference_speed_radps: f64,
    /// RRT-Connect settings (range in rad). Default range 0.5, 10,000 iterations and, in effect, no
    /// wall-time budget (1e9 s; JSON has no infinity): a budget in seconds would make a seeded run
    /// depend on how busy the machine is.
    pub planner: PlannerConfig,
    /// Random shortcut attempts on the found path. Default 100.
    pub shortcut_attempts: usize,
    /// Joint-space resolution of edge checks, rad (max-norm). Default 0.02.
    pub edge_resolution_rad: f64,
    /// Inverse kinematics of the goal configuration.
    pub ik: IkConfig,
    /// Collision-free IK goals tried before giving up. Default 20.
    pub ik_attempts: usize,
    /// Seed of the planner (IK goal, RRT, shortcuts) at every reset; `None` seeds it from the
    /// episode's seed, so every episode draws its own path. With a seed and swept obstacles the
    /// reference is the same path in every episode, a function of time alone, which the paper's
    /// observation (`t / t_max`) then shows. Default `None`.
    pub plan_seed: Option<u64>,
    /// Which point of the reference the reward aims at. Default timed.
    pub reference_target: ReferenceTarget,
    /// `Waypoint`: least end-effector distance between consecutive waypoints, m. Default 0.15.
    pub waypoint_spacing_m: f64,
    /// `Waypoint`: the next waypoint is taken when the end effector is this close, m. Default 0.1.
    pub waypoint_tolerance_m: f64,
    /// Latest arrival of a space-time plan, s after its start. Default 6.
    pub spacetime_horizon_s: f64,
    /// `Replan`: how far ahead the reference is checked against the moving obstacles, s. Default 0.5.
    pub replan_lookahead_s: f64,
    /// `Replan`: most re-plans per episode. Default 4.
    pub replan_max: usize,
    /// `Residual`: the reference the feed-forward tracker follows. Default space-time.
    pub residual_reference: ReferenceKind,
    /// `Residual`: joint velocity per unit of `a_hat` added to the tracker, as a fraction of
    /// `action.radps_per_unit`. Default 0.5.
    pub residual_scale: f64,
    /// Proportional gain of the tracker on the position error, 1/s. Default 4.
    pub tracking_gain_per_s: f64,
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
            replan_lookahead_s: 0.5,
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
    /// The end-effector link; default the robot's last link (`lbr_iiwa_link_7` for the iiwa).
    pub ee_link: Option<String>,
    /// Start configuration, rad, movable-joint order. Default all zeros (the iiwa upright).
    pub start_q_rad: Vec<f64>,
    /// The fixed target of the end effector, world frame, m. Default (0.5, 0, 0.4).
    pub target_m: [f64; 3],
    /// The moving spheres.
    pub obstacles: Vec<ObstacleConfig>,
    /// Draw a common phase in `[0, 1)` for all obstacles at every reset (seeded). Default true.
    pub randomize_phase: bool,
    /// Control period, s. Default 1/24 (PyBullet's 10 x 1/240 s).
    pub dt_s: f64,
    /// Episode length in control steps (`t_max = max_steps * dt_s`); reaching it truncates. Default 200.
    pub max_steps: usize,
    /// Eq. 3.
    pub action: ActionConfig,
    /// Eqs. 4–10 and terminal rewards.
    pub reward: RewardConfig,
    /// Eq. 11: collision when the arm-to-sphere surface distance is below this, m. Default 0.01.
    pub collision_margin_m: f64,
    /// Success when the end effector is within this distance of the target, m. Default 0.1.
    pub success_radius_m: f64,
    /// What the observation holds. Default paper.
    pub observation: ObservationMode,
    /// RRT guidance.
    pub guidance: GuidanceConfig,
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
            guidance: GuidanceConfig::default(),
        }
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

    /// Checks every numeric field.
    pub fn validate(&self) -> Result<()> {
        let bad = |field: &'static str, reason: &str| {
            Err(EnvError::InvalidConfig {
                field,
                reason: reason.into(),
            })
        };
        let pos = |v: f64| v.is_finite() && v > 0.0;
        let nonneg = |v: f64| v.is_finite() && v >= 0.0;
        if !pos(self.dt_s) {
            return bad("dt_s", "must be finite and > 0");
        }
        if self.max_steps == 0 {
            return bad("max_steps", "must be >= 1");
        }
        if self.target_m.iter().any(|v| !v.is_finite()) {
            return bad("target_m", "must be finite");
        }
        if self.start_q_rad.iter().any(|v| !v.is_finite()) {
            return bad("start_q_rad", "must be finite");
        }
        for o in &self.obstacles {
            if !pos(o.radius_m) || !nonneg(o.speed_mps) || !o.phase.is_finite() {
                return bad("obstacles", "radius must be > 0, speed >= 0, phase finite");
            }
            if o.start_m.iter().chain(&o.end_m).any(|v| !v.is_finite()) {
                return bad("obstacles", "segment end points must be finite");
            }
        }
        if !nonneg(self.action.scale)
            || !nonneg(self.action.noise_std)
            || !pos(self.action.radps_per_unit)
        {
            return bad(
                "action",
                "scale and noise_std must be >= 0, radps_per_unit > 0",
            );
        }
        if !nonneg(self.collision_margin_m) || !pos(self.success_radius_m) {
            return bad("collision_margin_m/success_radius_m", "must be >= 0 / > 0");
        }
        let r = &self.reward;
        let g = &self.guidance;
        if !(r.shaping_gamma.is_finite() && (0.0..=1.0).contains(&r.shaping_gamma)) {
            return bad("reward.shaping_gamma", "must be in [0, 1]");
        }
        if !pos(g.waypoint_spacing_m) || !nonneg(g.waypoint_tolerance_m) {
            return bad(
                "guidance",
                "waypoint_spacing_m must be > 0, waypoint_tolerance_m >= 0",
            );
        }
        if !pos(r.min_distance_m)
            || !pos(r.obstacle_divisor)
            || !pos(r.posture_divisor)
            || !nonneg(r.exploration_std)
        {
            return bad(
                "reward",
                "min_distance_m, divisors must be > 0, exploration_std >= 0",
            );
        }
        if !pos(g.reference_speed_radps) || !pos(g.edge_resolution_rad) || !nonneg(g.clearance_m) {
            return bad(
                "guidance",
                "reference_speed_radps, edge_resolution_rad must be > 0, clearance_m >= 0",
            );
        }
        if !pos(g.spacetime_horizon_s) || !nonneg(g.replan_lookahead_s) || !nonneg(g.residual_scale)
        {
            return bad(
                "guidance",
                "spacetime_horizon_s > 0, replan_lookahead_s and residual_scale >= 0",
            );
        }
        g.planner.validate()?;
        Ok(())
    }
}
