//! A fused `Linear(+ReLU)` candle op for CPU f32 with a hand-written backward: one node in
//! candle's graph instead of four (matmul, broadcast add, relu, and their backward ops), and no
//! gradient computed where none is needed (input data, or weights held fixed).

use candle_core::{CpuStorage, CustomOp3, Layout, Shape, Storage, Tensor};

use crate::fast::f32_slice;

/// Products with fewer multiply-adds than this stay on one thread (a thread costs more).
const PAR_MIN_MACS: usize = 1 << 22;

/// `dst (m x n) = [dst +] lhs (m x k) * rhs (k x n)`, each operand given by its element strides
/// `(row stride, column stride)`.
///
/// With `threads` above one (the network ops pass [`crate::num_threads`]), a large product is
/// split by rows of `dst` over the helper threads of [`crate::pool`], each part a
/// single-threaded product: every element is summed in the same order whatever the thread count
/// (gemm's blocking depends on `k` only), so results are bit-identical at one thread and at many.
#[allow(clippy::too_many_arguments)]
pub(crate) fn gemm_f32(
    threads: usize,
    m: usize,
    n: usize,
    k: usize,
    dst: &mut [f32],
    accumulate: bool,
    lhs: &[f32],
    lhs_rs: usize,
    lhs_cs: usize,
    rhs: &[f32],
    rhs_rs: usize,
    rhs_cs: usize,
) {
    if m == 0 || n == 0 {
        return;
    }
    let dst = &mut dst[..m * n];
    if k == 0 {
        if !accumulate {
            dst.fill(0.0);
        }
        return;
    }
    let threads = threads.min(m).max(1);
    if threads == 1 || m * n * k < PAR_MIN_MACS {
        gemm_serial(
            m, n, k, dst, accumulate, lhs, lhs_rs, lhs_cs, rhs, rhs_rs, rhs_cs,
        );
        return;
    }
    let rows = m.div_ceil(threads);
    let parts: Vec<std::sync::Mutex<&mut [f32]>> = dst
        .chunks_mut(rows * n)
        .map(std::sync::Mutex::new)
        .collect();
    crate::pool::run(parts.len(), &|t| {
        // Each part is locked once, by one thread: never contended, never poisoned.
        let mut part = parts[t].lock().unwrap_or_else(|e| e.into_inner());
        // Rows `t * rows ..` of `lhs` start at this element (strides are non-negative).
        let lhs = &lhs[t * rows * lhs_rs..];
        let mt = part.len() / n;
        gemm_serial(
            mt, n, k, &mut part, accumulate, lhs, lhs_rs, lhs_cs, rhs, rhs_rs, rhs_cs,
        );
    });
}

/// `sum a[i] b[i]` over 16 lanes (vectorised), lanes then the tail added in a fixed order.
#[inline(always)]
fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0.0f32; 16];
    let (ca, cb) = (a.chunks_exact(16), b.chunks_exact(16));
    let tail: f32 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    for (x, y) in ca.zip(cb) {
        for j in 0..16 {
            acc[j] += x[j] * y[j];
        }
    }
    acc.iter().sum::<f32>() + tail
}

/// `dst = [dst +] a * x` elementwise.
#[inline(always)]
fn axpy(dst: &mut [f32], accumulate: bool, a: f32, x: &[f32]) {
    if accumulate {
        for (d, &x) in dst.iter_mut().zip(x) {
            *d += a * x;
        }
    } else {
        for (d, &x) in dst.iter_mut().zip(x) {
            *d = a * x;
        }
    }
}

/// [`gemm_f32`] on the calling thread: the shapes of a network's one-output layer (a column
/// result, a row result, an outer product) by hand, where gemm's kernels for them are several
/// times slower than these loops; the rest by gemm.
#[allow(clippy::too_many_arguments)]
#[allow(unsafe_code)]
fn gemm_serial(
    m: usize,
    n: usize,
    k: usize,
    dst: &mut [f32],
    accumulate: bool,
    lhs: &[f32],
    lhs_rs: usize,
    lhs_cs: usize,
    rhs: &[f32],
    rhs_rs: usize,
    rhs_cs: usize,
) {
    // Bounds: the largest index touched of each operand must be inside its slice.
    assert!(dst.len() >= m * n, "gemm: dst too small");
    assert!(
        (m - 1) * lhs_rs + (k - 1) * lhs_cs < lhs.len(),
        "gemm: lhs too small"
    );
    assert!(
        (k - 1) * rhs_rs + (n - 1) * rhs_cs < rhs.len(),
        "gemm: rhs too small"
    );
    let set = |d: &mut f32, v: f32| *d = if accumulate { *d + v } else { v };
    if n == 1 && lhs_cs == 1 && rhs_rs == 1 {
        // A matrix of contiguous rows times a contiguous column: one dot product per row.
        crate::simd::wide(
            #[inline(always)]
            || {
                for (i, d) in dst.iter_mut().take(m).enumerate() {
                    set(d, dot(&lhs[i * lhs_rs..][..k], &rhs[..k]));
                }
            },
        );
        return;
    }
    if m == 1 && rhs_cs == 1 {
        // A row vector times a matrix of contiguous rows: a sum of scaled rows.
        let row = &mut dst[..n];
        crate::simd::wide(
            #[inline(always)]
            || {
                for p in 0..k {
                    axpy(
                        row,
                        accumulate || p > 0,
                        lhs[p * lhs_cs],
                        &rhs[p * rhs_rs..][..n],
                    );
                }
            },
        );
        return;
    }
    if k == 1 && rhs_cs == 1 {
        // An outer product.
        crate::simd::wide(
            #[inline(always)]
            || {
                for (i, row) in dst.chunks_exact_mut(n).take(m).enumerate() {
                    axpy(row, accumulate, lhs[i * lhs_rs], &rhs[..n]);
                }
            },
        );
        return;
    }
    // SAFETY: the asserts above keep every element gemm reads or writes inside the slices;
    // `dst` is borrowed mutably and does not alias `lhs` or `rhs` (distinct borrows).
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            n as isize,
            accumulate,
            lhs.as_ptr(),
            lhs_cs as isize,
            lhs_rs as isize,
            rhs.as_ptr(),
            rhs_cs as isize,
            rhs_rs as isize,
            if accumulate { 1.0 } else { 0.0 },
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        )
    }
}

fn with_slice<R>(
    t: &Tensor,
    f: impl FnOnce(&[f32]) -> candle_core::Result<R>,
) -> candle_core::Result<R> {
    let t = t.contiguous()?;
    let (st, l) = t.storage_and_layout();
    match &*st {
        Storage::Cpu(c) => f(f32_slice(c, l)?),
        _ => candle_core::bail!("veer-linear: expected a CPU tensor"),
    }
}

/// `y = x Wᵀ + b`, then ReLU if `relu`. `weight_grads = false` makes the backward skip the
/// gradients of `W` and `b` (used where those weights are held fixed, e.g. the critics inside
/// the actor loss).
#[derive(Debug, Clone, Copy)]
pub(crate) struct LinearOp {
    pub relu: bool,
    pub weight_grads: bool,
}

impl CustomOp3 for LinearOp {
    fn name(&self) -> &'static str {
        "veer-linear"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let (x, w, b) = (f32_slice(s1, l1)?, f32_slice(s2, l2)?, f32_slice(s3, l3)?);
        let (bsz, inp) = l1.shape().dims2()?;
        let (out, inp2) = l2.shape().dims2()?;
        if inp != inp2 || b.len() != out {
            candle_core::bail!(
                "veer-linear: x {:?}, w {:?}, b {:?}",
                l1.shape(),
                l2.shape(),
                l3.shape()
            );
        }
        let mut y = Vec::with_capacity(bsz * out);
        for _ in 0..bsz {
            y.extend_from_slice(b);
        }
        // y += x (bsz x inp) * Wᵀ (inp x out); Wᵀ[p][j] = W[j][p] at j * inp + p.
        gemm_f32(
            crate::num_threads(),
            bsz,
            out,
            inp,
            &mut y,
            true,
            x,
            inp,
            1,
            w,
            1,
            inp,
        );
        if self.relu {
            crate::simd::wide(
                #[inline(always)]
                || {
                    for v in &mut y {
                        *v = if *v > 0.0 { *v } else { 0.0 };
                    }
                },
            );
        }
        Ok((CpuStorage::F32(y), Shape::from((bsz, out))))
    }

    fn bwd(
        &self,
        x: &Tensor,
        w: &Tensor,
        _b: &Tensor,
        res: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let (bsz, inp) = x.dims2()?;
        let (out, _) = w.dims2()?;
        let mut g = with_slice(grad, |g| Ok(g.to_vec()))?;
        if self.relu {
            with_slice(res, |y| {
                // Written as a select (not a conditional store) so that it vectorises: a
                // branchy version of this loop took a quarter of the whole update.
                crate::simd::wide(
                    #[inline(always)]
                    || {
                        for (g, &y) in g.iter_mut().zip(y) {
                            *g = if y > 0.0 { *g } else { 0.0 };
                        }
                    },
                );
                Ok(())
            })?;
        }
        let dev = x.device();
        let dx = if x.track_op() {
            let mut dx = vec![0.0f32; bsz * inp];
            // dx (bsz x inp) = g (bsz x out) * W (out x inp)
            with_slice(w, |w| {
                gemm_f32(
                    crate::num_threads(),
                    bsz,
                    inp,
                    out,
                    &mut dx,
                    false,
                    &g,
                    out,
                    1,
                    w,
                    inp,
                    1,
                );
                Ok(())
            })?;
            Some(Tensor::from_vec(dx, (bsz, inp), dev)?)
        } else {
            None
        };
        let (dw, db) = if self.weight_grads && w.track_op() {
            let mut dw = vec![0.0f32; out * inp];
            // dW (out x inp) = gᵀ (out x bsz) * x (bsz x inp); gᵀ[j][i] = g[i * out + j].
            with_slice(x, |x| {
                gemm_f32(
                    crate::num_threads(),
                    out,
                    inp,
                    bsz,
                    &mut dw,
                    false,
                    &g,
                    1,
                    out,
                    x,
                    inp,
                    1,
                );
                Ok(())
            })?;
            let mut db = vec![0.0f32; out];
            for row in g.chunks_exact(out) {
                for (d, &v) in db.iter_mut().zip(row) {
                    *d += v;
                }
            }
            (
                Some(Tensor::from_vec(dw, (out, inp), dev)?),
                Some(Tensor::from_vec(db, out, dev)?),
            )
        } else {
            (None, None)
        };
        Ok((dx, dw, db))
    }
}

/// Applies the fused op: tracked (with backward) or not.
pub(crate) fn linear(
    x: &Tensor,
    w: &Tensor,
    b: &Tensor,
    op: LinearOp,
    track: bool,
) -> candle_core::Result<Tensor> {
    let x = x.contiguous()?;
    if track {
        x.apply_op3(w, b, op)
    } else {
        x.apply_op3_no_bwd(w, b, &op)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Operands `(m x k)` and `(k x n)` in either layout, with the reference product in f64.
    struct Case {
        m: usize,
        n: usize,
        k: usize,
        lhs: Vec<f32>,
        lhs_t: bool,
        rhs: Vec<f32>,
        rhs_t: bool,
    }

    impl Case {
        fn new(m: usize, n: usize, k: usize, lhs_t: bool, rhs_t: bool) -> Self {
            // Not exactly representable products: the order of a sum shows in its last bits.
            let val = |i: usize, s: f32| (i as f32 * s).sin() * 1.7 + 0.1;
            Self {
                m,
                n,
                k,
                lhs: (0..m * k).map(|i| val(i, 0.71)).collect(),
                lhs_t,
                rhs: (0..k * n).map(|i| val(i, 1.37)).collect(),
                rhs_t,
            }
        }

        fn lhs_strides(&self) -> (usize, usize) {
            if self.lhs_t { (1, self.m) } else { (self.k, 1) }
        }

        fn rhs_strides(&self) -> (usize, usize) {
            if self.rhs_t { (1, self.k) } else { (self.n, 1) }
        }

        fn reference(&self, init: f32) -> Vec<f64> {
            let ((lr, lc), (rr, rc)) = (self.lhs_strides(), self.rhs_strides());
            let mut out = vec![init as f64; self.m * self.n];
            for i in 0..self.m {
                for j in 0..self.n {
                    for p in 0..self.k {
                        out[i * self.n + j] +=
                            self.lhs[i * lr + p * lc] as f64 * self.rhs[p * rr + j * rc] as f64;
                    }
                }
            }
            out
        }

        /// `init + sum` with the products summed in f32 from the last to the first.
        fn reversed_sums(&self, init: f32) -> Vec<f32> {
            let ((lr, lc), (rr, rc)) = (self.lhs_strides(), self.rhs_strides());
            let mut out = vec![0.0f32; self.m * self.n];
            for i in 0..self.m {
                for j in 0..self.n {
                    let sum = (0..self.k)
                        .rev()
                        .map(|p| self.lhs[i * lr + p * lc] * self.rhs[p * rr + j * rc])
                        .fold(0.0f32, |a, x| a + x);
                    out[i * self.n + j] = init + sum;
                }
            }
            out
        }

        fn run(&self, threads: usize, accumulate: bool, init: f32) -> Vec<f32> {
            let ((lr, lc), (rr, rc)) = (self.lhs_strides(), self.rhs_strides());
            let mut dst = vec![if accumulate { init } else { f32::NAN }; self.m * self.n];
            let (m, n, k) = (self.m, self.n, self.k);
            gemm_f32(
                threads, m, n, k, &mut dst, accumulate, &self.lhs, lr, lc, &self.rhs, rr, rc,
            );
            dst
        }
    }

    #[test]
    fn every_path_matches_the_reference_product() {
        // The shapes of an MLP's forward and backward passes: one-output layers, single samples,
        // outer products, and general products, with both layouts of each operand.
        let shapes = [
            (512, 1, 256),
            (1, 256, 21),
            (1, 256, 512),
            (512, 256, 1),
            (37, 19, 23),
            (256, 256, 512),
        ];
        for (m, n, k) in shapes {
            for (lhs_t, rhs_t) in [(false, false), (false, true), (true, false), (true, true)] {
                let case = Case::new(m, n, k, lhs_t, rhs_t);
                for accumulate in [false, true] {
                    let want = case.reference(if accumulate { 0.5 } else { 0.0 });
                    let got = case.run(1, accumulate, 0.5);
                    for (g, w) in got.iter().zip(&want) {
                        let tol = 1e-5 * (1.0 + w.abs()) * (k as f64).sqrt();
                        assert!(
                            (*g as f64 - w).abs() <= tol,
                            "{m}x{n}x{k} lhs_t {lhs_t} rhs_t {rhs_t} acc {accumulate}: {g} vs {w}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn threads_change_no_bit() {
        for (m, n, k) in [
            (512, 256, 256),
            (256, 256, 512),
            (1024, 256, 21),
            // the input gradient of the rows where one critic gave the minimum
            (157, 256, 256),
            (301, 97, 700),
        ] {
            for (lhs_t, rhs_t) in [(false, true), (true, false)] {
                let case = Case::new(m, n, k, lhs_t, rhs_t);
                let one = case.run(1, true, 0.25);
                // The test can fail: the same sums in another order differ in some bits.
                let reversed = case.reversed_sums(0.25);
                assert!(
                    one.iter()
                        .zip(&reversed)
                        .any(|(a, b)| a.to_bits() != b.to_bits()),
                    "{m}x{n}x{k}: the data does not show the order of a sum"
                );
                for threads in [2, 3] {
                    let many = case.run(threads, true, 0.25);
                    assert!(
                        one.iter()
                            .zip(&many)
                            .all(|(a, b)| a.to_bits() == b.to_bits()),
                        "{m}x{n}x{k} on {threads} threads differs from one thread"
                    );
                }
            }
        }
    }
}
