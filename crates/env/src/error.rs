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
    /// The start configuration is within the collision margin (eq. 11) of an obstacle at
    /// `t = 0` in every episode: of a sphere that sits at the same place at every reset (a
    /// degenerate segment, or `randomize_phase = false`), or one that covers the start wherever
    /// on its segment the random phase puts it. Every episode would end in a collision on its
    /// first step.
    #[error(
        "start_q_rad is in collision with obstacles[{obstacle}] at t = 0 in every episode \
         (arm-to-sphere distance {distance_m} m, below collision_margin_m = {margin_m} m): \
         every episode would collide on its first step"
    )]
    StartInCollision {
        /// Index of the obstacle in `obstacles`.
        obstacle: usize,
        /// The arm-to-sphere signed distance at `t = 0`, m (with a random phase: the largest
        /// over the sphere's possible positions).
        distance_m: f64,
        /// `collision_margin_m`.
        margin_m: f64,
    },
    /// The guidance's planner would reject the start configuration in every episode: it is
    /// within `collision_margin_m + guidance.clearance_m` of the obstacles the plan avoids (the
    /// swept segments, or a sphere that is there at `t = 0` in every episode). Every episode would
    /// run unguided (`plan_ok = 0`).
    #[error(
        "start_q_rad is within collision_margin_m + guidance.clearance_m = {threshold_m} m of \
         {what} (distance {distance_m} m): the guidance's plan would fail in every episode"
    )]
    PlanStartBlocked {
        /// What blocks it: `"the swept obstacle segments"` or `"obstacles[i] at t = 0"`.
        what: String,
        /// The arm-to-obstacle signed distance, m.
        distance_m: f64,
        /// The planner's threshold, m.
        threshold_m: f64,
    },
    /// The fixed target cannot be reached: inverse kinematics from `start_q_rad` (with
    /// `guidance.ik`, `guidance.ik_attempts` starts and a fixed seed of its own) did not bring
    /// the end effector within the required distance: `guidance.ik.tolerance_m` when guidance
    /// plans (every plan needs an IK goal), `success_radius_m` otherwise (success would be
    /// impossible).
    #[error(
        "target_m {target_m:?} is out of reach: inverse kinematics from start_q_rad \
         ({attempts} attempts) came no closer than {best_error_m} m, and {field} = {required_m} m \
         is needed"
    )]
    TargetUnreachable {
        /// `target_m`.
        target_m: [f64; 3],
        /// The closest the end effector came, m.
        best_error_m: f64,
        /// The distance needed, m.
        required_m: f64,
        /// The field that sets it (`guidance.ik.tolerance_m` or `success_radius_m`).
        field: &'static str,
        /// IK attempts made (starts and restarts).
        attempts: usize,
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
    /// A trained policy could not be read, run or exported.
    #[error("policy: {0}")]
    Policy(#[from] veer_rl::Error),
}

/// The crate's result type.
pub type Result<T> = std::result::Result<T, EnvError>;
