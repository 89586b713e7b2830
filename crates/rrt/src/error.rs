//! The crate's error type.

use crate::stats::PlannerStats;

/// Which budget ran out when a planner stopped without a solution.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Budget {
    /// The iteration budget (`max_iterations`).
    Iterations,
    /// The wall-time budget (`max_time_s`).
    WallTime,
}

/// Why a start or goal state was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StateIssue {
    /// A coordinate is NaN or infinite.
    NonFinite,
    /// The state lies outside the space's bounds.
    OutOfBounds,
    /// The validity checker rejected the state (for example, it collides).
    Invalid,
}

/// Everything that can go wrong in `veer-rrt`.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The start state cannot be planned from.
    #[error("invalid start state: {issue:?}")]
    InvalidStart {
        /// What is wrong with it.
        issue: StateIssue,
    },
    /// The goal state cannot be planned to.
    #[error("invalid goal state: {issue:?}")]
    InvalidGoal {
        /// What is wrong with it.
        issue: StateIssue,
    },
    /// The planner ran out of budget before it found a solution.
    #[error("no solution within the {budget:?} budget after {} iterations", stats.iterations)]
    Timeout {
        /// Which budget ran out.
        budget: Budget,
        /// What the planner did until then.
        stats: Box<PlannerStats>,
    },
    /// A configuration field has a value the planner cannot work with (such as `range <= 0`).
    #[error("invalid configuration: `{field}` = {value}: {reason}")]
    InvalidConfig {
        /// The field's name.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What is expected instead.
        reason: &'static str,
    },
    /// A state or vector has the wrong number of coordinates.
    #[error("dimension mismatch in {what}: expected {expected}, got {got}")]
    DimensionMismatch {
        /// What was being passed.
        what: &'static str,
        /// The space's dimension.
        expected: usize,
        /// The length that was passed.
        got: usize,
    },
    /// The bounds of an axis are not finite or not increasing.
    #[error("invalid bounds on axis {axis}: lower {lower}, upper {upper}")]
    InvalidBounds {
        /// The axis.
        axis: usize,
        /// Its lower bound.
        lower: f64,
        /// Its upper bound.
        upper: f64,
    },
    /// An index is outside what a path or space holds.
    #[error("{what} index {index} out of range (length {len})")]
    IndexOutOfRange {
        /// What was indexed.
        what: &'static str,
        /// The index.
        index: usize,
        /// The length.
        len: usize,
    },
}

/// The crate's result type.
pub type Result<T> = std::result::Result<T, Error>;

/// Rejects a non-finite or non-positive configuration value.
pub(crate) fn positive(field: &'static str, value: f64) -> Result<()> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(Error::InvalidConfig {
            field,
            value,
            reason: "must be finite and > 0",
        })
    }
}

/// Rejects a value outside `[0, 1]`.
pub(crate) fn unit_interval(field: &'static str, value: f64) -> Result<()> {
    if (0.0..=1.0).contains(&value) {
        Ok(())
    } else {
        Err(Error::InvalidConfig {
            field,
            value,
            reason: "must lie in [0, 1]",
        })
    }
}

/// Checks a slice's length against the space's dimension.
pub(crate) fn check_dim(what: &'static str, expected: usize, got: usize) -> Result<()> {
    if expected == got {
        Ok(())
    } else {
        Err(Error::DimensionMismatch {
            what,
            expected,
            got,
        })
    }
}
