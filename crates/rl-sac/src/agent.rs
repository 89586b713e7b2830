//! The SAC networks, update, and the user-facing [`Sac`].

use std::cell::RefCell;
use std::collections::HashMap;
use std::path::Path;

use candle_core::backprop::GradStore;
use candle_core::{D, DType, Device, Tensor, Var};
use candle_nn::VarMap;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};
use veer_rl::checkpoint::{
    load_tensors, load_varmap, read_json, save_tensors, save_varmap, write_json,
};
use veer_rl::nn::sorted_vars;
use veer_rl::{
    Activation, Adam, AdamConfig, Batch, BoxSpace, Callback, Environment, Error, LoopConfig, Mlp,
    OffPolicyAgent, OffPolicyTrainer, Policy, Result, paired_vars, rng_stream, soft_update,
    streams,
};

use crate::{EntCoef, SacConfig};

mod host;

/// `log π(a|s)` of a tanh-squashed Gaussian, per row, given the pre-squash sample
/// `u = mean + std * eps`: `Σ_i [log N(eps_i) - log_std_i - log(1 - tanh(u_i)²)]`, with
/// `log(1 - tanh(u)²) = 2 (log 2 - u - softplus(-2u))` (exact and stable, no epsilon).
/// Shapes: `eps`, `log_std`, `u` are `[batch, act]`; the result is `[batch, 1]`.
pub fn tanh_gaussian_log_prob(eps: &Tensor, log_std: &Tensor, u: &Tensor) -> Result<Tensor> {
    let ln_2pi = (2.0 * std::f64::consts::PI).ln();
    let gauss = ((eps.sqr()? * -0.5)? - log_std)?.affine(1.0, -0.5 * ln_2pi)?;
    // softplus(x) = relu(x) + log(1 + exp(-|x|)), x = -2u
    let x = (u * -2.0)?;
    let softplus = (x.relu()? + x.abs()?.neg()?.exp()?.affine(1.0, 1.0)?.log()?)?;
    let log_det = ((u.neg()? - softplus)?.affine(2.0, 2.0 * std::f64::consts::LN_2))?;
    Ok((gauss - log_det)?.sum_keepdim(D::Minus1)?)
}

/// SAC's networks, optimisers and update (the part the trainer drives).
pub struct SacNets {
    config: SacConfig,
    device: Device,
    obs_dim: usize,
    act_dim: usize,
    obs_space: BoxSpace,
    action_space: BoxSpace,
    actor_vm: VarMap,
    critic_vm: VarMap,
    target_vm: VarMap,
    ent_vm: VarMap,
    actor: Mlp,
    qf1: Mlp,
    qf2: Mlp,
    qf1_t: Mlp,
    qf2_t: Mlp,
    log_alpha: Var,
    target_pairs: Vec<(Var, Var)>,
    actor_opt: Adam,
    critic_opt: Adam,
    alpha_opt: Option<Adam>,
    target_entropy: f64,
    /// Gradient steps taken (for `target_update_interval`).
    n_updates: u64,
    /// Buffers of the host update.
    work: host::Workspace,
}

impl std::fmt::Debug for SacNets {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SacNets")
            .field("obs_dim", &self.obs_dim)
            .field("act_dim", &self.act_dim)
            .finish()
    }
}

/// The saved description of a SAC model.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ModelFile {
    algo: String,
    config: SacConfig,
    observation_space: BoxSpace,
    action_space: BoxSpace,
    n_updates: u64,
}

fn normal_vec(rng: &mut ChaCha8Rng, n: usize) -> Vec<f32> {
    (0..n).map(|_| StandardNormal.sample(rng)).collect()
}

fn normal_tensor(
    rng: &mut ChaCha8Rng,
    rows: usize,
    cols: usize,
    device: &Device,
) -> Result<Tensor> {
    let v = normal_vec(rng, rows * cols);
    Ok(Tensor::from_vec(v, (rows, cols), device)?)
}

impl SacNets {
    /// Builds the networks for the given spaces, initialised from the config's seed.
    pub fn new(
        config: SacConfig,
        obs_space: &BoxSpace,
        action_space: &BoxSpace,
        device: &Device,
    ) -> Result<Self> {
        config.validate()?;
        if !action_space.is_bounded() {
            return Err(Error::InvalidSpace {
                reason: "SAC needs a bounded action space".into(),
            });
        }
        let (obs_dim, act_dim) = (obs_space.dim(), action_space.dim());
        let mut rng = rng_stream(config.seed, streams::INIT);
        let h = &config.net_arch;
        let sizes = |i: usize, o: usize| -> Vec<usize> {
            std::iter::once(i)
                .chain(h.iter().copied())
                .chain(std::iter::once(o))
                .collect()
        };
        let actor_vm = VarMap::new();
        let critic_vm = VarMap::new();
        let target_vm = VarMap::new();
        let ent_vm = VarMap::new();
        let actor = Mlp::new(
            &actor_vm,
            "actor",
            &sizes(obs_dim, 2 * act_dim),
            Activation::Relu,
            device,
            &mut rng,
        )?;
        let qf1 = Mlp::new(
            &critic_vm,
            "qf1",
            &sizes(obs_dim + act_dim, 1),
            Activation::Relu,
            device,
            &mut rng,
        )?;
        let qf2 = Mlp::new(
            &critic_vm,
            "qf2",
            &sizes(obs_dim + act_dim, 1),
            Activation::Relu,
            device,
            &mut rng,
        )?;
        let qf1_t = Mlp::new(
            &target_vm,
            "qf1",
            &sizes(obs_dim + act_dim, 1),
            Activation::Relu,
            device,
            &mut rng,
        )?;
        let qf2_t = Mlp::new(
            &target_vm,
            "qf2",
            &sizes(obs_dim + act_dim, 1),
            Activation::Relu,
            device,
            &mut rng,
        )?;
        let target_pairs = paired_vars(&target_vm, &critic_vm)?;
        soft_update(&target_pairs, 1.0)?;
        let (alpha0, auto) = match config.ent_coef {
            EntCoef::Fixed(a) => (a, false),
            EntCoef::Auto { initial } => (initial, true),
        };
        let log_alpha = Var::from_tensor(&Tensor::from_vec(
            vec![(alpha0.max(f64::MIN_POSITIVE)).ln() as f32],
            1,
            device,
        )?)?;
        ent_vm
            .data()
            .lock()
            .map_err(|_| Error::InvalidConfig {
                field: "VarMap",
                reason: "lock poisoned".into(),
            })?
            .insert("log_alpha".into(), log_alpha.clone());
        let adam = AdamConfig {
            lr: config.learning_rate,
            ..AdamConfig::default()
        };
        let actor_opt = Adam::new(sorted_vars(&actor_vm)?, adam)?;
        let critic_opt = Adam::new(sorted_vars(&critic_vm)?, adam)?;
        let alpha_opt = if auto {
            Some(Adam::new(sorted_vars(&ent_vm)?, adam)?)
        } else {
            None
        };
        let target_entropy = config.target_entropy.unwrap_or(-(act_dim as f64));
        Ok(Self {
            config,
            device: device.clone(),
            obs_dim,
            act_dim,
            obs_space: obs_space.clone(),
            action_space: action_space.clone(),
            actor_vm,
            critic_vm,
            target_vm,
            ent_vm,
            actor,
            qf1,
            qf2,
            qf1_t,
            qf2_t,
            log_alpha,
            target_pairs,
            actor_opt,
            critic_opt,
            alpha_opt,
            target_entropy,
            n_updates: 0,
            work: host::Workspace::default(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &SacConfig {
        &self.config
    }

    /// The device.
    pub fn device(&self) -> &Device {
        &self.device
    }

    /// The current entropy coefficient.
    pub fn alpha(&self) -> Result<f64> {
        match self.config.ent_coef {
            EntCoef::Fixed(a) => Ok(a),
            EntCoef::Auto { .. } => {
                Ok(self.log_alpha.as_tensor().exp()?.to_vec1::<f32>()?[0] as f64)
            }
        }
    }

    /// The actor's variables (for inspection and tests).
    pub fn actor_varmap(&self) -> &VarMap {
        &self.actor_vm
    }

    /// The critics' variables.
    pub fn critic_varmap(&self) -> &VarMap {
        &self.critic_vm
    }

    /// The actor network (mean and log-std heads side by side).
    pub fn actor_mlp(&self) -> &Mlp {
        &self.actor
    }

    /// The target critics' variables.
    pub fn target_varmap(&self) -> &VarMap {
        &self.target_vm
    }

    /// Mean and clamped log-std of the actor for `obs` `[batch, obs_dim]`.
    fn actor_heads(&self, obs: &Tensor, track: bool) -> Result<(Tensor, Tensor)> {
        let out = if track {
            self.actor.forward(obs)?
        } else {
            self.actor.forward_no_grad(obs)?
        };
        let mean = out.narrow(1, 0, self.act_dim)?;
        let log_std = out.narrow(1, self.act_dim, self.act_dim)?.clamp(
            self.config.log_std_min as f32,
            self.config.log_std_max as f32,
        )?;
        Ok((mean, log_std))
    }

    /// A reparameterised sample `a = tanh(mean + std * eps)` and its log-probability `[batch, 1]`.
    fn sample_action(&self, obs: &Tensor, eps: &Tensor, track: bool) -> Result<(Tensor, Tensor)> {
        let (mean, log_std) = self.actor_heads(obs, track)?;
        let u = (mean + (log_std.exp()? * eps)?)?;
        let logp = tanh_gaussian_log_prob(eps, &log_std, &u)?;
        Ok((u.tanh()?, logp))
    }

    fn q_pair(
        &self,
        obs: &Tensor,
        act: &Tensor,
        target: bool,
        track: bool,
    ) -> Result<(Tensor, Tensor)> {
        let x = Tensor::cat(&[obs, act], 1)?;
        let (a, b) = if target {
            (&self.qf1_t, &self.qf2_t)
        } else {
            (&self.qf1, &self.qf2)
        };
        let forward = |net: &Mlp| {
            if track {
                net.forward(&x)
            } else {
                net.forward_no_grad(&x)
            }
        };
        // The twin critics are independent: side by side when there are two threads.
        let (qa, qb) = veer_rl::join(|| forward(a), || forward(b));
        Ok((qa?, qb?))
    }

    /// The critic target `r + gamma (1 - terminated) (min Q_target(s', a') - alpha log π(a'|s'))`
    /// with `a' ~ π(s')` drawn with `eps_next`, computed without gradient tracking. Shapes:
    /// rewards and terminated `[batch, 1]`.
    pub fn td_target(
        &self,
        next_obs: &Tensor,
        rewards: &Tensor,
        terminated: &Tensor,
        eps_next: &Tensor,
        alpha: f64,
    ) -> Result<Tensor> {
        let (next_a, next_logp) = self.sample_action(next_obs, eps_next, false)?;
        let (q1, q2) = self.q_pair(next_obs, &next_a, true, false)?;
        let next_q = (q1.minimum(&q2)? - (next_logp * alpha)?)?;
        let not_done = terminated.affine(-1.0, 1.0)?;
        Ok((rewards + (not_done * next_q)?.affine(self.config.gamma, 0.0)?)?.detach())
    }

    /// Whether the update runs by hand on host slices (CPU f32), not through autograd.
    fn on_host(&self) -> bool {
        self.device.is_cpu()
    }

    /// One SAC gradient step on a batch, with the reparameterisation noise given explicitly
    /// (`eps_pi` for the actor loss on `obs`, `eps_next` for the target on `next_obs`, both
    /// `[batch, act_dim]`). Returns cleanrl-named metrics. On the CPU the gradients are
    /// computed by hand (the same losses, several times less overhead); elsewhere by
    /// [`SacNets::update_with_noise_autograd`].
    pub fn update_with_noise(
        &mut self,
        batch: &Batch,
        eps_pi: &Tensor,
        eps_next: &Tensor,
    ) -> Result<Vec<(&'static str, f64)>> {
        if self.on_host() {
            let eps_pi = eps_pi.flatten_all()?.to_vec1::<f32>()?;
            let eps_next = eps_next.flatten_all()?.to_vec1::<f32>()?;
            return self.update_host(batch, &eps_pi, &eps_next);
        }
        self.update_with_noise_autograd(batch, eps_pi, eps_next)
    }

    /// [`SacNets::update_with_noise`] through candle's autograd, on any device: the reference
    /// the CPU update is tested against.
    pub fn update_with_noise_autograd(
        &mut self,
        batch: &Batch,
        eps_pi: &Tensor,
        eps_next: &Tensor,
    ) -> Result<Vec<(&'static str, f64)>> {
        use veer_rl::metrics::names;
        let b = batch.len;
        let dev = &self.device;
        let obs = Tensor::from_slice(&batch.obs, (b, self.obs_dim), dev)?;
        let act = Tensor::from_slice(&batch.actions, (b, self.act_dim), dev)?;
        let rew = Tensor::from_slice(&batch.rewards, (b, 1), dev)?;
        let next_obs = Tensor::from_slice(&batch.next_obs, (b, self.obs_dim), dev)?;
        let term = Tensor::from_slice(&batch.terminated, (b, 1), dev)?;

        // Actor sample on obs (tracked); used for the alpha loss and, after the critic step,
        // the actor loss (as Stable-Baselines3).
        let (a_pi, logp_pi) = self.sample_action(&obs, eps_pi, true)?;
        let alpha = self.alpha()?;
        let mut out = Vec::with_capacity(12);
        out.push((
            names::ENTROPY,
            -(logp_pi.mean_all()?.to_scalar::<f32>()? as f64),
        ));
        if let Some(opt) = &mut self.alpha_opt {
            let lp = (logp_pi.detach() + self.target_entropy)?;
            let loss = (self.log_alpha.as_tensor().broadcast_mul(&lp)?.mean_all()? * -1.0)?;
            let grads = loss.backward()?;
            opt.step(&grads)?;
            out.push((names::ALPHA_LOSS, loss.to_scalar::<f32>()? as f64));
        }
        out.push((names::ALPHA, alpha));

        // Critic.
        let y = self.td_target(&next_obs, &rew, &term, eps_next, alpha)?;
        // qf_loss = (l1 + l2) / 2; each critic's gradient is that of its own half, computed for
        // both critics side by side (the same bits as one backward pass through the sum).
        let x = Tensor::cat(&[&obs, &act], 1)?;
        let critic_half = |net: &Mlp| -> Result<(Tensor, Tensor, GradStore)> {
            let q = net.forward(&x)?;
            let l = (&q - &y)?.sqr()?.mean_all()?;
            let grads = (&l * 0.5)?.backward()?;
            Ok((q, l, grads))
        };
        let (h1, h2) = veer_rl::join(|| critic_half(&self.qf1), || critic_half(&self.qf2));
        let ((q1, l1, mut grads), (q2, l2, grads2)) = (h1?, h2?);
        for var in self.qf2.vars() {
            if let Some(g) = grads2.get(var.as_tensor()) {
                grads.insert(var.as_tensor(), g.clone());
            }
        }
        let qf_loss = ((&l1 + &l2)? * 0.5)?;
        let demo_rows = batch.demo_rows.min(b);
        let bc = demo_rows > 0 && self.config.demo.bc_weight > 0.0;
        let q_demo: Vec<f32> = if bc {
            q1.minimum(&q2)?
                .narrow(0, 0, demo_rows)?
                .flatten_all()?
                .to_vec1()?
        } else {
            Vec::new()
        };
        self.critic_opt.step(&grads)?;
        out.push((names::QF1_VALUES, q1.mean_all()?.to_scalar::<f32>()? as f64));
        out.push((names::QF2_VALUES, q2.mean_all()?.to_scalar::<f32>()? as f64));
        out.push((names::QF1_LOSS, l1.to_scalar::<f32>()? as f64));
        out.push((names::QF2_LOSS, l2.to_scalar::<f32>()? as f64));
        out.push((names::QF_LOSS, qf_loss.to_scalar::<f32>()? as f64));

        // Actor.
        // The critics' weights are fixed here: gradients flow to the action only.
        let x_pi = Tensor::cat(&[&obs, &a_pi], 1)?;
        let (p1, p2) = veer_rl::join(
            || self.qf1.forward_fixed_weights(&x_pi),
            || self.qf2.forward_fixed_weights(&x_pi),
        );
        let (p1, p2) = (p1?, p2?);
        let q_pi = p1.minimum(&p2)?;
        let actor_loss = ((logp_pi * alpha)? - &q_pi)?.mean_all()?;
        let mut total_loss = actor_loss.clone();
        if bc {
            // Behaviour cloning of the demonstration rows' actions by tanh(mean).
            let q_pi: Vec<f32> = q_pi.detach().flatten_all()?.to_vec1()?;
            let (mean, _) = self.actor_heads(&obs.narrow(0, 0, demo_rows)?, true)?;
            let (bc_loss, l, share) = self.config.demo.bc_loss(
                &mean.tanh()?,
                &batch.actions[..demo_rows * self.act_dim],
                &q_demo,
                &q_pi,
            )?;
            total_loss = (total_loss + bc_loss)?;
            out.push((names::BC_LOSS, l));
            out.push((names::BC_CLONED, share));
        }
        let grads = total_loss.backward()?;
        self.actor_opt.step(&grads)?;
        out.push((names::ACTOR_LOSS, actor_loss.to_scalar::<f32>()? as f64));

        self.n_updates += 1;
        if self
            .n_updates
            .is_multiple_of(self.config.target_update_interval)
        {
            soft_update(&self.target_pairs, self.config.tau)?;
        }
        Ok(out)
    }

    /// `min(Q1, Q2)` of the critics for one observation and an action scaled to `[-1, 1]`.
    pub fn q_value(&self, obs: &[f32], action_scaled: &[f32]) -> Result<f64> {
        let (o, a) = self.single_row(obs, action_scaled)?;
        let (q1, q2) = self.q_pair(&o, &a, false, false)?;
        Ok(q1.minimum(&q2)?.flatten_all()?.to_vec1::<f32>()?[0] as f64)
    }

    /// The actor's clamped log standard deviations (pre-squash, per action dimension) for one
    /// observation: the policy's spread where it acts.
    pub fn log_std(&self, obs: &[f32]) -> Result<Vec<f32>> {
        let (o, _) = self.single_row(obs, &vec![0.0; self.act_dim])?;
        let (_, log_std) = self.actor_heads(&o, false)?;
        Ok(log_std.flatten_all()?.to_vec1()?)
    }

    fn single_row(&self, obs: &[f32], action: &[f32]) -> Result<(Tensor, Tensor)> {
        if obs.len() != self.obs_dim || action.len() != self.act_dim {
            return Err(Error::DimensionMismatch {
                what: "observation and action",
                expected: self.obs_dim + self.act_dim,
                got: obs.len() + action.len(),
            });
        }
        Ok((
            Tensor::from_slice(obs, (1, self.obs_dim), &self.device)?,
            Tensor::from_slice(action, (1, self.act_dim), &self.device)?,
        ))
    }

    /// The action for one observation, scaled to `[-1, 1]`.
    fn act_scaled(
        &self,
        obs: &[f32],
        deterministic: bool,
        rng: &mut ChaCha8Rng,
    ) -> Result<Vec<f32>> {
        if obs.len() != self.obs_dim {
            return Err(Error::DimensionMismatch {
                what: "observation",
                expected: self.obs_dim,
                got: obs.len(),
            });
        }
        if deterministic && self.on_host() {
            // The kernel an exported policy runs (veer_rl::policy): the same bits everywhere.
            return veer_rl::dense::actor_action(&self.actor, obs, self.act_dim);
        }
        let o = Tensor::from_slice(obs, (1, self.obs_dim), &self.device)?;
        let a = if deterministic {
            self.actor_heads(&o, false)?.0.tanh()?
        } else {
            let eps = normal_tensor(rng, 1, self.act_dim, &self.device)?;
            self.sample_action(&o, &eps, false)?.0
        };
        Ok(a.flatten_all()?.to_dtype(DType::F32)?.to_vec1()?)
    }

    fn model_file(&self) -> ModelFile {
        ModelFile {
            algo: "sac".into(),
            config: self.config.clone(),
            observation_space: self.obs_space.clone(),
            action_space: self.action_space.clone(),
            n_updates: self.n_updates,
        }
    }
}

impl Policy for SacNets {
    fn act(&self, obs: &[f32], deterministic: bool, rng: &mut ChaCha8Rng) -> Result<Vec<f32>> {
        let a = self.act_scaled(obs, deterministic, rng)?;
        let mut out = vec![0.0; a.len()];
        self.action_space.unscale_into(&a, &mut out);
        Ok(out)
    }
}

impl OffPolicyAgent for SacNets {
    fn explore(&self, obs: &[f32], rng: &mut ChaCha8Rng) -> Result<Vec<f32>> {
        self.act_scaled(obs, false, rng)
    }

    fn update(&mut self, batch: &Batch, rng: &mut ChaCha8Rng) -> Result<Vec<(&'static str, f64)>> {
        if self.on_host() {
            let eps_pi = normal_vec(rng, batch.len * self.act_dim);
            let eps_next = normal_vec(rng, batch.len * self.act_dim);
            return self.update_host(batch, &eps_pi, &eps_next);
        }
        let eps_pi = normal_tensor(rng, batch.len, self.act_dim, &self.device)?;
        let eps_next = normal_tensor(rng, batch.len, self.act_dim, &self.device)?;
        self.update_with_noise_autograd(batch, &eps_pi, &eps_next)
    }

    fn save_model(&self, dir: &Path) -> Result<()> {
        save_varmap(&self.actor_vm, &dir.join("actor.safetensors"))?;
        save_varmap(&self.critic_vm, &dir.join("critic.safetensors"))?;
        save_varmap(&self.target_vm, &dir.join("critic_target.safetensors"))?;
        save_varmap(&self.ent_vm, &dir.join("ent_coef.safetensors"))?;
        let mut opt: HashMap<String, Tensor> = HashMap::new();
        opt.extend(self.actor_opt.state_tensors("actor_opt.")?);
        opt.extend(self.critic_opt.state_tensors("critic_opt.")?);
        if let Some(a) = &self.alpha_opt {
            opt.extend(a.state_tensors("alpha_opt.")?);
        }
        save_tensors(&dir.join("optimizer.safetensors"), &opt)?;
        write_json(&dir.join("config.json"), &self.model_file())
    }

    fn load_model(&mut self, dir: &Path) -> Result<()> {
        let m: ModelFile = read_json(&dir.join("config.json"))?;
        if m.algo != "sac"
            || m.action_space != self.action_space
            || m.config.net_arch != self.config.net_arch
        {
            return Err(Error::BadCheckpoint {
                path: dir.into(),
                reason: "model does not match this SAC (algo, action space or net_arch)".into(),
            });
        }
        load_varmap(&self.actor_vm, &dir.join("actor.safetensors"))?;
        load_varmap(&self.critic_vm, &dir.join("critic.safetensors"))?;
        load_varmap(&self.target_vm, &dir.join("critic_target.safetensors"))?;
        load_varmap(&self.ent_vm, &dir.join("ent_coef.safetensors"))?;
        let opt = load_tensors(&dir.join("optimizer.safetensors"), &Device::Cpu)?;
        self.actor_opt.load_state_tensors("actor_opt.", &opt)?;
        self.critic_opt.load_state_tensors("critic_opt.", &opt)?;
        if let Some(a) = &mut self.alpha_opt {
            a.load_state_tensors("alpha_opt.", &opt)?;
        }
        self.n_updates = m.n_updates;
        Ok(())
    }
}

/// Soft Actor-Critic: networks plus the training loop state (buffer, counters, random streams).
#[derive(Debug)]
pub struct Sac {
    /// Networks, optimisers and update.
    pub nets: SacNets,
    /// The training loop's state.
    pub trainer: OffPolicyTrainer,
    obs_space: BoxSpace,
    predict_rng: RefCell<ChaCha8Rng>,
}

impl Sac {
    /// A new agent for the given spaces on `device`, seeded by `config.seed`.
    pub fn new(
        config: SacConfig,
        obs_space: &BoxSpace,
        action_space: &BoxSpace,
        device: &Device,
    ) -> Result<Self> {
        let loop_cfg = LoopConfig {
            seed: config.seed,
            learning_starts: config.learning_starts,
            batch_size: config.batch_size,
            train_freq: config.train_freq,
            gradient_steps: config.gradient_steps,
            n_envs: config.n_envs,
            buffer_size: config.buffer_size,
            log_interval_updates: config.log_interval_updates,
            demo_batch_share: config.demo.batch_share,
            dagger_every: config.demo.dagger_every,
            reward_scale: config.reward_scale,
        };
        let predict_rng = RefCell::new(ChaCha8Rng::seed_from_u64(config.seed ^ 0x5eed));
        let nets = SacNets::new(config, obs_space, action_space, device)?;
        let trainer = OffPolicyTrainer::new(loop_cfg, obs_space.dim(), action_space.dim())?;
        Ok(Self {
            nets,
            trainer,
            obs_space: obs_space.clone(),
            predict_rng,
        })
    }

    /// Trains on `env` until `total_steps` environment steps have been taken since the start of
    /// training (so a resumed agent given the same total stops at the same step), or a callback
    /// stops it. Uniform random actions before `learning_starts`. Returns the steps taken.
    pub fn learn<E: Environment>(
        &mut self,
        env: &mut E,
        total_steps: u64,
        callbacks: &mut [&mut dyn Callback],
    ) -> Result<u64> {
        self.trainer
            .learn(&mut self.nets, env, total_steps, callbacks)
    }

    /// Trains on `envs`, `config.n_envs` copies of one environment stepped together
    /// ([`veer_rl::OffPolicyTrainer::learn_vec`]): Stable-Baselines3's `n_envs`, with
    /// `train_freq` counting iterations. Returns the steps taken.
    pub fn learn_vec<E: Environment>(
        &mut self,
        envs: &mut [E],
        total_steps: u64,
        callbacks: &mut [&mut dyn Callback],
    ) -> Result<u64> {
        self.trainer
            .learn_vec(&mut self.nets, envs, total_steps, callbacks)
    }

    /// [`Sac::learn_vec`] with DAgger (`config.demo.dagger_every`, see
    /// [`veer_rl::OffPolicyTrainer::learn_vec_taught`]): `teacher` labels the learner's states.
    pub fn learn_vec_taught<E: Environment + Clone>(
        &mut self,
        envs: &mut [E],
        total_steps: u64,
        callbacks: &mut [&mut dyn Callback],
        teacher: &mut veer_rl::Teacher<'_, E>,
    ) -> Result<u64> {
        self.trainer
            .learn_vec_taught(&mut self.nets, envs, total_steps, callbacks, teacher)
    }

    /// The action for `obs` in the environment's units: `tanh(mean)` when `deterministic`, else
    /// a sample (from a generator of its own, apart from training's streams).
    pub fn act(&self, obs: &[f32], deterministic: bool) -> Result<Vec<f32>> {
        let mut rng = self.predict_rng.borrow_mut();
        self.nets.act(obs, deterministic, &mut rng)
    }

    /// Saves model and training state (without the replay buffer) into the directory `dir`.
    pub fn save(&self, dir: impl AsRef<Path>) -> Result<()> {
        self.save_checkpoint(dir, false)
    }

    /// Saves a full checkpoint into `dir`: weights (safetensors), optimiser state, config
    /// (JSON), counters and random streams, and with `with_buffer` the replay buffer — what a
    /// bit-identical resume needs.
    pub fn save_checkpoint(&self, dir: impl AsRef<Path>, with_buffer: bool) -> Result<()> {
        self.trainer
            .save_checkpoint(&self.nets, dir.as_ref(), with_buffer)
    }

    /// Loads an agent saved with [`Sac::save`] or [`Sac::save_checkpoint`] onto `device`.
    pub fn load(dir: impl AsRef<Path>, device: &Device) -> Result<Self> {
        let dir = dir.as_ref();
        veer_rl::checkpoint::verify_manifest(dir)?;
        let m: ModelFile = read_json(&dir.join("agent").join("config.json"))?;
        let mut sac = Self::new(m.config, &m.observation_space, &m.action_space, device)?;
        sac.trainer = OffPolicyTrainer::load_checkpoint_with_dims(
            &mut sac.nets,
            dir,
            sac.obs_space.dim(),
            m.action_space.dim(),
        )?;
        Ok(sac)
    }
}

impl Policy for Sac {
    fn act(&self, obs: &[f32], deterministic: bool, rng: &mut ChaCha8Rng) -> Result<Vec<f32>> {
        self.nets.act(obs, deterministic, rng)
    }
}
