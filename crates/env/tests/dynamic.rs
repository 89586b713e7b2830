//! The `dynamic` family: scenes drawn fairly from the episode's seed, an observation of what a
//! policy needs, planners that see only the present, and a scene planning once cannot solve.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use veer_env::{
    ArmEnv, ArmEnvConfig, EnvError, GuidanceMode, ObservationMode, ObstacleMotion, PlanObstacles,
    Prediction, SafetyConfig, SafetyKind, SceneFamily, ScriptedPolicy, SphereMotion,
};
use veer_kinematics::nalgebra::Point3;

fn dynamic(mode: GuidanceMode) -> ArmEnv {
    ArmEnv::new(ArmEnvConfig::dynamic().with_guidance(mode)).unwrap()
}

fn inside(p: &Point3<f64>, lo: &[f64; 3], hi: &[f64; 3]) -> bool {
    (0..3).all(|k| p[k] >= lo[k] - 1e-12 && p[k] <= hi[k] + 1e-12)
}

#[test]
fn scenes_are_drawn_fairly_from_the_seed() {
    let f = SceneFamily::default();
    let mut env = dynamic(GuidanceMode::None);
    let start_ee = {
        env.reset_episode(Some(0)).unwrap();
        env.ee_m()
    };
    let mut counts = [0usize; 5];
    for seed in 0..100u64 {
        env.reset_episode(Some(seed)).unwrap();
        assert!(env.summary().scene_ok, "seed {seed}");
        let target = Point3::from(env.target_m());
        assert!(
            inside(&target, &f.target_min_m, &f.target_max_m),
            "{target}"
        );
        assert!((env.target_m() - start_ee).norm() >= f.min_target_distance_m);
        // reachable: an inverse-kinematics solution of our own within the success radius
        let robot = env.robot();
        let ik = robot.ik_position(
            env.ee_link(),
            &target,
            env.q(),
            &veer_kinematics::IkConfig::default(),
            &mut ChaCha8Rng::seed_from_u64(seed),
        );
        assert!(ik.is_ok(), "seed {seed}: {target} unreachable");
        let n = env.obstacles().len();
        assert!((f.spheres[0]..=f.spheres[1]).contains(&n));
        counts[n] += 1;
        for (&d, (r, m)) in env.info().obstacle_distances_m.iter().zip(env.obstacles()) {
            assert!((f.radius_m[0]..=f.radius_m[1]).contains(r));
            assert!(
                d >= env.config().collision_margin_m + f.start_clearance_m,
                "{d}"
            );
            let SphereMotion::Waypoints(w) = m else {
                panic!("a family sphere moves between waypoints")
            };
            assert!(
                w.points_m
                    .iter()
                    .all(|p| inside(p, &f.sphere_min_m, &f.sphere_max_m))
            );
            let speed = m.max_speed_mps();
            assert!((f.speed_mps[0] - 1e-9..=f.speed_mps[1] + 1e-9).contains(&speed));
            assert!(
                *w.times_s.last().unwrap() >= 300.0 / 24.0,
                "the path covers the episode"
            );
            // it turns: not a constant-velocity path
            assert!(w.points_m.len() > 2);
        }
    }
    assert!(counts[1..].iter().all(|&c| c > 10), "{counts:?}");
    // the same seed draws the same scene; another seed another
    env.reset_episode(Some(7)).unwrap();
    let a = (env.target_m(), env.obstacles().to_vec());
    env.reset_episode(Some(8)).unwrap();
    assert_ne!(a.0, env.target_m());
    env.reset_episode(Some(7)).unwrap();
    assert_eq!(a, (env.target_m(), env.obstacles().to_vec()));
}

#[test]
fn the_observation_holds_the_target_the_reference_and_the_nearest_spheres_first() {
    let mut env = dynamic(GuidanceMode::Rrt);
    let slots = ArmEnvConfig::dynamic().sphere_slots();
    assert_eq!(slots, 4);
    assert_eq!(
        veer_env::Environment::observation_space(&env).dim(),
        7 + 3 + 3 + 7 * slots
    );
    for seed in 0..20u64 {
        env.reset_episode(Some(seed)).unwrap();
        for _ in 0..10 {
            env.step_in_place(&[0.1; 7]).unwrap();
            if env.outcome() != veer_env::Outcome::Running {
                break;
            }
        }
        let o = env.observation().to_vec();
        let t = env.target_m();
        assert_eq!(&o[7..10], &[t.x as f32, t.y as f32, t.z as f32]);
        let k = env.step_index() + 1;
        let next = match env.reference() {
            Some(r) if k < r.end_step() => r.ee_at(k),
            _ => t,
        };
        assert_eq!(&o[10..13], &[next.x as f32, next.y as f32, next.z as f32]);
        let d = &env.info().obstacle_distances_m;
        let n = d.len();
        let mut sorted: Vec<usize> = (0..n).collect();
        sorted.sort_by(|&a, &b| d[a].total_cmp(&d[b]));
        let time = env.time_s();
        for slot in 0..slots {
            let s = &o[13 + 7 * slot..13 + 7 * (slot + 1)];
            if slot >= n {
                assert_eq!(s, &[0.0; 7]);
                continue;
            }
            let (_, m) = &env.obstacles()[sorted[slot]];
            let (c, v) = (m.position_at(time), m.velocity_at(time));
            assert_eq!(s[0], 1.0);
            assert_eq!(&s[1..4], &[c.x as f32, c.y as f32, c.z as f32]);
            assert_eq!(&s[4..7], &[v.x as f32, v.y as f32, v.z as f32]);
        }
    }
}

/// The `dynamic_command` observation is the `dynamic` one followed by the tracker's command:
/// with a zero residual and no action noise, the joints move by that command over the step.
#[test]
fn the_command_observation_adds_what_a_zero_residual_executes() {
    let config = |observation| {
        let mut c = ArmEnvConfig::dynamic().with_guidance(GuidanceMode::Residual);
        c.observation = observation;
        c.action.noise_std = 0.0;
        c
    };
    let mut plain = ArmEnv::new(config(ObservationMode::Dynamic)).unwrap();
    let mut with = ArmEnv::new(config(ObservationMode::DynamicCommand)).unwrap();
    let n = veer_env::Environment::observation_space(&plain).dim();
    assert_eq!(veer_env::Environment::observation_space(&with).dim(), n + 7);
    let fields: usize = with.observation_fields().iter().map(|f| f.len).sum();
    assert_eq!(fields, n + 7);
    let dt = with.config().dt_s;
    let mut moved = 0;
    for seed in 0..5u64 {
        plain.reset_episode(Some(seed)).unwrap();
        with.reset_episode(Some(seed)).unwrap();
        for _ in 0..40 {
            let o = with.observation().to_vec();
            assert_eq!(&o[..n], plain.observation(), "seed {seed}");
            let q0 = with.q().to_vec();
            with.step_in_place(&[0.0; 7]).unwrap();
            plain.step_in_place(&[0.0; 7]).unwrap();
            for (j, (q1, q0)) in with.q().iter().zip(&q0).enumerate() {
                let v = (q1 - q0) / dt;
                assert!(
                    (v - o[n + j] as f64).abs() < 1e-5,
                    "seed {seed}, joint {j}: {v} vs {}",
                    o[n + j]
                );
                moved += usize::from(o[n + j].abs() > 1e-3);
            }
            if with.outcome() != veer_env::Outcome::Running {
                break;
            }
        }
    }
    assert!(moved > 100, "the tracker commanded motion: {moved}");
}

#[test]
fn planners_may_know_only_the_present() {
    let bad = |edit: fn(&mut ArmEnvConfig), field: &str| {
        let mut c = ArmEnvConfig::dynamic().with_guidance(GuidanceMode::Rrt);
        edit(&mut c);
        match c.validate() {
            Err(EnvError::InvalidConfig { field: f, .. }) => assert_eq!(f, field),
            other => panic!("{field}: {other:?}"),
        }
    };
    bad(
        |c| c.guidance.prediction = Prediction::Known,
        "guidance.prediction",
    );
    bad(
        |c| c.guidance.plan_obstacles = PlanObstacles::Swept,
        "guidance.plan_obstacles",
    );
    bad(|c| c.observation = ObservationMode::Paper, "observation");
    bad(
        |c| c.family.as_mut().unwrap().spheres = [3, 2],
        "family.spheres",
    );
    bad(
        |c| c.family.as_mut().unwrap().target_min_m = [1.0, 0.0, 0.0],
        "family.target_min_m",
    );
}

#[test]
fn the_reference_is_re_planned_from_the_present_every_period() {
    let mut env = dynamic(GuidanceMode::Rrt);
    env.reset_episode(Some(3)).unwrap();
    let period = (0.25f64 * 24.0).round() as usize;
    let mut last = None;
    for k in 1..=4 * period {
        env.step_in_place(&[0.0; 7]).unwrap();
        if env.outcome() != veer_env::Outcome::Running {
            break;
        }
        if k % period == 0 {
            // a fresh plan starts where the arm is now
            let r = env.reference().expect("a plan");
            let at = r.q_at(k);
            let q = env.q();
            assert!(
                at.iter().zip(q).all(|(a, b)| (a - b).abs() < 1e-9),
                "step {k}"
            );
            last = Some(k);
        }
    }
    assert!(env.summary().replans >= 3, "{:?}", env.summary());
    assert!(last.is_some());
}

/// With `replan_keep_valid`, a due re-plan either keeps the reference it had (while it stays
/// clear) or starts a fresh one where the arm is now; both happen, and only fresh plans count.
#[test]
fn a_valid_reference_is_kept_and_a_blocked_one_re_planned() {
    let mut c = ArmEnvConfig::dynamic().with_guidance(GuidanceMode::Rrt);
    c.guidance.replan_period_s = 0.25;
    c.guidance.replan_keep_valid = true;
    let mut env = ArmEnv::new(c).unwrap();
    let period = (0.25f64 * 24.0).round() as usize;
    let (mut kept, mut fresh) = (0, 0);
    for seed in 0..10u64 {
        env.reset_episode(Some(seed)).unwrap();
        for k in 1..=200 {
            let before = env.reference().cloned();
            let (replans, failures) = (env.summary().replans, env.summary().replan_failures);
            env.step_in_place(&[0.0; 7]).unwrap();
            if env.outcome() != veer_env::Outcome::Running {
                break;
            }
            if k % period != 0 {
                continue;
            }
            let Some(r) = env.reference() else {
                continue;
            };
            let starts_here = r
                .q_at(k)
                .iter()
                .zip(env.q())
                .all(|(a, b)| (a - b).abs() < 1e-9);
            if before.as_ref() == Some(r) {
                // kept, or a re-plan that failed (and keeps the reference)
                let failed = env.summary().replan_failures > failures;
                assert!(
                    failed || env.summary().replans == replans,
                    "seed {seed}, step {k}"
                );
                kept += usize::from(!failed);
            } else {
                fresh += 1;
                assert!(
                    starts_here,
                    "seed {seed}, step {k}: a new plan starts at the arm"
                );
            }
        }
    }
    assert!(kept > 10 && fresh > 10, "kept {kept}, fresh {fresh}");
}

/// Counts, over the family's first episodes tracked behind the barrier with space-time
/// re-plans every period, the due re-plans that found a plan and kept the reference, and those
/// that replaced it; checks that a kept reference has the arm within 0.05 rad of it and that a
/// new one starts at the arm.
fn kept_and_replaced(keep_earlier: bool) -> (usize, usize) {
    let mut c = ArmEnvConfig::dynamic().with_guidance(GuidanceMode::SpaceTime);
    c.guidance.replan_period_s = 0.25;
    c.guidance.replan_keep_earlier = keep_earlier;
    let mut env = ArmEnv::new(c).unwrap();
    let policy = ScriptedPolicy::SafeReference(SafetyConfig {
        kind: SafetyKind::Cbf,
        ..SafetyConfig::default()
    });
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut a = [0.0f32; 7];
    let (mut kept, mut replaced) = (0, 0);
    for seed in 0..6u64 {
        env.reset_episode(Some(seed)).unwrap();
        for k in 1.. {
            let before = env.reference().cloned();
            let (replans, failures) = (env.summary().replans, env.summary().replan_failures);
            policy.act(&mut env, &mut rng, &mut a).unwrap();
            let (_, term, trunc) = env.step_in_place(&a).unwrap();
            if term || trunc {
                break;
            }
            let found =
                env.summary().replans > replans && env.summary().replan_failures == failures;
            let (Some(r), true) = (env.reference(), found) else {
                continue;
            };
            let gap = r
                .q_at(k)
                .iter()
                .zip(env.q())
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            if before.as_ref() == Some(r) {
                kept += 1;
                assert!(gap <= 0.05, "seed {seed}, step {k}: kept {gap} rad away");
            } else {
                replaced += 1;
                assert!(
                    gap < 1e-9,
                    "seed {seed}, step {k}: a new plan starts at the arm"
                );
            }
        }
    }
    (kept, replaced)
}

/// `replan_keep_earlier` keeps a reference over many found plans (none is kept without it), and
/// still takes new ones.
#[test]
fn a_reference_that_arrives_sooner_is_kept_over_a_new_plan() {
    let (kept, replaced) = kept_and_replaced(false);
    assert_eq!(kept, 0, "every found plan replaces the reference");
    assert!(replaced > 20, "{replaced}");
    let (kept, replaced) = kept_and_replaced(true);
    assert!(
        kept > 10 && replaced > 5,
        "kept {kept}, replaced {replaced}"
    );
}

/// With `replan_draws`, a re-plan takes the soonest of its draws: from the same state, its
/// first draw is the plan a single draw makes, so it finds a plan whenever one draw does,
/// never arrives later, and sometimes sooner or where one draw finds none.
#[test]
fn a_re_plan_takes_the_soonest_of_its_draws() {
    let env_with = |draws| {
        let mut c = ArmEnvConfig::dynamic().with_guidance(GuidanceMode::SpaceTime);
        c.guidance.replan_period_s = 0.25;
        c.guidance.replan_draws = draws;
        ArmEnv::new(c).unwrap()
    };
    let (mut one, mut four) = (env_with(1), env_with(4));
    let period = (0.25f64 * 24.0).round() as usize;
    let mut better = 0;
    for seed in 0..12u64 {
        let mut ends = Vec::new();
        for env in [&mut one, &mut four] {
            env.reset_episode(Some(seed)).unwrap();
            for _ in 0..period {
                env.step_in_place(&[0.0; 7]).unwrap();
            }
            let s = env.summary();
            assert_eq!(s.replans, 1, "seed {seed}: one re-plan is due");
            ends.push((s.replan_failures == 0).then(|| env.reference().unwrap().end_step()));
        }
        match (ends[0], ends[1]) {
            (Some(a), Some(b)) => {
                assert!(b <= a, "seed {seed}: four draws end at {b}, one at {a}");
                better += usize::from(b < a);
            }
            (Some(_), None) => panic!("seed {seed}: one draw finds a plan, four do not"),
            (None, b) => better += usize::from(b.is_some()),
        }
    }
    assert!(better >= 2, "better in {better} of 12");
}

/// (successes, collisions) of `policy` over `episodes` seeded episodes of the family.
fn outcomes(mode: GuidanceMode, period: f64, policy: ScriptedPolicy, episodes: u64) -> (u32, u32) {
    let mut c = ArmEnvConfig::dynamic().with_guidance(mode);
    c.guidance.replan_period_s = period;
    let mut env = ArmEnv::new(c).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let (mut s, mut k) = (0, 0);
    let mut a = [0.0f32; 7];
    for seed in 0..episodes {
        env.reset_episode(Some(500 + seed)).unwrap();
        loop {
            policy.act(&mut env, &mut rng, &mut a).unwrap();
            let (_, term, trunc) = env.step_in_place(&a).unwrap();
            if term || trunc {
                break;
            }
        }
        match env.outcome() {
            veer_env::Outcome::Success => s += 1,
            veer_env::Outcome::Collision => k += 1,
            _ => {}
        }
    }
    (s, k)
}

#[test]
fn planning_once_cannot_solve_the_family_and_a_barrier_avoids_what_tracking_meets() {
    let n = 40;
    let (once, once_hit) = outcomes(GuidanceMode::Rrt, 0.0, ScriptedPolicy::Reference, n);
    assert!(
        once < 24,
        "planning once and tracking succeeds in {once} of {n}"
    );
    assert!(once_hit > n as u32 / 3, "{once_hit} collisions");
    let cbf = ScriptedPolicy::SafeReference(SafetyConfig {
        kind: SafetyKind::Cbf,
        ..SafetyConfig::default()
    });
    let (_, barrier_hit) = outcomes(GuidanceMode::Rrt, 0.25, cbf, n);
    let (_, replan_hit) = outcomes(GuidanceMode::Rrt, 0.25, ScriptedPolicy::Reference, n);
    assert!(
        barrier_hit * 4 < replan_hit,
        "the barrier collides {barrier_hit} times, the tracker alone {replan_hit}"
    );
}

/// The least signed distance between the arm on `env`'s reference and the spheres where they
/// truly are, over the reference's steps.
fn closest_on_true_future(env: &ArmEnv) -> f64 {
    let r = env.reference().expect("a plan");
    let robot = env.robot();
    let mut poses = vec![veer_kinematics::nalgebra::Isometry3::identity(); robot.num_links()];
    let mut closest = f64::INFINITY;
    for k in 0..=r.end_step() {
        let t = k as f64 * env.config().dt_s;
        robot.fk(r.q_at(k), &mut poses).unwrap();
        let spheres: Vec<veer_collision::Sphere> = env
            .obstacle_positions_at(t)
            .into_iter()
            .zip(env.obstacles())
            .map(|(p, (radius, _))| veer_collision::Sphere::new(p, *radius))
            .collect();
        let d = env
            .collision_model()
            .min_signed_distance(&poses, &spheres)
            .unwrap();
        closest = closest.min(d);
    }
    closest
}

#[test]
fn the_oracle_plans_on_the_true_future() {
    // Planned once at reset in space-time: on the spheres' whole drawn motion (the oracle), the
    // reference keeps clear of them where they truly go; on constant-velocity predictions it
    // need not, because they turn. (At the arm's full joint speed and a 12 s horizon, so that
    // a plan at reset exists in most episodes.)
    let plan_once = |prediction| {
        let mut c = ArmEnvConfig::dynamic().with_guidance(GuidanceMode::SpaceTime);
        c.guidance.prediction = prediction;
        c.guidance.replan_period_s = 0.0;
        c.guidance.reference_speed_radps = 0.5;
        c.guidance.spacetime_horizon_s = 12.0;
        ArmEnv::new(c).unwrap()
    };
    let (mut oracle, mut predicted) = (
        plan_once(Prediction::Oracle),
        plan_once(Prediction::ConstantVelocity),
    );
    let margin = oracle.config().collision_margin_m;
    let (mut planned, mut hit_by_predicted) = (0, 0);
    for seed in 0..16u64 {
        oracle.reset_episode(Some(seed)).unwrap();
        predicted.reset_episode(Some(seed)).unwrap();
        if oracle.summary().plan_ok {
            planned += 1;
            let d = closest_on_true_future(&oracle);
            assert!(
                d >= margin - 1e-6,
                "seed {seed}: the oracle's plan comes to {d} m"
            );
        }
        if predicted.summary().plan_ok && closest_on_true_future(&predicted) < margin {
            hit_by_predicted += 1;
        }
    }
    assert!(planned >= 6, "the oracle planned {planned} of 16");
    assert!(
        hit_by_predicted >= 1,
        "no predicted plan met a turning sphere"
    );
}

#[test]
fn the_oracle_teacher_steers_the_residual_towards_its_plan_and_changes_nothing() {
    let mut c = ArmEnvConfig::dynamic().with_guidance(GuidanceMode::Residual);
    c.guidance.reference_speed_radps = 0.5;
    c.guidance.spacetime_horizon_s = 12.0;
    c.guidance.residual_scale = 0.25;
    let mut env = ArmEnv::new(c).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let (full, unit) = {
        let a = &env.config().action;
        let full = a.scale * a.radps_per_unit;
        (full, full * env.config().guidance.residual_scale)
    };
    let mut planned = 0;
    for seed in 0..6u64 {
        env.reset_episode(Some(seed)).unwrap();
        for _ in 0..3 {
            env.step_in_place(&[0.0; 7]).unwrap();
        }
        let before = (
            env.q().to_vec(),
            env.observation().to_vec(),
            env.step_index(),
        );
        let mut a = [0.0f32; 7];
        ScriptedPolicy::Oracle
            .act(&mut env, &mut rng, &mut a)
            .unwrap();
        let after = (
            env.q().to_vec(),
            env.observation().to_vec(),
            env.step_index(),
        );
        assert_eq!(
            before, after,
            "seed {seed}: the teacher moved the environment"
        );
        let (mut v, mut track) = ([0.0; 7], [0.0; 7]);
        if let Some(r) = env.oracle_plan() {
            env.velocity_towards(&r, &mut v);
            planned += 1;
            env.tracking_velocity(&mut track);
            for j in 0..7 {
                let want = ((v[j] - track[j]) / unit).clamp(-1.0, 1.0) as f32;
                assert_eq!(a[j], want, "seed {seed}, joint {j}");
                assert!(v[j].abs() <= full + 1e-12);
            }
        } else {
            assert_eq!(a, [0.0; 7], "seed {seed}: no plan, no residual");
        }
    }
    assert!(planned >= 2, "the oracle planned {planned} of 6");
}

#[test]
fn the_in_box_prediction_ends_at_the_wall_beyond_which_no_run_goes() {
    let f = SceneFamily::default();
    let mut env = dynamic(GuidanceMode::None);
    let mut turns_seen = 0;
    for seed in 0..20u64 {
        env.reset_episode(Some(seed)).unwrap();
        for (_, m) in env.obstacles() {
            let SphereMotion::Waypoints(w) = m else {
                panic!("a family sphere moves between waypoints")
            };
            for k in 0..50 {
                let t = 0.25 * k as f64;
                let pred = m.predicted_in_box_from(t, &f.sphere_min_m, &f.sphere_max_m);
                let v = m.velocity_at(t);
                // the prediction holds at a wall of the box
                let end = pred.position_at(t + 100.0);
                // and goes there from where the sphere is now, at its velocity
                let half = 0.5 * (end - m.position_at(t)).norm() / v.norm();
                assert!((pred.position_at(t) - m.position_at(t)).norm() < 1e-12);
                assert!((pred.position_at(t + half) - m.position_at(t) - v * half).norm() < 1e-9);
                assert!(inside(&end, &f.sphere_min_m, &f.sphere_max_m), "{end}");
                let on_wall = (0..3).any(|a| {
                    (end[a] - f.sphere_min_m[a]).abs() < 1e-9
                        || (end[a] - f.sphere_max_m[a]).abs() < 1e-9
                });
                assert!(on_wall, "seed {seed} t {t}: {end}");
                // the run now going ends at or before that wall, on the predicted ray
                let i = w.times_s.partition_point(|&s| s <= t);
                if i == 0 || i >= w.times_s.len() {
                    continue;
                }
                let run_end = w.points_m[i];
                let along = (run_end - m.position_at(t)).dot(&v) / v.norm_squared();
                let predicted = pred.position_at(t + along);
                assert!((predicted - run_end).norm() < 1e-9, "seed {seed} t {t}");
                assert!(
                    (end - m.position_at(t)).norm() + 1e-9 >= (run_end - m.position_at(t)).norm()
                );
                // and a constant-velocity prediction goes through it
                turns_seen += usize::from(!inside(
                    &m.predicted_from(t).position_at(t + 100.0),
                    &f.sphere_min_m,
                    &f.sphere_max_m,
                ));
            }
        }
    }
    assert!(turns_seen > 100, "{turns_seen}");
}

#[test]
fn the_turn_samples_say_where_each_sphere_turns_next() {
    let mut env = dynamic(GuidanceMode::None);
    let mut seen = 0;
    for seed in 0..10u64 {
        let scene = env.draw_scene(seed).unwrap();
        env.reset_episode(Some(seed)).unwrap();
        // the scene of the episode of that seed
        assert_eq!(scene.target_m.coords, env.target_m());
        assert_eq!(scene.spheres.as_slice(), env.obstacles());
        assert!((scene.start_ee_m.coords - env.ee_m()).norm() < 1e-12);
        let samples = veer_env::motion_model::turn_samples(&env, seed..seed + 1, 8).unwrap();
        assert!(!samples.is_empty());
        for s in samples {
            let f = &s.features;
            assert!((0.0..=1.0).contains(&s.fraction));
            // where the sample says the sphere turns: on its heading, that fraction to the wall
            let p = Point3::new(f[0], f[1], f[2]);
            let turn =
                p + veer_kinematics::nalgebra::Vector3::new(f[3], f[4], f[5]) * f[12] * s.fraction;
            // is a waypoint of one of the scene's spheres
            let nearest = scene
                .spheres
                .iter()
                .flat_map(|(_, m)| match m {
                    SphereMotion::Waypoints(w) => w.points_m.clone(),
                    _ => Vec::new(),
                })
                .map(|q| (q - turn).norm())
                .fold(f64::INFINITY, f64::min);
            assert!(
                nearest < 1e-9,
                "seed {seed}: {turn} is {nearest} m from every waypoint"
            );
            // the way's ends are the start's end effector and the target
            assert_eq!(
                [f[6], f[7], f[8]],
                [scene.start_ee_m.x, scene.start_ee_m.y, scene.start_ee_m.z]
            );
            assert_eq!(
                [f[9], f[10], f[11]],
                [scene.target_m.x, scene.target_m.y, scene.target_m.z]
            );
            seen += 1;
        }
    }
    assert!(seen > 100, "{seen}");
    let paper = ArmEnv::paper();
    assert!(veer_env::motion_model::turn_samples(&paper, 0..1, 1).is_err());
}

#[test]
fn a_learned_prediction_needs_a_readable_model_with_its_quantile() {
    let learned = |path: Option<std::path::PathBuf>, quantile: f64| {
        let mut c = ArmEnvConfig::dynamic().with_guidance(GuidanceMode::SpaceTime);
        c.guidance.prediction = Prediction::Learned;
        c.guidance.motion_model = path;
        c.guidance.motion_quantile = quantile;
        ArmEnv::new(c)
    };
    let field = |r: Result<ArmEnv, EnvError>| match r {
        Err(EnvError::InvalidConfig { field, .. }) => field,
        Err(e) => panic!("{e}"),
        Ok(_) => panic!("accepted"),
    };
    assert_eq!(field(learned(None, 0.5)), "guidance.motion_model");
    let dir = std::env::temp_dir().join(format!("veer_learned_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("model.json");
    assert_eq!(
        field(learned(Some(path.clone()), 0.5)),
        "guidance.motion_model"
    );
    std::fs::write(&path, "[1, 2").unwrap();
    assert_eq!(
        field(learned(Some(path.clone()), 0.5)),
        "guidance.motion_model"
    );
    let n = veer_env::motion_model::TURN_FEATURES;
    let model = veer_env::MotionModel {
        quantiles: vec![0.5],
        mean: vec![0.0; n],
        std: vec![1.0; n],
        layers: vec![veer_env::motion_model::DenseLayer {
            in_dim: n,
            out_dim: 1,
            weight: vec![0.0; n],
            bias: vec![0.0],
        }],
        trained_on: String::new(),
    };
    model.save(&path).unwrap();
    assert_eq!(
        field(learned(Some(path.clone()), 0.3)),
        "guidance.motion_quantile"
    );
    assert_eq!(
        field(learned(Some(path.clone()), 1.0)),
        "guidance.motion_quantile"
    );
    let mut env = learned(Some(path), 0.5).unwrap();
    env.reset_episode(Some(3)).unwrap();
    std::fs::remove_dir_all(&dir).ok();
}

/// With a goal region, every goal the re-plans aim at has its end effector within the radius
/// of the target (so arriving is a success); with staging, a failed re-plan is replaced by a
/// plan from the arm to a goal within the staging radius, clear of the spheres where they are
/// (checked by forward kinematics and the full collision query).
#[test]
fn goals_stay_within_their_radii_and_a_failed_re_plan_stages_near_the_target() {
    let mut c = ArmEnvConfig::dynamic().with_guidance(GuidanceMode::SpaceTime);
    c.guidance.prediction = Prediction::ConstantVelocityInBox;
    c.guidance.goal_radius_m = 0.07;
    c.guidance.staging_radius_m = 0.2;
    let threshold = c.collision_margin_m + c.guidance.clearance_m;
    let tolerance = c.guidance.ik.tolerance_m + 1e-9;
    let mut env = ArmEnv::new(c).unwrap();
    let robot = env.robot().clone();
    let mut poses = vec![veer_kinematics::nalgebra::Isometry3::identity(); robot.num_links()];
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut a = [0.0f32; 7];
    let (mut goals, mut staged, mut offset) = (0, 0, 0);
    for seed in 0..3u64 {
        env.reset_episode(Some(seed)).unwrap();
        loop {
            let before = env.reference().cloned();
            let failures = env.summary().replan_failures;
            ScriptedPolicy::Reference
                .act(&mut env, &mut rng, &mut a)
                .unwrap();
            let (_, term, trunc) = env.step_in_place(&a).unwrap();
            if term || trunc {
                break;
            }
            let target = env.target_m();
            if let Some(g) = env.goal_q() {
                robot.fk(g, &mut poses).unwrap();
                let d = (poses[env.ee_link()].translation.vector - target).norm();
                assert!(d <= 0.07 + tolerance, "seed {seed}: goal {d} m away");
                goals += 1;
                offset += usize::from(d > 1e-3);
            }
            let Some(r) = env.reference() else {
                continue;
            };
            if env.summary().replan_failures > failures && before.as_ref() != Some(r) {
                staged += 1;
                let k = env.step_index();
                assert!(
                    r.q_at(k)
                        .iter()
                        .zip(env.q())
                        .all(|(x, y)| (x - y).abs() < 1e-9)
                );
                let end = r.q_at(r.end_step());
                robot.fk(end, &mut poses).unwrap();
                let d = (poses[env.ee_link()].translation.vector - target).norm();
                assert!(d <= 0.2 + tolerance, "seed {seed}: staged {d} m away");
                let spheres: Vec<_> = env
                    .obstacles()
                    .iter()
                    .map(|(radius, m)| {
                        veer_collision::Sphere::new(m.position_at(env.time_s()), *radius)
                    })
                    .collect();
                let clear = env
                    .collision_model()
                    .min_signed_distance_unchecked(&poses, &spheres);
                assert!(
                    clear > threshold - 1e-9,
                    "seed {seed}: staged {clear} m clear"
                );
            }
        }
    }
    assert!(
        goals > 100 && staged > 0 && offset > 0,
        "{goals} {staged} {offset}"
    );
}
