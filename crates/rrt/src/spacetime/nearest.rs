//! The space-time RRT's nearest vertex: among the vertices that can reach a sample `(q, t)` in
//! time (earlier, and no axis over its speed limit), the one of least cost
//! `distance(q_v, q) + time_weight * (t - t_v)`, ties to the lowest index: what a scan of every
//! vertex in order finds. A kd-tree over the vertices' states, each cell with its box and the
//! span of its times, prunes cells whose lower bound cannot beat the best found; the vertices
//! added since the tree was last built are scanned.

use crate::space::ConfigurationSpace;

/// Most vertices of a leaf cell.
const LEAF: usize = 32;
/// No child.
const NONE: u32 = u32::MAX;
/// A bound prunes only when it is above the best cost by more than rounding could make it.
const ROUNDING: f64 = 1e-9;

/// A sample to reach and what reaching it costs.
pub(super) struct Query<'a> {
    /// The sample's state.
    pub q: &'a [f64],
    /// The sample's time, s.
    pub t_s: f64,
    /// Cost of a second of waiting, in the space's units per second.
    pub time_weight: f64,
    /// Largest speed of each axis, units per second.
    pub max_velocity: &'a [f64],
}

#[derive(Debug, Clone, Copy)]
struct Cell {
    /// `ids[start..end]` are the cell's vertices.
    start: u32,
    end: u32,
    left: u32,
    right: u32,
    t_min: f64,
    t_max: f64,
}

/// The index (see the module doc), rebuilt as the tree grows.
#[derive(Debug, Default, Clone)]
pub(super) struct TimedNearest {
    cells: Vec<Cell>,
    /// Per cell, its box: `d` lower then `d` upper coordinates.
    boxes: Vec<f64>,
    ids: Vec<u32>,
    /// Vertices `0..indexed` are in the tree.
    indexed: usize,
    /// Never build the tree: scan every vertex.
    linear: bool,
    stack: Vec<(u32, f64)>,
}

/// The best vertex so far: cost, index, distance.
type Best = Option<(f64, usize, f64)>;

impl TimedNearest {
    /// Forgets every vertex; with `linear`, scans every vertex from now on instead of indexing
    /// them (the same vertex is found, slower on large trees).
    pub fn reset(&mut self, linear: bool) {
        self.clear();
        self.linear = linear;
    }

    fn clear(&mut self) {
        self.cells.clear();
        self.boxes.clear();
        self.ids.clear();
        self.indexed = 0;
    }

    /// The nearest vertex to `query` among the `times.len()` vertices (`states` holds them, `d`
    /// per vertex) and its distance; `None` if none can reach it. `diff` is scratch of `d`.
    pub fn nearest<S: ConfigurationSpace + ?Sized>(
        &mut self,
        space: &S,
        states: &[f64],
        times: &[f64],
        query: &Query<'_>,
        diff: &mut [f64],
    ) -> Option<(usize, f64)> {
        let n = times.len();
        let d = query.q.len();
        let tail = n - self.indexed;
        // Rebuilding costs about n log n; scanning the tail costs it on every query.
        if !self.linear && tail >= 64 && tail * tail >= 16 * n {
            self.rebuild(states, times, d);
        }
        let mut best: Best = None;
        let mut best_sq = f64::INFINITY;
        let mut look = |v: usize, best: &mut Best, best_sq: &mut f64| {
            consider(space, states, times, query, v, diff, best, best_sq);
        };
        if !self.cells.is_empty() {
            self.stack.clear();
            self.stack.push((0, 0.0));
            while let Some((c, lb)) = self.stack.pop() {
                if best.is_some_and(|b| lb * (1.0 - ROUNDING) > b.0) {
                    continue;
                }
                let cell = self.cells[c as usize];
                if cell.left == NONE {
                    for &v in &self.ids[cell.start as usize..cell.end as usize] {
                        look(v as usize, &mut best, &mut best_sq);
                    }
                    continue;
                }
                let bound = |c: u32| self.bound(space, c, query, d);
                let (l, r) = (bound(cell.left), bound(cell.right));
                // the nearer child is searched first: pushed last
                let (near, far) = if l.1 <= r.1 { (l, r) } else { (r, l) };
                for (child, lb) in [far, near] {
                    if child != NONE && best.is_none_or(|b| lb * (1.0 - ROUNDING) <= b.0) {
                        self.stack.push((child, lb));
                    }
                }
            }
        }
        for v in self.indexed..n {
            look(v, &mut best, &mut best_sq);
        }
        best.map(|(_, v, dq)| (v, dq))
    }

    /// A lower bound on the cost of cell `c`'s vertices, with `c`; `NONE` for a cell none of
    /// whose vertices can reach the sample in time.
    fn bound<S: ConfigurationSpace + ?Sized>(
        &self,
        space: &S,
        c: u32,
        query: &Query<'_>,
        d: usize,
    ) -> (u32, f64) {
        let cell = &self.cells[c as usize];
        if cell.t_min >= query.t_s {
            return (NONE, f64::INFINITY);
        }
        let b = &self.boxes[c as usize * 2 * d..][..2 * d];
        let (lo, hi) = b.split_at(d);
        let plain = space.is_plain_euclidean();
        let gap = |k: usize| {
            if plain {
                (lo[k] - query.q[k]).max(query.q[k] - hi[k]).max(0.0)
            } else {
                space.axis_gap(k, query.q[k], lo[k], hi[k])
            }
        };
        // A vertex reaches the sample only if it waits at least each axis's gap at its speed.
        let (mut sum_sq, mut largest, mut travel_s) = (0.0f64, 0.0f64, 0.0f64);
        for k in 0..d {
            let g = gap(k);
            sum_sq += g * g;
            largest = largest.max(g);
            travel_s = travel_s.max(g / query.max_velocity[k]);
        }
        if travel_s > (query.t_s - cell.t_min) * (1.0 + ROUNDING) {
            return (NONE, f64::INFINITY);
        }
        let dq = if plain || space.axis_gaps_add_in_squares() {
            sum_sq.sqrt()
        } else {
            largest
        };
        let wait = query.time_weight * (query.t_s - cell.t_max).max(travel_s);
        (c, dq + wait)
    }

    /// Indexes every vertex.
    fn rebuild(&mut self, states: &[f64], times: &[f64], d: usize) {
        let n = times.len();
        self.clear();
        self.ids.extend(0..n as u32);
        self.build(states, times, d, 0, n);
        self.indexed = n;
    }

    fn build(&mut self, states: &[f64], times: &[f64], d: usize, start: usize, end: usize) -> u32 {
        let c = self.cells.len();
        let at = self.boxes.len();
        self.boxes.extend(
            std::iter::repeat_n(f64::INFINITY, d).chain(std::iter::repeat_n(-f64::INFINITY, d)),
        );
        let (mut t_min, mut t_max) = (f64::INFINITY, -f64::INFINITY);
        for &v in &self.ids[start..end] {
            let v = v as usize;
            t_min = t_min.min(times[v]);
            t_max = t_max.max(times[v]);
            let (lo, hi) = self.boxes[at..].split_at_mut(d);
            for (k, &x) in states[v * d..(v + 1) * d].iter().enumerate() {
                lo[k] = lo[k].min(x);
                hi[k] = hi[k].max(x);
            }
        }
        self.cells.push(Cell {
            start: start as u32,
            end: end as u32,
            left: NONE,
            right: NONE,
            t_min,
            t_max,
        });
        if end - start > LEAF {
            let (lo, hi) = self.boxes[at..].split_at(d);
            let axis = (0..d)
                .max_by(|&a, &b| (hi[a] - lo[a]).total_cmp(&(hi[b] - lo[b])))
                .unwrap_or(0);
            let mid = (start + end) / 2;
            self.ids[start..end].select_nth_unstable_by(mid - start, |&a, &b| {
                states[a as usize * d + axis].total_cmp(&states[b as usize * d + axis])
            });
            let left = self.build(states, times, d, start, mid);
            let right = self.build(states, times, d, mid, end);
            self.cells[c].left = left;
            self.cells[c].right = right;
        }
        c as u32
    }
}

/// Vertex `v` against the best so far, computed as a scan in order would (the same cost, the
/// same feasibility test), ties to the lower index.
#[allow(clippy::too_many_arguments)]
#[inline]
fn consider<S: ConfigurationSpace + ?Sized>(
    space: &S,
    states: &[f64],
    times: &[f64],
    query: &Query<'_>,
    v: usize,
    diff: &mut [f64],
    best: &mut Best,
    best_sq: &mut f64,
) {
    let tv = times[v];
    if tv >= query.t_s {
        return;
    }
    let wait = query.time_weight * (query.t_s - tv);
    let best_cost = best.map_or(f64::INFINITY, |b| b.0);
    if wait > best_cost {
        return;
    }
    let d = query.q.len();
    let qv = &states[v * d..(v + 1) * d];
    // above the best cost squared by more than rounding: the distance is above the best cost
    if space.distance_squared(qv, query.q) > *best_sq {
        return;
    }
    let dq = space.distance(qv, query.q);
    let cost = dq + wait;
    if let Some((c, i, _)) = *best
        && (cost > c || (cost == c && v > i))
    {
        return;
    }
    space.difference(qv, query.q, diff);
    let feasible = diff
        .iter()
        .zip(query.max_velocity)
        .all(|(dk, vk)| dk.abs() <= vk * (query.t_s - tv));
    if feasible {
        *best = Some((cost, v, dq));
        *best_sq = cost * cost * (1.0 + ROUNDING);
    }
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;
    use crate::space::JointSpace;

    /// Every vertex in order, as the planner once searched: the reference.
    fn scan(
        space: &JointSpace,
        states: &[f64],
        times: &[f64],
        q: &Query<'_>,
    ) -> Option<(usize, f64)> {
        let d = q.q.len();
        let mut diff = vec![0.0; d];
        let (mut best, mut best_cost) = (None, f64::INFINITY);
        for v in 0..times.len() {
            let tv = times[v];
            if tv >= q.t_s {
                continue;
            }
            let qv = &states[v * d..(v + 1) * d];
            let dq = space.distance(qv, q.q);
            let cost = dq + q.time_weight * (q.t_s - tv);
            if cost >= best_cost {
                continue;
            }
            space.difference(qv, q.q, &mut diff);
            if diff
                .iter()
                .zip(q.max_velocity)
                .all(|(dk, vk)| dk.abs() <= vk * (q.t_s - tv))
            {
                best_cost = cost;
                best = Some((v, dq));
            }
        }
        best
    }

    /// The index finds the scan's vertex, distance to the bit, as vertices are added one by one
    /// (the tree rebuilt several times), in a bounded space and one with a wrapping axis, with
    /// duplicated vertices for ties.
    #[test]
    fn finds_what_a_scan_finds() {
        let d = 7;
        let bounded = JointSpace::cube(d, -2.9, 2.9).unwrap();
        let wrapping = JointSpace::cube(d, -3.0, 3.0)
            .unwrap()
            .with_continuous(2)
            .unwrap();
        for (seed, space) in [(1u64, &bounded), (2, &wrapping)] {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let vmax = vec![0.5; d];
            let (mut states, mut times) = (Vec::new(), Vec::new());
            let mut index = TimedNearest::default();
            let mut scanning = TimedNearest::default();
            scanning.reset(true);
            let mut diff = vec![0.0; d];
            let (mut found, mut none) = (0, 0);
            for n in 0..3000 {
                let dup = n > 0 && rng.random::<f64>() < 0.05;
                if dup {
                    let v = rng.random_range(0..n);
                    let s: Vec<f64> = states[v * d..(v + 1) * d].to_vec();
                    states.extend_from_slice(&s);
                    times.push(times[v]);
                } else {
                    states.extend((0..d).map(|_| rng.random_range(-2.9..2.9)));
                    times.push(rng.random_range(0.0..6.0));
                }
                for _ in 0..3 {
                    let q: Vec<f64> = (0..d).map(|_| rng.random_range(-2.9..2.9)).collect();
                    let query = Query {
                        q: &q,
                        t_s: rng.random_range(0.0..8.0),
                        time_weight: 0.1,
                        max_velocity: &vmax,
                    };
                    let want = scan(space, &states, &times, &query);
                    let got = index.nearest(space, &states, &times, &query, &mut diff);
                    assert_eq!(got, want, "seed {seed}, {} vertices", n + 1);
                    let scanned = scanning.nearest(space, &states, &times, &query, &mut diff);
                    assert_eq!(scanned, want, "seed {seed}, {} vertices, scanning", n + 1);
                    if want.is_some() {
                        found += 1;
                    } else {
                        none += 1;
                    }
                }
            }
            assert!(index.indexed > 2000, "the tree was rebuilt as it grew");
            assert_eq!(scanning.indexed, 0);
            assert!(
                found > 1000 && none > 100,
                "{found} found, {none} unreachable"
            );
        }
    }
}
