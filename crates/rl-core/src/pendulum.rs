//! The classic inverted-pendulum swing-up, with Gymnasium's `Pendulum-v1` dynamics.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::{BoxSpace, Environment, Step};

/// Errors of [`Pendulum`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PendulumError {
    /// The action did not have exactly one entry.
    #[error("pendulum action must have length 1, got {got}")]
    ActionLength {
        /// The length received.
        got: usize,
    },
    /// The torque was NaN or infinite.
    #[error("pendulum torque is not finite: {torque}")]
    NonFiniteAction {
        /// The torque received.
        torque: f32,
    },
    /// `step` was called before `reset` or after the episode ended.
    #[error("step called without reset (before the first reset or after the episode ended)")]
    NeedsReset,
}

/// Gymnasium's `Pendulum-v1`: a pole of length 1 m and mass 1 kg, gravity 10 m/s², time step
/// 0.05 s, torque limited to ±2 N·m, angular speed limited to ±8 rad/s.
///
/// Observation `[cos θ, sin θ, θ̇]` (θ = 0 upright), action `[torque_nm]` in `[-2, 2]`, reward
/// `-(θ² + 0.1 θ̇² + 0.001 u²)` with θ normalised to `[-π, π)`, start θ ~ U(-π, π),
/// θ̇ ~ U(-1, 1). Never terminates; truncated after 200 steps. Computed in f64 as Gymnasium does
/// (NumPy), observations returned as f32. A random policy scores about -1200; a good swing-up
/// policy -150 on average.
#[derive(Debug, Clone)]
pub struct Pendulum {
    obs_space: BoxSpace,
    act_space: BoxSpace,
    rng: ChaCha8Rng,
    theta_rad: f64,
    theta_dot_radps: f64,
    steps: usize,
    needs_reset: bool,
    /// Steps before truncation (200 in `Pendulum-v1`).
    pub max_episode_steps: usize,
}

impl Default for Pendulum {
    fn default() -> Self {
        Self::new()
    }
}

impl Pendulum {
    /// Maximum angular speed, rad/s.
    pub const MAX_SPEED_RADPS: f64 = 8.0;
    /// Maximum torque, N·m.
    pub const MAX_TORQUE_NM: f64 = 2.0;
    /// Integration step, s.
    pub const DT_S: f64 = 0.05;
    /// Gravity, m/s².
    pub const G_MPS2: f64 = 10.0;

    /// A pendulum with the 200-step time limit, seeded with 0 until the first `reset(Some(_))`.
    pub fn new() -> Self {
        let high = [1.0f32, 1.0, Self::MAX_SPEED_RADPS as f32];
        Self {
            obs_space: BoxSpace::new(high.iter().map(|h| -h).collect(), high.to_vec())
                .expect("static bounds are valid"),
            act_space: BoxSpace::new(
                vec![-Self::MAX_TORQUE_NM as f32],
                vec![Self::MAX_TORQUE_NM as f32],
            )
            .expect("static bounds are valid"),
            rng: ChaCha8Rng::seed_from_u64(0),
            theta_rad: 0.0,
            theta_dot_radps: 0.0,
            steps: 0,
            needs_reset: true,
            max_episode_steps: 200,
        }
    }

    /// The current state `(θ rad, θ̇ rad/s)`.
    pub fn state(&self) -> (f64, f64) {
        (self.theta_rad, self.theta_dot_radps)
    }

    /// Sets the state `(θ rad, θ̇ rad/s)` and the step counter (for tests against a reference).
    pub fn set_state(&mut self, theta_rad: f64, theta_dot_radps: f64, steps: usize) {
        self.theta_rad = theta_rad;
        self.theta_dot_radps = theta_dot_radps;
        self.steps = steps;
        self.needs_reset = false;
    }

    fn obs(&self) -> Vec<f32> {
        vec![
            self.theta_rad.cos() as f32,
            self.theta_rad.sin() as f32,
            self.theta_dot_radps as f32,
        ]
    }
}

/// `((x + π) mod 2π) - π`, as Gymnasium's `angle_normalize`.
fn angle_normalize(x: f64) -> f64 {
    (x + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI
}

impl Environment for Pendulum {
    type Error = PendulumError;

    fn observation_space(&self) -> &BoxSpace {
        &self.obs_space
    }

    fn action_space(&self) -> &BoxSpace {
        &self.act_space
    }

    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f32>, PendulumError> {
        if let Some(s) = seed {
            self.rng = ChaCha8Rng::seed_from_u64(s);
        }
        let pi = std::f64::consts::PI;
        self.theta_rad = self.rng.random_range(-pi..pi);
        self.theta_dot_radps = self.rng.random_range(-1.0..1.0);
        self.steps = 0;
        self.needs_reset = false;
        Ok(self.obs())
    }

    fn step(&mut self, action: &[f32]) -> Result<Step, PendulumError> {
        if action.len() != 1 {
            return Err(PendulumError::ActionLength { got: action.len() });
        }
        if !action[0].is_finite() {
            return Err(PendulumError::NonFiniteAction { torque: action[0] });
        }
        if self.needs_reset {
            return Err(PendulumError::NeedsReset);
        }
        let (g, m, l, dt) = (Self::G_MPS2, 1.0, 1.0, Self::DT_S);
        let u = (action[0] as f64).clamp(-Self::MAX_TORQUE_NM, Self::MAX_TORQUE_NM);
        let th = self.theta_rad;
        let thdot = self.theta_dot_radps;
        let costs = angle_normalize(th).powi(2) + 0.1 * thdot * thdot + 0.001 * u * u;
        let new_thdot = (thdot + (3.0 * g / (2.0 * l) * th.sin() + 3.0 / (m * l * l) * u) * dt)
            .clamp(-Self::MAX_SPEED_RADPS, Self::MAX_SPEED_RADPS);
        self.theta_rad = th + new_thdot * dt;
        self.theta_dot_radps = new_thdot;
        self.steps += 1;
        let truncated = self.steps >= self.max_episode_steps;
        self.needs_reset = truncated;
        Ok(Step {
            obs: self.obs(),
            reward: -costs,
            terminated: false,
            truncated,
        })
    }

    fn name(&self) -> &str {
        "Pendulum-v1"
    }
}
