//! What [`ArmEnv::new`] checks of a scenario before any episode: a start clear of the obstacles
//! and startable for the planner, and a target within reach.

use nalgebra::{Isometry3, Point3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use veer_collision::{BackAndForth, ObstacleMotion, RobotCollisionModel, Sphere};
use veer_kinematics::{IkConfig, KinematicsError, Robot};

#[cfg(doc)]
use super::ArmEnv;
use crate::config::{ArmEnvConfig, GuidanceMode, ObstacleConfig, PlanObstacles, ReferenceKind};
use crate::error::{EnvError, Result};
use crate::guidance::swept_spheres;

/// Seed of the reachability check's own IK restarts in [`ArmEnv::new`] (its generator is local:
/// the env's streams are untouched).
const REACH_CHECK_SEED: u64 = 0x7265_6163_6863_6b31;
/// Spacing of the positions at which a sphere with a random phase is checked along its segment
/// against the start configuration, m.
const SWEEP_CHECK_STEP_M: f64 = 1e-3;

/// The obstacle's motion in an episode without a random phase (as `reset_episode` builds it
/// when the common phase is 0).
pub(super) fn motion(o: &ObstacleConfig) -> BackAndForth {
    BackAndForth {
        start_m: Point3::from(o.start_m),
        end_m: Point3::from(o.end_m),
        speed_mps: o.speed_mps,
        phase: o.phase.rem_euclid(1.0),
    }
}

/// When the arm at `poses` is `blocked` by obstacle `o` at `t = 0` in every episode, the
/// arm-to-sphere signed distance (with a random phase, the largest over the sphere's possible
/// positions); `None` when some episode starts clear. `blocked` must hold for every distance
/// below one it holds for.
///
/// Without a random phase (or on a degenerate segment) the sphere is at one place at every
/// reset. With one, it can be anywhere on its segment; the distance is 1-Lipschitz in the
/// sphere's centre, so positions `h` apart that are blocked even `h / 2` farther away prove the
/// whole segment blocked.
fn blocked_every_episode(
    model: &RobotCollisionModel,
    poses: &[Isometry3<f64>],
    o: &ObstacleConfig,
    randomize_phase: bool,
    blocked: impl Fn(f64) -> bool,
) -> Option<f64> {
    let m = motion(o);
    let len = (m.end_m - m.start_m).norm();
    let distance =
        |c: Point3<f64>| model.min_signed_distance_unchecked(poses, &[Sphere::new(c, o.radius_m)]);
    if !randomize_phase || len == 0.0 {
        let d = distance(m.position_at(0.0));
        return blocked(d).then_some(d);
    }
    let n = (len / SWEEP_CHECK_STEP_M).ceil().max(1.0) as usize;
    let half = 0.5 * len / n as f64;
    let mut largest = f64::NEG_INFINITY;
    for i in 0..=n {
        let d = distance(m.start_m + (m.end_m - m.start_m) * (i as f64 / n as f64));
        if !blocked(d + half) {
            return None;
        }
        largest = largest.max(d);
    }
    Some(largest)
}

/// [`ArmEnv::new`]'s check of the start configuration against the obstacles.
pub(super) fn check_start(
    config: &ArmEnvConfig,
    robot: &Robot,
    model: &RobotCollisionModel,
) -> Result<()> {
    let mut poses = vec![Isometry3::identity(); robot.num_links()];
    robot.fk_unchecked(&config.start_q_rad, &mut poses);
    let margin = config.collision_margin_m;
    let randomize = config.randomize_phase;
    for (i, o) in config.obstacles.iter().enumerate() {
        // The step's rule (eq. 11).
        if let Some(d) = blocked_every_episode(model, &poses, o, randomize, |d| d < margin) {
            return Err(EnvError::StartInCollision {
                obstacle: i,
                distance_m: d,
                margin_m: margin,
            });
        }
    }
    let g = &config.guidance;
    if g.mode == GuidanceMode::None {
        return Ok(());
    }
    // The planner's validity rule (`Planning::valid`), against what `ArmEnv::plan` avoids.
    let threshold = margin + g.clearance_m;
    let swept = g.reference_kind() == ReferenceKind::Rrt
        && g.joint_plan_obstacles() == PlanObstacles::Swept;
    if swept {
        let mut spheres = Vec::new();
        for o in &config.obstacles {
            swept_spheres(o.radius_m, &motion(o), &mut spheres);
        }
        let d = model.min_signed_distance_unchecked(&poses, &spheres);
        if d <= threshold {
            return Err(EnvError::PlanStartBlocked {
                what: "the swept obstacle segments".into(),
                distance_m: d,
                threshold_m: threshold,
            });
        }
        return Ok(());
    }
    for (i, o) in config.obstacles.iter().enumerate() {
        if let Some(d) = blocked_every_episode(model, &poses, o, randomize, |d| d <= threshold) {
            return Err(EnvError::PlanStartBlocked {
                what: format!("obstacles[{i}] at t = 0"),
                distance_m: d,
                threshold_m: threshold,
            });
        }
    }
    Ok(())
}

/// [`ArmEnv::new`]'s check that the (fixed) target is within reach: IK from the start, then
/// from random configurations, as `Planning::goal_configuration` tries, but kinematic only and
/// on a generator of its own.
pub(super) fn check_reach(config: &ArmEnvConfig, robot: &Robot, ee_link: usize) -> Result<()> {
    let g = &config.guidance;
    let (field, required_m) = if g.mode == GuidanceMode::None {
        ("success_radius_m", config.success_radius_m)
    } else {
        ("guidance.ik.tolerance_m", g.ik.tolerance_m)
    };
    let ik = IkConfig {
        tolerance_m: required_m,
        ..g.ik.clone()
    };
    let target = Point3::from(config.target_m);
    let mut rng = ChaCha8Rng::seed_from_u64(REACH_CHECK_SEED);
    let mut init = config.start_q_rad.clone();
    let (mut best_error_m, mut attempts) = (f64::INFINITY, 0);
    for attempt in 0..g.ik_attempts.max(1) {
        if attempt > 0 {
            init = robot.sample_q(&mut rng);
        }
        match robot.ik_position(ee_link, &target, &init, &ik, &mut rng) {
            Ok(_) => return Ok(()),
            Err(KinematicsError::IkNotConverged {
                best_error_m: e,
                attempts: a,
                ..
            }) => {
                best_error_m = best_error_m.min(e);
                attempts += a;
            }
            Err(e) => return Err(e.into()),
        }
    }
    Err(EnvError::TargetUnreachable {
        target_m: config.target_m,
        best_error_m,
        required_m,
        field,
        attempts,
    })
}
