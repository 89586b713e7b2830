//! Environment speed: paper-mode step, vectorised scaling, reset cost with RRT guidance, the
//! batch of 64 copies with and without guidance.

use std::hint::black_box;
use std::time::Duration;

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use veer_env::{ArmBatch, ArmEnv, ArmEnvConfig, Autoreset, BatchStep, GuidanceMode, VecEnv};
use veer_rl::Environment;

fn actions(n: usize) -> Vec<[f32; 7]> {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    (0..n)
        .map(|_| std::array::from_fn(|_| rng.random_range(-1.0..1.0)))
        .collect()
}

fn step(c: &mut Criterion) {
    let acts = actions(1024);
    let mut g = c.benchmark_group("env_step_paper");
    // Collisions and successes end episodes early; a reset (no guidance) is counted in.
    let mut env = ArmEnv::paper();
    env.reset_episode(Some(0)).unwrap();
    let mut i = 0usize;
    let mut seed = 1;
    g.bench_function("step_in_place", |b| {
        b.iter(|| {
            i = (i + 1) & 1023;
            let (_, term, trunc) = env.step_in_place(black_box(&acts[i])).unwrap();
            if term || trunc {
                seed += 1;
                env.reset_episode(Some(seed)).unwrap();
            }
        })
    });
    g.bench_function("environment_trait_step", |b| {
        b.iter(|| {
            i = (i + 1) & 1023;
            let s = env.step(black_box(&acts[i])).unwrap();
            if s.done() {
                seed += 1;
                env.reset(Some(seed)).unwrap();
            }
            black_box(s.obs);
        })
    });
    g.finish();

    let mut g = c.benchmark_group("vec_env_64_copies");
    for threads in [1, 2] {
        let envs = (0..64).map(|_| ArmEnv::paper()).collect();
        let mut venv = VecEnv::new(envs, threads, 0).unwrap();
        let batch: Vec<Vec<f32>> = acts[..64].iter().map(|a| a.to_vec()).collect();
        g.bench_function(format!("threads_{threads}"), |b| {
            b.iter(|| venv.step(&batch).unwrap())
        });
    }
    g.finish();

    let mut g = c.benchmark_group("reset_with_guidance");
    g.measurement_time(Duration::from_secs(10)).sample_size(30);
    for mode in [
        GuidanceMode::None,
        GuidanceMode::Rrt,
        GuidanceMode::SpaceTime,
    ] {
        let mut env = ArmEnv::new(ArmEnvConfig::paper().with_guidance(mode)).unwrap();
        let mut seed = 0u64;
        g.bench_function(format!("{mode:?}"), |b| {
            b.iter_batched(
                || {
                    seed += 1;
                    seed
                },
                |s| black_box(env.reset_episode(Some(s)).unwrap().len()),
                BatchSize::SmallInput,
            )
        });
    }
    g.finish();

    // Criterion's figure for a guided reset is the mean over the seeds it ran; planning time
    // has a long tail, so print the median and p95 over 200 seeded resets too: each seed's
    // time the least of three resets (the same plan each time; the machine's other work only
    // ever adds to a reset's time), and one reset each of 200 other seeds.
    for mode in [GuidanceMode::Rrt, GuidanceMode::SpaceTime] {
        let mut env = ArmEnv::new(ArmEnvConfig::paper().with_guidance(mode)).unwrap();
        let mut reset_ms = |seed: u64| {
            let t0 = std::time::Instant::now();
            black_box(env.reset_episode(Some(seed)).unwrap().len());
            t0.elapsed().as_secs_f64() * 1e3
        };
        let least: Vec<f64> = (0..200u64)
            .map(|s| {
                (0..3)
                    .map(|_| reset_ms(1_000 + s))
                    .fold(f64::INFINITY, f64::min)
            })
            .collect();
        let once: Vec<f64> = (0..200u64).map(|s| reset_ms(5_000 + s)).collect();
        for (what, mut t) in [("least of 3 resets each", least), ("one reset each", once)] {
            let mean = t.iter().sum::<f64>() / t.len() as f64;
            t.sort_by(f64::total_cmp);
            eprintln!(
                "reset_with_guidance/{mode:?} over 200 seeds ({what}): median {:.2} ms, mean {mean:.2} ms, p95 {:.2} ms, max {:.2} ms",
                t[100], t[190], t[199]
            );
        }
    }
}

/// [`ArmBatch`] of 64 copies on one and on two threads, with and without guidance: one batch
/// step per iteration, the auto-resets of the copies whose episodes end included.
fn batch(c: &mut Criterion) {
    let n = 64;
    let acts: Vec<f32> = actions(64 * n).into_iter().flatten().collect();
    let mut g = c.benchmark_group("arm_batch_64_copies");
    for (mode, threads) in [GuidanceMode::None, GuidanceMode::Rrt]
        .into_iter()
        .flat_map(|m| [(m, 1), (m, 2)])
    {
        let config = ArmEnvConfig::paper().with_guidance(mode);
        let mut batch = ArmBatch::new(&config, n, threads, Autoreset::NextStep).unwrap();
        let (od, ad) = (batch.obs_dim(), batch.act_dim());
        let (mut obs, mut final_obs) = (vec![0.0; n * od], vec![0.0; n * od]);
        let (mut rewards, mut min_d, mut target_d) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        let (mut term, mut trunc, mut success, mut collision) = (
            vec![false; n],
            vec![false; n],
            vec![false; n],
            vec![false; n],
        );
        let seeds: Vec<Option<u64>> = (0..n as u64).map(Some).collect();
        batch.reset(&seeds, &mut obs).unwrap();
        let mut k = 0;
        g.bench_function(format!("{mode:?}/threads_{threads}"), |b| {
            b.iter(|| {
                k = (k + 1) % 64;
                batch
                    .step(
                        &acts[k * n * ad..(k + 1) * n * ad],
                        BatchStep {
                            obs: &mut obs,
                            rewards: &mut rewards,
                            terminated: &mut term,
                            truncated: &mut trunc,
                            final_obs: &mut final_obs,
                            success: &mut success,
                            collision: &mut collision,
                            min_distance_m: &mut min_d,
                            target_distance_m: &mut target_d,
                        },
                    )
                    .unwrap()
            })
        });
    }
    g.finish();
}

criterion_group!(benches, step, batch);
criterion_main!(benches);
