//! A trained actor outside the learning stack. [`ActorPolicy`] reads a model folder's actor
//! (safetensors, written by `veer-sac` or `veer-ddpg`) or an ONNX file exported from one
//! ([`onnx`]), and gives its deterministic action, `tanh` of the mean head, with buffers
//! allocated once: one call allocates nothing. This module is compiled without the `nn`
//! feature, so a controller that embeds it links no candle. The agents' own deterministic
//! actions (evaluation, replays) run through the same [`deterministic_action`], so the bits
//! agree wherever the policy runs.

mod kernel;
pub mod onnx;

use std::path::{Path, PathBuf};

use serde::Deserialize;

pub use kernel::{HostLayer, deterministic_action};

use kernel::{PaddedLayer, Scratch};

use crate::{BoxSpace, Error, Result};

/// What the actor's last layer outputs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ActorHead {
    /// The mean, then the log-std (SAC's); the action is `tanh(mean)`.
    MeanLogStd,
    /// The action before `tanh` (DDPG's, and an ONNX export's); the action is `tanh(output)`.
    Action,
}

impl ActorHead {
    /// The head of an algorithm's actor by name (`sac`, `ddpg`).
    pub fn of_algo(algo: &str) -> Option<Self> {
        match algo {
            "sac" => Some(Self::MeanLogStd),
            "ddpg" => Some(Self::Action),
            _ => None,
        }
    }

    /// Outputs of the last layer for an action of `act_dim`.
    pub fn outputs(self, act_dim: usize) -> usize {
        match self {
            Self::MeanLogStd => 2 * act_dim,
            Self::Action => act_dim,
        }
    }
}

/// One dense layer that owns its parameters: `y = x wᵀ + b`.
#[derive(Debug, Clone, PartialEq)]
pub struct Layer {
    /// Weight, `out_dim x in_dim`, row-major.
    pub weight: Vec<f32>,
    /// Bias, `out_dim`.
    pub bias: Vec<f32>,
    /// Input width.
    pub in_dim: usize,
    /// Output width.
    pub out_dim: usize,
}

impl Layer {
    /// A view for [`deterministic_action`].
    pub fn host(&self) -> HostLayer<'_> {
        HostLayer {
            w: &self.weight,
            b: &self.bias,
            in_dim: self.in_dim,
            out_dim: self.out_dim,
        }
    }
}

/// A deterministic actor: observation in, action out, no allocation per call.
#[derive(Debug, Clone)]
pub struct ActorPolicy {
    algo: String,
    head: ActorHead,
    layers: Vec<Layer>,
    observation_space: BoxSpace,
    action_space: BoxSpace,
    /// The layers as the kernel reads them (the last one's action rows only).
    padded: Vec<PaddedLayer>,
    scratch: Scratch,
    normalized: Vec<f32>,
}

/// The part of a model folder's `agent/config.json` a policy needs.
#[derive(Deserialize)]
struct ModelHeader {
    algo: String,
    observation_space: BoxSpace,
    action_space: BoxSpace,
}

impl ActorPolicy {
    /// A policy from its layers (ReLU between them), `algo` the name of the algorithm that
    /// trained it, checked: the widths chain from the
    /// observation space to the head's outputs, every parameter is finite, the action space
    /// is finite.
    pub fn new(
        algo: impl Into<String>,
        head: ActorHead,
        layers: Vec<Layer>,
        observation_space: BoxSpace,
        action_space: BoxSpace,
    ) -> Result<Self> {
        let bad = |reason: String| Error::InvalidConfig {
            field: "actor",
            reason,
        };
        if layers.is_empty() {
            return Err(bad("no layers".into()));
        }
        if !action_space.is_bounded() {
            return Err(bad("the action space must be finite".into()));
        }
        let mut width = observation_space.dim();
        for (i, l) in layers.iter().enumerate() {
            if l.in_dim != width {
                return Err(bad(format!(
                    "layer {i} takes {} inputs, the one before gives {width}",
                    l.in_dim
                )));
            }
            if l.out_dim == 0
                || l.in_dim.checked_mul(l.out_dim) != Some(l.weight.len())
                || l.bias.len() != l.out_dim
            {
                return Err(bad(format!(
                    "layer {i}: weight of {} and bias of {} values for {} x {}",
                    l.weight.len(),
                    l.bias.len(),
                    l.out_dim,
                    l.in_dim
                )));
            }
            if let Some(p) = l.weight.iter().chain(&l.bias).position(|v| !v.is_finite()) {
                return Err(bad(format!("layer {i}: parameter {p} is not finite")));
            }
            width = l.out_dim;
        }
        let act_dim = action_space.dim();
        if width != head.outputs(act_dim) {
            return Err(bad(format!(
                "the last layer gives {width} outputs, a {head:?} head of {act_dim} actions {}",
                head.outputs(act_dim)
            )));
        }
        let last = layers.len() - 1;
        let padded: Vec<PaddedLayer> = layers
            .iter()
            .enumerate()
            .map(|(i, l)| PaddedLayer::of(&l.host(), if i == last { act_dim } else { l.out_dim }))
            .collect();
        let scratch = Scratch::for_layers(&padded);
        Ok(Self {
            algo: algo.into(),
            head,
            layers,
            observation_space,
            action_space,
            padded,
            scratch,
            normalized: vec![0.0; act_dim],
        })
    }

    /// Loads the actor of a run folder, its `model/` folder, or that folder's `agent/` (the
    /// files `actor.safetensors` and `config.json` that `veer-sac` and `veer-ddpg` write). A
    /// model folder's manifest, where there is one, is verified first.
    pub fn load(dir: impl AsRef<Path>) -> Result<Self> {
        let agent = agent_dir(dir.as_ref())?;
        if let Some(model) = agent.parent().filter(|m| m.join("manifest.json").is_file()) {
            crate::checkpoint::verify_manifest(model)?;
        }
        let header: ModelHeader = crate::checkpoint::read_json(&agent.join("config.json"))?;
        let head = ActorHead::of_algo(&header.algo).ok_or_else(|| Error::BadCheckpoint {
            path: agent.join("config.json"),
            reason: format!(
                "algorithm {:?} has no actor to run (sac, ddpg)",
                header.algo
            ),
        })?;
        let path = agent.join("actor.safetensors");
        let bytes = std::fs::read(&path).map_err(|e| Error::io(&path, e))?;
        let layers = read_layers(&bytes).map_err(|reason| Error::BadCheckpoint {
            path: path.clone(),
            reason,
        })?;
        Self::new(
            header.algo,
            head,
            layers,
            header.observation_space,
            header.action_space,
        )
        .map_err(|e| Error::BadCheckpoint {
            path,
            reason: e.to_string(),
        })
    }

    /// The algorithm that trained it (`sac`, `ddpg`).
    pub fn algo(&self) -> &str {
        &self.algo
    }

    /// What the last layer outputs.
    pub fn head(&self) -> ActorHead {
        self.head
    }

    /// The layers, input first.
    pub fn layers(&self) -> &[Layer] {
        &self.layers
    }

    /// The observation space the actor was trained on.
    pub fn observation_space(&self) -> &BoxSpace {
        &self.observation_space
    }

    /// The action space (the environment's units).
    pub fn action_space(&self) -> &BoxSpace {
        &self.action_space
    }

    /// Observation length.
    pub fn obs_dim(&self) -> usize {
        self.observation_space.dim()
    }

    /// Action length.
    pub fn act_dim(&self) -> usize {
        self.action_space.dim()
    }

    fn check(&self, obs: &[f32], out: &[f32]) -> Result<()> {
        if obs.len() != self.obs_dim() {
            return Err(Error::DimensionMismatch {
                what: "observation",
                expected: self.obs_dim(),
                got: obs.len(),
            });
        }
        if out.len() != self.act_dim() {
            return Err(Error::DimensionMismatch {
                what: "action",
                expected: self.act_dim(),
                got: out.len(),
            });
        }
        if let Some(index) = obs.iter().position(|v| !v.is_finite()) {
            return Err(Error::NonFinite {
                what: "observation",
                index,
            });
        }
        Ok(())
    }

    /// The action in `[-1, 1]` (what the actor outputs, before the action space's scaling)
    /// into `out`. Allocates nothing.
    pub fn act_normalized_into(&mut self, obs: &[f32], out: &mut [f32]) -> Result<()> {
        self.check(obs, out)?;
        kernel::forward(&self.padded, obs, &mut self.scratch, out);
        Ok(())
    }

    /// The action in the environment's units (the action space's bounds) into `out`.
    /// Allocates nothing.
    pub fn act_into(&mut self, obs: &[f32], out: &mut [f32]) -> Result<()> {
        let mut normalized = std::mem::take(&mut self.normalized);
        let result = self.act_normalized_into(obs, &mut normalized);
        if result.is_ok() {
            self.action_space.unscale_into(&normalized, out);
        }
        self.normalized = normalized;
        result
    }

    /// [`ActorPolicy::act_into`] into a new vector.
    pub fn act(&mut self, obs: &[f32]) -> Result<Vec<f32>> {
        let mut out = vec![0.0; self.act_dim()];
        self.act_into(obs, &mut out)?;
        Ok(out)
    }
}

/// The agent folder under `dir` (a run, its `model/`, or the agent folder itself).
fn agent_dir(dir: &Path) -> Result<PathBuf> {
    for candidate in [
        dir.join("model/agent"),
        dir.join("agent"),
        dir.to_path_buf(),
    ] {
        if candidate.join("actor.safetensors").is_file() {
            return Ok(candidate);
        }
    }
    Err(Error::BadCheckpoint {
        path: dir.into(),
        reason: "no actor here: expected actor.safetensors in DIR, DIR/agent or DIR/model/agent"
            .into(),
    })
}

/// The layers `actor.{i}.weight` / `actor.{i}.bias` of a safetensors file, in order.
fn read_layers(bytes: &[u8]) -> std::result::Result<Vec<Layer>, String> {
    let file = safetensors::SafeTensors::deserialize(bytes).map_err(|e| e.to_string())?;
    type Named = Option<(Vec<usize>, Vec<f32>)>;
    let tensor = |name: &str| -> std::result::Result<Named, String> {
        let Ok(t) = file.tensor(name) else {
            return Ok(None);
        };
        if t.dtype() != safetensors::Dtype::F32 {
            return Err(format!("{name} is {:?}, not F32", t.dtype()));
        }
        let values = t
            .data()
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        Ok(Some((t.shape().to_vec(), values)))
    };
    let mut layers = Vec::new();
    while let Some((shape, weight)) = tensor(&format!("actor.{}.weight", layers.len()))? {
        let i = layers.len();
        let Some((bias_shape, bias)) = tensor(&format!("actor.{i}.bias"))? else {
            return Err(format!("actor.{i}.weight has no actor.{i}.bias"));
        };
        let [out_dim, in_dim] = shape[..] else {
            return Err(format!("actor.{i}.weight has shape {shape:?}, not 2-D"));
        };
        if bias_shape != [out_dim] {
            return Err(format!(
                "actor.{i}.bias has shape {bias_shape:?}, the weight {shape:?}"
            ));
        }
        layers.push(Layer {
            weight,
            bias,
            in_dim,
            out_dim,
        });
    }
    if layers.is_empty() {
        return Err("no tensor actor.0.weight".into());
    }
    if file.len() != 2 * layers.len() {
        return Err(format!(
            "{} tensors, of which {} are the actor's layers",
            file.len(),
            2 * layers.len()
        ));
    }
    Ok(layers)
}
