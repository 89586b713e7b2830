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
    let n = robot.num_links();
    g.bench_function("veer_unchecked_one_at_a_time", |b| {
        b.iter(|| {
            i = (i + 8) & 63;
            for q in &qs[i..i + 8] {
                robot.fk_unchecked(black_box(q), &mut poses);
                black_box(&poses);
            }
        })
    });
    fn lanes<const L: usize>(qs: &[Vec<f64>]) -> Vec<[f64; L]> {
        (0..qs[0].len())
            .map(|v| std::array::from_fn(|k| qs[k][v]))
            .collect()
    }
    let q2: Vec<Vec<[f64; 2]>> = (0..32).map(|k| lanes::<2>(&qs[2 * k..])).collect();
    let q4: Vec<Vec<[f64; 4]>> = (0..16).map(|k| lanes::<4>(&qs[4 * k..])).collect();
    let q8: Vec<Vec<[f64; 8]>> = (0..8).map(|k| lanes::<8>(&qs[8 * k..])).collect();
    let mut p2 = vec![PoseLanes::<2>::IDENTITY; n];
    let mut p4 = vec![PoseLanes::<4>::IDENTITY; n];
    let mut p8 = vec![PoseLanes::<8>::IDENTITY; n];
    g.bench_function("veer_lanes_2", |b| {
        b.iter(|| {
            i = (i + 4) & 31;
            for q in &q2[i..i + 4] {
                robot.fk_lanes_unchecked(black_box(q), &mut p2, n);
                black_box(&p2);
            }
        })
    });
    g.bench_function("veer_lanes_4", |b| {
        b.iter(|| {
            i = (i + 2) & 15;
            for q in &q4[i..i + 2] {
                robot.fk_lanes_unchecked(black_box(q), &mut p4, n);
                black_box(&p4);
            }
        })
    });
    g.bench_function("veer_lanes_8", |b| {
        b.iter(|| {
            i = (i + 1) & 7;
            robot.fk_lanes_unchecked(black_box(&q8[i]), &mut p8, n);
            black_box(&p8);
        })
    });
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
