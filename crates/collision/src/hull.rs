//! Convex hulls fitted to a robot's link meshes, and the support planes that bound a point's
//! signed distance to a hull from below.
//!
//! A [`LinkHull`] is the convex hull of one link's mesh (what PyBullet collides with) plus a set
//! of its support planes. Every support plane `n·x = h(n)` touches the hull and leaves it on one
//! side, so `max_i (n_i·p - h_i)` never exceeds the hull's signed distance at `p`: it is exact
//! where the nearest feature is one of the planes' faces and a little short elsewhere. The
//! planes are chosen by [`LinkHull::fit`] (greedy cutting planes against exact distances), and
//! the result is committed data ([`HullSet::kuka_iiwa`]).

use std::sync::{Arc, OnceLock};

use nalgebra::{Isometry3, Point3, Vector3};
use serde::{Deserialize, Serialize};
use veer_kinematics::{KinematicSignature, Lanes, Robot};

use crate::shape::CollisionShape;
use crate::{CollisionError, Result};

/// Four support planes, structure of arrays (unit normals, offsets `h`, link frame).
#[derive(Debug, Clone, Copy, PartialEq)]
struct PlaneChunk {
    nx: [f64; 4],
    ny: [f64; 4],
    nz: [f64; 4],
    h: [f64; 4],
}

/// A padding plane: `0·p - inf` never wins the maximum.
const PAD: (Vector3<f64>, f64) = (Vector3::new(0.0, 0.0, 0.0), f64::INFINITY);

/// Support planes of a convex body, evaluated four at a time.
#[derive(Debug, Clone, PartialEq)]
pub struct SupportPlanes {
    chunks: Vec<PlaneChunk>,
    len: usize,
}

impl SupportPlanes {
    /// Planes `n·x = h` from unit normals and offsets (m).
    pub fn new(planes: &[(Vector3<f64>, f64)]) -> Self {
        let chunks = planes
            .chunks(4)
            .map(|c| {
                let at = |k: usize| c.get(k).copied().unwrap_or(PAD);
                PlaneChunk {
                    nx: std::array::from_fn(|k| at(k).0.x),
                    ny: std::array::from_fn(|k| at(k).0.y),
                    nz: std::array::from_fn(|k| at(k).0.z),
                    h: std::array::from_fn(|k| at(k).1),
                }
            })
            .collect();
        Self {
            chunks,
            len: planes.len(),
        }
    }

    /// Number of planes.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether there are no planes.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Plane `i` as (unit normal, offset in m).
    pub fn plane(&self, i: usize) -> Option<(Vector3<f64>, f64)> {
        (i < self.len).then(|| {
            let c = &self.chunks[i / 4];
            let k = i % 4;
            (Vector3::new(c.nx[k], c.ny[k], c.nz[k]), c.h[k])
        })
    }

    /// `max_i (n_i·p - h_i)`: a lower bound of the body's signed distance at `p` (m, `-inf`
    /// without planes).
    #[inline]
    #[allow(clippy::needless_range_loop)] // lane-indexed on purpose: it vectorises
    pub fn lower_bound(&self, p: &Point3<f64>) -> f64 {
        let mut m = [f64::NEG_INFINITY; 4];
        for c in &self.chunks {
            for k in 0..4 {
                let v = c.nx[k] * p.x + c.ny[k] * p.y + c.nz[k] * p.z - c.h[k];
                m[k] = if v > m[k] { v } else { m[k] };
            }
        }
        m[0].max(m[1]).max(m[2].max(m[3]))
    }

    /// [`Self::lower_bound`] of `L` points at once (`p[axis][lane]`).
    #[inline(always)]
    pub(crate) fn lower_bound_lanes<const L: usize>(&self, p: &[Lanes<L>; 3]) -> Lanes<L> {
        let mut m = [f64::NEG_INFINITY; L];
        for c in &self.chunks {
            for k in 0..4 {
                for l in 0..L {
                    let v = c.nx[k] * p[0][l] + c.ny[k] * p[1][l] + c.nz[k] * p[2][l] - c.h[k];
                    m[l] = if v > m[l] { v } else { m[l] };
                }
            }
        }
        m
    }

    /// The plane that gives [`Self::lower_bound`] at `p`: (value, its unit normal).
    pub(crate) fn best(&self, p: &Point3<f64>) -> (f64, Vector3<f64>) {
        (0..self.len)
            .filter_map(|i| self.plane(i))
            .map(|(n, h)| (n.dot(&p.coords) - h, n))
            .fold((f64::NEG_INFINITY, Vector3::z()), |a, b| {
                if b.0 > a.0 { b } else { a }
            })
    }
}

/// The hull's bounds are those of the hull grown by this, m: 10 µm, so that they stay at or
/// below PyBullet's distances plus its 1 mm margin, which its own GJK meets to 6 µm.
const INFLATION_M: f64 = 1e-5;

/// Points whose known lower bound is at least this far (m) also get the support map's bound:
/// there the planes fall short (by about `d θ²/8` for normals `θ` apart) and the map's
/// fixed-point steps converge quickly. Nearer, the fitted planes suffice.
const MAP_FROM_M: f64 = 0.05;

/// Grid points per cube-face edge of a [`SupportMap`].
const MAP_CELLS: usize = 32;

/// Fixed-point steps of [`SupportMap::lower_bound`].
const MAP_STEPS: usize = 3;

/// A convex body's support function `h(u) = max_v u·v` tabulated on the six faces of a cube
/// (`MAP_CELLS` cells per edge), with the vertex attaining each value.
///
/// Support functions are sublinear, so for a direction `u` inside a triangle of grid
/// directions `a, b, c` (`u = α a + β b + γ c`, all weights non-negative) the interpolation
/// `α h(a) + β h(b) + γ h(c)` is an upper bound of `h(u)`, and `u·p - that` a lower bound of the
/// body's signed distance at `p` for any unit `u`. [`Self::lower_bound`] aims `u` from the body
/// at `p` and sharpens it by a few fixed-point steps (`u` from the support vertex towards `p`):
/// near-exact for points outside, whatever their distance, at the cost of a few lookups.
#[derive(Debug, Clone)]
struct SupportMap {
    /// `h[face][i][j]` at the grid direction (face coordinates on the cube `|u|_inf = 1`).
    h: Vec<f64>,
    /// The vertex attaining it.
    vertex: Vec<u32>,
    vertices: Vec<Point3<f64>>,
    center: Point3<f64>,
}

/// The grid direction of face `f` (axis `f / 2`, sign `+` for even `f`) at grid point `(i, j)`.
fn map_direction(f: usize, i: usize, j: usize) -> Vector3<f64> {
    let a = -1.0 + 2.0 * i as f64 / MAP_CELLS as f64;
    let b = -1.0 + 2.0 * j as f64 / MAP_CELLS as f64;
    let sign = if f.is_multiple_of(2) { 1.0 } else { -1.0 };
    match f / 2 {
        0 => Vector3::new(sign, a, b),
        1 => Vector3::new(a, sign, b),
        _ => Vector3::new(a, b, sign),
    }
}

impl SupportMap {
    fn new(vertices: &[Point3<f64>]) -> Self {
        let g = MAP_CELLS + 1;
        let mut h = Vec::with_capacity(6 * g * g);
        let mut vertex = Vec::with_capacity(6 * g * g);
        for f in 0..6 {
            for i in 0..g {
                for j in 0..g {
                    let d = map_direction(f, i, j);
                    let (k, v) = vertices
                        .iter()
                        .enumerate()
                        .map(|(k, v)| (k, d.dot(&v.coords)))
                        .fold((0, f64::NEG_INFINITY), |a, b| if b.1 > a.1 { b } else { a });
                    h.push(v);
                    vertex.push(k as u32);
                }
            }
        }
        let center = Point3::from(
            vertices.iter().map(|v| v.coords).sum::<Vector3<f64>>() / vertices.len().max(1) as f64,
        );
        Self {
            h,
            vertex,
            vertices: vertices.to_vec(),
            center,
        }
    }

    /// An upper bound of `h(u)` for a unit `u`, and a vertex near the support point.
    #[inline]
    fn support_upper(&self, u: &Vector3<f64>) -> (f64, usize) {
        let (ax, ay, az) = (u.x.abs(), u.y.abs(), u.z.abs());
        let (f, m, a, b) = if ax >= ay && ax >= az {
            (usize::from(u.x < 0.0), ax, u.y, u.z)
        } else if ay >= az {
            (2 + usize::from(u.y < 0.0), ay, u.x, u.z)
        } else {
            (4 + usize::from(u.z < 0.0), az, u.x, u.y)
        };
        let n = MAP_CELLS as f64;
        // grid coordinates in [0, n]; truncation is floor for them (no libm call)
        let half = 0.5 * n / m;
        let sa = ((a * half) + 0.5 * n).clamp(0.0, n);
        let sb = ((b * half) + 0.5 * n).clamp(0.0, n);
        let (i, j) = (
            (sa as usize).min(MAP_CELLS - 1),
            (sb as usize).min(MAP_CELLS - 1),
        );
        let (ta, tb) = (sa - i as f64, sb - j as f64);
        let g = MAP_CELLS + 1;
        let base = f * g * g + i * g + j;
        let (h00, h10, h01, h11) = (
            self.h[base],
            self.h[base + g],
            self.h[base + 1],
            self.h[base + g + 1],
        );
        let hu = if ta + tb <= 1.0 {
            (1.0 - ta - tb) * h00 + ta * h10 + tb * h01
        } else {
            (ta + tb - 1.0) * h11 + (1.0 - tb) * h10 + (1.0 - ta) * h01
        };
        // any vertex near the support point serves the next step: the nearest corner's
        let near = base + usize::from(ta >= 0.5) * g + usize::from(tb >= 0.5);
        // `u / m` lies on the face, and h is positively homogeneous
        (hu * m, self.vertex[near] as usize)
    }

    /// A lower bound of the body's signed distance at `p` (`-inf` when `p` is the centre),
    /// with the direction `u` that gave it.
    #[inline]
    fn lower_bound(&self, p: &Point3<f64>) -> (f64, Vector3<f64>) {
        let mut from = self.center;
        let mut last: Option<Point3<f64>> = None;
        let mut best = (f64::NEG_INFINITY, Vector3::z());
        for _ in 0..MAP_STEPS {
            let d = p - from;
            let len2 = d.norm_squared();
            if len2 <= 1e-24 {
                break;
            }
            let u = d * (1.0 / len2.sqrt());
            let (h, v) = self.support_upper(&u);
            let b = u.dot(&p.coords) - h;
            if b > best.0 {
                best = (b, u);
            }
            // Aim the next direction from the nearest point of the segment between the last
            // two support vertices (a GJK step): where the nearest feature is an edge, the
            // support vertex alone would swing between its ends.
            let x = self.vertices[v];
            from = match last {
                Some(a) => {
                    let ab = x - a;
                    let t = ab.norm_squared();
                    let t = if t > 0.0 {
                        ((p - a).dot(&ab) / t).clamp(0.0, 1.0)
                    } else {
                        0.0
                    };
                    a + ab * t
                }
                None => x,
            };
            last = Some(x);
        }
        best
    }
}

/// How [`LinkHull::fit`] chooses support planes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FitOptions {
    /// Candidate directions spread evenly over the sphere, besides the hull's face normals.
    pub directions: usize,
    /// Test points, placed off the hull at distances in `[min_distance_m, max_distance_m]`.
    pub test_points: usize,
    /// Smallest signed distance of a test point (negative: inside), m.
    pub min_distance_m: f64,
    /// Largest signed distance of a test point, m.
    pub max_distance_m: f64,
    /// Stop adding planes once every test point's bound is within this of its distance, m.
    pub tolerance_m: f64,
    /// Most planes per link.
    pub max_planes: usize,
    /// Seed of the test points.
    pub seed: u64,
}

impl Default for FitOptions {
    fn default() -> Self {
        Self {
            directions: 4000,
            test_points: 20_000,
            min_distance_m: -0.05,
            max_distance_m: 0.6,
            tolerance_m: 0.001,
            max_planes: 64,
            seed: 0,
        }
    }
}

/// How tight a fitted [`LinkHull`] is on fresh test points (the bound is never above the hull
/// distance; these are how far below it goes), m.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct FitReport {
    /// Number of hull vertices.
    pub vertices: usize,
    /// Number of support planes chosen.
    pub planes: usize,
    /// Number of validation points.
    pub points: usize,
    /// Median shortfall of the combined bound (primitives and planes).
    pub median_error_m: f64,
    /// 99th percentile shortfall.
    pub p99_error_m: f64,
    /// Largest shortfall.
    pub max_error_m: f64,
    /// How far the hull's farthest vertex lies outside the link's primitives (0: they enclose it).
    pub primitives_excess_m: f64,
}

/// One link's convex hull with its support planes (link frame).
#[derive(Debug, Clone)]
pub struct LinkHull {
    name: String,
    shape: CollisionShape,
    planes: SupportPlanes,
    map: SupportMap,
    report: FitReport,
}

/// splitmix64: the fit's own small, seeded stream (no dependency on `rand`).
pub(crate) struct SplitMix(u64);

impl SplitMix {
    pub(crate) fn new(seed: u64) -> Self {
        Self(seed)
    }

    pub(crate) fn next_f64(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }

    fn unit_vector(&mut self) -> Vector3<f64> {
        let z = 2.0 * self.next_f64() - 1.0;
        let phi = std::f64::consts::TAU * self.next_f64();
        let r = (1.0 - z * z).max(0.0).sqrt();
        Vector3::new(r * phi.cos(), r * phi.sin(), z)
    }
}

/// `n` directions spread evenly over the unit sphere (Fibonacci lattice).
pub(crate) fn fibonacci_directions(n: usize) -> Vec<Vector3<f64>> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let r = (1.0 - z * z).max(0.0).sqrt();
            let phi = golden * i as f64;
            Vector3::new(r * phi.cos(), r * phi.sin(), z)
        })
        .collect()
}

fn support(vertices: &[Point3<f64>], n: &Vector3<f64>) -> (f64, Point3<f64>) {
    vertices.iter().map(|v| (n.dot(&v.coords), *v)).fold(
        (f64::NEG_INFINITY, Point3::origin()),
        |a, b| {
            if b.0 > a.0 { b } else { a }
        },
    )
}

/// Points off the hull: a random direction `u`, the hull's support point `x` in it, and
/// `x + s u` with `s` uniform in the range (for `s >= 0` the hull distance is exactly `s`). Every
/// normal cone (faces, edges, vertices) is hit in proportion to its solid angle.
fn test_points(
    shape: &CollisionShape,
    vertices: &[Point3<f64>],
    options: &FitOptions,
    seed: u64,
) -> Vec<(Point3<f64>, f64)> {
    let mut rng = SplitMix(seed);
    (0..options.test_points)
        .map(|_| {
            let u = rng.unit_vector();
            let (_, x) = support(vertices, &u);
            let s = options.min_distance_m
                + (options.max_distance_m - options.min_distance_m) * rng.next_f64();
            let p = x + u * s;
            (p, shape.signed_distance_to_point(&p))
        })
        .collect()
}

fn primitives_bound(primitives: &[CollisionShape], p: &Point3<f64>) -> f64 {
    if primitives.is_empty() {
        return f64::NEG_INFINITY;
    }
    primitives
        .iter()
        .map(|s| s.signed_distance_to_point(p))
        .fold(f64::INFINITY, f64::min)
}

/// A capsule enclosing `vertices` (so their convex hull): along their principal axis, its
/// radius their largest distance from that axis, its ends as close together as that radius
/// allows; the broad phase of a fitted link whose URDF gives no primitives (meshes only).
pub fn enclosing_capsule(vertices: &[Point3<f64>]) -> CollisionShape {
    let n = vertices.len().max(1) as f64;
    let c = vertices.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n;
    let cov = vertices.iter().fold(nalgebra::Matrix3::zeros(), |a, p| {
        let d = p.coords - c;
        a + d * d.transpose()
    });
    let eig = nalgebra::SymmetricEigen::new(cov);
    let k = eig.eigenvalues.imax();
    let axis = eig.eigenvectors.column(k).into_owned();
    let axis = axis.try_normalize(1e-12).unwrap_or_else(Vector3::z);
    // (position along the axis, distance from it) of each vertex
    let tr: Vec<(f64, f64)> = vertices
        .iter()
        .map(|p| {
            let d = p.coords - c;
            let t = d.dot(&axis);
            (t, (d - axis * t).norm())
        })
        .collect();
    let r = tr.iter().map(|v| v.1).fold(0.0, f64::max);
    let reach = |rho: f64| (r * r - rho * rho).max(0.0).sqrt();
    let a = tr
        .iter()
        .map(|&(t, rho)| t + reach(rho))
        .fold(f64::INFINITY, f64::min);
    let b = tr
        .iter()
        .map(|&(t, rho)| t - reach(rho))
        .fold(f64::NEG_INFINITY, f64::max);
    let (a, b) = if a <= b {
        (a, b)
    } else {
        (0.5 * (a + b), 0.5 * (a + b))
    };
    // when the ends had to meet, the radius must cover the farthest vertex from that point
    let r = if a == b {
        vertices
            .iter()
            .map(|p| (p.coords - (c + axis * a)).norm())
            .fold(r, f64::max)
    } else {
        r
    };
    // 1 nm more, so that rounding keeps every vertex inside
    CollisionShape::capsule(
        Point3::from(c + axis * a),
        Point3::from(c + axis * b),
        r + 1e-9,
    )
}

/// Rounds to 1e-9 (what the data file keeps): offsets up, so that the planes still support the hull.
fn round_plane(n: &Vector3<f64>, vertices: &[Point3<f64>]) -> (Vector3<f64>, f64) {
    let r = |x: f64| (x * 1e9).round() / 1e9;
    let n = Vector3::new(r(n.x), r(n.y), r(n.z));
    let n = n / n.norm();
    let (hmax, _) = support(vertices, &n);
    (n, (hmax * 1e9).ceil() / 1e9)
}

impl LinkHull {
    /// A hull from its vertices (link frame) and support planes, checked: every plane must
    /// leave every vertex on its inner side (within 1e-9 m).
    pub fn new(
        name: impl Into<String>,
        vertices_m: &[Point3<f64>],
        planes: &[(Vector3<f64>, f64)],
        report: FitReport,
    ) -> Result<Self> {
        let name = name.into();
        let bad = |what: String| CollisionError::Unsupported {
            link: name.clone(),
            what,
            hint: "regenerate the hull data with LinkHull::fit",
        };
        let shape = CollisionShape::convex_hull(Isometry3::identity(), vertices_m)
            .ok_or_else(|| bad("a degenerate convex hull".into()))?;
        for (i, (n, h)) in planes.iter().enumerate() {
            let ok = n.iter().all(|x| x.is_finite()) && h.is_finite();
            if !ok || (n.norm() - 1.0).abs() > 1e-6 {
                return Err(bad(format!(
                    "support plane {i} is not a unit normal and an offset"
                )));
            }
            let (hmax, _) = support(vertices_m, n);
            if hmax > h + 1e-9 {
                return Err(bad(format!(
                    "support plane {i} cuts the hull by {:.3e} m",
                    hmax - h
                )));
            }
        }
        let vertices = hull_vertices(&shape);
        let map = SupportMap::new(&vertices);
        Ok(Self {
            name,
            shape,
            planes: SupportPlanes::new(planes),
            map,
            report,
        })
    }

    /// Fits support planes to the convex hull of `vertices_m` (link frame).
    ///
    /// `primitives` are the link's enclosing primitives: the bound used at query time is the
    /// larger of theirs and the planes', so planes are only spent where the primitives are loose.
    /// Greedy cutting planes: while some test point's bound is more than `tolerance_m` below its
    /// exact hull distance, the candidate plane (hull face normals and evenly spread directions,
    /// each at its support offset) that raises that point's bound most is added.
    pub fn fit(
        name: impl Into<String>,
        vertices_m: &[Point3<f64>],
        primitives: &[CollisionShape],
        options: &FitOptions,
    ) -> Result<Self> {
        let name = name.into();
        let shape =
            CollisionShape::convex_hull(Isometry3::identity(), vertices_m).ok_or_else(|| {
                CollisionError::Unsupported {
                    link: name.clone(),
                    what: "a degenerate convex hull".into(),
                    hint: "a mesh needs at least four vertices not in one plane",
                }
            })?;
        #[allow(clippy::expect_used)]
        let poly = shape
            .parry_shape()
            .as_convex_polyhedron()
            .expect("a convex hull shape is a polyhedron");
        let verts: Vec<Point3<f64>> = poly
            .points()
            .iter()
            .map(|v| Point3::new(v.x, v.y, v.z))
            .collect();
        let excess = verts
            .iter()
            .map(|v| primitives_bound(primitives, v))
            .fold(0.0, f64::max);
        let mut dirs: Vec<Vector3<f64>> = poly
            .faces()
            .iter()
            .map(|f| Vector3::new(f.normal.x, f.normal.y, f.normal.z))
            .collect();
        dirs.extend(fibonacci_directions(options.directions));
        let cands: Vec<(Vector3<f64>, f64)> = dirs.iter().map(|n| round_plane(n, &verts)).collect();
        // The primitives only join the bound when they enclose the hull (else it could overshoot).
        let prims = if excess <= 1e-9 { primitives } else { &[] };
        let map = SupportMap::new(&verts);
        let points = test_points(&shape, &verts, options, options.seed);
        // The bound as the queries compute it: the primitives raised by each plane (`planes`),
        // then by the map where that is at least `MAP_FROM_M`.
        let maps: Vec<f64> = points
            .iter()
            .map(|(p, _)| map.lower_bound(p).0 - INFLATION_M)
            .collect();
        let mut planes: Vec<f64> = points
            .iter()
            .map(|(p, _)| primitives_bound(prims, p))
            .collect();
        let with_map = |planes: f64, map: f64| {
            if planes >= MAP_FROM_M {
                planes.max(map)
            } else {
                planes
            }
        };
        let mut bound: Vec<f64> = planes
            .iter()
            .zip(&maps)
            .map(|(b, m)| with_map(*b, *m))
            .collect();
        let mut chosen: Vec<(Vector3<f64>, f64)> = Vec::new();
        while chosen.len() < options.max_planes {
            let (worst, err) = points
                .iter()
                .zip(&bound)
                .enumerate()
                .map(|(i, ((_, d), b))| (i, d - b))
                .fold((0, f64::NEG_INFINITY), |a, b| if b.1 > a.1 { b } else { a });
            if err <= options.tolerance_m + INFLATION_M {
                break;
            }
            let p = points[worst].0;
            let Some(&best) = cands
                .iter()
                .max_by(|a, b| (a.0.dot(&p.coords) - a.1).total_cmp(&(b.0.dot(&p.coords) - b.1)))
            else {
                break;
            };
            chosen.push(best);
            for (i, (q, _)) in points.iter().enumerate() {
                planes[i] = planes[i].max(best.0.dot(&q.coords) - best.1 - INFLATION_M);
                bound[i] = with_map(planes[i], maps[i]);
            }
        }
        // Validation on fresh points, with the bound the queries use.
        let fitted = Self::new(name.clone(), &verts, &chosen, FitReport::default())?;
        let check = test_points(&shape, &verts, options, options.seed ^ 0x5EED);
        let mut errors: Vec<f64> = check
            .iter()
            .map(|(p, d)| d - fitted.lower_bound(p, primitives_bound(prims, p)))
            .collect();
        errors.sort_by(f64::total_cmp);
        let q = |f: f64| errors[((errors.len() - 1) as f64 * f).round() as usize];
        let report = FitReport {
            vertices: verts.len(),
            planes: chosen.len(),
            points: errors.len(),
            median_error_m: q(0.5),
            p99_error_m: q(0.99),
            max_error_m: q(1.0),
            primitives_excess_m: excess,
        };
        Self::new(name, &verts, &chosen, report)
    }

    /// The link's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The hull as a collision shape (link frame), for parry's exact queries.
    pub fn shape(&self) -> &CollisionShape {
        &self.shape
    }

    /// The support planes.
    pub fn planes(&self) -> &SupportPlanes {
        &self.planes
    }

    /// How the planes were fitted.
    pub fn report(&self) -> &FitReport {
        &self.report
    }

    /// The hull's vertices (link frame).
    pub fn vertices_m(&self) -> Vec<Point3<f64>> {
        hull_vertices(&self.shape)
    }

    /// A lower bound of the hull's signed distance at `p` (link frame, m), given another lower
    /// bound `known` (the link's primitives'; `-inf` if none): the largest of it, the support
    /// planes' bound and, for points at least 5 cm away by the larger of those two, the
    /// support map's.
    #[inline]
    pub fn lower_bound(&self, p: &Point3<f64>, known: f64) -> f64 {
        self.map_bound(p, self.planes_bound(p, known))
    }

    /// The first, cheap stage of [`Self::lower_bound`]: `known` raised by the planes.
    #[inline]
    pub(crate) fn planes_bound(&self, p: &Point3<f64>, known: f64) -> f64 {
        known.max(self.planes.lower_bound(p) - INFLATION_M)
    }

    /// The second stage of [`Self::lower_bound`]: `bound` (the first stage's) raised by the
    /// support map where it says the point is far enough.
    #[inline]
    pub(crate) fn map_bound(&self, p: &Point3<f64>, bound: f64) -> f64 {
        if bound >= MAP_FROM_M {
            bound.max(self.map.lower_bound(p).0 - INFLATION_M)
        } else {
            bound
        }
    }

    /// [`Self::lower_bound`] with the outward direction that gave it (the witness on the hull's
    /// side is `p - value * direction`).
    pub(crate) fn lower_bound_witness(&self, p: &Point3<f64>) -> (f64, Vector3<f64>) {
        let a = self.planes.best(p);
        let b = self.map.lower_bound(p);
        let (v, n) = if a.0 >= b.0 { a } else { b };
        (v - INFLATION_M, n)
    }

    /// [`Self::lower_bound`] of `L` points at once (`p[axis][lane]`).
    #[inline(always)]
    pub(crate) fn lower_bound_lanes<const L: usize>(
        &self,
        p: &[Lanes<L>; 3],
        known: &Lanes<L>,
    ) -> Lanes<L> {
        let mut b = self.planes.lower_bound_lanes(p);
        for (l, b) in b.iter_mut().enumerate() {
            *b = known[l].max(*b - INFLATION_M);
            if *b >= MAP_FROM_M {
                let q = Point3::new(p[0][l], p[1][l], p[2][l]);
                *b = self.map_bound(&q, *b);
            }
        }
        b
    }
}

fn hull_vertices(shape: &CollisionShape) -> Vec<Point3<f64>> {
    #[allow(clippy::expect_used)]
    let poly = shape
        .parry_shape()
        .as_convex_polyhedron()
        .expect("a convex hull shape is a polyhedron");
    poly.points()
        .iter()
        .map(|v| Point3::new(v.x, v.y, v.z))
        .collect()
}

/// One link of the data file.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct LinkHullData {
    name: String,
    report: FitReport,
    vertices_m: Vec<[f64; 3]>,
    /// `[nx, ny, nz, h_m]`
    planes: Vec<[f64; 4]>,
}

/// The data file: a robot's fitted hulls, with where they came from.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct HullSetData {
    robot: String,
    source: String,
    options: FitOptions,
    kinematics: KinematicSignature,
    links: Vec<LinkHullData>,
}

/// Fitted hulls of a robot's links, by link name (see [`LinkHull`]), with the kinematics of the
/// robot they were fitted for: a model uses them only on a robot with the same links, joints
/// and limits ([`crate::RobotCollisionModel::from_robot_with_hulls`]).
#[derive(Debug, Clone)]
pub struct HullSet {
    robot: String,
    source: String,
    options: FitOptions,
    kinematics: KinematicSignature,
    links: Vec<Arc<LinkHull>>,
}

impl HullSet {
    /// A set from links fitted to `robot`'s meshes; `description` names the robot and `source`
    /// the meshes.
    pub fn new(
        robot: &Robot,
        description: impl Into<String>,
        source: impl Into<String>,
        options: FitOptions,
        links: Vec<LinkHull>,
    ) -> Self {
        Self {
            robot: description.into(),
            source: source.into(),
            options,
            kinematics: robot.signature(),
            links: links.into_iter().map(Arc::new).collect(),
        }
    }

    /// Fits a hull to every link of `meshes` (a model of `robot` built from a URDF whose links'
    /// collision elements are meshes, as [`ModelGeometry::Primitives`] reads them: one convex
    /// hull each) with [`LinkHull::fit`], against the same link's shapes in `primitives` (the
    /// URDF the hulls will refine, [`ModelGeometry::Fitted`]; `None` for a robot described by
    /// meshes only, whose fitted links get [`enclosing_capsule`]s). Links without one mesh
    /// element are left out. `description` names the
    /// robot and `source` the meshes; the set records `robot`'s kinematics.
    ///
    /// [`ModelGeometry::Primitives`]: crate::ModelGeometry::Primitives
    /// [`ModelGeometry::Fitted`]: crate::ModelGeometry::Fitted
    pub fn fit(
        robot: &Robot,
        meshes: &crate::RobotCollisionModel,
        primitives: Option<&crate::RobotCollisionModel>,
        description: impl Into<String>,
        source: impl Into<String>,
        options: &FitOptions,
    ) -> Result<Self> {
        let mut links = Vec::new();
        for link in meshes.links() {
            let [shape] = link.shapes() else {
                continue;
            };
            let crate::ShapeKind::ConvexHull {
                link_from_shape, ..
            } = shape.kind()
            else {
                continue;
            };
            let vertices: Vec<Point3<f64>> = hull_vertices(shape)
                .iter()
                .map(|v| link_from_shape * v)
                .collect();
            let capsule = [enclosing_capsule(&vertices)];
            let prims = match primitives {
                Some(p) => p.links()[p.link_index(link.name())?].shapes(),
                None => &capsule,
            };
            links.push(LinkHull::fit(link.name(), &vertices, prims, options)?);
        }
        Ok(Self::new(robot, description, source, *options, links))
    }

    /// The built-in KUKA iiwa's hulls, fitted to PyBullet's `kuka_iiwa` collision meshes by the
    /// `fit_iiwa` example (`data/kuka_iiwa_hulls.json`).
    pub fn kuka_iiwa() -> &'static HullSet {
        static SET: OnceLock<HullSet> = OnceLock::new();
        #[allow(clippy::expect_used)]
        SET.get_or_init(|| {
            HullSet::from_json(include_str!("../data/kuka_iiwa_hulls.json"))
                .expect("the built-in hull data is valid")
        })
    }

    /// Reads a set written by [`Self::to_json`].
    pub fn from_json(text: &str) -> Result<Self> {
        let data: HullSetData =
            serde_json::from_str(text).map_err(|e| CollisionError::Unsupported {
                link: String::new(),
                what: format!("hull data: {e}"),
                hint: "regenerate the hull data with the fit_iiwa example",
            })?;
        let links = data
            .links
            .into_iter()
            .map(|l| {
                let v: Vec<Point3<f64>> = l.vertices_m.iter().map(|p| Point3::from(*p)).collect();
                let planes: Vec<(Vector3<f64>, f64)> = l
                    .planes
                    .iter()
                    .map(|p| (Vector3::new(p[0], p[1], p[2]), p[3]))
                    .collect();
                LinkHull::new(l.name, &v, &planes, l.report).map(Arc::new)
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Self {
            robot: data.robot,
            source: data.source,
            options: data.options,
            kinematics: data.kinematics,
            links,
        })
    }

    /// The set as JSON (vertices and planes rounded to 1e-9 m, planes offset outwards so that
    /// they still support the hull).
    pub fn to_json(&self) -> String {
        let r = |x: f64| (x * 1e9).round() / 1e9;
        let links = self
            .links
            .iter()
            .map(|l| {
                let v = l.vertices_m();
                let v: Vec<Point3<f64>> = v.iter().map(|p| p.map(r)).collect();
                LinkHullData {
                    name: l.name.clone(),
                    report: l.report,
                    vertices_m: v.iter().map(|p| [p.x, p.y, p.z]).collect(),
                    planes: (0..l.planes.len())
                        .filter_map(|i| l.planes.plane(i))
                        .map(|(n, _)| {
                            let (n, h) = round_plane(&n, &v);
                            [n.x, n.y, n.z, h]
                        })
                        .collect(),
                }
            })
            .collect();
        let data = HullSetData {
            robot: self.robot.clone(),
            source: self.source.clone(),
            options: self.options,
            kinematics: self.kinematics.clone(),
            links,
        };
        #[allow(clippy::expect_used)]
        serde_json::to_string_pretty(&data).expect("plain data serialises")
    }

    /// The robot the hulls belong to.
    pub fn robot(&self) -> &str {
        &self.robot
    }

    /// Where the meshes came from.
    pub fn source(&self) -> &str {
        &self.source
    }

    /// The options of the fit.
    pub fn options(&self) -> &FitOptions {
        &self.options
    }

    /// The kinematics of the robot the hulls were fitted for.
    pub fn kinematics(&self) -> &KinematicSignature {
        &self.kinematics
    }

    /// All links.
    pub fn links(&self) -> &[Arc<LinkHull>] {
        &self.links
    }

    /// The hull of the link called `name`.
    pub fn get(&self, name: &str) -> Option<&Arc<LinkHull>> {
        self.links.iter().find(|l| l.name == name)
    }
}
