//! The paper's experiment end to end (SPEC §6): a training run in its own folder with its
//! resolved config, cleanrl-named metrics (CSV and JSON lines), evaluation history, atomic
//! checkpoints and resume ([`train()`]); deterministic evaluation with outcome rates and traces
//! ([`evaluation`]); the four-way comparison over seeds in parallel ([`compare()`]); plots and a
//! markdown report from the logs of finished or interrupted runs ([`report`]). The `veer`
//! binary puts a command line on all of it.
//!
//! ```no_run
//! use veer_experiments::{train, Algo, RunConfig, TrainOptions};
//! use veer_env::GuidanceMode;
//!
//! let mut config = RunConfig::paper(Algo::Sac, GuidanceMode::Rrt, 0);
//! config.total_steps = 2_000;
//! let summary = train(config, &TrainOptions::default())?;
//! println!("{:.0}% success, {}", 100.0 * summary.final_eval.success_rate, summary.run_dir.display());
//! # Ok::<(), veer_experiments::Error>(())
//! ```

mod agent;
pub mod compare;
pub mod config;
mod error;
pub mod evaluation;
pub mod logs;
pub mod plots;
pub mod report;
pub mod train;

pub use agent::Agent;
pub use compare::{CompareOptions, PAPER_SCENARIOS, compare};
pub use config::{Algo, RunConfig, guidance_name, parse_guidance, scenario_name};
pub use error::{Error, Result};
pub use evaluation::{EpisodeTrace, EvalStats, Evaluation};
pub use report::{ReportFiles, ScenarioRow, write_report};
pub use train::{RunSummary, TrainOptions, evaluate_run, train};
