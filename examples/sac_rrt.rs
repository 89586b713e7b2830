//! The main job: SAC with RRT guidance on the paper's scene, with the paper's hyperparameters.
//!
//! ```text
//! cargo run --release --example sac_rrt                    # 100,000 steps, as the paper
//! cargo run --release --example sac_rrt -- --steps 2000    # a first look, under two minutes
//! cargo run --release --example sac_rrt -- --guidance residual --seed 1
//! ```
//!
//! Trains with a progress bar, evaluates the deterministic policy on 100 episodes, writes the run
//! folder (config, metrics, checkpoints, model, plots, report.md) under `runs/` and prints where.
//! `--resume` continues an interrupted run of the same guidance and seed.

use std::path::PathBuf;

use anyhow::Result;
use clap::Parser;
use veer::experiments::{Algo, RunConfig, TrainOptions, parse_guidance, train};

/// mimalloc: a training allocates and frees large tensors thousands of times a second.
#[global_allocator]
static ALLOC: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// SAC + RRT on the paper's obstacle-avoidance scene.
#[derive(Parser, Debug)]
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
}

#[allow(unsafe_code)]
fn main() -> Result<()> {
    // SAFETY: first thing in main; no thread has been spawned.
    unsafe { veer::experiments::one_thread_per_run() };
    let args = Args::parse();
    let mut config = RunConfig::paper(Algo::Sac, parse_guidance(&args.guidance)?, args.seed);
    config.total_steps = args.steps;
    let s = train(
        config,
        &TrainOptions {
            out: args.out,
            resume: args.resume,
            ..TrainOptions::default()
        },
    )?;
    let e = &s.final_eval;
    println!(
        "\n{}: {} steps in {:.1} min ({:.0} steps/s)",
        s.scenario,
        s.total_steps,
        s.wall_s / 60.0,
        s.steps_per_s
    );
    println!(
        "evaluation over {} episodes: success {:.0}%, collision {:.0}%, time-out {:.0}%, mean return {:.0}",
        e.episodes,
        100.0 * e.success_rate,
        100.0 * e.collision_rate,
        100.0 * e.timeout_rate,
        e.mean_return
    );
    println!("report: {}", s.run_dir.join("report.md").display());
    println!("plots:  {}", s.run_dir.join("plots").display());
    Ok(())
}
