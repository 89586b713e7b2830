//! Forward kinematics from the command line.
//!
//! ```text
//! cargo run --release --example fk -- [URDF] [--joints]
//! ```
//! Reads one configuration per line from stdin (whitespace-separated joint values in the
//! movable-joint order, rad or m) and prints one JSON line per configuration:
//! `{"links": {"<link>": {"position": [x, y, z], "quaternion_xyzw": [x, y, z, w]}, ...}}`.
//! With no URDF the built-in KUKA iiwa is used. `--joints` prints the movable joint names.

use std::io::{BufRead, Write};

use anyhow::{Context, bail};
use clap::Parser;
use serde_json::{Map, Value, json};
use veer::kinematics::{Robot, nalgebra::Isometry3};

mod support;

/// Forward kinematics of every link, one JSON line per input configuration.
#[derive(Parser)]
#[command(allow_negative_numbers = true)]
struct Args {
    /// URDF file (default: the built-in KUKA iiwa).
    urdf: Option<std::path::PathBuf>,
    /// Print the movable joint names (the order of the input values) as a JSON array and exit.
    #[arg(long)]
    joints: bool,
}

fn main() -> anyhow::Result<()> {
    support::quiet_on_broken_pipe(run())
}

fn run() -> anyhow::Result<()> {
    let args = Args::parse();
    let robot = match &args.urdf {
        Some(path) => {
            Robot::from_urdf_file(path).with_context(|| format!("loading {}", path.display()))?
        }
        None => Robot::kuka_iiwa(),
    };
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    if args.joints {
        writeln!(out, "{}", json!(robot.movable_joint_names()))?;
        return Ok(());
    }
    let mut poses = vec![Isometry3::identity(); robot.num_links()];
    for (n, line) in std::io::stdin().lock().lines().enumerate() {
        let line = line?;
        if line.trim().is_empty() {
            continue;
        }
        let q: Vec<f64> = match line.split_whitespace().map(str::parse).collect() {
            Ok(q) => q,
            Err(e) => bail!("line {}: not a list of numbers ({e}): {line:?}", n + 1),
        };
        robot
            .fk(&q, &mut poses)
            .with_context(|| format!("line {}", n + 1))?;
        let mut links = Map::new();
        for (link, pose) in robot.links().iter().zip(&poses) {
            let t = pose.translation.vector;
            let mut r = *pose.rotation.quaternion();
            if r.w < 0.0 {
                r = -r;
            }
            links.insert(
                link.name.clone(),
                json!({"position": [t.x, t.y, t.z], "quaternion_xyzw": [r.i, r.j, r.k, r.w]}),
            );
        }
        writeln!(
            out,
            "{}",
            Value::Object(Map::from_iter([("links".into(), Value::Object(links))]))
        )?;
    }
    Ok(())
}
