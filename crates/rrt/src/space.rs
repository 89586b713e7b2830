//! Configuration spaces: dimension, bounds, sampling, distance, interpolation.

use rand::Rng;

use crate::error::{Error, Result};

/// A configuration space whose states are slices of `dimension()` coordinates.
///
/// This is OMPL's `StateSpace` in spirit: the planners only ever sample, measure, interpolate and
/// bound-check states through it, so they know nothing about what the coordinates mean. States are
/// plain `&[f64]` slices, so trees can store them in one flat `Vec<f64>`.
///
/// Contract: `distance` is a metric; `interpolate(a, b, 0)` is `a` and `interpolate(a, b, 1)` is `b`
/// (up to wrapping); `distance(a, interpolate(a, b, t)) = t * distance(a, b)` for the geodesic
/// interpolation. All methods may assume slices of the right length (the planners check once at
/// their entry).
pub trait ConfigurationSpace {
    /// Number of coordinates of a state.
    fn dimension(&self) -> usize;

    /// Lower bound of every axis (for a wrapping axis, the start of its period).
    fn lower_bounds(&self) -> &[f64];

    /// Upper bound of every axis (for a wrapping axis, the end of its period).
    fn upper_bounds(&self) -> &[f64];

    /// Draws a state uniformly within the bounds into `out`.
    fn sample_uniform(&self, rng: &mut impl Rng, out: &mut [f64]);

    /// Distance between two states, in the space's units (radians for a joint space).
    fn distance(&self, a: &[f64], b: &[f64]) -> f64;

    /// The squared distance, for comparisons (nearest neighbours rank by it). The default squares
    /// [`ConfigurationSpace::distance`]; a space whose distance is a square root returns the
    /// radicand and saves the root.
    fn distance_squared(&self, a: &[f64], b: &[f64]) -> f64 {
        let d = self.distance(a, b);
        d * d
    }

    /// Writes the state a fraction `t` in `[0, 1]` of the way from `from` to `to` into `out`.
    fn interpolate(&self, from: &[f64], to: &[f64], t: f64, out: &mut [f64]);

    /// Writes the shortest per-axis difference `to - from` into `out` (wrapping where the axis wraps).
    fn difference(&self, from: &[f64], to: &[f64], out: &mut [f64]) {
        for ((o, a), b) in out.iter_mut().zip(from).zip(to) {
            *o = b - a;
        }
    }

    /// Whether the state lies within the bounds (every coordinate finite).
    fn satisfies_bounds(&self, state: &[f64]) -> bool;

    /// Moves the state into the bounds (clamping, or wrapping on a wrapping axis).
    fn enforce_bounds(&self, state: &mut [f64]);

    /// A lower bound on the distance from any state whose coordinate `axis` is `x` to any state whose
    /// coordinate `axis` lies in `[lo, hi]`.
    ///
    /// The kd-tree uses it to prune. The default, `0`, is always correct and prunes nothing; a space
    /// whose distance is at least the distance along any one axis (any Euclidean-like metric)
    /// should return that axis distance.
    fn axis_gap(&self, axis: usize, x: f64, lo: f64, hi: f64) -> f64 {
        let _ = (axis, x, lo, hi);
        0.0
    }

    /// Whether gaps along different axes add in squares: `distance(x, y)² ≥ Σ_axis g_axis²` for
    /// any per-axis gaps `g_axis` that [`ConfigurationSpace::axis_gap`] gives between `x` and a box
    /// holding `y` (true of a Euclidean metric over per-axis distances). The kd-tree then bounds a
    /// cell by all its axes at once. Default `false`, always correct.
    fn axis_gaps_add_in_squares(&self) -> bool {
        false
    }

    /// Whether [`ConfigurationSpace::distance_squared`] is exactly `Σ_k (b_k - a_k)²`, summed in
    /// axis order (no wrapping, no weights): nearest-neighbour scans then compute it in bulk.
    /// Default `false`, always correct.
    fn is_plain_euclidean(&self) -> bool {
        false
    }
}

/// A box-bounded joint space with a Euclidean metric, where some axes may be continuous (wrapping).
///
/// A continuous axis wraps with period `upper - lower`: its distance and interpolation take the
/// shorter way round, and its states are kept in `[lower, upper)`.
#[derive(Debug, Clone, PartialEq)]
pub struct JointSpace {
    lower: Vec<f64>,
    upper: Vec<f64>,
    wraps: Vec<bool>,
    any_wrap: bool,
}

impl JointSpace {
    /// A space with the given per-axis bounds, no axis wrapping.
    ///
    /// Errors: [`Error::DimensionMismatch`] when the two vectors differ in length,
    /// [`Error::InvalidBounds`] when a bound is not finite or `lower >= upper`.
    pub fn new(lower: Vec<f64>, upper: Vec<f64>) -> Result<Self> {
        crate::error::check_dim("upper bounds", lower.len(), upper.len())?;
        for (axis, (&lo, &hi)) in lower.iter().zip(&upper).enumerate() {
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(Error::InvalidBounds {
                    axis,
                    lower: lo,
                    upper: hi,
                });
            }
        }
        let n = lower.len();
        Ok(Self {
            lower,
            upper,
            wraps: vec![false; n],
            any_wrap: false,
        })
    }

    /// The cube `[lower, upper]^dimension`.
    pub fn cube(dimension: usize, lower: f64, upper: f64) -> Result<Self> {
        Self::new(vec![lower; dimension], vec![upper; dimension])
    }

    /// Marks `axis` as continuous: it wraps with period `upper - lower`.
    pub fn with_continuous(mut self, axis: usize) -> Result<Self> {
        let len = self.wraps.len();
        let w = self.wraps.get_mut(axis).ok_or(Error::IndexOutOfRange {
            what: "axis",
            index: axis,
            len,
        })?;
        *w = true;
        self.any_wrap = true;
        Ok(self)
    }

    /// Whether `axis` wraps.
    pub fn is_continuous(&self, axis: usize) -> bool {
        self.wraps.get(axis).copied().unwrap_or(false)
    }

    #[inline]
    fn wrapped_diff(&self, k: usize, a: f64, b: f64) -> f64 {
        let d = b - a;
        if !self.wraps[k] {
            return d;
        }
        let period = self.upper[k] - self.lower[k];
        let half = 0.5 * period;
        (d + half).rem_euclid(period) - half
    }

    #[inline]
    fn wrap_into(&self, k: usize, x: f64) -> f64 {
        let lo = self.lower[k];
        let period = self.upper[k] - lo;
        let r = lo + (x - lo).rem_euclid(period);
        // rem_euclid can round up to the period itself
        if r >= self.upper[k] { lo } else { r }
    }
}

impl ConfigurationSpace for JointSpace {
    fn dimension(&self) -> usize {
        self.lower.len()
    }

    fn lower_bounds(&self) -> &[f64] {
        &self.lower
    }

    fn upper_bounds(&self) -> &[f64] {
        &self.upper
    }

    fn sample_uniform(&self, rng: &mut impl Rng, out: &mut [f64]) {
        for ((o, &lo), &hi) in out.iter_mut().zip(&self.lower).zip(&self.upper) {
            *o = lo + (hi - lo) * rng.random::<f64>();
        }
    }

    #[inline]
    fn distance(&self, a: &[f64], b: &[f64]) -> f64 {
        self.distance_squared(a, b).sqrt()
    }

    // always: the nearest-neighbour loops call it once per vertex
    #[inline(always)]
    fn distance_squared(&self, a: &[f64], b: &[f64]) -> f64 {
        let mut s = 0.0;
        if self.any_wrap {
            for k in 0..a.len() {
                let d = self.wrapped_diff(k, a[k], b[k]);
                s += d * d;
            }
        } else {
            for (x, y) in a.iter().zip(b) {
                let d = y - x;
                s += d * d;
            }
        }
        s
    }

    #[inline]
    fn interpolate(&self, from: &[f64], to: &[f64], t: f64, out: &mut [f64]) {
        if self.any_wrap {
            for k in 0..from.len() {
                let v = from[k] + t * self.wrapped_diff(k, from[k], to[k]);
                out[k] = if self.wraps[k] {
                    self.wrap_into(k, v)
                } else {
                    v
                };
            }
        } else {
            for ((o, a), b) in out.iter_mut().zip(from).zip(to) {
                *o = a + t * (b - a);
            }
        }
    }

    fn difference(&self, from: &[f64], to: &[f64], out: &mut [f64]) {
        for (k, o) in out.iter_mut().enumerate() {
            *o = self.wrapped_diff(k, from[k], to[k]);
        }
    }

    fn satisfies_bounds(&self, state: &[f64]) -> bool {
        state.len() == self.lower.len()
            && state.iter().enumerate().all(|(k, &x)| {
                x.is_finite() && (self.wraps[k] || (self.lower[k] <= x && x <= self.upper[k]))
            })
    }

    fn enforce_bounds(&self, state: &mut [f64]) {
        for (k, x) in state.iter_mut().enumerate() {
            *x = if self.wraps[k] {
                self.wrap_into(k, *x)
            } else {
                x.clamp(self.lower[k], self.upper[k])
            };
        }
    }

    #[inline]
    fn axis_gap(&self, axis: usize, x: f64, lo: f64, hi: f64) -> f64 {
        if x >= lo && x <= hi {
            return 0.0;
        }
        if self.wraps[axis] {
            self.wrapped_diff(axis, x, lo)
                .abs()
                .min(self.wrapped_diff(axis, x, hi).abs())
        } else if x < lo {
            lo - x
        } else {
            x - hi
        }
    }

    /// The metric is Euclidean over per-axis (wrapped) differences.
    fn axis_gaps_add_in_squares(&self) -> bool {
        true
    }

    /// Without wrapping axes, the metric is plain Euclidean.
    fn is_plain_euclidean(&self) -> bool {
        !self.any_wrap
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrapping_axis_takes_the_short_way() {
        let pi = std::f64::consts::PI;
        let s = JointSpace::new(vec![-pi, -1.0], vec![pi, 1.0])
            .unwrap()
            .with_continuous(0)
            .unwrap();
        let a = [3.0, 0.0];
        let b = [-3.0, 0.0];
        let d = s.distance(&a, &b);
        assert!((d - (2.0 * pi - 6.0)).abs() < 1e-12);
        let mut m = [0.0; 2];
        s.interpolate(&a, &b, 0.5, &mut m);
        // halfway the short way round is at +-pi
        assert!((m[0].abs() - pi).abs() < 1e-12, "{m:?}");
        assert!(m[0] >= -pi && m[0] < pi);
        let mut e = [7.0, 2.0];
        s.enforce_bounds(&mut e);
        assert!((e[0] - (7.0 - 2.0 * pi)).abs() < 1e-12);
        assert_eq!(e[1], 1.0);
        // axis gap wraps too: 3.0 is pi - 3 from the interval [-pi, -3] (at -pi, which is pi)
        let g = s.axis_gap(0, 3.0, -pi, -3.0);
        assert!((g - (pi - 3.0)).abs() < 1e-12);
        assert!((s.axis_gap(0, 0.0, 1.0, 2.0) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn bad_bounds_are_errors() {
        assert!(JointSpace::new(vec![0.0], vec![0.0]).is_err());
        assert!(JointSpace::new(vec![0.0], vec![f64::NAN]).is_err());
        assert!(JointSpace::new(vec![0.0, 1.0], vec![1.0]).is_err());
        assert!(
            JointSpace::cube(2, 0.0, 1.0)
                .unwrap()
                .with_continuous(5)
                .is_err()
        );
    }
}
