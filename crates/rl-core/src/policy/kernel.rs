//! The deterministic actor's forward pass on plain slices: `y = relu(W x + b)` for the hidden
//! layers, the action head's rows only of the last layer, then `tanh`. Each input is
//! zero-padded to a multiple of 32, and each output is one dot product in a fixed order: 32
//! lanes of fused multiply-adds over the chunks, the lanes summed as a tree. AVX2 runs it where
//! the CPU has it, plain Rust elsewhere, with the same bits.

/// One layer's parameters on the host: `y = x wᵀ + b`, `w` `[out_dim, in_dim]` row-major.
#[derive(Debug, Clone, Copy)]
pub struct HostLayer<'a> {
    /// Weight, `out_dim x in_dim`.
    pub w: &'a [f32],
    /// Bias, `out_dim`.
    pub b: &'a [f32],
    /// Input width.
    pub in_dim: usize,
    /// Output width.
    pub out_dim: usize,
}

const LANES: usize = 32;

/// `n` rounded up to whole chunks of lanes.
fn padded(n: usize) -> usize {
    n.div_ceil(LANES) * LANES
}

/// A layer with each weight row zero-padded to whole chunks.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct PaddedLayer {
    w: Vec<f32>,
    b: Vec<f32>,
    /// Padded input width (the row stride of `w`).
    k: usize,
    out_dim: usize,
}

impl PaddedLayer {
    /// The first `rows` rows of `l`, padded.
    pub(crate) fn of(l: &HostLayer<'_>, rows: usize) -> Self {
        let k = padded(l.in_dim);
        let mut w = vec![0.0; rows * k];
        for (dst, src) in w.chunks_exact_mut(k).zip(l.w.chunks_exact(l.in_dim)) {
            dst[..l.in_dim].copy_from_slice(src);
        }
        PaddedLayer {
            w,
            b: l.b[..rows].to_vec(),
            k,
            out_dim: rows,
        }
    }
}

/// The tree that sums the 32 lanes: 16, 8, 4, 2, 1.
#[inline(always)]
fn tree(mut acc: [f32; LANES]) -> f32 {
    let mut width = LANES / 2;
    while width > 0 {
        for l in 0..width {
            acc[l] += acc[l + width];
        }
        width /= 2;
    }
    acc[0]
}

/// `w · x` for whole chunks: lane `l` gets `fma(x[c + l], w[c + l], ·)` for every chunk `c` in
/// order, then the lanes are summed by [`tree`].
fn dot_portable(w: &[f32], x: &[f32]) -> f32 {
    let mut acc = [0.0f32; LANES];
    for (w, x) in w.chunks_exact(LANES).zip(x.chunks_exact(LANES)) {
        for l in 0..LANES {
            acc[l] = x[l].mul_add(w[l], acc[l]);
        }
    }
    tree(acc)
}

/// [`dot_portable`] with AVX2 and FMA: four 8-lane accumulators hold the 32 lanes, each
/// element fused as `mul_add` is, and the tree done in the same order, so the bits are equal.
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
mod x86 {
    use std::arch::x86_64::{
        __m256, _mm_add_ps, _mm_add_ss, _mm_cvtss_f32, _mm_movehl_ps, _mm_shuffle_ps,
        _mm256_add_ps, _mm256_castps256_ps128, _mm256_extractf128_ps, _mm256_fmadd_ps,
        _mm256_loadu_ps, _mm256_setzero_ps,
    };

    use super::LANES;

    /// Whether this CPU runs [`dot`] (detected once, then cached by the standard library).
    pub(super) fn available() -> bool {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }

    /// The tree of `super::tree` on four 8-lane accumulators: lanes l += l + 16, l += l + 8,
    /// then within 8 lanes 4, 2, 1.
    #[target_feature(enable = "avx2,fma")]
    fn tree(a: [__m256; 4]) -> f32 {
        let v = _mm256_add_ps(_mm256_add_ps(a[0], a[2]), _mm256_add_ps(a[1], a[3]));
        let v = _mm_add_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps(v, 1));
        let v = _mm_add_ps(v, _mm_movehl_ps(v, v));
        _mm_cvtss_f32(_mm_add_ss(v, _mm_shuffle_ps(v, v, 1)))
    }

    /// The dot products of `R` rows of `w` (row stride `x.len()`) with `x`: each row's
    /// arithmetic as one `dot_portable`, the rows interleaved so that their chains overlap.
    ///
    /// # Safety
    /// The CPU must have AVX2 and FMA ([`available`]); `x` is whole chunks and `w` holds `R`
    /// rows of its length.
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn dots<const R: usize>(w: &[f32], x: &[f32]) -> [f32; R] {
        let k = x.len();
        assert!(w.len() >= R * k && k.is_multiple_of(LANES));
        let mut a: [[__m256; 4]; R] = [[_mm256_setzero_ps(); 4]; R];
        for c in (0..k).step_by(LANES) {
            for j in 0..4 {
                // SAFETY: `c + 8 j + 8 <= k` and each row `r < R` lies within `w`.
                let xv = unsafe { _mm256_loadu_ps(x.as_ptr().add(c + 8 * j)) };
                for (r, a) in a.iter_mut().enumerate() {
                    let wv = unsafe { _mm256_loadu_ps(w.as_ptr().add(r * k + c + 8 * j)) };
                    a[j] = _mm256_fmadd_ps(xv, wv, a[j]);
                }
            }
        }
        let mut out = [0.0; R];
        for (o, a) in out.iter_mut().zip(a) {
            *o = tree(a);
        }
        out
    }
}

/// `y[j] = b[j] + w[j] · x` (`x` padded), then ReLU if `relu`.
fn dense(l: &PaddedLayer, x: &[f32], y: &mut [f32], relu: bool, fast: bool) {
    let x = &x[..l.k];
    let finish = |s: f32, b: f32| {
        let v = s + b;
        // A select (NaN to 0, as the training's fused layer does).
        if !relu || v > 0.0 { v } else { 0.0 }
    };
    #[cfg(target_arch = "x86_64")]
    if fast {
        const R: usize = 3;
        let rows = l.w.chunks_exact(R * l.k);
        let tail = rows.len() * R;
        for ((y, w), b) in y.chunks_exact_mut(R).zip(rows).zip(l.b.chunks_exact(R)) {
            // SAFETY: `fast` is `x86::available()`; `x` is whole chunks, `w` R rows of it.
            #[allow(unsafe_code)]
            let d = unsafe { x86::dots::<R>(w, x) };
            for r in 0..R {
                y[r] = finish(d[r], b[r]);
            }
        }
        for (j, y) in y.iter_mut().enumerate().take(l.out_dim).skip(tail) {
            // SAFETY: as above, one row.
            #[allow(unsafe_code)]
            let [d] = unsafe { x86::dots::<1>(&l.w[j * l.k..(j + 1) * l.k], x) };
            *y = finish(d, l.b[j]);
        }
        return;
    }
    let _ = fast;
    for ((y, w), &b) in y.iter_mut().zip(l.w.chunks_exact(l.k)).zip(&l.b) {
        *y = finish(dot_portable(w, x), b);
    }
}

/// Buffers for [`forward`], sized once for a network.
#[derive(Debug, Clone, Default)]
pub(crate) struct Scratch {
    x: Vec<f32>,
    a: Vec<f32>,
    b: Vec<f32>,
}

impl Scratch {
    /// Buffers for `layers`.
    pub(crate) fn for_layers(layers: &[PaddedLayer]) -> Self {
        let widest = layers
            .iter()
            .map(|l| l.k.max(padded(l.out_dim)))
            .max()
            .unwrap_or(0);
        Scratch {
            x: vec![0.0; widest],
            a: vec![0.0; widest],
            b: vec![0.0; widest],
        }
    }
}

/// `out = tanh(last layer)` through ReLU hidden layers; `out.len()` is the last layer's width.
/// Allocates nothing when `scratch` is [`Scratch::for_layers`] of `layers`.
pub(crate) fn forward(layers: &[PaddedLayer], obs: &[f32], scratch: &mut Scratch, out: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    let fast = x86::available();
    #[cfg(not(target_arch = "x86_64"))]
    let fast = false;
    let Scratch { x, a, b } = scratch;
    let k0 = layers[0].k;
    if x.len() < k0 {
        x.resize(k0, 0.0);
    }
    x[..obs.len()].copy_from_slice(obs);
    x[obs.len()..k0].fill(0.0);
    let mut input: &mut Vec<f32> = x;
    let (mut y, mut spare): (&mut Vec<f32>, &mut Vec<f32>) = (a, b);
    let n = layers.len();
    for (i, l) in layers.iter().enumerate() {
        if i + 1 == n {
            dense(l, input, out, false, fast);
            break;
        }
        let width = padded(l.out_dim);
        if y.len() < width {
            y.resize(width, 0.0);
        }
        dense(l, input, &mut y[..l.out_dim], true, fast);
        // The padding stays zero whatever an earlier layer left in the buffer.
        y[l.out_dim..width].fill(0.0);
        // This output is the next input; the old input's buffer is free.
        std::mem::swap(&mut input, &mut y);
        std::mem::swap(&mut y, &mut spare);
    }
    for v in out.iter_mut() {
        *v = v.tanh();
    }
}

/// The deterministic action in `[-1, 1]` of an actor whose last layer's first `out.len()`
/// outputs are the action head (SAC's mean, DDPG's whole output): `out = tanh(head)`, the
/// same bits as [`crate::policy::ActorPolicy`] gives. Copies the weights (padded) on every
/// call: for the agents' own evaluation, not a control loop.
///
/// # Panics
/// If there are no layers, `obs` is not the first layer's input width, a layer's slices are
/// shorter than their stated shapes, or the head is wider than the last layer.
pub fn deterministic_action(layers: &[HostLayer<'_>], obs: &[f32], out: &mut [f32]) {
    let n = layers.len();
    assert!(n > 0, "an actor has at least one layer");
    assert_eq!(obs.len(), layers[0].in_dim, "observation width");
    assert!(
        out.len() <= layers[n - 1].out_dim,
        "head wider than the output layer"
    );
    let padded: Vec<PaddedLayer> = layers
        .iter()
        .enumerate()
        .map(|(i, l)| PaddedLayer::of(l, if i + 1 == n { out.len() } else { l.out_dim }))
        .collect();
    let mut scratch = Scratch::for_layers(&padded);
    forward(&padded, obs, &mut scratch, out);
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// The AVX2 kernel and the plain one agree bit for bit, on every row count and on inputs
    /// of mixed signs and magnitudes (where any other order of the sums would show).
    #[test]
    fn the_vector_kernel_gives_the_plain_kernels_bits() {
        #[cfg(target_arch = "x86_64")]
        if x86::available() {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
            for k in [32, 64, 256, 416] {
                let x: Vec<f32> = (0..k).map(|_| rng.random_range(-1e3f32..1e3)).collect();
                let w: Vec<f32> = (0..3 * k).map(|_| rng.random_range(-1.0f32..1.0)).collect();
                let want: Vec<f32> = w.chunks_exact(k).map(|w| dot_portable(w, &x)).collect();
                #[allow(unsafe_code)]
                let (three, one) = unsafe { (x86::dots::<3>(&w, &x), x86::dots::<1>(&w[k..], &x)) };
                assert_eq!(three.to_vec(), want, "k = {k}");
                assert_eq!(one[0], want[1], "k = {k}");
            }
        }
    }

    /// Padding changes nothing: a layer's outputs equal the plain dot products in f64 to f32
    /// rounding, and a narrower layer after a wider one reads zeros past its input.
    #[test]
    fn padded_layers_compute_the_affine_map() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let dims = [(14usize, 300usize), (300, 40), (40, 5)];
        let params: Vec<(Vec<f32>, Vec<f32>)> = dims
            .iter()
            .map(|&(i, o)| {
                (
                    (0..i * o).map(|_| rng.random_range(-0.2f32..0.2)).collect(),
                    (0..o).map(|_| rng.random_range(-0.1f32..0.1)).collect(),
                )
            })
            .collect();
        let layers: Vec<HostLayer<'_>> = params
            .iter()
            .zip(dims)
            .map(|((w, b), (i, o))| HostLayer {
                w,
                b,
                in_dim: i,
                out_dim: o,
            })
            .collect();
        let obs: Vec<f32> = (0..14).map(|_| rng.random_range(-2.0f32..2.0)).collect();
        let mut out = [0.0f32; 3];
        deterministic_action(&layers, &obs, &mut out);
        // f64 reference
        let mut h: Vec<f64> = obs.iter().map(|&v| f64::from(v)).collect();
        for (n, l) in layers.iter().enumerate() {
            let rows = if n + 1 == layers.len() { 3 } else { l.out_dim };
            h = (0..rows)
                .map(|j| {
                    let s: f64 = (0..l.in_dim)
                        .map(|p| f64::from(l.w[j * l.in_dim + p]) * h[p])
                        .sum::<f64>()
                        + f64::from(l.b[j]);
                    if n + 1 < layers.len() {
                        s.max(0.0)
                    } else {
                        s.tanh()
                    }
                })
                .collect();
        }
        for (a, b) in out.iter().zip(&h) {
            assert!((f64::from(*a) - b).abs() < 1e-5, "{a} vs {b}");
        }
    }
}
