//! FK and Jacobian against the Pinocchio reference (`tests/data/fk_fixture.json`, 201 configurations,
//! cross-checked with PyBullet by its generator), for PyBullet's original URDF, the primitives URDF
//! and the crate's built-in asset.

use nalgebra::{Isometry3, Matrix6xX, Point3, Quaternion, UnitQuaternion, Vector3};
use serde_json::Value;
use veer_kinematics::Robot;

const FIXTURE: &str = include_str!("data/fk_fixture.json");

fn samples() -> Vec<Value> {
    let v: Value = serde_json::from_str(FIXTURE).unwrap();
    v["samples"].as_array().unwrap().clone()
}

fn vec_of(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn robots() -> Vec<(&'static str, Robot)> {
    vec![
        (
            "pybullet model.urdf",
            Robot::from_urdf_str(include_str!("data/kuka_iiwa_model.urdf")).unwrap(),
        ),
        (
            "primitives urdf",
            Robot::from_urdf_str(include_str!("data/kuka_iiwa_primitives.urdf")).unwrap(),
        ),
        ("built-in asset", Robot::kuka_iiwa()),
    ]
}

#[test]
fn fk_matches_pinocchio_for_every_link() {
    let samples = samples();
    assert_eq!(samples.len(), 201);
    for (label, robot) in robots() {
        assert_eq!(robot.dof(), 7);
        assert_eq!(robot.num_links(), 8);
        let mut poses = vec![Isometry3::identity(); robot.num_links()];
        let (mut worst_p, mut worst_r) = (0.0f64, 0.0f64);
        for s in &samples {
            let q = vec_of(&s["q"]);
            robot.fk(&q, &mut poses).unwrap();
            for (name, want) in s["links"].as_object().unwrap() {
                let pose = poses[robot.link_index(name).unwrap()];
                let p = vec_of(&want["position"]);
                let xyzw = vec_of(&want["quaternion_xyzw"]);
                let want_r = UnitQuaternion::from_quaternion(Quaternion::new(
                    xyzw[3], xyzw[0], xyzw[1], xyzw[2],
                ));
                worst_p = worst_p.max((pose.translation.vector - Vector3::from_vec(p)).norm());
                worst_r = worst_r.max(pose.rotation.angle_to(&want_r));
            }
        }
        assert!(worst_p <= 1e-9, "{label}: position error {worst_p:e} m");
        assert!(worst_r <= 1e-9, "{label}: rotation error {worst_r:e} rad");
    }
}

#[test]
fn fk_matches_pybullet_to_its_float32_precision() {
    let robot = Robot::kuka_iiwa();
    for s in samples() {
        let poses = robot.fk_vec(&vec_of(&s["q"])).unwrap();
        for (name, want) in s["links"].as_object().unwrap() {
            let pose = poses[robot.link_index(name).unwrap()];
            let p = Vector3::from_vec(vec_of(&want["pybullet_position"]));
            assert!((pose.translation.vector - p).norm() < 1e-6, "{name}");
        }
    }
}

#[test]
fn end_effector_jacobian_matches_pinocchio() {
    for (label, robot) in robots() {
        let ee = robot.link_index("lbr_iiwa_link_7").unwrap();
        let mut worst = 0.0f64;
        for s in samples() {
            let jac = robot.jacobian(&vec_of(&s["q"]), ee).unwrap();
            let rows = s["ee_jacobian"].as_array().unwrap();
            for (r, row) in rows.iter().enumerate() {
                for (c, v) in vec_of(row).iter().enumerate() {
                    worst = worst.max((jac[(r, c)] - v).abs());
                }
            }
        }
        assert!(worst <= 1e-9, "{label}: Jacobian error {worst:e}");
    }
}

/// Central finite differences of FK: linear rows from the point's position, angular rows from
/// the rotation's derivative (`dR R^T` as a vector).
pub fn finite_difference_jacobian(
    robot: &Robot,
    q: &[f64],
    link: usize,
    point: &Point3<f64>,
) -> Matrix6xX<f64> {
    let h = 1e-6;
    let mut out = Matrix6xX::zeros(robot.dof());
    for c in 0..robot.dof() {
        let mut qp = q.to_vec();
        let mut qm = q.to_vec();
        qp[c] += h;
        qm[c] -= h;
        let tp = robot.fk_vec(&qp).unwrap()[link];
        let tm = robot.fk_vec(&qm).unwrap()[link];
        let v = ((tp * point) - (tm * point)) / (2.0 * h);
        let w = (tp.rotation * tm.rotation.inverse()).scaled_axis() / (2.0 * h);
        for r in 0..3 {
            out[(r, c)] = v[r];
            out[(r + 3, c)] = w[r];
        }
    }
    out
}

#[test]
fn jacobian_of_every_link_and_point_matches_finite_differences() {
    let robot = Robot::kuka_iiwa();
    let point = Point3::new(0.03, -0.02, 0.05);
    for s in samples().iter().take(50) {
        let q = vec_of(&s["q"]);
        for link in 0..robot.num_links() {
            let jac = robot.jacobian_of_point(&q, link, &point).unwrap();
            let fd = finite_difference_jacobian(&robot, &q, link, &point);
            let err = (jac - fd).amax();
            assert!(err < 1e-8, "link {link}: {err:e}");
        }
    }
}
