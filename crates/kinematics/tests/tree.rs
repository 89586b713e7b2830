//! A robot other than the iiwa: fixed joints, a branching tree, a prismatic joint, a mimic joint and
//! a continuous joint, checked against poses written out by hand in closed form.

use nalgebra::{Point3, Vector3};
use veer_kinematics::{JointKind, Robot};

/// base --j_yaw (revolute z, at z=0.1)--> column --j_mount (fixed, +0.5 z, pitch pi/2)--> palm,
/// palm --j_left (prismatic y, at y=0.05)--> left_finger, palm --j_right (mimic of j_left, x -1,
/// at y=-0.05)--> right_finger, palm --j_spin (continuous about x, at x=0.2)--> sensor,
/// column --j_cam (fixed, at x=0.1)--> camera.
const GRIPPER: &str = r#"<?xml version="1.0"?>
<robot name="gripper_arm">
  <link name="base"/>
  <link name="column"/>
  <link name="palm"/>
  <link name="left_finger"/>
  <link name="right_finger"/>
  <link name="sensor"/>
  <link name="camera"/>
  <joint name="j_yaw" type="revolute">
    <parent link="base"/><child link="column"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" velocity="2" effort="10"/>
  </joint>
  <joint name="j_mount" type="fixed">
    <parent link="column"/><child link="palm"/>
    <origin xyz="0 0 0.5" rpy="0 1.5707963267948966 0"/>
  </joint>
  <joint name="j_left" type="prismatic">
    <parent link="palm"/><child link="left_finger"/>
    <origin xyz="0 0.05 0"/><axis xyz="0 1 0"/>
    <limit lower="0" upper="0.04" velocity="0.1" effort="5"/>
  </joint>
  <joint name="j_right" type="prismatic">
    <parent link="palm"/><child link="right_finger"/>
    <origin xyz="0 -0.05 0"/><axis xyz="0 1 0"/>
    <limit lower="-0.04" upper="0" velocity="0.1" effort="5"/>
    <mimic joint="j_left" multiplier="-1" offset="0"/>
  </joint>
  <joint name="j_spin" type="continuous">
    <parent link="palm"/><child link="sensor"/>
    <origin xyz="0.2 0 0"/><axis xyz="1 0 0"/>
  </joint>
  <joint name="j_cam" type="fixed">
    <parent link="column"/><child link="camera"/>
    <origin xyz="0.1 0 0"/>
  </joint>
</robot>"#;

fn close(a: Vector3<f64>, b: Vector3<f64>) -> bool {
    (a - b).norm() < 1e-12
}

#[test]
fn structure_and_joint_order() {
    let robot = Robot::from_urdf_str(GRIPPER).unwrap();
    assert_eq!(robot.num_links(), 7);
    assert_eq!(robot.movable_joint_names(), ["j_yaw", "j_left", "j_spin"]);
    assert_eq!(robot.links()[0].name, "base");
    // Parent before child.
    for (i, l) in robot.links().iter().enumerate().skip(1) {
        let j = &robot.joints()[l.parent_joint.unwrap()];
        assert!(j.parent_link < i);
    }
    let right = &robot.joints()[robot.joint_index("j_right").unwrap()];
    assert_eq!(right.kind, JointKind::Prismatic);
    assert!(right.movable_index.is_none());
    assert_eq!(right.mimic.as_ref().unwrap().multiplier, -1.0);
    let spin = &robot.joints()[robot.joint_index("j_spin").unwrap()];
    assert!(spin.limits.lower.is_infinite());
}

#[test]
fn fk_matches_closed_form() {
    let robot = Robot::from_urdf_str(GRIPPER).unwrap();
    for &(yaw, d, spin) in &[(0.0, 0.0, 0.0), (0.7, 0.03, 1.1), (-2.1, 0.01, -4.0)] {
        let poses = robot.fk_vec(&[yaw, d, spin]).unwrap();
        let at = |n: &str| poses[robot.link_index(n).unwrap()];
        let (s, c) = f64::sin_cos(yaw);
        // Column: rotated by yaw about z, at (0, 0, 0.1).
        assert!(close(
            at("column").translation.vector,
            Vector3::new(0.0, 0.0, 0.1)
        ));
        // Camera: 0.1 along the column's x.
        assert!(close(
            at("camera").translation.vector,
            Vector3::new(0.1 * c, 0.1 * s, 0.1)
        ));
        // Palm at z = 0.6; its axes: x_palm = Rz(yaw) Ry(pi/2) x = (0, 0, -1) rotated -> (0,0,-1),
        // y_palm = (-s, c, 0), z_palm = Rz(yaw) (1, 0, 0) = (c, s, 0).
        let palm = at("palm");
        assert!(close(palm.translation.vector, Vector3::new(0.0, 0.0, 0.6)));
        assert!(close(
            palm.rotation * Vector3::x(),
            Vector3::new(0.0, 0.0, -1.0)
        ));
        assert!(close(
            palm.rotation * Vector3::y(),
            Vector3::new(-s, c, 0.0)
        ));
        assert!(close(palm.rotation * Vector3::z(), Vector3::new(c, s, 0.0)));
        // Fingers slide along the palm's y: left by +d, right (mimic, -1) by -d.
        let y = Vector3::new(-s, c, 0.0);
        let p0 = Vector3::new(0.0, 0.0, 0.6);
        assert!(close(
            at("left_finger").translation.vector,
            p0 + y * (0.05 + d)
        ));
        assert!(close(
            at("right_finger").translation.vector,
            p0 - y * (0.05 + d)
        ));
        // Sensor: 0.2 along the palm's x (world -z), spinning about that axis.
        let sensor = at("sensor");
        assert!(close(
            sensor.translation.vector,
            Vector3::new(0.0, 0.0, 0.4)
        ));
        let (ss, cs) = f64::sin_cos(spin);
        // Rx(spin) z = (0, -sin, cos) in palm axes.
        let z_sensor = Vector3::new(c, s, 0.0) * cs - Vector3::new(-s, c, 0.0) * ss;
        assert!(close(sensor.rotation * Vector3::z(), z_sensor), "{spin}");
    }
}

#[test]
fn mimic_columns_add_to_their_leader() {
    let robot = Robot::from_urdf_str(GRIPPER).unwrap();
    let right = robot.link_index("right_finger").unwrap();
    let jac = robot
        .jacobian_of_point(&[0.3, 0.02, 0.0], right, &Point3::origin())
        .unwrap();
    // d(right finger)/d(q_left) = -1 * palm y axis.
    let (s, c) = f64::sin_cos(0.3);
    let col = jac.column(1);
    assert!((col[0] - s).abs() < 1e-12 && (col[1] + c).abs() < 1e-12 && col[2].abs() < 1e-12);
    // The spin joint is not an ancestor of the finger.
    assert!(jac.column(2).iter().all(|v| *v == 0.0));
}

/// FK on lanes gives every lane the pose the one-configuration FK gives it, on a tree with every
/// kind of joint and on the iiwa, including a partial FK of the first links.
#[test]
fn fk_on_lanes_matches_fk_per_configuration() {
    use veer_kinematics::PoseLanes;
    for robot in [Robot::from_urdf_str(GRIPPER).unwrap(), Robot::kuka_iiwa()] {
        let dof = robot.dof();
        let n = robot.num_links();
        let qs: Vec<Vec<f64>> = (0..4)
            .map(|k| {
                (0..dof)
                    .map(|v| 0.03 * (1.0 + ((3 * k + 5 * v) as f64 * 0.7).sin()))
                    .collect()
            })
            .collect();
        let lanes: Vec<[f64; 4]> = (0..dof)
            .map(|v| std::array::from_fn(|k| qs[k][v]))
            .collect();
        let mut poses = vec![PoseLanes::<4>::IDENTITY; n];
        robot.fk_lanes_unchecked(&lanes, &mut poses, n);
        for (k, q) in qs.iter().enumerate() {
            let want = robot.fk_vec(q).unwrap();
            for (l, w) in want.iter().enumerate() {
                let got = poses[l].lane(k);
                assert!(
                    (got.translation.vector - w.translation.vector).norm() < 1e-14
                        && got.rotation.angle_to(&w.rotation) < 1e-7,
                    "{} link {l} lane {k}: {got} vs {w}",
                    robot.name()
                );
                let p = Point3::new(0.1, -0.2, 0.3);
                let back = poses[l].inverse_transform_point(&(w * p));
                let back = Vector3::new(back[0][k], back[1][k], back[2][k]);
                assert!(close(back, p.coords), "{back} vs {p}");
                let fwd = poses[l].transform_point(&p);
                assert!(close(
                    Vector3::new(fwd[0][k], fwd[1][k], fwd[2][k]),
                    (w * p).coords
                ));
            }
        }
        // only the first two links: the others are left alone
        let mut partial = vec![PoseLanes::<4>::IDENTITY; n];
        robot.fk_lanes_unchecked(&lanes, &mut partial, 2);
        assert_eq!(partial[..2], poses[..2]);
        assert!(partial[2..].iter().all(|p| *p == PoseLanes::IDENTITY));
    }
}
