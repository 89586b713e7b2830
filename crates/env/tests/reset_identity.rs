//! Episodes stay bit-identical: for every guidance mode (and the variants the experiments use),
//! a hash of each reset's outputs (observation, reference, IK goal, reward target, distances)
//! and of a few steps of a fixed action sequence, against recorded hashes
//! (`tests/data/reset_identity.json`): what the environment computes changes only on purpose.
//!
//! Re-record (only when a change of results is intended) with
//! `VEER_RECORD_RESET_IDENTITY=1 cargo test -p veer-env --test reset_identity`.

use std::collections::BTreeMap;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use veer_env::{
    ArmEnv, ArmEnvConfig, GuidanceMode, ObservationMode, PlanObstacles, PositionShaping,
    ReferenceKind, ReferenceTarget,
};
use veer_rl::Environment;

const SEEDS: u64 = 50;
const DATA: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/data/reset_identity.json"
);

/// FNV-1a over 64-bit words: fixed across Rust releases (unlike `DefaultHasher`).
struct Fnv(u64);

impl Fnv {
    fn new() -> Self {
        Fnv(0xcbf2_9ce4_8422_2325)
    }

    fn u64(&mut self, v: u64) {
        for b in v.to_le_bytes() {
            self.0 ^= b as u64;
            self.0 = self.0.wrapping_mul(0x0100_0000_01b3);
        }
    }

    fn f64s(&mut self, v: &[f64]) {
        self.u64(v.len() as u64);
        for x in v {
            self.u64(x.to_bits());
        }
    }

    fn f32s(&mut self, v: &[f32]) {
        self.u64(v.len() as u64);
        for x in v {
            self.u64(x.to_bits() as u64);
        }
    }
}

/// Everything a reset produced.
fn hash_reset(h: &mut Fnv, env: &ArmEnv) {
    h.f32s(env.observation());
    match env.goal_q() {
        Some(g) => h.f64s(g),
        None => h.u64(u64::MAX),
    }
    match env.reference() {
        Some(r) => {
            h.u64(r.end_step() as u64);
            for k in 0..=env.config().max_steps {
                h.f64s(r.q_at(k));
            }
            for p in r.ee_path_m() {
                h.f64s(p.as_slice());
            }
        }
        None => h.u64(u64::MAX - 1),
    }
    hash_info(h, env);
    h.f64s(env.target_m().as_slice());
    h.u64(env.summary().plan_ok as u64);
    for (r, m) in env.obstacles() {
        let phase = m.as_back_and_forth().map_or(f64::NAN, |m| m.phase);
        h.f64s(&[*r, phase]);
    }
}

fn hash_info(h: &mut Fnv, env: &ArmEnv) {
    let i = env.info();
    h.u64(i.step as u64);
    let t = &i.terms;
    h.f64s(&[
        t.position,
        t.direction,
        t.obstacle,
        t.smoothness,
        t.posture,
        t.exploration,
        t.collision,
        t.success,
    ]);
    h.f64s(&i.a_hat);
    h.f64s(&i.obstacle_distances_m);
    h.f64s(&[i.min_distance_m, i.target_distance_m]);
    h.f64s(&i.ee_m);
    h.f64s(&i.reference_target_m);
    h.u64(i.collision as u64 | (i.success as u64) << 1);
}

/// `steps` steps of seeded uniform actions (stopping when the episode ends).
fn hash_steps(h: &mut Fnv, env: &mut ArmEnv, seed: u64, steps: usize) {
    let mut rng = ChaCha8Rng::seed_from_u64(0xac71_0000 + seed);
    for _ in 0..steps {
        let a: [f32; 7] = std::array::from_fn(|_| rng.random_range(-1.0..=1.0));
        let (reward, terminated, truncated) = env.step_in_place(&a).unwrap();
        h.u64(reward.to_bits());
        h.u64(terminated as u64 | (truncated as u64) << 1);
        h.f32s(env.observation());
        hash_info(h, env);
        h.u64(env.summary().replans as u64);
        if let Some(r) = env.reference() {
            // Replan mode swaps the reference in mid-episode.
            h.u64(r.end_step() as u64);
            h.f64s(r.q_at(env.step_index()));
        }
        if terminated || truncated {
            break;
        }
    }
}

/// The scenarios: every guidance mode on the paper scene, and the variants the experiments use.
fn scenarios() -> Vec<(&'static str, ArmEnvConfig, usize)> {
    let paper = |m| ArmEnvConfig::paper().with_guidance(m);
    let mut v = vec![
        ("none", paper(GuidanceMode::None), 20),
        ("rrt", paper(GuidanceMode::Rrt), 20),
        ("spacetime", paper(GuidanceMode::SpaceTime), 20),
        ("replan", paper(GuidanceMode::Replan), 60),
        ("residual", paper(GuidanceMode::Residual), 20),
    ];
    let mut c = paper(GuidanceMode::Rrt);
    c.guidance.plan_obstacles = PlanObstacles::Snapshot;
    v.push(("rrt_snapshot", c, 20));
    let mut c = paper(GuidanceMode::Rrt);
    c.guidance.plan_seed = Some(0);
    v.push(("rrt_fixedref", c, 20));
    let mut c = paper(GuidanceMode::Rrt);
    c.guidance.reference_target = ReferenceTarget::Waypoint;
    v.push(("rrt_waypoint", c, 20));
    let mut c = paper(GuidanceMode::Rrt);
    c.observation = ObservationMode::Extended;
    c.reward.position_shaping = PositionShaping::Potential;
    v.push(("rrt_extended_potential", c, 20));
    let mut c = paper(GuidanceMode::Residual);
    c.guidance.residual_reference = ReferenceKind::SpaceTime;
    v.push(("residual_spacetime", c, 20));
    v
}

/// One hash per seeded episode, then three resets that draw their seeds from the streams.
fn hashes(name: &str, config: ArmEnvConfig, steps: usize) -> Vec<String> {
    let mut env = ArmEnv::new(config).unwrap();
    let mut out = Vec::new();
    let episode = |env: &mut ArmEnv, seed: Option<u64>, i: u64| {
        let mut h = Fnv::new();
        env.reset(seed).unwrap();
        if name == "none" {
            // The IK goal that unguided episodes compute on demand (the straight-line policy).
            h.f64s(&env.ik_goal().unwrap());
        }
        hash_reset(&mut h, env);
        hash_steps(&mut h, env, i, steps);
        format!("{:016x}", h.0)
    };
    for seed in 0..SEEDS {
        out.push(episode(&mut env, Some(seed), seed));
    }
    for i in 0..3 {
        out.push(episode(&mut env, None, SEEDS + i));
    }
    out
}

#[test]
fn resets_and_steps_are_bit_identical_to_the_recorded_ones() {
    let got: BTreeMap<String, Vec<String>> = scenarios()
        .into_iter()
        .map(|(name, config, steps)| (name.to_string(), hashes(name, config, steps)))
        .collect();
    if std::env::var_os("VEER_RECORD_RESET_IDENTITY").is_some() {
        let text = serde_json::to_string_pretty(&got).unwrap();
        std::fs::create_dir_all(std::path::Path::new(DATA).parent().unwrap()).unwrap();
        std::fs::write(DATA, text + "\n").unwrap();
        return;
    }
    let text = std::fs::read_to_string(DATA).expect("recorded hashes (see the module docs)");
    let want: BTreeMap<String, Vec<String>> = serde_json::from_str(&text).unwrap();
    let mut diffs = Vec::new();
    for (name, w) in &want {
        let g = got.get(name).expect("a recorded scenario is still run");
        assert_eq!(g.len(), w.len(), "{name}: episode count");
        for (i, (g, w)) in g.iter().zip(w).enumerate() {
            if g != w {
                diffs.push(format!("{name} episode {i}: {g} != {w}"));
            }
        }
    }
    assert_eq!(got.len(), want.len(), "scenario count");
    assert!(diffs.is_empty(), "episodes changed:\n{}", diffs.join("\n"));
}
