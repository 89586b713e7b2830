//! Space-time planning on a toy moving obstacle: a disc that swings across the straight path.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use veer_rrt::{ConfigurationSpace, Error, JointSpace, SpaceTimeConfig, SpaceTimeRrt, StateIssue};

const R: f64 = 0.3;
const PERIOD_S: f64 = 2.0;

/// Centre of the disc at time `t`: it swings along x = 0 through y in [-0.9, 0.9], and crosses
/// y = 0 at t = 0.8 s, when a full-speed straight move from (-0.8, 0) to (0.8, 0) is at x = 0.
fn centre(t: f64) -> [f64; 2] {
    let phase = 2.0 * std::f64::consts::PI * (t - 0.8) / PERIOD_S;
    [0.0, 0.9 * phase.sin()]
}

fn clear_of(q: &[f64], t: f64, radius: f64) -> bool {
    let c = centre(t);
    ((q[0] - c[0]).powi(2) + (q[1] - c[1]).powi(2)).sqrt() > radius
}

fn config() -> SpaceTimeConfig {
    SpaceTimeConfig {
        max_velocity: vec![1.0, 1.0],
        range: 0.3,
        horizon_s: 8.0,
        goal_hold_s: 0.0,
        max_time_s: 30.0,
        ..SpaceTimeConfig::default()
    }
}

#[test]
fn straight_move_collides_but_timed_plan_does_not() {
    let space = JointSpace::cube(2, -1.0, 1.0).unwrap();
    let (start, goal) = ([-0.8, 0.0], [0.8, 0.0]);
    // the straight move at full speed hits the disc
    let hits = (0..=1600).any(|i| {
        let t = i as f64 * 1e-3;
        let x = -0.8 + t;
        !clear_of(&[x, 0.0], t, R)
    });
    assert!(hits);
    for seed in 0..10 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut planner = SpaceTimeRrt::new(config()).unwrap();
        // the planner sees the disc inflated by 2 cm; the replay checks the true disc
        let mut checker = |q: &[f64], t: f64| clear_of(q, t, R + 0.02);
        let sol = planner
            .solve(&space, &mut checker, &start, 0.0, &goal, &mut rng)
            .unwrap();
        let traj = &sol.trajectory;
        assert_eq!(traj.path().first().unwrap(), &start);
        assert_eq!(traj.path().last().unwrap(), &goal);
        assert!(traj.times_s().windows(2).all(|w| w[1] >= w[0]));
        assert!(traj.end_s() <= 8.0 + 1e-9);
        // replay at 1 ms against the moving disc, and check the speed limits
        let mut q = [0.0; 2];
        let mut prev = start;
        let steps = (traj.end_s() / 1e-3).ceil() as usize;
        for i in 0..=steps {
            let t = i as f64 * 1e-3;
            traj.sample(&space, t, &mut q).unwrap();
            assert!(
                clear_of(&q, t, R),
                "seed {seed}: collision at t = {t}, q = {q:?}"
            );
            assert!(space.satisfies_bounds(&q));
            if i > 0 {
                for k in 0..2 {
                    assert!(
                        (q[k] - prev[k]).abs() <= 1e-3 * 1.0 + 1e-9,
                        "speed limit broken at t = {t}"
                    );
                }
            }
            prev = q;
        }
        assert_eq!(q, goal);
    }
}

/// With `sooner_goal_checks`, a found path ends at the tree vertex that reaches the goal
/// soonest: on the same seeds it never arrives later than the first path found, arrives sooner
/// on some, and stays clear of the true disc at every millisecond.
#[test]
fn sooner_goal_checks_never_arrive_later() {
    let space = JointSpace::cube(2, -1.0, 1.0).unwrap();
    let (start, goal) = ([-0.8, 0.0], [0.8, 0.0]);
    let solve = |seed, checks| {
        let mut checker = |q: &[f64], t: f64| clear_of(q, t, R + 0.02);
        SpaceTimeRrt::new(SpaceTimeConfig {
            sooner_goal_checks: checks,
            shortcut_attempts: 0,
            ..config()
        })
        .unwrap()
        .solve(
            &space,
            &mut checker,
            &start,
            0.0,
            &goal,
            &mut ChaCha8Rng::seed_from_u64(seed),
        )
        .unwrap()
        .trajectory
    };
    let mut sooner = 0;
    for seed in 0..20 {
        let (first, best) = (solve(seed, 0), solve(seed, 1000));
        assert!(best.end_s() <= first.end_s(), "seed {seed}: later");
        sooner += usize::from(best.end_s() < first.end_s() - 1e-6);
        assert_eq!(best.path().last().unwrap(), &goal);
        let mut q = [0.0; 2];
        for i in 0..=(best.end_s() / 1e-3).ceil() as usize {
            let t = i as f64 * 1e-3;
            best.sample(&space, t, &mut q).unwrap();
            assert!(clear_of(&q, t, R), "seed {seed}: collision at t = {t}");
        }
    }
    assert!(sooner >= 5, "sooner on {sooner} of 20 seeds");
}

#[test]
fn same_seed_same_trajectory() {
    let space = JointSpace::cube(2, -1.0, 1.0).unwrap();
    let run = |seed| {
        let mut checker = |q: &[f64], t: f64| clear_of(q, t, R + 0.02);
        SpaceTimeRrt::new(config())
            .unwrap()
            .solve(
                &space,
                &mut checker,
                &[-0.8, 0.0],
                0.0,
                &[0.8, 0.0],
                &mut ChaCha8Rng::seed_from_u64(seed),
            )
            .unwrap()
            .trajectory
    };
    assert_eq!(run(4), run(4));
}

#[test]
fn goal_hold_and_errors() {
    let space = JointSpace::cube(2, -1.0, 1.0).unwrap();
    // the goal is swept by the disc at some time: holding it for a full period is impossible
    let goal = [0.0, 0.5];
    let mut checker = |q: &[f64], t: f64| clear_of(q, t, R);
    let mut p = SpaceTimeRrt::new(SpaceTimeConfig {
        goal_hold_s: PERIOD_S,
        max_iterations: 300,
        ..config()
    })
    .unwrap();
    assert!(matches!(
        p.solve(
            &space,
            &mut checker,
            &[-0.8, 0.0],
            0.0,
            &goal,
            &mut ChaCha8Rng::seed_from_u64(0)
        ),
        Err(Error::Timeout { .. })
    ));
    // a short hold is fine
    let mut p = SpaceTimeRrt::new(SpaceTimeConfig {
        goal_hold_s: 0.2,
        ..config()
    })
    .unwrap();
    let sol = p
        .solve(
            &space,
            &mut checker,
            &[-0.8, 0.0],
            0.0,
            &goal,
            &mut ChaCha8Rng::seed_from_u64(0),
        )
        .unwrap();
    let t_arr = sol.trajectory.end_s();
    assert!((0..=200).all(|i| clear_of(&goal, t_arr + i as f64 * 1e-3, R)));

    // typed errors
    assert!(matches!(
        SpaceTimeRrt::new(SpaceTimeConfig::default()),
        Err(Error::InvalidConfig { .. })
    ));
    assert!(matches!(
        SpaceTimeRrt::new(SpaceTimeConfig {
            range: 0.0,
            ..config()
        }),
        Err(Error::InvalidConfig { .. })
    ));
    let mut p = SpaceTimeRrt::new(config()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    // the disc sits on (0, 0.9 sin(-0.8 pi)) at t = 0
    let c0 = centre(0.0);
    assert!(matches!(
        p.solve(&space, &mut checker, &c0, 0.0, &goal, &mut rng),
        Err(Error::InvalidStart {
            issue: StateIssue::Invalid
        })
    ));
    assert!(matches!(
        p.solve(
            &space,
            &mut checker,
            &[-0.8, 0.0],
            0.0,
            &[3.0, 0.0],
            &mut rng
        ),
        Err(Error::InvalidGoal {
            issue: StateIssue::OutOfBounds
        })
    ));
    let mut p3 = SpaceTimeRrt::new(SpaceTimeConfig {
        max_velocity: vec![1.0; 3],
        ..config()
    })
    .unwrap();
    assert!(matches!(
        p3.solve(&space, &mut checker, &[-0.8, 0.0], 0.0, &goal, &mut rng),
        Err(Error::DimensionMismatch { .. })
    ));
}
