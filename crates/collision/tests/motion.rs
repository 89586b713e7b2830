//! Motion validation: a thin obstacle between two free states, errors, moving obstacles, self-collision.

use nalgebra::{Isometry3, Point3};
use veer_collision::{
    AllowedCollisionMatrix, ArmChecker, BackAndForth, CheckerConfig, CollisionError, MotionStatus,
    ObstacleMotion, RobotCollisionModel, Sphere, SphereObstacle,
};
use veer_kinematics::Robot;

/// Joint 1 sweeps the arm (bent at joint 4) from q0 to q1; a small sphere sits where the
/// forearm passes half-way, so both end states are free but the motion is not.
fn thin_obstacle_scene(checker: &ArmChecker) -> (Vec<f64>, Vec<f64>, Sphere) {
    let q0 = vec![-1.0, 0.6, 0.0, -1.2, 0.0, 0.6, 0.0];
    let mut q1 = q0.clone();
    q1[0] = 1.0;
    let mut mid = q0.clone();
    mid[0] = 0.0;
    // Put a 1 cm sphere just outside the end effector's flange at the middle of the sweep.
    let poses = checker.robot().fk_vec(&mid).unwrap();
    let ee = poses[7] * Point3::new(0.0, 0.0, 0.03);
    (q0, q1, Sphere::new(ee, 0.01))
}

#[test]
fn thin_obstacle_is_caught_by_certified_and_fine_discrete_checks() {
    let checker = ArmChecker::kuka_iiwa();
    let mut scratch = checker.scratch();
    let (q0, q1, s) = thin_obstacle_scene(&checker);
    let spheres = [s];
    assert!(checker.is_valid(&q0, &spheres, &mut scratch).unwrap());
    assert!(checker.is_valid(&q1, &spheres, &mut scratch).unwrap());
    let mut mid = q0.clone();
    mid[0] = 0.0;
    assert!(!checker.is_valid(&mid, &spheres, &mut scratch).unwrap());

    let certified = checker
        .check_motion_certified(&q0, &q1, &spheres, &mut scratch)
        .unwrap();
    assert_eq!(certified.status, MotionStatus::Invalid, "{certified:?}");
    let f = certified.collision_fraction.unwrap();
    assert!(certified.certified_fraction <= f);

    // The sweep is 2 rad; a coarse resolution checks too few states and misses the obstacle,
    // which is why the resolution is an explicit argument.
    let coarse = checker
        .check_motion_discrete(&q0, &q1, &spheres, 0.7, &mut scratch)
        .unwrap();
    assert_eq!(
        coarse.status,
        MotionStatus::Valid,
        "coarse check should miss: {coarse:?}"
    );
    let fine = checker
        .check_motion_discrete(&q0, &q1, &spheres, 0.01, &mut scratch)
        .unwrap();
    assert_eq!(fine.status, MotionStatus::Invalid, "{fine:?}");

    // Without the obstacle every check accepts the motion.
    let free = checker
        .check_motion_certified(&q0, &q1, &[], &mut scratch)
        .unwrap();
    assert!(free.is_valid(), "{free:?}");
}

#[test]
fn certified_check_accepts_free_motion_and_is_sound_against_dense_sampling() {
    let checker = ArmChecker::kuka_iiwa();
    let mut scratch = checker.scratch();
    let spheres = [
        Sphere::new(Point3::new(0.5, 0.3, 0.6), 0.1),
        Sphere::new(Point3::new(-0.4, -0.4, 0.9), 0.12),
    ];
    let mut n_valid = 0;
    let mut n_invalid = 0;
    let mut n_undecided = 0;
    // short motions, then long ones (more of them collide part of the way)
    for k in 0..80 {
        let a = k as f64 * 0.37;
        let step = if k < 40 { 0.5 } else { 1.5 };
        let q0: Vec<f64> = (0..7).map(|j| 0.8 * ((a + j as f64).sin())).collect();
        let q1: Vec<f64> = q0
            .iter()
            .enumerate()
            .map(|(j, v)| v + step * ((a * 1.3 + j as f64).cos()))
            .collect();
        let c = checker
            .check_motion_certified(&q0, &q1, &spheres, &mut scratch)
            .unwrap();
        let dense = checker
            .check_motion_discrete(&q0, &q1, &spheres, 1e-3, &mut scratch)
            .unwrap();
        match c.status {
            MotionStatus::Valid => {
                n_valid += 1;
                assert!(
                    dense.is_valid(),
                    "certified valid but dense sampling collides: {k}"
                );
            }
            MotionStatus::Undecided => n_undecided += 1,
            _ => {
                // the certified prefix is free, the reported state collides
                if c.collision_fraction == Some(0.0) {
                    continue; // the start collides
                }
                n_invalid += 1;
                let f = c.collision_fraction.unwrap();
                let at = |s: f64| -> Vec<f64> {
                    q0.iter().zip(&q1).map(|(a, b)| a + (b - a) * s).collect()
                };
                assert!(
                    !checker.is_valid(&at(f), &spheres, &mut scratch).unwrap(),
                    "{k}"
                );
                assert!(c.certified_fraction <= f, "{k}");
                let prefix = checker
                    .check_motion_discrete(
                        &q0,
                        &at(c.certified_fraction),
                        &spheres,
                        1e-3,
                        &mut scratch,
                    )
                    .unwrap();
                assert!(
                    prefix.is_valid(),
                    "certified prefix collides: {k} {c:?} {prefix:?}"
                );
            }
        }
    }
    assert!(
        n_valid > 5 && n_invalid > 5,
        "{n_valid} valid, {n_invalid} invalid"
    );
    assert_eq!(n_undecided, 0);
}

/// A chain of motions, each starting where the last accepted one ended (a tree grown in steps):
/// reusing the end state's clearances changes no verdict, saves one state per accepted link of
/// the chain, and never applies across a change of spheres.
#[test]
fn chained_motions_reuse_the_end_state_and_keep_their_verdicts() {
    let checker = ArmChecker::kuka_iiwa();
    let spheres = [
        Sphere::new(Point3::new(0.5, 0.3, 0.6), 0.1),
        Sphere::new(Point3::new(-0.4, -0.4, 0.9), 0.12),
    ];
    let mut chained = checker.scratch();
    let mut q0: Vec<f64> = vec![0.3, 0.4, -0.2, -0.9, 0.1, 0.5, 0.0];
    let (mut reused, mut accepted) = (0, 0);
    for k in 0..60 {
        let a = k as f64 * 0.61;
        let q1: Vec<f64> = q0
            .iter()
            .enumerate()
            .map(|(j, v)| (v + 0.4 * (a + 1.7 * j as f64).sin()).clamp(-2.0, 2.0))
            .collect();
        let mut fresh = checker.scratch();
        let want = checker
            .check_motion_certified(&q0, &q1, &spheres, &mut fresh)
            .unwrap();
        let got = checker
            .check_motion_certified(&q0, &q1, &spheres, &mut chained)
            .unwrap();
        assert_eq!(got.status, want.status, "motion {k}");
        assert!(got.states_checked <= want.states_checked, "motion {k}");
        if got.states_checked < want.states_checked {
            reused += 1;
        }
        if got.is_valid() {
            accepted += 1;
            // chained from here on; a rejected motion leaves the tree where it was
            q0 = q1;
        }
    }
    assert!(
        accepted > 10 && reused + 1 >= accepted,
        "{accepted} accepted, {reused} reused"
    );

    // Other spheres: the start is evaluated again (a sphere now covers it: invalid at s = 0).
    let q1 = vec![0.0; 7];
    let mut q_end = q0.clone();
    q_end[0] += 0.01;
    let ok = checker
        .check_motion_certified(&q0, &q_end, &[], &mut chained)
        .unwrap();
    assert!(ok.is_valid());
    let poses = checker.robot().fk_vec(&q_end).unwrap();
    let on_arm = Sphere::new(poses[4] * Point3::origin(), 0.05);
    let blocked = checker
        .check_motion_certified(&q_end, &q1, &[on_arm], &mut chained)
        .unwrap();
    assert_eq!(blocked.status, MotionStatus::Invalid);
    assert_eq!(blocked.collision_fraction, Some(0.0));
}

/// Points of a link's collision shapes (surface and inside, capsules' end caps often), link
/// frame: a thousand per shape from a fixed sequence.
fn points_on_link(link: &veer_collision::CollisionLink) -> Vec<Point3<f64>> {
    use nalgebra::Vector3;
    use veer_collision::ShapeKind;
    let mut seed = 0x9e37_79b9_7f4a_7c15u64;
    let mut uniform = move || {
        seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut out = Vec::new();
    for shape in link.shapes() {
        for _ in 0..1000 {
            let u = Vector3::new(uniform() - 0.5, uniform() - 0.5, uniform() - 0.5);
            let dir = if u.norm() > 1e-9 {
                u.normalize()
            } else {
                Vector3::z()
            };
            // on the surface half of the time
            let depth = if uniform() < 0.5 { 1.0 } else { uniform() };
            let t = match uniform() {
                x if x < 0.33 => 0.0,
                x if x < 0.67 => 1.0,
                _ => uniform(),
            };
            out.push(match shape.kind() {
                ShapeKind::Sphere { center_m, radius_m } => center_m + dir * (*radius_m * depth),
                ShapeKind::Capsule { a_m, b_m, radius_m } => {
                    a_m + (b_m - a_m) * t + dir * (*radius_m * depth)
                }
                ShapeKind::Cylinder {
                    link_from_shape,
                    radius_m,
                    half_length_m,
                } => {
                    let radial = Vector3::new(dir.x, dir.y, 0.0);
                    let radial = if radial.norm() > 1e-9 {
                        radial.normalize()
                    } else {
                        Vector3::x()
                    };
                    let z = if depth == 1.0 && t < 0.3 {
                        *half_length_m
                    } else {
                        half_length_m * (2.0 * t - 1.0)
                    };
                    link_from_shape
                        * (Point3::origin() + radial * (*radius_m * depth) + Vector3::z() * z)
                }
                other => panic!("no sampler for {other:?}"),
            });
        }
    }
    out
}

/// The bound on how far a link moves holds for every point of its shapes along whole motions
/// (the path, not only its end), and it is tight where it can be: a link turned by its own
/// joint alone moves its farthest point exactly as fast as the bound says.
#[test]
fn displacement_bound_dominates_actual_motion() {
    let checker = ArmChecker::kuka_iiwa();
    let robot = checker.robot();
    let model = checker.model();
    let points: Vec<Vec<Point3<f64>>> = model.links().iter().map(points_on_link).collect();
    for k in 0..20 {
        let q0: Vec<f64> = (0..7)
            .map(|j| ((k * 7 + j) as f64 * 0.77).sin() * 2.0)
            .collect();
        let dq: Vec<f64> = (0..7)
            .map(|j| ((k * 3 + j) as f64 * 1.31).cos() * 0.8)
            .collect();
        // path length of each point, over 50 steps of the straight joint-space segment
        let steps = 50;
        let poses: Vec<Vec<Isometry3<f64>>> = (0..=steps)
            .map(|i| {
                let s = i as f64 / steps as f64;
                let q: Vec<f64> = q0.iter().zip(&dq).map(|(a, d)| a + s * d).collect();
                robot.fk_vec(&q).unwrap()
            })
            .collect();
        for (l, pts) in points.iter().enumerate() {
            let bound = checker.displacement_bound_m(l, &dq).unwrap();
            for x in pts.iter().step_by(5) {
                let travelled: f64 = poses
                    .windows(2)
                    .map(|w| (w[1][l] * x - w[0][l] * x).norm())
                    .sum();
                assert!(
                    travelled <= bound + 1e-12,
                    "link {l}: {travelled} > {bound}"
                );
            }
        }
    }
    // Tight for a link turned by its parent joint alone (links 1..=7 of the iiwa, joint l - 1):
    // the fastest sampled point reaches within 3 % of the bound (and passes it only by the
    // rounding of a 1e-6 rad finite difference).
    let q = [0.3, -0.4, 0.5, -1.0, 0.2, 0.7, -0.1];
    let p0 = robot.fk_vec(&q).unwrap();
    for l in 1..8 {
        let mut e = [0.0; 7];
        e[l - 1] = 1e-6;
        let mut q1 = q;
        q1[l - 1] += 1e-6;
        let p1 = robot.fk_vec(&q1).unwrap();
        let fastest = points[l]
            .iter()
            .map(|x| (p1[l] * x - p0[l] * x).norm())
            .fold(0.0, f64::max);
        let bound = checker.displacement_bound_m(l, &e).unwrap();
        assert!(
            fastest <= bound * (1.0 + 1e-6) && fastest >= 0.97 * bound,
            "link {l}: fastest point {fastest:e}, bound {bound:e}"
        );
    }
}

#[test]
fn bad_inputs_are_errors() {
    let checker = ArmChecker::kuka_iiwa();
    let mut scratch = checker.scratch();
    let q = [0.0; 7];
    let bad = [Sphere::new(Point3::new(0.5, 0.0, 0.5), -0.1)];
    assert!(matches!(
        checker.min_signed_distance(&q, &bad, &mut scratch),
        Err(CollisionError::InvalidSphere { .. })
    ));
    let nan_sphere = [Sphere::new(Point3::new(f64::NAN, 0.0, 0.5), 0.1)];
    assert!(checker.is_valid(&q, &nan_sphere, &mut scratch).is_err());
    let nan_q = [0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0];
    assert!(checker.is_valid(&nan_q, &[], &mut scratch).is_err());
    assert!(checker.is_valid(&q[..6], &[], &mut scratch).is_err());
    assert!(
        checker
            .check_motion_discrete(&q, &q, &[], 0.0, &mut scratch)
            .is_err()
    );
    assert!(
        checker
            .check_motion_discrete(&q, &q, &[], f64::NAN, &mut scratch)
            .is_err()
    );

    let model = checker.model();
    let mut poses = checker.robot().fk_vec(&q).unwrap();
    poses[3].translation.vector.x = f64::NAN;
    let s = Sphere::new(Point3::new(0.5, 0.0, 0.5), 0.1);
    assert!(matches!(
        model.min_signed_distance(&poses, &[s]),
        Err(CollisionError::NonFinitePose { link: 3 })
    ));
    assert!(model.link_signed_distance(&poses[..3], 0, &s).is_err());
    let poses = checker.robot().fk_vec(&q).unwrap();
    assert!(matches!(
        model.link_signed_distance(&poses, 99, &s),
        Err(CollisionError::LinkOutOfRange { .. })
    ));
    let mut acm = AllowedCollisionMatrix::adjacent(checker.robot());
    assert!(matches!(
        acm.allow(model, "lbr_iiwa_link_1", "no_such_link"),
        Err(CollisionError::UnknownLink(_))
    ));
    let mut c2 = ArmChecker::kuka_iiwa();
    assert!(c2.allow("nope", "lbr_iiwa_link_1").is_err());
    assert!(c2.set_acm(AllowedCollisionMatrix::none(3)).is_err());
    assert!(
        ArmChecker::new(
            Robot::kuka_iiwa(),
            CheckerConfig {
                margin_m: f64::NAN,
                ..Default::default()
            }
        )
        .is_err()
    );
}

#[test]
fn iiwa_default_self_collision_matrix() {
    let robot = Robot::kuka_iiwa();
    let model = RobotCollisionModel::from_robot(&robot).unwrap();
    let poses = robot.fk_vec(&[0.0; 7]).unwrap();
    // Adjacent pairs overlap (fixtures README), so the empty matrix reports a collision at q = 0.
    let none = AllowedCollisionMatrix::none(8);
    let hit = model.self_collision(&poses, &none, 0.0).unwrap().unwrap();
    assert_eq!(hit.link_b, hit.link_a + 1, "{hit:?}");
    // With adjacent pairs allowed, q = 0 is free.
    let acm = AllowedCollisionMatrix::adjacent(&robot);
    assert!(model.self_collision(&poses, &acm, 0.0).unwrap().is_none());
    let min = model.min_self_distance(&poses, &acm).unwrap().unwrap();
    eprintln!("min self distance at q=0: {min:?}");
    assert!(min.signed_distance_m > 0.0);
    let checker = ArmChecker::kuka_iiwa();
    let mut scratch = checker.scratch();
    assert!(checker.is_valid(&[0.0; 7], &[], &mut scratch).unwrap());
    // Folding the arm onto itself collides.
    let folded = [0.0, 1.5, 0.0, 2.0, 0.0, 2.0, 0.0];
    assert!(!checker.is_valid(&folded, &[], &mut scratch).unwrap());
    let mut acm2 = acm.clone();
    acm2.disallow(&model, "lbr_iiwa_link_0", "lbr_iiwa_link_1")
        .unwrap();
    assert!(model.self_collision(&poses, &acm2, 0.0).unwrap().is_some());
}

#[test]
fn back_and_forth_motion() {
    let m = BackAndForth {
        start_m: Point3::new(0.0, 0.0, 0.0),
        end_m: Point3::new(1.0, 0.0, 0.0),
        speed_mps: 0.5,
        phase: 0.0,
    };
    m.validate().unwrap();
    assert_eq!(m.period_s(), 4.0);
    assert!((m.position_at(0.0) - Point3::origin()).norm() < 1e-12);
    assert!((m.position_at(1.0).x - 0.5).abs() < 1e-12);
    assert!((m.position_at(2.0).x - 1.0).abs() < 1e-12);
    assert!((m.position_at(3.0).x - 0.5).abs() < 1e-12);
    assert!((m.position_at(4.0).x).abs() < 1e-12);
    assert!((m.position_at(-1.0).x - 0.5).abs() < 1e-12);
    let half = BackAndForth { phase: 0.5, ..m };
    assert!((half.position_at(0.0).x - 1.0).abs() < 1e-12);
    // Swept segments, including turning points.
    let (a, b) = m.swept_segment(0.5, 1.0);
    assert!((a.x - 0.25).abs() < 1e-12 && (b.x - 0.5).abs() < 1e-12);
    let (a, b) = m.swept_segment(1.5, 2.5);
    assert!((a.x - 0.75).abs() < 1e-12 && (b.x - 1.0).abs() < 1e-12);
    let (a, b) = m.swept_segment(3.5, 4.5);
    assert!(a.x.abs() < 1e-12 && (b.x - 0.25).abs() < 1e-12);
    let (a, b) = m.swept_segment(0.0, 10.0);
    assert!(a.x.abs() < 1e-12 && (b.x - 1.0).abs() < 1e-12);
    // Sampling agrees with the swept segment.
    for k in 0..200 {
        let t0 = k as f64 * 0.173;
        let t1 = t0 + 0.9;
        let (a, b) = m.swept_segment(t0, t1);
        for i in 0..=50 {
            let x = m.position_at(t0 + (t1 - t0) * i as f64 / 50.0).x;
            assert!(x >= a.x - 1e-12 && x <= b.x + 1e-12);
        }
    }
    let ob = SphereObstacle::back_and_forth(0.1, m.start_m, m.end_m, m.speed_mps, 0.25);
    let s = ob.sphere_at(0.0);
    assert!((s.center_m.x - 0.5).abs() < 1e-12 && s.radius_m == 0.1);
    let sw = ob.swept_sphere(0.0, 1.0);
    assert!((sw.center_m.x - 0.75).abs() < 1e-12 && (sw.radius_m - 0.35).abs() < 1e-12);
    let json = serde_json::to_string(&ob).unwrap();
    let back: SphereObstacle = serde_json::from_str(&json).unwrap();
    assert_eq!(back, ob);
    // A custom motion through the trait.
    struct Circle;
    impl ObstacleMotion for Circle {
        fn position_at(&self, t_s: f64) -> Point3<f64> {
            Point3::new(t_s.cos(), t_s.sin(), 0.0)
        }
        fn max_speed_mps(&self) -> f64 {
            1.0
        }
    }
    let c = SphereObstacle::new(0.05, Circle);
    let sw = c.swept_sphere(0.0, 0.2);
    assert!((sw.radius_m - 0.15).abs() < 1e-12);
    let _ = Isometry3::<f64>::identity();
}
