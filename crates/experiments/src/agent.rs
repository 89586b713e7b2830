//! SAC or DDPG behind one type.

use std::path::Path;

use rand_chacha::ChaCha8Rng;
use veer_ddpg::Ddpg;
use veer_env::{ArmEnv, ScriptedPolicy};
use veer_rl::candle::Device;
use veer_rl::{Callback, Environment, Policy, TrainState};
use veer_sac::Sac;

use crate::Result;
use crate::config::{Algo, RunConfig, Teacher};

/// The first step a slowed demonstration can start lagging at.
const LAG_FIRST_STEP: usize = 70;
/// Slowed demonstrations start lagging within this many steps of [`LAG_FIRST_STEP`].
const LAG_SPREAD_STEPS: usize = 40;
/// Steps a slowed demonstration lags.
const LAG_STEPS: usize = 30;
/// The share of the tracker's command a slowed demonstration applies while it lags.
const LAG_SCALE: f32 = 1.0 / 3.0;

/// The RRT reference tracker's action at `env`'s state: the default teacher of demonstrations
/// and of DAgger. It draws no random numbers; `rng` is only the policy's signature.
fn tracker(env: &mut ArmEnv, rng: &mut ChaCha8Rng, action: &mut [f32]) -> veer_rl::Result<()> {
    ScriptedPolicy::Reference
        .act(env, rng, action)
        .map_err(veer_rl::Error::environment)
}

/// The oracle as the teacher of one copy's states: every re-plan period of the scene (0.25 s
/// when it has none) it plans on the spheres' true future from the state it labels
/// ([`ArmEnv::oracle_plan`]); between plans, or when a plan fails, it tracks the last one it
/// found, as the `oracle_spacetime` reference does; with none yet, the environment's tracker.
#[derive(Default)]
struct OracleTeacher {
    plan: Option<veer_env::Reference>,
    planned_k: usize,
    last_k: Option<usize>,
}

impl OracleTeacher {
    fn act(&mut self, env: &ArmEnv, action: &mut [f32]) {
        let k = env.step_index();
        if self.last_k.is_none_or(|last| k <= last) {
            // a new episode
            self.plan = None;
        }
        self.last_k = Some(k);
        let c = env.config();
        let period = if c.guidance.replan_period_s > 0.0 {
            c.guidance.replan_period_s
        } else {
            0.25
        };
        let period_steps = ((period / c.dt_s).round() as usize).max(1);
        if self.plan.is_none() || k >= self.planned_k + period_steps {
            if let Some(r) = env.oracle_plan() {
                self.plan = Some(r);
            }
            self.planned_k = k;
        }
        let mut v = vec![0.0; action.len()];
        match &self.plan {
            Some(r) => env.velocity_towards(r, &mut v),
            None => env.tracking_velocity(&mut v),
        }
        env.action_for_velocity(&v, action);
    }
}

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
    /// the start of training; `teacher` labels the learner's states when the configuration
    /// asks for DAgger.
    pub fn learn(
        &mut self,
        envs: &mut [ArmEnv],
        total_steps: u64,
        callbacks: &mut [&mut dyn Callback],
        teacher: Teacher,
    ) -> Result<u64> {
        let mut rng = veer_rl::rng_stream(0, 0);
        let mut oracle = OracleTeacher::default();
        let mut teacher = |env: &mut ArmEnv, _obs: &[f32], action: &mut [f32]| match teacher {
            Teacher::Oracle => {
                oracle.act(env, action);
                Ok(())
            }
            Teacher::Tracker => tracker(env, &mut rng, action),
        };
        Ok(match self {
            Agent::Sac(a) => a.learn_vec_taught(envs, total_steps, callbacks, &mut teacher)?,
            Agent::Ddpg(a) => a.learn_vec_taught(envs, total_steps, callbacks, &mut teacher)?,
        })
    }

    /// Runs `episodes` episodes of `teacher` on `env`, then `lag_episodes` in which its
    /// command is slowed (see [`RunConfig::demo_lag_episodes`]), and keeps them as the agent's
    /// demonstrations (see [`veer_rl::OffPolicyTrainer::collect_demonstrations`]).
    pub fn collect_demonstrations(
        &mut self,
        env: &mut ArmEnv,
        episodes: usize,
        lag_episodes: usize,
        teacher: Teacher,
    ) -> Result<veer_rl::DemoSummary> {
        let trainer = match self {
            Agent::Sac(a) => &mut a.trainer,
            Agent::Ddpg(a) => &mut a.trainer,
        };
        let mut rng = veer_rl::rng_stream(0, 0);
        let mut oracle = OracleTeacher::default();
        let mut episode: Option<usize> = None;
        let mut teacher = |env: &mut ArmEnv, _obs: &[f32], action: &mut [f32]| {
            if env.step_index() == 0 {
                episode = Some(episode.map_or(0, |e| e + 1));
            }
            match teacher {
                Teacher::Oracle => oracle.act(env, action),
                Teacher::Tracker => tracker(env, &mut rng, action)?,
            }
            if let Some(k) = episode.and_then(|e| e.checked_sub(episodes)) {
                let from = LAG_FIRST_STEP + (13 * k) % LAG_SPREAD_STEPS;
                if (from..from + LAG_STEPS).contains(&env.step_index()) {
                    action.iter_mut().for_each(|a| *a *= LAG_SCALE);
                }
            }
            Ok(())
        };
        Ok(trainer.collect_demonstrations(env, episodes + lag_episodes, &mut teacher)?)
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

#[cfg(test)]
mod tests {
    use super::*;

    fn demos(episodes: usize, lag: usize) -> (veer_rl::DemoSummary, usize) {
        let mut config = RunConfig::default();
        crate::config::apply_variant(&mut config, "demo_bc_fixedref").unwrap();
        let config = config.resolved().unwrap();
        let mut env = ArmEnv::new(config.env.clone()).unwrap();
        let mut agent = Agent::new(&config, &env).unwrap();
        let summary = agent
            .collect_demonstrations(&mut env, episodes, lag, Teacher::Tracker)
            .unwrap();
        let Agent::Sac(sac) = &agent else {
            unreachable!()
        };
        (summary, sac.trainer.demos.as_ref().map_or(0, |d| d.len()))
    }

    /// Slowed demonstrations come after the others and are longer (the arm falls behind the
    /// timed reference), and they end before the time limit.
    #[test]
    fn slowed_demonstrations_lag_and_end_before_the_limit() {
        let (plain, n_plain) = demos(2, 0);
        let (with_lag, n_lag) = demos(2, 2);
        assert_eq!(plain.episodes, 2);
        assert_eq!(with_lag.episodes, 4);
        assert_eq!(with_lag.terminated, 4, "{with_lag:?}");
        // The slowed episodes are each longer than the plain ones on average.
        assert!(
            (n_lag - n_plain) > n_plain,
            "slowed {} steps against plain {n_plain}",
            n_lag - n_plain
        );
    }
}
