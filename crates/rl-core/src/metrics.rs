//! Metric sinks: CSV and JSON lines, with cleanrl's metric names.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::{Error, Result};

/// cleanrl's metric names, used by the trainers.
pub mod names {
    /// Return of a finished training episode.
    pub const EPISODIC_RETURN: &str = "charts/episodic_return";
    /// Length of a finished training episode.
    pub const EPISODIC_LENGTH: &str = "charts/episodic_length";
    /// Environment steps per second.
    pub const SPS: &str = "charts/SPS";
    /// Mean Q of the first critic on the batch.
    pub const QF1_VALUES: &str = "losses/qf1_values";
    /// Mean Q of the second critic on the batch.
    pub const QF2_VALUES: &str = "losses/qf2_values";
    /// First critic's loss.
    pub const QF1_LOSS: &str = "losses/qf1_loss";
    /// Second critic's loss.
    pub const QF2_LOSS: &str = "losses/qf2_loss";
    /// Sum of the critic losses (halved, as Stable-Baselines3).
    pub const QF_LOSS: &str = "losses/qf_loss";
    /// Actor loss.
    pub const ACTOR_LOSS: &str = "losses/actor_loss";
    /// Entropy coefficient.
    pub const ALPHA: &str = "losses/alpha";
    /// Entropy-coefficient loss (automatic tuning).
    pub const ALPHA_LOSS: &str = "losses/alpha_loss";
    /// Mean evaluation return.
    pub const EVAL_MEAN_RETURN: &str = "eval/mean_return";
    /// Standard deviation of evaluation returns.
    pub const EVAL_STD_RETURN: &str = "eval/std_return";
    /// Behaviour-cloning loss on the batch's demonstration rows (unweighted).
    pub const BC_LOSS: &str = "losses/bc_loss";
    /// Share of the batch's demonstration rows that the Q-filter let the policy clone.
    pub const BC_CLONED: &str = "losses/bc_cloned_share";
    /// Entropy estimate of the policy on the batch, `-mean log π(a|s)` (SAC).
    pub const ENTROPY: &str = "losses/entropy";
}

/// A destination for scalar metrics.
pub trait MetricSink {
    /// Records `values` (name, value) at environment step `step`.
    fn record(&mut self, step: u64, values: &[(&str, f64)]) -> Result<()>;
    /// Flushes buffered output.
    fn flush(&mut self) -> Result<()>;
}

/// Long-format CSV: one row `step,name,value` per value.
#[derive(Debug)]
pub struct CsvSink {
    path: PathBuf,
    w: BufWriter<File>,
}

impl CsvSink {
    /// Creates (truncates) `path` and writes the header.
    pub fn create(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref().to_path_buf();
        if let Some(d) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(d).map_err(|e| Error::io(d, e))?;
        }
        let f = File::create(&path).map_err(|e| Error::io(&path, e))?;
        let mut w = BufWriter::new(f);
        writeln!(w, "step,name,value").map_err(|e| Error::io(&path, e))?;
        Ok(Self { path, w })
    }
}

impl MetricSink for CsvSink {
    fn record(&mut self, step: u64, values: &[(&str, f64)]) -> Result<()> {
        for (k, v) in values {
            writeln!(self.w, "{step},{k},{v}").map_err(|e| Error::io(&self.path, e))?;
        }
        Ok(())
    }

    fn flush(&mut self) -> Result<()> {
        self.w.flush().map_err(|e| Error::io(&self.path, e))
    }
}

/// JSON lines: one object `{"step": s, "name": value, ...}` per record.
#[derive(Debug)]
pub struct JsonlSink {
    path: PathBuf,
    w: BufWriter<File>,
}

impl JsonlSink {
    /// Creates (truncates) `path`.
    pub fn create(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref().to_path_buf();
        if let Some(d) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(d).map_err(|e| Error::io(d, e))?;
        }
        let f = File::create(&path).map_err(|e| Error::io(&path, e))?;
        Ok(Self {
            path,
            w: BufWriter::new(f),
        })
    }
}

impl MetricSink for JsonlSink {
    fn record(&mut self, step: u64, values: &[(&str, f64)]) -> Result<()> {
        let mut m = serde_json::Map::new();
        m.insert("step".into(), step.into());
        for (k, v) in values {
            m.insert(
                (*k).to_string(),
                serde_json::Number::from_f64(*v).map_or(serde_json::Value::Null, Into::into),
            );
        }
        serde_json::to_writer(&mut self.w, &m)?;
        writeln!(self.w).map_err(|e| Error::io(&self.path, e))
    }

    fn flush(&mut self) -> Result<()> {
        self.w.flush().map_err(|e| Error::io(&self.path, e))
    }
}

/// Keeps every record in memory (for tests and for comparing runs).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MemorySink {
    /// `(step, name, value)` in the order recorded.
    pub records: Vec<(u64, String, f64)>,
}

impl MetricSink for MemorySink {
    fn record(&mut self, step: u64, values: &[(&str, f64)]) -> Result<()> {
        self.records
            .extend(values.iter().map(|(k, v)| (step, (*k).to_string(), *v)));
        Ok(())
    }

    fn flush(&mut self) -> Result<()> {
        Ok(())
    }
}
