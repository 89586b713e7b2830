//! The replay's 2-D parts: the time series beside the 3-D view (distance to the target, the
//! closest distance to a sphere against the margin) and the text over it.

use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use std::error::Error as StdError;
use veer_env::Outcome;

use veer_render::{
    FONT_NAME, OBSTACLE_COLOR as OBSTACLE, REFERENCE_COLOR as REFERENCE, RecordedEpisode,
    RecordedFrame, TARGET_COLOR as TARGET, TRAIL_COLOR as TRAIL,
};

use super::DrawResult;

fn font(size: u32) -> TextStyle<'static> {
    (FONT_NAME, size).into_font().color(&BLACK)
}

fn outcome_text(o: Outcome) -> (&'static str, RGBColor) {
    match o {
        Outcome::Success => ("SUCCESS", RGBColor(20, 150, 50)),
        Outcome::Collision => ("COLLISION", RGBColor(210, 30, 30)),
        Outcome::Timeout => ("TIME-OUT", RGBColor(220, 120, 0)),
        Outcome::Running => ("RUNNING", RGBColor(90, 90, 90)),
    }
}

/// Header and, at the end, the outcome, over a 3-D panel at `(x0, y0, w, h)`.
pub(super) fn panel_text(
    root: &DrawingArea<BitMapBackend<'_>, Shift>,
    panel: (i32, i32, i32, i32),
    ep: &RecordedEpisode,
    k: usize,
    heading: &str,
) -> DrawResult {
    let (x0, y0, w, h) = panel;
    let k = k.min(ep.steps());
    root.draw(&Text::new(heading.to_string(), (x0 + 8, y0 + 6), font(14)))?;
    root.draw(&Text::new(
        format!("t = {:.2} s   step {k}/{}", k as f64 * ep.dt_s, ep.steps()),
        (x0 + 8, y0 + 24),
        font(12),
    ))?;
    let legend = [
        ("RRT reference", REFERENCE),
        ("end-effector trail", TRAIL),
        ("target", TARGET),
    ];
    let mut y = y0 + h - 16;
    for (name, c) in legend.iter().rev() {
        if *name == "RRT reference" && ep.reference_m.is_empty() {
            continue;
        }
        root.draw(&PathElement::new(
            vec![(x0 + 8, y + 6), (x0 + 24, y + 6)],
            c.stroke_width(3),
        ))?;
        root.draw(&Text::new(name.to_string(), (x0 + 28, y), font(11)))?;
        y -= 14;
    }
    if k == ep.steps() && ep.outcome != Outcome::Running {
        let (s, c) = outcome_text(ep.outcome);
        let style = (FONT_NAME, 24).into_font().color(&c);
        let (tw, th) = root.estimate_text_size(s, &style)?;
        let (tw, th) = (tw as i32, th as i32);
        let x = x0 + w - tw - 16;
        let y = y0 + 46;
        let frame = [(x - 8, y - 5), (x + tw + 8, y + th + 5)];
        root.draw(&Rectangle::new(frame, WHITE.mix(0.85).filled()))?;
        root.draw(&Rectangle::new(frame, c.stroke_width(2)))?;
        root.draw(&Text::new(s, (x, y), style))?;
    }
    Ok(())
}

type Coords = Cartesian2d<RangedCoordf64, RangedCoordf64>;

/// Mapping of the two time-series charts, fixed over an episode.
#[derive(Clone)]
pub(super) struct Charts {
    target: Coords,
    obstacle: Coords,
}

fn finite_max(v: impl Iterator<Item = f64>) -> Option<f64> {
    v.filter(|x| x.is_finite()).reduce(f64::max)
}

fn finite_min(v: impl Iterator<Item = f64>) -> Option<f64> {
    v.filter(|x| x.is_finite()).reduce(f64::min)
}

/// Draws the charts' axes (static) at `(x0, y0, w, h)`, returning their coordinates.
pub(super) fn draw_chart_axes(
    root: &DrawingArea<BitMapBackend<'_>, Shift>,
    area: (i32, i32, i32, i32),
    ep: &RecordedEpisode,
) -> std::result::Result<Charts, Box<dyn StdError>> {
    let (x0, y0, w, h) = area;
    let t_end = (ep.steps().max(1) as f64) * ep.dt_s;
    let top = root.clone().shrink((x0, y0), (w as u32, (h / 2) as u32));
    let bottom = root
        .clone()
        .shrink((x0, y0 + h / 2), (w as u32, (h - h / 2) as u32));
    let dmax = finite_max(ep.frames.iter().map(|f| f.target_distance_m)).unwrap_or(1.0);
    let omin = finite_min(ep.frames.iter().map(|f| f.min_distance_m)).unwrap_or(0.0);
    let omax = finite_max(ep.frames.iter().map(|f| f.min_distance_m)).unwrap_or(1.0);
    let (olo, ohi) = (
        omin.min(0.0).min(ep.collision_margin_m),
        omax.max(ep.collision_margin_m + 0.05),
    );
    let pad = 0.06 * (ohi - olo).max(1e-3);
    let build = |area: &DrawingArea<BitMapBackend<'_>, Shift>,
                 y: std::ops::Range<f64>,
                 title: &str,
                 x_desc: Option<&str>|
     -> std::result::Result<Coords, Box<dyn StdError>> {
        let mut chart = ChartBuilder::on(area)
            .margin(6)
            .margin_top(22)
            .x_label_area_size(if x_desc.is_some() { 32 } else { 18 })
            .y_label_area_size(42)
            .build_cartesian_2d(0.0..t_end, y)?;
        let mut mesh = chart.configure_mesh();
        mesh.light_line_style(WHITE.mix(0.0))
            .x_labels(6)
            .y_labels(5)
            .label_style(font(10));
        if let Some(d) = x_desc {
            mesh.x_desc(d).axis_desc_style(font(11));
        }
        mesh.draw()?;
        area.draw(&Text::new(title.to_string(), (48, 4), font(12)))?;
        Ok(chart.as_coord_spec().clone())
    };
    let target = build(
        &top,
        0.0..dmax * 1.08 + 1e-3,
        "distance to the target (m)",
        None,
    )?;
    let obstacle = build(
        &bottom,
        (olo - pad)..(ohi + pad),
        "closest obstacle distance (m)",
        Some("time (s)"),
    )?;
    // Dashed lines: the success radius and the collision margin.
    for (coords, y, label, color) in [
        (
            &target,
            ep.success_radius_m,
            "success radius",
            RGBColor(20, 150, 50),
        ),
        (
            &obstacle,
            ep.collision_margin_m,
            "margin",
            RGBColor(210, 30, 30),
        ),
    ] {
        let (a, b) = (coords.translate(&(0.0, y)), coords.translate(&(t_end, y)));
        let mut x = a.0;
        while x < b.0 {
            root.draw(&PathElement::new(
                vec![(x, a.1), ((x + 6).min(b.0), a.1)],
                color.stroke_width(1),
            ))?;
            x += 10;
        }
        let text = format!("{label} {y:.2} m");
        let style = (FONT_NAME, 10).into_font().color(&color);
        let (tw, _) = root.estimate_text_size(&text, &style)?;
        root.draw(&Text::new(text, (b.0 - tw as i32 - 4, a.1 - 13), style))?;
    }
    Ok(Charts { target, obstacle })
}

/// Curves up to frame `k`.
pub(super) fn draw_chart_curves(
    root: &DrawingArea<BitMapBackend<'_>, Shift>,
    charts: &Charts,
    ep: &RecordedEpisode,
    k: usize,
) -> DrawResult {
    let k = k.min(ep.steps());
    for (coords, get, color) in [
        (
            &charts.target,
            (|f: &RecordedFrame| f.target_distance_m) as fn(&RecordedFrame) -> f64,
            TARGET,
        ),
        (
            &charts.obstacle,
            |f: &RecordedFrame| f.min_distance_m,
            OBSTACLE,
        ),
    ] {
        let pts: Vec<(i32, i32)> = ep.frames[..=k]
            .iter()
            .enumerate()
            .filter(|(_, f)| get(f).is_finite())
            .map(|(i, f)| coords.translate(&(i as f64 * ep.dt_s, get(f))))
            .collect();
        if pts.len() >= 2 {
            root.draw(&PathElement::new(pts.clone(), color.stroke_width(2)))?;
        }
        if let Some(&last) = pts.last() {
            root.draw(&Circle::new(last, 3, color.filled()))?;
        }
    }
    Ok(())
}
