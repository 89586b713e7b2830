//! Nearest-neighbour structures against each other: linear scan vs kd-tree, 7-D joint space,
//! at tree sizes an RRT reaches.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;
use veer_rrt::{ConfigurationSpace, JointSpace, KdTree, LinearScan, NearestNeighbors};

fn bench_nearest(c: &mut Criterion) {
    let space = JointSpace::cube(7, -3.0, 3.0).expect("valid bounds");
    let mut group = c.benchmark_group("nearest_7d");
    for &n in &[32usize, 128, 512, 2048, 8192] {
        let mut rng = ChaCha8Rng::seed_from_u64(n as u64);
        let mut states = vec![0.0; n * 7];
        for s in states.chunks_exact_mut(7) {
            space.sample_uniform(&mut rng, s);
        }
        let mut lin = LinearScan::new();
        let mut kd = KdTree::new();
        for i in 0..n {
            lin.insert(&space, &states, i);
            kd.insert(&space, &states, i);
        }
        let queries: Vec<[f64; 7]> = (0..64)
            .map(|_| {
                let mut q = [0.0; 7];
                space.sample_uniform(&mut rng, &mut q);
                q
            })
            .collect();
        group.bench_with_input(BenchmarkId::new("linear", n), &n, |b, _| {
            let mut i = 0;
            b.iter(|| {
                i = (i + 1) % queries.len();
                black_box(lin.nearest(&space, &states, &queries[i]))
            })
        });
        group.bench_with_input(BenchmarkId::new("kd_tree", n), &n, |b, _| {
            let mut i = 0;
            b.iter(|| {
                i = (i + 1) % queries.len();
                black_box(kd.nearest(&space, &states, &queries[i]))
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench_nearest);
criterion_main!(benches);
