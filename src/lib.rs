#![doc = include_str!("../README.md")]

/// Robot models from URDF: forward kinematics, Jacobians, inverse kinematics.
pub use veer_kinematics as kinematics;

/// Robot links against (moving) sphere obstacles: signed distances, self-collision, certified motion checks.
pub use veer_collision as collision;

/// Sampling-based planning over any configuration space: RRT, RRT-Connect, shortcutting, time parameterisation, space-time planning.
pub use veer_rrt as rrt;

/// The reinforcement-learning core: the Gymnasium-style environment trait, replay buffer, MLPs, trainer, callbacks.
pub use veer_rl as rl;

/// Soft Actor-Critic on candle.
pub use veer_sac as sac;

/// DDPG on candle.
pub use veer_ddpg as ddpg;

/// The paper's scene: the KUKA iiwa reaching a target past two moving spheres, with RRT guidance.
pub use veer_env as env;

/// The scene as a picture (`veer-render`).
pub use veer_render as render;

/// The experiment end to end: training runs, evaluation, comparison, plots and reports.
pub use veer_experiments as experiments;
