//! Fitting another robot the way the built-in iiwa is fitted: the Franka Panda of PyBullet's
//! `pybullet_data/franka_panda` (`tests/data/franka_panda`: its URDF, `package://` mesh paths made
//! relative, and its collision meshes; Apache-2.0, see the LICENSE there). Its URDF describes the
//! links by meshes only.
//!
//! A user's own hulls ([`HullSet::fit`]) and allowed-collision matrix ([`DerivedAcm::derive`])
//! go into a model and a checker; the built-in iiwa's data is refused on it, naming what differs.

use nalgebra::{Isometry3, Point3};
use veer_collision::{
    AllowedCollisionMatrix, ArmChecker, CheckerConfig, CollisionError, DerivedAcm, FitOptions,
    HullSet, ModelGeometry, ModelOptions, RobotCollisionModel, ShapeKind, Sphere,
};
use veer_kinematics::Robot;

fn panda() -> Robot {
    Robot::from_urdf_file(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/franka_panda/panda.urdf"
    ))
    .unwrap()
}

/// A smaller fit than the iiwa's (which takes seconds per link), enough to test with.
fn options() -> FitOptions {
    FitOptions {
        directions: 500,
        test_points: 3000,
        max_planes: 32,
        ..FitOptions::default()
    }
}

fn fitted_set(robot: &Robot) -> HullSet {
    let meshes = RobotCollisionModel::from_robot(robot).unwrap();
    let set = HullSet::fit(
        robot,
        &meshes,
        None,
        "franka_panda (pybullet_data)",
        "pybullet 3.2.7 pybullet_data/franka_panda/meshes/collision/*.obj",
        &options(),
    )
    .unwrap();
    // what a user keeps is the JSON: the round trip is the set used from here on
    HullSet::from_json(&set.to_json()).unwrap()
}

/// Joint values in the middle of the limits, moved by `t` of each half-range.
fn q_at(robot: &Robot, t: &[f64]) -> Vec<f64> {
    robot
        .movable_limits()
        .zip(t.iter().cycle())
        .map(|(l, t)| 0.5 * (l.lower + l.upper) + t * 0.5 * (l.upper - l.lower))
        .collect()
}

#[test]
fn a_file_keeps_its_meshes_and_the_iiwa_hulls_are_refused() {
    let robot = panda();
    let model = RobotCollisionModel::from_robot(&robot).unwrap();
    assert_eq!(model.geometry(), ModelGeometry::Primitives);
    let meshes = model
        .links()
        .iter()
        .flat_map(|l| l.shapes())
        .filter(|s| matches!(s.kind(), ShapeKind::ConvexHull { .. }))
        .count();
    assert!(meshes >= 8, "{meshes}");
    let err = RobotCollisionModel::from_robot_with(
        &robot,
        &ModelOptions::with_geometry(ModelGeometry::Fitted),
    )
    .unwrap_err();
    let CollisionError::HullsMismatch { differences, .. } = &err else {
        panic!("{err}");
    };
    assert!(differences[0].starts_with("links:"), "{differences:?}");
    assert!(err.to_string().contains("panda_link0"), "{err}");
}

#[test]
fn the_panda_fitted_with_its_own_hulls_and_matrix() {
    let robot = panda();
    let set = fitted_set(&robot);
    let meshes = RobotCollisionModel::from_robot(&robot).unwrap();
    let with_meshes = meshes
        .links()
        .iter()
        .filter(|l| !l.shapes().is_empty())
        .count();
    assert_eq!(set.links().len(), with_meshes);
    let fitted =
        RobotCollisionModel::from_robot_with_hulls(&robot, &ModelOptions::default(), &set).unwrap();
    let hulls = RobotCollisionModel::from_robot_with_hulls(
        &robot,
        &ModelOptions::with_geometry(ModelGeometry::ConvexHulls),
        &set,
    )
    .unwrap();
    assert_eq!(fitted.geometry(), ModelGeometry::Fitted);
    // the fitted links' broad phase: a capsule around each hull (the URDF has no primitives)
    for l in fitted.links().iter().filter(|l| l.hull().is_some()) {
        assert!(
            matches!(l.shapes(), [s] if matches!(s.kind(), ShapeKind::Capsule { .. })),
            "{}",
            l.name()
        );
    }
    // Against the exact distances to the meshes' hulls (parry, the URDF's own model): the
    // fitted bound is never above, the hulls-only model equal, and near the arm the fitted
    // bound is within millimetres.
    let mut poses = vec![Isometry3::identity(); robot.num_links()];
    let n = robot.num_links();
    let (mut exact_d, mut fit_d, mut hull_d) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let mut near = Vec::new();
    for k in 0..40 {
        let t: Vec<f64> = (0..9)
            .map(|j| ((k * 7 + j * 3) % 11) as f64 / 11.0 * 1.6 - 0.8)
            .collect();
        robot.fk(&q_at(&robot, &t), &mut poses).unwrap();
        for (i, link) in [2usize, 4, 6, 7].iter().enumerate() {
            let o = poses[*link].translation.vector;
            let c = Point3::new(
                o.x + 0.12 * ((k + i) % 3) as f64 - 0.12,
                o.y + 0.1 * ((k + 2 * i) % 3) as f64 - 0.1,
                o.z + 0.08,
            );
            let s = Sphere::new(c, 0.05);
            meshes.link_distances(&poses, &s, &mut exact_d).unwrap();
            fitted.link_distances(&poses, &s, &mut fit_d).unwrap();
            hulls.link_distances(&poses, &s, &mut hull_d).unwrap();
            for l in 0..n {
                if !exact_d[l].is_finite() {
                    continue;
                }
                assert!(
                    fit_d[l] <= exact_d[l] + 1e-6,
                    "link {l}: fitted {} above exact {}",
                    fit_d[l],
                    exact_d[l]
                );
                assert!((hull_d[l] - exact_d[l]).abs() < 1e-6, "link {l}");
                if exact_d[l] > 0.0 && exact_d[l] < 0.1 {
                    near.push(exact_d[l] - fit_d[l]);
                }
            }
        }
    }
    near.sort_by(f64::total_cmp);
    assert!(near.len() > 50, "{}", near.len());
    let median = near[near.len() / 2];
    assert!(
        median < 0.002,
        "median looseness {median} m over {}",
        near.len()
    );

    // The allowed-collision matrix derived on the fitted hulls, kept as data and read back.
    let acm = DerivedAcm::derive(&robot, &fitted, 2000, 7, 0.05).unwrap();
    let acm: DerivedAcm = serde_json::from_str(&serde_json::to_string(&acm).unwrap()).unwrap();
    let matrix = AllowedCollisionMatrix::from_derived(&acm, &robot, &fitted).unwrap();
    let allowed = acm.pairs.iter().filter(|p| p.allowed).count();
    assert!(allowed > 0 && allowed < acm.pairs.len(), "{allowed}");
    let checker =
        ArmChecker::with_model(robot.clone(), fitted, matrix, CheckerConfig::default()).unwrap();
    assert_eq!(
        checker.self_collision_pairs().len(),
        acm.pairs.len() - allowed
    );
    let mut scratch = checker.scratch();
    let home = q_at(&robot, &[0.0]);
    let far = [Sphere::new(Point3::new(2.0, 2.0, 2.0), 0.1)];
    let poses = robot.fk_vec(&home).unwrap();
    let pair = checker
        .model()
        .self_collision(&poses, checker.acm(), checker.config().self_margin_m)
        .unwrap();
    assert!(pair.is_none(), "{pair:?}");
    assert!(checker.is_valid(&home, &far, &mut scratch).unwrap());

    // Wider limits reach configurations the matrix's samples never saw: refused.
    let urdf = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/franka_panda/panda.urdf"
    ))
    .unwrap();
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/franka_panda");
    let wider = urdf
        .replacen("upper=\"2.9671\"", "upper=\"3.0\"", 1)
        .replace("filename=\"meshes/", &format!("filename=\"{dir}/meshes/"));
    assert!(wider.contains("upper=\"3.0\""));
    let wider = Robot::from_urdf_str(&wider).unwrap();
    let model = RobotCollisionModel::from_robot(&wider).unwrap();
    let err = AllowedCollisionMatrix::from_derived(&acm, &wider, &model).unwrap_err();
    assert!(err.to_string().contains("upper limit"), "{err}");
    let err = RobotCollisionModel::from_robot_with_hulls(&wider, &ModelOptions::default(), &set)
        .unwrap_err();
    assert!(err.to_string().contains("upper limit"), "{err}");
    assert!(AllowedCollisionMatrix::from_derived(&acm, &robot, &model).is_ok());
}

#[test]
fn an_enclosing_capsule_holds_every_vertex() {
    let robot = panda();
    let meshes = RobotCollisionModel::from_robot(&robot).unwrap();
    for l in meshes.links() {
        for s in l.shapes() {
            let ShapeKind::ConvexHull {
                link_from_shape, ..
            } = s.kind()
            else {
                continue;
            };
            let poly = s.parry_shape().as_convex_polyhedron().unwrap();
            let v: Vec<Point3<f64>> = poly
                .points()
                .iter()
                .map(|p| link_from_shape * Point3::new(p.x, p.y, p.z))
                .collect();
            let c = veer_collision::enclosing_capsule(&v);
            let worst = v
                .iter()
                .map(|p| c.signed_distance_to_point(p))
                .fold(f64::NEG_INFINITY, f64::max);
            assert!(worst <= 0.0, "{}: a vertex {worst} m outside", l.name());
            // and not much larger than needed: some vertex is within 1 mm of its surface
            assert!(worst > -1e-3, "{}: {worst}", l.name());
        }
    }
}
