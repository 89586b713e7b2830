//! The planners: goal-biased [`Rrt`] and bidirectional [`RrtConnect`].

use std::time::Instant;

use rand::Rng;

use crate::error::{Budget, Error, Result, StateIssue, check_dim, positive, unit_interval};
use crate::nn::{AutoNearest, KdTree, LinearScan, NearestNeighbors};
use crate::path::Path;
use crate::space::ConfigurationSpace;
use crate::stats::PlannerStats;
use crate::validity::{Counting, LastValid, MotionValidator, StateValidityChecker};

/// Which nearest-neighbour structure the trees use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NearestNeighborKind {
    /// A linear scan.
    Linear,
    /// A kd-tree.
    KdTree,
    /// A linear scan that becomes a kd-tree at [`crate::nn::DEFAULT_KD_THRESHOLD`] vertices.
    #[default]
    Auto,
}

/// Settings shared by [`Rrt`] and [`RrtConnect`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlannerConfig {
    /// Longest edge added by one extension, in the space's distance units (rad for a joint space).
    /// Must be > 0. Default 0.5.
    pub range: f64,
    /// Probability of sampling the goal instead of a uniform state, in `[0, 1]` ([`Rrt`] only;
    /// [`RrtConnect`] grows a tree from the goal instead). Default 0.05.
    pub goal_bias: f64,
    /// Most iterations (samples) before giving up with [`Error::Timeout`]. Default 100,000.
    pub max_iterations: u64,
    /// Most wall time before giving up with [`Error::Timeout`], in seconds; may be infinite.
    /// Default 10.
    pub max_time_s: f64,
    /// Nearest-neighbour structure. Default [`NearestNeighborKind::Auto`].
    pub nearest: NearestNeighborKind,
    /// When an edge is rejected, advance the tree to the last valid state the motion validator
    /// reports ([`MotionValidator::check_motion_last_valid`]) if that is at least
    /// [`MIN_ADVANCE`] of the edge ([`RrtConnect`]'s connection stops there: the straight way
    /// on is blocked). Pays off with long `range`s and a validator that reports a certified
    /// prefix at no extra cost (the collision crate's certified check). Default false.
    pub advance_to_last_valid: bool,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        Self {
            range: 0.5,
            goal_bias: 0.05,
            max_iterations: 100_000,
            max_time_s: 10.0,
            nearest: NearestNeighborKind::Auto,
            advance_to_last_valid: false,
        }
    }
}

impl PlannerConfig {
    /// Checks every field.
    ///
    /// Errors: [`Error::InvalidConfig`] naming the first bad field.
    pub fn validate(&self) -> Result<()> {
        positive("range", self.range)?;
        unit_interval("goal_bias", self.goal_bias)?;
        if self.max_time_s.is_nan() || self.max_time_s <= 0.0 {
            return Err(Error::InvalidConfig {
                field: "max_time_s",
                value: self.max_time_s,
                reason: "must be > 0",
            });
        }
        if self.max_iterations == 0 {
            return Err(Error::InvalidConfig {
                field: "max_iterations",
                value: 0.0,
                reason: "must be >= 1",
            });
        }
        Ok(())
    }
}

/// How good a solution is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SolveStatus {
    /// The path reaches the goal exactly.
    Exact,
}

/// A solved query: the path from start to goal (both included), its status and what it cost.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Solution {
    /// States from start to goal; every segment was accepted by the motion validator.
    pub path: Path,
    /// Exact or approximate.
    pub status: SolveStatus,
    /// Counters of the query.
    pub stats: PlannerStats,
}

#[derive(Debug, Clone)]
enum AnyNearest {
    Linear(LinearScan),
    KdTree(KdTree),
    Auto(AutoNearest),
}

impl AnyNearest {
    fn new(kind: NearestNeighborKind) -> Self {
        match kind {
            NearestNeighborKind::Linear => Self::Linear(LinearScan::new()),
            NearestNeighborKind::KdTree => Self::KdTree(KdTree::new()),
            NearestNeighborKind::Auto => Self::Auto(AutoNearest::default()),
        }
    }
}

const NO_PARENT: u32 = u32::MAX;

/// A tree of states in flat storage, with parent links and a nearest-neighbour index.
#[derive(Debug, Clone)]
pub(crate) struct Tree {
    d: usize,
    states: Vec<f64>,
    parents: Vec<u32>,
    nn: AnyNearest,
}

impl Tree {
    pub(crate) fn new(kind: NearestNeighborKind) -> Self {
        Self {
            d: 0,
            states: Vec::new(),
            parents: Vec::new(),
            nn: AnyNearest::new(kind),
        }
    }

    pub(crate) fn reset(&mut self, d: usize) {
        self.d = d;
        self.states.clear();
        self.parents.clear();
        match &mut self.nn {
            AnyNearest::Linear(n) => n.clear(),
            AnyNearest::KdTree(n) => n.clear(),
            AnyNearest::Auto(n) => n.clear(),
        }
    }

    pub(crate) fn len(&self) -> usize {
        self.parents.len()
    }

    #[inline]
    pub(crate) fn state(&self, i: usize) -> &[f64] {
        &self.states[i * self.d..(i + 1) * self.d]
    }

    pub(crate) fn add<S: ConfigurationSpace + ?Sized>(
        &mut self,
        space: &S,
        state: &[f64],
        parent: Option<usize>,
    ) -> usize {
        let i = self.parents.len();
        self.states.extend_from_slice(state);
        self.parents.push(parent.map_or(NO_PARENT, |p| p as u32));
        match &mut self.nn {
            AnyNearest::Linear(n) => n.insert(space, &self.states, i),
            AnyNearest::KdTree(n) => n.insert(space, &self.states, i),
            AnyNearest::Auto(n) => n.insert(space, &self.states, i),
        }
        i
    }

    #[inline]
    pub(crate) fn nearest<S: ConfigurationSpace + ?Sized>(
        &mut self,
        space: &S,
        query: &[f64],
    ) -> (usize, f64) {
        let r = match &mut self.nn {
            AnyNearest::Linear(n) => n.nearest(space, &self.states, query),
            AnyNearest::KdTree(n) => n.nearest(space, &self.states, query),
            AnyNearest::Auto(n) => n.nearest(space, &self.states, query),
        };
        r.unwrap_or((0, f64::INFINITY))
    }

    /// Appends the states from vertex `i` up to the root (in that order) to `out`.
    pub(crate) fn push_to_root(&self, mut i: usize, out: &mut Vec<f64>) {
        loop {
            out.extend_from_slice(self.state(i));
            let p = self.parents[i];
            if p == NO_PARENT {
                break;
            }
            i = p as usize;
        }
    }

    /// Parent of vertex `i`.
    pub(crate) fn parent(&self, i: usize) -> Option<usize> {
        let p = self.parents[i];
        (p != NO_PARENT).then_some(p as usize)
    }
}

/// Checks a start or goal state: dimension, finiteness, bounds, validity.
pub(crate) fn check_endpoint<S, V>(
    space: &S,
    checker: &mut V,
    state: &[f64],
    what: &'static str,
    err: fn(StateIssue) -> Error,
) -> Result<()>
where
    S: ConfigurationSpace + ?Sized,
    V: StateValidityChecker + ?Sized,
{
    check_dim(what, space.dimension(), state.len())?;
    if state.iter().any(|x| !x.is_finite()) {
        return Err(err(StateIssue::NonFinite));
    }
    if !space.satisfies_bounds(state) {
        return Err(err(StateIssue::OutOfBounds));
    }
    if !checker.is_valid(state) {
        return Err(err(StateIssue::Invalid));
    }
    Ok(())
}

/// The outcome of growing a tree by one step.
enum Extend {
    Trapped,
    Advanced(usize),
    /// Advanced to the last valid state of a rejected edge: the rest of the way to the target
    /// is known to be blocked.
    Blocked(usize),
    Reached(usize),
}

/// Shared per-query plumbing: the counting checker, counters, the clock.
struct Query<'a, V: ?Sized> {
    checker: Counting<'a, V>,
    motion_checks: u64,
    started: Instant,
    max_time_s: f64,
}

impl<V: StateValidityChecker + ?Sized> Query<'_, V> {
    fn out_of_time(&self, iteration: u64) -> bool {
        iteration.is_multiple_of(16)
            && self.max_time_s.is_finite()
            && self.started.elapsed().as_secs_f64() > self.max_time_s
    }

    fn stats(&self, iterations: u64, start_tree: usize, goal_tree: usize) -> PlannerStats {
        PlannerStats {
            iterations,
            start_tree_size: start_tree,
            goal_tree_size: goal_tree,
            validity_checks: self.checker.count,
            motion_checks: self.motion_checks,
            elapsed_s: self.started.elapsed().as_secs_f64(),
        }
    }
}

/// Grows `tree` from vertex `near` (at distance `dist` from `target`) by at most `range` towards
/// `target`, validating the edge. With `advance`, when the edge is not valid as a whole but the
/// motion validator reports a valid prefix of at least [`MIN_ADVANCE`] of it, the tree advances to
/// the last valid state (the edge to it is validated). `scratch` holds two states.
#[allow(clippy::too_many_arguments)]
fn extend_from<S, V, M>(
    tree: &mut Tree,
    space: &S,
    q: &mut Query<'_, V>,
    motion: &mut M,
    near: usize,
    dist: f64,
    target: &[f64],
    range: f64,
    advance: bool,
    scratch: &mut [f64],
) -> Extend
where
    S: ConfigurationSpace + ?Sized,
    V: StateValidityChecker + ?Sized,
    M: MotionValidator<S>,
{
    if dist <= 0.0 {
        return Extend::Reached(near);
    }
    let reached = dist <= range;
    let near_state = tree.state(near);
    let (step, last_valid) = scratch.split_at_mut(space.dimension());
    let new: &[f64] = if reached {
        target
    } else {
        space.interpolate(near_state, target, range / dist, step);
        step
    };
    q.motion_checks += 1;
    let lv = if advance {
        motion.check_motion_last_valid(space, &mut q.checker, near_state, new, last_valid)
    } else {
        let valid = motion.check_motion(space, &mut q.checker, near_state, new);
        LastValid {
            valid,
            fraction: 0.0,
        }
    };
    if lv.valid {
        let i = tree.add(space, new, Some(near));
        return if reached {
            Extend::Reached(i)
        } else {
            Extend::Advanced(i)
        };
    }
    if lv.fraction >= MIN_ADVANCE {
        return Extend::Blocked(tree.add(space, last_valid, Some(near)));
    }
    Extend::Trapped
}

/// Smallest valid prefix of a rejected edge, as a fraction of it, that the tree advances to.
pub const MIN_ADVANCE: f64 = 0.05;

/// RRT with goal bias (LaValle 1998): one tree from the start; each iteration samples the goal with
/// probability `goal_bias` (else a uniform state), extends the nearest vertex by at most `range`
/// towards it, and, when the new vertex is within `range` of the goal, tries the edge to the goal.
///
/// Holds its trees between queries, so repeated queries do not allocate again.
#[derive(Debug, Clone)]
pub struct Rrt {
    config: PlannerConfig,
    tree: Tree,
    sample: Vec<f64>,
    scratch: Vec<f64>,
}

impl Rrt {
    /// A planner with the given settings.
    ///
    /// Errors: [`Error::InvalidConfig`] for a bad field (such as `range <= 0`).
    pub fn new(config: PlannerConfig) -> Result<Self> {
        config.validate()?;
        Ok(Self {
            tree: Tree::new(config.nearest),
            config,
            sample: Vec::new(),
            scratch: Vec::new(),
        })
    }

    /// The settings.
    pub fn config(&self) -> &PlannerConfig {
        &self.config
    }

    /// Plans from `start` to `goal`.
    ///
    /// Errors: [`Error::InvalidStart`] / [`Error::InvalidGoal`] when an end state is not finite,
    /// out of bounds or invalid; [`Error::DimensionMismatch`]; [`Error::Timeout`] when a budget
    /// runs out.
    pub fn solve<S, V, M>(
        &mut self,
        space: &S,
        checker: &mut V,
        motion: &mut M,
        start: &[f64],
        goal: &[f64],
        rng: &mut impl Rng,
    ) -> Result<Solution>
    where
        S: ConfigurationSpace + ?Sized,
        V: StateValidityChecker + ?Sized,
        M: MotionValidator<S>,
    {
        let d = space.dimension();
        let mut q = Query {
            checker: Counting {
                inner: checker,
                count: 0,
            },
            motion_checks: 0,
            started: Instant::now(),
            max_time_s: self.config.max_time_s,
        };
        check_endpoint(space, &mut q.checker, start, "start", |issue| {
            Error::InvalidStart { issue }
        })?;
        check_endpoint(space, &mut q.checker, goal, "goal", |issue| {
            Error::InvalidGoal { issue }
        })?;
        let range = self.config.range;
        self.sample.resize(d, 0.0);
        self.scratch.resize(2 * d, 0.0);
        self.tree.reset(d);
        let tree = &mut self.tree;
        tree.add(space, start, None);
        if space.distance(start, goal) == 0.0 {
            let path = Path::from_flat(d, [start, goal].concat())?;
            return Ok(Solution {
                path,
                status: SolveStatus::Exact,
                stats: q.stats(0, 1, 0),
            });
        }
        let mut it = 0;
        while it < self.config.max_iterations {
            if q.out_of_time(it) {
                return Err(Error::Timeout {
                    budget: Budget::WallTime,
                    stats: Box::new(q.stats(it, tree.len(), 0)),
                });
            }
            it += 1;
            let target: &[f64] = if rng.random::<f64>() < self.config.goal_bias {
                goal
            } else {
                space.sample_uniform(rng, &mut self.sample);
                &self.sample
            };
            let (near, dist) = tree.nearest(space, target);
            let new = match extend_from(
                tree,
                space,
                &mut q,
                motion,
                near,
                dist,
                target,
                range,
                self.config.advance_to_last_valid,
                &mut self.scratch,
            ) {
                Extend::Trapped => continue,
                Extend::Advanced(i) | Extend::Blocked(i) | Extend::Reached(i) => i,
            };
            let dg = space.distance(tree.state(new), goal);
            let last = if dg == 0.0 {
                Some(new)
            } else if dg <= range {
                q.motion_checks += 1;
                if motion.check_motion(space, &mut q.checker, tree.state(new), goal) {
                    Some(tree.add(space, goal, Some(new)))
                } else {
                    None
                }
            } else {
                None
            };
            if let Some(last) = last {
                let mut flat = Vec::new();
                tree.push_to_root(last, &mut flat);
                let mut path = Path::from_flat(d, flat)?;
                path.reverse();
                return Ok(Solution {
                    path,
                    status: SolveStatus::Exact,
                    stats: q.stats(it, tree.len(), 0),
                });
            }
        }
        Err(Error::Timeout {
            budget: Budget::Iterations,
            stats: Box::new(q.stats(it, tree.len(), 0)),
        })
    }
}

/// RRT-Connect (Kuffner and LaValle 2000): two trees, from the start and from the goal; each
/// iteration extends one tree by at most `range` towards a uniform sample, then greedily connects
/// the other tree to the new vertex in steps of at most `range`, then swaps the trees' roles.
///
/// Every edge, the one where the trees meet included, is validated by the motion validator.
/// Holds its trees between queries, so repeated queries do not allocate again.
#[derive(Debug, Clone)]
pub struct RrtConnect {
    config: PlannerConfig,
    start_tree: Tree,
    goal_tree: Tree,
    sample: Vec<f64>,
    target: Vec<f64>,
    scratch: Vec<f64>,
}

impl RrtConnect {
    /// A planner with the given settings (`goal_bias` is not used).
    ///
    /// Errors: [`Error::InvalidConfig`] for a bad field (such as `range <= 0`).
    pub fn new(config: PlannerConfig) -> Result<Self> {
        config.validate()?;
        Ok(Self {
            start_tree: Tree::new(config.nearest),
            goal_tree: Tree::new(config.nearest),
            config,
            sample: Vec::new(),
            target: Vec::new(),
            scratch: Vec::new(),
        })
    }

    /// The settings.
    pub fn config(&self) -> &PlannerConfig {
        &self.config
    }

    /// Plans from `start` to `goal`.
    ///
    /// Errors: [`Error::InvalidStart`] / [`Error::InvalidGoal`] when an end state is not finite,
    /// out of bounds or invalid; [`Error::DimensionMismatch`]; [`Error::Timeout`] when a budget
    /// runs out.
    pub fn solve<S, V, M>(
        &mut self,
        space: &S,
        checker: &mut V,
        motion: &mut M,
        start: &[f64],
        goal: &[f64],
        rng: &mut impl Rng,
    ) -> Result<Solution>
    where
        S: ConfigurationSpace + ?Sized,
        V: StateValidityChecker + ?Sized,
        M: MotionValidator<S>,
    {
        let d = space.dimension();
        let mut q = Query {
            checker: Counting {
                inner: checker,
                count: 0,
            },
            motion_checks: 0,
            started: Instant::now(),
            max_time_s: self.config.max_time_s,
        };
        check_endpoint(space, &mut q.checker, start, "start", |issue| {
            Error::InvalidStart { issue }
        })?;
        check_endpoint(space, &mut q.checker, goal, "goal", |issue| {
            Error::InvalidGoal { issue }
        })?;
        let range = self.config.range;
        self.sample.resize(d, 0.0);
        self.target.resize(d, 0.0);
        self.scratch.resize(2 * d, 0.0);
        self.start_tree.reset(d);
        self.goal_tree.reset(d);
        self.start_tree.add(space, start, None);
        self.goal_tree.add(space, goal, None);
        let mut a_is_start = true;
        let mut it = 0;
        while it < self.config.max_iterations {
            if q.out_of_time(it) {
                return Err(Error::Timeout {
                    budget: Budget::WallTime,
                    stats: Box::new(q.stats(it, self.start_tree.len(), self.goal_tree.len())),
                });
            }
            it += 1;
            let (ta, tb) = if a_is_start {
                (&mut self.start_tree, &mut self.goal_tree)
            } else {
                (&mut self.goal_tree, &mut self.start_tree)
            };
            space.sample_uniform(rng, &mut self.sample);
            let (near, dist) = ta.nearest(space, &self.sample);
            let new_a = match extend_from(
                ta,
                space,
                &mut q,
                motion,
                near,
                dist,
                &self.sample,
                range,
                self.config.advance_to_last_valid,
                &mut self.scratch,
            ) {
                Extend::Trapped => {
                    a_is_start = !a_is_start;
                    continue;
                }
                Extend::Advanced(i) | Extend::Blocked(i) | Extend::Reached(i) => i,
            };
            self.target.copy_from_slice(ta.state(new_a));
            // connect: from b's nearest vertex, step towards the target until reached or trapped
            let (mut cur, mut dist) = tb.nearest(space, &self.target);
            let reached_b = loop {
                match extend_from(
                    tb,
                    space,
                    &mut q,
                    motion,
                    cur,
                    dist,
                    &self.target,
                    range,
                    self.config.advance_to_last_valid,
                    &mut self.scratch,
                ) {
                    // the straight way on to the target runs into what blocked this edge
                    Extend::Trapped | Extend::Blocked(_) => break None,
                    Extend::Reached(i) => break Some(i),
                    Extend::Advanced(i) => {
                        cur = i;
                        dist = space.distance(tb.state(i), &self.target);
                    }
                }
            };
            if let Some(new_b) = reached_b {
                // a: root .. new_a ; b: new_b (== new_a's state) .. root, without the duplicate
                let mut flat = Vec::new();
                ta.push_to_root(new_a, &mut flat);
                let mut path = Path::from_flat(d, flat)?;
                path.reverse();
                let mut rest = Vec::new();
                if let Some(p) = tb.parent(new_b) {
                    tb.push_to_root(p, &mut rest);
                }
                let mut flat = path.as_flat().to_vec();
                flat.extend_from_slice(&rest);
                let mut path = Path::from_flat(d, flat)?;
                if !a_is_start {
                    path.reverse();
                }
                return Ok(Solution {
                    path,
                    status: SolveStatus::Exact,
                    stats: q.stats(it, self.start_tree.len(), self.goal_tree.len()),
                });
            }
            a_is_start = !a_is_start;
        }
        Err(Error::Timeout {
            budget: Budget::Iterations,
            stats: Box::new(q.stats(it, self.start_tree.len(), self.goal_tree.len())),
        })
    }
}
