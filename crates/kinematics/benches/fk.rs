//! FK of all links and Jacobians of the KUKA iiwa: veer against the `k` crate, in one group.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Isometry3, Matrix6xX, Point3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use veer_kinematics::{IkConfig, PoseLanes, Robot};

const URDF_PATH: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/data/kuka_iiwa_primitives.urdf"
);

fn configurations(robot: &Robot, n: usize) -> Vec<Vec<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    (0..n).map(|_| robot.sample_q(&mut rng)).collect()
}

/// FK of 8 of `qs` per iteration, `L` at a time on vector lanes, as `veer_lanes_{L}`.
fn lanes<const L: usize>(
    g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    robot: &Robot,
    qs: &[Vec<f64>],
) {
    let n = robot.num_links();
    let batches: Vec<Vec<[f64; L]>> = qs
        .chunks_exact(L)
        .map(|c| {
            (0..c[0].len())
                .map(|v| std::array::from_fn(|k| c[k][v]))
                .collect()
        })
        .collect();
    let per_iteration = 8 / L;
    let mut poses = vec![PoseLanes::<L>::IDENTITY; n];
    let mut i = 0;
    g.bench_function(format!("veer_lanes_{L}"), |b| {
        b.iter(|| {
            i = (i + per_iteration) % (batches.len() - per_iteration + 1);
            for q in &batches[i..i + per_iteration] {
                robot.fk_lanes_unchecked(black_box(q), &mut poses, n);
                black_box(&poses);
            }
        })
    });
}

fn fk(c: &mut Criterion) {
    let robot = Robot::from_urdf_file(URDF_PATH).unwrap();
    let qs = configurations(&robot, 64);
    let mut poses = vec![Isometry3::identity(); robot.num_links()];
    let chain = k::Chain::<f64>::from_urdf_file(URDF_PATH).unwrap();

    let mut g = c.benchmark_group("fk_all_links_iiwa");
    let mut i = 0;
    g.bench_function("veer", |b| {
        b.iter(|| {
            i = (i + 1) & 63;
            robot.fk(black_box(&qs[i]), &mut poses).unwrap();
            black_box(&poses);
        })
    });
    g.bench_function("veer_unchecked", |b| {
        b.iter(|| {
            i = (i + 1) & 63;
            robot.fk_unchecked(black_box(&qs[i]), &mut poses);
            black_box(&poses);
        })
    });
    g.bench_function("k", |b| {
        b.iter(|| {
            i = (i + 1) & 63;
            chain.set_joint_positions_clamped(black_box(&qs[i]));
            black_box(chain.update_transforms());
        })
    });
    g.finish();

    // Eight configurations: one at a time, or on 2, 4 or 8 vector lanes.
    let mut g = c.benchmark_group("fk_8_configurations_iiwa");
    g.bench_function("veer_unchecked_one_at_a_time", |b| {
        b.iter(|| {
            i = (i + 8) & 63;
            for q in &qs[i..i + 8] {
                robot.fk_unchecked(black_box(q), &mut poses);
                black_box(&poses);
            }
        })
    });
    lanes::<2>(&mut g, &robot, &qs);
    lanes::<4>(&mut g, &robot, &qs);
    lanes::<8>(&mut g, &robot, &qs);
    g.finish();

    let mut g = c.benchmark_group("jacobian_ee_iiwa");
    let mut jac = Matrix6xX::zeros(7);
    g.bench_function("veer_fk_plus_jacobian", |b| {
        b.iter(|| {
            i = (i + 1) & 63;
            robot.fk(black_box(&qs[i]), &mut poses).unwrap();
            robot
                .jacobian_from_poses(&poses, 7, &Point3::origin(), &mut jac)
                .unwrap();
            black_box(&jac);
        })
    });
    let serial = k::SerialChain::from_end(chain.find("lbr_iiwa_joint_7").unwrap());
    g.bench_function("k_fk_plus_jacobian", |b| {
        b.iter(|| {
            i = (i + 1) & 63;
            serial.set_joint_positions_clamped(black_box(&qs[i]));
            serial.update_transforms();
            black_box(k::jacobian(&serial));
        })
    });
    g.finish();

    let mut g = c.benchmark_group("ik_position_iiwa");
    let targets: Vec<_> = qs
        .iter()
        .map(|q| Point3::from(robot.fk_vec(q).unwrap()[7].translation.vector))
        .collect();
    let config = IkConfig::default();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    g.bench_function("veer_from_zero", |b| {
        b.iter(|| {
            i = (i + 1) & 63;
            black_box(robot.ik_position(7, &targets[i], &[0.0; 7], &config, &mut rng))
        })
    });
    g.finish();
}

criterion_group!(benches, fk);
criterion_main!(benches);
