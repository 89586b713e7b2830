//! MLPs with seeded initialisation, parameter maps, and the Polyak (soft) update.

use std::collections::BTreeMap;

use candle_core::{DType, Device, Tensor, Var};
use candle_nn::VarMap;
use rand::Rng;

use crate::{Error, Result};

/// PyTorch's default `nn.Linear` initialisation from our own seeded generator: weight
/// `[fan_out, fan_in]` and bias `[fan_out]` uniform in `±1/sqrt(fan_in)` (candle's CPU generator
/// cannot be seeded, so weights are drawn here and copied to the device).
pub fn linear_init(fan_in: usize, fan_out: usize, rng: &mut impl Rng) -> (Vec<f32>, Vec<f32>) {
    let bound = 1.0 / (fan_in as f32).sqrt();
    let w = (0..fan_in * fan_out)
        .map(|_| rng.random_range(-bound..bound))
        .collect();
    let b = (0..fan_out)
        .map(|_| rng.random_range(-bound..bound))
        .collect();
    (w, b)
}

/// Hidden-layer activation of an [`Mlp`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[non_exhaustive]
pub enum Activation {
    /// `max(x, 0)`.
    Relu,
    /// `tanh(x)`.
    Tanh,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Tracking {
    Full,
    InputOnly,
    None,
}

/// One fully connected layer: `y = x Wᵀ + b`, `W` of shape `[out, in]`.
#[derive(Debug, Clone)]
pub struct LinearLayer {
    /// Weight `[out, in]`.
    pub weight: Var,
    /// Bias `[out]`.
    pub bias: Var,
}

impl LinearLayer {
    /// Input width.
    pub fn in_dim(&self) -> usize {
        self.weight.dims()[1]
    }

    /// Output width.
    pub fn out_dim(&self) -> usize {
        self.weight.dims()[0]
    }

    /// `x Wᵀ + b` for `x` of shape `[batch, in]`.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        Ok(x.matmul(&self.weight.as_tensor().t()?)?
            .broadcast_add(self.bias.as_tensor())?)
    }
}

/// A multilayer perceptron: linear layers with an activation between them and none after the
/// last. Its variables are registered in a [`VarMap`] as `{prefix}.{i}.weight` / `.bias`.
#[derive(Debug, Clone)]
pub struct Mlp {
    /// The layers, input first.
    pub layers: Vec<LinearLayer>,
    /// The activation after every layer but the last.
    pub activation: Activation,
}

fn lock_err() -> Error {
    Error::InvalidConfig {
        field: "VarMap",
        reason: "lock poisoned".into(),
    }
}

impl Mlp {
    /// Builds an MLP with widths `sizes` (`[in, hidden.., out]`), initialised with
    /// [`linear_init`] from `rng`, its variables added to `varmap` under `prefix`.
    pub fn new(
        varmap: &VarMap,
        prefix: &str,
        sizes: &[usize],
        activation: Activation,
        device: &Device,
        rng: &mut impl Rng,
    ) -> Result<Self> {
        if sizes.len() < 2 || sizes.contains(&0) {
            return Err(Error::InvalidConfig {
                field: "net_arch",
                reason: format!(
                    "layer widths {sizes:?} need at least input and output, all positive"
                ),
            });
        }
        let mut layers = Vec::with_capacity(sizes.len() - 1);
        let mut data = varmap.data().lock().map_err(|_| lock_err())?;
        for (i, win) in sizes.windows(2).enumerate() {
            let (fan_in, fan_out) = (win[0], win[1]);
            let (w, b) = linear_init(fan_in, fan_out, rng);
            let weight = Var::from_tensor(&Tensor::from_vec(w, (fan_out, fan_in), device)?)?;
            let bias = Var::from_tensor(&Tensor::from_vec(b, fan_out, device)?)?;
            data.insert(format!("{prefix}.{i}.weight"), weight.clone());
            data.insert(format!("{prefix}.{i}.bias"), bias.clone());
            layers.push(LinearLayer { weight, bias });
        }
        Ok(Self { layers, activation })
    }

    /// The forward pass for `x` of shape `[batch, in]`, tracked for back-propagation.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        self.forward_impl(x, Tracking::Full)
    }

    /// The forward pass without gradient tracking (PyTorch's `no_grad`): no graph is recorded
    /// (for targets and acting).
    pub fn forward_no_grad(&self, x: &Tensor) -> Result<Tensor> {
        self.forward_impl(&x.detach(), Tracking::None)
    }

    /// The forward pass tracked through its input only: back-propagation gives the gradient
    /// with respect to `x` but computes none for this network's weights (on CPU; elsewhere the
    /// weight gradients are computed and simply not used). For a critic inside an actor loss.
    pub fn forward_fixed_weights(&self, x: &Tensor) -> Result<Tensor> {
        self.forward_impl(x, Tracking::InputOnly)
    }

    fn fused(&self, x: &Tensor) -> bool {
        matches!(x.device(), Device::Cpu) && x.dtype() == DType::F32 && x.rank() == 2
    }

    fn forward_impl(&self, x: &Tensor, tracking: Tracking) -> Result<Tensor> {
        let mut h = x.clone();
        let n = self.layers.len();
        let fused = self.fused(x) && !matches!(self.activation, Activation::Tanh);
        for (i, l) in self.layers.iter().enumerate() {
            let hidden = i + 1 < n;
            if fused {
                let op = crate::linear_op::LinearOp {
                    relu: hidden,
                    weight_grads: tracking == Tracking::Full,
                };
                h = crate::linear_op::linear(
                    &h,
                    l.weight.as_tensor(),
                    l.bias.as_tensor(),
                    op,
                    tracking != Tracking::None,
                )?;
                continue;
            }
            h = if tracking == Tracking::None {
                let w = l.weight.as_tensor().detach();
                let b = l.bias.as_tensor().detach();
                h.matmul(&w.t()?)?.broadcast_add(&b)?
            } else {
                l.forward(&h)?
            };
            if hidden {
                h = match self.activation {
                    Activation::Relu => h.relu()?,
                    Activation::Tanh => h.tanh()?,
                };
            }
        }
        Ok(h)
    }

    /// The forward pass with candle's own ops (matmul, add, relu), tracked: the reference the
    /// fused CPU op is tested against.
    pub fn forward_reference(&self, x: &Tensor) -> Result<Tensor> {
        let mut h = x.clone();
        let n = self.layers.len();
        for (i, l) in self.layers.iter().enumerate() {
            h = l.forward(&h)?;
            if i + 1 < n {
                h = match self.activation {
                    Activation::Relu => h.relu()?,
                    Activation::Tanh => h.tanh()?,
                };
            }
        }
        Ok(h)
    }

    /// Every weight and bias, input layer first.
    pub fn vars(&self) -> impl Iterator<Item = &Var> {
        self.layers.iter().flat_map(|l| [&l.weight, &l.bias])
    }

    /// Multiply-adds of one forward pass per sample.
    pub fn macs_per_sample(&self) -> usize {
        self.layers.iter().map(|l| l.in_dim() * l.out_dim()).sum()
    }
}

/// The variables of `varmap` sorted by name (a deterministic order).
pub fn sorted_vars(varmap: &VarMap) -> Result<Vec<(String, Var)>> {
    let data = varmap.data().lock().map_err(|_| lock_err())?;
    let mut v: BTreeMap<String, Var> = BTreeMap::new();
    for (k, var) in data.iter() {
        v.insert(k.clone(), var.clone());
    }
    Ok(v.into_iter().collect())
}

/// Pairs the variables of `target` and `source` by name, checking that both hold the same names
/// with the same shapes.
pub fn paired_vars(target: &VarMap, source: &VarMap) -> Result<Vec<(Var, Var)>> {
    let t = sorted_vars(target)?;
    let s = sorted_vars(source)?;
    if t.len() != s.len() {
        return Err(Error::InvalidConfig {
            field: "soft_update",
            reason: format!("target has {} variables, source {}", t.len(), s.len()),
        });
    }
    t.into_iter()
        .zip(s)
        .map(|((tn, tv), (sn, sv))| {
            if tn != sn || tv.shape() != sv.shape() {
                return Err(Error::InvalidConfig {
                    field: "soft_update",
                    reason: format!(
                        "target {tn} {:?} does not match source {sn} {:?}",
                        tv.shape(),
                        sv.shape()
                    ),
                });
            }
            Ok((tv, sv))
        })
        .collect()
}

/// Polyak update `target ← tau · source + (1 - tau) · target` over variables paired by name
/// (see [`paired_vars`]). `tau = 1` copies exactly; `tau = 0` changes nothing.
pub fn soft_update(pairs: &[(Var, Var)], tau: f64) -> Result<()> {
    if !(0.0..=1.0).contains(&tau) {
        return Err(Error::InvalidConfig {
            field: "tau",
            reason: format!("{tau} is outside [0, 1]"),
        });
    }
    if tau == 0.0 {
        return Ok(());
    }
    // Two halves of about equal size at once: elementwise, so the same bits on one thread.
    let sizes: Vec<usize> = pairs.iter().map(|(t, _)| t.elem_count()).collect();
    let (a, b) = pairs.split_at(half_split(&sizes));
    let (ra, rb) = crate::join(|| soft_update_pairs(a, tau), || soft_update_pairs(b, tau));
    ra.and(rb)
}

fn soft_update_pairs(pairs: &[(Var, Var)], tau: f64) -> Result<()> {
    for (t, s) in pairs {
        if tau == 1.0 {
            t.set(&s.as_tensor().copy()?)?;
        } else if matches!(t.device(), Device::Cpu) && t.dtype() == DType::F32 {
            crate::fast::polyak_inplace(t, s, tau as f32)?;
        } else {
            let next = ((s.as_tensor() * tau)? + (t.as_tensor() * (1.0 - tau))?)?;
            t.set(&next)?;
        }
    }
    Ok(())
}

/// The index that splits items of these sizes into a prefix and a rest of the most nearly
/// equal totals (for work done in two parts at once).
pub(crate) fn half_split(sizes: &[usize]) -> usize {
    let total: usize = sizes.iter().sum();
    let mut best = (total, 0);
    let mut acc = 0;
    for (i, &n) in sizes.iter().enumerate() {
        acc += n;
        let gap = acc.abs_diff(total - acc);
        if gap < best.0 {
            best = (gap, i + 1);
        }
    }
    best.1
}

/// Copies every variable of `source` into `target` (paired by name): a hard update.
pub fn hard_update(pairs: &[(Var, Var)]) -> Result<()> {
    soft_update(pairs, 1.0)
}

#[cfg(test)]
mod tests {
    use super::half_split;

    #[test]
    fn half_split_balances_the_totals() {
        // Twin critics' variables in name order: the split falls between the two.
        let critic = [256, 5376, 256, 65536, 1, 256];
        let twins: Vec<usize> = critic.iter().chain(&critic).copied().collect();
        assert_eq!(half_split(&twins), 6);
        assert_eq!(half_split(&[1, 1, 1, 9]), 3);
        assert_eq!(half_split(&[]), 0);
        assert_eq!(half_split(&[4]), 0);
    }
}
