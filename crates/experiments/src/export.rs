//! `veer export`: a run's deterministic actor as an ONNX file for a robot's controller, with
//! the scene's metadata ([`veer_env::export::policy_metadata`]) and where it came from.

use std::path::{Path, PathBuf};

use serde::Serialize;
use veer_env::ArmEnv;
use veer_rl::policy::ActorPolicy;

use crate::run_dir::{CONFIG_TOML, PROVENANCE_JSON, Provenance, build_version, model_dir};
use crate::{Error, Result, RunConfig};

/// The file `veer export` writes in the run folder unless told otherwise.
pub const POLICY_ONNX: &str = "policy.onnx";

/// What `veer export` wrote (its JSON output).
#[derive(Debug, Clone, Serialize)]
pub struct ExportSummary {
    /// The run folder.
    pub run: PathBuf,
    /// The model folder the actor was read from.
    pub model: PathBuf,
    /// The ONNX file.
    pub onnx: PathBuf,
    /// `sac` or `ddpg`.
    pub algo: String,
    /// Observation length.
    pub obs_dim: usize,
    /// Action length.
    pub act_dim: usize,
    /// The control period, s.
    pub control_period_s: f64,
    /// The file's size.
    pub bytes: usize,
}

/// Exports the model of `run_dir` (the final one, or the latest checkpoint of an unfinished
/// run) to `out` (default `RUN/policy.onnx`), written atomically.
pub fn export_run(run_dir: &Path, out: Option<&Path>) -> Result<ExportSummary> {
    let config = RunConfig::from_file(run_dir.join(CONFIG_TOML))?.resolved()?;
    let model = model_dir(run_dir).ok_or_else(|| Error::Malformed {
        path: run_dir.to_path_buf(),
        reason: "no model and no checkpoint in this run folder".into(),
    })?;
    let policy = ActorPolicy::load(&model)?;
    let env = ArmEnv::new(config.env.clone())?;
    let (version, commit) = build_version();
    let name = run_dir
        .file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
    let mut extra = vec![
        ("veer.run".to_string(), name),
        ("veer.model".into(), model.display().to_string()),
        (
            "veer.exported_by".into(),
            format!("veer {version} ({commit})"),
        ),
    ];
    if let Ok(p) = veer_rl::checkpoint::read_json::<Provenance>(&run_dir.join(PROVENANCE_JSON)) {
        extra.push((
            "veer.trained_by".into(),
            format!("veer {} ({})", p.veer_version, p.commit),
        ));
    }
    let bytes = veer_env::export::export_onnx(&policy, &env, &extra)?;
    let onnx = out.map_or_else(|| run_dir.join(POLICY_ONNX), Path::to_path_buf);
    veer_rl::checkpoint::write_atomic(&onnx, |w| w.write_all(&bytes))?;
    Ok(ExportSummary {
        run: run_dir.to_path_buf(),
        model,
        onnx,
        algo: policy.algo().to_string(),
        obs_dim: policy.obs_dim(),
        act_dim: policy.act_dim(),
        control_period_s: config.env.dt_s,
        bytes: bytes.len(),
    })
}
