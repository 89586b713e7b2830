//! Inverse kinematics on seeded random reachable targets.

use nalgebra::Point3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use veer_kinematics::{IkConfig, IkTarget, KinematicsError, Robot};

#[test]
fn position_ik_converges_on_1000_reachable_targets() {
    let robot = Robot::kuka_iiwa();
    let ee = robot.last_link();
    let mut rng = ChaCha8Rng::seed_from_u64(2024);
    let config = IkConfig::default();
    let mut converged = 0;
    for _ in 0..1000 {
        let q_true = robot.sample_q(&mut rng);
        let target = Point3::from(robot.fk_vec(&q_true).unwrap()[ee].translation.vector);
        if let Ok(sol) = robot.ik_position(ee, &target, &[0.0; 7], &config, &mut rng) {
            // Re-check independently of the solver's own error.
            let reached = robot.fk_vec(&sol.q).unwrap()[ee].translation.vector;
            assert!(robot.within_limits(&sol.q));
            if (reached - target.coords).norm() <= 1e-3 {
                converged += 1;
            }
        }
    }
    assert!(converged >= 990, "converged {converged} / 1000");
}

#[test]
fn pose_ik_converges() {
    let robot = Robot::kuka_iiwa();
    let ee = robot.last_link();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let mut ok = 0;
    for _ in 0..50 {
        let q_true = robot.sample_q(&mut rng);
        let target = robot.fk_vec(&q_true).unwrap()[ee];
        if let Ok(sol) = robot.ik(
            ee,
            &Point3::origin(),
            &IkTarget::Pose(target),
            &[0.0; 7],
            &IkConfig::default(),
            &mut rng,
        ) {
            let got = robot.fk_vec(&sol.q).unwrap()[ee];
            assert!((got.translation.vector - target.translation.vector).norm() < 1e-3);
            assert!(got.rotation.angle_to(&target.rotation) < 1e-2);
            ok += 1;
        }
    }
    assert!(ok >= 48, "{ok} / 50");
}

#[test]
fn unreachable_and_invalid_targets_are_errors() {
    let robot = Robot::kuka_iiwa();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let config = IkConfig {
        restarts: 5,
        ..IkConfig::default()
    };
    let far = Point3::new(3.0, 0.0, 1.0);
    match robot.ik_position(7, &far, &[0.0; 7], &config, &mut rng) {
        Err(KinematicsError::IkNotConverged {
            best_error_m,
            attempts,
            ..
        }) => {
            assert!(best_error_m > 1.5);
            assert_eq!(attempts, 6);
        }
        other => panic!("expected IkNotConverged, got {other:?}"),
    }
    let nan = Point3::new(f64::NAN, 0.0, 1.0);
    assert!(matches!(
        robot.ik_position(7, &nan, &[0.0; 7], &config, &mut rng),
        Err(KinematicsError::NonFiniteTarget)
    ));
}

#[test]
fn ik_is_deterministic_for_a_seed() {
    let robot = Robot::kuka_iiwa();
    let target = Point3::new(0.4, -0.3, 0.6);
    let solve = || {
        let mut rng = ChaCha8Rng::seed_from_u64(77);
        robot
            .ik_position(
                7,
                &target,
                &[2.0, -1.5, 0.0, 0.0, 0.0, 0.0, 0.0],
                &IkConfig::default(),
                &mut rng,
            )
            .unwrap()
            .q
    };
    assert_eq!(solve(), solve());
}
