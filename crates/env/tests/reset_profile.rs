//! A fixed reset workload for profilers (ignored by default): `VEER_PROFILE_RESETS` seeded
//! resets (default 20, seeds 1000, 1001, ...) in guidance mode `VEER_PROFILE_MODE` (`rrt`,
//! `spacetime`, `replan`, `residual` or `none`; default `rrt`), after one warm-up reset that
//! builds what is built once per process. For instance
//!
//! ```text
//! cargo test --release -p veer-env --test reset_profile --no-run
//! valgrind --tool=callgrind target/release/deps/reset_profile-<hash> --ignored --test-threads 1
//! ```

use veer_env::{ArmEnv, ArmEnvConfig, GuidanceMode};

#[test]
#[ignore = "a profiling workload, not a check"]
fn seeded_resets() {
    let mode = match std::env::var("VEER_PROFILE_MODE").as_deref() {
        Ok("none") => GuidanceMode::None,
        Ok("spacetime") => GuidanceMode::SpaceTime,
        Ok("replan") => GuidanceMode::Replan,
        Ok("residual") => GuidanceMode::Residual,
        _ => GuidanceMode::Rrt,
    };
    let resets: u64 = std::env::var("VEER_PROFILE_RESETS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    let mut env = ArmEnv::new(ArmEnvConfig::paper().with_guidance(mode)).unwrap();
    env.reset_episode(Some(0)).unwrap();
    let mut ok = 0;
    for seed in 0..resets {
        env.reset_episode(Some(1_000 + seed)).unwrap();
        ok += env.summary().plan_ok as usize;
    }
    eprintln!("{mode:?}: {resets} resets, {ok} planned");
}

#[test]
#[ignore = "timing"]
fn timing_percentiles() {
    for mode in [GuidanceMode::Rrt, GuidanceMode::SpaceTime] {
        let mut env = ArmEnv::new(ArmEnvConfig::paper().with_guidance(mode)).unwrap();
        env.reset_episode(Some(0)).unwrap();
        let mut t: Vec<f64> = (0..200u64)
            .map(|s| {
                (0..3)
                    .map(|_| {
                        let t0 = std::time::Instant::now();
                        env.reset_episode(Some(1_000 + s)).unwrap();
                        t0.elapsed().as_secs_f64() * 1e3
                    })
                    .fold(f64::INFINITY, f64::min)
            })
            .collect();
        t.sort_by(f64::total_cmp);
        eprintln!(
            "{mode:?}: median {:.3} ms, p95 {:.3} ms, max {:.3}",
            t[100], t[190], t[199]
        );
        let mut once: Vec<f64> = (0..200u64)
            .map(|s| {
                let t0 = std::time::Instant::now();
                env.reset_episode(Some(5_000 + s)).unwrap();
                t0.elapsed().as_secs_f64() * 1e3
            })
            .collect();
        let mean = once.iter().sum::<f64>() / 200.0;
        once.sort_by(f64::total_cmp);
        eprintln!(
            "{mode:?} once each: median {:.3} ms, mean {mean:.3}, p95 {:.3} ms, max {:.3}",
            once[100], once[190], once[199]
        );
    }
}

/// A fixed stepping workload for profilers (ignored by default): an [`ArmBatch`] of 64 copies on
/// one thread, `VEER_PROFILE_STEPS` batch steps (default 2,000) of seeded uniform actions,
/// episodes auto-resetting as they end, in guidance mode `VEER_PROFILE_MODE` (default `none`).
#[test]
#[ignore = "a profiling workload, not a check"]
fn batch_steps() {
    use rand::{Rng, SeedableRng};
    use veer_env::{ArmBatch, Autoreset, BatchStep};
    let mode = match std::env::var("VEER_PROFILE_MODE").as_deref() {
        Ok("rrt") => GuidanceMode::Rrt,
        Ok("residual") => GuidanceMode::Residual,
        _ => GuidanceMode::None,
    };
    let steps: usize = std::env::var("VEER_PROFILE_STEPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(2_000);
    let n = 64;
    let config = ArmEnvConfig::paper().with_guidance(mode);
    let mut batch = ArmBatch::new(&config, n, 1, Autoreset::NextStep).unwrap();
    let (od, ad) = (batch.obs_dim(), batch.act_dim());
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let actions: Vec<f32> = (0..64 * n * ad)
        .map(|_| rng.random_range(-1.0..=1.0))
        .collect();
    let (mut obs, mut final_obs) = (vec![0.0; n * od], vec![0.0; n * od]);
    let (mut rewards, mut min_d, mut target_d) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let mut flags = vec![vec![false; n]; 4];
    let seeds: Vec<Option<u64>> = (0..n as u64).map(Some).collect();
    batch.reset(&seeds, &mut obs).unwrap();
    let (mut ended, t0) = (0, std::time::Instant::now());
    for k in 0..steps {
        let a = &actions[(k % 64) * n * ad..(k % 64 + 1) * n * ad];
        let [term, trunc, success, collision] = &mut flags[..] else {
            unreachable!()
        };
        batch
            .step(
                a,
                BatchStep {
                    obs: &mut obs,
                    rewards: &mut rewards,
                    terminated: term,
                    truncated: trunc,
                    final_obs: &mut final_obs,
                    success,
                    collision,
                    min_distance_m: &mut min_d,
                    target_distance_m: &mut target_d,
                },
            )
            .unwrap();
        ended += term
            .iter()
            .zip(trunc.iter())
            .filter(|(a, b)| **a || **b)
            .count();
    }
    let s = t0.elapsed().as_secs_f64();
    eprintln!(
        "{mode:?}: {} copy-steps in {s:.2} s ({:.0}/s on one thread), {ended} episodes ended",
        steps * n,
        (steps * n) as f64 / s
    );
}
