//! Bad input gives typed errors, never a panic.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use veer_kinematics::{KUKA_IIWA_URDF, KinematicsError, Robot};

fn chain(extra: &str) -> String {
    format!(
        r#"<robot name="r">
  <link name="a"/><link name="b"/><link name="c"/>
  <joint name="j1" type="revolute"><parent link="a"/><child link="b"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1" effort="1"/></joint>
  {extra}
</robot>"#
    )
}

#[test]
fn wrong_length_and_non_finite_q_are_errors() {
    let robot = Robot::kuka_iiwa();
    assert!(matches!(
        robot.fk_vec(&[0.0; 6]),
        Err(KinematicsError::WrongLength {
            expected: 7,
            got: 6,
            ..
        })
    ));
    let mut q = [0.0; 7];
    q[3] = f64::NAN;
    assert!(matches!(
        robot.fk_vec(&q),
        Err(KinematicsError::NonFiniteJoint { index: 3, .. })
    ));
    q[3] = f64::INFINITY;
    assert!(robot.jacobian(&q, 7).is_err());
    let mut poses = vec![Default::default(); 3];
    assert!(matches!(
        robot.fk(&[0.0; 7], &mut poses),
        Err(KinematicsError::WrongLength { what: "poses", .. })
    ));
    assert!(matches!(
        robot.jacobian(&[0.0; 7], 8),
        Err(KinematicsError::LinkIndexOutOfRange { .. })
    ));
}

#[test]
fn unknown_names_are_errors() {
    let robot = Robot::kuka_iiwa();
    assert!(matches!(
        robot.link_pose(&[0.0; 7], "tool0"),
        Err(KinematicsError::UnknownLink { .. })
    ));
    assert!(matches!(
        robot.joint_index("nope"),
        Err(KinematicsError::UnknownJoint { .. })
    ));
}

#[test]
fn limits_are_checked() {
    let robot = Robot::kuka_iiwa();
    let mut q = [0.0, 2.5, 0.0, 0.0, 0.0, 0.0, 0.0];
    let err = robot.check_limits(&q).unwrap_err();
    assert!(
        matches!(err, KinematicsError::JointOutOfRange { ref joint, .. } if joint == "lbr_iiwa_joint_2")
    );
    robot.clamp_q(&mut q).unwrap();
    assert!((q[1] - 2.09439510239).abs() < 1e-12);
    assert!(robot.within_limits(&q));
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for _ in 0..100 {
        assert!(robot.within_limits(&robot.sample_q(&mut rng)));
    }
}

#[test]
fn unsupported_joints_are_errors() {
    for kind in ["planar", "floating"] {
        let urdf = chain(&format!(
            r#"<joint name="j2" type="{kind}"><parent link="b"/><child link="c"/></joint>"#
        ));
        assert!(matches!(
            Robot::from_urdf_str(&urdf),
            Err(KinematicsError::UnsupportedJoint { .. })
        ));
    }
}

#[test]
fn mimic_of_missing_or_fixed_joint_is_an_error() {
    let urdf = chain(
        r#"<joint name="j2" type="revolute"><parent link="b"/><child link="c"/>
        <limit lower="-1" upper="1" velocity="1" effort="1"/><mimic joint="ghost"/></joint>"#,
    );
    assert!(matches!(
        Robot::from_urdf_str(&urdf),
        Err(KinematicsError::MissingMimicLeader { .. })
    ));
}

#[test]
fn structural_errors() {
    // A link with two parents.
    let urdf = chain(
        r#"<joint name="j2" type="fixed"><parent link="a"/><child link="c"/></joint>
           <joint name="j3" type="fixed"><parent link="a"/><child link="c"/></joint>"#,
    );
    assert!(matches!(
        Robot::from_urdf_str(&urdf),
        Err(KinematicsError::MultipleParents { .. })
    ));
    // Two roots (c is not attached).
    assert!(matches!(
        Robot::from_urdf_str(&chain("")),
        Err(KinematicsError::NotATree { .. })
    ));
    // A joint to a missing link.
    let urdf =
        chain(r#"<joint name="j2" type="fixed"><parent link="b"/><child link="z"/></joint>"#);
    assert!(matches!(
        Robot::from_urdf_str(&urdf),
        Err(KinematicsError::JointLinkMissing { .. })
    ));
    // Inverted limits.
    let urdf = chain(
        r#"<joint name="j2" type="prismatic"><parent link="b"/><child link="c"/>
        <limit lower="1" upper="-1" velocity="1" effort="1"/></joint>"#,
    );
    assert!(matches!(
        Robot::from_urdf_str(&urdf),
        Err(KinematicsError::InvalidLimits { .. })
    ));
    // Zero axis.
    let urdf = chain(
        r#"<joint name="j2" type="continuous"><parent link="b"/><child link="c"/><axis xyz="0 0 0"/></joint>"#,
    );
    assert!(matches!(
        Robot::from_urdf_str(&urdf),
        Err(KinematicsError::ZeroAxis { .. })
    ));
    assert!(matches!(
        Robot::from_urdf_str("<robot name='x'></robot>"),
        Err(KinematicsError::NoLinks) | Err(KinematicsError::Urdf(_))
    ));
    assert!(matches!(
        Robot::from_urdf_str("not xml at all"),
        Err(KinematicsError::Urdf(_))
    ));
    assert!(matches!(
        Robot::from_urdf_file("/nonexistent/robot.urdf"),
        Err(KinematicsError::Io { .. })
    ));
}

/// Seeded mutations of the iiwa URDF: truncations, byte edits, deleted lines, odd numbers.
/// Each either loads (and then FK runs) or gives an error; none panics.
#[test]
fn mutated_urdfs_never_panic() {
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let base = KUKA_IIWA_URDF;
    let lines: Vec<&str> = base.lines().collect();
    let odd = [
        "nan", "inf", "-1", "1e309", "abc", "", "0 0", "1 2 3 4", "-0",
    ];
    let mut loaded = 0;
    for i in 0..400 {
        let text = match i % 4 {
            0 => base[..rng.random_range(0..base.len())].to_string(),
            1 => {
                let mut bytes = base.as_bytes().to_vec();
                for _ in 0..rng.random_range(1..8) {
                    let at = rng.random_range(0..bytes.len());
                    bytes[at] = b"<>/\"= 0123456789.-abcxyz"[rng.random_range(0..24)];
                }
                String::from_utf8_lossy(&bytes).into_owned()
            }
            2 => {
                let drop = rng.random_range(0..lines.len());
                let n = rng.random_range(1..6);
                lines
                    .iter()
                    .enumerate()
                    .filter(|(k, _)| *k < drop || *k >= drop + n)
                    .map(|(_, l)| *l)
                    .collect::<Vec<_>>()
                    .join("\n")
            }
            _ => {
                // Replace the value of one random attribute.
                let quotes: Vec<usize> = base.match_indices('"').map(|(k, _)| k).collect();
                let k = rng.random_range(0..quotes.len() / 2) * 2;
                let (a, b) = (quotes[k], quotes[k + 1]);
                format!(
                    "{}\"{}\"{}",
                    &base[..a],
                    odd[rng.random_range(0..odd.len())],
                    &base[b + 1..]
                )
            }
        };
        if let Ok(robot) = Robot::from_urdf_str(&text) {
            loaded += 1;
            let q = vec![0.3; robot.dof()];
            let _ = robot.fk_vec(&q);
            if robot.num_links() > 0 {
                let _ = robot.jacobian(&q, robot.last_link());
            }
        }
    }
    // Some mutations are harmless (e.g. inside comments); most are not.
    assert!(loaded < 400);
}
