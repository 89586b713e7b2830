//! A learned model of where a family's sphere turns next, from what a robot sees now.
//!
//! A family's sphere runs straight from waypoint to waypoint ([`Waypoints`]); seen at one
//! instant, its next waypoint lies on the ray of its velocity, somewhere between where it is and
//! the sphere box's wall. [`MotionModel`] maps what is known then (the sphere's position, its
//! heading, the way from the start's end effector to the target, where the ray meets the box's
//! wall and how it passes the way: [`turn_features`]) to quantiles of the fraction of that run
//! it still goes before it turns. It is trained on the family's simulated spheres
//! ([`turn_samples`]; `veer motion-model` in `veer-experiments` fits it), and
//! `guidance.prediction = "learned"` holds each sphere's predicted run there
//! ([`SphereMotion::predicted_held_from`]).

use std::ops::Range;
use std::path::Path;

use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use veer_collision::segment_segment_closest;

use crate::ArmEnv;
use crate::error::{EnvError, Result};
use crate::scene::{SphereMotion, Waypoints};

/// Entries of [`turn_features`].
pub const TURN_FEATURES: usize = 16;

/// What a robot knows of one sphere at one instant, as the model reads it: the centre `p` (3,
/// m), the unit heading (3), the way's ends (start's end effector, target; 6, m), the run's
/// length to the box's wall (m), the fraction of that run and of the way where the two pass
/// closest, and their distance there (m). World frame.
pub fn turn_features(
    p: &Point3<f64>,
    wall: &Point3<f64>,
    way: &[Point3<f64>; 2],
) -> [f64; TURN_FEATURES] {
    let run = wall - p;
    let len_m = run.norm();
    let heading = if len_m > 0.0 {
        run / len_m
    } else {
        Vector3::zeros()
    };
    let (u, w, gap_m) = segment_segment_closest(p, wall, &way[0], &way[1]);
    [
        p.x, p.y, p.z, heading.x, heading.y, heading.z, way[0].x, way[0].y, way[0].z, way[1].x,
        way[1].y, way[1].z, len_m, u, w, gap_m,
    ]
}

/// One training example: a sphere seen at one instant, and the fraction of its run to the box's
/// wall it went before its next turn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TurnSample {
    /// [`turn_features`] at that instant.
    pub features: [f64; TURN_FEATURES],
    /// Distance to the next waypoint over the distance to the box's wall, in `[0, 1]`.
    pub fraction: f64,
}

/// Samples of the family of `env` for the model: for each episode seed in `seeds`, the scene
/// `reset_episode(Some(seed))` draws, each sphere seen at `per_sphere` instants drawn uniformly
/// over the episode (from `seed`'s stream), while it moves. In seed order (the same samples at
/// any thread count). Refused without a family.
pub fn turn_samples(env: &ArmEnv, seeds: Range<u64>, per_sphere: usize) -> Result<Vec<TurnSample>> {
    let Some(family) = &env.config().family else {
        return Err(EnvError::InvalidConfig {
            field: "family",
            reason: "turn samples need a family of scenes".into(),
        });
    };
    let (lo, hi) = (family.sphere_min_m, family.sphere_max_m);
    let horizon_s = env.config().max_steps as f64 * env.config().dt_s;
    let per_seed: Vec<Vec<TurnSample>> = seeds
        .into_par_iter()
        .map(|seed| {
            let Some(scene) = env.draw_scene(seed) else {
                return Vec::new();
            };
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream(0x7475_726e); // "turn"
            let way = [scene.start_ee_m, scene.target_m];
            let mut out = Vec::new();
            for (_, m) in &scene.spheres {
                let SphereMotion::Waypoints(w) = m else {
                    continue;
                };
                for _ in 0..per_sphere {
                    let t_s = rng.random_range(0.0..horizon_s);
                    if let Some(s) = sample_at(m, w, t_s, &lo, &hi, &way) {
                        out.push(s);
                    }
                }
            }
            out
        })
        .collect();
    Ok(per_seed.into_iter().flatten().collect())
}

/// The sample of the sphere moving as `w` seen at `t_s` (none while it stands, or outside the
/// box).
fn sample_at(
    m: &SphereMotion,
    w: &Waypoints,
    t_s: f64,
    lo: &[f64; 3],
    hi: &[f64; 3],
    way: &[Point3<f64>; 2],
) -> Option<TurnSample> {
    let SphereMotion::Waypoints(boxed) = m.predicted_in_box_from(t_s, lo, hi) else {
        return None;
    };
    let (p, wall) = (boxed.points_m[0], boxed.points_m[1]);
    let len_m = (wall - p).norm();
    if len_m <= 0.0 {
        return None;
    }
    // the waypoint the current run ends at: the first one after t_s
    let i = w.times_s.partition_point(|&t| t <= t_s);
    let next = w.points_m.get(i)?;
    Some(TurnSample {
        features: turn_features(&p, &wall, way),
        fraction: ((next - p).norm() / len_m).clamp(0.0, 1.0),
    })
}

/// One dense layer, `y = W x + b`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DenseLayer {
    /// Input width.
    pub in_dim: usize,
    /// Output width.
    pub out_dim: usize,
    /// `W`, `out_dim x in_dim`, row-major.
    pub weight: Vec<f32>,
    /// `b`, `out_dim`.
    pub bias: Vec<f32>,
}

/// A multilayer perceptron (ReLU between layers) from standardised [`turn_features`] to the
/// logits of the fraction of the run to the box's wall a sphere goes before it turns, one per
/// quantile: the sigmoid of each, sorted, is that quantile.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotionModel {
    /// The quantiles of the outputs, increasing, in `(0, 1)`.
    pub quantiles: Vec<f64>,
    /// Per feature: the training samples' mean, subtracted first.
    pub mean: Vec<f64>,
    /// Per feature: their standard deviation (positive), divided by next.
    pub std: Vec<f64>,
    /// The layers, input first.
    pub layers: Vec<DenseLayer>,
    /// How it was trained (free text: the scenario, the seeds, the samples).
    #[serde(default)]
    pub trained_on: String,
}

fn bad(reason: String) -> EnvError {
    EnvError::InvalidConfig {
        field: "guidance.motion_model",
        reason,
    }
}

impl MotionModel {
    /// Reads and checks a model file (JSON).
    pub fn load(path: impl AsRef<Path>) -> Result<MotionModel> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path)
            .map_err(|e| bad(format!("cannot read {}: {e}", path.display())))?;
        let model: MotionModel = serde_json::from_str(&text)
            .map_err(|e| bad(format!("{} is not a motion model: {e}", path.display())))?;
        model.check()?;
        Ok(model)
    }

    /// Writes it as JSON, atomically (a temporary file renamed over `path`).
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        let io = |e: std::io::Error| bad(format!("cannot write {}: {e}", path.display()));
        let text = serde_json::to_string(self).map_err(|e| bad(e.to_string()))?;
        let tmp = path.with_extension("json.tmp");
        std::fs::write(&tmp, text).map_err(io)?;
        std::fs::rename(&tmp, path).map_err(io)
    }

    /// That the shapes chain from [`TURN_FEATURES`] inputs to one output per quantile, and every
    /// number is finite.
    pub fn check(&self) -> Result<()> {
        let q = &self.quantiles;
        if q.is_empty()
            || q.iter().any(|&x| !(x > 0.0 && x < 1.0))
            || q.windows(2).any(|w| w[0] >= w[1])
        {
            return Err(bad(format!("quantiles {q:?} must increase within (0, 1)")));
        }
        if self.mean.len() != TURN_FEATURES
            || self.std.len() != TURN_FEATURES
            || self.mean.iter().any(|m| !m.is_finite())
            || self.std.iter().any(|s| !(s.is_finite() && *s > 0.0))
        {
            return Err(bad(format!(
                "mean and std need {TURN_FEATURES} finite entries each, std positive"
            )));
        }
        let mut width = TURN_FEATURES;
        for (i, l) in self.layers.iter().enumerate() {
            if l.in_dim != width
                || l.weight.len() != l.in_dim * l.out_dim
                || l.bias.len() != l.out_dim
                || l.weight.iter().chain(&l.bias).any(|v| !v.is_finite())
            {
                return Err(bad(format!(
                    "layer {i}: expected {width} inputs and finite weights of {} x {width}",
                    l.out_dim
                )));
            }
            width = l.out_dim;
        }
        if self.layers.is_empty() || width != q.len() {
            return Err(bad(format!(
                "the last layer has {width} outputs for {} quantiles",
                q.len()
            )));
        }
        Ok(())
    }

    /// The index of `quantile` among the model's (within 1e-9), or an error naming them.
    pub fn quantile_index(&self, quantile: f64) -> Result<usize> {
        self.quantiles
            .iter()
            .position(|q| (q - quantile).abs() <= 1e-9)
            .ok_or_else(|| EnvError::InvalidConfig {
                field: "guidance.motion_quantile",
                reason: format!(
                    "{quantile} is not among the model's quantiles {:?}",
                    self.quantiles
                ),
            })
    }

    /// Every quantile of the fraction for `features`, increasing.
    pub fn fractions(&self, features: &[f64; TURN_FEATURES]) -> Vec<f64> {
        let mut x: Vec<f64> = features
            .iter()
            .zip(self.mean.iter().zip(&self.std))
            .map(|(f, (m, s))| (f - m) / s)
            .collect();
        let last = self.layers.len().saturating_sub(1);
        for (i, l) in self.layers.iter().enumerate() {
            let y: Vec<f64> = (0..l.out_dim)
                .map(|o| {
                    let row = &l.weight[o * l.in_dim..(o + 1) * l.in_dim];
                    let v = row
                        .iter()
                        .zip(&x)
                        .map(|(w, x)| f64::from(*w) * x)
                        .sum::<f64>()
                        + f64::from(l.bias[o]);
                    if i < last { v.max(0.0) } else { v }
                })
                .collect();
            x = y;
        }
        let mut out: Vec<f64> = x.iter().map(|z| 1.0 / (1.0 + (-z).exp())).collect();
        out.sort_by(f64::total_cmp);
        out
    }

    /// The fraction at the model's quantile `index` ([`quantile_index`](Self::quantile_index)).
    pub fn fraction(&self, features: &[f64; TURN_FEATURES], index: usize) -> f64 {
        self.fractions(features).get(index).copied().unwrap_or(1.0)
    }

    /// What the model predicts for `motion` seen at `t_s`: its run to the box `lo`..`hi`,
    /// held at the model's quantile `index` of where it turns.
    pub fn predict(
        &self,
        motion: &SphereMotion,
        t_s: f64,
        lo: &[f64; 3],
        hi: &[f64; 3],
        way: &[Point3<f64>; 2],
        index: usize,
    ) -> SphereMotion {
        motion.predicted_held_from(t_s, lo, hi, |p, wall| {
            // a turn at the wall is the run to the wall itself
            let f = self.fraction(&turn_features(p, wall, way), index);
            (f < 1.0).then_some(f)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::ConstantVelocity;
    use veer_collision::ObstacleMotion;

    fn at(motion: &SphereMotion, t_s: f64) -> Point3<f64> {
        motion.position_at(t_s)
    }

    /// A model with no hidden layer whose outputs are the constant logits `z`.
    fn constant(z: &[f32]) -> MotionModel {
        MotionModel {
            quantiles: (1..=z.len())
                .map(|i| i as f64 / (z.len() + 1) as f64)
                .collect(),
            mean: vec![0.0; TURN_FEATURES],
            std: vec![1.0; TURN_FEATURES],
            layers: vec![DenseLayer {
                in_dim: TURN_FEATURES,
                out_dim: z.len(),
                weight: vec![0.0; TURN_FEATURES * z.len()],
                bias: z.to_vec(),
            }],
            trained_on: String::new(),
        }
    }

    #[test]
    fn a_prediction_holds_at_the_models_fraction_of_the_run_to_the_wall() {
        let (lo, hi) = ([0.25, -0.5, 0.15], [0.85, 0.5, 1.2]);
        let way = [Point3::new(0.5, 0.0, 1.2), Point3::new(0.5, 0.0, 0.3)];
        let m = SphereMotion::ConstantVelocity(ConstantVelocity {
            origin_m: Point3::new(0.5, -0.4, 0.5),
            velocity_mps: Vector3::new(0.0, 0.2, 0.0),
            t0_s: 0.0,
        });
        // logits 0 and ln 3: fractions 1/2 and 3/4 of the 0.9 m to the wall at y = 0.5
        let model = constant(&[3f32.ln(), 0.0]);
        assert_eq!(model.quantile_index(2.0 / 3.0).unwrap(), 1);
        assert!(model.quantile_index(0.5).is_err());
        let half = model.predict(&m, 0.0, &lo, &hi, &way, 0);
        assert!((at(&half, 9.0) - Point3::new(0.5, 0.05, 0.5)).norm() < 1e-9);
        assert!((at(&half, 1.0) - Point3::new(0.5, -0.2, 0.5)).norm() < 1e-9);
        let three_quarters = model.predict(&m, 0.0, &lo, &hi, &way, 1);
        assert!((at(&three_quarters, 9.0) - Point3::new(0.5, 0.275, 0.5)).norm() < 1e-6);
        // the features of that instant: the run crosses the way at its middle, 0.4 m on
        let f = turn_features(
            &Point3::new(0.5, -0.4, 0.5),
            &Point3::new(0.5, 0.5, 0.5),
            &way,
        );
        assert!((f[12] - 0.9).abs() < 1e-12 && (f[13] - 0.4 / 0.9).abs() < 1e-12);
        assert!((f[14] - 7.0 / 9.0).abs() < 1e-12 && f[15].abs() < 1e-12);
    }

    #[test]
    fn a_corrupt_or_misshapen_model_file_is_a_typed_error() {
        let dir = std::env::temp_dir().join(format!("veer_motion_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("model.json");
        let good = constant(&[0.0]);
        good.save(&path).unwrap();
        assert_eq!(MotionModel::load(&path).unwrap(), good);
        std::fs::write(&path, "{ not json").unwrap();
        assert!(matches!(
            MotionModel::load(&path),
            Err(EnvError::InvalidConfig {
                field: "guidance.motion_model",
                ..
            })
        ));
        let mut short = good.clone();
        short.layers[0].weight.pop();
        assert!(short.check().is_err());
        let mut nan = good.clone();
        nan.std[3] = f64::NAN;
        assert!(nan.check().is_err());
        let mut outputs = good;
        outputs.quantiles = vec![0.25, 0.75];
        assert!(outputs.check().is_err());
        assert!(MotionModel::load(dir.join("missing.json")).is_err());
        std::fs::remove_dir_all(&dir).ok();
    }
}
