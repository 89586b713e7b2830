//! The built-in iiwa's collision models against PyBullet's distances on the real meshes
//! (shared/fixtures/mesh_distance_fixture.json: convex hulls of the STL files with a 1 mm margin,
//! 400 configurations, two spheres each, every non-adjacent link pair under 0.2 m).

use std::collections::BTreeMap;

use nalgebra::{Isometry3, Point3};
use serde::Deserialize;
use veer_collision::{
    ArmChecker, CheckerConfig, ModelGeometry, ModelOptions, RobotCollisionModel, Sphere,
};
use veer_kinematics::Robot;

#[derive(Deserialize)]
struct MeshSphere {
    center: [f64; 3],
    radius: f64,
    links: BTreeMap<String, f64>,
}

#[derive(Deserialize)]
struct Case {
    q: Vec<f64>,
    spheres: Vec<MeshSphere>,
    self_pairs: BTreeMap<String, f64>,
}

#[derive(Deserialize)]
struct Fixture {
    pybullet_margin_m: f64,
    cases: Vec<Case>,
}

fn fixture() -> Fixture {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/mesh_distance_fixture.json"
    ))
    .unwrap();
    let f: Fixture = serde_json::from_str(&text).unwrap();
    assert_eq!(f.cases.len(), 400);
    assert_eq!(f.pybullet_margin_m, 0.001);
    f
}

fn model(geometry: ModelGeometry) -> RobotCollisionModel {
    let options = ModelOptions {
        geometry: Some(geometry),
        ..ModelOptions::default()
    };
    RobotCollisionModel::from_robot_with(&Robot::kuka_iiwa(), &options).unwrap()
}

/// Ours minus PyBullet's, for every link and sphere of the fixture (m).
fn sphere_errors(model: &RobotCollisionModel, f: &Fixture) -> Vec<f64> {
    sphere_cases(model, f).into_iter().map(|c| c.2).collect()
}

/// `(link, PyBullet's distance, ours minus it)` for every link and sphere of the fixture (m).
fn sphere_cases(model: &RobotCollisionModel, f: &Fixture) -> Vec<(String, f64, f64)> {
    let robot = Robot::kuka_iiwa();
    let mut poses = vec![Isometry3::identity(); robot.num_links()];
    let mut out = vec![0.0; robot.num_links()];
    let mut errors = Vec::new();
    for c in &f.cases {
        robot.fk(&c.q, &mut poses).unwrap();
        for s in &c.spheres {
            let sphere = Sphere::new(Point3::from(s.center), s.radius);
            model.link_distances(&poses, &sphere, &mut out).unwrap();
            for (name, want) in &s.links {
                errors.push((
                    name.clone(),
                    *want,
                    out[model.link_index(name).unwrap()] - want,
                ));
            }
            // the minimum query agrees with the per-link one
            let min = model.min_signed_distance(&poses, &[sphere]).unwrap();
            let want_min = out.iter().copied().fold(f64::INFINITY, f64::min);
            assert!((min - want_min).abs() < 1e-12, "{min} vs {want_min}");
        }
    }
    errors
}

fn share(errors: &[f64], pred: impl Fn(f64) -> bool) -> f64 {
    errors.iter().filter(|e| pred(**e)).count() as f64 / errors.len() as f64
}

fn quantile(errors: &[f64], q: f64) -> f64 {
    let mut e = errors.to_vec();
    e.sort_by(f64::total_cmp);
    e[((e.len() - 1) as f64 * q).round() as usize]
}

#[test]
fn fitted_model_is_conservative_and_within_millimetres_of_the_meshes() {
    let f = fixture();
    let e = sphere_errors(&model(ModelGeometry::Fitted), &f);
    assert_eq!(e.len(), 400 * 2 * 8);
    let above = e.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let tight = share(&e, |x| x >= -0.005);
    println!(
        "fitted: max above {:.2} mm, within 5 mm below {:.2}%, median {:.2} mm, p1 {:.2} mm",
        1e3 * above,
        100.0 * tight,
        1e3 * quantile(&e, 0.5),
        1e3 * quantile(&e, 0.01)
    );
    assert!(above <= f.pybullet_margin_m + 1e-6, "{above}");
    assert!(tight >= 0.99, "{tight}");
}

/// Near the arm (PyBullet's distance under 10 cm), no link's fitted bound is much looser than
/// the others': at most 3% of each link's cases are more than 5 mm too conservative.
#[test]
fn every_link_is_fitted_as_tightly_near_the_arm() {
    let f = fixture();
    let cases = sphere_cases(&model(ModelGeometry::Fitted), &f);
    for link in (0..8).map(|i| format!("lbr_iiwa_link_{i}")) {
        let near: Vec<f64> = cases
            .iter()
            .filter(|(l, want, _)| *l == link && *want < 0.1)
            .map(|c| c.2)
            .collect();
        let loose = near.iter().filter(|e| **e < -0.005).count();
        let worst = near.iter().copied().fold(0.0f64, f64::min);
        println!(
            "{link}: {loose} of {} cases within 10 cm more than 5 mm conservative (worst {:.1} mm)",
            near.len(),
            1e3 * worst
        );
        assert!(
            loose as f64 <= 0.03 * near.len() as f64,
            "{link}: {loose} of {}",
            near.len()
        );
    }
}

#[test]
fn convex_hull_model_matches_pybullet_within_its_margin() {
    let f = fixture();
    let e = sphere_errors(&model(ModelGeometry::ConvexHulls), &f);
    let (lo, hi) = (quantile(&e, 0.0), quantile(&e, 1.0));
    println!("hulls: {:.3} .. {:.3} mm", 1e3 * lo, 1e3 * hi);
    // PyBullet reports the hull distance less its margin (about 1 mm)
    assert!(lo > -0.0005 && hi < 0.0015, "{lo} {hi}");
}

#[test]
fn primitives_enclose_the_meshes_but_are_centimetres_loose() {
    let f = fixture();
    let e = sphere_errors(&model(ModelGeometry::Primitives), &f);
    let above = quantile(&e, 1.0);
    let tight = share(&e, |x| x >= -0.005);
    println!(
        "primitives: max above {:.2} mm, within 5 mm below {:.2}%, median {:.2} mm",
        1e3 * above,
        100.0 * tight,
        1e3 * quantile(&e, 0.5)
    );
    assert!(above <= f.pybullet_margin_m + 1e-6);
    assert!(
        tight < 0.9,
        "the fitted model is what makes the difference: {tight}"
    );
}

/// Self-collision on the fixture's link pairs with the default checker: no false alarm on a pair
/// the meshes keep more than 5 mm apart, no miss on a pair they overlap by more than 1 mm.
/// Returns (false alarms, misses, overlapping pairs) over all pairs, and prints how many
/// configurations are reported self-colliding against those the meshes overlap in.
fn self_collision_errors(geometry: ModelGeometry) -> (usize, usize, usize) {
    let f = fixture();
    let config = CheckerConfig {
        model: ModelOptions {
            geometry: Some(geometry),
            ..ModelOptions::default()
        },
        ..CheckerConfig::default()
    };
    let checker = ArmChecker::new(Robot::kuka_iiwa(), config).unwrap();
    let model = checker.model();
    let mut poses = vec![Isometry3::identity(); checker.robot().num_links()];
    let (mut false_alarms, mut misses, mut overlapping) = (0, 0, 0);
    let (mut configs_reported, mut configs_over_1mm, mut configs_touching) = (0, 0, 0);
    for c in &f.cases {
        checker.robot().fk(&c.q, &mut poses).unwrap();
        let mesh_min = c.self_pairs.values().copied().fold(f64::INFINITY, f64::min);
        configs_over_1mm += usize::from(mesh_min < -0.001);
        configs_touching += usize::from(mesh_min < 0.0);
        configs_reported += usize::from(
            model
                .self_collision(&poses, checker.acm(), checker.config().self_margin_m)
                .unwrap()
                .is_some(),
        );
        for (pair, mesh) in &c.self_pairs {
            let (a, b) = pair.split_once('|').unwrap();
            let (a, b) = (model.link_index(a).unwrap(), model.link_index(b).unwrap());
            let reported = checker
                .self_collision_pairs()
                .contains(&(a.min(b), a.max(b)))
                && model.link_pair_signed_distance(&poses, a, b).unwrap()
                    < checker.config().self_margin_m;
            if *mesh < -0.001 {
                overlapping += 1;
                misses += usize::from(!reported);
            }
            if *mesh > 0.005 && reported {
                false_alarms += 1;
            }
        }
    }
    println!(
        "{geometry:?}: {configs_reported} of 400 configurations reported self-colliding; the meshes \
         overlap by more than 1 mm in {configs_over_1mm}, at all in {configs_touching}"
    );
    (false_alarms, misses, overlapping)
}

#[test]
fn fitted_self_collision_has_no_false_alarms_and_no_misses() {
    let (false_alarms, misses, overlapping) = self_collision_errors(ModelGeometry::Fitted);
    println!("fitted: {false_alarms} false alarms, {misses} misses of {overlapping} overlaps");
    assert!(overlapping > 10);
    assert_eq!((false_alarms, misses), (0, 0));
}

#[test]
fn primitive_self_collision_raises_false_alarms() {
    let (false_alarms, misses, _) = self_collision_errors(ModelGeometry::Primitives);
    println!("primitives: {false_alarms} false alarms, {misses} misses");
    assert!(false_alarms > 10);
    assert_eq!(misses, 0);
}
