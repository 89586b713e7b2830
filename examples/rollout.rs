//! Roll out a scripted (or stdin) policy in the paper's environment.
//!
//! ```text
//! cargo run --release --example rollout -- [--scenario paper|dynamic|FILE] [--guidance MODE]
//!     [--seed S] [--policy zero|random|straight|reference|stdin] [--safety none|pf|cbf]
//!     [--replan-period S] [--episodes N] [--summary-only]
//! ```
//! Prints one JSON line per step (observation, action, a_hat, every reward term, distances,
//! collision, success, the episode's re-plans and failed re-plans so far) and a summary line
//! `{"episodes": N, "success_rate": x, "collision_rate": y, "timeout_rate": z, "mean_return": r,
//! ...}` with also the compute per control step (the policy and the environment's step, its
//! re-plans included: `mean_step_us`, `p99_step_us`, `max_step_us`, and `over_period`, the steps
//! that took longer than one control period), the episodes whose scene may be unsolvable
//! (`scenes_flagged`) and the mean time to the target of the successes.
//! Episodes use seeds `S, S+1, ...`. With `--policy stdin`, each line of stdin is a JSON array of
//! 7 actions.

use std::io::{BufRead, Write};

use anyhow::{Context, bail};
use clap::{Parser, ValueEnum};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde_json::json;
use veer::env::{
    ArmEnv, ArmEnvConfig, GuidanceMode, Outcome, SafetyConfig, SafetyKind, ScriptedPolicy,
};

mod support;

#[derive(Clone, Copy, ValueEnum)]
enum PolicyArg {
    Zero,
    Random,
    Straight,
    Reference,
    Stdin,
}

#[derive(Clone, Copy, ValueEnum)]
enum SafetyArg {
    None,
    Pf,
    Cbf,
}

#[derive(Clone, Copy, ValueEnum)]
enum GuidanceArg {
    None,
    Rrt,
    SpaceTime,
    Replan,
    Residual,
}

/// Roll out a policy in the paper's obstacle-avoidance scene.
#[derive(Parser)]
#[command(allow_negative_numbers = true)]
struct Args {
    /// A preset (`paper`, `dynamic`) or a scenario file (TOML or JSON, fields of
    /// `ArmEnvConfig`); default the paper preset.
    #[arg(long)]
    scenario: Option<String>,
    /// Guidance mode (overrides the scenario's).
    #[arg(long, value_enum)]
    guidance: Option<GuidanceArg>,
    /// Seed of the first episode.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// The policy.
    #[arg(long, value_enum, default_value = "reference")]
    policy: PolicyArg,
    /// Number of episodes (seeds S, S+1, ...).
    #[arg(long, default_value_t = 1)]
    episodes: u64,
    /// Print only the summary line.
    #[arg(long)]
    summary_only: bool,
    /// A safety layer behind the reference tracker: none, pf (potential field) or cbf (control
    /// barrier QP).
    #[arg(long, value_enum, default_value = "none")]
    safety: SafetyArg,
    /// Re-plan every this many seconds (overrides `guidance.replan_period_s`; 0: once).
    #[arg(long)]
    replan_period: Option<f64>,
}

fn main() -> anyhow::Result<()> {
    support::quiet_on_broken_pipe(run())
}

fn run() -> anyhow::Result<()> {
    let args = Args::parse();
    let mut config = match &args.scenario {
        Some(p) => ArmEnvConfig::from_name_or_file(p)?,
        None => ArmEnvConfig::paper(),
    };
    if let Some(p) = args.replan_period {
        config.guidance.replan_period_s = p;
    }
    let safety = SafetyConfig {
        kind: match args.safety {
            SafetyArg::None => SafetyKind::None,
            SafetyArg::Pf => SafetyKind::PotentialField,
            SafetyArg::Cbf => SafetyKind::Cbf,
        },
        ..config.safety
    };
    // the layer behind the tracker filters its command itself: the env does not filter it again
    if safety.kind != SafetyKind::None {
        config.safety.kind = SafetyKind::None;
    }
    if let Some(g) = args.guidance {
        config.guidance.mode = match g {
            GuidanceArg::None => GuidanceMode::None,
            GuidanceArg::Rrt => GuidanceMode::Rrt,
            GuidanceArg::SpaceTime => GuidanceMode::SpaceTime,
            GuidanceArg::Replan => GuidanceMode::Replan,
            GuidanceArg::Residual => GuidanceMode::Residual,
        };
    }
    if matches!(args.policy, PolicyArg::Reference) && config.guidance.mode == GuidanceMode::None {
        config.guidance.mode = GuidanceMode::Rrt;
    }
    let mut env = ArmEnv::new(config)?;
    let dof = env.robot().dof();
    let mut rng = ChaCha8Rng::seed_from_u64(args.seed ^ 0x5eed);
    let stdin = std::io::stdin();
    let mut lines = stdin.lock().lines();
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    let (mut successes, mut collisions, mut timeouts, mut total_return) = (0u64, 0u64, 0u64, 0.0);
    let (mut flagged, mut time_to_target) = (0u64, 0.0);
    let mut step_us: Vec<f64> = Vec::new();
    let period_us = 1e6 * env.config().dt_s;
    let mut action = vec![0.0f32; dof];
    for episode in 0..args.episodes {
        let seed = args
            .seed
            .checked_add(episode)
            .context("--seed plus --episodes exceeds u64::MAX")?;
        env.reset_episode(Some(seed))?;
        loop {
            let started = std::time::Instant::now();
            match args.policy {
                PolicyArg::Zero => ScriptedPolicy::Zero.act(&mut env, &mut rng, &mut action)?,
                PolicyArg::Random => ScriptedPolicy::Random.act(&mut env, &mut rng, &mut action)?,
                PolicyArg::Straight => {
                    ScriptedPolicy::Straight.act(&mut env, &mut rng, &mut action)?
                }
                PolicyArg::Reference if safety.kind == SafetyKind::None => {
                    ScriptedPolicy::Reference.act(&mut env, &mut rng, &mut action)?
                }
                PolicyArg::Reference => {
                    ScriptedPolicy::SafeReference(safety).act(&mut env, &mut rng, &mut action)?
                }
                PolicyArg::Stdin => {
                    let Some(line) = lines.next() else {
                        bail!(
                            "stdin ended during episode {episode} at step {}",
                            env.step_index()
                        );
                    };
                    let line = line?;
                    action = serde_json::from_str(&line).with_context(|| {
                        format!(
                            "step {}: not a JSON array of numbers: {line:?}",
                            env.step_index()
                        )
                    })?;
                }
            }
            let (reward, terminated, truncated) = env.step_in_place(&action)?;
            if !matches!(args.policy, PolicyArg::Stdin) {
                step_us.push(started.elapsed().as_secs_f64() * 1e6);
            }
            if !args.summary_only {
                let i = env.info();
                writeln!(
                    out,
                    "{}",
                    json!({
                        "episode": episode, "seed": seed, "step": i.step,
                        "observation": env.observation(), "action": action, "a_hat": i.a_hat,
                        "reward": reward, "terms": i.terms,
                        "min_distance_m": i.min_distance_m, "obstacle_distances_m": i.obstacle_distances_m,
                        "collision": i.collision, "success": i.success,
                        "ee_m": i.ee_m, "reference_target_m": i.reference_target_m,
                        "terminated": terminated, "truncated": truncated,
                        "replans": env.summary().replans,
                        "replan_failures": env.summary().replan_failures,
                    })
                )?;
            }
            if terminated || truncated {
                break;
            }
        }
        flagged += u64::from(!env.summary().scene_ok);
        match env.outcome() {
            Outcome::Success => {
                successes += 1;
                time_to_target += env.time_s();
            }
            Outcome::Collision => collisions += 1,
            _ => timeouts += 1,
        }
        total_return += env.summary().episode_return;
    }
    let n = args.episodes.max(1) as f64;
    step_us.sort_by(f64::total_cmp);
    let pick = |q: f64| {
        step_us
            .get(((step_us.len().max(1) - 1) as f64 * q).round() as usize)
            .copied()
            .unwrap_or(0.0)
    };
    let mean_step_us = step_us.iter().sum::<f64>() / step_us.len().max(1) as f64;
    let over_period = step_us.iter().filter(|&&t| t > period_us).count();
    writeln!(
        out,
        "{}",
        json!({
            "episodes": args.episodes,
            "success_rate": successes as f64 / n,
            "collision_rate": collisions as f64 / n,
            "timeout_rate": timeouts as f64 / n,
            "mean_return": total_return / n,
            "mean_time_to_target_s": if successes > 0 { time_to_target / successes as f64 } else { f64::NAN },
            "scenes_flagged": flagged,
            "mean_step_us": mean_step_us,
            "p99_step_us": pick(0.99),
            "max_step_us": pick(1.0),
            "over_period": over_period,
        })
    )?;
    Ok(())
}
