//! The paper's four-way comparison (and any extra guidance modes) over seeds, in parallel.

use std::path::PathBuf;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use indicatif::MultiProgress;
use veer_env::GuidanceMode;

use crate::config::{Algo, RunConfig};
use crate::report::{ReportFiles, write_report};
use crate::train::{RunSummary, TrainOptions, train};
use crate::{Error, Result};

/// The paper's four scenarios: SAC+RRT, SAC, DDPG+RRT, DDPG.
pub const PAPER_SCENARIOS: [(Algo, GuidanceMode); 4] = [
    (Algo::Sac, GuidanceMode::Rrt),
    (Algo::Sac, GuidanceMode::None),
    (Algo::Ddpg, GuidanceMode::Rrt),
    (Algo::Ddpg, GuidanceMode::None),
];

/// What to compare.
#[derive(Debug, Clone)]
pub struct CompareOptions {
    /// The scenarios (algorithm, guidance).
    pub scenarios: Vec<(Algo, GuidanceMode)>,
    /// Seeds `first_seed .. first_seed + seeds` of each scenario.
    pub seeds: u64,
    /// The first seed.
    pub first_seed: u64,
    /// Runs at a time (each on one thread).
    pub jobs: usize,
    /// The configuration every run starts from (steps, schedule, environment, algorithms).
    pub base: RunConfig,
    /// Where the run folders, plots and report go.
    pub out: PathBuf,
    /// Continue unfinished runs found in `out`; finished ones are kept.
    pub resume: bool,
    /// Show progress bars.
    pub show_progress: bool,
}

/// Trains every (scenario, seed) run, `jobs` at a time, then writes the report. Runs that fail
/// are reported after the others finish.
pub fn compare(opts: &CompareOptions) -> Result<(Vec<RunSummary>, ReportFiles)> {
    let mut jobs: Vec<RunConfig> = Vec::new();
    for seed in opts.first_seed..opts.first_seed + opts.seeds {
        for &(algo, guidance) in &opts.scenarios {
            let mut c = opts.base.clone();
            c.algo = algo;
            c.seed = seed;
            c.threads = 1;
            c.env.guidance.mode = guidance;
            jobs.push(c);
        }
    }
    if jobs.is_empty() {
        return Err(Error::Config(
            "nothing to compare: no scenarios or no seeds".into(),
        ));
    }
    let multi = MultiProgress::new();
    let train_opts = TrainOptions {
        out: opts.out.clone(),
        resume: opts.resume,
        progress: Some(multi),
        show_progress: opts.show_progress,
        plots: true,
    };
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<(usize, Result<RunSummary>)>> = Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for _ in 0..opts.jobs.clamp(1, jobs.len()) {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    let Some(c) = jobs.get(i) else { break };
                    let r = train(c.clone(), &train_opts);
                    results
                        .lock()
                        .unwrap_or_else(|e| e.into_inner())
                        .push((i, r));
                }
            });
        }
    });
    let mut results = results.into_inner().unwrap_or_else(|e| e.into_inner());
    results.sort_by_key(|(i, _)| *i);
    let mut done = Vec::new();
    let mut failed = Vec::new();
    for (i, r) in results {
        match r {
            Ok(s) => done.push(s),
            Err(e) => failed.push(format!("{} seed {}: {e}", jobs[i].scenario(), jobs[i].seed)),
        }
    }
    let report = write_report(&opts.out, &opts.out)?;
    if !failed.is_empty() {
        return Err(Error::Config(format!(
            "{} run(s) failed (the others finished and are reported in {}):\n{}",
            failed.len(),
            report.report.display(),
            failed.join("\n")
        )));
    }
    Ok((done, report))
}
