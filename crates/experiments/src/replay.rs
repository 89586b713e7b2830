//! Animated 3-D replays of evaluation episodes as GIFs (`veer replay`).
//!
//! An episode is first recorded step by step ([`record_episode`]: the links' poses, the
//! obstacles' centres, the end effector, the distances), then drawn frame by frame
//! ([`render_episodes`], [`render_side_by_side`]) into an RGB buffer with plotters and encoded
//! with the `gif` crate. [`render_replay`] does both for a run folder's trained policy, on the
//! same episodes as `veer eval` (episode `i` reset with `seed + i`, deterministic actions).
//! The 3-D view is [`veer_render`]'s ([`Scene`]); the text and the time series are drawn here.
//!
//! # The picture
//!
//! - **Camera**: a pinhole camera at a fixed azimuth (−55°, from the front right of the arm,
//!   which reaches along +x) and elevation (25°) around the centre of everything the episode
//!   shows, three bounding radii away; its focal length is fitted so that the arm over the
//!   whole episode, the spheres, the target and the ground grid fill the panel. The camera does
//!   not move during a replay, and the panels of a side-by-side replay share it.
//! - **Arm**: what decides each link's collisions, tessellated once in the link frame, then
//!   placed with the recorded link pose: its fitted hull's faces where it has one, else its
//!   collision shapes (capsule: a cylinder closed by two hemispheres; cylinder; sphere; box;
//!   convex hull). Triangles facing away from the
//!   camera are culled; the others are flat-shaded (Lambert: ambient 0.35 plus 0.65 · max(0,
//!   n·l), the light above and behind the camera).
//! - **Depth order**: the painter's algorithm: every triangle of the arm and the spheres, and
//!   every segment of the reference path, the trail and the spheres' sweep lines, is sorted by
//!   its mean depth along the view axis and drawn back to front. The ground grid and shadows lie
//!   below everything and are drawn first.
//! - **Time series** (right panel of [`render_episodes`]): distance of the end effector to the
//!   target, and the closest arm-to-sphere distance against the collision margin (dashed), up
//!   to the current frame; the outcome is written on the episode's last frame.
//!
//! # Frames and timing
//!
//! An episode of `n` steps gives `n` frames: frame `k` (from 1) shows the state after step `k`
//! and stands for time `(k − 1) · dt_s`; its delay is `round(100 · t_{next} / speed) −
//! round(100 · t_k / speed)` centiseconds (the ideal times are accumulated and rounded, so the
//! total is right to 1 cs). The last frame of each episode is held [`END_HOLD_S`] longer, at any
//! speed, so that its outcome can be read. Browsers show delays under 2 cs as 10 cs, so when
//! `100 · dt_s / speed < 2` (for example `--speed 3` at 1/24 s) frames are dropped with a
//! stride `s = ceil(2 / (100 · dt_s / speed))`: frames `s, 2s, …` and always the last one
//! are kept, each standing for the time until the next kept one.
//!
//! The GIF has one global palette of 255 colours (NeuQuant, trained on a few frames of the
//! replay) plus one transparent index: each frame after the first holds only the rectangle that
//! changed, with unchanged pixels transparent, over the previous frame (disposal "keep").

use std::error::Error as StdError;
use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;
use veer_env::{ArmEnv, Outcome};
use veer_render::{Scene, register_font};
use veer_rl::Policy;

/// The 3-D view's pieces, from [`veer_render`].
pub use veer_render::{ArmMesh, RecordedEpisode, RecordedFrame};

use crate::{Error, Result};

mod charts;
mod gif;

use charts::{Charts, draw_chart_axes, draw_chart_curves, panel_text};
use gif::GifWriter;

pub(crate) type DrawResult = std::result::Result<(), Box<dyn StdError>>;

/// How long the last frame of an episode is held beyond its step, s (not scaled by the speed).
pub const END_HOLD_S: f64 = 1.0;
/// The shortest delay a frame gets, cs (browsers show shorter ones as 10 cs).
pub const MIN_DELAY_CS: f64 = 2.0;
/// Default size of a replay (3-D view and time series), pixels.
pub const DEFAULT_SIZE: (u32, u32) = (720, 360);
/// Size of one panel of a side-by-side replay, pixels.
pub const PANEL_SIZE: (u32, u32) = (400, 300);

/// What `veer replay` renders.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayOptions {
    /// Episodes, one after the other in the same GIF (at least 1).
    pub episodes: usize,
    /// Seed of the first episode (default: the run's evaluation seed, as `veer eval`).
    pub seed: Option<u64>,
    /// The GIF (default `RUN/replay.gif`, or `RUN/replay_{seed}.gif` with a seed).
    pub out: Option<PathBuf>,
    /// Playback speed: 1 is real time, 2 twice as fast (positive, finite).
    pub speed: f64,
    /// Width and height of the picture, pixels.
    pub size: (u32, u32),
}

impl Default for ReplayOptions {
    fn default() -> Self {
        ReplayOptions {
            episodes: 1,
            seed: None,
            out: None,
            speed: 1.0,
            size: DEFAULT_SIZE,
        }
    }
}

/// What a replay wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayFile {
    /// The GIF.
    pub path: PathBuf,
    /// Frames in it.
    pub frames: usize,
    /// Sum of the frames' delays, cs.
    pub duration_cs: u64,
    /// Its size, bytes.
    pub bytes: u64,
    /// Each episode's seed, steps and outcome, in order.
    pub episodes: Vec<(u64, usize, Outcome)>,
    /// Frame stride (1: one frame per step).
    pub stride: usize,
}

/// Runs one deterministic episode reset with `seed` ([`crate::evaluation::run_episode`], as
/// evaluations do) and records every step.
pub fn record_episode(
    policy: &dyn Policy,
    env: &mut ArmEnv,
    seed: u64,
    label: &str,
) -> Result<RecordedEpisode> {
    let mut ep = None;
    crate::evaluation::run_episode(policy, env, seed, |env, a| {
        match (&mut ep, a) {
            (None, _) => {
                ep = Some(RecordedEpisode::from_env(env, label, seed).map_err(render_error)?)
            }
            (Some(ep), _) => ep.push(env).map_err(render_error)?,
        }
        Ok(())
    })?;
    let mut ep = ep.ok_or_else(|| Error::Config("the episode recorded nothing".into()))?;
    ep.outcome = env.outcome();
    Ok(ep)
}

fn render_error(e: veer_render::RenderError) -> Error {
    Error::Config(e.to_string())
}

/// The frames of a `steps`-step episode that are kept at `speed` and the delay of each: the
/// stride (1: every frame), then `(frame, delay in cs)` in order, frame `k` being the state
/// after step `k` (see the [module docs](self) for the rule).
pub fn frame_schedule(steps: usize, dt_s: f64, speed: f64) -> (usize, Vec<(usize, u16)>) {
    let per = 100.0 * dt_s / speed;
    let stride = if per < MIN_DELAY_CS {
        (MIN_DELAY_CS / per).ceil().max(1.0) as usize
    } else {
        1
    };
    let mut idx: Vec<usize> = (stride.min(steps.max(1))..=steps.max(1))
        .step_by(stride)
        .collect();
    if idx.last() != Some(&steps.max(1)) {
        idx.push(steps.max(1));
    }
    let first = idx[0];
    let at = |k: usize| ((k - first) as f64 * per).round();
    let hold = (100.0 * END_HOLD_S).round();
    let out = idx
        .iter()
        .enumerate()
        .map(|(i, &k)| {
            let d = match idx.get(i + 1) {
                Some(&next) => at(next) - at(k),
                None => hold + per.round().max(MIN_DELAY_CS),
            };
            (k, d.clamp(MIN_DELAY_CS, f64::from(u16::MAX)) as u16)
        })
        .collect();
    (stride, out)
}

/// Draws into an RGB buffer of `size`, mapping drawing errors to [`Error::Plot`] at `path`.
fn draw_rgb(
    path: &Path,
    size: (u32, u32),
    buf: &mut [u8],
    f: impl FnOnce(&DrawingArea<BitMapBackend<'_>, Shift>) -> DrawResult,
) -> Result<()> {
    let root = BitMapBackend::with_buffer(buf, size).into_drawing_area();
    f(&root)
        .and_then(|_| root.present().map_err(Into::into))
        .map_err(|e| Error::Plot {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })
}

fn check_size(path: &Path, size: (u32, u32)) -> Result<()> {
    if size.0 < 64 || size.1 < 64 || size.0 > 4096 || size.1 > 4096 {
        return Err(Error::Plot {
            path: path.to_path_buf(),
            reason: format!("size {}x{} outside 64..4096", size.0, size.1),
        });
    }
    Ok(())
}

fn check_speed(speed: f64) -> Result<()> {
    if !(speed.is_finite() && speed > 0.0 && speed <= 1000.0) {
        return Err(Error::Config(format!(
            "replay speed must be positive and at most 1000, got {speed}"
        )));
    }
    Ok(())
}

fn summary(
    (path, frames, duration_cs): (PathBuf, usize, u64),
    episodes: Vec<(u64, usize, Outcome)>,
    stride: usize,
) -> Result<ReplayFile> {
    let bytes = std::fs::metadata(&path)
        .map_err(|e| Error::io(&path, e))?
        .len();
    Ok(ReplayFile {
        path,
        frames,
        duration_cs,
        bytes,
        episodes,
        stride,
    })
}

/// Renders recorded episodes one after the other into a GIF at `path`: the 3-D view on the
/// left (about 58% of the width), the time series on the right; `speed` 1 is real time (see
/// the [module docs](self) for the frame timing).
pub fn render_episodes(
    path: &Path,
    mesh: &ArmMesh,
    episodes: &[RecordedEpisode],
    speed: f64,
    size: (u32, u32),
) -> Result<ReplayFile> {
    check_speed(speed)?;
    check_size(path, size)?;
    if episodes.is_empty() || episodes.iter().any(|e| e.frames.is_empty()) {
        return Err(Error::Config(
            "a replay needs at least one recorded frame".into(),
        ));
    }
    register_font();
    let (w, h) = (size.0 as i32, size.1 as i32);
    let w3 = (w as f64 * 0.58).round() as i32;
    let panel = (0, 0, w3, h);
    let refs: Vec<&RecordedEpisode> = episodes.iter().collect();
    let scene = Scene::new(mesh, &refs, (0.0, 30.0, w3 as f64, h as f64 - 30.0));
    let n = episodes.len();
    let heading = |i: usize, ep: &RecordedEpisode| {
        if n > 1 {
            format!("{}  episode {}/{n}, seed {}", ep.label, i + 1, ep.seed)
        } else {
            format!("{}  seed {}", ep.label, ep.seed)
        }
    };
    let len = (w * h * 3) as usize;
    // The static part of each episode's frames.
    let background = |ep: &RecordedEpisode| -> Result<(Vec<u8>, Charts)> {
        let mut bg = vec![255u8; len];
        let mut charts = None;
        draw_rgb(path, size, &mut bg, |root| {
            root.fill(&WHITE)?;
            scene.draw_grid(root)?;
            root.draw(&PathElement::new(
                vec![(w3, 4), (w3, h - 4)],
                RGBColor(200, 200, 200).stroke_width(1),
            ))?;
            charts = Some(draw_chart_axes(root, (w3 + 2, 0, w - w3 - 2, h), ep)?);
            Ok(())
        })?;
        let charts = charts.ok_or_else(|| Error::Plot {
            path: path.to_path_buf(),
            reason: "charts not drawn".into(),
        })?;
        Ok((bg, charts))
    };
    let render = |bg: &[u8], charts: &Charts, i: usize, ep: &RecordedEpisode, k: usize| {
        let mut buf = bg.to_vec();
        draw_rgb(path, size, &mut buf, |root| {
            scene.draw_frame(root, mesh, ep, k)?;
            draw_chart_curves(root, charts, ep, k)?;
            panel_text(root, panel, ep, k, &heading(i, ep))
        })?;
        Ok::<_, Error>(buf)
    };
    // Palette from the first episode's first, middle and last frames.
    let first = &episodes[0];
    let (bg, charts) = background(first)?;
    let samples = [0, first.steps() / 2, first.steps()]
        .into_iter()
        .map(|k| render(&bg, &charts, 0, first, k))
        .collect::<Result<Vec<_>>>()?;
    let mut gif = GifWriter::create(path, size, &samples)?;
    drop(samples);
    let mut stride = 1;
    let mut done = Vec::new();
    for (i, ep) in episodes.iter().enumerate() {
        let (bg, charts) = if i == 0 {
            (bg.clone(), charts.clone())
        } else {
            background(ep)?
        };
        let (s, schedule) = frame_schedule(ep.steps(), ep.dt_s, speed);
        stride = s;
        for (k, delay) in schedule {
            let buf = render(&bg, &charts, i, ep, k)?;
            gif.push(&buf, delay)?;
        }
        done.push((ep.seed, ep.steps(), ep.outcome));
    }
    summary(gif.finish()?, done, stride)
}

/// Renders episodes of several scenarios side by side (3-D views only, one panel each, in rows
/// of two), frame `k` of every panel at the same time; a panel whose episode has ended keeps
/// its last frame with the outcome. The panels share the camera.
pub fn render_side_by_side(
    path: &Path,
    panels: &[(&ArmMesh, &RecordedEpisode)],
    speed: f64,
) -> Result<ReplayFile> {
    check_speed(speed)?;
    if panels.is_empty() || panels.iter().any(|(_, e)| e.frames.is_empty()) {
        return Err(Error::Config(
            "a replay needs at least one recorded frame".into(),
        ));
    }
    register_font();
    let cols = panels.len().min(2);
    let rows = panels.len().div_ceil(2);
    let (pw, ph) = (PANEL_SIZE.0 as i32, PANEL_SIZE.1 as i32);
    let size = ((pw * cols as i32) as u32, (ph * rows as i32) as u32);
    check_size(path, size)?;
    let eps: Vec<&RecordedEpisode> = panels.iter().map(|(_, e)| *e).collect();
    // One camera for all: fitted on every panel's contents, then moved to each panel.
    let scene0 = Scene::new(panels[0].0, &eps, (0.0, 30.0, pw as f64, ph as f64 - 30.0));
    let scenes: Vec<Scene> = (0..panels.len())
        .map(|i| {
            let (px, py) = ((i % 2) as f64 * pw as f64, (i / 2) as f64 * ph as f64);
            scene0.shifted(px, py)
        })
        .collect();
    let len = (size.0 * size.1 * 3) as usize;
    let mut bg = vec![255u8; len];
    draw_rgb(path, size, &mut bg, |root| {
        root.fill(&WHITE)?;
        for (i, s) in scenes.iter().enumerate() {
            s.draw_grid(root)?;
            let (px, py) = ((i % 2) as i32 * pw, (i / 2) as i32 * ph);
            root.draw(&Rectangle::new(
                [(px, py), (px + pw - 1, py + ph - 1)],
                RGBColor(200, 200, 200).stroke_width(1),
            ))?;
        }
        Ok(())
    })?;
    let steps = eps.iter().map(|e| e.steps()).max().unwrap_or(0);
    let render = |k: usize| {
        let mut buf = bg.clone();
        draw_rgb(path, size, &mut buf, |root| {
            for (i, ((mesh, ep), s)) in panels.iter().zip(&scenes).enumerate() {
                let (px, py) = ((i % 2) as i32 * pw, (i / 2) as i32 * ph);
                s.draw_frame(root, mesh, ep, k)?;
                panel_text(
                    root,
                    (px, py, pw, ph),
                    ep,
                    k,
                    &format!("{}  seed {}", ep.label, ep.seed),
                )?;
            }
            Ok(())
        })?;
        Ok::<_, Error>(buf)
    };
    let samples = [0, steps / 2, steps]
        .into_iter()
        .map(render)
        .collect::<Result<Vec<_>>>()?;
    let mut gif = GifWriter::create(path, size, &samples)?;
    drop(samples);
    let (stride, schedule) = frame_schedule(steps, eps[0].dt_s, speed);
    for (k, delay) in schedule {
        gif.push(&render(k)?, delay)?;
    }
    summary(
        gif.finish()?,
        eps.iter().map(|e| (e.seed, e.steps(), e.outcome)).collect(),
        stride,
    )
}

/// A run folder's policy, environment and arm mesh, ready to record episodes.
pub struct RunPlayer {
    agent: crate::Agent,
    env: ArmEnv,
    mesh: ArmMesh,
    label: String,
    eval_seed: u64,
}

impl std::fmt::Debug for RunPlayer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RunPlayer")
            .field("label", &self.label)
            .finish_non_exhaustive()
    }
}

impl RunPlayer {
    /// Loads a run folder's model (the final one, or the latest checkpoint).
    pub fn open(run_dir: &Path) -> Result<RunPlayer> {
        if !run_dir.is_dir() {
            return Err(Error::io(
                run_dir,
                std::io::Error::new(std::io::ErrorKind::NotFound, "no such run folder"),
            ));
        }
        let (config, agent) = crate::train::load_run(run_dir)?;
        let env = ArmEnv::new(config.env.clone())?;
        let mesh = ArmMesh::from_model(env.collision_model());
        Ok(RunPlayer {
            agent,
            env,
            mesh,
            label: format!("{} (seed {})", config.scenario(), config.seed),
            eval_seed: config.eval_seed,
        })
    }

    /// The run's evaluation seed (`veer eval`'s first episode).
    pub fn eval_seed(&self) -> u64 {
        self.eval_seed
    }

    /// The arm's mesh.
    pub fn mesh(&self) -> &ArmMesh {
        &self.mesh
    }

    /// Records the deterministic episode reset with `seed`.
    pub fn record(&mut self, seed: u64) -> Result<RecordedEpisode> {
        record_episode(self.agent.policy(), &mut self.env, seed, &self.label)
    }
}

/// The seeds of `episodes` episodes from `seed`, or an error when they overflow.
fn seeds(seed: u64, episodes: usize) -> Result<Vec<u64>> {
    (0..episodes as u64)
        .map(|i| {
            seed.checked_add(i).ok_or_else(|| {
                Error::Config(format!("seed {seed} + {episodes} episodes overflows u64"))
            })
        })
        .collect()
}

/// `veer replay`: renders `opts.episodes` deterministic evaluation episodes of the run at
/// `run_dir` (episode `i` reset with `seed + i`, as `veer eval`) into one GIF.
pub fn render_replay(run_dir: &Path, opts: &ReplayOptions) -> Result<ReplayFile> {
    if opts.episodes == 0 {
        return Err(Error::Config("a replay needs at least one episode".into()));
    }
    check_speed(opts.speed)?;
    let mut player = RunPlayer::open(run_dir)?;
    let seed = opts.seed.unwrap_or(player.eval_seed());
    let out = opts.out.clone().unwrap_or_else(|| match opts.seed {
        Some(s) => run_dir.join(format!("replay_{s}.gif")),
        None => run_dir.join("replay.gif"),
    });
    check_size(&out, opts.size)?;
    let episodes = seeds(seed, opts.episodes)?
        .into_iter()
        .map(|s| player.record(s))
        .collect::<Result<Vec<_>>>()?;
    render_episodes(&out, &player.mesh, &episodes, opts.speed, opts.size)
}

/// `veer replay --baseline`: renders `opts.episodes` episodes of baseline `name`
/// ([`crate::baselines`]) on `scene` (episode `i` reset with `seed + i`, as `veer baselines`;
/// default seed 1,000,000) into one GIF (default `replay_{name}.gif`).
pub fn render_baseline_replay(
    name: &str,
    scene: &veer_env::ArmEnvConfig,
    opts: &ReplayOptions,
) -> Result<ReplayFile> {
    if opts.episodes == 0 {
        return Err(Error::Config("a replay needs at least one episode".into()));
    }
    check_speed(opts.speed)?;
    let (config, policy) = crate::baselines::baseline_setup(name, scene)?;
    let mut env = ArmEnv::new(config)?;
    let mesh = ArmMesh::from_model(env.collision_model());
    let out = opts
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("replay_{name}.gif")));
    check_size(&out, opts.size)?;
    let seed = opts.seed.unwrap_or(1_000_000);
    let dof = env.robot().dof();
    let mut action = vec![0.0f32; dof];
    let mut episodes = Vec::with_capacity(opts.episodes);
    for s in seeds(seed, opts.episodes)? {
        // The scripted policies draw no random numbers but take a generator.
        let mut rng = veer_rl::rng_stream(s, 0);
        env.reset_episode(Some(s))?;
        let mut ep = RecordedEpisode::from_env(&env, name, s).map_err(render_error)?;
        loop {
            policy.act(&mut env, &mut rng, &mut action)?;
            let (_, terminated, truncated) = env.step_in_place(&action)?;
            ep.push(&env).map_err(render_error)?;
            if terminated || truncated {
                break;
            }
        }
        ep.outcome = env.outcome();
        episodes.push(ep);
    }
    render_episodes(&out, &mesh, &episodes, opts.speed, opts.size)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schedule_keeps_real_time() {
        let (stride, s) = frame_schedule(200, 1.0 / 24.0, 1.0);
        assert_eq!(stride, 1);
        assert_eq!(s.len(), 200);
        assert_eq!(s[0].0, 1);
        let total: u64 = s[..199].iter().map(|x| u64::from(x.1)).sum();
        assert_eq!(total, (199.0 * 100.0 / 24.0_f64).round() as u64);
        assert!(s.iter().all(|x| x.1 >= 2));
        assert_eq!(s[199].0, 200);
        assert!(s[199].1 >= 100);
    }

    #[test]
    fn schedule_halves_and_strides() {
        let (stride, s) = frame_schedule(200, 1.0 / 24.0, 2.0);
        assert_eq!(stride, 1);
        let total: u64 = s[..199].iter().map(|x| u64::from(x.1)).sum();
        assert_eq!(total, (199.0 * 100.0 / 48.0_f64).round() as u64);
        let (stride, s) = frame_schedule(201, 1.0 / 24.0, 4.0);
        assert_eq!(stride, 2);
        assert_eq!(s.len(), 101);
        assert_eq!(s[0].0, 2);
        assert_eq!(s.last().map(|x| x.0), Some(201));
        assert!(s.iter().all(|x| x.1 >= 2));
    }
}
