//! Policy evaluation (Stable-Baselines3's `evaluate_policy`).

use crate::{Environment, Error, InfoMap, Result};

/// Anything that maps an observation to an action in the environment's units.
pub trait Policy {
    /// The action for `obs`: the mean action when `deterministic`, else a sample drawn from
    /// `rng`. Returned in the action space's units (`[low, high]`).
    fn act(
        &self,
        obs: &[f32],
        deterministic: bool,
        rng: &mut rand_chacha::ChaCha8Rng,
    ) -> Result<Vec<f32>>;
}

/// Per-episode returns and their summary.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EvalResult {
    /// Mean episodic return.
    pub mean_return: f64,
    /// Standard deviation of the episodic returns (population, as NumPy's `std`).
    pub std_return: f64,
    /// Each episode's return.
    pub returns: Vec<f64>,
    /// Each episode's length in steps.
    pub lengths: Vec<usize>,
    /// Each episode's [`Environment::episode_info`].
    pub infos: Vec<InfoMap>,
}

impl EvalResult {
    /// Mean of an info key over the episodes (e.g. the success rate for `"success"`); `None` if
    /// no episode reported it.
    pub fn info_mean(&self, key: &str) -> Option<f64> {
        let v: Vec<f64> = self
            .infos
            .iter()
            .filter_map(|i| i.get(key).copied())
            .collect();
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    }
}

/// Mean and population standard deviation.
pub fn mean_std(x: &[f64]) -> (f64, f64) {
    if x.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = x.len() as f64;
    let m = x.iter().sum::<f64>() / n;
    let v = x.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / n;
    (m, v.sqrt())
}

/// Runs `n_episodes` episodes of `policy` on `env`, episode `i` reset with seed `seed + i`, and
/// returns the returns' mean and standard deviation. `deterministic` selects the mean action;
/// a stochastic policy draws from a generator seeded with `seed`. Episodes longer than
/// `max_steps` are cut off there.
pub fn evaluate<E: Environment, P: Policy + ?Sized>(
    policy: &P,
    env: &mut E,
    n_episodes: usize,
    seed: u64,
    deterministic: bool,
    max_steps: usize,
) -> Result<EvalResult> {
    use rand::SeedableRng;
    if n_episodes == 0 {
        return Err(Error::InvalidConfig {
            field: "n_eval_episodes",
            reason: "must be at least 1".into(),
        });
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut returns = Vec::with_capacity(n_episodes);
    let mut lengths = Vec::with_capacity(n_episodes);
    let mut infos = Vec::with_capacity(n_episodes);
    for i in 0..n_episodes {
        let mut obs = env
            .reset(Some(seed.wrapping_add(i as u64)))
            .map_err(Error::environment)?;
        let mut ret = 0.0;
        let mut len = 0;
        while len < max_steps {
            let a = policy.act(&obs, deterministic, &mut rng)?;
            let s = env.step(&a).map_err(Error::environment)?;
            ret += s.reward;
            len += 1;
            obs = s.obs;
            if s.terminated || s.truncated {
                break;
            }
        }
        returns.push(ret);
        lengths.push(len);
        infos.push(env.episode_info());
    }
    let (mean_return, std_return) = mean_std(&returns);
    Ok(EvalResult {
        mean_return,
        std_return,
        returns,
        lengths,
        infos,
    })
}
