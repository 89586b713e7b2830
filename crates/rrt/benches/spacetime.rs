//! Space-time planning for the iiwa, the nearest vertex found by a scan of every vertex against
//! the kd-tree of `SpaceTimeConfig::nearest`, in one criterion group so the ratio comes from one
//! run. The problems are those of the space-time test: two spheres sweep back and forth across a
//! benchmark problem's straight path (`tests/common`), at phases that leave start and goal free;
//! the arm moves at most 0.5 rad/s per joint, and a plan gets 5,000 iterations, so the hard
//! phases end in a time-out, as many of an online planner's plans do. Each criterion iteration
//! plans one (problem, phase, seed) in turn. Before measuring, each variant plans the whole set
//! once and the two are checked to give the same trajectories; the summary (solved, mean time
//! per plan, the ratio) goes to stderr.

#[path = "../tests/common/mod.rs"]
mod common;

use std::hint::black_box;
use std::time::Instant;

use common::{ArmValidity, load_problems};
use criterion::{Criterion, criterion_group, criterion_main};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use veer_kinematics::Robot;
use veer_rrt::{
    JointSpace, NearestNeighborKind, SpaceTimeConfig, SpaceTimeRrt, StateValidityChecker,
};

/// Extra clearance the planner keeps beyond the margin, m.
const BUFFER_M: f64 = 0.025;
const PHASES: usize = 4;

struct Case {
    problem: usize,
    phase: f64,
    seed: u64,
}

struct Setup {
    robot: Robot,
    space: JointSpace,
    problems: Vec<common::Problem>,
    cases: Vec<Case>,
}

impl Setup {
    fn new() -> Self {
        let robot = Robot::kuka_iiwa();
        let space = JointSpace::new(robot.lower_limits(), robot.upper_limits()).unwrap();
        let problems: Vec<_> = load_problems().problems.into_iter().take(4).collect();
        let mut cases = Vec::new();
        for (i, p) in problems.iter().enumerate() {
            let mut free = ArmValidity::new(robot.clone(), &p.spheres);
            for k in 0..PHASES {
                let phase = k as f64 / PHASES as f64;
                let ok = [(&p.start, 0.0), (&p.goal, 0.0)].iter().all(|(q, t)| {
                    free.sweep_spheres(&p.spheres, *t, phase);
                    free.clearance(q).is_some_and(|c| c >= BUFFER_M)
                });
                if ok {
                    cases.push(Case {
                        problem: i,
                        phase,
                        seed: k as u64,
                    });
                }
            }
        }
        Self {
            robot,
            space,
            problems,
            cases,
        }
    }

    /// Plans case `c` with `nearest`: the trajectory's times, if solved.
    fn plan(&self, c: &Case, nearest: NearestNeighborKind) -> Option<Vec<f64>> {
        let p = &self.problems[c.problem];
        let mut validity = ArmValidity::new(self.robot.clone(), &p.spheres);
        let mut checker = |q: &[f64], t: f64| {
            validity.sweep_spheres(&p.spheres, t, c.phase);
            validity.clearance(q).is_some_and(|cl| cl >= BUFFER_M)
        };
        let mut planner = SpaceTimeRrt::new(SpaceTimeConfig {
            max_velocity: vec![0.5; 7],
            horizon_s: 12.0,
            resolution: 0.02,
            time_resolution_s: 0.02,
            max_iterations: 5_000,
            max_time_s: f64::INFINITY,
            nearest,
            ..SpaceTimeConfig::default()
        })
        .unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(c.seed);
        planner
            .solve(&self.space, &mut checker, &p.start, 0.0, &p.goal, &mut rng)
            .ok()
            .map(|s| s.trajectory.times_s().to_vec())
    }
}

fn bench(c: &mut Criterion) {
    let setup = Setup::new();
    let variants = [
        ("linear_scan", NearestNeighborKind::Linear),
        ("kd_tree", NearestNeighborKind::Auto),
    ];
    let mut plans = Vec::new();
    for (name, kind) in variants {
        let started = Instant::now();
        let got: Vec<_> = setup.cases.iter().map(|c| setup.plan(c, kind)).collect();
        let per_plan_ms = started.elapsed().as_secs_f64() * 1e3 / setup.cases.len() as f64;
        let solved = got.iter().filter(|p| p.is_some()).count();
        eprintln!(
            "{name}: {solved} of {} solved, {per_plan_ms:.1} ms per plan",
            setup.cases.len()
        );
        plans.push(got);
    }
    assert_eq!(plans[0], plans[1], "the two searches planned differently");
    let mut group = c.benchmark_group("iiwa_spacetime_plan");
    group.sample_size(10);
    for (name, kind) in variants {
        let mut i = 0;
        group.bench_function(name, |b| {
            b.iter(|| {
                i += 1;
                black_box(setup.plan(&setup.cases[i % setup.cases.len()], kind))
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
