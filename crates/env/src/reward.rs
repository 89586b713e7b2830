//! The reward terms of the paper (eqs. 4–10), each a pure function of the state it reads.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::config::{RewardConfig, SmoothnessNorm};

/// Every term of one step's reward; their sum is the reward (eq. 4).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct RewardTerms {
    /// Eq. 5.
    pub position: f64,
    /// Eq. 6.
    pub direction: f64,
    /// Eq. 7.
    pub obstacle: f64,
    /// Eq. 8.
    pub smoothness: f64,
    /// Eq. 9.
    pub posture: f64,
    /// Eq. 10.
    pub exploration: f64,
    /// The collision penalty (eq. 11), on the step that collides.
    pub collision: f64,
    /// The success bonus, on the step that succeeds.
    pub success: f64,
}

impl RewardTerms {
    /// The reward: the sum of the terms (eq. 4).
    pub fn total(&self) -> f64 {
        self.position
            + self.direction
            + self.obstacle
            + self.smoothness
            + self.posture
            + self.exploration
            + self.collision
            + self.success
    }
}

/// Eq. 5: `w exp(-k D)`, plus `c / max(D, D_min)` when `D <= near_radius`; `D` in m.
pub fn position_reward(c: &RewardConfig, distance_m: f64) -> f64 {
    let mut r = c.position_weight * (-c.position_decay_per_m * distance_m).exp();
    if distance_m <= c.near_radius_m {
        r += c.near_numerator_m / distance_m.max(c.min_distance_m);
    }
    r
}

/// Eq. 6: `w clip((p_target - p_ee) . n, -b, b)` with `n` the unit direction of the end
/// effector's motion over the step (0 when it did not move).
pub fn direction_reward(
    c: &RewardConfig,
    to_target_m: &Vector3<f64>,
    ee_motion_m: &Vector3<f64>,
) -> f64 {
    let norm = ee_motion_m.norm();
    if norm < 1e-12 {
        return 0.0;
    }
    let proj = to_target_m.dot(ee_motion_m) / norm;
    c.direction_weight * proj.clamp(-c.direction_clip_m, c.direction_clip_m)
}

/// Eq. 7: `-sum_i 1 / (1 + max(d_i, 0)) / divisor`, `d_i` the arm-to-sphere-surface signed
/// distance of obstacle `i`, m. The paper writes `|d_i|`, which for a signed distance would shrink
/// the penalty as the arm penetrates deeper; the clamp is the reading it intends (the largest
/// penalty at contact and beyond).
pub fn obstacle_reward(c: &RewardConfig, distances_m: &[f64]) -> f64 {
    -distances_m
        .iter()
        .map(|d| 1.0 / (1.0 + d.max(0.0)))
        .sum::<f64>()
        / c.obstacle_divisor
}

/// Eq. 8: `-w |a_hat|` in the configured norm.
pub fn smoothness_reward(c: &RewardConfig, a_hat: &[f64]) -> f64 {
    let n = match c.smoothness_norm {
        SmoothnessNorm::L1 => a_hat.iter().map(|a| a.abs()).sum::<f64>(),
        SmoothnessNorm::L2 => a_hat.iter().map(|a| a * a).sum::<f64>().sqrt(),
    };
    -c.smoothness_weight * n
}

/// Eq. 9: `-||q|| / divisor`, `q` in rad.
pub fn posture_reward(c: &RewardConfig, q_rad: &[f64]) -> f64 {
    -q_rad.iter().map(|v| v * v).sum::<f64>().sqrt() / c.posture_divisor
}
