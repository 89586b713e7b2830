//! Space-time planning for the iiwa: two spheres sweep back and forth, in opposite directions,
//! across the straight joint-space path of a benchmark problem, so that moving straight at full
//! speed collides. The space-time plan (against the spheres' known motion) is replayed at 1 ms
//! against the moving spheres with the independent check, and is collision-free.

mod common;

use common::{ArmValidity, IiwaChecker, MARGIN_M, Sphere, load_problems, spheres_at};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use veer_kinematics::Robot;
use veer_rrt::{
    ConfigurationSpace, JointSpace, SpaceTimeConfig, SpaceTimeRrt, StateValidityChecker,
};

const MAX_JOINT_SPEED_RADPS: f64 = 1.0;
/// Extra clearance the planner keeps beyond the margin, m (covers what moves between checked states).
const BUFFER_M: f64 = 0.025;

/// Whether the trajectory `q(t)` collides with the moving spheres when replayed every 1 ms.
fn replay_collides(
    checker: &mut IiwaChecker,
    statics: &[Sphere],
    phase: f64,
    end_s: f64,
    q_at: impl Fn(f64) -> Vec<f64>,
) -> Option<f64> {
    let steps = (end_s / 1e-3).ceil() as usize;
    (0..=steps).map(|i| i as f64 * 1e-3).find(|&t| {
        checker.spheres = spheres_at(statics, t, phase);
        checker.min_distance(&q_at(t)) < MARGIN_M
    })
}

#[test]
fn space_time_plan_avoids_the_moving_spheres_by_timing() {
    let set = load_problems();
    let robot = Robot::kuka_iiwa();
    let space = JointSpace::new(robot.lower_limits(), robot.upper_limits()).unwrap();
    let p = &set.problems[0];
    let (start, goal) = (p.start.clone(), p.goal.clone());
    let t_straight = start
        .iter()
        .zip(&goal)
        .map(|(a, b)| (b - a).abs() / MAX_JOINT_SPEED_RADPS)
        .fold(0.0, f64::max);
    let straight = |t: f64| -> Vec<f64> {
        let f = (t / t_straight).clamp(0.0, 1.0);
        start
            .iter()
            .zip(&goal)
            .map(|(a, b)| a + f * (b - a))
            .collect()
    };
    let mut independent = IiwaChecker::new(robot.clone(), Vec::new());
    // phases at which the spheres leave start and goal free, and moving straight collides
    let phases: Vec<f64> = (0..20)
        .map(|k| k as f64 / 20.0)
        .filter(|&ph| {
            let mut ok = true;
            for t in [0.0, t_straight] {
                independent.spheres = spheres_at(&p.spheres, t, ph);
                ok &= independent.min_distance(if t == 0.0 { &start } else { &goal })
                    >= MARGIN_M + BUFFER_M;
            }
            ok && replay_collides(&mut independent, &p.spheres, ph, t_straight, straight).is_some()
        })
        .collect();
    assert!(
        phases.len() >= 3,
        "the spheres must cross the straight path: {phases:?}"
    );

    for (n, &phase) in phases.iter().take(3).enumerate() {
        let mut planning = ArmValidity::new(robot.clone(), &p.spheres);
        let statics = p.spheres.clone();
        let mut checker = |q: &[f64], t: f64| {
            planning.sweep_spheres(&statics, t, phase);
            planning.clearance(q).is_some_and(|c| c >= BUFFER_M)
        };
        let mut planner = SpaceTimeRrt::new(SpaceTimeConfig {
            max_velocity: vec![MAX_JOINT_SPEED_RADPS; 7],
            range: 1.0,
            horizon_s: 15.0,
            resolution: 0.01,
            time_resolution_s: 0.005,
            max_time_s: 60.0,
            ..SpaceTimeConfig::default()
        })
        .unwrap();
        let sol = planner
            .solve(
                &space,
                &mut checker,
                &start,
                0.0,
                &goal,
                &mut ChaCha8Rng::seed_from_u64(n as u64),
            )
            .unwrap_or_else(|e| panic!("phase {phase}: {e}"));
        let traj = sol.trajectory;
        let q_at = |t: f64| {
            let mut q = vec![0.0; 7];
            traj.sample(&space, t, &mut q).unwrap();
            q
        };
        assert_eq!(q_at(traj.end_s()), goal);
        if let Some(t) = replay_collides(&mut independent, &p.spheres, phase, traj.end_s(), q_at) {
            panic!("phase {phase}: the space-time plan collides at t = {t} s");
        }
        // joint speeds within the limit
        for w in traj
            .path()
            .to_vecs()
            .windows(2)
            .zip(traj.times_s().windows(2))
        {
            let (q, t) = w;
            let dt = t[1] - t[0];
            assert!(
                space.distance(&q[0], &q[1]) == 0.0
                    || q[0]
                        .iter()
                        .zip(&q[1])
                        .all(|(a, b)| (b - a).abs() <= MAX_JOINT_SPEED_RADPS * dt + 1e-9)
            );
        }
        println!(
            "phase {phase}: arrival {:.2} s (straight {:.2} s), {} states, {:?}",
            traj.end_s(),
            t_straight,
            traj.path().len(),
            sol.stats
        );
    }
}
