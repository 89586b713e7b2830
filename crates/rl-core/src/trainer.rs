//! The off-policy training loop shared by SAC and DDPG (Stable-Baselines3's
//! `OffPolicyAlgorithm`), with exact checkpoint and resume.

use std::path::Path;
use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::callback::{Callback, Control, EpisodeEnd, StepInfo};
use crate::checkpoint::{read_json, verify_manifest, write_atomic, write_json, write_manifest};
use crate::{Batch, Environment, Error, Policy, ReplayBuffer, Result};

/// A seeded generator for the named sub-stream `stream` of the master `seed` (ChaCha8 streams).
pub fn rng_stream(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream);
    r
}

/// Sub-stream ids of the master seed.
pub mod streams {
    /// Weight initialisation.
    pub const INIT: u64 = 0;
    /// Action selection (random warm-up actions, exploration noise, policy samples).
    pub const ACTION: u64 = 1;
    /// Minibatch sampling.
    pub const BATCH: u64 = 2;
    /// Noise inside the update (the policy's reparameterisation samples).
    pub const UPDATE: u64 = 3;
}

/// SplitMix64 of `x`: the reset seed of episode `i` is `splitmix64(seed ^ splitmix64(i))`.
pub fn splitmix64(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = x;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// An algorithm the [`OffPolicyTrainer`] can drive.
pub trait OffPolicyAgent: Policy {
    /// An exploratory action for `obs`, scaled to `[-1, 1]` (the trainer maps it onto the action
    /// space and stores the scaled action in the buffer).
    fn explore(&self, obs: &[f32], rng: &mut ChaCha8Rng) -> Result<Vec<f32>>;

    /// One gradient step on `batch`; returns named metrics (cleanrl names).
    fn update(&mut self, batch: &Batch, rng: &mut ChaCha8Rng) -> Result<Vec<(&'static str, f64)>>;

    /// Writes weights, optimiser state and config into the directory `dir` (which exists).
    fn save_model(&self, dir: &Path) -> Result<()>;

    /// Reads what [`OffPolicyAgent::save_model`] wrote.
    fn load_model(&mut self, dir: &Path) -> Result<()>;
}

/// When and how much the loop trains.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoopConfig {
    /// Master seed.
    pub seed: u64,
    /// Steps of uniform random actions before learning (and before any update).
    pub learning_starts: u64,
    /// Minibatch size.
    pub batch_size: usize,
    /// Iterations between training rounds; an iteration steps every copy once (one step with
    /// one copy), as Stable-Baselines3 counts `train_freq` for vectorised environments.
    pub train_freq: u64,
    /// Gradient steps per training round.
    pub gradient_steps: u64,
    /// Copies of the environment stepped per iteration ([`OffPolicyTrainer::learn_vec`]).
    /// The update-to-data ratio is `gradient_steps / (train_freq * n_envs)`. Default 1.
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub n_envs: usize,
    /// Replay buffer capacity (transitions).
    pub buffer_size: usize,
    /// Metrics of the update are reported every this many updates.
    pub log_interval_updates: u64,
    /// With demonstrations ([`OffPolicyTrainer::collect_demonstrations`]): the share of each
    /// minibatch drawn from them (DDPGfD), or `None` to draw from both buffers as one. Default
    /// `None`.
    #[serde(default)]
    pub demo_batch_share: Option<f64>,
    /// DAgger (Ross et al. 2011) on top of the demonstrations: every this many iterations, each
    /// copy's state is also handed to the teacher, whose transition from it (taken on a clone of
    /// the environment) joins the demonstrations, so that they cover the states the learner
    /// visits, not only the teacher's own ([`OffPolicyTrainer::learn_vec_taught`]). 0 (the
    /// default) turns it off.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub dagger_every: u64,
    /// Every minibatch's rewards are multiplied by this before an update (the replay buffer,
    /// the demonstrations and the reported returns keep the environment's), so that the
    /// critics' targets sit near unit scale. Default 1 (unchanged).
    #[serde(default = "unit", skip_serializing_if = "is_unit")]
    pub reward_scale: f64,
}

impl LoopConfig {
    /// Gradient steps the loop has taken after `num_timesteps` environment steps: `gradient_steps`
    /// after every `train_freq`-th iteration once `num_timesteps > learning_starts`.
    pub fn updates_after(&self, num_timesteps: u64) -> u64 {
        let iterations = num_timesteps / self.n_envs.max(1) as u64;
        let before = self.learning_starts / self.n_envs.max(1) as u64;
        if num_timesteps <= self.learning_starts {
            return 0;
        }
        (iterations / self.train_freq).saturating_sub(before / self.train_freq)
            * self.gradient_steps
    }

    /// Gradient steps per environment step: `gradient_steps / (train_freq * n_envs)`.
    pub fn update_to_data_ratio(&self) -> f64 {
        self.gradient_steps as f64 / (self.train_freq as f64 * self.n_envs.max(1) as f64)
    }
}

fn one() -> usize {
    1
}

fn is_one(n: &usize) -> bool {
    *n == 1
}

fn is_zero(n: &u64) -> bool {
    *n == 0
}

fn unit() -> f64 {
    1.0
}

fn is_unit(x: &f64) -> bool {
    *x == 1.0
}

/// One copy's episode under way, as a resumed run needs it.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct CopyEpisode {
    /// True while an episode is under way.
    pub in_episode: bool,
    /// The reset seed of the current episode.
    pub episode_seed: u64,
    /// The actions applied so far in the current episode (environment units, flattened), replayed
    /// on resume to bring the environment back to its state.
    pub episode_actions: Vec<f32>,
    /// Return so far in the current episode (stored as its bit pattern: JSON text would not
    /// always give back the same last bit, and a resumed run must be bit-identical).
    #[serde(with = "f64_bits")]
    pub episode_return: f64,
    /// Steps so far in the current episode.
    pub episode_length: u64,
}

/// Everything besides weights, optimiser state and buffer that a resumed run needs to continue
/// bit-identically.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(from = "TrainStateFile", into = "TrainStateFile")]
pub struct TrainState {
    /// Environment steps taken.
    pub num_timesteps: u64,
    /// Gradient steps taken.
    pub num_updates: u64,
    /// Episodes finished.
    pub num_episodes: u64,
    /// Action-selection stream.
    pub rng_action: ChaCha8Rng,
    /// Minibatch stream.
    pub rng_batch: ChaCha8Rng,
    /// Update-noise stream.
    pub rng_update: ChaCha8Rng,
    /// Each copy's episode under way (one per copy, at least one).
    pub copies: Vec<CopyEpisode>,
}

/// [`TrainState`] as `trainer.json` holds it: copy 0's episode at the top level (the layout of
/// a one-copy run), the other copies' in `more_copies`.
#[derive(Clone, Serialize, Deserialize)]
struct TrainStateFile {
    num_timesteps: u64,
    num_updates: u64,
    num_episodes: u64,
    rng_action: ChaCha8Rng,
    rng_batch: ChaCha8Rng,
    rng_update: ChaCha8Rng,
    in_episode: bool,
    episode_seed: u64,
    episode_actions: Vec<f32>,
    #[serde(with = "f64_bits")]
    episode_return: f64,
    episode_length: u64,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    more_copies: Vec<CopyEpisode>,
}

impl From<TrainStateFile> for TrainState {
    fn from(f: TrainStateFile) -> Self {
        let first = CopyEpisode {
            in_episode: f.in_episode,
            episode_seed: f.episode_seed,
            episode_actions: f.episode_actions,
            episode_return: f.episode_return,
            episode_length: f.episode_length,
        };
        TrainState {
            num_timesteps: f.num_timesteps,
            num_updates: f.num_updates,
            num_episodes: f.num_episodes,
            rng_action: f.rng_action,
            rng_batch: f.rng_batch,
            rng_update: f.rng_update,
            copies: std::iter::once(first).chain(f.more_copies).collect(),
        }
    }
}

impl From<TrainState> for TrainStateFile {
    fn from(s: TrainState) -> Self {
        let mut copies = s.copies.into_iter();
        let first = copies.next().unwrap_or_default();
        TrainStateFile {
            num_timesteps: s.num_timesteps,
            num_updates: s.num_updates,
            num_episodes: s.num_episodes,
            rng_action: s.rng_action,
            rng_batch: s.rng_batch,
            rng_update: s.rng_update,
            in_episode: first.in_episode,
            episode_seed: first.episode_seed,
            episode_actions: first.episode_actions,
            episode_return: first.episode_return,
            episode_length: first.episode_length,
            more_copies: copies.collect(),
        }
    }
}

/// Serialises an `f64` as its IEEE-754 bit pattern (`u64`), exactly.
mod f64_bits {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_u64(v.to_bits())
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        u64::deserialize(d).map(f64::from_bits)
    }
}

impl TrainState {
    /// The state at the start of training with `seed`, for `n_envs` copies (at least one).
    pub fn new(seed: u64, n_envs: usize) -> Self {
        Self {
            num_timesteps: 0,
            num_updates: 0,
            num_episodes: 0,
            rng_action: rng_stream(seed, streams::ACTION),
            rng_batch: rng_stream(seed, streams::BATCH),
            rng_update: rng_stream(seed, streams::UPDATE),
            copies: vec![CopyEpisode::default(); n_envs.max(1)],
        }
    }
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct TrainerFile {
    config: LoopConfig,
    state: TrainState,
    has_buffer: bool,
    #[serde(default)]
    has_demos: bool,
}

/// A demonstrator: writes the action for the environment's state (its observation given) into
/// the last argument, in the environment's units.
pub type Teacher<'a, E> = dyn FnMut(&mut E, &[f32], &mut [f32]) -> Result<()> + 'a;

/// One step of `teacher` from `env`'s state (observation `obs`): its action, clipped to the
/// action space, is applied and the transition (action scaled to `[-1, 1]`) pushed to `demos`.
fn teacher_step<E: Environment>(
    env: &mut E,
    obs: &[f32],
    teacher: &mut Teacher<'_, E>,
    demos: &mut ReplayBuffer,
) -> Result<crate::Step> {
    let act_space = env.action_space().clone();
    let mut a_env = vec![0.0f32; act_space.dim()];
    let mut a_scaled = a_env.clone();
    teacher(env, obs, &mut a_env)?;
    act_space.scale_into(&a_env, &mut a_scaled);
    a_scaled.iter_mut().for_each(|x| *x = x.clamp(-1.0, 1.0));
    act_space.unscale_into(&a_scaled, &mut a_env);
    let step = env.step(&a_env).map_err(Error::environment)?;
    demos.push(
        obs,
        &a_scaled,
        step.reward as f32,
        &step.obs,
        step.terminated,
    )?;
    Ok(step)
}

/// Labels a copy's state for DAgger: adds the teacher's transition from the environment's
/// state (its observation given) to the demonstrations, leaving the environment as it was.
type Labeller<'a, E> = dyn FnMut(&E, &[f32], &mut ReplayBuffer) -> Result<()> + 'a;

/// The file of the demonstrations in a checkpoint.
const DEMOS_BIN: &str = "demos.bin";

/// The file of a checkpoint (or saved model) that holds the trainer's state; a folder with it
/// is a checkpoint.
pub const TRAINER_JSON: &str = "trainer.json";

/// The files a checkpoint's trainer writes at its top level (extras may not take these names).
const TRAINER_FILES: [&str; 5] = [
    TRAINER_JSON,
    "replay.bin",
    DEMOS_BIN,
    "agent",
    crate::checkpoint::MANIFEST,
];

/// What [`OffPolicyTrainer::collect_demonstrations`] gathered.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DemoSummary {
    /// Episodes run.
    pub episodes: usize,
    /// Transitions kept.
    pub transitions: usize,
    /// Episodes that ended by termination (not by the time limit).
    pub terminated: usize,
    /// Mean undiscounted return per episode.
    pub mean_return: f64,
}

/// The reset seed of demonstration episode `i` of a run with master `seed`: apart from the
/// training episodes' seeds (and from small evaluation seeds) with overwhelming probability.
pub fn demo_episode_seed(seed: u64, i: u64) -> u64 {
    splitmix64(splitmix64(seed ^ 0xDE30_57A7_10A5_0000) ^ splitmix64(i))
}

/// The off-policy loop: collects transitions into a [`ReplayBuffer`], trains the agent, calls
/// the callbacks, and checkpoints or resumes exactly.
///
/// Order per iteration (Stable-Baselines3), over [`LoopConfig::n_envs`] copies: each copy acts
/// (uniform random before `learning_starts`), steps and stores `(obs, scaled action, reward,
/// next_obs, terminated)`; when `num_timesteps > learning_starts` and the iteration count is a
/// multiple of `train_freq`, `gradient_steps` updates follow; then the callbacks run. With one
/// copy an iteration is one environment step.
#[derive(Debug, Clone)]
pub struct OffPolicyTrainer {
    /// Loop settings.
    pub config: LoopConfig,
    /// The replay buffer.
    pub buffer: ReplayBuffer,
    /// Counters and random streams.
    pub state: TrainState,
    /// Transitions of a teacher, kept apart from `buffer` and never overwritten.
    pub demos: Option<ReplayBuffer>,
    batch: Batch,
}

/// What callbacks can do with the run: read the policy, save checkpoints.
pub struct TrainerView<'a> {
    agent: &'a dyn OffPolicyAgent,
    trainer: &'a OffPolicyTrainer,
}

impl TrainerView<'_> {
    /// The policy being trained.
    pub fn policy(&self) -> &dyn Policy {
        self.agent
    }

    /// Writes a checkpoint into `dir` (see [`OffPolicyTrainer::save_checkpoint`]).
    pub fn save_checkpoint(&self, dir: &Path, with_buffer: bool) -> Result<()> {
        self.trainer.save_checkpoint(self.agent, dir, with_buffer)
    }

    /// Writes a checkpoint into `dir` with extra files (name, contents) of the caller's, under
    /// the checkpoint's checksums (see [`OffPolicyTrainer::save_checkpoint_with`]).
    pub fn save_checkpoint_with(
        &self,
        dir: &Path,
        with_buffer: bool,
        extras: &[(&str, &[u8])],
    ) -> Result<()> {
        self.trainer
            .save_checkpoint_with(self.agent, dir, with_buffer, extras)
    }

    /// Counters and random streams.
    pub fn state(&self) -> &TrainState {
        &self.trainer.state
    }
}

impl OffPolicyTrainer {
    /// A trainer for observations of `obs_dim` and actions of `act_dim`.
    pub fn new(config: LoopConfig, obs_dim: usize, act_dim: usize) -> Result<Self> {
        if config.batch_size == 0 || config.train_freq == 0 || config.n_envs == 0 {
            return Err(Error::InvalidConfig {
                field: "batch_size/train_freq/n_envs",
                reason: "must be at least 1".into(),
            });
        }
        if !(config.reward_scale > 0.0 && config.reward_scale.is_finite()) {
            return Err(Error::InvalidConfig {
                field: "reward_scale",
                reason: format!("{} is not a positive finite number", config.reward_scale),
            });
        }
        let buffer = ReplayBuffer::new(obs_dim, act_dim, config.buffer_size)?;
        let state = TrainState::new(config.seed, config.n_envs);
        Ok(Self {
            config,
            buffer,
            state,
            demos: None,
            batch: Batch::default(),
        })
    }

    /// Writes a checkpoint into the directory `dir`: the agent's files under `dir/agent/`,
    /// `dir/trainer.json` (loop config, counters, random-stream states, the current episode's
    /// seed and actions), with `with_buffer` `dir/replay.bin`, and last the
    /// [`MANIFEST`](crate::checkpoint::MANIFEST) of every file's size and CRC-32, which loading
    /// checks. The checkpoint is built in `dir.tmp` and renamed into place, so `dir` always
    /// holds a complete checkpoint.
    pub fn save_checkpoint(
        &self,
        agent: &dyn OffPolicyAgent,
        dir: &Path,
        with_buffer: bool,
    ) -> Result<()> {
        self.save_checkpoint_with(agent, dir, with_buffer, &[])
    }

    /// [`OffPolicyTrainer::save_checkpoint`] with extra files of the caller's (name in `dir`,
    /// contents), written before the manifest so that loading checks them too.
    pub fn save_checkpoint_with(
        &self,
        agent: &dyn OffPolicyAgent,
        dir: &Path,
        with_buffer: bool,
        extras: &[(&str, &[u8])],
    ) -> Result<()> {
        let mut tmp_name = dir
            .file_name()
            .map(|n| n.to_os_string())
            .unwrap_or_default();
        tmp_name.push(".tmp");
        let tmp = dir.with_file_name(tmp_name);
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp).map_err(|e| Error::io(&tmp, e))?;
        }
        let agent_dir = tmp.join("agent");
        std::fs::create_dir_all(&agent_dir).map_err(|e| Error::io(&agent_dir, e))?;
        agent.save_model(&agent_dir)?;
        let demos = self.demos.as_ref().filter(|_| with_buffer);
        if with_buffer {
            self.buffer.save(tmp.join("replay.bin"))?;
        }
        if let Some(d) = demos {
            d.save(tmp.join(DEMOS_BIN))?;
        }
        let file = TrainerFile {
            config: self.config.clone(),
            state: self.state.clone(),
            has_buffer: with_buffer,
            has_demos: demos.is_some(),
        };
        write_json(&tmp.join(TRAINER_JSON), &file)?;
        for (name, bytes) in extras {
            if name.is_empty() || name.contains(['/', '\\']) || TRAINER_FILES.contains(name) {
                return Err(Error::InvalidConfig {
                    field: "checkpoint extra file",
                    reason: format!("{name:?} is not a free file name in a checkpoint"),
                });
            }
            write_atomic(&tmp.join(name), |w| w.write_all(bytes))?;
        }
        write_manifest(&tmp)?;
        if dir.exists() {
            let mut old_name = dir
                .file_name()
                .map(|n| n.to_os_string())
                .unwrap_or_default();
            old_name.push(".old");
            let old = dir.with_file_name(old_name);
            if old.exists() {
                std::fs::remove_dir_all(&old).map_err(|e| Error::io(&old, e))?;
            }
            std::fs::rename(dir, &old).map_err(|e| Error::io(dir, e))?;
            std::fs::rename(&tmp, dir).map_err(|e| Error::io(dir, e))?;
            std::fs::remove_dir_all(&old).map_err(|e| Error::io(&old, e))?;
        } else {
            std::fs::rename(&tmp, dir).map_err(|e| Error::io(dir, e))?;
        }
        Ok(())
    }

    /// Restores a checkpoint written by [`OffPolicyTrainer::save_checkpoint`] into `agent` and
    /// returns the trainer. Without a saved buffer the run continues with an empty buffer (not
    /// bit-identical to an uninterrupted run).
    pub fn load_checkpoint(agent: &mut dyn OffPolicyAgent, dir: &Path) -> Result<Self> {
        verify_manifest(dir)?;
        agent.load_model(&dir.join("agent"))?;
        let file: TrainerFile = read_json(&dir.join(TRAINER_JSON))?;
        let buffer = if file.has_buffer {
            let b = ReplayBuffer::load(dir.join("replay.bin"))?;
            if b.capacity() != file.config.buffer_size {
                return Err(Error::BadCheckpoint {
                    path: dir.into(),
                    reason: "buffer capacity differs from config".into(),
                });
            }
            b
        } else {
            // Dimensions are only known to the agent; keep them from an empty probe.
            return Err(Error::BadCheckpoint {
                path: dir.into(),
                reason: "checkpoint has no replay buffer; use load_checkpoint_with_dims".into(),
            });
        };
        let demos = Self::load_demos(dir, &file, &buffer)?;
        let trainer = Self {
            config: file.config,
            buffer,
            state: file.state,
            demos,
            batch: Batch::default(),
        };
        trainer.check_counters(dir, true)?;
        Ok(trainer)
    }

    /// The counters agree with each other and with the buffer: `num_updates` is what the loop
    /// takes in `num_timesteps` steps, the buffer holds the last `num_timesteps` transitions (up
    /// to its capacity), each copy's current episode's actions fill its steps.
    fn check_counters(&self, dir: &Path, with_buffer: bool) -> Result<()> {
        let (c, s) = (&self.config, &self.state);
        let bad = |reason: String| {
            Err(Error::BadCheckpoint {
                path: dir.join(TRAINER_JSON),
                reason,
            })
        };
        let n = s.num_timesteps;
        let copies = c.n_envs as u64;
        if s.copies.len() != c.n_envs {
            return bad(format!(
                "{} copies' episodes for n_envs {}",
                s.copies.len(),
                c.n_envs
            ));
        }
        if !n.is_multiple_of(copies) {
            return bad(format!(
                "num_timesteps {n} is not a whole number of iterations of {copies} copies"
            ));
        }
        let updates = c.updates_after(n);
        if s.num_updates != updates {
            return bad(format!(
                "num_updates {} does not follow from num_timesteps {n} (expected {updates})",
                s.num_updates
            ));
        }
        let held = n.min(self.buffer.capacity() as u64);
        if with_buffer && self.buffer.len() as u64 != held {
            return bad(format!(
                "num_timesteps {n} but the replay buffer holds {} transitions (expected {held})",
                self.buffer.len()
            ));
        }
        let act = self.buffer.act_dim() as u64;
        for (i, e) in s.copies.iter().enumerate() {
            if e.in_episode && e.episode_actions.len() as u64 != e.episode_length * act {
                return bad(format!(
                    "copy {i}'s episode has {} steps but {} action values",
                    e.episode_length,
                    e.episode_actions.len()
                ));
            }
            if e.episode_length > n / copies {
                return bad(format!(
                    "copy {i}'s episode_length {} exceeds its {} steps",
                    e.episode_length,
                    n / copies
                ));
            }
        }
        Ok(())
    }

    /// The checkpoint's demonstrations, if it has any (of the replay buffer's dimensions).
    fn load_demos(
        dir: &Path,
        file: &TrainerFile,
        buffer: &ReplayBuffer,
    ) -> Result<Option<ReplayBuffer>> {
        if !file.has_demos {
            return Ok(None);
        }
        let d = ReplayBuffer::load(dir.join(DEMOS_BIN))?;
        if d.obs_dim() != buffer.obs_dim() || d.act_dim() != buffer.act_dim() {
            return Err(Error::BadCheckpoint {
                path: dir.into(),
                reason: "demonstrations differ in dimensions from the replay buffer".into(),
            });
        }
        Ok(Some(d))
    }

    /// Like [`OffPolicyTrainer::load_checkpoint`], but accepts a checkpoint without a buffer,
    /// starting from an empty one of the given dimensions.
    pub fn load_checkpoint_with_dims(
        agent: &mut dyn OffPolicyAgent,
        dir: &Path,
        obs_dim: usize,
        act_dim: usize,
    ) -> Result<Self> {
        verify_manifest(dir)?;
        let file: TrainerFile = read_json(&dir.join(TRAINER_JSON))?;
        if file.has_buffer {
            return Self::load_checkpoint(agent, dir);
        }
        agent.load_model(&dir.join("agent"))?;
        let buffer = ReplayBuffer::new(obs_dim, act_dim, file.config.buffer_size)?;
        let trainer = Self {
            config: file.config,
            buffer,
            state: file.state,
            demos: None,
            batch: Batch::default(),
        };
        trainer.check_counters(dir, false)?;
        Ok(trainer)
    }

    /// The environment's spaces have the buffer's dimensions.
    fn check_spaces<E: Environment>(&self, env: &E) -> Result<()> {
        let (o, a) = (env.observation_space().dim(), env.action_space().dim());
        if o != self.buffer.obs_dim() || a != self.buffer.act_dim() {
            return Err(Error::DimensionMismatch {
                what: "environment spaces vs agent",
                expected: self.buffer.obs_dim() + self.buffer.act_dim(),
                got: o + a,
            });
        }
        Ok(())
    }

    /// Runs `episodes` episodes of `teacher` on `env` (episode `i` reset with
    /// [`demo_episode_seed`]) and keeps their transitions as the demonstrations, which every
    /// minibatch then draws from (see [`LoopConfig::demo_batch_share`]). `teacher` writes the
    /// action for the environment's current state, in the environment's units, into its last
    /// argument; the stored action is scaled to `[-1, 1]` as the agent's are. The training
    /// counters and streams are untouched: demonstrations are not training steps.
    pub fn collect_demonstrations<E: Environment>(
        &mut self,
        env: &mut E,
        episodes: usize,
        teacher: &mut Teacher<'_, E>,
    ) -> Result<DemoSummary> {
        self.check_spaces(env)?;
        let (obs_dim, act_dim) = (self.buffer.obs_dim(), self.buffer.act_dim());
        let mut demos = ReplayBuffer::new(obs_dim, act_dim, usize::MAX)?;
        let mut summary = DemoSummary {
            episodes,
            transitions: 0,
            terminated: 0,
            mean_return: 0.0,
        };
        for i in 0..episodes {
            let mut obs = env
                .reset(Some(demo_episode_seed(self.config.seed, i as u64)))
                .map_err(Error::environment)?;
            loop {
                let step = teacher_step(env, &obs, teacher, &mut demos)?;
                summary.mean_return += step.reward / episodes as f64;
                if step.done() {
                    summary.terminated += usize::from(step.terminated);
                    break;
                }
                obs = step.obs;
            }
        }
        summary.transitions = demos.len();
        self.demos = Some(demos);
        Ok(summary)
    }

    /// Starts copy `i`'s next episode on `env`. Its reset seed is `splitmix64(seed ^
    /// splitmix64(k))` with `k` the episodes started before it (finished ones plus the other
    /// copies' under way), so with one copy episode `k` is the `k`-th of the run.
    fn start_episode<E: Environment>(&mut self, i: usize, env: &mut E) -> Result<Vec<f32>> {
        let s = &mut self.state;
        let under_way = s.copies.iter().filter(|c| c.in_episode).count() as u64;
        let seed = splitmix64(self.config.seed ^ splitmix64(s.num_episodes + under_way));
        let c = &mut s.copies[i];
        c.episode_seed = seed;
        c.in_episode = true;
        c.episode_actions.clear();
        c.episode_return = 0.0;
        c.episode_length = 0;
        env.reset(Some(seed)).map_err(Error::environment)
    }

    /// Brings `env` back to copy `i`'s current episode by resetting with its seed and replaying
    /// its actions; returns the current observation.
    fn replay_episode<E: Environment>(&mut self, i: usize, env: &mut E) -> Result<Vec<f32>> {
        let act_dim = env.action_space().dim();
        let c = &self.state.copies[i];
        let mut obs = env
            .reset(Some(c.episode_seed))
            .map_err(Error::environment)?;
        if act_dim == 0 || !c.episode_actions.len().is_multiple_of(act_dim) {
            return Err(Error::BadCheckpoint {
                path: TRAINER_JSON.into(),
                reason: format!("copy {i}'s episode actions do not match the action space"),
            });
        }
        for a in c.episode_actions.chunks(act_dim) {
            let s = env.step(a).map_err(Error::environment)?;
            if s.done() {
                return Err(Error::BadCheckpoint {
                    path: TRAINER_JSON.into(),
                    reason: "replayed episode ended early: environment not deterministic".into(),
                });
            }
            obs = s.obs;
        }
        Ok(obs)
    }

    /// Trains on one environment until `num_timesteps == total_steps` (counted from the start of
    /// training, so a resumed run given the same total stops at the same step), or a callback
    /// stops it. Returns the number of environment steps taken in this call. The same as
    /// [`OffPolicyTrainer::learn_vec`] with one copy.
    pub fn learn<E: Environment, A: OffPolicyAgent>(
        &mut self,
        agent: &mut A,
        env: &mut E,
        total_steps: u64,
        callbacks: &mut [&mut dyn Callback],
    ) -> Result<u64> {
        self.learn_vec(agent, std::slice::from_mut(env), total_steps, callbacks)
    }

    /// Trains on `envs`, [`LoopConfig::n_envs`] copies of one environment, until `num_timesteps`
    /// reaches `total_steps` or a callback stops it (Stable-Baselines3's off-policy loop on a
    /// vectorised environment). Each iteration picks every copy's action (in copy order, from
    /// the action stream), steps each copy, stores their transitions in copy order, counts
    /// `n_envs` steps, takes `gradient_steps` updates after every `train_freq`-th iteration once
    /// `num_timesteps > learning_starts`, starts the next episode of every copy that ended, and
    /// calls the callbacks once. A run stops at the first whole iteration at or past
    /// `total_steps`. Returns the environment steps taken in this call.
    pub fn learn_vec<E: Environment, A: OffPolicyAgent>(
        &mut self,
        agent: &mut A,
        envs: &mut [E],
        total_steps: u64,
        callbacks: &mut [&mut dyn Callback],
    ) -> Result<u64> {
        if self.config.dagger_every > 0 {
            return Err(Error::InvalidConfig {
                field: "dagger_every",
                reason: "DAgger needs a teacher: train with learn_vec_taught".into(),
            });
        }
        self.run(agent, envs, total_steps, callbacks, None)
    }

    /// [`OffPolicyTrainer::learn_vec`] with DAgger ([`LoopConfig::dagger_every`]): every
    /// `dagger_every`-th iteration, before each copy acts, a clone of its environment takes
    /// `teacher`'s action and that transition is added to the demonstrations (which must have
    /// been collected). The clone draws on no training stream, so the run stays reproducible
    /// and resumes exactly (the grown demonstrations are in every checkpoint with a buffer).
    /// With `dagger_every = 0` it is `learn_vec`.
    pub fn learn_vec_taught<E: Environment + Clone, A: OffPolicyAgent>(
        &mut self,
        agent: &mut A,
        envs: &mut [E],
        total_steps: u64,
        callbacks: &mut [&mut dyn Callback],
        teacher: &mut Teacher<'_, E>,
    ) -> Result<u64> {
        if self.config.dagger_every > 0 && self.demos.is_none() {
            return Err(Error::InvalidConfig {
                field: "dagger_every",
                reason: "DAgger adds to the demonstrations: collect them first".into(),
            });
        }
        let mut label = |env: &E, obs: &[f32], demos: &mut ReplayBuffer| -> Result<()> {
            teacher_step(&mut env.clone(), obs, teacher, demos).map(|_| ())
        };
        self.run(agent, envs, total_steps, callbacks, Some(&mut label))
    }

    /// The loop of [`OffPolicyTrainer::learn_vec`], labelling states with `label` when
    /// [`LoopConfig::dagger_every`] says so.
    fn run<E: Environment, A: OffPolicyAgent>(
        &mut self,
        agent: &mut A,
        envs: &mut [E],
        total_steps: u64,
        callbacks: &mut [&mut dyn Callback],
        mut label: Option<&mut Labeller<'_, E>>,
    ) -> Result<u64> {
        let n = envs.len();
        if n != self.config.n_envs || self.state.copies.len() != n {
            return Err(Error::InvalidConfig {
                field: "n_envs",
                reason: format!(
                    "the loop is configured for {} copies but was given {n} environments",
                    self.config.n_envs
                ),
            });
        }
        for env in envs.iter() {
            self.check_spaces(env)?;
        }
        let act_space = envs[0].action_space().clone();
        let act_dim = act_space.dim();
        if !act_space.is_bounded() {
            return Err(Error::InvalidSpace {
                reason: "the action space must be bounded".into(),
            });
        }
        for cb in callbacks.iter_mut() {
            cb.on_training_start(&TrainerView {
                agent: &*agent,
                trainer: self,
            })?;
        }
        let start_step = self.state.num_timesteps;
        let mut obs = Vec::with_capacity(n);
        for (i, env) in envs.iter_mut().enumerate() {
            obs.push(if self.state.copies[i].in_episode {
                self.replay_episode(i, env)?
            } else {
                self.start_episode(i, env)?
            });
        }
        let mut a_env = vec![0.0f32; act_dim];
        let mut ended: Vec<EpisodeEnd> = Vec::new();
        let mut done = vec![false; n];
        let mut sps_t0 = Instant::now();
        let mut sps_steps = 0u64;
        let mut stopped = false;
        while self.state.num_timesteps < total_steps && !stopped {
            let warm_up = self.state.num_timesteps < self.config.learning_starts;
            let teach = self.config.dagger_every > 0
                && (self.state.num_timesteps / n as u64).is_multiple_of(self.config.dagger_every);
            ended.clear();
            for (i, env) in envs.iter_mut().enumerate() {
                if teach && let (Some(label), Some(demos)) = (label.as_mut(), self.demos.as_mut()) {
                    label(env, &obs[i], demos)?;
                }
                let a_scaled: Vec<f32> = if warm_up {
                    (0..act_dim)
                        .map(|_| self.state.rng_action.random_range(-1.0f32..=1.0))
                        .collect()
                } else {
                    agent.explore(&obs[i], &mut self.state.rng_action)?
                };
                if let Some(index) = a_scaled.iter().position(|x| !x.is_finite()) {
                    return Err(Error::Diverged {
                        step: self.state.num_timesteps,
                        index,
                    });
                }
                act_space.unscale_into(&a_scaled, &mut a_env);
                let step = env.step(&a_env).map_err(Error::environment)?;
                self.buffer.push(
                    &obs[i],
                    &a_scaled,
                    step.reward as f32,
                    &step.obs,
                    step.terminated,
                )?;
                let c = &mut self.state.copies[i];
                c.episode_return += step.reward;
                c.episode_length += 1;
                c.episode_actions.extend_from_slice(&a_env);
                done[i] = step.done();
                if done[i] {
                    c.in_episode = false;
                    ended.push(EpisodeEnd {
                        episode_return: c.episode_return,
                        length: c.episode_length,
                        terminated: step.terminated,
                        info: env.episode_info(),
                    });
                }
                obs[i] = step.obs;
            }
            self.state.num_timesteps += n as u64;
            self.state.num_episodes += ended.len() as u64;
            sps_steps += n as u64;

            let mut update_metrics: Option<Vec<(&'static str, f64)>> = None;
            let iteration = self.state.num_timesteps / n as u64;
            if self.state.num_timesteps > self.config.learning_starts
                && iteration.is_multiple_of(self.config.train_freq)
            {
                for _ in 0..self.config.gradient_steps {
                    match &self.demos {
                        Some(d) => self.buffer.sample_mixed_into(
                            d,
                            self.config.demo_batch_share,
                            self.config.batch_size,
                            &mut self.state.rng_batch,
                            &mut self.batch,
                        )?,
                        None => self.buffer.sample_into(
                            self.config.batch_size,
                            &mut self.state.rng_batch,
                            &mut self.batch,
                        )?,
                    }
                    if self.config.reward_scale != 1.0 {
                        let scale = self.config.reward_scale as f32;
                        self.batch.rewards.iter_mut().for_each(|r| *r *= scale);
                    }
                    let m = agent.update(&self.batch, &mut self.state.rng_update)?;
                    self.state.num_updates += 1;
                    if self.config.log_interval_updates > 0
                        && self
                            .state
                            .num_updates
                            .is_multiple_of(self.config.log_interval_updates)
                    {
                        let mut m = m;
                        let dt = sps_t0.elapsed().as_secs_f64();
                        m.push((
                            crate::metrics::names::SPS,
                            if dt > 0.0 { sps_steps as f64 / dt } else { 0.0 },
                        ));
                        sps_t0 = Instant::now();
                        sps_steps = 0;
                        update_metrics = Some(m);
                    }
                }
            }
            // Start the next episodes before the callbacks, so that a checkpoint taken by a
            // callback resumes into the same episodes.
            if self.state.num_timesteps < total_steps {
                for (i, env) in envs.iter_mut().enumerate() {
                    if done[i] {
                        obs[i] = self.start_episode(i, env)?;
                    }
                }
            }
            let info = StepInfo {
                num_timesteps: self.state.num_timesteps,
                new_timesteps: n as u64,
                num_updates: self.state.num_updates,
                num_episodes: self.state.num_episodes,
                episodes: &ended,
                update_metrics: update_metrics.as_deref(),
            };
            let view = TrainerView {
                agent: &*agent,
                trainer: self,
            };
            for cb in callbacks.iter_mut() {
                if cb.on_step(&info, &view)? == Control::Stop {
                    stopped = true;
                }
            }
        }
        let view = TrainerView {
            agent: &*agent,
            trainer: self,
        };
        for cb in callbacks.iter_mut() {
            cb.on_training_end(&view)?;
        }
        Ok(self.state.num_timesteps - start_step)
    }
}
