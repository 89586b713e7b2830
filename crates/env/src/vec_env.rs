//! Many environments stepped in parallel (rayon), auto-resetting.

use rayon::prelude::*;
use veer_rl::Environment;

/// `n` copies of an environment stepped together. A finished copy is reset at once (seeded
/// `base_seed + episode_index`, wrapping around at `u64::MAX`), and the final observation of its
/// episode is kept.
pub struct VecEnv<E> {
    envs: Vec<E>,
    obs: Vec<Vec<f32>>,
    final_obs: Vec<Option<Vec<f32>>>,
    rewards: Vec<f64>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    episodes: u64,
    base_seed: u64,
    pool: rayon::ThreadPool,
}

/// One copy's result of a vectorised step.
struct One<Err> {
    obs: Vec<f32>,
    final_obs: Option<Vec<f32>>,
    reward: f64,
    terminated: bool,
    truncated: bool,
    error: Option<Err>,
}

impl<E> VecEnv<E>
where
    E: Environment + Send,
    E::Error: Send,
{
    /// Wraps `envs`, stepping them on `threads` threads (0: rayon's default), and resets them
    /// with seeds `base_seed, base_seed + 1, ...`.
    pub fn new(
        mut envs: Vec<E>,
        threads: usize,
        base_seed: u64,
    ) -> Result<Self, VecEnvError<E::Error>> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| VecEnvError::Pool(e.to_string()))?;
        let mut obs = Vec::with_capacity(envs.len());
        for (i, e) in envs.iter_mut().enumerate() {
            obs.push(
                e.reset(Some(base_seed.wrapping_add(i as u64)))
                    .map_err(|source| VecEnvError::Env { index: i, source })?,
            );
        }
        let n = envs.len();
        Ok(VecEnv {
            envs,
            obs,
            final_obs: vec![None; n],
            rewards: vec![0.0; n],
            terminated: vec![false; n],
            truncated: vec![false; n],
            episodes: n as u64,
            base_seed,
            pool,
        })
    }

    /// Number of copies.
    pub fn len(&self) -> usize {
        self.envs.len()
    }

    /// Whether there are no copies.
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    /// The copies.
    pub fn envs(&self) -> &[E] {
        &self.envs
    }

    /// Steps every copy with its action (`actions[i]`); finished copies reset themselves.
    pub fn step(&mut self, actions: &[Vec<f32>]) -> Result<(), VecEnvError<E::Error>> {
        if actions.len() != self.envs.len() {
            return Err(VecEnvError::ActionCount {
                expected: self.envs.len(),
                got: actions.len(),
            });
        }
        let results: Vec<One<E::Error>> = self.pool.install(|| {
            self.envs
                .par_iter_mut()
                .zip(actions.par_iter())
                .map(|(env, a)| match env.step(a) {
                    Ok(s) => One {
                        obs: s.obs,
                        final_obs: None,
                        reward: s.reward,
                        terminated: s.terminated,
                        truncated: s.truncated,
                        error: None,
                    },
                    Err(e) => One {
                        obs: Vec::new(),
                        final_obs: None,
                        reward: 0.0,
                        terminated: false,
                        truncated: false,
                        error: Some(e),
                    },
                })
                .collect()
        });
        for (i, mut r) in results.into_iter().enumerate() {
            if let Some(source) = r.error {
                return Err(VecEnvError::Env { index: i, source });
            }
            if r.terminated || r.truncated {
                let next = self.envs[i]
                    .reset(Some(self.base_seed.wrapping_add(self.episodes)))
                    .map_err(|source| VecEnvError::Env { index: i, source })?;
                self.episodes += 1;
                r.final_obs = Some(std::mem::replace(&mut r.obs, next));
            }
            self.obs[i] = r.obs;
            self.final_obs[i] = r.final_obs;
            self.rewards[i] = r.reward;
            self.terminated[i] = r.terminated;
            self.truncated[i] = r.truncated;
        }
        Ok(())
    }

    /// Current observations (after auto-reset for finished copies).
    pub fn observations(&self) -> &[Vec<f32>] {
        &self.obs
    }

    /// For copies whose episode ended on the last step, that episode's final observation.
    pub fn final_observations(&self) -> &[Option<Vec<f32>>] {
        &self.final_obs
    }

    /// Rewards of the last step.
    pub fn rewards(&self) -> &[f64] {
        &self.rewards
    }

    /// `terminated` flags of the last step.
    pub fn terminated(&self) -> &[bool] {
        &self.terminated
    }

    /// `truncated` flags of the last step.
    pub fn truncated(&self) -> &[bool] {
        &self.truncated
    }
}

/// What can go wrong in a [`VecEnv`].
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum VecEnvError<E: std::error::Error + 'static> {
    /// The thread pool could not be built.
    #[error("cannot build the thread pool: {0}")]
    Pool(String),
    /// The number of actions differs from the number of copies.
    #[error("{got} actions for {expected} environments")]
    ActionCount {
        /// Copies.
        expected: usize,
        /// Actions given.
        got: usize,
    },
    /// Copy `index` failed.
    #[error("environment {index}: {source}")]
    Env {
        /// Which copy.
        index: usize,
        /// Its error.
        source: E,
    },
}
