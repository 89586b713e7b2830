//! Joint-limit helpers: clamp, check, sample.

use rand::Rng;

use crate::error::{KinematicsError, Result};
use crate::robot::Robot;

impl Robot {
    /// Clamps every entry of `q` into its joint's position limits (continuous joints are left as they are).
    pub fn clamp_q(&self, q: &mut [f64]) -> Result<()> {
        self.check_q(q)?;
        for (v, l) in q.iter_mut().zip(self.movable_limits()) {
            *v = v.clamp(l.lower, l.upper);
        }
        Ok(())
    }

    /// Checks that `q` is finite, of length `dof()`, and within the position limits.
    pub fn check_limits(&self, q: &[f64]) -> Result<()> {
        self.check_q(q)?;
        for (i, (&v, l)) in q.iter().zip(self.movable_limits()).enumerate() {
            if v < l.lower || v > l.upper {
                return Err(KinematicsError::JointOutOfRange {
                    joint: self.joints()[self.movable_joints()[i]].name.clone(),
                    value: v,
                    lower: l.lower,
                    upper: l.upper,
                });
            }
        }
        Ok(())
    }

    /// Whether `q` is within the position limits (`false` for a wrong length or non-finite entries).
    pub fn within_limits(&self, q: &[f64]) -> bool {
        self.check_limits(q).is_ok()
    }

    /// Draws `q` uniformly within the limits (continuous joints in `[-pi, pi)`), into `q`.
    pub fn sample_q_into(&self, rng: &mut impl Rng, q: &mut [f64]) -> Result<()> {
        if q.len() != self.dof() {
            return Err(KinematicsError::WrongLength {
                what: "q",
                expected: self.dof(),
                got: q.len(),
            });
        }
        for (v, l) in q.iter_mut().zip(self.movable_limits()) {
            let (lo, hi) = if l.lower.is_finite() && l.upper.is_finite() {
                (l.lower, l.upper)
            } else {
                (-std::f64::consts::PI, std::f64::consts::PI)
            };
            *v = lo + (hi - lo) * rng.random::<f64>();
        }
        Ok(())
    }

    /// Draws `q` uniformly within the limits (continuous joints in `[-pi, pi)`).
    pub fn sample_q(&self, rng: &mut impl Rng) -> Vec<f64> {
        let mut q = vec![0.0; self.dof()];
        // The length is right by construction.
        let _ = self.sample_q_into(rng, &mut q);
        q
    }

    /// Lower position limits in movable-joint order.
    pub fn lower_limits(&self) -> Vec<f64> {
        self.movable_limits().map(|l| l.lower).collect()
    }

    /// Upper position limits in movable-joint order.
    pub fn upper_limits(&self) -> Vec<f64> {
        self.movable_limits().map(|l| l.upper).collect()
    }

    /// Velocity limits in movable-joint order (rad/s or m/s; `inf` where the URDF gives none).
    pub fn velocity_limits(&self) -> Vec<f64> {
        self.movable_limits().map(|l| l.velocity).collect()
    }
}
