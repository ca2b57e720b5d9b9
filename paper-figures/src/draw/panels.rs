//! Panels: grouped bars and lines, on a linear or a logarithmic value axis, over any plotters
//! backend.

use anyhow::Result;
use plotters::coord::ranged1d::{Ranged, ValueFormatter};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::{fmt_num, pe, text_style, Mark, FONT};

/// Scale the x values of `lines` (seconds) to milliseconds when they all stay below one
/// second; the unit.
pub fn time_unit(lines: &mut [Line]) -> &'static str {
    let max = lines
        .iter()
        .flat_map(|l| l.points.iter().map(|p| p.0))
        .filter(|x| x.is_finite())
        .fold(0.0f64, f64::max);
    if max < 1.0 {
        for l in lines.iter_mut() {
            for p in &mut l.points {
                p.0 *= 1e3;
            }
        }
        "ms"
    } else {
        "s"
    }
}

/// The positive finite values' range, if any.
fn positive_range(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    values
        .filter(|v| v.is_finite() && *v > 0.0)
        .fold(None, |r, v| match r {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

/// Whether a value axis over `lo..hi` (positive) is drawn on a log scale: when it spans more
/// than two decades.
pub fn wants_log(lo: f64, hi: f64) -> bool {
    hi / lo > 100.0
}

/// Write "no data" in the middle of an empty panel (with its caption).
fn empty_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, caption: &str) -> Result<()> {
    let (w, h) = area.dim_in_pixel();
    area.draw(&Text::new(
        caption.to_string(),
        (w as i32 / 2, 10),
        text_style(17, BLACK, Pos::new(HPos::Center, VPos::Top)),
    ))
    .map_err(pe)?;
    area.draw(&Text::new(
        "no data".to_string(),
        (w as i32 / 2, h as i32 / 2),
        text_style(
            15,
            RGBColor(120, 120, 120),
            Pos::new(HPos::Center, VPos::Center),
        ),
    ))
    .map_err(pe)?;
    Ok(())
}

/// A grouped bar chart: one group per label (a `\n` breaks a label in two lines), one bar per
/// series in each group (NaN or, on a log axis, non-positive: no bar).
pub struct Bars<'a> {
    pub caption: &'a str,
    pub y_label: &'a str,
    pub groups: &'a [String],
    /// (colour, value per group).
    pub series: &'a [(RGBColor, Vec<f64>)],
    /// A log value axis; `None`: when the values span more than two decades.
    pub log: Option<bool>,
}

pub fn bars<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, b: &Bars<'_>) -> Result<()> {
    let Some((lo, hi)) = positive_range(b.series.iter().flat_map(|s| s.1.iter().copied())) else {
        return empty_panel(area, b.caption);
    };
    let g = b.groups.len().max(1) as f64;
    let x = -0.5..g - 0.5;
    let mut builder = chart_on(area, b.caption);
    if b.log.unwrap_or_else(|| wants_log(lo, hi)) {
        let (y0, y1) = (lo / 2.0, hi * 2.0);
        let mut chart = builder
            .build_cartesian_2d(x, (y0..y1).log_scale())
            .map_err(pe)?;
        axes(&mut chart, None, &format!("{} (log)", b.y_label))?;
        let rects = bar_rects(b, y0);
        chart.draw_series(rects).map_err(pe)?;
        group_labels(area, b.groups, |gx| chart.backend_coord(&(gx, y0)))
    } else {
        let y1 = hi * 1.12;
        let mut chart = builder.build_cartesian_2d(x, 0.0..y1).map_err(pe)?;
        axes(&mut chart, None, b.y_label)?;
        chart.draw_series(bar_rects(b, 0.0)).map_err(pe)?;
        group_labels(area, b.groups, |gx| chart.backend_coord(&(gx, 0.0)))
    }
}

/// A chart on `area` under `caption`, room left for the axes' numbers and labels.
fn chart_on<'a, 'b, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    caption: &str,
) -> ChartBuilder<'a, 'b, DB> {
    let mut builder = ChartBuilder::on(area);
    builder
        .caption(caption, (FONT, 17))
        .margin(10)
        .x_label_area_size(44)
        .y_label_area_size(72);
    builder
}

/// The axes and the grid of a panel: the value axis labelled `y_desc`; the x axis numbered
/// and labelled `x_desc`, or without numbers or vertical lines (bars: the groups are named
/// under it).
fn axes<DB: DrawingBackend, Y>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<RangedCoordf64, Y>>,
    x_desc: Option<&str>,
    y_desc: &str,
) -> Result<()>
where
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let number = |v: &f64| fmt_num(*v);
    let mut mesh = chart.configure_mesh();
    match x_desc {
        Some(x) => mesh.x_desc(x).x_labels(7).x_label_formatter(&number),
        None => mesh.disable_x_mesh().x_labels(0),
    };
    mesh.y_desc(y_desc)
        .y_label_formatter(&number)
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 15))
        .draw()
        .map_err(pe)
}

fn bar_rects(b: &Bars<'_>, base: f64) -> Vec<Rectangle<(f64, f64)>> {
    let n = b.series.len().max(1) as f64;
    let width = 0.8 / n;
    let mut out = Vec::new();
    for (j, (c, values)) in b.series.iter().enumerate() {
        for (gi, &v) in values.iter().enumerate() {
            if !(v.is_finite() && v > base) {
                continue;
            }
            let x0 = gi as f64 - 0.4 + j as f64 * width;
            out.push(Rectangle::new(
                [(x0 + width * 0.06, base), (x0 + width * 0.94, v)],
                c.filled(),
            ));
        }
    }
    out
}

/// Group labels under the x axis at the groups' centres (`at` maps a group's x to pixels).
fn group_labels<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    groups: &[String],
    at: impl Fn(f64) -> (i32, i32),
) -> Result<()> {
    let (bx, by) = area.get_base_pixel();
    for (gi, label) in groups.iter().enumerate() {
        let (px, py) = at(gi as f64);
        for (k, line) in label.split('\n').enumerate() {
            area.draw(&Text::new(
                line.to_string(),
                (px - bx, py - by + 6 + 16 * k as i32),
                text_style(14, BLACK, Pos::new(HPos::Center, VPos::Top)),
            ))
            .map_err(pe)?;
        }
    }
    Ok(())
}

/// One line of a line panel.
#[derive(Clone, Debug)]
pub struct Line {
    pub colour: RGBColor,
    pub points: Vec<(f64, f64)>,
    pub mark: Mark,
    /// Draw a dot at every point too.
    pub dots: bool,
}

/// A line panel: x and y linear, or y on a log scale when it spans more than two decades
/// (`log_y: None`), or as given.
pub struct Lines<'a> {
    pub caption: &'a str,
    pub x_label: &'a str,
    pub y_label: &'a str,
    pub lines: &'a [Line],
    pub log_y: Option<bool>,
    /// Start the y axis at zero (linear axes).
    pub y_from_zero: bool,
}

pub fn lines<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, l: &Lines<'_>) -> Result<()> {
    let finite = |p: &&(f64, f64)| p.0.is_finite() && p.1.is_finite();
    let xs: Vec<f64> = l
        .lines
        .iter()
        .flat_map(|k| k.points.iter().filter(finite).map(|p| p.0))
        .collect();
    if xs.is_empty() {
        return empty_panel(area, l.caption);
    }
    let x0 = xs.iter().copied().fold(f64::INFINITY, f64::min);
    let mut x1 = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if x1 <= x0 {
        x1 = x0 + 1.0;
    }
    let pad = (x1 - x0) * 0.03;
    let xr = (x0 - pad)..(x1 + pad);
    let ys = l
        .lines
        .iter()
        .flat_map(|k| k.points.iter().filter(finite).map(|p| p.1));
    let pos = positive_range(ys.clone());
    let (ymin, ymax) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| {
        (a.min(y), b.max(y))
    });
    let log = match (l.log_y, pos) {
        (Some(b), Some(_)) => b,
        (None, Some((lo, hi))) => wants_log(lo, hi),
        _ => false,
    };
    let mut builder = chart_on(area, l.caption);
    if log {
        let (lo, hi) = pos.unwrap_or((1.0, 10.0));
        let mut chart = builder
            .build_cartesian_2d(xr, ((lo / 1.5)..(hi * 1.5)).log_scale())
            .map_err(pe)?;
        axes(&mut chart, Some(l.x_label), &format!("{} (log)", l.y_label))?;
        for k in l.lines {
            let pts: Vec<(f64, f64)> = k
                .points
                .iter()
                .copied()
                .filter(|p| p.0.is_finite() && p.1.is_finite() && p.1 > 0.0)
                .collect();
            draw_line(&mut chart, k, pts)?;
        }
    } else {
        let mut lo = if l.y_from_zero { ymin.min(0.0) } else { ymin };
        let mut hi = ymax;
        if hi <= lo {
            hi = lo + 1.0;
            lo -= 1.0;
        }
        let pad = (hi - lo) * 0.06;
        let lo = if l.y_from_zero && lo >= 0.0 {
            lo
        } else {
            lo - pad
        };
        let mut chart = builder.build_cartesian_2d(xr, lo..hi + pad).map_err(pe)?;
        axes(&mut chart, Some(l.x_label), l.y_label)?;
        for k in l.lines {
            let pts: Vec<(f64, f64)> = k.points.iter().copied().filter(|p| finite(&p)).collect();
            draw_line(&mut chart, k, pts)?;
        }
    }
    Ok(())
}

fn draw_line<DB: DrawingBackend, Y>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<RangedCoordf64, Y>>,
    k: &Line,
    pts: Vec<(f64, f64)>,
) -> Result<()>
where
    Y: plotters::coord::ranged1d::Ranged<ValueType = f64>,
{
    let style = k.colour.stroke_width(2);
    match k.mark {
        Mark::Dashed => {
            chart
                .draw_series(DashedLineSeries::new(pts.clone(), 6, 4, style))
                .map_err(pe)?;
        }
        Mark::Step => {
            let mut steps = Vec::with_capacity(pts.len() * 2);
            for (i, p) in pts.iter().enumerate() {
                if i > 0 {
                    steps.push((p.0, pts[i - 1].1));
                }
                steps.push(*p);
            }
            chart
                .draw_series(LineSeries::new(steps, style))
                .map_err(pe)?;
        }
        _ => {
            chart
                .draw_series(LineSeries::new(pts.clone(), style))
                .map_err(pe)?;
        }
    }
    if k.dots {
        chart
            .draw_series(
                pts.into_iter()
                    .map(|p| Circle::new(p, 3, k.colour.filled())),
            )
            .map_err(pe)?;
    }
    Ok(())
}
