//! Non-learning policies: baselines and references for the learners.

use rand::Rng;

use crate::arm_env::ArmEnv;
use crate::config::GuidanceMode;
use crate::error::Result;
use crate::safety::SafetyConfig;

/// A scripted policy.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ScriptedPolicy {
    /// All zeros (only the eq. 3 noise moves the arm).
    Zero,
    /// Uniform in `[-1, 1]`.
    Random,
    /// Constant-speed joint-space interpolation to the IK goal: the joint with the farthest to
    /// go moves at full speed, the others proportionally (a straight line in joint space).
    Straight,
    /// Tracks the guidance reference (feed-forward plus feedback); zero in residual mode, where
    /// the environment adds the tracker itself.
    Reference,
    /// Tracks a space-time plan on the spheres' true future, made afresh from the current
    /// state at every call ([`ArmEnv::oracle_plan`]): privileged, a teacher for a learner
    /// that sees only the present, not a controller. In residual mode, the residual that moves
    /// the environment's tracker towards it (clipped to `[-1, 1]`); where no plan is found, the
    /// tracker's own command.
    Oracle,
    /// [`ScriptedPolicy::Reference`] behind a safety layer (a potential field or a control
    /// barrier on the joint velocities; see [`SafetyConfig`]). Not for residual mode.
    SafeReference(SafetyConfig),
    /// Tracks the reference up to its last pose farther than `standoff_mm` millimetres from the
    /// target, then holds that pose: the hovering that a reward paid every step can prefer to
    /// arriving. Not for residual mode.
    Hover {
        /// Distance from the target at which the arm stops, mm.
        standoff_mm: u32,
    },
}

impl ScriptedPolicy {
    /// Writes the action for the current state of `env` into `action`.
    pub fn act(&self, env: &mut ArmEnv, rng: &mut impl Rng, action: &mut [f32]) -> Result<()> {
        let c = env.config();
        let full = c.action.scale * c.action.radps_per_unit;
        let dt = c.dt_s;
        match self {
            ScriptedPolicy::Zero => action.fill(0.0),
            ScriptedPolicy::Random => action
                .iter_mut()
                .for_each(|a| *a = rng.random_range(-1.0..=1.0)),
            ScriptedPolicy::Straight => {
                let goal = env.ik_goal()?;
                let delta: Vec<f64> = goal.iter().zip(env.q()).map(|(g, q)| g - q).collect();
                let largest = delta.iter().fold(0.0f64, |m, d| m.max(d.abs()));
                // Full speed until the last step, which lands on the goal.
                let speed = (largest / dt).min(full);
                for (a, d) in action.iter_mut().zip(&delta) {
                    *a = if largest > 0.0 {
                        (d / largest * speed / full) as f32
                    } else {
                        0.0
                    };
                }
            }
            ScriptedPolicy::Hover { standoff_mm } => {
                let mut v = vec![0.0; action.len()];
                if let Some(r) = env.reference() {
                    let standoff = *standoff_mm as f64 * 1e-3;
                    let target = env.target_m();
                    let stop = r
                        .ee_path_m()
                        .iter()
                        .position(|p| (p - target).norm() <= standoff)
                        .map_or(r.end_step(), |k| k.saturating_sub(1));
                    let k = env.step_index();
                    env.tracking_velocity_between(k.min(stop), (k + 1).min(stop), &mut v);
                }
                for (a, v) in action.iter_mut().zip(&v) {
                    *a = (v / full).clamp(-1.0, 1.0) as f32;
                }
            }
            ScriptedPolicy::SafeReference(safety) => {
                let mut v = vec![0.0; action.len()];
                env.tracking_velocity(&mut v);
                safety.filter(env, &mut v, full)?;
                for (a, v) in action.iter_mut().zip(&v) {
                    *a = (v / full).clamp(-1.0, 1.0) as f32;
                }
            }
            ScriptedPolicy::Oracle => {
                let mut v = vec![0.0; action.len()];
                match env.oracle_plan() {
                    Some(r) => env.velocity_towards(&r, &mut v),
                    None => env.tracking_velocity(&mut v),
                }
                env.action_for_velocity(&v, action);
            }
            ScriptedPolicy::Reference => {
                if c.guidance.mode == GuidanceMode::Residual {
                    action.fill(0.0);
                } else {
                    let mut v = vec![0.0; action.len()];
                    env.tracking_velocity(&mut v);
                    for (a, v) in action.iter_mut().zip(&v) {
                        *a = (v / full).clamp(-1.0, 1.0) as f32;
                    }
                }
            }
        }
        Ok(())
    }
}
