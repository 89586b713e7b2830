//! Property tests: the closed-form fast path equals parry's general answer; distances are
//! invariant under a common rigid motion of robot and sphere.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use proptest::prelude::*;
use veer_collision::{
    CollisionLink, CollisionShape, ModelGeometry, ModelOptions, RobotCollisionModel, Sphere,
};
use veer_kinematics::Robot;

fn iso(t: [f64; 3], r: [f64; 3]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        UnitQuaternion::from_scaled_axis(Vector3::new(r[0], r[1], r[2])),
    )
}

fn arr3(lo: f64, hi: f64) -> impl Strategy<Value = [f64; 3]> {
    [lo..hi, lo..hi, lo..hi]
}

/// One link with one shape of each closed-form kind (each in its own link, so each is compared).
fn shapes_model(r: f64, len: f64, off: [f64; 3], rot: [f64; 3]) -> RobotCollisionModel {
    let lfs = iso(off, rot);
    let links = vec![
        CollisionLink::new("sphere", vec![CollisionShape::sphere(Point3::from(off), r)]),
        CollisionLink::new(
            "capsule",
            vec![CollisionShape::capsule(
                lfs * Point3::new(0.0, 0.0, -len / 2.0),
                lfs * Point3::new(0.0, 0.0, len / 2.0),
                r,
            )],
        ),
        CollisionLink::new("cylinder", vec![CollisionShape::cylinder(lfs, r, len)]),
        CollisionLink::new(
            "box",
            vec![CollisionShape::cuboid(
                lfs,
                Vector3::new(r, len, 0.5 * (r + len)),
            )],
        ),
    ];
    RobotCollisionModel::from_links(links)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn fast_path_equals_parry(
        r in 0.01f64..0.2, len in 0.0f64..0.4,
        off in arr3(-0.1, 0.1), rot in arr3(-3.0, 3.0),
        pt in arr3(-1.0, 1.0), pr in arr3(-3.0, 3.0),
        c in arr3(-0.6, 0.6), rs in 0.0f64..0.3,
    ) {
        let model = shapes_model(r, len, off, rot);
        let pose = iso(pt, pr);
        let poses = vec![pose; 4];
        let s = Sphere::new(Point3::from(c) + pose.translation.vector, rs);
        for l in 0..4 {
            let fast = model.link_signed_distance(&poses, l, &s).unwrap();
            let general = model.link_signed_distance_parry(&poses, l, &s).unwrap();
            // parry is exact for a ball against these shapes except in degenerate spots.
            prop_assert!((fast - general).abs() < 1e-9, "link {} fast {} parry {}", l, fast, general);
        }
        let a = model.closest(&poses, &s).unwrap().unwrap();
        let b = model.closest_parry(&poses, &s).unwrap().unwrap();
        prop_assert!((a.signed_distance_m - b.signed_distance_m).abs() < 1e-9);
    }

    #[test]
    fn iiwa_fast_path_equals_parry(q in proptest::collection::vec(-2.0f64..2.0, 7), c in arr3(-0.9, 0.9), rs in 0.05f64..0.2) {
        let robot = Robot::kuka_iiwa();
        let primitives = ModelOptions::with_geometry(ModelGeometry::Primitives);
        let model = RobotCollisionModel::from_robot_with(&robot, &primitives).unwrap();
        let poses = robot.fk_vec(&q).unwrap();
        let s = Sphere::new(Point3::new(c[0], c[1], c[2] + 0.6), rs);
        for l in 0..model.num_links() {
            let fast = model.link_signed_distance(&poses, l, &s).unwrap();
            let general = model.link_signed_distance_parry(&poses, l, &s).unwrap();
            prop_assert!((fast - general).abs() < 1e-9, "link {} fast {} parry {}", l, fast, general);
        }
    }

    /// The fitted model's fast bound never exceeds the exact hull distance (parry's GJK on the
    /// same hull), and stays within a centimetre of it wherever the sphere does not penetrate
    /// the link (deep inside, the base's bound is looser: it only has to be conservative).
    #[test]
    fn iiwa_fitted_bound_is_below_the_exact_hull_distance(q in proptest::collection::vec(-2.0f64..2.0, 7), c in arr3(-0.9, 0.9), rs in 0.05f64..0.2) {
        let robot = Robot::kuka_iiwa();
        let model = RobotCollisionModel::from_robot(&robot).unwrap();
        prop_assert!(model.uses_builtin_hulls());
        let poses = robot.fk_vec(&q).unwrap();
        let s = Sphere::new(Point3::new(c[0], c[1], c[2] + 0.6), rs);
        for l in 0..model.num_links() {
            let fast = model.link_signed_distance(&poses, l, &s).unwrap();
            let exact = model.link_signed_distance_parry(&poses, l, &s).unwrap();
            prop_assert!(fast <= exact + 1e-9, "link {} fast {} exact {}", l, fast, exact);
            prop_assert!(exact < 0.0 || fast >= exact - 0.01, "link {} fast {} exact {}", l, fast, exact);
        }
    }

    /// The nearest-link search (nearest enclosing capsule first, stopping on bounds) gives the
    /// least of every link's distance, for each sphere and for all of them, on the fitted and
    /// the primitive models, spheres near the arm and inside it included.
    #[test]
    fn nearest_link_search_is_the_least_over_all_links(
        q in proptest::collection::vec(-2.0f64..2.0, 7),
        c in proptest::collection::vec(arr3(-0.9, 0.9), 1..4),
        rs in 0.02f64..0.3,
    ) {
        let robot = Robot::kuka_iiwa();
        let poses = robot.fk_vec(&q).unwrap();
        let spheres: Vec<Sphere> = c
            .iter()
            .map(|c| Sphere::new(Point3::new(c[0], c[1], c[2] + 0.6), rs))
            .collect();
        for geometry in [ModelGeometry::Fitted, ModelGeometry::Primitives] {
            let options = ModelOptions::with_geometry(geometry);
            let model = RobotCollisionModel::from_robot_with(&robot, &options).unwrap();
            let mut per_link = vec![0.0; model.num_links()];
            let mut per_sphere = vec![0.0; spheres.len()];
            model.per_sphere_min_signed_distance(&poses, &spheres, &mut per_sphere).unwrap();
            let mut least = f64::INFINITY;
            for (s, &got) in spheres.iter().zip(&per_sphere) {
                model.link_distances(&poses, s, &mut per_link).unwrap();
                let want = per_link.iter().copied().fold(f64::INFINITY, f64::min);
                // the search adds the sphere's radius back to one bound: rounding, no more
                prop_assert!((got - want).abs() < 1e-12, "{:?}: {} against {}", geometry, got, want);
                least = least.min(want);
            }
            let all = model.min_signed_distance(&poses, &spheres).unwrap();
            prop_assert!((all - least).abs() < 1e-12, "{:?}: {} against {}", geometry, all, least);
        }
    }

    #[test]
    fn invariant_under_common_rigid_motion(
        q in proptest::collection::vec(-2.0f64..2.0, 7), c in arr3(-0.9, 0.9), rs in 0.05f64..0.2,
        t in arr3(-2.0, 2.0), r in arr3(-3.0, 3.0),
    ) {
        let robot = Robot::kuka_iiwa();
        let model = RobotCollisionModel::from_robot(&robot).unwrap();
        let poses = robot.fk_vec(&q).unwrap();
        let s = Sphere::new(Point3::new(c[0], c[1], c[2] + 0.6), rs);
        let g = iso(t, r);
        let moved: Vec<_> = poses.iter().map(|p| g * p).collect();
        let sm = Sphere::new(g * s.center_m, rs);
        let mut a = vec![0.0; 8];
        let mut b = vec![0.0; 8];
        model.link_distances(&poses, &s, &mut a).unwrap();
        model.link_distances(&moved, &sm, &mut b).unwrap();
        for l in 0..8 {
            prop_assert!((a[l] - b[l]).abs() < 1e-9);
        }
        let ca = model.closest(&poses, &s).unwrap().unwrap();
        let cb = model.closest(&moved, &sm).unwrap().unwrap();
        prop_assert!(((g * ca.point_on_link_m) - cb.point_on_link_m).norm() < 1e-9);
    }
}
