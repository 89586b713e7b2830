//! The same queries through parry's generic `query::contact`, for any shape parry supports.

use nalgebra::Isometry3;
use parry3d_f64::math::Pose;
use parry3d_f64::query;
use parry3d_f64::shape::Ball;

use super::{LinkDistance, RobotCollisionModel, check_poses};
use crate::{CollisionError, Result, Sphere, convert};

/// Prediction distance passed to parry so that it always reports a contact (m).
const PARRY_PREDICTION_M: f64 = 1.0e6;

impl RobotCollisionModel {
    /// Signed distance between link `link` and a sphere through parry's generic query dispatch
    /// (`parry3d_f64::query::contact`), for any shape parry supports.
    pub fn link_signed_distance_parry(
        &self,
        poses: &[Isometry3<f64>],
        link: usize,
        sphere: &Sphere,
    ) -> Result<f64> {
        check_poses(poses, self.links.len())?;
        self.check_link(link)?;
        sphere.check(0)?;
        let world_from_link = convert::pose_from_isometry(&poses[link]);
        let ball = Ball::new(sphere.radius_m);
        let ball_pose = Pose::from_translation(convert::vec_from_point(&sphere.center_m));
        let mut best = f64::INFINITY;
        for s in self.links[link].parry_shapes() {
            let pose = world_from_link * *s.link_from_parry();
            let c = query::contact(
                &pose,
                s.parry_shape().as_ref(),
                &ball_pose,
                &ball,
                PARRY_PREDICTION_M,
            )
            .map_err(|_| CollisionError::ParryUnsupported)?;
            if let Some(c) = c {
                best = best.min(c.dist);
            }
        }
        Ok(best)
    }

    /// The nearest link to a sphere through parry's generic dispatch, with witness points.
    pub fn closest_parry(
        &self,
        poses: &[Isometry3<f64>],
        sphere: &Sphere,
    ) -> Result<Option<LinkDistance>> {
        check_poses(poses, self.links.len())?;
        sphere.check(0)?;
        let ball = Ball::new(sphere.radius_m);
        let ball_pose = Pose::from_translation(convert::vec_from_point(&sphere.center_m));
        let mut best: Option<LinkDistance> = None;
        for &l in &self.active {
            let world_from_link = convert::pose_from_isometry(&poses[l]);
            for s in self.links[l].parry_shapes() {
                let pose = world_from_link * *s.link_from_parry();
                let c = query::contact(
                    &pose,
                    s.parry_shape().as_ref(),
                    &ball_pose,
                    &ball,
                    PARRY_PREDICTION_M,
                )
                .map_err(|_| CollisionError::ParryUnsupported)?;
                if let Some(c) = c
                    && best.is_none_or(|b| c.dist < b.signed_distance_m)
                {
                    best = Some(LinkDistance {
                        link: l,
                        signed_distance_m: c.dist,
                        point_on_link_m: convert::point_from_vec(c.point1),
                        point_on_sphere_m: convert::point_from_vec(c.point2),
                    });
                }
            }
        }
        Ok(best)
    }
}
