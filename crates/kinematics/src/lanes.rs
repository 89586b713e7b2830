//! FK of several configurations at once, in structure-of-arrays form: every operation runs over
//! `L` lanes, so the compiler puts the arithmetic on vector registers (the scalar FK is one long
//! chain of dependent products, and leaves most of the floating-point units idle).

use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion};

use crate::robot::{Motion, Robot};

/// `L` values, one per lane.
pub type Lanes<const L: usize> = [f64; L];

/// `L` poses side by side: lane `k` of every field is pose `k`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseLanes<const L: usize> {
    /// Unit quaternion `(w, i, j, k)` of each rotation.
    pub rotation: [Lanes<L>; 4],
    /// Translation `(x, y, z)`, m.
    pub translation: [Lanes<L>; 3],
}

#[inline(always)]
fn map<const L: usize>(f: impl Fn(usize) -> f64) -> Lanes<L> {
    std::array::from_fn(f)
}

impl<const L: usize> PoseLanes<L> {
    /// The identity in every lane.
    pub const IDENTITY: Self = Self {
        rotation: [[1.0; L], [0.0; L], [0.0; L], [0.0; L]],
        translation: [[0.0; L]; 3],
    };

    /// The same pose in every lane.
    pub fn splat(pose: &Isometry3<f64>) -> Self {
        let q = pose.rotation.quaternion();
        let t = pose.translation.vector;
        Self {
            rotation: [[q.w; L], [q.i; L], [q.j; L], [q.k; L]],
            translation: [[t.x; L], [t.y; L], [t.z; L]],
        }
    }

    /// Lane `k` as an isometry. Panics if `k >= L`.
    pub fn lane(&self, k: usize) -> Isometry3<f64> {
        let [w, i, j, z] = self.rotation;
        let [x, y, tz] = self.translation;
        Isometry3::from_parts(
            Translation3::new(x[k], y[k], tz[k]),
            UnitQuaternion::new_unchecked(Quaternion::new(w[k], i[k], j[k], z[k])),
        )
    }

    /// `v` rotated by each lane's rotation (nalgebra's formula: `t = 2 q×v`, `v + w t + q×t`).
    #[inline(always)]
    fn rotate(&self, v: &[Lanes<L>; 3]) -> [Lanes<L>; 3] {
        let [w, qi, qj, qk] = &self.rotation;
        let [vx, vy, vz] = v;
        let tx: Lanes<L> = map(|k| 2.0 * (qj[k] * vz[k] - qk[k] * vy[k]));
        let ty: Lanes<L> = map(|k| 2.0 * (qk[k] * vx[k] - qi[k] * vz[k]));
        let tz: Lanes<L> = map(|k| 2.0 * (qi[k] * vy[k] - qj[k] * vx[k]));
        [
            map(|k| vx[k] + w[k] * tx[k] + (qj[k] * tz[k] - qk[k] * ty[k])),
            map(|k| vy[k] + w[k] * ty[k] + (qk[k] * tx[k] - qi[k] * tz[k])),
            map(|k| vz[k] + w[k] * tz[k] + (qi[k] * ty[k] - qj[k] * tx[k])),
        ]
    }

    /// `self * other`, lane by lane.
    #[inline(always)]
    pub fn compose(&self, other: &Self) -> Self {
        let [aw, ai, aj, ak] = &self.rotation;
        let [bw, bi, bj, bk] = &other.rotation;
        let r = self.rotate(&other.translation);
        let [tx, ty, tz] = &self.translation;
        Self {
            rotation: [
                map(|k| aw[k] * bw[k] - ai[k] * bi[k] - aj[k] * bj[k] - ak[k] * bk[k]),
                map(|k| aw[k] * bi[k] + ai[k] * bw[k] + aj[k] * bk[k] - ak[k] * bj[k]),
                map(|k| aw[k] * bj[k] - ai[k] * bk[k] + aj[k] * bw[k] + ak[k] * bi[k]),
                map(|k| aw[k] * bk[k] + ai[k] * bj[k] - aj[k] * bi[k] + ak[k] * bw[k]),
            ],
            translation: [
                map(|k| tx[k] + r[0][k]),
                map(|k| ty[k] + r[1][k]),
                map(|k| tz[k] + r[2][k]),
            ],
        }
    }

    /// `self * p` of the same point in every lane.
    #[inline(always)]
    pub fn transform_point(&self, p: &Point3<f64>) -> [Lanes<L>; 3] {
        let r = self.rotate(&[[p.x; L], [p.y; L], [p.z; L]]);
        let t = &self.translation;
        [
            map(|k| t[0][k] + r[0][k]),
            map(|k| t[1][k] + r[1][k]),
            map(|k| t[2][k] + r[2][k]),
        ]
    }

    /// `self⁻¹ * p` of the same world point in every lane: the point in each lane's frame.
    #[inline(always)]
    pub fn inverse_transform_point(&self, p: &Point3<f64>) -> [Lanes<L>; 3] {
        let t = &self.translation;
        let d = [
            map(|k| p.x - t[0][k]),
            map(|k| p.y - t[1][k]),
            map(|k| p.z - t[2][k]),
        ];
        let [w, i, j, z] = self.rotation;
        let conj = Self {
            rotation: [w, map(|k| -i[k]), map(|k| -j[k]), map(|k| -z[k])],
            translation: self.translation,
        };
        conj.rotate(&d)
    }
}

/// `sin` and `cos` of half a revolute joint's angle `multiplier * q + offset`, in every lane.
#[inline(always)]
fn half_angle_sin_cos<const L: usize>(
    q: &Lanes<L>,
    multiplier: f64,
    offset: f64,
) -> (Lanes<L>, Lanes<L>) {
    crate::trig::sin_cos_lanes(&map(|k| 0.5 * (multiplier * q[k] + offset)))
}

impl Robot {
    /// FK of `L` configurations at once: `q[v][k]` is variable `v` of configuration `k`, and
    /// `poses[i]` gets `world_from_link` of link `i` in every lane, for the first `links` links.
    /// The same results as [`Robot::fk_unchecked`] per lane, to rounding.
    ///
    /// For hot loops whose inputs are already checked. Panics if a slice is too short.
    #[inline(always)]
    pub fn fk_lanes_unchecked<const L: usize>(
        &self,
        q: &[Lanes<L>],
        poses: &mut [PoseLanes<L>],
        links: usize,
    ) {
        if links == 0 {
            return;
        }
        poses[0] = PoseLanes::IDENTITY;
        for (i, step) in self.steps[..links - 1].iter().enumerate() {
            let fixed = &step.parent_from_joint;
            let f = fixed.rotation.quaternion();
            let ft = fixed.translation.vector;
            let local = match step.motion {
                Motion::Fixed => PoseLanes::splat(fixed),
                Motion::RevoluteZ {
                    var,
                    multiplier,
                    offset,
                } => {
                    let (s, c) = half_angle_sin_cos(&q[var], multiplier, offset);
                    PoseLanes {
                        rotation: [
                            map(|k| f.w * c[k] - f.k * s[k]),
                            map(|k| f.i * c[k] + f.j * s[k]),
                            map(|k| f.j * c[k] - f.i * s[k]),
                            map(|k| f.k * c[k] + f.w * s[k]),
                        ],
                        translation: [[ft.x; L], [ft.y; L], [ft.z; L]],
                    }
                }
                Motion::Revolute {
                    axis,
                    var,
                    multiplier,
                    offset,
                } => {
                    let (s, c) = half_angle_sin_cos(&q[var], multiplier, offset);
                    let r = PoseLanes {
                        rotation: [
                            c,
                            map(|k| axis.x * s[k]),
                            map(|k| axis.y * s[k]),
                            map(|k| axis.z * s[k]),
                        ],
                        translation: [[0.0; L]; 3],
                    };
                    PoseLanes::splat(fixed).compose(&r)
                }
                Motion::Prismatic {
                    axis,
                    var,
                    multiplier,
                    offset,
                } => {
                    let d: Lanes<L> = map(|k| multiplier * q[var][k] + offset);
                    let r = PoseLanes {
                        rotation: PoseLanes::<L>::IDENTITY.rotation,
                        translation: [
                            map(|k| axis.x * d[k]),
                            map(|k| axis.y * d[k]),
                            map(|k| axis.z * d[k]),
                        ],
                    };
                    PoseLanes::splat(fixed).compose(&r)
                }
            };
            poses[i + 1] = poses[step.parent].compose(&local);
        }
    }
}
