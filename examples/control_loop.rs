//! A trained policy in a robot's control loop: the exported actor (`veer export`, ONNX) run
//! through `veer_rl::policy` (no learning crates, no allocation per call), the spheres read
//! from a stream of JSON lines on stdin, the joint velocity commands written as JSON lines on
//! stdout.
//!
//! ```text
//! veer export --run RUN --out policy.onnx
//! producer | cargo run --release --example control_loop -- --policy policy.onnx [--command-hz 500]
//! ```
//! Each stdin line is one sphere update, `{"t": s, "sphere": i, "centre": [x, y, z]}` (m,
//! world frame; `t` from the start of the motion). At every control tick `k` (the policy's
//! period, `veer.control_period_s`: 24 Hz for the paper's scene) the loop takes the updates
//! with `t <= k dt`, builds the observation the policy was trained on (the paper's: the joint
//! angles, `k / max_steps`, the sphere centres), runs the policy, and writes
//! `{"t", "step", "q_rad", "action", "qdot_radps"}`: the command the policy gives (eq. 3, no
//! exploration noise). The joint angles are the commands integrated from the scene's start, as
//! an ideal velocity-controlled arm follows them. With `--command-hz` above the policy's rate
//! (for example 500, a velocity controller's), it also writes `{"t", "qdot_radps"}` at that
//! rate, the command interpolated linearly from the previous tick's to this tick's. It stops at
//! the scene's time limit or when the stream ends, and prints a summary (ticks, the policy's
//! mean and worst compute per call) on stderr.

use std::io::{BufRead, Write};
use std::time::Instant;

use anyhow::{Context, bail};
use clap::Parser;
use serde::Deserialize;
use serde_json::json;
use veer::env::{ArmEnv, ArmEnvConfig, GuidanceMode, ObservationMode};
use veer::rl::policy::onnx;

#[derive(Parser)]
#[command(
    about = "Run an exported policy at the robot's rate: spheres as JSON lines on stdin, joint velocity commands as JSON lines on stdout"
)]
struct Args {
    /// The ONNX file `veer export` wrote.
    #[arg(long)]
    policy: std::path::PathBuf,
    /// The rate of the commands written (Hz); default the policy's own (1 / control period).
    #[arg(long)]
    command_hz: Option<f64>,
}

/// One line of stdin.
#[derive(Deserialize)]
struct SphereUpdate {
    t: f64,
    sphere: usize,
    centre: [f64; 3],
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let bytes = std::fs::read(&args.policy)
        .with_context(|| format!("reading {}", args.policy.display()))?;
    let exported = onnx::read(&bytes).with_context(|| format!("{}", args.policy.display()))?;
    let config: ArmEnvConfig = serde_json::from_str(
        exported
            .get("veer.env_config")
            .context("the file has no veer.env_config: export it with `veer export`")?,
    )?;
    if config.observation != ObservationMode::Paper
        || config.guidance.mode == GuidanceMode::Residual
    {
        bail!(
            "this loop builds the paper's observation without a tracker; the policy observes {:?} with {:?} guidance",
            config.observation,
            config.guidance.mode
        );
    }
    let mut policy = exported.policy;
    // The scene: the start, the joint limits and the number of spheres the policy observes.
    let env = ArmEnv::new(config.clone())?;
    let (lower, upper) = (env.robot().lower_limits(), env.robot().upper_limits());
    let dt = config.dt_s;
    let unit = config.action.radps_per_unit;
    let n_spheres = config.obstacles.len();
    let mut q = config.start_q_rad.clone();
    let dof = q.len();
    let substeps = match args.command_hz {
        None => 1,
        Some(hz) if hz.is_finite() && hz * dt >= 1.0 => (hz * dt).round() as usize,
        Some(hz) => bail!(
            "--command-hz {hz}: at least the policy's rate, {:.1} Hz",
            1.0 / dt
        ),
    };
    let mut centres: Vec<Option<[f64; 3]>> = vec![None; n_spheres];
    let mut obs = vec![0.0f32; policy.obs_dim()];
    let mut action = vec![0.0f32; dof];
    let mut qdot = vec![0.0f64; dof];
    let mut previous = vec![0.0f64; dof];
    let mut cmd = vec![0.0f64; dof];
    let stdin = std::io::stdin();
    let mut lines = stdin.lock().lines();
    let mut pending: Option<SphereUpdate> = None;
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    let (mut ticks, mut total_us, mut worst_us) = (0usize, 0.0f64, 0.0f64);
    for k in 0..config.max_steps {
        let t = k as f64 * dt;
        // The updates up to this tick; stop when the stream has none left for it.
        let mut seen = false;
        loop {
            let update = match pending.take() {
                Some(u) => u,
                None => match lines.next() {
                    None => break,
                    Some(line) => {
                        let line = line.context("reading stdin")?;
                        if line.trim().is_empty() {
                            continue;
                        }
                        serde_json::from_str(&line)
                            .with_context(|| format!("not a sphere update: {line}"))?
                    }
                },
            };
            if update.sphere >= n_spheres {
                bail!("sphere {} of a scene with {n_spheres}", update.sphere);
            }
            if update.t > t + 1e-9 {
                pending = Some(update);
                seen = true;
                break;
            }
            centres[update.sphere] = Some(update.centre);
            seen = true;
        }
        if !seen {
            break;
        }
        // The paper's observation: q, k / max_steps, the sphere centres.
        for (o, &v) in obs.iter_mut().zip(&q) {
            *o = v as f32;
        }
        obs[dof] = (k as f64 / config.max_steps as f64) as f32;
        for (i, c) in centres.iter().enumerate() {
            let c = c.with_context(|| format!("no position of sphere {i} by t = {t:.3} s"))?;
            for (o, v) in obs[dof + 1 + 3 * i..][..3].iter_mut().zip(c) {
                *o = v as f32;
            }
        }
        let started = Instant::now();
        policy.act_into(&obs, &mut action)?;
        let us = started.elapsed().as_secs_f64() * 1e6;
        (ticks, total_us, worst_us) = (ticks + 1, total_us + us, worst_us.max(us));
        // Eq. 3 without the exploration noise, as the environment computes it.
        for (v, &a) in qdot.iter_mut().zip(&action) {
            let a_hat = f64::from(a).clamp(-1.0, 1.0) * config.action.scale + 0.0;
            *v = a_hat * unit + 0.0;
        }
        writeln!(
            out,
            "{}",
            json!({"t": t, "step": k, "q_rad": q, "action": action, "qdot_radps": qdot})
        )?;
        if substeps == 1 {
            for i in 0..dof {
                q[i] = (q[i] + qdot[i] * dt).clamp(lower[i], upper[i]);
            }
        } else {
            let h = dt / substeps as f64;
            for s in 0..substeps {
                let w = (s + 1) as f64 / substeps as f64;
                for i in 0..dof {
                    cmd[i] = previous[i] + (qdot[i] - previous[i]) * w;
                    q[i] = (q[i] + cmd[i] * h).clamp(lower[i], upper[i]);
                }
                writeln!(out, "{}", json!({"t": t + s as f64 * h, "qdot_radps": cmd}))?;
            }
        }
        previous.copy_from_slice(&qdot);
    }
    out.flush()?;
    let mean = if ticks > 0 {
        total_us / ticks as f64
    } else {
        0.0
    };
    eprintln!(
        "{ticks} ticks at {:.1} Hz, commands at {:.1} Hz; policy {mean:.1} us per call on average, {worst_us:.1} us at worst",
        1.0 / dt,
        substeps as f64 / dt
    );
    Ok(())
}
