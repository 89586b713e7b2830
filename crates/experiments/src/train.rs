//! One training run in its own folder: config, logs, checkpoints, final model, evaluation,
//! summary and plots; resumable.

use std::path::{Path, PathBuf};

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde::{Deserialize, Serialize};
use veer_env::{ArmEnv, ArmEnvConfig};
use veer_rl::checkpoint::{write_atomic, write_json};

use crate::agent::Agent;
use crate::config::{Algo, RunConfig, guidance_name};
use crate::evaluation::{EvalStats, Evaluation, evaluate};
use crate::logs::{
    CHECKPOINTS, LoggerSchedule, RunLogger, clear_logs, last_logged_step, restore_logs,
};
use crate::run_dir::{
    CONFIG_TOML, DEMOS_JSON, EVAL_FINAL_JSON, FINAL_TRACES, MODEL, RunLock, SUMMARY_JSON, find_run,
    model_dir, read_summary, record_resume, run_prefix, timestamp, write_provenance,
};
use crate::{Error, Result};

/// How a finished run did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    /// Scenario name (`sac_rrt`, ...).
    pub scenario: String,
    /// Algorithm.
    pub algo: Algo,
    /// Guidance mode's name.
    pub guidance: String,
    /// Seed.
    pub seed: u64,
    /// Steps trained.
    pub total_steps: u64,
    /// Training wall time over all sessions (evaluations included), s.
    pub wall_s: f64,
    /// Training steps per second of wall time.
    pub steps_per_s: f64,
    /// The final evaluation.
    pub final_eval: EvalStats,
    /// The run folder.
    pub run_dir: PathBuf,
}

/// Where runs go and how they report.
#[derive(Debug, Clone)]
pub struct TrainOptions {
    /// The folder that holds run folders.
    pub out: PathBuf,
    /// Continue the newest unfinished run of the same scenario and seed under `out`, if any.
    pub resume: bool,
    /// Draw the progress bar here (parallel runs); `None` draws its own on stderr.
    pub progress: Option<MultiProgress>,
    /// Show progress at all.
    pub show_progress: bool,
}

impl Default for TrainOptions {
    fn default() -> Self {
        TrainOptions {
            out: PathBuf::from("runs"),
            resume: false,
            progress: None,
            show_progress: true,
        }
    }
}

fn progress_bar(opts: &TrainOptions, total: u64, label: &str) -> ProgressBar {
    let bar = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::hidden());
    if opts.show_progress {
        bar.set_draw_target(ProgressDrawTarget::stderr());
    }
    let bar = match &opts.progress {
        Some(m) if opts.show_progress => m.add(bar),
        _ => bar,
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{prefix:>22} [{elapsed_precise}] {wide_bar} {pos}/{len} ({per_sec}, eta {eta}) {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_prefix(label.to_string());
    bar
}

/// The fields (dotted TOML paths) where two configurations differ, `threads` aside (it changes
/// no result).
pub fn config_differences(a: &RunConfig, b: &RunConfig) -> Vec<String> {
    fn walk(path: &str, a: &serde_json::Value, b: &serde_json::Value, out: &mut Vec<String>) {
        use serde_json::Value::Object;
        match (a, b) {
            (Object(x), Object(y)) => {
                let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
                for k in keys {
                    let p = if path.is_empty() {
                        k.clone()
                    } else {
                        format!("{path}.{k}")
                    };
                    let null = serde_json::Value::Null;
                    walk(
                        &p,
                        x.get(k).unwrap_or(&null),
                        y.get(k).unwrap_or(&null),
                        out,
                    );
                }
            }
            _ if a != b => out.push(format!("{path} ({a} here, {b} asked)")),
            _ => {}
        }
    }
    let value = |c: &RunConfig| {
        let mut c = c.clone();
        c.threads = 0;
        serde_json::to_value(&c).unwrap_or_default()
    };
    let mut out = Vec::new();
    walk("", &value(a), &value(b), &mut out);
    out
}

/// The checkpoint a run folder continues from, checked for being complete. `None` when the run
/// never reached its first checkpoint (its logs end before it), so starting over loses nothing;
/// an error when a checkpoint should be there and is not, or is damaged.
fn resume_point(dir: &Path, config: &RunConfig) -> Result<Option<PathBuf>> {
    let c = dir.join(CHECKPOINTS);
    let (latest, old) = (c.join("latest"), c.join("latest.old"));
    let bad = |reason: String| Error::Resume {
        dir: dir.to_path_buf(),
        reason,
    };
    // A crash between the two renames of a checkpoint leaves only `latest.old`.
    let ckpt = if latest.exists() || std::fs::symlink_metadata(&latest).is_ok() {
        latest
    } else if old.exists() {
        old
    } else {
        let first = match config.checkpoint_every_steps {
            0 => config.total_steps,
            n => n.min(config.total_steps),
        };
        let logged = last_logged_step(dir)?;
        if logged >= first {
            return Err(bad(format!(
                "its logs reach step {logged} but {} is missing (a checkpoint is written every {} steps)",
                c.join("latest").display(),
                first
            )));
        }
        return Ok(None);
    };
    if !ckpt.is_dir() {
        return Err(bad(format!(
            "{} is not a checkpoint folder",
            ckpt.display()
        )));
    }
    veer_rl::checkpoint::verify_manifest(&ckpt)?;
    Ok(Some(ckpt))
}

/// Trains one run under `opts.out` (or resumes it), then evaluates it, writes its summary and
/// returns it. The report (plots, replays, `report.md`) is the caller's to draw afterwards
/// ([`crate::report::report_run`]), so that a drawing failure cannot fail a finished run.
///
/// With `opts.resume` it continues the newest unfinished run of the same scenario and seed,
/// exactly: it refuses (with [`Error::Resume`]) a folder whose `config.toml` is missing or
/// differs from `config` (`threads` aside), whose checkpoint is missing or damaged, or whose
/// logs do not match the checkpoint, and it never truncates a log before the checkpoint that
/// log must match is loaded. A finished run is returned as it is. A process holds the run
/// folder's [`crate::run_dir::LOCK_FILE`] while it trains.
pub fn train(config: RunConfig, opts: &TrainOptions) -> Result<RunSummary> {
    let requested = config.resolved()?;
    let notice = |msg: String| {
        if opts.show_progress {
            match &opts.progress {
                Some(m) => {
                    let _ = m.println(msg);
                }
                None => eprintln!("{msg}"),
            }
        }
    };
    let existing = if opts.resume {
        find_run(&opts.out, &requested)?
    } else {
        None
    };
    let (dir, config, _lock) = match existing {
        Some(dir) => {
            let lock = RunLock::acquire(&dir)?;
            if dir.join(SUMMARY_JSON).exists() {
                let summary = read_summary(&dir)?;
                notice(format!("{} finished already", dir.display()));
                return Ok(summary);
            }
            let path = dir.join(CONFIG_TOML);
            if !path.is_file() {
                return Err(Error::Resume {
                    dir,
                    reason: format!("{CONFIG_TOML} is missing, so the run cannot be continued"),
                });
            }
            let config = RunConfig::from_file(&path)?.resolved()?;
            let diff = config_differences(&config, &requested);
            if !diff.is_empty() {
                return Err(Error::Resume {
                    dir,
                    reason: format!(
                        "its {CONFIG_TOML} differs from the configuration asked for in {}; pass the options it was started with, or train without --resume",
                        diff.join(", ")
                    ),
                });
            }
            let config = RunConfig {
                threads: requested.threads,
                ..config
            };
            (dir, config, lock)
        }
        None => {
            let base = opts
                .out
                .join(format!("{}{}", run_prefix(&requested), timestamp()));
            let mut dir = base.clone();
            let mut k = 2;
            while dir.exists() {
                dir = PathBuf::from(format!("{}-{k}", base.display()));
                k += 1;
            }
            std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
            let lock = RunLock::acquire(&dir)?;
            let text = requested.to_toml()?;
            write_atomic(&dir.join(CONFIG_TOML), |w| w.write_all(text.as_bytes()))?;
            write_provenance(&dir)?;
            (dir, requested, lock)
        }
    };
    veer_rl::set_num_threads(config.threads);
    let mut envs = (0..config.n_envs())
        .map(|_| ArmEnv::new(config.env.clone()))
        .collect::<std::result::Result<Vec<_>, _>>()?;
    let eval_env = ArmEnv::new(config.env.clone())?;
    let mut agent = match resume_point(&dir, &config)? {
        Some(ckpt) => {
            let agent = Agent::load(config.algo, &ckpt)?;
            let step = agent.state().num_timesteps;
            if step > config.total_steps {
                return Err(Error::Resume {
                    dir,
                    reason: format!(
                        "its checkpoint is at step {step}, past total_steps {}",
                        config.total_steps
                    ),
                });
            }
            restore_logs(&dir, &ckpt, step)?;
            record_resume(&dir, step)?;
            notice(format!(
                "resuming {} at step {step} of {}",
                dir.display(),
                config.total_steps
            ));
            agent
        }
        None => {
            clear_logs(&dir)?;
            notice(format!(
                "training {} from step 0 to {}",
                dir.display(),
                config.total_steps
            ));
            let mut agent = Agent::new(&config, &envs[0])?;
            if config.demo_episodes > 0 {
                let demos = agent.collect_demonstrations(
                    &mut envs[0],
                    config.demo_episodes,
                    config.demo_lag_episodes,
                    config.teacher,
                )?;
                write_json(&dir.join(DEMOS_JSON), &demos)?;
            }
            agent
        }
    };
    let start = agent.state().num_timesteps;
    let bar = progress_bar(
        opts,
        config.total_steps,
        &format!("{} seed {}", config.scenario(), config.seed),
    );
    bar.set_position(start);
    let mut logger = RunLogger::open(
        &dir,
        eval_env,
        LoggerSchedule {
            eval_every_steps: config.eval_every_steps,
            eval_episodes: config.eval_episodes,
            eval_seed: config.eval_seed,
            checkpoint_every_steps: config.checkpoint_every_steps,
            total_steps: config.total_steps,
        },
        bar.clone(),
        start,
    )?;
    agent.learn(
        &mut envs,
        config.total_steps,
        &mut [&mut logger],
        config.teacher,
    )?;
    let wall_s = logger.wall_s();
    bar.set_message("final evaluation");
    agent.save(&dir.join(MODEL))?;
    let mut eval_env = ArmEnv::new(config.env.clone())?;
    let ev: Evaluation = evaluate(
        agent.policy(),
        &mut eval_env,
        config.final_eval_episodes,
        config.eval_seed,
        FINAL_TRACES,
        config.total_steps,
    )?;
    write_json(&dir.join(EVAL_FINAL_JSON), &ev)?;
    let summary = RunSummary {
        scenario: config.scenario(),
        algo: config.algo,
        guidance: guidance_name(config.guidance()).to_string(),
        seed: config.seed,
        total_steps: config.total_steps,
        wall_s,
        steps_per_s: config.total_steps as f64 / wall_s.max(1e-9),
        final_eval: ev.stats,
        run_dir: dir.clone(),
    };
    write_json(&dir.join(SUMMARY_JSON), &summary)?;
    // What the run wrote must read back (a resume or report reads it).
    let summary = read_summary(&dir)?;
    bar.finish_with_message(format!(
        "success {:.0}%",
        100.0 * summary.final_eval.success_rate
    ));
    Ok(summary)
}

/// A run folder's configuration and model: the final one, or the latest checkpoint of an
/// unfinished run.
pub(crate) fn load_run(run_dir: &Path) -> Result<(RunConfig, Agent)> {
    let config = RunConfig::from_file(run_dir.join(CONFIG_TOML))?.resolved()?;
    let model = model_dir(run_dir).ok_or_else(|| Error::Malformed {
        path: run_dir.to_path_buf(),
        reason: "no model and no checkpoint in this run folder".into(),
    })?;
    veer_rl::set_num_threads(config.threads);
    let agent = Agent::load(config.algo, &model)?;
    Ok((config, agent))
}

/// Evaluates a run folder's model (the final one, or the latest checkpoint of an unfinished
/// run) over `episodes` episodes from `seed` (default: the run's evaluation seed), on the run's
/// scene or on `scene` ([`scene_for_run`]).
pub fn evaluate_run(
    run_dir: &Path,
    episodes: usize,
    seed: Option<u64>,
    scene: Option<&str>,
) -> Result<EvalStats> {
    evaluate_run_recording(run_dir, episodes, seed, scene, None)
}

/// [`evaluate_run`], writing each episode's actions to `actions` as JSON lines
/// (`{"seed", "outcome", "actions": [[...], ...]}`, the policy's output before the
/// environment's clipping) when given: what a policy run elsewhere must reproduce.
pub fn evaluate_run_recording(
    run_dir: &Path,
    episodes: usize,
    seed: Option<u64>,
    scene: Option<&str>,
    actions: Option<&Path>,
) -> Result<EvalStats> {
    let (config, agent) = load_run(run_dir)?;
    let env_config = match scene {
        Some(s) => scene_for_run(&config.env, &ArmEnvConfig::from_name_or_file(s)?)?,
        None => config.env.clone(),
    };
    let mut env = ArmEnv::new(env_config)?;
    let step = agent.state().num_timesteps;
    let seed = seed.unwrap_or(config.eval_seed);
    let Some(path) = actions else {
        return Ok(evaluate(agent.policy(), &mut env, episodes, seed, 0, step)?.stats);
    };
    let mut results = Vec::with_capacity(episodes);
    let mut lines = String::new();
    for i in 0..episodes as u64 {
        let mut taken: Vec<Vec<f32>> = Vec::new();
        let episode_return =
            crate::evaluation::run_episode(agent.policy(), &mut env, seed + i, |_, a| {
                taken.extend(a.map(<[f32]>::to_vec));
                Ok(())
            })?;
        results.push(crate::evaluation::EpisodeResult::of(&env, episode_return));
        let line = serde_json::json!({
            "seed": seed + i,
            "outcome": env.outcome(),
            "actions": taken,
        });
        lines.push_str(&line.to_string());
        lines.push('\n');
    }
    veer_rl::checkpoint::write_atomic(path, |w| w.write_all(lines.as_bytes()))?;
    Ok(EvalStats::of(&results, step))
}

/// The scene `other` for a policy trained on `trained`: `other`'s robot placement, target,
/// start, obstacles or family and time limit, with the policy's own observation, action,
/// reward and guidance, and as many sphere slots as it observes (the nearest spheres fill them
/// when `other` has more). Refused, saying why, when the observation layouts differ otherwise
/// (another observation mode, robot or fixed obstacle count).
pub fn scene_for_run(trained: &ArmEnvConfig, other: &ArmEnvConfig) -> Result<ArmEnvConfig> {
    let differ = |what: String| {
        Error::Config(format!(
            "the scenario's observation differs from the one the policy was trained on: {what}"
        ))
    };
    if other.observation != trained.observation {
        return Err(differ(format!(
            "it is {:?}, the policy's is {:?}",
            other.observation, trained.observation
        )));
    }
    if other.robot != trained.robot {
        return Err(differ("another robot".into()));
    }
    if !trained.observation.is_dynamic() && other.obstacles.len() != trained.obstacles.len() {
        return Err(differ(format!(
            "{} obstacles where the policy observes {}",
            other.obstacles.len(),
            trained.obstacles.len()
        )));
    }
    let mut c = trained.clone();
    c.target_m = other.target_m;
    c.start_q_rad = other.start_q_rad.clone();
    c.obstacles = other.obstacles.clone();
    c.randomize_phase = other.randomize_phase;
    c.family = other.family.clone();
    c.max_steps = other.max_steps;
    c.observation_slots = Some(trained.sphere_slots());
    if other.max_spheres() > trained.sphere_slots() {
        eprintln!(
            "note: the scenario has up to {} spheres; the policy observes the nearest {} (its training layout)",
            other.max_spheres(),
            trained.sphere_slots()
        );
    }
    c.validate()?;
    Ok(c)
}
