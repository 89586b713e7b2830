//! The crate's error type.

use veer_kinematics::Num;

/// The differences of [`CollisionError::HullsMismatch`], one per line.
fn lines(v: &[String]) -> String {
    v.iter().map(|d| format!("\n  - {d}")).collect()
}

/// `[x, y, z]` readably.
fn point(p: &[f64; 3]) -> String {
    format!("[{}, {}, {}]", Num(p[0]), Num(p[1]), Num(p[2]))
}

/// Everything that can go wrong in this crate.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CollisionError {
    /// An error from the kinematics crate (bad `q`, unknown link, ...).
    #[error(transparent)]
    Kinematics(#[from] veer_kinematics::KinematicsError),
    /// A slice has the wrong length.
    #[error("{what}: expected length {expected}, got {got}")]
    WrongLength {
        /// What was passed.
        what: &'static str,
        /// The length required.
        expected: usize,
        /// The length given.
        got: usize,
    },
    /// A link pose contains NaN or infinity.
    #[error("link pose {link} is not finite")]
    NonFinitePose {
        /// Index of the link.
        link: usize,
    },
    /// A sphere's centre is not finite or beyond [`crate::MAX_LENGTH_M`] in some coordinate, or its
    /// radius is negative, not finite or beyond [`crate::MAX_LENGTH_M`].
    #[error(
        "sphere {index} is invalid (centre {}, radius {}): the centre must be finite with each coordinate within {max} m, the radius finite, >= 0 and at most {max} m",
        point(center_m),
        Num(*radius_m),
        max = crate::MAX_LENGTH_M
    )]
    InvalidSphere {
        /// Index of the sphere in the slice given.
        index: usize,
        /// Its centre.
        center_m: [f64; 3],
        /// Its radius.
        radius_m: f64,
    },
    /// A parameter is out of its valid range (negative margin, zero resolution, ...).
    #[error("invalid parameter `{name}` = {}: {reason}", Num(*value))]
    InvalidParameter {
        /// The parameter.
        name: &'static str,
        /// The value given.
        value: f64,
        /// What is required.
        reason: &'static str,
    },
    /// An option that names one of several choices is not one of them, or does not fit the
    /// others.
    #[error("invalid {what}: {reason}")]
    InvalidChoice {
        /// The option.
        what: &'static str,
        /// Why.
        reason: String,
    },
    /// Fitted hulls (or an allowed-collision matrix) were made for another robot than the one
    /// they are used on.
    #[error(
        "the collision data for `{hulls}` does not match robot `{robot}`:{}\nuse geometry \"primitives\" (the URDF's own shapes), or fit hulls for this robot (LinkHull::fit)",
        lines(differences)
    )]
    HullsMismatch {
        /// What the data was made for.
        hulls: String,
        /// The robot's URDF name.
        robot: String,
        /// What differs, one entry each.
        differences: Vec<String>,
    },
    /// A link name is not in the model.
    #[error("unknown link `{0}`")]
    UnknownLink(String),
    /// A link index is out of range.
    #[error("link index {index} out of range (the model has {num_links} links)")]
    LinkOutOfRange {
        /// The index given.
        index: usize,
        /// Number of links in the model.
        num_links: usize,
    },
    /// A URDF collision geometry cannot be used as it is.
    #[error("link `{link}`: unsupported collision geometry: {what}. {hint}")]
    Unsupported {
        /// The link.
        link: String,
        /// What is unsupported.
        what: String,
        /// What to do about it.
        hint: &'static str,
    },
    /// A mesh file could not be read.
    #[error("cannot read mesh {path}: {source}")]
    MeshIo {
        /// The file.
        path: std::path::PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A mesh file could be read but not parsed.
    #[error("malformed mesh {path}: {reason}")]
    MeshParse {
        /// The file.
        path: std::path::PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// parry has no algorithm for this pair of shapes.
    #[error(
        "parry cannot compute a distance between these shapes; use primitives or a convex hull"
    )]
    ParryUnsupported,
}

/// The crate's result type.
pub type Result<T> = std::result::Result<T, CollisionError>;
