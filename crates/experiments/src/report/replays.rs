//! Which episodes a report replays (a success and a failure per run, the scenarios side by
//! side on one seed), drawn only when out of date.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::*;
use crate::Result;
use crate::run_dir::model_dir;

/// The model file a run folder's replays show (`model/` or the latest checkpoint), if any.
pub(super) fn model_file(run_dir: &Path) -> Option<PathBuf> {
    model_dir(run_dir).map(|d| d.join(veer_rl::TRAINER_JSON))
}

/// Whether `gif` exists and is at least as new as every file of `sources`.
pub(super) fn up_to_date(gif: &Path, sources: &[PathBuf]) -> bool {
    let time = |p: &Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
    match time(gif) {
        Some(t) => sources.iter().all(|s| time(s).is_some_and(|m| m <= t)),
        None => false,
    }
}

pub(super) fn outcome_name(o: veer_env::Outcome) -> &'static str {
    match o {
        veer_env::Outcome::Success => "success",
        veer_env::Outcome::Collision => "collision",
        veer_env::Outcome::Timeout => "timeout",
        veer_env::Outcome::Running => "running",
    }
}

pub(super) fn rel_link(path: &Path, out: &Path) -> String {
    path.strip_prefix(out)
        .unwrap_or(path)
        .display()
        .to_string()
        .replace('\\', "/")
}

/// The episodes a run's replays show: the first success and the first failure among the final
/// evaluation's traces, else among episodes rolled out from the evaluation seed. `(seed,
/// outcome, recording if rolled out)`.
pub(super) fn replay_picks(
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
pub(super) fn run_replays(run: &RunRecord) -> Result<Vec<(PathBuf, u64, veer_env::Outcome)>> {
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
pub(super) fn side_by_side(runs: &[RunRecord], out: &Path) -> Result<Option<(PathBuf, u64)>> {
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
pub(super) fn replay_section(runs: &[RunRecord], out: &Path, files: &mut Vec<PathBuf>) -> String {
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
