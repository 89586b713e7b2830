//! The crate's error type.

/// Errors of `veer-rl`.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A box space was built with bounds of different lengths, non-finite bounds, or `low > high`.
    #[error("invalid box space: {reason}")]
    InvalidSpace {
        /// What is wrong.
        reason: String,
    },
    /// A vector had the wrong length.
    #[error("{what}: expected length {expected}, got {got}")]
    DimensionMismatch {
        /// Which vector.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Actual length.
        got: usize,
    },
    /// A value that must be finite was NaN or infinite.
    #[error("{what} contains a non-finite value at index {index}")]
    NonFinite {
        /// Which vector.
        what: &'static str,
        /// First offending index.
        index: usize,
    },
    /// A configuration value is out of its valid range.
    #[error("invalid config: {field}: {reason}")]
    InvalidConfig {
        /// Field name.
        field: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// The environment reported an error.
    #[error("environment error: {0}")]
    Environment(#[source] Box<dyn std::error::Error + Send + Sync + 'static>),
    /// The environment checker found a violation of the `Environment` contract.
    #[error("environment check failed: {check}: {detail}")]
    EnvCheck {
        /// The name of the failed check.
        check: &'static str,
        /// Details.
        detail: String,
    },
    /// The replay buffer has fewer transitions than requested.
    #[error(
        "replay buffer holds {len} transitions, cannot sample from it (need at least {needed})"
    )]
    BufferTooSmall {
        /// Stored transitions.
        len: usize,
        /// Needed transitions.
        needed: usize,
    },
    /// A checkpoint or buffer file is malformed or does not match this model.
    #[error("bad checkpoint {path}: {reason}")]
    BadCheckpoint {
        /// The file or directory.
        path: std::path::PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A tensor operation failed.
    #[cfg(feature = "nn")]
    #[error(transparent)]
    Candle(#[from] candle_core::Error),
    /// A safetensors file could not be read or written.
    #[cfg(feature = "nn")]
    #[error(transparent)]
    SafeTensors(#[from] safetensors::SafeTensorError),
    /// JSON (de)serialisation failed.
    #[error(transparent)]
    Json(#[from] serde_json::Error),
    /// A JSON file could not be parsed.
    #[error("{path}: {source}")]
    JsonFile {
        /// The file.
        path: std::path::PathBuf,
        /// The cause.
        #[source]
        source: serde_json::Error,
    },
    /// The policy produced a non-finite action: training diverged (a learning rate too high, or
    /// non-finite values in what it learned from).
    #[error(
        "the policy's action[{index}] is not finite at step {step}: training diverged (check the learning rates and the replay buffer)"
    )]
    Diverged {
        /// Environment steps taken when it happened.
        step: u64,
        /// First non-finite component.
        index: usize,
    },
    /// A training callback failed (logging, evaluation, checkpointing); its own error says
    /// where.
    #[error("{0}")]
    Callback(#[source] Box<dyn std::error::Error + Send + Sync + 'static>),
    /// An I/O error, with the path involved.
    #[error("I/O error on {path}: {source}")]
    Io {
        /// The path involved.
        path: std::path::PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
}

impl Error {
    /// Wraps an environment's own error.
    pub fn environment<E: std::error::Error + Send + Sync + 'static>(e: E) -> Self {
        Error::Environment(Box::new(e))
    }

    /// Wraps a callback's own error.
    pub fn callback<E: std::error::Error + Send + Sync + 'static>(e: E) -> Self {
        Error::Callback(Box::new(e))
    }

    /// An I/O error on `path`.
    pub fn io(path: impl Into<std::path::PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }
}

/// The crate's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;
