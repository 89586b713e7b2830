#![doc = include_str!("../README.md")]

mod checker;
pub mod convert;
mod error;
mod hull;
mod mesh;
mod model;
mod obstacle;
mod self_collision;
mod shape;

pub use checker::{
    ArmChecker, CheckerConfig, DEFAULT_MARGIN_M, MotionCheck, MotionStatus, Scratch,
};
pub use error::{CollisionError, Result};
pub use hull::{FitOptions, FitReport, HullSet, LinkHull, SupportPlanes, enclosing_capsule};
pub use model::{
    CollisionLink, DECIDE_EPS_M, LinkDistance, MeshHandling, ModelGeometry, ModelOptions,
    RobotCollisionModel, SphereSet,
};
pub use obstacle::{BackAndForth, Motion, ObstacleMotion, Sphere, SphereObstacle};
pub use self_collision::{
    AllowedCollisionMatrix, DerivedAcm, PairReach, SelfCollision, segment_segment_closest,
};
pub use shape::{CollisionShape, ShapeKind};

pub use parry3d_f64 as parry;
pub use veer_kinematics;
/// The bound on lengths, shared with the kinematics crate: sphere centre coordinates and radii,
/// shape origins and sizes, mesh vertices, m.
pub use veer_kinematics::MAX_LENGTH_M;
