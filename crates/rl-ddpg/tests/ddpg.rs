//! Correctness tests of DDPG.

use candle_core::{Device, Tensor};
use veer_ddpg::{Ddpg, DdpgConfig};
use veer_rl::nn::sorted_vars;
use veer_rl::{Environment, ToyReach, evaluate};

fn small(seed: u64) -> DdpgConfig {
    DdpgConfig {
        seed,
        net_arch: vec![32, 32],
        batch_size: 32,
        learning_starts: 50,
        buffer_size: 10_000,
        ..DdpgConfig::default()
    }
}

fn tmpdir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("veer-ddpg-{name}-{}", std::process::id()));
    std::fs::remove_dir_all(&d).ok();
    d
}

fn actor_weights(d: &Ddpg) -> Vec<Vec<f32>> {
    sorted_vars(d.nets.actor_varmap())
        .unwrap()
        .iter()
        .map(|(_, v)| v.as_tensor().flatten_all().unwrap().to_vec1().unwrap())
        .collect()
}

#[test]
fn target_masks_terminated_only() {
    let env = ToyReach::default();
    let d = Ddpg::new(
        small(0),
        env.observation_space(),
        env.action_space(),
        &Device::Cpu,
    )
    .unwrap();
    let dev = Device::Cpu;
    let next_obs = Tensor::new(&[[0.5f32], [0.5]], &dev).unwrap();
    let rew = Tensor::new(&[[2.0f32], [2.0]], &dev).unwrap();
    let term = Tensor::new(&[[1.0f32], [0.0]], &dev).unwrap();
    let y = d
        .nets
        .td_target(&next_obs, &rew, &term)
        .unwrap()
        .to_vec2::<f32>()
        .unwrap();
    assert_eq!(y[0][0], 2.0);
    assert_ne!(y[1][0], 2.0);
}

#[test]
fn save_then_load_gives_identical_actions_and_same_seed_same_run() {
    let run = |seed| {
        let mut env = ToyReach::default();
        let mut d = Ddpg::new(
            small(seed),
            env.observation_space(),
            env.action_space(),
            &Device::Cpu,
        )
        .unwrap();
        d.learn(&mut env, 250, &mut []).unwrap();
        d
    };
    let a = run(4);
    let b = run(4);
    assert_eq!(actor_weights(&a), actor_weights(&b));
    let dir = tmpdir("saveload");
    a.save(&dir).unwrap();
    let l = Ddpg::load(&dir, &Device::Cpu).unwrap();
    for x in [-0.7f32, 0.0, 0.3] {
        assert_eq!(a.act(&[x], true).unwrap(), l.act(&[x], true).unwrap());
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn resume_is_bit_identical() {
    let mut env = ToyReach::default();
    let mut full = Ddpg::new(
        small(9),
        env.observation_space(),
        env.action_space(),
        &Device::Cpu,
    )
    .unwrap();
    full.learn(&mut env, 300, &mut []).unwrap();
    let dir = tmpdir("resume");
    let mut env = ToyReach::default();
    let mut first = Ddpg::new(
        small(9),
        env.observation_space(),
        env.action_space(),
        &Device::Cpu,
    )
    .unwrap();
    first.learn(&mut env, 137, &mut []).unwrap();
    first.save_checkpoint(&dir, true).unwrap();
    let mut resumed = Ddpg::load(&dir, &Device::Cpu).unwrap();
    resumed
        .learn(&mut ToyReach::default(), 300, &mut [])
        .unwrap();
    assert_eq!(actor_weights(&full), actor_weights(&resumed));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn smoke_learning_improves() {
    let mut env = ToyReach::default();
    let mut cfg = small(0);
    cfg.net_arch = vec![64, 64];
    cfg.batch_size = 64;
    let mut d = Ddpg::new(
        cfg,
        env.observation_space(),
        env.action_space(),
        &Device::Cpu,
    )
    .unwrap();
    let before = evaluate(&d, &mut ToyReach::default(), 20, 5, true, 100)
        .unwrap()
        .mean_return;
    d.learn(&mut env, 1500, &mut []).unwrap();
    let after = evaluate(&d, &mut ToyReach::default(), 20, 5, true, 100)
        .unwrap()
        .mean_return;
    assert!(
        after > before + 1.0 && after > -3.0,
        "before {before}, after {after}"
    );
}

#[test]
fn bad_config_is_an_error() {
    let env = ToyReach::default();
    let bad = DdpgConfig {
        tau: -0.1,
        ..DdpgConfig::default()
    };
    assert!(
        Ddpg::new(
            bad,
            env.observation_space(),
            env.action_space(),
            &Device::Cpu
        )
        .is_err()
    );
    let p = DdpgConfig::paper();
    assert_eq!(
        (p.learning_rate, p.batch_size, p.buffer_size),
        (5e-5, 512, 10_000_000)
    );
}

/// The trained actor outside the learning stack (`veer_rl::policy`), and its ONNX export read
/// back, act as the agent does, bit for bit, on Pendulum's observations.
#[test]
fn the_loaded_actor_and_its_onnx_export_act_as_the_agent() {
    use rand::{Rng, SeedableRng};
    let mut env = veer_rl::Pendulum::default();
    let mut d = Ddpg::new(
        small(5),
        env.observation_space(),
        env.action_space(),
        &Device::Cpu,
    )
    .unwrap();
    d.learn(&mut env, 300, &mut []).unwrap();
    let dir = tmpdir("policy");
    d.save(&dir).unwrap();
    let mut policy = veer_rl::policy::ActorPolicy::load(&dir).unwrap();
    assert_eq!(policy.algo(), "ddpg");
    let bytes = veer_rl::policy::onnx::export(&policy, &[]);
    let mut back = veer_rl::policy::onnx::read(&bytes).unwrap().policy;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    for _ in 0..200 {
        let obs: Vec<f32> = (0..3).map(|_| rng.random_range(-8.0f32..8.0)).collect();
        let agent = d.act(&obs, true).unwrap();
        assert_eq!(policy.act(&obs).unwrap(), agent);
        assert_eq!(back.act(&obs).unwrap(), agent);
    }
    std::fs::remove_dir_all(&dir).ok();
}
