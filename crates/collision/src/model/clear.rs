//! Threshold queries: is the arm farther than a threshold from every sphere?
//!
//! [`RobotCollisionModel::clear_of_unchecked`] gives exactly the answer of
//! `min_signed_distance_unchecked(poses, spheres) > threshold`, but decides it by bounds where
//! they suffice: a planner's validity check only needs the comparison, and most link–sphere
//! pairs are far enough apart that the link's bounding sphere or enclosing capsule, against a
//! sphere or a capsule around a run of spheres, settles them without the link's shapes.
//!
//! Why the answer is the same. The full query is the least, over all link–sphere pairs, of
//! their values: for a link without a fitted hull its primitives' signed distance (`d`), for
//! one with a hull the hull's lower bound raised from `d` (never below `d`, up to rounding). It
//! skips a pair only on a bound that is no nearer than a value it already has. Every value is
//! at least `d`, and `d` at least the distance from the sphere to the link's bounding sphere or
//! capsule (both enclose the shapes, grown by the hull's excess).
//!
//! - *Clear.* Every pair is bounded above the threshold by more than [`DECIDE_EPS_M`] (by those
//!   enclosing volumes, or `d`), or has the very value the full query would compute (same
//!   inputs, same operations, same bits) above it. Then the least value is above the threshold.
//! - *Not clear.* Some pair's value `v` is below the threshold by more than [`DECIDE_EPS_M`];
//!   the least value is at most `v`. In the ambiguous band around the threshold the full query
//!   answers.
//!
//! The per-link clearances that [`RobotCollisionModel::clear_of_unchecked`] can report are lower
//! bounds of the primitives' distance `d` over the spheres. `d` is the distance from the sphere's
//! centre to the link's shapes (outside them), less constants, so it drops by at most as much as
//! the shapes move (see [`RobotCollisionModel::displacement_rates`]): a clearance certifies
//! nearby configurations without another query.

use nalgebra::{Isometry3, Point3, Vector3};

use super::RobotCollisionModel;
use crate::Sphere;

/// Slack of every decision taken on bounds, m: far above the rounding of the metre-sized
/// quantities involved (about 1e-15 m), far below any clearance that matters. Pairs whose
/// values fall within it of the threshold are left to the full query.
pub const DECIDE_EPS_M: f64 = 1e-9;

/// Most spheres in one subgroup of a [`SphereSet`] (a group holds any number of subgroups).
const SUBGROUP_MAX: usize = 8;

/// A group's capsule may be this much wider than its widest sphere (else the run is split).
const GROUP_SLACK: f64 = 1.5;

/// A run of consecutive spheres of a [`SphereSet`] (`start..end`, or subgroups `start..end` of
/// a group) and a capsule (segment `a`–`a + ab`, `radius`) enclosing every one of them.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Group {
    a: Point3<f64>,
    ab: Vector3<f64>,
    /// `1 / |ab|²`, 0 for a point.
    inv_len_sq: f64,
    radius: f64,
    start: usize,
    end: usize,
}

/// A lower bound of the distance between the segments `p0`–`p0 + dp` and `q0`–`q0 + dq`:
/// how far apart they lie along the direction between their (computed) closest points. Any
/// direction gives a lower bound this way, so rounding in the closest points can only loosen
/// it.
#[inline]
fn segment_segment_lower_bound(
    p0: &Point3<f64>,
    dp: &Vector3<f64>,
    q0: &Point3<f64>,
    dq: &Vector3<f64>,
) -> f64 {
    // closest points (Ericson, Real-Time Collision Detection, 5.1.9)
    let r = p0 - q0;
    let (a, e, f) = (dp.norm_squared(), dq.norm_squared(), dq.dot(&r));
    let tiny = 1e-18;
    let (s, t) = if a <= tiny && e <= tiny {
        (0.0, 0.0)
    } else if a <= tiny {
        (0.0, (f / e).clamp(0.0, 1.0))
    } else {
        let c = dp.dot(&r);
        if e <= tiny {
            ((-c / a).clamp(0.0, 1.0), 0.0)
        } else {
            let b = dp.dot(dq);
            let denom = a * e - b * b;
            let s = if denom > 0.0 {
                ((b * f - c * e) / denom).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let t = (b * s + f) / e;
            if t < 0.0 {
                ((-c / a).clamp(0.0, 1.0), 0.0)
            } else if t > 1.0 {
                (((b - c) / a).clamp(0.0, 1.0), 1.0)
            } else {
                (s, t)
            }
        }
    };
    let n = (q0 + dq * t) - (p0 + dp * s);
    let len = n.norm();
    if len.is_nan() || len <= 1e-12 {
        return 0.0;
    }
    let n = n / len;
    let (p_a, p_b) = (n.dot(&p0.coords), n.dot(&(p0 + dp).coords));
    let (q_a, q_b) = (n.dot(&q0.coords), n.dot(&(q0 + dq).coords));
    (q_a.min(q_b) - p_a.max(p_b)).max(0.0)
}

/// Distance from `p` to the segment `a`–`a + ab`.
#[inline]
pub(super) fn point_segment_distance(p: &Point3<f64>, a: &Point3<f64>, ab: &Vector3<f64>) -> f64 {
    let len_sq = ab.norm_squared();
    let ap = p - a;
    let t = if len_sq > 0.0 {
        (ap.dot(ab) / len_sq).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (ap - ab * t).norm()
}

impl Group {
    /// Distance from `p` to the capsule's segment.
    #[inline]
    fn segment_distance(&self, p: &Point3<f64>) -> f64 {
        let ap = p - self.a;
        let t = (ap.dot(&self.ab) * self.inv_len_sq).clamp(0.0, 1.0);
        (ap - self.ab * t).norm()
    }
}

/// Spheres for [`RobotCollisionModel::clear_of_unchecked`]: in their order, with runs of
/// consecutive overlapping spheres (such as the spheres covering an obstacle's swept segment)
/// grouped in enclosing capsules, and each run cut into subgroups of at most eight with
/// capsules of their own, so that a link far from a run skips all of its spheres at once, and
/// one near it the parts of the run that are not.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SphereSet {
    spheres: Vec<Sphere>,
    /// Runs, over `subgroups`.
    groups: Vec<Group>,
    /// Parts of runs, over `spheres`.
    subgroups: Vec<Group>,
}

impl SphereSet {
    /// The set of `spheres` (valid ones: finite, see [`Sphere::validate`]).
    pub fn new(spheres: &[Sphere]) -> Self {
        let mut set = Self::default();
        set.assign(spheres);
        set
    }

    /// Replaces the spheres, reusing the buffers.
    pub fn assign(&mut self, spheres: &[Sphere]) {
        self.spheres.clear();
        self.spheres.extend_from_slice(spheres);
        self.groups.clear();
        self.subgroups.clear();
        let mut start = 0;
        while start < spheres.len() {
            let mut end = start + 1;
            let mut widest = spheres[start].radius_m;
            while end < spheres.len() {
                let (p, q) = (&spheres[end - 1], &spheres[end]);
                if (q.center_m - p.center_m).norm() > p.radius_m + q.radius_m {
                    break;
                }
                let wider = widest.max(q.radius_m);
                if Self::capsule(spheres, start, end + 1).radius > GROUP_SLACK * wider {
                    break;
                }
                widest = wider;
                end += 1;
            }
            let first = self.subgroups.len();
            for a in (start..end).step_by(SUBGROUP_MAX) {
                self.subgroups
                    .push(Self::capsule(spheres, a, (a + SUBGROUP_MAX).min(end)));
            }
            let mut group = Self::capsule(spheres, start, end);
            (group.start, group.end) = (first, self.subgroups.len());
            self.groups.push(group);
            start = end;
        }
    }

    /// The capsule from the first to the last centre of `spheres[start..end]` enclosing them
    /// (its radius padded against rounding).
    fn capsule(spheres: &[Sphere], start: usize, end: usize) -> Group {
        let a = spheres[start].center_m;
        let ab = spheres[end - 1].center_m - a;
        let len_sq = ab.norm_squared();
        let mut g = Group {
            a,
            ab,
            inv_len_sq: if len_sq > 0.0 { 1.0 / len_sq } else { 0.0 },
            radius: 0.0,
            start,
            end,
        };
        let radius = spheres[start..end]
            .iter()
            .map(|s| g.segment_distance(&s.center_m) + s.radius_m)
            .fold(0.0, f64::max);
        g.radius = radius * (1.0 + 1e-12) + 1e-12;
        g
    }

    /// The spheres, in the order given.
    pub fn spheres(&self) -> &[Sphere] {
        &self.spheres
    }

    /// Number of groups (runs sharing a capsule).
    pub fn num_groups(&self) -> usize {
        self.groups.len()
    }

    /// Number of subgroups (parts of runs with capsules of their own).
    pub fn num_subgroups(&self) -> usize {
        self.subgroups.len()
    }
}

impl RobotCollisionModel {
    /// Whether the arm is farther than `threshold_m` from every sphere: exactly
    /// `self.min_signed_distance_unchecked(poses, set.spheres()) > threshold_m`, decided by
    /// bounds where they suffice (the module's docs say why the answer is the same), by the
    /// full query otherwise.
    ///
    /// With `clearance` (one entry per link), when the answer is `true`, writes for each link a
    /// lower bound of its primitives' signed distance to the nearest sphere, less the hull's
    /// excess (`+inf` for links without shapes), m: no link–sphere value of the full query is
    /// below it, and it drops by at most as far as the link's shapes move. Where the full query
    /// answered, the entries are `-inf`. When the answer is `false` they are unspecified.
    ///
    /// Inputs as for [`Self::min_signed_distance_unchecked`] (`clearance.len() >= num_links`).
    pub fn clear_of_unchecked(
        &self,
        poses: &[Isometry3<f64>],
        set: &SphereSet,
        threshold_m: f64,
        mut clearance: Option<&mut [f64]>,
    ) -> bool {
        if let Some(c) = clearance.as_deref_mut() {
            c.fill(f64::INFINITY);
        }
        let decided = self.decide_clear_of_links_unchecked(
            poses,
            set,
            threshold_m,
            &self.active,
            clearance.as_deref_mut(),
        );
        if let Some(clear) = decided {
            return clear;
        }
        if let Some(c) = clearance {
            c.fill(f64::NEG_INFINITY);
        }
        self.min_signed_distance_unchecked(poses, &set.spheres) > threshold_m
    }

    /// [`Self::clear_of_unchecked`]'s decision by bounds for the links in `links` alone (active
    /// links, see [`Self::active_links`]): `Some(true)` when every value of theirs is above
    /// `threshold_m` (so the full query's minimum is above it when every other link's values
    /// are), `Some(false)` when the full query's minimum is at or below it (one of theirs is
    /// below by more than [`DECIDE_EPS_M`], see the module's docs), `None` when the bounds
    /// cannot tell (always for a model with mesh primitives, whose distances come from parry's
    /// iterative projection). `poses` need only be right for the listed links.
    ///
    /// With `clearance`, on `Some(true)`, writes the listed links' entries as
    /// [`Self::clear_of_unchecked`] does, and leaves the others as they are.
    pub fn decide_clear_of_links_unchecked(
        &self,
        poses: &[Isometry3<f64>],
        set: &SphereSet,
        threshold_m: f64,
        links: &[usize],
        mut clearance: Option<&mut [f64]>,
    ) -> Option<bool> {
        // mesh hulls' distances come from an iterative projection, not within the slack
        if !self.closed_form || !threshold_m.is_finite() {
            return None;
        }
        let hi = threshold_m + DECIDE_EPS_M;
        let lo = threshold_m - DECIDE_EPS_M;
        for &l in links {
            let link = &self.links[l];
            let pose = &poses[l];
            // two bounds of a sphere's distance to the link: its bounding sphere's (cheap) and
            // its enclosing capsule's (tighter for elongated links)
            let center = pose * link.bounding_center_m;
            let reach = link.bounding_radius_m;
            let cap_a = pose * link.capsule_m[0];
            let cap_ab = pose * link.capsule_m[1] - cap_a;
            let cap_r = link.capsule_radius_m;
            // the link's clearance so far from the capsule and the shapes (`clear`), and the
            // two lowest bounds of the groups and subgroups the bounding sphere settled
            // (`loose`, sharpened by the capsule at the end)
            let mut clear = f64::INFINITY;
            let mut loose: [(f64, Option<&Group>); 2] = [(f64::INFINITY, None); 2];
            fn settle<'g>(loose: &mut [(f64, Option<&'g Group>); 2], lb: f64, g: &'g Group) {
                if lb < loose[0].0 {
                    *loose = [(lb, Some(g)), loose[0]];
                } else if lb < loose[1].0 {
                    loose[1] = (lb, Some(g));
                }
            }
            for g in &set.groups {
                let parts = &set.subgroups[g.start..g.end];
                if parts.len() > 1 || parts[0].end - parts[0].start > 1 {
                    let ball = g.segment_distance(&center) - reach - g.radius;
                    if ball > hi {
                        settle(&mut loose, ball, g);
                        continue;
                    }
                }
                for sub in parts {
                    let members = &set.spheres[sub.start..sub.end];
                    if parts.len() > 1 && members.len() > 1 {
                        let ball = sub.segment_distance(&center) - reach - sub.radius;
                        if ball > hi {
                            settle(&mut loose, ball, sub);
                            continue;
                        }
                    }
                    for s in members {
                        let ball = (s.center_m - center).norm() - reach - s.radius_m;
                        if ball > hi && ball >= clear {
                            continue;
                        }
                        let lb = ball.max(
                            point_segment_distance(&s.center_m, &cap_a, &cap_ab)
                                - cap_r
                                - s.radius_m,
                        );
                        if lb > hi {
                            clear = clear.min(lb);
                            continue;
                        }
                        // From here on, what `link_value_below` computes for the pair,
                        // operation for operation.
                        let p = pose.inverse_transform_point(&s.center_m);
                        let d =
                            link.signed_distance_refined_below(&p, f64::NEG_INFINITY) - s.radius_m;
                        clear = clear.min(d);
                        let v = match &link.hull {
                            None => d,
                            // the hull's value is at least `d`
                            Some(_) if d > hi => continue,
                            Some(h) => {
                                let known = d + s.radius_m;
                                let b = h.planes_bound(&p, known);
                                h.map_bound(&p, b) - s.radius_m
                            }
                        };
                        if v > threshold_m {
                            continue;
                        }
                        return (v <= lo).then_some(false);
                    }
                }
            }
            if let [(lb, Some(g)), (next, _)] = loose
                && lb < clear
            {
                let sharp = lb.max(
                    segment_segment_lower_bound(&cap_a, &cap_ab, &g.a, &g.ab) - cap_r - g.radius,
                );
                clear = clear.min(sharp).min(next);
            }
            if let Some(c) = clearance.as_deref_mut() {
                c[l] = clear;
            }
        }
        Some(true)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use veer_kinematics::Robot;

    /// A small deterministic generator (the tests need no `rand`).
    struct Lcg(u64);

    impl Lcg {
        fn unit(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }

        fn range(&mut self, lo: f64, hi: f64) -> f64 {
            lo + (hi - lo) * self.unit()
        }
    }

    /// Spheres like the planner's: the covers of two swept segments (overlapping runs), plus
    /// two loose spheres.
    fn scene(rng: &mut Lcg) -> Vec<Sphere> {
        let mut out = Vec::new();
        for _ in 0..2 {
            let r = rng.range(0.03, 0.12);
            let a = Point3::new(
                rng.range(-0.8, 0.8),
                rng.range(-0.8, 0.8),
                rng.range(0.0, 1.3),
            );
            let b = Point3::new(
                rng.range(-0.8, 0.8),
                rng.range(-0.8, 0.8),
                rng.range(0.0, 1.3),
            );
            let n = ((b - a).norm() / (0.5 * r)).ceil().max(1.0) as usize;
            let rr = (r * r + 0.0625 * r * r).sqrt();
            for i in 0..=n {
                out.push(Sphere::new(a + (b - a) * (i as f64 / n as f64), rr));
            }
        }
        for _ in 0..2 {
            let c = Point3::new(
                rng.range(-0.8, 0.8),
                rng.range(-0.8, 0.8),
                rng.range(0.0, 1.3),
            );
            out.push(Sphere::new(c, rng.range(0.02, 0.1)));
        }
        out
    }

    fn random_q(robot: &Robot, rng: &mut Lcg) -> Vec<f64> {
        robot
            .lower_limits()
            .iter()
            .zip(robot.upper_limits())
            .map(|(lo, hi)| rng.range(lo.max(-3.0), hi.min(3.0)))
            .collect()
    }

    /// The decision is the full query's comparison, at random configurations and scenes and at
    /// thresholds on and around the minimum (down to one rounding step), and the clearances it
    /// reports are lower bounds of every pair's primitive distance.
    #[test]
    fn same_answer_as_the_full_query() {
        let robot = Robot::kuka_iiwa();
        let model = RobotCollisionModel::from_robot(&robot).unwrap();
        let mut rng = Lcg(7);
        let mut poses = vec![Isometry3::identity(); robot.num_links()];
        let mut clearance = vec![0.0; robot.num_links()];
        let (mut clear, mut blocked) = (0, 0);
        // how often the bounds decide each way, and how often the full query answers
        let mut decided = [0usize; 3];
        for _ in 0..400 {
            let spheres = scene(&mut rng);
            let set = SphereSet::new(&spheres);
            assert!(set.num_groups() < spheres.len());
            for _ in 0..10 {
                let q = random_q(&robot, &mut rng);
                robot.fk_unchecked(&q, &mut poses);
                let min = model.min_signed_distance_unchecked(&poses, &spheres);
                let ulp = f64::EPSILON * min.abs().max(1e-300);
                let mut thresholds = vec![rng.range(-0.05, 0.3), 0.03, 0.0];
                for off in [
                    0.0, ulp, -ulp, 1e-12, -1e-12, 1e-9, -1e-9, 1e-6, -1e-6, 0.02, -0.02,
                ] {
                    thresholds.push(min + off);
                }
                for t in thresholds {
                    let want = min > t;
                    let bounds = model.decide_clear_of_links_unchecked(
                        &poses,
                        &set,
                        t,
                        model.active_links(),
                        None,
                    );
                    decided[match bounds {
                        Some(true) => 0,
                        Some(false) => 1,
                        None => 2,
                    }] += 1;
                    assert!(
                        bounds.is_none_or(|b| b == want),
                        "threshold {t}, minimum {min}"
                    );
                    assert_eq!(model.clear_of_unchecked(&poses, &set, t, None), want);
                    let got = model.clear_of_unchecked(&poses, &set, t, Some(&mut clearance));
                    assert_eq!(got, want, "threshold {t}, minimum {min}");
                    if want {
                        clear += 1;
                        for &l in model.active_links() {
                            for s in &spheres {
                                let p = poses[l].inverse_transform_point(&s.center_m);
                                let d = model.links[l]
                                    .signed_distance_refined_below(&p, f64::NEG_INFINITY)
                                    - s.radius_m;
                                assert!(clearance[l] <= d + 1e-12, "link {l}");
                            }
                        }
                    } else {
                        blocked += 1;
                    }
                }
            }
        }
        assert!(
            clear > 1000 && blocked > 1000,
            "{clear} clear, {blocked} blocked"
        );
        assert!(decided.iter().all(|&n| n > 500), "{decided:?}");
    }

    /// The segment bound never exceeds the distance between any two points of the segments,
    /// and meets it for segments apart.
    #[test]
    fn segment_bound_is_a_lower_bound() {
        let mut rng = Lcg(3);
        let pt = |rng: &mut Lcg| {
            Point3::new(
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
            )
        };
        for i in 0..20_000 {
            let (p0, q0) = (pt(&mut rng), pt(&mut rng));
            let scale = if i % 3 == 0 { 0.0 } else { 1.0 };
            let dp = (pt(&mut rng) - p0) * scale;
            // some parallel pairs
            let dq = if i % 5 == 0 {
                dp * 0.7
            } else {
                pt(&mut rng) - q0
            };
            let lb = segment_segment_lower_bound(&p0, &dp, &q0, &dq);
            let mut min = f64::INFINITY;
            for a in 0..=40 {
                for b in 0..=40 {
                    let x = p0 + dp * (a as f64 / 40.0);
                    let y = q0 + dq * (b as f64 / 40.0);
                    min = min.min((y - x).norm());
                }
            }
            assert!(lb >= 0.0 && lb <= min + 1e-12, "{lb} > {min}");
            assert!(lb >= min - 0.1, "{lb} far below {min}");
        }
    }

    /// Every link's capsule encloses its shapes: no point of a shape lies outside it.
    #[test]
    fn link_capsules_enclose_the_shapes() {
        let model = RobotCollisionModel::from_robot(&Robot::kuka_iiwa()).unwrap();
        let mut rng = Lcg(5);
        for &l in model.active_links() {
            let link = &model.links[l];
            let [a, b] = link.capsule_m;
            assert!(link.capsule_radius_m <= link.bounding_radius_m);
            for _ in 0..20_000 {
                let p = link.bounding_center_m
                    + Vector3::new(
                        rng.range(-1.0, 1.0),
                        rng.range(-1.0, 1.0),
                        rng.range(-1.0, 1.0),
                    ) * link.bounding_radius_m;
                let inside = link
                    .shapes
                    .iter()
                    .any(|s| s.signed_distance_to_point(&p) <= 0.0);
                if inside {
                    let from_axis = point_segment_distance(&p, &a, &(b - a));
                    assert!(from_axis <= link.capsule_radius_m, "link {l}");
                }
            }
        }
    }

    /// Runs of overlapping spheres share a capsule; spheres apart do not.
    #[test]
    fn groups_enclose_their_runs() {
        let chain: Vec<Sphere> = (0..20)
            .map(|i| Sphere::new(Point3::new(0.04 * i as f64, 0.0, 0.5), 0.09))
            .chain([Sphere::new(Point3::new(3.0, 0.0, 0.0), 0.1)])
            .collect();
        let set = SphereSet::new(&chain);
        assert_eq!((set.num_groups(), set.num_subgroups()), (2, 4));
        for g in &set.groups {
            for sub in &set.subgroups[g.start..g.end] {
                for s in &chain[sub.start..sub.end] {
                    assert!(sub.segment_distance(&s.center_m) + s.radius_m <= sub.radius);
                    assert!(g.segment_distance(&s.center_m) + s.radius_m <= g.radius);
                }
            }
        }
        assert_eq!(set.spheres(), &chain[..]);
        assert_eq!(SphereSet::new(&[]).num_groups(), 0);
    }
}
