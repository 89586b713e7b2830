//! The paper's four-way comparison (and any extra guidance modes) over seeds, in parallel.

use std::path::PathBuf;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use indicatif::MultiProgress;
use veer_env::GuidanceMode;

use crate::config::{Algo, RunConfig, apply_variant, parse_guidance, scenario_name};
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

/// One row of a comparison: algorithm, guidance and, for a named configuration of
/// [`crate::VARIANTS`], its name.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Scenario {
    /// The algorithm.
    pub algo: Algo,
    /// The guidance mode.
    pub guidance: GuidanceMode,
    /// The variant, if not the literal configuration.
    pub variant: Option<String>,
}

impl Scenario {
    /// The literal configuration of `algo` with `guidance`.
    pub fn new(algo: Algo, guidance: GuidanceMode) -> Self {
        Scenario {
            algo,
            guidance,
            variant: None,
        }
    }

    /// Parses a scenario name as runs are named: `sac`, `ddpg_rrt`, `sac_residual`,
    /// `sac_rrt_demo_bc` (algorithm, then guidance unless none, then the variant).
    pub fn parse(s: &str) -> Result<Self> {
        let (algo, rest) = s.split_once('_').unwrap_or((s, "none"));
        let algo = match algo {
            "sac" => Algo::Sac,
            "ddpg" => Algo::Ddpg,
            _ => {
                return Err(Error::Config(format!(
                    "unknown scenario {s:?}: use sac_rrt, sac, ddpg_rrt, ddpg, sac_residual, \
                     sac_rrt_<variant>, ..."
                )));
            }
        };
        let (guidance, variant) = match rest.split_once('_') {
            Some((g, v)) => (parse_guidance(g)?, Some(v.to_string())),
            None => (parse_guidance(rest)?, None),
        };
        Ok(Scenario {
            algo,
            guidance,
            variant,
        })
    }

    /// The scenario's name, as [`RunConfig::scenario`] spells it.
    pub fn name(&self) -> String {
        let base = scenario_name(self.algo, self.guidance);
        match &self.variant {
            Some(v) => format!("{base}_{v}"),
            None => base,
        }
    }

    /// `base` set to this scenario.
    pub fn config(&self, base: &RunConfig) -> Result<RunConfig> {
        let mut c = base.clone();
        c.algo = self.algo;
        c.env.guidance.mode = self.guidance;
        if let Some(v) = &self.variant {
            apply_variant(&mut c, v)?;
        }
        Ok(c)
    }
}

/// What to compare.
#[derive(Debug, Clone)]
pub struct CompareOptions {
    /// The scenarios.
    pub scenarios: Vec<Scenario>,
    /// Seeds `first_seed .. first_seed + seeds` of each scenario.
    pub seeds: u64,
    /// The first seed.
    pub first_seed: u64,
    /// Runs at a time; each gets the machine's cores divided by `jobs` (at least one thread).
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
        for scenario in &opts.scenarios {
            let mut c = scenario.config(&opts.base)?;
            c.seed = seed;
            c.threads = (veer_rl::default_threads() / opts.jobs.max(1)).max(1);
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
                    if let Ok(s) = &r {
                        crate::report::report_run(&s.run_dir);
                    }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::VARIANTS;

    #[test]
    fn scenario_names_parse_back() {
        for name in ["sac", "ddpg_rrt", "sac_residual", "ddpg", "sac_spacetime"] {
            assert_eq!(Scenario::parse(name).unwrap().name(), name);
        }
        for (v, _) in VARIANTS {
            for algo in ["sac", "ddpg"] {
                let name = format!("{algo}_rrt_{v}");
                let s = Scenario::parse(&name).unwrap();
                assert_eq!(s.variant.as_deref(), Some(v));
                assert_eq!(s.name(), name);
                // The run a comparison trains is named the same.
                assert_eq!(s.config(&RunConfig::default()).unwrap().scenario(), name);
            }
        }
        assert!(Scenario::parse("ppo_rrt").is_err());
        assert!(Scenario::parse("sac_sideways").is_err());
        let s = Scenario::parse("sac_rrt_nonsense").unwrap();
        assert!(s.config(&RunConfig::default()).is_err());
    }

    #[test]
    fn every_variant_changes_the_configuration_and_resolves() {
        let paper = RunConfig::default();
        for (v, _) in VARIANTS {
            let mut c = paper.clone();
            apply_variant(&mut c, v).unwrap();
            let named = RunConfig {
                variant: None,
                ..c.clone()
            };
            assert_ne!(named, paper, "{v} changes nothing");
            c.resolved().unwrap();
        }
    }
}
