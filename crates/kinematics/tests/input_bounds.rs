//! Hostile or malformed URDF values give typed errors: deep nesting, oversized text, missing or
//! non-finite limits, degenerate axes, origins and sizes beyond the documented bounds.

use veer_kinematics::{
    Geometry, KinematicsError, MAX_LENGTH_M, MAX_URDF_BYTES, MAX_URDF_DEPTH, Robot,
};

/// Links `a`, `b`; joint `j` from `a` to `b` with the given type and body.
fn one_joint(kind: &str, body: &str) -> String {
    format!(
        r#"<robot name="r"><link name="a"/><link name="b"/>
  <joint name="j" type="{kind}"><parent link="a"/><child link="b"/>{body}</joint>
</robot>"#
    )
}

const LIMIT: &str = r#"<limit lower="-1" upper="1" velocity="1" effort="1"/>"#;

fn load(urdf: &str) -> Result<Robot, KinematicsError> {
    Robot::from_urdf_str(urdf)
}

#[test]
fn deep_nesting_is_a_typed_error_not_a_stack_overflow() {
    // Inside a joint, urdf-rs keeps the elements and its XML layers recurse through them.
    let n = 20_000;
    let body = format!("{LIMIT}{}{}", "<x>".repeat(n), "</x>".repeat(n));
    let err = load(&one_joint("revolute", &body)).unwrap_err();
    assert!(
        matches!(err, KinematicsError::UrdfTooDeep { limit, line: 2 } if limit == MAX_URDF_DEPTH),
        "{err}"
    );
    // Inside a link's visual too, self-closing or not.
    let n = 20_000;
    let urdf = format!(
        r#"<robot name="r"><link name="a"><visual>{}<y/>{}</visual></link></robot>"#,
        "<x>".repeat(n),
        "</x>".repeat(n)
    );
    assert!(matches!(
        load(&urdf),
        Err(KinematicsError::UrdfTooDeep { .. })
    ));
    // Just within the bound (robot, joint, then nesting), on a test thread's stack: loads.
    let n = MAX_URDF_DEPTH - 2;
    let body = format!("{LIMIT}{}{}", "<x>".repeat(n), "</x>".repeat(n));
    let robot = load(&one_joint("revolute", &body)).unwrap();
    assert_eq!(robot.dof(), 1);
    let n = MAX_URDF_DEPTH - 1;
    let body = format!("{LIMIT}{}{}", "<x>".repeat(n), "</x>".repeat(n));
    assert!(matches!(
        load(&one_joint("revolute", &body)),
        Err(KinematicsError::UrdfTooDeep { .. })
    ));
}

#[test]
fn nesting_hidden_in_comments_cdata_and_attributes_is_not_counted() {
    let deep = "<x>".repeat(1_000);
    let hidden = format!(
        r#"<!-- {deep} --><![CDATA[{deep}]]><?pi {deep} ?><x note="a > b {deep}"/></robot>"#
    );
    let urdf = format!(
        "<?xml version=\"1.0\"?>\n<!DOCTYPE robot>\n{}",
        one_joint("revolute", LIMIT).replace("</robot>", &hidden)
    );
    assert_eq!(load(&urdf).unwrap().dof(), 1);
}

#[test]
fn oversized_urdf_is_a_typed_error() {
    let mut urdf = one_joint("revolute", LIMIT);
    urdf.push_str(&" ".repeat(MAX_URDF_BYTES));
    assert!(matches!(
        load(&urdf),
        Err(KinematicsError::UrdfTooLarge {
            limit: MAX_URDF_BYTES,
            ..
        })
    ));
    let path = std::env::temp_dir().join(format!("veer_oversized_{}.urdf", std::process::id()));
    std::fs::write(&path, &urdf).unwrap();
    let result = Robot::from_urdf_file(&path);
    std::fs::remove_file(&path).unwrap();
    assert!(matches!(result, Err(KinematicsError::UrdfTooLarge { .. })));
}

#[test]
fn revolute_and_prismatic_joints_need_a_limit_element() {
    for kind in ["revolute", "prismatic"] {
        let err = load(&one_joint(kind, r#"<axis xyz="0 0 1"/>"#)).unwrap_err();
        assert!(
            matches!(&err, KinematicsError::MissingLimit { joint, kind: k } if joint == "j" && *k == kind),
            "{err}"
        );
        assert!(err.to_string().contains("`j`"));
        // The same from an already parsed document.
        let parsed = urdf_rs::read_from_string(&one_joint(kind, "")).unwrap();
        assert!(matches!(
            Robot::from_urdf(&parsed, None),
            Err(KinematicsError::MissingLimit { .. })
        ));
        // A limit in another element (a transmission's joint) does not count.
        let urdf = one_joint(kind, "").replace(
            "</robot>",
            &format!(
                r#"<transmission name="t"><joint name="j">{LIMIT}</joint></transmission></robot>"#
            ),
        );
        assert!(matches!(
            load(&urdf),
            Err(KinematicsError::MissingLimit { .. })
        ));
    }
    // Continuous joints need none; an explicit all-zero limit is still a limit.
    let robot = load(&one_joint("continuous", "")).unwrap();
    assert_eq!(robot.joints()[0].limits.lower, f64::NEG_INFINITY);
    let zero = r#"<limit lower="0" upper="0" velocity="0" effort="0"/>"#;
    let robot = load(&one_joint("revolute", zero)).unwrap();
    assert_eq!(
        (robot.lower_limits(), robot.upper_limits()),
        (vec![0.0], vec![0.0])
    );
}

#[test]
fn non_finite_or_negative_limit_attributes_are_errors() {
    let cases = [
        (
            "velocity",
            r#"lower="-1" upper="1" effort="1" velocity="nan""#,
        ),
        (
            "velocity",
            r#"lower="-1" upper="1" effort="1" velocity="-1""#,
        ),
        (
            "velocity",
            r#"lower="-1" upper="1" effort="1" velocity="inf""#,
        ),
        (
            "effort",
            r#"lower="-1" upper="1" effort="nan" velocity="1""#,
        ),
        ("effort", r#"lower="-1" upper="1" effort="-5" velocity="1""#),
        (
            "effort",
            r#"lower="-1" upper="1" effort="inf" velocity="1""#,
        ),
        ("lower", r#"lower="nan" upper="1" effort="1" velocity="1""#),
        ("lower", r#"lower="-inf" upper="1" effort="1" velocity="1""#),
        ("upper", r#"lower="-1" upper="inf" effort="1" velocity="1""#),
        ("upper", r#"lower="-1" upper="NaN" effort="1" velocity="1""#),
    ];
    // Every number a `<limit>` writes must be finite, whatever the joint's type.
    for kind in ["revolute", "prismatic", "continuous"] {
        for (attr, limit) in cases {
            let urdf = one_joint(kind, &format!("<limit {limit}/>"));
            let err = load(&urdf).unwrap_err();
            assert!(
                matches!(&err, KinematicsError::InvalidLimit { joint, attribute, .. } if joint == "j" && attribute == &attr),
                "{kind} {limit}: {err}"
            );
        }
    }
    // Inverted limits.
    let urdf = one_joint(
        "revolute",
        r#"<limit lower="1" upper="-1" velocity="1" effort="1"/>"#,
    );
    assert!(matches!(
        load(&urdf),
        Err(KinematicsError::InvalidLimits { .. })
    ));
    // Prismatic travel is a length, bounded like one.
    let urdf = one_joint(
        "prismatic",
        r#"<limit lower="0" upper="1e300" velocity="1" effort="1"/>"#,
    );
    assert!(matches!(
        load(&urdf),
        Err(KinematicsError::InvalidLimit {
            attribute: "upper",
            ..
        })
    ));
    // Velocity 0 reads as "no limit".
    let urdf = one_joint(
        "revolute",
        r#"<limit lower="-1" upper="1" velocity="0" effort="1"/>"#,
    );
    assert_eq!(load(&urdf).unwrap().velocity_limits(), vec![f64::INFINITY]);
}

#[test]
fn urdf_1_2_omitted_limits_read_as_unbounded() {
    let v12 = |kind: &str, limit: &str| {
        one_joint(kind, limit).replace(r#"<robot name="r">"#, r#"<robot name="r" version="1.2">"#)
    };
    // Omitted velocity and effort: no limit.
    let robot = load(&v12("revolute", r#"<limit lower="-1" upper="1"/>"#)).unwrap();
    let l = robot.joints()[0].limits;
    assert_eq!((l.velocity, l.effort), (f64::INFINITY, f64::INFINITY));
    // An explicit infinity is not a number the URDF may write.
    assert!(matches!(
        load(&v12(
            "revolute",
            r#"<limit lower="-1" upper="1" velocity="inf"/>"#
        )),
        Err(KinematicsError::InvalidLimit {
            attribute: "velocity",
            ..
        })
    ));
    // Omitted position limits are unbounded, which a revolute joint cannot be.
    assert!(matches!(
        load(&v12("revolute", r#"<limit upper="1" velocity="1"/>"#)),
        Err(KinematicsError::InvalidLimit {
            attribute: "lower",
            ..
        })
    ));
}

#[test]
fn axes_are_normalised_without_overflow() {
    let axis = |xyz: &str| {
        load(&one_joint(
            "revolute",
            &format!(r#"<axis xyz="{xyz}"/>{LIMIT}"#),
        ))
    };
    let h = std::f64::consts::FRAC_1_SQRT_2;
    for (xyz, want) in [
        ("1e200 1e200 0", [h, h, 0.0]),
        ("-1e300 0 0", [-1.0, 0.0, 0.0]),
        ("1e-300 0 1e-300", [h, 0.0, h]),
        ("0 0 5", [0.0, 0.0, 1.0]),
        ("1.7e308 1.7e308 1.7e308", [3f64.sqrt().recip(); 3]),
    ] {
        let robot = axis(xyz).unwrap();
        let a = robot.joints()[0].axis;
        for k in 0..3 {
            assert!((a[k] - want[k]).abs() < 1e-15, "{xyz}: {a:?}");
        }
        let poses = robot.fk_vec(&[0.5]).unwrap();
        assert!(
            poses
                .iter()
                .all(|p| p.translation.vector.iter().all(|v| v.is_finite()))
        );
    }
    assert!(matches!(
        axis("0 0 0"),
        Err(KinematicsError::ZeroAxis { joint }) if joint == "j"
    ));
    for xyz in ["nan 0 1", "inf 0 0", "0 1e999 0"] {
        let err = axis(xyz).unwrap_err();
        assert!(
            matches!(&err, KinematicsError::NonFiniteValue { element } if element.contains("axis of joint `j`")),
            "{xyz}: {err}"
        );
    }
}

#[test]
fn origins_beyond_the_length_bound_are_errors() {
    let origin = |xyz: &str, rpy: &str| {
        load(&one_joint(
            "revolute",
            &format!(r#"<origin xyz="{xyz}" rpy="{rpy}"/>{LIMIT}"#),
        ))
    };
    for xyz in ["1e308 0 0", "0 -1e308 0", "0 0 1000.001"] {
        let err = origin(xyz, "0 0 0").unwrap_err();
        assert!(
            matches!(&err, KinematicsError::ValueOutOfRange { element, limit, .. }
                if element.contains("joint `j`") && *limit == MAX_LENGTH_M),
            "{xyz}: {err}"
        );
    }
    assert!(matches!(
        origin("0 0 nan", "0 0 0"),
        Err(KinematicsError::NonFiniteValue { .. })
    ));
    assert!(matches!(
        origin("0 0 0", "0 inf 0"),
        Err(KinematicsError::NonFiniteValue { element }) if element.contains("rpy")
    ));
    // At the bound: loads, and FK stays finite.
    let robot = origin("1000 -1000 1000", "1e308 0 -1e308").unwrap();
    let poses = robot.fk_vec(&[1.0]).unwrap();
    assert!(
        poses
            .iter()
            .all(|p| p.translation.vector.iter().all(|v| v.is_finite()))
    );
}

#[test]
fn shapes_beyond_the_length_bound_or_not_positive_are_errors() {
    let link = |collision: &str| {
        load(&format!(
            r#"<robot name="r"><link name="a"><collision>{collision}</collision></link></robot>"#
        ))
    };
    for geometry in [
        r#"<sphere radius="0"/>"#,
        r#"<sphere radius="1e308"/>"#,
        r#"<box size="1 0 1"/>"#,
        r#"<box size="1 1 2e3"/>"#,
        r#"<cylinder radius="0.1" length="1e300"/>"#,
        r#"<cylinder radius="-0.1" length="1"/>"#,
        r#"<capsule radius="0.1" length="inf"/>"#,
    ] {
        let err = link(&format!("<geometry>{geometry}</geometry>")).unwrap_err();
        assert!(
            matches!(&err, KinematicsError::InvalidGeometry { link, .. } if link == "a"),
            "{geometry}: {err}"
        );
    }
    let err = link(r#"<origin xyz="1e308 0 0"/><geometry><sphere radius="0.1"/></geometry>"#)
        .unwrap_err();
    assert!(
        matches!(&err, KinematicsError::ValueOutOfRange { element, .. } if element.contains("collision shape of link `a`")),
        "{err}"
    );
    // Visual shapes are held to the same bounds.
    let urdf = r#"<robot name="r"><link name="a"><visual><origin xyz="0 2e3 0"/>
        <geometry><box size="1 1 1"/></geometry></visual></link></robot>"#;
    assert!(matches!(
        load(urdf),
        Err(KinematicsError::ValueOutOfRange { .. })
    ));
    let robot =
        link(r#"<origin xyz="1000 0 0"/><geometry><sphere radius="1000"/></geometry>"#).unwrap();
    assert_eq!(
        robot.links()[0].collisions[0].geometry,
        Geometry::Sphere { radius_m: 1000.0 }
    );
}
