//! Many copies of the arm scene stepped together into flat, caller-owned buffers (a step
//! allocates only the list of its threads' parts), one team of threads, and the two auto-reset
//! conventions of Gymnasium's vector environments and Stable-Baselines3's `VecEnv`.

use std::sync::Mutex;

use veer_rl::Environment;

use crate::{ArmEnv, ArmEnvConfig, EnvError, Result};
use veer_rl::Team;

/// When a copy whose episode ended starts its next one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Autoreset {
    /// On the step after the one that ended it: that step resets the copy and returns its first
    /// observation with reward 0, neither terminated nor truncated, ignoring the action
    /// (Gymnasium's default, `AutoresetMode.NEXT_STEP`).
    #[default]
    NextStep,
    /// On the step that ended it: the returned observation is the next episode's first, and the
    /// ended episode's last observation goes to [`BatchStep::final_obs`] (Stable-Baselines3,
    /// Gymnasium's `AutoresetMode.SAME_STEP`).
    SameStep,
}

/// The caller's buffers for one [`ArmBatch::step`], each row-major with one row per copy.
pub struct BatchStep<'a> {
    /// Observations after the step (`len * obs_dim`).
    pub obs: &'a mut [f32],
    /// Rewards (`len`).
    pub rewards: &'a mut [f64],
    /// Terminated flags (`len`).
    pub terminated: &'a mut [bool],
    /// Truncated flags (`len`).
    pub truncated: &'a mut [bool],
    /// [`Autoreset::SameStep`]: the last observation of each episode that ended on this step;
    /// rows of the other copies are left as they were (`len * obs_dim`).
    pub final_obs: &'a mut [f32],
    /// The end effector is within the success radius (`len`).
    pub success: &'a mut [bool],
    /// The step collided (eq. 11) (`len`).
    pub collision: &'a mut [bool],
    /// Smallest arm-to-obstacle surface distance, m (`len`).
    pub min_distance_m: &'a mut [f64],
    /// End-effector distance to the final target, m (`len`).
    pub target_distance_m: &'a mut [f64],
}

/// One copy's last step.
#[derive(Debug, Clone, Copy, Default)]
struct Row {
    needs_reset: bool,
    reward: f64,
    terminated: bool,
    truncated: bool,
    success: bool,
    collision: bool,
    min_distance_m: f64,
    target_distance_m: f64,
}

/// `len` copies of one scenario, stepped on a team of threads (the caller's among them), one
/// contiguous run of copies each. Each copy is an [`ArmEnv`] with its own random streams, so
/// results do not depend on the number of threads.
pub struct ArmBatch {
    envs: Vec<ArmEnv>,
    rows: Vec<Row>,
    started: bool,
    autoreset: Autoreset,
    team: Team,
    obs_dim: usize,
    act_dim: usize,
}

impl ArmBatch {
    /// `len` copies of `config` (at least one), stepped on `threads` threads (0: one per core).
    /// Call [`ArmBatch::reset`] before the first step.
    pub fn new(
        config: &ArmEnvConfig,
        len: usize,
        threads: usize,
        autoreset: Autoreset,
    ) -> Result<ArmBatch> {
        if len == 0 {
            return Err(EnvError::InvalidConfig {
                field: "num_envs",
                reason: "must be at least 1".into(),
            });
        }
        let envs = (0..len)
            .map(|_| ArmEnv::new(config.clone()))
            .collect::<Result<Vec<_>>>()?;
        let threads = match threads {
            0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
            t => t,
        };
        let team = Team::new(threads.min(len)).map_err(|e| EnvError::InvalidConfig {
            field: "threads",
            reason: e.to_string(),
        })?;
        let obs_dim = envs[0].observation_space().dim();
        let act_dim = envs[0].q().len();
        Ok(ArmBatch {
            rows: vec![Row::default(); len],
            started: false,
            envs,
            autoreset,
            team,
            obs_dim,
            act_dim,
        })
    }

    /// Number of copies.
    pub fn len(&self) -> usize {
        self.envs.len()
    }

    /// Always false: a batch has at least one copy.
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    /// Entries of one observation.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Entries of one action (the joints).
    pub fn act_dim(&self) -> usize {
        self.act_dim
    }

    /// The auto-reset convention.
    pub fn autoreset(&self) -> Autoreset {
        self.autoreset
    }

    /// The copies.
    pub fn envs(&self) -> &[ArmEnv] {
        &self.envs
    }

    /// Resets every copy: copy `i` with `seeds[i]` (`None`: the next seed of its own stream), or
    /// every copy with `None` when `seeds` is empty; writes the first observations to `obs`.
    pub fn reset(&mut self, seeds: &[Option<u64>], obs: &mut [f32]) -> Result<()> {
        let n = self.envs.len();
        if !seeds.is_empty() && seeds.len() != n {
            return Err(EnvError::InvalidConfig {
                field: "seeds",
                reason: format!("{} seeds for {n} environments", seeds.len()),
            });
        }
        self.check_len("obs", obs.len(), n * self.obs_dim)?;
        let od = self.obs_dim;
        let chunk = n.div_ceil(self.team.threads());
        let parts: Vec<_> = self
            .envs
            .chunks_mut(chunk)
            .zip(obs.chunks_mut(chunk * od))
            .map(|(e, o)| Mutex::new((e, o, Ok::<(), EnvError>(()))))
            .collect();
        self.team.run(&|part| {
            let Some(p) = parts.get(part) else { return };
            let (envs, obs, result) = &mut *p.lock().unwrap_or_else(|e| e.into_inner());
            *result = envs
                .iter_mut()
                .zip(obs.chunks_mut(od))
                .enumerate()
                .try_for_each(|(i, (env, o))| {
                    let seed = seeds.get(part * chunk + i).copied().flatten();
                    o.copy_from_slice(env.reset_episode(seed)?);
                    Ok(())
                });
        });
        for p in parts {
            p.into_inner().unwrap_or_else(|e| e.into_inner()).2?;
        }
        self.rows.iter_mut().for_each(|r| r.needs_reset = false);
        self.started = true;
        Ok(())
    }

    /// Steps every copy with its row of `actions` (`len * act_dim`, each finite) and writes the
    /// results to `out`. Every action and buffer is checked before any copy moves, so such an
    /// error leaves the batch as it was; stepping before the first [`ArmBatch::reset`] is
    /// [`EnvError::NeedsReset`].
    pub fn step(&mut self, actions: &[f32], out: BatchStep<'_>) -> Result<()> {
        let (n, od, ad) = (self.envs.len(), self.obs_dim, self.act_dim);
        if !self.started {
            return Err(EnvError::NeedsReset);
        }
        if actions.len() != n * ad {
            return Err(EnvError::ActionLength {
                expected: n * ad,
                got: actions.len(),
            });
        }
        self.check_len("obs", out.obs.len(), n * od)?;
        self.check_len("final_obs", out.final_obs.len(), n * od)?;
        for (name, len) in [
            ("rewards", out.rewards.len()),
            ("terminated", out.terminated.len()),
            ("truncated", out.truncated.len()),
            ("success", out.success.len()),
            ("collision", out.collision.len()),
            ("min_distance_m", out.min_distance_m.len()),
            ("target_distance_m", out.target_distance_m.len()),
        ] {
            self.check_len(name, len, n)?;
        }
        if let Some(index) = actions.iter().position(|a| !a.is_finite()) {
            return Err(EnvError::NonFiniteAction {
                index,
                value: actions[index],
            });
        }
        let same_step = self.autoreset == Autoreset::SameStep;
        let chunk = n.div_ceil(self.team.threads());
        let parts: Vec<_> = self
            .envs
            .chunks_mut(chunk)
            .zip(self.rows.chunks_mut(chunk))
            .zip(actions.chunks(chunk * ad))
            .zip(out.obs.chunks_mut(chunk * od))
            .zip(out.final_obs.chunks_mut(chunk * od))
            .map(|((((e, r), a), o), fo)| Mutex::new((e, r, a, o, fo, Ok::<(), EnvError>(()))))
            .collect();
        self.team.run(&|part| {
            let Some(p) = parts.get(part) else { return };
            let (envs, rows, a, o, fo, result) = &mut *p.lock().unwrap_or_else(|e| e.into_inner());
            *result = envs
                .iter_mut()
                .zip(rows.iter_mut())
                .zip(a.chunks(ad))
                .zip(o.chunks_mut(od))
                .zip(fo.chunks_mut(od))
                .try_for_each(|((((env, row), a), o), fo)| step_one(env, row, a, o, fo, same_step));
        });
        for p in parts {
            p.into_inner().unwrap_or_else(|e| e.into_inner()).5?;
        }
        for (i, row) in self.rows.iter().enumerate() {
            out.rewards[i] = row.reward;
            out.terminated[i] = row.terminated;
            out.truncated[i] = row.truncated;
            out.success[i] = row.success;
            out.collision[i] = row.collision;
            out.min_distance_m[i] = row.min_distance_m;
            out.target_distance_m[i] = row.target_distance_m;
        }
        Ok(())
    }

    fn check_len(&self, field: &'static str, got: usize, expected: usize) -> Result<()> {
        if got == expected {
            Ok(())
        } else {
            Err(EnvError::InvalidConfig {
                field,
                reason: format!(
                    "has {got} entries, expected {expected} for {} environments",
                    self.envs.len()
                ),
            })
        }
    }
}

/// Steps one copy (or resets it, when its episode ended on the last step in next-step mode).
fn step_one(
    env: &mut ArmEnv,
    row: &mut Row,
    action: &[f32],
    obs: &mut [f32],
    final_obs: &mut [f32],
    same_step: bool,
) -> Result<()> {
    if row.needs_reset {
        obs.copy_from_slice(env.reset_episode(None)?);
        (row.reward, row.terminated, row.truncated) = (0.0, false, false);
        row.needs_reset = false;
    } else {
        (row.reward, row.terminated, row.truncated) = env.step_in_place(action)?;
        obs.copy_from_slice(env.observation());
        row.needs_reset = row.terminated || row.truncated;
    }
    let info = env.info();
    row.success = info.success;
    row.collision = info.collision;
    row.min_distance_m = info.min_distance_m;
    row.target_distance_m = info.target_distance_m;
    if row.needs_reset && same_step {
        final_obs.copy_from_slice(obs);
        obs.copy_from_slice(env.reset_episode(None)?);
        row.needs_reset = false;
    }
    Ok(())
}
