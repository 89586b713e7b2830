//! The `veer` command end to end on short runs: interrupt-and-resume is bit-identical, reports
//! are written, bad input gives clear errors.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const VEER: &str = env!("CARGO_BIN_EXE_veer");

/// A short run: small networks, 60-step episodes, frequent checkpoints.
const CONFIG: &str = r#"
total_steps = 1500
eval_every_steps = 500
eval_episodes = 2
final_eval_episodes = 3
checkpoint_every_steps = 250

[env]
max_steps = 60

[sac]
net_arch = [32, 32]
batch_size = 32
learning_starts = 200
"#;

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("veer-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn write_config(dir: &Path) -> PathBuf {
    let p = dir.join("run.toml");
    std::fs::write(&p, CONFIG).unwrap();
    p
}

fn train_cmd(config: &Path, out: &Path) -> Command {
    let mut c = Command::new(VEER);
    c.args([
        "train",
        "--algo",
        "sac",
        "--guidance",
        "rrt",
        "--seed",
        "3",
        "--config",
    ])
    .arg(config)
    .arg("--out")
    .arg(out)
    .stdout(Stdio::null())
    .stderr(Stdio::null());
    c
}

fn only_run(out: &Path) -> PathBuf {
    let runs: Vec<PathBuf> = std::fs::read_dir(out)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_dir())
        .collect();
    assert_eq!(runs.len(), 1, "{runs:?}");
    runs[0].clone()
}

/// The step of the latest checkpoint (its trainer.json; checkpoints are renamed into place).
fn checkpointed_step(out: &Path) -> u64 {
    std::fs::read_dir(out)
        .ok()
        .and_then(|mut d| d.next())
        .and_then(|e| {
            let p = e.ok()?.path().join("checkpoints/latest/trainer.json");
            std::fs::read_to_string(p).ok()
        })
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|v| v["state"]["num_timesteps"].as_u64())
        .unwrap_or(0)
}

/// With demonstrations (the `demo_bc` variant), so that they too survive the kills.
#[test]
fn interrupted_and_resumed_run_equals_uninterrupted_run() {
    let dir = scratch("resume");
    let config = write_config(&dir);
    let (a, b) = (dir.join("a"), dir.join("b"));
    let train_cmd = |config: &Path, out: &Path| {
        let mut c = train_cmd(config, out);
        c.args(["--variant", "demo_bc"]);
        c
    };
    assert!(train_cmd(&config, &a).status().unwrap().success());
    let demos = std::fs::read_to_string(only_run(&a).join("demos.json")).unwrap();
    assert!(demos.contains("\"episodes\": 50"), "{demos}");

    // Kill the second run twice, at different points, with SIGKILL; the second well before the
    // end (1,500 steps), so that an unloaded machine cannot finish the run before the kill.
    let mut child = train_cmd(&config, &b).spawn().unwrap();
    for kill_after in [500u64, 750] {
        let t0 = Instant::now();
        while checkpointed_step(&b) < kill_after {
            assert!(t0.elapsed() < Duration::from_secs(300), "no checkpoint");
            std::thread::sleep(Duration::from_millis(20));
        }
        // Somewhere past the checkpoint, mid-way through logging.
        std::thread::sleep(Duration::from_millis(30));
        child.kill().unwrap();
        child.wait().unwrap();
        let run = only_run(&b);
        assert!(
            !run.join("summary.json").exists(),
            "finished before the kill after step {kill_after} (checkpoint {})",
            checkpointed_step(&b)
        );
        child = train_cmd(&config, &b).arg("--resume").spawn().unwrap();
    }
    assert!(child.wait().unwrap().success());

    let (ra, rb) = (only_run(&a), only_run(&b));
    for f in [
        "metrics.csv",
        "metrics.jsonl",
        "eval.jsonl",
        "eval_final.json",
    ] {
        let (x, y) = (
            std::fs::read(ra.join(f)).unwrap(),
            std::fs::read(rb.join(f)).unwrap(),
        );
        assert!(!x.is_empty(), "{f} is empty");
        assert!(
            x == y,
            "{f} differs between the uninterrupted and the resumed run"
        );
    }
    // TensorBoard's events: the same (step, name, value) as metrics.csv, and the same after
    // the kills (only their wall times differ).
    let tb = |run: &Path| {
        veer_experiments::tensorboard::read_scalars(
            &run.join(veer_experiments::tensorboard::EVENTS_PATH),
        )
        .unwrap()
    };
    let (ta, tb_resumed) = (tb(&ra), tb(&rb));
    assert_eq!(ta, tb_resumed, "event files differ after resume");
    let csv: Vec<(u64, String, f32)> = std::fs::read_to_string(ra.join("metrics.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.splitn(3, ',').collect();
            (
                f[0].parse().unwrap(),
                f[1].to_string(),
                f[2].parse::<f64>().unwrap() as f32,
            )
        })
        .collect();
    assert!(csv.len() > 50);
    assert_eq!(ta, csv, "event file and metrics.csv disagree");
    // And TensorBoard's own reader agrees, where its Python package is installed (CI installs
    // it; VEER_PYTHON names the interpreter).
    tensorboard_reads(&ra.join(veer_experiments::tensorboard::EVENTS_PATH), &ta);

    // Nothing half-written is left where a checkpoint is expected.
    let ck = rb.join("checkpoints");
    let names: Vec<String> = std::fs::read_dir(&ck)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .collect();
    assert_eq!(names, vec!["latest".to_string()], "{names:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Reads `events` with TensorBoard's `EventAccumulator` and compares every scalar with
/// `expected`; skips (saying so) when the `tensorboard` package is not importable.
fn tensorboard_reads(events: &Path, expected: &[(u64, String, f32)]) {
    let python = std::env::var("VEER_PYTHON").unwrap_or_else(|_| "python3".into());
    let probe = Command::new(&python)
        .args(["-c", "import tensorboard"])
        .output();
    if !probe.is_ok_and(|o| o.status.success()) {
        eprintln!("skipped: {python} cannot import tensorboard");
        return;
    }
    let script = r#"
import json, sys
from tensorboard.backend.event_processing import event_accumulator as ea
acc = ea.EventAccumulator(sys.argv[1], size_guidance={ea.SCALARS: 0})
acc.Reload()
print(json.dumps({t: [[e.step, e.value] for e in acc.Scalars(t)] for t in acc.Tags()["scalars"]}))
"#;
    let o = Command::new(&python)
        .args(["-c", script])
        .arg(events)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let got: std::collections::BTreeMap<String, Vec<(u64, f32)>> =
        serde_json::from_slice(&o.stdout).unwrap();
    let mut want: std::collections::BTreeMap<String, Vec<(u64, f32)>> = Default::default();
    for (s, t, v) in expected {
        want.entry(t.clone()).or_default().push((*s, *v));
    }
    // TensorBoard keeps a NaN as NaN; compare bit patterns so NaN equals NaN.
    let bits = |m: &std::collections::BTreeMap<String, Vec<(u64, f32)>>| {
        m.iter()
            .map(|(k, v)| {
                (
                    k.clone(),
                    v.iter().map(|(s, x)| (*s, x.to_bits())).collect(),
                )
            })
            .collect::<std::collections::BTreeMap<String, Vec<(u64, u32)>>>()
    };
    assert_eq!(bits(&got), bits(&want), "TensorBoard read other scalars");
}

#[test]
fn finished_run_reports_evaluates_and_refuses_bad_input() {
    let dir = scratch("report");
    let config = write_config(&dir);
    let out = dir.join("runs");
    let st = train_cmd(&config, &out).status().unwrap();
    assert!(st.success());
    let run = only_run(&out);
    for f in ["rewards", "success", "outcomes", "actions", "trajectories"] {
        for ext in ["png", "svg"] {
            let p = run.join("plots").join(format!("{f}.{ext}"));
            let bytes = std::fs::read(&p).unwrap_or_default();
            // a one-outcome pie is a single disc: a small but whole SVG
            let (min, whole) = match ext {
                "svg" => (500, bytes.trim_ascii_end().ends_with(b"</svg>")),
                _ => (1000, bytes.starts_with(b"\x89PNG")),
            };
            assert!(
                bytes.len() > min && whole,
                "{} missing, empty or cut short",
                p.display()
            );
        }
    }
    let md = std::fs::read_to_string(run.join("report.md")).unwrap();
    assert!(md.contains("| sac_rrt |"), "{md}");

    let o = Command::new(VEER)
        .args(["eval", "--episodes", "2", "--run"])
        .arg(&run)
        .output()
        .unwrap();
    assert!(o.status.success());
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for k in [
        "success_rate",
        "collision_rate",
        "timeout_rate",
        "mean_return",
        "mean_path_length_m",
    ] {
        assert!(v[k].is_number(), "{k} missing in {v}");
    }
    let rates = v["success_rate"].as_f64().unwrap()
        + v["collision_rate"].as_f64().unwrap()
        + v["timeout_rate"].as_f64().unwrap();
    assert!((rates - 1.0).abs() < 1e-12);
    // The 95% intervals and the time to target come with the rates.
    let ci = v["success_ci95"].as_array().unwrap();
    assert!(ci[0].as_f64().unwrap() <= v["success_rate"].as_f64().unwrap());

    // The actions of those episodes, and the actor exported: read back, the ONNX file gives
    // the same actions on the recorded episodes' first observations (the first step of each
    // is the reset's, which `eval --actions` and the policy see alike).
    let actions = dir.join("actions.jsonl");
    let o = Command::new(VEER)
        .args(["eval", "--episodes", "2", "--actions"])
        .arg(&actions)
        .arg("--run")
        .arg(&run)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let episodes: Vec<serde_json::Value> = std::fs::read_to_string(&actions)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(episodes.len(), 2);
    assert!(
        episodes
            .iter()
            .all(|e| e["actions"].as_array().unwrap().len() <= 60)
    );
    let onnx = dir.join("policy.onnx");
    let o = Command::new(VEER)
        .args(["export", "--out"])
        .arg(&onnx)
        .arg("--run")
        .arg(&run)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(
        (v["algo"].as_str(), v["obs_dim"].as_u64()),
        (Some("sac"), Some(14))
    );
    let mut exported = veer_rl::policy::onnx::read(&std::fs::read(&onnx).unwrap()).unwrap();
    assert!(
        exported
            .get("veer.env_config")
            .unwrap()
            .contains("max_steps\":60")
    );
    let mut env = veer_env::ArmEnv::new(
        veer_experiments::RunConfig::from_file(run.join("config.toml"))
            .unwrap()
            .env,
    )
    .unwrap();
    for e in &episodes {
        let obs = veer_rl::Environment::reset(&mut env, e["seed"].as_u64()).unwrap();
        let want: Vec<f32> = serde_json::from_value(e["actions"][0].clone()).unwrap();
        assert_eq!(exported.policy.act(&obs).unwrap(), want);
    }
    let o = Command::new(VEER)
        .args(["export", "--format", "tflite", "--run"])
        .arg(&run)
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("onnx is the only"));

    // The diagnosis: the critic at the start state and the scripted policies' values.
    let o = Command::new(VEER)
        .args(["diagnose", "--episodes", "2", "--run"])
        .arg(&run)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(
        v["mean_q_start"].is_number() && v["mean_log_std"].is_number(),
        "{v}"
    );
    assert_eq!(v["learned"]["episodes"], 2);
    let names: Vec<&str> = v["scripted"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["policy"].as_str().unwrap())
        .collect();
    assert_eq!(names[..2], ["reference", "hover_100mm"]);

    // A policy of the paper's 14-D state cannot be evaluated on the dynamic family.
    let o = Command::new(VEER)
        .args(["eval", "--episodes", "2", "--scenario", "dynamic", "--run"])
        .arg(&run)
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("observation differs"), "{err}");

    // `report` again on the folder of runs.
    let o = Command::new(VEER).arg("report").arg(&out).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.join("report.md").is_file());

    let bad: [&[&str]; 7] = [
        &["train", "--guidance", "sideways", "--steps", "10"],
        &["train", "--variant", "sideways", "--steps", "10"],
        &[
            "train",
            "--variant",
            "demo",
            "--guidance",
            "none",
            "--steps",
            "10",
        ],
        &["train", "--steps", "0"],
        &["eval", "--run", "/nonexistent/veer-run"],
        &["export", "--run", "/nonexistent/veer-run"],
        &["report", "/nonexistent/veer-runs"],
    ];
    for args in bad {
        let o = Command::new(VEER)
            .args(args)
            .current_dir(&dir)
            .output()
            .unwrap();
        assert!(!o.status.success(), "{args:?} succeeded");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains("Error") || err.contains("error"),
            "{args:?}: {err}"
        );
        assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    }
    let mut cfg = std::fs::read_to_string(&config).unwrap();
    cfg.push_str("\nbogus_field = 1\n");
    std::fs::write(&config, cfg).unwrap();
    let o = Command::new(VEER)
        .args(["train", "--config"])
        .arg(&config)
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("bogus_field"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_dynamic_scene_trains_names_its_runs_and_evaluates_on_a_harder_family() {
    let dir = scratch("dynamic");
    let config = write_config(&dir);
    let out = dir.join("runs");
    let st = Command::new(VEER)
        .args([
            "train",
            "--scenario",
            "dynamic",
            "--guidance",
            "residual",
            "--steps",
            "400",
            "--config",
        ])
        .arg(&config)
        .arg("--out")
        .arg(&out)
        .stdout(Stdio::null())
        .status()
        .unwrap();
    assert!(st.success());
    let run = only_run(&out);
    let name = run.file_name().unwrap().to_string_lossy().to_string();
    assert!(
        name.starts_with("dynamic_sac_residual__sac__residual__"),
        "{name}"
    );
    let toml = std::fs::read_to_string(run.join("config.toml")).unwrap();
    assert!(
        toml.contains("scene = \"dynamic\"") && toml.contains("[env.family]"),
        "{toml}"
    );
    // One more sphere and faster ones than it trained with: evaluated, its layout kept.
    let harder = dir.join("harder.toml");
    std::fs::write(
        &harder,
        "max_steps = 60\nobservation = \"dynamic\"\nrandomize_phase = false\nobstacles = []\n\
         [family]\nspheres = [1, 5]\nspeed_mps = [0.15, 0.6]\n\
         [guidance]\nplan_obstacles = \"snapshot\"\nprediction = \"constant_velocity\"\n",
    )
    .unwrap();
    let o = Command::new(VEER)
        .args(["eval", "--episodes", "3", "--seed", "2000000", "--scenario"])
        .arg(&harder)
        .arg("--run")
        .arg(&run)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("observes the nearest 4"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["episodes"], 3);
    let _ = std::fs::remove_dir_all(&dir);
}
