//! The controllers a roboticist would pick instead of learning, evaluated on exactly the
//! episodes a learned policy is (episode `i` reset with `seed + i`): each is a scripted policy
//! on a guidance setting of the scene, and its compute per control step is measured beside its
//! success.

use std::path::Path;
use std::time::Instant;

use serde::{Deserialize, Serialize};
use veer_env::{
    ArmEnv, ArmEnvConfig, GuidanceMode, Outcome, Prediction, SafetyConfig, SafetyKind,
    ScriptedPolicy,
};
use veer_rl::checkpoint::{read_json, write_json};

use crate::evaluation::{EpisodeResult, EvalStats};
use crate::{Error, Result};

/// The file a comparison folder keeps its baselines' rows in.
pub const BASELINES_JSON: &str = "baselines.json";

/// The baselines, by name, with what each is.
pub const BASELINES: [(&str, &str); 7] = [
    (
        "straight",
        "joint-space straight line to an IK goal at full speed (no planner)",
    ),
    (
        "plan_once",
        "RRT-Connect once at reset against the spheres where they are, then tracked",
    ),
    (
        "replan",
        "RRT-Connect from the current state against the spheres where they are, every re-plan period, tracked",
    ),
    (
        "spacetime_cv",
        "space-time RRT on constant-velocity predictions, re-planned every period, tracked",
    ),
    (
        "replan_pf",
        "replan behind a repulsive potential field on the joint velocities",
    ),
    (
        "replan_cbf",
        "replan behind a control-barrier QP on the joint velocities (Clarabel)",
    ),
    (
        "spacetime_cbf",
        "spacetime_cv behind the control-barrier QP of replan_cbf",
    ),
];

/// Upper references no robot could run, by name, with what each is: evaluated as the baselines
/// are (`veer baselines --only NAME`), to show how much of a family planning could solve at
/// all, never among a comparison's rows.
pub const REFERENCES: [(&str, &str); 1] = [(
    "oracle_spacetime",
    "space-time RRT on the spheres' true future (privileged: every turn to come), re-planned every period from the current state, tracked",
)];

/// What baseline or reference `name` is, if it is one.
pub fn description(name: &str) -> Option<&'static str> {
    BASELINES
        .iter()
        .chain(&REFERENCES)
        .find(|(n, _)| *n == name)
        .map(|(_, d)| *d)
}

/// One baseline's evaluation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BaselineRow {
    /// Its name ([`BASELINES`]).
    pub name: String,
    /// What it is.
    pub description: String,
    /// The re-plan period used, s (0: plans once, or no planner).
    pub replan_period_s: f64,
    /// Success, collision, time-out rates with their 95% intervals, and the means.
    pub stats: EvalStats,
    /// Mean compute per control step (the policy, the environment's step and its re-plans), µs.
    pub mean_step_us: f64,
    /// 99th percentile of it, µs.
    pub p99_step_us: f64,
    /// Steps that took longer than one control period.
    pub steps_over_period: usize,
    /// The control period, µs.
    pub period_us: f64,
    /// Each episode's outcome in seed order: `s` success, `c` collision, `t` time-out (for
    /// comparing two controllers episode by episode).
    #[serde(default)]
    pub outcomes: String,
}

/// The scene and policy of baseline `name` on `scene` (whose re-plan period it keeps; a scene
/// without one re-plans every 0.25 s); a shield takes the scene's `safety` settings but its kind,
/// and the env then applies none of its own.
pub fn baseline_setup(name: &str, scene: &ArmEnvConfig) -> Result<(ArmEnvConfig, ScriptedPolicy)> {
    let mut c = scene.clone();
    let period = if c.guidance.replan_period_s > 0.0 {
        c.guidance.replan_period_s
    } else {
        0.25
    };
    let safety = |kind| SafetyConfig {
        kind,
        ..scene.safety
    };
    let policy = match name {
        "straight" => {
            c.guidance.mode = GuidanceMode::None;
            ScriptedPolicy::Straight
        }
        "plan_once" => {
            c.guidance.mode = GuidanceMode::Rrt;
            c.guidance.replan_period_s = 0.0;
            ScriptedPolicy::Reference
        }
        "replan" | "replan_pf" | "replan_cbf" => {
            c.guidance.mode = GuidanceMode::Rrt;
            c.guidance.replan_period_s = period;
            match name {
                "replan_pf" => ScriptedPolicy::SafeReference(safety(SafetyKind::PotentialField)),
                "replan_cbf" => ScriptedPolicy::SafeReference(safety(SafetyKind::Cbf)),
                _ => ScriptedPolicy::Reference,
            }
        }
        "spacetime_cv" | "spacetime_cbf" => {
            c.guidance.mode = GuidanceMode::SpaceTime;
            c.guidance.replan_period_s = period;
            if name == "spacetime_cbf" {
                ScriptedPolicy::SafeReference(safety(SafetyKind::Cbf))
            } else {
                ScriptedPolicy::Reference
            }
        }
        "oracle_spacetime" => {
            c.guidance.mode = GuidanceMode::SpaceTime;
            c.guidance.prediction = Prediction::Oracle;
            c.guidance.replan_period_s = period;
            ScriptedPolicy::Reference
        }
        _ => {
            let names: Vec<&str> = BASELINES
                .iter()
                .chain(&REFERENCES)
                .map(|(n, _)| *n)
                .collect();
            return Err(Error::Config(format!(
                "unknown baseline {name:?}: use one of {}",
                names.join(", ")
            )));
        }
    };
    // a shield filters the tracker's command itself: the env does not filter it again
    if matches!(policy, ScriptedPolicy::SafeReference(_)) {
        c.safety.kind = SafetyKind::None;
    }
    Ok((c, policy))
}

/// Evaluates baseline `name` on `episodes` episodes of `scene` from `seed`.
pub fn evaluate_baseline(
    name: &str,
    scene: &ArmEnvConfig,
    episodes: usize,
    seed: u64,
) -> Result<BaselineRow> {
    let (config, policy) = baseline_setup(name, scene)?;
    let replan_period_s = config.guidance.replan_period_s;
    let mut env = ArmEnv::new(config)?;
    let dof = env.robot().dof();
    let mut action = vec![0.0f32; dof];
    // The scripted policies draw no random numbers but take a generator.
    let mut rng = veer_rl::rng_stream(seed, 0);
    let mut results = Vec::with_capacity(episodes);
    let mut step_us = Vec::new();
    for i in 0..episodes {
        let s = seed.checked_add(i as u64).ok_or_else(|| {
            Error::Config("the evaluation seed plus the episodes exceeds u64::MAX".into())
        })?;
        env.reset_episode(Some(s))?;
        let mut ret = 0.0;
        loop {
            let t = Instant::now();
            policy.act(&mut env, &mut rng, &mut action)?;
            let (r, terminated, truncated) = env.step_in_place(&action)?;
            step_us.push(t.elapsed().as_secs_f64() * 1e6);
            ret += r;
            if terminated || truncated {
                break;
            }
        }
        results.push(EpisodeResult::of(&env, ret));
    }
    let period_us = 1e6 * env.config().dt_s;
    step_us.sort_by(f64::total_cmp);
    let p99 = step_us
        .get(((step_us.len().max(1) - 1) as f64 * 0.99).round() as usize)
        .copied()
        .unwrap_or(0.0);
    Ok(BaselineRow {
        name: name.to_string(),
        description: description(name).unwrap_or_default().to_string(),
        replan_period_s,
        stats: EvalStats::of(&results, 0),
        mean_step_us: step_us.iter().sum::<f64>() / step_us.len().max(1) as f64,
        p99_step_us: p99,
        steps_over_period: step_us.iter().filter(|&&t| t > period_us).count(),
        period_us,
        outcomes: results.iter().map(|e| outcome_letter(e.outcome)).collect(),
    })
}

/// The letter of `outcome` in [`BaselineRow::outcomes`].
fn outcome_letter(outcome: Outcome) -> char {
    match outcome {
        Outcome::Success => 's',
        Outcome::Collision => 'c',
        Outcome::Timeout | Outcome::Running => 't',
    }
}

/// Evaluates every baseline on `scene` and writes them to `dir/baselines.json`.
pub fn write_baselines(
    dir: &Path,
    scene: &ArmEnvConfig,
    episodes: usize,
    seed: u64,
) -> Result<Vec<BaselineRow>> {
    let rows = BASELINES
        .iter()
        .map(|(name, _)| evaluate_baseline(name, scene, episodes, seed))
        .collect::<Result<Vec<_>>>()?;
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    write_json(&dir.join(BASELINES_JSON), &rows)?;
    Ok(rows)
}

/// The baselines a folder holds (`baselines.json`), if any.
pub fn read_baselines(dir: &Path) -> Result<Option<Vec<BaselineRow>>> {
    let p = dir.join(BASELINES_JSON);
    if !p.is_file() {
        return Ok(None);
    }
    Ok(Some(read_json(&p)?))
}

#[cfg(test)]
mod tests {
    use super::*;
    use veer_env::Prediction;

    /// On the first three held-out episodes of the dynamic preset, the space-time plan on
    /// constant-velocity predictions runs into a sphere that turned in two; behind the control
    /// barrier the same planner hits none and reaches the target in all three.
    #[test]
    fn the_shield_keeps_the_space_time_plan_clear() {
        let scene = ArmEnvConfig::dynamic();
        let (config, policy) = baseline_setup("spacetime_cbf", &scene).unwrap();
        assert_eq!(config.guidance.mode, GuidanceMode::SpaceTime);
        assert!(matches!(
            policy,
            ScriptedPolicy::SafeReference(SafetyConfig {
                kind: SafetyKind::Cbf,
                ..
            })
        ));
        // a scene's own safety settings reach the shield, and the env filters nothing again
        let mut relaxed = scene.clone();
        relaxed.safety.kind = SafetyKind::Cbf;
        relaxed.safety.fallback = veer_env::CbfFallback::Relaxed;
        let (config, policy) = baseline_setup("spacetime_cbf", &relaxed).unwrap();
        assert_eq!(config.safety.kind, SafetyKind::None);
        assert!(matches!(
            policy,
            ScriptedPolicy::SafeReference(SafetyConfig {
                kind: SafetyKind::Cbf,
                fallback: veer_env::CbfFallback::Relaxed,
                ..
            })
        ));
        let plan = evaluate_baseline("spacetime_cv", &scene, 3, 2_000_000).unwrap();
        assert!(plan.stats.collision_rate > 0.6, "{:?}", plan.stats);
        let shielded = evaluate_baseline("spacetime_cbf", &scene, 3, 2_000_000).unwrap();
        assert_eq!(shielded.stats.collision_rate, 0.0);
        assert_eq!(shielded.stats.success_rate, 1.0);
        // the outcomes episode by episode agree with the rates
        assert_eq!(shielded.outcomes, "sss");
        let collided = plan.outcomes.chars().filter(|&c| c == 'c').count();
        assert_eq!(plan.outcomes.len(), 3);
        assert_eq!(collided as f64 / 3.0, plan.stats.collision_rate);
        // re-planned every 0.25 s: floor(4 t) times in an episode of t seconds
        let s = &shielded.stats;
        assert!(
            s.replans as f64 >= 12.0 * s.mean_time_to_target_s - 3.0,
            "{s:?}"
        );
        assert!(s.replan_failures <= s.replans);
    }

    #[test]
    fn the_oracle_is_a_reference_not_a_baseline() {
        let scene = ArmEnvConfig::dynamic();
        let (config, _) = baseline_setup("oracle_spacetime", &scene).unwrap();
        assert_eq!(config.guidance.prediction, Prediction::Oracle);
        assert_eq!(config.guidance.mode, GuidanceMode::SpaceTime);
        assert_eq!(config.guidance.replan_period_s, 0.25);
        // the comparison's rows are the baselines only
        assert!(BASELINES.iter().all(|(n, _)| *n != "oracle_spacetime"));
        let row = evaluate_baseline("oracle_spacetime", &scene, 1, 2_000_000).unwrap();
        assert_eq!(
            (row.name.as_str(), row.stats.episodes),
            ("oracle_spacetime", 1)
        );
        assert!(row.description.contains("true future"));
        let err = baseline_setup("oracle", &scene).unwrap_err().to_string();
        assert!(
            err.contains("oracle_spacetime") && err.contains("replan_cbf"),
            "{err}"
        );
    }
}
