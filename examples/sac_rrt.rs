//! The main job: SAC with RRT guidance on the paper's scene, with the paper's hyperparameters,
//! in the best configuration of the paper's architecture measured (see `DEFAULT_VARIANT`).
//!
//! ```text
//! cargo run --release --example sac_rrt                    # 100,000 steps, the best variant
//! cargo run --release --example sac_rrt -- --paper         # the paper's literal configuration
//! cargo run --release --example sac_rrt -- --steps 2000    # a first look, about a minute
//! cargo run --release --example sac_rrt -- --guidance residual --seed 1
//! cargo run --release --example sac_rrt -- --n-envs 1   # one copy, one update per step
//! ```
//!
//! By default two copies of the scene are stepped per iteration with one update after each
//! (an update-to-data ratio of 1/2, `DEFAULT_COPIES`): twice the steps per second of one copy,
//! policies as good (docs/results.md, "The main command"). `--paper`, `--variant` and other
//! guidance step one copy unless `--n-envs` says otherwise.
//!
//! Trains with a progress bar, evaluates the deterministic policy on 100 episodes, writes the run
//! folder (config, metrics, checkpoints, model, plots, report.md) under `runs/` and prints where.
//! `--resume` continues an interrupted run of the same guidance and seed.

use std::io::Write;
use std::path::PathBuf;

use anyhow::Result;
use clap::Parser;
use veer::env::GuidanceMode;
use veer::experiments::{Algo, RunConfig, TrainOptions, apply_variant, parse_guidance, train};

mod support;

/// The configuration trained by default with RRT guidance, and why (docs/results.md).
const DEFAULT_VARIANT: (&str, &str) = (
    "demo_bc_fixedref_dagger",
    "the paper's literal configuration reaches the target in 0% of episodes; this one \
     (50 RRT-tracker demonstrations cloned, one reference path, and DAgger: the tracker's \
     step from every state the learner visits joins them) reached 95% within 1,000-4,000 \
     steps, never fell below it, and ended at 100% on 10 seeds (0-2 at 100k steps)",
);

/// Copies of the scene stepped per iteration by default, and why (docs/results.md).
const DEFAULT_COPIES: (usize, &str) = (
    2,
    "2 copies stepped per iteration, 1 update after each (ratio 1/2): twice the steps per \
     second of one copy; on 5 fresh seeds it reached 95% after 2,000 steps (8-10 s), never fell \
     below 95% and ended at 100%, as one copy does; --n-envs 1 for one copy",
);

/// mimalloc: a training allocates and frees large tensors thousands of times a second.
#[global_allocator]
static ALLOC: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// SAC + RRT on the paper's obstacle-avoidance scene.
#[derive(Parser, Debug)]
#[command(allow_negative_numbers = true)]
struct Args {
    /// Environment steps (the paper: 100000).
    #[arg(long, default_value_t = 100_000)]
    steps: u64,
    /// Master seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Guidance: rrt (the paper's), none, spacetime, replan or residual.
    #[arg(long, default_value = "rrt")]
    guidance: String,
    /// Folder for run folders.
    #[arg(long, default_value = "runs")]
    out: PathBuf,
    /// Continue the newest unfinished run of this guidance and seed.
    #[arg(long)]
    resume: bool,
    /// Train the paper's literal configuration (no variant).
    #[arg(long, conflicts_with = "variant")]
    paper: bool,
    /// A named variant of the paper's architecture (`veer train --help` lists them); default
    /// the best measured with RRT guidance, none with other guidance.
    #[arg(long)]
    variant: Option<String>,
    /// Copies of the scene stepped per iteration (default 2 with the default configuration,
    /// see `DEFAULT_COPIES`, else 1; docs/results.md measures 1 to 8).
    #[arg(long)]
    n_envs: Option<usize>,
    /// Gradient steps per iteration (default 1): the update-to-data ratio is
    /// gradient_steps / n_envs.
    #[arg(long, default_value_t = 1)]
    gradient_steps: u64,
}

#[allow(unsafe_code)]
fn main() -> Result<()> {
    // SAFETY: first thing in main; no thread has been spawned.
    unsafe { veer::experiments::one_thread_per_run() };
    support::quiet_on_broken_pipe(run())
}

fn run() -> Result<()> {
    let args = Args::parse();
    // Unlocked: each line takes the lock for itself, so nothing is held during the training.
    let mut out = std::io::stdout();
    let guidance = parse_guidance(&args.guidance)?;
    let mut config = RunConfig::paper(Algo::Sac, guidance, args.seed);
    config.total_steps = args.steps;
    let mut n_envs = args.n_envs.unwrap_or(1);
    let variant = match (&args.variant, args.paper, guidance) {
        (Some(v), _, _) => Some(v.as_str()),
        (None, false, GuidanceMode::Rrt) => {
            writeln!(
                out,
                "configuration: {} ({})",
                DEFAULT_VARIANT.0, DEFAULT_VARIANT.1
            )?;
            if args.n_envs.is_none() {
                n_envs = DEFAULT_COPIES.0;
                writeln!(out, "training loop: {}", DEFAULT_COPIES.1)?;
            }
            writeln!(out, "the paper's literal configuration: add --paper")?;
            Some(DEFAULT_VARIANT.0)
        }
        _ => None,
    };
    config.set_loop(Some(n_envs), Some(args.gradient_steps), None);
    match variant {
        Some(v) => apply_variant(&mut config, v)?,
        None => writeln!(
            out,
            "configuration: the paper's, guidance {}",
            args.guidance
        )?,
    }
    let s = train(
        config,
        &TrainOptions {
            out: args.out,
            resume: args.resume,
            ..TrainOptions::default()
        },
    )?;
    let e = &s.final_eval;
    writeln!(
        out,
        "\n{}: {} steps in {:.1} min ({:.0} steps/s)",
        s.scenario,
        s.total_steps,
        s.wall_s / 60.0,
        s.steps_per_s
    )?;
    writeln!(
        out,
        "evaluation over {} episodes: success {:.0}%, collision {:.0}%, time-out {:.0}%, mean return {:.0}",
        e.episodes,
        100.0 * e.success_rate,
        100.0 * e.collision_rate,
        100.0 * e.timeout_rate,
        e.mean_return
    )?;
    if veer::experiments::report::report_run(&s.run_dir).is_some() {
        writeln!(out, "report: {}", s.run_dir.join("report.md").display())?;
        writeln!(out, "plots:  {}", s.run_dir.join("plots").display())?;
    }
    Ok(())
}
