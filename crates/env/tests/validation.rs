//! Bad scenarios are typed errors naming the field: every numeric field of the config, sizes
//! that allocate, a start in collision, a start the planner cannot leave, a target out of reach.

use veer_env::{
    ArmEnv, ArmEnvConfig, EnvError, GuidanceMode, ObstacleConfig, PlanObstacles, ReferenceKind,
};
use veer_rl::Environment;

type Set = fn(&mut ArmEnvConfig, f64);

/// Every `f64` field, as a scenario file spells it, with a setter.
fn float_fields() -> Vec<(&'static str, Set)> {
    fn o(c: &mut ArmEnvConfig) -> &mut ObstacleConfig {
        &mut c.obstacles[1]
    }
    vec![
        ("start_q_rad", |c, v| c.start_q_rad[3] = v),
        ("target_m", |c, v| c.target_m[2] = v),
        ("obstacles.radius_m", |c, v| o(c).radius_m = v),
        ("obstacles.start_m", |c, v| o(c).start_m[0] = v),
        ("obstacles.end_m", |c, v| o(c).end_m[1] = v),
        ("obstacles.speed_mps", |c, v| o(c).speed_mps = v),
        ("obstacles.phase", |c, v| o(c).phase = v),
        ("dt_s", |c, v| c.dt_s = v),
        ("action.scale", |c, v| c.action.scale = v),
        ("action.noise_std", |c, v| c.action.noise_std = v),
        ("action.radps_per_unit", |c, v| c.action.radps_per_unit = v),
        ("reward.position_weight", |c, v| {
            c.reward.position_weight = v
        }),
        ("reward.position_decay_per_m", |c, v| {
            c.reward.position_decay_per_m = v
        }),
        ("reward.near_numerator_m", |c, v| {
            c.reward.near_numerator_m = v
        }),
        ("reward.near_radius_m", |c, v| c.reward.near_radius_m = v),
        ("reward.min_distance_m", |c, v| c.reward.min_distance_m = v),
        ("reward.shaping_gamma", |c, v| c.reward.shaping_gamma = v),
        ("reward.direction_weight", |c, v| {
            c.reward.direction_weight = v
        }),
        ("reward.direction_clip_m", |c, v| {
            c.reward.direction_clip_m = v
        }),
        ("reward.obstacle_divisor", |c, v| {
            c.reward.obstacle_divisor = v
        }),
        ("reward.smoothness_weight", |c, v| {
            c.reward.smoothness_weight = v
        }),
        ("reward.posture_divisor", |c, v| {
            c.reward.posture_divisor = v
        }),
        ("reward.exploration_std", |c, v| {
            c.reward.exploration_std = v
        }),
        ("reward.collision_penalty", |c, v| {
            c.reward.collision_penalty = v
        }),
        ("reward.success_bonus", |c, v| c.reward.success_bonus = v),
        ("collision_margin_m", |c, v| c.collision_margin_m = v),
        ("success_radius_m", |c, v| c.success_radius_m = v),
        ("guidance.clearance_m", |c, v| c.guidance.clearance_m = v),
        ("guidance.reference_speed_radps", |c, v| {
            c.guidance.reference_speed_radps = v
        }),
        ("guidance.planner.range", |c, v| {
            c.guidance.planner.range = v
        }),
        ("guidance.planner.goal_bias", |c, v| {
            c.guidance.planner.goal_bias = v
        }),
        ("guidance.planner.max_time_s", |c, v| {
            c.guidance.planner.max_time_s = v
        }),
        ("guidance.edge_resolution_rad", |c, v| {
            c.guidance.edge_resolution_rad = v
        }),
        ("guidance.ik.tolerance_m", |c, v| {
            c.guidance.ik.tolerance_m = v
        }),
        ("guidance.ik.tolerance_rad", |c, v| {
            c.guidance.ik.tolerance_rad = v
        }),
        ("guidance.ik.damping", |c, v| c.guidance.ik.damping = v),
        ("guidance.ik.max_step", |c, v| c.guidance.ik.max_step = v),
        ("guidance.ik.orientation_weight_m_per_rad", |c, v| {
            c.guidance.ik.orientation_weight_m_per_rad = v
        }),
        ("guidance.waypoint_spacing_m", |c, v| {
            c.guidance.waypoint_spacing_m = v
        }),
        ("guidance.waypoint_tolerance_m", |c, v| {
            c.guidance.waypoint_tolerance_m = v
        }),
        ("guidance.spacetime_horizon_s", |c, v| {
            c.guidance.spacetime_horizon_s = v
        }),
        ("guidance.replan_lookahead_s", |c, v| {
            c.guidance.replan_lookahead_s = v
        }),
        ("guidance.residual_scale", |c, v| {
            c.guidance.residual_scale = v
        }),
        ("guidance.tracking_gain_per_s", |c, v| {
            c.guidance.tracking_gain_per_s = v
        }),
        ("guidance.goal_radius_m", |c, v| {
            c.guidance.goal_radius_m = v
        }),
        ("guidance.staging_radius_m", |c, v| {
            c.guidance.staging_radius_m = v
        }),
        ("guidance.goal_restart_spread_rad", |c, v| {
            c.guidance.goal_restart_spread_rad = v
        }),
        ("safety.influence_m", |c, v| c.safety.influence_m = v),
        ("safety.gain", |c, v| c.safety.gain = v),
        ("safety.alpha_per_s", |c, v| c.safety.alpha_per_s = v),
        ("safety.buffer_m", |c, v| c.safety.buffer_m = v),
    ]
}

#[track_caller]
fn rejects(c: &ArmEnvConfig, expected: &str) {
    match c.validate() {
        Err(EnvError::InvalidConfig { field, reason }) => {
            assert_eq!(field, expected, "reason: {reason}");
            assert!(!reason.is_empty());
        }
        other => panic!("{expected}: expected InvalidConfig, got {other:?}"),
    }
    // ArmEnv::new validates first.
    assert!(matches!(
        ArmEnv::new(c.clone()),
        Err(EnvError::InvalidConfig { field, .. }) if field == expected
    ));
}

#[test]
fn every_float_field_rejects_nan_and_infinity() {
    assert!(ArmEnvConfig::paper().validate().is_ok());
    for (field, set) in float_fields() {
        for v in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let mut c = ArmEnvConfig::paper();
            set(&mut c, v);
            rejects(&c, field);
        }
    }
}

#[test]
fn out_of_range_values_name_the_field() {
    let cases: Vec<(&str, Set, f64)> = vec![
        ("target_m", |c, v| c.target_m[0] = v, 11.0),
        (
            "obstacles.radius_m",
            |c, v| c.obstacles[0].radius_m = v,
            0.0,
        ),
        (
            "obstacles.start_m",
            |c, v| c.obstacles[0].start_m[2] = v,
            -10.5,
        ),
        (
            "obstacles.speed_mps",
            |c, v| c.obstacles[0].speed_mps = v,
            -0.1,
        ),
        (
            "obstacles.speed_mps",
            |c, v| c.obstacles[0].speed_mps = v,
            11.0,
        ),
        ("obstacles.phase", |c, v| c.obstacles[0].phase = v, 1.0),
        ("obstacles.phase", |c, v| c.obstacles[0].phase = v, -0.25),
        ("dt_s", |c, v| c.dt_s = v, 0.0),
        ("dt_s", |c, v| c.dt_s = v, 1e-300),
        ("action.scale", |c, v| c.action.scale = v, 1e6),
        ("action.scale", |c, v| c.action.scale = v, -0.5),
        ("action.noise_std", |c, v| c.action.noise_std = v, -0.1),
        (
            "action.radps_per_unit",
            |c, v| c.action.radps_per_unit = v,
            0.0,
        ),
        (
            "reward.position_weight",
            |c, v| c.reward.position_weight = v,
            -1.0,
        ),
        (
            "reward.min_distance_m",
            |c, v| c.reward.min_distance_m = v,
            1e-300,
        ),
        (
            "reward.shaping_gamma",
            |c, v| c.reward.shaping_gamma = v,
            1.01,
        ),
        // A negative clip bound made `f64::clamp` panic in the step.
        (
            "reward.direction_clip_m",
            |c, v| c.reward.direction_clip_m = v,
            -1.0,
        ),
        (
            "reward.obstacle_divisor",
            |c, v| c.reward.obstacle_divisor = v,
            1e-300,
        ),
        (
            "reward.posture_divisor",
            |c, v| c.reward.posture_divisor = v,
            0.0,
        ),
        (
            "reward.collision_penalty",
            |c, v| c.reward.collision_penalty = v,
            1000.0,
        ),
        (
            "reward.collision_penalty",
            |c, v| c.reward.collision_penalty = v,
            -1e300,
        ),
        (
            "reward.success_bonus",
            |c, v| c.reward.success_bonus = v,
            -1.0,
        ),
        (
            "reward.success_bonus",
            |c, v| c.reward.success_bonus = v,
            1e300,
        ),
        ("collision_margin_m", |c, v| c.collision_margin_m = v, -0.01),
        ("success_radius_m", |c, v| c.success_radius_m = v, 0.0),
        (
            "guidance.clearance_m",
            |c, v| c.guidance.clearance_m = v,
            -0.01,
        ),
        (
            "guidance.planner.range",
            |c, v| c.guidance.planner.range = v,
            0.0,
        ),
        (
            "guidance.planner.goal_bias",
            |c, v| c.guidance.planner.goal_bias = v,
            1.5,
        ),
        (
            "guidance.planner.max_time_s",
            |c, v| c.guidance.planner.max_time_s = v,
            0.0,
        ),
        (
            "guidance.ik.tolerance_m",
            |c, v| c.guidance.ik.tolerance_m = v,
            0.0,
        ),
        ("guidance.ik.damping", |c, v| c.guidance.ik.damping = v, 0.0),
        (
            "guidance.waypoint_spacing_m",
            |c, v| c.guidance.waypoint_spacing_m = v,
            0.0,
        ),
        (
            "guidance.replan_lookahead_s",
            |c, v| c.guidance.replan_lookahead_s = v,
            -1.0,
        ),
        (
            "guidance.residual_scale",
            |c, v| c.guidance.residual_scale = v,
            -0.5,
        ),
        (
            "guidance.tracking_gain_per_s",
            |c, v| c.guidance.tracking_gain_per_s = v,
            -4.0,
        ),
        (
            "guidance.goal_radius_m",
            |c, v| c.guidance.goal_radius_m = v,
            -0.01,
        ),
        (
            "guidance.staging_radius_m",
            |c, v| c.guidance.staging_radius_m = v,
            -0.2,
        ),
        // arriving at the goal must be a success: the radius stays below the success radius
        (
            "guidance.goal_radius_m",
            |c, v| c.guidance.goal_radius_m = v,
            0.1,
        ),
    ];
    for (field, set, v) in cases {
        let mut c = ArmEnvConfig::paper();
        set(&mut c, v);
        rejects(&c, field);
    }
}

#[test]
fn sizes_that_allocate_or_loop_are_bounded() {
    type SetCount = fn(&mut ArmEnvConfig);
    let cases: Vec<(&str, SetCount)> = vec![
        ("max_steps", |c| c.max_steps = 0),
        ("max_steps", |c| c.max_steps = usize::MAX),
        ("obstacles", |c| {
            c.obstacles = vec![c.obstacles[0].clone(); 65];
        }),
        // 2 m covered by spheres 5e-5 m apart: 40,000 planning spheres.
        ("obstacles.radius_m", |c| c.obstacles[0].radius_m = 1e-4),
        ("guidance.planner.max_iterations", |c| {
            c.guidance.planner.max_iterations = 0
        }),
        ("guidance.planner.max_iterations", |c| {
            c.guidance.planner.max_iterations = u64::MAX
        }),
        ("guidance.shortcut_attempts", |c| {
            c.guidance.shortcut_attempts = usize::MAX
        }),
        ("guidance.ik.max_iterations", |c| {
            c.guidance.ik.max_iterations = 0
        }),
        ("guidance.ik.max_iterations", |c| {
            c.guidance.ik.max_iterations = usize::MAX
        }),
        ("guidance.ik.restarts", |c| {
            c.guidance.ik.restarts = usize::MAX
        }),
        ("guidance.ik_attempts", |c| c.guidance.ik_attempts = 0),
        ("guidance.ik_attempts", |c| {
            c.guidance.ik_attempts = usize::MAX
        }),
        ("guidance.replan_max", |c| {
            c.guidance.replan_max = usize::MAX
        }),
        ("guidance.replan_draws", |c| c.guidance.replan_draws = 0),
        ("guidance.replan_draws", |c| c.guidance.replan_draws = 17),
        ("guidance.spacetime_sooner_goal_checks", |c| {
            c.guidance.spacetime_sooner_goal_checks = 100_001
        }),
    ];
    for (field, set) in cases {
        let mut c = ArmEnvConfig::paper();
        set(&mut c);
        rejects(&c, field);
    }
    // The bounds themselves are accepted.
    let mut c = ArmEnvConfig::paper();
    c.max_steps = 100_000;
    c.obstacles = vec![c.obstacles[0].clone(); 64];
    c.guidance.planner.max_iterations = 1_000_000;
    c.validate().unwrap();
}

#[test]
fn obstacle_errors_say_which_obstacle() {
    let mut c = ArmEnvConfig::paper();
    c.obstacles[1].speed_mps = f64::NAN;
    match c.validate() {
        Err(EnvError::InvalidConfig { field, reason }) => {
            assert_eq!(field, "obstacles.speed_mps");
            assert!(reason.contains("obstacles[1]"), "{reason}");
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn scenario_file_with_nan_or_infinite_reward_is_rejected() {
    let dir = std::env::temp_dir().join(format!("veer-env-validation-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (text, expected) in [
        ("[reward]\nsuccess_bonus = nan\n", "reward.success_bonus"),
        (
            "[reward]\ncollision_penalty = -inf\n",
            "reward.collision_penalty",
        ),
        (
            "[reward]\nposition_weight = inf\n",
            "reward.position_weight",
        ),
        ("[action]\nscale = inf\n", "action.scale"),
        (
            "[guidance.planner]\nmax_time_s = inf\n",
            "guidance.planner.max_time_s",
        ),
        ("[guidance.ik]\ndamping = nan\n", "guidance.ik.damping"),
    ] {
        let path = dir.join("s.toml");
        std::fs::write(&path, text).unwrap();
        match ArmEnvConfig::from_file(&path) {
            Err(EnvError::InvalidConfig { field, .. }) => assert_eq!(field, expected, "{text}"),
            other => panic!("{text}: {other:?}"),
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn every_guidance_mode_of_the_paper_scene_builds() {
    for mode in [
        GuidanceMode::None,
        GuidanceMode::Rrt,
        GuidanceMode::SpaceTime,
        GuidanceMode::Replan,
        GuidanceMode::Residual,
    ] {
        let mut c = ArmEnvConfig::paper().with_guidance(mode);
        ArmEnv::new(c.clone()).unwrap();
        c.guidance.plan_obstacles = PlanObstacles::Snapshot;
        c.guidance.residual_reference = ReferenceKind::SpaceTime;
        ArmEnv::new(c).unwrap();
    }
}

/// A sphere of radius 0.1 m at `centre`, still (`speed_mps = 0`).
fn still(centre: [f64; 3]) -> ObstacleConfig {
    ObstacleConfig {
        radius_m: 0.1,
        start_m: centre,
        end_m: centre,
        speed_mps: 0.0,
        phase: 0.0,
    }
}

#[test]
fn a_static_sphere_on_the_start_is_rejected() {
    let mut c = ArmEnvConfig::paper();
    // Touching the upright arm's link 4 region, at the same place in every episode.
    c.obstacles = vec![c.obstacles[0].clone(), still([0.0, 0.0, 0.7])];
    match ArmEnv::new(c.clone()) {
        Err(e @ EnvError::StartInCollision { obstacle: 1, .. }) => {
            let EnvError::StartInCollision {
                distance_m,
                margin_m,
                ..
            } = e
            else {
                unreachable!()
            };
            assert!(distance_m < margin_m);
        }
        other => panic!("{:?}", other.err()),
    }
    // A moving sphere without a random phase is at its segment start at every reset.
    c.obstacles = vec![ObstacleConfig {
        radius_m: 0.1,
        start_m: [0.0, 0.0, 0.7],
        end_m: [0.6, 0.0, 0.7],
        speed_mps: 0.25,
        phase: 0.0,
    }];
    c.randomize_phase = false;
    assert!(matches!(
        ArmEnv::new(c.clone()),
        Err(EnvError::StartInCollision { obstacle: 0, .. })
    ));
    // ... but with one, most episodes start clear: accepted, and an episode that starts on it
    // collides on its first step and counts as a collision.
    c.randomize_phase = true;
    let mut env = ArmEnv::new(c.clone()).unwrap();
    let mut collided = 0;
    for seed in 0..20 {
        env.reset(Some(seed)).unwrap();
        if env.info().min_distance_m < c.collision_margin_m {
            env.step(&[0.0; 7]).unwrap();
            assert_eq!(env.episode_info()["collision"], 1.0);
            collided += 1;
        }
    }
    assert!(collided > 0 && collided < 20, "{collided}");
    // A sphere shuttling over a few centimetres around the arm covers it in every phase.
    c.obstacles[0].end_m = [0.05, 0.0, 0.7];
    assert!(matches!(
        ArmEnv::new(c.clone()),
        Err(EnvError::StartInCollision { obstacle: 0, .. })
    ));
    // Far away it is fine.
    c.obstacles = vec![still([0.0, 0.6, 0.7])];
    ArmEnv::new(c).unwrap();
}

#[test]
fn a_start_the_planner_cannot_leave_is_rejected_with_guidance() {
    let mut c = ArmEnvConfig::paper();
    // A sphere crossing the upright arm: some phases start in contact, most do not.
    c.obstacles = vec![ObstacleConfig {
        radius_m: 0.08,
        start_m: [-0.6, 0.0, 0.7],
        end_m: [0.6, 0.0, 0.7],
        speed_mps: 0.25,
        phase: 0.0,
    }];
    ArmEnv::new(c.clone()).unwrap();
    // Joint-space plans avoid the whole segment, which covers the start: they would all fail.
    for mode in [GuidanceMode::Rrt, GuidanceMode::Residual] {
        let c = c.clone().with_guidance(mode);
        match ArmEnv::new(c) {
            Err(EnvError::PlanStartBlocked {
                distance_m,
                threshold_m,
                ..
            }) => assert!(distance_m <= threshold_m),
            other => panic!("{mode:?}: {:?}", other.err()),
        }
    }
    // Plans against the obstacles at reset can start in most episodes.
    let mut snap = c.clone().with_guidance(GuidanceMode::Rrt);
    snap.guidance.plan_obstacles = PlanObstacles::Snapshot;
    ArmEnv::new(snap).unwrap();
    ArmEnv::new(c.clone().with_guidance(GuidanceMode::SpaceTime)).unwrap();
    ArmEnv::new(c.clone().with_guidance(GuidanceMode::Replan)).unwrap();
    // A still sphere 2 cm from the arm: clear of the 1 cm margin, inside margin + clearance.
    let robot = veer_kinematics::Robot::kuka_iiwa();
    let model = veer_collision::RobotCollisionModel::from_robot(&robot).unwrap();
    let mut poses = vec![veer_kinematics::nalgebra::Isometry3::identity(); robot.num_links()];
    robot.fk(&[0.0; 7], &mut poses).unwrap();
    let sphere = |x: f64| veer_collision::Sphere::new([x, 0.0, 0.7].into(), 0.1);
    let d0 = model.min_signed_distance(&poses, &[sphere(0.5)]).unwrap();
    let x = 0.5 - (d0 - 0.02);
    let d = model.min_signed_distance(&poses, &[sphere(x)]).unwrap();
    assert!(d > 0.015 && d < 0.025, "{d}");
    let mut c = ArmEnvConfig::paper();
    c.obstacles = vec![still([x, 0.0, 0.7])];
    ArmEnv::new(c.clone()).unwrap();
    for plan_obstacles in [PlanObstacles::Swept, PlanObstacles::Snapshot] {
        let mut c = c.clone().with_guidance(GuidanceMode::Rrt);
        c.guidance.plan_obstacles = plan_obstacles;
        assert!(matches!(
            ArmEnv::new(c),
            Err(EnvError::PlanStartBlocked { .. })
        ));
    }
}

#[test]
fn a_target_out_of_reach_is_rejected() {
    let far = |mode| {
        let mut c = ArmEnvConfig::paper().with_guidance(mode);
        c.target_m = [2.5, 0.0, 0.4];
        c
    };
    match ArmEnv::new(far(GuidanceMode::Rrt)) {
        Err(EnvError::TargetUnreachable {
            field,
            best_error_m,
            required_m,
            ..
        }) => {
            assert_eq!(field, "guidance.ik.tolerance_m");
            assert!(best_error_m > 1.0 && required_m == 1e-4);
        }
        other => panic!("{:?}", other.err()),
    }
    // Without guidance, success would be impossible.
    assert!(matches!(
        ArmEnv::new(far(GuidanceMode::None)),
        Err(EnvError::TargetUnreachable {
            field: "success_radius_m",
            ..
        })
    ));
    // 5 cm above the upright arm's end effector: out of exact reach, which every plan needs, but
    // within the success radius.
    let mut c = ArmEnvConfig::paper();
    c.target_m = [0.0, 0.0, 1.261 + 0.05];
    ArmEnv::new(c.clone()).unwrap();
    assert!(matches!(
        ArmEnv::new(c.with_guidance(GuidanceMode::Rrt)),
        Err(EnvError::TargetUnreachable {
            field: "guidance.ik.tolerance_m",
            ..
        })
    ));
}

#[test]
fn vec_env_seeds_wrap_around() {
    let mut c = ArmEnvConfig::paper();
    c.max_steps = 1;
    let envs = vec![ArmEnv::new(c.clone()).unwrap(), ArmEnv::new(c).unwrap()];
    let mut v = veer_env::VecEnv::new(envs, 1, u64::MAX).unwrap();
    v.step(&[vec![0.0; 7], vec![0.0; 7]]).unwrap();
    assert!(v.truncated().iter().all(|t| *t));
}

#[test]
fn huge_numbers_are_printed_short() {
    for (name, set) in float_fields() {
        let mut c = ArmEnvConfig::paper();
        set(&mut c, 1e300);
        let Err(e) = c.validate() else {
            continue;
        };
        let msg = e.to_string();
        assert!(msg.contains("1e300"), "{name}: {msg}");
        assert!(msg.len() < 300, "{name}: {} characters: {msg}", msg.len());
    }
}
