//! `report.md`: the table, the plots, the replays, the warnings.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::*;

pub(super) fn markdown(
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
    if let Ok(Some(baselines)) = crate::baselines::read_baselines(dir) {
        let _ = writeln!(s, "\n## Baselines without learning (the same episodes)\n");
        let _ = writeln!(
            s,
            "| baseline | episodes | success (95% interval) | collision | time-out | time to target (s) | compute per step (mean, p99) | steps over the period |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|---|---|---|");
        for b in &baselines {
            let e = &b.stats;
            let _ = writeln!(
                s,
                "| {} | {} | {} ({}–{}) | {} | {} | {:.2} | {:.0} µs, {:.0} µs | {} |",
                b.name,
                e.episodes,
                pct(e.success_rate),
                pct(e.success_ci95[0]),
                pct(e.success_ci95[1]),
                pct(e.collision_rate),
                pct(e.timeout_rate),
                e.mean_time_to_target_s,
                b.mean_step_us,
                b.p99_step_us,
                b.steps_over_period
            );
        }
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
