//! The SAC update written by hand for CPU f32: the same losses and gradients as the autograd
//! update ([`SacNets::update_with_noise_autograd`]), computed with [`veer_rl::dense`] on host
//! slices into buffers kept between updates. No graph, no gradient store, no temporaries; and
//! the actor loss's `min(Q1, Q2)` back-propagates each row through the one critic it took.

use candle_core::Var;
use veer_rl::dense::{
    HostLayer, LayerGrads, Trace, backward_weights, forward, host_layers, input_grad_rows,
    with_host_data,
};
use veer_rl::metrics::names;
use veer_rl::{Batch, Error, Mlp, Result};

use super::SacNets;

/// Buffers of the host update, kept between updates.
#[derive(Debug, Default)]
pub(super) struct Workspace {
    actor: Trace,
    actor_next: Trace,
    q1: Trace,
    q2: Trace,
    x: Vec<f32>,
    dy1: Vec<f32>,
    dy2: Vec<f32>,
    scratch1: Vec<f32>,
    scratch2: Vec<f32>,
    dx1: Vec<f32>,
    dx2: Vec<f32>,
    g_actor: Vec<LayerGrads>,
    g_q1: Vec<LayerGrads>,
    g_q2: Vec<LayerGrads>,
}

/// A squashed Gaussian sample per row: `a = tanh(mean + std * eps)`, with what its gradient needs.
#[derive(Debug, Default)]
struct Sample {
    /// `tanh(u)`, `rows x act`.
    a: Vec<f32>,
    /// `exp(log_std)`, `rows x act`.
    std: Vec<f32>,
    /// `d log_std / d raw log_std` of the clamp: 1 inside, 0 outside, 1/2 on a bound (candle's
    /// rule for ties of maximum and minimum).
    clamp_grad: Vec<f32>,
    /// `log π(a|s)`, `rows`.
    logp: Vec<f32>,
}

/// Samples from the actor's output `out` (`rows x 2 act`: mean, then raw log-std) with noise
/// `eps`, as [`SacNets::sample_action`] does (and [`super::tanh_gaussian_log_prob`]).
fn squash(out: &[f32], eps: &[f32], act: usize, lo: f32, hi: f32) -> Sample {
    let rows = eps.len() / act;
    let half_ln_2pi = (0.5 * (2.0 * std::f64::consts::PI).ln()) as f32;
    let ln_2 = std::f32::consts::LN_2;
    let mut s = Sample {
        a: Vec::with_capacity(rows * act),
        std: Vec::with_capacity(rows * act),
        clamp_grad: Vec::with_capacity(rows * act),
        logp: Vec::with_capacity(rows),
    };
    for (o, e) in out.chunks_exact(2 * act).zip(eps.chunks_exact(act)) {
        let (mean, raw) = o.split_at(act);
        let mut logp = 0.0f32;
        for j in 0..act {
            let log_std = raw[j].clamp(lo, hi);
            let std = log_std.exp();
            let u = mean[j] + std * e[j];
            let gauss = -0.5 * e[j] * e[j] - log_std - half_ln_2pi;
            // With m = expm1(-2|u|): tanh|u| = -m / (2 + m), and
            // log(1 - tanh(u)²) = 2 (log 2 - u - softplus(-2u)) = 2 (log 2 - |u| - ln(2 + m)),
            // both accurate near 0 and stable for large |u|.
            // (expm1 only near 0, where exp - 1 would cancel: it is several times slower.)
            let m = if u.abs() > 0.25 {
                (-2.0 * u.abs()).exp() - 1.0
            } else {
                (-2.0 * u.abs()).exp_m1()
            };
            let log_det = 2.0 * (ln_2 - u.abs() - (2.0 + m).ln());
            logp += gauss - log_det;
            s.a.push((-m / (2.0 + m)).copysign(u));
            s.std.push(std);
            s.clamp_grad.push(if raw[j] > lo && raw[j] < hi {
                1.0
            } else if raw[j] == lo || raw[j] == hi {
                0.5
            } else {
                0.0
            });
        }
        s.logp.push(logp);
    }
    s
}

/// Rows `[left | right]`, `rows x (l + r)`, into `out`.
fn concat_rows(left: &[f32], l: usize, right: &[f32], r: usize, out: &mut Vec<f32>) {
    out.clear();
    for (a, b) in left.chunks_exact(l).zip(right.chunks_exact(r)) {
        out.extend_from_slice(a);
        out.extend_from_slice(b);
    }
}

fn mean(v: &[f32]) -> f64 {
    v.iter().map(|&x| x as f64).sum::<f64>() / v.len().max(1) as f64
}

/// The variables of `nets` in order, for [`with_host_data`].
fn vars<'a>(nets: &[&'a Mlp]) -> Vec<&'a Var> {
    nets.iter().flat_map(|n| n.vars()).collect()
}

/// `(variable, gradient)` pairs of `mlp` for [`veer_rl::Adam::step_host`].
fn grad_pairs<'a>(mlp: &'a Mlp, grads: &'a [LayerGrads]) -> Vec<(&'a Var, &'a [f32])> {
    mlp.layers
        .iter()
        .zip(grads)
        .flat_map(|(l, g)| [(&l.weight, g.w.as_slice()), (&l.bias, g.b.as_slice())])
        .collect()
}

/// The twin critics' layers over the data of [`vars`] of both.
fn twin<'a>(a: &Mlp, b: &Mlp, data: &[&'a [f32]]) -> (Vec<HostLayer<'a>>, Vec<HostLayer<'a>>) {
    let (da, db) = data.split_at(2 * a.layers.len());
    (host_layers(a, da), host_layers(b, db))
}

impl SacNets {
    /// The host update (see the module doc): same inputs and metrics as
    /// [`SacNets::update_with_noise`], noise as `batch x act` slices.
    pub(super) fn update_host(
        &mut self,
        batch: &Batch,
        eps_pi: &[f32],
        eps_next: &[f32],
    ) -> Result<Vec<(&'static str, f64)>> {
        let (b, o, a) = (batch.len, self.obs_dim, self.act_dim);
        let (lo, hi) = (
            self.config.log_std_min as f32,
            self.config.log_std_max as f32,
        );
        let sizes = [
            ("batch observations", batch.obs.len(), b * o),
            ("batch next observations", batch.next_obs.len(), b * o),
            ("batch actions", batch.actions.len(), b * a),
            ("batch rewards", batch.rewards.len(), b),
            ("batch terminations", batch.terminated.len(), b),
            ("actor noise", eps_pi.len(), b * a),
            ("target noise", eps_next.len(), b * a),
        ];
        for (what, got, expected) in sizes {
            if got != expected {
                return Err(Error::DimensionMismatch {
                    what,
                    expected,
                    got,
                });
            }
        }
        let mut ws = std::mem::take(&mut self.work);
        let mut out = Vec::with_capacity(9);

        // The actor's samples on obs (kept for the actor loss) and on next_obs, at once.
        let (pi, next) = with_host_data(&vars(&[&self.actor]), |d| {
            let actor = host_layers(&self.actor, d);
            let (t, t_next) = (&mut ws.actor, &mut ws.actor_next);
            veer_rl::join(
                || {
                    forward(&actor, &batch.obs, b, t);
                    squash(t.output(), eps_pi, a, lo, hi)
                },
                || {
                    forward(&actor, &batch.next_obs, b, t_next);
                    squash(t_next.output(), eps_next, a, lo, hi)
                },
            )
        })?;
        out.push((names::ENTROPY, -mean(&pi.logp)));

        let alpha = self.alpha()?;
        if let Some(opt) = &mut self.alpha_opt {
            // loss = -mean(log_alpha (log π + target entropy)), log π held fixed
            let lp = pi.logp.iter().map(|&l| l as f64 + self.target_entropy);
            let lp_mean = lp.sum::<f64>() / b as f64;
            let log_alpha = self.log_alpha.as_tensor().to_vec1::<f32>()?[0] as f64;
            opt.step_host(&[(&self.log_alpha, &[-lp_mean as f32])])?;
            out.push((names::ALPHA_LOSS, -log_alpha * lp_mean));
        }
        out.push((names::ALPHA, alpha));
        let alpha = alpha as f32;

        // Critic target: r + gamma (1 - terminated) (min Q_target(s', a') - alpha log π(a'|s')).
        concat_rows(&batch.next_obs, o, &next.a, a, &mut ws.x);
        let gamma = self.config.gamma as f32;
        let y: Vec<f32> = with_host_data(&vars(&[&self.qf1_t, &self.qf2_t]), |d| {
            let (t1, t2) = twin(&self.qf1_t, &self.qf2_t, d);
            let (q1, q2, x) = (&mut ws.q1, &mut ws.q2, &ws.x);
            veer_rl::join(|| forward(&t1, x, b, q1), || forward(&t2, x, b, q2));
            let (q1, q2) = (ws.q1.output(), ws.q2.output());
            (0..b)
                .map(|i| {
                    let next_q = q1[i].min(q2[i]) - alpha * next.logp[i];
                    batch.rewards[i] + gamma * ((1.0 - batch.terminated[i]) * next_q)
                })
                .collect()
        })?;

        // Critic: each critic's gradient is that of its half of (l1 + l2) / 2.
        concat_rows(&batch.obs, o, &batch.actions, a, &mut ws.x);
        let (l1, l2) = with_host_data(&vars(&[&self.qf1, &self.qf2]), |d| {
            let (c1, c2) = twin(&self.qf1, &self.qf2, d);
            let x = &ws.x;
            let critic_half = |c: &[HostLayer<'_>],
                               trace: &mut Trace,
                               dy: &mut Vec<f32>,
                               scratch: &mut Vec<f32>,
                               grads: &mut Vec<LayerGrads>| {
                forward(c, x, b, trace);
                let q = trace.output();
                let loss = q.iter().zip(&y).map(|(&q, &y)| ((q - y) as f64).powi(2));
                let loss = loss.sum::<f64>() / b as f64;
                // d (loss / 2) / dq = (q - y) / b
                dy.clear();
                dy.extend(q.iter().zip(&y).map(|(&q, &y)| (q - y) / b as f32));
                backward_weights(c, x, trace, dy, scratch, grads);
                loss
            };
            veer_rl::join(
                || critic_half(&c1, &mut ws.q1, &mut ws.dy1, &mut ws.scratch1, &mut ws.g_q1),
                || critic_half(&c2, &mut ws.q2, &mut ws.dy2, &mut ws.scratch2, &mut ws.g_q2),
            )
        })?;
        // The critics' values of the teacher's actions on the demonstration rows (before their
        // step, as the policy's below are after it), for the Q-filter.
        let demo_rows = batch.demo_rows.min(b);
        let bc = demo_rows > 0 && self.config.demo.bc_weight > 0.0;
        let q_demo: Vec<f32> = if bc {
            let (q1, q2) = (ws.q1.output(), ws.q2.output());
            (0..demo_rows).map(|i| q1[i].min(q2[i])).collect()
        } else {
            Vec::new()
        };
        let mut pairs = grad_pairs(&self.qf1, &ws.g_q1);
        pairs.extend(grad_pairs(&self.qf2, &ws.g_q2));
        self.critic_opt.step_host(&pairs)?;
        out.push((names::QF1_VALUES, mean(ws.q1.output())));
        out.push((names::QF2_VALUES, mean(ws.q2.output())));
        out.push((names::QF1_LOSS, l1));
        out.push((names::QF2_LOSS, l2));
        out.push((names::QF_LOSS, (l1 + l2) * 0.5));

        // Actor: loss = mean(alpha log π - min(Q1, Q2)) through the updated critics, whose
        // weights are fixed here; each row's gradient reaches only the critic that gave the
        // minimum (both, halved, on a tie).
        concat_rows(&batch.obs, o, &pi.a, a, &mut ws.x);
        let mut d_a = vec![0.0f32; b * a];
        let mut q_pi = Vec::with_capacity(b);
        let actor_loss = with_host_data(&vars(&[&self.qf1, &self.qf2]), |d| {
            let (c1, c2) = twin(&self.qf1, &self.qf2, d);
            let (q1, q2, x) = (&mut ws.q1, &mut ws.q2, &ws.x);
            veer_rl::join(|| forward(&c1, x, b, q1), || forward(&c2, x, b, q2));
            let (p1, p2) = (ws.q1.output(), ws.q2.output());
            q_pi.extend((0..b).map(|i| p1[i].min(p2[i])));
            let d_min = -1.0 / b as f32;
            let (mut rows1, mut rows2) = (Vec::new(), Vec::new());
            ws.dy1.clear();
            ws.dy2.clear();
            let mut loss = 0.0f64;
            for i in 0..b {
                loss += (alpha * pi.logp[i] - p1[i].min(p2[i])) as f64;
                if p1[i] <= p2[i] {
                    rows1.push(i);
                    ws.dy1
                        .push(if p1[i] == p2[i] { 0.5 * d_min } else { d_min });
                }
                if p2[i] <= p1[i] {
                    rows2.push(i);
                    ws.dy2
                        .push(if p1[i] == p2[i] { 0.5 * d_min } else { d_min });
                }
            }
            let cols = o..o + a;
            let (q1, q2) = (&ws.q1, &ws.q2);
            let (dy1, dy2) = (&mut ws.dy1, &mut ws.dy2);
            let (s1, s2) = (&mut ws.scratch1, &mut ws.scratch2);
            let (dx1, dx2) = (&mut ws.dx1, &mut ws.dx2);
            input_grad_rows(&c1, q1, &rows1, cols.clone(), dy1, s1, dx1);
            input_grad_rows(&c2, q2, &rows2, cols.clone(), dy2, s2, dx2);
            for (rows, dx) in [(&rows1, &ws.dx1), (&rows2, &ws.dx2)] {
                for (&r, g) in rows.iter().zip(dx.chunks_exact(a)) {
                    for (d, &g) in d_a[r * a..][..a].iter_mut().zip(g) {
                        *d += g;
                    }
                }
            }
            loss / b as f64
        })?;

        // Behaviour cloning on the demonstration rows: its gradient in the deterministic action
        // tanh(mean), then through the tanh into the mean.
        let mut d_det = Vec::new();
        if bc {
            let out_rows = ws.actor.output();
            let det: Vec<f32> = (0..demo_rows)
                .flat_map(|i| out_rows[i * 2 * a..][..a].iter().map(|m| m.tanh()))
                .collect();
            let q_scale = q_pi.iter().map(|q| q.abs() as f64).sum::<f64>() / b as f64;
            d_det = vec![0.0f32; demo_rows * a];
            let (l, share) = self.config.demo.add_bc_grad(
                &det,
                &batch.actions[..demo_rows * a],
                &q_demo,
                &q_pi,
                q_scale,
                a,
                demo_rows,
                &mut d_det,
            );
            for (d, t) in d_det.iter_mut().zip(&det) {
                *d *= 1.0 - t * t;
            }
            out.push((names::BC_LOSS, l));
            out.push((names::BC_CLONED, share));
        }

        // Through the sample: a = tanh(u), u = mean + exp(log_std) eps, and log π, whose
        // derivative in u is 2 tanh(u) and in log_std is -1 (plus the path through u).
        let d_logp = alpha / b as f32;
        ws.dy1.clear();
        for i in 0..b {
            let row = i * a..(i + 1) * a;
            let (pa, ps, pc) = (
                &pi.a[row.clone()],
                &pi.std[row.clone()],
                &pi.clamp_grad[row],
            );
            let (da, e) = (&d_a[i * a..][..a], &eps_pi[i * a..][..a]);
            let start = ws.dy1.len();
            ws.dy1
                .extend((0..a).map(|j| da[j] * (1.0 - pa[j] * pa[j]) + d_logp * 2.0 * pa[j]));
            for j in 0..a {
                let du = ws.dy1[start + j];
                ws.dy1.push((du * ps[j] * e[j] - d_logp) * pc[j]);
            }
            // Behaviour cloning reaches the mean only (tanh(mean), not the sample).
            if let Some(g) = d_det.get(i * a..(i + 1) * a) {
                for (d, &g) in ws.dy1[start..start + a].iter_mut().zip(g) {
                    *d += g;
                }
            }
        }
        with_host_data(&vars(&[&self.actor]), |d| {
            let actor = host_layers(&self.actor, d);
            backward_weights(
                &actor,
                &batch.obs,
                &ws.actor,
                &mut ws.dy1,
                &mut ws.scratch1,
                &mut ws.g_actor,
            );
        })?;
        self.actor_opt
            .step_host(&grad_pairs(&self.actor, &ws.g_actor))?;
        out.push((names::ACTOR_LOSS, actor_loss));

        self.work = ws;
        self.n_updates += 1;
        if self
            .n_updates
            .is_multiple_of(self.config.target_update_interval)
        {
            veer_rl::soft_update(&self.target_pairs, self.config.tau)?;
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use candle_core::{Device, Tensor};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use veer_rl::{BoxSpace, ReplayBuffer};

    use super::*;
    use crate::{EntCoef, SacConfig};

    const OBS: usize = 5;
    const ACT: usize = 3;
    const B: usize = 64;

    fn nets(config: &SacConfig) -> SacNets {
        let obs = BoxSpace::uniform(OBS, f32::NEG_INFINITY, f32::INFINITY).unwrap();
        let act = BoxSpace::uniform(ACT, -1.0, 1.0).unwrap();
        SacNets::new(config.clone(), &obs, &act, &Device::Cpu).unwrap()
    }

    fn batch(seed: u64) -> (Batch, Vec<f32>, Vec<f32>) {
        sized_batch(seed, B)
    }

    fn sized_batch(seed: u64, b: usize) -> (Batch, Vec<f32>, Vec<f32>) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut buf = ReplayBuffer::new(OBS, ACT, 4 * b).unwrap();
        let v = |n: usize, rng: &mut ChaCha8Rng| -> Vec<f32> {
            (0..n).map(|_| rng.random_range(-1.5..1.5)).collect()
        };
        for _ in 0..b {
            let (o, a, n) = (v(OBS, &mut rng), v(ACT, &mut rng), v(OBS, &mut rng));
            let r = rng.random_range(-1.0..1.0);
            buf.push(&o, &a, r, &n, rng.random::<f32>() < 0.2).unwrap();
        }
        let batch = buf.sample(b, &mut rng).unwrap();
        let (e1, e2) = (v(b * ACT, &mut rng), v(b * ACT, &mut rng));
        (batch, e1, e2)
    }

    fn tensor(v: &[f32], rows: usize) -> Tensor {
        Tensor::from_slice(v, (rows, v.len() / rows), &Device::Cpu).unwrap()
    }

    /// Every element of `got` within `rel` of the largest element of `want`.
    fn assert_close(what: &str, got: &[f32], want: &Tensor, rel: f32) {
        let want = want.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        assert_eq!(got.len(), want.len(), "{what}: length");
        let scale = want.iter().fold(0.0f32, |m, w| m.max(w.abs()));
        assert!(scale > 0.0, "{what}: the reference gradient is zero");
        for (i, (g, w)) in got.iter().zip(&want).enumerate() {
            assert!(
                (g - w).abs() <= rel * scale,
                "{what}[{i}]: {g} vs autograd {w} (scale {scale})"
            );
        }
    }

    fn assert_grads(
        what: &str,
        mlp: &Mlp,
        got: &[LayerGrads],
        want: &candle_core::backprop::GradStore,
    ) {
        for (i, (l, g)) in mlp.layers.iter().zip(got).enumerate() {
            let gw = want.get(l.weight.as_tensor()).expect("weight gradient");
            let gb = want.get(l.bias.as_tensor()).expect("bias gradient");
            assert_close(&format!("{what}.{i}.weight"), &g.w, gw, 1e-4);
            assert_close(&format!("{what}.{i}.bias"), &g.b, gb, 1e-4);
        }
    }

    /// The critics of `host` copied into `reference`, then `reference`'s sample on `obs` with
    /// `eps`: its `log π` and the two critics' values, for the actor loss through autograd.
    fn actor_inputs(
        host: &SacNets,
        reference: &SacNets,
        obs: &Tensor,
        eps: &[f32],
    ) -> (Tensor, Tensor, Tensor) {
        for (h, r) in host
            .qf1
            .vars()
            .chain(host.qf2.vars())
            .zip(reference.qf1.vars().chain(reference.qf2.vars()))
        {
            r.set(&h.as_tensor().copy().unwrap()).unwrap();
        }
        let (a_pi, logp) = reference.sample_action(obs, &tensor(eps, B), true).unwrap();
        let x_pi = Tensor::cat(&[obs, &a_pi], 1).unwrap();
        let p1 = reference.qf1.forward_reference(&x_pi).unwrap();
        let p2 = reference.qf2.forward_reference(&x_pi).unwrap();
        (logp, p1, p2)
    }

    /// The hand-written gradients against candle's autograd of the same losses: the critics'
    /// on the weights before the update, the actor's through the critics after their step.
    /// Narrow log-std bounds put some outputs on the clamp's flat parts; the buffers come dirty
    /// from an update of another size.
    #[test]
    fn gradients_match_autograd() {
        for (ent_coef, bounds) in [
            (EntCoef::Fixed(0.2), (-20.0, 2.0)),
            (EntCoef::Auto { initial: 0.5 }, (-0.05, 0.05)),
        ] {
            let config = SacConfig {
                net_arch: vec![24, 16],
                batch_size: B,
                ent_coef,
                log_std_min: bounds.0,
                log_std_max: bounds.1,
                seed: 3,
                ..SacConfig::default()
            };
            let (batch, e_pi, e_next) = batch(7);
            let mut host = nets(&config);
            let reference = nets(&config);
            // Buffers left longer, and full, by an update on a larger batch.
            let mut warm = nets(&config);
            let (big, e1, e2) = sized_batch(8, 3 * B);
            warm.update_host(&big, &e1, &e2).unwrap();
            host.work = std::mem::take(&mut warm.work);
            let alpha = reference.alpha().unwrap();
            host.update_host(&batch, &e_pi, &e_next).unwrap();

            let obs = tensor(&batch.obs, B);
            let x = Tensor::cat(&[&obs, &tensor(&batch.actions, B)], 1).unwrap();
            let y = reference
                .td_target(
                    &tensor(&batch.next_obs, B),
                    &tensor(&batch.rewards, B),
                    &tensor(&batch.terminated, B),
                    &tensor(&e_next, B),
                    alpha,
                )
                .unwrap();
            for (what, net, got) in [
                ("qf1", &reference.qf1, &host.work.g_q1),
                ("qf2", &reference.qf2, &host.work.g_q2),
            ] {
                let q = net.forward_reference(&x).unwrap();
                let l = (&q - &y).unwrap().sqr().unwrap().mean_all().unwrap();
                let grads = (l * 0.5).unwrap().backward().unwrap();
                assert_grads(what, net, got, &grads);
            }

            // The actor loss through the host's updated critics.
            let (logp, p1, p2) = actor_inputs(&host, &reference, &obs, &e_pi);
            let loss = ((logp * alpha).unwrap() - p1.minimum(&p2).unwrap())
                .unwrap()
                .mean_all()
                .unwrap();
            let grads = loss.backward().unwrap();
            assert_grads("actor", &reference.actor, &host.work.g_actor, &grads);
        }
    }

    /// With demonstration rows and behaviour cloning (Q-filter on), the actor's hand-written
    /// gradient against autograd of
    /// `mean(alpha log π - min Q) + w |Q| mean_demo(keep ||tanh(mean) - a_demo||²)`, the
    /// filter's rows chosen from the critics before (teacher) and after (policy) their step, as
    /// the update does.
    #[test]
    fn behaviour_cloning_gradient_matches_autograd() {
        let demo_rows = 24;
        let config = SacConfig {
            net_arch: vec![24, 16],
            batch_size: B,
            ent_coef: EntCoef::Fixed(0.2),
            seed: 5,
            demo: veer_rl::DemoConfig {
                batch_share: Some(0.375),
                bc_weight: 0.4,
                q_filter: true,
                dagger_every: 0,
            },
            ..SacConfig::default()
        };
        let (mut batch, e_pi, e_next) = batch(9);
        batch.demo_rows = demo_rows;
        let mut host = nets(&config);
        let reference = nets(&config);
        let obs = tensor(&batch.obs, B);
        let x = Tensor::cat(&[&obs, &tensor(&batch.actions, B)], 1).unwrap();
        let q_demo = reference
            .qf1
            .forward_reference(&x)
            .unwrap()
            .minimum(&reference.qf2.forward_reference(&x).unwrap())
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap();
        let metrics = host.update_host(&batch, &e_pi, &e_next).unwrap();
        let (logp, p1, p2) = actor_inputs(&host, &reference, &obs, &e_pi);
        let q_pi = p1.minimum(&p2).unwrap();
        let q_pi_v = q_pi.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        let q_scale = q_pi_v.iter().map(|q| q.abs() as f64).sum::<f64>() / B as f64;
        let keep: Vec<f32> = (0..demo_rows)
            .map(|i| if q_demo[i] > q_pi_v[i] { 1.0 } else { 0.0 })
            .collect();
        let kept = keep.iter().sum::<f32>() as usize;
        assert!(
            kept > 0 && kept < demo_rows,
            "the filter should keep some rows, not all: {kept}"
        );
        let out = reference.actor.forward_reference(&obs).unwrap();
        let mean = out
            .narrow(0, 0, demo_rows)
            .unwrap()
            .narrow(1, 0, ACT)
            .unwrap();
        let a_demo = tensor(&batch.actions[..demo_rows * ACT], demo_rows);
        let sq = (mean.tanh().unwrap() - a_demo)
            .unwrap()
            .sqr()
            .unwrap()
            .sum_keepdim(1)
            .unwrap();
        let bc = ((sq * tensor(&keep, demo_rows)).unwrap().sum_all().unwrap() / demo_rows as f64)
            .unwrap();
        let loss = (((logp * 0.2).unwrap() - q_pi).unwrap().mean_all().unwrap()
            + (bc * (0.4 * q_scale)).unwrap())
        .unwrap();
        let grads = loss.backward().unwrap();
        assert_grads("actor", &reference.actor, &host.work.g_actor, &grads);
        let share = metrics
            .iter()
            .find(|(n, _)| *n == names::BC_CLONED)
            .unwrap()
            .1;
        assert!((share - kept as f64 / demo_rows as f64).abs() < 1e-12);
    }

    /// A whole update by hand and through autograd report the same metrics.
    #[test]
    fn metrics_match_autograd() {
        let config = SacConfig {
            net_arch: vec![24, 16],
            batch_size: B,
            ent_coef: EntCoef::Auto { initial: 0.5 },
            seed: 11,
            demo: veer_rl::DemoConfig {
                batch_share: Some(0.25),
                bc_weight: 0.4,
                q_filter: true,
                dagger_every: 0,
            },
            ..SacConfig::default()
        };
        let (mut batch, e_pi, e_next) = batch(5);
        batch.demo_rows = 16;
        let mut host = nets(&config);
        let mut reference = nets(&config);
        let got = host.update_host(&batch, &e_pi, &e_next).unwrap();
        let want = reference
            .update_with_noise_autograd(&batch, &tensor(&e_pi, B), &tensor(&e_next, B))
            .unwrap();
        assert_eq!(got.len(), want.len());
        for ((gn, g), (wn, w)) in got.iter().zip(&want) {
            assert_eq!(gn, wn);
            assert!(
                (g - w).abs() <= 1e-4 * (1.0 + w.abs()),
                "{gn}: {g} vs autograd {w}"
            );
        }
    }
}
