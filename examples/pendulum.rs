//! Trains SAC or DDPG on the classic Pendulum swing-up (Gymnasium's `Pendulum-v1`) and prints
//! one JSON line with the deterministic evaluation over 10 episodes.
//!
//! ```text
//! cargo run --release --example pendulum -- --algo sac --steps 20000 --seed 0
//! ```

use std::io::Write;
use std::time::Instant;

use anyhow::Context;
use clap::{Parser, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use veer::rl::candle::Device;
use veer::rl::{Callback, Control, Environment, Pendulum, StepInfo, TrainerView, evaluate};

mod support;

/// mimalloc: a training allocates and frees large tensors thousands of times a second.
#[global_allocator]
static ALLOC: mimalloc::MiMalloc = mimalloc::MiMalloc;

#[derive(Clone, Copy, Debug, ValueEnum)]
enum Algo {
    Sac,
    Ddpg,
}

/// Train SAC or DDPG on Pendulum-v1 and evaluate deterministically over 10 episodes.
#[derive(Parser, Debug)]
#[command(allow_negative_numbers = true)]
struct Args {
    /// The algorithm.
    #[arg(long, value_enum, default_value = "sac")]
    algo: Algo,
    /// Environment steps.
    #[arg(long, default_value_t = 20_000)]
    steps: u64,
    /// Master seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Hide the progress bar.
    #[arg(long)]
    quiet: bool,
}

/// A progress bar showing the last episodic return.
struct Progress {
    bar: ProgressBar,
    last_return: f64,
}

impl Callback for Progress {
    fn on_step(
        &mut self,
        step: &StepInfo<'_>,
        _run: &TrainerView<'_>,
    ) -> veer::rl::Result<Control> {
        self.bar.set_position(step.num_timesteps);
        if let Some(e) = step.episodes.last() {
            self.last_return = e.episode_return;
            self.bar
                .set_message(format!("return {:.1}", self.last_return));
        }
        Ok(Control::Continue)
    }
}

fn main() -> anyhow::Result<()> {
    support::quiet_on_broken_pipe(run())
}

fn run() -> anyhow::Result<()> {
    let args = Args::parse();
    let eval_seed = args
        .seed
        .checked_add(1_000_000)
        .context("--seed: at most u64::MAX - 1000000 (evaluation uses seed + 1000000)")?;
    let mut env = Pendulum::new();
    let bar = if args.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(args.steps)
    };
    bar.set_style(ProgressStyle::with_template(
        "{elapsed_precise} {bar:40} {pos}/{len} {per_sec} {msg}",
    )?);
    let mut progress = Progress {
        bar,
        last_return: f64::NAN,
    };
    let device = Device::Cpu;
    let t0 = Instant::now();
    let (name, result) = match args.algo {
        Algo::Sac => {
            let cfg = veer::sac::SacConfig {
                seed: args.seed,
                ..Default::default()
            };
            let mut agent =
                veer::sac::Sac::new(cfg, env.observation_space(), env.action_space(), &device)?;
            agent.learn(&mut env, args.steps, &mut [&mut progress])?;
            (
                "sac",
                evaluate(&agent, &mut Pendulum::new(), 10, eval_seed, true, 10_000)?,
            )
        }
        Algo::Ddpg => {
            let cfg = veer::ddpg::DdpgConfig {
                seed: args.seed,
                ..Default::default()
            };
            let mut agent =
                veer::ddpg::Ddpg::new(cfg, env.observation_space(), env.action_space(), &device)?;
            agent.learn(&mut env, args.steps, &mut [&mut progress])?;
            (
                "ddpg",
                evaluate(&agent, &mut Pendulum::new(), 10, eval_seed, true, 10_000)?,
            )
        }
    };
    progress.bar.finish_and_clear();
    let wall_s = t0.elapsed().as_secs_f64();
    writeln!(
        std::io::stdout().lock(),
        "{}",
        serde_json::json!({
            "algo": name,
            "seed": args.seed,
            "steps": args.steps,
            "mean_return": result.mean_return,
            "std_return": result.std_return,
            "wall_s": wall_s,
        })
    )?;
    Ok(())
}
