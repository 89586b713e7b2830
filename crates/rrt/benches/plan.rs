//! Planning on the iiwa benchmark problem set (`tests/data/iiwa_problems.json`), all in one
//! criterion group so the ratios come from one run:
//!
//! - (a) end to end, as a user would assemble each today: ours (`RrtConnect` with our collision
//!   check, edges validated by rrt's `ClearanceMotionValidator` on the arm's clearance, or by the
//!   collision crate's per-link certified check, with 4 rad steps that advance to the certified
//!   prefix of a rejected edge) against the `rrt` crate (openrr) with `k` FK and parry
//!   capsule/cylinder-vs-ball queries on the same primitives URDF;
//! - (b) planner against planner, both given our collision check (the `rrt` crate validates vertices
//!   only, as it does).
//!
//! Each criterion iteration plans one problem (cycling through the set, a new seed each time), so
//! the reported time is the mean per plan: a few seeds of the hardest problem (16) take thousands
//! of iterations, so compare the medians of the summary too. Before measuring, a summary (the
//! four variants plan each problem and seed in turn, paths re-checked afterwards) with the median
//! and p95 per plan, checks per plan, solved counts, dense re-check failures (0.01 rad) and the
//! share of time spent in collision checking is printed to stderr (`PLAN_SEEDS`, `PLAN_VERBOSE=1` for one line
//! per plan; `PLAN_PROBLEM=i` plans problem `i` only; `PLAN_RANGE`, `PLAN_ADVANCE`,
//! `PLAN_MAX_STATES` change the per-link variant).

#[path = "../tests/common/mod.rs"]
mod common;

use std::cell::{Cell, RefCell};
use std::f64::consts::FRAC_PI_2;
use std::hint::black_box;
use std::time::Instant;

use common::{
    ArmMotion, ArmValidity, IiwaChecker, MARGIN_M, Primitive, Problem, dense_check, load_problems,
};
use criterion::{Criterion, criterion_group, criterion_main};
use parry3d_f64::math::{Pose, Rotation, Vector};
use parry3d_f64::shape::{Ball, Capsule, Cylinder, Shape};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use veer_kinematics::Robot;
use veer_rrt::{
    ClearanceMotionValidator, JointSpace, PlannerConfig, RrtConnect, StateValidityChecker,
};

/// The `rrt` crate's extension step, rad (its only parameter besides the try budget).
const PEER_EXTEND_RAD: f64 = 0.2;
const PEER_MAX_TRY: usize = 20_000;
/// Our motion validators give up on an edge (invalid) after this many states: an edge that
/// grazes a sphere costs thousands of states to certify, and the planner does better elsewhere.
const MAX_MOTION_STATES: usize = 1000;

/// `PLAN_RANGE` / `PLAN_MAX_STATES` from the environment (to explore), else the defaults.
fn env_or<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

/// The peer's collision check: `k` FK of the primitives URDF plus parry distance queries.
struct PeerChecker {
    chain: k::Chain<f64>,
    /// (k node index, shape, link_from_shape)
    shapes: Vec<(usize, Box<dyn Shape>, Pose)>,
    balls: Vec<(Pose, Ball)>,
}

impl PeerChecker {
    fn new(robot: &Robot, problem: &Problem) -> Self {
        // `k` reads URDF files only: the built-in description, through a temporary file.
        let urdf =
            std::env::temp_dir().join(format!("veer-plan-bench-{}.urdf", std::process::id()));
        std::fs::write(&urdf, veer_kinematics::KUKA_IIWA_URDF).expect("write the URDF");
        let chain = k::Chain::<f64>::from_urdf_file(&urdf).expect("k loads the URDF");
        let _ = std::fs::remove_file(&urdf);
        let names: Vec<String> = chain
            .iter()
            .map(|n| {
                n.link()
                    .as_ref()
                    .map(|l| l.name.clone())
                    .unwrap_or_default()
            })
            .collect();
        let mut shapes: Vec<(usize, Box<dyn Shape>, Pose)> = Vec::new();
        for p in common::primitives(robot) {
            let node = names
                .iter()
                .position(|n| *n == p.name)
                .expect("link in k's chain");
            match p.shape {
                Primitive::Capsule { p0, p1, radius_m } => shapes.push((
                    node,
                    Box::new(Capsule::new(
                        Vector::new(p0.x, p0.y, p0.z),
                        Vector::new(p1.x, p1.y, p1.z),
                        radius_m,
                    )),
                    Pose::IDENTITY,
                )),
                Primitive::Cylinder {
                    center,
                    half_length_m,
                    radius_m,
                } => shapes.push((
                    node,
                    Box::new(Cylinder::new(half_length_m, radius_m)),
                    // parry's cylinder is along y, the URDF's along z
                    Pose::from_parts(
                        Vector::new(center.x, center.y, center.z),
                        Rotation::from_rotation_x(FRAC_PI_2),
                    ),
                )),
            }
        }
        let balls = problem
            .spheres
            .iter()
            .map(|s| {
                (
                    Pose::translation(s.center_m[0], s.center_m[1], s.center_m[2]),
                    Ball::new(s.radius_m),
                )
            })
            .collect();
        Self {
            chain,
            shapes,
            balls,
        }
    }

    fn is_free(&self, q: &[f64]) -> bool {
        if self.chain.set_joint_positions(q).is_err() {
            return false;
        }
        let transforms = self.chain.update_transforms();
        for (node, shape, local) in &self.shapes {
            let t = &transforms[*node];
            let r = t.rotation;
            let pose = Pose::from_parts(
                Vector::new(t.translation.x, t.translation.y, t.translation.z),
                Rotation::from_xyzw(r.i, r.j, r.k, r.w),
            ) * *local;
            for (bp, ball) in &self.balls {
                match parry3d_f64::query::distance(&pose, shape.as_ref(), bp, ball) {
                    Ok(d) if d.distance >= MARGIN_M => {}
                    _ => return false,
                }
            }
        }
        true
    }
}

/// The `rrt` crate's planner with any vertex check; returns the path or `None`.
fn peer_plan(
    p: &Problem,
    seed: u64,
    lower: &[f64],
    upper: &[f64],
    mut is_free: impl FnMut(&[f64]) -> bool,
) -> Option<Vec<Vec<f64>>> {
    let rng = RefCell::new(ChaCha8Rng::seed_from_u64(seed));
    let sample = || {
        let mut r = rng.borrow_mut();
        lower
            .iter()
            .zip(upper)
            .map(|(l, u)| r.random_range(*l..*u))
            .collect::<Vec<f64>>()
    };
    rrt::dual_rrt_connect(
        &p.start,
        &p.goal,
        |q: &[f64]| is_free(q),
        sample,
        PEER_EXTEND_RAD,
        PEER_MAX_TRY,
    )
    .ok()
}

/// Ours: planner, certified motion validator and checker, built once per problem set.
struct Ours {
    space: JointSpace,
    /// Range 1 rad, for rrt's clearance validator (it reports no valid prefix).
    planner: RrtConnect,
    /// Range 4 rad, advancing to the certified prefix of a rejected edge (per-link edges).
    planner_long: RrtConnect,
    motion: ClearanceMotionValidator,
    checkers: Vec<ArmValidity>,
    /// The collision crate's per-link certified motion check, one per problem.
    arm_motions: Vec<ArmMotion>,
}

impl Ours {
    fn new(robot: &Robot, problems: &[Problem]) -> Self {
        let checkers: Vec<ArmValidity> = problems
            .iter()
            .map(|p| ArmValidity::new(robot.clone(), &p.spheres))
            .collect();
        let rates = checkers[0].rates();
        Self {
            space: JointSpace::new(robot.lower_limits(), robot.upper_limits()).expect("limits"),
            planner: RrtConnect::new(PlannerConfig {
                range: 1.0,
                max_time_s: 10.0,
                max_iterations: 1_000_000,
                ..PlannerConfig::default()
            })
            .expect("config"),
            planner_long: RrtConnect::new(PlannerConfig {
                range: env_or("PLAN_RANGE", 4.0),
                advance_to_last_valid: env_or("PLAN_ADVANCE", true),
                max_time_s: 10.0,
                max_iterations: 1_000_000,
                ..PlannerConfig::default()
            })
            .expect("config"),
            motion: ClearanceMotionValidator::new(rates, 1e-4)
                .expect("rates")
                .with_max_states(env_or("PLAN_MAX_STATES", MAX_MOTION_STATES)),
            checkers,
            arm_motions: problems
                .iter()
                .map(|p| {
                    ArmMotion::new(
                        robot.clone(),
                        &p.spheres,
                        env_or("PLAN_MAX_STATES", MAX_MOTION_STATES),
                    )
                })
                .collect(),
        }
    }

    fn plan(&mut self, i: usize, p: &Problem, seed: u64) -> Option<veer_rrt::Solution> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        self.planner
            .solve(
                &self.space,
                &mut self.checkers[i],
                &mut self.motion,
                &p.start,
                &p.goal,
                &mut rng,
            )
            .ok()
    }

    /// As [`Ours::plan`], edges validated by the collision crate's per-link certified check.
    fn plan_arm(&mut self, i: usize, p: &Problem, seed: u64) -> Option<veer_rrt::Solution> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        self.planner_long
            .solve(
                &self.space,
                &mut self.checkers[i],
                &mut self.arm_motions[i],
                &p.start,
                &p.goal,
                &mut rng,
            )
            .ok()
    }
}

fn percentile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

/// How many of the `(problem, path)` pairs collide when re-checked densely (0.01 rad) by the
/// independent checker: after all plans, so that the timed plans run back to back.
fn unsafe_paths(robot: &Robot, problems: &[Problem], paths: &[(usize, Vec<Vec<f64>>)]) -> u64 {
    paths
        .iter()
        .filter(|(i, path)| {
            let mut ind = IiwaChecker::new(robot.clone(), problems[*i].spheres.clone());
            dense_check(&mut ind, path, 0.01).is_some()
        })
        .count() as u64
}

fn summary(robot: &Robot, problems: &[Problem], ours: &mut Ours, peers: &[PeerChecker]) {
    let lower = robot.lower_limits();
    let upper = robot.upper_limits();
    // seeds per problem in the summary (`PLAN_SEEDS`, default 5)
    let seeds: u64 = std::env::var("PLAN_SEEDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(5);
    // one line per plan of ours (`PLAN_VERBOSE=1`)
    let verbose = std::env::var_os("PLAN_VERBOSE").is_some();
    // only this problem (`PLAN_PROBLEM=i`, to study one)
    let only: Option<usize> = std::env::var("PLAN_PROBLEM")
        .ok()
        .and_then(|s| s.parse().ok());
    let skip = |i: usize| only.is_some_and(|o| o != i);
    let n = if only.is_some() {
        1
    } else {
        problems.len() as u64
    } * seeds;
    // per-check cost of each collision check, on random configurations
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let qs: Vec<Vec<f64>> = (0..2000)
        .map(|_| {
            lower
                .iter()
                .zip(&upper)
                .map(|(l, u)| rng.random_range(*l..*u))
                .collect()
        })
        .collect();
    let t = Instant::now();
    let mut acc = 0usize;
    for q in &qs {
        acc += ours.checkers[0].clearance(q).is_some_and(|c| c > 0.0) as usize;
    }
    let ours_check_s = t.elapsed().as_secs_f64() / qs.len() as f64;
    let t = Instant::now();
    for q in &qs {
        acc += peers[0].is_free(q) as usize;
    }
    let peer_check_s = t.elapsed().as_secs_f64() / qs.len() as f64;
    black_box(acc);

    // `check_s`: the time of one check, to estimate the share; or `Err(s)`: the time measured
    let report = |name: &str,
                  times: &mut Vec<f64>,
                  checks: &mut Vec<f64>,
                  solved: u64,
                  unsafe_paths: u64,
                  check_s: Result<f64, f64>| {
        let mean_t = times.iter().sum::<f64>() / times.len() as f64;
        let mean_c = checks.iter().sum::<f64>() / checks.len() as f64;
        let share = match check_s {
            Ok(per_check) => mean_c * per_check / mean_t,
            Err(measured) => measured / times.iter().sum::<f64>(),
        };
        eprintln!(
            "{name:<34} solved {solved}/{n}, unsafe on dense re-check {unsafe_paths}, median {:.1} us, p95 {:.1} us, mean {:.0} us, \
             median checks/plan {:.0}, collision-check share {:.0} %",
            1e6 * percentile(times, 0.5),
            1e6 * percentile(times, 0.95),
            1e6 * mean_t,
            percentile(checks, 0.5),
            100.0 * share.min(1.0),
        );
    };

    // The four variants plan each (seed, problem) in turn, so that a machine that slows down
    // for a while slows them alike.
    const LABELS: [&str; 4] = [
        "ours (veer-rrt + our check)",
        "ours (per-link certified edges)",
        "rrt crate + k + parry",
        "rrt crate + our check",
    ];
    let mut times: [Vec<f64>; 4] = Default::default();
    let mut checks: [Vec<f64>; 4] = Default::default();
    let mut paths: [Vec<(usize, Vec<Vec<f64>>)>; 4] = Default::default();
    let mut solved = [0u64; 4];
    // per-link edges: the time measured in the certified checks, plus the validity checks
    let mut check_time = 0.0;
    for s in 0..seeds {
        for (i, p) in problems.iter().enumerate() {
            if skip(i) {
                continue;
            }
            for (v, label) in LABELS.iter().enumerate() {
                let before = ours.arm_motions[i].states;
                let before_s = ours.arm_motions[i].seconds;
                let count = Cell::new(0u64);
                let t = Instant::now();
                let plan = match v {
                    0 | 1 => {
                        let sol = if v == 1 {
                            ours.plan_arm(i, p, s)
                        } else {
                            ours.plan(i, p, s)
                        };
                        sol.map(|sol| (sol.path.to_vecs(), Some(sol.stats)))
                    }
                    2 => peer_plan(p, s, &lower, &upper, |q| {
                        count.set(count.get() + 1);
                        peers[i].is_free(q)
                    })
                    .map(|path| (path, None)),
                    _ => {
                        let c = &mut ours.checkers[i];
                        peer_plan(p, s, &lower, &upper, |q| {
                            count.set(count.get() + 1);
                            c.is_valid(q)
                        })
                        .map(|path| (path, None))
                    }
                };
                times[v].push(t.elapsed().as_secs_f64());
                let Some((path, stats)) = plan else {
                    continue;
                };
                solved[v] += 1;
                let plan_checks = match &stats {
                    // the per-link validator's states are not seen by the planner's counter
                    Some(stats) if v == 1 => {
                        let states = ours.arm_motions[i].states - before;
                        check_time += ours.arm_motions[i].seconds - before_s
                            + stats.validity_checks as f64 * ours_check_s;
                        if verbose {
                            eprintln!(
                                "  {label} problem {i:>2} seed {s}: {:.1} us, {} iterations, \
                                 trees {}+{}, {} motion checks, {} states, {} validity checks",
                                1e6 * times[v].last().copied().unwrap_or(0.0),
                                stats.iterations,
                                stats.start_tree_size,
                                stats.goal_tree_size,
                                stats.motion_checks,
                                states,
                                stats.validity_checks
                            );
                        }
                        stats.validity_checks + states
                    }
                    Some(stats) => stats.validity_checks,
                    None => count.get(),
                };
                checks[v].push(plan_checks as f64);
                paths[v].push((i, path));
            }
        }
    }
    for (v, label) in LABELS.iter().enumerate() {
        let bad = unsafe_paths(robot, problems, &paths[v]);
        let share = match v {
            0 | 3 => Ok(ours_check_s),
            1 => Err(check_time),
            _ => Ok(peer_check_s),
        };
        report(label, &mut times[v], &mut checks[v], solved[v], bad, share);
    }
    eprintln!(
        "per check: ours {:.0} ns (clearance), k + parry {:.0} ns (boolean)",
        1e9 * ours_check_s,
        1e9 * peer_check_s
    );
}

fn bench_plan(c: &mut Criterion) {
    let set = load_problems();
    let problems = set.problems;
    let robot = Robot::kuka_iiwa();
    let lower = robot.lower_limits();
    let upper = robot.upper_limits();
    let mut ours = Ours::new(&robot, &problems);
    let peers: Vec<PeerChecker> = problems
        .iter()
        .map(|p| PeerChecker::new(&robot, p))
        .collect();
    summary(&robot, &problems, &mut ours, &peers);

    let mut group = c.benchmark_group("iiwa_plan");
    let mut k = 0u64;
    group.bench_function("a_ours_end_to_end", |b| {
        b.iter(|| {
            k += 1;
            let i = (k % problems.len() as u64) as usize;
            black_box(ours.plan(i, &problems[i], k))
        })
    });
    let mut k = 0u64;
    group.bench_function("a_ours_per_link_edges_end_to_end", |b| {
        b.iter(|| {
            k += 1;
            let i = (k % problems.len() as u64) as usize;
            black_box(ours.plan_arm(i, &problems[i], k))
        })
    });
    let mut k = 0u64;
    group.bench_function("a_rrt_crate_k_parry_end_to_end", |b| {
        b.iter(|| {
            k += 1;
            let i = (k % problems.len() as u64) as usize;
            black_box(peer_plan(&problems[i], k, &lower, &upper, |q| {
                peers[i].is_free(q)
            }))
        })
    });
    let mut k = 0u64;
    group.bench_function("b_rrt_crate_with_our_check", |b| {
        b.iter(|| {
            k += 1;
            let i = (k % problems.len() as u64) as usize;
            let c = &mut ours.checkers[i];
            black_box(peer_plan(&problems[i], k, &lower, &upper, |q| {
                c.is_valid(q)
            }))
        })
    });
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(4));
    targets = bench_plan
}
criterion_main!(benches);
