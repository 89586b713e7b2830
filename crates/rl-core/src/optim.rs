//! Adam, with its state exposed for checkpoints.

use std::collections::HashMap;

use candle_core::backprop::GradStore;
use candle_core::{DType, Device, Tensor, Var};
use serde::{Deserialize, Serialize};

use crate::fast::{AdamStep, adam_inplace, adam_inplace_tensor};
use crate::{Error, Result};

/// Adam hyper-parameters (the update of candle's `AdamW` with weight decay 0, i.e. PyTorch's Adam).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdamConfig {
    /// Learning rate. Default 3e-4.
    pub lr: f64,
    /// First-moment decay. Default 0.9.
    pub beta1: f64,
    /// Second-moment decay. Default 0.999.
    pub beta2: f64,
    /// Denominator epsilon. Default 1e-8.
    pub eps: f64,
}

impl Default for AdamConfig {
    fn default() -> Self {
        Self {
            lr: 3e-4,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
        }
    }
}

enum Moments {
    /// CPU f32: plain vectors updated in place.
    Host(Vec<f32>, Vec<f32>),
    /// Any other device or dtype: tensors.
    Device(Tensor, Tensor),
}

struct Slot {
    name: String,
    var: Var,
    moments: Moments,
}

/// One host Adam step of `slots`, each with its gradient from `grads` (skipped without one).
fn step_host_slots(slots: &mut [Slot], grads: &[(&Var, &[f32])], p: AdamStep) -> Result<()> {
    for slot in slots {
        let id = slot.var.as_tensor().id();
        let Some((_, g)) = grads.iter().find(|(v, _)| v.as_tensor().id() == id) else {
            continue;
        };
        let Moments::Host(m, v) = &mut slot.moments else {
            return Err(Error::InvalidConfig {
                field: "device",
                reason: "Adam::step_host needs CPU f32 variables".into(),
            });
        };
        adam_inplace(&slot.var, g, m, v, p)?;
    }
    Ok(())
}

/// Adam over a named set of variables. Unlike candle's `AdamW`, its state (moments and step
/// count) can be saved and restored, so a resumed training continues bit-identically. On CPU
/// with f32 the update runs in place, without allocating.
pub struct Adam {
    slots: Vec<Slot>,
    step_t: u64,
    config: AdamConfig,
}

impl std::fmt::Debug for Adam {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Adam")
            .field("vars", &self.slots.len())
            .field("step_t", &self.step_t)
            .field("config", &self.config)
            .finish()
    }
}

impl Adam {
    /// Adam over `vars` (name, variable), with zero moments.
    pub fn new(vars: Vec<(String, Var)>, config: AdamConfig) -> Result<Self> {
        if !(config.lr >= 0.0 && config.lr.is_finite()) {
            return Err(Error::InvalidConfig {
                field: "learning_rate",
                reason: format!("{} is not a finite non-negative number", config.lr),
            });
        }
        let slots = vars
            .into_iter()
            .map(|(name, var)| {
                let moments = if matches!(var.device(), Device::Cpu) && var.dtype() == DType::F32 {
                    let n = var.elem_count();
                    Moments::Host(vec![0.0; n], vec![0.0; n])
                } else {
                    Moments::Device(var.zeros_like()?, var.zeros_like()?)
                };
                Ok(Slot { name, var, moments })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Self {
            slots,
            step_t: 0,
            config,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &AdamConfig {
        &self.config
    }

    /// Sets the learning rate.
    pub fn set_lr(&mut self, lr: f64) {
        self.config.lr = lr;
    }

    /// Steps taken.
    pub fn step_count(&self) -> u64 {
        self.step_t
    }

    /// The bias corrections `1 / (1 - beta^t)` of the moments at the current step.
    fn bias_scales(&self) -> (f64, f64) {
        let (c, t) = (self.config, self.step_t as i32);
        (1.0 / (1.0 - c.beta1.powi(t)), 1.0 / (1.0 - c.beta2.powi(t)))
    }

    /// Counts a step and returns its host parameters (bias corrections included).
    fn next_step(&mut self) -> AdamStep {
        self.step_t += 1;
        let c = self.config;
        let (scale_m, scale_v) = self.bias_scales();
        AdamStep {
            lr: c.lr as f32,
            beta1: c.beta1 as f32,
            beta2: c.beta2 as f32,
            eps: c.eps as f32,
            scale_m: scale_m as f32,
            scale_v: scale_v as f32,
        }
    }

    /// One Adam step with the gradients in `grads` (variables without a gradient are skipped).
    pub fn step(&mut self, grads: &GradStore) -> Result<()> {
        let p = self.next_step();
        let c = self.config;
        let (scale_m, scale_v) = self.bias_scales();
        for slot in &mut self.slots {
            let Some(g) = grads.get(&slot.var) else {
                continue;
            };
            match &mut slot.moments {
                Moments::Host(m, v) => adam_inplace_tensor(&slot.var, g, m, v, p)?,
                Moments::Device(m, v) => {
                    let next_m = ((&*m * c.beta1)? + (g * (1.0 - c.beta1))?)?;
                    let next_v = ((&*v * c.beta2)? + (g.sqr()? * (1.0 - c.beta2))?)?;
                    let m_hat = (&next_m * scale_m)?;
                    let v_hat = (&next_v * scale_v)?;
                    let upd = (m_hat / (v_hat.sqrt()? + c.eps)?)?;
                    slot.var.set(&(slot.var.as_tensor() - (upd * c.lr)?)?)?;
                    *m = next_m;
                    *v = next_v;
                }
            }
        }
        Ok(())
    }

    /// One Adam step with gradients given as host slices, paired with their variables
    /// (variables without a gradient are skipped). CPU f32 variables only. The variables are
    /// stepped in two halves of about equal size at once (see [`crate::join`]); the update is
    /// elementwise, so the bits are the same on one thread.
    pub fn step_host(&mut self, grads: &[(&Var, &[f32])]) -> Result<()> {
        let p = self.next_step();
        let sizes: Vec<usize> = self.slots.iter().map(|s| s.var.elem_count()).collect();
        let (a, b) = self.slots.split_at_mut(crate::nn::half_split(&sizes));
        let (ra, rb) = crate::join(
            || step_host_slots(a, grads, p),
            || step_host_slots(b, grads, p),
        );
        ra.and(rb)
    }

    /// The state as named tensors (`{name}.m`, `{name}.v`, and `step_t` as a one-element u32
    /// pair of low/high words), on `device`, for a safetensors checkpoint.
    pub fn state_tensors(&self, prefix: &str) -> Result<HashMap<String, Tensor>> {
        let mut out = HashMap::new();
        for s in &self.slots {
            let (m, v) = match &s.moments {
                Moments::Host(m, v) => (
                    Tensor::from_slice(m, s.var.shape(), &Device::Cpu)?,
                    Tensor::from_slice(v, s.var.shape(), &Device::Cpu)?,
                ),
                Moments::Device(m, v) => (m.to_device(&Device::Cpu)?, v.to_device(&Device::Cpu)?),
            };
            out.insert(format!("{prefix}{}.m", s.name), m);
            out.insert(format!("{prefix}{}.v", s.name), v);
        }
        let words = [
            (self.step_t & 0xffff_ffff) as u32,
            (self.step_t >> 32) as u32,
        ];
        out.insert(
            format!("{prefix}step_t"),
            Tensor::from_slice(&words, 2, &Device::Cpu)?,
        );
        Ok(out)
    }

    /// Restores the state written by [`Adam::state_tensors`] with the same `prefix`.
    pub fn load_state_tensors(&mut self, prefix: &str, t: &HashMap<String, Tensor>) -> Result<()> {
        let missing = |k: &str| Error::BadCheckpoint {
            path: "optimizer state".into(),
            reason: format!("missing {k}"),
        };
        let key = format!("{prefix}step_t");
        let w = t.get(&key).ok_or_else(|| missing(&key))?.to_vec1::<u32>()?;
        if w.len() != 2 {
            return Err(missing(&key));
        }
        for s in &mut self.slots {
            let km = format!("{prefix}{}.m", s.name);
            let kv = format!("{prefix}{}.v", s.name);
            let m = t.get(&km).ok_or_else(|| missing(&km))?;
            let v = t.get(&kv).ok_or_else(|| missing(&kv))?;
            if m.shape() != s.var.shape() || v.shape() != s.var.shape() {
                return Err(Error::BadCheckpoint {
                    path: "optimizer state".into(),
                    reason: format!("{} has the wrong shape", s.name),
                });
            }
            match &mut s.moments {
                Moments::Host(hm, hv) => {
                    *hm = m.flatten_all()?.to_dtype(DType::F32)?.to_vec1()?;
                    *hv = v.flatten_all()?.to_dtype(DType::F32)?.to_vec1()?;
                }
                Moments::Device(dm, dv) => {
                    *dm = m.to_device(s.var.device())?.to_dtype(s.var.dtype())?;
                    *dv = v.to_device(s.var.device())?.to_dtype(s.var.dtype())?;
                }
            }
        }
        self.step_t = w[0] as u64 | ((w[1] as u64) << 32);
        Ok(())
    }
}
