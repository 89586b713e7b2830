//! A tiny 1-D reaching task for smoke tests of learning algorithms.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::{BoxSpace, Environment, Step};

/// Errors of [`ToyReach`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ToyReachError {
    /// The action was not one finite number.
    #[error("ToyReach action must be one finite number, got {0:?}")]
    BadAction(Vec<f32>),
}

/// A point on a line: observation `[x]`, action `[v]` in `[-1, 1]`, `x ← clip(x + 0.1 v, -1, 1)`,
/// reward `-x²`; starts at `x ~ U(-1, 1)`. With `terminate_radius > 0`, reaching `|x| <
/// terminate_radius` terminates the episode (reward `+1` on that step); otherwise it is truncated
/// after `max_steps`. A random policy scores about -10 over 30 steps; a good one about -1.5.
#[derive(Debug, Clone)]
pub struct ToyReach {
    obs_space: BoxSpace,
    act_space: BoxSpace,
    rng: ChaCha8Rng,
    x: f32,
    t: usize,
    /// Episode length before truncation. Default 30.
    pub max_steps: usize,
    /// Termination radius (0 disables termination). Default 0.
    pub terminate_radius: f32,
}

impl Default for ToyReach {
    fn default() -> Self {
        Self {
            obs_space: BoxSpace::uniform(1, -1.0, 1.0).expect("static bounds"),
            act_space: BoxSpace::uniform(1, -1.0, 1.0).expect("static bounds"),
            rng: ChaCha8Rng::seed_from_u64(0),
            x: 0.0,
            t: 0,
            max_steps: 30,
            terminate_radius: 0.0,
        }
    }
}

impl ToyReach {
    /// A task of `max_steps` steps per episode, terminating within `terminate_radius` of 0
    /// (0 disables termination).
    pub fn new(max_steps: usize, terminate_radius: f32) -> Self {
        Self {
            max_steps,
            terminate_radius,
            ..Self::default()
        }
    }
}

impl Environment for ToyReach {
    type Error = ToyReachError;

    fn observation_space(&self) -> &BoxSpace {
        &self.obs_space
    }

    fn action_space(&self) -> &BoxSpace {
        &self.act_space
    }

    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f32>, ToyReachError> {
        if let Some(s) = seed {
            self.rng = ChaCha8Rng::seed_from_u64(s);
        }
        self.x = self.rng.random_range(-1.0..1.0);
        self.t = 0;
        Ok(vec![self.x])
    }

    fn step(&mut self, action: &[f32]) -> Result<Step, ToyReachError> {
        if action.len() != 1 || !action[0].is_finite() {
            return Err(ToyReachError::BadAction(action.to_vec()));
        }
        self.x = (self.x + 0.1 * action[0].clamp(-1.0, 1.0)).clamp(-1.0, 1.0);
        self.t += 1;
        let mut reward = -(self.x as f64) * (self.x as f64);
        let terminated = self.terminate_radius > 0.0 && self.x.abs() < self.terminate_radius;
        if terminated {
            reward += 1.0;
        }
        Ok(Step {
            obs: vec![self.x],
            reward,
            terminated,
            truncated: !terminated && self.t >= self.max_steps,
        })
    }

    fn name(&self) -> &str {
        "ToyReach"
    }
}
