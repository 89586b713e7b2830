//! How the spheres move, and the family of scenes drawn at every reset ([`SceneFamily`]).
//!
//! The paper's spheres go back and forth along fixed segments ([`BackAndForth`]): their whole
//! future is known. A family's spheres travel in straight runs between waypoints drawn at
//! random in a box in front of the arm ([`Waypoints`]), turning at random times, so no plan at
//! reset, nor a constant-velocity prediction ([`ConstantVelocity`]), foresees their path.

use nalgebra::{Point3, Vector3};
use rand::Rng;
use serde::{Deserialize, Serialize};
use veer_collision::{
    BackAndForth, ObstacleMotion, RobotCollisionModel, Sphere, segment_segment_closest,
};
use veer_kinematics::{IkConfig, Robot};

use crate::config::SceneFamily;

/// A sphere's centre moving in straight runs between waypoints at constant speed, holding the
/// last one; before the first time it is at the first point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Waypoints {
    /// When the centre is at each point, s (increasing).
    pub times_s: Vec<f64>,
    /// The points, world frame, m.
    pub points_m: Vec<Point3<f64>>,
}

impl Waypoints {
    /// Index of the run that holds `t_s` (the last one after the end).
    fn run(&self, t_s: f64) -> usize {
        let n = self.times_s.len();
        if n < 2 {
            return 0;
        }
        self.times_s.partition_point(|&t| t <= t_s).clamp(1, n - 1) - 1
    }

    /// The velocity at `t_s` (that of the run starting at a waypoint reached exactly then), m/s.
    pub fn velocity_at(&self, t_s: f64) -> Vector3<f64> {
        let n = self.times_s.len();
        if n < 2 || t_s < self.times_s[0] || t_s >= self.times_s[n - 1] {
            return Vector3::zeros();
        }
        let i = self.run(t_s);
        let dt = self.times_s[i + 1] - self.times_s[i];
        if dt <= 0.0 {
            return Vector3::zeros();
        }
        (self.points_m[i + 1] - self.points_m[i]) / dt
    }
}

impl ObstacleMotion for Waypoints {
    fn position_at(&self, t_s: f64) -> Point3<f64> {
        let n = self.times_s.len();
        if n == 0 {
            return Point3::origin();
        }
        if n == 1 || t_s <= self.times_s[0] {
            return self.points_m[0];
        }
        if t_s >= self.times_s[n - 1] {
            return self.points_m[n - 1];
        }
        let i = self.run(t_s);
        let (t0, t1) = (self.times_s[i], self.times_s[i + 1]);
        let u = if t1 > t0 { (t_s - t0) / (t1 - t0) } else { 1.0 };
        self.points_m[i] + (self.points_m[i + 1] - self.points_m[i]) * u
    }

    fn max_speed_mps(&self) -> f64 {
        (1..self.times_s.len())
            .map(|i| {
                let dt = self.times_s[i] - self.times_s[i - 1];
                if dt > 0.0 {
                    (self.points_m[i] - self.points_m[i - 1]).norm() / dt
                } else {
                    0.0
                }
            })
            .fold(0.0, f64::max)
    }
}

/// A sphere's centre extrapolated at its velocity from where it was at `t0_s`: what a planner
/// that sees only the present predicts.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ConstantVelocity {
    /// The centre at `t0_s`, m.
    pub origin_m: Point3<f64>,
    /// Its velocity, m/s.
    pub velocity_mps: Vector3<f64>,
    /// The time of the observation, s.
    pub t0_s: f64,
}

impl ObstacleMotion for ConstantVelocity {
    fn position_at(&self, t_s: f64) -> Point3<f64> {
        self.origin_m + self.velocity_mps * (t_s - self.t0_s)
    }

    fn max_speed_mps(&self) -> f64 {
        self.velocity_mps.norm()
    }
}

/// How one sphere of an episode moves.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SphereMotion {
    /// Back and forth along a segment (the paper's).
    BackAndForth(BackAndForth),
    /// Straight runs between waypoints (a family's).
    Waypoints(Waypoints),
    /// A constant-velocity prediction.
    ConstantVelocity(ConstantVelocity),
}

impl SphereMotion {
    /// The velocity at `t_s`, m/s (exact; a back-and-forth sphere's turning instant takes the
    /// run it starts).
    pub fn velocity_at(&self, t_s: f64) -> Vector3<f64> {
        match self {
            SphereMotion::BackAndForth(m) => {
                let d = m.end_m - m.start_m;
                let len = d.norm();
                if len <= 0.0 || m.speed_mps <= 0.0 {
                    return Vector3::zeros();
                }
                let s = (2.0 * m.phase + t_s * m.speed_mps / len).rem_euclid(2.0);
                let dir = if s < 1.0 { 1.0 } else { -1.0 };
                d * (dir * m.speed_mps / len)
            }
            SphereMotion::Waypoints(w) => w.velocity_at(t_s),
            SphereMotion::ConstantVelocity(c) => c.velocity_mps,
        }
    }

    /// What a planner that sees only the present at `t_s` predicts: the sphere going on at its
    /// current velocity.
    pub fn predicted_from(&self, t_s: f64) -> SphereMotion {
        SphereMotion::ConstantVelocity(ConstantVelocity {
            origin_m: self.position_at(t_s),
            velocity_mps: self.velocity_at(t_s),
            t0_s: t_s,
        })
    }

    /// [`predicted_from`](Self::predicted_from) held where it would leave the box
    /// `lo`..`hi`: the straight run to the box's wall at the current velocity, then still.
    pub fn predicted_in_box_from(&self, t_s: f64, lo: &[f64; 3], hi: &[f64; 3]) -> SphereMotion {
        let p = self.position_at(t_s);
        let v = self.velocity_at(t_s);
        let speed = v.norm();
        // the time to the first wall the ray meets (none: still, or already outside)
        let mut exit_s = f64::INFINITY;
        for a in 0..3 {
            let wall = if v[a] > 0.0 {
                hi[a]
            } else if v[a] < 0.0 {
                lo[a]
            } else {
                continue;
            };
            exit_s = exit_s.min(((wall - p[a]) / v[a]).max(0.0));
        }
        if speed <= 0.0 || !exit_s.is_finite() {
            return self.predicted_from(t_s);
        }
        SphereMotion::Waypoints(Waypoints {
            times_s: vec![t_s, t_s + exit_s],
            points_m: vec![p, p + v * exit_s],
        })
    }

    /// [`predicted_in_box_from`](Self::predicted_in_box_from), held instead where its run to
    /// the box's wall passes closest to the segment `way`, if it passes within `reach_m` of it.
    pub fn predicted_to_way_from(
        &self,
        t_s: f64,
        lo: &[f64; 3],
        hi: &[f64; 3],
        way: [Point3<f64>; 2],
        reach_m: f64,
    ) -> SphereMotion {
        self.predicted_held_from(t_s, lo, hi, |p, wall| {
            let (u, _, gap_m) = segment_segment_closest(p, wall, &way[0], &way[1]);
            (gap_m <= reach_m).then_some(u)
        })
    }

    /// [`predicted_in_box_from`](Self::predicted_in_box_from), held instead at the fraction
    /// `fraction(p, wall)` (clamped to `[0, 1]`) of its run from where it is now, `p`, to the
    /// box's wall, `wall`: where a prior or a learned model says it turns (`None`, or not a
    /// number: the run to the wall itself).
    pub fn predicted_held_from(
        &self,
        t_s: f64,
        lo: &[f64; 3],
        hi: &[f64; 3],
        fraction: impl FnOnce(&Point3<f64>, &Point3<f64>) -> Option<f64>,
    ) -> SphereMotion {
        let boxed = self.predicted_in_box_from(t_s, lo, hi);
        let SphereMotion::Waypoints(w) = &boxed else {
            return boxed;
        };
        let (p, wall) = (w.points_m[0], w.points_m[1]);
        let Some(u) = fraction(&p, &wall).filter(|u| !u.is_nan()) else {
            return boxed;
        };
        let u = u.clamp(0.0, 1.0);
        let t_end = w.times_s[0] + u * (w.times_s[1] - w.times_s[0]);
        SphereMotion::Waypoints(Waypoints {
            times_s: vec![w.times_s[0], t_end],
            points_m: vec![p, p + (wall - p) * u],
        })
    }

    /// The back-and-forth motion, if it is one.
    pub fn as_back_and_forth(&self) -> Option<&BackAndForth> {
        match self {
            SphereMotion::BackAndForth(m) => Some(m),
            _ => None,
        }
    }
}

impl ObstacleMotion for SphereMotion {
    fn position_at(&self, t_s: f64) -> Point3<f64> {
        match self {
            SphereMotion::BackAndForth(m) => m.position_at(t_s),
            SphereMotion::Waypoints(w) => w.position_at(t_s),
            SphereMotion::ConstantVelocity(c) => c.position_at(t_s),
        }
    }

    fn max_speed_mps(&self) -> f64 {
        match self {
            SphereMotion::BackAndForth(m) => m.max_speed_mps(),
            SphereMotion::Waypoints(w) => w.max_speed_mps(),
            SphereMotion::ConstantVelocity(c) => c.max_speed_mps(),
        }
    }
}

/// One episode's scene drawn from a [`SceneFamily`].
#[derive(Debug, Clone, PartialEq)]
pub struct DrawnScene {
    /// The start configuration, rad.
    pub start_q_rad: Vec<f64>,
    /// The end effector at the start, m (one end of the way the spheres' waypoints gather near).
    pub start_ee_m: Point3<f64>,
    /// The target, m.
    pub target_m: Point3<f64>,
    /// Each sphere's radius and motion.
    pub spheres: Vec<(f64, SphereMotion)>,
    /// Draws it took (of the target, the start and the spheres together).
    pub draws: usize,
    /// False when `max_draws` ran out before every condition held: the scene is the last draw,
    /// and the episode counts as one that may be unsolvable (reported, never dropped).
    pub ok: bool,
}

/// A uniform draw in `[lo, hi]` (`lo` when the range is empty).
fn uniform(rng: &mut impl Rng, [lo, hi]: [f64; 2]) -> f64 {
    if hi > lo {
        rng.random_range(lo..=hi)
    } else {
        lo
    }
}

fn in_box(rng: &mut impl Rng, lo: &[f64; 3], hi: &[f64; 3]) -> Point3<f64> {
    Point3::new(
        uniform(rng, [lo[0], hi[0]]),
        uniform(rng, [lo[1], hi[1]]),
        uniform(rng, [lo[2], hi[2]]),
    )
}

/// What drawing a scene needs of the environment.
pub(crate) struct SceneContext<'a> {
    pub robot: &'a Robot,
    pub model: &'a RobotCollisionModel,
    pub ee_link: usize,
    pub ik: &'a IkConfig,
    /// The fixed start, when the family does not draw one.
    pub start_q_rad: &'a [f64],
    /// The episode's length, s (the spheres' paths cover it).
    pub horizon_s: f64,
    /// The collision margin, m.
    pub margin_m: f64,
}

impl SceneFamily {
    /// Draws one episode's scene: the start (fixed, or within `start_range_fraction` of each
    /// joint's range around its middle), a target in the target box at least
    /// `min_target_distance_m` from the start's end effector and reached by inverse kinematics
    /// within `target_tolerance_m`, then `spheres` spheres, each starting in the sphere box at
    /// least `start_clearance_m` beyond the margin from the arm, and travelling at its speed
    /// to waypoints drawn in the box (half of them near the straight line from the start's end
    /// effector to the target, so that the spheres cross the way), over the whole episode.
    pub(crate) fn draw(&self, cx: &SceneContext<'_>, rng: &mut impl Rng) -> DrawnScene {
        let mut poses = vec![nalgebra::Isometry3::identity(); cx.robot.num_links()];
        let mut draws = 0;
        let mut last = None;
        while draws < self.max_draws.max(1) {
            draws += 1;
            let start = if self.random_start {
                cx.robot
                    .movable_limits()
                    .map(|l| {
                        let (lo, hi) = (l.lower.max(-3.2), l.upper.min(3.2));
                        let mid = 0.5 * (lo + hi);
                        let half = 0.5 * (hi - lo) * self.start_range_fraction;
                        uniform(rng, [mid - half, mid + half])
                    })
                    .collect()
            } else {
                cx.start_q_rad.to_vec()
            };
            cx.robot.fk_unchecked(&start, &mut poses);
            let ee = Point3::from(poses[cx.ee_link].translation.vector);
            let target = in_box(rng, &self.target_min_m, &self.target_max_m);
            let far = (target - ee).norm() >= self.min_target_distance_m;
            let reach = far
                && cx
                    .robot
                    .ik_position(cx.ee_link, &target, &start, cx.ik, rng)
                    .is_ok();
            let count = self.spheres[0] + {
                let extra = self.spheres[1].saturating_sub(self.spheres[0]);
                rng.random_range(0..=extra)
            };
            let mut spheres = Vec::with_capacity(count);
            let mut clear = true;
            for _ in 0..count {
                let radius = uniform(rng, self.radius_m);
                let speed = uniform(rng, self.speed_mps);
                let p0 = in_box(rng, &self.sphere_min_m, &self.sphere_max_m);
                let d = cx
                    .model
                    .min_signed_distance_unchecked(&poses, &[Sphere::new(p0, radius)]);
                clear &= d >= cx.margin_m + self.start_clearance_m;
                spheres.push((
                    radius,
                    self.path(p0, speed, &ee, &target, cx.horizon_s, rng),
                ));
            }
            let scene = DrawnScene {
                start_q_rad: start,
                start_ee_m: ee,
                target_m: target,
                spheres,
                draws,
                ok: reach && clear,
            };
            if scene.ok {
                return scene;
            }
            last = Some(scene);
        }
        let mut scene = last.unwrap_or_else(|| DrawnScene {
            start_q_rad: cx.start_q_rad.to_vec(),
            start_ee_m: Point3::origin(),
            target_m: Point3::from(self.target_min_m),
            spheres: Vec::new(),
            draws,
            ok: false,
        });
        scene.draws = draws;
        scene
    }

    /// Straight runs at `speed` from `p0` through random waypoints, until `horizon_s` (and one
    /// run past it).
    fn path(
        &self,
        p0: Point3<f64>,
        speed: f64,
        ee: &Point3<f64>,
        target: &Point3<f64>,
        horizon_s: f64,
        rng: &mut impl Rng,
    ) -> SphereMotion {
        let (lo, hi) = (&self.sphere_min_m, &self.sphere_max_m);
        let mut times = vec![0.0];
        let mut points = vec![p0];
        let mut t = 0.0;
        let mut p = p0;
        // A bounded number of runs: the shortest run is `min_run_m`.
        let max_runs = 2 + (horizon_s * speed / self.min_run_m.max(1e-3)).ceil() as usize;
        while t <= horizon_s && times.len() <= max_runs {
            let next = loop {
                let q = if rng.random_bool(0.5) {
                    // near the way from the start's end effector to the target
                    let on = ee + (target - ee) * rng.random_range(0.0..=1.0);
                    let jitter = Vector3::new(
                        uniform(rng, [-1.0, 1.0]),
                        uniform(rng, [-1.0, 1.0]),
                        uniform(rng, [-1.0, 1.0]),
                    ) * self.crossing_jitter_m;
                    let c = on + jitter;
                    Point3::new(
                        c.x.clamp(lo[0], hi[0]),
                        c.y.clamp(lo[1], hi[1]),
                        c.z.clamp(lo[2], hi[2]),
                    )
                } else {
                    in_box(rng, lo, hi)
                };
                if (q - p).norm() >= self.min_run_m {
                    break q;
                }
            };
            let dt = if speed > 0.0 {
                (next - p).norm() / speed
            } else {
                f64::INFINITY
            };
            if !dt.is_finite() {
                break;
            }
            t += dt;
            times.push(t);
            points.push(next);
            p = next;
        }
        SphereMotion::Waypoints(Waypoints {
            times_s: times,
            points_m: points,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn waypoints_move_in_straight_runs_at_their_speed() {
        let w = Waypoints {
            times_s: vec![0.0, 2.0, 3.0],
            points_m: vec![
                Point3::new(0.0, 0.0, 0.0),
                Point3::new(1.0, 0.0, 0.0),
                Point3::new(1.0, 0.5, 0.0),
            ],
        };
        assert_eq!(w.position_at(-1.0), Point3::new(0.0, 0.0, 0.0));
        assert_eq!(w.position_at(1.0), Point3::new(0.5, 0.0, 0.0));
        assert_eq!(w.position_at(2.5), Point3::new(1.0, 0.25, 0.0));
        assert_eq!(w.position_at(9.0), Point3::new(1.0, 0.5, 0.0));
        assert_eq!(w.velocity_at(1.0), Vector3::new(0.5, 0.0, 0.0));
        // at a waypoint, the run that starts there
        assert_eq!(w.velocity_at(2.0), Vector3::new(0.0, 0.5, 0.0));
        assert_eq!(w.velocity_at(3.0), Vector3::zeros());
        assert!((w.max_speed_mps() - 0.5).abs() < 1e-12);
    }

    #[test]
    fn back_and_forth_velocity_is_the_derivative_of_its_position() {
        let m = SphereMotion::BackAndForth(BackAndForth {
            start_m: Point3::new(0.0, -0.4, 0.9),
            end_m: Point3::new(0.0, 0.4, 0.9),
            speed_mps: 0.25,
            phase: 0.3,
        });
        for k in 0..40 {
            let t = 0.17 * k as f64;
            let h = 1e-6;
            let fd = (m.position_at(t + h) - m.position_at(t - h)) / (2.0 * h);
            let v = m.velocity_at(t);
            // away from the turning points the two agree
            if (fd - v).norm() > 1e-6 {
                assert!(fd.norm() < 0.25 - 1e-3, "t {t}: {fd} vs {v}");
            }
        }
        let p = m.predicted_from(1.0);
        assert_eq!(p.position_at(1.0), m.position_at(1.0));
        assert!(
            (p.position_at(1.2) - (m.position_at(1.0) + m.velocity_at(1.0) * 0.2)).norm() < 1e-12
        );
    }

    #[test]
    fn the_way_prediction_holds_where_the_run_crosses_the_way() {
        let (lo, hi) = ([0.25, -0.5, 0.15], [0.85, 0.5, 1.2]);
        let way = [Point3::new(0.5, 0.0, 1.2), Point3::new(0.5, 0.0, 0.3)];
        let across = SphereMotion::ConstantVelocity(ConstantVelocity {
            origin_m: Point3::new(0.5, -0.4, 0.5),
            velocity_mps: Vector3::new(0.0, 0.2, 0.0),
            t0_s: 0.0,
        });
        let p = across.predicted_to_way_from(1.0, &lo, &hi, way, 0.17);
        // at t = 1 s it is at y = -0.2 and meets the way at y = 0 one second later
        assert!((p.position_at(1.5) - Point3::new(0.5, -0.1, 0.5)).norm() < 1e-12);
        assert!((p.position_at(2.0) - Point3::new(0.5, 0.0, 0.5)).norm() < 1e-12);
        assert!((p.position_at(9.0) - Point3::new(0.5, 0.0, 0.5)).norm() < 1e-12);
        // beside the way, farther than the reach: to the box's wall (y = 0.5) as in the box
        let beside = SphereMotion::ConstantVelocity(ConstantVelocity {
            origin_m: Point3::new(0.8, -0.4, 0.5),
            ..match across {
                SphereMotion::ConstantVelocity(c) => c,
                _ => unreachable!(),
            }
        });
        let p = beside.predicted_to_way_from(0.0, &lo, &hi, way, 0.17);
        assert_eq!(p, beside.predicted_in_box_from(0.0, &lo, &hi));
        assert!((p.position_at(9.0) - Point3::new(0.8, 0.5, 0.5)).norm() < 1e-12);
        // a run along the way, 0.1 m beside it: held where it is, its nearest point
        let along = SphereMotion::ConstantVelocity(ConstantVelocity {
            origin_m: Point3::new(0.6, 0.0, 1.0),
            velocity_mps: Vector3::new(0.0, 0.0, -0.2),
            t0_s: 0.0,
        });
        let p = along.predicted_to_way_from(0.0, &lo, &hi, way, 0.17);
        assert!((p.position_at(5.0) - Point3::new(0.6, 0.0, 1.0)).norm() < 1e-12);
    }
}
