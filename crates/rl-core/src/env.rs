//! The [`Environment`] trait (Gymnasium semantics) and an environment checker.

use std::collections::BTreeMap;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::{BoxSpace, Error, Result};

/// Named scalar values an environment reports about a finished episode
/// (e.g. `"success" -> 1.0`, `"collision" -> 0.0`). Passed on to callbacks and metric sinks.
pub type InfoMap = BTreeMap<String, f64>;

/// The result of one environment step.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// The observation after the step (length `observation_space().dim()`).
    pub obs: Vec<f32>,
    /// The reward for this step.
    pub reward: f64,
    /// The episode ended in a terminal state (success, failure): the value of `obs` is zero and the
    /// learner must not bootstrap from it.
    pub terminated: bool,
    /// The episode was cut off (time limit) in a non-terminal state: the learner bootstraps from `obs`.
    pub truncated: bool,
}

impl Step {
    /// True when the episode is over (terminated or truncated) and `reset` must be called.
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// A reinforcement-learning environment with Gymnasium semantics: box observation and action
/// spaces, `reset(seed)`, and `step(action)` reporting `terminated` and `truncated` apart.
///
/// The trait is object-safe for a given error type (`dyn Environment<Error = MyError>`); the
/// trainers in `veer-sac` / `veer-ddpg` are generic over `E: Environment`.
///
/// Contract (checked by [`check_env`]):
/// - `reset(Some(s))` reseeds every random stream of the environment, so the same seed gives the
///   same episode; `reset(None)` continues the current streams.
/// - Observations have length `observation_space().dim()` and are finite.
/// - `step` receives actions in the action space's units (the trainers rescale the policy's
///   `[-1, 1]` output onto `[low, high]`); an action of the wrong length or with NaN/inf is an
///   error, never a panic.
/// - After `terminated || truncated`, the next call must be `reset`.
pub trait Environment {
    /// The environment's error type.
    type Error: std::error::Error + Send + Sync + 'static;

    /// The observation space.
    fn observation_space(&self) -> &BoxSpace;

    /// The action space (must be bounded).
    fn action_space(&self) -> &BoxSpace;

    /// Starts a new episode and returns its first observation. `Some(seed)` reseeds the
    /// environment's random streams; `None` continues them.
    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f32>, Self::Error>;

    /// Applies `action` for one control period.
    fn step(&mut self, action: &[f32]) -> Result<Step, Self::Error>;

    /// Scalars describing the episode that has just ended (success, collision, ...). The trainers
    /// call this once per episode, after the step that ended it and before `reset`. Default: none.
    fn episode_info(&self) -> InfoMap {
        InfoMap::new()
    }

    /// A short name for run names and logs (cleanrl's `env_id`). Default: `"env"`.
    fn name(&self) -> &str {
        "env"
    }
}

/// What [`check_env`] verified.
#[derive(Debug, Clone, PartialEq)]
pub struct EnvCheckReport {
    /// Steps taken in total.
    pub steps: usize,
    /// Episodes completed.
    pub episodes: usize,
    /// Episodes that ended by termination.
    pub terminated: usize,
    /// Episodes that ended by truncation.
    pub truncated: usize,
}

fn fail(check: &'static str, detail: impl Into<String>) -> Error {
    Error::EnvCheck {
        check,
        detail: detail.into(),
    }
}

fn check_obs(space: &BoxSpace, obs: &[f32], when: &str) -> Result<()> {
    if obs.len() != space.dim() {
        return Err(fail(
            "observation length",
            format!(
                "{when}: observation has length {}, space has {}",
                obs.len(),
                space.dim()
            ),
        ));
    }
    if let Some(i) = obs.iter().position(|v| !v.is_finite()) {
        return Err(fail(
            "observation finite",
            format!("{when}: index {i} is {}", obs[i]),
        ));
    }
    if !space.contains(obs) {
        return Err(fail(
            "observation in space",
            format!("{when}: {obs:?} outside the space"),
        ));
    }
    Ok(())
}

/// Checks that `env` honours the [`Environment`] contract (like Stable-Baselines3's
/// `check_env`): valid spaces, observations of the right length that are finite and inside the
/// observation space, finite rewards, `reset(Some(seed))` reproducibility (same seed, same
/// observations and rewards under the same actions), errors (not panics) for actions of the
/// wrong length or with NaN, and episodes that end. Runs `episodes` episodes of at most
/// `max_steps` steps with uniform random actions drawn from a generator seeded by `seed`.
pub fn check_env<E: Environment>(
    env: &mut E,
    seed: u64,
    episodes: usize,
    max_steps: usize,
) -> Result<EnvCheckReport> {
    let obs_space = env.observation_space().clone();
    let act_space = env.action_space().clone();
    if !act_space.is_bounded() {
        return Err(fail(
            "action space bounded",
            "the action space has infinite bounds",
        ));
    }
    let mut report = EnvCheckReport {
        steps: 0,
        episodes: 0,
        terminated: 0,
        truncated: 0,
    };
    let mut trace: Vec<(Vec<f32>, f64)> = Vec::new();
    for pass in 0..2 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut k = 0usize;
        for ep in 0..episodes {
            let obs = env
                .reset(Some(seed.wrapping_add(ep as u64)))
                .map_err(Error::environment)?;
            check_obs(&obs_space, &obs, "reset")?;
            if pass == 0 {
                trace.push((obs.clone(), 0.0));
            } else if trace.get(k).map(|t| &t.0) != Some(&obs) {
                return Err(fail(
                    "reset seeding",
                    format!("episode {ep}: same seed, different first observation"),
                ));
            }
            k += 1;
            let mut ended = false;
            for _ in 0..max_steps {
                let a = act_space.sample(&mut rng);
                let s = env.step(&a).map_err(Error::environment)?;
                check_obs(&obs_space, &s.obs, "step")?;
                if !s.reward.is_finite() {
                    return Err(fail("reward finite", format!("reward {}", s.reward)));
                }
                if pass == 0 {
                    trace.push((s.obs.clone(), s.reward));
                    report.steps += 1;
                } else if trace.get(k) != Some(&(s.obs.clone(), s.reward)) {
                    return Err(fail(
                        "determinism",
                        format!("episode {ep}: same seed and actions, different step"),
                    ));
                }
                k += 1;
                if s.done() {
                    if pass == 0 {
                        report.episodes += 1;
                        if s.terminated {
                            report.terminated += 1;
                        } else {
                            report.truncated += 1;
                        }
                    }
                    let _ = env.episode_info();
                    ended = true;
                    break;
                }
            }
            if !ended {
                return Err(fail(
                    "episode ends",
                    format!("episode {ep} did not end within {max_steps} steps"),
                ));
            }
        }
    }
    // Bad actions are errors, not panics.
    env.reset(Some(seed)).map_err(Error::environment)?;
    let short = vec![0.0f32; act_space.dim().saturating_sub(1)];
    if env.step(&short).is_ok() {
        return Err(fail(
            "bad action",
            "an action of the wrong length was accepted",
        ));
    }
    env.reset(Some(seed)).map_err(Error::environment)?;
    let mut nan = act_space.sample(&mut ChaCha8Rng::seed_from_u64(seed));
    nan[0] = f32::NAN;
    if env.step(&nan).is_ok() {
        return Err(fail("bad action", "an action with NaN was accepted"));
    }
    Ok(report)
}
