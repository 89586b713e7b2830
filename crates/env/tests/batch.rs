//! `ArmBatch` against independent `ArmEnv`s stepped one by one: the same bits, in both
//! auto-reset conventions, at any number of threads.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use veer_env::{ArmBatch, ArmEnv, ArmEnvConfig, Autoreset, BatchStep, EnvError, GuidanceMode};

fn config() -> ArmEnvConfig {
    let mut c = ArmEnvConfig::paper().with_guidance(GuidanceMode::Rrt);
    c.max_steps = 25; // auto-resets every 25 steps at most
    c
}

/// The batch's outputs of one step, owned.
#[derive(Debug, PartialEq)]
struct Out {
    obs: Vec<f32>,
    rewards: Vec<f64>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    final_obs: Vec<f32>,
    success: Vec<bool>,
    collision: Vec<bool>,
    min_distance_m: Vec<f64>,
    target_distance_m: Vec<f64>,
}

impl Out {
    fn new(n: usize, od: usize) -> Out {
        Out {
            obs: vec![0.0; n * od],
            rewards: vec![0.0; n],
            terminated: vec![false; n],
            truncated: vec![false; n],
            final_obs: vec![0.0; n * od],
            success: vec![false; n],
            collision: vec![false; n],
            min_distance_m: vec![0.0; n],
            target_distance_m: vec![0.0; n],
        }
    }

    fn step(&mut self, batch: &mut ArmBatch, actions: &[f32]) -> Result<(), EnvError> {
        batch.step(
            actions,
            BatchStep {
                obs: &mut self.obs,
                rewards: &mut self.rewards,
                terminated: &mut self.terminated,
                truncated: &mut self.truncated,
                final_obs: &mut self.final_obs,
                success: &mut self.success,
                collision: &mut self.collision,
                min_distance_m: &mut self.min_distance_m,
                target_distance_m: &mut self.target_distance_m,
            },
        )
    }
}

fn check_against_single_envs(mode: Autoreset, threads: usize) {
    let (n, steps) = (5, 80);
    let mut batch = ArmBatch::new(&config(), n, threads, mode).unwrap();
    let (od, ad) = (batch.obs_dim(), batch.act_dim());
    let mut envs: Vec<ArmEnv> = (0..n).map(|_| ArmEnv::new(config()).unwrap()).collect();
    let seeds: Vec<Option<u64>> = (0..n as u64).map(|i| Some(100 + i)).collect();
    let mut out = Out::new(n, od);
    batch.reset(&seeds, &mut out.obs).unwrap();
    for (i, e) in envs.iter_mut().enumerate() {
        assert_eq!(
            e.reset_episode(seeds[i]).unwrap(),
            &out.obs[i * od..(i + 1) * od]
        );
    }
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut pending = vec![false; n];
    let mut ended = 0;
    for _ in 0..steps {
        let actions: Vec<f32> = (0..n * ad).map(|_| rng.random_range(-1.0..1.0)).collect();
        out.step(&mut batch, &actions).unwrap();
        for (i, e) in envs.iter_mut().enumerate() {
            let row = i * od..(i + 1) * od;
            if pending[i] {
                // Next-step mode: this step reset the copy.
                assert_eq!(e.reset_episode(None).unwrap(), &out.obs[row]);
                assert_eq!(out.rewards[i], 0.0);
                assert!(!out.terminated[i] && !out.truncated[i]);
                pending[i] = false;
                continue;
            }
            let (r, te, tr) = e.step_in_place(&actions[i * ad..(i + 1) * ad]).unwrap();
            assert_eq!(
                (r.to_bits(), te, tr),
                (
                    out.rewards[i].to_bits(),
                    out.terminated[i],
                    out.truncated[i]
                )
            );
            assert_eq!(e.info().success, out.success[i]);
            assert_eq!(e.info().collision, out.collision[i]);
            assert_eq!(e.info().min_distance_m, out.min_distance_m[i]);
            assert_eq!(e.info().target_distance_m, out.target_distance_m[i]);
            if te || tr {
                ended += 1;
                match mode {
                    Autoreset::SameStep => {
                        assert_eq!(e.observation(), &out.final_obs[row.clone()]);
                        assert_eq!(e.reset_episode(None).unwrap(), &out.obs[row]);
                    }
                    Autoreset::NextStep => {
                        assert_eq!(e.observation(), &out.obs[row]);
                        pending[i] = true;
                    }
                }
            } else {
                assert_eq!(e.observation(), &out.obs[row]);
            }
        }
    }
    assert!(ended >= n, "only {ended} episodes ended");
}

#[test]
fn next_step_autoreset_matches_single_envs_on_one_and_three_threads() {
    check_against_single_envs(Autoreset::NextStep, 1);
    check_against_single_envs(Autoreset::NextStep, 3);
}

#[test]
fn same_step_autoreset_matches_single_envs_on_one_and_three_threads() {
    check_against_single_envs(Autoreset::SameStep, 1);
    check_against_single_envs(Autoreset::SameStep, 3);
}

#[test]
fn bad_input_is_an_error_and_leaves_the_batch_unchanged() {
    let mut batch = ArmBatch::new(&config(), 3, 2, Autoreset::NextStep).unwrap();
    let (od, ad) = (batch.obs_dim(), batch.act_dim());
    let mut out = Out::new(3, od);
    assert!(matches!(
        out.step(&mut batch, &vec![0.0; 3 * ad]),
        Err(EnvError::NeedsReset)
    ));
    batch.reset(&[], &mut out.obs).unwrap();
    assert!(matches!(
        batch.reset(&[Some(1)], &mut out.obs),
        Err(EnvError::InvalidConfig { field: "seeds", .. })
    ));
    batch
        .reset(&[Some(1), Some(2), Some(3)], &mut out.obs)
        .unwrap();
    let q0: Vec<Vec<f64>> = batch.envs().iter().map(|e| e.q().to_vec()).collect();
    assert!(matches!(
        out.step(&mut batch, &vec![0.0; 3 * ad - 1]),
        Err(EnvError::ActionLength { .. })
    ));
    let mut bad = vec![0.5; 3 * ad];
    bad[2 * ad + 3] = f32::NAN;
    assert!(matches!(
        out.step(&mut batch, &bad),
        Err(EnvError::NonFiniteAction { index, .. }) if index == 2 * ad + 3
    ));
    let mut short = Out::new(2, od);
    assert!(short.step(&mut batch, &vec![0.0; 3 * ad]).is_err());
    let q1: Vec<Vec<f64>> = batch.envs().iter().map(|e| e.q().to_vec()).collect();
    assert_eq!(q0, q1, "a refused step moved the arm");
    assert!(matches!(
        ArmBatch::new(&config(), 0, 1, Autoreset::NextStep),
        Err(EnvError::InvalidConfig {
            field: "num_envs",
            ..
        })
    ));
}
