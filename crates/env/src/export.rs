//! A trained policy with what a controller needs around it: the metadata of its ONNX export
//! (the observation's layout and units, the action's scaling, the control period, the guidance
//! and the whole scene), so the file alone says how to drive the robot with it.

use veer_rl::Environment;
use veer_rl::policy::{ActorPolicy, onnx};

use crate::config::GuidanceMode;
use crate::{ArmEnv, EnvError, Result};

/// The metadata keys `veer.*` that describe `env` to a controller:
/// - `veer.observation`: the observation's parts in order (JSON: name, unit, len);
/// - `veer.control_period_s`: the period at which the policy is called;
/// - `veer.joint_velocity_radps_per_action`: the joint velocity command (rad/s) per unit of
///   the action in `[-1, 1]` (eq. 3's scale times `radps_per_unit`, times the residual scale
///   in residual mode);
/// - `veer.action`: that rule in words, with the tracker's velocity added in residual mode;
/// - `veer.guidance`: the guidance mode (the reference the observation and commands assume);
/// - `veer.env_config`: the scene's whole configuration (JSON).
pub fn policy_metadata(env: &ArmEnv) -> Vec<(String, String)> {
    let c = env.config();
    let residual = c.guidance.mode == GuidanceMode::Residual;
    let per_unit = c.action.scale
        * c.action.radps_per_unit
        * if residual {
            c.guidance.residual_scale
        } else {
            1.0
        };
    let action = if residual {
        "joint velocity command (rad/s) = the RRT tracker's velocity + clip(action, -1, 1) * veer.joint_velocity_radps_per_action"
    } else {
        "joint velocity command (rad/s) = clip(action, -1, 1) * veer.joint_velocity_radps_per_action"
    };
    vec![
        ("veer.observation".into(), json(&env.observation_fields())),
        ("veer.control_period_s".into(), c.dt_s.to_string()),
        (
            "veer.joint_velocity_radps_per_action".into(),
            per_unit.to_string(),
        ),
        ("veer.action".into(), action.into()),
        (
            "veer.guidance".into(),
            serde_json::to_value(c.guidance.mode)
                .ok()
                .and_then(|v| v.as_str().map(str::to_string))
                .unwrap_or_default(),
        ),
        ("veer.env_config".into(), json(c)),
    ]
}

fn json(value: &impl serde::Serialize) -> String {
    serde_json::to_string(value).unwrap_or_default()
}

/// `policy` as an ONNX model (see [`veer_rl::policy::onnx`]) with [`policy_metadata`] of `env`
/// and `extra` entries. Refused when the policy's observation or action does not fit `env`.
pub fn export_onnx(
    policy: &ActorPolicy,
    env: &ArmEnv,
    extra: &[(String, String)],
) -> Result<Vec<u8>> {
    let (obs, act) = (env.observation_space().dim(), env.action_space().dim());
    if policy.obs_dim() != obs || policy.act_dim() != act {
        return Err(EnvError::InvalidConfig {
            field: "policy",
            reason: format!(
                "the policy takes {} observations and gives {} actions; the scene has {obs} and {act}",
                policy.obs_dim(),
                policy.act_dim()
            ),
        });
    }
    let mut metadata = policy_metadata(env);
    metadata.extend_from_slice(extra);
    Ok(onnx::export(policy, &metadata))
}
