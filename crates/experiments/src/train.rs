//! One training run in its own folder: config, logs, checkpoints, final model, evaluation,
//! summary and plots; resumable.

use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde::{Deserialize, Serialize};
use veer_env::ArmEnv;
use veer_rl::checkpoint::{read_json, write_atomic, write_json};

use crate::agent::Agent;
use crate::config::{Algo, RunConfig, guidance_name};
use crate::evaluation::{EvalStats, Evaluation, evaluate};
use crate::logs::{
    CHECKPOINTS, LoggerSchedule, RunLogger, clear_logs, last_logged_step, restore_logs,
};
use crate::{Error, Result};

/// The resolved configuration of a run.
pub const CONFIG_TOML: &str = "config.toml";
/// The final evaluation with traces and action histograms.
pub const EVAL_FINAL_JSON: &str = "eval_final.json";
/// The run's summary; present once the run has finished.
pub const SUMMARY_JSON: &str = "summary.json";
/// The final model.
pub const MODEL: &str = "model";
/// What the demonstrations were (episodes, transitions, mean return), for runs that have them.
pub const DEMOS_JSON: &str = "demos.json";
/// Traces kept by the final evaluation.
pub const FINAL_TRACES: usize = 5;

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
    /// Write the run's plots at the end.
    pub plots: bool,
}

impl Default for TrainOptions {
    fn default() -> Self {
        TrainOptions {
            out: PathBuf::from("runs"),
            resume: false,
            progress: None,
            show_progress: true,
            plots: true,
        }
    }
}

/// UTC `YYYYMMDDTHHMMSS` of now.
fn timestamp() -> String {
    let secs = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs() as i64)
        .unwrap_or(0);
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // Howard Hinnant's civil-from-days.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}{m:02}{d:02}T{:02}{:02}{:02}",
        rem / 3600,
        rem / 60 % 60,
        rem % 60
    )
}

/// The run folder name's prefix: `{scenario}__{algo}__{guidance}__{seed}__`.
pub fn run_prefix(config: &RunConfig) -> String {
    format!(
        "{}__{}__{}__{}__",
        config.scenario(),
        config.algo.name(),
        guidance_name(config.guidance()),
        config.seed
    )
}

/// Every run folder under `out` for this scenario and seed, oldest first (names end in their
/// creation time).
fn run_dirs(out: &Path, config: &RunConfig) -> Result<Vec<PathBuf>> {
    let prefix = run_prefix(config);
    let entries = match std::fs::read_dir(out) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(Error::io(out, e)),
    };
    let mut dirs = Vec::new();
    for e in entries {
        let e = e.map_err(|e| Error::io(out, e))?;
        if e.file_name().to_string_lossy().starts_with(&prefix) && e.path().is_dir() {
            dirs.push(e.path());
        }
    }
    dirs.sort();
    Ok(dirs)
}

/// The run folder `--resume` continues: the newest unfinished one of this scenario and seed
/// under `out`, else the newest finished one; `None` if there is none.
pub fn find_run(out: &Path, config: &RunConfig) -> Result<Option<PathBuf>> {
    let dirs = run_dirs(out, config)?;
    let unfinished = dirs.iter().rev().find(|d| !d.join(SUMMARY_JSON).exists());
    Ok(unfinished.or(dirs.last()).cloned())
}

/// The newest complete checkpoint of a run (`latest`, or `latest.old` if a crash hit the
/// moment of replacing it), without checking it.
pub fn latest_checkpoint(run_dir: &Path) -> Option<PathBuf> {
    let c = run_dir.join(CHECKPOINTS);
    ["latest", "latest.old"]
        .into_iter()
        .map(|n| c.join(n))
        .find(|p| p.join("trainer.json").is_file())
}

/// Reads a finished run's summary.
pub fn read_summary(run_dir: &Path) -> Result<RunSummary> {
    Ok(read_json(&run_dir.join(SUMMARY_JSON))?)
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

/// The file a training process holds locked (`flock`) while it trains a run folder.
pub const LOCK_FILE: &str = "train.lock";

/// An exclusive lock on a run folder, released when dropped (or when the process dies).
#[derive(Debug)]
pub struct RunLock {
    _file: std::fs::File,
}

impl RunLock {
    /// Locks `run_dir`, or fails at once if another process holds it.
    pub fn acquire(run_dir: &Path) -> Result<Self> {
        let path = run_dir.join(LOCK_FILE);
        let file = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&path)
            .map_err(|e| Error::io(&path, e))?;
        match file.try_lock() {
            Ok(()) => Ok(RunLock { _file: file }),
            Err(std::fs::TryLockError::WouldBlock) => Err(Error::Resume {
                dir: run_dir.to_path_buf(),
                reason: format!("another process is training it (it holds {LOCK_FILE})"),
            }),
            Err(std::fs::TryLockError::Error(e)) => Err(Error::io(&path, e)),
        }
    }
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
/// plots, and returns the summary.
///
/// With `opts.resume` it continues the newest unfinished run of the same scenario and seed,
/// exactly: it refuses (with [`Error::Resume`]) a folder whose `config.toml` is missing or
/// differs from `config` (`threads` aside), whose checkpoint is missing or damaged, or whose
/// logs do not match the checkpoint, and it never truncates a log before the checkpoint that
/// log must match is loaded. A finished run is returned as it is (its report written if a
/// crash left it out). A process holds the run folder's [`LOCK_FILE`] while it trains.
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
                if opts.plots && !dir.join(crate::report::REPORT_MD).is_file() {
                    crate::report::write_report(&dir, &dir)?;
                }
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
            (dir, requested, lock)
        }
    };
    veer_rl::set_num_threads(config.threads);
    let mut env = ArmEnv::new(config.env.clone())?;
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
            let mut agent = Agent::new(&config, &env)?;
            if config.demo_episodes > 0 {
                let demos = agent.collect_demonstrations(&mut env, config.demo_episodes)?;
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
    agent.learn(&mut env, config.total_steps, &mut [&mut logger])?;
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
    if opts.plots {
        crate::report::write_report(&dir, &dir)?;
    }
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
    let model = if run_dir.join(MODEL).join("trainer.json").is_file() {
        run_dir.join(MODEL)
    } else {
        latest_checkpoint(run_dir).ok_or_else(|| Error::Malformed {
            path: run_dir.to_path_buf(),
            reason: "no model and no checkpoint in this run folder".into(),
        })?
    };
    veer_rl::set_num_threads(config.threads);
    let agent = Agent::load(config.algo, &model)?;
    Ok((config, agent))
}

/// Evaluates a run folder's model (the final one, or the latest checkpoint of an unfinished
/// run) over `episodes` episodes from `seed` (default: the run's evaluation seed).
pub fn evaluate_run(run_dir: &Path, episodes: usize, seed: Option<u64>) -> Result<EvalStats> {
    let (config, agent) = load_run(run_dir)?;
    let mut env = ArmEnv::new(config.env.clone())?;
    let step = agent.state().num_timesteps;
    Ok(evaluate(
        agent.policy(),
        &mut env,
        episodes,
        seed.unwrap_or(config.eval_seed),
        0,
        step,
    )?
    .stats)
}
