//! Plans a joint-space path for the built-in KUKA iiwa around static spheres and prints one JSON
//! object `{"solved": bool, "path": [[q...], ...], "stats": {...}}`.
//!
//! ```text
//! cargo run --release --example plan -- --start 0,0,0,0,0,0,0 --goal 1,0.5,0,-1,0,0.5,0 \
//!     --sphere 0.4,0.1,0.8,0.1 [--sphere ...] [--seed S] [--planner rrt|rrt-connect] \
//!     [--geometry fitted|primitives|hulls]
//! ```
//!
//! Collision is the collision crate's rule (paper eq. 11: arm-to-sphere surface distance below
//! 0.01 m) on `--geometry` (default: the fitted hulls), with self-collision between the link
//! pairs its allowed-collision matrix checks: on the fitted hulls (and the hulls alone) the
//! derived matrix, 7 of the 21 non-adjacent pairs; on the primitives every non-adjacent pair.
//! Edges are validated by the certified
//! clearance validator; the path is shortcut (seeded) and resampled at 0.05 rad, start and goal
//! included. An invalid start or goal is reported in the JSON with the colliding links.

use std::io::Write;

use anyhow::{Context, Result, bail};
use clap::Parser;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde_json::json;
use veer::collision::{ArmChecker, CheckerConfig, ModelGeometry, ModelOptions, Scratch, Sphere};
use veer::kinematics::Robot;
use veer::kinematics::nalgebra::{Isometry3, Point3};
use veer::rrt::{
    ClearanceMotionValidator, Error as PlanError, JointSpace, PlannerConfig, Rrt, RrtConnect,
    ShortcutConfig, StateValidityChecker, resample, shortcut,
};

mod support;

#[derive(Parser, Debug)]
#[command(
    about = "Plan an iiwa joint-space path around static spheres; prints JSON",
    allow_negative_numbers = true
)]
struct Args {
    /// Start configuration, 7 comma-separated joint angles (rad).
    #[arg(long, allow_hyphen_values = true)]
    start: String,
    /// Goal configuration, 7 comma-separated joint angles (rad).
    #[arg(long, allow_hyphen_values = true)]
    goal: String,
    /// A sphere obstacle `x,y,z,r` (m); repeat for more.
    #[arg(long = "sphere", allow_hyphen_values = true)]
    spheres: Vec<String>,
    /// Seed of the planner and the shortcutting.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// `rrt` or `rrt-connect`.
    #[arg(long, default_value = "rrt-connect")]
    planner: String,
    /// Planner range (rad).
    #[arg(long, default_value_t = 1.0)]
    range_rad: f64,
    /// Wall-time budget (s).
    #[arg(long, default_value_t = 5.0)]
    max_time_s: f64,
    /// The collision geometry: fitted, primitives or hulls (default: fitted, the built-in
    /// iiwa's own).
    #[arg(long)]
    geometry: Option<ModelGeometry>,
}

fn floats(s: &str, n: usize, what: &str) -> Result<Vec<f64>> {
    let v = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<std::result::Result<Vec<_>, _>>()
        .with_context(|| format!("{what}: expected {n} comma-separated numbers, got `{s}`"))?;
    if v.len() != n || v.iter().any(|x| !x.is_finite()) {
        bail!("{what}: expected {n} finite numbers, got `{s}`");
    }
    Ok(v)
}

/// The collision crate's checker as the planner's validity checker.
struct Validity {
    checker: ArmChecker,
    spheres: Vec<Sphere>,
    scratch: Scratch,
}

impl StateValidityChecker for Validity {
    fn is_valid(&mut self, q: &[f64]) -> bool {
        self.checker
            .is_valid(q, &self.spheres, &mut self.scratch)
            .unwrap_or(false)
    }
    fn clearance(&mut self, q: &[f64]) -> Option<f64> {
        self.checker
            .clearance(q, &self.spheres, &mut self.scratch)
            .ok()
    }
}

impl Validity {
    /// What makes `q` invalid: out-of-limit joints, links too close to a sphere, self-colliding pairs.
    fn diagnose(&mut self, q: &[f64]) -> Result<serde_json::Value> {
        let robot = self.checker.robot();
        let mut limits = Vec::new();
        for (j, lim) in robot.movable_limits().enumerate() {
            if q[j] < lim.lower || q[j] > lim.upper {
                limits.push(
                    json!({"joint": j + 1, "value": q[j], "lower": lim.lower, "upper": lim.upper}),
                );
            }
        }
        let mut poses = vec![Isometry3::identity(); robot.num_links()];
        robot.fk(q, &mut poses)?;
        let model = self.checker.model();
        let mut d = vec![0.0; model.num_links()];
        let mut links = Vec::new();
        for (i, s) in self.spheres.iter().enumerate() {
            model.link_distances(&poses, s, &mut d)?;
            for (l, &dist) in d.iter().enumerate() {
                if dist < self.checker.config().margin_m {
                    links.push(json!({"link": model.links()[l].name(), "sphere": i, "signed_distance_m": dist}));
                }
            }
        }
        let self_collision = match model.self_collision(
            &poses,
            self.checker.acm(),
            self.checker.config().self_margin_m,
        )? {
            Some(p) => json!({
                "link_a": model.links()[p.link_a].name(),
                "link_b": model.links()[p.link_b].name(),
                "signed_distance_m": p.signed_distance_m,
            }),
            None => serde_json::Value::Null,
        };
        Ok(
            json!({"out_of_limits": limits, "colliding_links": links, "self_collision": self_collision}),
        )
    }
}

fn main() -> Result<()> {
    support::quiet_on_broken_pipe(run())
}

fn run() -> Result<()> {
    let args = Args::parse();
    let start = floats(&args.start, 7, "--start")?;
    let goal = floats(&args.goal, 7, "--goal")?;
    let mut spheres = Vec::new();
    for s in &args.spheres {
        let v = floats(s, 4, "--sphere")?;
        if v[3] <= 0.0 {
            bail!("--sphere: the radius must be > 0, got {}", v[3]);
        }
        spheres.push(Sphere::new(Point3::new(v[0], v[1], v[2]), v[3]));
    }
    let robot = Robot::kuka_iiwa();
    let space = JointSpace::new(robot.lower_limits(), robot.upper_limits())?;
    let config = CheckerConfig {
        model: ModelOptions {
            geometry: args.geometry,
            ..ModelOptions::default()
        },
        ..CheckerConfig::default()
    };
    let checker = ArmChecker::new(robot, config)?;
    // clearance rates: the collision crate's displacement bound per joint, the largest over links;
    // doubled because a self-collision distance changes with both links' motion
    let dof = checker.robot().dof();
    let mut rates = Vec::with_capacity(dof);
    for j in 0..dof {
        let mut e = vec![0.0; dof];
        e[j] = 1.0;
        let mut r = 0.0f64;
        for l in 0..checker.robot().num_links() {
            r = r.max(checker.displacement_bound_m(l, &e)?);
        }
        rates.push(2.0 * r);
    }
    let scratch = checker.scratch();
    let mut validity = Validity {
        checker,
        spheres,
        scratch,
    };
    let mut motion = ClearanceMotionValidator::new(rates, 1e-4)?;
    let config = PlannerConfig {
        range: args.range_rad,
        max_time_s: args.max_time_s,
        ..PlannerConfig::default()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(args.seed);
    let result = match args.planner.as_str() {
        "rrt" => {
            Rrt::new(config)?.solve(&space, &mut validity, &mut motion, &start, &goal, &mut rng)
        }
        "rrt-connect" => RrtConnect::new(config)?.solve(
            &space,
            &mut validity,
            &mut motion,
            &start,
            &goal,
            &mut rng,
        ),
        other => bail!("--planner: expected rrt or rrt-connect, got `{other}`"),
    };
    let out = match result {
        Ok(sol) => {
            let mut path = sol.path;
            let sc = shortcut(
                &mut path,
                &space,
                &mut validity,
                &mut motion,
                &ShortcutConfig::default(),
                &mut rng,
            )?;
            let dense = resample(&path, &space, 0.05)?;
            json!({
                "solved": true,
                "planner": args.planner,
                "seed": args.seed,
                "path": dense.to_vecs(),
                "stats": sol.stats,
                "shortcut": sc,
                "path_length_rad": dense.length(&space),
            })
        }
        Err(e @ (PlanError::InvalidStart { .. } | PlanError::InvalidGoal { .. })) => {
            let (which, q) = if matches!(e, PlanError::InvalidStart { .. }) {
                ("start", &start)
            } else {
                ("goal", &goal)
            };
            json!({
                "solved": false,
                "path": [],
                "stats": null,
                "error": e.to_string(),
                "invalid": which,
                "diagnosis": validity.diagnose(q)?,
            })
        }
        Err(PlanError::Timeout { budget, stats }) => json!({
            "solved": false,
            "path": [],
            "stats": stats,
            "error": format!("no solution within the {budget:?} budget"),
        }),
        Err(e) => return Err(e.into()),
    };
    writeln!(std::io::stdout().lock(), "{}", serde_json::to_string(&out)?)?;
    Ok(())
}
