//! A run folder's layout: the files it holds, its name, finding it again, its lock, and where
//! its model is.
//!
//! ```text
//! {scenario}__{algo}__{guidance}__{seed}__{UTC time}/
//!   config.toml        the resolved configuration      provenance.json  veer version, commit
//!   metrics.csv ...    the logs (crate::logs)            checkpoints/     latest, latest.old
//!   model/             the final model                   eval_final.json  the final evaluation
//!   summary.json       present once finished             plots/, report.md
//! ```

use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};
use veer_rl::TRAINER_JSON;
use veer_rl::checkpoint::{read_json, write_json};

use crate::config::{RunConfig, guidance_name};
use crate::logs::CHECKPOINTS;
use crate::train::RunSummary;
use crate::{Error, Result};

/// The resolved configuration of a run.
pub const CONFIG_TOML: &str = "config.toml";
/// The final evaluation with traces and action histograms.
pub const EVAL_FINAL_JSON: &str = "eval_final.json";
/// The run's summary; present once the run has finished.
pub const SUMMARY_JSON: &str = "summary.json";
/// The final model.
pub const MODEL: &str = "model";
/// What the demonstrations were (episodes, transitions, mean return), for runs that have them.
pub const DEMOS_JSON: &str = "demos.json";
/// Traces kept by the final evaluation.
pub const FINAL_TRACES: usize = 5;

/// The veer version and commit that trained the run (`provenance.json`).
pub const PROVENANCE_JSON: &str = "provenance.json";

/// What built the program that trained a run, and each time it was continued.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    /// The `veer-experiments` version.
    pub veer_version: String,
    /// The git commit the program was built from (HEAD at build time; empty outside a
    /// checkout).
    pub commit: String,
    /// When the run started, UTC `YYYYMMDDTHHMMSS`.
    pub started: String,
    /// Each `--resume`: the version, commit and step it continued from.
    #[serde(default)]
    pub resumed: Vec<Resumed>,
}

/// One continuation of a run ([`Provenance::resumed`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Resumed {
    /// The `veer-experiments` version.
    pub veer_version: String,
    /// The commit (as [`Provenance::commit`]).
    pub commit: String,
    /// UTC `YYYYMMDDTHHMMSS`.
    pub at: String,
    /// The step it continued from.
    pub step: u64,
}

/// This program's version and commit.
pub fn build_version() -> (String, String) {
    (
        env!("CARGO_PKG_VERSION").to_string(),
        env!("VEER_GIT_COMMIT").to_string(),
    )
}

/// Writes a new run's `provenance.json`.
pub fn write_provenance(run_dir: &Path) -> Result<()> {
    let (veer_version, commit) = build_version();
    let p = Provenance {
        veer_version,
        commit,
        started: timestamp(),
        resumed: Vec::new(),
    };
    Ok(write_json(&run_dir.join(PROVENANCE_JSON), &p)?)
}

/// Adds a continuation at `step` to the run's `provenance.json` (starting one for a run that
/// has none).
pub fn record_resume(run_dir: &Path, step: u64) -> Result<()> {
    let path = run_dir.join(PROVENANCE_JSON);
    let (veer_version, commit) = build_version();
    let mut p: Provenance = if path.is_file() {
        read_json(&path)?
    } else {
        Provenance {
            veer_version: String::new(),
            commit: String::new(),
            started: String::new(),
            resumed: Vec::new(),
        }
    };
    p.resumed.push(Resumed {
        veer_version,
        commit,
        at: timestamp(),
        step,
    });
    Ok(write_json(&path, &p)?)
}

/// UTC `YYYYMMDDTHHMMSS` of now.
pub fn timestamp() -> String {
    let secs = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs() as i64)
        .unwrap_or(0);
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // Howard Hinnant's civil-from-days.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}{m:02}{d:02}T{:02}{:02}{:02}",
        rem / 3600,
        rem / 60 % 60,
        rem % 60
    )
}

/// The run folder name's prefix: `{scenario}__{algo}__{guidance}__{seed}__`.
pub fn run_prefix(config: &RunConfig) -> String {
    format!(
        "{}__{}__{}__{}__",
        config.scenario(),
        config.algo.name(),
        guidance_name(config.guidance()),
        config.seed
    )
}

/// Every run folder under `out` for this scenario and seed, oldest first (names end in their
/// creation time).
pub fn run_dirs(out: &Path, config: &RunConfig) -> Result<Vec<PathBuf>> {
    let prefix = run_prefix(config);
    let entries = match std::fs::read_dir(out) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(Error::io(out, e)),
    };
    let mut dirs = Vec::new();
    for e in entries {
        let e = e.map_err(|e| Error::io(out, e))?;
        if e.file_name().to_string_lossy().starts_with(&prefix) && e.path().is_dir() {
            dirs.push(e.path());
        }
    }
    dirs.sort();
    Ok(dirs)
}

/// The run folder `--resume` continues: the newest unfinished one of this scenario and seed
/// under `out`, else the newest finished one; `None` if there is none.
pub fn find_run(out: &Path, config: &RunConfig) -> Result<Option<PathBuf>> {
    let dirs = run_dirs(out, config)?;
    let unfinished = dirs.iter().rev().find(|d| !d.join(SUMMARY_JSON).exists());
    Ok(unfinished.or(dirs.last()).cloned())
}

/// The newest complete checkpoint of a run (`latest`, or `latest.old` if a crash hit the
/// moment of replacing it), without checking it.
pub fn latest_checkpoint(run_dir: &Path) -> Option<PathBuf> {
    let c = run_dir.join(CHECKPOINTS);
    ["latest", "latest.old"]
        .into_iter()
        .map(|n| c.join(n))
        .find(|p| p.join(TRAINER_JSON).is_file())
}

/// Reads a finished run's summary.
pub fn read_summary(run_dir: &Path) -> Result<RunSummary> {
    Ok(read_json(&run_dir.join(SUMMARY_JSON))?)
}

/// The model a run folder holds: `model/` once finished, else the latest checkpoint; `None`
/// without either.
pub fn model_dir(run_dir: &Path) -> Option<PathBuf> {
    let m = run_dir.join(MODEL);
    if m.join(TRAINER_JSON).is_file() {
        Some(m)
    } else {
        latest_checkpoint(run_dir)
    }
}

/// The file a training process holds locked (`flock`) while it trains a run folder.
pub const LOCK_FILE: &str = "train.lock";

/// An exclusive lock on a run folder, released when dropped (or when the process dies).
#[derive(Debug)]
pub struct RunLock {
    _file: std::fs::File,
}

impl RunLock {
    /// Locks `run_dir`, or fails at once if another process holds it.
    pub fn acquire(run_dir: &Path) -> Result<Self> {
        let path = run_dir.join(LOCK_FILE);
        let file = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&path)
            .map_err(|e| Error::io(&path, e))?;
        match file.try_lock() {
            Ok(()) => Ok(RunLock { _file: file }),
            Err(std::fs::TryLockError::WouldBlock) => Err(Error::Resume {
                dir: run_dir.to_path_buf(),
                reason: format!("another process is training it (it holds {LOCK_FILE})"),
            }),
            Err(std::fs::TryLockError::Error(e)) => Err(Error::io(&path, e)),
        }
    }
}
