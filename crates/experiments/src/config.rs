//! What one training run is: algorithm, guidance, seed, schedule and every setting, as TOML.

use std::path::Path;

use serde::{Deserialize, Serialize};
use veer_ddpg::DdpgConfig;
use veer_env::{ArmEnvConfig, GuidanceMode};
use veer_sac::SacConfig;

use crate::{Error, Result};

/// The learning algorithm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Algo {
    /// Soft Actor-Critic. Default.
    #[default]
    Sac,
    /// Deep Deterministic Policy Gradient.
    Ddpg,
}

impl Algo {
    /// `"sac"` or `"ddpg"`.
    pub fn name(self) -> &'static str {
        match self {
            Algo::Sac => "sac",
            Algo::Ddpg => "ddpg",
        }
    }
}

/// The guidance mode's short name, as the command line and run folders spell it.
pub fn guidance_name(mode: GuidanceMode) -> &'static str {
    match mode {
        GuidanceMode::None => "none",
        GuidanceMode::Rrt => "rrt",
        GuidanceMode::SpaceTime => "spacetime",
        GuidanceMode::Replan => "replan",
        GuidanceMode::Residual => "residual",
    }
}

/// Parses a guidance mode: `none`, `rrt`, `spacetime` (or `space_time`), `replan`, `residual`.
pub fn parse_guidance(s: &str) -> Result<GuidanceMode> {
    Ok(match s.to_ascii_lowercase().replace('-', "_").as_str() {
        "none" => GuidanceMode::None,
        "rrt" => GuidanceMode::Rrt,
        "spacetime" | "space_time" => GuidanceMode::SpaceTime,
        "replan" => GuidanceMode::Replan,
        "residual" => GuidanceMode::Residual,
        _ => {
            return Err(Error::Config(format!(
                "unknown guidance mode {s:?}: use none, rrt, spacetime, replan or residual"
            )));
        }
    })
}

/// The scenario's name: the algorithm, then the guidance unless none (`sac_rrt`, `ddpg`, ...).
pub fn scenario_name(algo: Algo, guidance: GuidanceMode) -> String {
    match guidance {
        GuidanceMode::None => algo.name().to_string(),
        g => format!("{}_{}", algo.name(), guidance_name(g)),
    }
}

/// Who teaches: the demonstrations' and DAgger's actions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Teacher {
    /// The RRT reference tracker of the run's own guidance (`ScriptedPolicy::Reference`), which
    /// knows what the learner's planners know. Default.
    #[default]
    Tracker,
    /// A tracker of space-time plans on the spheres' true future (`ArmEnv::oracle_plan`),
    /// re-planned every 0.25 s along the states it labels: privileged knowledge for a learner
    /// that sees only the present; a plan costs about 0.1 s on the dynamic family, a failed
    /// one up to about 0.6 s.
    Oracle,
}

impl Teacher {
    fn is_tracker(&self) -> bool {
        *self == Teacher::Tracker
    }
}

/// Everything one training run needs. Defaults are the paper experiment (SPEC §5–6): SAC with
/// RRT guidance, the paper's hyperparameters, 100,000 steps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RunConfig {
    /// The algorithm.
    pub algo: Algo,
    /// Master seed of the agent (weights, exploration, minibatches, training episodes).
    pub seed: u64,
    /// Environment steps to train.
    pub total_steps: u64,
    /// Steps between evaluations during training (0: none).
    pub eval_every_steps: u64,
    /// Episodes per evaluation during training.
    pub eval_episodes: usize,
    /// Episodes of the final evaluation.
    pub final_eval_episodes: usize,
    /// Evaluation episode `i` is reset with `eval_seed + i`, the same for every run, so all
    /// scenarios meet the same obstacle phases and noise.
    pub eval_seed: u64,
    /// Steps between checkpoints (0: only at the end).
    pub checkpoint_every_steps: u64,
    /// Threads for the networks' matrix products. Default 0: `VEER_THREADS`, else every core
    /// (resolved to the number before a run starts, so `config.toml` records what ran);
    /// `veer compare --jobs J` gives each run the cores divided by `J`. Results are the same bits
    /// at any count.
    pub threads: usize,
    /// The environment (scene, reward, guidance).
    pub env: ArmEnvConfig,
    /// SAC's settings (used when `algo = "sac"`).
    pub sac: SacConfig,
    /// DDPG's settings (used when `algo = "ddpg"`).
    pub ddpg: DdpgConfig,
    /// The name of the configuration when it is not the paper's literal one (see [`VARIANTS`]):
    /// the scenario is then `{algo}_{guidance}_{variant}`. Default none.
    pub variant: Option<String>,
    /// Episodes of the RRT reference tracker (`ScriptedPolicy::Reference`) run before training
    /// and kept as demonstrations, which minibatches and the actor's loss then use as `sac.demo`
    /// or `ddpg.demo` say. The learned policy acts alone. Needs guidance. Default 0.
    pub demo_episodes: usize,
    /// Episodes of the same tracker run after those, each slowed to a third of its command for
    /// 30 steps from a step between 70 and 109 (the `k`-th from `70 + 13 k mod 40`), so that the
    /// arm falls behind the timed reference and the tracker's catching up, and its drive to the
    /// goal once the reference has ended, are in the demonstrations (DART's disturbed
    /// demonstrations). Default 0.
    pub demo_lag_episodes: usize,
    /// Who gives the demonstrations' and DAgger's actions. Default the tracker (written only
    /// when it is not).
    #[serde(skip_serializing_if = "Teacher::is_tracker")]
    pub teacher: Teacher,
    /// The scene's name: `paper`, `dynamic` or a scenario file's stem; a scene other than the
    /// paper's prefixes the scenario's name (`dynamic_sac_rrt_demo_bc`). Default `paper`.
    pub scene: String,
}

/// The named configurations of the paper's architecture (SAC or DDPG outputs the joint
/// velocities, no tracker; the RRT path reaches the agent through its observation, its reward
/// and, in the `demo` ones, demonstrations), with what each changes. `docs/results.md` has
/// their screening.
pub const VARIANTS: [(&str, &str); 19] = [
    (
        "fixedref",
        "the planner seeded the same at every reset: one reference path, a function of time",
    ),
    (
        "potential",
        "eq. 5 as a potential: the step pays gamma Phi(s') - Phi(s), so hovering earns nothing",
    ),
    (
        "waypoint",
        "the reward aims at the next waypoint of the reference, advancing within 0.1 m",
    ),
    (
        "tuned",
        "SAC's temperature tuned (from 1.0), not fixed at 0.1",
    ),
    (
        "extended",
        "the extended observation: end effector, targets, obstacle velocities",
    ),
    (
        "demo",
        "50 episodes of the reference tracker in the replay buffer, then the learner alone",
    ),
    (
        "demo_bc",
        "50 tracker episodes kept apart, a quarter of every batch, and cloned (weight 0.4 |Q|)",
    ),
    ("demo_bc_fixedref", "demo_bc with the fixedref reference"),
    (
        "demo_bc_fixedref_bonus",
        "demo_bc_fixedref with the success bonus at 100,000: three times what hovering at the success radius earns",
    ),
    (
        "demo_bc_fixedref_dagger",
        "demo_bc_fixedref with DAgger: the tracker's step from every state the learner visits joins the demonstrations",
    ),
    (
        "demo_bc_fixedref_lag",
        "demo_bc_fixedref with 25 more tracker episodes slowed for 30 steps: lagging and catching up",
    ),
    (
        "demo_bc_fixedref_potential",
        "demo_bc_fixedref with the potential reward: arriving, not hovering, is what pays",
    ),
    (
        "demo_bcq_fixedref",
        "demo_bc_fixedref cloning only where the critic prefers the teacher (Q-filter)",
    ),
    (
        "demo_bcheavy_fixedref",
        "demo_bc_fixedref cloning five times as strongly (weight 2.0 |Q|)",
    ),
    (
        "cbf",
        "every command behind the control-barrier safety layer (a shield on the joint velocities)",
    ),
    (
        "demo_bc_cbf",
        "demo_bc with every command, the teacher's included, behind the control-barrier shield",
    ),
    (
        "demo_bc_cbf_quarter",
        "demo_bc_cbf with the residual at a quarter of full speed (residual mode)",
    ),
    (
        "demo_bc_cbf_quarter_scaled",
        "demo_bc_cbf_quarter with every update's rewards times 1/1,000 (the temperature with them): the critics' targets near unit scale",
    ),
    (
        "demo_bc_cbf_quarter_oracle",
        "demo_bc_cbf_quarter taught by the oracle (plans on the spheres' true future) with DAgger on every step",
    ),
];

/// The success bonus of `demo_bc_fixedref_bonus`: three times the `324 / (1 - 0.99) = 32,400`
/// that hovering just outside the success radius earns a bootstrapping learner, where the
/// default 40,000 is 1.23 times it, a margin a critic's errors erase.
pub const HOVER_PROOF_BONUS: f64 = 100_000.0;

/// The reward scale of `demo_bc_cbf_quarter_scaled`: the dynamic family's returns reach
/// 40,000 (the success bonus), a scale that critics trained at the paper's learning rate of
/// 5e-5 take thousands of updates to reach (their mean value 550 after 2,000 updates on the
/// full-speed family, 3,800 with the rewards scaled; docs/results.md).
pub const SCALED_REWARD: f64 = 1e-3;

/// Applies the named variant of [`VARIANTS`] to `config` and names it so.
pub fn apply_variant(config: &mut RunConfig, name: &str) -> Result<()> {
    let demos = |c: &mut RunConfig, bc: bool, q_filter: bool| {
        c.demo_episodes = 50;
        let demo = veer_rl::DemoConfig {
            batch_share: bc.then_some(0.25),
            bc_weight: if bc { 0.4 } else { 0.0 },
            q_filter,
            dagger_every: 0,
        };
        // Learning from the first step: the demonstrations are the warm-up.
        c.sac.learning_starts = 0;
        c.ddpg.learning_starts = 0;
        c.sac.demo = demo.clone();
        c.ddpg.demo = demo;
    };
    match name {
        "fixedref" => config.env.guidance.plan_seed = Some(0),
        "potential" => config.env.reward.position_shaping = veer_env::PositionShaping::Potential,
        "waypoint" => config.env.guidance.reference_target = veer_env::ReferenceTarget::Waypoint,
        "tuned" => config.sac.ent_coef = veer_sac::EntCoef::Auto { initial: 1.0 },
        "extended" => config.env.observation = veer_env::ObservationMode::Extended,
        "demo" => demos(config, false, false),
        "demo_bc" => demos(config, true, false),
        "cbf" => config.env.safety.kind = veer_env::SafetyKind::Cbf,
        "demo_bc_cbf"
        | "demo_bc_cbf_quarter"
        | "demo_bc_cbf_quarter_oracle"
        | "demo_bc_cbf_quarter_scaled" => {
            demos(config, true, false);
            config.env.safety.kind = veer_env::SafetyKind::Cbf;
            if name != "demo_bc_cbf" {
                config.env.guidance.residual_scale = 0.25;
            }
            if name == "demo_bc_cbf_quarter_scaled" {
                config.sac.reward_scale = SCALED_REWARD;
                config.ddpg.reward_scale = SCALED_REWARD;
                // The same objective: the temperature weighs entropy against rewards.
                if let veer_sac::EntCoef::Fixed(alpha) = config.sac.ent_coef {
                    config.sac.ent_coef = veer_sac::EntCoef::Fixed(alpha * SCALED_REWARD);
                }
            }
            if name == "demo_bc_cbf_quarter_oracle" {
                config.teacher = Teacher::Oracle;
                config.sac.demo.dagger_every = 1;
                config.ddpg.demo.dagger_every = 1;
            }
        }
        "demo_bc_fixedref"
        | "demo_bc_fixedref_dagger"
        | "demo_bc_fixedref_bonus"
        | "demo_bc_fixedref_lag"
        | "demo_bcq_fixedref"
        | "demo_bc_fixedref_potential"
        | "demo_bcheavy_fixedref" => {
            demos(config, true, name == "demo_bcq_fixedref");
            config.env.guidance.plan_seed = Some(0);
            if name == "demo_bcheavy_fixedref" {
                config.sac.demo.bc_weight = 2.0;
                config.ddpg.demo.bc_weight = 2.0;
            }
            if name == "demo_bc_fixedref_dagger" {
                config.sac.demo.dagger_every = 1;
                config.ddpg.demo.dagger_every = 1;
            }
            if name == "demo_bc_fixedref_lag" {
                config.demo_lag_episodes = 25;
            }
            if name == "demo_bc_fixedref_bonus" {
                config.env.reward.success_bonus = HOVER_PROOF_BONUS;
            }
            if name == "demo_bc_fixedref_potential" {
                config.env.reward.position_shaping = veer_env::PositionShaping::Potential;
            }
        }
        _ => {
            let names: Vec<&str> = VARIANTS.iter().map(|(n, _)| *n).collect();
            return Err(Error::Config(format!(
                "unknown variant {name:?}: use one of {}",
                names.join(", ")
            )));
        }
    }
    config.variant = Some(name.to_string());
    Ok(())
}

impl Default for RunConfig {
    fn default() -> Self {
        RunConfig {
            algo: Algo::Sac,
            seed: 0,
            total_steps: 100_000,
            eval_every_steps: 5_000,
            eval_episodes: 20,
            final_eval_episodes: 100,
            eval_seed: 1_000_000,
            checkpoint_every_steps: 5_000,
            threads: 0,
            env: ArmEnvConfig::paper().with_guidance(GuidanceMode::Rrt),
            sac: SacConfig::paper(),
            ddpg: DdpgConfig::paper(),
            variant: None,
            demo_episodes: 0,
            demo_lag_episodes: 0,
            teacher: Teacher::Tracker,
            scene: "paper".into(),
        }
    }
}

impl RunConfig {
    /// The paper experiment for `algo` with `guidance` and `seed`.
    pub fn paper(algo: Algo, guidance: GuidanceMode, seed: u64) -> Self {
        let mut c = RunConfig {
            algo,
            seed,
            ..RunConfig::default()
        };
        c.env.guidance.mode = guidance;
        c
    }

    /// Reads a (partial) TOML configuration; missing fields take the defaults.
    pub fn from_file(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        toml::from_str(&text).map_err(|source| Error::Toml {
            path: path.to_path_buf(),
            source,
        })
    }

    /// The configuration as TOML.
    pub fn to_toml(&self) -> Result<String> {
        toml::to_string_pretty(self).map_err(|e| Error::Config(format!("cannot write TOML: {e}")))
    }

    /// The guidance mode.
    pub fn guidance(&self) -> GuidanceMode {
        self.env.guidance.mode
    }

    /// The scenario's name (`sac_rrt`, `sac`, `ddpg_rrt`, `ddpg`, `sac_residual`, ...), after
    /// the scene's unless it is the paper's (`dynamic_sac_residual`).
    pub fn scenario(&self) -> String {
        let base = scenario_name(self.algo, self.guidance());
        let base = match &self.variant {
            Some(v) => format!("{base}_{v}"),
            None => base,
        };
        if self.scene == "paper" {
            base
        } else {
            format!("{}_{base}", self.scene)
        }
    }

    /// Uses the scene `name_or_path` (a preset, [`ArmEnvConfig::PRESETS`], or a scenario
    /// file) as the environment, keeping the guidance mode; names it after the preset or the
    /// file's stem.
    pub fn with_scene(&mut self, name_or_path: &str) -> Result<()> {
        let mode = self.env.guidance.mode;
        self.env = ArmEnvConfig::from_name_or_file(name_or_path)?;
        self.env.guidance.mode = mode;
        self.scene = match ArmEnvConfig::preset(name_or_path) {
            Some(_) if !Path::new(name_or_path).exists() => name_or_path.to_string(),
            _ => Path::new(name_or_path)
                .file_stem()
                .map_or("scene".into(), |s| {
                    s.to_string_lossy().replace(['-', '.', ' '], "_")
                }),
        };
        Ok(())
    }

    /// Copies the run's seed into the algorithm's config, names the collision geometry
    /// ([`veer_env::ArmEnvConfig::resolve_geometry`]) and the thread count
    /// ([`veer_rl::default_threads`] for 0), and checks every value.
    pub fn resolved(mut self) -> Result<Self> {
        self.sac.seed = self.seed;
        self.ddpg.seed = self.seed;
        if self.threads == 0 {
            self.threads = veer_rl::default_threads();
        }
        self.env.resolve_geometry();
        if self.total_steps == 0 {
            return Err(Error::Config("total_steps must be at least 1".into()));
        }
        let copies = self.n_envs().max(1) as u64;
        if !self.total_steps.is_multiple_of(copies) {
            return Err(Error::Config(format!(
                "total_steps {} is not a whole number of iterations of {copies} copies (n_envs)",
                self.total_steps
            )));
        }
        if self.eval_every_steps > 0 && self.eval_episodes == 0 {
            return Err(Error::Config(
                "eval_episodes must be at least 1 when eval_every_steps > 0".into(),
            ));
        }
        if self.final_eval_episodes == 0 {
            return Err(Error::Config(
                "final_eval_episodes must be at least 1".into(),
            ));
        }
        if self.demo_lag_episodes > 0 && self.demo_episodes == 0 {
            return Err(Error::Config(
                "demo_lag_episodes needs demo_episodes: they are added to the demonstrations"
                    .into(),
            ));
        }
        if self.demo_episodes > 0 && self.guidance() == GuidanceMode::None {
            return Err(Error::Config(
                "demo_episodes needs guidance: the teacher tracks the RRT reference".into(),
            ));
        }
        if self.teacher == Teacher::Oracle && self.n_envs() > 1 {
            return Err(Error::Config(
                "teacher = \"oracle\" keeps one plan, for one copy: use n_envs = 1".into(),
            ));
        }
        if self.scene.is_empty()
            || !self
                .scene
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_')
        {
            return Err(Error::Config(format!(
                "scene {:?} must be letters, digits and underscores",
                self.scene
            )));
        }
        if let Some(v) = &self.variant
            && (v.is_empty() || !v.chars().all(|c| c.is_ascii_alphanumeric() || c == '_'))
        {
            return Err(Error::Config(format!(
                "variant {v:?} must be letters, digits and underscores"
            )));
        }
        if self.threads > 1024 {
            return Err(Error::Config(format!(
                "threads {} is more than 1024",
                self.threads
            )));
        }
        let learner = match self.algo {
            Algo::Sac => self.sac.validate(),
            Algo::Ddpg => self.ddpg.validate(),
        };
        if let Err(veer_rl::Error::InvalidConfig { field, reason }) = learner {
            return Err(Error::Config(format!(
                "{}.{field}: {reason}",
                self.algo.name()
            )));
        }
        learner?;
        self.env.validate()?;
        self.check_memory()?;
        Ok(self)
    }

    /// Sets the algorithm's `n_envs`, `gradient_steps` and `batch_size` where given.
    pub fn set_loop(
        &mut self,
        n_envs: Option<usize>,
        gradient_steps: Option<u64>,
        batch_size: Option<usize>,
    ) {
        let (n, g, b) = match self.algo {
            Algo::Sac => (
                &mut self.sac.n_envs,
                &mut self.sac.gradient_steps,
                &mut self.sac.batch_size,
            ),
            Algo::Ddpg => (
                &mut self.ddpg.n_envs,
                &mut self.ddpg.gradient_steps,
                &mut self.ddpg.batch_size,
            ),
        };
        *n = n_envs.unwrap_or(*n);
        *g = gradient_steps.unwrap_or(*g);
        *b = batch_size.unwrap_or(*b);
    }

    /// Copies of the environment the algorithm's loop steps per iteration (`n_envs`).
    pub fn n_envs(&self) -> usize {
        match self.algo {
            Algo::Sac => self.sac.n_envs,
            Algo::Ddpg => self.ddpg.n_envs,
        }
    }

    /// The algorithm's `(name, buffer_size, batch_size, net_arch)`.
    fn learner_sizes(&self) -> (&'static str, usize, usize, &[usize]) {
        match self.algo {
            Algo::Sac => (
                "sac",
                self.sac.buffer_size,
                self.sac.batch_size,
                &self.sac.net_arch,
            ),
            Algo::Ddpg => (
                "ddpg",
                self.ddpg.buffer_size,
                self.ddpg.batch_size,
                &self.ddpg.net_arch,
            ),
        }
    }

    /// About how many bytes the run holds at most: the replay buffer and the demonstrations
    /// full, the networks with their targets and Adam's moments, and a minibatch's activations.
    /// An estimate from above, within a factor of two.
    pub fn memory_estimate_bytes(&self) -> u128 {
        let (_, buffer, batch, arch) = self.learner_sizes();
        let obs = 32 + 6 * self.env.obstacles.len() as u128;
        let act = 7u128;
        let row = 4 * (2 * obs + act + 2);
        let demos =
            (self.demo_episodes + self.demo_lag_episodes) as u128 * self.env.max_steps as u128;
        let mlp = |inputs: u128, out: u128| -> u128 {
            let mut last = inputs;
            let mut params = 0u128;
            for &w in arch {
                params = params.saturating_add(last.saturating_mul(w as u128 + 1));
                last = w as u128;
            }
            params.saturating_add(last.saturating_mul(out + 1))
        };
        // Actor with Adam's two moments; two critics with targets and moments.
        let params = mlp(obs, 2 * act)
            .saturating_mul(3)
            .saturating_add(mlp(obs + act, 1).saturating_mul(8));
        let width: u128 = arch.iter().map(|&w| w as u128).sum::<u128>() + obs + act;
        let activations = (batch as u128).saturating_mul(width).saturating_mul(4 * 12);
        (buffer as u128)
            .saturating_add(demos)
            .saturating_add(batch as u128)
            .saturating_mul(row)
            .saturating_add(params.saturating_mul(4))
            .saturating_add(activations)
    }

    /// The batch fits the buffer, and the whole run fits this machine's memory (so a typo in a
    /// size is an error now, not an abort on allocation later).
    fn check_memory(&self) -> Result<()> {
        let (name, buffer, batch, _) = self.learner_sizes();
        if batch > buffer {
            return Err(Error::Config(format!(
                "{name}.batch_size {batch} exceeds {name}.buffer_size {buffer}"
            )));
        }
        let need = self.memory_estimate_bytes();
        let have = machine_memory_bytes().unwrap_or(1 << 40);
        if need > have as u128 {
            return Err(Error::Config(format!(
                "{name}.buffer_size {buffer}, {name}.batch_size {batch}, {name}.net_arch {:?} and demo_episodes {} need about {:.1} GiB, more than this machine's {:.1} GiB",
                self.learner_sizes().3,
                self.demo_episodes,
                need as f64 / f64::from(1u32 << 30),
                have as f64 / f64::from(1u32 << 30)
            )));
        }
        Ok(())
    }
}

/// Physical memory, bytes (Linux: `MemTotal` of `/proc/meminfo`; `None` elsewhere).
fn machine_memory_bytes() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemTotal:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    kib.checked_mul(1024)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A run of copies stops at whole iterations: a total that is not one is refused up front.
    #[test]
    fn total_steps_must_be_whole_iterations_of_the_copies() {
        let mut c = RunConfig::default();
        c.set_loop(Some(8), Some(2), None);
        c.total_steps = 30_004;
        let e = c.clone().resolved().unwrap_err();
        assert!(e.to_string().contains("n_envs"), "{e}");
        c.total_steps = 30_000;
        let r = c.resolved().unwrap();
        assert_eq!((r.n_envs(), r.sac.gradient_steps), (8, 2));
        assert!(r.threads >= 1, "threads resolve to a number");
    }

    /// The oracle teaches only where it is asked for, is written to `config.toml` only then,
    /// and keeps one plan, for one copy.
    #[test]
    fn the_oracle_teacher_is_explicit() {
        let mut c = RunConfig::default();
        assert!(!c.to_toml().unwrap().contains("teacher"));
        c.env = ArmEnvConfig::dynamic();
        c.scene = "dynamic".into();
        c.env.guidance.mode = GuidanceMode::Residual;
        apply_variant(&mut c, "demo_bc_cbf_quarter_oracle").unwrap();
        assert_eq!(c.teacher, Teacher::Oracle);
        assert_eq!((c.sac.demo.dagger_every, c.ddpg.demo.dagger_every), (1, 1));
        let text = c.to_toml().unwrap();
        assert!(text.contains("teacher = \"oracle\""), "{text}");
        let back: RunConfig = toml::from_str(&text).unwrap();
        assert_eq!(back.teacher, Teacher::Oracle);
        c.set_loop(Some(2), None, None);
        let e = c.resolved().unwrap_err();
        assert!(e.to_string().contains("one copy"), "{e}");
    }
}
