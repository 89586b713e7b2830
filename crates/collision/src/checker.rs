//! [`ArmChecker`]: FK plus collision queries from joint values, and motion validation.

use nalgebra::Isometry3;
use serde::{Deserialize, Serialize};
use veer_kinematics::{Lanes, PoseLanes, Robot};

use crate::model::{check_spheres, displacement_rates};
use crate::{
    AllowedCollisionMatrix, CollisionError, ModelOptions, Result, RobotCollisionModel,
    SelfCollision, Sphere,
};

/// The paper's collision margin δ (eq. 11), m.
pub const DEFAULT_MARGIN_M: f64 = 0.01;

/// Configuration of an [`ArmChecker`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CheckerConfig {
    /// A state collides with a sphere when their signed distance is below this, m (default 0.01, paper eq. 11).
    pub margin_m: f64,
    /// Also check self-collision between links not allowed by the matrix (default `true`).
    pub self_collision: bool,
    /// Two links self-collide when their signed distance is below this, m (default 0.001:
    /// PyBullet's hull margin, so that the fitted hulls decide as its meshes do).
    pub self_margin_m: f64,
    /// Most states the certified motion check evaluates before giving up as
    /// [`MotionStatus::Undecided`] (default 10,000).
    pub max_certified_states: usize,
    /// How the collision model is built from the URDF.
    pub model: ModelOptions,
}

impl Default for CheckerConfig {
    fn default() -> Self {
        Self {
            margin_m: DEFAULT_MARGIN_M,
            self_collision: true,
            self_margin_m: 0.001,
            max_certified_states: 10_000,
            model: ModelOptions::default(),
        }
    }
}

/// Per-thread buffers for [`ArmChecker`] queries, so that no query allocates once warmed up.
#[derive(Debug, Clone, Default)]
pub struct Scratch {
    poses: Vec<Isometry3<f64>>,
    q: Vec<f64>,
    values: Vec<f64>,
    stack: Vec<(f64, usize, f64, usize)>,
    /// Rates of the constraints of the motion being checked, and their inverses.
    rates: Vec<f64>,
    inverse_rates: Vec<f64>,
    /// Per lane of a batch of states, which constraints (links, then pairs) it evaluates.
    lane_need: Vec<bool>,
    /// Joint values and link poses of a batch of states.
    lane_q: Vec<Lanes<LANES>>,
    lane_poses: Vec<PoseLanes<LANES>>,
    end: EndState,
}

/// The end state of the last motion [`ArmChecker::check_motion_certified`] accepted, with its
/// clearances: a tree grown by steps starts its next motion there, and need not evaluate it again.
#[derive(Debug, Clone, Default)]
struct EndState {
    /// [`ArmChecker`]'s identity (0: empty).
    checker: u64,
    q: Vec<f64>,
    spheres: Vec<Sphere>,
    values: Vec<f64>,
}

impl EndState {
    fn matches(&self, checker: u64, q: &[f64], spheres: &[Sphere]) -> bool {
        self.checker == checker && self.q == q && self.spheres == spheres
    }

    fn set(&mut self, checker: u64, q: &[f64], spheres: &[Sphere], values: &[f64]) {
        self.checker = checker;
        self.q.clear();
        self.q.extend_from_slice(q);
        self.spheres.clear();
        self.spheres.extend_from_slice(spheres);
        self.values.clear();
        self.values.extend_from_slice(values);
    }
}

/// States the certified motion check evaluates at once, on vector lanes.
const LANES: usize = 4;

/// Identities of checkers (geometry, configuration and pairs), for [`EndState`].
static NEXT_CHECKER_ID: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);

impl Scratch {
    /// The link poses of the last state evaluated (world_from_link).
    pub fn poses(&self) -> &[Isometry3<f64>] {
        &self.poses
    }
}

/// Outcome of a motion check.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum MotionStatus {
    /// The segment is free (certified, or at every checked state for the discrete check).
    Valid,
    /// A checked state on the segment collides.
    Invalid,
    /// The certified check ran out of its state budget (clearance too small to certify); treat as invalid.
    Undecided,
}

/// Result of checking the straight joint-space segment between two states.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionCheck {
    /// Valid, invalid or undecided.
    pub status: MotionStatus,
    /// Where a colliding state was found, as a fraction of the segment in [0, 1] (`None` unless invalid).
    pub collision_fraction: Option<f64>,
    /// For the certified check: `[0, certified_fraction]` is certified free (1 when valid).
    /// For the discrete check: 1 when valid, else 0.
    pub certified_fraction: f64,
    /// Number of states evaluated.
    pub states_checked: usize,
}

impl MotionCheck {
    /// Whether the motion is accepted.
    pub fn is_valid(&self) -> bool {
        self.status == MotionStatus::Valid
    }
}

/// A robot with its collision model, allowed-collision matrix and configuration: validity and
/// motion checks straight from joint values. `Send + Sync`; use one [`Scratch`] per thread.
///
/// # The certified motion bound
///
/// For a joint step `Δq`, every point `x` of link `l` moves by at most
/// `B_l(Δq) = Σ_j r_{j,l} |m_j Δq_{v(j)}|` over the joints `j` on the chain from the root to `l`,
/// where `v(j)` is the joint's variable, `m_j` its mimic multiplier (1 otherwise), `r_{j,l} = 1`
/// for a prismatic joint, and for a revolute joint `r_{j,l}` bounds the distance of any point of
/// `l` from joint `j`'s axis in every configuration: for the first movable joint above the link
/// (rigidly attached to it) the exact largest distance of its shapes from the axis; above that,
/// `|o_⊥| + R`, with `o_⊥` the offset from `j`'s axis of the origin of the next movable joint
/// below (fixed in `j`'s frame) and `R` a bound on the distance of the link's points from that
/// origin (its shapes' reach, plus the joint offsets and prismatic extensions in between); never
/// more than `R + |o|`, the distance from `j`'s origin. The bound holds at every point of a
/// straight joint-space segment, so along `q(s) = q0 + s (q1 - q0)` the arm-sphere signed
/// distance of link `l` changes by at most `M_l |s - s'|` with `M_l = B_l(q1 - q0)`, and a link
/// pair's distance by at most `(M_a + M_b) |s - s'|`.
///
/// An interval `[s_a, s_b]` whose end states have clearances (distance minus margin)
/// `c_a, c_b > 0` is free when `M (s_b - s_a) < c_a + c_b` for every link and pair. Otherwise it
/// is split inside the part neither end covers (`c_a / M` from one end, `c_b / M` from the
/// other), and the new state evaluates only the links and pairs not yet certified on the interval
/// (the others cannot fail inside it), with FK up to the deepest of them. Up to four intervals
/// (the leftmost open ones) are split at a time, their new states evaluated together on vector
/// lanes; a collision found in one of them ends the check once the intervals before it are
/// settled, so the certified prefix of a rejected motion is not cut short by the states
/// evaluated beside it. The end states are evaluated in one batch with the states at a third
/// and two thirds.
#[derive(Debug, Clone)]
pub struct ArmChecker {
    robot: Robot,
    model: RobotCollisionModel,
    acm: AllowedCollisionMatrix,
    config: CheckerConfig,
    pairs: Vec<(usize, usize)>,
    /// rates[l * dof + v]: displacement bound of link l per unit of variable v.
    rates: Vec<f64>,
    /// Changes with the checked pairs (see [`EndState`]).
    id: u64,
}

fn check_param(name: &'static str, value: f64, ok: bool, reason: &'static str) -> Result<()> {
    if ok && value.is_finite() {
        Ok(())
    } else {
        Err(CollisionError::InvalidParameter {
            name,
            value,
            reason,
        })
    }
}

impl ArmChecker {
    /// Builds the collision model from the robot's URDF with `config.model`
    /// ([`RobotCollisionModel::from_robot_with`]); joint-adjacent links may touch, and on the
    /// built-in iiwa's fitted hulls also the pairs its derived matrix allows
    /// ([`AllowedCollisionMatrix::kuka_iiwa`]).
    pub fn new(robot: Robot, config: CheckerConfig) -> Result<Self> {
        let model = RobotCollisionModel::from_robot_with(&robot, &config.model)?;
        let acm = if model.uses_builtin_hulls() {
            AllowedCollisionMatrix::kuka_iiwa(&robot, &model)?
        } else {
            AllowedCollisionMatrix::adjacent(&robot)
        };
        Self::with_model(robot, model, acm, config)
    }

    /// A checker on a model and matrix of the caller's (for example built on their own
    /// [`crate::HullSet`] and [`crate::DerivedAcm`]); `config.model` is not used. Both must
    /// have one entry per robot link.
    pub fn with_model(
        robot: Robot,
        model: RobotCollisionModel,
        acm: AllowedCollisionMatrix,
        config: CheckerConfig,
    ) -> Result<Self> {
        check_param("margin_m", config.margin_m, true, "must be finite")?;
        check_param(
            "self_margin_m",
            config.self_margin_m,
            true,
            "must be finite",
        )?;
        if model.num_links() != robot.num_links() {
            return Err(CollisionError::WrongLength {
                what: "collision model links",
                expected: robot.num_links(),
                got: model.num_links(),
            });
        }
        model.check_acm(&acm)?;
        let rates = displacement_rates(&robot, &model);
        let mut me = Self {
            robot,
            model,
            acm,
            config,
            pairs: Vec::new(),
            rates,
            id: 0,
        };
        me.update_pairs();
        Ok(me)
    }

    /// The built-in KUKA iiwa with the default configuration.
    pub fn kuka_iiwa() -> Self {
        #[allow(clippy::expect_used)]
        Self::new(Robot::kuka_iiwa(), CheckerConfig::default())
            .expect("the built-in iiwa has a valid collision model")
    }

    fn update_pairs(&mut self) {
        self.id = NEXT_CHECKER_ID.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let act = self.model.active_links();
        self.pairs.clear();
        for (i, &a) in act.iter().enumerate() {
            for &b in &act[i + 1..] {
                if !self.acm.is_allowed(a, b) {
                    self.pairs.push((a, b));
                }
            }
        }
    }

    /// The robot.
    pub fn robot(&self) -> &Robot {
        &self.robot
    }

    /// The collision model.
    pub fn model(&self) -> &RobotCollisionModel {
        &self.model
    }

    /// The configuration.
    pub fn config(&self) -> &CheckerConfig {
        &self.config
    }

    /// The allowed-collision matrix.
    pub fn acm(&self) -> &AllowedCollisionMatrix {
        &self.acm
    }

    /// Replaces the allowed-collision matrix.
    pub fn set_acm(&mut self, acm: AllowedCollisionMatrix) -> Result<()> {
        self.model.check_acm(&acm)?;
        self.acm = acm;
        self.update_pairs();
        Ok(())
    }

    /// Allows contact between two links by name.
    pub fn allow(&mut self, a: &str, b: &str) -> Result<()> {
        self.acm.allow(&self.model, a, b)?;
        self.update_pairs();
        Ok(())
    }

    /// Link pairs checked for self-collision.
    pub fn self_collision_pairs(&self) -> &[(usize, usize)] {
        &self.pairs
    }

    /// Bound on how far any point of link `link` moves for the joint step `dq` (m); see the type's docs.
    pub fn displacement_bound_m(&self, link: usize, dq: &[f64]) -> Result<f64> {
        self.robot.check_q(dq)?;
        if link >= self.model.num_links() {
            return Err(CollisionError::LinkOutOfRange {
                index: link,
                num_links: self.model.num_links(),
            });
        }
        let dof = self.robot.dof();
        Ok(self.rates[link * dof..(link + 1) * dof]
            .iter()
            .zip(dq)
            .map(|(r, d)| r * d.abs())
            .sum())
    }

    /// New buffers for this checker's queries.
    pub fn scratch(&self) -> Scratch {
        Scratch {
            poses: vec![Isometry3::identity(); self.robot.num_links()],
            q: vec![0.0; self.robot.dof()],
            values: Vec::new(),
            stack: Vec::new(),
            rates: Vec::new(),
            inverse_rates: Vec::new(),
            lane_need: Vec::new(),
            lane_q: Vec::new(),
            lane_poses: Vec::new(),
            end: EndState::default(),
        }
    }

    fn fk(&self, q: &[f64], scratch: &mut Scratch) -> Result<()> {
        self.robot.check_q(q)?;
        if scratch.poses.len() != self.robot.num_links() {
            scratch
                .poses
                .resize(self.robot.num_links(), Isometry3::identity());
        }
        self.robot.fk_unchecked(q, &mut scratch.poses);
        Ok(())
    }

    /// FK, then the minimum signed distance between the arm and any sphere, m.
    pub fn min_signed_distance(
        &self,
        q: &[f64],
        spheres: &[Sphere],
        scratch: &mut Scratch,
    ) -> Result<f64> {
        check_spheres(spheres)?;
        self.fk(q, scratch)?;
        Ok(self
            .model
            .min_signed_distance_unchecked(&scratch.poses, spheres))
    }

    /// FK, then for each sphere the minimum signed distance to the arm, into `out` (m).
    pub fn per_sphere_min_signed_distance(
        &self,
        q: &[f64],
        spheres: &[Sphere],
        scratch: &mut Scratch,
        out: &mut [f64],
    ) -> Result<()> {
        check_spheres(spheres)?;
        if out.len() != spheres.len() {
            return Err(CollisionError::WrongLength {
                what: "out",
                expected: spheres.len(),
                got: out.len(),
            });
        }
        self.fk(q, scratch)?;
        self.model
            .per_sphere_min_signed_distance_unchecked(&scratch.poses, spheres, out);
        Ok(())
    }

    /// FK, then the nearest self-collision pair (checked pairs only), if any pair is checked.
    pub fn min_self_distance(
        &self,
        q: &[f64],
        scratch: &mut Scratch,
    ) -> Result<Option<SelfCollision>> {
        self.fk(q, scratch)?;
        self.model
            .min_self_distance_unchecked(&scratch.poses, &self.acm)
    }

    /// Whether the state is free: every sphere at least `margin_m` away (paper eq. 11) and, when
    /// enabled, no checked link pair closer than `self_margin_m`.
    pub fn is_valid(&self, q: &[f64], spheres: &[Sphere], scratch: &mut Scratch) -> Result<bool> {
        check_spheres(spheres)?;
        self.fk(q, scratch)?;
        self.valid_at_poses(&scratch.poses, spheres)
    }

    fn valid_at_poses(&self, poses: &[Isometry3<f64>], spheres: &[Sphere]) -> Result<bool> {
        if self.model.min_signed_distance_unchecked(poses, spheres) < self.config.margin_m {
            return Ok(false);
        }
        if self.config.self_collision
            && self
                .model
                .self_collision_unchecked(poses, &self.acm, self.config.self_margin_m)?
                .is_some()
        {
            return Ok(false);
        }
        Ok(true)
    }

    /// Clearance of the state: the minimum signed distance to the spheres minus `margin_m`, and
    /// (when enabled) the minimum self distance minus `self_margin_m`, whichever is smaller (m).
    /// Positive means valid.
    pub fn clearance(&self, q: &[f64], spheres: &[Sphere], scratch: &mut Scratch) -> Result<f64> {
        check_spheres(spheres)?;
        self.fk(q, scratch)?;
        let mut c = self
            .model
            .min_signed_distance_unchecked(&scratch.poses, spheres)
            - self.config.margin_m;
        if self.config.self_collision
            && let Some(s) = self
                .model
                .min_self_distance_unchecked(&scratch.poses, &self.acm)?
        {
            c = c.min(s.signed_distance_m - self.config.self_margin_m);
        }
        Ok(c)
    }

    fn check_segment(&self, q0: &[f64], q1: &[f64], spheres: &[Sphere]) -> Result<()> {
        self.robot.check_q(q0)?;
        self.robot.check_q(q1)?;
        check_spheres(spheres)
    }

    fn interpolate(q0: &[f64], q1: &[f64], s: f64, out: &mut Vec<f64>) {
        out.clear();
        out.extend(q0.iter().zip(q1).map(|(a, b)| a + (b - a) * s));
    }

    /// Validates the straight joint-space segment `q0 -> q1` at an explicit resolution, as OMPL's
    /// discrete motion validator: the end state first, then intermediate states in bisection order,
    /// with `n = ceil(max_j |q1_j - q0_j| / resolution_rad)` equal steps (so no two neighbouring
    /// checked states differ by more than `resolution_rad` in any joint). The start state is assumed
    /// valid (as in OMPL). Obstacles thinner than what the arm sweeps in one step can be missed:
    /// use [`Self::check_motion_certified`] when that matters.
    pub fn check_motion_discrete(
        &self,
        q0: &[f64],
        q1: &[f64],
        spheres: &[Sphere],
        resolution_rad: f64,
        scratch: &mut Scratch,
    ) -> Result<MotionCheck> {
        check_param(
            "resolution_rad",
            resolution_rad,
            resolution_rad > 0.0,
            "must be finite and > 0",
        )?;
        self.check_segment(q0, q1, spheres)?;
        let max_step = q0
            .iter()
            .zip(q1)
            .map(|(a, b)| (b - a).abs())
            .fold(0.0, f64::max);
        let steps = (max_step / resolution_rad).ceil();
        if steps > 1.0e8 {
            return Err(CollisionError::InvalidParameter {
                name: "resolution_rad",
                value: resolution_rad,
                reason: "gives more than 1e8 states on this segment",
            });
        }
        let n = (steps as usize).max(1);
        let mut checked = 0;
        let mut q = std::mem::take(&mut scratch.q);
        let check_at = |i: usize, scratch: &mut Scratch, q: &mut Vec<f64>| -> Result<bool> {
            Self::interpolate(q0, q1, i as f64 / n as f64, q);
            self.robot.fk_unchecked(q, &mut scratch.poses);
            self.valid_at_poses(&scratch.poses, spheres)
        };
        if scratch.poses.len() != self.robot.num_links() {
            scratch
                .poses
                .resize(self.robot.num_links(), Isometry3::identity());
        }
        checked += 1;
        let mut result = if check_at(n, scratch, &mut q)? {
            None
        } else {
            Some(1.0)
        };
        if result.is_none() && n > 1 {
            // Bisection order over the interior indices 1..n-1 (OMPL's queue of intervals).
            let mut queue = std::collections::VecDeque::new();
            queue.push_back((1usize, n - 1));
            while let Some((lo, hi)) = queue.pop_front() {
                let mid = (lo + hi) / 2;
                checked += 1;
                if !check_at(mid, scratch, &mut q)? {
                    result = Some(mid as f64 / n as f64);
                    break;
                }
                if lo < mid {
                    queue.push_back((lo, mid - 1));
                }
                if mid < hi {
                    queue.push_back((mid + 1, hi));
                }
            }
        }
        scratch.q = q;
        Ok(match result {
            None => MotionCheck {
                status: MotionStatus::Valid,
                collision_fraction: None,
                certified_fraction: 1.0,
                states_checked: checked,
            },
            Some(f) => MotionCheck {
                status: MotionStatus::Invalid,
                collision_fraction: Some(f),
                certified_fraction: 0.0,
                states_checked: checked,
            },
        })
    }

    /// Evaluates `n <= LANES` states `q(s[k])` at once (lanes `n..` repeat the last), each the
    /// constraints marked in its row of `scratch.lane_need` (links, then pairs; the others get
    /// `+inf`: they are certified around the state already), with FK up to the deepest link
    /// needed. The clearances (distance minus margin) go into new arena slots, `bases`.
    /// `Err(k)`: state `k` is the first invalid one.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn eval_lanes(
        &self,
        q0: &[f64],
        q1: &[f64],
        s: &[f64; LANES],
        n: usize,
        spheres: &[Sphere],
        scratch: &mut Scratch,
        bases: &mut [usize; LANES],
    ) -> Result<std::result::Result<(), usize>> {
        let nl = self.model.num_links();
        let np = self.num_pairs();
        let nk = nl + np;
        let need = &scratch.lane_need[..n * nk];
        let needed = |k: usize| (0..n).any(|lane| need[lane * nk + k]);
        let mut deepest = (0..nl).rev().find(|&l| needed(l)).unwrap_or(0);
        for (k, &(a, b)) in self.pairs[..np].iter().enumerate() {
            if needed(nl + k) {
                deepest = deepest.max(a).max(b);
            }
        }
        scratch.lane_q.clear();
        scratch
            .lane_q
            .extend(q0.iter().zip(q1).map(|(a, b)| s.map(|s| a + (b - a) * s)));
        scratch.lane_poses.resize(nl, PoseLanes::IDENTITY);
        self.robot
            .fk_lanes_unchecked(&scratch.lane_q, &mut scratch.lane_poses, deepest + 1);
        for b in bases[..n].iter_mut() {
            *b = scratch.values.len();
            scratch.values.resize(*b + nk, f64::INFINITY);
        }
        let margin = self.config.margin_m;
        for l in 0..nl {
            if !needed(l) {
                continue;
            }
            let d = self
                .model
                .link_min_lanes(&scratch.lane_poses[l], l, spheres);
            for lane in 0..n {
                if scratch.lane_need[lane * nk + l] {
                    scratch.values[bases[lane] + l] = d[lane] - margin;
                }
            }
        }
        if np > 0 && (nl..nk).any(needed) {
            for (lane, &base) in bases[..n].iter().enumerate() {
                for (p, pl) in scratch.poses[..=deepest]
                    .iter_mut()
                    .zip(&scratch.lane_poses)
                {
                    *p = pl.lane(lane);
                }
                for (k, &(a, b)) in self.pairs.iter().enumerate() {
                    if scratch.lane_need[lane * nk + nl + k] {
                        let d = self.model.link_pair_lower_or_exact(&scratch.poses, a, b)?
                            - self.config.self_margin_m;
                        scratch.values[base + nl + k] = d;
                    }
                }
            }
        }
        for (lane, b) in bases[..n].iter().enumerate() {
            if !scratch.values[*b..*b + nk].iter().all(|v| *v > 0.0) {
                return Ok(Err(lane));
            }
        }
        Ok(Ok(()))
    }

    /// Checked link pairs (0 without self-collision).
    fn num_pairs(&self) -> usize {
        if self.config.self_collision {
            self.pairs.len()
        } else {
            0
        }
    }

    /// Validates the straight joint-space segment `q0 -> q1` with certainty: accepted only when no
    /// point of the arm can come within `margin_m` of a sphere (nor, when enabled, two checked
    /// links within `self_margin_m` of each other) anywhere on the segment, using the clearance at
    /// checked states and the displacement bound documented on [`ArmChecker`]. Both end states
    /// are checked, except a start state that is the end state of the last motion accepted with
    /// this `scratch` (same checker and spheres): its clearances are reused (a tree grown in
    /// steps). Returns [`MotionStatus::Undecided`] after `max_certified_states` states.
    pub fn check_motion_certified(
        &self,
        q0: &[f64],
        q1: &[f64],
        spheres: &[Sphere],
        scratch: &mut Scratch,
    ) -> Result<MotionCheck> {
        self.check_segment(q0, q1, spheres)?;
        if scratch.poses.len() != self.robot.num_links() {
            scratch
                .poses
                .resize(self.robot.num_links(), Isometry3::identity());
        }
        let nl = self.model.num_links();
        let dof = self.robot.dof();
        let np = self.num_pairs();
        // Rates per unit of s of the links, then of the pairs, and their inverses.
        let mut rates = std::mem::take(&mut scratch.rates);
        rates.clear();
        rates.extend((0..nl).map(|l| {
            self.rates[l * dof..(l + 1) * dof]
                .iter()
                .zip(q0.iter().zip(q1))
                .map(|(k, (a, b))| k * (b - a).abs())
                .sum::<f64>()
        }));
        for &(a, b) in &self.pairs[..np] {
            rates.push(rates[a] + rates[b]);
        }
        let mut inverse = std::mem::take(&mut scratch.inverse_rates);
        inverse.clear();
        inverse.extend(rates.iter().map(|r| 1.0 / r));
        let result = self.certify(q0, q1, spheres, &rates, &inverse, scratch);
        scratch.rates = rates;
        scratch.inverse_rates = inverse;
        result
    }

    /// The bisection of [`Self::check_motion_certified`], with the constraints' rates (links,
    /// then pairs) and their inverses.
    fn certify(
        &self,
        q0: &[f64],
        q1: &[f64],
        spheres: &[Sphere],
        rates: &[f64],
        inverse: &[f64],
        scratch: &mut Scratch,
    ) -> Result<MotionCheck> {
        let nl = self.model.num_links();
        let np = self.num_pairs();
        let nk = nl + np;
        scratch.values.clear();
        scratch.stack.clear();
        scratch.lane_need.clear();
        scratch.lane_need.resize(LANES * nk, false);
        let invalid = |f: f64, certified: f64, states: usize| MotionCheck {
            status: MotionStatus::Invalid,
            collision_fraction: Some(f),
            certified_fraction: certified,
            states_checked: states,
        };
        // The end states: the start evaluates every constraint (unless it is the end of the last
        // motion accepted), the end only those that move. Two more lanes take the states at a
        // third and two thirds (a long motion needs states in between anyway), which split the
        // segment from the start.
        let reuse = scratch.end.matches(self.id, q0, spheres);
        let (third, two_thirds) = (1.0 / 3.0, 2.0 / 3.0);
        let (s, ends, n): ([f64; LANES], usize, usize) = if reuse {
            ([1.0, third, two_thirds, two_thirds], 1, 3)
        } else {
            ([0.0, 1.0, third, two_thirds], 2, 4)
        };
        for lane in 0..LANES {
            for (need, r) in scratch.lane_need[lane * nk..(lane + 1) * nk]
                .iter_mut()
                .zip(rates)
            {
                *need = (lane == 0 && !reuse) || *r > 0.0;
            }
        }
        let mut states = n;
        let mut bases = [0; LANES];
        let evaluated = on_wide_lanes(
            #[inline(always)]
            || self.eval_lanes(q0, q1, &s, n, spheres, scratch, &mut bases),
        )?;
        // the first invalid lane: the start, the end, or a state in between
        let mut collision: Option<f64> = None;
        let mut valid_between = n - ends;
        match evaluated {
            Err(0) if !reuse => return Ok(invalid(0.0, 0.0, states)),
            Err(k) if k < ends => return Ok(invalid(1.0, 0.0, states)),
            Err(k) => {
                collision = Some(s[k]);
                valid_between = k - ends;
            }
            Ok(()) => {}
        }
        let i0 = if reuse {
            let i0 = scratch.values.len();
            scratch.values.extend_from_slice(&scratch.end.values);
            i0
        } else {
            bases[0]
        };
        let i1 = bases[ends - 1];
        // The end takes the start's values of the constraints that do not move.
        for (k, r) in rates.iter().enumerate() {
            if *r <= 0.0 {
                scratch.values[i1 + k] = scratch.values[i0 + k];
            }
        }
        let mut certified = 0.0;
        // the intervals between the states, the leftmost on top; none past a collision
        let mut points = [(0.0, i0); LANES + 1];
        for k in 0..valid_between {
            points[k + 1] = (s[ends + k], bases[ends + k]);
        }
        let mut last = valid_between + 1;
        if collision.is_none() {
            points[last] = (1.0, i1);
            last += 1;
        }
        for w in points[..last].windows(2).rev() {
            scratch.stack.push((w[0].0, w[0].1, w[1].0, w[1].1));
        }
        // Up to LANES intervals at a time, leftmost first, each split by one new state; the new
        // states are evaluated together, on vector lanes.
        let mut batch = [(0.0, 0, 0.0, 0, 0.0); LANES];
        loop {
            let mut n = 0;
            while n < LANES {
                let Some((sa, ia, sb, ib)) = scratch.stack.pop() else {
                    break;
                };
                if collision.is_some_and(|f| sa >= f) {
                    // this and the rest of the stack lie past the collision
                    scratch.stack.clear();
                    break;
                }
                let ds = sb - sa;
                let vals = &scratch.values;
                // Each end's clearance covers clearance / rate of the interval; where the two
                // coverages leave a gap for some constraint, the interval is split in that gap,
                // and the new state evaluates those constraints only.
                let need = &mut scratch.lane_need[n * nk..(n + 1) * nk];
                let (va, vb) = (&vals[ia..ia + nk], &vals[ib..ib + nk]);
                match uncovered(rates, inverse, va, vb, ds, need) {
                    // all of [0, sb] is certified when this is the leftmost open interval
                    None if n == 0 => certified = sb,
                    None => {}
                    Some((from, to)) => {
                        // The middle of the gap, kept off the ends so that both parts shrink.
                        let sm = sa + (0.5 * (from + to)).clamp(0.125 * ds, 0.875 * ds);
                        batch[n] = (sa, ia, sb, ib, sm);
                        n += 1;
                    }
                }
            }
            if n == 0 {
                break;
            }
            let room = self.config.max_certified_states.saturating_sub(states);
            if let (0, Some(f)) = (room, collision) {
                return Ok(invalid(f, certified, states));
            }
            if room == 0 {
                return Ok(MotionCheck {
                    status: MotionStatus::Undecided,
                    collision_fraction: None,
                    certified_fraction: certified,
                    states_checked: states,
                });
            }
            if n > room {
                for &(sa, ia, sb, ib, _) in batch[room..n].iter().rev() {
                    scratch.stack.push((sa, ia, sb, ib));
                }
                n = room;
            }
            states += n;
            let mut bases = [0; LANES];
            let s: [f64; LANES] = std::array::from_fn(|k| batch[k.min(n - 1)].4);
            let evaluated = on_wide_lanes(
                #[inline(always)]
                || self.eval_lanes(q0, q1, &s, n, spheres, scratch, &mut bases),
            );
            if let Err(k) = evaluated? {
                if k == 0 {
                    return Ok(invalid(s[0], certified, states));
                }
                // go on with the intervals before the collision only
                collision = Some(s[k]);
                n = k;
            }
            // Left halves popped first, so the certified prefix grows from s = 0.
            for (&(sa, ia, sb, ib, sm), &im) in batch[..n].iter().zip(&bases).rev() {
                scratch.stack.push((sm, im, sb, ib));
                scratch.stack.push((sa, ia, sm, im));
            }
        }
        if let Some(f) = collision {
            return Ok(invalid(f, certified, states));
        }
        scratch
            .end
            .set(self.id, q1, spheres, &scratch.values[i1..i1 + nl + np]);
        Ok(MotionCheck {
            status: MotionStatus::Valid,
            collision_fraction: None,
            certified_fraction: 1.0,
            states_checked: states,
        })
    }
}

/// The part of an interval of length `ds` that its ends leave uncovered, as offsets from its
/// start (see [`ArmChecker`]): a constraint with values `va[k]`, `vb[k]` at the ends that changes
/// by at most `rates[k]` (`1 / inverse[k]`) per unit of s is covered for `va[k] / rates[k]` from
/// one end and `vb[k] / rates[k]` from the other. Marks in `need` the constraints that leave a
/// gap; `None` when none does (the interval is free).
#[inline]
fn uncovered(
    rates: &[f64],
    inverse: &[f64],
    va: &[f64],
    vb: &[f64],
    ds: f64,
    need: &mut [bool],
) -> Option<(f64, f64)> {
    let (mut from, mut to, mut any) = (f64::INFINITY, f64::NEG_INFINITY, false);
    let constraints = rates.iter().zip(inverse).zip(va.iter().zip(vb));
    for (need, ((&rate, &inverse), (&a, &b))) in need.iter_mut().zip(constraints) {
        // selects, not early exits: every constraint is marked
        let open = rate * ds >= a + b;
        *need = open;
        any |= open;
        let (f, t) = (a * inverse, ds - b * inverse);
        from = if open { from.min(f) } else { from };
        to = if open { to.max(t) } else { to };
    }
    any.then_some((from, to))
}

/// Runs `f` compiled for AVX2 where the CPU has it (the closure is inlined into a function with
/// that target feature), else as built: the lanes of [`ArmChecker::eval_lanes`] then fill 256-bit
/// registers. The arithmetic is the same (Rust never fuses float operations), so are the bits.
#[allow(unsafe_code)]
#[inline(always)]
fn on_wide_lanes<R>(f: impl FnOnce() -> R) -> R {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2, checked just above.
        return unsafe { avx2(f) };
    }
    f()
}

#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
#[target_feature(enable = "avx2")]
unsafe fn avx2<R>(f: impl FnOnce() -> R) -> R {
    f()
}
