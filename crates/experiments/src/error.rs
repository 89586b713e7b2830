//! The crate's error type.

use std::path::PathBuf;

/// Why an experiment could not run.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A file or folder could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The path.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A configuration value is invalid.
    #[error("invalid configuration: {0}")]
    Config(String),
    /// A TOML configuration could not be parsed.
    #[error("{path}: {source}")]
    Toml {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: toml::de::Error,
    },
    /// A log or result file is malformed.
    #[error("{path}: {reason}")]
    Malformed {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A run folder cannot be continued exactly (`--resume`).
    #[error("cannot resume {dir}: {reason}")]
    Resume {
        /// The run folder.
        dir: PathBuf,
        /// Why not.
        reason: String,
    },
    /// No run folders were found where some were expected.
    #[error("no run folders (with config.toml) under {0}")]
    NoRuns(PathBuf),
    /// Learning failed.
    #[error(transparent)]
    Rl(#[from] veer_rl::Error),
    /// The environment failed.
    #[error(transparent)]
    Env(#[from] veer_env::EnvError),
    /// A plot could not be drawn.
    #[error("plot {path}: {reason}")]
    Plot {
        /// The image being drawn.
        path: PathBuf,
        /// The cause.
        reason: String,
    },
}

impl Error {
    /// An I/O error at `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }
}

/// The crate's result.
pub type Result<T, E = Error> = std::result::Result<T, E>;
