#![doc = include_str!("../README.md")]
//!
//! ## Features
//!
//! - [`ArmEnv`] with Gymnasium semantics through [`veer_rl::Environment`]: `reset(seed)`,
//!   `step(action)` with `terminated` and `truncated` apart; [`ArmEnv::info`] has every reward term.
//! - [`ArmEnvConfig`] (serde, TOML or JSON): every constant of the paper as a documented field;
//!   [`ArmEnvConfig::paper`] is the paper's scene.
//! - Guidance ([`GuidanceMode`]): none, RRT reference (the paper), space-time reference, re-planning,
//!   residual control.
//! - [`VecEnv`]: many copies stepped in parallel with auto-reset; [`ArmBatch`]: the arm scene's
//!   copies stepped into flat buffers, with either auto-reset convention ([`Autoreset`]).
//! - [`ScriptedPolicy`]: zero, random, straight-line and reference-tracking baselines.
//!
//! ## Limitations
//!
//! - Kinematic: joint velocities are integrated and clamped to the limits; no dynamics, no floor,
//!   no self-collision (the paper's collision rule, eq. 11, concerns the obstacles only).
//! - Obstacles move back and forth along segments (the paper's motion); other motions need code.

mod arm_env;
mod batch;
mod config;
mod error;
pub mod export;
mod guidance;
pub mod motion_model;
mod policy;
mod reward;
mod safety;
mod scene;
mod vec_env;

pub use arm_env::{ArmEnv, EpisodeSummary, ObservationField, Outcome, StepInfo};
pub use batch::{ArmBatch, Autoreset, BatchStep};
pub use config::{
    ActionConfig, ArmEnvConfig, GuidanceConfig, GuidanceMode, ObservationMode, ObstacleConfig,
    PlanObstacles, PositionShaping, Prediction, ReferenceKind, ReferenceTarget, RewardConfig,
    RobotSource, SceneFamily, SmoothnessNorm,
};
pub use error::{EnvError, Result};
pub use guidance::Reference;
pub use motion_model::MotionModel;
pub use policy::ScriptedPolicy;
pub use reward::{
    RewardTerms, direction_reward, obstacle_reward, position_reward, posture_reward,
    smoothness_reward,
};
pub use safety::{CbfFallback, RELAXED_WEIGHT, SafetyConfig, SafetyKind};
pub use scene::{ConstantVelocity, DrawnScene, SphereMotion, Waypoints};
pub use vec_env::{VecEnv, VecEnvError};
pub use veer_collision::{ModelGeometry, ObstacleMotion};
/// The environment trait and its spaces, re-exported so that users of the env need no other crate.
pub use veer_rl::{BoxSpace, Environment, InfoMap, Step};
