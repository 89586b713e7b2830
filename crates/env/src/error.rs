//! The crate's one error type.

/// What can go wrong when building or stepping an [`ArmEnv`](crate::ArmEnv).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EnvError {
    /// The action has the wrong number of entries.
    #[error("action has {got} entries, expected {expected}")]
    ActionLength {
        /// Expected length (the robot's degrees of freedom).
        expected: usize,
        /// Given length.
        got: usize,
    },
    /// The action has a NaN or infinite entry.
    #[error("action[{index}] is not finite ({value})")]
    NonFiniteAction {
        /// Index of the first bad entry.
        index: usize,
        /// Its value.
        value: f32,
    },
    /// `step` was called before `reset`, or after the episode ended.
    #[error("the episode has ended (or was never started): call reset first")]
    NeedsReset,
    /// A configuration value is invalid.
    #[error("invalid config field `{field}`: {reason}")]
    InvalidConfig {
        /// The field.
        field: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// A scenario file could not be read or parsed.
    #[error("cannot load scenario {path}: {reason}")]
    Scenario {
        /// The file.
        path: std::path::PathBuf,
        /// What went wrong.
        reason: String,
    },
    /// From the kinematics crate.
    #[error(transparent)]
    Kinematics(#[from] veer_kinematics::KinematicsError),
    /// From the collision crate.
    #[error(transparent)]
    Collision(#[from] veer_collision::CollisionError),
    /// From the planner.
    #[error(transparent)]
    Planner(#[from] veer_rrt::Error),
}

/// The crate's result type.
pub type Result<T> = std::result::Result<T, EnvError>;
