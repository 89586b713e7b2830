//! Animated 3-D replays of evaluation episodes as GIFs (`veer replay`).
//!
//! An episode is first recorded step by step ([`record_episode`]: the links' poses, the
//! obstacles' centres, the end effector, the distances), then drawn frame by frame
//! ([`render_episodes`], [`render_side_by_side`]) into an RGB buffer with plotters and encoded
//! with the `gif` crate. [`render_replay`] does both for a run folder's trained policy, on the
//! same episodes as `veer eval` (episode `i` reset with `seed + i`, deterministic actions).
//!
//! # The picture
//!
//! - **Camera**: a pinhole camera at a fixed azimuth (−55°, from the front right of the arm,
//!   which reaches along +x) and elevation (25°) around the centre of everything the episode
//!   shows, three bounding radii away; its focal length is fitted so that the arm over the
//!   whole episode, the spheres, the target and the ground grid fill the panel. The camera does
//!   not move during a replay, and the panels of a side-by-side replay share it.
//! - **Arm**: each link's collision primitives (capsule: a cylinder closed by two hemispheres;
//!   cylinder; sphere; box; a convex hull falls back to its bounding sphere) tessellated once in
//!   the link frame, then placed with the recorded link pose. Triangles facing away from the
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
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use veer_collision::{RobotCollisionModel, ShapeKind};
use veer_env::{ArmEnv, Outcome};
use veer_rl::Policy;

use crate::plots::{FONT_NAME, register_font};
use crate::{Error, Result};

type DrawResult = std::result::Result<(), Box<dyn StdError>>;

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

/// The state shown by one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedFrame {
    /// World pose of every link (as [`veer_collision::veer_kinematics::Robot::fk`] writes them).
    pub link_poses: Vec<Isometry3<f64>>,
    /// End-effector position, m.
    pub ee_m: [f64; 3],
    /// Each obstacle's centre, m.
    pub obstacles_m: Vec<[f64; 3]>,
    /// Distance of the end effector to the target, m.
    pub target_distance_m: f64,
    /// Smallest arm-to-sphere surface distance, m (infinite without obstacles).
    pub min_distance_m: f64,
}

/// One episode, recorded for a replay: the reset state, then the state after every step.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedEpisode {
    /// What to call it on the picture (scenario, run seed).
    pub label: String,
    /// The seed the episode was reset with.
    pub seed: u64,
    /// How it ended.
    pub outcome: Outcome,
    /// The control period, s.
    pub dt_s: f64,
    /// The collision margin (eq. 11), m.
    pub collision_margin_m: f64,
    /// The success radius around the target, m.
    pub success_radius_m: f64,
    /// The final target, m.
    pub target_m: [f64; 3],
    /// The guidance reference's end-effector path (empty without guidance), m.
    pub reference_m: Vec<[f64; 3]>,
    /// Each obstacle's radius, m.
    pub obstacle_radii_m: Vec<f64>,
    /// Each obstacle's segment, m.
    pub obstacle_segments_m: Vec<([f64; 3], [f64; 3])>,
    /// `frames[0]` after reset, `frames[k]` after step `k`.
    pub frames: Vec<RecordedFrame>,
}

impl RecordedEpisode {
    /// Steps taken (frames less the reset frame).
    pub fn steps(&self) -> usize {
        self.frames.len().saturating_sub(1)
    }
}

fn frame_of(env: &ArmEnv) -> Result<RecordedFrame> {
    let ee = env.ee_m();
    let info = env.info();
    Ok(RecordedFrame {
        link_poses: env
            .robot()
            .fk_vec(env.q())
            .map_err(|e| Error::Config(format!("forward kinematics: {e}")))?,
        ee_m: [ee.x, ee.y, ee.z],
        obstacles_m: env
            .obstacle_positions_at(env.time_s())
            .iter()
            .map(|c| [c.x, c.y, c.z])
            .collect(),
        target_distance_m: info.target_distance_m,
        min_distance_m: info.min_distance_m,
    })
}

/// Runs one deterministic episode reset with `seed` (as [`crate::evaluation::rollout`] does)
/// and records every step.
pub fn record_episode(
    policy: &dyn Policy,
    env: &mut ArmEnv,
    seed: u64,
    label: &str,
) -> Result<RecordedEpisode> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut obs = env.reset_episode(Some(seed))?.to_vec();
    let config = env.config();
    let mut ep = RecordedEpisode {
        label: label.to_string(),
        seed,
        outcome: Outcome::Running,
        dt_s: config.dt_s,
        collision_margin_m: config.collision_margin_m,
        success_radius_m: config.success_radius_m,
        target_m: {
            let t = env.target_m();
            [t.x, t.y, t.z]
        },
        reference_m: env
            .reference()
            .map(|r| r.ee_path_m().iter().map(|v| [v.x, v.y, v.z]).collect())
            .unwrap_or_default(),
        obstacle_radii_m: env.obstacles().iter().map(|(r, _)| *r).collect(),
        obstacle_segments_m: env
            .obstacles()
            .iter()
            .map(|(_, m)| {
                let (a, b) = (m.start_m, m.end_m);
                ([a.x, a.y, a.z], [b.x, b.y, b.z])
            })
            .collect(),
        frames: vec![frame_of(env)?],
    };
    loop {
        let a = policy.act(&obs, true, &mut rng)?;
        let (_, terminated, truncated) = env.step_in_place(&a)?;
        ep.frames.push(frame_of(env)?);
        if terminated || truncated {
            break;
        }
        obs.copy_from_slice(env.observation());
    }
    ep.outcome = env.outcome();
    Ok(ep)
}

/// A triangle in a link frame, with its outward normal.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Tri3 {
    v: [Point3<f64>; 3],
    n: Vector3<f64>,
}

/// The arm's collision primitives as triangles, per link, in the link frames.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmMesh {
    links: Vec<Vec<Tri3>>,
}

/// Sides of the arm's surfaces of revolution.
const ARM_SIDES: usize = 14;
/// Latitude steps of a hemisphere.
const ARM_HALF_RINGS: usize = 4;

impl ArmMesh {
    /// Tessellates every link's collision shapes.
    pub fn from_model(model: &RobotCollisionModel) -> Self {
        let links = model
            .links()
            .iter()
            .map(|l| {
                let mut tris = Vec::new();
                for s in l.shapes() {
                    shape_triangles(s, &mut tris);
                }
                tris
            })
            .collect();
        ArmMesh { links }
    }

    /// Triangles over all links.
    pub fn num_triangles(&self) -> usize {
        self.links.iter().map(Vec::len).sum()
    }
}

fn shape_triangles(s: &veer_collision::CollisionShape, out: &mut Vec<Tri3>) {
    match s.kind() {
        ShapeKind::Sphere { center_m, radius_m } => {
            let iso = Isometry3::translation(center_m.x, center_m.y, center_m.z);
            revolve(
                &iso,
                &capsule_rings(*radius_m, 0.0, ARM_HALF_RINGS),
                ARM_SIDES,
                out,
            );
        }
        ShapeKind::Capsule { a_m, b_m, radius_m } => {
            let d = b_m - a_m;
            let len = d.norm();
            let rot = axis_rotation(&d);
            let iso = Isometry3::from_parts(a_m.coords.into(), rot);
            revolve(
                &iso,
                &capsule_rings(*radius_m, len, ARM_HALF_RINGS),
                ARM_SIDES,
                out,
            );
        }
        ShapeKind::Cylinder {
            link_from_shape,
            radius_m,
            half_length_m,
        } => {
            let (r, h) = (*radius_m, *half_length_m);
            revolve(
                link_from_shape,
                &[(-h, 0.0), (-h, r), (h, r), (h, 0.0)],
                ARM_SIDES,
                out,
            );
        }
        ShapeKind::Box {
            link_from_shape,
            half_extents_m,
        } => box_triangles(link_from_shape, half_extents_m, out),
        _ => {
            let c = s.bounding_center_m();
            let iso = Isometry3::translation(c.x, c.y, c.z);
            revolve(
                &iso,
                &capsule_rings(s.bounding_radius_m(), 0.0, ARM_HALF_RINGS),
                ARM_SIDES,
                out,
            );
        }
    }
}

/// The rotation taking +z to `d` (identity for a zero vector).
fn axis_rotation(d: &Vector3<f64>) -> UnitQuaternion<f64> {
    if d.norm() < 1e-12 {
        return UnitQuaternion::identity();
    }
    UnitQuaternion::rotation_between(&Vector3::z(), d).unwrap_or_else(|| {
        // Antiparallel: half a turn about x.
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
    })
}

/// `(z, radius)` rings of a capsule along z from 0 to `len` (a sphere when `len` is 0).
fn capsule_rings(r: f64, len: f64, half: usize) -> Vec<(f64, f64)> {
    let half = half.max(1);
    let mut rings = Vec::with_capacity(2 * half + 2);
    for i in 0..=half {
        let th = -std::f64::consts::FRAC_PI_2 * (1.0 - i as f64 / half as f64);
        rings.push((r * th.sin(), r * th.cos()));
    }
    for i in 0..=half {
        let th = std::f64::consts::FRAC_PI_2 * i as f64 / half as f64;
        rings.push((len + r * th.sin(), r * th.cos()));
    }
    rings
}

/// A surface of revolution about the z axis of `iso` through `rings`, with outward normals.
fn revolve(iso: &Isometry3<f64>, rings: &[(f64, f64)], sides: usize, out: &mut Vec<Tri3>) {
    let (zmin, zmax) = rings
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), r| {
            (a.min(r.0), b.max(r.0))
        });
    let centre = iso * Point3::new(0.0, 0.0, 0.5 * (zmin + zmax));
    let at = |ring: usize, j: usize| {
        let (z, r) = rings[ring];
        let a = std::f64::consts::TAU * (j % sides) as f64 / sides as f64;
        iso * Point3::new(r * a.cos(), r * a.sin(), z)
    };
    for i in 0..rings.len().saturating_sub(1) {
        for j in 0..sides {
            let (p00, p01, p10, p11) = (at(i, j), at(i, j + 1), at(i + 1, j), at(i + 1, j + 1));
            push_tri(out, [p00, p01, p11], &centre);
            push_tri(out, [p00, p11, p10], &centre);
        }
    }
}

/// Adds a triangle unless it is degenerate, its normal pointing away from `centre` (convex
/// shapes only).
fn push_tri(out: &mut Vec<Tri3>, v: [Point3<f64>; 3], centre: &Point3<f64>) {
    let n = (v[1] - v[0]).cross(&(v[2] - v[0]));
    let len = n.norm();
    if len < 1e-12 {
        return;
    }
    let mut n = n / len;
    let mid = Point3::from((v[0].coords + v[1].coords + v[2].coords) / 3.0);
    if n.dot(&(mid - centre)) < 0.0 {
        n = -n;
    }
    out.push(Tri3 { v, n });
}

fn box_triangles(iso: &Isometry3<f64>, h: &Vector3<f64>, out: &mut Vec<Tri3>) {
    let c = |sx: f64, sy: f64, sz: f64| iso * Point3::new(sx * h.x, sy * h.y, sz * h.z);
    let centre = iso * Point3::origin();
    // Each face as four corners in order.
    let faces = [
        [(1., -1., -1.), (1., 1., -1.), (1., 1., 1.), (1., -1., 1.)],
        [
            (-1., -1., -1.),
            (-1., 1., -1.),
            (-1., 1., 1.),
            (-1., -1., 1.),
        ],
        [(-1., 1., -1.), (1., 1., -1.), (1., 1., 1.), (-1., 1., 1.)],
        [
            (-1., -1., -1.),
            (1., -1., -1.),
            (1., -1., 1.),
            (-1., -1., 1.),
        ],
        [(-1., -1., 1.), (1., -1., 1.), (1., 1., 1.), (-1., 1., 1.)],
        [
            (-1., -1., -1.),
            (1., -1., -1.),
            (1., 1., -1.),
            (-1., 1., -1.),
        ],
    ];
    for f in faces {
        let p = f.map(|(x, y, z)| c(x, y, z));
        push_tri(out, [p[0], p[1], p[2]], &centre);
        push_tri(out, [p[0], p[2], p[3]], &centre);
    }
}

/// A unit-radius sphere at the origin (obstacles, target), scaled and moved when drawn.
fn unit_sphere(half: usize, sides: usize) -> Vec<Tri3> {
    let mut v = Vec::new();
    revolve(
        &Isometry3::identity(),
        &capsule_rings(1.0, 0.0, half),
        sides,
        &mut v,
    );
    v
}

/// A fixed pinhole camera over one panel of the picture.
#[derive(Debug, Clone, Copy)]
struct Camera {
    eye: Vector3<f64>,
    fwd: Vector3<f64>,
    right: Vector3<f64>,
    up: Vector3<f64>,
    focal_px: f64,
    /// Pixel where the view's centre (the projected scene's middle) lands.
    centre_px: (f64, f64),
    /// The scene's projected middle in normalised image coordinates.
    offset: (f64, f64),
    light: Vector3<f64>,
}

/// Camera azimuth about +z from +x, rad (negative: on the arm's right, looking back at it).
const CAMERA_AZIMUTH: f64 = -55.0 * std::f64::consts::PI / 180.0;
/// Camera elevation, rad.
const CAMERA_ELEVATION: f64 = 25.0 * std::f64::consts::PI / 180.0;
const NEAR_M: f64 = 0.05;
const AMBIENT: f64 = 0.35;

impl Camera {
    /// Looks at `points` from the fixed direction and fits them into the panel at
    /// `(x0, y0, w, h)` (92% of its width or 88% of its height, whichever binds).
    fn fit(points: &[Vector3<f64>], panel: (f64, f64, f64, f64)) -> Camera {
        let (mut lo, mut hi) = (
            Vector3::repeat(f64::INFINITY),
            Vector3::repeat(-f64::INFINITY),
        );
        for p in points {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
        if !lo.x.is_finite() {
            lo = Vector3::repeat(-1.0);
            hi = Vector3::repeat(1.0);
        }
        let c = 0.5 * (lo + hi);
        let radius = points
            .iter()
            .map(|p| (p - c).norm())
            .fold(0.1_f64, f64::max);
        let dir = Vector3::new(
            CAMERA_AZIMUTH.cos() * CAMERA_ELEVATION.cos(),
            CAMERA_AZIMUTH.sin() * CAMERA_ELEVATION.cos(),
            CAMERA_ELEVATION.sin(),
        );
        let eye = c + dir * (3.0 * radius);
        let fwd = -dir;
        let right = fwd.cross(&Vector3::z()).normalize();
        let up = right.cross(&fwd);
        let mut cam = Camera {
            eye,
            fwd,
            right,
            up,
            focal_px: 1.0,
            centre_px: (panel.0 + panel.2 / 2.0, panel.1 + panel.3 / 2.0),
            offset: (0.0, 0.0),
            light: (dir + Vector3::z() * 0.8 - right * 0.4).normalize(),
        };
        let (mut ulo, mut uhi, mut vlo, mut vhi) =
            (f64::INFINITY, -f64::INFINITY, f64::INFINITY, -f64::INFINITY);
        for p in points {
            if let Some((u, v, _)) = cam.normalised(p) {
                ulo = ulo.min(u);
                uhi = uhi.max(u);
                vlo = vlo.min(v);
                vhi = vhi.max(v);
            }
        }
        if ulo.is_finite() && uhi > ulo && vhi > vlo {
            cam.focal_px = (0.92 * panel.2 / (uhi - ulo)).min(0.88 * panel.3 / (vhi - vlo));
            cam.offset = (0.5 * (ulo + uhi), 0.5 * (vlo + vhi));
        } else {
            cam.focal_px = panel.2.min(panel.3);
        }
        cam
    }

    /// `(x / z, y / z, z)` in camera coordinates, `None` behind the near plane.
    fn normalised(&self, p: &Vector3<f64>) -> Option<(f64, f64, f64)> {
        let d = p - self.eye;
        let z = d.dot(&self.fwd);
        (z > NEAR_M).then(|| (d.dot(&self.right) / z, d.dot(&self.up) / z, z))
    }

    /// Pixel and depth of a world point.
    fn project(&self, p: &Vector3<f64>) -> Option<((i32, i32), f64)> {
        let (u, v, z) = self.normalised(p)?;
        let x = self.centre_px.0 + self.focal_px * (u - self.offset.0);
        let y = self.centre_px.1 - self.focal_px * (v - self.offset.1);
        Some(((x.round() as i32, y.round() as i32), z))
    }

    /// Lambert shading of `base` for a face with world normal `n`.
    fn shade(&self, base: RGBColor, n: &Vector3<f64>) -> RGBColor {
        let k = AMBIENT + (1.0 - AMBIENT) * n.dot(&self.light).max(0.0);
        let f = |c: u8| (c as f64 * k).round().clamp(0.0, 255.0) as u8;
        RGBColor(f(base.0), f(base.1), f(base.2))
    }
}

/// Something the painter's algorithm draws.
enum Prim {
    Tri([(i32, i32); 3], RGBAColor),
    Seg((i32, i32), (i32, i32), RGBAColor, u32),
}

struct Painter<'c> {
    cam: &'c Camera,
    items: Vec<(f64, Prim)>,
}

impl Painter<'_> {
    /// Adds the front-facing triangles of `tris` placed with `pose` (and scaled by `scale` about
    /// the frame's origin), shaded from `base`, with opacity `alpha`.
    fn mesh(
        &mut self,
        tris: &[Tri3],
        pose: &Isometry3<f64>,
        scale: f64,
        base: RGBColor,
        alpha: f64,
    ) {
        for t in tris {
            let n = pose.rotation * t.n;
            let w = t.v.map(|v| (pose * Point3::from(v.coords * scale)).coords);
            if n.dot(&(self.cam.eye - w[0])) <= 0.0 {
                continue;
            }
            let (Some(a), Some(b), Some(c)) = (
                self.cam.project(&w[0]),
                self.cam.project(&w[1]),
                self.cam.project(&w[2]),
            ) else {
                continue;
            };
            let col = self.cam.shade(base, &n);
            self.items.push((
                (a.1 + b.1 + c.1) / 3.0,
                Prim::Tri([a.0, b.0, c.0], col.mix(alpha)),
            ));
        }
    }

    /// Adds a polyline, one depth-sorted segment per piece.
    fn polyline(&mut self, pts: &[[f64; 3]], color: RGBAColor, width: u32) {
        for w in pts.windows(2) {
            let (Some(a), Some(b)) = (
                self.cam.project(&Vector3::from(w[0])),
                self.cam.project(&Vector3::from(w[1])),
            ) else {
                continue;
            };
            self.items
                .push((0.5 * (a.1 + b.1), Prim::Seg(a.0, b.0, color, width)));
        }
    }

    fn draw(mut self, root: &DrawingArea<BitMapBackend<'_>, Shift>) -> DrawResult {
        self.items
            .sort_by(|a, b| b.0.partial_cmp(&a.0).unwrap_or(std::cmp::Ordering::Equal));
        for (_, p) in self.items {
            match p {
                Prim::Tri(v, c) => root.draw(&Polygon::new(v.to_vec(), c.filled()))?,
                Prim::Seg(a, b, c, w) => {
                    root.draw(&PathElement::new(vec![a, b], c.stroke_width(w)))?
                }
            }
        }
        Ok(())
    }
}

/// Orange and light grey, alternating along the arm (KUKA style).
fn link_color(i: usize) -> RGBColor {
    if i.is_multiple_of(2) {
        RGBColor(235, 235, 230)
    } else {
        RGBColor(255, 120, 20)
    }
}

const OBSTACLE: RGBColor = RGBColor(220, 40, 40);
const TARGET: RGBColor = RGBColor(30, 170, 60);
const REFERENCE: RGBColor = RGBColor(40, 90, 220);
const TRAIL: RGBColor = RGBColor(150, 40, 170);
const GRID: RGBColor = RGBColor(215, 215, 215);
const TARGET_RADIUS_M: f64 = 0.03;

/// The scene a 3-D panel shows, shared by its frames: the camera and the ground grid.
struct Scene {
    cam: Camera,
    /// Ground height, m.
    ground_z: f64,
    /// Grid x and y lines, m.
    grid_x: Vec<f64>,
    grid_y: Vec<f64>,
    sphere: Vec<Tri3>,
    target: Vec<Tri3>,
}

const GRID_STEP_M: f64 = 0.2;

impl Scene {
    fn new(mesh: &ArmMesh, episodes: &[&RecordedEpisode], panel: (f64, f64, f64, f64)) -> Scene {
        let mut pts: Vec<Vector3<f64>> = Vec::new();
        for ep in episodes {
            let stride = (ep.frames.len() / 40).max(1);
            for f in ep.frames.iter().step_by(stride).chain(ep.frames.last()) {
                for (tris, pose) in mesh.links.iter().zip(&f.link_poses) {
                    pts.extend(tris.iter().map(|t| (pose * t.v[0]).coords));
                }
                for (c, r) in f.obstacles_m.iter().zip(&ep.obstacle_radii_m) {
                    let c = Vector3::from(*c);
                    for d in [Vector3::x(), Vector3::y(), Vector3::z()] {
                        pts.push(c + d * *r);
                        pts.push(c - d * *r);
                    }
                }
            }
            pts.push(Vector3::from(ep.target_m));
            pts.extend(ep.reference_m.iter().map(|p| Vector3::from(*p)));
        }
        let ground_z = pts.iter().map(|p| p.z).fold(0.0_f64, f64::min);
        let (mut lo, mut hi) = (
            Vector3::repeat(f64::INFINITY),
            Vector3::repeat(-f64::INFINITY),
        );
        for p in &pts {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
        if !lo.x.is_finite() {
            lo = Vector3::repeat(-0.5);
            hi = Vector3::repeat(0.5);
        }
        let snap_lo = |v: f64| ((v - 0.1) / GRID_STEP_M).floor() * GRID_STEP_M;
        let snap_hi = |v: f64| ((v + 0.1) / GRID_STEP_M).ceil() * GRID_STEP_M;
        let lines = |a: f64, b: f64| {
            let n = ((b - a) / GRID_STEP_M).round() as usize;
            (0..=n.min(200))
                .map(|i| a + i as f64 * GRID_STEP_M)
                .collect::<Vec<_>>()
        };
        let grid_x = lines(snap_lo(lo.x), snap_hi(hi.x));
        let grid_y = lines(snap_lo(lo.y), snap_hi(hi.y));
        for &x in [grid_x[0], grid_x[grid_x.len() - 1]].iter() {
            for &y in [grid_y[0], grid_y[grid_y.len() - 1]].iter() {
                pts.push(Vector3::new(x, y, ground_z));
            }
        }
        Scene {
            cam: Camera::fit(&pts, panel),
            ground_z,
            grid_x,
            grid_y,
            sphere: unit_sphere(6, 16),
            target: unit_sphere(3, 10),
        }
    }

    fn ground_line(&self, a: Vector3<f64>, b: Vector3<f64>) -> Option<[(i32, i32); 2]> {
        Some([self.cam.project(&a)?.0, self.cam.project(&b)?.0])
    }

    /// The ground grid (static: drawn once into the background).
    fn draw_grid(&self, root: &DrawingArea<BitMapBackend<'_>, Shift>) -> DrawResult {
        let z = self.ground_z;
        let (x0, x1) = (self.grid_x[0], self.grid_x[self.grid_x.len() - 1]);
        let (y0, y1) = (self.grid_y[0], self.grid_y[self.grid_y.len() - 1]);
        let mut lines = Vec::new();
        for &x in &self.grid_x {
            lines.extend(self.ground_line(Vector3::new(x, y0, z), Vector3::new(x, y1, z)));
        }
        for &y in &self.grid_y {
            lines.extend(self.ground_line(Vector3::new(x0, y, z), Vector3::new(x1, y, z)));
        }
        for l in lines {
            root.draw(&PathElement::new(l.to_vec(), GRID.stroke_width(1)))?;
        }
        // The world axes at the base: x red, y green.
        for (d, c) in [(Vector3::x(), RED), (Vector3::y(), GREEN)] {
            if let Some(l) = self.ground_line(
                Vector3::new(0.0, 0.0, z),
                d * 0.2 + Vector3::new(0.0, 0.0, z),
            ) {
                root.draw(&PathElement::new(l.to_vec(), c.mix(0.6).stroke_width(2)))?;
            }
        }
        Ok(())
    }

    /// A shadow on the ground under a ball.
    fn shadow(
        &self,
        root: &DrawingArea<BitMapBackend<'_>, Shift>,
        c: [f64; 3],
        r: f64,
    ) -> DrawResult {
        let pts: Vec<(i32, i32)> = (0..16)
            .filter_map(|i| {
                let a = std::f64::consts::TAU * i as f64 / 16.0;
                let p = Vector3::new(c[0] + r * a.cos(), c[1] + r * a.sin(), self.ground_z);
                Some(self.cam.project(&p)?.0)
            })
            .collect();
        if pts.len() >= 3 {
            root.draw(&Polygon::new(pts, BLACK.mix(0.12).filled()))?;
        }
        Ok(())
    }

    /// Frame `k` of `ep` in 3-D (over the background).
    fn draw_frame(
        &self,
        root: &DrawingArea<BitMapBackend<'_>, Shift>,
        mesh: &ArmMesh,
        ep: &RecordedEpisode,
        k: usize,
    ) -> DrawResult {
        let f = &ep.frames[k.min(ep.frames.len() - 1)];
        for (c, r) in f.obstacles_m.iter().zip(&ep.obstacle_radii_m) {
            self.shadow(root, *c, *r)?;
        }
        self.shadow(root, ep.target_m, TARGET_RADIUS_M)?;
        let mut p = Painter {
            cam: &self.cam,
            items: Vec::with_capacity(4096),
        };
        for (i, (tris, pose)) in mesh.links.iter().zip(&f.link_poses).enumerate() {
            p.mesh(tris, pose, 1.0, link_color(i), 1.0);
        }
        for (c, r) in f.obstacles_m.iter().zip(&ep.obstacle_radii_m) {
            let pose = Isometry3::translation(c[0], c[1], c[2]);
            p.mesh(&self.sphere, &pose, *r, OBSTACLE, 0.75);
        }
        for (a, b) in &ep.obstacle_segments_m {
            p.polyline(&[*a, *b], BLACK.mix(0.25), 1);
        }
        let t = ep.target_m;
        p.mesh(
            &self.target,
            &Isometry3::translation(t[0], t[1], t[2]),
            TARGET_RADIUS_M,
            TARGET,
            1.0,
        );
        p.polyline(&[t, [t[0], t[1], self.ground_z]], TARGET.mix(0.5), 1);
        p.polyline(&ep.reference_m, REFERENCE.mix(0.75), 2);
        let trail: Vec<[f64; 3]> = ep.frames[..=k.min(ep.frames.len() - 1)]
            .iter()
            .map(|f| f.ee_m)
            .collect();
        p.polyline(&trail, TRAIL.mix(0.9), 2);
        p.draw(root)
    }
}

fn font(size: u32) -> TextStyle<'static> {
    (FONT_NAME, size).into_font().color(&BLACK)
}

fn outcome_text(o: Outcome) -> (&'static str, RGBColor) {
    match o {
        Outcome::Success => ("SUCCESS", RGBColor(20, 150, 50)),
        Outcome::Collision => ("COLLISION", RGBColor(210, 30, 30)),
        Outcome::Timeout => ("TIME-OUT", RGBColor(220, 120, 0)),
        Outcome::Running => ("RUNNING", RGBColor(90, 90, 90)),
    }
}

/// Header and, at the end, the outcome, over a 3-D panel at `(x0, y0, w, h)`.
fn panel_text(
    root: &DrawingArea<BitMapBackend<'_>, Shift>,
    panel: (i32, i32, i32, i32),
    ep: &RecordedEpisode,
    k: usize,
    heading: &str,
) -> DrawResult {
    let (x0, y0, w, h) = panel;
    let k = k.min(ep.steps());
    root.draw(&Text::new(heading.to_string(), (x0 + 8, y0 + 6), font(14)))?;
    root.draw(&Text::new(
        format!("t = {:.2} s   step {k}/{}", k as f64 * ep.dt_s, ep.steps()),
        (x0 + 8, y0 + 24),
        font(12),
    ))?;
    let legend = [
        ("RRT reference", REFERENCE),
        ("end-effector trail", TRAIL),
        ("target", TARGET),
    ];
    let mut y = y0 + h - 16;
    for (name, c) in legend.iter().rev() {
        if *name == "RRT reference" && ep.reference_m.is_empty() {
            continue;
        }
        root.draw(&PathElement::new(
            vec![(x0 + 8, y + 6), (x0 + 24, y + 6)],
            c.stroke_width(3),
        ))?;
        root.draw(&Text::new(name.to_string(), (x0 + 28, y), font(11)))?;
        y -= 14;
    }
    if k == ep.steps() && ep.outcome != Outcome::Running {
        let (s, c) = outcome_text(ep.outcome);
        let style = (FONT_NAME, 24).into_font().color(&c);
        let (tw, th) = root.estimate_text_size(s, &style)?;
        let (tw, th) = (tw as i32, th as i32);
        let x = x0 + w - tw - 16;
        let y = y0 + 46;
        let frame = [(x - 8, y - 5), (x + tw + 8, y + th + 5)];
        root.draw(&Rectangle::new(frame, WHITE.mix(0.85).filled()))?;
        root.draw(&Rectangle::new(frame, c.stroke_width(2)))?;
        root.draw(&Text::new(s, (x, y), style))?;
    }
    Ok(())
}

type Coords = Cartesian2d<RangedCoordf64, RangedCoordf64>;

/// Mapping of the two time-series charts, fixed over an episode.
#[derive(Clone)]
struct Charts {
    target: Coords,
    obstacle: Coords,
}

fn finite_max(v: impl Iterator<Item = f64>) -> Option<f64> {
    v.filter(|x| x.is_finite()).reduce(f64::max)
}

fn finite_min(v: impl Iterator<Item = f64>) -> Option<f64> {
    v.filter(|x| x.is_finite()).reduce(f64::min)
}

/// Draws the charts' axes (static) at `(x0, y0, w, h)`, returning their coordinates.
fn draw_chart_axes(
    root: &DrawingArea<BitMapBackend<'_>, Shift>,
    area: (i32, i32, i32, i32),
    ep: &RecordedEpisode,
) -> std::result::Result<Charts, Box<dyn StdError>> {
    let (x0, y0, w, h) = area;
    let t_end = (ep.steps().max(1) as f64) * ep.dt_s;
    let top = root.clone().shrink((x0, y0), (w as u32, (h / 2) as u32));
    let bottom = root
        .clone()
        .shrink((x0, y0 + h / 2), (w as u32, (h - h / 2) as u32));
    let dmax = finite_max(ep.frames.iter().map(|f| f.target_distance_m)).unwrap_or(1.0);
    let omin = finite_min(ep.frames.iter().map(|f| f.min_distance_m)).unwrap_or(0.0);
    let omax = finite_max(ep.frames.iter().map(|f| f.min_distance_m)).unwrap_or(1.0);
    let (olo, ohi) = (
        omin.min(0.0).min(ep.collision_margin_m),
        omax.max(ep.collision_margin_m + 0.05),
    );
    let pad = 0.06 * (ohi - olo).max(1e-3);
    let build = |area: &DrawingArea<BitMapBackend<'_>, Shift>,
                 y: std::ops::Range<f64>,
                 title: &str,
                 x_desc: Option<&str>|
     -> std::result::Result<Coords, Box<dyn StdError>> {
        let mut chart = ChartBuilder::on(area)
            .margin(6)
            .margin_top(22)
            .x_label_area_size(if x_desc.is_some() { 32 } else { 18 })
            .y_label_area_size(42)
            .build_cartesian_2d(0.0..t_end, y)?;
        let mut mesh = chart.configure_mesh();
        mesh.light_line_style(WHITE.mix(0.0))
            .x_labels(6)
            .y_labels(5)
            .label_style(font(10));
        if let Some(d) = x_desc {
            mesh.x_desc(d).axis_desc_style(font(11));
        }
        mesh.draw()?;
        area.draw(&Text::new(title.to_string(), (48, 4), font(12)))?;
        Ok(chart.as_coord_spec().clone())
    };
    let target = build(
        &top,
        0.0..dmax * 1.08 + 1e-3,
        "distance to the target (m)",
        None,
    )?;
    let obstacle = build(
        &bottom,
        (olo - pad)..(ohi + pad),
        "closest obstacle distance (m)",
        Some("time (s)"),
    )?;
    // Dashed lines: the success radius and the collision margin.
    for (coords, y, label, color) in [
        (
            &target,
            ep.success_radius_m,
            "success radius",
            RGBColor(20, 150, 50),
        ),
        (
            &obstacle,
            ep.collision_margin_m,
            "margin",
            RGBColor(210, 30, 30),
        ),
    ] {
        let (a, b) = (coords.translate(&(0.0, y)), coords.translate(&(t_end, y)));
        let mut x = a.0;
        while x < b.0 {
            root.draw(&PathElement::new(
                vec![(x, a.1), ((x + 6).min(b.0), a.1)],
                color.stroke_width(1),
            ))?;
            x += 10;
        }
        let text = format!("{label} {y:.2} m");
        let style = (FONT_NAME, 10).into_font().color(&color);
        let (tw, _) = root.estimate_text_size(&text, &style)?;
        root.draw(&Text::new(text, (b.0 - tw as i32 - 4, a.1 - 13), style))?;
    }
    Ok(Charts { target, obstacle })
}

/// Curves up to frame `k`.
fn draw_chart_curves(
    root: &DrawingArea<BitMapBackend<'_>, Shift>,
    charts: &Charts,
    ep: &RecordedEpisode,
    k: usize,
) -> DrawResult {
    let k = k.min(ep.steps());
    for (coords, get, color) in [
        (
            &charts.target,
            (|f: &RecordedFrame| f.target_distance_m) as fn(&RecordedFrame) -> f64,
            TARGET,
        ),
        (
            &charts.obstacle,
            |f: &RecordedFrame| f.min_distance_m,
            OBSTACLE,
        ),
    ] {
        let pts: Vec<(i32, i32)> = ep.frames[..=k]
            .iter()
            .enumerate()
            .filter(|(_, f)| get(f).is_finite())
            .map(|(i, f)| coords.translate(&(i as f64 * ep.dt_s, get(f))))
            .collect();
        if pts.len() >= 2 {
            root.draw(&PathElement::new(pts.clone(), color.stroke_width(2)))?;
        }
        if let Some(&last) = pts.last() {
            root.draw(&Circle::new(last, 3, color.filled()))?;
        }
    }
    Ok(())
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

/// A GIF written frame by frame with one palette and frame differencing.
struct GifWriter {
    path: PathBuf,
    size: (u32, u32),
    encoder: gif::Encoder<BufWriter<std::fs::File>>,
    lut: Vec<u8>,
    previous: Option<Vec<u8>>,
    frames: usize,
    duration_cs: u64,
}

/// The palette index left transparent (pixels equal to the previous frame's).
const TRANSPARENT: u8 = 255;

fn lut_index(r: u8, g: u8, b: u8) -> usize {
    ((r as usize >> 3) << 10) | ((g as usize >> 3) << 5) | (b as usize >> 3)
}

impl GifWriter {
    /// Opens `path`, with a palette trained on `samples` (RGB frames of `size`).
    fn create(path: &Path, size: (u32, u32), samples: &[Vec<u8>]) -> Result<GifWriter> {
        let fail = |reason: String| Error::Plot {
            path: path.to_path_buf(),
            reason,
        };
        let (w, h) = (
            u16::try_from(size.0).map_err(|_| fail("too wide for a GIF".into()))?,
            u16::try_from(size.1).map_err(|_| fail("too tall for a GIF".into()))?,
        );
        let mut rgba = Vec::with_capacity(samples.iter().map(|s| s.len() / 3 * 4).sum());
        for s in samples {
            for p in s.chunks_exact(3) {
                rgba.extend_from_slice(&[p[0], p[1], p[2], 255]);
            }
        }
        let nq = color_quant::NeuQuant::new(10, 255, &rgba);
        let mut palette = nq.color_map_rgb();
        palette.resize(256 * 3, 0);
        let mut lut = vec![0u8; 1 << 15];
        for r in 0..32u8 {
            for g in 0..32u8 {
                for b in 0..32u8 {
                    let px = [r << 3 | 4, g << 3 | 4, b << 3 | 4, 255];
                    lut[lut_index(px[0], px[1], px[2])] = nq.index_of(&px).min(254) as u8;
                }
            }
        }
        if let Some(d) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(d).map_err(|e| Error::io(d, e))?;
        }
        let file = std::fs::File::create(path).map_err(|e| Error::io(path, e))?;
        let mut encoder = gif::Encoder::new(BufWriter::new(file), w, h, &palette)
            .map_err(|e| fail(e.to_string()))?;
        encoder
            .set_repeat(gif::Repeat::Infinite)
            .map_err(|e| fail(e.to_string()))?;
        Ok(GifWriter {
            path: path.to_path_buf(),
            size,
            encoder,
            lut,
            previous: None,
            frames: 0,
            duration_cs: 0,
        })
    }

    fn push(&mut self, rgb: &[u8], delay_cs: u16) -> Result<()> {
        let (w, h) = (self.size.0 as usize, self.size.1 as usize);
        let idx: Vec<u8> = rgb
            .chunks_exact(3)
            .map(|p| self.lut[lut_index(p[0], p[1], p[2])])
            .collect();
        let mut frame = gif::Frame {
            delay: delay_cs,
            dispose: gif::DisposalMethod::Keep,
            ..gif::Frame::default()
        };
        let sub: Vec<u8>;
        match &self.previous {
            None => {
                frame.width = w as u16;
                frame.height = h as u16;
                frame.buffer = std::borrow::Cow::Borrowed(&idx);
            }
            Some(prev) => {
                let (mut x0, mut y0, mut x1, mut y1) = (w, h, 0, 0);
                for y in 0..h {
                    let row = y * w;
                    for x in 0..w {
                        if idx[row + x] != prev[row + x] {
                            x0 = x0.min(x);
                            x1 = x1.max(x);
                            y0 = y0.min(y);
                            y1 = y1.max(y);
                        }
                    }
                }
                if x0 > x1 {
                    // Nothing changed: one transparent pixel.
                    (x0, y0, x1, y1) = (0, 0, 0, 0);
                    sub = vec![TRANSPARENT];
                } else {
                    let mut v = Vec::with_capacity((x1 - x0 + 1) * (y1 - y0 + 1));
                    for y in y0..=y1 {
                        for x in x0..=x1 {
                            let i = y * w + x;
                            v.push(if idx[i] == prev[i] {
                                TRANSPARENT
                            } else {
                                idx[i]
                            });
                        }
                    }
                    sub = v;
                }
                frame.left = x0 as u16;
                frame.top = y0 as u16;
                frame.width = (x1 - x0 + 1) as u16;
                frame.height = (y1 - y0 + 1) as u16;
                frame.transparent = Some(TRANSPARENT);
                frame.buffer = std::borrow::Cow::Borrowed(&sub);
            }
        }
        self.encoder.write_frame(&frame).map_err(|e| Error::Plot {
            path: self.path.clone(),
            reason: e.to_string(),
        })?;
        self.frames += 1;
        self.duration_cs += u64::from(delay_cs);
        self.previous = Some(idx);
        Ok(())
    }

    fn finish(self) -> Result<(PathBuf, usize, u64)> {
        let path = self.path.clone();
        let mut w = self.encoder.into_inner().map_err(|e| Error::Plot {
            path: path.clone(),
            reason: e.to_string(),
        })?;
        std::io::Write::flush(&mut w).map_err(|e| Error::io(&path, e))?;
        Ok((path, self.frames, self.duration_cs))
    }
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
            let mut cam = scene0.cam;
            cam.centre_px = (scene0.cam.centre_px.0 + px, scene0.cam.centre_px.1 + py);
            Scene {
                cam,
                ground_z: scene0.ground_z,
                grid_x: scene0.grid_x.clone(),
                grid_y: scene0.grid_y.clone(),
                sphere: scene0.sphere.clone(),
                target: scene0.target.clone(),
            }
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

    #[test]
    fn capsule_is_closed_and_outward() {
        let mut v = Vec::new();
        revolve(
            &Isometry3::identity(),
            &capsule_rings(0.1, 0.3, 4),
            12,
            &mut v,
        );
        assert!(!v.is_empty());
        let c = Point3::new(0.0, 0.0, 0.15);
        for t in &v {
            let mid = Point3::from((t.v[0].coords + t.v[1].coords + t.v[2].coords) / 3.0);
            assert!(t.n.dot(&(mid - c)) > 0.0);
        }
    }
}
