//! The crate's one error type.

use crate::num::Num;

/// Everything that can go wrong when loading a robot or computing its kinematics.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum KinematicsError {
    /// The URDF has more links than [`crate::MAX_LINKS`].
    #[error("the URDF has {links} links, more than the {limit} accepted")]
    TooManyLinks {
        /// Links in the document.
        links: usize,
        /// The bound.
        limit: usize,
    },
    /// The URDF text could not be parsed.
    #[error("malformed URDF: {0}")]
    Urdf(#[from] urdf_rs::UrdfError),
    /// The URDF text is longer than [`crate::MAX_URDF_BYTES`].
    #[error("the URDF is {bytes} bytes long, more than the {limit} accepted")]
    UrdfTooLarge {
        /// Its length in bytes.
        bytes: u64,
        /// The bound, [`crate::MAX_URDF_BYTES`].
        limit: usize,
    },
    /// The URDF's elements nest deeper than [`crate::MAX_URDF_DEPTH`] levels.
    #[error("the URDF's elements nest deeper than {limit} levels (line {line})")]
    UrdfTooDeep {
        /// The bound, [`crate::MAX_URDF_DEPTH`].
        limit: usize,
        /// The line of the first element beyond it.
        line: usize,
    },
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
    /// A joint axis (of a movable joint) is the zero vector.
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
    /// A value in the URDF is larger in magnitude than the crate accepts (see [`crate::MAX_LENGTH_M`]).
    #[error("{element}: {} exceeds the bound of {} in magnitude", Num(*value), Num(*limit))]
    ValueOutOfRange {
        /// Where the value was found.
        element: String,
        /// The value.
        value: f64,
        /// The bound on its magnitude.
        limit: f64,
    },
    /// A revolute or prismatic joint has no `<limit>` element (the URDF specification requires one).
    #[error(
        "joint `{joint}` is {kind} but has no <limit> element (URDF requires one for revolute and prismatic joints; use a continuous joint for unbounded rotation)"
    )]
    MissingLimit {
        /// The joint.
        joint: String,
        /// Its type, `"revolute"` or `"prismatic"`.
        kind: &'static str,
    },
    /// One attribute of a joint's `<limit>` is NaN, infinite, negative or out of range.
    #[error("joint `{joint}` has an invalid limit {attribute} = {}: {reason}", Num(*value))]
    InvalidLimit {
        /// The joint.
        joint: String,
        /// The attribute: `"lower"`, `"upper"`, `"effort"` or `"velocity"`.
        attribute: &'static str,
        /// Its value.
        value: f64,
        /// What is required.
        reason: &'static str,
    },
    /// A joint's lower limit is above its upper limit.
    #[error(
        "joint `{joint}` has invalid limits [{}, {}]: lower is above upper",
        Num(*lower),
        Num(*upper)
    )]
    InvalidLimits {
        /// The joint.
        joint: String,
        /// Lower limit.
        lower: f64,
        /// Upper limit.
        upper: f64,
    },
    /// A geometry has a size that is not positive, not finite or above [`crate::MAX_LENGTH_M`].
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
    #[error("q[{index}] is not finite ({})", Num(*value))]
    NonFiniteJoint {
        /// Index in movable-joint order.
        index: usize,
        /// The value.
        value: f64,
    },
    /// A joint value lies outside its limits.
    #[error(
        "joint `{joint}` at {} is outside [{}, {}]",
        Num(*value),
        Num(*lower),
        Num(*upper)
    )]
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
