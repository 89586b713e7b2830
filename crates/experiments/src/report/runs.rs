//! Reading run folders, finished or interrupted, into [`RunRecord`]s.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use veer_rl::checkpoint::read_json;
use veer_rl::metrics::names;

use crate::config::RunConfig;
use crate::evaluation::{EvalStats, Evaluation};
use crate::logs::{read_evals, read_metrics};
use crate::run_dir::{CONFIG_TOML, EVAL_FINAL_JSON, SUMMARY_JSON, read_summary};
use crate::train::RunSummary;
use crate::{Error, Result};

/// Everything logged by one run folder.
#[derive(Debug, Clone)]
pub struct RunRecord {
    /// The folder.
    pub dir: PathBuf,
    /// Its configuration.
    pub config: RunConfig,
    /// `(step, return, success)` of every training episode.
    pub episodes: Vec<(u64, f64, f64)>,
    /// Evaluations during training.
    pub evals: Vec<EvalStats>,
    /// The final evaluation, once finished.
    pub final_eval: Option<Evaluation>,
    /// The summary, once finished.
    pub summary: Option<RunSummary>,
    /// Lines of the logs that did not parse and were skipped (`file:line: text`).
    pub warnings: Vec<String>,
}

impl RunRecord {
    /// Reads a run folder.
    pub fn load(dir: &Path) -> Result<Self> {
        let config = RunConfig::from_file(dir.join(CONFIG_TOML))?;
        let (metrics, mut warnings) = read_metrics(dir)?;
        let (evals, eval_warnings) = read_evals(dir)?;
        warnings.extend(eval_warnings);
        for w in &warnings {
            eprintln!("warning: {w} (skipped)");
        }
        let mut by_step: BTreeMap<u64, (Option<f64>, Option<f64>)> = BTreeMap::new();
        for (s, n, v) in metrics {
            if n == names::EPISODIC_RETURN {
                by_step.entry(s).or_default().0 = Some(v);
            } else if n == "episode/success" {
                by_step.entry(s).or_default().1 = Some(v);
            }
        }
        let episodes = by_step
            .into_iter()
            .filter_map(|(s, (r, k))| Some((s, r?, k.unwrap_or(0.0))))
            .collect();
        let final_path = dir.join(EVAL_FINAL_JSON);
        let final_eval = if final_path.is_file() {
            Some(read_json(&final_path)?)
        } else {
            None
        };
        Ok(RunRecord {
            dir: dir.to_path_buf(),
            evals,
            summary: if dir.join(SUMMARY_JSON).exists() {
                Some(read_summary(dir)?)
            } else {
                None
            },
            warnings,
            final_eval,
            episodes,
            config,
        })
    }

    /// The run folder's name.
    pub fn name(&self) -> String {
        self.dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default()
    }

    /// The result to report: the final evaluation, or the last one during training.
    pub fn result(&self) -> Option<&EvalStats> {
        self.final_eval
            .as_ref()
            .map(|e| &e.stats)
            .or_else(|| self.evals.last())
    }
}

/// Loads `dir` as a run folder, or every run folder directly under it.
pub fn load_runs(dir: &Path) -> Result<Vec<RunRecord>> {
    if dir.join(CONFIG_TOML).is_file() {
        return Ok(vec![RunRecord::load(dir)?]);
    }
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| Error::io(dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join(CONFIG_TOML).is_file())
        .collect();
    dirs.sort();
    if dirs.is_empty() {
        return Err(Error::NoRuns(dir.to_path_buf()));
    }
    dirs.iter().map(|d| RunRecord::load(d)).collect()
}
