//! Robot-vs-sphere signed distances from stdin.
//!
//! Usage: `cargo run --release --example distance -- [URDF] [--geometry fitted|primitives|hulls]
//! < cases.txt`, where each input line is `q1 .. qN cx cy cz r` (rad, m). The built-in KUKA iiwa
//! is used when no URDF is given.
//! Prints one JSON line per input:
//! `{"min_signed_distance": d, "closest_link": "...", "links": {"<link>": d, ...}, "collides": bool,
//! "min_self_distance": d, "self_collision_pair": ["<link_a>", "<link_b>"] | null}`
//! (`collides` is the paper's rule: minimum signed distance below 0.01 m; `min_self_distance` is
//! over the link pairs the allowed-collision matrix checks, null without such pairs;
//! `self_collision_pair` is the nearest of them when it is closer than the checker's self margin,
//! 1 mm). The geometry is `--geometry`, by default the robot's own: the built-in iiwa's fitted
//! hulls, or the shapes a URDF file gives. Blank lines and lines starting with `#` are skipped; a
//! malformed line prints `{"error": "..."}`.

use std::io::{BufRead, Write};

use std::path::PathBuf;

use anyhow::Context;
use clap::Parser;
use veer::collision::{
    ArmChecker, CheckerConfig, DEFAULT_MARGIN_M, ModelGeometry, ModelOptions, Sphere,
};
use veer::kinematics::Robot;
use veer::kinematics::nalgebra::{Isometry3, Point3};

mod support;

fn main() -> anyhow::Result<()> {
    support::quiet_on_broken_pipe(run())
}

#[derive(Parser)]
#[command(
    about = "Robot-vs-sphere signed distances, one JSON line per stdin line `q1 .. qN cx cy cz r`"
)]
struct Args {
    /// A URDF file (default: the built-in KUKA iiwa).
    urdf: Option<PathBuf>,
    /// The collision geometry: fitted, primitives or hulls (default: the robot's own, fitted for
    /// the built-in iiwa, the file's shapes for a URDF).
    #[arg(long)]
    geometry: Option<ModelGeometry>,
}

fn run() -> anyhow::Result<()> {
    let args = Args::parse();
    let robot = match &args.urdf {
        Some(path) => {
            Robot::from_urdf_file(path).with_context(|| format!("loading {}", path.display()))?
        }
        None => Robot::kuka_iiwa(),
    };
    let config = CheckerConfig {
        model: ModelOptions {
            geometry: args.geometry,
            ..ModelOptions::default()
        },
        ..CheckerConfig::default()
    };
    let checker = ArmChecker::new(robot.clone(), config)?;
    let dof = robot.dof();
    let mut poses = vec![Isometry3::identity(); robot.num_links()];
    let mut dists = vec![0.0; robot.num_links()];
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    for line in std::io::stdin().lock().lines() {
        let line = line?;
        let t = line.trim();
        if t.is_empty() || t.starts_with('#') {
            continue;
        }
        let json = match query(&checker, dof, t, &mut poses, &mut dists) {
            Ok(v) => v,
            Err(e) => serde_json::json!({ "error": e.to_string() }),
        };
        writeln!(out, "{json}")?;
    }
    Ok(())
}

fn query(
    checker: &ArmChecker,
    dof: usize,
    line: &str,
    poses: &mut [Isometry3<f64>],
    dists: &mut [f64],
) -> anyhow::Result<serde_json::Value> {
    let v: Vec<f64> = line
        .split_whitespace()
        .map(|s| {
            s.parse::<f64>()
                .with_context(|| format!("not a number: `{s}`"))
        })
        .collect::<anyhow::Result<_>>()?;
    anyhow::ensure!(
        v.len() == dof + 4,
        "expected {} numbers (q1..q{dof} cx cy cz r), got {}",
        dof + 4,
        v.len()
    );
    let model = checker.model();
    checker.robot().fk(&v[..dof], poses)?;
    let sphere = Sphere::new(Point3::new(v[dof], v[dof + 1], v[dof + 2]), v[dof + 3]);
    model.link_distances(poses, &sphere, dists)?;
    let mut links = serde_json::Map::new();
    let mut best: Option<(usize, f64)> = None;
    for (i, link) in model.links().iter().enumerate() {
        if link.shapes().is_empty() {
            continue;
        }
        links.insert(link.name().to_string(), serde_json::json!(dists[i]));
        if best.is_none_or(|(_, b)| dists[i] < b) {
            best = Some((i, dists[i]));
        }
    }
    let (closest, min) = best.context("the robot has no collision geometry")?;
    let self_min = model.min_self_distance(poses, checker.acm())?;
    let name = |l: usize| model.links()[l].name().to_string();
    let pair = self_min
        .filter(|s| s.signed_distance_m < checker.config().self_margin_m)
        .map(|s| [name(s.link_a), name(s.link_b)]);
    Ok(serde_json::json!({
        "min_signed_distance": min,
        "closest_link": model.links()[closest].name(),
        "links": links,
        "collides": min < DEFAULT_MARGIN_M,
        "min_self_distance": self_min.map(|s| s.signed_distance_m),
        "self_collision_pair": pair,
    }))
}
