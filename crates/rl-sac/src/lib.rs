//! Soft Actor-Critic (Haarnoja et al. 2018) on candle, for any [`veer_rl::Environment`].
//!
//! A tanh-squashed Gaussian actor with the log-probability correction, twin critics with Polyak
//! target critics, a fixed or automatically tuned entropy coefficient (target entropy `-|A|`),
//! and Adam. The update follows Stable-Baselines3's `SAC.train()` step by step; [`SacConfig`]'s
//! defaults are Stable-Baselines3's, and [`SacConfig::paper`] holds the paper's settings. On the
//! CPU the update's gradients are written by hand on host slices ([`veer_rl::dense`]); on other
//! devices, and as the reference they are tested against, candle's autograd computes them
//! ([`SacNets::update_with_noise_autograd`]).
//!
//! ```no_run
//! use veer_rl::{Pendulum, Environment};
//! use veer_sac::{Sac, SacConfig};
//! let mut env = Pendulum::new();
//! let mut sac = Sac::new(SacConfig { seed: 1, ..SacConfig::default() }, env.observation_space(), env.action_space(), &veer_rl::candle::Device::Cpu)?;
//! sac.learn(&mut env, 20_000, &mut [])?;
//! let a = sac.act(&env.reset(Some(0))?, true)?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! # Features
//! `cuda`, `metal`: forwarded to candle. The device is chosen at run time.

mod agent;
mod config;

pub use agent::{Sac, SacNets, tanh_gaussian_log_prob};
pub use config::{EntCoef, SacConfig};
pub use veer_rl::{Error, Result};

// The README's example, compiled (and run where it is not `no_run`) as a doctest.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;
