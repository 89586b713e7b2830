//! The crate's one error type.

/// Everything that can go wrong when loading a robot or computing its kinematics.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum KinematicsError {
    /// The URDF text could not be parsed.
    #[error("malformed URDF: {0}")]
    Urdf(#[from] urdf_rs::UrdfError),
    /// A URDF file could not be read.
    #[error("cannot read URDF file {path}: {source}")]
    Io {
        /// The path that failed.
        path: std::path::PathBuf,
        /// The underlying I/O error.
        source: std::io::Error,
    },
    /// The URDF has no links.
    #[error("the URDF has no links")]
    NoLinks,
    /// Two links (or two joints) share a name.
    #[error("duplicate {element} name `{name}`")]
    DuplicateName {
        /// `"link"` or `"joint"`.
        element: &'static str,
        /// The repeated name.
        name: String,
    },
    /// A joint refers to a link that does not exist.
    #[error("joint `{joint}` refers to unknown link `{link}`")]
    JointLinkMissing {
        /// The joint.
        joint: String,
        /// The missing link.
        link: String,
    },
    /// A link is the child of more than one joint.
    #[error("link `{link}` is the child of more than one joint")]
    MultipleParents {
        /// The link.
        link: String,
    },
    /// The links do not form a single tree (several roots, or a cycle).
    #[error("the links do not form one tree: roots {roots:?}, unreachable {unreachable:?}")]
    NotATree {
        /// Links without a parent joint.
        roots: Vec<String>,
        /// Links not reachable from the root (they sit on a cycle).
        unreachable: Vec<String>,
    },
    /// A joint type this crate does not model (planar, floating, spherical).
    #[error(
        "joint `{joint}` is {kind}, which is not supported: model it as a chain of revolute/prismatic joints"
    )]
    UnsupportedJoint {
        /// The joint.
        joint: String,
        /// Its URDF type.
        kind: &'static str,
    },
    /// A mimic joint names a leader that does not exist.
    #[error("joint `{joint}` mimics unknown joint `{leader}`")]
    MissingMimicLeader {
        /// The mimic joint.
        joint: String,
        /// The missing leader.
        leader: String,
    },
    /// A mimic joint's leader is not an independent movable joint.
    #[error("joint `{joint}` mimics `{leader}`, which is fixed or itself a mimic joint")]
    MimicLeaderNotIndependent {
        /// The mimic joint.
        joint: String,
        /// The leader.
        leader: String,
    },
    /// A joint axis has zero length.
    #[error("joint `{joint}` has a zero-length axis")]
    ZeroAxis {
        /// The joint.
        joint: String,
    },
    /// A value in the URDF is NaN or infinite where a finite number is required.
    #[error("non-finite value in {element}")]
    NonFiniteValue {
        /// Where the value was found.
        element: String,
    },
    /// A joint's limits are inverted or not numbers.
    #[error("joint `{joint}` has invalid limits [{lower}, {upper}]")]
    InvalidLimits {
        /// The joint.
        joint: String,
        /// Lower limit.
        lower: f64,
        /// Upper limit.
        upper: f64,
    },
    /// A geometry has a negative or non-finite size.
    #[error("link `{link}` has an invalid geometry: {reason}")]
    InvalidGeometry {
        /// The link.
        link: String,
        /// What is wrong.
        reason: String,
    },
    /// No link has this name.
    #[error("unknown link `{name}`")]
    UnknownLink {
        /// The name asked for.
        name: String,
    },
    /// No joint has this name.
    #[error("unknown joint `{name}`")]
    UnknownJoint {
        /// The name asked for.
        name: String,
    },
    /// A link index is out of range.
    #[error("link index {index} out of range (the robot has {count} links)")]
    LinkIndexOutOfRange {
        /// The index given.
        index: usize,
        /// Number of links.
        count: usize,
    },
    /// A joint vector (or output buffer) has the wrong length.
    #[error("{what} has length {got}, expected {expected}")]
    WrongLength {
        /// What was passed (`"q"`, `"poses"`, ...).
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Actual length.
        got: usize,
    },
    /// A joint value is NaN or infinite.
    #[error("q[{index}] is not finite ({value})")]
    NonFiniteJoint {
        /// Index in movable-joint order.
        index: usize,
        /// The value.
        value: f64,
    },
    /// A joint value lies outside its limits.
    #[error("joint `{joint}` at {value} is outside [{lower}, {upper}]")]
    JointOutOfRange {
        /// The joint.
        joint: String,
        /// Its value.
        value: f64,
        /// Lower limit.
        lower: f64,
        /// Upper limit.
        upper: f64,
    },
    /// An inverse-kinematics target is NaN or infinite.
    #[error("inverse-kinematics target is not finite")]
    NonFiniteTarget,
    /// Inverse kinematics did not reach the tolerance.
    #[error(
        "inverse kinematics did not converge: best error {best_error_m:.3e} m / {best_error_rad:.3e} rad after {attempts} attempts"
    )]
    IkNotConverged {
        /// Best position error reached, metres.
        best_error_m: f64,
        /// Best orientation error reached, radians (0 for position-only targets).
        best_error_rad: f64,
        /// Attempts made (the initial guess plus random restarts).
        attempts: usize,
    },
}

/// The crate's result type.
pub type Result<T> = std::result::Result<T, KinematicsError>;
