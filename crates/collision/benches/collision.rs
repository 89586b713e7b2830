//! Collision benches: arm vs two spheres (FK included) on the three geometries (fitted hulls, the
//! default; primitives; convex hulls only) against parry's generic dispatch and the
//! `k` crate's FK plus parry, motion checks of a 0.5 rad segment, and self-collision.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Point3;
use parry3d_f64::math::Pose;
use parry3d_f64::query;
use parry3d_f64::shape::Ball;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use veer_collision::{
    ArmChecker, CheckerConfig, ModelGeometry, ModelOptions, RobotCollisionModel, Sphere, convert,
};

const URDF_PATH: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/data/kuka_iiwa_primitives.urdf"
);
const N: usize = 64;

/// The built-in iiwa's checker on one of the three collision geometries.
fn checker_on(geometry: ModelGeometry, self_collision: bool) -> ArmChecker {
    let config = CheckerConfig {
        self_collision,
        model: ModelOptions {
            geometry: Some(geometry),
            ..ModelOptions::default()
        },
        ..CheckerConfig::default()
    };
    ArmChecker::new(veer_kinematics::Robot::kuka_iiwa(), config).unwrap()
}

struct Problem {
    q: Vec<f64>,
    spheres: [Sphere; 2],
}

fn problems(checker: &ArmChecker) -> Vec<Problem> {
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    (0..N)
        .map(|_| {
            let q = checker.robot().sample_q(&mut rng);
            let mut s = || {
                Sphere::new(
                    Point3::new(
                        rng.random_range(-0.9..0.9),
                        rng.random_range(-0.9..0.9),
                        rng.random_range(0.0..1.3),
                    ),
                    rng.random_range(0.05..0.2),
                )
            };
            Problem {
                q,
                spheres: [s(), s()],
            }
        })
        .collect()
}

fn arm_vs_spheres(c: &mut Criterion) {
    let robot = veer_kinematics::Robot::from_urdf_file(URDF_PATH).unwrap();
    let checker = ArmChecker::new(robot.clone(), CheckerConfig::default()).unwrap();
    let ps = problems(&checker);
    let mut scratch = checker.scratch();
    let model = checker.model();
    let mut poses = robot.fk_vec(&ps[0].q).unwrap();

    // The peer: k's FK, then parry's generic contact query per shape (the model's parry shapes).
    let chain = k::Chain::<f64>::from_urdf_file(URDF_PATH).unwrap();
    let nodes: Vec<_> = (1..robot.num_links())
        .map(|i| chain.find(&robot.joints()[i - 1].name).unwrap().clone())
        .collect();
    let shapes: Vec<(usize, Pose, veer_collision::parry::shape::SharedShape)> = model
        .links()
        .iter()
        .enumerate()
        .flat_map(|(l, link)| {
            link.shapes()
                .iter()
                .map(move |s| (l, *s.link_from_parry(), s.parry_shape().clone()))
        })
        .collect();

    let mut g = c.benchmark_group("arm_vs_two_spheres_min_distance");
    let mut i = 0;
    g.bench_function("veer_fast_path_fk_included", |b| {
        b.iter(|| {
            i = (i + 1) % N;
            let p = &ps[i];
            black_box(
                checker
                    .min_signed_distance(black_box(&p.q), &p.spheres, &mut scratch)
                    .unwrap(),
            )
        })
    });
    // The same query on the other two geometries (fitted hulls are the default above).
    for (name, geometry) in [
        ("veer_primitives_fk_included", ModelGeometry::Primitives),
        ("veer_convex_hulls_fk_included", ModelGeometry::ConvexHulls),
    ] {
        let other = checker_on(geometry, true);
        let mut scratch = other.scratch();
        g.bench_function(name, |b| {
            b.iter(|| {
                i = (i + 1) % N;
                let p = &ps[i];
                black_box(
                    other
                        .min_signed_distance(black_box(&p.q), &p.spheres, &mut scratch)
                        .unwrap(),
                )
            })
        });
    }
    g.bench_function("veer_per_sphere_fk_included", |b| {
        let mut out = [0.0; 2];
        b.iter(|| {
            i = (i + 1) % N;
            let p = &ps[i];
            checker
                .per_sphere_min_signed_distance(black_box(&p.q), &p.spheres, &mut scratch, &mut out)
                .unwrap();
            black_box(out)
        })
    });
    g.bench_function("veer_fk_plus_parry_generic", |b| {
        b.iter(|| {
            i = (i + 1) % N;
            let p = &ps[i];
            robot.fk(black_box(&p.q), &mut poses).unwrap();
            let mut best = f64::INFINITY;
            for s in &p.spheres {
                best = best.min(
                    model
                        .closest_parry(&poses, s)
                        .unwrap()
                        .unwrap()
                        .signed_distance_m,
                );
            }
            black_box(best)
        })
    });
    g.bench_function("k_fk_plus_parry_generic", |b| {
        b.iter(|| {
            i = (i + 1) % N;
            let p = &ps[i];
            chain.set_joint_positions_clamped(black_box(&p.q));
            chain.update_transforms();
            let mut world: [Pose; 8] = [Pose::IDENTITY; 8];
            for (l, node) in nodes.iter().enumerate() {
                let t = node.world_transform().unwrap();
                let r = t.rotation.quaternion();
                world[l + 1] = convert::pose_from_parts(
                    [t.translation.x, t.translation.y, t.translation.z],
                    [r.i, r.j, r.k, r.w],
                );
            }
            let mut best = f64::INFINITY;
            for s in &p.spheres {
                let ball = Ball::new(s.radius_m);
                let bp = Pose::from_translation(convert::vec_from_point(&s.center_m));
                for (l, lfp, shape) in &shapes {
                    let pose = world[*l] * *lfp;
                    if let Ok(Some(c)) = query::contact(&pose, shape.as_ref(), &bp, &ball, 1.0e6) {
                        best = best.min(c.dist);
                    }
                }
            }
            black_box(best)
        })
    });
    g.finish();

    let mut g = c.benchmark_group("arm_vs_two_spheres_from_poses");
    for (k, p) in ps.iter().enumerate().take(1) {
        let _ = k;
        robot.fk(&p.q, &mut poses).unwrap();
    }
    g.bench_function("veer_min_signed_distance", |b| {
        b.iter(|| {
            black_box(
                model
                    .min_signed_distance(black_box(&poses), &ps[3].spheres)
                    .unwrap(),
            )
        })
    });
    g.bench_function("veer_in_collision", |b| {
        b.iter(|| {
            black_box(
                model
                    .in_collision(black_box(&poses), &ps[3].spheres, 0.01)
                    .unwrap(),
            )
        })
    });
    g.finish();
}

fn motion(c: &mut Criterion) {
    let checker = ArmChecker::kuka_iiwa();
    let mut scratch = checker.scratch();
    let mut rng = ChaCha8Rng::seed_from_u64(23);
    let spheres = [
        Sphere::new(Point3::new(0.5, 0.3, 0.6), 0.1),
        Sphere::new(Point3::new(-0.4, -0.4, 0.9), 0.1),
    ];
    // Free 0.5 rad segments (inf-norm) on the loosest geometry, so the whole segment is
    // checked on all three.
    let primitives = checker_on(ModelGeometry::Primitives, true);
    let mut segs = Vec::new();
    while segs.len() < 16 {
        let q0 = checker.robot().sample_q(&mut rng);
        let dir: Vec<f64> = (0..7).map(|_| rng.random_range(-1.0..1.0)).collect();
        let m = dir.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let q1: Vec<f64> = q0.iter().zip(&dir).map(|(a, d)| a + 0.5 * d / m).collect();
        if primitives
            .check_motion_discrete(&q0, &q1, &spheres, 1e-3, &mut scratch)
            .unwrap()
            .is_valid()
        {
            segs.push((q0, q1));
        }
    }
    let mut g = c.benchmark_group("motion_check_0_5_rad");
    let mut i = 0;
    g.bench_function("certified_with_self_collision", |b| {
        b.iter(|| {
            i = (i + 1) % segs.len();
            black_box(
                checker
                    .check_motion_certified(&segs[i].0, &segs[i].1, &spheres, &mut scratch)
                    .unwrap(),
            )
        })
    });
    for (name, geometry) in [
        (
            "certified_with_self_collision_primitives",
            ModelGeometry::Primitives,
        ),
        (
            "certified_with_self_collision_convex_hulls",
            ModelGeometry::ConvexHulls,
        ),
    ] {
        let other = checker_on(geometry, true);
        let mut scratch = other.scratch();
        g.bench_function(name, |b| {
            b.iter(|| {
                i = (i + 1) % segs.len();
                black_box(
                    other
                        .check_motion_certified(&segs[i].0, &segs[i].1, &spheres, &mut scratch)
                        .unwrap(),
                )
            })
        });
    }
    let no_self = ArmChecker::new(
        veer_kinematics::Robot::kuka_iiwa(),
        CheckerConfig {
            self_collision: false,
            ..CheckerConfig::default()
        },
    )
    .unwrap();
    let mut scratch2 = no_self.scratch();
    g.bench_function("certified_spheres_only", |b| {
        b.iter(|| {
            i = (i + 1) % segs.len();
            black_box(
                no_self
                    .check_motion_certified(&segs[i].0, &segs[i].1, &spheres, &mut scratch2)
                    .unwrap(),
            )
        })
    });
    g.bench_function("discrete_0_01_rad_spheres_only", |b| {
        b.iter(|| {
            i = (i + 1) % segs.len();
            black_box(
                no_self
                    .check_motion_discrete(&segs[i].0, &segs[i].1, &spheres, 0.01, &mut scratch2)
                    .unwrap(),
            )
        })
    });
    g.bench_function("discrete_0_01_rad_with_self_collision", |b| {
        b.iter(|| {
            i = (i + 1) % segs.len();
            black_box(
                checker
                    .check_motion_discrete(&segs[i].0, &segs[i].1, &spheres, 0.01, &mut scratch)
                    .unwrap(),
            )
        })
    });
    g.finish();
}

fn self_collision(c: &mut Criterion) {
    let checker = ArmChecker::kuka_iiwa();
    let robot = checker.robot();
    let model: &RobotCollisionModel = checker.model();
    let ps = problems(&checker);
    let poses: Vec<_> = ps.iter().map(|p| robot.fk_vec(&p.q).unwrap()).collect();
    let mut g = c.benchmark_group("self_collision_iiwa");
    let mut i = 0;
    g.bench_function("self_collision_first_hit", |b| {
        b.iter(|| {
            i = (i + 1) % N;
            black_box(
                model
                    .self_collision(black_box(&poses[i]), checker.acm(), 0.0)
                    .unwrap(),
            )
        })
    });
    g.bench_function("min_self_distance", |b| {
        b.iter(|| {
            i = (i + 1) % N;
            black_box(
                model
                    .min_self_distance(black_box(&poses[i]), checker.acm())
                    .unwrap(),
            )
        })
    });
    for (name, geometry) in [
        (
            "self_collision_first_hit_primitives",
            ModelGeometry::Primitives,
        ),
        (
            "self_collision_first_hit_convex_hulls",
            ModelGeometry::ConvexHulls,
        ),
    ] {
        let other = checker_on(geometry, true);
        g.bench_function(name, |b| {
            b.iter(|| {
                i = (i + 1) % N;
                black_box(
                    other
                        .model()
                        .self_collision(black_box(&poses[i]), other.acm(), 0.0)
                        .unwrap(),
                )
            })
        });
    }
    g.finish();
}

criterion_group!(benches, arm_vs_spheres, motion, self_collision);
criterion_main!(benches);
