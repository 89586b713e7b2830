//! MLP passes on the host (CPU f32) with a hand-written backward: a forward that keeps each
//! layer's output, the weight gradients of a whole batch, and the input gradient of some rows
//! through fixed weights. Plain slices and reusable buffers, no autograd graph: what an update
//! written by hand is made of (see `veer-sac`). The matrix products are those of the fused
//! candle op, so the bits are the same at any thread count.

use candle_core::{Storage, Var};

use crate::fast::f32_slice;

use crate::linear_op::gemm_f32;
use crate::{Error, Mlp, Result};

pub use crate::policy::HostLayer;

/// The gradients of one layer's weight and bias.
#[derive(Debug, Clone, Default)]
pub struct LayerGrads {
    /// `d loss / d w`, `out_dim x in_dim`.
    pub w: Vec<f32>,
    /// `d loss / d b`, `out_dim`.
    pub b: Vec<f32>,
}

/// What a forward pass keeps for its backward: every layer's output (after the ReLU for hidden
/// layers), `rows` rows each.
#[derive(Debug, Clone, Default)]
pub struct Trace {
    /// Rows (samples) of the pass.
    pub rows: usize,
    /// Output of layer `i`, `rows x out_dim(i)`.
    pub outs: Vec<Vec<f32>>,
}

impl Trace {
    /// The network's output, `rows x out_dim` of the last layer.
    pub fn output(&self) -> &[f32] {
        self.outs.last().map_or(&[], |o| o.as_slice())
    }
}

/// Runs `f` on the data of `vars` as host slices, read-locked for the call. Every variable must be
/// a contiguous f32 tensor on the CPU.
pub fn with_host_data<R>(vars: &[&Var], f: impl FnOnce(&[&[f32]]) -> R) -> Result<R> {
    let guards: Vec<_> = vars
        .iter()
        .map(|v| v.as_tensor().storage_and_layout())
        .collect();
    let mut slices = Vec::with_capacity(vars.len());
    for (storage, layout) in &guards {
        let slice = match &**storage {
            Storage::Cpu(cpu) => f32_slice(cpu, layout).ok(),
            _ => None,
        };
        slices.push(slice.ok_or_else(|| Error::InvalidConfig {
            field: "device",
            reason: "host passes need contiguous f32 variables on the CPU".into(),
        })?);
    }
    Ok(f(&slices))
}

/// The layers of `mlp` over `data`, the slices of its variables in [`Mlp::vars`] order (weight,
/// bias, input layer first) as [`with_host_data`] gives them.
pub fn host_layers<'a>(mlp: &Mlp, data: &[&'a [f32]]) -> Vec<HostLayer<'a>> {
    mlp.layers
        .iter()
        .zip(data.chunks_exact(2))
        .map(|(l, wb)| HostLayer {
            w: wb[0],
            b: wb[1],
            in_dim: l.in_dim(),
            out_dim: l.out_dim(),
        })
        .collect()
}

/// The forward pass of `x` (`rows x in_dim`), ReLU after every layer but the last, each layer's
/// output kept in `trace`.
///
/// # Panics
/// If `x` or a layer's slices are shorter than their stated shapes.
pub fn forward(layers: &[HostLayer<'_>], x: &[f32], rows: usize, trace: &mut Trace) {
    let threads = crate::num_threads();
    trace.rows = rows;
    trace.outs.resize_with(layers.len(), Vec::new);
    for (i, l) in layers.iter().enumerate() {
        let (done, rest) = trace.outs.split_at_mut(i);
        let input = if i == 0 { x } else { &done[i - 1] };
        let y = &mut rest[0];
        y.resize(rows * l.out_dim, 0.0);
        // y (rows x out) = x (rows x in) * wᵀ (in x out); wᵀ[p][j] = w[j * in + p].
        gemm_f32(
            threads, rows, l.out_dim, l.in_dim, y, false, input, l.in_dim, 1, l.w, 1, l.in_dim,
        );
        let rows_of = y.chunks_exact_mut(l.out_dim);
        let hidden = i + 1 < layers.len();
        crate::simd::wide(
            #[inline(always)]
            || {
                if hidden {
                    for row in rows_of {
                        for (v, &b) in row.iter_mut().zip(l.b) {
                            // A select, not `max` (whose NaN rule keeps it from vectorising).
                            let s = *v + b;
                            *v = if s > 0.0 { s } else { 0.0 };
                        }
                    }
                } else {
                    for row in rows_of {
                        for (v, &b) in row.iter_mut().zip(l.b) {
                            *v += b;
                        }
                    }
                }
            },
        );
    }
}

/// `v[..n]`, growing `v` if it is shorter (never shrinking it), so that a buffer is reused
/// without being cleared each time.
fn at_least(v: &mut Vec<f32>, n: usize) -> &mut [f32] {
    if v.len() < n {
        v.resize(n, 0.0);
    }
    &mut v[..n]
}

/// `g *= (h > 0)` elementwise: the ReLU's backward, given its output `h`.
fn relu_mask(g: &mut [f32], h: &[f32]) {
    // A select, not a branch, so that it vectorises.
    crate::simd::wide(
        #[inline(always)]
        || {
            for (g, &h) in g.iter_mut().zip(h) {
                *g = if h > 0.0 { *g } else { 0.0 };
            }
        },
    )
}

/// The weight gradients of every layer for the pass in `trace` (of input `x`), given
/// `dy = d loss / d output` (its first `rows x out_dim` elements; `dy` and `scratch` are buffers,
/// overwritten). `grads` gets one entry per layer. The input gradient is not computed.
///
/// # Panics
/// If `x`, `dy` or `trace` do not hold the shapes of the pass through `layers`.
pub fn backward_weights(
    layers: &[HostLayer<'_>],
    x: &[f32],
    trace: &Trace,
    dy: &mut Vec<f32>,
    scratch: &mut Vec<f32>,
    grads: &mut Vec<LayerGrads>,
) {
    let rows = trace.rows;
    grads.resize_with(layers.len(), LayerGrads::default);
    for (i, l) in layers.iter().enumerate().rev() {
        let input = if i == 0 { x } else { &trace.outs[i - 1] };
        let g = &mut grads[i];
        let dy_l = &dy[..rows * l.out_dim];
        if i == 0 {
            weight_grads(l, input, dy_l, rows, g);
            break;
        }
        // The weight gradient and the input gradient need only `dy`: side by side (each product
        // on one thread then, so the same bits as one after the other).
        let dx = at_least(scratch, rows * l.in_dim);
        crate::join(
            || weight_grads(l, input, dy_l, rows, g),
            || {
                // dx (rows x in) = dy (rows x out) * w (out x in), then through the previous ReLU.
                gemm_f32(
                    crate::num_threads(),
                    rows,
                    l.in_dim,
                    l.out_dim,
                    dx,
                    false,
                    dy_l,
                    l.out_dim,
                    1,
                    l.w,
                    l.in_dim,
                    1,
                );
                relu_mask(dx, input);
            },
        );
        std::mem::swap(dy, scratch);
    }
}

/// One layer's weight and bias gradients from its input and `dy` (`rows x out_dim`).
fn weight_grads(l: &HostLayer<'_>, input: &[f32], dy: &[f32], rows: usize, g: &mut LayerGrads) {
    g.w.resize(l.out_dim * l.in_dim, 0.0);
    // dw (out x in) = dyᵀ (out x rows) * x (rows x in); dyᵀ[j][r] = dy[r * out + j].
    gemm_f32(
        crate::num_threads(),
        l.out_dim,
        l.in_dim,
        rows,
        &mut g.w,
        false,
        dy,
        1,
        l.out_dim,
        input,
        l.in_dim,
        1,
    );
    g.b.clear();
    g.b.resize(l.out_dim, 0.0);
    crate::simd::wide(
        #[inline(always)]
        || {
            for row in dy.chunks_exact(l.out_dim) {
                for (d, &v) in g.b.iter_mut().zip(row) {
                    *d += v;
                }
            }
        },
    );
}

/// The gradient with respect to input columns `cols` of the rows `rows` of the pass in `trace`,
/// the weights held fixed, given `dy` (its first `rows.len() x out_dim` elements: the output
/// gradients of those rows; `dy` and `scratch` are buffers, overwritten). Writes `rows.len() x cols.len()` into `dx`. Rows not
/// listed cost nothing: for a loss that reaches only some rows (a minimum over twin critics).
///
/// # Panics
/// If a row or a column is out of range, or `dy` is shorter than stated.
pub fn input_grad_rows(
    layers: &[HostLayer<'_>],
    trace: &Trace,
    rows: &[usize],
    cols: std::ops::Range<usize>,
    dy: &mut Vec<f32>,
    scratch: &mut Vec<f32>,
    dx: &mut Vec<f32>,
) {
    let threads = crate::num_threads();
    let m = rows.len();
    for (i, l) in layers.iter().enumerate().rev() {
        if i == 0 {
            // dx (m x cols) = dy (m x out) * w[:, cols] (out x cols).
            dx.resize(m * cols.len(), 0.0);
            if m > 0 && !cols.is_empty() {
                gemm_f32(
                    threads,
                    m,
                    cols.len(),
                    l.out_dim,
                    dx,
                    false,
                    dy,
                    l.out_dim,
                    1,
                    &l.w[cols.start..],
                    l.in_dim,
                    1,
                );
            }
            return;
        }
        let next = at_least(scratch, m * l.in_dim);
        if m > 0 {
            gemm_f32(
                threads, m, l.in_dim, l.out_dim, next, false, dy, l.out_dim, 1, l.w, l.in_dim, 1,
            );
        }
        let h = &trace.outs[i - 1];
        for (g, &r) in next.chunks_exact_mut(l.in_dim).zip(rows) {
            relu_mask(g, &h[r * l.in_dim..][..l.in_dim]);
        }
        std::mem::swap(dy, scratch);
    }
}

/// The deterministic action of an actor on the host: `tanh` of its first `act_dim` outputs,
/// through [`crate::policy::deterministic_action`], the kernel of
/// [`crate::policy::ActorPolicy`], so a trained agent and its exported policy give the same bits.
///
/// # Panics
/// If `obs` is not the network's input width or `act_dim` exceeds its output (the agents check).
pub fn actor_action(actor: &Mlp, obs: &[f32], act_dim: usize) -> Result<Vec<f32>> {
    let vars: Vec<&Var> = actor.vars().collect();
    with_host_data(&vars, |data| {
        let layers = host_layers(actor, data);
        let mut out = vec![0.0; act_dim];
        crate::policy::deterministic_action(&layers, obs, &mut out);
        out
    })
}

#[cfg(test)]
mod tests {
    use candle_core::{Device, Tensor};
    use candle_nn::VarMap;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;
    use crate::Activation;

    fn close(what: &str, got: &[f32], want: &Tensor) {
        let want = want.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        assert_eq!(got.len(), want.len(), "{what}: length");
        let scale = want.iter().fold(1e-6f32, |m, w| m.max(w.abs()));
        for (i, (g, w)) in got.iter().zip(&want).enumerate() {
            assert!(
                (g - w).abs() <= 1e-5 * scale,
                "{what}[{i}]: {g} vs autograd {w}"
            );
        }
    }

    /// Forward, weight gradients and the input gradient of some rows, against candle's own ops
    /// and autograd for `loss = sum(output * c)`.
    #[test]
    fn passes_match_autograd() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let (rows, inp, out) = (37, 9, 3);
        let vm = VarMap::new();
        let mlp = Mlp::new(
            &vm,
            "m",
            &[inp, 20, 13, out],
            Activation::Relu,
            &Device::Cpu,
            &mut rng,
        )
        .unwrap();
        let x: Vec<f32> = (0..rows * inp)
            .map(|_| rng.random_range(-2.0..2.0))
            .collect();
        let c: Vec<f32> = (0..rows * out)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let xt = candle_core::Var::from_slice(&x, (rows, inp), &Device::Cpu).unwrap();
        let ct = Tensor::from_slice(&c, (rows, out), &Device::Cpu).unwrap();
        let y = mlp.forward_reference(xt.as_tensor()).unwrap();
        let grads = (&y * &ct).unwrap().sum_all().unwrap().backward().unwrap();

        let vars: Vec<&Var> = mlp.vars().collect();
        with_host_data(&vars, |d| {
            let layers = host_layers(&mlp, d);
            let mut trace = Trace::default();
            // Twice, the second time into the buffers the first one left.
            for _ in 0..2 {
                forward(&layers, &x, rows, &mut trace);
                close("output", trace.output(), &y);
                let (mut dy, mut scratch, mut g) = (c.clone(), vec![7.0; 3], Vec::new());
                backward_weights(&layers, &x, &trace, &mut dy, &mut scratch, &mut g);
                for (i, (l, g)) in mlp.layers.iter().zip(&g).enumerate() {
                    close(
                        &format!("w{i}"),
                        &g.w,
                        grads.get(l.weight.as_tensor()).unwrap(),
                    );
                    close(
                        &format!("b{i}"),
                        &g.b,
                        grads.get(l.bias.as_tensor()).unwrap(),
                    );
                }
            }
            let dx_all = grads.get(xt.as_tensor()).unwrap().to_vec2::<f32>().unwrap();
            let picked = [3usize, 0, 36, 17];
            let mut dy: Vec<f32> = picked
                .iter()
                .flat_map(|&r| c[r * out..][..out].to_vec())
                .collect();
            let (mut scratch, mut dx) = (vec![1.0; 500], Vec::new());
            input_grad_rows(
                &layers,
                &trace,
                &picked,
                2..7,
                &mut dy,
                &mut scratch,
                &mut dx,
            );
            let want: Vec<f32> = picked
                .iter()
                .flat_map(|&r| dx_all[r][2..7].to_vec())
                .collect();
            close(
                "dx",
                &dx,
                &Tensor::from_vec(want, picked.len() * 5, &Device::Cpu).unwrap(),
            );
        })
        .unwrap();
    }
}
