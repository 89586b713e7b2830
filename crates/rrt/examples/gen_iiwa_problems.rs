//! Writes the iiwa benchmark problem set, `tests/data/iiwa_problems.json` (deterministic, seed 2026):
//! start and goal within 80 % of the joint limits and clear of two 0.1 m spheres by at least
//! 0.03 m beyond the margin; the spheres sit on the arm (links 4 to 7) along the straight
//! joint-space segment, so that segment collides in every problem. A candidate is kept only when it
//! is feasible: a differently configured RRT-Connect (range 0.3 rad, certified edges on the test's own
//! distance, 1 s) must solve it; the number of candidates dropped as infeasible is written to the file.
//!
//! `cargo run --release -p veer-rrt --example gen_iiwa_problems`

#[path = "../tests/common/mod.rs"]
mod common;

use common::{IiwaChecker, MARGIN_M, Problem, ProblemSet, Sphere};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use veer_kinematics::Robot;
use veer_kinematics::nalgebra::Point3;
use veer_rrt::{ClearanceMotionValidator, JointSpace, PlannerConfig, RrtConnect};

const SEED: u64 = 2026;
const COUNT: usize = 24;
const RADIUS_M: f64 = 0.1;

const USAGE: &str = "usage: gen_iiwa_problems

Writes the iiwa benchmark problem set (24 problems, seed 2026) to tests/data/iiwa_problems.json
of the veer-rrt crate, replacing the file. Takes no options.";

fn main() {
    if std::env::args().len() > 1 {
        println!("{USAGE}");
        return;
    }
    let robot = Robot::kuka_iiwa();
    let lower = robot.lower_limits();
    let upper = robot.upper_limits();
    let mut rng = ChaCha8Rng::seed_from_u64(SEED);
    let mut checker = IiwaChecker::new(robot.clone(), Vec::new());
    let mut problems = Vec::new();
    let mut infeasible = 0usize;
    let mut poses = vec![Default::default(); robot.num_links()];
    while problems.len() < COUNT {
        let mut draw = || -> Vec<f64> {
            lower
                .iter()
                .zip(&upper)
                .map(|(l, u)| rng.random_range(0.8 * l..0.8 * u))
                .collect()
        };
        let start = draw();
        let goal = draw();
        // two spheres on the arm at two points of the straight segment, on links 3..=7
        let mut spheres = Vec::new();
        for _ in 0..2 {
            let t = rng.random_range(0.25..0.75);
            let q: Vec<f64> = start
                .iter()
                .zip(&goal)
                .map(|(a, b)| a + t * (b - a))
                .collect();
            robot.fk(&q, &mut poses).expect("fk");
            let link = rng.random_range(4..=7usize);
            let offset = Point3::new(
                rng.random_range(-0.03..0.03),
                rng.random_range(-0.03..0.03),
                rng.random_range(0.0..0.1),
            );
            let c = poses[link] * offset;
            spheres.push(Sphere {
                center_m: [c.x, c.y, c.z],
                radius_m: RADIUS_M,
            });
        }
        checker.spheres = spheres.clone();
        if checker.min_distance(&start) < MARGIN_M + 0.03
            || checker.min_distance(&goal) < MARGIN_M + 0.03
        {
            continue;
        }
        // the straight segment must collide (it does by construction; check at 0.01 rad)
        let path = [start.clone(), goal.clone()];
        if common::dense_check(&mut checker, &path, 0.01).is_none() {
            continue;
        }
        // feasibility certificate from a differently configured planner
        let space = JointSpace::new(lower.clone(), upper.clone()).expect("limits");
        let rates = common::clearance_rates(&robot, &checker.prims);
        let mut motion = ClearanceMotionValidator::new(rates, 1e-4).expect("rates");
        let mut planner = RrtConnect::new(PlannerConfig {
            range: 0.3,
            max_time_s: 1.0,
            max_iterations: u64::MAX,
            ..PlannerConfig::default()
        })
        .expect("config");
        let mut cert_rng = ChaCha8Rng::seed_from_u64(1);
        if planner
            .solve(
                &space,
                &mut checker,
                &mut motion,
                &start,
                &goal,
                &mut cert_rng,
            )
            .is_err()
        {
            infeasible += 1;
            continue;
        }
        let round = |v: Vec<f64>| {
            v.into_iter()
                .map(|x| (x * 1e6).round() / 1e6)
                .collect::<Vec<_>>()
        };
        problems.push(Problem {
            name: format!("iiwa_two_spheres_{:02}", problems.len()),
            start: round(start),
            goal: round(goal),
            spheres: spheres
                .into_iter()
                .map(|s| Sphere {
                    center_m: s.center_m.map(|x| (x * 1e6).round() / 1e6),
                    radius_m: s.radius_m,
                })
                .collect(),
        });
    }
    let set = ProblemSet {
        description: format!(
            "KUKA iiwa, two static spheres of radius 0.1 m, start and goal within 80 % of the joint \
                      limits and clear; the straight joint-space segment collides in every problem \
                      (paper's rule, margin 0.01 m); spheres on links 4 to 7 along the segment. Generated by \
                      `cargo run --release -p veer-rrt --example gen_iiwa_problems`; candidates dropped because \
                      a reference RRT-Connect (range 0.3 rad, certified edges on the test's own distance, 1 s) could not solve them: {infeasible}."
        ),
        seed: SEED,
        margin_m: MARGIN_M,
        problems,
    };
    let path = common::data_dir().join("iiwa_problems.json");
    std::fs::write(
        &path,
        serde_json::to_string_pretty(&set).expect("serialise") + "\n",
    )
    .expect("write");
    println!(
        "wrote {} problems to {}",
        set.problems.len(),
        path.display()
    );
}
