//! The results table: one row per scenario over its seeds, the scenarios' order, and the
//! curves' bands.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::*;
use crate::config::Algo;
use crate::evaluation::EvalStats;
use crate::plots::Band;
use crate::train::RunSummary;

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

pub(super) fn scenario_order(s: &str) -> (usize, String) {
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
pub(super) fn band(label: &str, curves: &[Vec<(f64, f64)>]) -> Band {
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
pub(super) fn binned(points: impl Iterator<Item = (u64, f64)>, width: u64) -> Vec<(f64, f64)> {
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
pub(super) fn representatives(runs: &[RunRecord]) -> Vec<(String, Vec<&RunRecord>)> {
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
