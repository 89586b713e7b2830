//! In-place CPU kernels (Polyak average, Adam) as candle in-place ops: they update a variable's
//! storage without allocating new tensors.

use std::cell::RefCell;

use candle_core::{CpuStorage, InplaceOp1, InplaceOp2, Layout, Var};

/// The data of a contiguous CPU f32 storage.
pub(crate) fn f32_slice<'a>(s: &'a CpuStorage, l: &Layout) -> candle_core::Result<&'a [f32]> {
    match (s, l.contiguous_offsets()) {
        (CpuStorage::F32(v), Some((a, b))) => Ok(&v[a..b]),
        _ => candle_core::bail!("expected a contiguous f32 tensor"),
    }
}

fn f32_slice_mut<'a>(s: &'a mut CpuStorage, l: &Layout) -> candle_core::Result<&'a mut [f32]> {
    match (s, l.contiguous_offsets()) {
        (CpuStorage::F32(v), Some((a, b))) => Ok(&mut v[a..b]),
        _ => candle_core::bail!("expected a contiguous f32 tensor"),
    }
}

struct Polyak {
    tau: f32,
}

impl InplaceOp2 for Polyak {
    fn name(&self) -> &'static str {
        "veer-polyak"
    }

    fn cpu_fwd(
        &self,
        dst: &mut CpuStorage,
        dst_l: &Layout,
        src: &CpuStorage,
        src_l: &Layout,
    ) -> candle_core::Result<()> {
        let s = f32_slice(src, src_l)?;
        let t = f32_slice_mut(dst, dst_l)?;
        if s.len() != t.len() {
            candle_core::bail!("polyak: length {} vs {}", t.len(), s.len());
        }
        let (tau, keep) = (self.tau, 1.0 - self.tau);
        crate::simd::wide(
            #[inline(always)]
            || {
                for (t, &s) in t.iter_mut().zip(s) {
                    *t = tau * s + keep * *t;
                }
            },
        );
        Ok(())
    }
}

/// `target ← tau · source + (1 - tau) · target`, in place, on CPU f32 variables.
pub(crate) fn polyak_inplace(target: &Var, source: &Var, tau: f32) -> candle_core::Result<()> {
    target
        .as_tensor()
        .inplace_op2(source.as_tensor(), &Polyak { tau })
}

/// Adam hyper-parameters for one step, with the bias corrections already computed.
#[derive(Debug, Clone, Copy)]
pub(crate) struct AdamStep {
    pub lr: f32,
    pub beta1: f32,
    pub beta2: f32,
    pub eps: f32,
    pub scale_m: f32,
    pub scale_v: f32,
}

struct AdamOp<'a> {
    p: AdamStep,
    g: &'a [f32],
    m: RefCell<&'a mut [f32]>,
    v: RefCell<&'a mut [f32]>,
}

impl InplaceOp1 for AdamOp<'_> {
    fn name(&self) -> &'static str {
        "veer-adam"
    }

    fn cpu_fwd(&self, dst: &mut CpuStorage, dst_l: &Layout) -> candle_core::Result<()> {
        let g = self.g;
        let theta = f32_slice_mut(dst, dst_l)?;
        let mut m = self.m.borrow_mut();
        let mut v = self.v.borrow_mut();
        if g.len() != theta.len() || m.len() != theta.len() || v.len() != theta.len() {
            candle_core::bail!("adam: length mismatch");
        }
        let p = self.p;
        let (b1, b2) = (p.beta1, p.beta2);
        let (c1, c2) = (1.0 - b1, 1.0 - b2);
        let (m, v) = (&mut **m, &mut **v);
        crate::simd::wide(
            #[inline(always)]
            || {
                for (((t, &g), m), v) in theta.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut())
                {
                    let nm = b1 * *m + c1 * g;
                    let nv = b2 * *v + c2 * (g * g);
                    *m = nm;
                    *v = nv;
                    let m_hat = nm * p.scale_m;
                    let v_hat = nv * p.scale_v;
                    *t -= p.lr * (m_hat / (v_hat.sqrt() + p.eps));
                }
            },
        );
        Ok(())
    }
}

/// One Adam step in place on a CPU f32 variable, with the gradient as a host slice and moments
/// `m`, `v` held by the caller.
pub(crate) fn adam_inplace(
    theta: &Var,
    grad: &[f32],
    m: &mut [f32],
    v: &mut [f32],
    p: AdamStep,
) -> candle_core::Result<()> {
    let op = AdamOp {
        p,
        g: grad,
        m: RefCell::new(m),
        v: RefCell::new(v),
    };
    theta.as_tensor().inplace_op1(&op)
}

/// [`adam_inplace`] with the gradient as a CPU f32 tensor.
pub(crate) fn adam_inplace_tensor(
    theta: &Var,
    grad: &candle_core::Tensor,
    m: &mut [f32],
    v: &mut [f32],
    p: AdamStep,
) -> candle_core::Result<()> {
    let grad = grad.contiguous()?;
    let (storage, layout) = grad.storage_and_layout();
    let candle_core::Storage::Cpu(cpu) = &*storage else {
        candle_core::bail!("adam: expected a CPU gradient");
    };
    adam_inplace(theta, f32_slice(cpu, layout)?, m, v, p)
}
