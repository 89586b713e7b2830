//! The 3-D view: a fixed pinhole camera, flat-shaded triangles and lines drawn back to front
//! (painter's algorithm), the ground grid and shadows.

use nalgebra::{Isometry3, Point3, Vector3};
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::DrawResult;
use crate::mesh::{ArmMesh, Tri3, unit_sphere};
use crate::record::RecordedEpisode;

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

/// The colour of link `i`: orange and light grey, alternating along the arm (KUKA style).
pub fn link_color(i: usize) -> RGBColor {
    if i.is_multiple_of(2) {
        RGBColor(235, 235, 230)
    } else {
        RGBColor(255, 120, 20)
    }
}

/// The spheres (drawn at 75% opacity, shaded).
pub const OBSTACLE_COLOR: RGBColor = RGBColor(220, 40, 40);
/// The target ball (shaded) and its drop line.
pub const TARGET_COLOR: RGBColor = RGBColor(30, 170, 60);
/// The guidance reference's end-effector path.
pub const REFERENCE_COLOR: RGBColor = RGBColor(40, 90, 220);
/// The end effector's trail.
pub const TRAIL_COLOR: RGBColor = RGBColor(150, 40, 170);
/// The ground grid.
pub const GRID_COLOR: RGBColor = RGBColor(215, 215, 215);
/// Radius of the ball drawn at the target, m.
pub const TARGET_RADIUS_M: f64 = 0.03;

/// The scene a 3-D panel shows, shared by its frames: the camera (fixed, fitted to everything
/// the frames show) and the ground grid.
#[derive(Debug, Clone)]
pub struct Scene {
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
    /// The scene of `episodes` (one panel, or several sharing a camera) in the panel
    /// `(x0, y0, width, height)` of the picture, pixels: the camera looks from the fixed
    /// direction at the arm over the episodes (about 40 frames of each, and the last), the
    /// spheres, the targets, the references and the ground grid under them, and fits them
    /// into the panel (92% of its width or 88% of its height, whichever binds).
    pub fn new(
        mesh: &ArmMesh,
        episodes: &[&RecordedEpisode],
        panel: (f64, f64, f64, f64),
    ) -> Scene {
        let mut pts: Vec<Vector3<f64>> = Vec::new();
        for ep in episodes {
            let stride = (ep.frames.len() / 40).max(1);
            for f in ep.frames.iter().step_by(stride).chain(ep.frames.last()) {
                mesh.vertices(&f.link_poses, &mut pts);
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
        Scene::from_points(pts, panel)
    }

    /// The scene that shows `pts` (world points, m) in `panel`, over the ground grid under
    /// them.
    pub(crate) fn from_points(mut pts: Vec<Vector3<f64>>, panel: (f64, f64, f64, f64)) -> Scene {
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

    /// The same scene moved by `(dx, dy)` pixels in the picture (the panels of a side-by-side
    /// picture share one camera).
    pub fn shifted(&self, dx: f64, dy: f64) -> Scene {
        let mut s = self.clone();
        s.cam.centre_px = (s.cam.centre_px.0 + dx, s.cam.centre_px.1 + dy);
        s
    }

    fn ground_line(&self, a: Vector3<f64>, b: Vector3<f64>) -> Option<[(i32, i32); 2]> {
        Some([self.cam.project(&a)?.0, self.cam.project(&b)?.0])
    }

    /// Draws the ground grid (0.2 m squares) and the world's x (red) and y (green) axes at the
    /// base; static: drawn once into the background of an animation.
    ///
    /// # Errors
    ///
    /// What plotters reports.
    pub fn draw_grid(&self, root: &DrawingArea<BitMapBackend<'_>, Shift>) -> DrawResult {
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
            root.draw(&PathElement::new(l.to_vec(), GRID_COLOR.stroke_width(1)))?;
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

    /// Draws frame `k` of `ep` (the last one when `k` is past it) over the background: the
    /// shadows of the spheres and the target, then, back to front, the arm (`mesh` placed with
    /// the frame's link poses), the spheres and their sweep segments, the target and its drop
    /// line, the reference and the end effector's trail up to frame `k`.
    ///
    /// # Errors
    ///
    /// What plotters reports.
    pub fn draw_frame(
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
            p.mesh(&self.sphere, &pose, *r, OBSTACLE_COLOR, 0.75);
        }
        for (a, b) in &ep.obstacle_segments_m {
            p.polyline(&[*a, *b], BLACK.mix(0.25), 1);
        }
        let t = ep.target_m;
        p.mesh(
            &self.target,
            &Isometry3::translation(t[0], t[1], t[2]),
            TARGET_RADIUS_M,
            TARGET_COLOR,
            1.0,
        );
        p.polyline(&[t, [t[0], t[1], self.ground_z]], TARGET_COLOR.mix(0.5), 1);
        p.polyline(&ep.reference_m, REFERENCE_COLOR.mix(0.75), 2);
        let trail: Vec<[f64; 3]> = ep.frames[..=k.min(ep.frames.len() - 1)]
            .iter()
            .map(|f| f.ee_m)
            .collect();
        p.polyline(&trail, TRAIL_COLOR.mix(0.9), 2);
        p.draw(root)
    }
}
