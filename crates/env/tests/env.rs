//! The environment's contract: bad input, determinism, each reward equation, termination.

use nalgebra::Vector3;
use veer_env::{
    ArmEnv, ArmEnvConfig, EnvError, ObstacleConfig, Outcome, RewardConfig, SmoothnessNorm,
    direction_reward, obstacle_reward, position_reward, posture_reward, smoothness_reward,
};
use veer_kinematics::Robot;
use veer_rl::{Environment, check_env};

fn quiet() -> ArmEnvConfig {
    let mut c = ArmEnvConfig::paper();
    c.action.noise_std = 0.0;
    c.reward.exploration_std = 0.0;
    c
}

#[test]
fn paper_observation_is_14_d() {
    let mut env = ArmEnv::paper();
    let obs = env.reset(Some(0)).unwrap();
    assert_eq!(obs.len(), 14);
    assert_eq!(env.observation_space().dim(), 14);
    assert_eq!(env.action_space().dim(), 7);
    assert_eq!(&obs[..8], &[0.0; 8]);
    // Obstacles are on their segments.
    let p = env.obstacle_positions_at(0.0);
    assert!((p[0].z - 0.95).abs() < 1e-12 && (p[1].z - 0.70).abs() < 1e-12);
    assert_eq!(obs[8], p[0].x as f32);
}

#[test]
fn bad_actions_are_errors_and_change_nothing() {
    let mut env = ArmEnv::paper();
    env.reset(Some(3)).unwrap();
    env.step(&[0.3; 7]).unwrap();
    let (obs, q, k) = (
        env.observation().to_vec(),
        env.q().to_vec(),
        env.step_index(),
    );
    let info = env.info().clone();
    assert!(matches!(
        env.step(&[0.0; 6]),
        Err(EnvError::ActionLength {
            expected: 7,
            got: 6
        })
    ));
    let mut a = [0.0f32; 7];
    a[2] = f32::NAN;
    assert!(matches!(
        env.step(&a),
        Err(EnvError::NonFiniteAction { index: 2, .. })
    ));
    a[2] = f32::INFINITY;
    assert!(matches!(
        env.step(&a),
        Err(EnvError::NonFiniteAction { .. })
    ));
    assert_eq!(env.observation(), &obs[..]);
    assert_eq!(env.q(), &q[..]);
    assert_eq!(env.step_index(), k);
    assert_eq!(env.info(), &info);
    // The noise stream did not advance either: the next step equals a fresh replay's.
    let next = env.step(&[0.1; 7]).unwrap();
    let mut replay = ArmEnv::paper();
    replay.reset(Some(3)).unwrap();
    replay.step(&[0.3; 7]).unwrap();
    assert_eq!(replay.step(&[0.1; 7]).unwrap().obs, next.obs);
}

#[test]
fn step_before_reset_is_an_error() {
    let mut env = ArmEnv::paper();
    assert!(matches!(env.step(&[0.0; 7]), Err(EnvError::NeedsReset)));
}

#[test]
fn same_seed_and_actions_give_bit_identical_trajectories() {
    let run = |seed| {
        let mut env = ArmEnv::paper();
        let mut out = vec![env.reset(Some(seed)).unwrap()];
        let mut rewards = Vec::new();
        for k in 0..150 {
            let a: Vec<f32> = (0..7).map(|i| ((k * 7 + i) as f32 * 0.37).sin()).collect();
            let s = env.step(&a).unwrap();
            out.push(s.obs.clone());
            rewards.push((s.reward.to_bits(), env.info().terms.exploration.to_bits()));
            if s.done() {
                break;
            }
        }
        (out, rewards)
    };
    assert_eq!(run(11), run(11));
    assert_ne!(run(11).1, run(12).1);
}

#[test]
fn reward_equations_by_hand() {
    let c = RewardConfig::default();
    // Eq. 5.
    assert!((position_reward(&c, 0.5) - 200.0 * (-5.0f64).exp()).abs() < 1e-12);
    assert!((position_reward(&c, 0.2) - (200.0 * (-2.0f64).exp() + 125.0)).abs() < 1e-12);
    assert!((position_reward(&c, 0.1) - (200.0 * (-1.0f64).exp() + 250.0)).abs() < 1e-12);
    assert!((position_reward(&c, 0.0) - (200.0 + 25_000.0)).abs() < 1e-9);
    // Eq. 6: moving straight at a target 1 m away earns 2; 3 m away is clipped to 2 m.
    let x = Vector3::x();
    assert!((direction_reward(&c, &x, &(x * 0.01)) - 2.0).abs() < 1e-12);
    assert!((direction_reward(&c, &(x * 3.0), &(x * 0.01)) - 4.0).abs() < 1e-12);
    assert!((direction_reward(&c, &x, &(-x * 0.01)) + 2.0).abs() < 1e-12);
    assert_eq!(direction_reward(&c, &x, &Vector3::y()), 0.0);
    assert_eq!(direction_reward(&c, &x, &Vector3::zeros()), 0.0);
    // Eq. 7: penetration (negative distance) pays the contact penalty, not less.
    let want = -(1.0 / 1.5 + 1.0) / 50.0;
    assert!((obstacle_reward(&c, &[0.5, -1.0]) - want).abs() < 1e-15);
    assert_eq!(obstacle_reward(&c, &[-0.2]), obstacle_reward(&c, &[0.0]));
    // Eq. 8, both norms.
    assert!((smoothness_reward(&c, &[0.1, -0.2, 0.3]) + 0.6).abs() < 1e-15);
    let l2 = RewardConfig {
        smoothness_norm: SmoothnessNorm::L2,
        ..c.clone()
    };
    assert!((smoothness_reward(&l2, &[0.3, -0.4]) + 0.5).abs() < 1e-15);
    // Eq. 9.
    assert!((posture_reward(&c, &[3.0, 0.0, -4.0]) + 0.05).abs() < 1e-15);
}

#[test]
fn step_terms_match_the_state() {
    let mut c = quiet();
    c.start_q_rad = vec![0.3, 0.5, -0.2, -1.0, 0.1, 0.4, 0.0];
    // Obstacles well away, so that neither step ends the episode.
    for (k, o) in c.obstacles.iter_mut().enumerate() {
        o.start_m = [2.0, 2.0 + k as f64, 1.0];
        o.end_m = [2.0, 2.5 + k as f64, 1.0];
    }
    let mut env = ArmEnv::new(c.clone()).unwrap();
    env.reset(Some(5)).unwrap();
    let s = env.step(&[0.0; 7]).unwrap();
    let i = env.info();
    // No noise, zero action: the arm stays; a_hat is 0.
    assert_eq!(env.q(), &c.start_q_rad[..]);
    assert!(i.a_hat.iter().all(|v| *v == 0.0));
    // End effector by independent FK.
    let robot = Robot::kuka_iiwa();
    let ee = robot
        .link_pose(&c.start_q_rad, "lbr_iiwa_link_7")
        .unwrap()
        .translation
        .vector;
    assert!((Vector3::from(i.ee_m) - ee).norm() < 1e-12);
    let d = (Vector3::from(c.target_m) - ee).norm();
    assert!((i.terms.position - position_reward(&c.reward, d)).abs() < 1e-12);
    assert_eq!(i.terms.direction, 0.0); // the end effector did not move
    assert!((i.terms.posture - posture_reward(&c.reward, &c.start_q_rad)).abs() < 1e-15);
    assert!((i.terms.obstacle - obstacle_reward(&c.reward, &i.obstacle_distances_m)).abs() < 1e-15);
    assert_eq!(i.terms.smoothness, 0.0);
    assert_eq!(i.terms.exploration, 0.0);
    assert!((s.reward - i.terms.total()).abs() < 1e-12);
    // With action 1 on joint 0, joint 0 moves 0.5 rad/s * dt.
    env.step(&[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap();
    assert!((env.q()[0] - (0.3 + 0.5 / 24.0)).abs() < 1e-12);
    assert!((env.info().terms.smoothness + 0.5).abs() < 1e-12);
}

#[test]
fn collision_terminates_with_the_penalty() {
    let mut c = quiet();
    // A sphere clear of the upright arm at reset, driven into its link 4 region at 1 m/s (a
    // still one on the start is rejected by `ArmEnv::new`: every episode would collide).
    c.obstacles = vec![ObstacleConfig {
        radius_m: 0.1,
        start_m: [0.4, 0.0, 0.7],
        end_m: [0.0, 0.0, 0.7],
        speed_mps: 1.0,
        phase: 0.0,
    }];
    c.randomize_phase = false;
    let mut env = ArmEnv::new(c.clone()).unwrap();
    env.reset(Some(0)).unwrap();
    assert!(env.info().min_distance_m > c.collision_margin_m);
    let mut s = env.step(&[0.0; 7]).unwrap();
    while !s.terminated && !s.truncated {
        assert_eq!(env.info().terms.collision, 0.0);
        s = env.step(&[0.0; 7]).unwrap();
    }
    assert!(s.terminated && !s.truncated);
    assert!(env.step_index() < 12);
    assert_eq!(env.outcome(), Outcome::Collision);
    assert_eq!(env.info().terms.collision, c.reward.collision_penalty);
    assert!(env.info().min_distance_m < c.collision_margin_m);
    assert_eq!(env.episode_info()["collision"], 1.0);
    assert!(matches!(env.step(&[0.0; 7]), Err(EnvError::NeedsReset)));
}

#[test]
fn success_terminates_with_the_bonus() {
    let mut c = quiet();
    let robot = Robot::kuka_iiwa();
    let ee = robot
        .link_pose(&[0.0; 7], "lbr_iiwa_link_7")
        .unwrap()
        .translation
        .vector;
    c.target_m = [ee.x + 0.05, ee.y, ee.z];
    let mut env = ArmEnv::new(c.clone()).unwrap();
    env.reset(Some(0)).unwrap();
    let s = env.step(&[0.0; 7]).unwrap();
    assert!(s.terminated);
    assert_eq!(env.outcome(), Outcome::Success);
    assert_eq!(env.info().terms.success, c.reward.success_bonus);
}

#[test]
fn time_limit_truncates_without_terminating() {
    let mut c = quiet();
    c.max_steps = 5;
    c.obstacles.clear();
    let mut env = ArmEnv::new(c).unwrap();
    env.reset(Some(0)).unwrap();
    for k in 1..=5 {
        let s = env.step(&[0.0; 7]).unwrap();
        assert!(!s.terminated);
        assert_eq!(s.truncated, k == 5);
    }
    assert_eq!(env.outcome(), Outcome::Timeout);
    assert_eq!(env.observation()[7], 1.0); // t / t_max
}

#[test]
fn passes_the_environment_checker() {
    let mut env = ArmEnv::paper();
    check_env(&mut env, 1, 3, 400).unwrap();
}

#[test]
fn scenario_files_round_trip_and_reject_unknown_fields() {
    let dir = std::env::temp_dir().join(format!("veer-env-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let c = ArmEnvConfig::paper();
    let toml_path = dir.join("s.toml");
    std::fs::write(&toml_path, toml::to_string(&c).unwrap()).unwrap();
    assert_eq!(ArmEnvConfig::from_file(&toml_path).unwrap(), c);
    let json_path = dir.join("s.json");
    std::fs::write(&json_path, serde_json::to_string(&c).unwrap()).unwrap();
    assert_eq!(ArmEnvConfig::from_file(&json_path).unwrap(), c);
    std::fs::write(&json_path, r#"{"dt_s": 0.05, "bogus": 1}"#).unwrap();
    assert!(matches!(
        ArmEnvConfig::from_file(&json_path),
        Err(EnvError::Scenario { .. })
    ));
    std::fs::write(&json_path, r#"{"dt_s": -1}"#).unwrap();
    assert!(matches!(
        ArmEnvConfig::from_file(&json_path),
        Err(EnvError::InvalidConfig { .. })
    ));
    let partial = dir.join("p.toml");
    std::fs::write(
        &partial,
        "max_steps = 300\n[reward]\nsuccess_bonus = 100.0\n",
    )
    .unwrap();
    let p = ArmEnvConfig::from_file(&partial).unwrap();
    assert_eq!(
        (p.max_steps, p.reward.success_bonus, p.dt_s),
        (300, 100.0, c.dt_s)
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
