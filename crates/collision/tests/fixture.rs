//! Robot-vs-sphere signed distances against the Pinocchio/closed-form reference
//! (shared/fixtures/collision_fixture.json, 300 cases, vendored and stripped in tests/data/).

use std::collections::BTreeMap;

use nalgebra::{Isometry3, Point3};
use serde::Deserialize;
use veer_collision::{
    ArmChecker, CheckerConfig, DEFAULT_MARGIN_M, ModelGeometry, ModelOptions, RobotCollisionModel,
    Sphere,
};
use veer_kinematics::Robot;

#[derive(Deserialize)]
struct Case {
    q: Vec<f64>,
    center: [f64; 3],
    radius: f64,
    links: BTreeMap<String, f64>,
    min_signed_distance: f64,
    closest_link: String,
    collides: bool,
}

#[derive(Deserialize)]
struct Fixture {
    cases: Vec<Case>,
}

const URDF: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/data/kuka_iiwa_primitives.urdf"
);

/// The closed-form model this fixture describes (the default refines it with fitted hulls:
/// tests/mesh_fixture.rs).
fn primitives() -> ModelOptions {
    ModelOptions {
        geometry: Some(ModelGeometry::Primitives),
        ..ModelOptions::default()
    }
}

fn load() -> (Robot, Vec<Case>) {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/collision_cases.json"
    ))
    .unwrap();
    let f: Fixture = serde_json::from_str(&text).unwrap();
    assert_eq!(f.cases.len(), 300);
    (Robot::from_urdf_file(URDF).unwrap(), f.cases)
}

fn check_model(model: &RobotCollisionModel, robot: &Robot, cases: &[Case]) {
    let mut poses = vec![Isometry3::identity(); robot.num_links()];
    let mut out = vec![0.0; robot.num_links()];
    let mut worst: f64 = 0.0;
    let mut n_collide = 0;
    for (i, c) in cases.iter().enumerate() {
        robot.fk(&c.q, &mut poses).unwrap();
        let s = Sphere::new(Point3::from(c.center), c.radius);
        model.link_distances(&poses, &s, &mut out).unwrap();
        for (name, want) in &c.links {
            let l = model.link_index(name).unwrap();
            let err = (out[l] - want).abs();
            worst = worst.max(err);
            assert!(err < 1e-9, "case {i} link {name}: {} vs {want}", out[l]);
            let single = model.link_signed_distance(&poses, l, &s).unwrap();
            assert_eq!(single, out[l]);
        }
        let m = model.min_signed_distance(&poses, &[s]).unwrap();
        assert!((m - c.min_signed_distance).abs() < 1e-9, "case {i}");
        let closest = model.closest(&poses, &s).unwrap().unwrap();
        assert!((closest.signed_distance_m - c.min_signed_distance).abs() < 1e-9);
        assert_eq!(
            model.links()[closest.link].name(),
            c.closest_link,
            "case {i}"
        );
        // Witness points: on the sphere's surface, and their distance is |d| (separated: +, penetrating: -).
        assert!(((closest.point_on_sphere_m - s.center_m).norm() - s.radius_m).abs() < 1e-9);
        let w = (closest.point_on_link_m - closest.point_on_sphere_m).norm();
        assert!(
            (w - closest.signed_distance_m.abs()).abs() < 1e-9,
            "case {i}: witness {w} vs {}",
            closest.signed_distance_m
        );
        let collides = model.in_collision(&poses, &[s], DEFAULT_MARGIN_M).unwrap();
        assert_eq!(collides, c.collides, "case {i}");
        n_collide += usize::from(collides);
    }
    assert_eq!(n_collide, 73);
    eprintln!("worst per-link error {worst:e}");
}

#[test]
fn per_link_signed_distances_match_reference_merged_capsules() {
    let (robot, cases) = load();
    let model = RobotCollisionModel::from_robot_with(&robot, &primitives()).unwrap();
    // Links 1..6 are merged into one capsule each, links 0 and 7 are cylinders.
    for (i, l) in model.links().iter().enumerate() {
        assert_eq!(l.shapes().len(), 1, "link {i}");
    }
    check_model(&model, &robot, &cases);
}

#[test]
fn per_link_signed_distances_match_reference_primitives() {
    let (robot, cases) = load();
    let opts = ModelOptions {
        merge_capsules: false,
        ..primitives()
    };
    let model = RobotCollisionModel::from_robot_with(&robot, &opts).unwrap();
    assert_eq!(model.links()[3].shapes().len(), 3);
    check_model(&model, &robot, &cases);
}

#[test]
fn parry_general_path_agrees_with_reference() {
    let (robot, cases) = load();
    let model = RobotCollisionModel::from_robot_with(&robot, &primitives()).unwrap();
    let mut poses = vec![Isometry3::identity(); robot.num_links()];
    let mut worst: f64 = 0.0;
    for c in &cases {
        robot.fk(&c.q, &mut poses).unwrap();
        let s = Sphere::new(Point3::from(c.center), c.radius);
        for (name, want) in &c.links {
            let l = model.link_index(name).unwrap();
            let d = model.link_signed_distance_parry(&poses, l, &s).unwrap();
            worst = worst.max((d - want).abs());
        }
        let cp = model.closest_parry(&poses, &s).unwrap().unwrap();
        assert!((cp.signed_distance_m - c.min_signed_distance).abs() < 1e-9);
    }
    eprintln!("parry worst per-link error {worst:e}");
    assert!(worst < 1e-9);
}

#[test]
fn checker_from_q_matches_reference() {
    let (robot, cases) = load();
    let config = CheckerConfig {
        self_collision: false,
        model: primitives(),
        ..CheckerConfig::default()
    };
    let checker = ArmChecker::new(robot, config).unwrap();
    let mut scratch = checker.scratch();
    for c in &cases {
        let s = [Sphere::new(Point3::from(c.center), c.radius)];
        let d = checker.min_signed_distance(&c.q, &s, &mut scratch).unwrap();
        assert!((d - c.min_signed_distance).abs() < 1e-9);
        assert_eq!(
            !checker.is_valid(&c.q, &s, &mut scratch).unwrap(),
            c.collides
        );
        let mut out = [0.0];
        checker
            .per_sphere_min_signed_distance(&c.q, &s, &mut scratch, &mut out)
            .unwrap();
        assert_eq!(out[0], d);
    }
}
