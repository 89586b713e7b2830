//! Spheres, obstacles and shapes beyond the documented length bound give typed errors, never
//! `inf` or NaN distances.

use nalgebra::Point3;
use veer_collision::{
    ArmChecker, BackAndForth, CollisionError, MAX_LENGTH_M, Motion, RobotCollisionModel, Sphere,
    SphereObstacle,
};
use veer_kinematics::Robot;

fn far_spheres() -> Vec<Sphere> {
    vec![
        Sphere::new(Point3::new(1e308, 0.0, 0.5), 0.1),
        Sphere::new(Point3::new(0.0, -1e308, 0.5), 0.1),
        Sphere::new(Point3::new(0.0, 0.0, MAX_LENGTH_M * 1.000_001), 0.1),
        Sphere::new(Point3::new(0.5, 0.0, 0.5), 1e308),
        Sphere::new(Point3::new(0.5, 0.0, 0.5), f64::INFINITY),
    ]
}

#[test]
fn far_query_spheres_are_errors() {
    let checker = ArmChecker::kuka_iiwa();
    let model = checker.model();
    let mut scratch = checker.scratch();
    let q = [0.3; 7];
    let poses = checker.robot().fk_vec(&q).unwrap();
    let mut out = vec![0.0; model.num_links()];
    fn invalid<T>(r: Result<T, CollisionError>) -> bool {
        matches!(r, Err(CollisionError::InvalidSphere { .. }))
    }
    for s in far_spheres() {
        assert!(invalid(Sphere::try_new(s.center_m, s.radius_m)), "{s:?}");
        assert!(invalid(s.validate()));
        assert!(invalid(model.link_distances(&poses, &s, &mut out)));
        assert!(invalid(model.closest(&poses, &s)));
        assert!(invalid(model.min_signed_distance(&poses, &[s])));
        assert!(invalid(model.in_collision(&poses, &[s], 0.01)));
        assert!(invalid(checker.min_signed_distance(&q, &[s], &mut scratch)));
        assert!(invalid(checker.clearance(&q, &[s], &mut scratch)));
        assert!(invalid(checker.is_valid(&q, &[s], &mut scratch)));
    }
    // At the bound: valid, and every distance is a finite number.
    for s in [
        Sphere::try_new(Point3::new(MAX_LENGTH_M, -MAX_LENGTH_M, MAX_LENGTH_M), 0.1).unwrap(),
        Sphere::try_new(Point3::new(0.5, 0.0, 0.5), MAX_LENGTH_M).unwrap(),
    ] {
        model.link_distances(&poses, &s, &mut out).unwrap();
        assert!(out.iter().all(|d| d.is_finite()), "{s:?}: {out:?}");
        let d = checker.min_signed_distance(&q, &[s], &mut scratch).unwrap();
        assert!(d.is_finite());
    }
}

#[test]
fn far_obstacles_fail_validation() {
    let far = Point3::new(0.0, 1e308, 0.0);
    let near = Point3::new(0.5, 0.0, 0.5);
    let ok = SphereObstacle::back_and_forth(0.1, near, Point3::new(0.5, 0.3, 0.5), 0.2, 0.0);
    ok.validate().unwrap();
    for bad in [
        SphereObstacle::back_and_forth(0.1, far, near, 0.2, 0.0),
        SphereObstacle::back_and_forth(0.1, near, far, 0.2, 0.0),
        SphereObstacle::back_and_forth(1e308, near, near, 0.2, 0.0),
        SphereObstacle::back_and_forth(-0.1, near, near, 0.2, 0.0),
        SphereObstacle::new(0.1, Motion::Static { center_m: far }),
    ] {
        assert!(
            matches!(bad.validate(), Err(CollisionError::InvalidParameter { .. })),
            "{bad:?}"
        );
    }
    let m = BackAndForth {
        start_m: near,
        end_m: Point3::new(2e3, 0.0, 0.0),
        speed_mps: 1.0,
        phase: 0.0,
    };
    assert!(matches!(
        m.validate(),
        Err(CollisionError::InvalidParameter {
            name: "start_m/end_m",
            ..
        })
    ));
}

#[test]
fn mesh_vertices_beyond_the_bound_are_errors() {
    let dir = std::env::temp_dir().join(format!("veer_collision_bounds_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        dir.join("tet.obj"),
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n",
    )
    .unwrap();
    let urdf = |scale: &str| {
        format!(
            r#"<robot name="r"><link name="a"><collision><geometry>
            <mesh filename="tet.obj" scale="{scale}"/></geometry></collision></link></robot>"#
        )
    };
    let model = |name: &str, scale: &str| {
        let path = dir.join(format!("{name}.urdf"));
        std::fs::write(&path, urdf(scale)).unwrap();
        RobotCollisionModel::from_robot(&Robot::from_urdf_file(&path).unwrap())
    };
    let good = model("good", "0.1 0.1 0.1");
    let bad = model("bad", "1e300 1e300 1e300");
    std::fs::remove_dir_all(&dir).unwrap();
    assert_eq!(good.unwrap().links()[0].shapes().len(), 1);
    let err = bad.unwrap_err();
    assert!(
        matches!(&err, CollisionError::Unsupported { link, .. } if link == "a"),
        "{err}"
    );
}
