//! One deterministic action of the main command's actor (obs 14, 256x256, act 7) on one core:
//! candle's forward pass (what the training's networks run) beside `veer_rl::policy`'s
//! candle-free kernel (what `veer eval`, the Python `predict` and an embedding controller
//! run), in one group; and the dynamic scene's actor (obs 41).

use std::hint::black_box;

use candle_core::{Device, Tensor};
use criterion::{Criterion, criterion_group, criterion_main};
use rand::{Rng, SeedableRng};
use veer_rl::BoxSpace;
use veer_rl::policy::{ActorHead, ActorPolicy, Layer};
use veer_sac::{SacConfig, SacNets};

#[global_allocator]
static ALLOC: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// The actor of `nets` as a candle-free policy.
fn policy_of(nets: &SacNets, obs: &BoxSpace, act: &BoxSpace) -> ActorPolicy {
    let layers = nets
        .actor_mlp()
        .layers
        .iter()
        .map(|l| {
            let w = l.weight.as_tensor();
            Layer {
                weight: w.flatten_all().unwrap().to_vec1().unwrap(),
                bias: l.bias.as_tensor().to_vec1().unwrap(),
                in_dim: l.in_dim(),
                out_dim: l.out_dim(),
            }
        })
        .collect();
    ActorPolicy::new(
        "sac",
        ActorHead::MeanLogStd,
        layers,
        obs.clone(),
        act.clone(),
    )
    .unwrap()
}

fn bench(c: &mut Criterion) {
    veer_rl::set_num_threads(1);
    for obs_dim in [14, 41] {
        let (act_dim, device) = (7, Device::Cpu);
        let obs_space = BoxSpace::uniform(obs_dim, -10.0, 10.0).unwrap();
        let act_space = BoxSpace::uniform(act_dim, -1.0, 1.0).unwrap();
        let nets = SacNets::new(SacConfig::paper(), &obs_space, &act_space, &device).unwrap();
        let mut policy = policy_of(&nets, &obs_space, &act_space);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let obs: Vec<f32> = (0..obs_dim).map(|_| rng.random_range(-1.0..1.0)).collect();
        let mut out = vec![0.0f32; act_dim];
        let mut g = c.benchmark_group(format!("actor_action_obs{obs_dim}_256x256"));
        g.bench_function("candle_forward", |b| {
            b.iter(|| {
                let x = Tensor::from_slice(black_box(&obs), (1, obs_dim), &device).unwrap();
                let y = nets.actor_mlp().forward_no_grad(&x).unwrap();
                let a: Vec<f32> = y
                    .narrow(1, 0, act_dim)
                    .unwrap()
                    .tanh()
                    .unwrap()
                    .flatten_all()
                    .unwrap()
                    .to_vec1()
                    .unwrap();
                black_box(a)
            })
        });
        g.bench_function("veer_policy", |b| {
            b.iter(|| {
                policy
                    .act_normalized_into(black_box(&obs), &mut out)
                    .unwrap();
                black_box(&out);
            })
        });
        g.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
