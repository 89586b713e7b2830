//! `veer`: train, evaluate, compare and report the paper's experiment.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use veer_experiments::{
    Algo, CompareOptions, PAPER_SCENARIOS, RunConfig, RunSummary, Scenario, TrainOptions, compare,
    parse_guidance, write_report,
};

/// `println!` that returns the error instead of panicking (a closed pipe, a full disk).
macro_rules! out {
    ($($t:tt)*) => {
        writeln!(std::io::stdout().lock(), $($t)*)?
    };
}

/// mimalloc: a training allocates and frees large tensors thousands of times a second.
#[global_allocator]
static ALLOC: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// Dynamic obstacle avoidance for a KUKA iiwa: RRT guidance plus SAC or DDPG.
#[derive(Parser, Debug)]
#[command(name = "veer", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Train one agent in its own run folder (config, metrics, checkpoints, plots).
    #[command(allow_negative_numbers = true)]
    Train {
        /// Learning algorithm (default: the config file's, else sac).
        #[arg(long, value_enum)]
        algo: Option<Algo>,
        /// Guidance: none, rrt, spacetime, replan or residual (default: the config file's, else rrt).
        #[arg(long)]
        guidance: Option<String>,
        /// A TOML run configuration (any subset of a run folder's config.toml).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Environment steps to train (default 100000).
        #[arg(long)]
        steps: Option<u64>,
        /// Master seed (default 0).
        #[arg(long)]
        seed: Option<u64>,
        /// Folder for run folders.
        #[arg(long, default_value = "runs")]
        out: PathBuf,
        /// Continue the newest unfinished run of this scenario and seed under --out.
        #[arg(long)]
        resume: bool,
        /// Threads for the networks (default 0: every core).
        #[arg(long)]
        threads: Option<usize>,
        /// Copies of the scene stepped per iteration (sets sac.n_envs or ddpg.n_envs).
        #[arg(long)]
        n_envs: Option<usize>,
        /// Gradient steps after every train_freq-th iteration (sets the algorithm's
        /// gradient_steps; the update-to-data ratio is gradient_steps / (train_freq * n_envs)).
        #[arg(long)]
        gradient_steps: Option<u64>,
        /// Minibatch size (sets the algorithm's batch_size).
        #[arg(long)]
        batch_size: Option<usize>,
        /// Steps between evaluations (0: none).
        #[arg(long)]
        eval_every: Option<u64>,
        /// A named configuration of the paper's architecture, applied over --config: fixedref,
        /// potential, waypoint, tuned, extended, demo, demo_bc, demo_bc_fixedref,
        /// demo_bc_fixedref_bonus, demo_bc_fixedref_dagger, demo_bc_fixedref_lag,
        /// demo_bc_fixedref_potential, demo_bcq_fixedref, demo_bcheavy_fixedref, cbf,
        /// demo_bc_cbf, demo_bc_cbf_quarter, demo_bc_cbf_quarter_oracle,
        /// demo_bc_cbf_quarter_scaled.
        #[arg(long)]
        variant: Option<String>,
        /// The scene: a preset (paper, dynamic) or a scenario file (fields of ArmEnvConfig); it
        /// replaces the environment of --config.
        #[arg(long)]
        scenario: Option<String>,
    },
    /// Evaluate a run's model and print JSON (success, collision and time-out rates, mean return, mean path length).
    #[command(allow_negative_numbers = true)]
    Eval {
        /// The run folder.
        #[arg(long)]
        run: PathBuf,
        /// Episodes (default 100).
        #[arg(long, default_value_t = 100)]
        episodes: usize,
        /// Seed of the first episode (default: the run's evaluation seed).
        #[arg(long)]
        seed: Option<u64>,
        /// Another scene for the policy: a preset (paper, dynamic) or a scenario file, with
        /// the policy's own observation, action, reward and guidance (more spheres than it
        /// observes fill its slots nearest first); refused when the layouts differ.
        #[arg(long)]
        scenario: Option<String>,
        /// Also write each episode's actions to this file, as JSON lines (seed, outcome,
        /// actions): what the policy must reproduce where it is deployed.
        #[arg(long)]
        actions: Option<PathBuf>,
    },
    /// Export a run's deterministic actor for a controller: an ONNX file (observation in, the
    /// action in [-1, 1] out) whose metadata names the observation's parts and units, the
    /// action's scaling, the control period and the run; prints what it wrote as JSON.
    Export {
        /// The run folder (its final model, else its latest checkpoint).
        #[arg(long)]
        run: PathBuf,
        /// The format (onnx is the only one).
        #[arg(long, default_value = "onnx")]
        format: String,
        /// The file to write (default RUN/policy.onnx).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Evaluate the controllers a roboticist would pick instead of learning (straight line,
    /// plan once, re-plan, space-time on predictions, re-plan behind a potential field or a
    /// control barrier) on a scene's episodes; writes DIR/baselines.json and prints it.
    #[command(allow_negative_numbers = true)]
    Baselines {
        /// The scene: a preset (paper, dynamic) or a scenario file.
        #[arg(long, default_value = "dynamic")]
        scenario: String,
        /// Episodes per baseline.
        #[arg(long, default_value_t = 200)]
        episodes: usize,
        /// Seed of the first episode (default 1000000, the runs' evaluation seed).
        #[arg(long, default_value_t = 1_000_000)]
        seed: u64,
        /// Only these baselines, comma-separated (default all); also `oracle_spacetime`, an
        /// upper reference that plans on the spheres' true future (no robot knows it).
        #[arg(long, value_delimiter = ',')]
        only: Vec<String>,
        /// The folder for baselines.json (a comparison's folder adds the rows to its report).
        #[arg(long, default_value = "runs")]
        out: PathBuf,
    },
    /// Train the paper's four scenarios (and extra guidance modes) over seeds, in parallel, then report.
    #[command(allow_negative_numbers = true)]
    Compare {
        /// Environment steps per run (default 100000).
        #[arg(long)]
        steps: Option<u64>,
        /// Seeds per scenario.
        #[arg(long, default_value_t = 1)]
        seeds: u64,
        /// The first seed.
        #[arg(long, default_value_t = 0)]
        first_seed: u64,
        /// Runs at a time, one thread each.
        #[arg(long, default_value_t = 2)]
        jobs: usize,
        /// Output folder (default runs/compare__TIME; with --resume, the newest runs/compare__*).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Continue unfinished runs in --out; finished ones are kept.
        #[arg(long)]
        resume: bool,
        /// Scenarios, comma-separated (default sac_rrt,sac,ddpg_rrt,ddpg), e.g. sac_residual or
        /// sac_rrt_demo_bc_fixedref (a named variant after the guidance).
        #[arg(long, value_delimiter = ',')]
        scenarios: Vec<String>,
        /// Extra guidance modes, run with both SAC and DDPG, comma-separated.
        #[arg(long, value_delimiter = ',')]
        extra_guidance: Vec<String>,
        /// A TOML base configuration for every run.
        #[arg(long)]
        config: Option<PathBuf>,
        /// The scene of every run: a preset (paper, dynamic) or a scenario file.
        #[arg(long)]
        scenario: Option<String>,
        /// Also evaluate the baselines without learning on this many of the runs' evaluation
        /// episodes (0: none), as rows of the report.
        #[arg(long, default_value_t = 0)]
        baselines: usize,
    },
    /// Why a policy arrives or hovers, as JSON: with --run, the run's critic at the start state
    /// against its policy's discounted returns and behaviour; always, what scripted policies
    /// (the RRT follower, hovering at 0.10-0.20 m, straight, still) earn under the reward.
    #[command(allow_negative_numbers = true)]
    Diagnose {
        /// A run folder (its scene and reward are used).
        #[arg(long)]
        run: Option<PathBuf>,
        /// Without --run: a TOML run configuration for the scene and reward.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Without --run: a named variant applied over the configuration.
        #[arg(long)]
        variant: Option<String>,
        /// Episodes (default 50).
        #[arg(long, default_value_t = 50)]
        episodes: usize,
        /// First episode seed (default: the run's evaluation seed).
        #[arg(long)]
        seed: Option<u64>,
    },
    /// Render deterministic evaluation episodes of a run's policy as an animated GIF: a 3-D view
    /// of the arm, the spheres, the target, the RRT reference and the end effector's trail, beside
    /// the distances over time. One frame per step (fewer, with a stride,
    /// when --speed would make a frame shorter than 2 cs).
    #[command(allow_negative_numbers = true)]
    Replay {
        /// The run folder.
        #[arg(long, required_unless_present = "baseline")]
        run: Option<PathBuf>,
        /// Replay a baseline without learning instead (`veer baselines` lists them), on
        /// --scenario.
        #[arg(long, conflicts_with = "run")]
        baseline: Option<String>,
        /// The baseline's scene: a preset (paper, dynamic) or a scenario file.
        #[arg(long, default_value = "dynamic", requires = "baseline")]
        scenario: String,
        /// Episodes, one after the other (default 1).
        #[arg(long, default_value_t = 1)]
        episodes: usize,
        /// Seed of the first episode (default: the run's evaluation seed, as `veer eval`).
        #[arg(long)]
        seed: Option<u64>,
        /// The GIF (default RUN/replay.gif, or RUN/replay_SEED.gif with --seed).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Playback speed (1: real time, the environment's dt_s per step).
        #[arg(long, default_value_t = 1.0)]
        speed: f64,
    },
    /// Fit a family's learned motion model (where a sphere seen now turns next) on its simulated
    /// spheres, for `guidance.prediction = "learned"`; writes model.json and report.json.
    #[command(name = "motion-model", allow_negative_numbers = true)]
    MotionModel {
        /// The family: a preset (dynamic) or a scenario file.
        #[arg(long, default_value = "dynamic")]
        scenario: String,
        /// Training scenes (episode seeds from --first-seed).
        #[arg(long, default_value_t = 4000)]
        scenes: u64,
        /// Validation scenes, the seeds after the training ones.
        #[arg(long, default_value_t = 500)]
        validation_scenes: u64,
        /// The first training scene's episode seed.
        #[arg(long, default_value_t = 3_000_000)]
        first_seed: u64,
        /// Adam steps.
        #[arg(long, default_value_t = 20000)]
        steps: usize,
        /// Seed of the weights and minibatches.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
    },
    /// Write plots and report.md from a run folder or a folder of runs (finished or interrupted).
    #[command(allow_negative_numbers = true)]
    Report {
        /// The run folder, or a folder holding run folders.
        dir: PathBuf,
    },
}

fn base_config(path: Option<&Path>) -> Result<RunConfig> {
    Ok(match path {
        Some(p) => RunConfig::from_file(p)?,
        None => RunConfig::default(),
    })
}

fn newest_compare(root: &Path) -> Option<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(root)
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.is_dir()
                && p.file_name()
                    .is_some_and(|n| n.to_string_lossy().starts_with("compare__"))
        })
        .collect();
    v.sort();
    v.pop()
}

fn print_summary(s: &RunSummary) -> Result<()> {
    let e = &s.final_eval;
    out!("run        {}", s.run_dir.display());
    out!("scenario   {} (seed {})", s.scenario, s.seed);
    out!(
        "training   {} steps in {:.1} min ({:.0} steps/s)",
        s.total_steps,
        s.wall_s / 60.0,
        s.steps_per_s
    );
    out!(
        "evaluation {} episodes: success {:.0}%, collision {:.0}%, time-out {:.0}%, mean return {:.0}, EE path {:.2} m",
        e.episodes,
        100.0 * e.success_rate,
        100.0 * e.collision_rate,
        100.0 * e.timeout_rate,
        e.mean_return,
        e.mean_path_length_m
    );
    Ok(())
}

#[allow(unsafe_code)]
fn main() -> Result<()> {
    let cli = Cli::parse();
    // SAFETY: first thing in main; no thread has been spawned.
    unsafe { veer_experiments::one_thread_per_run() };
    match run(cli) {
        // The reader went away (`veer report runs | head -1`): it has what it wanted.
        Err(e) if veer_experiments::is_broken_pipe(e.as_ref()) => Ok(()),
        r => r,
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Train {
            algo,
            guidance,
            config,
            steps,
            seed,
            out,
            resume,
            threads,
            n_envs,
            gradient_steps,
            batch_size,
            eval_every,
            variant,
            scenario,
        } => {
            let mut c = base_config(config.as_deref())?;
            if let Some(s) = &scenario {
                c.with_scene(s)?;
            }
            if let Some(v) = variant {
                veer_experiments::apply_variant(&mut c, &v)?;
            }
            if let Some(a) = algo {
                c.algo = a;
            }
            if let Some(g) = guidance {
                c.env.guidance.mode = parse_guidance(&g)?;
            }
            if let Some(n) = steps {
                c.total_steps = n;
            }
            if let Some(s) = seed {
                c.seed = s;
            }
            if let Some(t) = threads {
                c.threads = t;
            }
            if let Some(n) = eval_every {
                c.eval_every_steps = n;
            }
            c.set_loop(n_envs, gradient_steps, batch_size);
            let s = veer_experiments::train(
                c,
                &TrainOptions {
                    out,
                    resume,
                    ..TrainOptions::default()
                },
            )?;
            print_summary(&s)?;
            if veer_experiments::report::report_run(&s.run_dir).is_some() {
                out!("report     {}", s.run_dir.join("report.md").display());
            }
        }
        Command::Eval {
            run,
            episodes,
            seed,
            scenario,
            actions,
        } => {
            if episodes == 0 {
                bail!("--episodes must be at least 1");
            }
            let stats = veer_experiments::evaluate_run_recording(
                &run,
                episodes,
                seed,
                scenario.as_deref(),
                actions.as_deref(),
            )
            .with_context(|| format!("evaluating {}", run.display()))?;
            out!("{}", serde_json::to_string_pretty(&stats)?);
        }
        Command::Export { run, format, out } => {
            if format != "onnx" {
                bail!("--format {format:?}: onnx is the only export format");
            }
            let summary = veer_experiments::export::export_run(&run, out.as_deref())
                .with_context(|| format!("exporting {}", run.display()))?;
            out!("{}", serde_json::to_string_pretty(&summary)?);
        }
        Command::Compare {
            steps,
            seeds,
            first_seed,
            jobs,
            out,
            resume,
            scenarios,
            extra_guidance,
            config,
            scenario,
            baselines,
        } => {
            let mut base = base_config(config.as_deref())?;
            if let Some(s) = &scenario {
                base.with_scene(s)?;
            }
            if let Some(n) = steps {
                base.total_steps = n;
            }
            let mut list = if scenarios.is_empty() {
                PAPER_SCENARIOS
                    .iter()
                    .map(|&(a, g)| Scenario::new(a, g))
                    .collect()
            } else {
                scenarios
                    .iter()
                    .map(|s| Scenario::parse(s))
                    .collect::<veer_experiments::Result<Vec<_>>>()?
            };
            for g in &extra_guidance {
                let g = parse_guidance(g)?;
                for a in [Algo::Sac, Algo::Ddpg] {
                    let s = Scenario::new(a, g);
                    if !list.contains(&s) {
                        list.push(s);
                    }
                }
            }
            let out = match (out, resume) {
                (Some(o), _) => o,
                (None, true) => newest_compare(Path::new("runs"))
                    .context("--resume without --out found no runs/compare__* folder")?,
                (None, false) => {
                    let t = std::time::SystemTime::now()
                        .duration_since(std::time::UNIX_EPOCH)
                        .map(|d| d.as_secs())
                        .unwrap_or(0);
                    PathBuf::from(format!("runs/compare__{t}"))
                }
            };
            std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
            if baselines > 0 {
                let scene = base.clone().resolved()?.env;
                let rows = veer_experiments::baselines::write_baselines(
                    &out,
                    &scene,
                    baselines,
                    base.eval_seed,
                )?;
                out!("{} baselines evaluated on {baselines} episodes", rows.len());
            }
            let (runs, report) = compare(&CompareOptions {
                scenarios: list,
                seeds,
                first_seed,
                jobs,
                base,
                out: out.clone(),
                resume,
                show_progress: true,
            })?;
            out!("{} runs in {}", runs.len(), out.display());
            out!("| scenario | seeds | success | collision | time-out |");
            for r in &report.table {
                out!(
                    "| {} | {} | {:.0}% ± {:.0}% | {:.0}% | {:.0}% |",
                    r.scenario,
                    r.seeds.len(),
                    100.0 * r.success_mean,
                    100.0 * r.success_std,
                    100.0 * r.collision_mean,
                    100.0 * r.timeout_mean
                );
            }
            out!("report {}", report.report.display());
        }
        Command::Baselines {
            scenario,
            episodes,
            seed,
            only,
            out,
        } => {
            if episodes == 0 {
                bail!("--episodes must be at least 1");
            }
            let scene = veer_env::ArmEnvConfig::from_name_or_file(&scenario)?;
            let names: Vec<String> = if only.is_empty() {
                veer_experiments::baselines::BASELINES
                    .iter()
                    .map(|(n, _)| n.to_string())
                    .collect()
            } else {
                only
            };
            let bar = indicatif::ProgressBar::new(names.len() as u64);
            let mut rows = Vec::new();
            for n in &names {
                bar.set_message(n.clone());
                rows.push(veer_experiments::baselines::evaluate_baseline(
                    n, &scene, episodes, seed,
                )?);
                bar.inc(1);
            }
            bar.finish_and_clear();
            std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
            veer_rl::checkpoint::write_json(
                &out.join(veer_experiments::baselines::BASELINES_JSON),
                &rows,
            )?;
            out!("{}", serde_json::to_string_pretty(&rows)?);
        }
        Command::Diagnose {
            run,
            config,
            variant,
            episodes,
            seed,
        } => {
            if episodes == 0 {
                bail!("--episodes must be at least 1");
            }
            let json = match run {
                Some(run) => serde_json::to_string_pretty(
                    &veer_experiments::diagnose::diagnose_run(&run, episodes, seed)
                        .with_context(|| format!("diagnosing {}", run.display()))?,
                )?,
                None => {
                    let mut c = base_config(config.as_deref())?;
                    if let Some(v) = variant {
                        veer_experiments::apply_variant(&mut c, &v)?;
                    }
                    let c = c.resolved()?;
                    let gamma = match c.algo {
                        Algo::Sac => c.sac.gamma,
                        Algo::Ddpg => c.ddpg.gamma,
                    };
                    serde_json::to_string_pretty(&veer_experiments::diagnose::scripted_values(
                        &c.env,
                        episodes,
                        seed.unwrap_or(c.eval_seed),
                        gamma,
                    )?)?
                }
            };
            out!("{json}");
        }
        Command::Replay {
            run,
            baseline,
            scenario,
            episodes,
            seed,
            out,
            speed,
        } => {
            if episodes == 0 {
                bail!("--episodes must be at least 1");
            }
            if !(speed.is_finite() && speed > 0.0) {
                bail!("--speed must be a positive number");
            }
            let opts = veer_experiments::replay::ReplayOptions {
                episodes,
                seed,
                out,
                speed,
                ..Default::default()
            };
            let r = match (&run, &baseline) {
                (Some(run), _) => veer_experiments::replay::render_replay(run, &opts),
                (None, Some(name)) => veer_experiments::replay::render_baseline_replay(
                    name,
                    &veer_env::ArmEnvConfig::from_name_or_file(&scenario)?,
                    &opts,
                ),
                (None, None) => bail!("--run or --baseline"),
            }
            .with_context(|| match (&run, &baseline) {
                (Some(run), _) => format!("replaying {}", run.display()),
                (None, b) => format!("replaying the baseline {}", b.as_deref().unwrap_or("")),
            })?;
            out!("{}", r.path.display());
            for (seed, steps, outcome) in &r.episodes {
                out!("episode seed {seed}: {steps} steps, {outcome:?}");
            }
            out!(
                "{} frames (stride {}), {:.2} s, {} bytes",
                r.frames,
                r.stride,
                r.duration_cs as f64 / 100.0,
                r.bytes
            );
        }
        Command::MotionModel {
            scenario,
            scenes,
            validation_scenes,
            first_seed,
            steps,
            seed,
            out,
        } => {
            let config = veer_experiments::motion::MotionFitConfig {
                scenes,
                validation_scenes,
                first_seed,
                steps,
                seed,
                ..Default::default()
            };
            let report = veer_experiments::motion::fit_motion_model_to(&scenario, &config, &out)?;
            out!("{}", serde_json::to_string_pretty(&report)?);
            out!("{}", out.join("model.json").display());
        }
        Command::Report { dir } => {
            let r =
                write_report(&dir, &dir).with_context(|| format!("reporting {}", dir.display()))?;
            out!("{}", r.report.display());
            for p in r.plots.iter().chain(&r.replays) {
                out!("{}", p.display());
            }
        }
    }
    Ok(())
}
