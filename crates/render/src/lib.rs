//! Pictures of the veer arm scene, without the learning crates: the 3-D view that `veer replay`
//! animates, as an RGB8 array of an [`ArmEnv`]'s current state ([`render_rgb`], for a
//! Gymnasium `render()`), or frame by frame from recorded episodes ([`Scene`],
//! [`RecordedEpisode`]) for animations.
//!
//! ```
//! use veer_env::{ArmEnv, ArmEnvConfig, GuidanceMode};
//!
//! let mut env = ArmEnv::new(ArmEnvConfig::paper().with_guidance(GuidanceMode::Rrt))?;
//! env.reset_episode(Some(0))?;
//! let rgb = veer_render::render_rgb(&env, 320, 240)?;
//! assert_eq!(rgb.len(), 320 * 240 * 3);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! # The picture
//!
//! - **Camera**: a pinhole camera at a fixed azimuth (−55°, from the front right of the arm,
//!   which reaches along +x) and elevation (25°) around the centre of everything shown, three
//!   bounding radii away; its focal length is fitted so that the arm, the spheres, the target
//!   and the ground grid fill the panel.
//! - **Arm**: each link's collision primitives (capsule: a cylinder closed by two hemispheres;
//!   cylinder; sphere; box; a convex hull falls back to its bounding sphere) tessellated once in
//!   the link frame ([`ArmMesh`]), then placed with the link poses. Triangles facing away from
//!   the camera are culled; the others are flat-shaded (Lambert: ambient 0.35 plus 0.65 ·
//!   max(0, n·l), the light above and behind the camera). Links alternate orange and light grey
//!   ([`link_color`]).
//! - **Depth order**: the painter's algorithm: every triangle of the arm and the spheres, and
//!   every segment of the reference path, the trail and the spheres' sweep lines, is sorted by
//!   its mean depth along the view axis and drawn back to front. The ground grid and shadows lie
//!   below everything and are drawn first.
//! - **Colours**: spheres [`OBSTACLE_COLOR`], target [`TARGET_COLOR`], reference
//!   [`REFERENCE_COLOR`], trail [`TRAIL_COLOR`], grid [`GRID_COLOR`], on white.
//!
//! Text uses DejaVu Sans, bundled and registered with plotters by [`register_font`], so no
//! system font library is needed.

mod mesh;
mod record;
mod scene;

use std::sync::Once;

use nalgebra::Vector3;
use plotters::prelude::*;
use veer_env::ArmEnv;

pub use mesh::ArmMesh;
pub use record::{RecordedEpisode, RecordedFrame};
pub use scene::{
    GRID_COLOR, OBSTACLE_COLOR, REFERENCE_COLOR, Scene, TARGET_COLOR, TARGET_RADIUS_M, TRAIL_COLOR,
    link_color,
};

/// What drawing with plotters returns.
pub type DrawResult = std::result::Result<(), Box<dyn std::error::Error>>;

/// Why a picture was not made.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// Width or height outside [`MIN_SIZE`]`..=`[`MAX_SIZE`].
    #[error("picture size {width}x{height} outside {MIN_SIZE}..={MAX_SIZE} pixels")]
    InvalidSize {
        /// The width asked for, pixels.
        width: u32,
        /// The height asked for, pixels.
        height: u32,
    },
    /// Forward kinematics of the state failed.
    #[error("forward kinematics: {0}")]
    Kinematics(String),
    /// plotters failed to draw.
    #[error("drawing: {0}")]
    Draw(String),
}

/// The bundled font (DejaVu Sans, see `assets/fonts/DejaVuSans-LICENSE.txt`).
pub static FONT_TTF: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");

/// The family name [`register_font`] registers the bundled font under.
pub const FONT_NAME: &str = "sans-serif";

static REGISTER: Once = Once::new();

/// Registers the bundled font with plotters under [`FONT_NAME`] (once per process), so that
/// text needs no system font.
pub fn register_font() {
    REGISTER.call_once(|| {
        let _ = plotters::style::register_font(FONT_NAME, FontStyle::Normal, FONT_TTF);
    });
}

/// The smallest width or height of a picture, pixels.
pub const MIN_SIZE: u32 = 16;
/// The largest width or height of a picture, pixels.
pub const MAX_SIZE: u32 = 4096;

/// How [`render_rgb_with`] draws.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RenderOptions {
    /// Width, pixels ([`MIN_SIZE`]`..=`[`MAX_SIZE`]).
    pub width: u32,
    /// Height, pixels ([`MIN_SIZE`]`..=`[`MAX_SIZE`]).
    pub height: u32,
    /// Writes the time, the step and the last step's distances (end effector to target,
    /// closest sphere) in a band at the top; left out when the picture is narrower than 240
    /// or lower than 120 pixels.
    pub text: bool,
}

impl Default for RenderOptions {
    /// 640x480 with text.
    fn default() -> Self {
        RenderOptions {
            width: 640,
            height: 480,
            text: true,
        }
    }
}

/// Checks a picture size against [`MIN_SIZE`]`..=`[`MAX_SIZE`].
///
/// # Errors
///
/// [`RenderError::InvalidSize`] outside the range.
pub fn check_size(width: u32, height: u32) -> Result<(), RenderError> {
    let ok = |v: u32| (MIN_SIZE..=MAX_SIZE).contains(&v);
    if ok(width) && ok(height) {
        Ok(())
    } else {
        Err(RenderError::InvalidSize { width, height })
    }
}

/// The current state of `env` as a row-major RGB8 picture of `width * height * 3` bytes (top
/// row first), with the time and distances written at the top (see [`render_rgb_with`]).
///
/// # Errors
///
/// [`RenderError::InvalidSize`] for a size outside [`MIN_SIZE`]`..=`[`MAX_SIZE`];
/// [`RenderError::Kinematics`] or [`RenderError::Draw`] when the state cannot be drawn.
pub fn render_rgb(env: &ArmEnv, width: u32, height: u32) -> Result<Vec<u8>, RenderError> {
    render_rgb_with(
        env,
        &RenderOptions {
            width,
            height,
            text: true,
        },
    )
}

/// The current state of `env` as a row-major RGB8 picture of `opts.width * opts.height * 3`
/// bytes (top row first): the arm at its joint values, the spheres where they are now, the
/// target, the guidance reference's end-effector path if the episode has one, over the ground
/// grid, as `veer replay` draws them.
///
/// The camera is fitted to what stays fixed over an episode (the arm at the start
/// configuration, at the IK goal and along the reference when guidance computed them; the
/// spheres' whole sweeps; the target; the reference), so that successive pictures of one
/// episode share it and make a steady animation.
///
/// # Errors
///
/// As [`render_rgb`].
pub fn render_rgb_with(env: &ArmEnv, opts: &RenderOptions) -> Result<Vec<u8>, RenderError> {
    let (width, height) = (opts.width, opts.height);
    check_size(width, height)?;
    let text = opts.text && width >= 240 && height >= 120;
    let font_px = if text { (height / 30).clamp(11, 20) } else { 0 };
    let band = if text { 2 * font_px + 12 } else { 0 };
    let mesh = ArmMesh::from_model(env.collision_model());
    let ep = RecordedEpisode::from_env(env, "", 0)?;
    let panel = (
        0.0,
        f64::from(band),
        f64::from(width),
        f64::from(height - band),
    );
    let scene = Scene::from_points(fit_points(env, &mesh, &ep)?, panel);
    let mut buf = vec![255u8; width as usize * height as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (width, height)).into_drawing_area();
        let draw = || -> DrawResult {
            root.fill(&WHITE)?;
            scene.draw_grid(&root)?;
            scene.draw_frame(&root, &mesh, &ep, 0)?;
            if text {
                register_font();
                let style = (FONT_NAME, font_px).into_font().color(&BLACK);
                let d = |v: f64| {
                    if v.is_finite() {
                        format!("{v:.3} m")
                    } else {
                        "-".to_string()
                    }
                };
                let f = &ep.frames[0];
                let lines = [
                    format!("t = {:.2} s   step {}", env.time_s(), env.step_index()),
                    format!(
                        "target {}   closest sphere {}",
                        d(f.target_distance_m),
                        d(f.min_distance_m)
                    ),
                ];
                for (i, l) in lines.into_iter().enumerate() {
                    let y = 4 + i as i32 * (font_px as i32 + 4);
                    root.draw(&Text::new(l, (8, y), style.clone()))?;
                }
            }
            root.present()?;
            Ok(())
        };
        draw().map_err(|e| RenderError::Draw(e.to_string()))?;
    }
    Ok(buf)
}

/// What the camera of [`render_rgb_with`] is fitted to: points that stay fixed over an episode.
fn fit_points(
    env: &ArmEnv,
    mesh: &ArmMesh,
    ep: &RecordedEpisode,
) -> Result<Vec<Vector3<f64>>, RenderError> {
    let mut configs: Vec<&[f64]> = vec![&env.config().start_q_rad];
    configs.extend(env.goal_q());
    if let Some(r) = env.reference() {
        let end = r.end_step();
        configs.extend((0..=end).step_by((end / 20).max(1)).map(|k| r.q_at(k)));
    }
    let mut pts = Vec::new();
    for q in configs {
        let poses = env
            .robot()
            .fk_vec(q)
            .map_err(|e| RenderError::Kinematics(e.to_string()))?;
        mesh.vertices(&poses, &mut pts);
    }
    for ((a, b), r) in ep.obstacle_segments_m.iter().zip(&ep.obstacle_radii_m) {
        for c in [a, b] {
            let c = Vector3::from(*c);
            for d in [Vector3::x(), Vector3::y(), Vector3::z()] {
                pts.push(c + d * *r);
                pts.push(c - d * *r);
            }
        }
    }
    pts.push(Vector3::from(ep.target_m));
    pts.extend(ep.reference_m.iter().map(|p| Vector3::from(*p)));
    Ok(pts)
}
