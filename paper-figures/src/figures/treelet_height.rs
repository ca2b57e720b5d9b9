//! The treelet-height experiment: paper Table 1 (pre-process time, disk space, working set,
//! loading, rays/s and fps against the treelet height) as plots per data set with the paper's
//! numbers on a right axis, and a Markdown table beside the paper's
//! (`treelet-height/treelet_height.csv`, `treelet-height.json`).

use anyhow::Result;
use plotters::prelude::*;

use super::{overview, per_data, plot, slug, Ctx, Panel, WIDE};
use crate::draw::{self, colour, Entry, Mark, Written};
use crate::input::{InputError, Meta};

/// A line of ours: colour, dashed or not, (height, value) points.
type Series = (RGBColor, Mark, Vec<(f64, f64)>);

/// One panel of the treelet-height figure: ours against the height (left axis) and the
/// paper's LLNL numbers (right axis, dashed).
pub(super) struct HeightPanel {
    caption: &'static str,
    y_label: &'static str,
    ours: Vec<Series>,
    paper: Option<(&'static str, Vec<(f64, f64)>)>,
}

pub(super) fn height_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    p: &HeightPanel,
) -> Result<()> {
    let max = |pts: &mut dyn Iterator<Item = f64>| {
        pts.filter(|v| v.is_finite())
            .fold(0.0f64, f64::max)
            .max(1e-9)
    };
    let ymax = max(&mut p.ours.iter().flat_map(|o| o.2.iter().map(|q| q.1)));
    let pmax = p
        .paper
        .as_ref()
        .map_or(1.0, |(_, pts)| max(&mut pts.iter().map(|q| q.1)));
    let mut chart = ChartBuilder::on(area)
        .caption(p.caption, (draw::FONT, 17))
        .margin(10)
        .margin_right(30)
        .x_label_area_size(44)
        .y_label_area_size(72)
        .right_y_label_area_size(if p.paper.is_some() { 72 } else { 10 })
        .build_cartesian_2d(2.0..13.0, 0.0..ymax * 1.1)
        .map_err(draw::pe)?
        .set_secondary_coord(2.0..13.0, 0.0..pmax * 1.1);
    chart
        .configure_mesh()
        .x_desc("treelet height (kd levels)")
        .y_desc(p.y_label)
        .x_labels(12)
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| draw::fmt_num(*v))
        .label_style((draw::FONT, 13))
        .axis_desc_style((draw::FONT, 15))
        .draw()
        .map_err(draw::pe)?;
    for (c, mark, pts) in &p.ours {
        let pts: Vec<(f64, f64)> = pts.iter().copied().filter(|q| q.1.is_finite()).collect();
        let style = c.stroke_width(2);
        if *mark == Mark::Dashed {
            chart
                .draw_series(DashedLineSeries::new(pts.clone(), 6, 4, style))
                .map_err(draw::pe)?;
        } else {
            chart
                .draw_series(LineSeries::new(pts.clone(), style))
                .map_err(draw::pe)?;
        }
        chart
            .draw_series(pts.into_iter().map(|q| Circle::new(q, 3, c.filled())))
            .map_err(draw::pe)?;
    }
    if let Some((label, pts)) = &p.paper {
        chart
            .configure_secondary_axes()
            .y_desc(*label)
            .label_style((draw::FONT, 13))
            .axis_desc_style((draw::FONT, 15))
            .y_label_formatter(&|v| draw::fmt_num(*v))
            .draw()
            .map_err(draw::pe)?;
        chart
            .draw_secondary_series(DashedLineSeries::new(
                pts.clone(),
                6,
                4,
                draw::PAPER.stroke_width(2),
            ))
            .map_err(draw::pe)?;
        chart
            .draw_secondary_series(
                pts.iter()
                    .map(|q| Rectangle::new([(q.0 - 0.1, q.1), (q.0 + 0.1, q.1)], draw::PAPER)),
            )
            .map_err(draw::pe)?;
    }
    Ok(())
}

/// The paper's Table 1 rows (height, preprocess h, disk GB, working set GB, loading min, fps).
fn paper_table_1(m: &Meta) -> Result<Vec<[f64; 6]>, InputError> {
    let rows = m.json["paper_table_1"]["rows"]
        .as_array()
        .ok_or_else(|| InputError::bad(&m.file, "no `paper_table_1.rows`"))?;
    rows.iter()
        .map(|r| {
            let keys = [
                "height",
                "preprocess_hours",
                "disk_gb",
                "working_set_gb",
                "loading_minutes",
                "fps",
            ];
            let mut out = [0.0; 6];
            for (o, k) in out.iter_mut().zip(keys) {
                *o = r[k].as_f64().ok_or_else(|| {
                    InputError::bad(&m.file, format!("paper_table_1: a row without `{k}`"))
                })?;
            }
            Ok(out)
        })
        .collect()
}

/// Paper Table 1 as plots and a Markdown table beside the paper's (treelet-height).
pub fn treelet_height(ctx: &Ctx) -> Result<Vec<Written>> {
    let (_, t, m) = ctx.open("treelet-height", "treelet_height.csv")?;
    let paper = paper_table_1(&m)?;
    let paper_data = m.json["paper_table_1"]["data"]
        .as_str()
        .unwrap_or("LLNL")
        .to_string();
    let mut md = format!(
        "# Treelet height (paper Table 1)\n\nOurs: {} (`{}`). Paper: {paper_data}, its machine \
         and disk; the volumes differ, so read the trends side by side, not the values.\n\n",
        m.machine(),
        m.file.display()
    );
    let tc = colour("treelet");
    let mut out = per_data(&t, |data, d| {
        let h = d.numbers("height")?;
        let col = |c: &str| -> Result<Vec<(f64, f64)>, InputError> {
            Ok(h.iter().copied().zip(d.numbers(c)?).collect())
        };
        let scaled = |c: &str, f: f64| -> Result<Vec<(f64, f64)>, InputError> {
            Ok(col(c)?.into_iter().map(|(x, y)| (x, y * f)).collect())
        };
        let pcol = |k: usize| -> Vec<(f64, f64)> { paper.iter().map(|r| (r[0], r[k])).collect() };
        let panels = [
            HeightPanel {
                caption: "pre-process time",
                y_label: "seconds",
                ours: vec![(tc, Mark::Line, col("preprocess_seconds")?)],
                paper: Some(("paper: hours", pcol(1))),
            },
            HeightPanel {
                caption: "disk space",
                y_label: "MB",
                ours: vec![(tc, Mark::Line, scaled("disk_bytes", 1e-6)?)],
                paper: Some(("paper: GB", pcol(2))),
            },
            HeightPanel {
                caption: "working set (iso-value, overview)",
                y_label: "MB",
                ours: vec![(tc, Mark::Line, scaled("working_set_bytes", 1e-6)?)],
                paper: Some(("paper: GB", pcol(3))),
            },
            HeightPanel {
                caption: "loading (cold; dashed ours: hdd-2007 replay)",
                y_label: "seconds",
                ours: vec![
                    (tc, Mark::Line, col("loading_seconds")?),
                    (tc, Mark::Dashed, col("predicted_hdd_2007_seconds")?),
                ],
                paper: Some(("paper: minutes", pcol(4))),
            },
            HeightPanel {
                caption: "rays per second (overview, loaded)",
                y_label: "rays/s",
                ours: vec![(tc, Mark::Line, col("rays_per_second")?)],
                paper: None,
            },
            HeightPanel {
                caption: "frames per second",
                y_label: "fps",
                ours: vec![(tc, Mark::Line, col("fps")?)],
                paper: Some(("paper: fps", pcol(5))),
            },
        ];
        let title = format!(
            "Treelet height trade-off (paper Table 1) — {}",
            overview(&m, data)
        );
        let entries = vec![
            Entry {
                label: "treelet (ours, left axis)".into(),
                colour: tc,
                mark: Mark::Line,
            },
            Entry {
                label: format!("paper, {paper_data} (right axis)"),
                colour: draw::PAPER,
                mark: Mark::Dashed,
            },
        ];
        let panels: Vec<Panel> = panels.iter().map(Panel::Height).collect();
        let name = format!("treelet-height-{}", slug(data));
        let written = plot(ctx, &m, &name, WIDE, &title, &entries, &panels)?;
        md.push_str(&crate::tables::treelet_height(&m.data_label(data), &d)?);
        Ok(written)
    })?;
    md.push_str(&crate::tables::paper_table_1(&paper_data, &paper));
    out.push(ctx.write("treelet-height.md", md.as_bytes())?);
    Ok(out)
}
