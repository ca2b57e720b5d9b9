//! The loading experiment's plots, per data set: bytes loaded against time and the image
//! error against time, measured and on each disk model (`loading/timeline.csv`,
//! `disk_curves.csv`, `levels.csv`, `loading.csv`, `frames.csv`). Its frames are drawn as
//! contact sheets in [`super::images`].

use anyhow::Result;
use plotters::prelude::*;

use super::{columns, line, overview, per_data, plot, rows, structure_legend, Ctx, Panel, WIDE};
use crate::draw::{self, Entry, Line, Mark, Written};
use crate::input::{InputError, Table};

/// The disk models and the columns of their predicted times.
const MODELS: [(&str, &str); 4] = [
    ("hdd-2007", "hdd_2007_seconds"),
    ("hdd-today", "hdd_today_seconds"),
    ("sata-ssd", "sata_ssd_seconds"),
    ("nvme", "nvme_seconds"),
];

/// The lines of every structure of `t`: `seconds` against column `y` in MB.
fn mb_lines(t: &Table, structures: &[String], y: &str) -> Result<Vec<Line>, InputError> {
    structures
        .iter()
        .map(|s| line(t, s, ("seconds", y), |v| v / 1e6))
        .collect()
}

/// Bytes loaded against time, measured and on each disk model; time to complete the view
/// (loading: timeline.csv, disk_curves.csv, levels.csv, loading.csv).
pub fn loading_bytes(ctx: &Ctx) -> Result<Vec<Written>> {
    let e = ctx.experiment("loading");
    let timeline = rows(&e, "timeline.csv")?;
    let curves = rows(&e, "disk_curves.csv")?;
    let levels = e.table("levels.csv")?;
    let summary = rows(&e, "loading.csv")?;
    let m = e.meta()?;
    per_data(&timeline, |data, tl| {
        let cv = curves.filter("data", data)?;
        let lv = levels.filter("data", data)?;
        let sm = summary.filter("data", data)?;
        let structures = tl.distinct("structure")?;
        let mut measured = mb_lines(&tl, &structures, "bytes_loaded")?;
        // The levels of detail as dots (one-point lines) on the measured curves.
        let level_dots = mb_lines(&lv, &lv.distinct("structure")?, "bytes_loaded")?;
        for l in &level_dots {
            for p in l.points.iter().filter(|p| p.1.is_finite()) {
                measured.push(Line {
                    colour: l.colour,
                    points: vec![*p],
                    mark: Mark::Line,
                    dots: true,
                });
            }
        }
        let measured_x = format!("{} since prepare", draw::time_unit(&mut measured));
        let mut per_model = Vec::new();
        for (model, _) in MODELS {
            let mut l = mb_lines(&cv.filter("model", model)?, &structures, "bytes_read")?;
            let unit = draw::time_unit(&mut l);
            per_model.push((
                format!("{model} (trace replayed): bytes read"),
                format!("predicted {unit}"),
                l,
            ));
        }
        let summary_groups: Vec<String> = std::iter::once("measured".to_string())
            .chain(MODELS.iter().map(|(m, _)| m.to_string()))
            .collect();
        let complete = columns(
            &sm,
            &sm.distinct("structure")?,
            &[
                "complete_seconds",
                "predicted_hdd_2007_seconds",
                "predicted_hdd_today_seconds",
                "predicted_sata_ssd_seconds",
                "predicted_nvme_seconds",
            ],
            |v| v,
        )?;
        let mut entries = structure_legend(&structures, Mark::Line);
        if !level_dots.is_empty() {
            entries.push(Entry {
                label: "a level of detail complete".into(),
                colour: BLACK,
                mark: Mark::Dot,
            });
        }
        let mut panels = vec![Panel::lines(
            "measured: bytes in core",
            &measured_x,
            "MB loaded",
            &measured,
        )];
        for (caption, x_label, l) in &per_model {
            panels.push(Panel::lines(caption, x_label, "MB read", l));
        }
        panels.push(Panel::bars(
            "time to the complete view",
            "seconds",
            &summary_groups,
            &complete,
        ));
        let title = format!("Loading from a cold page cache — {}", overview(&m, data));
        let name = format!("loading-bytes-{}", super::slug(data));
        plot(ctx, &m, &name, WIDE, &title, &entries, &panels)
    })
}

/// Image error against time, measured and on each disk model (loading: frames.csv).
pub fn loading_error(ctx: &Ctx) -> Result<Vec<Written>> {
    let (_, frames, m) = ctx.open("loading", "frames.csv")?;
    per_data(&frames, |data, f| {
        let structures = f.distinct("structure")?;
        // (caption, x label, y label, lines) per panel.
        let mut panels: Vec<(String, String, &str, Vec<Line>)> = Vec::new();
        let mut panel = |caption: String, x: &str, y: &'static str, ycol: &str, measured: bool| {
            let mut l: Vec<Line> = structures
                .iter()
                .map(|s| {
                    let l = line(&f, s, (x, ycol), |v| v)?;
                    Ok(Line {
                        mark: Mark::Step,
                        dots: true,
                        ..l
                    })
                })
                .collect::<Result<_, InputError>>()?;
            let unit = draw::time_unit(&mut l);
            let x_label = if measured {
                format!("{unit} since prepare")
            } else {
                format!("predicted {unit}")
            };
            panels.push((caption, x_label, y, l));
            Ok::<(), InputError>(())
        };
        let rmse = "RMSE (8-bit units)";
        panel(
            "measured: RMSE against the final frame".into(),
            "seconds",
            rmse,
            "rmse",
            true,
        )?;
        for (model, col) in MODELS {
            panel(
                format!("{model}: RMSE, reads replayed"),
                col,
                rmse,
                "rmse",
                false,
            )?;
        }
        panel(
            "measured: pixels differing from the final frame".into(),
            "seconds",
            "fraction of pixels",
            "wrong_fraction",
            true,
        )?;
        let panels: Vec<Panel> = panels
            .iter()
            .map(|(caption, x, y, l)| Panel::lines(caption, x, y, l))
            .collect();
        let title = format!("Image error while loading — {}", overview(&m, data));
        let name = format!("loading-error-{}", super::slug(data));
        let entries = structure_legend(&structures, Mark::Line);
        plot(ctx, &m, &name, WIDE, &title, &entries, &panels)
    })
}
