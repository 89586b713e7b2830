//! Reads run folders (finished or interrupted) and writes the plots and `report.md`: loading in
//! `runs`, the table in `table`, the replays in `replays`, the Markdown in `markdown`.

mod markdown;
mod replays;
mod runs;
mod table;

use markdown::markdown;
use replays::replay_section;
pub use runs::{RunRecord, load_runs};
pub use table::{ScenarioRow, by_scenario, paper_success, table};
use table::{band, binned, representatives};

use std::path::{Path, PathBuf};

use veer_rl::checkpoint::write_atomic;

use crate::evaluation::EvalStats;
use crate::plots::{self, ActionHist, Band, OutcomePie};
use crate::{Error, Result};

/// The report's file name.
pub const REPORT_MD: &str = "report.md";

/// Draws a finished run's report (plots, replays, `report.md`) into its folder; a failure is
/// printed as a warning and gives `None`: the run itself is complete either way.
pub fn report_run(run_dir: &Path) -> Option<ReportFiles> {
    match write_report(run_dir, run_dir) {
        Ok(files) => Some(files),
        Err(e) => {
            eprintln!(
                "warning: {} finished, but its report could not be drawn: {e} (`veer report {}` tries again)",
                run_dir.display(),
                run_dir.display()
            );
            None
        }
    }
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
