//! Fits the built-in iiwa's collision data to PyBullet's `kuka_iiwa` meshes and writes
//! `data/kuka_iiwa_hulls.json` (hulls and support planes) and
//! `data/kuka_iiwa_acm.json` (the allowed-collision matrix derived on them).
//!
//! ```text
//! ./crates/collision/data/fetch_meshes.sh /tmp/iiwa        # PyBullet's pybullet_data/kuka_iiwa
//! cargo run --release -p veer-collision --example fit_iiwa -- /tmp/iiwa/model.urdf
//! ```
//!
//! The output is deterministic (fixed seeds); the tests check the committed data against
//! PyBullet's mesh distances (`tests/data/mesh_distance_fixture.json`). Another robot is fitted
//! the same way: [`HullSet::fit`] on its meshes, [`DerivedAcm::derive`] on the result.

use std::path::PathBuf;

use veer_collision::veer_kinematics::Robot;
use veer_collision::{
    DerivedAcm, FitOptions, HullSet, ModelGeometry, ModelOptions, RobotCollisionModel,
};

const USAGE: &str = "usage: fit_iiwa PATH/pybullet_data/kuka_iiwa/model.urdf [OUT_DIR]

Fits convex hulls and support planes to the meshes of PyBullet's kuka_iiwa (fetch them with
crates/collision/data/fetch_meshes.sh DIR), derives the allowed-collision matrix on them, and
writes kuka_iiwa_hulls.json and kuka_iiwa_acm.json to OUT_DIR (default: crates/collision/data).";

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.is_empty() || args.iter().any(|a| a == "--help" || a == "-h") {
        println!("{USAGE}");
        return if args.is_empty() {
            Err("missing the URDF".into())
        } else {
            Ok(())
        };
    }
    let urdf = PathBuf::from(&args[0]);
    let out = args
        .get(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data"));
    let primitives_only = ModelOptions::with_geometry(ModelGeometry::Primitives);
    let meshes =
        RobotCollisionModel::from_robot_with(&Robot::from_urdf_file(&urdf)?, &primitives_only)?;
    let robot = Robot::kuka_iiwa();
    let builtin = RobotCollisionModel::from_robot_with(&robot, &primitives_only)?;
    let set = HullSet::fit(
        &robot,
        &meshes,
        Some(&builtin),
        "kuka_iiwa (veer built-in, pybullet_data/kuka_iiwa/model.urdf kinematics)",
        "pybullet 3.2.7 pybullet_data/kuka_iiwa/meshes/link_{0..7}.stl: convex hulls of the STL vertices",
        &FitOptions::default(),
    )?;
    if set.links().len() != meshes.num_links() {
        return Err("every link of the URDF needs one mesh collision element".into());
    }
    println!(
        "{:<16} {:>8} {:>6} {:>10} {:>10} {:>10} {:>10}",
        "link", "vertices", "planes", "median mm", "p99 mm", "max mm", "excess mm"
    );
    for hull in set.links() {
        let r = hull.report();
        println!(
            "{:<16} {:>8} {:>6} {:>10.2} {:>10.2} {:>10.2} {:>10.2}",
            hull.name(),
            r.vertices,
            r.planes,
            1e3 * r.median_error_m,
            1e3 * r.p99_error_m,
            1e3 * r.max_error_m,
            1e3 * r.primitives_excess_m
        );
    }
    std::fs::create_dir_all(&out)?;
    let path = out.join("kuka_iiwa_hulls.json");
    let json = set.to_json();
    std::fs::write(&path, &json)?;
    println!("wrote {}", path.display());

    // The allowed-collision matrix, derived on the hulls just written (read back, as the
    // library will read them).
    let set = HullSet::from_json(&json)?;
    let fitted = RobotCollisionModel::from_robot_with_hulls(
        &robot,
        &ModelOptions::with_geometry(ModelGeometry::Fitted),
        &set,
    )?;
    let acm = DerivedAcm::derive(&robot, &fitted, 100_000, 21, 0.05)?;
    println!(
        "\n{:<34} {:>12} {:>8}",
        "pair (not adjacent)", "closest mm", "allowed"
    );
    for p in &acm.pairs {
        println!(
            "{:<34} {:>12.1} {:>8}",
            format!("{}|{}", p.link_a, p.link_b),
            1e3 * p.min_distance_m,
            p.allowed
        );
    }
    let path = out.join("kuka_iiwa_acm.json");
    std::fs::write(&path, serde_json::to_string_pretty(&acm)?)?;
    println!("wrote {}", path.display());
    Ok(())
}
