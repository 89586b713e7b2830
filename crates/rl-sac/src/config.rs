//! SAC hyper-parameters.

use serde::{Deserialize, Serialize};
use veer_rl::DemoConfig;

/// The entropy coefficient (temperature) alpha.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "snake_case")]
pub enum EntCoef {
    /// A fixed alpha.
    Fixed(f64),
    /// Tuned automatically towards the target entropy, starting from `initial`
    /// (Stable-Baselines3's `"auto"` starts at 1.0).
    Auto {
        /// Initial alpha.
        initial: f64,
    },
}

/// SAC's configuration. Defaults are Stable-Baselines3's `SAC` defaults.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SacConfig {
    /// Adam learning rate for actor, critics and alpha. Default 3e-4.
    pub learning_rate: f64,
    /// Replay buffer capacity in transitions (allocated as it fills). Default 1,000,000.
    pub buffer_size: usize,
    /// Steps of uniform random actions before learning starts. Default 100.
    pub learning_starts: u64,
    /// Minibatch size. Default 256.
    pub batch_size: usize,
    /// Polyak coefficient of the target critics. Default 0.005.
    pub tau: f64,
    /// Discount factor. Default 0.99.
    pub gamma: f64,
    /// Every minibatch's rewards are multiplied by this before an update (the buffers and
    /// the reported returns keep the environment's), so that the critics' targets sit near
    /// unit scale. Default 1 (unchanged).
    pub reward_scale: f64,
    /// Iterations (one step of every copy) between training rounds. Default 1.
    pub train_freq: u64,
    /// Gradient steps per training round. Default 1.
    pub gradient_steps: u64,
    /// Copies of the environment stepped per iteration (`Sac::learn_vec`); the update-to-data
    /// ratio is `gradient_steps / (train_freq * n_envs)`. Default 1.
    pub n_envs: usize,
    /// The entropy coefficient. Default automatic, starting at 1.0.
    pub ent_coef: EntCoef,
    /// Target entropy for automatic tuning; `None` means `-|A|` (the action dimension, negated).
    /// Default `None`.
    pub target_entropy: Option<f64>,
    /// Gradient steps between target updates. Default 1.
    pub target_update_interval: u64,
    /// Hidden layer widths of actor and critics. Default `[256, 256]`.
    pub net_arch: Vec<usize>,
    /// Lower clamp of the actor's log standard deviation. Default -20.
    pub log_std_min: f64,
    /// Upper clamp of the actor's log standard deviation. Default 2.
    pub log_std_max: f64,
    /// Master seed. Default 0.
    pub seed: u64,
    /// Update metrics are reported every this many gradient steps. Default 100.
    pub log_interval_updates: u64,
    /// How demonstrations, if the run has any, enter minibatches and the actor's loss.
    /// Default: drawn with the replay buffer as one, no behaviour cloning.
    pub demo: DemoConfig,
}

impl Default for SacConfig {
    fn default() -> Self {
        Self {
            learning_rate: 3e-4,
            buffer_size: 1_000_000,
            learning_starts: 100,
            batch_size: 256,
            tau: 0.005,
            gamma: 0.99,
            reward_scale: 1.0,
            train_freq: 1,
            gradient_steps: 1,
            n_envs: 1,
            ent_coef: EntCoef::Auto { initial: 1.0 },
            target_entropy: None,
            target_update_interval: 1,
            net_arch: vec![256, 256],
            log_std_min: -20.0,
            log_std_max: 2.0,
            seed: 0,
            log_interval_updates: 100,
            demo: DemoConfig::default(),
        }
    }
}

impl SacConfig {
    /// The paper's settings: learning rate 5e-5, batch 512, buffer 1e7, fixed alpha 0.1,
    /// 256x256 networks, gamma 0.99; learning starts after 1000 steps (the PyTorch baseline's
    /// choice; the paper does not say); the rest as Stable-Baselines3.
    pub fn paper() -> Self {
        Self {
            learning_rate: 5e-5,
            batch_size: 512,
            buffer_size: 10_000_000,
            ent_coef: EntCoef::Fixed(0.1),
            net_arch: vec![256, 256],
            learning_starts: 1000,
            ..Self::default()
        }
    }

    /// Checks every field (`InvalidConfig` names the first bad one).
    pub fn validate(&self) -> veer_rl::Result<()> {
        let bad = |field: &'static str, reason: String| {
            Err(veer_rl::Error::InvalidConfig { field, reason })
        };
        if !(0.0..=1.0).contains(&self.gamma) {
            return bad("gamma", format!("{} is outside [0, 1]", self.gamma));
        }
        if !(0.0..=1.0).contains(&self.tau) {
            return bad("tau", format!("{} is outside [0, 1]", self.tau));
        }
        if !(self.learning_rate > 0.0 && self.learning_rate.is_finite()) {
            return bad(
                "learning_rate",
                format!("{} must be positive", self.learning_rate),
            );
        }
        if self.batch_size == 0
            || self.train_freq == 0
            || self.target_update_interval == 0
            || self.n_envs == 0
        {
            return bad(
                "batch_size/train_freq/target_update_interval/n_envs",
                "must be at least 1".into(),
            );
        }
        if self.net_arch.is_empty() || self.net_arch.contains(&0) {
            return bad(
                "net_arch",
                format!("{:?} needs at least one positive width", self.net_arch),
            );
        }
        if !(self.log_std_min.is_finite()
            && self.log_std_max.is_finite()
            && self.log_std_min < self.log_std_max)
        {
            return bad(
                "log_std_min/log_std_max",
                format!(
                    "[{}, {}] must be finite with min < max",
                    self.log_std_min, self.log_std_max
                ),
            );
        }
        if let Some(t) = self.target_entropy
            && !t.is_finite()
        {
            return bad("target_entropy", format!("{t} must be finite"));
        }
        self.demo.validate()?;
        match self.ent_coef {
            EntCoef::Fixed(a) if !(a >= 0.0 && a.is_finite()) => {
                bad("ent_coef", format!("{a} must be non-negative"))
            }
            EntCoef::Auto { initial } if !(initial > 0.0 && initial.is_finite()) => {
                bad("ent_coef", format!("initial {initial} must be positive"))
            }
            _ => Ok(()),
        }
    }
}
