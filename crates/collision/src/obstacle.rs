//! Sphere obstacles, static and moving.

use nalgebra::Point3;
use serde::{Deserialize, Serialize};

use crate::{CollisionError, MAX_LENGTH_M, Result};

/// Whether `v` is a length this crate accepts: finite and within [`MAX_LENGTH_M`] in magnitude.
pub(crate) fn bounded(v: f64) -> bool {
    v.abs() <= MAX_LENGTH_M
}

/// A ball in the world frame: the obstacle at one instant.
///
/// Valid spheres (see [`Sphere::validate`]) have a finite centre with every coordinate within
/// [`MAX_LENGTH_M`] (1 km) and a radius in `[0, MAX_LENGTH_M]`: far enough for any workspace,
/// and near enough that no distance computation overflows. The checked queries validate every
/// sphere they are given; the `_unchecked` ones assume it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sphere {
    /// Centre, world frame, m (each coordinate within [`MAX_LENGTH_M`]).
    pub center_m: Point3<f64>,
    /// Radius, m (finite, in `[0, MAX_LENGTH_M]`).
    pub radius_m: f64,
}

impl Sphere {
    /// A sphere of `radius_m` at `center_m`, unchecked (see [`Sphere::try_new`]).
    pub fn new(center_m: Point3<f64>, radius_m: f64) -> Self {
        Self { center_m, radius_m }
    }

    /// A sphere of `radius_m` at `center_m`, or [`CollisionError::InvalidSphere`] when it is not
    /// valid ([`Sphere::validate`]): the constructor for spheres read from user input.
    pub fn try_new(center_m: Point3<f64>, radius_m: f64) -> Result<Self> {
        let s = Self::new(center_m, radius_m);
        s.validate()?;
        Ok(s)
    }

    /// Checks that the centre is finite with coordinates within [`MAX_LENGTH_M`], and the radius
    /// finite, non-negative and at most [`MAX_LENGTH_M`].
    pub fn validate(&self) -> Result<()> {
        self.check(0)
    }

    pub(crate) fn check(&self, index: usize) -> Result<()> {
        let c = &self.center_m;
        // `bounded` is false for NaN and the infinities.
        if bounded(c.x)
            && bounded(c.y)
            && bounded(c.z)
            && bounded(self.radius_m)
            && self.radius_m >= 0.0
        {
            Ok(())
        } else {
            Err(CollisionError::InvalidSphere {
                index,
                center_m: [c.x, c.y, c.z],
                radius_m: self.radius_m,
            })
        }
    }
}

/// How an obstacle's centre moves over time.
pub trait ObstacleMotion: Send + Sync {
    /// The centre at time `t_s` (world frame, m).
    fn position_at(&self, t_s: f64) -> Point3<f64>;

    /// An upper bound on the centre's speed, m/s.
    fn max_speed_mps(&self) -> f64;

    /// A ball `(centre, radius)` containing every position of the centre over `[t0_s, t1_s]`.
    ///
    /// The default uses the speed bound: the centre at the middle of the interval, radius
    /// `max_speed * |t1 - t0| / 2`.
    fn swept_sphere(&self, t0_s: f64, t1_s: f64) -> (Point3<f64>, f64) {
        let mid = self.position_at(0.5 * (t0_s + t1_s));
        (mid, 0.5 * self.max_speed_mps() * (t1_s - t0_s).abs())
    }
}

/// Back and forth along the segment `start_m`–`end_m` at constant speed (the paper's obstacles).
///
/// The centre is at `start_m` at `t = -phase * period`, reaches `end_m` half a period later and
/// returns: `u(t) = tri(phase * 2 + 2 t speed / L)` with `tri` the triangle wave of period 2
/// rising from 0 to 1, `p = start + u (end - start)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BackAndForth {
    /// One end of the segment, m.
    pub start_m: Point3<f64>,
    /// The other end, m.
    pub end_m: Point3<f64>,
    /// Speed along the segment, m/s (>= 0).
    pub speed_mps: f64,
    /// Phase as a fraction of the period in [0, 1): 0 starts at `start_m` moving to `end_m`,
    /// 0.5 starts at `end_m` moving back.
    pub phase: f64,
}

impl BackAndForth {
    /// Checks the parameters: end points finite with coordinates within [`MAX_LENGTH_M`], speed
    /// finite and >= 0, phase finite.
    pub fn validate(&self) -> Result<()> {
        if let Some(&value) = self
            .start_m
            .iter()
            .chain(self.end_m.iter())
            .find(|v| !bounded(**v))
        {
            return Err(CollisionError::InvalidParameter {
                name: "start_m/end_m",
                value,
                reason: "segment end points must be finite, each coordinate within MAX_LENGTH_M (1000 m)",
            });
        }
        if !(self.speed_mps.is_finite() && self.speed_mps >= 0.0) {
            return Err(CollisionError::InvalidParameter {
                name: "speed_mps",
                value: self.speed_mps,
                reason: "must be finite and >= 0",
            });
        }
        if !self.phase.is_finite() {
            return Err(CollisionError::InvalidParameter {
                name: "phase",
                value: self.phase,
                reason: "must be finite",
            });
        }
        Ok(())
    }

    fn length_m(&self) -> f64 {
        (self.end_m - self.start_m).norm()
    }

    /// Time for a full cycle (there and back), s; `inf` when the obstacle does not move.
    pub fn period_s(&self) -> f64 {
        let l = self.length_m();
        if l <= 0.0 || self.speed_mps <= 0.0 {
            f64::INFINITY
        } else {
            2.0 * l / self.speed_mps
        }
    }

    /// Unwrapped triangle-wave argument at `t_s` (period 2).
    fn s_at(&self, t_s: f64) -> f64 {
        let l = self.length_m();
        if l <= 0.0 || self.speed_mps <= 0.0 {
            return 2.0 * self.phase;
        }
        2.0 * self.phase + t_s * self.speed_mps / l
    }

    fn tri(s: f64) -> f64 {
        let m = s.rem_euclid(2.0);
        if m <= 1.0 { m } else { 2.0 - m }
    }

    fn point(&self, u: f64) -> Point3<f64> {
        self.start_m + (self.end_m - self.start_m) * u
    }

    /// Fraction along the segment in [0, 1] at `t_s`.
    pub fn fraction_at(&self, t_s: f64) -> f64 {
        Self::tri(self.s_at(t_s))
    }

    /// The sub-segment of `start_m`–`end_m` the centre covers over `[t0_s, t1_s]` (exact).
    pub fn swept_segment(&self, t0_s: f64, t1_s: f64) -> (Point3<f64>, Point3<f64>) {
        let (a, b) = (self.s_at(t0_s.min(t1_s)), self.s_at(t0_s.max(t1_s)));
        let (ua, ub) = (Self::tri(a), Self::tri(b));
        let (mut lo, mut hi) = (ua.min(ub), ua.max(ub));
        if b - a >= 2.0 {
            return (self.point(0.0), self.point(1.0));
        }
        // Turning points: odd integers (u = 1) and even integers (u = 0) strictly inside (a, b).
        let mut k = a.floor() + 1.0;
        while k < b {
            if (k as i64).rem_euclid(2) == 1 {
                hi = 1.0;
            } else {
                lo = 0.0;
            }
            k += 1.0;
        }
        (self.point(lo), self.point(hi))
    }
}

impl ObstacleMotion for BackAndForth {
    fn position_at(&self, t_s: f64) -> Point3<f64> {
        self.point(self.fraction_at(t_s))
    }

    fn max_speed_mps(&self) -> f64 {
        if self.length_m() > 0.0 {
            self.speed_mps
        } else {
            0.0
        }
    }

    fn swept_sphere(&self, t0_s: f64, t1_s: f64) -> (Point3<f64>, f64) {
        let (a, b) = self.swept_segment(t0_s, t1_s);
        (nalgebra::center(&a, &b), 0.5 * (b - a).norm())
    }
}

/// The built-in motion models (serde-friendly); implement [`ObstacleMotion`] for others.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "snake_case")]
#[non_exhaustive]
pub enum Motion {
    /// Does not move.
    Static {
        /// The centre, m.
        center_m: Point3<f64>,
    },
    /// Back and forth along a segment.
    BackAndForth(BackAndForth),
}

impl Motion {
    /// Checks the parameters: a static centre finite with coordinates within [`MAX_LENGTH_M`],
    /// a [`BackAndForth`] by [`BackAndForth::validate`].
    pub fn validate(&self) -> Result<()> {
        match self {
            Motion::Static { center_m } => match center_m.iter().find(|v| !bounded(**v)) {
                Some(&value) => Err(CollisionError::InvalidParameter {
                    name: "center_m",
                    value,
                    reason: "must be finite, each coordinate within MAX_LENGTH_M (1000 m)",
                }),
                None => Ok(()),
            },
            Motion::BackAndForth(m) => m.validate(),
        }
    }
}

impl ObstacleMotion for Motion {
    fn position_at(&self, t_s: f64) -> Point3<f64> {
        match self {
            Motion::Static { center_m } => *center_m,
            Motion::BackAndForth(m) => m.position_at(t_s),
        }
    }

    fn max_speed_mps(&self) -> f64 {
        match self {
            Motion::Static { .. } => 0.0,
            Motion::BackAndForth(m) => m.max_speed_mps(),
        }
    }

    fn swept_sphere(&self, t0_s: f64, t1_s: f64) -> (Point3<f64>, f64) {
        match self {
            Motion::Static { center_m } => (*center_m, 0.0),
            Motion::BackAndForth(m) => m.swept_sphere(t0_s, t1_s),
        }
    }
}

/// A sphere obstacle of fixed radius whose centre follows a motion model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SphereObstacle<M = Motion> {
    /// Radius, m.
    pub radius_m: f64,
    /// How the centre moves.
    pub motion: M,
}

impl<M: ObstacleMotion> SphereObstacle<M> {
    /// An obstacle of `radius_m` following `motion`.
    pub fn new(radius_m: f64, motion: M) -> Self {
        Self { radius_m, motion }
    }

    /// The centre at `t_s`.
    pub fn position_at(&self, t_s: f64) -> Point3<f64> {
        self.motion.position_at(t_s)
    }

    /// The obstacle at `t_s` as a [`Sphere`].
    pub fn sphere_at(&self, t_s: f64) -> Sphere {
        Sphere::new(self.motion.position_at(t_s), self.radius_m)
    }

    /// A sphere containing the obstacle over the whole interval `[t0_s, t1_s]` (for checks
    /// against moving obstacles over a time step).
    pub fn swept_sphere(&self, t0_s: f64, t1_s: f64) -> Sphere {
        let (c, r) = self.motion.swept_sphere(t0_s, t1_s);
        Sphere::new(c, r + self.radius_m)
    }
}

impl SphereObstacle<Motion> {
    /// Checks the radius (finite, in `[0, MAX_LENGTH_M]`) and the motion ([`Motion::validate`]),
    /// so that every [`Self::sphere_at`] is a valid [`Sphere`].
    pub fn validate(&self) -> Result<()> {
        if !(bounded(self.radius_m) && self.radius_m >= 0.0) {
            return Err(CollisionError::InvalidParameter {
                name: "radius_m",
                value: self.radius_m,
                reason: "must be finite, >= 0 and at most MAX_LENGTH_M (1000 m)",
            });
        }
        self.motion.validate()
    }

    /// An obstacle moving back and forth along `start_m`–`end_m`.
    pub fn back_and_forth(
        radius_m: f64,
        start_m: Point3<f64>,
        end_m: Point3<f64>,
        speed_mps: f64,
        phase: f64,
    ) -> Self {
        Self::new(
            radius_m,
            Motion::BackAndForth(BackAndForth {
                start_m,
                end_m,
                speed_mps,
                phase,
            }),
        )
    }

    /// For [`BackAndForth`] motion, the exact segment the centre sweeps over `[t0_s, t1_s]`.
    pub fn swept_segment(&self, t0_s: f64, t1_s: f64) -> (Point3<f64>, Point3<f64>) {
        match &self.motion {
            Motion::Static { center_m } => (*center_m, *center_m),
            Motion::BackAndForth(m) => m.swept_segment(t0_s, t1_s),
        }
    }
}
