//! Run folders that cannot lose work: each fault a crash, a user or a disk can leave in a run
//! folder makes `veer train --resume` refuse with an error naming the file, and leaves the logs
//! as they were; a finished run's missing report is finished; a second process cannot train
//! the same folder; everything a run writes reads back.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

const VEER: &str = env!("CARGO_BIN_EXE_veer");

/// A short run: small networks, 60-step episodes, frequent checkpoints.
const CONFIG: &str = r#"
total_steps = 4000
eval_every_steps = 400
eval_episodes = 2
final_eval_episodes = 3
checkpoint_every_steps = 200

[env]
max_steps = 60

[sac]
net_arch = [16, 16]
batch_size = 16
learning_starts = 100
"#;

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("veer-faults-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn train(config: &Path, out: &Path, extra: &[&str]) -> Command {
    let mut c = Command::new(VEER);
    c.args(["train", "--guidance", "rrt", "--seed", "4", "--config"])
        .arg(config)
        .arg("--out")
        .arg(out)
        .args(extra);
    c
}

fn run_dirs(out: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(out)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_dir())
        .collect();
    v.sort();
    v
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let dst = to.join(e.file_name());
        if e.path().is_dir() {
            copy_dir(&e.path(), &dst);
        } else {
            std::fs::copy(e.path(), dst).unwrap();
        }
    }
}

/// The run's four logs, byte for byte.
fn logs(run: &Path) -> Vec<Vec<u8>> {
    ["metrics.csv", "metrics.jsonl", "eval.jsonl", "timing.csv"]
        .iter()
        .map(|f| std::fs::read(run.join(f)).unwrap_or_default())
        .collect()
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// An unfinished run folder: trained past its 400-step checkpoint, then killed.
fn interrupted_run(root: &Path, config: &Path) -> PathBuf {
    let out = root.join("base");
    let mut child = train(config, &out, &[])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    // The step of the latest checkpoint (its trainer.json; checkpoints are renamed into place).
    let reached = |out: &Path| {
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
    };
    while reached(&out) < 400 {
        assert!(t0.elapsed() < Duration::from_secs(300), "no checkpoint");
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(100));
    child.kill().unwrap();
    child.wait().unwrap();
    let run = run_dirs(&out).pop().unwrap();
    assert!(
        !run.join("summary.json").exists(),
        "finished before the kill"
    );
    run
}

#[test]
fn resume_refuses_what_it_cannot_continue_exactly() {
    let root = scratch("refuse");
    let config = root.join("run.toml");
    std::fs::write(&config, CONFIG).unwrap();
    let base = interrupted_run(&root, &config);
    let name = base.file_name().unwrap().to_owned();

    type Fault = fn(&Path);
    let faults: [(&str, Fault, &str); 9] = [
        (
            "trainer.json missing",
            |r| std::fs::remove_file(r.join("checkpoints/latest/trainer.json")).unwrap(),
            "trainer.json",
        ),
        (
            "trainer.json a folder",
            |r| {
                let p = r.join("checkpoints/latest/trainer.json");
                std::fs::remove_file(&p).unwrap();
                std::fs::create_dir(&p).unwrap();
            },
            "trainer.json",
        ),
        (
            "latest gone",
            |r| std::fs::remove_dir_all(r.join("checkpoints/latest")).unwrap(),
            "checkpoints/latest",
        ),
        (
            "latest a file",
            |r| {
                std::fs::remove_dir_all(r.join("checkpoints/latest")).unwrap();
                std::fs::write(r.join("checkpoints/latest"), b"x").unwrap();
            },
            "checkpoints/latest",
        ),
        (
            "config.toml missing",
            |r| std::fs::remove_file(r.join("config.toml")).unwrap(),
            "config.toml",
        ),
        (
            "a weight changed",
            |r| {
                let p = r.join("checkpoints/latest/agent/actor.safetensors");
                let mut b = std::fs::read(&p).unwrap();
                let n = b.len();
                b[n - 2] ^= 1;
                std::fs::write(&p, b).unwrap();
            },
            "actor.safetensors",
        ),
        (
            "the step count edited",
            |r| {
                let p = r.join("checkpoints/latest/trainer.json");
                let t = std::fs::read_to_string(&p).unwrap();
                std::fs::write(
                    &p,
                    t.replacen("\"num_timesteps\": ", "\"num_timesteps\": 1", 1),
                )
                .unwrap();
            },
            "trainer.json",
        ),
        (
            "a logged line changed before the checkpoint",
            |r| {
                let p = r.join("metrics.csv");
                let t = std::fs::read_to_string(&p).unwrap();
                std::fs::write(
                    &p,
                    t.replacen("charts/episodic_length,60", "charts/episodic_length,61", 1),
                )
                .unwrap();
            },
            "metrics.csv",
        ),
        (
            "a log lost",
            |r| std::fs::remove_file(r.join("eval.jsonl")).unwrap(),
            "eval.jsonl",
        ),
    ];
    for (what, fault, names) in faults {
        let out = root.join(what.replace(' ', "_"));
        let run = out.join(&name);
        copy_dir(&base, &run);
        fault(&run);
        let before = logs(&run);
        let o = train(&config, &out, &["--resume"]).output().unwrap();
        let msg = text(&o);
        assert!(!o.status.success(), "{what}: resumed anyway: {msg}");
        assert!(
            msg.contains(names),
            "{what}: the error does not name {names}: {msg}"
        );
        assert!(!msg.contains("panicked"), "{what}: {msg}");
        assert_eq!(logs(&run), before, "{what}: the logs were changed");
        assert_eq!(
            run_dirs(&out).len(),
            1,
            "{what}: a new run folder was started"
        );
    }

    // Other options than the folder's: refused, naming the field.
    let out = root.join("other_steps");
    copy_dir(&base, &out.join(&name));
    let o = train(&config, &out, &["--resume", "--steps", "900"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(text(&o).contains("total_steps"), "{}", text(&o));

    // The folder names its geometry and what built it; another geometry is refused.
    let toml = std::fs::read_to_string(base.join("config.toml")).unwrap();
    assert!(toml.contains("geometry = \"fitted\""), "{toml}");
    let provenance = std::fs::read_to_string(base.join("provenance.json")).unwrap();
    assert!(
        provenance.contains("\"veer_version\": \"0.1.0\""),
        "{provenance}"
    );
    let out = root.join("other_geometry");
    copy_dir(&base, &out.join(&name));
    let other = root.join("primitives.toml");
    std::fs::write(
        &other,
        CONFIG.replace("[env]\n", "[env]\ngeometry = \"primitives\"\n"),
    )
    .unwrap();
    let o = train(&other, &out, &["--resume"]).output().unwrap();
    assert!(!o.status.success());
    assert!(text(&o).contains("env.geometry"), "{}", text(&o));

    // A second process on the same folder: refused while the first holds it.
    let out = root.join("locked");
    let run = out.join(&name);
    copy_dir(&base, &run);
    let lock = veer_experiments::run_dir::RunLock::acquire(&run).unwrap();
    let o = train(&config, &out, &["--resume"]).output().unwrap();
    assert!(!o.status.success());
    assert!(text(&o).contains("another process"), "{}", text(&o));
    drop(lock);

    // The same folder resumes, says so, and finishes; an older unfinished run is found before
    // a newer finished one of the same scenario and seed.
    let newer = out.join(format!("{}9", name.to_string_lossy()));
    copy_dir(&run, &newer);
    std::fs::write(newer.join("summary.json"), b"{}").unwrap();
    let o = train(&config, &out, &["--resume"]).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    // The step of the checkpoint it continues from (timing.csv has evaluations' lines too).
    let trainer: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(base.join("checkpoints/latest/trainer.json")).unwrap(),
    )
    .unwrap();
    let step = trainer["state"]["num_timesteps"].as_u64().unwrap();
    let said = format!("resuming {} at step {step} of 4000", run.display());
    assert!(text(&o).contains(&said), "{said}: {}", text(&o));
    assert!(run.join("summary.json").is_file() && run.join("report.md").is_file());
    let provenance = std::fs::read_to_string(run.join("provenance.json")).unwrap();
    assert!(
        provenance.contains(&format!("\"step\": {step}")),
        "{provenance}"
    );
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn finished_runs_read_back_and_get_their_report() {
    let root = scratch("finish");
    let config = root.join("run.toml");
    // No obstacles: the closest distance is infinite, and must read back as such.
    let cfg = CONFIG
        .replace("total_steps = 4000", "total_steps = 400")
        .replace("[env]\n", "[env]\nobstacles = []\n");
    std::fs::write(&config, cfg).unwrap();
    let out = root.join("runs");
    let o = train(&config, &out, &[]).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let run = run_dirs(&out).pop().unwrap();
    let summary = std::fs::read_to_string(run.join("summary.json")).unwrap();
    assert!(
        summary.contains("\"mean_min_distance_m\": \"inf\""),
        "{summary}"
    );

    // A kill between the summary and the report: resume writes the report.
    std::fs::remove_file(run.join("report.md")).unwrap();
    std::fs::remove_dir_all(run.join("plots")).unwrap();
    let o = train(&config, &out, &["--resume"]).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("finished already"), "{}", text(&o));
    assert!(run.join("report.md").is_file() && run.join("plots/rewards.png").is_file());

    // One bad line in metrics.csv costs that line, named in the report, not the run's curve.
    let p = run.join("metrics.csv");
    let t = std::fs::read_to_string(&p).unwrap();
    let lines: Vec<&str> = t.lines().collect();
    let mut damaged = lines.clone();
    damaged[3] = "garbage";
    std::fs::write(&p, damaged.join("\n") + "\n").unwrap();
    let o = Command::new(VEER).arg("report").arg(&run).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let md = std::fs::read_to_string(run.join("report.md")).unwrap();
    assert!(md.contains("metrics.csv:4"), "{md}");
    assert!(text(&o).contains("metrics.csv:4"));

    // An unreadable summary is an error naming it, not a run listed as unfinished.
    std::fs::write(run.join("summary.json"), b"{\"scenario\": ").unwrap();
    let o = Command::new(VEER).arg("report").arg(&run).output().unwrap();
    assert!(!o.status.success());
    assert!(text(&o).contains("summary.json"), "{}", text(&o));

    // A damaged final model: `eval` names the file.
    std::fs::write(run.join("summary.json"), summary).unwrap();
    let p = run.join("model/agent/critic.safetensors");
    let mut b = std::fs::read(&p).unwrap();
    b[20] ^= 0xff;
    std::fs::write(&p, b).unwrap();
    let o = Command::new(VEER)
        .args(["eval", "--episodes", "1", "--run"])
        .arg(&run)
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(text(&o).contains("critic.safetensors"), "{}", text(&o));
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn sizes_beyond_the_machine_and_negative_numbers_are_refused() {
    let root = scratch("sizes");
    for (toml, field) in [
        ("[sac]\nbatch_size = 1000000000000\n", "batch_size"),
        ("[sac]\nnet_arch = [200000, 200000]\n", "net_arch"),
        ("[sac]\nbuffer_size = 100000000000000\n", "buffer_size"),
    ] {
        let config = root.join("c.toml");
        std::fs::write(&config, toml).unwrap();
        let o = train(&config, &root.join("runs"), &["--steps", "10"])
            .output()
            .unwrap();
        assert!(!o.status.success(), "{toml}");
        assert!(text(&o).contains(field), "{toml}: {}", text(&o));
        assert!(!text(&o).contains("memory allocation"), "{}", text(&o));
    }
    let o = Command::new(VEER)
        .args(["train", "--steps", "-5"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    let t = text(&o);
    assert!(
        t.contains("-5") && !t.contains("unexpected argument"),
        "{t}"
    );
    let _ = std::fs::remove_dir_all(&root);
}
