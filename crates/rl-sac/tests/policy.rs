//! A trained SAC actor outside the learning stack: `veer_rl::policy::ActorPolicy` loaded from
//! the model folder, and its ONNX export read back, against the agent and against candle's own
//! forward pass.

use candle_core::{Device, Tensor};
use rand::{Rng, SeedableRng};
use veer_rl::policy::{ActorPolicy, onnx};
use veer_rl::{Environment, Pendulum, Policy};
use veer_sac::{Sac, SacConfig};

fn trained(dir: &std::path::Path) -> (Sac, Pendulum) {
    let mut env = Pendulum::default();
    let cfg = SacConfig {
        seed: 4,
        net_arch: vec![64, 64],
        batch_size: 32,
        learning_starts: 100,
        buffer_size: 10_000,
        ..SacConfig::default()
    };
    let mut sac = Sac::new(
        cfg,
        env.observation_space(),
        env.action_space(),
        &Device::Cpu,
    )
    .unwrap();
    sac.learn(&mut env, 400, &mut []).unwrap();
    std::fs::remove_dir_all(dir).ok();
    sac.save(dir).unwrap();
    (sac, env)
}

fn observations(n: usize, dim: usize) -> Vec<Vec<f32>> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    (0..n)
        .map(|_| (0..dim).map(|_| rng.random_range(-3.0f32..3.0)).collect())
        .collect()
}

#[test]
fn the_loaded_actor_acts_as_the_agent_bit_for_bit_and_as_candle_to_1e_6() {
    let dir = std::env::temp_dir().join(format!("veer-sac-policy-{}", std::process::id()));
    let (sac, env) = trained(&dir);
    let mut policy = ActorPolicy::load(&dir).unwrap();
    assert_eq!(policy.algo(), "sac");
    assert_eq!(policy.obs_dim(), env.observation_space().dim());
    let mut out = vec![0.0; policy.act_dim()];
    let mut normalized = vec![0.0; policy.act_dim()];
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    for obs in observations(200, policy.obs_dim()) {
        policy.act_into(&obs, &mut out).unwrap();
        let agent = sac.nets.act(&obs, true, &mut rng).unwrap();
        assert_eq!(out, agent, "policy and agent differ on {obs:?}");
        // candle's matrix products (gemm), an independent forward pass
        let x = Tensor::from_slice(&obs, (1, obs.len()), &Device::Cpu).unwrap();
        let y = sac.nets.actor_mlp().forward_no_grad(&x).unwrap();
        let mean: Vec<f32> = y
            .narrow(1, 0, policy.act_dim())
            .unwrap()
            .tanh()
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1()
            .unwrap();
        policy.act_normalized_into(&obs, &mut normalized).unwrap();
        for (a, b) in normalized.iter().zip(&mean) {
            assert!((a - b).abs() <= 1e-6, "{a} vs candle {b}");
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_onnx_export_reads_back_as_the_same_policy() {
    let dir = std::env::temp_dir().join(format!("veer-sac-onnx-{}", std::process::id()));
    trained(&dir);
    let mut policy = ActorPolicy::load(&dir).unwrap();
    let bytes = onnx::export(&policy, &[("veer.run".into(), "test".into())]);
    let mut back = onnx::read(&bytes).unwrap();
    assert_eq!(back.get("veer.run"), Some("test"));
    assert_eq!(back.get("veer.algo"), Some("sac"));
    assert_eq!(back.policy.observation_space(), policy.observation_space());
    assert_eq!(back.policy.action_space(), policy.action_space());
    // The export keeps the mean head only: the same rows, so the same bits.
    for obs in observations(100, policy.obs_dim()) {
        assert_eq!(back.policy.act(&obs).unwrap(), policy.act(&obs).unwrap());
    }
    // Anything else is refused, not misread.
    assert!(onnx::read(&bytes[..bytes.len() / 2]).is_err());
    assert!(onnx::read(b"not a model").is_err());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_wrong_observation_or_a_corrupt_model_is_a_typed_error() {
    let dir = std::env::temp_dir().join(format!("veer-sac-bad-{}", std::process::id()));
    trained(&dir);
    let mut policy = ActorPolicy::load(&dir).unwrap();
    let mut out = vec![0.0; policy.act_dim()];
    let err = policy.act_into(&[0.0; 2], &mut out).unwrap_err();
    assert!(
        matches!(err, veer_rl::Error::DimensionMismatch { .. }),
        "{err}"
    );
    let nan = vec![f32::NAN; policy.obs_dim()];
    let err = policy.act_into(&nan, &mut out).unwrap_err();
    assert!(matches!(err, veer_rl::Error::NonFinite { .. }), "{err}");
    // A flipped byte fails the manifest's checksum.
    let actor = dir.join("agent/actor.safetensors");
    let mut bytes = std::fs::read(&actor).unwrap();
    let last = bytes.len() - 1;
    bytes[last] ^= 0x55;
    std::fs::write(&actor, &bytes).unwrap();
    let err = ActorPolicy::load(&dir).unwrap_err().to_string();
    assert!(err.contains("actor.safetensors"), "{err}");
    // Without a manifest the file's own structure is checked.
    std::fs::remove_file(dir.join("manifest.json")).unwrap();
    std::fs::write(&actor, b"\x08\x00\x00\x00\x00\x00\x00\x00{}").unwrap();
    let err = ActorPolicy::load(&dir).unwrap_err().to_string();
    assert!(
        err.contains("actor.0.weight") || err.contains("actor"),
        "{err}"
    );
    let err = ActorPolicy::load(dir.join("nowhere"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("no actor here"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}
