//! DDPG networks, update, and the user-facing [`Ddpg`].

use std::cell::RefCell;
use std::collections::HashMap;
use std::path::Path;

use candle_core::{DType, Device, Tensor};
use candle_nn::VarMap;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};
use veer_rl::checkpoint::{
    load_tensors, load_varmap, read_json, save_tensors, save_varmap, write_json,
};
use veer_rl::nn::sorted_vars;
use veer_rl::{
    Activation, Adam, AdamConfig, Batch, BoxSpace, Callback, DemoConfig, Environment, Error,
    LoopConfig, Mlp, OffPolicyAgent, OffPolicyTrainer, Policy, Result, paired_vars, rng_stream,
    soft_update, streams,
};

/// DDPG's configuration. Defaults are Stable-Baselines3's `DDPG` defaults plus normal action
/// noise of standard deviation 0.1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DdpgConfig {
    /// Adam learning rate for actor and critic. Default 1e-3.
    pub learning_rate: f64,
    /// Replay buffer capacity (allocated as it fills). Default 1,000,000.
    pub buffer_size: usize,
    /// Steps of uniform random actions before learning starts. Default 100.
    pub learning_starts: u64,
    /// Minibatch size. Default 256.
    pub batch_size: usize,
    /// Polyak coefficient of the targets. Default 0.005.
    pub tau: f64,
    /// Discount factor. Default 0.99.
    pub gamma: f64,
    /// Every minibatch's rewards are multiplied by this before an update (the buffers and
    /// the reported returns keep the environment's), so that the critics' targets sit near
    /// unit scale. Default 1 (unchanged).
    pub reward_scale: f64,
    /// Iterations (one step of every copy) between training rounds. Default 1.
    pub train_freq: u64,
    /// Gradient steps per training round. Default 1.
    pub gradient_steps: u64,
    /// Copies of the environment stepped per iteration (`Ddpg::learn_vec`); the update-to-data
    /// ratio is `gradient_steps / (train_freq * n_envs)`. Default 1.
    pub n_envs: usize,
    /// Standard deviation of the Gaussian exploration noise added to the `[-1, 1]`-scaled
    /// action (then clipped to `[-1, 1]`). Default 0.1.
    pub action_noise_std: f64,
    /// Hidden layer widths of actor and critic. Default `[400, 300]`.
    pub net_arch: Vec<usize>,
    /// Master seed. Default 0.
    pub seed: u64,
    /// Update metrics are reported every this many gradient steps. Default 100.
    pub log_interval_updates: u64,
    /// How demonstrations, if the run has any, enter minibatches and the actor's loss.
    /// Default: drawn with the replay buffer as one, no behaviour cloning.
    pub demo: DemoConfig,
}

impl Default for DdpgConfig {
    fn default() -> Self {
        Self {
            learning_rate: 1e-3,
            buffer_size: 1_000_000,
            learning_starts: 100,
            batch_size: 256,
            tau: 0.005,
            gamma: 0.99,
            reward_scale: 1.0,
            train_freq: 1,
            gradient_steps: 1,
            n_envs: 1,
            action_noise_std: 0.1,
            net_arch: vec![400, 300],
            seed: 0,
            log_interval_updates: 100,
            demo: DemoConfig::default(),
        }
    }
}

impl DdpgConfig {
    /// The paper's settings: learning rate 5e-5, batch 512, buffer 1e7, 256x256 networks,
    /// gamma 0.99, normal action noise 0.1; the rest as Stable-Baselines3.
    pub fn paper() -> Self {
        Self {
            learning_rate: 5e-5,
            batch_size: 512,
            buffer_size: 10_000_000,
            net_arch: vec![256, 256],
            ..Self::default()
        }
    }

    /// Checks every field (`InvalidConfig` names the first bad one).
    pub fn validate(&self) -> Result<()> {
        let bad = |field: &'static str, reason: String| Err(Error::InvalidConfig { field, reason });
        if self.batch_size == 0 || self.train_freq == 0 || self.n_envs == 0 {
            return bad("batch_size/train_freq/n_envs", "must be at least 1".into());
        }
        self.demo.validate()?;
        if !(0.0..=1.0).contains(&self.gamma) {
            return bad("gamma", format!("{} is outside [0, 1]", self.gamma));
        }
        if !(0.0..=1.0).contains(&self.tau) {
            return bad("tau", format!("{} is outside [0, 1]", self.tau));
        }
        if !(self.learning_rate > 0.0 && self.learning_rate.is_finite()) {
            return bad(
                "learning_rate",
                format!("{} must be positive", self.learning_rate),
            );
        }
        if !(self.action_noise_std >= 0.0 && self.action_noise_std.is_finite()) {
            return bad(
                "action_noise_std",
                format!("{} must be non-negative", self.action_noise_std),
            );
        }
        if self.net_arch.is_empty() || self.net_arch.contains(&0) {
            return bad(
                "net_arch",
                format!("{:?} needs at least one positive width", self.net_arch),
            );
        }
        Ok(())
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ModelFile {
    algo: String,
    config: DdpgConfig,
    observation_space: BoxSpace,
    action_space: BoxSpace,
}

/// DDPG's networks, optimisers and update.
pub struct DdpgNets {
    config: DdpgConfig,
    device: Device,
    obs_space: BoxSpace,
    action_space: BoxSpace,
    obs_dim: usize,
    act_dim: usize,
    actor_vm: VarMap,
    critic_vm: VarMap,
    actor_t_vm: VarMap,
    critic_t_vm: VarMap,
    actor: Mlp,
    critic: Mlp,
    actor_t: Mlp,
    critic_t: Mlp,
    target_pairs: Vec<(candle_core::Var, candle_core::Var)>,
    actor_opt: Adam,
    critic_opt: Adam,
}

impl std::fmt::Debug for DdpgNets {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DdpgNets")
            .field("obs_dim", &self.obs_dim)
            .field("act_dim", &self.act_dim)
            .finish()
    }
}

impl DdpgNets {
    /// Builds the networks, initialised from the config's seed.
    pub fn new(
        config: DdpgConfig,
        obs_space: &BoxSpace,
        action_space: &BoxSpace,
        device: &Device,
    ) -> Result<Self> {
        config.validate()?;
        if !action_space.is_bounded() {
            return Err(Error::InvalidSpace {
                reason: "DDPG needs a bounded action space".into(),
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
        let (actor_vm, critic_vm, actor_t_vm, critic_t_vm) =
            (VarMap::new(), VarMap::new(), VarMap::new(), VarMap::new());
        let actor = Mlp::new(
            &actor_vm,
            "actor",
            &sizes(obs_dim, act_dim),
            Activation::Relu,
            device,
            &mut rng,
        )?;
        let critic = Mlp::new(
            &critic_vm,
            "qf1",
            &sizes(obs_dim + act_dim, 1),
            Activation::Relu,
            device,
            &mut rng,
        )?;
        let actor_t = Mlp::new(
            &actor_t_vm,
            "actor",
            &sizes(obs_dim, act_dim),
            Activation::Relu,
            device,
            &mut rng,
        )?;
        let critic_t = Mlp::new(
            &critic_t_vm,
            "qf1",
            &sizes(obs_dim + act_dim, 1),
            Activation::Relu,
            device,
            &mut rng,
        )?;
        let mut target_pairs = paired_vars(&actor_t_vm, &actor_vm)?;
        target_pairs.extend(paired_vars(&critic_t_vm, &critic_vm)?);
        soft_update(&target_pairs, 1.0)?;
        let adam = AdamConfig {
            lr: config.learning_rate,
            ..AdamConfig::default()
        };
        let actor_opt = Adam::new(sorted_vars(&actor_vm)?, adam)?;
        let critic_opt = Adam::new(sorted_vars(&critic_vm)?, adam)?;
        Ok(Self {
            config,
            device: device.clone(),
            obs_space: obs_space.clone(),
            action_space: action_space.clone(),
            obs_dim,
            act_dim,
            actor_vm,
            critic_vm,
            actor_t_vm,
            critic_t_vm,
            actor,
            critic,
            actor_t,
            critic_t,
            target_pairs,
            actor_opt,
            critic_opt,
        })
    }

    /// The actor's variables.
    pub fn actor_varmap(&self) -> &VarMap {
        &self.actor_vm
    }

    /// The critic target `r + gamma (1 - terminated) Q_target(s', mu_target(s'))`, without
    /// gradient tracking. `rewards`, `terminated`: `[batch, 1]`.
    pub fn td_target(
        &self,
        next_obs: &Tensor,
        rewards: &Tensor,
        terminated: &Tensor,
    ) -> Result<Tensor> {
        let next_a = self.actor_t.forward_no_grad(next_obs)?.tanh()?;
        let q = self
            .critic_t
            .forward_no_grad(&Tensor::cat(&[next_obs, &next_a], 1)?)?;
        let not_done = terminated.affine(-1.0, 1.0)?;
        Ok((rewards + (not_done * q)?.affine(self.config.gamma, 0.0)?)?.detach())
    }

    /// One DDPG gradient step on a batch; returns cleanrl-named metrics.
    pub fn update_batch(&mut self, batch: &Batch) -> Result<Vec<(&'static str, f64)>> {
        use veer_rl::metrics::names;
        let b = batch.len;
        let dev = &self.device;
        let obs = Tensor::from_slice(&batch.obs, (b, self.obs_dim), dev)?;
        let act = Tensor::from_slice(&batch.actions, (b, self.act_dim), dev)?;
        let rew = Tensor::from_slice(&batch.rewards, (b, 1), dev)?;
        let next_obs = Tensor::from_slice(&batch.next_obs, (b, self.obs_dim), dev)?;
        let term = Tensor::from_slice(&batch.terminated, (b, 1), dev)?;
        let y = self.td_target(&next_obs, &rew, &term)?;
        let q = self.critic.forward(&Tensor::cat(&[&obs, &act], 1)?)?;
        let qf_loss = (&q - &y)?.sqr()?.mean_all()?;
        let grads = qf_loss.backward()?;
        self.critic_opt.step(&grads)?;
        let demo_rows = batch.demo_rows.min(b);
        let bc = demo_rows > 0 && self.config.demo.bc_weight > 0.0;
        let a_pi = self.actor.forward(&obs)?.tanh()?;
        let q_pi = self
            .critic
            .forward_fixed_weights(&Tensor::cat(&[&obs, &a_pi], 1)?)?;
        let actor_loss = (q_pi.mean_all()? * -1.0)?;
        let mut out = vec![
            (names::QF1_VALUES, q.mean_all()?.to_scalar::<f32>()? as f64),
            (names::QF1_LOSS, qf_loss.to_scalar::<f32>()? as f64),
        ];
        let mut total_loss = actor_loss.clone();
        if bc {
            // Behaviour cloning of the demonstration rows' actions.
            let q_demo: Vec<f32> = q.narrow(0, 0, demo_rows)?.flatten_all()?.to_vec1()?;
            let q_pi: Vec<f32> = q_pi.detach().flatten_all()?.to_vec1()?;
            let (bc_loss, l, share) = self.config.demo.bc_loss(
                &a_pi.narrow(0, 0, demo_rows)?,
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
        soft_update(&self.target_pairs, self.config.tau)?;
        out.push((names::ACTOR_LOSS, actor_loss.to_scalar::<f32>()? as f64));
        Ok(out)
    }

    /// The critic's `Q` for one observation and an action scaled to `[-1, 1]`.
    pub fn q_value(&self, obs: &[f32], action_scaled: &[f32]) -> Result<f64> {
        if obs.len() != self.obs_dim || action_scaled.len() != self.act_dim {
            return Err(Error::DimensionMismatch {
                what: "observation and action",
                expected: self.obs_dim + self.act_dim,
                got: obs.len() + action_scaled.len(),
            });
        }
        let mut x = obs.to_vec();
        x.extend_from_slice(action_scaled);
        let x = Tensor::from_slice(&x, (1, x.len()), &self.device)?;
        Ok(self
            .critic
            .forward_no_grad(&x)?
            .flatten_all()?
            .to_vec1::<f32>()?[0] as f64)
    }

    fn check_obs(&self, obs: &[f32]) -> Result<()> {
        if obs.len() != self.obs_dim {
            return Err(Error::DimensionMismatch {
                what: "observation",
                expected: self.obs_dim,
                got: obs.len(),
            });
        }
        Ok(())
    }

    fn act_scaled(&self, obs: &[f32]) -> Result<Vec<f32>> {
        self.check_obs(obs)?;
        let o = Tensor::from_slice(obs, (1, self.obs_dim), &self.device)?;
        Ok(self
            .actor
            .forward_no_grad(&o)?
            .tanh()?
            .flatten_all()?
            .to_dtype(DType::F32)?
            .to_vec1()?)
    }

    fn noisy(&self, mut a: Vec<f32>, rng: &mut ChaCha8Rng) -> Result<Vec<f32>> {
        if self.config.action_noise_std > 0.0 {
            let n = Normal::new(0.0f32, self.config.action_noise_std as f32).map_err(|e| {
                Error::InvalidConfig {
                    field: "action_noise_std",
                    reason: e.to_string(),
                }
            })?;
            for x in &mut a {
                *x = (*x + n.sample(rng)).clamp(-1.0, 1.0);
            }
        }
        Ok(a)
    }
}

impl Policy for DdpgNets {
    fn act(&self, obs: &[f32], deterministic: bool, rng: &mut ChaCha8Rng) -> Result<Vec<f32>> {
        let a = if deterministic && self.device.is_cpu() {
            self.check_obs(obs)?;
            // The kernel an exported policy runs (veer_rl::policy): the same bits everywhere.
            veer_rl::dense::actor_action(&self.actor, obs, self.act_dim)?
        } else if deterministic {
            self.act_scaled(obs)?
        } else {
            let a = self.act_scaled(obs)?;
            self.noisy(a, rng)?
        };
        let mut out = vec![0.0; a.len()];
        self.action_space.unscale_into(&a, &mut out);
        Ok(out)
    }
}

impl OffPolicyAgent for DdpgNets {
    fn explore(&self, obs: &[f32], rng: &mut ChaCha8Rng) -> Result<Vec<f32>> {
        let a = self.act_scaled(obs)?;
        self.noisy(a, rng)
    }

    fn update(&mut self, batch: &Batch, _rng: &mut ChaCha8Rng) -> Result<Vec<(&'static str, f64)>> {
        self.update_batch(batch)
    }

    fn save_model(&self, dir: &Path) -> Result<()> {
        save_varmap(&self.actor_vm, &dir.join("actor.safetensors"))?;
        save_varmap(&self.critic_vm, &dir.join("critic.safetensors"))?;
        save_varmap(&self.actor_t_vm, &dir.join("actor_target.safetensors"))?;
        save_varmap(&self.critic_t_vm, &dir.join("critic_target.safetensors"))?;
        let mut opt: HashMap<String, Tensor> = HashMap::new();
        opt.extend(self.actor_opt.state_tensors("actor_opt.")?);
        opt.extend(self.critic_opt.state_tensors("critic_opt.")?);
        save_tensors(&dir.join("optimizer.safetensors"), &opt)?;
        let m = ModelFile {
            algo: "ddpg".into(),
            config: self.config.clone(),
            observation_space: self.obs_space.clone(),
            action_space: self.action_space.clone(),
        };
        write_json(&dir.join("config.json"), &m)
    }

    fn load_model(&mut self, dir: &Path) -> Result<()> {
        let m: ModelFile = read_json(&dir.join("config.json"))?;
        if m.algo != "ddpg"
            || m.action_space != self.action_space
            || m.config.net_arch != self.config.net_arch
        {
            return Err(Error::BadCheckpoint {
                path: dir.into(),
                reason: "model does not match this DDPG".into(),
            });
        }
        load_varmap(&self.actor_vm, &dir.join("actor.safetensors"))?;
        load_varmap(&self.critic_vm, &dir.join("critic.safetensors"))?;
        load_varmap(&self.actor_t_vm, &dir.join("actor_target.safetensors"))?;
        load_varmap(&self.critic_t_vm, &dir.join("critic_target.safetensors"))?;
        let opt = load_tensors(&dir.join("optimizer.safetensors"), &Device::Cpu)?;
        self.actor_opt.load_state_tensors("actor_opt.", &opt)?;
        self.critic_opt.load_state_tensors("critic_opt.", &opt)?;
        Ok(())
    }
}

/// DDPG: networks plus the training loop state.
#[derive(Debug)]
pub struct Ddpg {
    /// Networks, optimisers and update.
    pub nets: DdpgNets,
    /// The training loop's state.
    pub trainer: OffPolicyTrainer,
    predict_rng: RefCell<ChaCha8Rng>,
}

impl Ddpg {
    /// A new agent for the given spaces on `device`, seeded by `config.seed`.
    pub fn new(
        config: DdpgConfig,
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
        let nets = DdpgNets::new(config, obs_space, action_space, device)?;
        let trainer = OffPolicyTrainer::new(loop_cfg, obs_space.dim(), action_space.dim())?;
        Ok(Self {
            nets,
            trainer,
            predict_rng,
        })
    }

    /// Trains until `total_steps` environment steps since the start of training, or a callback
    /// stops it. Returns the steps taken.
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
    /// ([`veer_rl::OffPolicyTrainer::learn_vec`]). Returns the steps taken.
    pub fn learn_vec<E: Environment>(
        &mut self,
        envs: &mut [E],
        total_steps: u64,
        callbacks: &mut [&mut dyn Callback],
    ) -> Result<u64> {
        self.trainer
            .learn_vec(&mut self.nets, envs, total_steps, callbacks)
    }

    /// [`Ddpg::learn_vec`] with DAgger (`config.demo.dagger_every`, see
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

    /// The action for `obs` in the environment's units: the actor's output when
    /// `deterministic`, else with exploration noise.
    pub fn act(&self, obs: &[f32], deterministic: bool) -> Result<Vec<f32>> {
        let mut rng = self.predict_rng.borrow_mut();
        self.nets.act(obs, deterministic, &mut rng)
    }

    /// Saves model and training state (without the replay buffer) into `dir`.
    pub fn save(&self, dir: impl AsRef<Path>) -> Result<()> {
        self.save_checkpoint(dir, false)
    }

    /// Saves a full checkpoint into `dir`, with the replay buffer if `with_buffer`.
    pub fn save_checkpoint(&self, dir: impl AsRef<Path>, with_buffer: bool) -> Result<()> {
        self.trainer
            .save_checkpoint(&self.nets, dir.as_ref(), with_buffer)
    }

    /// Loads an agent saved with [`Ddpg::save`] or [`Ddpg::save_checkpoint`] onto `device`.
    pub fn load(dir: impl AsRef<Path>, device: &Device) -> Result<Self> {
        let dir = dir.as_ref();
        veer_rl::checkpoint::verify_manifest(dir)?;
        let m: ModelFile = read_json(&dir.join("agent").join("config.json"))?;
        let mut d = Self::new(m.config, &m.observation_space, &m.action_space, device)?;
        d.trainer = OffPolicyTrainer::load_checkpoint_with_dims(
            &mut d.nets,
            dir,
            m.observation_space.dim(),
            m.action_space.dim(),
        )?;
        Ok(d)
    }
}

impl Policy for Ddpg {
    fn act(&self, obs: &[f32], deterministic: bool, rng: &mut ChaCha8Rng) -> Result<Vec<f32>> {
        self.nets.act(obs, deterministic, rng)
    }
}
