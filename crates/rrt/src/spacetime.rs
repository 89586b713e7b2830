//! Space-time planning: RRT over `(state, time)` against obstacles whose motion is known.
//!
//! Time only moves forward along an edge, and no axis moves faster than its velocity limit, so a
//! path can avoid a moving obstacle by waiting or by timing, not only by going round it. The validity
//! checker receives the time of every state it checks ([`TimedValidityChecker`]). The goal is a
//! state, reached at any time within the horizon (and, optionally, held valid for a while after).

mod nearest;

use std::time::Instant;

use rand::Rng;

use crate::error::{Budget, Error, Result, StateIssue, check_dim, positive, unit_interval};
use crate::path::Path;
use crate::planner::NearestNeighborKind;
use crate::space::ConfigurationSpace;
use crate::stats::PlannerStats;
use crate::trajectory::Trajectory;
use crate::validity::{bisection_all, segments};
use nearest::{Query, TimedNearest};

/// Says whether a state is valid at a given time (for a robot: collision-free against the obstacles
/// where they are at that time).
///
/// Implemented for every `FnMut(&[f64], f64) -> bool` closure.
pub trait TimedValidityChecker {
    /// Whether `state` is valid at time `t_s` (seconds).
    fn is_valid_at(&mut self, state: &[f64], t_s: f64) -> bool;
}

impl<F: FnMut(&[f64], f64) -> bool> TimedValidityChecker for F {
    fn is_valid_at(&mut self, state: &[f64], t_s: f64) -> bool {
        self(state, t_s)
    }
}

/// Settings of [`SpaceTimeRrt`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SpaceTimeConfig {
    /// Longest edge in the space, in its distance units (rad for a joint space). Default 0.5.
    pub range: f64,
    /// Longest edge in time, in seconds. Default 1.0.
    pub time_range_s: f64,
    /// Probability of sampling the goal state (at a random time). Default 0.1.
    pub goal_bias: f64,
    /// Largest speed of each axis, in the space's units per second (rad/s). Must be set: one
    /// finite, positive entry per axis. Default empty.
    pub max_velocity: Vec<f64>,
    /// Latest arrival at the goal, in seconds after the start time. Default 10.
    pub horizon_s: f64,
    /// Largest distance between checked states along an edge, in the space's units. Default 0.01.
    pub resolution: f64,
    /// Largest time between checked states along an edge, in seconds. Default 0.005.
    pub time_resolution_s: f64,
    /// How long the goal state must stay valid after arrival, in seconds. Default 0.
    pub goal_hold_s: f64,
    /// Weight of the waiting time in the nearest-vertex cost `distance + time_weight * dt`, in the
    /// space's units per second. Default 0.1.
    pub time_weight: f64,
    /// Random shortcut attempts on the found path (each keeps the vertices' times). Default 100.
    pub shortcut_attempts: usize,
    /// Once a path is found, the edges to the goal at full speed from up to this many other tree
    /// vertices that would arrive sooner are tried, soonest first; the first valid one (with its
    /// hold) replaces the path's last edge. Default 0 (the first path found).
    pub sooner_goal_checks: usize,
    /// Most iterations before [`Error::Timeout`]. Default 100,000.
    pub max_iterations: u64,
    /// Most wall time before [`Error::Timeout`], in seconds; may be infinite. Default 10.
    pub max_time_s: f64,
    /// How the nearest vertex is found: [`NearestNeighborKind::Linear`] scans every vertex;
    /// `KdTree` and `Auto` (the default) search a kd-tree of the vertices' states that bounds
    /// each cell's cost by its box, its times and the speed limits, scanning only the vertices
    /// added since it was built. The vertex found, and so the plan, is the same.
    pub nearest: NearestNeighborKind,
}

impl Default for SpaceTimeConfig {
    fn default() -> Self {
        Self {
            range: 0.5,
            time_range_s: 1.0,
            goal_bias: 0.1,
            max_velocity: Vec::new(),
            horizon_s: 10.0,
            resolution: 0.01,
            time_resolution_s: 0.005,
            goal_hold_s: 0.0,
            time_weight: 0.1,
            shortcut_attempts: 100,
            sooner_goal_checks: 0,
            max_iterations: 100_000,
            max_time_s: 10.0,
            nearest: NearestNeighborKind::Auto,
        }
    }
}

impl SpaceTimeConfig {
    /// Checks every field.
    ///
    /// Errors: [`Error::InvalidConfig`] naming the first bad field.
    pub fn validate(&self) -> Result<()> {
        positive("range", self.range)?;
        positive("time_range_s", self.time_range_s)?;
        unit_interval("goal_bias", self.goal_bias)?;
        positive("horizon_s", self.horizon_s)?;
        positive("resolution", self.resolution)?;
        positive("time_resolution_s", self.time_resolution_s)?;
        if !(self.goal_hold_s >= 0.0 && self.goal_hold_s.is_finite()) {
            return Err(Error::InvalidConfig {
                field: "goal_hold_s",
                value: self.goal_hold_s,
                reason: "must be finite and >= 0",
            });
        }
        if !(self.time_weight >= 0.0 && self.time_weight.is_finite()) {
            return Err(Error::InvalidConfig {
                field: "time_weight",
                value: self.time_weight,
                reason: "must be finite and >= 0",
            });
        }
        if self.max_velocity.is_empty() {
            return Err(Error::InvalidConfig {
                field: "max_velocity",
                value: 0.0,
                reason: "needs one limit per axis",
            });
        }
        for &v in &self.max_velocity {
            positive("max_velocity", v)?;
        }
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

/// A solved space-time query.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SpaceTimeSolution {
    /// The timed path from the start (at the start time) to the goal; `q(t)` between the states is
    /// linear in time, within the velocity limits, and was validated against the obstacles' motion.
    pub trajectory: Trajectory,
    /// Counters of the query (`goal_tree_size` is 0).
    pub stats: PlannerStats,
}

/// RRT in space-time (after Sintov and Shapiro's time-based RRT): one tree from `(start, t0)`;
/// samples `(q, t)` with `t` no earlier than the start could reach `q`; extends the vertex that can
/// reach the sample within the velocity limits at the lowest cost `distance + time_weight * dt`;
/// tries the goal at full speed from every new vertex within `range` of it. The found path is then
/// shortcut with the same constraints.
#[derive(Debug, Clone)]
pub struct SpaceTimeRrt {
    config: SpaceTimeConfig,
    states: Vec<f64>,
    times: Vec<f64>,
    parents: Vec<u32>,
    sample: Vec<f64>,
    scratch: Vec<f64>,
    diff: Vec<f64>,
    nearest: TimedNearest,
}

struct Counters {
    validity: u64,
    motion: u64,
}

impl SpaceTimeRrt {
    /// A planner with the given settings.
    ///
    /// Errors: [`Error::InvalidConfig`] for a bad field.
    pub fn new(config: SpaceTimeConfig) -> Result<Self> {
        config.validate()?;
        Ok(Self {
            config,
            states: Vec::new(),
            times: Vec::new(),
            parents: Vec::new(),
            sample: Vec::new(),
            scratch: Vec::new(),
            diff: Vec::new(),
            nearest: TimedNearest::default(),
        })
    }

    /// The settings.
    pub fn config(&self) -> &SpaceTimeConfig {
        &self.config
    }

    /// Shortest time to move from `a` to `b` within the velocity limits, in seconds.
    fn min_time<S: ConfigurationSpace + ?Sized>(&mut self, space: &S, a: &[f64], b: &[f64]) -> f64 {
        Self::need(&self.config, &mut self.diff, space, a, b)
    }

    /// Whether the timed edge `(a, ta) -> (b, tb)` is valid (assuming `(a, ta)` is).
    #[allow(clippy::too_many_arguments)]
    fn check_edge<S, V>(
        config: &SpaceTimeConfig,
        scratch: &mut [f64],
        space: &S,
        checker: &mut V,
        counters: &mut Counters,
        a: &[f64],
        ta: f64,
        b: &[f64],
        tb: f64,
    ) -> bool
    where
        S: ConfigurationSpace + ?Sized,
        V: TimedValidityChecker + ?Sized,
    {
        counters.motion += 1;
        counters.validity += 1;
        if !checker.is_valid_at(b, tb) {
            return false;
        }
        let n = segments(space.distance(a, b), config.resolution)
            .max(segments(tb - ta, config.time_resolution_s));
        let inv = 1.0 / n as f64;
        bisection_all(n, |j| {
            let f = j as f64 * inv;
            space.interpolate(a, b, f, scratch);
            counters.validity += 1;
            checker.is_valid_at(scratch, ta + f * (tb - ta))
        })
    }

    /// Plans from `start` at time `start_time_s` to `goal`, reached by `start_time_s + horizon_s`.
    ///
    /// Errors: [`Error::InvalidStart`] (not finite, out of bounds, or invalid at the start time),
    /// [`Error::InvalidGoal`] (not finite or out of bounds), [`Error::DimensionMismatch`] (also for
    /// `max_velocity`), [`Error::InvalidConfig`] for a non-finite start time, and
    /// [`Error::Timeout`].
    pub fn solve<S, V>(
        &mut self,
        space: &S,
        checker: &mut V,
        start: &[f64],
        start_time_s: f64,
        goal: &[f64],
        rng: &mut impl Rng,
    ) -> Result<SpaceTimeSolution>
    where
        S: ConfigurationSpace + ?Sized,
        V: TimedValidityChecker + ?Sized,
    {
        let started = Instant::now();
        let d = space.dimension();
        check_dim("max_velocity", d, self.config.max_velocity.len())?;
        check_dim("start", d, start.len())?;
        check_dim("goal", d, goal.len())?;
        if !start_time_s.is_finite() {
            return Err(Error::InvalidConfig {
                field: "start_time_s",
                value: start_time_s,
                reason: "must be finite",
            });
        }
        for (s, err) in [
            (
                start,
                (|issue| Error::InvalidStart { issue }) as fn(StateIssue) -> Error,
            ),
            (
                goal,
                (|issue| Error::InvalidGoal { issue }) as fn(StateIssue) -> Error,
            ),
        ] {
            if s.iter().any(|x| !x.is_finite()) {
                return Err(err(StateIssue::NonFinite));
            }
            if !space.satisfies_bounds(s) {
                return Err(err(StateIssue::OutOfBounds));
            }
        }
        let mut counters = Counters {
            validity: 1,
            motion: 0,
        };
        if !checker.is_valid_at(start, start_time_s) {
            return Err(Error::InvalidStart {
                issue: StateIssue::Invalid,
            });
        }
        let cfg = self.config.clone();
        let t_end = start_time_s + cfg.horizon_s;
        self.sample.resize(d, 0.0);
        self.scratch.resize(d, 0.0);
        self.diff.resize(d, 0.0);
        self.states.clear();
        self.times.clear();
        self.parents.clear();
        self.nearest
            .reset(cfg.nearest == NearestNeighborKind::Linear);
        self.states.extend_from_slice(start);
        self.times.push(start_time_s);
        self.parents.push(u32::MAX);
        let stats = |it: u64, n: usize, c: &Counters| PlannerStats {
            iterations: it,
            start_tree_size: n,
            goal_tree_size: 0,
            validity_checks: c.validity,
            motion_checks: c.motion,
            elapsed_s: started.elapsed().as_secs_f64(),
        };
        let mut new_state = vec![0.0; d];
        let mut it = 0;
        // try the goal from the start right away
        let mut pending = Some(0usize);
        while it < cfg.max_iterations {
            if let Some(v) = pending.take()
                && let Some(path) =
                    self.try_goal(space, checker, &mut counters, v, goal, t_end, rng)?
            {
                return Ok(SpaceTimeSolution {
                    trajectory: path,
                    stats: stats(it, self.parents.len(), &counters),
                });
            }
            if it % 16 == 0
                && cfg.max_time_s.is_finite()
                && started.elapsed().as_secs_f64() > cfg.max_time_s
            {
                return Err(Error::Timeout {
                    budget: Budget::WallTime,
                    stats: Box::new(stats(it, self.parents.len(), &counters)),
                });
            }
            it += 1;
            // sample (q, t), with t no earlier than the start could get there
            if rng.random::<f64>() < cfg.goal_bias {
                self.sample.copy_from_slice(goal);
            } else {
                space.sample_uniform(rng, &mut self.sample);
            }
            let sample = std::mem::take(&mut self.sample);
            let t_lo = start_time_s + self.min_time(space, start, &sample);
            if t_lo > t_end {
                self.sample = sample;
                continue;
            }
            let t_s = t_lo + (t_end - t_lo) * rng.random::<f64>();
            // nearest vertex that can reach the sample in time
            let query = Query {
                q: &sample,
                t_s,
                time_weight: cfg.time_weight,
                max_velocity: &cfg.max_velocity,
            };
            let best =
                self.nearest
                    .nearest(space, &self.states, &self.times, &query, &mut self.diff);
            let Some((v, dq)) = best else {
                self.sample = sample;
                continue;
            };
            let tv = self.times[v];
            let dt = t_s - tv;
            let mut f: f64 = 1.0;
            if dq > cfg.range {
                f = f.min(cfg.range / dq);
            }
            if dt > cfg.time_range_s {
                f = f.min(cfg.time_range_s / dt);
            }
            let qv = &self.states[v * d..(v + 1) * d];
            space.interpolate(qv, &sample, f, &mut new_state);
            let t_new = tv + f * dt;
            self.sample = sample;
            let ok = Self::check_edge(
                &cfg,
                &mut self.scratch,
                space,
                checker,
                &mut counters,
                qv,
                tv,
                &new_state,
                t_new,
            );
            if !ok {
                continue;
            }
            let idx = self.parents.len();
            self.states.extend_from_slice(&new_state);
            self.times.push(t_new);
            self.parents.push(v as u32);
            if space.distance(&new_state, goal) <= cfg.range {
                pending = Some(idx);
            }
        }
        Err(Error::Timeout {
            budget: Budget::Iterations,
            stats: Box::new(stats(it, self.parents.len(), &counters)),
        })
    }

    /// Tries the edge from vertex `v` to the goal at full speed (and the hold after arrival); on
    /// success, returns the shortcut trajectory (from the vertex arriving soonest, with
    /// `sooner_goal_checks`).
    #[allow(clippy::too_many_arguments)]
    fn try_goal<S, V>(
        &mut self,
        space: &S,
        checker: &mut V,
        counters: &mut Counters,
        v: usize,
        goal: &[f64],
        t_end: f64,
        rng: &mut impl Rng,
    ) -> Result<Option<Trajectory>>
    where
        S: ConfigurationSpace + ?Sized,
        V: TimedValidityChecker + ?Sized,
    {
        let d = space.dimension();
        let Some((mut t_arr, mut need)) = self.goal_edge(space, checker, counters, v, goal, t_end)
        else {
            return Ok(None);
        };
        let mut v = v;
        if self.config.sooner_goal_checks > 0 {
            let mut sooner: Vec<(f64, usize)> = (0..self.parents.len())
                .map(|c| {
                    let qc = &self.states[c * d..(c + 1) * d];
                    (
                        self.times[c] + Self::need(&self.config, &mut self.diff, space, qc, goal),
                        c,
                    )
                })
                .filter(|&(t, c)| t < t_arr && c != v)
                .collect();
            sooner.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            for &(_, c) in sooner.iter().take(self.config.sooner_goal_checks) {
                if let Some(found) = self.goal_edge(space, checker, counters, c, goal, t_end) {
                    v = c;
                    (t_arr, need) = found;
                    break;
                }
            }
        }
        // collect root .. v, goal
        let mut chain = Vec::new();
        let mut i = v;
        loop {
            chain.push(i);
            let p = self.parents[i];
            if p == u32::MAX {
                break;
            }
            i = p as usize;
        }
        chain.reverse();
        let mut flat = Vec::with_capacity((chain.len() + 1) * d);
        let mut times = Vec::with_capacity(chain.len() + 1);
        for &c in &chain {
            flat.extend_from_slice(&self.states[c * d..(c + 1) * d]);
            times.push(self.times[c]);
        }
        if need > 0.0 {
            flat.extend_from_slice(goal);
            times.push(t_arr);
        }
        self.shortcut_timed(space, checker, counters, &mut flat, &mut times, rng);
        Ok(Some(Trajectory::from_timed_path(
            Path::from_flat(d, flat)?,
            times,
        )?))
    }

    /// Shortest time from `a` to `b` within the speed limits of `config`, s.
    fn need<S: ConfigurationSpace + ?Sized>(
        config: &SpaceTimeConfig,
        diff: &mut [f64],
        space: &S,
        a: &[f64],
        b: &[f64],
    ) -> f64 {
        space.difference(a, b, diff);
        diff.iter()
            .zip(&config.max_velocity)
            .map(|(dk, vk)| dk.abs() / vk)
            .fold(0.0, f64::max)
    }

    /// The arrival time and duration of the edge from vertex `v` to the goal at full speed, when
    /// it arrives by `t_end` and the edge and the hold after it are valid.
    fn goal_edge<S, V>(
        &mut self,
        space: &S,
        checker: &mut V,
        counters: &mut Counters,
        v: usize,
        goal: &[f64],
        t_end: f64,
    ) -> Option<(f64, f64)>
    where
        S: ConfigurationSpace + ?Sized,
        V: TimedValidityChecker + ?Sized,
    {
        let d = space.dimension();
        let cfg = &self.config;
        let qv = &self.states[v * d..(v + 1) * d];
        let tv = self.times[v];
        let need = Self::need(cfg, &mut self.diff, space, qv, goal);
        let t_arr = tv + need;
        if t_arr > t_end {
            return None;
        }
        if need > 0.0
            && !Self::check_edge(
                cfg,
                &mut self.scratch,
                space,
                checker,
                counters,
                qv,
                tv,
                goal,
                t_arr,
            )
        {
            return None;
        }
        // hold the goal
        let holds = segments(cfg.goal_hold_s, cfg.time_resolution_s);
        if cfg.goal_hold_s > 0.0 {
            for j in 1..=holds {
                counters.validity += 1;
                if !checker.is_valid_at(goal, t_arr + cfg.goal_hold_s * j as f64 / holds as f64) {
                    return None;
                }
            }
        }
        Some((t_arr, need))
    }

    /// Random shortcuts between vertices that keep their times, when the direct timed edge is
    /// within the speed limits and valid.
    fn shortcut_timed<S, V>(
        &mut self,
        space: &S,
        checker: &mut V,
        counters: &mut Counters,
        flat: &mut Vec<f64>,
        times: &mut Vec<f64>,
        rng: &mut impl Rng,
    ) where
        S: ConfigurationSpace + ?Sized,
        V: TimedValidityChecker + ?Sized,
    {
        let d = space.dimension();
        for _ in 0..self.config.shortcut_attempts {
            let n = times.len();
            if n < 3 {
                return;
            }
            let mut i = rng.random_range(0..n);
            let mut j = rng.random_range(0..n);
            if i > j {
                std::mem::swap(&mut i, &mut j);
            }
            if j < i + 2 {
                continue;
            }
            let (a, b) = (&flat[i * d..(i + 1) * d], &flat[j * d..(j + 1) * d]);
            let dt = times[j] - times[i];
            space.difference(a, b, &mut self.diff);
            let feasible = self
                .diff
                .iter()
                .zip(&self.config.max_velocity)
                .all(|(dk, vk)| dk.abs() <= vk * dt);
            if !feasible {
                continue;
            }
            if !Self::check_edge(
                &self.config,
                &mut self.scratch,
                space,
                checker,
                counters,
                a,
                times[i],
                b,
                times[j],
            ) {
                continue;
            }
            flat.drain((i + 1) * d..j * d);
            times.drain(i + 1..j);
        }
    }
}
