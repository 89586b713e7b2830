//! The one place where nalgebra types meet parry's glam types.

use nalgebra::{Isometry3, Point3, Vector3};
use parry3d_f64::math::{Pose, Rotation, Vector};

/// Converts a nalgebra point to a parry vector.
#[inline]
pub fn vec_from_point(p: &Point3<f64>) -> Vector {
    Vector::new(p.x, p.y, p.z)
}

/// Converts a nalgebra vector to a parry vector.
#[inline]
pub fn vec_from_vector(v: &Vector3<f64>) -> Vector {
    Vector::new(v.x, v.y, v.z)
}

/// Converts a parry vector to a nalgebra point.
#[inline]
pub fn point_from_vec(v: Vector) -> Point3<f64> {
    Point3::new(v.x, v.y, v.z)
}

/// Converts a nalgebra isometry to a parry pose.
#[inline]
pub fn pose_from_isometry(iso: &Isometry3<f64>) -> Pose {
    let q = iso.rotation.quaternion();
    pose_from_parts(
        [iso.translation.x, iso.translation.y, iso.translation.z],
        [q.i, q.j, q.k, q.w],
    )
}

/// Builds a parry pose from a translation and a unit quaternion `[x, y, z, w]`.
///
/// Useful for poses that come from another nalgebra version (for example the `k` crate's).
#[inline]
pub fn pose_from_parts(translation_m: [f64; 3], quaternion_xyzw: [f64; 4]) -> Pose {
    let [x, y, z, w] = quaternion_xyzw;
    Pose::from_parts(
        Vector::new(translation_m[0], translation_m[1], translation_m[2]),
        Rotation::from_xyzw(x, y, z, w),
    )
}

/// Rotation taking parry's cylinder axis (local y) to the URDF cylinder axis (local z).
#[inline]
pub fn y_to_z() -> Pose {
    Pose::from_rotation(Rotation::from_rotation_x(std::f64::consts::FRAC_PI_2))
}
