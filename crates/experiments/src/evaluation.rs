//! Deterministic evaluation on the arm environment: outcome rates, returns, path lengths, and
//! the traces the plots draw (end-effector path, reference, obstacles, actions).

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use veer_env::{ArmEnv, Outcome};
use veer_rl::Policy;

use crate::Result;

/// Bins of the per-joint action histograms over `[-1, 1]`.
pub const ACTION_BINS: usize = 20;

/// One evaluation episode, step by step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeTrace {
    /// The seed the episode was reset with.
    pub seed: u64,
    /// How it ended.
    pub outcome: Outcome,
    /// Undiscounted return.
    #[serde(with = "crate::json_f64")]
    pub episode_return: f64,
    /// End-effector position at reset and after every step, world frame, m.
    pub ee_m: Vec<[f64; 3]>,
    /// The guidance reference's end-effector path (empty without guidance), m.
    pub reference_m: Vec<[f64; 3]>,
    /// Each obstacle's centre at reset and after every step, m (`[obstacle][step]`).
    pub obstacles_m: Vec<Vec<[f64; 3]>>,
    /// Final target, m.
    pub target_m: [f64; 3],
}

/// Summary of an evaluation: the `veer eval` JSON.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalStats {
    /// Environment steps of training when evaluated.
    pub step: u64,
    /// Episodes.
    pub episodes: usize,
    /// Share of episodes that reached the target.
    #[serde(with = "crate::json_f64")]
    pub success_rate: f64,
    /// Share that collided.
    #[serde(with = "crate::json_f64")]
    pub collision_rate: f64,
    /// Share that ran out of time.
    #[serde(with = "crate::json_f64")]
    pub timeout_rate: f64,
    /// Mean undiscounted return.
    #[serde(with = "crate::json_f64")]
    pub mean_return: f64,
    /// Standard deviation of the returns.
    #[serde(with = "crate::json_f64")]
    pub std_return: f64,
    /// Mean end-effector path length, m.
    #[serde(with = "crate::json_f64")]
    pub mean_path_length_m: f64,
    /// Mean episode length, steps.
    #[serde(with = "crate::json_f64")]
    pub mean_length: f64,
    /// Mean over episodes of the smallest arm-to-obstacle distance, m.
    #[serde(with = "crate::json_f64")]
    pub mean_min_distance_m: f64,
    /// 95% interval of the success rate (Wilson's score interval).
    #[serde(default)]
    pub success_ci95: [f64; 2],
    /// 95% interval of the collision rate.
    #[serde(default)]
    pub collision_ci95: [f64; 2],
    /// 95% interval of the time-out rate.
    #[serde(default)]
    pub timeout_ci95: [f64; 2],
    /// Mean time to the target over the successes, s (NaN without one).
    #[serde(with = "crate::json_f64", default = "nan")]
    pub mean_time_to_target_s: f64,
    /// Episodes whose drawn scene did not meet every condition (may be unsolvable).
    #[serde(default)]
    pub scenes_flagged: usize,
    /// Re-plans over all episodes (periodic or on a blocked reference).
    #[serde(default)]
    pub replans: usize,
    /// Re-plans that found no plan (each kept the reference it had).
    #[serde(default)]
    pub replan_failures: usize,
}

fn nan() -> f64 {
    f64::NAN
}

/// Wilson's 95% score interval of `k` successes in `n` trials.
pub fn wilson95(k: usize, n: usize) -> [f64; 2] {
    if n == 0 {
        return [0.0, 1.0];
    }
    let (z, n, p) = (1.959_964, n as f64, k as f64 / n as f64);
    let d = 1.0 + z * z / n;
    let c = (p + z * z / (2.0 * n)) / d;
    let h = z * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt() / d;
    [(c - h).max(0.0), (c + h).min(1.0)]
}

/// What an evaluation keeps of one episode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeResult {
    /// How it ended.
    pub outcome: Outcome,
    /// Its return.
    pub episode_return: f64,
    /// Its end effector's path length, m.
    pub path_length_m: f64,
    /// Its steps.
    pub steps: usize,
    /// Its smallest arm-to-obstacle distance, m.
    pub min_distance_m: f64,
    /// Its time, s.
    pub time_s: f64,
    /// Whether its drawn scene met every condition.
    pub scene_ok: bool,
    /// Its re-plans.
    pub replans: usize,
    /// Those that found no plan (the reference was kept).
    pub replan_failures: usize,
}

impl EpisodeResult {
    /// The episode `env` has just ended.
    pub fn of(env: &ArmEnv, episode_return: f64) -> Self {
        let s = env.summary();
        EpisodeResult {
            outcome: env.outcome(),
            episode_return,
            path_length_m: s.ee_path_length_m,
            steps: s.steps,
            min_distance_m: s.min_distance_m,
            time_s: env.time_s(),
            scene_ok: s.scene_ok,
            replans: s.replans,
            replan_failures: s.replan_failures,
        }
    }
}

impl EvalStats {
    /// The statistics of `episodes` at training step `step`.
    pub fn of(episodes: &[EpisodeResult], step: u64) -> Self {
        let count = |o: Outcome| episodes.iter().filter(|e| e.outcome == o).count();
        let (n, success, collision) = (
            episodes.len(),
            count(Outcome::Success),
            count(Outcome::Collision),
        );
        let timeout = n - success - collision;
        let nf = n.max(1) as f64;
        let returns: Vec<f64> = episodes.iter().map(|e| e.episode_return).collect();
        let (mean_return, std_return) = veer_rl::mean_std(&returns);
        let mean = |f: fn(&EpisodeResult) -> f64| episodes.iter().map(f).sum::<f64>() / nf;
        let arrived: Vec<f64> = episodes
            .iter()
            .filter(|e| e.outcome == Outcome::Success)
            .map(|e| e.time_s)
            .collect();
        EvalStats {
            step,
            episodes: n,
            success_rate: success as f64 / nf,
            collision_rate: collision as f64 / nf,
            timeout_rate: timeout as f64 / nf,
            mean_return,
            std_return,
            mean_path_length_m: mean(|e| e.path_length_m),
            mean_length: mean(|e| e.steps as f64),
            mean_min_distance_m: mean(|e| e.min_distance_m),
            success_ci95: wilson95(success, n),
            collision_ci95: wilson95(collision, n),
            timeout_ci95: wilson95(timeout, n),
            mean_time_to_target_s: if arrived.is_empty() {
                f64::NAN
            } else {
                arrived.iter().sum::<f64>() / arrived.len() as f64
            },
            scenes_flagged: episodes.iter().filter(|e| !e.scene_ok).count(),
            replans: episodes.iter().map(|e| e.replans).sum(),
            replan_failures: episodes.iter().map(|e| e.replan_failures).sum(),
        }
    }
}

/// A full evaluation: the summary, per-joint action histograms and the first episodes' traces.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    /// Rates and means.
    pub stats: EvalStats,
    /// `action_histogram[joint][bin]`: counts of the policy's actions over [`ACTION_BINS`] equal
    /// bins of `[-1, 1]`.
    pub action_histogram: Vec<Vec<u64>>,
    /// Traces of the first episodes.
    pub traces: Vec<EpisodeTrace>,
}

/// The deterministic episode loop of evaluations and replays: resets `env` with `seed`, then
/// steps `policy`'s deterministic action (its generator seeded with `seed`) until the episode
/// ends, calling `on_step(env, None)` after the reset and `on_step(env, Some(action))` after
/// each step. Returns the episode's return.
pub fn run_episode(
    policy: &dyn Policy,
    env: &mut ArmEnv,
    seed: u64,
    mut on_step: impl FnMut(&ArmEnv, Option<&[f32]>) -> Result<()>,
) -> Result<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut obs = env.reset_episode(Some(seed))?.to_vec();
    on_step(env, None)?;
    let mut episode_return = 0.0;
    loop {
        let a = policy.act(&obs, true, &mut rng)?;
        let (reward, terminated, truncated) = env.step_in_place(&a)?;
        episode_return += reward;
        on_step(env, Some(&a))?;
        if terminated || truncated {
            return Ok(episode_return);
        }
        obs.copy_from_slice(env.observation());
    }
}

/// Runs one deterministic episode reset with `seed` ([`run_episode`]); counts actions into
/// `histogram`.
pub fn rollout(
    policy: &dyn Policy,
    env: &mut ArmEnv,
    seed: u64,
    histogram: &mut [Vec<u64>],
) -> Result<EpisodeTrace> {
    let mut trace = EpisodeTrace {
        seed,
        outcome: Outcome::Running,
        episode_return: 0.0,
        ee_m: Vec::new(),
        reference_m: Vec::new(),
        obstacles_m: Vec::new(),
        target_m: [0.0; 3],
    };
    trace.episode_return = run_episode(policy, env, seed, |env, a| {
        let Some(a) = a else {
            let (ee, t) = (env.ee_m(), env.target_m());
            trace.ee_m.push([ee.x, ee.y, ee.z]);
            trace.target_m = [t.x, t.y, t.z];
            trace.reference_m = env
                .reference()
                .map(|r| r.ee_path_m().iter().map(|v| [v.x, v.y, v.z]).collect())
                .unwrap_or_default();
            trace.obstacles_m = env
                .obstacle_positions_at(env.time_s())
                .into_iter()
                .map(|c| vec![[c.x, c.y, c.z]])
                .collect();
            return Ok(());
        };
        for (h, &v) in histogram.iter_mut().zip(a) {
            let bin = (((v.clamp(-1.0, 1.0) + 1.0) / 2.0) * ACTION_BINS as f32) as usize;
            h[bin.min(ACTION_BINS - 1)] += 1;
        }
        trace.ee_m.push(env.info().ee_m);
        for (o, c) in trace
            .obstacles_m
            .iter_mut()
            .zip(env.obstacle_positions_at(env.time_s()))
        {
            o.push([c.x, c.y, c.z]);
        }
        Ok(())
    })?;
    trace.outcome = env.outcome();
    Ok(trace)
}

/// Evaluates `policy` over `episodes` episodes (episode `i` reset with `seed + i`), keeping the
/// traces of the first `keep_traces`.
pub fn evaluate(
    policy: &dyn Policy,
    env: &mut ArmEnv,
    episodes: usize,
    seed: u64,
    keep_traces: usize,
    step: u64,
) -> Result<Evaluation> {
    let dof = veer_rl::Environment::action_space(env).dim();
    let mut histogram = vec![vec![0u64; ACTION_BINS]; dof];
    let mut traces = Vec::new();
    let mut results = Vec::with_capacity(episodes);
    for i in 0..episodes {
        let t = rollout(policy, env, seed + i as u64, &mut histogram)?;
        results.push(EpisodeResult::of(env, t.episode_return));
        if i < keep_traces {
            traces.push(t);
        }
    }
    Ok(Evaluation {
        stats: EvalStats::of(&results, step),
        action_histogram: histogram,
        traces,
    })
}
