//! Paths as flat arrays of states, and their post-processing: seeded shortcutting and resampling.

use rand::Rng;

use crate::error::{Error, Result, check_dim, positive};
use crate::space::ConfigurationSpace;
use crate::validity::{Counting, MotionValidator, StateValidityChecker};

/// A sequence of states of one dimension, stored flat (`state i` is `as_flat()[i*d..(i+1)*d]`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Path {
    dimension: usize,
    states: Vec<f64>,
}

impl Path {
    /// An empty path of the given dimension.
    pub fn new(dimension: usize) -> Self {
        Self {
            dimension,
            states: Vec::new(),
        }
    }

    /// A path from flat storage.
    ///
    /// Errors: [`Error::DimensionMismatch`] when `states.len()` is not a multiple of `dimension`
    /// (or `dimension` is 0).
    pub fn from_flat(dimension: usize, states: Vec<f64>) -> Result<Self> {
        if dimension == 0 || !states.len().is_multiple_of(dimension) {
            return Err(Error::DimensionMismatch {
                what: "flat path",
                expected: dimension,
                got: states.len(),
            });
        }
        Ok(Self { dimension, states })
    }

    /// A path from a list of states.
    ///
    /// Errors: [`Error::DimensionMismatch`] when the states differ in length or the list is empty.
    pub fn from_states<T: AsRef<[f64]>>(states: &[T]) -> Result<Self> {
        let d = states.first().map_or(0, |s| s.as_ref().len());
        if d == 0 {
            return Err(Error::DimensionMismatch {
                what: "path states",
                expected: 1,
                got: 0,
            });
        }
        let mut p = Self::new(d);
        for s in states {
            p.push(s.as_ref())?;
        }
        Ok(p)
    }

    /// Appends a state.
    ///
    /// Errors: [`Error::DimensionMismatch`] when its length is not the path's dimension.
    pub fn push(&mut self, state: &[f64]) -> Result<()> {
        check_dim("path state", self.dimension, state.len())?;
        self.states.extend_from_slice(state);
        Ok(())
    }

    /// Number of coordinates of each state.
    pub fn dimension(&self) -> usize {
        self.dimension
    }

    /// Number of states.
    pub fn len(&self) -> usize {
        self.states.len().checked_div(self.dimension).unwrap_or(0)
    }

    /// Whether the path has no state.
    pub fn is_empty(&self) -> bool {
        self.states.is_empty()
    }

    /// State `i`, or `None` past the end.
    pub fn get(&self, i: usize) -> Option<&[f64]> {
        self.states
            .get(i * self.dimension..(i + 1) * self.dimension)
    }

    /// The first state.
    pub fn first(&self) -> Option<&[f64]> {
        self.get(0)
    }

    /// The last state.
    pub fn last(&self) -> Option<&[f64]> {
        self.len().checked_sub(1).and_then(|i| self.get(i))
    }

    /// Iterates over the states.
    pub fn iter(&self) -> std::slice::ChunksExact<'_, f64> {
        self.states.chunks_exact(self.dimension.max(1))
    }

    /// The flat storage.
    pub fn as_flat(&self) -> &[f64] {
        &self.states
    }

    /// The states as one `Vec` each (for printing or serialising).
    pub fn to_vecs(&self) -> Vec<Vec<f64>> {
        self.iter().map(<[f64]>::to_vec).collect()
    }

    /// Sum of the distances between consecutive states.
    pub fn length<S: ConfigurationSpace + ?Sized>(&self, space: &S) -> f64 {
        let mut it = self.iter();
        let Some(mut prev) = it.next() else {
            return 0.0;
        };
        let mut l = 0.0;
        for s in it {
            l += space.distance(prev, s);
            prev = s;
        }
        l
    }

    /// Reverses the order of the states.
    pub fn reverse(&mut self) {
        let d = self.dimension;
        let n = self.len();
        for i in 0..n / 2 {
            for k in 0..d {
                self.states.swap(i * d + k, (n - 1 - i) * d + k);
            }
        }
    }

    /// Removes consecutive states closer than `eps`, keeping the first and last states exactly.
    pub fn dedup<S: ConfigurationSpace + ?Sized>(&mut self, space: &S, eps: f64) {
        let d = self.dimension;
        let n = self.len();
        if n < 3 {
            return;
        }
        let close = |st: &[f64], a: usize, b: usize| {
            space.distance(&st[a * d..(a + 1) * d], &st[b * d..(b + 1) * d]) < eps
        };
        let mut w = 1;
        for r in 1..n - 1 {
            if !close(&self.states, w - 1, r) {
                self.states.copy_within(r * d..(r + 1) * d, w * d);
                w += 1;
            }
        }
        if w > 1 && close(&self.states, w - 1, n - 1) {
            w -= 1;
        }
        self.states.copy_within((n - 1) * d..n * d, w * d);
        self.states.truncate((w + 1) * d);
    }

    fn check_space<S: ConfigurationSpace + ?Sized>(&self, space: &S) -> Result<()> {
        check_dim("path", space.dimension(), self.dimension)
    }
}

/// Settings of [`shortcut`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ShortcutConfig {
    /// Number of shortcut attempts. Default 100.
    pub attempts: usize,
}

impl Default for ShortcutConfig {
    fn default() -> Self {
        Self { attempts: 100 }
    }
}

/// What [`shortcut`] did.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ShortcutStats {
    /// Attempts made.
    pub attempts: usize,
    /// Attempts that shortened the path.
    pub successes: usize,
    /// Calls to the validity checker.
    pub validity_checks: u64,
    /// Calls to the motion validator.
    pub motion_checks: u64,
    /// Path length before, in the space's units.
    pub length_before: f64,
    /// Path length after, in the space's units.
    pub length_after: f64,
}

/// Seeded random shortcutting (OMPL's `shortcutPath`): picks two points uniformly by arc length,
/// and when the straight motion between them is valid and shorter, replaces the path between them.
///
/// Every new segment is checked by the motion validator, so a valid path stays valid. The start
/// and goal states are kept exactly.
///
/// Errors: [`Error::DimensionMismatch`] when the path does not match the space.
pub fn shortcut<S, V, M>(
    path: &mut Path,
    space: &S,
    checker: &mut V,
    motion: &mut M,
    config: &ShortcutConfig,
    rng: &mut impl Rng,
) -> Result<ShortcutStats>
where
    S: ConfigurationSpace + ?Sized,
    V: StateValidityChecker + ?Sized,
    M: MotionValidator<S>,
{
    path.check_space(space)?;
    let d = path.dimension;
    let mut stats = ShortcutStats {
        length_before: path.length(space),
        ..ShortcutStats::default()
    };
    let mut counting = Counting {
        inner: checker,
        count: 0,
    };
    let mut cum = Vec::with_capacity(path.len());
    let mut p1 = vec![0.0; d];
    let mut p2 = vec![0.0; d];
    let mut next = Vec::with_capacity(path.states.len());
    let mut dirty = true;
    for _ in 0..config.attempts {
        let n = path.len();
        if n < 3 {
            break;
        }
        if dirty {
            cum.clear();
            cum.push(0.0);
            let mut l = 0.0;
            for w in 1..n {
                l += space.distance(
                    &path.states[(w - 1) * d..w * d],
                    &path.states[w * d..(w + 1) * d],
                );
                cum.push(l);
            }
            dirty = false;
        }
        stats.attempts += 1;
        let total = cum[n - 1];
        if total.is_nan() || total <= 0.0 {
            break;
        }
        let mut s1 = rng.random::<f64>() * total;
        let mut s2 = rng.random::<f64>() * total;
        if s1 > s2 {
            std::mem::swap(&mut s1, &mut s2);
        }
        // segment index i: cum[i] <= s < cum[i+1]
        let seg = |s: f64| cum.partition_point(|&c| c <= s).clamp(1, n - 1) - 1;
        let (i, j) = (seg(s1), seg(s2));
        if i == j {
            continue;
        }
        let at = |k: usize, s: f64, out: &mut [f64]| {
            let len = cum[k + 1] - cum[k];
            let t = if len > 0.0 {
                ((s - cum[k]) / len).clamp(0.0, 1.0)
            } else {
                0.0
            };
            space.interpolate(
                &path.states[k * d..(k + 1) * d],
                &path.states[(k + 1) * d..(k + 2) * d],
                t,
                out,
            );
        };
        at(i, s1, &mut p1);
        at(j, s2, &mut p2);
        let direct = space.distance(&p1, &p2);
        if direct >= (s2 - s1) * (1.0 - 1e-9) {
            continue;
        }
        stats.motion_checks += 1;
        if !motion.check_motion(space, &mut counting, &p1, &p2) {
            continue;
        }
        next.clear();
        next.extend_from_slice(&path.states[..(i + 1) * d]);
        next.extend_from_slice(&p1);
        next.extend_from_slice(&p2);
        next.extend_from_slice(&path.states[(j + 1) * d..]);
        std::mem::swap(&mut path.states, &mut next);
        path.dedup(space, 1e-12);
        stats.successes += 1;
        dirty = true;
    }
    stats.validity_checks = counting.count;
    stats.length_after = path.length(space);
    Ok(stats)
}

/// Subdivides every segment into equal parts at most `max_step` long (in the space's units).
///
/// Every original state is kept (corners are not cut), so the result traces the same curve.
///
/// Errors: [`Error::InvalidConfig`] when `max_step` is not finite and positive;
/// [`Error::DimensionMismatch`] when the path does not match the space.
pub fn resample<S: ConfigurationSpace + ?Sized>(
    path: &Path,
    space: &S,
    max_step: f64,
) -> Result<Path> {
    positive("max_step", max_step)?;
    path.check_space(space)?;
    let d = path.dimension;
    let mut out = Path::new(d);
    let mut tmp = vec![0.0; d];
    let mut it = path.iter();
    let Some(mut prev) = it.next() else {
        return Ok(out);
    };
    out.states.extend_from_slice(prev);
    for s in it {
        let n = crate::validity::segments(space.distance(prev, s), max_step);
        for j in 1..n {
            space.interpolate(prev, s, j as f64 / n as f64, &mut tmp);
            out.states.extend_from_slice(&tmp);
        }
        out.states.extend_from_slice(s);
        prev = s;
    }
    Ok(out)
}
