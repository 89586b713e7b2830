//! The examples as a user runs them: each prints its usage on `--help`; `distance` on a URDF
//! file keeps the file's shapes (the closed-form distances of the fixture's primitives URDF) and
//! takes `--geometry`; a URDF no robot has (30,000 links) is a clear error, not a crash.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

/// `target/<profile>/examples/NAME`, built with this test (examples are part of `cargo test`).
fn example(name: &str) -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let profile_dir = exe.parent().unwrap().parent().unwrap();
    profile_dir
        .join("examples")
        .join(format!("{name}{}", std::env::consts::EXE_SUFFIX))
}

fn run(name: &str, args: &[&str], stdin: &str) -> Output {
    let mut child = Command::new(example(name))
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("{name}: {e}"));
    child
        .stdin
        .take()
        .unwrap()
        .write_all(stdin.as_bytes())
        .unwrap();
    child.wait_with_output().unwrap()
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

#[test]
fn every_example_prints_its_usage_on_help() {
    for name in [
        "fk",
        "distance",
        "plan",
        "rollout",
        "pendulum",
        "sac_rrt",
        "control_loop",
    ] {
        let o = run(name, &["--help"], "");
        assert!(o.status.success(), "{name}: {}", text(&o));
        assert!(
            text(&o).to_lowercase().contains("usage"),
            "{name}: {}",
            text(&o)
        );
    }
}

fn collision_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("crates/collision/tests/data")
}

/// The fixture's cases (PyBullet and closed form on the primitives URDF) as `distance` input
/// lines, with each case's per-link distances.
fn fixture_cases() -> Vec<(String, serde_json::Map<String, serde_json::Value>)> {
    let text = std::fs::read_to_string(collision_dir().join("collision_cases.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["cases"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| {
            let mut nums: Vec<f64> = c["q"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect();
            nums.extend(
                c["center"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|x| x.as_f64().unwrap()),
            );
            nums.push(c["radius"].as_f64().unwrap());
            let line: Vec<String> = nums.iter().map(|x| format!("{x:?}")).collect();
            (line.join(" "), c["links"].as_object().unwrap().clone())
        })
        .collect()
}

/// The largest per-link difference between `distance`'s output and the fixture, m.
fn worst_error(args: &[&str]) -> f64 {
    let cases = fixture_cases();
    let input: String = cases.iter().map(|(l, _)| format!("{l}\n")).collect();
    let o = run("distance", args, &input);
    assert!(o.status.success(), "{}", text(&o));
    let out = String::from_utf8(o.stdout).unwrap();
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(lines.len(), cases.len());
    let mut worst = 0.0f64;
    for (line, (_, want)) in lines.iter().zip(&cases) {
        let got: serde_json::Value = serde_json::from_str(line).unwrap();
        for (link, d) in want {
            let g = got["links"][link].as_f64().unwrap();
            worst = worst.max((g - d.as_f64().unwrap()).abs());
        }
    }
    worst
}

#[test]
fn distance_keeps_a_urdf_files_own_shapes_and_takes_the_geometry() {
    let urdf = collision_dir().join("kuka_iiwa_primitives.urdf");
    let urdf = urdf.to_str().unwrap();
    let primitives = worst_error(&[urdf, "--geometry", "primitives"]);
    assert!(primitives < 1e-9, "{primitives}");
    let own = worst_error(&[urdf]);
    assert!(own < 1e-9, "a URDF file keeps its shapes: {own}");
    // The built-in iiwa defaults to its fitted hulls: millimetres from the primitives.
    let fitted = worst_error(&[]);
    assert!(fitted > 1e-3, "{fitted}");
    // Fitted hulls on a file are allowed when its kinematics are the built-in iiwa's.
    let o = run(
        "distance",
        &[urdf, "--geometry", "fitted"],
        "0 0 0 0 0 0 0 0.5 0 0.6 0.1\n",
    );
    assert!(o.status.success(), "{}", text(&o));
}

#[test]
fn fitted_hulls_on_another_robot_are_refused_with_what_differs() {
    let urdf = std::fs::read_to_string(collision_dir().join("kuka_iiwa_primitives.urdf")).unwrap();
    let wider = urdf.replacen("upper=\"2.09439510239\"", "upper=\"2.5\"", 1);
    assert_ne!(wider, urdf);
    let dir = std::env::temp_dir().join(format!("veer-examples-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("wider.urdf");
    std::fs::write(&path, wider).unwrap();
    let o = run(
        "distance",
        &[path.to_str().unwrap(), "--geometry", "fitted"],
        "",
    );
    assert!(!o.status.success());
    let t = text(&o);
    assert!(
        t.contains("does not match") && t.contains("upper limit"),
        "{t}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_urdf_with_30000_links_is_an_error_naming_the_limit() {
    let mut urdf = String::from("<robot name=\"chain\">\n<link name=\"l0\"/>\n");
    for i in 1..30_000 {
        urdf.push_str(&format!(
            "<link name=\"l{i}\"><collision><geometry><sphere radius=\"0.01\"/></geometry></collision></link>\n<joint name=\"j{i}\" type=\"revolute\"><parent link=\"l{}\"/><child link=\"l{i}\"/><origin xyz=\"0 0 0.01\"/><axis xyz=\"0 0 1\"/><limit lower=\"-1\" upper=\"1\" effort=\"1\" velocity=\"1\"/></joint>\n",
            i - 1
        ));
    }
    urdf.push_str("</robot>\n");
    let dir = std::env::temp_dir().join(format!("veer-chain-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("chain.urdf");
    std::fs::write(&path, urdf).unwrap();
    let o = run("distance", &[path.to_str().unwrap()], "");
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let t = text(&o);
    assert!(t.contains("30000 links") && t.contains("1024"), "{t}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The main command's committed result run.
fn main_policy_run() -> PathBuf {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/results/main-policy");
    std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.join("model").is_dir())
        .expect("a committed run with its model")
}

/// `control_loop`, fed an episode's sphere positions as a stream, commands what the policy
/// did in that episode: the same actions, bit for bit, from the exported ONNX file.
#[test]
fn the_control_loop_reproduces_an_episodes_actions_from_the_exported_policy() {
    use veer::env::Environment as _;
    let run_dir = main_policy_run();
    let dir = std::env::temp_dir().join(format!("veer-control-loop-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let onnx = dir.join("policy.onnx");
    veer::experiments::export::export_run(&run_dir, Some(&onnx)).unwrap();
    // The episode, recorded without the env's exploration noise (a robot has none).
    let config = veer::experiments::RunConfig::from_file(run_dir.join("config.toml"))
        .unwrap()
        .resolved()
        .unwrap();
    let mut env_config = config.env.clone();
    env_config.action.noise_std = 0.0;
    let mut env = veer::env::ArmEnv::new(env_config).unwrap();
    let mut policy = veer::rl::policy::ActorPolicy::load(&run_dir).unwrap();
    let mut obs = env.reset(Some(7)).unwrap();
    let dof = env.action_space().dim();
    let (mut stream, mut actions) = (String::new(), Vec::new());
    loop {
        let t = env.time_s();
        for i in 0..env.obstacles().len() {
            let c = &obs[dof + 1 + 3 * i..][..3];
            stream.push_str(&format!(
                "{{\"t\": {t}, \"sphere\": {i}, \"centre\": [{}, {}, {}]}}\n",
                c[0], c[1], c[2]
            ));
        }
        let a = policy.act(&obs).unwrap();
        actions.push(a.clone());
        let step = env.step(&a).unwrap();
        if step.terminated || step.truncated {
            break;
        }
        obs = step.obs;
    }
    assert_eq!(env.outcome(), veer::env::Outcome::Success);
    let o = run(
        "control_loop",
        &["--policy", onnx.to_str().unwrap()],
        &stream,
    );
    assert!(o.status.success(), "{}", text(&o));
    let lines: Vec<serde_json::Value> = String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), actions.len(), "{}", text(&o));
    for (k, (line, want)) in lines.iter().zip(&actions).enumerate() {
        let got: Vec<f32> = serde_json::from_value(line["action"].clone()).unwrap();
        assert_eq!(&got, want, "step {k}");
    }
    // At 500 Hz: 21 interpolated commands per tick, the same policy ticks.
    let o = run(
        "control_loop",
        &["--policy", onnx.to_str().unwrap(), "--command-hz", "500"],
        &stream,
    );
    assert!(o.status.success(), "{}", text(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    let ticks = out.lines().filter(|l| l.contains("\"action\"")).count();
    assert_eq!(out.lines().count(), ticks * 22, "{}", text(&o));
    std::fs::remove_dir_all(&dir).ok();
}
