//! [`CertifiedChecker`]: the planners' validity check, skipping collision queries a recent
//! state's clearances already answer.

use nalgebra::Isometry3;
use veer_collision::{DECIDE_EPS_M, ObstacleMotion, Sphere, SphereSet};
use veer_rrt::{StateValidityChecker, TimedValidityChecker};

use super::Planning;
use crate::scene::SphereMotion;

/// States whose clearance certificates [`CertifiedChecker`] keeps.
const CERTIFICATES: usize = 16;

/// Slack of a certificate, m: covers the rounding of the displacement bound (see
/// [`DECIDE_EPS_M`]).
const CERTIFICATE_EPS_M: f64 = 2.0 * DECIDE_EPS_M;

/// The planner's validity check (`Planning::valid`, the same answer for every state), which
/// skips the collision query, or part of it, where a recent check certifies the state: against
/// fixed spheres ([`StateValidityChecker`]), or against moving ones at a given time
/// ([`TimedValidityChecker`]).
///
/// A valid state `c` comes with per-link clearances (see
/// [`RobotCollisionModel::clear_of_unchecked`]): lower bounds of each link's primitive distance
/// to the spheres, which no value of the collision query falls below and which drop by at most
/// as far as the link's shapes and the spheres move. Along the straight joint motion from `c` to
/// `q` no point of link `l` moves farther than `sum_j rates[l][j] |q_j - c_j|`, and no sphere
/// farther than its speed times the time between the two states, so when their sum is below
/// link `l`'s clearance less the threshold, every value of link `l` at `q` is above the
/// threshold, and its clearance at `q` is at least the difference. When that holds for every
/// link, `q` is valid without a query; otherwise the query examines the links it does not hold
/// for. The planners (RRT-Connect, shortcutting, the discrete motion validator, the space-time
/// RRT) ask exactly what they asked before and get the same answers.
pub(crate) struct CertifiedChecker<'a, 'p> {
    planning: &'a Planning<'p>,
    /// The moving obstacles (space-time checks), or none (the spheres of `set` stay).
    obstacles: Option<&'a [(f64, SphereMotion)]>,
    set: SphereSet,
    spheres: Vec<Sphere>,
    poses: Vec<Isometry3<f64>>,
    /// Per link (robot order), the clearance of the state being checked, m.
    clearance: Vec<f64>,
    /// The active links.
    links: Vec<usize>,
    /// Coordinates of a certified state: the joints, and the time for space-time checks.
    width: usize,
    /// Per active link, `width` rates: how far its shapes can move per unit of each joint
    /// ([`RobotCollisionModel::displacement_rates`]), and how far the spheres per second.
    rates: Vec<f64>,
    /// Scratch: the state being checked (`width` values), and the active links a certificate
    /// does not cover (indices into `links`, then link indices for the query).
    state: Vec<f64>,
    uncovered: Vec<usize>,
    /// Up to [`CERTIFICATES`] certificates that may cover a state whole, the newest at
    /// `newest`, each `2 width` values: the state; per coordinate the largest over the links of
    /// its rate over the link's margin (clearance less threshold less slack).
    certs: Vec<f64>,
    count: usize,
    newest: usize,
    /// The last valid state whose links had a query or a certificate (empty before the first),
    /// and each active link's clearance there, m.
    last_state: Vec<f64>,
    last_clearance: Vec<f64>,
    /// Collision queries made.
    #[cfg(test)]
    pub(super) queries: usize,
}

impl<'a, 'p> CertifiedChecker<'a, 'p> {
    pub(super) fn new(
        planning: &'a Planning<'p>,
        spheres: &[Sphere],
        obstacles: Option<&'a [(f64, SphereMotion)]>,
    ) -> Self {
        let links = planning.model.active_links().to_vec();
        let dof = planning.robot.dof();
        let width = dof + usize::from(obstacles.is_some());
        let speed = obstacles
            .unwrap_or_default()
            .iter()
            .map(|(_, m)| m.max_speed_mps())
            .fold(0.0, f64::max);
        let mut rates = Vec::with_capacity(links.len() * width);
        for &l in &links {
            rates.extend_from_slice(&planning.rates[l * dof..(l + 1) * dof]);
            if obstacles.is_some() {
                rates.push(speed);
            }
        }
        Self {
            planning,
            obstacles,
            set: SphereSet::new(spheres),
            spheres: spheres.to_vec(),
            poses: vec![Isometry3::identity(); planning.robot.num_links()],
            clearance: vec![f64::INFINITY; planning.robot.num_links()],
            width,
            rates,
            state: Vec::with_capacity(width),
            certs: vec![0.0; CERTIFICATES * 2 * width],
            uncovered: Vec::with_capacity(links.len()),
            last_state: Vec::with_capacity(width),
            last_clearance: vec![0.0; links.len()],
            links,
            count: 0,
            newest: 0,
            #[cfg(test)]
            queries: 0,
        }
    }

    /// Whether a kept certificate covers `self.state` whole: `sum_j w_j |x_j - c_j| < 1` with
    /// `w_j = max_l rates[l][j] / margin_l`, which bounds every link's
    /// `sum_j rates[l][j] |x_j - c_j| / margin_l` (the slack below 1 covers the rounding).
    fn covered(&self) -> bool {
        const BELOW: f64 = 1.0 - 1e-12;
        let width = self.width;
        let x = &self.state[..width];
        // newest first: consecutive checks along a motion are the likeliest to be covered
        for i in 0..self.count {
            let slot = if i <= self.newest {
                self.newest - i
            } else {
                self.newest + self.count - i
            };
            let cert = &self.certs[2 * width * slot..2 * width * (slot + 1)];
            let (c, w) = cert.split_at(width);
            let mut s = 0.0;
            let mut k = 0;
            // the sum only grows: stop once it reaches the bound
            while k < width && s < BELOW {
                s += w[k] * (x[k] - c[k]).abs();
                k += 1;
            }
            if s < BELOW {
                return true;
            }
        }
        false
    }

    /// The links the last valid state does not cover at `self.state` (into `self.uncovered`),
    /// and the clearances it gives the others (into `self.clearance`).
    fn cover_links(&mut self) {
        self.uncovered.clear();
        if self.last_state.is_empty() {
            self.uncovered.extend(0..self.links.len());
            return;
        }
        let threshold = self.planning.threshold_m;
        let width = self.width;
        let (x, c) = (&self.state[..width], &self.last_state[..width]);
        for (i, (&l, &cl)) in self.links.iter().zip(&self.last_clearance).enumerate() {
            // a link is left out of the query only while it keeps half its margin: the
            // clearance it is given (`cl - moved`) seeds the next certificates, and a query's
            // fresh one covers more of the states after
            let limit = 0.5 * (cl - threshold - CERTIFICATE_EPS_M);
            let rates = &self.rates[i * width..(i + 1) * width];
            let mut moved = 0.0;
            let mut k = 0;
            while k < width && moved < limit {
                moved += rates[k] * (x[k] - c[k]).abs();
                k += 1;
            }
            // with slack for the rounding of `moved`
            let moved = moved * (1.0 + 1e-12) + 1e-12;
            if k == width && moved < limit {
                self.clearance[l] = cl - moved;
            } else {
                self.uncovered.push(i);
            }
        }
    }

    /// Keeps the certificate of the valid `self.state`, whose clearances are in
    /// `self.clearance`.
    fn remember(&mut self) {
        self.last_state.clear();
        self.last_state.extend_from_slice(&self.state);
        for (cl, &l) in self.last_clearance.iter_mut().zip(&self.links) {
            *cl = self.clearance[l];
        }
        let threshold = self.planning.threshold_m;
        let margin = |l: usize| self.clearance[l] - threshold - CERTIFICATE_EPS_M;
        if !self.links.iter().all(|&l| margin(l) > 0.0) {
            // some link needs a query anywhere else: no whole cover
            return;
        }
        let width = self.width;
        let stride = 2 * width;
        let slot = if self.count == 0 {
            0
        } else {
            (self.newest + 1) % CERTIFICATES
        };
        let cert = &mut self.certs[slot * stride..(slot + 1) * stride];
        let (c, w) = cert.split_at_mut(width);
        c.copy_from_slice(&self.state);
        w.fill(0.0);
        for (i, &l) in self.links.iter().enumerate() {
            let m = margin(l);
            let row = &self.rates[i * width..(i + 1) * width];
            for (w, r) in w.iter_mut().zip(row) {
                *w = w.max(r / m);
            }
        }
        self.newest = slot;
        self.count = (self.count + 1).min(CERTIFICATES);
    }

    /// Checks the joint values `self.state[..dof]` at time `t_s` (the spheres' positions then,
    /// for space-time checks).
    fn check(&mut self, t_s: f64) -> bool {
        if self.covered() {
            return true;
        }
        self.cover_links();
        let p = self.planning;
        let dof = p.robot.dof();
        if !self.uncovered.is_empty() {
            #[cfg(test)]
            {
                self.queries += 1;
            }
            if let Some(obstacles) = self.obstacles {
                for (s, (r, m)) in self.spheres.iter_mut().zip(obstacles) {
                    *s = Sphere::new(m.position_at(t_s), *r);
                }
                self.set.assign(&self.spheres);
            }
            p.robot.fk_unchecked(&self.state[..dof], &mut self.poses);
            // the links to examine, by robot index (reusing `uncovered`'s storage)
            for u in self.uncovered.iter_mut() {
                *u = self.links[*u];
            }
            match p.model.decide_clear_of_links_unchecked(
                &self.poses,
                &self.set,
                p.threshold_m,
                &self.uncovered,
                Some(&mut self.clearance),
            ) {
                Some(true) => {}
                Some(false) => return false,
                None => {
                    // the bounds cannot tell: the full query (`poses` has every link), and no
                    // certificate
                    return p
                        .model
                        .clear_of_unchecked(&self.poses, &self.set, p.threshold_m, None);
                }
            }
        }
        self.remember();
        true
    }
}

impl StateValidityChecker for CertifiedChecker<'_, '_> {
    fn is_valid(&mut self, q: &[f64]) -> bool {
        debug_assert!(self.obstacles.is_none());
        self.state.clear();
        self.state.extend_from_slice(q);
        self.check(0.0)
    }
}

impl TimedValidityChecker for CertifiedChecker<'_, '_> {
    fn is_valid_at(&mut self, q: &[f64], t_s: f64) -> bool {
        debug_assert!(self.obstacles.is_some());
        self.state.clear();
        self.state.extend_from_slice(q);
        self.state.push(t_s);
        self.check(t_s)
    }
}
