//! The paper scene is hard, and guidance solves it: scripted policies over seeded episodes.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use veer_env::{ArmEnv, ArmEnvConfig, GuidanceMode, Outcome, ScriptedPolicy};
use veer_rl::Environment;

fn rates(mode: GuidanceMode, policy: ScriptedPolicy, episodes: u64) -> (f64, f64) {
    let mut env = ArmEnv::new(ArmEnvConfig::paper().with_guidance(mode)).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut a = [0.0f32; 7];
    let (mut success, mut collision) = (0, 0);
    for seed in 0..episodes {
        env.reset(Some(seed)).unwrap();
        loop {
            policy.act(&mut env, &mut rng, &mut a).unwrap();
            let s = env.step(&a).unwrap();
            if s.done() {
                break;
            }
        }
        match env.outcome() {
            Outcome::Success => success += 1,
            Outcome::Collision => collision += 1,
            _ => {}
        }
    }
    (
        success as f64 / episodes as f64,
        collision as f64 / episodes as f64,
    )
}

/// SPEC §1: moving straight to the IK goal collides in at least half of the random phases.
#[test]
fn straight_line_collides_in_most_phases() {
    let (success, collision) = rates(GuidanceMode::None, ScriptedPolicy::Straight, 200);
    eprintln!("straight: success {success}, collision {collision}");
    assert!(collision >= 0.5, "collision rate {collision}");
}

#[test]
fn following_the_rrt_reference_mostly_succeeds() {
    let (success, collision) = rates(GuidanceMode::Rrt, ScriptedPolicy::Reference, 40);
    eprintln!("rrt reference: success {success}, collision {collision}");
    assert!(
        success >= 0.95 && collision == 0.0,
        "success {success}, collision {collision}"
    );
}

#[test]
fn following_the_spacetime_reference_avoids_the_moving_spheres() {
    // The space-time plan dodges the spheres where they will be, so following it never
    // collides; its timing is tight, so about a third of the episodes reach the target in time.
    let (success, collision) = rates(GuidanceMode::SpaceTime, ScriptedPolicy::Reference, 40);
    eprintln!("space-time reference: success {success}, collision {collision}");
    assert!(collision <= 0.05, "collision rate {collision}");
    assert!(success >= 0.25, "success rate {success}");
}

#[test]
fn residual_with_zero_correction_mostly_succeeds() {
    let (success, collision) = rates(GuidanceMode::Residual, ScriptedPolicy::Reference, 40);
    eprintln!("residual, zero action: success {success}, collision {collision}");
    assert!(
        success >= 0.95 && collision == 0.0,
        "success {success}, collision {collision}"
    );
}

#[test]
fn guidance_is_deterministic() {
    let plan = |seed| {
        let mut env = ArmEnv::new(ArmEnvConfig::paper().with_guidance(GuidanceMode::Rrt)).unwrap();
        env.reset(Some(seed)).unwrap();
        env.reference().map(|r| r.ee_path_m().to_vec())
    };
    assert!(plan(4).is_some());
    assert_eq!(plan(4), plan(4));
}

/// With a planner seed the reference is one path whatever the episode's seed; without, each
/// episode draws its own.
#[test]
fn plan_seed_fixes_the_reference() {
    let path = |plan_seed: Option<u64>, seed: u64| {
        let mut c = ArmEnvConfig::paper().with_guidance(GuidanceMode::Rrt);
        c.guidance.plan_seed = plan_seed;
        let mut env = ArmEnv::new(c).unwrap();
        env.reset(Some(seed)).unwrap();
        env.reference().unwrap().ee_path_m().to_vec()
    };
    assert_eq!(path(Some(7), 1), path(Some(7), 2));
    assert_ne!(path(None, 1), path(None, 2));
}

/// Waypoint guidance: the reward's target starts at the first waypoint (not the start pose),
/// moves to later ones as the tracker follows the path, and is the target at the end.
#[test]
fn waypoints_advance_along_the_path_to_the_target() {
    let mut c = ArmEnvConfig::paper().with_guidance(GuidanceMode::Rrt);
    c.guidance.reference_target = veer_env::ReferenceTarget::Waypoint;
    let mut env = ArmEnv::new(c).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut a = [0.0f32; 7];
    env.reset(Some(3)).unwrap();
    let first = env.info().reference_target_m;
    let ee0 = env.info().ee_m;
    let dist = |p: [f64; 3], q: [f64; 3]| {
        ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
    };
    assert!(dist(first, ee0) >= 0.1, "the first waypoint is the start");
    let mut targets = vec![first];
    loop {
        ScriptedPolicy::Reference
            .act(&mut env, &mut rng, &mut a)
            .unwrap();
        let s = env.step(&a).unwrap();
        let t = env.info().reference_target_m;
        if *targets.last().unwrap() != t {
            targets.push(t);
        }
        if s.done() {
            break;
        }
    }
    assert_eq!(env.outcome(), Outcome::Success);
    assert!(targets.len() >= 3, "waypoints taken: {}", targets.len());
    assert_eq!(*targets.last().unwrap(), ArmEnvConfig::paper().target_m);
}

/// Potential shaping with gamma 1 telescopes: an episode's position terms add up to
/// `Phi(last) - Phi(first)` (eq. 5 at the last and first states; 0 at a termination).
#[test]
fn potential_shaping_telescopes() {
    let mut c = ArmEnvConfig::paper().with_guidance(GuidanceMode::Rrt);
    c.reward.position_shaping = veer_env::PositionShaping::Potential;
    c.reward.shaping_gamma = 1.0;
    let rc = c.reward.clone();
    let mut env = ArmEnv::new(c).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut a = [0.0f32; 7];
    for (policy, seed) in [(ScriptedPolicy::Zero, 1), (ScriptedPolicy::Reference, 2)] {
        env.reset(Some(seed)).unwrap();
        let d = |i: &veer_env::StepInfo| {
            let (e, r) = (i.ee_m, i.reference_target_m);
            ((e[0] - r[0]).powi(2) + (e[1] - r[1]).powi(2) + (e[2] - r[2]).powi(2)).sqrt()
        };
        let phi0 = veer_env::position_reward(&rc, d(env.info()));
        let mut sum = 0.0;
        loop {
            policy.act(&mut env, &mut rng, &mut a).unwrap();
            let s = env.step(&a).unwrap();
            sum += env.info().terms.position;
            if s.done() {
                break;
            }
        }
        let last = if env.outcome() == Outcome::Timeout {
            veer_env::position_reward(&rc, d(env.info()))
        } else {
            0.0
        };
        assert!(
            (sum - (last - phi0)).abs() <= 1e-6 * phi0.abs().max(1.0),
            "{policy:?}: sum {sum} vs {}",
            last - phi0
        );
    }
}

/// The hovering policy stops short of the target at its standoff: never a success.
#[test]
fn hover_stops_at_its_standoff() {
    let (success, collision) = rates(
        GuidanceMode::Rrt,
        ScriptedPolicy::Hover { standoff_mm: 150 },
        10,
    );
    assert_eq!((success, collision), (0.0, 0.0));
}
