//! The closed-form queries: signed distances of links to spheres, the nearest link (visited by
//! the links' enclosing capsules), the paper's collision rule, and four poses at once on lanes.

use nalgebra::{Isometry3, Point3, Vector3};
use veer_kinematics::{Lanes, PoseLanes};

use super::{LinkDistance, RobotCollisionModel, check_poses, check_spheres};
use crate::{CollisionError, Result, Sphere};

/// Most active links the nearest-link search orders by their enclosing capsules (on the stack).
const NEAREST_FIRST_MAX: usize = 16;

/// How much the search lowers a world-frame capsule bound to keep it below the link-frame
/// distance despite rounding (about 1e-15 m), m.
const BOUND_MARGIN_M: f64 = 1e-9;

/// Per active link, a world-frame capsule segment (start, start to end): see
/// [`RobotCollisionModel::world_capsules`].
type WorldCapsules = [(Point3<f64>, Vector3<f64>); NEAREST_FIRST_MAX];

/// The certified motion check consults a link's fitted hull when its primitives come closer to
/// a sphere than this (m); farther away their looser bound costs it little.
const LANE_REFINE_BELOW_M: f64 = 0.05;

impl RobotCollisionModel {
    /// Signed distance between link `link` and a sphere (closed form), m; `+inf` for a link without shapes.
    pub fn link_signed_distance(
        &self,
        poses: &[Isometry3<f64>],
        link: usize,
        sphere: &Sphere,
    ) -> Result<f64> {
        check_poses(poses, self.links.len())?;
        self.check_link(link)?;
        sphere.check(0)?;
        let p = poses[link].inverse_transform_point(&sphere.center_m);
        Ok(self.links[link].signed_distance_to_point(&p) - sphere.radius_m)
    }

    /// Signed distance of every link to a sphere (closed form), written to `out` (one per link, m).
    pub fn link_distances(
        &self,
        poses: &[Isometry3<f64>],
        sphere: &Sphere,
        out: &mut [f64],
    ) -> Result<()> {
        check_poses(poses, self.links.len())?;
        sphere.check(0)?;
        if out.len() != self.links.len() {
            return Err(CollisionError::WrongLength {
                what: "out",
                expected: self.links.len(),
                got: out.len(),
            });
        }
        for (i, (link, o)) in self.links.iter().zip(out.iter_mut()).enumerate() {
            let p = poses[i].inverse_transform_point(&sphere.center_m);
            *o = link.signed_distance_to_point(&p) - sphere.radius_m;
        }
        Ok(())
    }

    /// The link nearest to a sphere, with the signed distance and witness points (closed form).
    ///
    /// Returns `None` when no link has a shape.
    pub fn closest(
        &self,
        poses: &[Isometry3<f64>],
        sphere: &Sphere,
    ) -> Result<Option<LinkDistance>> {
        check_poses(poses, self.links.len())?;
        sphere.check(0)?;
        let mut best: Option<(usize, f64)> = None;
        for &l in &self.active {
            let link = &self.links[l];
            let p = poses[l].inverse_transform_point(&sphere.center_m);
            let bound = best.map_or(f64::INFINITY, |(_, d)| d);
            if (p - link.bounding_center_m).norm() - link.bounding_radius_m >= bound {
                continue;
            }
            let d = link.signed_distance_refined_below(&p, bound);
            if d < bound {
                best = Some((l, d));
            }
        }
        Ok(best.map(|(l, sdf)| {
            let link = &self.links[l];
            let p = poses[l].inverse_transform_point(&sphere.center_m);
            // the witness of whichever bound gave the distance: a support plane, or a shape
            let (surface, normal) = match link.hull() {
                Some(h) if sdf > link.signed_distance_refined_below(&p, f64::NEG_INFINITY) => {
                    let (v, n) = h.lower_bound_witness(&p);
                    (p - n * v, n)
                }
                _ => {
                    let c = link
                        .shapes
                        .iter()
                        .map(|s| s.closest(&p))
                        .min_by(|a, b| a.sdf.total_cmp(&b.sdf))
                        .unwrap_or(crate::shape::Closest {
                            sdf,
                            surface: p,
                            normal: nalgebra::Vector3::z(),
                        });
                    (c.surface, c.normal)
                }
            };
            let n_world = poses[l] * normal;
            LinkDistance {
                link: l,
                signed_distance_m: sdf - sphere.radius_m,
                point_on_link_m: poses[l] * surface,
                point_on_sphere_m: sphere.center_m - n_world * sphere.radius_m,
            }
        }))
    }

    /// Minimum signed distance between the arm and any of `spheres`, m (`+inf` when there is
    /// nothing to compare). Bounding spheres skip links that cannot be nearer than the best so far.
    pub fn min_signed_distance(&self, poses: &[Isometry3<f64>], spheres: &[Sphere]) -> Result<f64> {
        check_poses(poses, self.links.len())?;
        check_spheres(spheres)?;
        Ok(self.min_signed_distance_unchecked(poses, spheres))
    }

    /// [`Self::min_signed_distance`] without validating the inputs (they must be finite and of the right length).
    #[inline]
    pub fn min_signed_distance_unchecked(
        &self,
        poses: &[Isometry3<f64>],
        spheres: &[Sphere],
    ) -> f64 {
        let capsules = self.world_capsules(poses);
        spheres.iter().fold(f64::INFINITY, |best, s| {
            self.sphere_min_below(poses, &capsules, s, best)
        })
    }

    /// For each sphere `i`, the minimum signed distance between the arm and it, written to `out[i]` (m).
    pub fn per_sphere_min_signed_distance(
        &self,
        poses: &[Isometry3<f64>],
        spheres: &[Sphere],
        out: &mut [f64],
    ) -> Result<()> {
        check_poses(poses, self.links.len())?;
        check_spheres(spheres)?;
        if out.len() != spheres.len() {
            return Err(CollisionError::WrongLength {
                what: "out",
                expected: spheres.len(),
                got: out.len(),
            });
        }
        self.per_sphere_min_signed_distance_unchecked(poses, spheres, out);
        Ok(())
    }

    /// [`Self::per_sphere_min_signed_distance`] without validation (`out.len() >= spheres.len()`).
    #[inline]
    pub fn per_sphere_min_signed_distance_unchecked(
        &self,
        poses: &[Isometry3<f64>],
        spheres: &[Sphere],
        out: &mut [f64],
    ) {
        let capsules = self.world_capsules(poses);
        for (s, o) in spheres.iter().zip(out.iter_mut()) {
            *o = self.sphere_min_below(poses, &capsules, s, f64::INFINITY);
        }
    }

    /// The world-frame enclosing capsules (segment start, segment) of the first
    /// [`NEAREST_FIRST_MAX`] active links, shared by the spheres of one query.
    #[inline]
    fn world_capsules(&self, poses: &[Isometry3<f64>]) -> WorldCapsules {
        let mut c = [(Point3::origin(), Vector3::zeros()); NEAREST_FIRST_MAX];
        for (c, &l) in c.iter_mut().zip(&self.active) {
            let [a, b] = self.links[l].capsule_m;
            let a = poses[l] * a;
            *c = (a, poses[l] * b - a);
        }
        c
    }

    /// The arm's minimum signed distance to sphere `s`, or `best` when nothing is nearer (m):
    /// exactly the least over the active links of their values (the primitives' distance, raised
    /// by the fitted hull's bounds where there is one).
    ///
    /// The links are visited nearest enclosing capsule first (world frame, `capsules`), and the
    /// search stops at the first whose capsule is no nearer than the best so far: the capsule
    /// encloses the primitives, grown by the hull's excess, so a link's value is never below its
    /// bound. Usually one or two links are evaluated. With more active links than
    /// [`NEAREST_FIRST_MAX`], the rest are visited in order after them.
    #[inline]
    fn sphere_min_below(
        &self,
        poses: &[Isometry3<f64>],
        capsules: &WorldCapsules,
        s: &Sphere,
        mut best: f64,
    ) -> f64 {
        let n = self.active.len().min(NEAREST_FIRST_MAX);
        let mut bound = [f64::INFINITY; NEAREST_FIRST_MAX];
        for ((b, (a, ab)), &l) in bound.iter_mut().zip(capsules).zip(&self.active[..n]) {
            // the world-frame bound differs from the link frame's by rounding: lowered by a
            // margin far above it, it stays a lower bound
            *b = super::clear::point_segment_distance(&s.center_m, a, ab)
                - self.links[l].capsule_radius_m
                - s.radius_m
                - BOUND_MARGIN_M;
        }
        loop {
            let (i, b) = bound[..n]
                .iter()
                .enumerate()
                .fold(
                    (0, f64::INFINITY),
                    |a, (i, &b)| if b < a.1 { (i, b) } else { a },
                );
            if b >= best {
                break;
            }
            bound[i] = f64::INFINITY;
            best = self.link_value_below(poses, self.active[i], s, best);
        }
        for &l in &self.active[n..] {
            let link = &self.links[l];
            let p = poses[l].inverse_transform_point(&s.center_m);
            if (p - link.bounding_center_m).norm() - link.bounding_radius_m - s.radius_m < best {
                best = self.link_value_below(poses, l, s, best);
            }
        }
        best
    }

    /// The least of `best` and link `l`'s value for sphere `s` (m). The value is at least the
    /// primitives' distance lowered by the hull's excess (`d`), and the hull's map is consulted
    /// only where its planes' bound is below `best`: neither step can change the least.
    #[inline]
    fn link_value_below(&self, poses: &[Isometry3<f64>], l: usize, s: &Sphere, best: f64) -> f64 {
        let link = &self.links[l];
        let p = poses[l].inverse_transform_point(&s.center_m);
        let d = link.signed_distance_refined_below(&p, f64::NEG_INFINITY) - s.radius_m;
        if d >= best {
            return best;
        }
        match &link.hull {
            None => d,
            Some(h) => {
                let known = d + s.radius_m;
                let b = h.planes_bound(&p, known);
                if b - s.radius_m < best {
                    best.min(h.map_bound(&p, b) - s.radius_m)
                } else {
                    best
                }
            }
        }
    }

    /// Minimum signed distance of link `l` to any of `spheres` (m) in each of `L` poses of it
    /// (`+inf` without shapes or spheres).
    #[inline(always)]
    pub(crate) fn link_min_lanes<const L: usize>(
        &self,
        pose: &PoseLanes<L>,
        l: usize,
        spheres: &[Sphere],
    ) -> Lanes<L> {
        let link = &self.links[l];
        let mut best = [f64::INFINITY; L];
        for s in spheres {
            let p = pose.inverse_transform_point(&s.center_m);
            let mut d = [f64::INFINITY; L];
            for shape in &link.shapes {
                let ds = shape.signed_distance_lanes(&p);
                for k in 0..L {
                    d[k] = d[k].min(ds[k]);
                }
            }
            if let Some(h) = &link.hull {
                for d in d.iter_mut() {
                    *d -= link.hull_excess_m;
                }
                if (0..L).any(|k| d[k] - s.radius_m < LANE_REFINE_BELOW_M) {
                    d = h.lower_bound_lanes(&p, &d);
                }
            }
            for k in 0..L {
                best[k] = best[k].min(d[k] - s.radius_m);
            }
        }
        best
    }

    /// The paper's collision rule (eq. 11): is the minimum signed distance to any sphere below `margin_m`?
    ///
    /// Stops at the first link and sphere closer than the margin.
    pub fn in_collision(
        &self,
        poses: &[Isometry3<f64>],
        spheres: &[Sphere],
        margin_m: f64,
    ) -> Result<bool> {
        check_poses(poses, self.links.len())?;
        check_spheres(spheres)?;
        if !margin_m.is_finite() {
            return Err(CollisionError::InvalidParameter {
                name: "margin_m",
                value: margin_m,
                reason: "must be finite",
            });
        }
        for &l in &self.active {
            let link = &self.links[l];
            for s in spheres {
                let p = poses[l].inverse_transform_point(&s.center_m);
                let lb = (p - link.bounding_center_m).norm() - link.bounding_radius_m - s.radius_m;
                if lb >= margin_m {
                    continue;
                }
                if link.signed_distance_refined_below(&p, margin_m + s.radius_m) - s.radius_m
                    < margin_m
                {
                    return Ok(true);
                }
            }
        }
        Ok(false)
    }
}
