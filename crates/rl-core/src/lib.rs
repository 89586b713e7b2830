//! Shared reinforcement-learning pieces for veer: the [`Environment`] trait with Gymnasium
//! semantics and an environment checker ([`check_env`]), a classic [`Pendulum`], the
//! [`ReplayBuffer`], MLPs with seeded initialisation ([`Mlp`]) and their passes on host slices
//! with a hand-written backward ([`dense`]), Polyak updates
//! ([`soft_update`]), an [`Adam`] whose state can be checkpointed, evaluation ([`evaluate`]),
//! callbacks, metric sinks, atomic checkpoints, the off-policy training loop
//! ([`OffPolicyTrainer`]) that SAC and DDPG share (with a teacher's demonstrations, cloned, and
//! DAgger: [`DemoConfig`]), and a trained actor outside the learning stack
//! ([`policy::ActorPolicy`], with its ONNX export).
//!
//! Nothing here knows about robots; `veer-sac` and `veer-ddpg` train any [`Environment`].
//!
//! # Features
//! - `nn` (default): the neural-network half, on candle: [`Mlp`] and its host passes
//!   ([`dense`]), [`Adam`], [`soft_update`], [`DemoConfig::bc_loss`], the safetensors helpers
//!   of [`checkpoint`] and the re-exports of candle. Without it (`default-features = false`)
//!   the crate compiles no candle or gemm: what an environment needs
//!   ([`Environment`], [`BoxSpace`], [`Step`], [`InfoMap`], [`check_env`]), and the replay
//!   buffer, evaluation, callbacks, metric sinks, checkpoint folders and the training loop,
//!   which are generic over the agent, and [`policy`]: a trained actor read from its
//!   safetensors or ONNX file and run with no allocation per call, for a robot's control loop.
//! - `cuda`, `metal`: forwarded to candle (each implies `nn`). CPU needs no feature; the device
//!   is chosen at run time.
//!
//! # Reproducibility
//! One master seed is split into named ChaCha8 streams ([`rng_stream`], [`streams`]): weight
//! initialisation, actions, minibatches, update noise. The environment is reset with a seed
//! derived from the master seed and the episode index. A checkpoint holds weights, optimiser
//! moments, the buffer, the streams' states, the counters and the current episode's seed and
//! actions (replayed on resume), so a resumed run is bit-identical to an uninterrupted one on CPU.

mod buffer;
pub mod callback;
pub mod checkpoint;
pub mod demo;
#[cfg(feature = "nn")]
pub mod dense;
mod env;
mod error;
pub mod eval;
#[cfg(feature = "nn")]
mod fast;
#[cfg(feature = "nn")]
mod linear_op;
pub mod metrics;
#[cfg(feature = "nn")]
pub mod nn;
#[cfg(feature = "nn")]
mod optim;
mod pendulum;
pub mod policy;
mod pool;
#[cfg(feature = "nn")]
mod simd;
mod space;
pub mod team;
mod toy;
pub mod trainer;

pub use buffer::{Batch, ReplayBuffer};
pub use callback::{
    Callback, CheckpointCallback, Control, EpisodeEnd, EvalCallback, MetricsCallback, StepInfo,
    StopOnThreshold,
};
pub use demo::DemoConfig;
pub use env::{EnvCheckReport, Environment, InfoMap, Step, check_env};
pub use error::{Error, Result};
pub use eval::{EvalResult, Policy, evaluate, mean_std};
pub use metrics::{CsvSink, JsonlSink, MemorySink, MetricSink};
#[cfg(feature = "nn")]
pub use nn::{Activation, LinearLayer, Mlp, linear_init, paired_vars, soft_update};
#[cfg(feature = "nn")]
pub use optim::{Adam, AdamConfig};
pub use pendulum::{Pendulum, PendulumError};
pub use pool::join;
pub use space::BoxSpace;
pub use team::Team;
pub use toy::{ToyReach, ToyReachError};
pub use trainer::{
    CopyEpisode, DemoSummary, LoopConfig, OffPolicyAgent, OffPolicyTrainer, TRAINER_JSON, Teacher,
    TrainState, TrainerView, demo_episode_seed, rng_stream, streams,
};

static NUM_THREADS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// Sets the threads the networks' matrix products use on CPU (0, the default: the `VEER_THREADS`
/// environment variable if set, else every core). A product is split by rows over helper
/// threads, so results are the same bits at any count; one thread per training is what parallel
/// experiments want.
pub fn set_num_threads(threads: usize) {
    NUM_THREADS.store(threads, std::sync::atomic::Ordering::Relaxed);
}

/// The threads the networks' matrix products use (see [`set_num_threads`]).
pub fn num_threads() -> usize {
    match NUM_THREADS.load(std::sync::atomic::Ordering::Relaxed) {
        0 => default_threads(),
        n => n,
    }
}

/// The thread count `0` stands for: `VEER_THREADS` if set to a positive number, else every core
/// of the machine.
pub fn default_threads() -> usize {
    static DEFAULT: std::sync::OnceLock<usize> = std::sync::OnceLock::new();
    *DEFAULT.get_or_init(|| {
        std::env::var("VEER_THREADS")
            .ok()
            .and_then(|t| t.parse().ok())
            .filter(|&t| t > 0)
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
    })
}

/// Re-export of candle's core crate, so downstream crates use the same version.
#[cfg(feature = "nn")]
pub use candle_core as candle;
/// Re-export of candle-nn.
#[cfg(feature = "nn")]
pub use candle_nn;

// The README's example, compiled (and run where it is not `no_run`) as a doctest.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;
