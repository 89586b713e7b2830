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
pub mod baselines;
pub mod compare;
pub mod config;
pub mod diagnose;
mod error;
pub mod evaluation;
pub mod export;
pub mod json_f64;
pub mod logs;
pub mod motion;
pub mod plots;
pub mod replay;
pub mod report;
pub mod run_dir;
pub mod tensorboard;
pub mod train;

pub use agent::Agent;
pub use compare::{CompareOptions, PAPER_SCENARIOS, Scenario, compare};
pub use config::{
    Algo, RunConfig, Teacher, VARIANTS, apply_variant, guidance_name, parse_guidance, scenario_name,
};
pub use error::{Error, Result};
pub use evaluation::{EpisodeTrace, EvalStats, Evaluation};
pub use report::{ReportFiles, ReportOptions, ScenarioRow, write_report, write_report_with};
pub use train::{RunSummary, TrainOptions, evaluate_run, evaluate_run_recording, train};

/// Whether `err` or any error in its source chain is a write to a closed pipe (`BrokenPipe`):
/// the reader went away (`veer report runs | head -1`), which a command line tool ends on
/// quietly, as Unix tools do on `SIGPIPE`.
pub fn is_broken_pipe(err: &(dyn std::error::Error + 'static)) -> bool {
    std::iter::successors(Some(err), |e| e.source()).any(|e| {
        e.downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
    })
}

/// Makes candle run its elementwise ops on the calling thread (`CANDLE_NUM_THREADS=1`) and
/// rayon use one thread (`RAYON_NUM_THREADS=1`), unless the user set them. candle's default is a
/// pool of spinning workers, one per core, shared (behind one lock) by every run in the process:
/// runs side by side then fight over it, and a run meant for one core takes two. The networks'
/// matrix products take their threads from `RunConfig::threads` instead (see
/// [`veer_rl::set_num_threads`]).
///
/// # Safety
///
/// Sets environment variables: call it first thing in `main`, before any thread is spawned.
#[allow(unsafe_code)]
pub unsafe fn one_thread_per_run() {
    for key in ["CANDLE_NUM_THREADS", "RAYON_NUM_THREADS"] {
        if std::env::var_os(key).is_none() {
            // SAFETY: the caller guarantees no other thread exists yet.
            unsafe { std::env::set_var(key, "1") };
        }
    }
}
