//! Time parameterisation: a path becomes a reference trajectory `q(t)` under per-axis velocity
//! (and optionally acceleration) limits.

use crate::error::{Error, Result, check_dim};
use crate::path::Path;
use crate::space::ConfigurationSpace;

/// Per-axis limits for [`Trajectory::from_path`], in the space's units per second (per second
/// squared for accelerations).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimingLimits {
    /// Largest speed of each axis (rad/s for a joint space). Every entry finite and > 0.
    pub max_velocity: Vec<f64>,
    /// Largest acceleration of each axis (rad/s² for a joint space), or `None` for velocity limits
    /// only (then the speed jumps at the path's corners).
    #[serde(default)]
    pub max_acceleration: Option<Vec<f64>>,
}

impl TimingLimits {
    /// The same velocity limit on every one of `dimension` axes, no acceleration limit.
    pub fn uniform_velocity(dimension: usize, max_velocity: f64) -> Self {
        Self {
            max_velocity: vec![max_velocity; dimension],
            max_acceleration: None,
        }
    }
}

/// How the path parameter of one segment evolves: a trapezoidal (or triangular, or constant-speed
/// when `accel_s` is 0) profile from rest to rest.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
struct Segment {
    /// Duration of the segment, in seconds.
    duration_s: f64,
    /// Duration of the acceleration (and of the deceleration) phase, in seconds.
    accel_s: f64,
}

impl Segment {
    /// Fraction of the segment done after `t` seconds into it.
    fn fraction(&self, t: f64) -> f64 {
        let (tt, ta) = (self.duration_s, self.accel_s);
        if tt <= 0.0 {
            return 1.0;
        }
        let t = t.clamp(0.0, tt);
        if ta <= 0.0 {
            return t / tt;
        }
        // peak rate v with v * (tt - ta) = 1, acceleration v / ta
        let v = 1.0 / (tt - ta);
        let a = v / ta;
        if t < ta {
            0.5 * a * t * t
        } else if t <= tt - ta {
            0.5 * v * ta + v * (t - ta)
        } else {
            let r = tt - t;
            1.0 - 0.5 * a * r * r
        }
    }
}

/// A path with a time for every state: `q(t)` for `t` in `[0, duration_s]`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Trajectory {
    path: Path,
    times_s: Vec<f64>,
    segments: Vec<Segment>,
}

impl Trajectory {
    /// Times a path under per-axis limits. With velocity limits only, each segment is traversed at
    /// the largest constant speed that keeps every axis within its limit. With acceleration limits,
    /// each segment is a rest-to-rest trapezoidal profile (the motion stops at every corner, so the
    /// geometric path is followed exactly). Consecutive duplicate states take no time.
    ///
    /// Errors: [`Error::DimensionMismatch`] when the limits or path do not match the space;
    /// [`Error::InvalidConfig`] when a limit is not finite and positive.
    pub fn from_path<S: ConfigurationSpace + ?Sized>(
        path: &Path,
        space: &S,
        limits: &TimingLimits,
    ) -> Result<Self> {
        let d = space.dimension();
        check_dim("path", d, path.dimension())?;
        check_dim("max_velocity", d, limits.max_velocity.len())?;
        for &v in &limits.max_velocity {
            crate::error::positive("max_velocity", v)?;
        }
        if let Some(acc) = &limits.max_acceleration {
            check_dim("max_acceleration", d, acc.len())?;
            for &a in acc {
                crate::error::positive("max_acceleration", a)?;
            }
        }
        let mut diff = vec![0.0; d];
        let mut times_s = Vec::with_capacity(path.len());
        let mut segments = Vec::with_capacity(path.len().saturating_sub(1));
        let mut t = 0.0;
        if !path.is_empty() {
            times_s.push(0.0);
        }
        for w in 1..path.len() {
            let (Some(a), Some(b)) = (path.get(w - 1), path.get(w)) else {
                break;
            };
            space.difference(a, b, &mut diff);
            // parameter-rate limits: s' <= v_k / |dq_k|, s'' <= a_k / |dq_k|
            let mut v_s = f64::INFINITY;
            let mut a_s = f64::INFINITY;
            for k in 0..d {
                let dq = diff[k].abs();
                if dq > 0.0 {
                    v_s = v_s.min(limits.max_velocity[k] / dq);
                    if let Some(acc) = &limits.max_acceleration {
                        a_s = a_s.min(acc[k] / dq);
                    }
                }
            }
            let seg = if !v_s.is_finite() {
                Segment {
                    duration_s: 0.0,
                    accel_s: 0.0,
                }
            } else if !a_s.is_finite() {
                Segment {
                    duration_s: 1.0 / v_s,
                    accel_s: 0.0,
                }
            } else if v_s * v_s / a_s <= 1.0 {
                let ta = v_s / a_s;
                Segment {
                    duration_s: 1.0 / v_s + ta,
                    accel_s: ta,
                }
            } else {
                let ta = (1.0 / a_s).sqrt();
                Segment {
                    duration_s: 2.0 * ta,
                    accel_s: ta,
                }
            };
            t += seg.duration_s;
            times_s.push(t);
            segments.push(seg);
        }
        Ok(Self {
            path: path.clone(),
            times_s,
            segments,
        })
    }

    /// A trajectory that moves at constant speed between states with the given, non-decreasing
    /// times (the space-time planner's output).
    ///
    /// Errors: [`Error::DimensionMismatch`] when there is not one time per state;
    /// [`Error::InvalidConfig`] when the times are not finite and non-decreasing.
    pub fn from_timed_path(path: Path, times_s: Vec<f64>) -> Result<Self> {
        check_dim("times_s", path.len(), times_s.len())?;
        let mut segments = Vec::with_capacity(times_s.len().saturating_sub(1));
        for w in times_s.windows(2) {
            let dt = w[1] - w[0];
            if !(dt.is_finite() && dt >= 0.0) {
                return Err(Error::InvalidConfig {
                    field: "times_s",
                    value: w[1],
                    reason: "must be finite and non-decreasing",
                });
            }
            segments.push(Segment {
                duration_s: dt,
                accel_s: 0.0,
            });
        }
        Ok(Self {
            path,
            times_s,
            segments,
        })
    }

    /// The timed states.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The time of every state, in seconds from the first.
    pub fn times_s(&self) -> &[f64] {
        &self.times_s
    }

    /// Time of the first state, in seconds.
    pub fn start_s(&self) -> f64 {
        self.times_s.first().copied().unwrap_or(0.0)
    }

    /// Time of the last state, in seconds.
    pub fn end_s(&self) -> f64 {
        self.times_s.last().copied().unwrap_or(0.0)
    }

    /// Duration, in seconds.
    pub fn duration_s(&self) -> f64 {
        self.end_s() - self.start_s()
    }

    /// Writes `q(t_s)` into `out`. Before the start it is the first state, after the end the last.
    ///
    /// Errors: [`Error::DimensionMismatch`] when `out` does not match; [`Error::IndexOutOfRange`]
    /// on an empty trajectory.
    pub fn sample<S: ConfigurationSpace + ?Sized>(
        &self,
        space: &S,
        t_s: f64,
        out: &mut [f64],
    ) -> Result<()> {
        check_dim("trajectory sample", self.path.dimension(), out.len())?;
        let n = self.path.len();
        let first = self.path.first().ok_or(Error::IndexOutOfRange {
            what: "trajectory state",
            index: 0,
            len: 0,
        })?;
        if n == 1 || t_s <= self.times_s[0] || t_s.is_nan() {
            out.copy_from_slice(first);
            return Ok(());
        }
        // segment k with times[k] <= t < times[k+1]
        let k = self.times_s.partition_point(|&x| x <= t_s).clamp(1, n - 1) - 1;
        let (Some(a), Some(b)) = (self.path.get(k), self.path.get(k + 1)) else {
            return Ok(());
        };
        let f = self.segments[k].fraction(t_s - self.times_s[k]);
        if f >= 1.0 {
            out.copy_from_slice(b);
        } else {
            space.interpolate(a, b, f, out);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::space::JointSpace;

    #[test]
    fn velocity_and_acceleration_limits_hold() {
        let space = JointSpace::cube(2, -10.0, 10.0).unwrap();
        let path =
            Path::from_states(&[[0.0, 0.0], [1.0, 0.5], [1.0, 0.5], [1.0, -2.0], [0.9, -2.0]])
                .unwrap();
        for acc in [None, Some(vec![2.0, 1.0])] {
            let limits = TimingLimits {
                max_velocity: vec![1.0, 0.5],
                max_acceleration: acc.clone(),
            };
            let traj = Trajectory::from_path(&path, &space, &limits).unwrap();
            let dt = 1e-3;
            let steps = (traj.duration_s() / dt).ceil() as usize;
            let mut prev = [0.0; 2];
            let mut prev_v = [0.0; 2];
            let mut cur = [0.0; 2];
            traj.sample(&space, 0.0, &mut prev).unwrap();
            for i in 1..=steps {
                traj.sample(&space, i as f64 * dt, &mut cur).unwrap();
                for k in 0..2 {
                    let v = (cur[k] - prev[k]) / dt;
                    assert!(
                        v.abs() <= limits.max_velocity[k] * (1.0 + 1e-6) + 1e-9,
                        "v {v} axis {k}"
                    );
                    if let Some(a) = &acc {
                        // finite-difference acceleration, loose because of the sampling
                        let av = (v - prev_v[k]) / dt;
                        assert!(av.abs() <= a[k] * 1.01 + 1e-6, "a {av} axis {k} at {i}");
                    }
                    prev_v[k] = v;
                }
                prev = cur;
            }
            assert_eq!(cur, [0.9, -2.0]);
            // the times hit every state
            let mut s = [0.0; 2];
            for (i, &t) in traj.times_s().iter().enumerate() {
                traj.sample(&space, t, &mut s).unwrap();
                let q = path.get(i).unwrap();
                assert!((s[0] - q[0]).abs() < 1e-9 && (s[1] - q[1]).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn bad_limits_are_errors() {
        let space = JointSpace::cube(2, -1.0, 1.0).unwrap();
        let path = Path::from_states(&[[0.0, 0.0], [1.0, 0.5]]).unwrap();
        assert!(
            Trajectory::from_path(&path, &space, &TimingLimits::uniform_velocity(2, 0.0)).is_err()
        );
        assert!(
            Trajectory::from_path(&path, &space, &TimingLimits::uniform_velocity(3, 1.0)).is_err()
        );
        assert!(Trajectory::from_timed_path(path.clone(), vec![0.0, -1.0]).is_err());
        assert!(Trajectory::from_timed_path(path, vec![0.0]).is_err());
    }
}
