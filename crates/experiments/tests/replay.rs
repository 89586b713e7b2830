//! `veer replay` and the report's replays end to end on a tiny trained run: the GIF decodes,
//! has one frame per step plus the reset frame (or per the stride at high speed), plays in
//! real time, changes where the arm moves, stays small; `veer report` links the replays;
//! bad input fails cleanly.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

const VEER: &str = env!("CARGO_BIN_EXE_veer");

/// A tiny run: small networks, 40-step episodes.
const CONFIG: &str = r#"
total_steps = 300
eval_every_steps = 300
eval_episodes = 1
final_eval_episodes = 2
checkpoint_every_steps = 300

[env]
max_steps = 40

[sac]
net_arch = [16, 16]
batch_size = 16
learning_starts = 100
"#;

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("veer-replay-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn veer(args: &[&str]) -> Output {
    Command::new(VEER).args(args).output().unwrap()
}

fn ok(o: &Output) -> String {
    assert!(
        o.status.success(),
        "veer failed: {}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// Trains a tiny run under `out` and returns its folder.
fn train(out: &Path, guidance: &str) -> PathBuf {
    let config = out.join("run.toml");
    std::fs::write(&config, CONFIG).unwrap();
    ok(&veer(&[
        "train",
        "--algo",
        "sac",
        "--guidance",
        guidance,
        "--seed",
        "5",
        "--config",
        config.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]));
    let runs: Vec<PathBuf> = std::fs::read_dir(out)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_dir())
        .collect();
    assert_eq!(runs.len(), 1, "{runs:?}");
    runs[0].clone()
}

/// The tiny SAC+RRT run shared by the tests.
fn run_dir() -> &'static Path {
    static RUN: OnceLock<PathBuf> = OnceLock::new();
    RUN.get_or_init(|| train(&scratch("run"), "rrt"))
}

/// Steps of the first evaluation episode, from `veer eval --episodes 1`.
fn eval_length(run: &Path, seed: Option<u64>) -> usize {
    let mut args = vec!["eval", "--run", run.to_str().unwrap(), "--episodes", "1"];
    let s = seed.map(|s| s.to_string());
    if let Some(s) = &s {
        args.extend(["--seed", s]);
    }
    let json: serde_json::Value = serde_json::from_str(&ok(&veer(&args))).unwrap();
    let len = json["mean_length"].as_f64().unwrap();
    assert!(len >= 1.0 && len.fract() == 0.0, "{len}");
    len as usize
}

/// A decoded GIF: its size, each frame composited (RGBA) and each frame's delay (cs).
struct Decoded {
    width: usize,
    height: usize,
    frames: Vec<Vec<u8>>,
    delays: Vec<u16>,
}

fn decode(path: &Path) -> Decoded {
    let mut opts = gif::DecodeOptions::new();
    opts.set_color_output(gif::ColorOutput::RGBA);
    let mut d = opts.read_info(std::fs::File::open(path).unwrap()).unwrap();
    let (width, height) = (d.width() as usize, d.height() as usize);
    let mut canvas = vec![0u8; width * height * 4];
    let (mut frames, mut delays) = (Vec::new(), Vec::new());
    while let Some(f) = d.read_next_frame().unwrap() {
        let (fw, fh) = (f.width as usize, f.height as usize);
        let (l, t) = (f.left as usize, f.top as usize);
        assert!(
            l + fw <= width && t + fh <= height,
            "frame outside the picture"
        );
        for y in 0..fh {
            for x in 0..fw {
                let s = (y * fw + x) * 4;
                if f.buffer[s + 3] == 0 {
                    continue; // transparent: the previous frame shows through
                }
                let o = ((t + y) * width + l + x) * 4;
                canvas[o..o + 4].copy_from_slice(&f.buffer[s..s + 4]);
            }
        }
        assert_eq!(f.dispose, gif::DisposalMethod::Keep);
        frames.push(canvas.clone());
        delays.push(f.delay);
    }
    Decoded {
        width,
        height,
        frames,
        delays,
    }
}

/// Pixels that differ between frames `a` and `b` in columns `x0..x1`.
fn changed(g: &Decoded, a: usize, b: usize, x0: usize, x1: usize) -> usize {
    let (fa, fb) = (&g.frames[a], &g.frames[b]);
    let mut n = 0;
    for y in 0..g.height {
        for x in x0..x1 {
            let i = (y * g.width + x) * 4;
            if fa[i..i + 3] != fb[i..i + 3] {
                n += 1;
            }
        }
    }
    n
}

#[test]
fn replay_has_one_frame_per_step_and_moves() {
    let run = run_dir();
    let steps = eval_length(run, None);
    let out = run.join("test_replay.gif");
    let stdout = ok(&veer(&[
        "replay",
        "--run",
        run.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]));
    assert!(stdout.contains("test_replay.gif"), "{stdout}");
    let bytes = std::fs::metadata(&out).unwrap().len();
    assert!(bytes < 3_000_000, "{bytes} bytes");
    let g = decode(&out);
    assert_eq!((g.width, g.height), (720, 360));
    // One frame per step.
    assert_eq!(g.frames.len(), steps, "{steps} steps");
    // Real time: every frame but the last lasts dt = 1/24 s (rounded cumulatively); the last is
    // held at least 1 s.
    let total: u32 = g.delays[..steps - 1].iter().map(|&d| u32::from(d)).sum();
    let ideal = (steps - 1) as f64 * 100.0 / 24.0;
    assert!(
        (f64::from(total) - ideal).abs() <= 1.0,
        "{total} cs for {ideal}"
    );
    assert!(g.delays[..steps - 1].iter().all(|&d| (4..=5).contains(&d)));
    assert!(g.delays[steps - 1] >= 100);
    let steps = steps - 1; // the last frame's index
    // The 3-D panel (left 58%) changes as the arm moves: between the first and last frames,
    // and between most consecutive frames.
    let panel = (g.width as f64 * 0.58) as usize;
    assert!(
        changed(&g, 0, steps, 0, panel) > 300,
        "the 3-D view did not change"
    );
    let moving = (0..steps)
        .filter(|&k| changed(&g, k, k + 1, 0, panel) > 20)
        .count();
    assert!(
        moving * 2 >= steps,
        "only {moving} of {steps} frames changed"
    );
    // The arm itself (its orange links) is drawn and moves (up to the frame before the last,
    // which carries the outcome, in orange for a time-out).
    let orange = |f: &[u8], i: usize| f[i] > 180 && (60..170).contains(&f[i + 1]) && f[i + 2] < 90;
    let (mut arm, mut moved) = (0, 0);
    for y in 0..g.height {
        for x in 0..panel {
            let i = (y * g.width + x) * 4;
            let (a, b) = (
                orange(&g.frames[0], i),
                orange(&g.frames[(steps - 1).max(1)], i),
            );
            arm += usize::from(a);
            moved += usize::from(a != b);
        }
    }
    assert!(arm > 500, "the arm is not drawn ({arm} orange pixels)");
    assert!(
        moved > 30,
        "the arm did not move ({moved} of {arm} orange pixels changed)"
    );
    // The time series panel draws its curves as time goes on.
    assert!(changed(&g, 0, steps, panel + 10, g.width) > 100);
}

#[test]
fn replay_speed_and_episodes() {
    let run = run_dir();
    let first = eval_length(run, None);
    let second = eval_length(run, Some(1_000_001));
    // Two episodes one after the other, twice as fast.
    let out = run.join("two.gif");
    ok(&veer(&[
        "replay",
        "--run",
        run.to_str().unwrap(),
        "--episodes",
        "2",
        "--speed",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]));
    let g = decode(&out);
    assert_eq!(g.frames.len(), first + second);
    let total: u32 = g.delays[..first - 1].iter().map(|&d| u32::from(d)).sum();
    let ideal = (first - 1) as f64 * 100.0 / 48.0;
    assert!(
        (f64::from(total) - ideal).abs() <= 1.0,
        "{total} cs for {ideal}"
    );
    // At 4x a frame would last ~1 cs: every second frame is kept (and the last one).
    let out = run.join("fast.gif");
    ok(&veer(&[
        "replay",
        "--run",
        run.to_str().unwrap(),
        "--speed",
        "4",
        "--out",
        out.to_str().unwrap(),
    ]));
    let g = decode(&out);
    assert_eq!(g.frames.len(), first / 2 + first % 2);
    assert!(g.delays.iter().all(|&d| d >= 2));
    // The default name carries the seed when one is given.
    ok(&veer(&[
        "replay",
        "--run",
        run.to_str().unwrap(),
        "--seed",
        "1000001",
    ]));
    assert_eq!(decode(&run.join("replay_1000001.gif")).frames.len(), second);
}

#[test]
fn replay_rejects_bad_input() {
    let dir = scratch("bad");
    let missing = dir.join("nope");
    for args in [
        vec!["replay", "--run", missing.to_str().unwrap()],
        vec!["replay", "--run", dir.to_str().unwrap()],
    ] {
        let o = veer(&args);
        assert_eq!(o.status.code(), Some(1), "{args:?}");
        assert!(!String::from_utf8_lossy(&o.stderr).contains("panicked"));
    }
    let run = run_dir().to_str().unwrap();
    for args in [
        vec!["replay", "--run", run, "--episodes", "0"],
        vec!["replay", "--run", run, "--speed", "0"],
        vec!["replay", "--run", run, "--speed", "-1"],
        vec![
            "replay",
            "--run",
            run,
            "--seed",
            "18446744073709551615",
            "--episodes",
            "2",
        ],
        vec!["replay", "--run", run, "--seed", "x"],
    ] {
        let o = veer(&args);
        assert!(!o.status.success(), "{args:?}");
        assert!(
            !String::from_utf8_lossy(&o.stderr).contains("panicked"),
            "{args:?}"
        );
    }
}

#[test]
fn report_lists_replays() {
    let run = run_dir();
    // `veer train` wrote the report with a replay already; render them again from scratch.
    let _ = std::fs::remove_dir_all(run.join("replays"));
    ok(&veer(&["report", run.to_str().unwrap()]));
    let md = std::fs::read_to_string(run.join("report.md")).unwrap();
    assert!(md.contains("## Replays"), "{md}");
    let links: Vec<&str> = md
        .lines()
        .filter_map(|l| l.strip_prefix("!["))
        .filter_map(|l| l.split("](").nth(1)?.strip_suffix(')'))
        .filter(|l| l.ends_with(".gif"))
        .collect();
    assert!(!links.is_empty(), "{md}");
    let eval: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("eval_final.json")).unwrap())
            .unwrap();
    let traces = eval["traces"].as_array().unwrap();
    // A success and a failure if the final evaluation had both, else one of them.
    let kinds: std::collections::BTreeSet<bool> = traces
        .iter()
        .map(|t| t["outcome"].as_str() == Some("success"))
        .collect();
    assert_eq!(links.len(), kinds.len(), "{md}");
    for l in links {
        assert!(l.starts_with("replays/"), "{l}");
        let g = decode(&run.join(l));
        assert!(g.frames.len() >= 2);
    }
    // A logs-only copy (no model, no checkpoint) gets a note instead.
    let logs = scratch("logs").join(run.file_name().unwrap());
    std::fs::create_dir_all(&logs).unwrap();
    for f in [
        "config.toml",
        "metrics.csv",
        "metrics.jsonl",
        "eval.jsonl",
        "eval_final.json",
        "summary.json",
    ] {
        if run.join(f).is_file() {
            std::fs::copy(run.join(f), logs.join(f)).unwrap();
        }
    }
    ok(&veer(&["report", logs.to_str().unwrap()]));
    let md = std::fs::read_to_string(logs.join("report.md")).unwrap();
    assert!(md.contains("No replays"), "{md}");
    assert!(!logs.join("replays").exists());
}

#[test]
fn report_over_runs_has_side_by_side() {
    let dir = scratch("multi");
    let a = run_dir();
    let b = train(&scratch("none"), "none");
    for r in [a, b.as_path()] {
        let to = dir.join(r.file_name().unwrap());
        // (Another test may be rewriting the run's replays meanwhile: what matters here is
        // the model, the config and the logs.)
        let _ = Command::new("cp")
            .arg("-r")
            .arg(r)
            .arg(&to)
            .output()
            .unwrap();
        assert!(to.join("config.toml").is_file());
    }
    ok(&veer(&["report", dir.to_str().unwrap()]));
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    let line = md
        .lines()
        .find(|l| l.starts_with("![scenarios"))
        .unwrap_or_else(|| panic!("no side-by-side replay in\n{md}"));
    let rel = line.split("](").nth(1).unwrap().trim_end_matches(')');
    let g = decode(&dir.join(rel));
    // Two panels of 400x300 in a row; as many frames as the longer episode has, plus reset.
    assert_eq!((g.width, g.height), (800, 300));
    let seed: u64 = rel
        .trim_start_matches("replays/scenarios_seed")
        .trim_end_matches(".gif")
        .parse()
        .unwrap();
    let longest = eval_length(a, Some(seed)).max(eval_length(&b, Some(seed)));
    assert_eq!(g.frames.len(), longest);
    // Both panels move.
    let last = g.frames.len() - 1;
    assert!(changed(&g, 0, last, 0, 400) > 100);
    assert!(changed(&g, 0, last, 400, 800) > 100);
}

/// A baseline is replayed on its scene like a run: one frame per step, its outcome printed as
/// `veer baselines` counts it; an unknown one is refused by name.
#[test]
fn a_baseline_replays_on_the_dynamic_family() {
    let dir = scratch("baseline");
    let gif = dir.join("plan_once.gif");
    let out = ok(&veer(&[
        "replay",
        "--baseline",
        "plan_once",
        "--scenario",
        "dynamic",
        "--seed",
        "5",
        "--out",
        gif.to_str().unwrap(),
    ]));
    let steps: usize = out
        .lines()
        .find_map(|l| l.strip_prefix("episode seed 5: "))
        .and_then(|l| l.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("{out}"));
    assert_eq!(decode(&gif).frames.len(), steps, "{out}");
    let o = veer(&["replay", "--baseline", "sideways", "--out", "x.gif"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("unknown baseline"));
}
