#![doc = include_str!("../README.md")]

mod error;
pub mod nn;
mod path;
mod planner;
mod space;
mod spacetime;
mod stats;
mod trajectory;
mod validity;

pub use error::{Budget, Error, Result, StateIssue};
pub use nn::{AutoNearest, KdTree, LinearScan, NearestNeighbors};
pub use path::{Path, ShortcutConfig, ShortcutStats, resample, shortcut};
pub use planner::{
    MIN_ADVANCE, NearestNeighborKind, PlannerConfig, Rrt, RrtConnect, Solution, SolveStatus,
};
pub use space::{ConfigurationSpace, JointSpace};
pub use spacetime::{SpaceTimeConfig, SpaceTimeRrt, SpaceTimeSolution, TimedValidityChecker};
pub use stats::PlannerStats;
pub use trajectory::{TimingLimits, Trajectory};
pub use validity::{
    ClearanceMotionValidator, DiscreteMotionValidator, LastValid, MotionValidator,
    StateValidityChecker,
};
