//! State validity checkers and motion validators.
//!
//! As in OMPL, the two are kept apart: a [`StateValidityChecker`] says whether one state is valid
//! (and, optionally, how far it is from being invalid); a [`MotionValidator`] says whether the whole
//! segment between two states is, using the checker. Every edge a planner adds to a tree goes
//! through the motion validator, never only its end vertex.

use crate::error::{Result, positive};
use crate::space::ConfigurationSpace;

/// Says whether a state is valid (for a robot: within limits and collision-free).
///
/// Implemented for every `FnMut(&[f64]) -> bool` closure.
pub trait StateValidityChecker {
    /// Whether `state` is valid.
    fn is_valid(&mut self, state: &[f64]) -> bool;

    /// A lower bound on how far `state` is from the nearest invalid state, in the checker's own
    /// units (for a robot: metres of clearance); `<= 0` when invalid. `None` when the checker cannot
    /// tell (the default). [`ClearanceMotionValidator`] needs it.
    fn clearance(&mut self, state: &[f64]) -> Option<f64> {
        let _ = state;
        None
    }
}

impl<F: FnMut(&[f64]) -> bool> StateValidityChecker for F {
    fn is_valid(&mut self, state: &[f64]) -> bool {
        self(state)
    }
}

/// The result of [`MotionValidator::check_motion_last_valid`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LastValid {
    /// Whether the whole motion is valid.
    pub valid: bool,
    /// Fraction in `[0, 1]` of the motion up to the last state known valid (1 when `valid`).
    pub fraction: f64,
}

/// Says whether the motion from one state to another is valid.
///
/// `from` is assumed valid (it is a tree vertex); an implementation must check `to` and the states
/// in between.
pub trait MotionValidator<S: ConfigurationSpace + ?Sized> {
    /// Whether every state on the segment `from -> to` is valid.
    fn check_motion<V: StateValidityChecker + ?Sized>(
        &mut self,
        space: &S,
        checker: &mut V,
        from: &[f64],
        to: &[f64],
    ) -> bool;

    /// Like [`check_motion`](Self::check_motion), and writes into `last_valid` the last state
    /// known valid walking from `from` (which is `to` when the motion is valid).
    ///
    /// The default walks nothing: on failure it reports `from` with fraction 0.
    fn check_motion_last_valid<V: StateValidityChecker + ?Sized>(
        &mut self,
        space: &S,
        checker: &mut V,
        from: &[f64],
        to: &[f64],
        last_valid: &mut [f64],
    ) -> LastValid {
        if self.check_motion(space, checker, from, to) {
            last_valid.copy_from_slice(to);
            LastValid {
                valid: true,
                fraction: 1.0,
            }
        } else {
            last_valid.copy_from_slice(from);
            LastValid {
                valid: false,
                fraction: 0.0,
            }
        }
    }
}

/// Checks states at an explicit resolution along the segment: first the end state, then the
/// intermediate states in bisection order (so a collision in the middle is found early).
///
/// Sound only up to the resolution: an obstacle thinner than what the robot sweeps in one
/// `resolution` step can slip through. Use [`ClearanceMotionValidator`] where that matters.
#[derive(Debug, Clone)]
pub struct DiscreteMotionValidator {
    resolution: f64,
    scratch: Vec<f64>,
}

impl DiscreteMotionValidator {
    /// States at most `resolution` apart (in the space's distance units) are checked.
    ///
    /// Errors: [`crate::Error::InvalidConfig`] when `resolution` is not finite and positive.
    pub fn new(resolution: f64) -> Result<Self> {
        positive("resolution", resolution)?;
        Ok(Self {
            resolution,
            scratch: Vec::new(),
        })
    }

    /// The resolution in the space's distance units.
    pub fn resolution(&self) -> f64 {
        self.resolution
    }
}

/// Number of segments of length at most `resolution` that cover `distance`.
#[inline]
pub(crate) fn segments(distance: f64, resolution: f64) -> usize {
    let n = (distance / resolution).ceil();
    if n.is_finite() && n >= 1.0 {
        n as usize
    } else {
        1
    }
}

/// Visits `1..n` in bisection order (the bit-reversal permutation of `0..n.next_power_of_two()`),
/// stopping at the first `false`. Returns whether every visit returned `true`.
#[inline]
pub(crate) fn bisection_all(n: usize, mut f: impl FnMut(usize) -> bool) -> bool {
    if n <= 1 {
        return true;
    }
    let m = n.next_power_of_two();
    let bits = m.trailing_zeros();
    for i in 1..m {
        let j = i.reverse_bits() >> (usize::BITS - bits);
        if j > 0 && j < n && !f(j) {
            return false;
        }
    }
    true
}

impl<S: ConfigurationSpace + ?Sized> MotionValidator<S> for DiscreteMotionValidator {
    fn check_motion<V: StateValidityChecker + ?Sized>(
        &mut self,
        space: &S,
        checker: &mut V,
        from: &[f64],
        to: &[f64],
    ) -> bool {
        if !checker.is_valid(to) {
            return false;
        }
        let n = segments(space.distance(from, to), self.resolution);
        let scratch = &mut self.scratch;
        scratch.resize(from.len(), 0.0);
        let inv = 1.0 / n as f64;
        bisection_all(n, |j| {
            space.interpolate(from, to, j as f64 * inv, scratch);
            checker.is_valid(scratch)
        })
    }

    fn check_motion_last_valid<V: StateValidityChecker + ?Sized>(
        &mut self,
        space: &S,
        checker: &mut V,
        from: &[f64],
        to: &[f64],
        last_valid: &mut [f64],
    ) -> LastValid {
        let n = segments(space.distance(from, to), self.resolution);
        let scratch = &mut self.scratch;
        scratch.resize(from.len(), 0.0);
        last_valid.copy_from_slice(from);
        for j in 1..=n {
            let t = j as f64 / n as f64;
            space.interpolate(from, to, t, scratch);
            if !checker.is_valid(scratch) {
                return LastValid {
                    valid: false,
                    fraction: (j - 1) as f64 / n as f64,
                };
            }
            last_valid.copy_from_slice(scratch);
        }
        last_valid.copy_from_slice(to);
        LastValid {
            valid: true,
            fraction: 1.0,
        }
    }
}

/// A certified motion validator: it uses the checker's [`clearance`](StateValidityChecker::clearance)
/// and a bound on how fast the clearance can change, so no obstacle, however thin, slips between
/// two checked states.
///
/// `rates[k]` bounds how much the clearance can change per unit of coordinate `k` (for a serial arm
/// and a clearance in metres: the largest distance from joint `k`'s axis to any point of the links it
/// moves, in metres per radian). Along a segment with per-axis difference `dq`, the clearance then
/// changes at most `L = sum_k rates[k] |dq_k|` per unit of the segment's parameter, so a state with
/// clearance `c` certifies the part of the segment within `c / L` of it. The validator walks in from
/// both ends by these certified steps. A clearance at or below `min_clearance` counts as invalid, so
/// the walk always ends (the answer is conservative by that much).
///
/// A motion that needs more than [`max_states`](Self::with_max_states) states to certify (one that
/// grazes an obstacle) counts as invalid: the planner looks elsewhere instead of paying for it.
///
/// A checker whose `clearance` returns `None`, or rates of another length than the space's
/// dimension, make every motion invalid.
#[derive(Debug, Clone)]
pub struct ClearanceMotionValidator {
    rates: Vec<f64>,
    min_clearance: f64,
    max_states: usize,
    scratch: Vec<f64>,
    diff: Vec<f64>,
}

impl ClearanceMotionValidator {
    /// A validator with per-axis clearance rates and the smallest clearance accepted.
    ///
    /// Errors: [`crate::Error::InvalidConfig`] when a rate is negative or not finite, or
    /// `min_clearance` is not finite and positive.
    pub fn new(rates: Vec<f64>, min_clearance: f64) -> Result<Self> {
        for &r in &rates {
            if !(r.is_finite() && r >= 0.0) {
                return Err(crate::Error::InvalidConfig {
                    field: "rates",
                    value: r,
                    reason: "must be finite and >= 0",
                });
            }
        }
        positive("min_clearance", min_clearance)?;
        let n = rates.len();
        Ok(Self {
            rates,
            min_clearance,
            max_states: usize::MAX,
            scratch: vec![0.0; n],
            diff: vec![0.0; n],
        })
    }

    /// The per-axis clearance rates.
    pub fn rates(&self) -> &[f64] {
        &self.rates
    }

    /// Gives up (invalid) on a motion after `max_states` clearance queries (default: no limit).
    pub fn with_max_states(mut self, max_states: usize) -> Self {
        self.max_states = max_states.max(2);
        self
    }
}

impl<S: ConfigurationSpace + ?Sized> MotionValidator<S> for ClearanceMotionValidator {
    fn check_motion<V: StateValidityChecker + ?Sized>(
        &mut self,
        space: &S,
        checker: &mut V,
        from: &[f64],
        to: &[f64],
    ) -> bool {
        if self.rates.len() != from.len() {
            // rates for another space: nothing can be certified
            return false;
        }
        let min_c = self.min_clearance;
        let clear = |checker: &mut V, s: &[f64]| match checker.clearance(s) {
            Some(c) if c > min_c => Some(c),
            _ => None,
        };
        let Some(c_to) = clear(checker, to) else {
            return false;
        };
        self.diff.resize(from.len(), 0.0);
        self.scratch.resize(from.len(), 0.0);
        space.difference(from, to, &mut self.diff);
        let rate: f64 = self
            .rates
            .iter()
            .zip(&self.diff)
            .map(|(r, d)| r * d.abs())
            .sum();
        if rate.is_nan() || rate <= 0.0 {
            return rate == 0.0;
        }
        let Some(c_from) = clear(checker, from) else {
            return false;
        };
        let inv = 1.0 / rate;
        let mut ta = c_from * inv;
        let mut tb = 1.0 - c_to * inv;
        let mut budget = self.max_states.saturating_sub(2);
        while ta < tb {
            if budget < 2 {
                return false;
            }
            budget -= 2;
            space.interpolate(from, to, ta, &mut self.scratch);
            let Some(c) = clear(checker, &self.scratch) else {
                return false;
            };
            ta += c * inv;
            if ta >= tb {
                break;
            }
            space.interpolate(from, to, tb, &mut self.scratch);
            let Some(c) = clear(checker, &self.scratch) else {
                return false;
            };
            tb -= c * inv;
        }
        true
    }
}

/// Wraps a checker and counts its calls (the planners' statistics).
pub(crate) struct Counting<'a, V: ?Sized> {
    pub(crate) inner: &'a mut V,
    pub(crate) count: u64,
}

impl<V: StateValidityChecker + ?Sized> StateValidityChecker for Counting<'_, V> {
    #[inline]
    fn is_valid(&mut self, state: &[f64]) -> bool {
        self.count += 1;
        self.inner.is_valid(state)
    }

    #[inline]
    fn clearance(&mut self, state: &[f64]) -> Option<f64> {
        self.count += 1;
        self.inner.clearance(state)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::space::JointSpace;

    #[test]
    fn bisection_visits_each_index_once() {
        for n in 1..40 {
            let mut seen = vec![0; n];
            bisection_all(n, |j| {
                seen[j] += 1;
                true
            });
            assert_eq!(seen[0], 0);
            assert!(seen[1..].iter().all(|&c| c == 1), "n={n} {seen:?}");
        }
        // the first visit is the middle
        let mut first = None;
        bisection_all(8, |j| {
            first.get_or_insert(j);
            true
        });
        assert_eq!(first, Some(4));
    }

    #[test]
    fn thin_wall_between_valid_states() {
        let space = JointSpace::cube(2, -1.0, 1.0).unwrap();
        // a wall 1e-3 thick at x = 0.0003
        let mut wall = |s: &[f64]| !(s[0] > 0.0 && s[0] < 1e-3);
        let a = [-0.5, 0.0];
        let b = [0.5, 0.0];
        assert!(wall(&a) && wall(&b));
        let mut fine = DiscreteMotionValidator::new(5e-4).unwrap();
        assert!(!fine.check_motion(&space, &mut wall, &a, &b));
        let mut last = [0.0; 2];
        let lv = fine.check_motion_last_valid(&space, &mut wall, &a, &b, &mut last);
        assert!(!lv.valid);
        assert!(last[0] <= 0.0 && last[0] > -1e-3, "{last:?}");
        // the certified validator needs no resolution: clearance is the distance to the wall
        struct Wall;
        impl StateValidityChecker for Wall {
            fn is_valid(&mut self, s: &[f64]) -> bool {
                !(s[0] > 0.0 && s[0] < 1e-3)
            }
            fn clearance(&mut self, s: &[f64]) -> Option<f64> {
                let x = s[0];
                Some(if x <= 0.0 {
                    -x
                } else if x >= 1e-3 {
                    x - 1e-3
                } else {
                    -1.0
                })
            }
        }
        let mut cert = ClearanceMotionValidator::new(vec![1.0, 1.0], 1e-9).unwrap();
        assert!(!cert.check_motion(&space, &mut Wall, &a, &b));
        // a free motion that grazes an obstacle (clearance 1e-6 at x = 0, growing ten times
        // slower than the rate allows) takes a few hundred certified steps: accepted without a
        // budget, refused with a budget of eight states
        struct Graze;
        impl StateValidityChecker for Graze {
            fn is_valid(&mut self, _: &[f64]) -> bool {
                true
            }
            fn clearance(&mut self, s: &[f64]) -> Option<f64> {
                Some(0.1 * s[0].abs() + 1e-6)
            }
        }
        assert!(cert.check_motion(&space, &mut Graze, &a, &b));
        let mut budget = cert.clone().with_max_states(8);
        assert!(!budget.check_motion(&space, &mut Graze, &a, &b));
        assert!(budget.check_motion(&space, &mut Graze, &a, &[-0.5, 0.05]));
        let c = [-0.5, 0.9];
        assert!(cert.check_motion(&space, &mut Wall, &a, &c));
        assert!(!cert.check_motion(&space, &mut |_: &[f64]| true, &a, &c));
        let mut short = ClearanceMotionValidator::new(vec![1.0], 1e-9).unwrap();
        assert!(!short.check_motion(&space, &mut Wall, &a, &c));
    }
}
