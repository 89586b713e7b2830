//! DDPG (Lillicrap et al. 2016) on candle, for any [`veer_rl::Environment`]: a deterministic
//! tanh actor, a critic, Polyak targets for both, and Gaussian exploration noise. The update
//! follows Stable-Baselines3's `DDPG` (its TD3 with one critic, policy delay 1 and no target
//! smoothing); [`DdpgConfig`]'s defaults are Stable-Baselines3's, with normal action noise of
//! standard deviation 0.1 (Stable-Baselines3 has none unless given; RL Zoo uses 0.1).
//!
//! # Features
//! `cuda`, `metal`: forwarded to candle. The device is chosen at run time.

mod agent;

pub use agent::{Ddpg, DdpgConfig, DdpgNets};
pub use veer_rl::{Error, Result};

// The README's example, compiled (and run where it is not `no_run`) as a doctest.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;
