//! Callbacks: called after every iteration of the loop (one environment step of every copy);
//! `on_step` may stop training.

use std::path::PathBuf;

use crate::eval::{EvalResult, evaluate};
use crate::metrics::{MetricSink, names};
use crate::trainer::TrainerView;
use crate::{Environment, InfoMap, Result};

/// Whether training goes on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Control {
    /// Keep training.
    Continue,
    /// Stop after this step.
    Stop,
}

/// A finished training episode.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeEnd {
    /// Undiscounted return.
    pub episode_return: f64,
    /// Steps.
    pub length: u64,
    /// True if it terminated, false if truncated.
    pub terminated: bool,
    /// The environment's [`Environment::episode_info`].
    pub info: InfoMap,
}

impl EpisodeEnd {
    /// The episode's metrics with cleanrl's names: `charts/episodic_return`,
    /// `charts/episodic_length`, then each info key as `episode/{key}`.
    pub fn metrics(&self) -> Vec<(String, f64)> {
        let mut v = vec![
            (names::EPISODIC_RETURN.to_string(), self.episode_return),
            (names::EPISODIC_LENGTH.to_string(), self.length as f64),
        ];
        v.extend(self.info.iter().map(|(k, x)| (format!("episode/{k}"), *x)));
        v
    }
}

/// What happened in the iteration just taken (one step of each copy of the environment).
#[derive(Debug, Clone, Copy)]
pub struct StepInfo<'a> {
    /// Environment steps taken so far, over all copies (including this iteration's).
    pub num_timesteps: u64,
    /// Environment steps this iteration took (the number of copies).
    pub new_timesteps: u64,
    /// Gradient steps taken so far.
    pub num_updates: u64,
    /// Episodes finished so far.
    pub num_episodes: u64,
    /// The episodes this iteration finished, in copy order.
    pub episodes: &'a [EpisodeEnd],
    /// Update metrics, every `log_interval_updates` updates.
    pub update_metrics: Option<&'a [(&'static str, f64)]>,
}

impl StepInfo<'_> {
    /// True when this iteration reached or passed a multiple of `every` steps (never for 0): with
    /// one copy, when `num_timesteps` is a multiple of `every`.
    pub fn crossed(&self, every: u64) -> bool {
        every > 0
            && (self.num_timesteps - self.new_timesteps.min(self.num_timesteps)) / every
                < self.num_timesteps / every
    }
}

/// A training callback (Stable-Baselines3's `BaseCallback`).
pub trait Callback {
    /// Called once before the first step of a `learn` call.
    fn on_training_start(&mut self, _run: &TrainerView<'_>) -> Result<()> {
        Ok(())
    }

    /// Called after every iteration (each copy's step, and the updates). Return
    /// [`Control::Stop`] to end training.
    fn on_step(&mut self, step: &StepInfo<'_>, run: &TrainerView<'_>) -> Result<Control>;

    /// Called once when a `learn` call ends.
    fn on_training_end(&mut self, _run: &TrainerView<'_>) -> Result<()> {
        Ok(())
    }
}

/// Evaluates the deterministic policy every `every_steps` steps on its own environment and
/// keeps the results; optionally stops training once the mean return reaches a threshold
/// (Stable-Baselines3's `EvalCallback` with `StopTrainingOnRewardThreshold`).
#[derive(Debug)]
pub struct EvalCallback<E: Environment> {
    /// The evaluation environment.
    pub env: E,
    /// Steps between evaluations.
    pub every_steps: u64,
    /// Episodes per evaluation.
    pub n_episodes: usize,
    /// Episode `i` of every evaluation is reset with `seed + i`.
    pub seed: u64,
    /// Step limit per episode.
    pub max_episode_steps: usize,
    /// Stop training when the mean return is at least this.
    pub stop_threshold: Option<f64>,
    /// `(step, result)` of every evaluation so far.
    pub results: Vec<(u64, EvalResult)>,
}

impl<E: Environment> EvalCallback<E> {
    /// Evaluates over `n_episodes` every `every_steps` steps.
    pub fn new(env: E, every_steps: u64, n_episodes: usize, seed: u64) -> Self {
        Self {
            env,
            every_steps,
            n_episodes,
            seed,
            max_episode_steps: usize::MAX,
            stop_threshold: None,
            results: Vec::new(),
        }
    }

    /// Stops training once the mean evaluation return reaches `threshold`.
    pub fn with_stop_threshold(mut self, threshold: f64) -> Self {
        self.stop_threshold = Some(threshold);
        self
    }
}

impl<E: Environment> Callback for EvalCallback<E> {
    fn on_step(&mut self, step: &StepInfo<'_>, run: &TrainerView<'_>) -> Result<Control> {
        if !step.crossed(self.every_steps) {
            return Ok(Control::Continue);
        }
        let r = evaluate(
            run.policy(),
            &mut self.env,
            self.n_episodes,
            self.seed,
            true,
            self.max_episode_steps,
        )?;
        let stop = self.stop_threshold.is_some_and(|t| r.mean_return >= t);
        tracing::info!(
            step = step.num_timesteps,
            mean = r.mean_return,
            std = r.std_return,
            "evaluation"
        );
        self.results.push((step.num_timesteps, r));
        Ok(if stop {
            Control::Stop
        } else {
            Control::Continue
        })
    }
}

/// Saves a checkpoint every `every_steps` steps into `dir/step_{N}` (and always keeps the
/// latest in `dir/latest`), with the replay buffer unless `with_buffer` is false.
#[derive(Debug, Clone)]
pub struct CheckpointCallback {
    /// The parent directory.
    pub dir: PathBuf,
    /// Steps between checkpoints.
    pub every_steps: u64,
    /// Save the replay buffer too (needed for a bit-identical resume).
    pub with_buffer: bool,
    /// Keep one directory per checkpoint (`step_{N}`) besides `latest`.
    pub keep_all: bool,
}

impl CheckpointCallback {
    /// Checkpoints with the buffer every `every_steps` steps into `dir/latest`.
    pub fn new(dir: impl Into<PathBuf>, every_steps: u64) -> Self {
        Self {
            dir: dir.into(),
            every_steps,
            with_buffer: true,
            keep_all: false,
        }
    }
}

impl Callback for CheckpointCallback {
    fn on_step(&mut self, step: &StepInfo<'_>, run: &TrainerView<'_>) -> Result<Control> {
        if step.crossed(self.every_steps) {
            run.save_checkpoint(&self.dir.join("latest"), self.with_buffer)?;
            if self.keep_all {
                run.save_checkpoint(
                    &self.dir.join(format!("step_{:09}", step.num_timesteps)),
                    self.with_buffer,
                )?;
            }
        }
        Ok(Control::Continue)
    }
}

/// Stops training once the mean return of the last `window` training episodes reaches
/// `threshold`.
#[derive(Debug, Clone)]
pub struct StopOnThreshold {
    /// The threshold on the mean episodic return.
    pub threshold: f64,
    /// Episodes averaged.
    pub window: usize,
    recent: std::collections::VecDeque<f64>,
}

impl StopOnThreshold {
    /// Stops when the mean of the last `window` episodic returns is at least `threshold`.
    pub fn new(threshold: f64, window: usize) -> Self {
        Self {
            threshold,
            window: window.max(1),
            recent: Default::default(),
        }
    }
}

impl Callback for StopOnThreshold {
    fn on_step(&mut self, step: &StepInfo<'_>, _run: &TrainerView<'_>) -> Result<Control> {
        for e in step.episodes {
            self.recent.push_back(e.episode_return);
            if self.recent.len() > self.window {
                self.recent.pop_front();
            }
            if self.recent.len() == self.window {
                let m = self.recent.iter().sum::<f64>() / self.window as f64;
                if m >= self.threshold {
                    return Ok(Control::Stop);
                }
            }
        }
        Ok(Control::Continue)
    }
}

/// Forwards episode and update metrics to metric sinks, with cleanrl's names
/// (`charts/episodic_return`, `losses/qf1_loss`, ...); episode info keys as `episode/{key}`.
pub struct MetricsCallback {
    /// The sinks.
    pub sinks: Vec<Box<dyn MetricSink>>,
}

impl std::fmt::Debug for MetricsCallback {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MetricsCallback")
            .field("sinks", &self.sinks.len())
            .finish()
    }
}

impl MetricsCallback {
    /// Writes to `sinks`.
    pub fn new(sinks: Vec<Box<dyn MetricSink>>) -> Self {
        Self { sinks }
    }
}

impl Callback for MetricsCallback {
    fn on_step(&mut self, step: &StepInfo<'_>, _run: &TrainerView<'_>) -> Result<Control> {
        for e in step.episodes {
            let m = e.metrics();
            let v: Vec<(&str, f64)> = m.iter().map(|(k, x)| (k.as_str(), *x)).collect();
            for s in &mut self.sinks {
                s.record(step.num_timesteps, &v)?;
            }
        }
        if let Some(m) = step.update_metrics {
            for s in &mut self.sinks {
                s.record(step.num_timesteps, m)?;
            }
        }
        Ok(Control::Continue)
    }

    fn on_training_end(&mut self, _run: &TrainerView<'_>) -> Result<()> {
        for s in &mut self.sinks {
            s.flush()?;
        }
        Ok(())
    }
}
