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
