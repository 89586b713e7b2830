//! One SAC update at the paper's settings (batch 512, obs 14, act 7, 256x256, fixed alpha 0.1,
//! Adam 5e-5) on CPU, by hand (what training runs) and through candle's autograd in the same
//! group, and the per-step cost of action selection. The PyTorch counterpart is
//! `shared/baselines/sac_update_torch.py bench plain|tuned THREADS`; run both in one sitting.
//! Threads: `VEER_THREADS=1|2` (the matrix products' threads, default 1; results are the same
//! bits at any count). candle's elementwise ops stay on the calling thread.

use std::hint::black_box;

use candle_core::{Device, Tensor};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::Distribution;
use veer_rl::{BoxSpace, OffPolicyAgent, ReplayBuffer};
use veer_sac::{SacConfig, SacNets};

#[global_allocator]
static ALLOC: mimalloc::MiMalloc = mimalloc::MiMalloc;

const OBS: usize = 14;
const ACT: usize = 7;
const BATCH: usize = 512;

/// Floating-point operations of one update that are needed (2 per multiply-add): target actor
/// and both target critics forward on `next_obs`; both critics forward and backward (no input
/// gradient at the first layer); the actor forward and backward (no input gradient at its first
/// layer) through both critics' forward and, for each row, the input gradient of the one critic
/// that gave the minimum, at the action columns only (no critic weight gradients). About
/// 1.08 GFLOP at the paper's settings (1.16 with the input gradient of both critics, all
/// columns, as the autograd update computes it).
fn flops_per_update() -> f64 {
    let h = 256.0;
    let (o, a) = (OBS as f64, ACT as f64);
    let actor = o * h + h * h + h * 2.0 * a;
    let critic = (o + a) * h + h * h + h;
    let target = actor + 2.0 * critic;
    let critic_step = 2.0 * (3.0 * critic - (o + a) * h);
    let actor_step = (3.0 * actor - o * h) + 2.0 * critic + (critic - o * h);
    2.0 * BATCH as f64 * (target + critic_step + actor_step)
}

#[allow(unsafe_code)]
fn bench(c: &mut Criterion) {
    // SAFETY: criterion calls this before the bench spawns any thread of its own.
    unsafe { std::env::set_var("CANDLE_NUM_THREADS", "1") };
    if std::env::var_os("VEER_THREADS").is_none() {
        veer_rl::set_num_threads(1);
    }
    let threads = veer_rl::num_threads();
    let obs_space = BoxSpace::uniform(OBS, f32::NEG_INFINITY, f32::INFINITY).unwrap();
    let act_space = BoxSpace::uniform(ACT, -1.0, 1.0).unwrap();
    let mut nets = SacNets::new(SacConfig::paper(), &obs_space, &act_space, &Device::Cpu).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut buf = ReplayBuffer::new(OBS, ACT, 20_000).unwrap();
    for _ in 0..10_000 {
        let o: Vec<f32> = (0..OBS).map(|_| rng.random_range(-1.0..1.0)).collect();
        let n: Vec<f32> = (0..OBS).map(|_| rng.random_range(-1.0..1.0)).collect();
        let a: Vec<f32> = (0..ACT).map(|_| rng.random_range(-1.0..1.0)).collect();
        buf.push(
            &o,
            &a,
            rng.random_range(-1.0..1.0),
            &n,
            rng.random::<f32>() < 0.02,
        )
        .unwrap();
    }
    let batches: Vec<_> = (0..4)
        .map(|_| buf.sample(BATCH, &mut rng).unwrap())
        .collect();
    let mut g = c.benchmark_group(format!("sac_update_threads_{threads}"));
    g.throughput(Throughput::Elements(1));
    g.sample_size(30);
    let mut i = 0;
    g.bench_function("update_batch512_256x256", |b| {
        b.iter(|| {
            i += 1;
            black_box(nets.update(&batches[i % 4], &mut rng).unwrap());
        })
    });
    // The same update through candle's autograd (the reference the CPU update is tested
    // against): the ratio of the two is what writing the update by hand gained.
    let normal = |rng: &mut ChaCha8Rng| {
        let v: Vec<f32> = (0..BATCH * ACT)
            .map(|_| rand_distr::StandardNormal.sample(rng))
            .collect();
        Tensor::from_vec(v, (BATCH, ACT), &Device::Cpu).unwrap()
    };
    g.bench_function("update_autograd_batch512_256x256", |b| {
        b.iter(|| {
            i += 1;
            let (e1, e2) = (normal(&mut rng), normal(&mut rng));
            black_box(
                nets.update_with_noise_autograd(&batches[i % 4], &e1, &e2)
                    .unwrap(),
            );
        })
    });
    let obs: Vec<f32> = (0..OBS).map(|i| (i as f32 * 0.37).sin()).collect();
    g.bench_function("act_stochastic", |b| {
        b.iter(|| black_box(nets.explore(black_box(&obs), &mut rng).unwrap()))
    });
    g.finish();
    eprintln!("flops per update: {:.3} GFLOP", flops_per_update() * 1e-9);
}

criterion_group!(benches, bench);
criterion_main!(benches);
