#![doc = include_str!("../README.md")]

/// Robot models from URDF: forward kinematics, Jacobians, inverse kinematics.
pub use veer_kinematics as kinematics;

/// Robot links against (moving) sphere obstacles: signed distances, self-collision, certified motion checks.
pub use veer_collision as collision;

/// Sampling-based planning over any configuration space: RRT, RRT-Connect, shortcutting, time parameterisation, space-time planning.
pub use veer_rrt as rrt;
