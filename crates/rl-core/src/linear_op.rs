//! A fused `Linear(+ReLU)` candle op for CPU f32 with a hand-written backward: one node in
//! candle's graph instead of four (matmul, broadcast add, relu, and their backward ops), and no
//! gradient computed where none is needed (input data, or weights held fixed).

use candle_core::{CpuStorage, CustomOp3, Layout, Shape, Storage, Tensor};

/// `dst (m x n) = [dst +] lhs (m x k) * rhs (k x n)`, each operand given by its element strides
/// `(row stride, column stride)`, with gemm (the matmul crate candle uses) on candle's threads.
#[allow(clippy::too_many_arguments)]
#[allow(unsafe_code)]
pub(crate) fn gemm_f32(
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
    if k == 0 {
        if !accumulate {
            dst.fill(0.0);
        }
        return;
    }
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
    let threads = crate::num_threads();
    let par = if threads > 1 {
        gemm::Parallelism::Rayon(threads)
    } else {
        gemm::Parallelism::None
    };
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
            par,
        )
    }
}

fn slice<'a>(s: &'a CpuStorage, l: &Layout) -> candle_core::Result<&'a [f32]> {
    match (s, l.contiguous_offsets()) {
        (CpuStorage::F32(v), Some((a, b))) => Ok(&v[a..b]),
        _ => candle_core::bail!("veer-linear: expected contiguous f32 on CPU"),
    }
}

fn with_slice<R>(
    t: &Tensor,
    f: impl FnOnce(&[f32]) -> candle_core::Result<R>,
) -> candle_core::Result<R> {
    let t = t.contiguous()?;
    let (st, l) = t.storage_and_layout();
    match &*st {
        Storage::Cpu(c) => f(slice(c, l)?),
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
        let (x, w, b) = (slice(s1, l1)?, slice(s2, l2)?, slice(s3, l3)?);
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
        gemm_f32(bsz, out, inp, &mut y, true, x, inp, 1, w, 1, inp);
        if self.relu {
            for v in &mut y {
                *v = v.max(0.0);
            }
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
                for (g, &y) in g.iter_mut().zip(y) {
                    *g = if y > 0.0 { *g } else { 0.0 };
                }
                Ok(())
            })?;
        }
        let dev = x.device();
        let dx = if x.track_op() {
            let mut dx = vec![0.0f32; bsz * inp];
            // dx (bsz x inp) = g (bsz x out) * W (out x inp)
            with_slice(w, |w| {
                gemm_f32(bsz, inp, out, &mut dx, false, &g, out, 1, w, inp, 1);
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
                gemm_f32(out, inp, bsz, &mut dw, false, &g, 1, out, x, inp, 1);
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
