//! Correctness tests of SAC.

use candle_core::{Device, Tensor};
use veer_rl::nn::sorted_vars;
use veer_rl::{Batch, Environment, MemorySink, MetricsCallback, Pendulum, ToyReach, evaluate};
use veer_sac::{EntCoef, Sac, SacConfig, tanh_gaussian_log_prob};

fn small(seed: u64) -> SacConfig {
    SacConfig {
        seed,
        net_arch: vec![32, 32],
        batch_size: 32,
        learning_starts: 50,
        buffer_size: 10_000,
        log_interval_updates: 10,
        ..SacConfig::default()
    }
}

/// A SAC agent on ToyReach's spaces.
fn toy_sac(cfg: SacConfig) -> Sac {
    let env = ToyReach::default();
    Sac::new(
        cfg,
        env.observation_space(),
        env.action_space(),
        &Device::Cpu,
    )
    .unwrap()
}

fn tmpdir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("veer-sac-{name}-{}", std::process::id()));
    std::fs::remove_dir_all(&d).ok();
    d
}

fn weights(sac: &Sac) -> Vec<Vec<f32>> {
    let mut out = Vec::new();
    for vm in [
        sac.nets.actor_varmap(),
        sac.nets.critic_varmap(),
        sac.nets.target_varmap(),
    ] {
        for (_, v) in sorted_vars(vm).unwrap() {
            out.push(v.as_tensor().flatten_all().unwrap().to_vec1().unwrap());
        }
    }
    out
}

/// log-density of a = tanh(u), u ~ N(mean, std), against a numerical reference: the Gaussian
/// log-density of u minus log |d tanh(u)/du| by central differences, in f64.
#[test]
fn tanh_log_prob_matches_numerical_reference() {
    let means = [0.3f64, -1.2, 2.0, 0.0];
    let log_stds = [-0.5f64, 0.2, -1.0, 1.0];
    let epss = [0.7f64, -1.5, 2.2, -0.1];
    let u: Vec<f64> = (0..4)
        .map(|i| means[i] + log_stds[i].exp() * epss[i])
        .collect();
    let t = |v: &[f64]| {
        Tensor::new(
            v.iter().map(|&x| x as f32).collect::<Vec<_>>(),
            &Device::Cpu,
        )
        .unwrap()
        .reshape((2, 2))
        .unwrap()
    };
    let lp = tanh_gaussian_log_prob(&t(&epss), &t(&log_stds), &t(&u))
        .unwrap()
        .to_vec2::<f32>()
        .unwrap();
    for (row, lp_row) in lp.iter().enumerate() {
        let mut reference = 0.0;
        for j in 0..2 {
            let i = row * 2 + j;
            let std = log_stds[i].exp();
            let z = (u[i] - means[i]) / std;
            let gauss = -0.5 * z * z - std.ln() - 0.5 * (2.0 * std::f64::consts::PI).ln();
            let h = 1e-6;
            let deriv = ((u[i] + h).tanh() - (u[i] - h).tanh()) / (2.0 * h);
            reference += gauss - deriv.ln();
        }
        assert!(
            (lp_row[0] as f64 - reference).abs() < 1e-3 * (1.0 + reference.abs()),
            "row {row}: {} vs {reference}",
            lp_row[0]
        );
    }
}

/// The target masks only `terminated`: a terminated transition's target is its reward; a
/// truncated one (terminated = 0) bootstraps.
#[test]
fn target_masks_terminated_and_bootstraps_truncated() {
    let env = ToyReach::default();
    let sac = Sac::new(
        small(0),
        env.observation_space(),
        env.action_space(),
        &Device::Cpu,
    )
    .unwrap();
    let dev = Device::Cpu;
    let next_obs = Tensor::new(&[[0.5f32], [0.5]], &dev).unwrap();
    let rew = Tensor::new(&[[1.0f32], [1.0]], &dev).unwrap();
    let term = Tensor::new(&[[1.0f32], [0.0]], &dev).unwrap();
    let eps = Tensor::new(&[[0.3f32], [0.3]], &dev).unwrap();
    let y = sac
        .nets
        .td_target(&next_obs, &rew, &term, &eps, 0.1)
        .unwrap()
        .to_vec2::<f32>()
        .unwrap();
    assert_eq!(y[0][0], 1.0, "terminated: no bootstrap");
    assert_ne!(y[1][0], 1.0, "not terminated: bootstraps");
    // Same next state, same noise: y1 - r = gamma * (min Q' - alpha log pi).
    let boot = (y[1][0] - 1.0) / 0.99;
    let term0 = Tensor::new(&[[0.0f32], [0.0]], &dev).unwrap();
    let rew0 = Tensor::new(&[[0.0f32], [0.0]], &dev).unwrap();
    let y0 = sac
        .nets
        .td_target(&next_obs, &rew0, &term0, &eps, 0.1)
        .unwrap()
        .to_vec2::<f32>()
        .unwrap();
    assert!((y0[0][0] / 0.99 - boot).abs() < 1e-5);
}

/// The trainer stores truncation as terminated = 0 with the real final observation.
#[test]
fn trainer_stores_truncation_as_not_terminated() {
    let mut env = ToyReach::new(10, 0.0);
    let mut cfg = small(1);
    cfg.learning_starts = 1000;
    let mut sac = Sac::new(
        cfg,
        env.observation_space(),
        env.action_space(),
        &Device::Cpu,
    )
    .unwrap();
    sac.learn(&mut env, 30, &mut []).unwrap();
    let all = sac
        .trainer
        .buffer
        .sample(
            2000,
            &mut <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0),
        )
        .unwrap();
    assert!(all.terminated.iter().all(|&t| t == 0.0));
    // With termination on, terminal transitions are stored with 1.
    let mut env = ToyReach::new(50, 0.3);
    let mut cfg = small(2);
    cfg.learning_starts = 1000;
    let mut sac = Sac::new(
        cfg,
        env.observation_space(),
        env.action_space(),
        &Device::Cpu,
    )
    .unwrap();
    sac.learn(&mut env, 500, &mut []).unwrap();
    let all = sac
        .trainer
        .buffer
        .sample(
            5000,
            &mut <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0),
        )
        .unwrap();
    for (x, t) in all.next_obs.iter().zip(&all.terminated) {
        assert_eq!(*t == 1.0, x.abs() < 0.3, "x' = {x}");
    }
}

#[test]
fn save_then_load_gives_identical_actions() {
    let mut env = ToyReach::default();
    let mut sac = Sac::new(
        small(3),
        env.observation_space(),
        env.action_space(),
        &Device::Cpu,
    )
    .unwrap();
    sac.learn(&mut env, 200, &mut []).unwrap();
    let dir = tmpdir("saveload");
    sac.save(&dir).unwrap();
    let loaded = Sac::load(&dir, &Device::Cpu).unwrap();
    for x in [-0.9f32, -0.2, 0.0, 0.4, 0.99] {
        assert_eq!(
            sac.act(&[x], true).unwrap(),
            loaded.act(&[x], true).unwrap()
        );
    }
    assert_eq!(weights(&sac), weights(&loaded));
    std::fs::remove_dir_all(&dir).ok();
}

fn run_returns(seed: u64, steps: u64) -> (Vec<f64>, Vec<Vec<f32>>) {
    let mut env = ToyReach::default();
    let mut sac = Sac::new(
        small(seed),
        env.observation_space(),
        env.action_space(),
        &Device::Cpu,
    )
    .unwrap();
    let mut mem = MetricsCallback::new(vec![Box::new(MemorySink::default())]);
    sac.learn(&mut env, steps, &mut [&mut mem]).unwrap();
    let r = evaluate(&sac, &mut ToyReach::default(), 5, 99, true, 100).unwrap();
    (r.returns, weights(&sac))
}

#[test]
fn same_seed_gives_bit_identical_runs() {
    let (r1, w1) = run_returns(7, 300);
    let (r2, w2) = run_returns(7, 300);
    assert_eq!(r1, r2);
    assert_eq!(w1, w2);
    let (_, w3) = run_returns(8, 300);
    assert_ne!(w1, w3);
}

/// Matrix products split over two threads, and the twin critics run side by side, give the same
/// bits as one thread: at the paper's widths and batch, where the products are large enough to be
/// split.
#[test]
fn thread_count_changes_no_bit() {
    let run = |threads: usize| {
        veer_rl::set_num_threads(threads);
        let mut env = ToyReach::default();
        let config = SacConfig {
            net_arch: vec![256, 256],
            batch_size: 512,
            learning_starts: 40,
            ..small(3)
        };
        let mut sac = Sac::new(
            config,
            env.observation_space(),
            env.action_space(),
            &Device::Cpu,
        )
        .unwrap();
        let mut mem = MetricsCallback::new(vec![Box::new(MemorySink::default())]);
        sac.learn(&mut env, 60, &mut [&mut mem]).unwrap();
        weights(&sac)
    };
    let one = run(1);
    let two = run(2);
    veer_rl::set_num_threads(0);
    assert!(one == two, "weights differ between one and two threads");
}

/// Killing and resuming from a checkpoint (mid-episode, with buffer) gives the same final
/// weights and evaluation as an uninterrupted run.
#[test]
fn resume_from_checkpoint_is_bit_identical() {
    let steps = 400;
    let mut cfg = small(11);
    cfg.ent_coef = EntCoef::Auto { initial: 1.0 };
    let mut env = ToyReach::default();
    let mut full = Sac::new(
        cfg.clone(),
        env.observation_space(),
        env.action_space(),
        &Device::Cpu,
    )
    .unwrap();
    full.learn(&mut env, steps, &mut []).unwrap();

    let dir = tmpdir("resume");
    let mut env = ToyReach::default();
    let mut first = Sac::new(
        cfg,
        env.observation_space(),
        env.action_space(),
        &Device::Cpu,
    )
    .unwrap();
    first.learn(&mut env, 215, &mut []).unwrap(); // mid-episode (episodes are 30 steps)
    first.save_checkpoint(&dir, true).unwrap();
    drop(first);
    let mut resumed = Sac::load(&dir, &Device::Cpu).unwrap();
    let mut env = ToyReach::default();
    resumed.learn(&mut env, steps, &mut []).unwrap();
    assert_eq!(weights(&full), weights(&resumed));
    assert_eq!(full.nets.alpha().unwrap(), resumed.nets.alpha().unwrap());
    assert_eq!(full.trainer.state, resumed.trainer.state);
    std::fs::remove_dir_all(&dir).ok();
}

/// CI's smoke test: a short training improves the deterministic return on ToyReach.
#[test]
fn smoke_learning_improves() {
    let mut env = ToyReach::default();
    let mut cfg = small(0);
    cfg.net_arch = vec![64, 64];
    cfg.batch_size = 64;
    let mut sac = Sac::new(
        cfg,
        env.observation_space(),
        env.action_space(),
        &Device::Cpu,
    )
    .unwrap();
    let before = evaluate(&sac, &mut ToyReach::default(), 20, 5, true, 100)
        .unwrap()
        .mean_return;
    sac.learn(&mut env, 1500, &mut []).unwrap();
    let after = evaluate(&sac, &mut ToyReach::default(), 20, 5, true, 100)
        .unwrap()
        .mean_return;
    assert!(
        after > before + 1.0 && after > -3.0,
        "before {before}, after {after}"
    );
}

#[test]
fn bad_inputs_are_errors() {
    let env = Pendulum::new();
    let sac = Sac::new(
        small(0),
        env.observation_space(),
        env.action_space(),
        &Device::Cpu,
    )
    .unwrap();
    assert!(sac.act(&[0.0, 1.0], true).is_err());
    let bad = SacConfig {
        gamma: 1.5,
        ..SacConfig::default()
    };
    assert!(
        Sac::new(
            bad,
            env.observation_space(),
            env.action_space(),
            &Device::Cpu
        )
        .is_err()
    );
    assert!(Sac::load(tmpdir("nothing"), &Device::Cpu).is_err());
    // An update whose noise or batch has the wrong size is an error, not a panic.
    let mut sac = sac;
    let batch = Batch {
        obs: vec![0.1; 4 * 3],
        actions: vec![0.2; 4],
        rewards: vec![1.0; 4],
        next_obs: vec![0.3; 4 * 3],
        terminated: vec![0.0; 4],
        len: 4,
        demo_rows: 0,
    };
    let noise = |n: usize| Tensor::from_vec(vec![0.5f32; n], n, &Device::Cpu).unwrap();
    assert!(
        sac.nets
            .update_with_noise(&batch, &noise(4), &noise(4))
            .is_ok()
    );
    assert!(
        sac.nets
            .update_with_noise(&batch, &noise(3), &noise(4))
            .is_err()
    );
    let short = Batch {
        rewards: vec![1.0; 3],
        ..batch
    };
    assert!(
        sac.nets
            .update_with_noise(&short, &noise(4), &noise(4))
            .is_err()
    );
}

#[test]
fn paper_preset() {
    let p = SacConfig::paper();
    assert_eq!(
        (p.learning_rate, p.batch_size, p.buffer_size),
        (5e-5, 512, 10_000_000)
    );
    assert_eq!(p.ent_coef, EntCoef::Fixed(0.1));
    assert_eq!(p.net_arch, vec![256, 256]);
    let s = serde_json::to_string(&p).unwrap();
    assert_eq!(serde_json::from_str::<SacConfig>(&s).unwrap(), p);
    assert!(serde_json::from_str::<SacConfig>(r#"{"unknown": 1}"#).is_err());
}

/// ToyReach's teacher: `v = -x`, inside the action bounds, so a clone can match it.
fn toy_teacher(_env: &mut ToyReach, obs: &[f32], action: &mut [f32]) -> veer_rl::Result<()> {
    action[0] = -obs[0];
    Ok(())
}

fn demo_sac(cfg: SacConfig, env: &mut ToyReach, episodes: usize) -> Sac {
    let mut sac = Sac::new(
        cfg,
        env.observation_space(),
        env.action_space(),
        &Device::Cpu,
    )
    .unwrap();
    let summary = sac
        .trainer
        .collect_demonstrations(env, episodes, &mut toy_teacher)
        .unwrap();
    assert_eq!(summary.transitions, 30 * episodes);
    sac
}

/// Demonstrations are kept apart, saved with a checkpoint and resumed bit-identically, and they
/// are not training steps.
#[test]
fn demonstrations_survive_checkpoint_and_resume_bit_identically() {
    let steps = 300;
    let mut cfg = small(4);
    cfg.learning_starts = 0;
    cfg.demo = veer_rl::DemoConfig {
        batch_share: Some(0.5),
        bc_weight: 0.4,
        q_filter: true,
        dagger_every: 0,
    };
    let mut env = ToyReach::default();
    let mut full = demo_sac(cfg.clone(), &mut env, 4);
    assert_eq!(full.trainer.state.num_timesteps, 0);
    full.learn(&mut env, steps, &mut []).unwrap();
    assert_eq!(full.trainer.demos.as_ref().unwrap().len(), 120);

    let dir = tmpdir("demo-resume");
    let mut env = ToyReach::default();
    let mut first = demo_sac(cfg, &mut env, 4);
    first.learn(&mut env, 137, &mut []).unwrap();
    first.save_checkpoint(&dir, true).unwrap();
    drop(first);
    let mut resumed = Sac::load(&dir, &Device::Cpu).unwrap();
    assert_eq!(resumed.trainer.demos, full.trainer.demos);
    let mut env = ToyReach::default();
    resumed.learn(&mut env, steps, &mut []).unwrap();
    assert_eq!(weights(&full), weights(&resumed));
    std::fs::remove_dir_all(&dir).ok();
}

/// Behaviour cloning on the demonstrations makes the deterministic policy the teacher's, far
/// closer than the same training without the cloning term.
#[test]
fn behaviour_cloning_imitates_the_teacher() {
    let error_after = |bc_weight: f64| {
        let mut cfg = small(2);
        cfg.learning_starts = 0;
        cfg.learning_rate = 1e-3;
        cfg.demo = veer_rl::DemoConfig {
            batch_share: Some(1.0),
            bc_weight,
            q_filter: false,
            dagger_every: 0,
        };
        let mut env = ToyReach::default();
        let mut sac = demo_sac(cfg, &mut env, 10);
        sac.learn(&mut env, 600, &mut []).unwrap();
        let xs: Vec<f32> = (-8..=8).map(|i| i as f32 / 10.0).collect();
        xs.iter()
            .map(|&x| (sac.act(&[x], true).unwrap()[0] + x).abs())
            .sum::<f32>()
            / xs.len() as f32
    };
    let (with, without) = (error_after(5.0), error_after(0.0));
    assert!(
        with < 0.15 && with < 0.4 * without,
        "mean |a - teacher|: {with} with cloning, {without} without"
    );
}

/// A checkpoint is loaded only whole and unaltered: each fault below, written over a good
/// checkpoint, is an error that names the damaged file, and never a silently different run.
#[test]
fn damaged_or_edited_checkpoints_are_refused() {
    let mut env = ToyReach::default();
    let mut sac = Sac::new(
        small(5),
        env.observation_space(),
        env.action_space(),
        &Device::Cpu,
    )
    .unwrap();
    sac.learn(&mut env, 215, &mut []).unwrap();
    let good = tmpdir("damaged-good");
    sac.save_checkpoint(&good, true).unwrap();
    Sac::load(&good, &Device::Cpu).unwrap();

    let copy = |name: &str| {
        let d = tmpdir(name);
        std::fs::create_dir_all(d.join("agent")).unwrap();
        for e in walk(&good) {
            let rel = e.strip_prefix(&good).unwrap();
            std::fs::copy(&e, d.join(rel)).unwrap();
        }
        d
    };
    fn walk(d: &std::path::Path) -> Vec<std::path::PathBuf> {
        let mut out = Vec::new();
        for e in std::fs::read_dir(d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                out.extend(walk(&p));
            } else {
                out.push(p);
            }
        }
        out
    }
    let load_err = |d: &std::path::Path| match Sac::load(d, &Device::Cpu) {
        Ok(_) => panic!("{} loaded", d.display()),
        Err(e) => e.to_string(),
    };
    // Rewrites the manifest, as a forger would: the consistency checks must still catch it.
    let reseal = |d: &std::path::Path| veer_rl::checkpoint::write_manifest(d).unwrap();

    // A flipped byte in the actor's weights.
    let d = copy("damaged-weights");
    let p = d.join("agent").join("actor.safetensors");
    let mut b = std::fs::read(&p).unwrap();
    let i = b.len() - 3;
    b[i] ^= 0x40;
    std::fs::write(&p, b).unwrap();
    let e = load_err(&d);
    assert!(
        e.contains("actor.safetensors") && e.contains("damaged"),
        "{e}"
    );

    // An edited step count, checksums redone.
    let d = copy("damaged-steps");
    let p = d.join("trainer.json");
    let t = std::fs::read_to_string(&p).unwrap();
    let t = t.replacen("\"num_timesteps\": 215", "\"num_timesteps\": 120", 1);
    assert!(t.contains("\"num_timesteps\": 120"));
    std::fs::write(&p, t).unwrap();
    assert!(load_err(&d).contains("damaged"));
    reseal(&d);
    let e = load_err(&d);
    assert!(
        e.contains("trainer.json") && e.contains("num_timesteps"),
        "{e}"
    );

    // A NaN in the replay buffer, checksums redone.
    let d = copy("damaged-nan");
    let p = d.join("replay.bin");
    let mut b = std::fs::read(&p).unwrap();
    let n = b.len();
    b[n - 8..n - 4].copy_from_slice(&f32::NAN.to_le_bytes());
    std::fs::write(&p, b).unwrap();
    reseal(&d);
    let e = load_err(&d);
    assert!(e.contains("replay.bin") && e.contains("not finite"), "{e}");

    // A truncated buffer, checksums redone: the header must account for the file.
    let d = copy("damaged-short");
    let p = d.join("replay.bin");
    let b = std::fs::read(&p).unwrap();
    std::fs::write(&p, &b[..b.len() - 100]).unwrap();
    reseal(&d);
    assert!(load_err(&d).contains("replay.bin"));

    // A missing file, an extra file, no manifest.
    let d = copy("damaged-missing");
    std::fs::remove_file(d.join("agent").join("optimizer.safetensors")).unwrap();
    assert!(load_err(&d).contains("optimizer.safetensors"));
    let d = copy("damaged-extra");
    std::fs::write(d.join("agent").join("stray.bin"), b"x").unwrap();
    assert!(load_err(&d).contains("stray.bin"));
    let d = copy("damaged-nomanifest");
    std::fs::remove_file(d.join("manifest.json")).unwrap();
    assert!(load_err(&d).contains("manifest.json"));
    for name in [
        "damaged-good",
        "damaged-weights",
        "damaged-steps",
        "damaged-nan",
        "damaged-short",
        "damaged-missing",
        "damaged-extra",
        "damaged-nomanifest",
    ] {
        std::fs::remove_dir_all(tmpdir(name)).ok();
    }
}

/// A run of 4 copies at 2 gradient steps per iteration, killed mid-episode in every copy and
/// resumed from its checkpoint, ends with the same weights and state as an uninterrupted one;
/// the copies' episodes are in the checkpoint.
#[test]
fn vectorised_resume_is_bit_identical() {
    let cfg = SacConfig {
        n_envs: 4,
        gradient_steps: 2,
        ..small(12)
    };
    let envs = || -> Vec<ToyReach> { (0..4).map(|_| ToyReach::default()).collect() };
    let mut full = toy_sac(cfg.clone());
    assert_eq!(full.learn_vec(&mut envs(), 400, &mut []).unwrap(), 400);
    assert_eq!(
        full.trainer.state.num_updates,
        full.trainer.config.updates_after(400)
    );

    let dir = tmpdir("vec-resume");
    let mut first = toy_sac(cfg);
    first.learn_vec(&mut envs(), 216, &mut []).unwrap(); // 54 steps per copy: mid-episode
    assert!(first.trainer.state.copies.iter().all(|c| c.in_episode));
    first.save_checkpoint(&dir, true).unwrap();
    drop(first);
    let mut resumed = Sac::load(&dir, &Device::Cpu).unwrap();
    assert_eq!(resumed.trainer.state.copies.len(), 4);
    resumed.learn_vec(&mut envs(), 400, &mut []).unwrap();
    assert_eq!(weights(&full), weights(&resumed));
    assert_eq!(full.trainer.state, resumed.trainer.state);
    // One environment for a four-copy loop is refused.
    let e = resumed
        .learn(&mut ToyReach::default(), 500, &mut [])
        .unwrap_err();
    assert!(e.to_string().contains("n_envs"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

/// DAgger (the teacher's step from every second iteration's states joins the demonstrations)
/// resumes exactly: a 2-copy run killed mid-episode and resumed from its checkpoint ends with
/// the same weights, state and demonstrations as an uninterrupted one.
#[test]
fn dagger_resume_is_bit_identical() {
    let cfg = SacConfig {
        n_envs: 2,
        learning_starts: 0,
        demo: veer_rl::DemoConfig {
            batch_share: Some(0.25),
            bc_weight: 0.4,
            q_filter: false,
            dagger_every: 2,
        },
        ..small(21)
    };
    let envs = || vec![ToyReach::default(); 2];
    let mut teacher = |_: &mut ToyReach, obs: &[f32], a: &mut [f32]| {
        a[0] = (-10.0 * obs[0]).clamp(-1.0, 1.0);
        Ok(())
    };
    let new = |cfg: SacConfig, teacher: &mut veer_rl::Teacher<'_, ToyReach>| {
        let mut sac = toy_sac(cfg);
        sac.trainer
            .collect_demonstrations(&mut ToyReach::default(), 2, teacher)
            .unwrap();
        sac
    };
    let mut full = new(cfg.clone(), &mut teacher);
    full.learn_vec_taught(&mut envs(), 300, &mut [], &mut teacher)
        .unwrap();
    // 2 episodes of 30 demonstrated, then 150 iterations, 75 of them labelled in 2 copies.
    assert_eq!(full.trainer.demos.as_ref().unwrap().len(), 60 + 150);

    let dir = tmpdir("dagger-resume");
    let mut first = new(cfg, &mut teacher);
    first
        .learn_vec_taught(&mut envs(), 150, &mut [], &mut teacher)
        .unwrap(); // 75 steps per copy: mid-episode
    assert!(first.trainer.state.copies.iter().all(|c| c.in_episode));
    first.save_checkpoint(&dir, true).unwrap();
    drop(first);
    let mut resumed = Sac::load(&dir, &Device::Cpu).unwrap();
    resumed
        .learn_vec_taught(&mut envs(), 300, &mut [], &mut teacher)
        .unwrap();
    assert_eq!(weights(&full), weights(&resumed));
    assert_eq!(full.trainer.state, resumed.trainer.state);
    assert_eq!(
        full.trainer.demos.as_ref().unwrap().len(),
        resumed.trainer.demos.as_ref().unwrap().len()
    );
    std::fs::remove_dir_all(&dir).ok();
}
