//! Reads run folders (finished or interrupted) and writes the plots and `report.md`.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use veer_rl::checkpoint::{read_json, write_atomic};
use veer_rl::metrics::names;

use crate::config::{Algo, RunConfig};
use crate::evaluation::{EvalStats, Evaluation};
use crate::logs::{read_evals, read_metrics};
use crate::plots::{self, ActionHist, Band, OutcomePie};
use crate::train::{CONFIG_TOML, EVAL_FINAL_JSON, RunSummary, SUMMARY_JSON, read_summary};
use crate::{Error, Result};

/// The report's file name.
pub const REPORT_MD: &str = "report.md";

/// Everything logged by one run folder.
#[derive(Debug, Clone)]
pub struct RunRecord {
    /// The folder.
    pub dir: PathBuf,
    /// Its configuration.
    pub config: RunConfig,
    /// `(step, return, success)` of every training episode.
    pub episodes: Vec<(u64, f64, f64)>,
    /// Evaluations during training.
    pub evals: Vec<EvalStats>,
    /// The final evaluation, once finished.
    pub final_eval: Option<Evaluation>,
    /// The summary, once finished.
    pub summary: Option<RunSummary>,
    /// Lines of the logs that did not parse and were skipped (`file:line: text`).
    pub warnings: Vec<String>,
}

impl RunRecord {
    /// Reads a run folder.
    pub fn load(dir: &Path) -> Result<Self> {
        let config = RunConfig::from_file(dir.join(CONFIG_TOML))?;
        let (metrics, mut warnings) = read_metrics(dir)?;
        let (evals, eval_warnings) = read_evals(dir)?;
        warnings.extend(eval_warnings);
        for w in &warnings {
            eprintln!("warning: {w} (skipped)");
        }
        let mut by_step: BTreeMap<u64, (Option<f64>, Option<f64>)> = BTreeMap::new();
        for (s, n, v) in metrics {
            if n == names::EPISODIC_RETURN {
                by_step.entry(s).or_default().0 = Some(v);
            } else if n == "episode/success" {
                by_step.entry(s).or_default().1 = Some(v);
            }
        }
        let episodes = by_step
            .into_iter()
            .filter_map(|(s, (r, k))| Some((s, r?, k.unwrap_or(0.0))))
            .collect();
        let final_path = dir.join(EVAL_FINAL_JSON);
        let final_eval = if final_path.is_file() {
            Some(read_json(&final_path)?)
        } else {
            None
        };
        Ok(RunRecord {
            dir: dir.to_path_buf(),
            evals,
            summary: if dir.join(SUMMARY_JSON).exists() {
                Some(read_summary(dir)?)
            } else {
                None
            },
            warnings,
            final_eval,
            episodes,
            config,
        })
    }

    /// The run folder's name.
    pub fn name(&self) -> String {
        self.dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default()
    }

    /// The result to report: the final evaluation, or the last one during training.
    pub fn result(&self) -> Option<&EvalStats> {
        self.final_eval
            .as_ref()
            .map(|e| &e.stats)
            .or_else(|| self.evals.last())
    }
}

/// Loads `dir` as a run folder, or every run folder directly under it.
pub fn load_runs(dir: &Path) -> Result<Vec<RunRecord>> {
    if dir.join(CONFIG_TOML).is_file() {
        return Ok(vec![RunRecord::load(dir)?]);
    }
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| Error::io(dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join(CONFIG_TOML).is_file())
        .collect();
    dirs.sort();
    if dirs.is_empty() {
        return Err(Error::NoRuns(dir.to_path_buf()));
    }
    dirs.iter().map(|d| RunRecord::load(d)).collect()
}

/// One row of the results table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScenarioRow {
    /// Scenario name.
    pub scenario: String,
    /// Seeds, in order.
    pub seeds: Vec<u64>,
    /// Runs that finished.
    pub finished: usize,
    /// Fewest steps any run reached (the table's step count).
    pub steps: u64,
    /// Success rate, mean over seeds.
    pub success_mean: f64,
    /// Success rate, standard deviation over seeds.
    pub success_std: f64,
    /// Collision rate, mean over seeds.
    pub collision_mean: f64,
    /// Time-out rate, mean over seeds.
    pub timeout_mean: f64,
    /// Mean evaluation return, mean over seeds.
    pub mean_return: f64,
    /// Mean end-effector path length, m.
    pub mean_path_length_m: f64,
    /// Training steps per second, mean over finished runs.
    pub steps_per_s: Option<f64>,
    /// Training wall time, mean over finished runs, s.
    pub wall_s: Option<f64>,
}

/// The paper's success rate after 100k steps (Fig. 5), where it reports one.
pub fn paper_success(scenario: &str) -> &'static str {
    match scenario {
        "sac_rrt" => "about 35%",
        "sac" | "ddpg_rrt" | "ddpg" => "0–5%",
        _ => "—",
    }
}

fn scenario_order(s: &str) -> (usize, String) {
    let i = ["sac_rrt", "sac", "ddpg_rrt", "ddpg"]
        .iter()
        .position(|k| *k == s)
        .unwrap_or(4);
    (i, s.to_string())
}

/// Groups runs by scenario in the paper's order, then the extra modes by name.
pub fn by_scenario(runs: &[RunRecord]) -> Vec<(String, Vec<&RunRecord>)> {
    let mut m: BTreeMap<(usize, String), Vec<&RunRecord>> = BTreeMap::new();
    for r in runs {
        m.entry(scenario_order(&r.config.scenario()))
            .or_default()
            .push(r);
    }
    m.into_iter().map(|((_, s), v)| (s, v)).collect()
}

/// The results table.
pub fn table(runs: &[RunRecord]) -> Vec<ScenarioRow> {
    by_scenario(runs)
        .into_iter()
        .filter_map(|(scenario, rs)| {
            let res: Vec<&EvalStats> = rs.iter().filter_map(|r| r.result()).collect();
            if res.is_empty() {
                return None;
            }
            let f = |g: fn(&EvalStats) -> f64| {
                veer_rl::mean_std(&res.iter().map(|e| g(e)).collect::<Vec<_>>())
            };
            let sums: Vec<&RunSummary> = rs.iter().filter_map(|r| r.summary.as_ref()).collect();
            let mean =
                |v: Vec<f64>| (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64);
            Some(ScenarioRow {
                scenario,
                seeds: rs.iter().map(|r| r.config.seed).collect(),
                finished: sums.len(),
                steps: res.iter().map(|e| e.step).min().unwrap_or(0),
                success_mean: f(|e| e.success_rate).0,
                success_std: f(|e| e.success_rate).1,
                collision_mean: f(|e| e.collision_rate).0,
                timeout_mean: f(|e| e.timeout_rate).0,
                mean_return: f(|e| e.mean_return).0,
                mean_path_length_m: f(|e| e.mean_path_length_m).0,
                steps_per_s: mean(sums.iter().map(|s| s.steps_per_s).collect()),
                wall_s: mean(sums.iter().map(|s| s.wall_s).collect()),
            })
        })
        .collect()
}

/// Mean and range over seeds of per-seed curves sampled at (possibly different) x values.
fn band(label: &str, curves: &[Vec<(f64, f64)>]) -> Band {
    let mut at: BTreeMap<u64, Vec<f64>> = BTreeMap::new();
    for c in curves {
        for &(x, y) in c {
            at.entry(x as u64).or_default().push(y);
        }
    }
    let mut b = Band {
        label: label.to_string(),
        ..Band::default()
    };
    for (x, ys) in at {
        b.x.push(x as f64);
        b.mean.push(ys.iter().sum::<f64>() / ys.len() as f64);
        b.lo.push(ys.iter().copied().fold(f64::INFINITY, f64::min));
        b.hi.push(ys.iter().copied().fold(f64::NEG_INFINITY, f64::max));
    }
    b
}

/// Per-bin mean of `(step, value)` points; x is the bin's end.
fn binned(points: impl Iterator<Item = (u64, f64)>, width: u64) -> Vec<(f64, f64)> {
    let mut bins: BTreeMap<u64, (f64, usize)> = BTreeMap::new();
    for (s, v) in points {
        let e = bins.entry(s.saturating_sub(1) / width).or_default();
        e.0 += v;
        e.1 += 1;
    }
    bins.into_iter()
        .map(|(b, (sum, n))| (((b + 1) * width) as f64, sum / n as f64))
        .collect()
}

/// The runs whose traces and actions stand for SAC and DDPG: `{algo}_rrt` if present, else the
/// first scenario of that algorithm; the lowest seed.
fn representatives(runs: &[RunRecord]) -> Vec<(String, Vec<&RunRecord>)> {
    let groups = by_scenario(runs);
    let mut out = Vec::new();
    for algo in [Algo::Sac, Algo::Ddpg] {
        let preferred = format!("{}_rrt", algo.name());
        let pick = groups
            .iter()
            .find(|(s, _)| *s == preferred)
            .or_else(|| groups.iter().find(|(_, rs)| rs[0].config.algo == algo));
        if let Some((s, rs)) = pick {
            let done: Vec<&RunRecord> = rs
                .iter()
                .copied()
                .filter(|r| r.final_eval.is_some())
                .collect();
            if !done.is_empty() {
                out.push((s.clone(), done));
            }
        }
    }
    out
}

/// What [`write_report`] wrote.
#[derive(Debug, Clone)]
pub struct ReportFiles {
    /// `report.md`.
    pub report: PathBuf,
    /// The images.
    pub plots: Vec<PathBuf>,
    /// The results table.
    pub table: Vec<ScenarioRow>,
    /// The animated replays (GIFs) the report links, rendered now or kept from before.
    pub replays: Vec<PathBuf>,
}

/// What [`write_report_with`] adds beyond the plots and tables.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ReportOptions {
    /// Render replays of evaluation episodes ([`crate::replay`]) for the run folders that keep
    /// a model or checkpoint: a success and a failure per run, and with several scenarios a
    /// side-by-side replay of up to [`SIDE_BY_SIDE_MAX`] of them on one episode seed. A replay
    /// already there and newer than the model it shows is kept.
    pub replays: bool,
}

impl Default for ReportOptions {
    fn default() -> Self {
        ReportOptions { replays: true }
    }
}

/// Scenarios in a side-by-side replay, at most.
pub const SIDE_BY_SIDE_MAX: usize = 4;
/// The folder of a run (or of a report over runs) that holds its replays.
pub const REPLAYS: &str = "replays";
/// Episodes rolled out from the evaluation seed to find a success and a failure, when the
/// final evaluation's traces are not there.
const REPLAY_SEARCH_EPISODES: u64 = 5;

fn pct(x: f64) -> String {
    format!("{:.0}%", 100.0 * x)
}

/// Writes `out/plots/*.{png,svg}`, `out/results.json` and `out/report.md` from the run
/// folder(s) at `dir`, with replays (see [`ReportOptions`]).
pub fn write_report(dir: &Path, out: &Path) -> Result<ReportFiles> {
    write_report_with(dir, out, &ReportOptions::default())
}

/// [`write_report`] with options.
pub fn write_report_with(dir: &Path, out: &Path, opts: &ReportOptions) -> Result<ReportFiles> {
    let runs = load_runs(dir)?;
    let plot_dir = out.join("plots");
    let groups = by_scenario(&runs);
    let max_step = runs
        .iter()
        .flat_map(|r| r.episodes.last().map(|e| e.0))
        .max()
        .unwrap_or(1);
    let width = (max_step / 40).max(1);
    let mut files = Vec::new();

    let rewards: Vec<Band> = groups
        .iter()
        .map(|(s, rs)| {
            let curves: Vec<_> = rs
                .iter()
                .map(|r| binned(r.episodes.iter().map(|e| (e.0, e.1)), width))
                .collect();
            band(s, &curves)
        })
        .collect();
    files.extend(plots::curves(
        &plot_dir.join("rewards"),
        "Training episode return (mean, band: range over seeds)",
        "episode return",
        &rewards,
        None,
    )?);

    let success: Vec<Band> = groups
        .iter()
        .map(|(s, rs)| {
            let curves: Vec<_> = rs
                .iter()
                .map(|r| {
                    let mut c: Vec<(f64, f64)> = r
                        .evals
                        .iter()
                        .map(|e| (e.step as f64, 100.0 * e.success_rate))
                        .collect();
                    if let Some(f) = &r.final_eval
                        && c.last().is_none_or(|l| l.0 < f.stats.step as f64)
                    {
                        c.push((f.stats.step as f64, 100.0 * f.stats.success_rate));
                    }
                    c
                })
                .collect();
            band(s, &curves)
        })
        .collect();
    files.extend(plots::curves(
        &plot_dir.join("success"),
        "Evaluation success rate (deterministic policy; band: range over seeds)",
        "success rate (%)",
        &success,
        Some((-2.0, 102.0)),
    )?);

    let pies: Vec<OutcomePie> = groups
        .iter()
        .filter_map(|(s, rs)| {
            let res: Vec<&EvalStats> = rs.iter().filter_map(|r| r.result()).collect();
            let n: usize = res.iter().map(|e| e.episodes).sum();
            if n == 0 {
                return None;
            }
            let w = |g: fn(&EvalStats) -> f64| {
                res.iter().map(|e| g(e) * e.episodes as f64).sum::<f64>() / n as f64
            };
            Some(OutcomePie {
                label: s.clone(),
                shares: [
                    w(|e| e.success_rate),
                    w(|e| e.collision_rate),
                    w(|e| e.timeout_rate),
                ],
                episodes: n,
            })
        })
        .collect();
    if !pies.is_empty() {
        files.extend(plots::outcome_pies(&plot_dir.join("outcomes"), &pies)?);
    }

    let reps = representatives(&runs);
    let hists: Vec<ActionHist> = reps
        .iter()
        .map(|(s, rs)| {
            let mut counts: Vec<Vec<u64>> = Vec::new();
            for r in rs {
                let h = &r.final_eval.as_ref().expect("filtered").action_histogram;
                counts.resize(h.len(), vec![0; crate::evaluation::ACTION_BINS]);
                for (c, hj) in counts.iter_mut().zip(h) {
                    for (a, b) in c.iter_mut().zip(hj) {
                        *a += b;
                    }
                }
            }
            ActionHist {
                label: s.clone(),
                counts,
            }
        })
        .collect();
    if !hists.is_empty() {
        files.extend(plots::action_histograms(&plot_dir.join("actions"), &hists)?);
    }
    let traces: Vec<(String, crate::evaluation::EpisodeTrace)> = reps
        .iter()
        .filter_map(|(s, rs)| {
            let t = rs[0].final_eval.as_ref()?.traces.first()?.clone();
            Some((format!("{s} seed {}", rs[0].config.seed), t))
        })
        .collect();
    if let Some((_, t)) = traces.first() {
        files.extend(plots::trajectories(
            &plot_dir.join("trajectories"),
            &format!(
                "End-effector paths, evaluation episode with seed {}",
                t.seed
            ),
            &traces,
        )?);
    }

    let rows = table(&runs);
    let json = serde_json::to_vec_pretty(&rows).map_err(|e| Error::Config(e.to_string()))?;
    write_atomic(&out.join("results.json"), |w| w.write_all(&json))?;
    let mut md = markdown(dir, &runs, &rows, &files, out);
    let mut replays = Vec::new();
    if opts.replays {
        md.push_str(&replay_section(&runs, out, &mut replays));
    }
    let report = out.join(REPORT_MD);
    write_atomic(&report, |w| w.write_all(md.as_bytes()))?;
    Ok(ReportFiles {
        report,
        plots: files,
        table: rows,
        replays,
    })
}

/// The model file a run folder's replays show (`model/` or the latest checkpoint), if any.
fn model_file(run_dir: &Path) -> Option<PathBuf> {
    let m = run_dir.join(crate::train::MODEL).join("trainer.json");
    if m.is_file() {
        return Some(m);
    }
    crate::train::latest_checkpoint(run_dir).map(|c| c.join("trainer.json"))
}

/// Whether `gif` exists and is at least as new as every file of `sources`.
fn up_to_date(gif: &Path, sources: &[PathBuf]) -> bool {
    let time = |p: &Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
    match time(gif) {
        Some(t) => sources.iter().all(|s| time(s).is_some_and(|m| m <= t)),
        None => false,
    }
}

fn outcome_name(o: veer_env::Outcome) -> &'static str {
    match o {
        veer_env::Outcome::Success => "success",
        veer_env::Outcome::Collision => "collision",
        veer_env::Outcome::Timeout => "timeout",
        veer_env::Outcome::Running => "running",
    }
}

fn rel_link(path: &Path, out: &Path) -> String {
    path.strip_prefix(out)
        .unwrap_or(path)
        .display()
        .to_string()
        .replace('\\', "/")
}

/// The episodes a run's replays show: the first success and the first failure among the final
/// evaluation's traces, else among episodes rolled out from the evaluation seed. `(seed,
/// outcome, recording if rolled out)`.
fn replay_picks(
    run: &RunRecord,
    player: &mut Option<crate::replay::RunPlayer>,
) -> Result<
    Vec<(
        u64,
        veer_env::Outcome,
        Option<crate::replay::RecordedEpisode>,
    )>,
> {
    use veer_env::Outcome;
    let mut picks = Vec::new();
    if let Some(traces) = run.final_eval.as_ref().map(|e| &e.traces)
        && !traces.is_empty()
    {
        if let Some(t) = traces.iter().find(|t| t.outcome == Outcome::Success) {
            picks.push((t.seed, t.outcome, None));
        }
        if let Some(t) = traces.iter().find(|t| t.outcome != Outcome::Success) {
            picks.push((t.seed, t.outcome, None));
        }
        return Ok(picks);
    }
    let p = match player {
        Some(p) => p,
        None => player.insert(crate::replay::RunPlayer::open(&run.dir)?),
    };
    let (mut success, mut failure) = (false, false);
    for i in 0..REPLAY_SEARCH_EPISODES {
        let Some(seed) = p.eval_seed().checked_add(i) else {
            break;
        };
        let ep = p.record(seed)?;
        let ok = ep.outcome == Outcome::Success;
        if (ok && !success) || (!ok && !failure) {
            success |= ok;
            failure |= !ok;
            picks.push((seed, ep.outcome, Some(ep)));
        }
        if success && failure {
            break;
        }
    }
    picks.sort_by_key(|p| p.1 != Outcome::Success);
    Ok(picks)
}

/// One run's replays: `(gif, seed, outcome)`.
fn run_replays(run: &RunRecord) -> Result<Vec<(PathBuf, u64, veer_env::Outcome)>> {
    let Some(model) = model_file(&run.dir) else {
        return Ok(Vec::new());
    };
    let mut player = None;
    let mut done = Vec::new();
    for (seed, outcome, recorded) in replay_picks(run, &mut player)? {
        let path = run
            .dir
            .join(REPLAYS)
            .join(format!("{}_seed{seed}.gif", outcome_name(outcome)));
        if !up_to_date(&path, std::slice::from_ref(&model)) {
            let p = match &mut player {
                Some(p) => p,
                None => player.insert(crate::replay::RunPlayer::open(&run.dir)?),
            };
            let ep = match recorded {
                Some(ep) => ep,
                None => p.record(seed)?,
            };
            crate::replay::render_episodes(
                &path,
                p.mesh(),
                std::slice::from_ref(&ep),
                1.0,
                crate::replay::DEFAULT_SIZE,
            )?;
        }
        done.push((path, seed, outcome));
    }
    Ok(done)
}

/// The side-by-side replay of up to [`SIDE_BY_SIDE_MAX`] scenarios (the lowest seed of each
/// that keeps a model) on one episode seed: the first success of the first scenario's final
/// evaluation, else its evaluation seed. `None` with fewer than two scenarios.
fn side_by_side(runs: &[RunRecord], out: &Path) -> Result<Option<(PathBuf, u64)>> {
    let mut chosen: Vec<(String, &RunRecord, PathBuf)> = Vec::new();
    for (scenario, rs) in by_scenario(runs) {
        let best = rs
            .iter()
            .filter_map(|r| Some((r, model_file(&r.dir)?)))
            .min_by_key(|(r, _)| r.config.seed);
        if let Some((r, m)) = best {
            chosen.push((scenario, r, m));
        }
        if chosen.len() == SIDE_BY_SIDE_MAX {
            break;
        }
    }
    if chosen.len() < 2 {
        return Ok(None);
    }
    let first = chosen[0].1;
    let seed = first
        .final_eval
        .as_ref()
        .and_then(|e| {
            e.traces
                .iter()
                .find(|t| t.outcome == veer_env::Outcome::Success)
        })
        .map_or(first.config.eval_seed, |t| t.seed);
    let path = out.join(REPLAYS).join(format!("scenarios_seed{seed}.gif"));
    let models: Vec<PathBuf> = chosen.iter().map(|c| c.2.clone()).collect();
    if !up_to_date(&path, &models) {
        let mut recorded = Vec::new();
        for (scenario, r, _) in &chosen {
            let mut p = crate::replay::RunPlayer::open(&r.dir)?;
            let mut ep = p.record(seed)?;
            ep.label = scenario.clone();
            recorded.push((p, ep));
        }
        let panels: Vec<(&crate::replay::ArmMesh, &crate::replay::RecordedEpisode)> =
            recorded.iter().map(|(p, e)| (p.mesh(), e)).collect();
        crate::replay::render_side_by_side(&path, &panels, 1.0)?;
    }
    Ok(Some((path, seed)))
}

/// The report's replays section (rendering what is missing); failures become notes.
fn replay_section(runs: &[RunRecord], out: &Path, files: &mut Vec<PathBuf>) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "\n## Replays\n");
    let with_model = runs.iter().filter(|r| model_file(&r.dir).is_some()).count();
    if with_model == 0 {
        let _ = writeln!(
            s,
            "No replays: the run folders keep no model or checkpoint (logs only).\n"
        );
        return s;
    }
    let _ = writeln!(
        s,
        "Deterministic evaluation episodes, real time (one frame per step; \
         the last frame held 1 s), rendered by `veer replay`.\n"
    );
    if runs.len() > 1 {
        match side_by_side(runs, out) {
            Ok(Some((p, seed))) => {
                let _ = writeln!(
                    s,
                    "Scenarios side by side, episode seed {seed}:\n\n![scenarios, seed {seed}]({})\n",
                    rel_link(&p, out)
                );
                files.push(p);
            }
            Ok(None) => {}
            Err(e) => {
                eprintln!("warning: side-by-side replay: {e}");
                let _ = writeln!(s, "- side-by-side replay failed: {e}\n");
            }
        }
    }
    for r in runs {
        let name = r.name();
        if model_file(&r.dir).is_none() {
            let _ = writeln!(s, "- {name}: no model or checkpoint kept, no replay\n");
            continue;
        }
        match run_replays(r) {
            Ok(list) => {
                for (p, seed, outcome) in list {
                    let _ = writeln!(
                        s,
                        "{name}, {} (seed {seed}):\n\n![{} seed {seed}]({})\n",
                        outcome_name(outcome),
                        outcome_name(outcome),
                        rel_link(&p, out)
                    );
                    files.push(p);
                }
            }
            Err(e) => {
                eprintln!("warning: replay of {}: {e}", r.dir.display());
                let _ = writeln!(s, "- {name}: replay failed: {e}\n");
            }
        }
    }
    s
}

fn markdown(
    dir: &Path,
    runs: &[RunRecord],
    rows: &[ScenarioRow],
    files: &[PathBuf],
    out: &Path,
) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# veer report\n");
    let _ = writeln!(
        s,
        "{} run(s) from `{}`. Success rate: share of deterministic evaluation episodes (random \
         obstacle phases, the environment's noise on) that reach the target; mean ± std over seeds.\n",
        runs.len(),
        dir.display()
    );
    let _ = writeln!(s, "## Results\n");
    let _ = writeln!(
        s,
        "| scenario | seeds | steps | success | collision | time-out | mean return | EE path (m) | steps/s | wall (min) | paper |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|");
    for r in rows {
        let unfinished = if r.finished < r.seeds.len() {
            format!(" ({} unfinished)", r.seeds.len() - r.finished)
        } else {
            String::new()
        };
        let _ = writeln!(
            s,
            "| {} | {}{} | {} | {} ± {} | {} | {} | {:.0} | {:.2} | {} | {} | {} |",
            r.scenario,
            r.seeds.len(),
            unfinished,
            r.steps,
            pct(r.success_mean),
            pct(r.success_std),
            pct(r.collision_mean),
            pct(r.timeout_mean),
            r.mean_return,
            r.mean_path_length_m,
            r.steps_per_s.map_or("—".into(), |v| format!("{v:.0}")),
            r.wall_s.map_or("—".into(), |v| format!("{:.1}", v / 60.0)),
            paper_success(&r.scenario)
        );
    }
    let _ = writeln!(s, "\n## Runs\n");
    let _ = writeln!(
        s,
        "| run | seed | steps | success | collision | time-out | mean return |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|");
    for r in runs {
        let name = r.name();
        match r.result() {
            Some(e) => {
                let _ = writeln!(
                    s,
                    "| {name} | {} | {}{} | {} | {} | {} | {:.0} |",
                    r.config.seed,
                    e.step,
                    if r.summary.is_some() {
                        ""
                    } else {
                        " (in progress)"
                    },
                    pct(e.success_rate),
                    pct(e.collision_rate),
                    pct(e.timeout_rate),
                    e.mean_return
                );
            }
            None => {
                let _ = writeln!(
                    s,
                    "| {name} | {} | not evaluated yet | | | | |",
                    r.config.seed
                );
            }
        }
    }
    let warnings: Vec<&String> = runs.iter().flat_map(|r| &r.warnings).collect();
    if !warnings.is_empty() {
        let _ = writeln!(s, "\n## Warnings\n");
        for w in warnings {
            let _ = writeln!(s, "- {w} (skipped)");
        }
    }
    let _ = writeln!(s, "\n## Plots\n");
    for f in files
        .iter()
        .filter(|f| f.extension().is_some_and(|e| e == "png"))
    {
        let rel = f.strip_prefix(out).unwrap_or(f);
        let stem = f
            .file_stem()
            .map(|n| n.to_string_lossy().to_string())
            .unwrap_or_default();
        let _ = writeln!(s, "![{stem}]({})\n", rel.display());
    }
    s
}
