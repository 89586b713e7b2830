//! The state a picture shows: one frame ([`RecordedFrame`]) and an episode of them
//! ([`RecordedEpisode`]), taken from an [`ArmEnv`].

use nalgebra::Isometry3;
use veer_env::{ArmEnv, Outcome};

use crate::RenderError;

/// The state shown by one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedFrame {
    /// World pose of every link (as [`veer_collision::veer_kinematics::Robot::fk`] writes them).
    pub link_poses: Vec<Isometry3<f64>>,
    /// End-effector position, m.
    pub ee_m: [f64; 3],
    /// Each obstacle's centre, m.
    pub obstacles_m: Vec<[f64; 3]>,
    /// Distance of the end effector to the target, m.
    pub target_distance_m: f64,
    /// Smallest arm-to-sphere surface distance, m (infinite without obstacles).
    pub min_distance_m: f64,
}

/// One episode, recorded for a replay: the reset state, then the state after every step.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedEpisode {
    /// What to call it on the picture (scenario, run seed).
    pub label: String,
    /// The seed the episode was reset with.
    pub seed: u64,
    /// How it ended.
    pub outcome: Outcome,
    /// The control period, s.
    pub dt_s: f64,
    /// The collision margin (eq. 11), m.
    pub collision_margin_m: f64,
    /// The success radius around the target, m.
    pub success_radius_m: f64,
    /// The final target, m.
    pub target_m: [f64; 3],
    /// The guidance reference's end-effector path (empty without guidance), m.
    pub reference_m: Vec<[f64; 3]>,
    /// Each obstacle's radius, m.
    pub obstacle_radii_m: Vec<f64>,
    /// Each obstacle's segment, m.
    pub obstacle_segments_m: Vec<([f64; 3], [f64; 3])>,
    /// `frames[0]` after reset, `frames[k]` after step `k`.
    pub frames: Vec<RecordedFrame>,
}

impl RecordedEpisode {
    /// Steps taken (frames less the reset frame).
    pub fn steps(&self) -> usize {
        self.frames.len().saturating_sub(1)
    }
}

impl RecordedFrame {
    /// The current state of `env`: its links' poses (forward kinematics of [`ArmEnv::q`]), end
    /// effector, obstacle centres at [`ArmEnv::time_s`], and the distances of its last step
    /// ([`ArmEnv::info`]).
    ///
    /// # Errors
    ///
    /// [`RenderError::Kinematics`] when forward kinematics fails.
    pub fn from_env(env: &ArmEnv) -> Result<RecordedFrame, RenderError> {
        let ee = env.ee_m();
        let info = env.info();
        Ok(RecordedFrame {
            link_poses: env
                .robot()
                .fk_vec(env.q())
                .map_err(|e| RenderError::Kinematics(e.to_string()))?,
            ee_m: [ee.x, ee.y, ee.z],
            obstacles_m: env
                .obstacle_positions_at(env.time_s())
                .iter()
                .map(|c| [c.x, c.y, c.z])
                .collect(),
            target_distance_m: info.target_distance_m,
            min_distance_m: info.min_distance_m,
        })
    }
}

impl RecordedEpisode {
    /// Starts recording `env`'s episode: its scene (control period, margin, success radius,
    /// target, guidance reference, obstacles) and its current state as the first frame (call it
    /// right after a reset); the outcome is [`Outcome::Running`] until the caller sets it.
    ///
    /// # Errors
    ///
    /// [`RenderError::Kinematics`] when forward kinematics fails.
    pub fn from_env(env: &ArmEnv, label: &str, seed: u64) -> Result<RecordedEpisode, RenderError> {
        let config = env.config();
        let t = env.target_m();
        Ok(RecordedEpisode {
            label: label.to_string(),
            seed,
            outcome: Outcome::Running,
            dt_s: config.dt_s,
            collision_margin_m: config.collision_margin_m,
            success_radius_m: config.success_radius_m,
            target_m: [t.x, t.y, t.z],
            reference_m: env
                .reference()
                .map(|r| r.ee_path_m().iter().map(|v| [v.x, v.y, v.z]).collect())
                .unwrap_or_default(),
            obstacle_radii_m: env.obstacles().iter().map(|(r, _)| *r).collect(),
            obstacle_segments_m: env
                .obstacles()
                .iter()
                .map(|(_, m)| {
                    // the segment a back-and-forth sphere sweeps; a point for the others
                    let (a, b) = match m.as_back_and_forth() {
                        Some(m) => (m.start_m, m.end_m),
                        None => {
                            let p = veer_env::ObstacleMotion::position_at(m, 0.0);
                            (p, p)
                        }
                    };
                    ([a.x, a.y, a.z], [b.x, b.y, b.z])
                })
                .collect(),
            frames: vec![RecordedFrame::from_env(env)?],
        })
    }

    /// Appends `env`'s current state (call it after every step).
    ///
    /// # Errors
    ///
    /// [`RenderError::Kinematics`] when forward kinematics fails.
    pub fn push(&mut self, env: &ArmEnv) -> Result<(), RenderError> {
        self.frames.push(RecordedFrame::from_env(env)?);
        Ok(())
    }
}
