#![doc = include_str!("../README.md")]
//!
//! ## Features
//!
//! - URDF from a file or a string (urdf-rs): revolute, continuous, prismatic and fixed joints,
//!   mimic joints (`multiplier * leader + offset`), any tree (branches allowed).
//! - [`Robot::fk`]: `world_from_link` of every link, no allocation; [`Robot::fk_vec`],
//!   [`Robot::link_pose`] as conveniences.
//! - [`Robot::fk_lanes_unchecked`]: FK of several configurations at once, on vector lanes.
//! - [`Robot::jacobian_from_poses`]: world-aligned geometric Jacobian of any point of any link.
//! - [`Robot::ik`]: damped least squares (Levenberg–Marquardt) within limits, seeded restarts.
//! - Joint-limit helpers: [`Robot::clamp_q`], [`Robot::check_limits`], [`Robot::sample_q`].
//! - The KUKA LBR iiwa built in: [`Robot::kuka_iiwa`].
//!
//! ## Limitations
//!
//! - Planar, floating and spherical joints are rejected with [`KinematicsError::UnsupportedJoint`].
//! - A mimic joint must follow an independent joint (no mimic chains).
//! - The root link's frame is the world frame; inertials, dynamics, safety controllers and
//!   calibration are read by urdf-rs but ignored.
//! - The movable-joint order is the order of the joints in the URDF document.
//!
//! ## Input bounds
//!
//! Loading refuses, with a typed [`KinematicsError`] rather than a crash or a silent default:
//! URDF text over [`MAX_URDF_BYTES`] or nested deeper than [`MAX_URDF_DEPTH`] elements (checked
//! before parsing); revolute and prismatic joints without `<limit>`; NaN, infinite or negative
//! limits (`lower <= upper` too); zero or non-finite axes; non-finite origins, and lengths (origin
//! coordinates, primitive sizes, prismatic limits) beyond [`MAX_LENGTH_M`] in magnitude.

mod error;
mod fk;
mod ik;
mod jacobian;
mod lanes;
mod limits;
mod num;
mod robot;
mod scan;
mod signature;
mod trig;

pub use error::{KinematicsError, Result};
pub use ik::{IkConfig, IkSolution, IkTarget};
pub use lanes::{Lanes, PoseLanes};
pub use num::Num;
pub use robot::{
    Geometry, Joint, JointKind, JointLimits, KUKA_IIWA_URDF, Link, MAX_LENGTH_M, MAX_LINKS, Mimic,
    Robot, Shape,
};
pub use scan::{MAX_URDF_BYTES, MAX_URDF_DEPTH};
pub use signature::{JointSignature, KinematicSignature, SIGNATURE_TOLERANCE};

/// Re-export of the linear-algebra crate used in the API.
pub use nalgebra;
