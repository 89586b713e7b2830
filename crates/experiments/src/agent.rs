//! SAC or DDPG behind one type.

use std::path::Path;

use rand_chacha::ChaCha8Rng;
use veer_ddpg::Ddpg;
use veer_env::{ArmEnv, ScriptedPolicy};
use veer_rl::candle::Device;
use veer_rl::{Callback, Environment, Policy, TrainState};
use veer_sac::Sac;

use crate::Result;
use crate::config::{Algo, RunConfig};

/// A trainable agent: SAC or DDPG.
#[derive(Debug)]
pub enum Agent {
    /// Soft Actor-Critic.
    Sac(Box<Sac>),
    /// DDPG.
    Ddpg(Box<Ddpg>),
}

impl Agent {
    /// A fresh agent for `config` on `env`'s spaces (CPU).
    pub fn new(config: &RunConfig, env: &ArmEnv) -> Result<Self> {
        let (obs, act) = (env.observation_space(), env.action_space());
        Ok(match config.algo {
            Algo::Sac => Agent::Sac(Box::new(Sac::new(
                config.sac.clone(),
                obs,
                act,
                &Device::Cpu,
            )?)),
            Algo::Ddpg => Agent::Ddpg(Box::new(Ddpg::new(
                config.ddpg.clone(),
                obs,
                act,
                &Device::Cpu,
            )?)),
        })
    }

    /// Loads an agent saved by [`Agent::save`] or a training checkpoint.
    pub fn load(algo: Algo, dir: &Path) -> Result<Self> {
        Ok(match algo {
            Algo::Sac => Agent::Sac(Box::new(Sac::load(dir, &Device::Cpu)?)),
            Algo::Ddpg => Agent::Ddpg(Box::new(Ddpg::load(dir, &Device::Cpu)?)),
        })
    }

    /// Trains on `envs` (the configuration's `n_envs` copies) until `total_steps` steps since
    /// the start of training.
    pub fn learn(
        &mut self,
        envs: &mut [ArmEnv],
        total_steps: u64,
        callbacks: &mut [&mut dyn Callback],
    ) -> Result<u64> {
        Ok(match self {
            Agent::Sac(a) => a.learn_vec(envs, total_steps, callbacks)?,
            Agent::Ddpg(a) => a.learn_vec(envs, total_steps, callbacks)?,
        })
    }

    /// Runs `episodes` episodes of the RRT reference tracker on `env` and keeps them as the
    /// agent's demonstrations (see [`veer_rl::OffPolicyTrainer::collect_demonstrations`]).
    pub fn collect_demonstrations(
        &mut self,
        env: &mut ArmEnv,
        episodes: usize,
    ) -> Result<veer_rl::DemoSummary> {
        let trainer = match self {
            Agent::Sac(a) => &mut a.trainer,
            Agent::Ddpg(a) => &mut a.trainer,
        };
        // The tracker draws no random numbers; the generator is only the policy's signature.
        let mut rng = veer_rl::rng_stream(0, 0);
        let mut teacher = |env: &mut ArmEnv, _obs: &[f32], action: &mut [f32]| {
            ScriptedPolicy::Reference
                .act(env, &mut rng, action)
                .map_err(veer_rl::Error::environment)
        };
        Ok(trainer.collect_demonstrations(env, episodes, &mut teacher)?)
    }

    /// The critic's value of `action_scaled` (in `[-1, 1]`) at `obs` (`min(Q1, Q2)` for SAC).
    pub fn q_value(&self, obs: &[f32], action_scaled: &[f32]) -> Result<f64> {
        Ok(match self {
            Agent::Sac(a) => a.nets.q_value(obs, action_scaled)?,
            Agent::Ddpg(a) => a.nets.q_value(obs, action_scaled)?,
        })
    }

    /// SAC's actor log standard deviations at `obs`; `None` for DDPG.
    pub fn log_std(&self, obs: &[f32]) -> Result<Option<Vec<f32>>> {
        Ok(match self {
            Agent::Sac(a) => Some(a.nets.log_std(obs)?),
            Agent::Ddpg(_) => None,
        })
    }

    /// Saves the model and training state (no replay buffer) into `dir`.
    pub fn save(&self, dir: &Path) -> Result<()> {
        match self {
            Agent::Sac(a) => a.save(dir)?,
            Agent::Ddpg(a) => a.save(dir)?,
        }
        Ok(())
    }

    /// The training loop's counters and streams.
    pub fn state(&self) -> &TrainState {
        match self {
            Agent::Sac(a) => &a.trainer.state,
            Agent::Ddpg(a) => &a.trainer.state,
        }
    }

    /// The agent as a policy.
    pub fn policy(&self) -> &dyn Policy {
        match self {
            Agent::Sac(a) => a.as_ref(),
            Agent::Ddpg(a) => a.as_ref(),
        }
    }
}

impl Policy for Agent {
    fn act(
        &self,
        obs: &[f32],
        deterministic: bool,
        rng: &mut ChaCha8Rng,
    ) -> veer_rl::Result<Vec<f32>> {
        self.policy().act(obs, deterministic, rng)
    }
}
