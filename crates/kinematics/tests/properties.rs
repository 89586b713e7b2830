//! Property tests: FK composes over split chains; Jacobians equal finite differences.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use proptest::prelude::*;
use veer_kinematics::Robot;

fn origin_attr(t: &Isometry3<f64>) -> String {
    let (r, p, y) = t.rotation.euler_angles();
    let v = t.translation.vector;
    format!(
        r#"<origin xyz="{:.17e} {:.17e} {:.17e}" rpy="{:.17e} {:.17e} {:.17e}"/>"#,
        v.x, v.y, v.z, r, p, y
    )
}

fn iso(v: &[f64]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(v[0], v[1], v[2]),
        UnitQuaternion::from_euler_angles(v[3], v[4], v[5]),
    )
}

/// A 3-joint revolute chain with the given origins and axes; when `split` is given, each origin T
/// is written as a fixed joint with origin S followed by the revolute joint with origin S^-1 T.
fn chain_urdf(
    origins: &[Isometry3<f64>],
    axes: &[Vector3<f64>],
    split: Option<&[Isometry3<f64>]>,
) -> String {
    let mut s = String::from("<robot name='c'><link name='l0'/>");
    for i in 0..origins.len() {
        let (parent, child) = (format!("l{i}"), format!("l{}", i + 1));
        let axis = format!(
            r#"<axis xyz="{:.17e} {:.17e} {:.17e}"/>"#,
            axes[i].x, axes[i].y, axes[i].z
        );
        let limit = r#"<limit lower="-4" upper="4" velocity="1" effort="1"/>"#;
        match split {
            None => {
                s += &format!(
                    r#"<link name="{child}"/><joint name="j{i}" type="revolute"><parent link="{parent}"/><child link="{child}"/>{}{axis}{limit}</joint>"#,
                    origin_attr(&origins[i])
                )
            }
            Some(sp) => {
                s += &format!(
                    r#"<link name="m{i}"/><link name="{child}"/>
                <joint name="f{i}" type="fixed"><parent link="{parent}"/><child link="m{i}"/>{}</joint>
                <joint name="j{i}" type="revolute"><parent link="m{i}"/><child link="{child}"/>{}{axis}{limit}</joint>"#,
                    origin_attr(&sp[i]),
                    origin_attr(&(sp[i].inverse() * origins[i]))
                )
            }
        }
    }
    s + "</robot>"
}

fn six() -> impl Strategy<Value = Vec<f64>> {
    prop::collection::vec(-1.5f64..1.5, 6)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn fk_composes_over_split_chains(
        o in prop::collection::vec(six(), 3),
        sp in prop::collection::vec(six(), 3),
        ax in prop::collection::vec(prop::collection::vec(-1.0f64..1.0, 3), 3),
        q in prop::collection::vec(-3.0f64..3.0, 3),
    ) {
        let axes: Vec<Vector3<f64>> = ax.iter().map(|a| Vector3::new(a[0], a[1], a[2] + 2.0)).collect();
        let origins: Vec<_> = o.iter().map(|v| iso(v)).collect();
        let splits: Vec<_> = sp.iter().map(|v| iso(v)).collect();
        let a = Robot::from_urdf_str(&chain_urdf(&origins, &axes, None)).unwrap();
        let b = Robot::from_urdf_str(&chain_urdf(&origins, &axes, Some(&splits))).unwrap();
        prop_assert_eq!(b.dof(), 3);
        let pa = a.fk_vec(&q).unwrap();
        let pb = b.fk_vec(&q).unwrap();
        for i in 0..=3 {
            let la = pa[a.link_index(&format!("l{i}")).unwrap()];
            let lb = pb[b.link_index(&format!("l{i}")).unwrap()];
            prop_assert!((la.translation.vector - lb.translation.vector).norm() < 1e-9);
            prop_assert!(la.rotation.angle_to(&lb.rotation) < 1e-7);
        }
        // And against an explicit product of the origins and axis rotations.
        let mut t = Isometry3::identity();
        for i in 0..3 {
            t = t * origins[i] * UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(axes[i]), q[i]);
        }
        let end = pa[a.link_index("l3").unwrap()];
        prop_assert!((end.translation.vector - t.translation.vector).norm() < 1e-9);
    }

    #[test]
    fn iiwa_jacobian_equals_finite_differences(q in prop::collection::vec(-2.0f64..2.0, 7), link in 1usize..8) {
        let robot = Robot::kuka_iiwa();
        let point = Point3::new(0.01, 0.02, 0.03);
        let jac = robot.jacobian_of_point(&q, link, &point).unwrap();
        let h = 1e-6;
        for c in 0..7 {
            let mut qp = q.clone();
            let mut qm = q.clone();
            qp[c] += h;
            qm[c] -= h;
            let tp = robot.fk_vec(&qp).unwrap()[link];
            let tm = robot.fk_vec(&qm).unwrap()[link];
            let v = ((tp * point) - (tm * point)) / (2.0 * h);
            let w = (tp.rotation * tm.rotation.inverse()).scaled_axis() / (2.0 * h);
            for r in 0..3 {
                prop_assert!((jac[(r, c)] - v[r]).abs() < 1e-8);
                prop_assert!((jac[(r + 3, c)] - w[r]).abs() < 1e-8);
            }
        }
    }
}
