//! Nearest-neighbour search over states kept in one flat array.
//!
//! The structures store indices, not states: state `i` is `states[i * d..(i + 1) * d]` of the
//! caller's flat storage, and states are inserted in order `0, 1, 2, ...` right after they are
//! appended. [`LinearScan`] wins for small trees, [`KdTree`] for large ones, and [`AutoNearest`]
//! switches from one to the other at a threshold (the planners' default).

use crate::space::ConfigurationSpace;

/// A nearest-neighbour structure over the flat state storage of a tree.
pub trait NearestNeighbors {
    /// Forgets every state.
    fn clear(&mut self);

    /// Number of states inserted.
    fn len(&self) -> usize;

    /// Whether no state was inserted.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Registers state `index` (which must be `self.len()`), already stored in `states`.
    fn insert<S: ConfigurationSpace + ?Sized>(&mut self, space: &S, states: &[f64], index: usize);

    /// The stored state nearest to `query` and its distance, or `None` when empty.
    fn nearest<S: ConfigurationSpace + ?Sized>(
        &mut self,
        space: &S,
        states: &[f64],
        query: &[f64],
    ) -> Option<(usize, f64)>;
}

/// Scans every state. Best for small and mid-sized trees.
///
/// In a plain Euclidean space ([`ConfigurationSpace::is_plain_euclidean`]) it keeps a copy of
/// the states in blocks of [`SCAN_BLOCK`], axis by axis, so the scan runs on vector lanes; the
/// squared distances are summed in the same order as the space's, so the answer is the same.
#[derive(Debug, Clone, Default)]
pub struct LinearScan {
    len: usize,
    /// Dimension of `blocks` (0: no blocks kept, the space is not plain Euclidean).
    dim: usize,
    /// Block `b`, axis `k`, lane `j` at `blocks[(b * dim + k) * SCAN_BLOCK + j]`; lanes past the
    /// last state hold `+inf`.
    blocks: Vec<f64>,
}

/// States per block of [`LinearScan`].
pub const SCAN_BLOCK: usize = 4;

impl LinearScan {
    /// An empty scan.
    pub fn new() -> Self {
        Self::default()
    }

    /// Index and squared distance of the first nearest state, over the blocks.
    fn nearest_in_blocks(&self, query: &[f64]) -> (usize, f64) {
        let d = self.dim;
        let mut best = [f64::INFINITY; SCAN_BLOCK];
        let mut best_i = [usize::MAX; SCAN_BLOCK];
        for (b, block) in self.blocks.chunks_exact(d * SCAN_BLOCK).enumerate() {
            let mut acc = [0.0; SCAN_BLOCK];
            for (x, q) in block.chunks_exact(SCAN_BLOCK).zip(query) {
                for (a, x) in acc.iter_mut().zip(x) {
                    let t = x - q;
                    *a += t * t;
                }
            }
            for j in 0..SCAN_BLOCK {
                if acc[j] < best[j] {
                    best[j] = acc[j];
                    best_i[j] = b * SCAN_BLOCK + j;
                }
            }
        }
        // the smallest distance, and of equal ones the first state, as a plain scan finds it
        (0..SCAN_BLOCK).map(|j| (best_i[j], best[j])).fold(
            (usize::MAX, f64::INFINITY),
            |(bi, bd), (i, d)| {
                if d < bd || (d == bd && i < bi) {
                    (i, d)
                } else {
                    (bi, bd)
                }
            },
        )
    }
}

impl NearestNeighbors for LinearScan {
    fn clear(&mut self) {
        self.len = 0;
        self.blocks.clear();
    }

    fn len(&self) -> usize {
        self.len
    }

    fn insert<S: ConfigurationSpace + ?Sized>(&mut self, space: &S, states: &[f64], index: usize) {
        debug_assert_eq!(index, self.len);
        let d = space.dimension();
        if index == 0 {
            self.dim = if space.is_plain_euclidean() { d } else { 0 };
            self.blocks.clear();
        }
        if self.dim > 0 {
            let lane = index % SCAN_BLOCK;
            if lane == 0 {
                let n = self.blocks.len();
                self.blocks.resize(n + d * SCAN_BLOCK, f64::INFINITY);
            }
            let base = self.blocks.len() - d * SCAN_BLOCK;
            for (k, x) in states[index * d..(index + 1) * d].iter().enumerate() {
                self.blocks[base + k * SCAN_BLOCK + lane] = *x;
            }
        }
        self.len = index + 1;
    }

    fn nearest<S: ConfigurationSpace + ?Sized>(
        &mut self,
        space: &S,
        states: &[f64],
        query: &[f64],
    ) -> Option<(usize, f64)> {
        let d = query.len();
        if self.len == 0 {
            return None;
        }
        let best = if self.dim > 0 && self.dim == d {
            Some(self.nearest_in_blocks(query).0).filter(|&i| i < self.len)
        } else {
            let mut best = None;
            let mut best_sq = f64::INFINITY;
            for (i, s) in states[..self.len * d].chunks_exact(d).enumerate() {
                let dist_sq = space.distance_squared(query, s);
                if dist_sq < best_sq {
                    best_sq = dist_sq;
                    best = Some(i);
                }
            }
            best
        };
        best.map(|i| (i, space.distance(query, &states[i * d..(i + 1) * d])))
    }
}

const NONE: u32 = u32::MAX;

#[derive(Debug, Clone, Copy)]
struct KdNode {
    axis: u32,
    left: u32,
    right: u32,
}

/// An incremental kd-tree with periodic rebalancing.
///
/// New states descend to a leaf (cycling the split axis); whenever the size doubles the tree is
/// rebuilt balanced (median split on the axis of widest spread), so insertion is amortised
/// `O(log n)`. The search prunes with [`ConfigurationSpace::axis_gap`], so it is exact for any space
/// whose `axis_gap` is a valid lower bound (wrapping axes included), and degrades to a full scan,
/// still exact, for a space that keeps the default. Where the space's gaps add in squares
/// ([`ConfigurationSpace::axis_gaps_add_in_squares`], as in a Euclidean joint space), a cell's
/// bound sums the gaps along every axis split so far, which prunes far more in several dimensions.
#[derive(Debug, Clone, Default)]
pub struct KdTree {
    nodes: Vec<KdNode>,
    root: u32,
    next_rebuild: usize,
    stack: Vec<Visit>,
    /// The query's gap to the current cell along each axis, for spaces whose axis gaps add in
    /// squares (kept in place: entries set one axis, and a restore entry undoes it).
    gaps: Vec<f64>,
    order: Vec<u32>,
}

/// An entry of [`KdTree`]'s search stack: visit `node` (whose cell's bound is `lb_sq`), first
/// setting the gap along `axis` to `gap` (no axis: [`NONE`]); or, for `node == RESTORE`, set the
/// gap along `axis` back to `gap`.
#[derive(Debug, Clone, Copy)]
struct Visit {
    node: u32,
    axis: u32,
    lb_sq: f64,
    gap: f64,
}

/// [`Visit::node`] of an entry that restores a gap.
const RESTORE: u32 = u32::MAX - 1;

impl KdTree {
    /// An empty tree.
    pub fn new() -> Self {
        Self {
            root: NONE,
            next_rebuild: 16,
            ..Self::default()
        }
    }

    /// Depth of the deepest leaf (for tests and diagnostics).
    pub fn depth(&self) -> usize {
        let mut max = 0;
        let mut stack = vec![(self.root, 1usize)];
        while let Some((n, depth)) = stack.pop() {
            if n == NONE {
                continue;
            }
            max = max.max(depth);
            let node = self.nodes[n as usize];
            stack.push((node.left, depth + 1));
            stack.push((node.right, depth + 1));
        }
        max
    }

    fn rebuild<S: ConfigurationSpace + ?Sized>(&mut self, space: &S, states: &[f64]) {
        let d = space.dimension();
        let n = self.nodes.len();
        self.order.clear();
        self.order.extend(0..n as u32);
        let mut order = std::mem::take(&mut self.order);
        self.root = self.build(states, d, &mut order);
        self.order = order;
        self.next_rebuild = (2 * n).max(16);
    }

    fn build(&mut self, states: &[f64], d: usize, ids: &mut [u32]) -> u32 {
        if ids.is_empty() {
            return NONE;
        }
        // axis of widest spread
        let mut axis = 0;
        let mut widest = -1.0;
        for k in 0..d {
            let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
            for &i in ids.iter() {
                let x = states[i as usize * d + k];
                lo = lo.min(x);
                hi = hi.max(x);
            }
            if hi - lo > widest {
                widest = hi - lo;
                axis = k;
            }
        }
        let mid = ids.len() / 2;
        ids.select_nth_unstable_by(mid, |&a, &b| {
            states[a as usize * d + axis].total_cmp(&states[b as usize * d + axis])
        });
        // invariant used by the search: left <= split <= right (ties may sit on either side)
        self.link(states, d, ids, mid, axis)
    }

    fn link(&mut self, states: &[f64], d: usize, ids: &mut [u32], mid: usize, axis: usize) -> u32 {
        let node = ids[mid];
        let (left, rest) = ids.split_at_mut(mid);
        let right = &mut rest[1..];
        let l = self.build(states, d, left);
        let r = self.build(states, d, right);
        self.nodes[node as usize] = KdNode {
            axis: axis as u32,
            left: l,
            right: r,
        };
        node
    }
}

impl NearestNeighbors for KdTree {
    fn clear(&mut self) {
        self.nodes.clear();
        self.root = NONE;
        self.next_rebuild = 16;
    }

    fn len(&self) -> usize {
        self.nodes.len()
    }

    fn insert<S: ConfigurationSpace + ?Sized>(&mut self, space: &S, states: &[f64], index: usize) {
        debug_assert_eq!(index, self.nodes.len());
        let d = space.dimension();
        self.nodes.push(KdNode {
            axis: 0,
            left: NONE,
            right: NONE,
        });
        if self.nodes.len() >= self.next_rebuild {
            self.rebuild(space, states);
            return;
        }
        if self.root == NONE {
            self.root = index as u32;
            return;
        }
        let q = &states[index * d..(index + 1) * d];
        let mut p = self.root as usize;
        loop {
            let node = self.nodes[p];
            let a = node.axis as usize;
            let go_left = q[a] < states[p * d + a];
            let child = if go_left { node.left } else { node.right };
            if child == NONE {
                self.nodes[index].axis = ((a + 1) % d) as u32;
                if go_left {
                    self.nodes[p].left = index as u32;
                } else {
                    self.nodes[p].right = index as u32;
                }
                return;
            }
            p = child as usize;
        }
    }

    fn nearest<S: ConfigurationSpace + ?Sized>(
        &mut self,
        space: &S,
        states: &[f64],
        query: &[f64],
    ) -> Option<(usize, f64)> {
        if self.root == NONE {
            return None;
        }
        let d = query.len();
        let lower = space.lower_bounds();
        let upper = space.upper_bounds();
        let mut best = self.root as usize;
        let mut best_sq = f64::INFINITY;
        // With gaps that add in squares, an entry's bound is the sum over axes of its cell's
        // squared gaps (Arya and Mount's incremental distance); else the largest one.
        let additive = space.axis_gaps_add_in_squares();
        self.stack.clear();
        self.stack.push(Visit {
            node: self.root,
            axis: NONE,
            lb_sq: 0.0,
            gap: 0.0,
        });
        if additive {
            self.gaps.clear();
            self.gaps.resize(d, 0.0);
        }
        while let Some(v) = self.stack.pop() {
            if v.node == RESTORE {
                self.gaps[v.axis as usize] = v.gap;
                continue;
            }
            let lb_sq = v.lb_sq;
            if lb_sq >= best_sq {
                continue;
            }
            if v.axis != NONE {
                self.gaps[v.axis as usize] = v.gap;
            }
            let i = v.node as usize;
            let s = &states[i * d..(i + 1) * d];
            let dist_sq = space.distance_squared(query, s);
            if dist_sq < best_sq {
                best_sq = dist_sq;
                best = i;
            }
            let node = self.nodes[i];
            let a = node.axis as usize;
            let split = s[a];
            let x = query[a];
            let (near, far, far_lo, far_hi) = if x < split {
                (node.left, node.right, split, upper[a])
            } else {
                (node.right, node.left, lower[a], split)
            };
            if far != NONE {
                let g = space.axis_gap(a, x, far_lo, far_hi);
                if additive {
                    // The far cell lies inside this one: its gap is at least the old one. It
                    // is searched after the near one, and the gap restored after it.
                    let old = self.gaps[a];
                    let new = old.max(g);
                    let far_lb = lb_sq + (new * new - old * old);
                    if far_lb < best_sq {
                        self.stack.push(Visit {
                            node: RESTORE,
                            axis: a as u32,
                            lb_sq: 0.0,
                            gap: old,
                        });
                        self.stack.push(Visit {
                            node: far,
                            axis: a as u32,
                            lb_sq: far_lb,
                            gap: new,
                        });
                    }
                } else {
                    let far_lb = lb_sq.max(g * g);
                    if far_lb < best_sq {
                        self.stack.push(Visit {
                            node: far,
                            axis: NONE,
                            lb_sq: far_lb,
                            gap: 0.0,
                        });
                    }
                }
            }
            if near != NONE {
                self.stack.push(Visit {
                    node: near,
                    axis: NONE,
                    lb_sq,
                    gap: 0.0,
                });
            }
        }
        Some((
            best,
            space.distance(query, &states[best * d..(best + 1) * d]),
        ))
    }
}

/// A [`LinearScan`] that becomes a [`KdTree`] once it holds `threshold` states.
#[derive(Debug, Clone)]
pub struct AutoNearest {
    threshold: usize,
    linear: LinearScan,
    kd: KdTree,
    kd_active: bool,
}

impl AutoNearest {
    /// Switches to the kd-tree at `threshold` states.
    pub fn new(threshold: usize) -> Self {
        Self {
            threshold,
            linear: LinearScan::new(),
            kd: KdTree::new(),
            kd_active: false,
        }
    }
}

impl Default for AutoNearest {
    fn default() -> Self {
        Self::new(DEFAULT_KD_THRESHOLD)
    }
}

/// Tree size at which [`AutoNearest`] switches to the kd-tree by default.
pub const DEFAULT_KD_THRESHOLD: usize = 1024;

impl NearestNeighbors for AutoNearest {
    fn clear(&mut self) {
        self.linear.clear();
        self.kd.clear();
        self.kd_active = false;
    }

    fn len(&self) -> usize {
        self.linear.len()
    }

    fn insert<S: ConfigurationSpace + ?Sized>(&mut self, space: &S, states: &[f64], index: usize) {
        self.linear.insert(space, states, index);
        if self.kd_active {
            self.kd.insert(space, states, index);
        } else if self.linear.len() >= self.threshold {
            self.kd.clear();
            for i in 0..self.linear.len() {
                self.kd.insert(space, states, i);
            }
            self.kd_active = true;
        }
    }

    fn nearest<S: ConfigurationSpace + ?Sized>(
        &mut self,
        space: &S,
        states: &[f64],
        query: &[f64],
    ) -> Option<(usize, f64)> {
        if self.kd_active {
            self.kd.nearest(space, states, query)
        } else {
            self.linear.nearest(space, states, query)
        }
    }
}
