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
//! PyBullet's mesh distances (`tests/data/mesh_distance_fixture.json`).

use std::path::PathBuf;
use std::sync::Arc;

use veer_collision::veer_kinematics::Robot;
use veer_collision::{
    AllowedCollisionMatrix, DerivedAcm, FitOptions, HullSet, LinkHull, ModelGeometry, ModelOptions,
    RobotCollisionModel, ShapeKind,
};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let urdf = PathBuf::from(args.next().ok_or(
        "usage: fit_iiwa PATH/pybullet_data/kuka_iiwa/model.urdf [OUT_DIR] (see fetch_meshes.sh)",
    )?);
    let out = args
        .next()
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data"));
    let primitives_only = ModelOptions {
        geometry: ModelGeometry::Primitives,
        ..ModelOptions::default()
    };
    let meshes =
        RobotCollisionModel::from_robot_with(&Robot::from_urdf_file(&urdf)?, &primitives_only)?;
    let builtin = RobotCollisionModel::from_robot_with(&Robot::kuka_iiwa(), &primitives_only)?;
    let options = FitOptions::default();
    let mut links = Vec::new();
    println!(
        "{:<16} {:>8} {:>6} {:>10} {:>10} {:>10} {:>10}",
        "link", "vertices", "planes", "median mm", "p99 mm", "max mm", "excess mm"
    );
    for link in meshes.links() {
        let [shape] = link.shapes() else {
            return Err(format!("{}: expected one mesh collision element", link.name()).into());
        };
        let ShapeKind::ConvexHull {
            link_from_shape, ..
        } = shape.kind()
        else {
            return Err(format!("{}: the collision element is not a mesh", link.name()).into());
        };
        #[allow(clippy::expect_used)]
        let poly = shape
            .parry_shape()
            .as_convex_polyhedron()
            .expect("a hull is a polyhedron");
        let vertices: Vec<_> = poly
            .points()
            .iter()
            .map(|v| link_from_shape * veer_collision::convert::point_from_vec(*v))
            .collect();
        let prims = builtin.links()[builtin.link_index(link.name())?].shapes();
        let hull = LinkHull::fit(link.name(), &vertices, prims, &options)?;
        let r = hull.report();
        println!(
            "{:<16} {:>8} {:>6} {:>10.2} {:>10.2} {:>10.2} {:>10.2}",
            link.name(),
            r.vertices,
            r.planes,
            1e3 * r.median_error_m,
            1e3 * r.p99_error_m,
            1e3 * r.max_error_m,
            1e3 * r.primitives_excess_m
        );
        links.push(hull);
    }
    let set = HullSet::new(
        "kuka_iiwa (veer built-in, pybullet_data/kuka_iiwa/model.urdf kinematics)",
        "pybullet 3.2.7 pybullet_data/kuka_iiwa/meshes/link_{0..7}.stl: convex hulls of the STL vertices",
        options,
        links,
    );
    std::fs::create_dir_all(&out)?;
    let path = out.join("kuka_iiwa_hulls.json");
    let json = set.to_json();
    std::fs::write(&path, &json)?;
    println!("wrote {}", path.display());

    // The allowed-collision matrix, derived on the hulls just written (read back, as the
    // library will read them).
    let set = HullSet::from_json(&json)?;
    let robot = Robot::kuka_iiwa();
    let links = builtin
        .links()
        .iter()
        .map(|l| match set.get(l.name()) {
            Some(h) => l.clone().with_hull(Arc::new(h.clone())),
            None => l.clone(),
        })
        .collect();
    let fitted = RobotCollisionModel::from_links(links);
    let (samples, seed, clearance_m) = (100_000, 21, 0.05);
    let (_, pairs) = AllowedCollisionMatrix::derive(&robot, &fitted, samples, seed, clearance_m)?;
    println!(
        "\n{:<34} {:>12} {:>8}",
        "pair (not adjacent)", "closest mm", "allowed"
    );
    for p in &pairs {
        println!(
            "{:<34} {:>12.1} {:>8}",
            format!("{}|{}", p.link_a, p.link_b),
            1e3 * p.min_distance_m,
            p.allowed
        );
    }
    let adjacent = robot
        .joints()
        .iter()
        .map(|j| {
            [
                robot.links()[j.parent_link].name.clone(),
                robot.links()[j.child_link].name.clone(),
            ]
        })
        .collect();
    let acm = DerivedAcm {
        samples,
        seed,
        clearance_m,
        adjacent,
        pairs,
    };
    let path = out.join("kuka_iiwa_acm.json");
    std::fs::write(&path, serde_json::to_string_pretty(&acm)?)?;
    println!("wrote {}", path.display());
    Ok(())
}
