//! A run folder's log files and the training callback that writes them.
//!
//! Every line of `metrics.csv`, `metrics.jsonl`, `eval.jsonl` and `timing.csv` starts with the
//! environment step it belongs to. Files are flushed before each checkpoint; on resume,
//! [`truncate_logs`] drops every line past the checkpoint's step, so nothing is lost or
//! duplicated and the finished files equal an uninterrupted run's (wall-clock figures live
//! only in `timing.csv`).

use std::collections::VecDeque;
use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

use indicatif::ProgressBar;
use veer_env::ArmEnv;
use veer_rl::checkpoint::write_atomic;
use veer_rl::metrics::names;
use veer_rl::{Callback, Control, StepInfo, TrainerView};

use crate::evaluation::{EvalStats, evaluate};
use crate::{Error, Result};

/// Long-format metrics: `step,name,value`, cleanrl names.
pub const METRICS_CSV: &str = "metrics.csv";
/// The same metrics as JSON lines `{"step": s, name: value, ...}`.
pub const METRICS_JSONL: &str = "metrics.jsonl";
/// One [`EvalStats`] per line.
pub const EVAL_JSONL: &str = "eval.jsonl";
/// `step,wall_s,steps_per_s` at every checkpoint (wall time summed over resumed sessions).
pub const TIMING_CSV: &str = "timing.csv";
/// The checkpoint folder.
pub const CHECKPOINTS: &str = "checkpoints";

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

/// Drops every line of the run's logs whose step is past `step` (and any torn last line),
/// keeping headers. Missing files are fine.
pub fn truncate_logs(run_dir: &Path, step: u64) -> Result<()> {
    for name in [METRICS_CSV, METRICS_JSONL, EVAL_JSONL, TIMING_CSV] {
        let path = run_dir.join(name);
        let Ok(text) = std::fs::read_to_string(&path) else {
            continue;
        };
        // A last line without its newline was torn by a crash: drop it.
        let complete = complete_lines(&text);
        let mut kept = String::with_capacity(complete.len());
        for (i, line) in complete.lines().enumerate() {
            let keep = match line_step(line) {
                Some(s) => s <= step,
                None => i == 0 && !line.starts_with('{') && !line.is_empty(),
            };
            if keep {
                kept.push_str(line);
                kept.push('\n');
            }
        }
        write_atomic(&path, |w| w.write_all(kept.as_bytes()))?;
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

/// Reads every [`EvalStats`] of `eval.jsonl`.
pub fn read_evals(run_dir: &Path) -> Result<Vec<EvalStats>> {
    let path = run_dir.join(EVAL_JSONL);
    let Ok(text) = std::fs::read_to_string(&path) else {
        return Ok(Vec::new());
    };
    complete_lines(&text)
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            serde_json::from_str(l).map_err(|e| Error::Malformed {
                path: path.clone(),
                reason: e.to_string(),
            })
        })
        .collect()
}

/// Reads `metrics.csv` as `(step, name, value)`.
pub fn read_metrics(run_dir: &Path) -> Result<Vec<(u64, String, f64)>> {
    let path = run_dir.join(METRICS_CSV);
    let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
    let mut out = Vec::new();
    for line in complete_lines(&text).lines().skip(1) {
        let mut f = line.splitn(3, ',');
        let parsed = (|| {
            let s = f.next()?.parse().ok()?;
            let n = f.next()?.to_string();
            let v = f.next()?.parse().ok()?;
            Some((s, n, v))
        })();
        match parsed {
            Some(r) => out.push(r),
            None => {
                return Err(Error::Malformed {
                    path,
                    reason: format!("bad line {line:?}"),
                });
            }
        }
    }
    Ok(out)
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
        let last_eval = read_evals(dir)?.last().map(|e| e.success_rate);
        Ok(RunLogger {
            csv: Appender::open(dir.join(METRICS_CSV), Some(CSV_HEADER))?,
            jsonl: Appender::open(dir.join(METRICS_JSONL), None)?,
            evals: Appender::open(dir.join(EVAL_JSONL), None)?,
            timing: Appender::open(dir.join(TIMING_CSV), Some(TIMING_HEADER))?,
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
            m.insert(
                (*k).to_string(),
                serde_json::Number::from_f64(*v).map_or(serde_json::Value::Null, Into::into),
            );
        }
        self.jsonl.line(&serde_json::Value::Object(m).to_string())
    }

    fn checkpoint(&mut self, step: u64, run: &TrainerView<'_>) -> Result<()> {
        let wall = self.wall_s();
        let elapsed = self.started.elapsed().as_secs_f64();
        let (s0, t0) = self.last_timing;
        let sps = if elapsed > t0 {
            (step - s0) as f64 / (elapsed - t0)
        } else {
            0.0
        };
        self.last_timing = (step, elapsed);
        self.timing.line(&format!("{step},{wall:.3},{sps:.2}"))?;
        for a in [
            &mut self.csv,
            &mut self.jsonl,
            &mut self.evals,
            &mut self.timing,
        ] {
            a.sync()?;
        }
        run.save_checkpoint(&self.dir.join(CHECKPOINTS).join("latest"), true)?;
        Ok(())
    }
}

impl Callback for RunLogger {
    fn on_step(&mut self, step: &StepInfo<'_>, run: &TrainerView<'_>) -> veer_rl::Result<Control> {
        let s = step.num_timesteps;
        let wrap = |e: Error| veer_rl::Error::environment(e);
        if let Some(e) = step.episode {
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
        if sch.eval_every_steps > 0 && s % sch.eval_every_steps == 0 {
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
            let line = serde_json::to_string(&st)
                .map_err(|e| veer_rl::Error::environment(Error::Config(e.to_string())))?;
            self.evals.line(&line).map_err(wrap)?;
            self.last_eval = Some(st.success_rate);
        }
        if (sch.checkpoint_every_steps > 0 && s % sch.checkpoint_every_steps == 0)
            || s == sch.total_steps
        {
            self.checkpoint(s, run).map_err(wrap)?;
        }
        self.bar.set_position(s);
        if s % 100 == 0 || step.episode.is_some() {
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
