//! A run folder's log files and the training callback that writes them.
//!
//! Every line of `metrics.csv`, `metrics.jsonl`, `eval.jsonl` and `timing.csv` starts with the
//! environment step it belongs to. Files are flushed before each checkpoint, and the checkpoint
//! keeps each file's length and CRC-32 then ([`LOGS_JSON`]). On resume, [`restore_logs`] checks
//! that every log still begins with exactly what the checkpoint saw and cuts it there, so
//! nothing is lost or duplicated and the finished files equal an uninterrupted run's
//! (wall-clock figures live only in `timing.csv`). Every metric also goes to TensorBoard's
//! event file ([`EVENTS_PATH`]), flushed as it is written, under the same names.

use std::collections::VecDeque;
use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

use indicatif::ProgressBar;
use veer_env::ArmEnv;
use veer_rl::checkpoint::{FileSum, read_json};
use veer_rl::metrics::names;
use veer_rl::{Callback, Control, StepInfo, TrainerView};

use crate::evaluation::{EvalStats, evaluate};
use crate::tensorboard::{EVENTS_PATH, EventWriter};
use crate::{Error, Result};

/// Long-format metrics: `step,name,value`, cleanrl names.
pub const METRICS_CSV: &str = "metrics.csv";
/// The same metrics as JSON lines `{"step": s, name: value, ...}`.
pub const METRICS_JSONL: &str = "metrics.jsonl";
/// One [`EvalStats`] per line.
pub const EVAL_JSONL: &str = "eval.jsonl";
/// `step,wall_s,steps_per_s` at every evaluation (before it runs) and checkpoint (wall time
/// summed over resumed sessions).
pub const TIMING_CSV: &str = "timing.csv";
/// The checkpoint folder.
pub const CHECKPOINTS: &str = "checkpoints";

/// In a checkpoint: each log's length and CRC-32 when the checkpoint was taken.
pub const LOGS_JSON: &str = "logs.json";
/// The text logs, each line starting with its step.
const TEXT_LOGS: [&str; 4] = [METRICS_CSV, METRICS_JSONL, EVAL_JSONL, TIMING_CSV];
/// The logs a checkpoint covers.
const LOGS: [&str; 5] = [
    METRICS_CSV,
    METRICS_JSONL,
    EVAL_JSONL,
    TIMING_CSV,
    EVENTS_PATH,
];

const CSV_HEADER: &str = "step,name,value";
const TIMING_HEADER: &str = "step,wall_s,steps_per_s";

/// An append-only text file.
#[derive(Debug)]
struct Appender {
    path: PathBuf,
    w: BufWriter<File>,
}

impl Appender {
    fn open(path: PathBuf, header: Option<&str>) -> Result<Self> {
        let fresh = std::fs::metadata(&path)
            .map(|m| m.len() == 0)
            .unwrap_or(true);
        let f = OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .map_err(|e| Error::io(&path, e))?;
        let mut a = Appender {
            path,
            w: BufWriter::new(f),
        };
        if let (true, Some(h)) = (fresh, header) {
            a.line(h)?;
        }
        Ok(a)
    }

    fn line(&mut self, s: &str) -> Result<()> {
        writeln!(self.w, "{s}").map_err(|e| Error::io(&self.path, e))
    }

    fn sync(&mut self) -> Result<()> {
        self.w.flush().map_err(|e| Error::io(&self.path, e))?;
        self.w
            .get_ref()
            .sync_data()
            .map_err(|e| Error::io(&self.path, e))
    }
}

/// The step a log line belongs to: the first CSV field, or the `"step"` of a JSON object.
/// `None` for headers and for a line cut short by a crash.
fn line_step(line: &str) -> Option<u64> {
    if line.starts_with('{') {
        let v: serde_json::Value = serde_json::from_str(line).ok()?;
        v.get("step")?.as_u64()
    } else {
        line.split(',').next()?.parse().ok()
    }
}

/// The text up to its last newline: a run still writing (or killed mid-write) may have left a
/// partial last line.
fn complete_lines(text: &str) -> &str {
    text.rfind('\n').map_or("", |i| &text[..=i])
}

/// Checks that every log of `run_dir` begins with what the checkpoint `ckpt` (at `step`) saw,
/// and cuts it there: what a crashed session logged after the checkpoint goes, and is logged
/// again. A log that is shorter or differs is an [`Error::Resume`]: the run cannot be continued
/// exactly, and nothing is changed.
pub fn restore_logs(run_dir: &Path, ckpt: &Path, step: u64) -> Result<()> {
    let sums: std::collections::BTreeMap<String, FileSum> = read_json(&ckpt.join(LOGS_JSON))?;
    let mut cut = Vec::new();
    for name in LOGS {
        let path = run_dir.join(name);
        let want = sums.get(name).copied().unwrap_or(FileSum::of(b""));
        let bytes = match std::fs::read(&path) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
            Err(e) => return Err(Error::io(&path, e)),
        };
        let len = usize::try_from(want.bytes).unwrap_or(usize::MAX);
        if bytes.len() < len || FileSum::of(&bytes[..len]) != want {
            return Err(Error::Resume {
                dir: run_dir.to_path_buf(),
                reason: format!(
                    "{} does not begin with what the checkpoint at step {step} logged ({} bytes, CRC-32 {:08x}; the file has {} bytes): it was changed or lost",
                    path.display(),
                    want.bytes,
                    want.crc32,
                    bytes.len()
                ),
            });
        }
        cut.push((path, want.bytes, bytes.len() as u64));
    }
    for (path, keep, had) in cut {
        if keep < had {
            let f = OpenOptions::new()
                .write(true)
                .open(&path)
                .map_err(|e| Error::io(&path, e))?;
            f.set_len(keep).map_err(|e| Error::io(&path, e))?;
            f.sync_all().map_err(|e| Error::io(&path, e))?;
        }
    }
    Ok(())
}

/// The largest step any log line of `run_dir` belongs to (0 without logs).
pub fn last_logged_step(run_dir: &Path) -> Result<u64> {
    let mut last = 0;
    for name in TEXT_LOGS {
        let path = run_dir.join(name);
        match std::fs::read_to_string(&path) {
            Ok(t) => last = t.lines().filter_map(line_step).fold(last, u64::max),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(Error::io(&path, e)),
        }
    }
    Ok(last)
}

/// Removes the logs of a run that starts from step 0 (one that never reached a checkpoint).
pub fn clear_logs(run_dir: &Path) -> Result<()> {
    for name in LOGS {
        let path = run_dir.join(name);
        match std::fs::remove_file(&path) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                return Err(Error::io(&path, e));
            }
            _ => {}
        }
    }
    Ok(())
}

/// Wall time logged up to `step` (the last `timing.csv` line at or before it), s.
pub fn wall_time_until(run_dir: &Path, step: u64) -> f64 {
    std::fs::read_to_string(run_dir.join(TIMING_CSV))
        .ok()
        .and_then(|t| {
            t.lines()
                .rev()
                .find(|l| line_step(l).is_some_and(|s| s <= step))
                .and_then(|l| l.split(',').nth(1)?.parse().ok())
        })
        .unwrap_or(0.0)
}

/// Every [`EvalStats`] of `eval.jsonl`, and a note for each line that does not parse
/// (`file:line: error`), which is skipped. A missing file has none.
pub fn read_evals(run_dir: &Path) -> Result<(Vec<EvalStats>, Vec<String>)> {
    let path = run_dir.join(EVAL_JSONL);
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Default::default()),
        Err(e) => return Err(Error::io(&path, e)),
    };
    let (mut evals, mut bad) = (Vec::new(), Vec::new());
    for (i, line) in complete_lines(&text).lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        match serde_json::from_str(line) {
            Ok(e) => evals.push(e),
            Err(e) => bad.push(format!("{}:{}: {e}", path.display(), i + 1)),
        }
    }
    Ok((evals, bad))
}

/// One row of `metrics.csv`: `(step, name, value)`.
pub type MetricRow = (u64, String, f64);

/// The rows of `metrics.csv`, and a note for each line that does not
/// parse (`file:line: text`), which is skipped. A missing file has no rows.
pub fn read_metrics(run_dir: &Path) -> Result<(Vec<MetricRow>, Vec<String>)> {
    let path = run_dir.join(METRICS_CSV);
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Default::default()),
        Err(e) => return Err(Error::io(&path, e)),
    };
    let (mut rows, mut bad) = (Vec::new(), Vec::new());
    for (i, line) in complete_lines(&text).lines().enumerate().skip(1) {
        let mut f = line.splitn(3, ',');
        let parsed = (|| {
            let s = f.next()?.parse().ok()?;
            let n = f.next()?.to_string();
            let v = f.next()?.parse().ok()?;
            Some((s, n, v))
        })();
        match parsed {
            Some(r) => rows.push(r),
            None => bad.push(format!(
                "{}:{}: unreadable line {line:?}",
                path.display(),
                i + 1
            )),
        }
    }
    Ok((rows, bad))
}

/// Where and how often the logger evaluates and checkpoints.
#[derive(Debug, Clone, Copy)]
pub struct LoggerSchedule {
    /// Steps between evaluations (0: none).
    pub eval_every_steps: u64,
    /// Episodes per evaluation.
    pub eval_episodes: usize,
    /// Seed of evaluation episode 0.
    pub eval_seed: u64,
    /// Steps between checkpoints (0: only at `total_steps`).
    pub checkpoint_every_steps: u64,
    /// The run's last step (always checkpointed).
    pub total_steps: u64,
}

/// The training callback of a run: metrics, evaluations, checkpoints, progress.
pub struct RunLogger {
    dir: PathBuf,
    csv: Appender,
    jsonl: Appender,
    evals: Appender,
    timing: Appender,
    tb: EventWriter,
    eval_env: ArmEnv,
    schedule: LoggerSchedule,
    bar: ProgressBar,
    wall_before_s: f64,
    started: Instant,
    last_timing: (u64, f64),
    recent_success: VecDeque<f64>,
    last_eval: Option<f64>,
}

impl std::fmt::Debug for RunLogger {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RunLogger").field("dir", &self.dir).finish()
    }
}

impl RunLogger {
    /// Appends to the logs of `dir` (already truncated to `start_step`), evaluating on
    /// `eval_env` and reporting to `bar`.
    pub fn open(
        dir: &Path,
        eval_env: ArmEnv,
        schedule: LoggerSchedule,
        bar: ProgressBar,
        start_step: u64,
    ) -> Result<Self> {
        let wall_before_s = wall_time_until(dir, start_step);
        let last_eval = read_evals(dir)?.0.last().map(|e| e.success_rate);
        Ok(RunLogger {
            csv: Appender::open(dir.join(METRICS_CSV), Some(CSV_HEADER))?,
            jsonl: Appender::open(dir.join(METRICS_JSONL), None)?,
            evals: Appender::open(dir.join(EVAL_JSONL), None)?,
            timing: Appender::open(dir.join(TIMING_CSV), Some(TIMING_HEADER))?,
            tb: EventWriter::open(dir)?,
            dir: dir.to_path_buf(),
            eval_env,
            schedule,
            bar,
            wall_before_s,
            started: Instant::now(),
            last_timing: (start_step, 0.0),
            recent_success: VecDeque::new(),
            last_eval,
        })
    }

    /// Wall time of the run so far, summed over sessions, s.
    pub fn wall_s(&self) -> f64 {
        self.wall_before_s + self.started.elapsed().as_secs_f64()
    }

    fn record(&mut self, step: u64, values: &[(&str, f64)]) -> Result<()> {
        if values.is_empty() {
            return Ok(());
        }
        let mut m = serde_json::Map::new();
        m.insert("step".into(), step.into());
        for (k, v) in values {
            self.csv.line(&format!("{step},{k},{v}"))?;
            self.tb.scalar(k, *v, step)?;
            m.insert((*k).to_string(), crate::json_f64::value(*v));
        }
        self.jsonl.line(&serde_json::Value::Object(m).to_string())?;
        // TensorBoard shows the run live.
        self.tb.flush()
    }

    /// Appends `step`'s line to `timing.csv`, once per step.
    fn timing_line(&mut self, step: u64) -> Result<()> {
        let (s0, t0) = self.last_timing;
        if step == s0 {
            return Ok(());
        }
        let wall = self.wall_s();
        let elapsed = self.started.elapsed().as_secs_f64();
        let sps = if elapsed > t0 {
            (step - s0) as f64 / (elapsed - t0)
        } else {
            0.0
        };
        self.last_timing = (step, elapsed);
        self.timing.line(&format!("{step},{wall:.3},{sps:.2}"))
    }

    fn checkpoint(&mut self, step: u64, run: &TrainerView<'_>) -> Result<()> {
        self.timing_line(step)?;
        for a in [
            &mut self.csv,
            &mut self.jsonl,
            &mut self.evals,
            &mut self.timing,
        ] {
            a.sync()?;
        }
        self.tb.sync()?;
        let mut sums = std::collections::BTreeMap::new();
        for name in LOGS {
            sums.insert(name, FileSum::of_file(&self.dir.join(name))?);
        }
        let sums = serde_json::to_vec_pretty(&sums)
            .map_err(|e| Error::Config(format!("cannot write {LOGS_JSON}: {e}")))?;
        run.save_checkpoint_with(
            &self.dir.join(CHECKPOINTS).join("latest"),
            true,
            &[(LOGS_JSON, &sums)],
        )?;
        Ok(())
    }
}

impl Callback for RunLogger {
    fn on_step(&mut self, step: &StepInfo<'_>, run: &TrainerView<'_>) -> veer_rl::Result<Control> {
        let s = step.num_timesteps;
        let wrap = veer_rl::Error::callback::<Error>;
        for e in step.episodes {
            let m = e.metrics();
            let v: Vec<(&str, f64)> = m.iter().map(|(k, x)| (k.as_str(), *x)).collect();
            self.record(s, &v).map_err(wrap)?;
            self.recent_success
                .push_back(e.info.get("success").copied().unwrap_or(0.0));
            if self.recent_success.len() > 50 {
                self.recent_success.pop_front();
            }
        }
        if let Some(m) = step.update_metrics {
            let v: Vec<(&str, f64)> = m
                .iter()
                .copied()
                .filter(|(k, _)| *k != names::SPS)
                .collect();
            self.record(s, &v).map_err(wrap)?;
        }
        let sch = self.schedule;
        if step.crossed(sch.eval_every_steps) {
            self.timing_line(s).map_err(wrap)?;
            let ev = evaluate(
                run.policy(),
                &mut self.eval_env,
                sch.eval_episodes,
                sch.eval_seed,
                0,
                s,
            )
            .map_err(wrap)?;
            let st = ev.stats;
            self.record(
                s,
                &[
                    ("eval/success_rate", st.success_rate),
                    ("eval/collision_rate", st.collision_rate),
                    ("eval/timeout_rate", st.timeout_rate),
                    (names::EVAL_MEAN_RETURN, st.mean_return),
                    (names::EVAL_STD_RETURN, st.std_return),
                ],
            )
            .map_err(wrap)?;
            let line = serde_json::to_string(&st).map_err(veer_rl::Error::Json)?;
            self.evals.line(&line).map_err(wrap)?;
            self.last_eval = Some(st.success_rate);
        }
        if step.crossed(sch.checkpoint_every_steps) || s >= sch.total_steps {
            self.checkpoint(s, run).map_err(wrap)?;
        }
        self.bar.set_position(s);
        if step.crossed(100) || !step.episodes.is_empty() {
            let n = self.recent_success.len().max(1) as f64;
            let train = 100.0 * self.recent_success.iter().sum::<f64>() / n;
            let eval = self
                .last_eval
                .map_or("-".to_string(), |e| format!("{:.0}%", 100.0 * e));
            self.bar
                .set_message(format!("success {train:.0}% (last 50) | eval {eval}"));
        }
        Ok(Control::Continue)
    }
}
