//! Learning from demonstrations (DDPGfD, Vecerik et al. 2017; Nair et al. 2018): a teacher's
//! transitions kept apart from the replay buffer, a share of every minibatch drawn from them,
//! and a behaviour-cloning loss on those rows, filtered by the critic.

#[cfg(feature = "nn")]
use candle_core::Tensor;
use serde::{Deserialize, Serialize};

use crate::{Error, Result};

/// How an off-policy agent uses demonstrations (see
/// [`crate::OffPolicyTrainer::collect_demonstrations`]). Without demonstrations it has no effect.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DemoConfig {
    /// Share of each minibatch drawn from the demonstrations, in `[0, 1]` (DDPGfD); `None`
    /// draws every row from the demonstrations and the replay buffer as one, as if the
    /// demonstrations had been pushed into it. Default `None`.
    pub batch_share: Option<f64>,
    /// Weight of the behaviour-cloning loss `mean_i ||a(s_i) - a_demo_i||²` over the batch's
    /// demonstration rows, relative to the batch's mean `|Q(s, a(s))|`, so that it does not
    /// depend on the reward's scale (TD3+BC's normalisation: its `alpha = 2.5` is a weight of
    /// 0.4). `a(s)` is the policy's deterministic action. 0 turns it off. Default 0.
    pub bc_weight: f64,
    /// Clone only the rows where the critic values the teacher's action above the policy's
    /// (Nair et al.'s Q-filter). Default true.
    pub q_filter: bool,
    /// DAgger: every this many iterations of the loop, the teacher's transition from each
    /// copy's state joins the demonstrations (see [`crate::LoopConfig::dagger_every`]), so that
    /// cloning teaches the states the learner reaches. 0 turns it off. Default 0.
    #[serde(skip_serializing_if = "is_zero")]
    pub dagger_every: u64,
}

fn is_zero(n: &u64) -> bool {
    *n == 0
}

impl Default for DemoConfig {
    fn default() -> Self {
        DemoConfig {
            batch_share: None,
            bc_weight: 0.0,
            q_filter: true,
            dagger_every: 0,
        }
    }
}

impl DemoConfig {
    /// Checks the share and the weight.
    pub fn validate(&self) -> Result<()> {
        if let Some(s) = self.batch_share
            && !(0.0..=1.0).contains(&s)
        {
            return Err(Error::InvalidConfig {
                field: "demo.batch_share",
                reason: format!("{s} is outside [0, 1]"),
            });
        }
        if !(self.bc_weight >= 0.0 && self.bc_weight.is_finite()) {
            return Err(Error::InvalidConfig {
                field: "demo.bc_weight",
                reason: format!("{} must be finite and >= 0", self.bc_weight),
            });
        }
        Ok(())
    }

    /// The behaviour-cloning loss and its gradient in the policy's actions, added into `d_a`
    /// (`rows x act`, the gradient of the batch's loss in the deterministic actions `a_pi`).
    /// Rows `0..demo_rows` of `a_pi` and `a_demo` are demonstrations; `q_demo` and `q_pi` are
    /// the critic's values of the teacher's and the policy's actions on those rows (for the
    /// filter), and `q_scale` the batch's mean `|Q|`. Returns the loss (without the weight) and
    /// the share of demonstration rows cloned.
    #[allow(clippy::too_many_arguments)]
    pub fn add_bc_grad(
        &self,
        a_pi: &[f32],
        a_demo: &[f32],
        q_demo: &[f32],
        q_pi: &[f32],
        q_scale: f64,
        act: usize,
        demo_rows: usize,
        d_a: &mut [f32],
    ) -> (f64, f64) {
        if demo_rows == 0 || act == 0 {
            return (0.0, 0.0);
        }
        let w = (self.bc_weight * q_scale) as f32 / demo_rows as f32;
        let (mut loss, mut cloned) = (0.0f64, 0usize);
        for i in 0..demo_rows {
            if !self.clones(q_demo[i], q_pi[i]) {
                continue;
            }
            cloned += 1;
            let row = i * act..(i + 1) * act;
            for ((d, &p), &t) in d_a[row.clone()]
                .iter_mut()
                .zip(&a_pi[row.clone()])
                .zip(&a_demo[row])
            {
                let e = p - t;
                loss += (e * e) as f64;
                if w > 0.0 {
                    *d += 2.0 * w * e;
                }
            }
        }
        (loss / demo_rows as f64, cloned as f64 / demo_rows as f64)
    }

    /// Whether a demonstration row is cloned: always without the Q-filter, else when the
    /// critic values the teacher's action above the policy's.
    fn clones(&self, q_demo: f32, q_pi: f32) -> bool {
        !self.q_filter || q_demo > q_pi
    }

    /// The weighted behaviour-cloning loss as a tensor, for autograd: `det` is the policy's
    /// deterministic actions on the demonstration rows (`rows x act`, tracked), `q_demo` the
    /// critic's values of the teacher's actions there and `q_pi` of the policy's on the whole
    /// batch; the rows and the scale are those of [`DemoConfig::add_bc_grad`]. Returns the
    /// loss to add to the actor's, the unweighted loss and the share cloned.
    #[cfg(feature = "nn")]
    pub fn bc_loss(
        &self,
        det: &Tensor,
        a_demo: &[f32],
        q_demo: &[f32],
        q_pi: &[f32],
    ) -> Result<(Tensor, f64, f64)> {
        let (rows, act) = det.dims2()?;
        let det_v: Vec<f32> = det.detach().flatten_all()?.to_vec1()?;
        let q_scale = q_pi.iter().map(|q| q.abs() as f64).sum::<f64>() / q_pi.len().max(1) as f64;
        let mut unused = vec![0.0f32; det_v.len()];
        let (l, share) = self.add_bc_grad(
            &det_v,
            a_demo,
            q_demo,
            q_pi,
            q_scale,
            act,
            rows,
            &mut unused,
        );
        let keep: Vec<f32> = (0..rows)
            .map(|i| f32::from(u8::from(self.clones(q_demo[i], q_pi[i]))))
            .collect();
        let keep = Tensor::from_slice(&keep, (rows, 1), det.device())?;
        let target = Tensor::from_slice(a_demo, (rows, act), det.device())?;
        let sq = (det - target)?.sqr()?.sum_keepdim(1)?;
        let loss = (((sq * keep)?.sum_all()? / rows as f64)? * (self.bc_weight * q_scale))?;
        Ok((loss, l, share))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The gradient is that of `weight * scale * mean_i ||a_i - t_i||²` over the cloned rows,
    /// checked by central differences; filtered rows get none.
    #[test]
    fn bc_gradient_matches_finite_differences_and_filter_drops_rows() {
        let c = DemoConfig {
            batch_share: Some(0.5),
            bc_weight: 0.4,
            q_filter: true,
            dagger_every: 0,
        };
        let a_pi = [0.1f32, -0.3, 0.5, 0.2, 0.7, -0.9];
        let a_demo = [0.0f32, 0.1, 0.4, -0.2, 0.7, 0.9];
        // Row 0: teacher better (cloned); row 1: policy better (filtered); row 2: not a demo.
        let (q_demo, q_pi) = ([5.0f32, 1.0], [4.0f32, 2.0]);
        let mut d = vec![0.0f32; 6];
        let (loss, share) = c.add_bc_grad(&a_pi, &a_demo, &q_demo, &q_pi, 10.0, 2, 2, &mut d);
        assert!((share - 0.5).abs() < 1e-12);
        let f = |a: &[f32]| -> f64 {
            let mut dd = vec![0.0f32; 6];
            let (l, _) = c.add_bc_grad(a, &a_demo, &q_demo, &q_pi, 10.0, 2, 2, &mut dd);
            0.4 * 10.0 * l
        };
        assert!((loss - (0.01 + 0.16) / 2.0).abs() < 1e-6, "{loss}");
        for j in 0..6 {
            let h = 1e-3f32;
            let (mut up, mut dn) = (a_pi, a_pi);
            up[j] += h;
            dn[j] -= h;
            let fd = (f(&up) - f(&dn)) / (2.0 * h as f64);
            assert!((fd - d[j] as f64).abs() < 1e-2, "dim {j}: {fd} vs {}", d[j]);
        }
        assert_eq!(&d[2..], &[0.0; 4]);
        // Without the filter, row 1 is cloned too.
        let c = DemoConfig {
            q_filter: false,
            ..c
        };
        let mut d = vec![0.0f32; 6];
        let (_, share) = c.add_bc_grad(&a_pi, &a_demo, &q_demo, &q_pi, 10.0, 2, 2, &mut d);
        assert_eq!(share, 1.0);
        assert!(d[2] != 0.0 && d[3] != 0.0);
    }

    #[test]
    fn bad_share_and_weight_are_errors() {
        let bad = DemoConfig {
            batch_share: Some(1.5),
            ..DemoConfig::default()
        };
        assert!(bad.validate().is_err());
        let bad = DemoConfig {
            bc_weight: f64::NAN,
            ..DemoConfig::default()
        };
        assert!(bad.validate().is_err());
        assert!(DemoConfig::default().validate().is_ok());
    }
}
