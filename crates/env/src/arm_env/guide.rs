//! The episode's guidance: the goal configuration, the plan at reset and the re-plans, the
//! reward's current target on the reference, and the tracking controller.

use nalgebra::{Point3, Vector3};
use veer_collision::{ObstacleMotion, Sphere};
use veer_rrt::Trajectory;

use super::ArmEnv;
use crate::config::{GuidanceMode, PlanObstacles, Prediction, ReferenceKind, ReferenceTarget};
use crate::error::Result;
use crate::guidance::{GOAL_HOLD_S, Planning, Reference, swept_spheres};
use crate::scene::SphereMotion;

impl ArmEnv {
    pub(super) fn planning(&self) -> Planning<'_> {
        Planning {
            robot: &self.robot,
            model: &self.model,
            space: &self.space,
            ee_link: self.ee_link,
            threshold_m: self.config.collision_margin_m + self.config.guidance.clearance_m,
            config: &self.config.guidance,
            rates: &self.rates,
        }
    }

    /// Spheres covering every back-and-forth obstacle's segment (the others have none).
    pub(super) fn swept(&self) -> Vec<Sphere> {
        let mut s = Vec::new();
        for (r, m) in &self.motions {
            if let Some(m) = m.as_back_and_forth() {
                swept_spheres(*r, m, &mut s);
            }
        }
        s
    }

    /// The spheres' motion as the planners know it at `t_s` (`guidance.prediction`): their
    /// motion itself, or each going on at its current velocity (to the sphere box's wall with
    /// `ConstantVelocityInBox`, or to where it meets the way to the target with
    /// `ConstantVelocityToWay`, or to where the learned motion model puts its turn with
    /// `Learned`).
    pub(super) fn knowledge(&self, t_s: f64) -> Vec<(f64, SphereMotion)> {
        match self.config.guidance.prediction {
            Prediction::Known | Prediction::Oracle => self.motions.clone(),
            Prediction::ConstantVelocity => self
                .motions
                .iter()
                .map(|(r, m)| (*r, m.predicted_from(t_s)))
                .collect(),
            Prediction::ConstantVelocityInBox
            | Prediction::ConstantVelocityToWay
            | Prediction::Learned => {
                let Some(f) = &self.config.family else {
                    let cv = |(r, m): &(f64, SphereMotion)| (*r, m.predicted_from(t_s));
                    return self.motions.iter().map(cv).collect();
                };
                let (lo, hi) = (&f.sphere_min_m, &f.sphere_max_m);
                let way = [Point3::from(self.start_ee), Point3::from(self.target)];
                // within the jitter in every coordinate: within sqrt(3) of it
                let reach_m = f.crossing_jitter_m * 3f64.sqrt();
                let learned = self.motion_model.as_ref();
                let prediction = self.config.guidance.prediction;
                self.motions
                    .iter()
                    .map(|(r, m)| {
                        let p = match (prediction, learned) {
                            (Prediction::ConstantVelocityToWay, _) => {
                                m.predicted_to_way_from(t_s, lo, hi, way, reach_m)
                            }
                            (Prediction::Learned, Some((model, index))) => {
                                model.predict(m, t_s, lo, hi, &way, *index)
                            }
                            _ => m.predicted_in_box_from(t_s, lo, hi),
                        };
                        (*r, p)
                    })
                    .collect()
            }
        }
    }

    /// Whether the swept segments can be planned against: the motion is known and every
    /// sphere goes back and forth.
    fn sweepable(&self) -> bool {
        self.config.guidance.prediction == Prediction::Known
            && self
                .motions
                .iter()
                .all(|(_, m)| m.as_back_and_forth().is_some())
    }

    pub(super) fn snapshot(&self, t_s: f64) -> Vec<Sphere> {
        self.motions
            .iter()
            .map(|(r, m)| Sphere::new(m.position_at(t_s), *r))
            .collect()
    }

    /// The spheres where the planners predict them at the horizon of a plan made at `t_s`
    /// (`guidance.spacetime_horizon_s` ahead): where a held prediction comes to rest.
    fn rest(&self, t_s: f64) -> Vec<Sphere> {
        let t = t_s + self.config.guidance.spacetime_horizon_s;
        self.knowledge(t_s)
            .iter()
            .map(|(r, m)| Sphere::new(m.position_at(t), *r))
            .collect()
    }

    /// `trajectory` sampled at the control period over the episode, as a reference.
    fn sampled(&self, trajectory: &Trajectory) -> Result<Reference> {
        Reference::sample(
            trajectory,
            &self.space,
            &self.robot,
            self.ee_link,
            self.config.dt_s,
            self.config.max_steps,
        )
    }

    /// Computes (and keeps) a collision-free IK goal configuration for the target, against the
    /// obstacles' swept segments when possible, else their positions now; for spheres whose
    /// future is unknown, a goal they cover now is taken when no other is found.
    pub fn ik_goal(&mut self) -> Result<Vec<f64>> {
        if let Some(g) = &self.goal_q {
            return Ok(g.clone());
        }
        let snap = self.snapshot(self.time_s());
        let mut rng = self.rng_plan.clone();
        let planning = self.planning();
        let goal = if self.sweepable() {
            let swept = self.swept();
            planning
                .goal_configuration(&self.target, &self.q, &[&swept], &mut rng)
                .or_else(|_| {
                    planning.goal_configuration(&self.target, &self.q, &[&snap], &mut rng)
                })?
        } else if self.config.guidance.goal_radius_m > 0.0 {
            let rest = self.rest(self.time_s());
            let radius = self.config.guidance.goal_radius_m;
            planning
                .goal_configuration_near(&self.target, radius, &self.q, &[&snap, &rest], &mut rng)
                .or_else(|_| planning.goal_configuration(&self.target, &self.q, &[&snap], &mut rng))
                .or_else(|_| planning.goal_configuration(&self.target, &self.q, &[], &mut rng))?
        } else {
            // a family's spheres move on: a goal they cover now may be free later
            planning
                .goal_configuration(&self.target, &self.q, &[&snap], &mut rng)
                .or_else(|_| planning.goal_configuration(&self.target, &self.q, &[], &mut rng))?
        };
        self.rng_plan = rng;
        self.goal_q = Some(goal.clone());
        Ok(goal)
    }

    pub(super) fn plan(&mut self) -> Result<Reference> {
        let kind = self.config.guidance.reference_kind();
        let plan_obstacles = self.config.guidance.joint_plan_obstacles();
        let goal = self.ik_goal()?;
        let mut rng = self.rng_plan.clone();
        let planning = self.planning();
        let trajectory = match kind {
            ReferenceKind::Rrt => {
                let spheres = match plan_obstacles {
                    PlanObstacles::Swept => self.swept(),
                    PlanObstacles::Snapshot => self.snapshot(0.0),
                };
                planning.plan_joint(&self.q, &goal, &spheres, 0.0, &mut rng)?
            }
            ReferenceKind::SpaceTime => {
                planning.plan_spacetime(&self.q, 0.0, &goal, &self.knowledge(0.0), &mut rng)?
            }
        };
        let reference = self.sampled(&trajectory)?;
        self.rng_plan = rng;
        Ok(reference)
    }

    /// The reward's target at step `k` (`guidance.reference_target`).
    pub(super) fn current_target(&self, k: usize) -> Vector3<f64> {
        match self.config.guidance.reference_target {
            ReferenceTarget::Waypoint => self
                .waypoints
                .get(self.waypoint)
                .copied()
                .unwrap_or(self.target),
            ReferenceTarget::Final => self.target,
            ReferenceTarget::Timed => self.reference_point(k),
        }
    }

    /// The end effector on the reference at step `k`; the target after its end or without one.
    pub(super) fn reference_point(&self, k: usize) -> Vector3<f64> {
        match &self.reference {
            Some(r) if k < r.end_step() => r.ee_at(k),
            _ => self.target,
        }
    }

    /// `Waypoint` guidance: the reference's end-effector path thinned to the spacing, without
    /// its start, ending at the target (as `paper_env.py` builds them).
    pub(super) fn set_waypoints(&mut self) {
        self.waypoints.clear();
        self.waypoint = 0;
        let g = &self.config.guidance;
        if g.reference_target != ReferenceTarget::Waypoint {
            return;
        }
        if let Some(r) = &self.reference {
            let path = r.ee_path_m();
            let mut last = path.first().copied().unwrap_or(self.ee);
            for p in path.iter().skip(1) {
                if (p - last).norm() >= g.waypoint_spacing_m {
                    self.waypoints.push(*p);
                    last = *p;
                }
            }
            match self.waypoints.last_mut() {
                Some(w) if (*w - self.target).norm() < 0.5 * g.waypoint_spacing_m => {
                    *w = self.target
                }
                _ => self.waypoints.push(self.target),
            }
        } else {
            self.waypoints.push(self.target);
        }
    }

    /// `Waypoint` guidance: moves on past every waypoint the end effector is within tolerance of.
    pub(super) fn advance_waypoint(&mut self) {
        let tol = self.config.guidance.waypoint_tolerance_m;
        while self.waypoint + 1 < self.waypoints.len()
            && (self.waypoints[self.waypoint] - self.ee).norm() <= tol
        {
            self.waypoint += 1;
        }
    }

    /// The tracking controller's joint velocity towards the reference's next step, rad/s
    /// (feed-forward plus proportional feedback, limited to the agent's full speed).
    pub fn tracking_velocity(&self, out: &mut [f64]) {
        self.tracking_velocity_between(self.k, self.k + 1, out);
    }

    /// Like [`ArmEnv::tracking_velocity`], towards the reference's steps `now` and `next`
    /// instead of the current and next ones (`now == next` holds the reference's pose at `now`).
    pub fn tracking_velocity_between(&self, now: usize, next: usize, out: &mut [f64]) {
        match &self.reference {
            Some(r) => self.velocity_on(r, now, next, out),
            None => out.fill(0.0),
        }
    }

    /// A space-time plan made now, from the current state, on the spheres' true future (every
    /// turn to come, whatever `guidance.prediction` says), as a reference: privileged knowledge
    /// no robot has, for a teacher of a learner that sees only the present. `None` when there
    /// is no goal configuration or no plan. It changes nothing in the environment.
    pub fn oracle_plan(&self) -> Option<Reference> {
        let goal = self.goal_q.as_ref()?;
        let mut rng = self.rng_plan.clone();
        let traj = self
            .planning()
            .plan_spacetime(&self.q, self.time_s(), goal, &self.motions, &mut rng)
            .ok()?;
        self.sampled(&traj).ok()
    }

    /// The tracker's joint velocity, rad/s, towards the current and next steps of `r` (a
    /// reference other than the environment's own, such as an [`ArmEnv::oracle_plan`]).
    pub fn velocity_towards(&self, r: &Reference, out: &mut [f64]) {
        self.velocity_on(r, self.k, self.k + 1, out);
    }

    /// The action (in `[-1, 1]`) asking for joint velocity `v`, rad/s: `v` over full speed or,
    /// in residual mode, the residual that moves the tracker's command to `v`; each clipped.
    pub fn action_for_velocity(&self, v: &[f64], action: &mut [f32]) {
        let c = &self.config;
        let full = c.action.scale * c.action.radps_per_unit;
        if c.guidance.mode == GuidanceMode::Residual && self.reference.is_some() {
            let mut track = vec![0.0; v.len()];
            self.tracking_velocity(&mut track);
            let unit = full * c.guidance.residual_scale;
            for ((a, v), t) in action.iter_mut().zip(v).zip(&track) {
                *a = if unit > 0.0 {
                    ((v - t) / unit).clamp(-1.0, 1.0) as f32
                } else {
                    0.0
                };
            }
        } else {
            for (a, v) in action.iter_mut().zip(v) {
                *a = (v / full).clamp(-1.0, 1.0) as f32;
            }
        }
    }

    /// The tracker's joint velocity towards steps `now` and `next` of `r`.
    fn velocity_on(&self, r: &Reference, now: usize, next: usize, out: &mut [f64]) {
        let dt = self.config.dt_s;
        let vmax = self.config.action.scale * self.config.action.radps_per_unit;
        let gain = self.config.guidance.tracking_gain_per_s;
        let (now, next) = (r.q_at(now), r.q_at(next));
        for (i, o) in out.iter_mut().enumerate() {
            let ff = (next[i] - now[i]) / dt;
            *o = (ff + gain * (now[i] - self.q[i])).clamp(-vmax, vmax);
        }
    }

    /// Replan mode: when the reference over the look-ahead collides with the moving obstacles,
    /// plan again in space-time from the current state.
    pub(super) fn maybe_replan(&mut self) {
        let Some(reference) = &self.reference else {
            return;
        };
        if self.summary.replans >= self.config.guidance.replan_max || self.k >= reference.end_step()
        {
            return;
        }
        let knowledge = self.knowledge(self.time_s());
        if !self.blocked_ahead(reference, &knowledge) {
            return;
        }
        self.summary.replans += 1;
        let Some(goal) = self.goal_q.clone() else {
            return;
        };
        let mut rng = self.rng_plan.clone();
        let t0 = self.time_s();
        let planned = self
            .planning()
            .plan_spacetime(&self.q, t0, &goal, &knowledge, &mut rng)
            .and_then(|traj| self.sampled(&traj));
        self.rng_plan = rng;
        if let Ok(r) = planned {
            self.reference = Some(r);
        }
    }

    /// Whether `reference` comes within the collision margin of the spheres moving as
    /// `knowledge` says over the next `guidance.replan_lookahead_s`.
    fn blocked_ahead(&self, reference: &Reference, knowledge: &[(f64, SphereMotion)]) -> bool {
        let dt = self.config.dt_s;
        let steps = (self.config.guidance.replan_lookahead_s / dt).ceil() as usize;
        let threshold = self.config.collision_margin_m;
        let mut spheres = self.spheres.clone();
        let mut poses = self.poses.clone();
        (self.k..=(self.k + steps).min(reference.end_step())).any(|j| {
            place(knowledge, j as f64 * dt, &mut spheres);
            self.robot.fk_unchecked(reference.q_at(j), &mut poses);
            self.model.min_signed_distance_unchecked(&poses, &spheres) < threshold
        })
    }

    /// `guidance.replan_keep_earlier`: whether the current reference arrives no later than
    /// `new`, the arm is within 0.05 rad of it (every joint), and it keeps the planning
    /// threshold from the spheres as known at `t0_s`, from now until 0.5 s after its end.
    fn keeps_sooner(&self, new: &Reference, t0_s: f64) -> bool {
        let Some(old) = &self.reference else {
            return false;
        };
        let near = old
            .q_at(self.k)
            .iter()
            .zip(&self.q)
            .all(|(r, q)| (r - q).abs() <= 0.05);
        if old.end_step() > new.end_step() || !near {
            return false;
        }
        let dt = self.config.dt_s;
        let hold = (GOAL_HOLD_S / dt).ceil() as usize;
        let last = (old.end_step() + hold).min(self.config.max_steps);
        let knowledge = self.knowledge(t0_s);
        let planning = self.planning();
        let mut spheres = self.spheres.clone();
        (self.k..=last).all(|j| {
            place(&knowledge, j as f64 * dt, &mut spheres);
            planning.is_valid(old.q_at(j), &spheres)
        })
    }

    /// Periodic re-planning (`guidance.replan_period_s`): due when the last plan is that old.
    pub(super) fn replan_due(&self) -> bool {
        let g = &self.config.guidance;
        g.replan_period_s > 0.0
            && matches!(
                g.mode,
                GuidanceMode::Rrt | GuidanceMode::SpaceTime | GuidanceMode::Residual
            )
            && (self.k - self.planned_k) as f64 * self.config.dt_s >= g.replan_period_s - 1e-9
    }

    /// Plans again from the current state at the current time, against what the planners know
    /// now: a joint-space plan against the spheres where they are, or a space-time plan
    /// against their predicted motion; the goal configuration is kept unless the spheres now
    /// cover it. A failed plan keeps the reference.
    pub(super) fn replan_now(&mut self) {
        self.planned_k = self.k;
        let t0 = self.time_s();
        let snap = self.snapshot(t0);
        if self.config.guidance.replan_keep_valid
            && let (Some(r), Some(g)) = (&self.reference, &self.goal_q)
            && self.planning().is_valid(g, &snap)
            && !self.blocked_ahead(r, &self.knowledge(t0))
        {
            return;
        }
        self.summary.replans += 1;
        let mut rng = self.rng_plan.clone();
        let planning = self.planning();
        // the goal is kept while the spheres now leave it free; with a goal region, while where
        // they rest does too, and else one is sought near the target before the kept one is
        let radius = self.config.guidance.goal_radius_m;
        let rest = if radius > 0.0 {
            self.rest(t0)
        } else {
            Vec::new()
        };
        let kept = self.goal_q.clone().filter(|g| planning.is_valid(g, &snap));
        let goal = match kept {
            Some(g) if radius == 0.0 || planning.is_valid(&g, &rest) => Ok(g),
            kept => {
                let near = (radius > 0.0).then(|| {
                    let avoid: [&[Sphere]; 2] = [&snap, &rest];
                    planning.goal_configuration_near(
                        &self.target,
                        radius,
                        &self.q,
                        &avoid,
                        &mut rng,
                    )
                });
                match (near, kept) {
                    (Some(Ok(g)), _) | (_, Some(g)) => Ok(g),
                    _ => planning.goal_configuration(&self.target, &self.q, &[&snap], &mut rng),
                }
            }
        };
        let kind = self.config.guidance.reference_kind();
        let knowledge = match kind {
            ReferenceKind::SpaceTime => self.knowledge(t0),
            ReferenceKind::Rrt => Vec::new(),
        };
        let planned = goal.and_then(|goal| {
            let mut draw = || match kind {
                ReferenceKind::Rrt => planning.plan_joint(&self.q, &goal, &snap, t0, &mut rng),
                ReferenceKind::SpaceTime => {
                    planning.plan_spacetime(&self.q, t0, &goal, &knowledge, &mut rng)
                }
            };
            // the soonest of the draws; the first one's error when every draw fails
            let mut trajectory = draw();
            for _ in 1..self.config.guidance.replan_draws {
                let next = draw();
                let sooner = match (&trajectory, &next) {
                    (Ok(a), Ok(b)) => b.end_s() < a.end_s(),
                    (Err(_), Ok(_)) => true,
                    _ => false,
                };
                if sooner {
                    trajectory = next;
                }
            }
            let r = self.sampled(&trajectory?)?;
            Ok((goal, r))
        });
        self.rng_plan = rng;
        match planned {
            Ok((goal, r)) => {
                if !(self.config.guidance.replan_keep_earlier
                    && self.goal_q.as_ref() == Some(&goal)
                    && self.keeps_sooner(&r, t0))
                {
                    self.goal_q = Some(goal);
                    self.reference = Some(r);
                }
            }
            Err(_) => {
                self.summary.replan_failures += 1;
                let stage = self.config.guidance.staging_radius_m;
                if stage > 0.0 && kind == ReferenceKind::SpaceTime {
                    self.stage(t0, &snap, stage);
                }
            }
        }
    }

    /// `guidance.staging_radius_m`: a space-time plan from the current state to a goal up to
    /// `radius` m from the target, free of the spheres where they are (`snap`) and where they
    /// are predicted to rest, as the reference (the goal configuration is kept); a failed one
    /// keeps the reference.
    fn stage(&mut self, t0: f64, snap: &[Sphere], radius: f64) {
        let mut rng = self.rng_plan.clone();
        let planning = self.planning();
        let rest = self.rest(t0);
        let knowledge = self.knowledge(t0);
        let planned = planning
            .goal_configuration_near(&self.target, radius, &self.q, &[snap, &rest], &mut rng)
            .and_then(|goal| planning.plan_spacetime(&self.q, t0, &goal, &knowledge, &mut rng))
            .and_then(|traj| self.sampled(&traj));
        self.rng_plan = rng;
        if let Ok(r) = planned {
            self.reference = Some(r);
        }
    }
}

/// Sets `out` to the spheres of `knowledge` where they are at `t_s`.
fn place(knowledge: &[(f64, SphereMotion)], t_s: f64, out: &mut [Sphere]) {
    for (s, (r, m)) in out.iter_mut().zip(knowledge) {
        *s = Sphere::new(m.position_at(t_s), *r);
    }
}
