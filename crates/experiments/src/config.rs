//! What one training run is: algorithm, guidance, seed, schedule and every setting, as TOML.

use std::path::Path;

use serde::{Deserialize, Serialize};
use veer_ddpg::DdpgConfig;
use veer_env::{ArmEnvConfig, GuidanceMode};
use veer_sac::SacConfig;

use crate::{Error, Result};

/// The learning algorithm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Algo {
    /// Soft Actor-Critic. Default.
    #[default]
    Sac,
    /// Deep Deterministic Policy Gradient.
    Ddpg,
}

impl Algo {
    /// `"sac"` or `"ddpg"`.
    pub fn name(self) -> &'static str {
        match self {
            Algo::Sac => "sac",
            Algo::Ddpg => "ddpg",
        }
    }
}

/// The guidance mode's short name, as the command line and run folders spell it.
pub fn guidance_name(mode: GuidanceMode) -> &'static str {
    match mode {
        GuidanceMode::None => "none",
        GuidanceMode::Rrt => "rrt",
        GuidanceMode::SpaceTime => "spacetime",
        GuidanceMode::Replan => "replan",
        GuidanceMode::Residual => "residual",
    }
}

/// Parses a guidance mode: `none`, `rrt`, `spacetime` (or `space_time`), `replan`, `residual`.
pub fn parse_guidance(s: &str) -> Result<GuidanceMode> {
    Ok(match s.to_ascii_lowercase().replace('-', "_").as_str() {
        "none" => GuidanceMode::None,
        "rrt" => GuidanceMode::Rrt,
        "spacetime" | "space_time" => GuidanceMode::SpaceTime,
        "replan" => GuidanceMode::Replan,
        "residual" => GuidanceMode::Residual,
        _ => {
            return Err(Error::Config(format!(
                "unknown guidance mode {s:?}: use none, rrt, spacetime, replan or residual"
            )));
        }
    })
}

/// The scenario's name: the algorithm, then the guidance unless none (`sac_rrt`, `ddpg`, ...).
pub fn scenario_name(algo: Algo, guidance: GuidanceMode) -> String {
    match guidance {
        GuidanceMode::None => algo.name().to_string(),
        g => format!("{}_{}", algo.name(), guidance_name(g)),
    }
}

/// Everything one training run needs. Defaults are the paper experiment (SPEC §5–6): SAC with
/// RRT guidance, the paper's hyperparameters, 100,000 steps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RunConfig {
    /// The algorithm.
    pub algo: Algo,
    /// Master seed of the agent (weights, exploration, minibatches, training episodes).
    pub seed: u64,
    /// Environment steps to train.
    pub total_steps: u64,
    /// Steps between evaluations during training (0: none).
    pub eval_every_steps: u64,
    /// Episodes per evaluation during training.
    pub eval_episodes: usize,
    /// Episodes of the final evaluation.
    pub final_eval_episodes: usize,
    /// Evaluation episode `i` is reset with `eval_seed + i`, the same for every run, so all
    /// scenarios meet the same obstacle phases and noise.
    pub eval_seed: u64,
    /// Steps between checkpoints (0: only at the end).
    pub checkpoint_every_steps: u64,
    /// Threads for the networks' matrix products (1 for parallel runs; 0: `VEER_THREADS`, else
    /// every core). Results are the same bits at any count.
    pub threads: usize,
    /// The environment (scene, reward, guidance).
    pub env: ArmEnvConfig,
    /// SAC's settings (used when `algo = "sac"`).
    pub sac: SacConfig,
    /// DDPG's settings (used when `algo = "ddpg"`).
    pub ddpg: DdpgConfig,
}

impl Default for RunConfig {
    fn default() -> Self {
        RunConfig {
            algo: Algo::Sac,
            seed: 0,
            total_steps: 100_000,
            eval_every_steps: 5_000,
            eval_episodes: 20,
            final_eval_episodes: 100,
            eval_seed: 1_000_000,
            checkpoint_every_steps: 5_000,
            threads: 1,
            env: ArmEnvConfig::paper().with_guidance(GuidanceMode::Rrt),
            sac: SacConfig::paper(),
            ddpg: DdpgConfig::paper(),
        }
    }
}

impl RunConfig {
    /// The paper experiment for `algo` with `guidance` and `seed`.
    pub fn paper(algo: Algo, guidance: GuidanceMode, seed: u64) -> Self {
        let mut c = RunConfig {
            algo,
            seed,
            ..RunConfig::default()
        };
        c.env.guidance.mode = guidance;
        c
    }

    /// Reads a (partial) TOML configuration; missing fields take the defaults.
    pub fn from_file(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        toml::from_str(&text).map_err(|source| Error::Toml {
            path: path.to_path_buf(),
            source,
        })
    }

    /// The configuration as TOML.
    pub fn to_toml(&self) -> Result<String> {
        toml::to_string_pretty(self).map_err(|e| Error::Config(format!("cannot write TOML: {e}")))
    }

    /// The guidance mode.
    pub fn guidance(&self) -> GuidanceMode {
        self.env.guidance.mode
    }

    /// The scenario's name (`sac_rrt`, `sac`, `ddpg_rrt`, `ddpg`, `sac_residual`, ...).
    pub fn scenario(&self) -> String {
        scenario_name(self.algo, self.guidance())
    }

    /// Copies the run's seed into the algorithm's config and checks every value.
    pub fn resolved(mut self) -> Result<Self> {
        self.sac.seed = self.seed;
        self.ddpg.seed = self.seed;
        if self.total_steps == 0 {
            return Err(Error::Config("total_steps must be at least 1".into()));
        }
        if self.eval_every_steps > 0 && self.eval_episodes == 0 {
            return Err(Error::Config(
                "eval_episodes must be at least 1 when eval_every_steps > 0".into(),
            ));
        }
        if self.final_eval_episodes == 0 {
            return Err(Error::Config(
                "final_eval_episodes must be at least 1".into(),
            ));
        }
        self.env.validate()?;
        Ok(self)
    }
}
