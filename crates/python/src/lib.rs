//! Python bindings of veer's arm scene (module `veer._veer`, wrapped by the `veer` package's
//! Gymnasium classes). Observations and actions cross as NumPy arrays (rust-numpy, on the
//! stable ABI); a batch is stepped with the GIL released.

use std::path::Path;

use numpy::{
    PyArray1, PyArray2, PyArray3, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use pyo3::{intern, wrap_pyfunction};
use veer_env::{
    ArmBatch, ArmEnv, ArmEnvConfig, Autoreset, BatchStep, EnvError, Environment, Outcome,
};
use veer_rl::policy::{ActorPolicy, onnx};

/// Rust errors as Python exceptions: stepping out of order is a `RuntimeError`, everything a
/// user can get wrong (configuration, action, robot file) a `ValueError`.
fn py_err(e: EnvError) -> PyErr {
    match e {
        EnvError::NeedsReset => PyRuntimeError::new_err(e.to_string()),
        e => PyValueError::new_err(e.to_string()),
    }
}

/// Merges `overrides` into `base`, object by object (other values are replaced).
fn merge(base: &mut serde_json::Value, overrides: serde_json::Value) {
    match (base, overrides) {
        (serde_json::Value::Object(b), serde_json::Value::Object(o)) => {
            for (k, v) in o {
                merge(b.entry(k).or_insert(serde_json::Value::Null), v);
            }
        }
        (b, o) => *b = o,
    }
}

/// The scenario: the preset `base` (default the paper's), then the fields of `file` (TOML or
/// JSON), then those of `overrides` (JSON text), nested tables merged field by field; validated.
fn scenario(
    base: Option<&str>,
    file: Option<&str>,
    overrides: Option<&str>,
) -> Result<ArmEnvConfig, EnvError> {
    let bad = |path: &str, reason: String| EnvError::Scenario {
        path: path.into(),
        reason,
    };
    let mut value = match base {
        None => serde_json::Value::Object(Default::default()),
        Some(name) => {
            let preset = ArmEnvConfig::preset(name).ok_or_else(|| {
                bad(
                    name,
                    format!(
                        "no such preset: use one of {}",
                        ArmEnvConfig::PRESETS.join(", ")
                    ),
                )
            })?;
            serde_json::to_value(&preset).map_err(|e| bad(name, e.to_string()))?
        }
    };
    if let Some(path) = file {
        let text = std::fs::read_to_string(path).map_err(|e| bad(path, e.to_string()))?;
        let parsed = if Path::new(path).extension().is_some_and(|e| e == "json") {
            serde_json::from_str(&text).map_err(|e| bad(path, e.to_string()))?
        } else {
            toml::from_str(&text).map_err(|e| bad(path, e.to_string()))?
        };
        merge(&mut value, parsed);
    }
    if let Some(json) = overrides {
        let parsed = serde_json::from_str(json).map_err(|e| bad("<config>", e.to_string()))?;
        merge(&mut value, parsed);
    }
    let config: ArmEnvConfig = serde_json::from_value(value)
        .map_err(|e| bad(file.unwrap_or("<config>"), e.to_string()))?;
    config.validate()?;
    Ok(config)
}

/// The resolved scenario as JSON: the preset `preset` (default the paper's), then `file`, then
/// `overrides` (JSON), with the collision geometry named (`ArmEnvConfig::resolve_geometry`).
#[pyfunction]
#[pyo3(signature = (file=None, overrides=None, preset=None))]
fn resolve_config(
    file: Option<&str>,
    overrides: Option<&str>,
    preset: Option<&str>,
) -> PyResult<String> {
    let mut config = scenario(preset, file, overrides).map_err(py_err)?;
    config.resolve_geometry();
    serde_json::to_string(&config).map_err(|e| PyValueError::new_err(e.to_string()))
}

/// Copies an action array (any strides) into `out`.
fn read_action(a: &PyReadonlyArray1<'_, f32>, out: &mut Vec<f32>) {
    out.clear();
    match a.as_slice() {
        Ok(s) => out.extend_from_slice(s),
        Err(_) => out.extend(a.as_array().iter().copied()),
    }
}

fn outcome_name(o: Outcome) -> &'static str {
    match o {
        Outcome::Running => "running",
        Outcome::Success => "success",
        Outcome::Collision => "collision",
        Outcome::Timeout => "timeout",
    }
}

/// One arm scene (`veer_env::ArmEnv`).
#[pyclass(module = "veer._veer", name = "Env")]
struct PyEnv {
    env: ArmEnv,
    action: Vec<f32>,
}

/// `(obs, reward, terminated, truncated, info)`.
type StepOut<'py> = (
    Bound<'py, PyArray1<f32>>,
    f64,
    bool,
    bool,
    Bound<'py, PyDict>,
);

impl PyEnv {
    /// What the last step did: every reward term (`reward_*`), the distances, success,
    /// collision, the end effector and the reward's target.
    fn info_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let i = self.env.info();
        let t = &i.terms;
        let d = PyDict::new(py);
        d.set_item(intern!(py, "step"), i.step)?;
        d.set_item(intern!(py, "reward_position"), t.position)?;
        d.set_item(intern!(py, "reward_direction"), t.direction)?;
        d.set_item(intern!(py, "reward_obstacle"), t.obstacle)?;
        d.set_item(intern!(py, "reward_smoothness"), t.smoothness)?;
        d.set_item(intern!(py, "reward_posture"), t.posture)?;
        d.set_item(intern!(py, "reward_exploration"), t.exploration)?;
        d.set_item(intern!(py, "reward_collision"), t.collision)?;
        d.set_item(intern!(py, "reward_success"), t.success)?;
        d.set_item(intern!(py, "a_hat"), &i.a_hat)?;
        d.set_item(intern!(py, "obstacle_distances_m"), &i.obstacle_distances_m)?;
        d.set_item(intern!(py, "min_distance_m"), i.min_distance_m)?;
        d.set_item(intern!(py, "target_distance_m"), i.target_distance_m)?;
        d.set_item(intern!(py, "ee_m"), i.ee_m)?;
        d.set_item(intern!(py, "reference_target_m"), i.reference_target_m)?;
        d.set_item(intern!(py, "collision"), i.collision)?;
        d.set_item(intern!(py, "success"), i.success)?;
        d.set_item(intern!(py, "is_success"), i.success)?;
        d.set_item(intern!(py, "outcome"), outcome_name(i.outcome))?;
        Ok(d)
    }
}

#[pymethods]
impl PyEnv {
    /// Builds the scene of `config_json` (`ArmEnvConfig` fields as JSON, see `resolve_config`).
    #[new]
    fn new(config_json: &str) -> PyResult<Self> {
        let config = scenario(None, None, Some(config_json)).map_err(py_err)?;
        let env = ArmEnv::new(config).map_err(py_err)?;
        Ok(PyEnv {
            action: Vec::with_capacity(env.q().len()),
            env,
        })
    }

    /// Bounds of the observation and the action: `(obs_low, obs_high, act_low, act_high)`.
    fn bounds(&self) -> (Vec<f32>, Vec<f32>, Vec<f32>, Vec<f32>) {
        let (o, a) = (self.env.observation_space(), self.env.action_space());
        (
            o.low().to_vec(),
            o.high().to_vec(),
            a.low().to_vec(),
            a.high().to_vec(),
        )
    }

    /// Starts an episode (`seed`: reseed every stream; `None`: the next seed of the env's own
    /// stream); returns `(obs, info)`.
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<u64>,
    ) -> PyResult<(Bound<'py, PyArray1<f32>>, Bound<'py, PyDict>)> {
        let obs = PyArray1::from_slice(py, self.env.reset_episode(seed).map_err(py_err)?);
        Ok((obs, self.info_dict(py)?))
    }

    /// Applies one action (float32, one entry per joint); returns
    /// `(obs, reward, terminated, truncated, info)`.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: PyReadonlyArray1<'py, f32>,
    ) -> PyResult<StepOut<'py>> {
        read_action(&action, &mut self.action);
        let (reward, terminated, truncated) =
            self.env.step_in_place(&self.action).map_err(py_err)?;
        let obs = PyArray1::from_slice(py, self.env.observation());
        Ok((obs, reward, terminated, truncated, self.info_dict(py)?))
    }

    /// The episode so far: return, steps, success, collision, closest approach, path length,
    /// whether the guidance planned, re-plans.
    fn episode<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = self.env.summary();
        let d = PyDict::new(py);
        d.set_item("episode_return", s.episode_return)?;
        d.set_item("steps", s.steps)?;
        d.set_item("success", s.success)?;
        d.set_item("collision", s.collision)?;
        d.set_item("min_distance_m", s.min_distance_m)?;
        d.set_item("ee_path_length_m", s.ee_path_length_m)?;
        d.set_item("plan_ok", s.plan_ok)?;
        d.set_item("replans", s.replans)?;
        Ok(d)
    }

    /// Joint positions, rad.
    fn q(&self) -> Vec<f64> {
        self.env.q().to_vec()
    }

    /// The scene now, `height x width x 3` RGB (`veer_render::render_rgb`).
    fn render<'py>(
        &self,
        py: Python<'py>,
        width: u32,
        height: u32,
    ) -> PyResult<Bound<'py, PyArray3<u8>>> {
        render(py, &self.env, width, height)
    }
}

/// `env` drawn as a `height x width x 3` RGB array.
fn render<'py>(
    py: Python<'py>,
    env: &ArmEnv,
    width: u32,
    height: u32,
) -> PyResult<Bound<'py, PyArray3<u8>>> {
    let rgb = py
        .detach(|| veer_render::render_rgb(env, width, height))
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    PyArray1::from_vec(py, rgb).reshape([height as usize, width as usize, 3])
}

/// The buffers a batch step writes, kept between steps.
struct BatchBuffers {
    obs: Vec<f32>,
    rewards: Vec<f64>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    final_obs: Vec<f32>,
    success: Vec<bool>,
    collision: Vec<bool>,
    min_distance_m: Vec<f64>,
    target_distance_m: Vec<f64>,
}

impl BatchBuffers {
    fn new(n: usize, obs_dim: usize) -> Self {
        BatchBuffers {
            obs: vec![0.0; n * obs_dim],
            rewards: vec![0.0; n],
            terminated: vec![false; n],
            truncated: vec![false; n],
            final_obs: vec![0.0; n * obs_dim],
            success: vec![false; n],
            collision: vec![false; n],
            min_distance_m: vec![0.0; n],
            target_distance_m: vec![0.0; n],
        }
    }
}

/// Many arm scenes stepped together in Rust with the GIL released (`veer_env::ArmBatch`).
#[pyclass(module = "veer._veer", name = "Batch")]
struct PyBatch {
    batch: ArmBatch,
    action: Vec<f32>,
    out: BatchBuffers,
}

/// Observations, rewards, terminated, truncated, final observations, success, collision,
/// closest obstacle distance, target distance.
type BatchOut<'py> = (
    Bound<'py, PyArray2<f32>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray2<f32>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
);

impl PyBatch {
    fn rows<'py>(&self, py: Python<'py>, v: &[f32]) -> PyResult<Bound<'py, PyArray2<f32>>> {
        PyArray1::from_slice(py, v).reshape([self.batch.len(), self.batch.obs_dim()])
    }
}

#[pymethods]
impl PyBatch {
    /// `num_envs` copies of the scene of `config_json` on `threads` threads (0: every core);
    /// `same_step`: auto-reset on the step that ends an episode (Stable-Baselines3), else on the
    /// next one (Gymnasium).
    #[new]
    #[pyo3(signature = (config_json, num_envs, threads=0, same_step=false))]
    fn new(config_json: &str, num_envs: usize, threads: usize, same_step: bool) -> PyResult<Self> {
        let config = scenario(None, None, Some(config_json)).map_err(py_err)?;
        let mode = if same_step {
            Autoreset::SameStep
        } else {
            Autoreset::NextStep
        };
        let batch = ArmBatch::new(&config, num_envs, threads, mode).map_err(py_err)?;
        Ok(PyBatch {
            action: Vec::with_capacity(num_envs * batch.act_dim()),
            out: BatchBuffers::new(num_envs, batch.obs_dim()),
            batch,
        })
    }

    /// Copies.
    #[getter]
    fn num_envs(&self) -> usize {
        self.batch.len()
    }

    /// Entries of one observation.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.batch.obs_dim()
    }

    /// Entries of one action.
    #[getter]
    fn act_dim(&self) -> usize {
        self.batch.act_dim()
    }

    /// Copy `index` drawn as a `height x width x 3` RGB array.
    fn render<'py>(
        &self,
        py: Python<'py>,
        index: usize,
        width: u32,
        height: u32,
    ) -> PyResult<Bound<'py, PyArray3<u8>>> {
        let Some(env) = self.batch.envs().get(index) else {
            return Err(PyValueError::new_err(format!(
                "no environment {index} among {}",
                self.batch.len()
            )));
        };
        render(py, env, width, height)
    }

    /// Resets every copy (`seeds`: one per copy; `None` entries, or no list: each copy's own
    /// stream); returns the observations, `num_envs x obs_dim`.
    #[pyo3(signature = (seeds=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seeds: Option<Vec<Option<u64>>>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let seeds = seeds.unwrap_or_default();
        let (batch, obs) = (&mut self.batch, &mut self.out.obs);
        py.detach(|| batch.reset(&seeds, obs)).map_err(py_err)?;
        self.rows(py, &self.out.obs)
    }

    /// Steps every copy with its row of `actions` (float32, `num_envs x act_dim`); see
    /// `BatchOut` for what comes back.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<BatchOut<'py>> {
        let (n, ad) = (self.batch.len(), self.batch.act_dim());
        if actions.shape() != [n, ad] {
            return Err(PyValueError::new_err(format!(
                "actions have shape {:?}, expected [{n}, {ad}]",
                actions.shape()
            )));
        }
        self.action.clear();
        match actions.as_slice() {
            Ok(s) => self.action.extend_from_slice(s),
            Err(_) => self.action.extend(actions.as_array().iter().copied()),
        }
        let (batch, action, o) = (&mut self.batch, &self.action, &mut self.out);
        py.detach(|| {
            batch.step(
                action,
                BatchStep {
                    obs: &mut o.obs,
                    rewards: &mut o.rewards,
                    terminated: &mut o.terminated,
                    truncated: &mut o.truncated,
                    final_obs: &mut o.final_obs,
                    success: &mut o.success,
                    collision: &mut o.collision,
                    min_distance_m: &mut o.min_distance_m,
                    target_distance_m: &mut o.target_distance_m,
                },
            )
        })
        .map_err(py_err)?;
        let o = &self.out;
        Ok((
            self.rows(py, &o.obs)?,
            PyArray1::from_slice(py, &o.rewards),
            PyArray1::from_slice(py, &o.terminated),
            PyArray1::from_slice(py, &o.truncated),
            self.rows(py, &o.final_obs)?,
            PyArray1::from_slice(py, &o.success),
            PyArray1::from_slice(py, &o.collision),
            PyArray1::from_slice(py, &o.min_distance_m),
            PyArray1::from_slice(py, &o.target_distance_m),
        ))
    }
}

/// A trained policy (`veer_rl::policy::ActorPolicy`): its deterministic action for rows of
/// observations, with the GIL released, and the scene it was trained on.
#[pyclass(module = "veer._veer", name = "Policy")]
struct PyPolicy {
    policy: ActorPolicy,
    env_config: Option<String>,
    source: String,
}

/// The `[env]` table of a run folder's `config.toml` as a scene, if the folder has one.
fn run_scene(run_dir: &Path) -> Result<Option<ArmEnvConfig>, EnvError> {
    let path = run_dir.join("config.toml");
    let Ok(text) = std::fs::read_to_string(&path) else {
        return Ok(None);
    };
    let bad = |reason: String| EnvError::Scenario {
        path: path.clone(),
        reason,
    };
    let table: toml::Table = toml::from_str(&text).map_err(|e| bad(e.to_string()))?;
    let Some(env) = table.get("env") else {
        return Ok(None);
    };
    let json = serde_json::to_string(env).map_err(|e| bad(e.to_string()))?;
    scenario(None, None, Some(&json)).map(Some)
}

#[pymethods]
impl PyPolicy {
    /// Loads a run folder, its `model/` (or `model/agent/`), or an ONNX file from `veer export`.
    #[new]
    fn new(path: &str) -> PyResult<Self> {
        let p = Path::new(path);
        if p.extension().is_some_and(|e| e == "onnx") {
            let bytes =
                std::fs::read(p).map_err(|e| PyValueError::new_err(format!("{path}: {e}")))?;
            let exported =
                onnx::read(&bytes).map_err(|e| PyValueError::new_err(format!("{path}: {e}")))?;
            let env_config = exported.get("veer.env_config").map(str::to_string);
            return Ok(PyPolicy {
                policy: exported.policy,
                env_config,
                source: path.into(),
            });
        }
        let policy = ActorPolicy::load(p).map_err(|e| py_err(e.into()))?;
        let env_config = match run_scene(p).map_err(py_err)? {
            Some(c) => {
                Some(serde_json::to_string(&c).map_err(|e| PyValueError::new_err(e.to_string()))?)
            }
            None => None,
        };
        Ok(PyPolicy {
            policy,
            env_config,
            source: path.into(),
        })
    }

    /// Observation low, high; action low, high.
    fn bounds(&self) -> (Vec<f32>, Vec<f32>, Vec<f32>, Vec<f32>) {
        let (o, a) = (self.policy.observation_space(), self.policy.action_space());
        (
            o.low().to_vec(),
            o.high().to_vec(),
            a.low().to_vec(),
            a.high().to_vec(),
        )
    }

    /// `sac` or `ddpg`.
    #[getter]
    fn algo(&self) -> String {
        self.policy.algo().to_string()
    }

    /// What it was loaded from.
    #[getter]
    fn source(&self) -> String {
        self.source.clone()
    }

    /// The scene it was trained on (JSON), when the folder or file says.
    #[getter]
    fn env_config(&self) -> Option<String> {
        self.env_config.clone()
    }

    /// The deterministic actions (environment units) of rows of observations (float32,
    /// `n x obs_dim`).
    fn act<'py>(
        &mut self,
        py: Python<'py>,
        obs: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let (od, ad) = (self.policy.obs_dim(), self.policy.act_dim());
        let shape = obs.shape().to_vec();
        if shape.len() != 2 || shape[1] != od {
            return Err(PyValueError::new_err(format!(
                "observations of shape {shape:?}, expected (n, {od})"
            )));
        }
        // A row-major copy, so that the GIL can be released while the policy runs.
        let rows: Vec<f32> = obs.as_array().iter().copied().collect();
        let mut out = vec![0.0f32; shape[0] * ad];
        let policy = &mut self.policy;
        py.detach(|| -> veer_rl::Result<()> {
            for (row, a) in rows.chunks_exact(od).zip(out.chunks_exact_mut(ad)) {
                policy.act_into(row, a)?;
            }
            Ok(())
        })
        .map_err(|e| py_err(e.into()))?;
        PyArray1::from_vec(py, out).reshape([shape[0], ad])
    }
}

/// Exports the run folder `run_dir`'s actor to `path` as ONNX, with its scene's metadata;
/// returns the observation and action lengths.
#[pyfunction]
fn export_onnx(run_dir: &str, path: &str) -> PyResult<(usize, usize)> {
    let dir = Path::new(run_dir);
    let policy = ActorPolicy::load(dir).map_err(|e| py_err(e.into()))?;
    let config = run_scene(dir).map_err(py_err)?.ok_or_else(|| {
        PyValueError::new_err(format!("{run_dir}: no config.toml with an [env] table"))
    })?;
    let env = ArmEnv::new(config).map_err(py_err)?;
    let name = dir
        .file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
    let extra = [
        ("veer.run".to_string(), name),
        (
            "veer.exported_by".into(),
            format!("veer {} (Python)", env!("CARGO_PKG_VERSION")),
        ),
    ];
    let bytes = veer_env::export::export_onnx(&policy, &env, &extra).map_err(py_err)?;
    veer_rl::checkpoint::write_atomic(Path::new(path), |w| w.write_all(&bytes))
        .map_err(|e| py_err(e.into()))?;
    Ok((policy.obs_dim(), policy.act_dim()))
}

/// The extension module.
#[pymodule]
fn _veer(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyEnv>()?;
    m.add_class::<PyBatch>()?;
    m.add_class::<PyPolicy>()?;
    m.add_function(wrap_pyfunction!(export_onnx, m)?)?;
    m.add_function(wrap_pyfunction!(resolve_config, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
