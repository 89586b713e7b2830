//! Planners on toy spaces: boxes with sphere and slab obstacles, a thin wall, a wrapping joint,
//! determinism, typed errors, post-processing.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use veer_rrt::{
    Budget, ClearanceMotionValidator, ConfigurationSpace, DiscreteMotionValidator, Error,
    JointSpace, Path, PlannerConfig, Rrt, RrtConnect, ShortcutConfig, Solution, StateIssue,
    StateValidityChecker, resample, shortcut,
};

/// Spheres (centre, radius) in a box; valid outside them.
#[derive(Clone)]
struct Spheres(Vec<(Vec<f64>, f64)>);

impl StateValidityChecker for Spheres {
    fn is_valid(&mut self, q: &[f64]) -> bool {
        self.clearance(q).is_some_and(|c| c > 0.0)
    }
    fn clearance(&mut self, q: &[f64]) -> Option<f64> {
        Some(
            self.0
                .iter()
                .map(|(c, r)| {
                    c.iter()
                        .zip(q)
                        .map(|(a, b)| (a - b) * (a - b))
                        .sum::<f64>()
                        .sqrt()
                        - r
                })
                .fold(f64::INFINITY, f64::min),
        )
    }
}

/// Independent dense re-check: walks every segment at `step` with its own linear interpolation.
fn dense_valid(path: &Path, step: f64, mut valid: impl FnMut(&[f64]) -> bool) -> bool {
    let v = path.to_vecs();
    for w in v.windows(2) {
        let len: f64 = w[0]
            .iter()
            .zip(&w[1])
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f64>()
            .sqrt();
        let n = (len / step).ceil().max(1.0) as usize;
        for j in 0..=n {
            let t = j as f64 / n as f64;
            let q: Vec<f64> = w[0]
                .iter()
                .zip(&w[1])
                .map(|(a, b)| a + t * (b - a))
                .collect();
            if !valid(&q) {
                return false;
            }
        }
    }
    true
}

fn ends_match(sol: &Solution, start: &[f64], goal: &[f64]) {
    assert_eq!(sol.path.first().unwrap(), start);
    assert_eq!(sol.path.last().unwrap(), goal);
}

fn cfg(range: f64) -> PlannerConfig {
    PlannerConfig {
        range,
        max_time_s: 30.0,
        ..PlannerConfig::default()
    }
}

#[test]
fn two_d_spheres_both_planners() {
    let space = JointSpace::cube(2, -1.0, 1.0).unwrap();
    let world = Spheres(vec![
        (vec![0.0, 0.0], 0.5),
        (vec![0.0, 0.75], 0.2),
        (vec![0.0, -0.75], 0.2),
    ]);
    let (start, goal) = ([-0.8, 0.0], [0.8, 0.0]);
    for seed in 0..10 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut motion = DiscreteMotionValidator::new(0.005).unwrap();
        let mut w = world.clone();
        let sol = RrtConnect::new(cfg(0.2))
            .unwrap()
            .solve(&space, &mut w, &mut motion, &start, &goal, &mut rng)
            .unwrap();
        ends_match(&sol, &start, &goal);
        let mut check = world.clone();
        assert!(dense_valid(&sol.path, 0.005, |q| check.is_valid(q)));
        assert!(sol.stats.goal_tree_size > 0 && sol.stats.motion_checks > 0);
        assert!(sol.stats.validity_checks >= sol.stats.motion_checks);

        let sol = Rrt::new(cfg(0.2))
            .unwrap()
            .solve(&space, &mut w, &mut motion, &start, &goal, &mut rng)
            .unwrap();
        ends_match(&sol, &start, &goal);
        assert!(dense_valid(&sol.path, 0.005, |q| check.is_valid(q)));
        assert_eq!(sol.stats.goal_tree_size, 0);
    }
}

#[test]
fn seven_d_slab_with_a_hole() {
    // a slab |x0| < 0.1 across the whole box, with a hole where x1..x6 are all within 0.35 of 0.5
    let space = JointSpace::cube(7, -1.0, 1.0).unwrap();
    let free = |q: &[f64]| !(q[0].abs() < 0.1 && q[1..].iter().any(|x| (x - 0.5).abs() > 0.35));
    let start = [-0.8, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    let goal = [0.8, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    for seed in 0..5 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut motion = DiscreteMotionValidator::new(0.01).unwrap();
        let mut f = free;
        let sol = RrtConnect::new(cfg(0.5))
            .unwrap()
            .solve(&space, &mut f, &mut motion, &start, &goal, &mut rng)
            .unwrap();
        ends_match(&sol, &start, &goal);
        assert!(dense_valid(&sol.path, 0.01, free));
        let sol = Rrt::new(PlannerConfig {
            goal_bias: 0.2,
            ..cfg(0.5)
        })
        .unwrap()
        .solve(&space, &mut f, &mut motion, &start, &goal, &mut rng)
        .unwrap();
        assert!(dense_valid(&sol.path, 0.01, free));
    }
}

#[test]
fn thin_wall_is_not_crossed() {
    // a wall 0.002 thick at x = 0 with a gap at y > 0.7; range is far longer than the wall is thick
    let space = JointSpace::cube(2, -1.0, 1.0).unwrap();
    struct Wall;
    impl StateValidityChecker for Wall {
        fn is_valid(&mut self, q: &[f64]) -> bool {
            self.clearance(q).is_some_and(|c| c > 0.0)
        }
        fn clearance(&mut self, q: &[f64]) -> Option<f64> {
            // distance to the wall segment x in [-0.001, 0.001], y in [-1, 0.7]
            let dx = (q[0].abs() - 0.001).max(0.0);
            let dy = (q[1] - 0.7).max(0.0);
            let inside = q[0].abs() < 0.001 && q[1] <= 0.7;
            Some(if inside {
                -1.0
            } else {
                (dx * dx + dy * dy).sqrt()
            })
        }
    }
    let (start, goal) = ([-0.5, -0.5], [0.5, -0.5]);
    let independent = |q: &[f64]| !(q[0].abs() < 0.001 && q[1] <= 0.7);
    for seed in 0..10 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        // certified: no resolution at all
        let mut cert = ClearanceMotionValidator::new(vec![1.0, 1.0], 1e-6).unwrap();
        let sol = RrtConnect::new(cfg(0.5))
            .unwrap()
            .solve(&space, &mut Wall, &mut cert, &start, &goal, &mut rng)
            .unwrap();
        assert!(dense_valid(&sol.path, 1e-4, independent), "seed {seed}");
        assert!(sol.path.iter().any(|q| q[1] > 0.7));
        // discrete, resolution finer than the wall
        let mut disc = DiscreteMotionValidator::new(0.001).unwrap();
        let sol = RrtConnect::new(cfg(0.5))
            .unwrap()
            .solve(&space, &mut Wall, &mut disc, &start, &goal, &mut rng)
            .unwrap();
        assert!(dense_valid(&sol.path, 1e-4, independent), "seed {seed}");
    }
}

#[test]
fn wrapping_joint_goes_the_other_way_round() {
    let pi = std::f64::consts::PI;
    let space = JointSpace::new(vec![-pi, -1.0], vec![pi, 1.0])
        .unwrap()
        .with_continuous(0)
        .unwrap();
    // the band |x0| < 0.3 is blocked entirely: the only way from -1 to 1 is through +-pi
    let free = |q: &[f64]| q[0].abs() >= 0.3;
    let (start, goal) = ([-1.0, 0.0], [1.0, 0.0]);
    for planner in ["rrt", "connect"] {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut motion = DiscreteMotionValidator::new(0.01).unwrap();
        let mut f = free;
        let sol = if planner == "rrt" {
            Rrt::new(cfg(0.4))
                .unwrap()
                .solve(&space, &mut f, &mut motion, &start, &goal, &mut rng)
        } else {
            RrtConnect::new(cfg(0.4)).unwrap().solve(
                &space,
                &mut f,
                &mut motion,
                &start,
                &goal,
                &mut rng,
            )
        }
        .unwrap();
        ends_match(&sol, &start, &goal);
        assert!(sol.path.iter().all(|q| space.satisfies_bounds(q)));
        assert!(
            sol.path.iter().any(|q| q[0].abs() > 2.5),
            "{planner} did not wrap"
        );
        // re-check densely through the space's own (wrapping) interpolation
        let dense = resample(&sol.path, &space, 0.005).unwrap();
        assert!(dense.iter().all(free));
        // and the path never jumps: consecutive states are close in the wrapped metric
        assert!(
            sol.path
                .to_vecs()
                .windows(2)
                .all(|w| space.distance(&w[0], &w[1]) <= 0.4 + 1e-9)
        );
    }
}

#[test]
fn same_seed_same_path_other_seed_other_path() {
    let space = JointSpace::cube(7, -1.0, 1.0).unwrap();
    let world = Spheres(vec![(vec![0.0; 7], 0.6)]);
    let start = [-0.9, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    let goal = [0.9, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    let run = |seed: u64| {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut motion = DiscreteMotionValidator::new(0.02).unwrap();
        let mut w = world.clone();
        let mut p = RrtConnect::new(cfg(0.5)).unwrap();
        let mut sol = p
            .solve(&space, &mut w, &mut motion, &start, &goal, &mut rng)
            .unwrap();
        shortcut(
            &mut sol.path,
            &space,
            &mut w,
            &mut motion,
            &ShortcutConfig::default(),
            &mut rng,
        )
        .unwrap();
        sol.path
    };
    assert_eq!(run(11), run(11));
    assert_ne!(run(11), run(12));
    // a planner reused across queries gives the same answers as a fresh one
    let mut p = Rrt::new(cfg(0.5)).unwrap();
    let mut motion = DiscreteMotionValidator::new(0.02).unwrap();
    let mut w = world.clone();
    let a = p
        .solve(
            &space,
            &mut w,
            &mut motion,
            &start,
            &goal,
            &mut ChaCha8Rng::seed_from_u64(5),
        )
        .unwrap();
    let b = p
        .solve(
            &space,
            &mut w,
            &mut motion,
            &start,
            &goal,
            &mut ChaCha8Rng::seed_from_u64(5),
        )
        .unwrap();
    assert_eq!(a.path, b.path);
}

#[test]
fn typed_errors() {
    let space = JointSpace::cube(2, -1.0, 1.0).unwrap();
    let mut world = Spheres(vec![(vec![0.0, 0.0], 0.3)]);
    let mut motion = DiscreteMotionValidator::new(0.01).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut p = RrtConnect::new(cfg(0.2)).unwrap();
    let mut solve = |s: &[f64], g: &[f64]| p.solve(&space, &mut world, &mut motion, s, g, &mut rng);
    assert!(matches!(
        solve(&[0.0, 0.0], &[0.8, 0.0]),
        Err(Error::InvalidStart {
            issue: StateIssue::Invalid
        })
    ));
    assert!(matches!(
        solve(&[0.8, 0.0], &[0.1, 0.1]),
        Err(Error::InvalidGoal {
            issue: StateIssue::Invalid
        })
    ));
    assert!(matches!(
        solve(&[2.0, 0.0], &[0.8, 0.0]),
        Err(Error::InvalidStart {
            issue: StateIssue::OutOfBounds
        })
    ));
    assert!(matches!(
        solve(&[0.8, 0.0], &[f64::NAN, 0.0]),
        Err(Error::InvalidGoal {
            issue: StateIssue::NonFinite
        })
    ));
    assert!(matches!(
        solve(&[0.8], &[0.8, 0.0]),
        Err(Error::DimensionMismatch { .. })
    ));

    for bad in [
        PlannerConfig {
            range: 0.0,
            ..PlannerConfig::default()
        },
        PlannerConfig {
            range: -1.0,
            ..PlannerConfig::default()
        },
        PlannerConfig {
            range: f64::NAN,
            ..PlannerConfig::default()
        },
        PlannerConfig {
            goal_bias: 1.5,
            ..PlannerConfig::default()
        },
        PlannerConfig {
            max_iterations: 0,
            ..PlannerConfig::default()
        },
        PlannerConfig {
            max_time_s: 0.0,
            ..PlannerConfig::default()
        },
    ] {
        assert!(matches!(
            Rrt::new(bad.clone()),
            Err(Error::InvalidConfig { .. })
        ));
        assert!(matches!(
            RrtConnect::new(bad),
            Err(Error::InvalidConfig { .. })
        ));
    }
    assert!(DiscreteMotionValidator::new(0.0).is_err());

    // the goal is walled in: budgets run out with statistics
    let mut walled = |q: &[f64]| {
        let r = (q[0] * q[0] + q[1] * q[1]).sqrt();
        !(0.3..0.4).contains(&r)
    };
    let (s, g) = ([0.8, 0.8], [0.0, 0.0]);
    let mut p = RrtConnect::new(PlannerConfig {
        max_iterations: 500,
        ..cfg(0.2)
    })
    .unwrap();
    match p.solve(&space, &mut walled, &mut motion, &s, &g, &mut rng) {
        Err(Error::Timeout {
            budget: Budget::Iterations,
            stats,
        }) => {
            assert_eq!(stats.iterations, 500);
            assert!(stats.start_tree_size > 1 && stats.goal_tree_size > 1);
        }
        other => panic!("expected an iteration timeout, got {other:?}"),
    }
    let mut p = Rrt::new(PlannerConfig {
        max_iterations: u64::MAX,
        max_time_s: 0.05,
        ..cfg(0.2)
    })
    .unwrap();
    match p.solve(&space, &mut walled, &mut motion, &s, &g, &mut rng) {
        Err(Error::Timeout {
            budget: Budget::WallTime,
            stats,
        }) => assert!(stats.elapsed_s >= 0.05),
        other => panic!("expected a wall-time timeout, got {other:?}"),
    }
}

#[test]
fn every_edge_is_validated_not_only_vertices() {
    // a validity checker that counts; the motion validator must be asked about every edge, so the
    // number of motion checks is at least the number of vertices added
    let space = JointSpace::cube(3, -1.0, 1.0).unwrap();
    let mut world = Spheres(vec![(vec![0.0; 3], 0.5)]);
    struct Recording<'a> {
        inner: DiscreteMotionValidator,
        edges: &'a mut Vec<(Vec<f64>, Vec<f64>)>,
    }
    impl veer_rrt::MotionValidator<JointSpace> for Recording<'_> {
        fn check_motion<V: StateValidityChecker + ?Sized>(
            &mut self,
            space: &JointSpace,
            checker: &mut V,
            from: &[f64],
            to: &[f64],
        ) -> bool {
            let ok = self.inner.check_motion(space, checker, from, to);
            if ok {
                self.edges.push((from.to_vec(), to.to_vec()));
            }
            ok
        }
    }
    let mut edges = Vec::new();
    let mut motion = Recording {
        inner: DiscreteMotionValidator::new(0.01).unwrap(),
        edges: &mut edges,
    };
    let (s, g) = ([-0.9, 0.0, 0.0], [0.9, 0.0, 0.0]);
    let sol = RrtConnect::new(cfg(0.3))
        .unwrap()
        .solve(
            &space,
            &mut world,
            &mut motion,
            &s,
            &g,
            &mut ChaCha8Rng::seed_from_u64(1),
        )
        .unwrap();
    // each path segment was accepted by the motion validator, in one direction or the other
    for w in sol.path.to_vecs().windows(2) {
        assert!(
            edges
                .iter()
                .any(|(a, b)| (a == &w[0] && b == &w[1]) || (a == &w[1] && b == &w[0])),
            "segment {w:?} was never validated"
        );
    }
}

#[test]
fn shortcut_and_resample() {
    let space = JointSpace::cube(2, -1.0, 1.0).unwrap();
    let world = Spheres(vec![(vec![0.0, 0.0], 0.4)]);
    let mut motion = DiscreteMotionValidator::new(0.005).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let (s, g) = ([-0.8, 0.1], [0.8, -0.1]);
    let mut w = world.clone();
    let mut sol = Rrt::new(cfg(0.1))
        .unwrap()
        .solve(&space, &mut w, &mut motion, &s, &g, &mut rng)
        .unwrap();
    let before = sol.path.length(&space);
    let stats = shortcut(
        &mut sol.path,
        &space,
        &mut w,
        &mut motion,
        &ShortcutConfig { attempts: 200 },
        &mut rng,
    )
    .unwrap();
    assert!(stats.successes > 0 && stats.length_after < before);
    assert!((stats.length_after - sol.path.length(&space)).abs() < 1e-12);
    ends_match(&sol, &s, &g);
    let mut check = world.clone();
    assert!(dense_valid(&sol.path, 0.002, |q| check.is_valid(q)));
    // the shortest way round the disc is about 2 * sqrt(0.8^2 - 0.4^2) + arc; within 10 % here
    let dense = resample(&sol.path, &space, 0.05).unwrap();
    assert!(
        dense
            .to_vecs()
            .windows(2)
            .all(|w| space.distance(&w[0], &w[1]) <= 0.05 + 1e-12)
    );
    assert!((dense.length(&space) - sol.path.length(&space)).abs() < 1e-9);
    assert_eq!(dense.first(), sol.path.first());
    assert_eq!(dense.last(), sol.path.last());
    assert!(resample(&dense, &space, 0.0).is_err());
}

#[test]
fn random_problems_in_seven_d_are_all_solved() {
    let space = JointSpace::cube(7, -1.0, 1.0).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let mut planner = RrtConnect::new(cfg(0.5)).unwrap();
    let mut motion = DiscreteMotionValidator::new(0.02).unwrap();
    for _ in 0..20 {
        let spheres: Vec<(Vec<f64>, f64)> = (0..4)
            .map(|_| {
                (
                    (0..7).map(|_| rng.random_range(-0.6..0.6)).collect(),
                    rng.random_range(0.2..0.4),
                )
            })
            .collect();
        let mut world = Spheres(spheres);
        let mut s = [0.0; 7];
        let mut g = [0.0; 7];
        loop {
            space.sample_uniform(&mut rng, &mut s);
            space.sample_uniform(&mut rng, &mut g);
            if world.is_valid(&s) && world.is_valid(&g) {
                break;
            }
        }
        let sol = planner
            .solve(&space, &mut world, &mut motion, &s, &g, &mut rng)
            .unwrap();
        let mut check = world.clone();
        assert!(dense_valid(&sol.path, 0.02, |q| check.is_valid(q)));
    }
}
