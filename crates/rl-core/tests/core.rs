//! Tests of veer-rl against independent references.

#[cfg(feature = "nn")]
use candle_core::{Device, Tensor, Var};
#[cfg(feature = "nn")]
use candle_nn::{Optimizer, VarMap};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
#[cfg(feature = "nn")]
use veer_rl::nn::sorted_vars;
#[cfg(feature = "nn")]
use veer_rl::{Activation, Adam, AdamConfig, Mlp, paired_vars, soft_update};
use veer_rl::{Batch, BoxSpace, Environment, Pendulum, ReplayBuffer, check_env};

/// Reference values from Gymnasium's `Pendulum-v1` equations evaluated in Python (f64).
#[test]
fn pendulum_matches_gymnasium_equations() {
    let reference = [
        (
            -6.3012500000000005,
            -0.8003605517850823,
            0.5995189631248362,
            -0.026145891922032538,
        ),
        (
            -6.247533596805095,
            -0.8040471005050417,
            0.5945656062785968,
            0.1234933304215946,
        ),
        (
            -6.275975611200212,
            -0.8219304154253496,
            0.5695879143720592,
            0.6144175351305423,
        ),
        (
            -6.470958657599333,
            -0.8582614046317238,
            0.5132127836673406,
            1.3416084709095868,
        ),
        (
            -6.954515546313411,
            -0.8966739972053419,
            0.4426914757884936,
            1.6065180586600922,
        ),
    ];
    let mut env = Pendulum::new();
    env.set_state(2.5, -0.7, 0);
    for (u, (r, c, s, w)) in [1.5f32, -2.0, 0.3, 2.0, -0.8].into_iter().zip(reference) {
        let st = env.step(&[u]).unwrap();
        // Gymnasium evaluates the same formula in another order: equal to ~1e-12 relative.
        assert!(
            (st.reward - r).abs() < 1e-9 * r.abs().max(1.0),
            "{} vs {r}",
            st.reward
        );
        assert!((st.obs[0] as f64 - c).abs() < 1e-6);
        assert!((st.obs[1] as f64 - s).abs() < 1e-6);
        assert!((st.obs[2] as f64 - w).abs() < 1e-6);
        assert!(!st.terminated && !st.truncated);
    }
}

#[test]
fn pendulum_truncates_at_200_and_clips_torque() {
    let mut env = Pendulum::new();
    env.reset(Some(3)).unwrap();
    for i in 1..=200 {
        let s = env.step(&[5.0]).unwrap();
        assert!(!s.terminated);
        assert_eq!(s.truncated, i == 200);
    }
    assert!(
        env.step(&[0.0]).is_err(),
        "step after the end must be an error"
    );
    // Clipping: a torque of 5 acts as 2.
    let mut a = Pendulum::new();
    let mut b = Pendulum::new();
    a.set_state(0.3, 0.1, 0);
    b.set_state(0.3, 0.1, 0);
    assert_eq!(a.step(&[5.0]).unwrap().obs, b.step(&[2.0]).unwrap().obs);
}

#[test]
fn pendulum_passes_the_checker() {
    let r = check_env(&mut Pendulum::new(), 7, 3, 500).unwrap();
    assert_eq!(r.episodes, 3);
    assert_eq!(r.truncated, 3);
    assert_eq!(r.steps, 600);
}

/// An environment that breaks the contract: observations outside the space.
struct Broken(BoxSpace, BoxSpace);
impl Environment for Broken {
    type Error = std::io::Error;
    fn observation_space(&self) -> &BoxSpace {
        &self.0
    }
    fn action_space(&self) -> &BoxSpace {
        &self.1
    }
    fn reset(&mut self, _seed: Option<u64>) -> Result<Vec<f32>, std::io::Error> {
        Ok(vec![2.0])
    }
    fn step(&mut self, _a: &[f32]) -> Result<veer_rl::Step, std::io::Error> {
        Ok(veer_rl::Step {
            obs: vec![0.0],
            reward: 0.0,
            terminated: true,
            truncated: false,
        })
    }
}

#[test]
fn checker_catches_bad_env() {
    let mut env = Broken(
        BoxSpace::uniform(1, -1.0, 1.0).unwrap(),
        BoxSpace::uniform(1, -1.0, 1.0).unwrap(),
    );
    let e = check_env(&mut env, 0, 1, 10).unwrap_err();
    assert!(matches!(e, veer_rl::Error::EnvCheck { .. }), "{e}");
}

#[test]
fn box_space_validates_and_scales() {
    assert!(BoxSpace::new(vec![0.0], vec![1.0, 2.0]).is_err());
    assert!(BoxSpace::new(vec![1.0], vec![0.0]).is_err());
    assert!(BoxSpace::new(vec![f32::NAN], vec![0.0]).is_err());
    let s = BoxSpace::new(vec![-2.0, 0.0], vec![2.0, 10.0]).unwrap();
    let mut out = [0.0; 2];
    s.unscale_into(&[-1.0, 1.0], &mut out);
    assert_eq!(out, [-2.0, 10.0]);
    s.unscale_into(&[0.0, 3.0], &mut out);
    assert_eq!(out, [0.0, 10.0]);
    let mut back = [0.0; 2];
    s.scale_into(&[1.0, 2.5], &mut back);
    assert_eq!(back, [0.5, -0.5]);
}

#[test]
fn buffer_grows_lazily_and_wraps() {
    let mut b = ReplayBuffer::new(3, 2, 10_000_000).unwrap();
    assert_eq!(b.allocated_rows(), 0);
    for i in 0..10 {
        b.push(
            &[i as f32; 3],
            &[0.5; 2],
            i as f32,
            &[i as f32 + 1.0; 3],
            i == 9,
        )
        .unwrap();
    }
    assert_eq!(b.len(), 10);
    assert!(
        b.allocated_rows() <= 4096,
        "allocated {}",
        b.allocated_rows()
    );
    // Small ring: the oldest entries are overwritten.
    let mut r = ReplayBuffer::new(1, 1, 3).unwrap();
    for i in 0..5 {
        r.push(&[i as f32], &[0.0], i as f32, &[0.0], false)
            .unwrap();
    }
    assert_eq!(r.len(), 3);
    assert!(r.allocated_rows() <= 3);
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let s = r.sample(100, &mut rng).unwrap();
    assert!(
        s.rewards.iter().all(|&x| x >= 2.0),
        "old entries remain: {:?}",
        s.rewards
    );
    assert!(r.push(&[f32::NAN], &[0.0], 0.0, &[0.0], false).is_err());
    assert!(r.push(&[0.0, 1.0], &[0.0], 0.0, &[0.0], false).is_err());
    assert!(ReplayBuffer::new(1, 1, 0).is_err());
}

#[test]
fn buffer_sampling_is_seeded_and_save_load_round_trips() {
    let mut b = ReplayBuffer::new(2, 1, 50).unwrap();
    for i in 0..70 {
        b.push(
            &[i as f32, -(i as f32)],
            &[0.1 * (i % 10) as f32],
            i as f32,
            &[1.0, 2.0],
            i % 7 == 0,
        )
        .unwrap();
    }
    let s1 = b.sample(32, &mut ChaCha8Rng::seed_from_u64(5)).unwrap();
    let s2 = b.sample(32, &mut ChaCha8Rng::seed_from_u64(5)).unwrap();
    assert_eq!(s1, s2);
    let dir = std::env::temp_dir().join(format!("veer-rl-buf-{}", std::process::id()));
    let path = dir.join("b.bin");
    b.save(&path).unwrap();
    let c = ReplayBuffer::load(&path).unwrap();
    assert_eq!(b, c);
    assert_eq!(c.sample(32, &mut ChaCha8Rng::seed_from_u64(5)).unwrap(), s1);
    std::fs::remove_dir_all(&dir).ok();
    assert!(ReplayBuffer::load(dir.join("missing.bin")).is_err());
}

#[cfg(feature = "nn")]
fn two_mlps() -> (VarMap, VarMap) {
    let (a, b) = (VarMap::new(), VarMap::new());
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    Mlp::new(
        &a,
        "q",
        &[4, 8, 1],
        Activation::Relu,
        &Device::Cpu,
        &mut rng,
    )
    .unwrap();
    Mlp::new(
        &b,
        "q",
        &[4, 8, 1],
        Activation::Relu,
        &Device::Cpu,
        &mut rng,
    )
    .unwrap();
    (a, b)
}

#[cfg(feature = "nn")]
fn values(vm: &VarMap) -> Vec<Vec<f32>> {
    sorted_vars(vm)
        .unwrap()
        .iter()
        .map(|(_, v)| v.as_tensor().flatten_all().unwrap().to_vec1().unwrap())
        .collect()
}

#[cfg(feature = "nn")]
#[test]
fn soft_update_tau_one_copies_and_tau_zero_keeps() {
    let (t, s) = two_mlps();
    let pairs = paired_vars(&t, &s).unwrap();
    let before = values(&t);
    soft_update(&pairs, 0.0).unwrap();
    assert_eq!(values(&t), before);
    soft_update(&pairs, 0.25).unwrap();
    let src = values(&s);
    for ((a, b), c) in values(&t).iter().zip(&before).zip(&src) {
        for ((x, y), z) in a.iter().zip(b).zip(c) {
            assert!((x - (0.25 * z + 0.75 * y)).abs() < 1e-6);
        }
    }
    soft_update(&pairs, 1.0).unwrap();
    assert_eq!(values(&t), src);
    assert!(soft_update(&pairs, 1.5).is_err());
    // Mismatched maps are an error.
    let other = VarMap::new();
    Mlp::new(
        &other,
        "q",
        &[4, 9, 1],
        Activation::Relu,
        &Device::Cpu,
        &mut ChaCha8Rng::seed_from_u64(0),
    )
    .unwrap();
    assert!(paired_vars(&t, &other).is_err());
}

#[cfg(feature = "nn")]
#[test]
fn seeded_init_is_reproducible_and_in_bounds() {
    let (a, _) = two_mlps();
    let (b, _) = two_mlps();
    assert_eq!(values(&a), values(&b));
    for (name, v) in sorted_vars(&a).unwrap() {
        let bound = if name.starts_with("q.0") {
            0.5
        } else {
            1.0 / 8f32.sqrt()
        };
        let x: Vec<f32> = v.as_tensor().flatten_all().unwrap().to_vec1().unwrap();
        assert!(x.iter().all(|x| x.abs() <= bound), "{name}");
    }
}

/// Our Adam (in place on CPU) against candle's AdamW with weight decay 0.
#[cfg(feature = "nn")]
#[test]
fn adam_matches_candle_adamw_without_decay() {
    let mk = || {
        Var::from_tensor(
            &Tensor::new(&[[0.5f32, -1.0, 2.0], [0.1, 0.2, -0.3]], &Device::Cpu).unwrap(),
        )
        .unwrap()
    };
    let (w1, w2) = (mk(), mk());
    let x = Tensor::new(&[[1.0f32, 2.0], [-1.0, 0.5], [0.3, 0.3]], &Device::Cpu).unwrap();
    let cfg = AdamConfig {
        lr: 0.01,
        ..Default::default()
    };
    let mut ours = Adam::new(vec![("w".into(), w1.clone())], cfg).unwrap();
    let params = candle_nn::ParamsAdamW {
        lr: 0.01,
        weight_decay: 0.0,
        ..Default::default()
    };
    let mut theirs = candle_nn::AdamW::new(vec![w2.clone()], params).unwrap();
    for _ in 0..50 {
        let l1 = w1
            .as_tensor()
            .matmul(&x)
            .unwrap()
            .sqr()
            .unwrap()
            .sum_all()
            .unwrap();
        ours.step(&l1.backward().unwrap()).unwrap();
        let l2 = w2
            .as_tensor()
            .matmul(&x)
            .unwrap()
            .sqr()
            .unwrap()
            .sum_all()
            .unwrap();
        theirs.step(&l2.backward().unwrap()).unwrap();
    }
    let a: Vec<f32> = w1.as_tensor().flatten_all().unwrap().to_vec1().unwrap();
    let b: Vec<f32> = w2.as_tensor().flatten_all().unwrap().to_vec1().unwrap();
    for (x, y) in a.iter().zip(&b) {
        assert!((x - y).abs() < 1e-5, "{a:?} vs {b:?}");
    }
    // State round trip.
    let st = ours.state_tensors("o.").unwrap();
    let mut again = Adam::new(vec![("w".into(), w1.clone())], cfg).unwrap();
    again.load_state_tensors("o.", &st).unwrap();
    assert_eq!(again.step_count(), 50);
    assert_eq!(
        again.state_tensors("o.").unwrap()["o.w.m"]
            .to_vec2::<f32>()
            .unwrap(),
        st["o.w.m"].to_vec2::<f32>().unwrap()
    );
}

/// The fused CPU Linear(+ReLU) op against candle's own ops: outputs and gradients.
#[cfg(feature = "nn")]
#[test]
fn fused_linear_matches_candle_ops() {
    let vm = VarMap::new();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mlp = Mlp::new(
        &vm,
        "m",
        &[5, 16, 16, 3],
        Activation::Relu,
        &Device::Cpu,
        &mut rng,
    )
    .unwrap();
    let xv: Vec<f32> = (0..7 * 5)
        .map(|i| ((i * 37 % 11) as f32 - 5.0) * 0.3)
        .collect();
    let x = Var::from_tensor(&Tensor::from_vec(xv, (7, 5), &Device::Cpu).unwrap()).unwrap();
    let w = Tensor::new(&[1.0f32, -2.0, 0.5], &Device::Cpu).unwrap();
    let loss = |y: Tensor| {
        y.broadcast_mul(&w)
            .unwrap()
            .sqr()
            .unwrap()
            .sum_all()
            .unwrap()
    };
    let y1 = mlp.forward(x.as_tensor()).unwrap();
    let y2 = mlp.forward_reference(x.as_tensor()).unwrap();
    let close = |a: &Tensor, b: &Tensor| {
        let a: Vec<f32> = a.flatten_all().unwrap().to_vec1().unwrap();
        let b: Vec<f32> = b.flatten_all().unwrap().to_vec1().unwrap();
        assert_eq!(a.len(), b.len());
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).abs() <= 1e-5 * (1.0 + y.abs()), "{x} vs {y}");
        }
    };
    close(&y1, &y2);
    close(&mlp.forward_no_grad(x.as_tensor()).unwrap(), &y2);
    let g1 = loss(y1).backward().unwrap();
    let g2 = loss(y2).backward().unwrap();
    for (_, v) in sorted_vars(&vm).unwrap() {
        close(g1.get(&v).unwrap(), g2.get(&v).unwrap());
    }
    close(g1.get(&x).unwrap(), g2.get(&x).unwrap());
    // Input-only tracking: the input gradient, no weight gradients.
    let g3 = loss(mlp.forward_fixed_weights(x.as_tensor()).unwrap())
        .backward()
        .unwrap();
    close(g3.get(&x).unwrap(), g2.get(&x).unwrap());
    for (_, v) in sorted_vars(&vm).unwrap() {
        assert!(g3.get(&v).is_none());
    }
}

/// Mixed minibatches: a fixed share of demonstration rows first, or draws over both buffers as
/// one, which without demonstrations is plain sampling to the bit.
#[test]
fn mixed_sampling_takes_the_share_and_marks_demo_rows() {
    let mut main = ReplayBuffer::new(1, 1, 100).unwrap();
    let mut demos = ReplayBuffer::new(1, 1, 100).unwrap();
    for i in 0..50 {
        main.push(&[i as f32], &[0.5], 1.0, &[0.0], false).unwrap();
        demos
            .push(&[-(i as f32) - 1.0], &[-0.5], -1.0, &[0.0], true)
            .unwrap();
    }
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut b = Batch::default();
    main.sample_mixed_into(&demos, Some(0.25), 64, &mut rng, &mut b)
        .unwrap();
    assert_eq!((b.len, b.demo_rows), (64, 16));
    assert!(b.obs[..16].iter().all(|&o| o < 0.0) && b.obs[16..].iter().all(|&o| o >= 0.0));
    assert!(b.terminated[..16].iter().all(|&t| t == 1.0));
    // As one buffer: about half the rows are demonstrations, all of them first.
    main.sample_mixed_into(&demos, None, 400, &mut rng, &mut b)
        .unwrap();
    assert!((150..250).contains(&b.demo_rows), "{}", b.demo_rows);
    assert!(b.obs[..b.demo_rows].iter().all(|&o| o < 0.0));
    assert!(b.obs[b.demo_rows..].iter().all(|&o| o >= 0.0));
    // No demonstrations: the same rows as plain sampling.
    let empty = ReplayBuffer::new(1, 1, 10).unwrap();
    let (mut r1, mut r2) = (ChaCha8Rng::seed_from_u64(3), ChaCha8Rng::seed_from_u64(3));
    let mut plain = Batch::default();
    main.sample_into(32, &mut r1, &mut plain).unwrap();
    main.sample_mixed_into(&empty, None, 32, &mut r2, &mut b)
        .unwrap();
    assert_eq!((plain, b.demo_rows), (b.clone(), 0));
    // Wrong dimensions are an error.
    let wide = ReplayBuffer::new(2, 1, 10).unwrap();
    assert!(
        main.sample_mixed_into(&wide, None, 4, &mut r2, &mut b)
            .is_err()
    );
}

/// A diverged policy stops training with an error that says so at the step it happened, not
/// with one that blames the environment.
#[test]
fn divergence_is_reported_as_such() {
    let mut env = veer_rl::ToyReach::default();
    let config = veer_rl::LoopConfig {
        seed: 0,
        learning_starts: 10,
        batch_size: 4,
        train_freq: 1,
        gradient_steps: 1,
        n_envs: 1,
        buffer_size: 100,
        log_interval_updates: 0,
        demo_batch_share: None,
        dagger_every: 0,
        reward_scale: 1.0,
    };
    let mut trainer = veer_rl::OffPolicyTrainer::new(config, 1, 1).unwrap();
    let e = trainer
        .learn(&mut Counting::exploring(f32::NAN), &mut env, 50, &mut [])
        .unwrap_err();
    assert!(
        matches!(e, veer_rl::Error::Diverged { step: 10, index: 0 }),
        "{e:?}"
    );
    assert!(!e.to_string().contains("environment"), "{e}");
}

/// Counts what the loop asks of an agent (`explore` through a `Cell`: it takes `&self`) and
/// explores with one fixed action value.
#[derive(Default)]
struct Counting {
    explored: std::cell::Cell<usize>,
    updates: usize,
    action: f32,
    /// The rewards of every minibatch it was updated on.
    rewards: Vec<Vec<f32>>,
}

impl Counting {
    fn exploring(action: f32) -> Self {
        Counting {
            action,
            ..Counting::default()
        }
    }
}

impl veer_rl::Policy for Counting {
    fn act(
        &self,
        _obs: &[f32],
        _deterministic: bool,
        _rng: &mut rand_chacha::ChaCha8Rng,
    ) -> veer_rl::Result<Vec<f32>> {
        Ok(vec![0.0])
    }
}

impl veer_rl::OffPolicyAgent for Counting {
    fn explore(
        &self,
        _obs: &[f32],
        _rng: &mut rand_chacha::ChaCha8Rng,
    ) -> veer_rl::Result<Vec<f32>> {
        self.explored.set(self.explored.get() + 1);
        Ok(vec![self.action])
    }
    fn update(
        &mut self,
        batch: &veer_rl::Batch,
        _rng: &mut rand_chacha::ChaCha8Rng,
    ) -> veer_rl::Result<Vec<(&'static str, f64)>> {
        self.updates += 1;
        self.rewards.push(batch.rewards.clone());
        Ok(Vec::new())
    }
    fn save_model(&self, _dir: &std::path::Path) -> veer_rl::Result<()> {
        Ok(())
    }
    fn load_model(&mut self, _dir: &std::path::Path) -> veer_rl::Result<()> {
        Ok(())
    }
}

/// ToyReach that records the seeds it is reset with.
struct SeedLog(veer_rl::ToyReach, std::rc::Rc<std::cell::RefCell<Vec<u64>>>);

impl veer_rl::Environment for SeedLog {
    type Error = <veer_rl::ToyReach as veer_rl::Environment>::Error;
    fn observation_space(&self) -> &veer_rl::BoxSpace {
        self.0.observation_space()
    }
    fn action_space(&self) -> &veer_rl::BoxSpace {
        self.0.action_space()
    }
    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f32>, Self::Error> {
        self.1.borrow_mut().extend(seed);
        self.0.reset(seed)
    }
    fn step(&mut self, action: &[f32]) -> Result<veer_rl::Step, Self::Error> {
        self.0.step(action)
    }
}

/// Records the steps at which callbacks see evaluations and episodes.
#[derive(Default)]
struct Crossings {
    every_10: Vec<u64>,
    episodes: usize,
    calls: usize,
}

impl veer_rl::Callback for Crossings {
    fn on_step(
        &mut self,
        step: &veer_rl::StepInfo<'_>,
        _run: &veer_rl::TrainerView<'_>,
    ) -> veer_rl::Result<veer_rl::Control> {
        self.calls += 1;
        self.episodes += step.episodes.len();
        if step.crossed(10) {
            self.every_10.push(step.num_timesteps);
        }
        Ok(veer_rl::Control::Continue)
    }
}

/// Stable-Baselines3's schedule for vectorised environments, counted by hand: with 3 copies,
/// `train_freq` 2 iterations, 1 gradient step and `learning_starts` 10, 60 steps are 20
/// iterations; iterations starting below step 10 (0, 3, 6, 9) act at random; updates follow
/// iterations 4, 6, ..., 20 (the first whose count of steps, 12, passes 10): 9 of them. Every
/// reset seed is distinct, the first three are episodes 0, 1, 2 of the run's seed, and
/// callbacks run once per iteration, seeing a multiple of 10 crossed at 12, 21, 30, ...
#[test]
fn vectorised_loop_follows_sb3s_schedule() {
    let seeds = std::rc::Rc::new(std::cell::RefCell::new(Vec::new()));
    let mut envs: Vec<SeedLog> = (0..3)
        .map(|_| {
            let mut toy = veer_rl::ToyReach::default();
            toy.max_steps = 7;
            SeedLog(toy, seeds.clone())
        })
        .collect();
    let config = veer_rl::LoopConfig {
        seed: 5,
        learning_starts: 10,
        batch_size: 4,
        train_freq: 2,
        gradient_steps: 1,
        n_envs: 3,
        buffer_size: 1000,
        log_interval_updates: 0,
        demo_batch_share: None,
        dagger_every: 0,
        reward_scale: 1.0,
    };
    assert_eq!(config.updates_after(60), 9);
    assert!((config.update_to_data_ratio() - 1.0 / 6.0).abs() < 1e-12);
    let mut trainer = veer_rl::OffPolicyTrainer::new(config, 1, 1).unwrap();
    let mut agent = Counting::exploring(0.5);
    let mut cb = Crossings::default();
    let taken = trainer
        .learn_vec(&mut agent, &mut envs, 60, &mut [&mut cb])
        .unwrap();
    assert_eq!(taken, 60);
    assert_eq!(agent.updates, 9);
    assert_eq!(trainer.state.num_updates, 9);
    assert_eq!(agent.explored.get(), 60 - 4 * 3);
    assert_eq!(trainer.buffer.len(), 60);
    assert_eq!(cb.calls, 20);
    assert_eq!(cb.every_10, vec![12, 21, 30, 42, 51, 60]);
    // 20 steps per copy in episodes of 7: 2 ended per copy.
    assert_eq!(cb.episodes, 6);
    assert_eq!(trainer.state.num_episodes, 6);
    let seeds = seeds.borrow();
    let expected: Vec<u64> = (0..3)
        .map(|k| veer_rl::trainer::splitmix64(5 ^ veer_rl::trainer::splitmix64(k)))
        .collect();
    assert_eq!(&seeds[..3], &expected[..]);
    assert_eq!(seeds.len(), 9);
    let distinct: std::collections::BTreeSet<u64> = seeds.iter().copied().collect();
    assert_eq!(distinct.len(), seeds.len());

    // The wrong number of copies is an error, not a panic.
    let mut one = vec![SeedLog(veer_rl::ToyReach::default(), Default::default())];
    let e = trainer
        .learn_vec(&mut agent, &mut one, 90, &mut [])
        .unwrap_err();
    assert!(e.to_string().contains("n_envs"), "{e}");
}

/// The distinct `(obs, action, next_obs)` rows of `buffer`, read by sampling it many times (the
/// buffers here hold a few dozen rows).
fn rows(buffer: &veer_rl::ReplayBuffer) -> Vec<[f32; 3]> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    let b = buffer.sample(4000, &mut rng).unwrap();
    let mut v: Vec<[f32; 3]> = (0..b.len)
        .map(|i| [b.obs[i], b.actions[i], b.next_obs[i]])
        .collect();
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v.dedup();
    v
}

/// DAgger with 2 copies every 3rd iteration: 30 steps are 15 iterations, of which 0, 3, ..., 12
/// label both copies' states, so the 7 demonstration rows grow by 10. Each new row starts where
/// the learner was (a state of the replay buffer), carries the teacher's action (-0.7, where the
/// learner explores with 0.1) and ends where ToyReach's dynamics take that state under it
/// (`x - 0.07`); the learner's own transitions are those of the same run without DAgger.
/// Without a teacher, or without demonstrations, DAgger is a typed error.
#[test]
fn dagger_adds_the_teachers_step_from_the_learners_states() {
    let config = veer_rl::LoopConfig {
        seed: 3,
        learning_starts: 0,
        batch_size: 4,
        train_freq: 1,
        gradient_steps: 1,
        n_envs: 2,
        buffer_size: 1000,
        log_interval_updates: 0,
        demo_batch_share: Some(0.5),
        dagger_every: 3,
        reward_scale: 1.0,
    };
    let toy = || vec![veer_rl::ToyReach::new(7, 0.0); 2];
    let mut teacher = |_: &mut veer_rl::ToyReach, _: &[f32], a: &mut [f32]| {
        a[0] = -0.7;
        Ok(())
    };
    let run = |dagger_every: u64, teacher: &mut veer_rl::Teacher<'_, veer_rl::ToyReach>| {
        let config = veer_rl::LoopConfig {
            dagger_every,
            ..config.clone()
        };
        let mut trainer = veer_rl::OffPolicyTrainer::new(config, 1, 1).unwrap();
        let mut envs = toy();
        trainer
            .collect_demonstrations(&mut envs[0], 1, teacher)
            .unwrap();
        let demos_before = rows(trainer.demos.as_ref().unwrap());
        let mut agent = Counting::exploring(0.1);
        trainer
            .learn_vec_taught(&mut agent, &mut envs, 30, &mut [], teacher)
            .unwrap();
        (trainer, demos_before)
    };
    let (taught, before) = run(3, &mut teacher);
    let (plain, _) = run(0, &mut teacher);
    assert_eq!(before.len(), 7);
    let demos = taught.demos.as_ref().unwrap();
    assert_eq!(demos.len(), 7 + 10);
    let learner = rows(&taught.buffer);
    assert_eq!(learner, rows(&plain.buffer));
    assert_eq!(learner.len(), 30);
    let added: Vec<[f32; 3]> = rows(demos)
        .into_iter()
        .filter(|r| !before.contains(r))
        .collect();
    assert_eq!(added.len(), 10);
    for [x, a, next] in added {
        assert_eq!(a, -0.7);
        assert!(
            (next - (x - 0.07).clamp(-1.0, 1.0)).abs() < 1e-6,
            "{x} -> {next}"
        );
        assert!(
            learner.iter().any(|r| r[0] == x),
            "{x} is not a learner's state"
        );
    }

    // DAgger without a teacher, or before any demonstration, is an error.
    let mut trainer = veer_rl::OffPolicyTrainer::new(config.clone(), 1, 1).unwrap();
    let mut agent = Counting::exploring(0.1);
    let e = trainer
        .learn_vec(&mut agent, &mut toy(), 30, &mut [])
        .unwrap_err();
    assert!(e.to_string().contains("teacher"), "{e}");
    let e = trainer
        .learn_vec_taught(&mut agent, &mut toy(), 30, &mut [], &mut teacher)
        .unwrap_err();
    assert!(e.to_string().contains("demonstrations"), "{e}");
}

/// `reward_scale` multiplies what each update sees, and only that: the same minibatches are
/// drawn, each reward times the scale, while the replay buffer, the episodes' returns and
/// the demonstrations keep the environment's rewards.
#[test]
fn reward_scale_scales_the_updates_rewards_only() {
    let run = |reward_scale: f64| {
        let config = veer_rl::LoopConfig {
            seed: 5,
            learning_starts: 4,
            batch_size: 8,
            train_freq: 1,
            gradient_steps: 1,
            n_envs: 1,
            buffer_size: 1000,
            log_interval_updates: 0,
            demo_batch_share: Some(0.25),
            dagger_every: 0,
            reward_scale,
        };
        let mut trainer = veer_rl::OffPolicyTrainer::new(config, 1, 1).unwrap();
        let mut env = veer_rl::ToyReach::new(7, 0.0);
        let mut teacher = |_: &mut veer_rl::ToyReach, _: &[f32], a: &mut [f32]| {
            a[0] = -0.5;
            Ok(())
        };
        trainer
            .collect_demonstrations(&mut env, 2, &mut teacher)
            .unwrap();
        let mut agent = Counting::exploring(0.3);
        trainer.learn(&mut agent, &mut env, 40, &mut []).unwrap();
        let rewards = |b: &veer_rl::ReplayBuffer| {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
            b.sample(1000, &mut rng).unwrap().rewards
        };
        let kept = (
            rewards(&trainer.buffer),
            rewards(trainer.demos.as_ref().unwrap()),
            trainer.state,
        );
        (agent.rewards, kept)
    };
    let (plain, plain_kept) = run(1.0);
    let (scaled, scaled_kept) = run(0.001);
    assert_eq!(plain.len(), 36);
    assert_eq!(plain.len(), scaled.len());
    assert!(plain.iter().flatten().any(|r| *r != 0.0));
    for (p, s) in plain.iter().zip(&scaled) {
        for (rp, rs) in p.iter().zip(s) {
            assert_eq!(*rs, rp * 0.001f32);
        }
    }
    assert_eq!(plain_kept, scaled_kept);

    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let config = veer_rl::LoopConfig {
            seed: 0,
            learning_starts: 0,
            batch_size: 1,
            train_freq: 1,
            gradient_steps: 1,
            n_envs: 1,
            buffer_size: 10,
            log_interval_updates: 0,
            demo_batch_share: None,
            dagger_every: 0,
            reward_scale: bad,
        };
        let e = veer_rl::OffPolicyTrainer::new(config, 1, 1).unwrap_err();
        assert!(e.to_string().contains("reward_scale"), "{e}");
    }
}
