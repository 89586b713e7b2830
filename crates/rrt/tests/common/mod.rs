//! Robot glue for the iiwa tests, benches and examples of `veer-rrt` (not part of the library):
//! the iiwa's primitive collision shapes (from the fixture's fitted primitives), a minimal, self-
//! contained arm-vs-sphere distance by the paper's rule (eq. 11, margin 0.01 m), the clearance
//! rates of the certified motion validator, and the benchmark problem set.
#![allow(dead_code)]

use std::path::PathBuf;

use veer_kinematics::Robot;
use veer_kinematics::nalgebra::{Isometry3, Point3, Vector3};
use veer_rrt::StateValidityChecker;

/// The paper's collision margin: colliding when the arm-to-sphere surface distance is below it, m.
pub const MARGIN_M: f64 = 0.01;

/// One primitive of one link, in the link frame.
#[derive(Debug, Clone)]
pub enum Primitive {
    /// Segment `p0`–`p1` dilated by `radius_m`.
    Capsule {
        p0: Vector3<f64>,
        p1: Vector3<f64>,
        radius_m: f64,
    },
    /// Cylinder along the link's z, centred at `center`.
    Cylinder {
        center: Vector3<f64>,
        half_length_m: f64,
        radius_m: f64,
    },
}

/// A link's primitive.
#[derive(Debug, Clone)]
pub struct LinkPrimitive {
    pub link: usize,
    pub name: String,
    pub shape: Primitive,
}

/// A static sphere obstacle.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Sphere {
    pub center_m: [f64; 3],
    pub radius_m: f64,
}

/// One benchmark problem.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Problem {
    pub name: String,
    pub start: Vec<f64>,
    pub goal: Vec<f64>,
    pub spheres: Vec<Sphere>,
}

/// The benchmark problem set file.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct ProblemSet {
    pub description: String,
    pub seed: u64,
    pub margin_m: f64,
    pub problems: Vec<Problem>,
}

pub fn data_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests")
        .join("data")
}

pub fn load_problems() -> ProblemSet {
    let text = std::fs::read_to_string(data_dir().join("iiwa_problems.json"))
        .expect("problem set is in the repo");
    serde_json::from_str(&text).expect("problem set parses")
}

fn v3(v: &serde_json::Value) -> Vector3<f64> {
    let a: Vec<f64> = serde_json::from_value(v.clone()).expect("3-vector");
    Vector3::new(a[0], a[1], a[2])
}

/// The fitted primitives of the fixture (`kuka_iiwa_primitives.json`), by link index of `robot`.
pub fn primitives(robot: &Robot) -> Vec<LinkPrimitive> {
    let text = std::fs::read_to_string(data_dir().join("kuka_iiwa_primitives.json"))
        .expect("primitives file");
    let json: serde_json::Value = serde_json::from_str(&text).expect("primitives parse");
    let links = json["links"].as_object().expect("links");
    let mut out = Vec::new();
    for (name, p) in links {
        let link = robot.link_index(name).expect("link of the iiwa");
        let radius_m = p["radius"].as_f64().expect("radius");
        let shape = match p["kind"].as_str() {
            Some("capsule") => Primitive::Capsule {
                p0: v3(&p["p0"]),
                p1: v3(&p["p1"]),
                radius_m,
            },
            _ => Primitive::Cylinder {
                center: v3(&p["center"]),
                half_length_m: 0.5 * p["length"].as_f64().expect("length"),
                radius_m,
            },
        };
        out.push(LinkPrimitive {
            link,
            name: name.clone(),
            shape,
        });
    }
    out.sort_by_key(|p| p.link);
    out
}

/// Signed distance from a point (link frame) to a primitive's surface, m (negative inside).
pub fn primitive_sdf(shape: &Primitive, p: &Point3<f64>) -> f64 {
    match shape {
        Primitive::Capsule { p0, p1, radius_m } => {
            let ab = p1 - p0;
            let t = ((p.coords - p0).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
            (p.coords - (p0 + ab * t)).norm() - radius_m
        }
        Primitive::Cylinder {
            center,
            half_length_m,
            radius_m,
        } => {
            let l = p.coords - center;
            let rho = (l.x * l.x + l.y * l.y).sqrt();
            let dx = rho - radius_m;
            let dz = l.z.abs() - half_length_m;
            dx.max(dz).min(0.0) + (dx.max(0.0).powi(2) + dz.max(0.0).powi(2)).sqrt()
        }
    }
}

/// Arm against static spheres, by the paper's rule: valid when within the joint limits and every
/// link is at least [`MARGIN_M`] from every sphere's surface.
#[derive(Debug, Clone)]
pub struct IiwaChecker {
    pub robot: Robot,
    pub prims: Vec<LinkPrimitive>,
    pub spheres: Vec<Sphere>,
    poses: Vec<Isometry3<f64>>,
}

impl IiwaChecker {
    pub fn new(robot: Robot, spheres: Vec<Sphere>) -> Self {
        let prims = primitives(&robot);
        let poses = vec![Isometry3::identity(); robot.num_links()];
        Self {
            robot,
            prims,
            spheres,
            poses,
        }
    }

    /// Minimum signed surface distance between the arm and the spheres, m.
    pub fn min_distance(&mut self, q: &[f64]) -> f64 {
        self.robot.fk_unchecked(q, &mut self.poses);
        let mut best = f64::INFINITY;
        for p in &self.prims {
            let inv = self.poses[p.link].inverse();
            for s in &self.spheres {
                let c = inv * Point3::from(s.center_m);
                best = best.min(primitive_sdf(&p.shape, &c) - s.radius_m);
            }
        }
        best
    }

    /// Names of the links closer than the margin to a sphere.
    pub fn colliding_links(&mut self, q: &[f64]) -> Vec<String> {
        self.robot.fk_unchecked(q, &mut self.poses);
        let mut names = Vec::new();
        for p in &self.prims {
            let inv = self.poses[p.link].inverse();
            if self.spheres.iter().any(|s| {
                primitive_sdf(&p.shape, &(inv * Point3::from(s.center_m))) - s.radius_m < MARGIN_M
            }) {
                names.push(p.name.clone());
            }
        }
        names
    }
}

impl StateValidityChecker for IiwaChecker {
    fn is_valid(&mut self, q: &[f64]) -> bool {
        self.robot.within_limits(q) && self.min_distance(q) >= MARGIN_M
    }

    fn clearance(&mut self, q: &[f64]) -> Option<f64> {
        if !self.robot.within_limits(q) {
            return Some(-1.0);
        }
        Some(self.min_distance(q) - MARGIN_M)
    }
}

/// Per-joint clearance rates for [`veer_rrt::ClearanceMotionValidator`], m/rad: for joint k, a
/// bound on the distance from its axis to any point of the links it moves, as the sum of the joint
/// offsets down the chain plus the farthest primitive point and its radius.
pub fn clearance_rates(robot: &Robot, prims: &[LinkPrimitive]) -> Vec<f64> {
    let joints = robot.joints();
    let mut rates = Vec::new();
    for j in robot.movable_joints() {
        let first = joints[*j].child_link;
        let mut best = 0.0f64;
        for p in prims {
            // walk from the primitive's link up to the joint's child link, summing offsets
            let mut reach = match &p.shape {
                Primitive::Capsule { p0, p1, radius_m } => p0.norm().max(p1.norm()) + radius_m,
                Primitive::Cylinder {
                    center,
                    half_length_m,
                    radius_m,
                } => center.norm() + half_length_m + radius_m,
            };
            let mut link = p.link;
            let mut below = false;
            loop {
                if link == first {
                    below = true;
                    break;
                }
                let Some(pj) = robot.links()[link].parent_joint else {
                    break;
                };
                reach += joints[pj].parent_from_joint.translation.vector.norm();
                link = joints[pj].parent_link;
            }
            if below {
                best = best.max(reach);
            }
        }
        rates.push(best);
    }
    rates
}

/// Independent dense re-check of a path: every segment walked by linear interpolation at most
/// `step_rad` apart (max-norm), every state checked with `min_distance >= MARGIN_M` and limits.
/// Returns the first bad state, if any.
pub fn dense_check(
    checker: &mut IiwaChecker,
    path: &[Vec<f64>],
    step_rad: f64,
) -> Option<Vec<f64>> {
    for w in path.windows(2) {
        let len = w[0]
            .iter()
            .zip(&w[1])
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        let n = (len / step_rad).ceil().max(1.0) as usize;
        for j in 0..=n {
            let t = j as f64 / n as f64;
            let q: Vec<f64> = w[0]
                .iter()
                .zip(&w[1])
                .map(|(a, b)| a + t * (b - a))
                .collect();
            if !checker.robot.within_limits(&q) || checker.min_distance(&q) < MARGIN_M {
                return Some(q);
            }
        }
    }
    None
}

/// Our collision check from the collision crate, as an rrt [`StateValidityChecker`]: the arm
/// against static spheres by the paper's rule (margin 0.01 m), no self-collision (the problem set
/// is defined against the spheres only). Joint limits are the space's bounds.
pub struct ArmValidity {
    pub checker: veer_collision::ArmChecker,
    pub spheres: Vec<veer_collision::Sphere>,
    scratch: veer_collision::Scratch,
}

impl ArmValidity {
    /// Moves its spheres to where the spheres of `statics` are at time `t`, each swept by
    /// [`centre`] at `phase`.
    pub fn sweep_spheres(&mut self, statics: &[Sphere], t: f64, phase: f64) {
        for (i, s) in statics.iter().enumerate() {
            let c = centre(&s.center_m, i, t, phase);
            self.spheres[i] = veer_collision::Sphere::new(Point3::from(c), s.radius_m);
        }
    }

    pub fn new(robot: Robot, spheres: &[Sphere]) -> Self {
        Self::with_max_states(
            robot,
            spheres,
            veer_collision::CheckerConfig::default().max_certified_states,
        )
    }

    /// As [`ArmValidity::new`], the certified motion check giving up after `max_states` states.
    pub fn with_max_states(robot: Robot, spheres: &[Sphere], max_states: usize) -> Self {
        let checker = veer_collision::ArmChecker::new(
            robot,
            veer_collision::CheckerConfig {
                margin_m: MARGIN_M,
                self_collision: false,
                max_certified_states: max_states,
                // the geometry the independent check (IiwaChecker) reimplements
                model: veer_collision::ModelOptions {
                    geometry: Some(veer_collision::ModelGeometry::Primitives),
                    ..veer_collision::ModelOptions::default()
                },
                ..veer_collision::CheckerConfig::default()
            },
        )
        .expect("iiwa collision model");
        let scratch = checker.scratch();
        let spheres = spheres
            .iter()
            .map(|s| veer_collision::Sphere::new(Point3::from(s.center_m), s.radius_m))
            .collect();
        Self {
            checker,
            spheres,
            scratch,
        }
    }

    /// Per-joint clearance rates (m/rad) from the collision crate's displacement bounds: the largest
    /// over the links of the bound for a unit step of that joint.
    pub fn rates(&self) -> Vec<f64> {
        let dof = self.checker.robot().dof();
        (0..dof)
            .map(|j| {
                let mut e = vec![0.0; dof];
                e[j] = 1.0;
                (0..self.checker.robot().num_links())
                    .map(|l| {
                        self.checker
                            .displacement_bound_m(l, &e)
                            .expect("valid step")
                    })
                    .fold(0.0, f64::max)
            })
            .collect()
    }
}

impl StateValidityChecker for ArmValidity {
    #[inline]
    fn is_valid(&mut self, q: &[f64]) -> bool {
        self.checker
            .is_valid(q, &self.spheres, &mut self.scratch)
            .unwrap_or(false)
    }

    #[inline]
    fn clearance(&mut self, q: &[f64]) -> Option<f64> {
        self.checker
            .clearance(q, &self.spheres, &mut self.scratch)
            .ok()
    }
}

/// The collision crate's certified motion check (per-link clearance against per-link
/// displacement bounds, bisecting where a bound does not certify) as an rrt motion validator: how
/// a user who has the collision crate validates edges. It checks against its own copy of the
/// problem's spheres; the planner's checker is not consulted. Counts the states it evaluates.
#[allow(dead_code)]
pub struct ArmMotion {
    pub arm: ArmValidity,
    pub states: u64,
    /// Time spent in the certified checks, s.
    pub seconds: f64,
}

#[allow(dead_code)]
impl ArmMotion {
    /// Motions that need more than `max_states` states to certify count as invalid.
    pub fn new(robot: Robot, spheres: &[Sphere], max_states: usize) -> Self {
        Self {
            arm: ArmValidity::with_max_states(robot, spheres, max_states),
            states: 0,
            seconds: 0.0,
        }
    }

    /// The collision crate's certified check, counted: (valid, certified fraction).
    fn certify(&mut self, from: &[f64], to: &[f64]) -> (bool, f64) {
        let a = &mut self.arm;
        let t = std::time::Instant::now();
        let check = a
            .checker
            .check_motion_certified(from, to, &a.spheres, &mut a.scratch);
        self.seconds += t.elapsed().as_secs_f64();
        match check {
            Ok(m) => {
                self.states += m.states_checked as u64;
                (m.is_valid(), m.certified_fraction)
            }
            Err(_) => (false, 0.0),
        }
    }
}

impl<S: veer_rrt::ConfigurationSpace + ?Sized> veer_rrt::MotionValidator<S> for ArmMotion {
    fn check_motion<V: StateValidityChecker + ?Sized>(
        &mut self,
        _space: &S,
        _checker: &mut V,
        from: &[f64],
        to: &[f64],
    ) -> bool {
        self.certify(from, to).0
    }

    /// The certified prefix of a rejected motion is free: its end is the last valid state.
    fn check_motion_last_valid<V: StateValidityChecker + ?Sized>(
        &mut self,
        _space: &S,
        _checker: &mut V,
        from: &[f64],
        to: &[f64],
        last_valid: &mut [f64],
    ) -> veer_rrt::LastValid {
        let (valid, fraction) = self.certify(from, to);
        // the collision crate's interpolation, so the state is the one it certified
        for ((o, a), b) in last_valid.iter_mut().zip(from).zip(to) {
            *o = a + (b - a) * fraction;
        }
        veer_rrt::LastValid { valid, fraction }
    }
}

/// Speed of the sweeping spheres of the space-time tests and bench, m/s.
pub const SWEEP_SPEED_MPS: f64 = 0.25;
/// Half the length of their sweep, m.
pub const HALF_SWEEP_M: f64 = 0.35;

/// Centre of sphere `i` at time `t`: a triangle wave along y through its static position, the two
/// spheres in opposite directions.
pub fn centre(base: &[f64; 3], i: usize, t: f64, phase: f64) -> [f64; 3] {
    let period = 4.0 * HALF_SWEEP_M / SWEEP_SPEED_MPS;
    let s = (t / period + phase + 0.5 * i as f64).rem_euclid(1.0);
    let u = if s < 0.5 { 2.0 * s } else { 2.0 - 2.0 * s }; // 0..1..0
    let sign = if i == 0 { 1.0 } else { -1.0 };
    [
        base[0],
        base[1] + sign * HALF_SWEEP_M * (2.0 * u - 1.0),
        base[2],
    ]
}

/// The spheres of `statics` at time `t`, each swept by [`centre`].
pub fn spheres_at(statics: &[Sphere], t: f64, phase: f64) -> Vec<Sphere> {
    statics
        .iter()
        .enumerate()
        .map(|(i, s)| Sphere {
            center_m: centre(&s.center_m, i, t, phase),
            radius_m: s.radius_m,
        })
        .collect()
}
