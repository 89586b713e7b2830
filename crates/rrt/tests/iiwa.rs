//! The iiwa benchmark problem set: every problem is solved, every returned path is collision-free
//! when re-checked densely (0.01 rad) by an independent check, and the same seed gives the same
//! path. Planning uses the collision crate's checker; the re-check is the test's own closed-form
//! capsule and cylinder distances on `veer-kinematics` FK (`tests/common`).

mod common;

use common::{ArmMotion, ArmValidity, IiwaChecker, dense_check, load_problems};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use veer_kinematics::Robot;
use veer_rrt::{
    ClearanceMotionValidator, JointSpace, Path, PlannerConfig, Rrt, RrtConnect, ShortcutConfig,
    StateValidityChecker, resample, shortcut,
};

fn space(robot: &Robot) -> JointSpace {
    JointSpace::new(robot.lower_limits(), robot.upper_limits()).expect("iiwa limits")
}

fn config() -> PlannerConfig {
    PlannerConfig {
        range: 1.0,
        max_time_s: 60.0,
        max_iterations: 1_000_000,
        ..PlannerConfig::default()
    }
}

#[test]
fn problem_set_is_hard_and_well_formed() {
    let set = load_problems();
    assert!(set.problems.len() >= 20);
    let robot = Robot::kuka_iiwa();
    for p in &set.problems {
        assert_eq!(p.spheres.len(), 2);
        assert!(p.spheres.iter().all(|s| s.radius_m == 0.1));
        let mut c = IiwaChecker::new(robot.clone(), p.spheres.clone());
        assert!(c.is_valid(&p.start) && c.is_valid(&p.goal), "{}", p.name);
        assert!(
            dense_check(&mut c, &[p.start.clone(), p.goal.clone()], 0.01).is_some(),
            "{}: the straight segment must collide",
            p.name
        );
    }
}

fn plan(planner: &str, p: &common::Problem, seed: u64) -> (Path, Path, veer_rrt::PlannerStats) {
    let robot = Robot::kuka_iiwa();
    let space = space(&robot);
    let mut checker = ArmValidity::new(robot.clone(), &p.spheres);
    let rates = checker.rates();
    let mut motion = ClearanceMotionValidator::new(rates, 1e-4).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let sol = match planner {
        "rrt" => Rrt::new(PlannerConfig {
            goal_bias: 0.1,
            ..config()
        })
        .unwrap()
        .solve(
            &space,
            &mut checker,
            &mut motion,
            &p.start,
            &p.goal,
            &mut rng,
        ),
        _ => RrtConnect::new(config()).unwrap().solve(
            &space,
            &mut checker,
            &mut motion,
            &p.start,
            &p.goal,
            &mut rng,
        ),
    }
    .unwrap_or_else(|e| panic!("{planner} {}: {e}", p.name));
    let raw = sol.path.clone();
    let mut path = sol.path;
    shortcut(
        &mut path,
        &space,
        &mut checker,
        &mut motion,
        &ShortcutConfig::default(),
        &mut rng,
    )
    .unwrap();
    let dense = resample(&path, &space, 0.05).unwrap();
    (raw, dense, sol.stats)
}

#[test]
fn every_problem_is_solved_and_every_path_is_collision_free() {
    let set = load_problems();
    let robot = Robot::kuka_iiwa();
    for planner in ["rrt-connect", "rrt"] {
        let mut checks = Vec::new();
        for p in &set.problems {
            let (raw, dense, stats) = plan(planner, p, 7);
            let mut independent = IiwaChecker::new(robot.clone(), p.spheres.clone());
            for path in [&raw, &dense] {
                assert_eq!(path.first().unwrap(), p.start.as_slice());
                assert_eq!(path.last().unwrap(), p.goal.as_slice());
                if let Some(bad) = dense_check(&mut independent, &path.to_vecs(), 0.01) {
                    panic!("{planner} {}: path collides at {bad:?}", p.name);
                }
            }
            checks.push(stats.validity_checks);
        }
        checks.sort_unstable();
        println!(
            "{planner}: median validity checks per plan {}",
            checks[checks.len() / 2]
        );
    }
}

/// The bench's fastest assembly: long steps (4 rad), edges by the collision crate's per-link
/// certified check, and trees that advance to the certified prefix of a rejected edge.
#[test]
fn long_steps_that_advance_to_the_last_valid_state_solve_every_problem_safely() {
    let set = load_problems();
    let robot = Robot::kuka_iiwa();
    let space = space(&robot);
    let cfg = PlannerConfig {
        range: 4.0,
        advance_to_last_valid: true,
        ..config()
    };
    for p in &set.problems {
        let mut checker = ArmValidity::new(robot.clone(), &p.spheres);
        let mut motion = ArmMotion::new(robot.clone(), &p.spheres, 1000);
        let mut independent = IiwaChecker::new(robot.clone(), p.spheres.clone());
        for seed in 0..2 {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let sol = RrtConnect::new(cfg.clone())
                .unwrap()
                .solve(
                    &space,
                    &mut checker,
                    &mut motion,
                    &p.start,
                    &p.goal,
                    &mut rng,
                )
                .unwrap_or_else(|e| panic!("{}: {e}", p.name));
            let path = sol.path.to_vecs();
            assert_eq!(path.first().unwrap(), &p.start);
            assert_eq!(path.last().unwrap(), &p.goal);
            if let Some(bad) = dense_check(&mut independent, &path, 0.01) {
                panic!("{} seed {seed}: path collides at {bad:?}", p.name);
            }
        }
    }
}

#[test]
fn same_seed_same_path() {
    let set = load_problems();
    for p in set.problems.iter().take(5) {
        assert_eq!(plan("rrt-connect", p, 3).1, plan("rrt-connect", p, 3).1);
    }
}

#[test]
fn collision_crate_agrees_with_the_independent_check() {
    // the planner's checker (collision crate) and the re-check (closed forms here) are separate
    // implementations of the same rule; their clearances agree
    let set = load_problems();
    let robot = Robot::kuka_iiwa();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    for p in &set.problems {
        let mut a = ArmValidity::new(robot.clone(), &p.spheres);
        let mut b = IiwaChecker::new(robot.clone(), p.spheres.clone());
        for _ in 0..100 {
            let q = robot.sample_q(&mut rng);
            let (ca, cb) = (a.clearance(&q).unwrap(), b.clearance(&q).unwrap());
            assert!((ca - cb).abs() < 1e-9, "{}: {ca} vs {cb}", p.name);
        }
    }
}
