//! The report's figures (plotters), each written as PNG and SVG.

use std::error::Error as StdError;
use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;
use veer_render::{FONT_NAME, register_font};

use crate::evaluation::{ACTION_BINS, EpisodeTrace};
use crate::{Error, Result};

type DrawResult = std::result::Result<(), Box<dyn StdError>>;

/// The colour of series `i`.
pub fn color(i: usize) -> RGBColor {
    const P: [RGBColor; 8] = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(127, 127, 127),
    ];
    P[i % P.len()]
}

/// A curve with a band: mean and the range over seeds at each x.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Band {
    /// Legend label.
    pub label: String,
    /// x values (environment steps).
    pub x: Vec<f64>,
    /// Mean over seeds.
    pub mean: Vec<f64>,
    /// Lowest seed.
    pub lo: Vec<f64>,
    /// Highest seed.
    pub hi: Vec<f64>,
}

/// One slice set of an outcome pie.
#[derive(Debug, Clone, PartialEq)]
pub struct OutcomePie {
    /// Scenario name.
    pub label: String,
    /// Success, collision and time-out shares.
    pub shares: [f64; 3],
    /// Episodes pooled.
    pub episodes: usize,
}

/// The per-joint action histogram of one scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct ActionHist {
    /// Scenario name.
    pub label: String,
    /// `counts[joint][bin]` over [`ACTION_BINS`] bins of `[-1, 1]`.
    pub counts: Vec<Vec<u64>>,
}

fn save(
    stem: &Path,
    size: (u32, u32),
    draw_png: impl FnOnce(&DrawingArea<BitMapBackend<'_>, Shift>) -> DrawResult,
    draw_svg: impl FnOnce(&DrawingArea<SVGBackend<'_>, Shift>) -> DrawResult,
) -> Result<Vec<PathBuf>> {
    register_font();
    if let Some(d) = stem.parent() {
        std::fs::create_dir_all(d).map_err(|e| Error::io(d, e))?;
    }
    let png = stem.with_extension("png");
    let svg = stem.with_extension("svg");
    let fail = |p: &Path, e: Box<dyn StdError>| Error::Plot {
        path: p.to_path_buf(),
        reason: e.to_string(),
    };
    {
        let root = BitMapBackend::new(&png, size).into_drawing_area();
        draw_png(&root)
            .and_then(|_| root.present().map_err(Into::into))
            .map_err(|e| fail(&png, e))?;
    }
    {
        let root = SVGBackend::new(&svg, size).into_drawing_area();
        draw_svg(&root)
            .and_then(|_| root.present().map_err(Into::into))
            .map_err(|e| fail(&svg, e))?;
    }
    Ok(vec![png, svg])
}

fn range(values: impl Iterator<Item = f64>, pad: f64) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-9 {
        return (lo - 0.5, hi + 0.5);
    }
    let p = (hi - lo) * pad;
    (lo - p, hi + p)
}

fn bands_chart<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    y_desc: &str,
    bands: &[Band],
    y_fixed: Option<(f64, f64)>,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let (x0, x1) = range(bands.iter().flat_map(|b| b.x.iter().copied()), 0.0);
    let (y0, y1) = y_fixed.unwrap_or_else(|| {
        range(
            bands.iter().flat_map(|b| b.lo.iter().chain(&b.hi).copied()),
            0.05,
        )
    });
    let mut chart = ChartBuilder::on(root)
        .caption(title, (FONT_NAME, 26))
        .margin(15)
        .margin_right(45)
        .x_label_area_size(45)
        .y_label_area_size(80)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    chart
        .configure_mesh()
        .x_desc("environment steps")
        .y_desc(y_desc)
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_label_formatter(&|y| format!("{y:.0}"))
        .label_style((FONT_NAME, 15))
        .axis_desc_style((FONT_NAME, 17))
        .draw()?;
    for (i, b) in bands.iter().enumerate() {
        let c = color(i);
        if b.x.len() > 1 {
            let mut poly: Vec<(f64, f64)> = b.x.iter().copied().zip(b.hi.iter().copied()).collect();
            poly.extend(b.x.iter().copied().zip(b.lo.iter().copied()).rev());
            chart.draw_series(std::iter::once(Polygon::new(poly, c.mix(0.18).filled())))?;
        }
        chart
            .draw_series(LineSeries::new(
                b.x.iter().copied().zip(b.mean.iter().copied()),
                c.stroke_width(2),
            ))?
            .label(b.label.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 22, y)], c.stroke_width(3)));
    }
    chart
        .configure_series_labels()
        .label_font((FONT_NAME, 16))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperLeft)
        .draw()?;
    Ok(())
}

/// Curves with bands over seeds (reward or success rate against steps).
pub fn curves(
    stem: &Path,
    title: &str,
    y_desc: &str,
    bands: &[Band],
    y_fixed: Option<(f64, f64)>,
) -> Result<Vec<PathBuf>> {
    save(
        stem,
        (1100, 650),
        |r| bands_chart(r, title, y_desc, bands, y_fixed),
        |r| bands_chart(r, title, y_desc, bands, y_fixed),
    )
}

fn pies_chart<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, pies: &[OutcomePie]) -> DrawResult
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let root = root.titled("Evaluation outcomes", (FONT_NAME, 26))?;
    let cells = root.split_evenly((1, pies.len().max(1)));
    let colors = [
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(160, 160, 160),
    ];
    let names = ["success", "collision", "time-out"];
    for (cell, p) in cells.iter().zip(pies) {
        let (w, h) = cell.dim_in_pixel();
        cell.draw(&Text::new(
            format!("{} ({} episodes)", p.label, p.episodes),
            (10, 10),
            (FONT_NAME, 18),
        ))?;
        let keep: Vec<usize> = (0..3).filter(|&k| p.shares[k] > 0.0).collect();
        if keep.is_empty() {
            continue;
        }
        let sizes: Vec<f64> = keep.iter().map(|&k| p.shares[k]).collect();
        let cols: Vec<RGBColor> = keep.iter().map(|&k| colors[k]).collect();
        let labels: Vec<String> = keep
            .iter()
            .map(|&k| format!("{} {:.0}%", names[k], 100.0 * p.shares[k]))
            .collect();
        // A pie is drawn in the backend's pixels, not the cell's: offset it by the cell's corner.
        let (x0, y0) = cell.get_base_pixel();
        let center = (x0 + w as i32 / 2, y0 + h as i32 / 2);
        let radius = (w.min(h) as f64 * 0.28).max(10.0);
        if keep.len() == 1 {
            // one outcome only: a whole disc (plotters draws a 100% slice as nothing)
            let local = (w as i32 / 2, h as i32 / 2);
            cell.draw(&Circle::new(local, radius as i32, cols[0].filled()))?;
        } else {
            // No labels on the slices (small ones would overlap): the key below names them.
            let none = vec![String::new(); keep.len()];
            cell.draw(&Pie::new(&center, &radius, &sizes, &cols, &none))?;
        }
        // Key: one swatch and label per outcome present, under the pie.
        let font = TextStyle::from((FONT_NAME, 15).into_font());
        let y = h as i32 / 2 + radius as i32 + 22;
        let widths: Vec<i32> = labels
            .iter()
            .map(|l| Ok(cell.estimate_text_size(l, &font)?.0 as i32 + 40))
            .collect::<std::result::Result<_, Box<dyn StdError>>>()?;
        let mut x = (w as i32 - widths.iter().sum::<i32>()) / 2;
        for ((label, col), width) in labels.iter().zip(&cols).zip(&widths) {
            cell.draw(&Rectangle::new([(x, y - 6), (x + 14, y + 6)], col.filled()))?;
            cell.draw(&Text::new(label.clone(), (x + 20, y - 8), font.clone()))?;
            x += width;
        }
    }
    Ok(())
}

/// One outcome pie per scenario.
pub fn outcome_pies(stem: &Path, pies: &[OutcomePie]) -> Result<Vec<PathBuf>> {
    let w = 380 * pies.len().max(1) as u32;
    save(
        stem,
        (w, 420),
        |r| pies_chart(r, pies),
        |r| pies_chart(r, pies),
    )
}

fn hist_chart<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, hists: &[ActionHist]) -> DrawResult
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let root = root.titled(
        "Actions of the deterministic policy per joint (share of steps)",
        (FONT_NAME, 24),
    )?;
    let joints = hists.iter().map(|h| h.counts.len()).max().unwrap_or(0);
    let cells = root.split_evenly((2, joints.div_ceil(2).max(1)));
    let width = 2.0 / ACTION_BINS as f64;
    for (j, cell) in cells.iter().enumerate().take(joints) {
        let shares: Vec<Vec<f64>> = hists
            .iter()
            .map(|h| {
                let c = &h.counts[j];
                let n = c.iter().sum::<u64>().max(1) as f64;
                c.iter().map(|&v| v as f64 / n).collect()
            })
            .collect();
        let ymax = shares
            .iter()
            .flatten()
            .copied()
            .fold(0.0, f64::max)
            .max(0.05)
            * 1.1;
        let mut chart = ChartBuilder::on(cell)
            .caption(format!("joint {}", j + 1), (FONT_NAME, 18))
            .margin(8)
            .x_label_area_size(30)
            .y_label_area_size(45)
            .build_cartesian_2d(-1.0..1.0, 0.0..ymax)?;
        chart
            .configure_mesh()
            .x_labels(5)
            .y_labels(4)
            .label_style((FONT_NAME, 12))
            .draw()?;
        for (i, (h, s)) in hists.iter().zip(&shares).enumerate() {
            let c = color(i);
            chart
                .draw_series(s.iter().enumerate().map(|(b, &v)| {
                    let x = -1.0 + b as f64 * width;
                    Rectangle::new([(x, 0.0), (x + width, v)], c.mix(0.45).filled())
                }))?
                .label(h.label.clone())
                .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 14, y + 5)], c.filled()));
        }
        if j == 0 {
            chart
                .configure_series_labels()
                .label_font((FONT_NAME, 13))
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .draw()?;
        }
    }
    Ok(())
}

/// Per-joint action histograms, scenarios overlaid.
pub fn action_histograms(stem: &Path, hists: &[ActionHist]) -> Result<Vec<PathBuf>> {
    save(
        stem,
        (1400, 700),
        |r| hist_chart(r, hists),
        |r| hist_chart(r, hists),
    )
}

fn traj_chart<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    traces: &[(String, EpisodeTrace)],
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let root = root.titled(title, (FONT_NAME, 24))?;
    // The legend gets its own strip under the views, so it never hides a path.
    let (views_area, strip) = root.split_vertically(root.dim_in_pixel().1.saturating_sub(36));
    let cells = views_area.split_evenly((1, 3));
    let views = [
        (0usize, 1usize, "top view", "x (m)", "y (m)"),
        (0, 2, "front view", "x (m)", "z (m)"),
        (1, 2, "side view", "y (m)", "z (m)"),
    ];
    for (cell, &(a, b, name, xd, yd)) in cells.iter().zip(&views) {
        let all = traces.iter().flat_map(|(_, t)| {
            t.ee_m
                .iter()
                .chain(&t.reference_m)
                .chain(t.obstacles_m.iter().flatten())
                .chain(std::iter::once(&t.target_m))
        });
        let pts: Vec<[f64; 3]> = all.copied().collect();
        let (x0, x1) = range(pts.iter().map(|p| p[a]), 0.08);
        let (y0, y1) = range(pts.iter().map(|p| p[b]), 0.08);
        // Equal scale on both axes.
        let half = (x1 - x0).max(y1 - y0) / 2.0;
        let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
        let mut chart = ChartBuilder::on(cell)
            .caption(name, (FONT_NAME, 18))
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(cx - half..cx + half, cy - half..cy + half)?;
        chart
            .configure_mesh()
            .x_desc(xd)
            .y_desc(yd)
            .label_style((FONT_NAME, 12))
            .axis_desc_style((FONT_NAME, 14))
            .draw()?;
        let first = &traces[0].1;
        for o in &first.obstacles_m {
            chart.draw_series(LineSeries::new(
                o.iter().map(|p| (p[a], p[b])),
                obstacle_style(),
            ))?;
        }
        if !first.reference_m.is_empty() {
            chart.draw_series(DashedLineSeries::new(
                first.reference_m.iter().map(|p| (p[a], p[b])),
                8,
                5,
                BLACK.stroke_width(2),
            ))?;
        }
        for (i, (_, t)) in traces.iter().enumerate() {
            let c = color(i);
            chart.draw_series(LineSeries::new(
                t.ee_m.iter().map(|p| (p[a], p[b])),
                c.stroke_width(3),
            ))?;
            if let Some(p) = t.ee_m.first() {
                chart.draw_series(std::iter::once(Circle::new((p[a], p[b]), 5, c.filled())))?;
            }
        }
        let tg = first.target_m;
        chart.draw_series(std::iter::once(Cross::new(
            (tg[a], tg[b]),
            8,
            RED.stroke_width(3),
        )))?;
    }
    // Legend strip: one sample and label per entry, left to right.
    let font = TextStyle::from((FONT_NAME, 14).into_font());
    let y = 18;
    let mut x = 60;
    let mut entry = |strip: &DrawingArea<DB, Shift>,
                     label: &str,
                     sample: &dyn Fn(i32, i32) -> DrawResult|
     -> DrawResult {
        sample(x, y)?;
        strip.draw(&Text::new(label, (x + 30, y - 8), font.clone()))?;
        let (w, _) = strip.estimate_text_size(label, &font)?;
        x += 30 + w as i32 + 28;
        Ok(())
    };
    let first = &traces[0].1;
    if !first.obstacles_m.is_empty() {
        entry(&strip, "obstacle paths", &|x, y| {
            strip.draw(&PathElement::new(
                vec![(x, y), (x + 22, y)],
                obstacle_style(),
            ))?;
            Ok(())
        })?;
    }
    if !first.reference_m.is_empty() {
        entry(&strip, "RRT reference", &|x, y| {
            strip.draw(&PathElement::new(
                vec![(x, y), (x + 8, y)],
                BLACK.stroke_width(2),
            ))?;
            strip.draw(&PathElement::new(
                vec![(x + 13, y), (x + 22, y)],
                BLACK.stroke_width(2),
            ))?;
            Ok(())
        })?;
    }
    for (i, (label, t)) in traces.iter().enumerate() {
        let c = color(i);
        entry(
            &strip,
            &format!("{label} ({:?})", t.outcome).to_lowercase(),
            &|x, y| {
                strip.draw(&PathElement::new(
                    vec![(x, y), (x + 22, y)],
                    c.stroke_width(3),
                ))?;
                Ok(())
            },
        )?;
    }
    entry(&strip, "target", &|x, y| {
        strip.draw(&Cross::new((x + 11, y), 6, RED.stroke_width(3)))?;
        Ok(())
    })?;
    Ok(())
}

/// The obstacles' paths: wide, light grey.
fn obstacle_style() -> ShapeStyle {
    RGBColor(150, 150, 150).mix(0.7).stroke_width(6)
}

/// End-effector paths in three orthographic views, with the target, the reference and the
/// obstacles' paths (of the first trace's episode).
pub fn trajectories(
    stem: &Path,
    title: &str,
    traces: &[(String, EpisodeTrace)],
) -> Result<Vec<PathBuf>> {
    if traces.is_empty() {
        return Ok(Vec::new());
    }
    save(
        stem,
        (1500, 560),
        |r| traj_chart(r, title, traces),
        |r| traj_chart(r, title, traces),
    )
}
