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
