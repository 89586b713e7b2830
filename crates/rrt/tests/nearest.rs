//! The kd-tree and the automatic switch find exactly what a linear scan finds.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use veer_rrt::{AutoNearest, ConfigurationSpace, JointSpace, KdTree, LinearScan, NearestNeighbors};

/// A [`JointSpace`] that keeps the trait's defaults for `distance_squared` and
/// `axis_gaps_add_in_squares`: the kd-tree then prunes by one axis gap at a time.
struct OneGapAtATime(JointSpace);

impl ConfigurationSpace for OneGapAtATime {
    fn dimension(&self) -> usize {
        self.0.dimension()
    }
    fn lower_bounds(&self) -> &[f64] {
        self.0.lower_bounds()
    }
    fn upper_bounds(&self) -> &[f64] {
        self.0.upper_bounds()
    }
    fn sample_uniform(&self, rng: &mut impl Rng, out: &mut [f64]) {
        self.0.sample_uniform(rng, out)
    }
    fn distance(&self, a: &[f64], b: &[f64]) -> f64 {
        self.0.distance(a, b)
    }
    fn interpolate(&self, from: &[f64], to: &[f64], t: f64, out: &mut [f64]) {
        self.0.interpolate(from, to, t, out)
    }
    fn satisfies_bounds(&self, state: &[f64]) -> bool {
        self.0.satisfies_bounds(state)
    }
    fn enforce_bounds(&self, state: &mut [f64]) {
        self.0.enforce_bounds(state)
    }
    fn axis_gap(&self, axis: usize, x: f64, lo: f64, hi: f64) -> f64 {
        self.0.axis_gap(axis, x, lo, hi)
    }
}

fn compare<S: ConfigurationSpace>(space: &S, n: usize, queries: usize, seed: u64, clustered: bool) {
    let d = space.dimension();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut states = Vec::with_capacity(n * d);
    let mut lin = LinearScan::new();
    let mut kd = KdTree::new();
    let mut auto = AutoNearest::new(50);
    let mut q = vec![0.0; d];
    for i in 0..n {
        if clustered && i > 0 {
            // like an RRT: a small step from a previous state
            let j = rng.random_range(0..i);
            let prev: Vec<f64> = states[j * d..(j + 1) * d].to_vec();
            for k in 0..d {
                q[k] = prev[k] + rng.random_range(-0.05..0.05);
            }
            space.enforce_bounds(&mut q);
        } else {
            space.sample_uniform(&mut rng, &mut q);
        }
        states.extend_from_slice(&q);
        lin.insert(space, &states, i);
        kd.insert(space, &states, i);
        auto.insert(space, &states, i);
        if i % 97 == 0 || i == n - 1 {
            for _ in 0..queries {
                space.sample_uniform(&mut rng, &mut q);
                let (il, dl) = lin.nearest(space, &states, &q).unwrap();
                let (ik, dk) = kd.nearest(space, &states, &q).unwrap();
                let (ia, da) = auto.nearest(space, &states, &q).unwrap();
                assert_eq!(dl, dk, "kd-tree distance differs at size {}", i + 1);
                assert_eq!(dl, da);
                assert_eq!(dl, space.distance(&q, &states[il * d..(il + 1) * d]));
                assert_eq!(dk, space.distance(&q, &states[ik * d..(ik + 1) * d]));
                assert_eq!(da, space.distance(&q, &states[ia * d..(ia + 1) * d]));
            }
        }
    }
    assert_eq!(kd.len(), n);
    // rebuilding keeps the tree shallow
    assert!(
        kd.depth() <= 4 * (usize::BITS - n.leading_zeros()) as usize + 8,
        "depth {}",
        kd.depth()
    );
}

#[test]
fn kd_tree_matches_linear_scan_in_boxes() {
    compare(&JointSpace::cube(2, -1.0, 1.0).unwrap(), 3000, 20, 1, false);
    compare(&JointSpace::cube(7, -3.0, 3.0).unwrap(), 3000, 20, 2, false);
    compare(&JointSpace::cube(7, -3.0, 3.0).unwrap(), 2000, 20, 3, true);
}

#[test]
fn kd_tree_matches_linear_scan_with_wrapping_axes() {
    let pi = std::f64::consts::PI;
    let space = JointSpace::new(vec![-pi; 3], vec![pi; 3])
        .unwrap()
        .with_continuous(0)
        .unwrap()
        .with_continuous(2)
        .unwrap();
    compare(&space, 3000, 30, 4, false);
    compare(&space, 2000, 30, 5, true);
}

#[test]
fn kd_tree_matches_linear_scan_when_gaps_do_not_add() {
    let space = OneGapAtATime(JointSpace::cube(7, -3.0, 3.0).unwrap());
    assert!(!space.axis_gaps_add_in_squares());
    compare(&space, 2000, 20, 6, false);
    compare(&space, 2000, 20, 7, true);
}

#[test]
fn empty_structures_have_no_nearest() {
    let space = JointSpace::cube(2, 0.0, 1.0).unwrap();
    assert!(
        LinearScan::new()
            .nearest(&space, &[], &[0.5, 0.5])
            .is_none()
    );
    assert!(KdTree::new().nearest(&space, &[], &[0.5, 0.5]).is_none());
    assert!(
        AutoNearest::default()
            .nearest(&space, &[], &[0.5, 0.5])
            .is_none()
    );
}

/// The linear scan's bulk path (a plain Euclidean space) finds the same state as the one state
/// at a time path (a space that does not say it is plain), the first of equally near ones
/// included, also after clearing.
#[test]
fn bulk_scan_matches_scan_one_state_at_a_time() {
    let plain = JointSpace::cube(7, -3.0, 3.0).unwrap();
    assert!(plain.is_plain_euclidean());
    let other = OneGapAtATime(JointSpace::cube(7, -3.0, 3.0).unwrap());
    assert!(!other.is_plain_euclidean());
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    for round in 0..2 {
        let (mut bulk, mut one) = (LinearScan::new(), LinearScan::new());
        let mut states: Vec<f64> = Vec::new();
        let mut q = [0.0; 7];
        for i in 0..203 {
            if i % 5 == 4 {
                // a copy of an earlier state: ties
                let j = rng.random_range(0..i);
                q.copy_from_slice(&states[j * 7..(j + 1) * 7]);
            } else {
                plain.sample_uniform(&mut rng, &mut q);
            }
            states.extend_from_slice(&q);
            bulk.insert(&plain, &states, i);
            one.insert(&other, &states, i);
            for k in 0..4 {
                // queries on stored states hit their ties exactly
                let query: Vec<f64> = if k == 0 {
                    states[rng.random_range(0..=i) * 7..][..7].to_vec()
                } else {
                    let mut r = [0.0; 7];
                    plain.sample_uniform(&mut rng, &mut r);
                    r.to_vec()
                };
                let a = bulk.nearest(&plain, &states, &query).unwrap();
                let b = one.nearest(&other, &states, &query).unwrap();
                assert_eq!(a, b, "round {round}, {} states", i + 1);
            }
        }
        bulk.clear();
        one.clear();
        assert!(bulk.is_empty() && bulk.nearest(&plain, &[], &q).is_none());
    }
}
