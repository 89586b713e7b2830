//! Box (hyper-rectangle) observation and action spaces.

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::{Error, Result};

/// A box space: vectors of `f32` with per-dimension bounds `low[i] <= x[i] <= high[i]`
/// (Gymnasium's `Box`). Bounds may be infinite for observations; action spaces must be finite.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BoxSpace {
    low: Vec<f32>,
    high: Vec<f32>,
}

impl BoxSpace {
    /// A box with the given bounds. Errors if the lengths differ, the length is zero, a bound is
    /// NaN, or `low[i] > high[i]`.
    pub fn new(low: Vec<f32>, high: Vec<f32>) -> Result<Self> {
        if low.len() != high.len() {
            return Err(Error::InvalidSpace {
                reason: format!("low has {} entries, high has {}", low.len(), high.len()),
            });
        }
        if low.is_empty() {
            return Err(Error::InvalidSpace {
                reason: "zero dimensions".into(),
            });
        }
        for (i, (l, h)) in low.iter().zip(&high).enumerate() {
            if l.is_nan() || h.is_nan() || l > h {
                return Err(Error::InvalidSpace {
                    reason: format!("dimension {i}: low {l} high {h}"),
                });
            }
        }
        Ok(Self { low, high })
    }

    /// A box of `dim` dimensions, each in `[low, high]`.
    pub fn uniform(dim: usize, low: f32, high: f32) -> Result<Self> {
        Self::new(vec![low; dim], vec![high; dim])
    }

    /// Number of dimensions.
    pub fn dim(&self) -> usize {
        self.low.len()
    }

    /// Lower bounds.
    pub fn low(&self) -> &[f32] {
        &self.low
    }

    /// Upper bounds.
    pub fn high(&self) -> &[f32] {
        &self.high
    }

    /// True when every bound is finite (required of action spaces).
    pub fn is_bounded(&self) -> bool {
        self.low.iter().chain(&self.high).all(|v| v.is_finite())
    }

    /// True when `x` has the right length, is finite, and lies within the bounds.
    pub fn contains(&self, x: &[f32]) -> bool {
        x.len() == self.dim()
            && x.iter()
                .zip(self.low.iter().zip(&self.high))
                .all(|(v, (l, h))| v.is_finite() && v >= l && v <= h)
    }

    /// A uniform sample from a bounded box (unbounded dimensions give 0).
    pub fn sample(&self, rng: &mut impl Rng) -> Vec<f32> {
        self.low
            .iter()
            .zip(&self.high)
            .map(|(&l, &h)| {
                if l.is_finite() && h.is_finite() {
                    if l == h { l } else { rng.random_range(l..=h) }
                } else {
                    0.0
                }
            })
            .collect()
    }

    /// Maps `u` in `[-1, 1]` (per dimension) affinely onto `[low, high]`, writing into `out`.
    /// Values outside `[-1, 1]` are clipped first. The box must be bounded.
    pub fn unscale_into(&self, u: &[f32], out: &mut [f32]) {
        for (((o, &x), &l), &h) in out.iter_mut().zip(u).zip(&self.low).zip(&self.high) {
            let x = x.clamp(-1.0, 1.0);
            *o = l + 0.5 * (x + 1.0) * (h - l);
        }
    }

    /// Maps `x` in `[low, high]` onto `[-1, 1]` (the inverse of [`BoxSpace::unscale_into`]).
    pub fn scale_into(&self, x: &[f32], out: &mut [f32]) {
        for (((o, &v), &l), &h) in out.iter_mut().zip(x).zip(&self.low).zip(&self.high) {
            *o = if h > l {
                2.0 * (v - l) / (h - l) - 1.0
            } else {
                0.0
            };
        }
    }
}
