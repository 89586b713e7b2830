//! Fitting a family's [`MotionModel`]: where a sphere seen now turns next, learned from the
//! family's simulated spheres (`veer motion-model`), with how well it predicts on scenes it did
//! not see, beside the predictions that need no learning.

use std::path::Path;
use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use veer_env::motion_model::{DenseLayer, TURN_FEATURES, TurnSample, turn_samples};
use veer_env::{ArmEnv, ArmEnvConfig, MotionModel};
use veer_rl::candle::{DType, Device, Tensor};
use veer_rl::candle_nn::VarMap;
use veer_rl::{Activation, Adam, AdamConfig, Mlp};

use crate::{Error, Result};

/// How the model is fitted.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MotionFitConfig {
    /// Episode seeds of the training scenes start here (away from every evaluation's seeds).
    /// Default 3,000,000.
    pub first_seed: u64,
    /// Training scenes. Default 4,000.
    pub scenes: u64,
    /// Scenes after the training ones, for validation. Default 500.
    pub validation_scenes: u64,
    /// Instants each sphere is seen at, per scene. Default 16.
    pub per_sphere: usize,
    /// Hidden layer widths. Default [64, 64].
    pub hidden: Vec<usize>,
    /// The quantiles fitted. Default 0.1, 0.2, ..., 0.9.
    pub quantiles: Vec<f64>,
    /// Adam steps. Default 20,000.
    pub steps: usize,
    /// Minibatch size. Default 512.
    pub batch_size: usize,
    /// Adam's learning rate. Default 1e-3.
    pub lr: f64,
    /// Seed of the weights and the minibatches. Default 0.
    pub seed: u64,
}

impl Default for MotionFitConfig {
    fn default() -> Self {
        MotionFitConfig {
            first_seed: 3_000_000,
            scenes: 4_000,
            validation_scenes: 500,
            per_sphere: 16,
            hidden: vec![64, 64],
            quantiles: (1..=9).map(|i| f64::from(i) / 10.0).collect(),
            steps: 20_000,
            batch_size: 512,
            lr: 1e-3,
            seed: 0,
        }
    }
}

/// How a prediction of the turn does on the validation samples.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TurnError {
    /// The prediction.
    pub name: String,
    /// Mean distance between the predicted and the true turning point, m.
    pub mean_abs_error_m: f64,
    /// Its median, m.
    pub median_abs_error_m: f64,
}

/// What fitting measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MotionFitReport {
    /// The settings.
    pub config: MotionFitConfig,
    /// Training samples.
    pub train_samples: usize,
    /// Validation samples.
    pub validation_samples: usize,
    /// The mean pinball loss over the quantiles, on the validation samples, at the end.
    pub validation_loss: f64,
    /// Per quantile: the share of validation samples whose true fraction is at most the
    /// predicted one, within 1e-3 (a calibrated model gives the quantile itself).
    pub coverage: Vec<(f64, f64)>,
    /// The learned median beside the predictions that need no learning: the run to the box's
    /// wall (`constant_velocity_in_box`) and the hand-written turn at the way
    /// (`constant_velocity_to_way`).
    pub turn_errors: Vec<TurnError>,
    /// The share of validation samples that turn on the box's wall (fraction within 1e-3 of 1).
    pub at_wall_share: f64,
    /// Seconds drawing the samples.
    pub sample_s: f64,
    /// Seconds fitting.
    pub fit_s: f64,
}

fn rl(e: impl Into<veer_rl::Error>) -> Error {
    Error::Rl(e.into())
}

/// Standardisation of the features: mean and standard deviation (1 where constant).
fn moments(samples: &[TurnSample]) -> (Vec<f64>, Vec<f64>) {
    let n = samples.len().max(1) as f64;
    let mut mean = vec![0.0; TURN_FEATURES];
    for s in samples {
        for (m, f) in mean.iter_mut().zip(&s.features) {
            *m += f / n;
        }
    }
    let mut std = vec![0.0; TURN_FEATURES];
    for s in samples {
        for ((v, f), m) in std.iter_mut().zip(&s.features).zip(&mean) {
            *v += (f - m).powi(2) / n;
        }
    }
    let std = std
        .into_iter()
        .map(|v: f64| if v.sqrt() > 1e-9 { v.sqrt() } else { 1.0 })
        .collect();
    (mean, std)
}

/// Fits the model of `env`'s family: samples of the training scenes, Adam on the mean pinball
/// loss of every quantile through a sigmoid, then the validation scenes' figures. One seed, the
/// same model.
pub fn fit_motion_model(
    env: &ArmEnv,
    config: &MotionFitConfig,
) -> Result<(MotionModel, MotionFitReport)> {
    if config.scenes == 0 || config.batch_size == 0 || config.per_sphere == 0 {
        return Err(Error::Config(
            "scenes, batch_size and per_sphere must be positive".into(),
        ));
    }
    let family = env
        .config()
        .family
        .clone()
        .ok_or_else(|| Error::Config("a motion model needs a family of scenes".into()))?;
    let started = Instant::now();
    let train_end = config.first_seed + config.scenes;
    let train = turn_samples(env, config.first_seed..train_end, config.per_sphere)?;
    let valid = turn_samples(
        env,
        train_end..train_end + config.validation_scenes,
        config.per_sphere,
    )?;
    let sample_s = started.elapsed().as_secs_f64();
    if train.is_empty() {
        return Err(Error::Config(
            "the training scenes hold no moving sphere".into(),
        ));
    }
    let (mean, std) = moments(&train);
    let standard = |s: &TurnSample| -> Vec<f32> {
        s.features
            .iter()
            .zip(mean.iter().zip(&std))
            .map(|(f, (m, d))| ((f - m) / d) as f32)
            .collect()
    };
    let device = Device::Cpu;
    let q = config.quantiles.len();
    let mut sizes = vec![TURN_FEATURES];
    sizes.extend(&config.hidden);
    sizes.push(q);
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let varmap = VarMap::new();
    let mlp = Mlp::new(&varmap, "turn", &sizes, Activation::Relu, &device, &mut rng)?;
    let mut adam = Adam::new(
        veer_rl::nn::sorted_vars(&varmap)?,
        AdamConfig {
            lr: config.lr,
            ..AdamConfig::default()
        },
    )?;
    let taus: Vec<f32> = config.quantiles.iter().map(|t| *t as f32).collect();
    let tau = Tensor::from_vec(taus, (1, q), &device).map_err(rl)?;
    let xs: Vec<Vec<f32>> = train.iter().map(standard).collect();
    let loss_of = |x: &Tensor, y: &Tensor| -> Result<Tensor> {
        let pred = veer_rl::candle_nn::ops::sigmoid(&mlp.forward(x)?).map_err(rl)?;
        let diff = y.broadcast_sub(&pred).map_err(rl)?;
        let a = diff.broadcast_mul(&tau).map_err(rl)?;
        let b = diff.broadcast_mul(&(&tau - 1.0).map_err(rl)?).map_err(rl)?;
        a.maximum(&b).map_err(rl)?.mean_all().map_err(rl)
    };
    let bar = indicatif::ProgressBar::new(config.steps as u64);
    let fit_start = Instant::now();
    for _ in 0..config.steps {
        let mut xb = Vec::with_capacity(config.batch_size * TURN_FEATURES);
        let mut yb = Vec::with_capacity(config.batch_size);
        for _ in 0..config.batch_size {
            let i = rng.random_range(0..train.len());
            xb.extend_from_slice(&xs[i]);
            yb.push(train[i].fraction as f32);
        }
        let x = Tensor::from_vec(xb, (config.batch_size, TURN_FEATURES), &device).map_err(rl)?;
        let y = Tensor::from_vec(yb, (config.batch_size, 1), &device).map_err(rl)?;
        let loss = loss_of(&x, &y)?;
        adam.step(&loss.backward().map_err(rl)?)?;
        bar.inc(1);
    }
    bar.finish_and_clear();
    let fit_s = fit_start.elapsed().as_secs_f64();
    let mut layers = Vec::with_capacity(mlp.layers.len());
    for l in &mlp.layers {
        let w = l.weight.as_tensor().to_dtype(DType::F32).map_err(rl)?;
        layers.push(DenseLayer {
            in_dim: l.in_dim(),
            out_dim: l.out_dim(),
            weight: w.flatten_all().map_err(rl)?.to_vec1().map_err(rl)?,
            bias: l.bias.as_tensor().to_vec1().map_err(rl)?,
        });
    }
    let model = MotionModel {
        quantiles: config.quantiles.clone(),
        mean,
        std,
        layers,
        trained_on: format!(
            "{} samples of the family's spheres in episode seeds {}..{} ({} per sphere), \
             {} Adam steps of {} on the pinball loss",
            train.len(),
            config.first_seed,
            train_end,
            config.per_sphere,
            config.steps,
            config.batch_size
        ),
    };
    model.check()?;
    let report = validate(
        &model,
        &valid,
        &family,
        config,
        train.len(),
        sample_s,
        fit_s,
    );
    Ok((model, report))
}

fn validate(
    model: &MotionModel,
    valid: &[TurnSample],
    family: &veer_env::SceneFamily,
    config: &MotionFitConfig,
    train_samples: usize,
    sample_s: f64,
    fit_s: f64,
) -> MotionFitReport {
    let q = config.quantiles.len();
    let mut below = vec![0usize; q];
    let mut loss = 0.0;
    let median = model.quantile_index(0.5).ok();
    let reach_m = family.crossing_jitter_m * 3f64.sqrt();
    let mut errors: [Vec<f64>; 3] = [Vec::new(), Vec::new(), Vec::new()];
    for s in valid {
        let f = model.fractions(&s.features);
        for (k, (p, t)) in f.iter().zip(&config.quantiles).enumerate() {
            let d = s.fraction - p;
            loss += (t * d).max((t - 1.0) * d) / (q * valid.len().max(1)) as f64;
            // a fraction of 1 (a waypoint on the wall) is at most a prediction within 1e-3 of it
            below[k] += usize::from(s.fraction <= *p + 1e-3);
        }
        let len_m = s.features[12];
        let to_way = if s.features[15] > reach_m {
            1.0
        } else {
            s.features[13]
        };
        let learned = median.map_or(1.0, |i| f[i]);
        for (e, p) in errors.iter_mut().zip([learned, 1.0, to_way]) {
            e.push((p - s.fraction).abs() * len_m);
        }
    }
    let n = valid.len().max(1) as f64;
    let names = [
        "learned median",
        "constant_velocity_in_box",
        "constant_velocity_to_way",
    ];
    let turn_errors = errors
        .into_iter()
        .zip(names)
        .map(|(mut e, name)| {
            e.sort_by(f64::total_cmp);
            TurnError {
                name: name.into(),
                mean_abs_error_m: e.iter().sum::<f64>() / n,
                median_abs_error_m: e.get(e.len() / 2).copied().unwrap_or(f64::NAN),
            }
        })
        .collect();
    MotionFitReport {
        config: config.clone(),
        train_samples,
        validation_samples: valid.len(),
        validation_loss: loss,
        coverage: config
            .quantiles
            .iter()
            .zip(&below)
            .map(|(t, b)| (*t, *b as f64 / n))
            .collect(),
        turn_errors,
        at_wall_share: valid.iter().filter(|s| s.fraction >= 1.0 - 1e-3).count() as f64 / n,
        sample_s,
        fit_s,
    }
}

/// Fits the model of the family `scenario` (a preset or a scenario file) and writes
/// `model.json` and `report.json` into `out`.
pub fn fit_motion_model_to(
    scenario: &str,
    config: &MotionFitConfig,
    out: &Path,
) -> Result<MotionFitReport> {
    let scene = ArmEnvConfig::from_name_or_file(scenario)?;
    let env = ArmEnv::new(scene)?;
    let (model, report) = fit_motion_model(&env, config)?;
    std::fs::create_dir_all(out).map_err(|source| Error::Io {
        path: out.into(),
        source,
    })?;
    model.save(out.join("model.json"))?;
    veer_rl::checkpoint::write_json(&out.join("report.json"), &report)?;
    Ok(report)
}
