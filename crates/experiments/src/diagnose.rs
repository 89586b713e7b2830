//! Why a policy does or does not arrive: what scripted policies earn under the configured
//! reward (arriving against hovering), and a trained run's critic against the returns its
//! policy obtains, with how it behaves near the target.

use std::path::Path;

use serde::{Deserialize, Serialize};
use veer_env::{ArmEnv, ArmEnvConfig, Outcome, ScriptedPolicy};
use veer_rl::Environment;

use crate::Result;
use crate::config::Algo;
use crate::train::load_run;

/// The distance from the target within which a step counts as near it, m.
pub const NEAR_TARGET_M: f64 = 0.2;
/// An action component at or beyond this magnitude (of 1) counts as saturated.
pub const SATURATED: f32 = 0.95;

/// How one policy did over seeded episodes, with its discounted return from the start state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PolicyValue {
    /// The policy (`reference`, `hover_150mm`, `straight`, `zero`, or `learned`).
    pub policy: String,
    /// Episodes.
    pub episodes: usize,
    /// Share that reached the target.
    pub success_rate: f64,
    /// Share that collided.
    pub collision_rate: f64,
    /// Mean undiscounted return.
    pub mean_return: f64,
    /// Mean `sum_t gamma^t r_t` from the start state: what a critic should estimate there.
    pub mean_discounted_return: f64,
    /// Mean episode length, steps.
    pub mean_steps: f64,
    /// Mean over episodes of the closest the end effector came to the target, m.
    pub mean_closest_target_m: f64,
    /// Mean number of steps with the end effector within [`NEAR_TARGET_M`] of the target.
    pub mean_steps_near_target: f64,
    /// Share of action components at or beyond [`SATURATED`] in magnitude.
    pub action_saturation: f64,
}

#[derive(Default)]
struct Totals {
    success: usize,
    collision: usize,
    ret: f64,
    disc: f64,
    steps: f64,
    closest: f64,
    near: f64,
    saturated: usize,
    components: usize,
}

impl Totals {
    fn value(&self, policy: String, episodes: usize) -> PolicyValue {
        let n = episodes.max(1) as f64;
        PolicyValue {
            policy,
            episodes,
            success_rate: self.success as f64 / n,
            collision_rate: self.collision as f64 / n,
            mean_return: self.ret / n,
            mean_discounted_return: self.disc / n,
            mean_steps: self.steps / n,
            mean_closest_target_m: self.closest / n,
            mean_steps_near_target: self.near / n,
            action_saturation: self.saturated as f64 / self.components.max(1) as f64,
        }
    }
}

/// Writes the action (environment units) for the environment's state and observation.
type Actor<'a> = dyn FnMut(&mut ArmEnv, &[f32], &mut [f32]) -> Result<()> + 'a;

/// Runs one episode from `seed`, choosing each action with `act`, and adds it to `t`.
fn episode(
    env: &mut ArmEnv,
    seed: u64,
    gamma: f64,
    t: &mut Totals,
    act: &mut Actor<'_>,
) -> Result<()> {
    let mut obs = env.reset(Some(seed))?;
    let mut action = vec![0.0f32; env.action_space().dim()];
    let (mut discount, mut closest) = (1.0, f64::INFINITY);
    loop {
        act(env, &obs, &mut action)?;
        t.saturated += action.iter().filter(|a| a.abs() >= SATURATED).count();
        t.components += action.len();
        let step = env.step(&action)?;
        t.ret += step.reward;
        t.disc += discount * step.reward;
        discount *= gamma;
        let d = env.info().target_distance_m;
        closest = closest.min(d);
        t.near += f64::from(u8::from(d <= NEAR_TARGET_M));
        if step.done() {
            break;
        }
        obs = step.obs;
    }
    t.steps += env.summary().steps as f64;
    t.closest += closest;
    match env.outcome() {
        Outcome::Success => t.success += 1,
        Outcome::Collision => t.collision += 1,
        _ => {}
    }
    Ok(())
}

/// The scripted policies of the diagnosis: the RRT follower, hovering at 0.10, 0.15 and 0.20 m
/// from the target, moving straight, and standing still.
pub const SCRIPTED: [(&str, ScriptedPolicy); 6] = [
    ("reference", ScriptedPolicy::Reference),
    ("hover_100mm", ScriptedPolicy::Hover { standoff_mm: 100 }),
    ("hover_150mm", ScriptedPolicy::Hover { standoff_mm: 150 }),
    ("hover_200mm", ScriptedPolicy::Hover { standoff_mm: 200 }),
    ("straight", ScriptedPolicy::Straight),
    ("zero", ScriptedPolicy::Zero),
];

/// What each of [`SCRIPTED`] earns on `env_config` over `episodes` episodes from `seed`, with
/// returns discounted by `gamma`.
pub fn scripted_values(
    env_config: &ArmEnvConfig,
    episodes: usize,
    seed: u64,
    gamma: f64,
) -> Result<Vec<PolicyValue>> {
    let mut env = ArmEnv::new(env_config.clone())?;
    let mut rng = veer_rl::rng_stream(seed, 0);
    let mut out = Vec::new();
    for (name, policy) in SCRIPTED {
        let mut t = Totals::default();
        for i in 0..episodes {
            episode(
                &mut env,
                seed + i as u64,
                gamma,
                &mut t,
                &mut |env, _, a| Ok(policy.act(env, &mut rng, a)?),
            )?;
        }
        out.push(t.value(name.to_string(), episodes));
    }
    Ok(out)
}

/// A trained run's critic at the start state against what its policy obtains.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunDiagnosis {
    /// The scenario.
    pub scenario: String,
    /// The training step of the model diagnosed.
    pub step: u64,
    /// The deterministic policy over the evaluation episodes.
    pub learned: PolicyValue,
    /// Mean over episodes of the critic's `Q(s_0, a(s_0))` (`min(Q1, Q2)` for SAC), `a` the
    /// deterministic action: the return the critic expects from the start state.
    pub mean_q_start: f64,
    /// SAC: mean over the episodes' states of the actor's log standard deviation (per dimension,
    /// before the tanh).
    pub mean_log_std: Option<f64>,
    /// SAC: mean differential entropy of the actor's Gaussian (before the tanh) over the states,
    /// nats.
    pub mean_gaussian_entropy: Option<f64>,
    /// The scripted policies on the run's scene and reward, the same episodes.
    pub scripted: Vec<PolicyValue>,
}

/// Diagnoses a run folder's model (final, or latest checkpoint) over `episodes` episodes from
/// `seed` (default: the run's evaluation seed).
pub fn diagnose_run(run_dir: &Path, episodes: usize, seed: Option<u64>) -> Result<RunDiagnosis> {
    let (config, agent) = load_run(run_dir)?;
    let seed = seed.unwrap_or(config.eval_seed);
    let gamma = match config.algo {
        Algo::Sac => config.sac.gamma,
        Algo::Ddpg => config.ddpg.gamma,
    };
    let mut env = ArmEnv::new(config.env.clone())?;
    let space = env.action_space().clone();
    let (mut q_start, mut log_std, mut entropy, mut states) = (0.0, 0.0, 0.0, 0usize);
    let mut t = Totals::default();
    let mut rng = veer_rl::rng_stream(seed, 0);
    let mut scaled = vec![0.0f32; space.dim()];
    for i in 0..episodes {
        let mut first = true;
        episode(
            &mut env,
            seed + i as u64,
            gamma,
            &mut t,
            &mut |env, obs, a| {
                let act = veer_rl::Policy::act(&agent, obs, true, &mut rng)?;
                a.copy_from_slice(&act);
                if first {
                    space.scale_into(a, &mut scaled);
                    q_start += agent.q_value(obs, &scaled)?;
                    first = false;
                }
                if let Some(ls) = agent.log_std(obs)? {
                    let half_ln_2pi_e =
                        0.5 * (2.0 * std::f64::consts::PI * std::f64::consts::E).ln();
                    log_std += ls.iter().map(|&v| v as f64).sum::<f64>() / ls.len() as f64;
                    entropy += ls.iter().map(|&v| v as f64 + half_ln_2pi_e).sum::<f64>();
                    states += 1;
                }
                let _ = env;
                Ok(())
            },
        )?;
    }
    let n = episodes.max(1) as f64;
    let per_state = |v: f64| (states > 0).then(|| v / states as f64);
    Ok(RunDiagnosis {
        scenario: config.scenario(),
        step: agent.state().num_timesteps,
        learned: t.value("learned".into(), episodes),
        mean_q_start: q_start / n,
        mean_log_std: per_state(log_std),
        mean_gaussian_entropy: per_state(entropy),
        scripted: scripted_values(&config.env, episodes, seed, gamma)?,
    })
}
