//! The figures, one function each, from the experiments' files (see the crate docs for the
//! list). Each returns the files it wrote, or an error: an [`InputError`] when its inputs are
//! missing or unusable (the figure is skipped), anything else when writing failed.

use std::path::PathBuf;

use anyhow::Result;
use plotters::prelude::*;

use crate::draw::{self, bars, colour, header, legend, lines, Bars, Entry, Line, Lines, Mark};
use crate::draw::{Tile, Written};
use crate::figure;
use crate::input::{Experiment, InputError, Meta, Table};

/// Where the results are and where the figures go.
pub struct Ctx {
    pub results: PathBuf,
    pub out: PathBuf,
}

impl Ctx {
    fn experiment(&self, name: &'static str) -> Experiment {
        Experiment::new(&self.results, name)
    }
}

/// A table that must have rows.
fn rows(e: &Experiment, file: &str) -> Result<Table, InputError> {
    let t = e.table(file)?;
    if t.is_empty() {
        return Err(InputError::bad(&t.file, "no rows"));
    }
    Ok(t)
}

/// A file-name-safe form of a data set's name.
fn slug(s: &str) -> String {
    s.chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '-' })
        .collect()
}

/// The value of column `col` for each structure (in `structures`' order) and each group, a
/// group being the rows whose `keys` columns equal the group's values.
fn matrix(
    t: &Table,
    keys: &[&str],
    groups: &[Vec<String>],
    structures: &[String],
    col: &str,
) -> Result<Vec<(RGBColor, Vec<f64>)>, InputError> {
    let key_cols: Vec<Vec<String>> = keys
        .iter()
        .map(|k| t.strings(k))
        .collect::<Result<_, _>>()?;
    let st = t.strings("structure")?;
    let v = t.numbers(col)?;
    Ok(structures
        .iter()
        .map(|s| {
            let values = groups
                .iter()
                .map(|g| {
                    (0..v.len())
                        .find(|&i| &st[i] == s && key_cols.iter().zip(g).all(|(c, k)| &c[i] == k))
                        .map_or(f64::NAN, |i| v[i])
                })
                .collect();
            (colour(s), values)
        })
        .collect())
}

/// `series` with every value multiplied by `f` (units: bytes to MB, ...).
fn times(mut series: Vec<(RGBColor, Vec<f64>)>, f: f64) -> Vec<(RGBColor, Vec<f64>)> {
    for (_, v) in &mut series {
        v.iter_mut().for_each(|x| *x *= f);
    }
    series
}

/// The line of `structure`'s rows of `t`: `seconds` against column `y` in MB.
fn mb_line(t: &Table, structure: &str, y: &str, dots: bool) -> Result<Line, InputError> {
    let t = t.filter("structure", structure)?;
    let points = t
        .numbers("seconds")?
        .into_iter()
        .zip(t.numbers(y)?)
        .map(|(x, y)| (x, y / 1e6))
        .collect();
    Ok(Line {
        colour: colour(structure),
        points,
        mark: Mark::Line,
        dots,
    })
}

/// The distinct (data, view) pairs of a table, in order, and their labels.
fn scenes(t: &Table, m: &Meta) -> Result<(Vec<Vec<String>>, Vec<String>), InputError> {
    let d = t.strings("data")?;
    let v = t.strings("view")?;
    let mut groups: Vec<Vec<String>> = Vec::new();
    for (a, b) in d.iter().zip(&v) {
        let g = vec![a.clone(), b.clone()];
        if !groups.contains(&g) {
            groups.push(g);
        }
    }
    let labels = groups
        .iter()
        .map(|g| format!("{}\n{}", m.data_label(&g[0]), g[1]))
        .collect();
    Ok((groups, labels))
}

fn data_labels(m: &Meta, data: &[String]) -> String {
    data.iter()
        .map(|d| m.data_label(d))
        .collect::<Vec<_>>()
        .join(", ")
}

fn box_legend(structures: &[String]) -> Vec<Entry> {
    structures
        .iter()
        .map(|s| Entry::structure(s, Mark::Box))
        .collect()
}

fn line_legend(structures: &[String]) -> Vec<Entry> {
    structures
        .iter()
        .map(|s| Entry::structure(s, Mark::Line))
        .collect()
}

/// Rays/s of every structure, data set and view, LQ and HQ (traversal.csv).
pub fn traversal_rays(ctx: &Ctx) -> Result<Vec<Written>> {
    let e = ctx.experiment("traversal");
    let t = rows(&e, "traversal.csv")?;
    let m = e.meta()?;
    let structures = t.distinct("structure")?;
    let (groups, labels) = scenes(&t, &m)?;
    let lq = matrix(
        &t,
        &["data", "view"],
        &groups,
        &structures,
        "lq_rays_per_second",
    )?;
    let hq = matrix(
        &t,
        &["data", "view"],
        &groups,
        &structures,
        "hq_rays_per_second",
    )?;
    let title = format!(
        "Rays per second — {}, {}×{} images",
        data_labels(&m, &t.distinct("data")?),
        m.image.0,
        m.image.1
    );
    Ok(figure!(&ctx.out, "traversal-rays", (1300, 620), |root| {
        let area = header(&root, &title, &m.machine())?;
        let area = legend(&area, &box_legend(&structures))?;
        let (a, b) = area.split_horizontally(650);
        bars(
            &a,
            &Bars {
                caption: "LQ: primary rays (median frame, no counters)",
                y_label: "rays/s",
                groups: &labels,
                series: &lq,
                log: None,
            },
        )?;
        bars(
            &b,
            &Bars {
                caption: "HQ: primary + shadow rays",
                y_label: "rays/s",
                groups: &labels,
                series: &hq,
                log: None,
            },
        )?;
        Ok(())
    })?)
}

/// Cost per ray: nodes, leaves, cells, MMU requests (traversal.csv, the counted frame).
pub fn traversal_cost(ctx: &Ctx) -> Result<Vec<Written>> {
    let e = ctx.experiment("traversal");
    let t = rows(&e, "traversal.csv")?;
    let m = e.meta()?;
    let structures = t.distinct("structure")?;
    let (groups, labels) = scenes(&t, &m)?;
    let panels = [
        (
            "nodes_per_ray",
            "nodes visited per ray (kd-tree, macrocell, BVH, octree)",
            "nodes/ray",
        ),
        ("leaves_per_ray", "leaves visited per ray", "leaves/ray"),
        ("cells_per_ray", "cells intersected per ray", "cells/ray"),
        (
            "mmu_requests_per_ray",
            "MMU / page requests per ray (out of core)",
            "requests/ray",
        ),
    ];
    let series: Vec<Vec<(RGBColor, Vec<f64>)>> = panels
        .iter()
        .map(|(c, _, _)| matrix(&t, &["data", "view"], &groups, &structures, c))
        .collect::<Result<_, _>>()?;
    let title = format!(
        "Cost per ray (LQ primary rays) — {}, {}×{} images",
        data_labels(&m, &t.distinct("data")?),
        m.image.0,
        m.image.1
    );
    Ok(figure!(&ctx.out, "traversal-cost", (1300, 960), |root| {
        let area = header(&root, &title, &m.machine())?;
        let area = legend(&area, &box_legend(&structures))?;
        let cells = area.split_evenly((2, 2));
        for ((cell, (_, caption, unit)), s) in cells.iter().zip(&panels).zip(&series) {
            bars(
                cell,
                &Bars {
                    caption,
                    y_label: unit,
                    groups: &labels,
                    series: s,
                    log: None,
                },
            )?;
        }
        Ok(())
    })?)
}

/// The rendered image and the per-pixel cost heat maps (nodes, cells) of every structure side
/// by side, one sheet per data set and view (traversal's images).
pub fn heatmaps(ctx: &Ctx) -> Result<Vec<Written>> {
    let e = ctx.experiment("traversal");
    let t = rows(&e, "traversal.csv")?;
    let m = e.meta()?;
    let structures = t.distinct("structure")?;
    let (groups, _) = scenes(&t, &m)?;
    let nodes = matrix(&t, &["data", "view"], &groups, &structures, "nodes_per_ray")?;
    let cells = matrix(&t, &["data", "view"], &groups, &structures, "cells_per_ray")?;
    let mut out = Vec::new();
    for (gi, g) in groups.iter().enumerate() {
        let (data, view) = (&g[0], &g[1]);
        let mut tiles = Vec::new();
        for (kind, per_ray) in [
            ("", None),
            ("-nodes", Some(&nodes)),
            ("-cells", Some(&cells)),
        ] {
            for (si, s) in structures.iter().enumerate() {
                let image = e.image(&format!("{data}-{s}-{view}{kind}.png"))?;
                let label = match per_ray {
                    None => s.clone(),
                    Some(mx) => format!("{s}: {} per ray", draw::fmt_num(mx[si].1[gi])),
                };
                tiles.push(Tile { image, label });
            }
        }
        let title = format!(
            "Image and per-pixel cost of every structure — {} {view}",
            m.data_label(data)
        );
        let sub = format!(
            "{} · heat maps black = 0, each scaled to its own maximum",
            m.machine()
        );
        out.push(draw::sheet(
            &ctx.out,
            &format!("heatmaps-{}-{view}", slug(data)),
            &title,
            &sub,
            &tiles,
            structures.len(),
            &["image".into(), "nodes".into(), "cells".into()],
        )?);
    }
    Ok(out)
}

const MODELS: [(&str, &str); 4] = [
    ("hdd-2007", "hdd_2007_seconds"),
    ("hdd-today", "hdd_today_seconds"),
    ("sata-ssd", "sata_ssd_seconds"),
    ("nvme", "nvme_seconds"),
];

/// Bytes loaded against time, measured and on each disk model; time to complete the view
/// (loading: timeline.csv, disk_curves.csv, levels.csv, loading.csv).
pub fn loading_bytes(ctx: &Ctx) -> Result<Vec<Written>> {
    let e = ctx.experiment("loading");
    let timeline = rows(&e, "timeline.csv")?;
    let curves = rows(&e, "disk_curves.csv")?;
    let levels = e.table("levels.csv")?;
    let summary = rows(&e, "loading.csv")?;
    let m = e.meta()?;
    let mut out = Vec::new();
    for data in timeline.distinct("data")? {
        let tl = timeline.filter("data", &data)?;
        let cv = curves.filter("data", &data)?;
        let lv = levels.filter("data", &data)?;
        let sm = summary.filter("data", &data)?;
        let structures = tl.distinct("structure")?;
        let measured: Vec<Line> = structures
            .iter()
            .map(|s| mb_line(&tl, s, "bytes_loaded", false))
            .collect::<Result<_, InputError>>()?;
        // The levels of detail as dots on the measured curve.
        let level_dots: Vec<Line> = lv
            .distinct("structure")?
            .iter()
            .map(|s| mb_line(&lv, s, "bytes_loaded", true))
            .collect::<Result<_, InputError>>()?;
        let mut per_model = Vec::new();
        for (model, _) in MODELS {
            let c = cv.filter("model", model)?;
            let lines: Vec<Line> = structures
                .iter()
                .map(|s| mb_line(&c, s, "bytes_read", false))
                .collect::<Result<_, InputError>>()?;
            per_model.push((model, lines));
        }
        let summary_groups: Vec<String> = std::iter::once("measured".to_string())
            .chain(MODELS.iter().map(|(m, _)| m.to_string()))
            .collect();
        let sm_structures = sm.distinct("structure")?;
        let complete_cols = [
            "complete_seconds",
            "predicted_hdd_2007_seconds",
            "predicted_hdd_today_seconds",
            "predicted_sata_ssd_seconds",
            "predicted_nvme_seconds",
        ];
        let sst = sm.strings("structure")?;
        let cols: Vec<Vec<f64>> = complete_cols
            .iter()
            .map(|c| sm.numbers(c))
            .collect::<Result<_, _>>()?;
        let complete: Vec<(RGBColor, Vec<f64>)> = sm_structures
            .iter()
            .map(|s| {
                let i = sst.iter().position(|x| x == s);
                (
                    colour(s),
                    cols.iter().map(|c| i.map_or(f64::NAN, |i| c[i])).collect(),
                )
            })
            .collect();
        let title = format!(
            "Loading from a cold page cache — {}, overview {}×{}",
            m.data_label(&data),
            m.image.0,
            m.image.1
        );
        let mut entries = line_legend(&structures);
        if !level_dots.is_empty() {
            entries.push(Entry {
                label: "a level of detail complete".into(),
                colour: BLACK,
                mark: Mark::Dot,
            });
        }
        // The measured curves, and the levels of detail as dots (one-point lines) on them.
        let mut measured_all = measured;
        for l in &level_dots {
            for p in l.points.iter().filter(|p| p.1.is_finite()) {
                measured_all.push(Line {
                    colour: l.colour,
                    points: vec![*p],
                    mark: Mark::Line,
                    dots: true,
                });
            }
        }
        let measured_unit = draw::time_unit(&mut measured_all);
        let measured_x = format!("{measured_unit} since prepare");
        let per_model: Vec<(String, String, Vec<Line>)> = per_model
            .into_iter()
            .map(|(model, mut l)| {
                let unit = draw::time_unit(&mut l);
                (
                    format!("{model} (trace replayed): bytes read"),
                    format!("predicted {unit}"),
                    l,
                )
            })
            .collect();
        let name = format!("loading-bytes-{}", slug(&data));
        out.extend(figure!(&ctx.out, &name, (1500, 900), |root| {
            let area = header(&root, &title, &m.machine())?;
            let area = legend(&area, &entries)?;
            let cells = area.split_evenly((2, 3));
            lines(
                &cells[0],
                &Lines {
                    caption: "measured: bytes in core",
                    x_label: &measured_x,
                    y_label: "MB loaded",
                    lines: &measured_all,
                    log_y: Some(false),
                    y_from_zero: true,
                },
            )?;
            for (cell, (caption, x_label, l)) in cells[1..5].iter().zip(&per_model) {
                lines(
                    cell,
                    &Lines {
                        caption,
                        x_label,
                        y_label: "MB read",
                        lines: l,
                        log_y: Some(false),
                        y_from_zero: true,
                    },
                )?;
            }
            bars(
                &cells[5],
                &Bars {
                    caption: "time to the complete view",
                    y_label: "seconds",
                    groups: &summary_groups,
                    series: &complete,
                    log: None,
                },
            )?;
            Ok(())
        })?);
    }
    Ok(out)
}

/// Image error against time, measured and on each disk model (loading: frames.csv).
pub fn loading_error(ctx: &Ctx) -> Result<Vec<Written>> {
    let e = ctx.experiment("loading");
    let frames = rows(&e, "frames.csv")?;
    let m = e.meta()?;
    let mut out = Vec::new();
    for data in frames.distinct("data")? {
        let f = frames.filter("data", &data)?;
        let structures = f.distinct("structure")?;
        let series = |x: &str, y: &str| -> Result<Vec<Line>, InputError> {
            structures
                .iter()
                .map(|s| {
                    let t = f.filter("structure", s)?;
                    Ok(Line {
                        colour: colour(s),
                        points: t.numbers(x)?.into_iter().zip(t.numbers(y)?).collect(),
                        mark: Mark::Step,
                        dots: true,
                    })
                })
                .collect()
        };
        let mut panels: Vec<(String, String, &str, Vec<Line>)> = Vec::new();
        let mut panel = |caption: String, x: &str, y: &'static str, ycol: &str, measured: bool| {
            let mut l = series(x, ycol)?;
            let unit = draw::time_unit(&mut l);
            let x_label = if measured {
                format!("{unit} since prepare")
            } else {
                format!("predicted {unit}")
            };
            panels.push((caption, x_label, y, l));
            Ok::<(), InputError>(())
        };
        panel(
            "measured: RMSE against the final frame".into(),
            "seconds",
            "RMSE (8-bit units)",
            "rmse",
            true,
        )?;
        for (model, col) in MODELS {
            panel(
                format!("{model}: RMSE, reads replayed"),
                col,
                "RMSE (8-bit units)",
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
        let title = format!(
            "Image error while loading — {}, overview {}×{}",
            m.data_label(&data),
            m.image.0,
            m.image.1
        );
        let name = format!("loading-error-{}", slug(&data));
        let entries = line_legend(&structures);
        out.extend(figure!(&ctx.out, &name, (1500, 900), |root| {
            let area = header(&root, &title, &m.machine())?;
            let area = legend(&area, &entries)?;
            let cells = area.split_evenly((2, 3));
            for (cell, (caption, x, y, l)) in cells.iter().zip(&panels) {
                lines(
                    cell,
                    &Lines {
                        caption,
                        x_label: x,
                        y_label: y,
                        lines: l,
                        log_y: Some(false),
                        y_from_zero: true,
                    },
                )?;
            }
            Ok(())
        })?);
    }
    Ok(out)
}

/// A contact sheet of the frames of `structure` that the loading experiment wrote as images.
fn frame_sheet(
    ctx: &Ctx,
    structure: &str,
    name: &str,
    what: &str,
    label: impl Fn(&Table, usize) -> Result<String, InputError>,
) -> Result<Vec<Written>> {
    let e = ctx.experiment("loading");
    let frames = rows(&e, "frames.csv")?;
    let m = e.meta()?;
    let mut out = Vec::new();
    let mut any = false;
    for data in frames.distinct("data")? {
        let f = frames
            .filter("data", &data)?
            .filter("structure", structure)?;
        let images = f.strings("image")?;
        let mut tiles = Vec::new();
        for (i, img) in images.iter().enumerate() {
            if img.is_empty() {
                continue;
            }
            tiles.push(Tile {
                image: e.image(img)?,
                label: label(&f, i)?,
            });
        }
        if tiles.is_empty() {
            continue;
        }
        any = true;
        let title = format!(
            "{what} — {}, overview {}×{}",
            m.data_label(&data),
            m.image.0,
            m.image.1
        );
        let cols = tiles.len().min(4);
        out.push(draw::sheet(
            &ctx.out,
            &format!("{name}-{}", slug(&data)),
            &title,
            &m.machine(),
            &tiles,
            cols,
            &[],
        )?);
    }
    if !any {
        return Err(InputError::bad(
            &frames.file,
            format!("no frame images of `{structure}` (an older results folder, or {structure} not run)"),
        )
        .into());
    }
    Ok(out)
}

/// Paper Figure 1: the loaded view at each level of detail on its own, coarse to fine, with
/// the time each level became usable (loading: lod_images.csv, levels.csv).
pub fn lod_sequence(ctx: &Ctx) -> Result<Vec<Written>> {
    let e = ctx.experiment("loading");
    let lods = rows(&e, "lod_images.csv")?;
    let levels = e.table("levels.csv")?;
    let m = e.meta()?;
    let mut out = Vec::new();
    for data in lods.distinct("data")? {
        let d = lods.filter("data", &data)?;
        let lv = levels.filter("data", &data)?;
        for structure in d.distinct("structure")? {
            let t = d.filter("structure", &structure)?;
            let l = lv.filter("structure", &structure)?;
            let (usable_n, usable_t) = (l.numbers("levels_loaded")?, l.numbers("seconds")?);
            let (used, all, hits) = (
                t.numbers("levels_used")?,
                t.numbers("lod_levels")?,
                t.numbers("hits")?,
            );
            let images = t.strings("image")?;
            let mut tiles = Vec::new();
            for i in 0..images.len() {
                let when = usable_n
                    .iter()
                    .position(|&n| n == used[i])
                    .map_or(String::new(), |k| {
                        format!(" · usable at {:.3} s", usable_t[k])
                    });
                tiles.push(Tile {
                    image: e.image(&images[i])?,
                    label: format!(
                        "{} of {} levels{when} · {} hits",
                        used[i],
                        all[i],
                        draw::fmt_num(hits[i])
                    ),
                });
            }
            let title = format!(
                "{structure}: the view at each level of detail, coarse to fine (paper Figure 1) \
                 — {}, overview {}×{}",
                m.data_label(&data),
                m.image.0,
                m.image.1
            );
            let cols = tiles.len().min(4);
            let name = if structure == "treelet" {
                format!("lod-sequence-{}", slug(&data))
            } else {
                format!("lod-sequence-{}-{}", slug(&structure), slug(&data))
            };
            out.push(draw::sheet(
                &ctx.out,
                &name,
                &title,
                &m.machine(),
                &tiles,
                cols,
                &[],
            )?);
        }
    }
    Ok(out)
}

/// wald's missing data (red pixels) filling in, round by round.
pub fn wald_missing(ctx: &Ctx) -> Result<Vec<Written>> {
    frame_sheet(
        ctx,
        "wald",
        "wald-missing",
        "wald: missing data (red) filling in round by round",
        |t, i| {
            let (r, s, miss) = (
                t.numbers("round")?[i],
                t.numbers("seconds")?[i],
                t.numbers("missing_pixels")?[i],
            );
            Ok(format!("round {r} · {s:.3} s · {miss} red"))
        },
    )
}

/// Working set against iso-value (memory: working_set.csv).
pub fn memory_working_set(ctx: &Ctx) -> Result<Vec<Written>> {
    let e = ctx.experiment("memory");
    let ws = rows(&e, "working_set.csv")?;
    let m = e.meta()?;
    let mut out = Vec::new();
    for data in ws.distinct("data")? {
        let w = ws.filter("data", &data)?;
        let structures = w.distinct("structure")?;
        let l: Vec<Line> = structures
            .iter()
            .map(|s| {
                let t = w.filter("structure", s)?;
                let mut pts: Vec<(f64, f64)> = t
                    .numbers("iso")?
                    .into_iter()
                    .zip(t.numbers("working_set_bytes")?.into_iter().map(|b| b / 1e6))
                    .collect();
                pts.sort_by(|a, b| a.0.total_cmp(&b.0));
                Ok(Line {
                    colour: colour(s),
                    points: pts,
                    mark: Mark::Line,
                    dots: true,
                })
            })
            .collect::<Result<_, InputError>>()?;
        let title = format!(
            "Working set against iso-value — {}, overview",
            m.data_label(&data)
        );
        let name = format!("memory-working-set-{}", slug(&data));
        let entries = line_legend(&structures);
        out.extend(figure!(&ctx.out, &name, (1000, 640), |root| {
            let area = header(&root, &title, &m.machine())?;
            let area = legend(&area, &entries)?;
            lines(
                &area,
                &Lines {
                    caption:
                        "bytes in core once the overview is complete (cold start per iso-value)",
                    x_label: "iso-value",
                    y_label: "working set (MB)",
                    lines: &l,
                    log_y: None,
                    y_from_zero: true,
                },
            )?;
            Ok(())
        })?);
    }
    Ok(out)
}

/// Memory and disk footprint per structure (memory: memory.csv).
pub fn memory_footprint(ctx: &Ctx) -> Result<Vec<Written>> {
    let e = ctx.experiment("memory");
    let mem = rows(&e, "memory.csv")?;
    let m = e.meta()?;
    let mut out = Vec::new();
    for data in mem.distinct("data")? {
        let t = mem.filter("data", &data)?;
        let structures = t.distinct("structure")?;
        let groups = [
            ("in_core_bytes", "in core\n(at the data set's iso)"),
            (
                "working_set_max_bytes",
                "working set\n(largest of the sweep)",
            ),
            ("disk_bytes", "on disk"),
            ("build_peak_rss_bytes", "peak RSS\nof the build"),
        ];
        let cols: Vec<Vec<f64>> = groups
            .iter()
            .map(|(c, _)| t.numbers(c))
            .collect::<Result<_, _>>()?;
        let st = t.strings("structure")?;
        let series: Vec<(RGBColor, Vec<f64>)> = structures
            .iter()
            .map(|s| {
                let i = st.iter().position(|x| x == s);
                (
                    colour(s),
                    cols.iter()
                        .map(|c| i.map_or(f64::NAN, |i| c[i] / 1e6))
                        .collect(),
                )
            })
            .collect();
        let (lo, hi) = series
            .iter()
            .flat_map(|s| s.1.iter().copied())
            .filter(|v| v.is_finite() && *v > 0.0)
            .fold((f64::INFINITY, 0.0f64), |(a, b), v| (a.min(v), b.max(v)));
        let spread = hi / lo;
        let raw = t
            .numbers("raw_volume_bytes")?
            .first()
            .copied()
            .unwrap_or(f64::NAN)
            / 1e6;
        let labels: Vec<String> = groups.iter().map(|g| g.1.to_string()).collect();
        let caption = format!(
            "raw volume {} MB; in-core structures have no file (no bar)",
            draw::fmt_num(raw)
        );
        let title = format!("Memory and disk footprint — {}", m.data_label(&data));
        let name = format!("memory-footprint-{}", slug(&data));
        let entries = box_legend(&structures);
        out.extend(figure!(&ctx.out, &name, (1100, 660), |root| {
            let area = header(&root, &title, &m.machine())?;
            let area = legend(&area, &entries)?;
            bars(
                &area,
                &Bars {
                    caption: &caption,
                    y_label: "MB",
                    groups: &labels,
                    series: &series,
                    log: Some(spread > 10.0),
                },
            )?;
            Ok(())
        })?);
    }
    Ok(out)
}

/// A line of ours: colour, dashed or not, (height, value) points.
type Series = (RGBColor, Mark, Vec<(f64, f64)>);

/// One panel of the treelet-height figure: ours against the height (left axis) and the
/// paper's LLNL numbers (right axis, dashed).
struct HeightPanel {
    caption: &'static str,
    y_label: &'static str,
    ours: Vec<Series>,
    paper: Option<(&'static str, Vec<(f64, f64)>)>,
}

fn height_panel<DB: DrawingBackend>(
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
    let e = ctx.experiment("treelet-height");
    let t = rows(&e, "treelet_height.csv")?;
    let m = e.meta()?;
    let paper = paper_table_1(&m)?;
    let paper_data = m.json["paper_table_1"]["data"]
        .as_str()
        .unwrap_or("LLNL")
        .to_string();
    let mut out = Vec::new();
    let mut md = String::new();
    md.push_str(&format!(
        "# Treelet height (paper Table 1)\n\nOurs: {} (`{}`). Paper: {paper_data}, its machine \
         and disk; the volumes differ, so read the trends side by side, not the values.\n\n",
        m.machine(),
        m.file.display()
    ));
    let tc = colour("treelet");
    for data in t.distinct("data")? {
        let d = t.filter("data", &data)?;
        let h = d.numbers("height")?;
        let col = |c: &str| -> Result<Vec<(f64, f64)>, InputError> {
            Ok(h.iter().copied().zip(d.numbers(c)?).collect())
        };
        let scaled = |c: &str, f: f64| -> Result<Vec<(f64, f64)>, InputError> {
            Ok(col(c)?.into_iter().map(|(x, y)| (x, y * f)).collect())
        };
        let pcol = |k: usize| -> Vec<(f64, f64)> { paper.iter().map(|r| (r[0], r[k])).collect() };
        let panels = vec![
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
            "Treelet height trade-off (paper Table 1) — {}, overview {}×{}",
            m.data_label(&data),
            m.image.0,
            m.image.1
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
        let name = format!("treelet-height-{}", slug(&data));
        out.extend(figure!(&ctx.out, &name, (1500, 900), |root| {
            let area = header(&root, &title, &m.machine())?;
            let area = legend(&area, &entries)?;
            for (cell, p) in area.split_evenly((2, 3)).iter().zip(&panels) {
                height_panel(cell, p)?;
            }
            Ok(())
        })?);
        md.push_str(&crate::tables::treelet_height(&m.data_label(&data), &d)?);
    }
    md.push_str(&crate::tables::paper_table_1(&paper_data, &paper));
    let path = ctx.out.join("treelet-height.md");
    draw::write_atomic(&path, md.as_bytes())?;
    out.push(Written { path, size: None });
    Ok(out)
}

/// Paper Table 2 for every structure as plots and a Markdown table (overall).
pub fn overall(ctx: &Ctx) -> Result<Vec<Written>> {
    let e = ctx.experiment("overall");
    let t = rows(&e, "overall.csv")?;
    let m = e.meta()?;
    let structures = t.distinct("structure")?;
    let (groups, labels) = scenes(&t, &m)?;
    let panels = [
        (
            "loading_seconds",
            "loading until the view is complete (cold)",
            "seconds",
            1.0,
        ),
        ("working_set_bytes", "working set", "MB", 1e-6),
        ("fps_lq", "frames per second, LQ", "fps", 1.0),
        (
            "fps_hq",
            "frames per second, HQ (one shadow ray per pixel)",
            "fps",
            1.0,
        ),
    ];
    let series: Vec<Vec<(RGBColor, Vec<f64>)>> = panels
        .iter()
        .map(|(c, _, _, f)| {
            Ok(times(
                matrix(&t, &["data", "view"], &groups, &structures, c)?,
                *f,
            ))
        })
        .collect::<Result<_, InputError>>()?;
    let title = format!(
        "Overall (paper Table 2) — {}, {}×{}",
        data_labels(&m, &t.distinct("data")?),
        m.image.0,
        m.image.1
    );
    let entries = box_legend(&structures);
    let mut out = figure!(&ctx.out, "overall", (1300, 960), |root| {
        let area = header(&root, &title, &m.machine())?;
        let area = legend(&area, &entries)?;
        for ((cell, (_, caption, unit, _)), s) in
            area.split_evenly((2, 2)).iter().zip(&panels).zip(&series)
        {
            bars(
                cell,
                &Bars {
                    caption,
                    y_label: unit,
                    groups: &labels,
                    series: s,
                    log: None,
                },
            )?;
        }
        Ok(())
    })?;
    let md = crate::tables::overall(&m, &t)?;
    let path = ctx.out.join("overall.md");
    draw::write_atomic(&path, md.as_bytes())?;
    out.push(Written { path, size: None });
    Ok(out)
}

/// Paper Figure 4: the scenes of `overall` in LQ and in HQ with soft shadows.
pub fn hq_images(ctx: &Ctx) -> Result<Vec<Written>> {
    let e = ctx.experiment("overall");
    let t = rows(&e, "overall.csv")?;
    let m = e.meta()?;
    let structures = t.distinct("structure")?;
    let imaged = if structures.iter().any(|s| s == "treelet") {
        "treelet".to_string()
    } else {
        structures[0].clone()
    };
    let (groups, _) = scenes(&t, &m)?;
    let mut tiles = Vec::new();
    for (kind, what) in [("", "LQ"), ("-hq", "HQ")] {
        for g in &groups {
            let (data, view) = (&g[0], &g[1]);
            tiles.push(Tile {
                image: e.image(&format!("{data}-{imaged}-{view}{kind}.png"))?,
                label: format!("{} {view} · {what}", m.data_label(data)),
            });
        }
    }
    let title = format!(
        "LQ and HQ with soft shadows (paper Figure 4) — {imaged}, {}×{}",
        m.image.0, m.image.1
    );
    let sub = format!(
        "{} · HQ: Phong, 16 frames of area-light shadows averaged",
        m.machine()
    );
    Ok(vec![draw::sheet(
        &ctx.out,
        "figure4-hq",
        &title,
        &sub,
        &tiles,
        groups.len(),
        &["LQ".into(), "HQ".into()],
    )?])
}

/// The paper's Table 2 value `key` for each scene group (data, view), NaN where it has none.
fn paper_table_2(m: &Meta, groups: &[Vec<String>], key: &str) -> Result<Vec<f64>, InputError> {
    let rows = m.json["paper_table_2"]["rows"]
        .as_array()
        .ok_or_else(|| InputError::bad(&m.file, "no `paper_table_2.rows`"))?;
    Ok(groups
        .iter()
        .map(|g| {
            rows.iter()
                .find(|r| r["data"] == g[0].as_str() && r["view"] == g[1].as_str())
                .and_then(|r| r[key].as_f64())
                .unwrap_or(f64::NAN)
        })
        .collect())
}

/// The `scale` run (2048³ under one memory budget): per scene and structure the first image,
/// the working set's arrival against a sequential read, the working set, fps LQ and HQ beside
/// the paper's Table 2; per data set and structure the build's peak anonymous memory against
/// the budget. Its own `scale.md` is copied beside it.
pub fn scale(ctx: &Ctx) -> Result<Vec<Written>> {
    let e = ctx.experiment("scale");
    let t = rows(&e, "scale.csv")?;
    let b = rows(&e, "builds.csv")?;
    let m = e.meta()?;
    let structures = t.distinct("structure")?;
    let (groups, labels) = scenes(&t, &m)?;
    let scaled = |col: &str, f: f64| -> Result<Vec<(RGBColor, Vec<f64>)>, InputError> {
        Ok(times(
            matrix(&t, &["data", "view"], &groups, &structures, col)?,
            f,
        ))
    };
    let with_paper = |mut s: Vec<(RGBColor, Vec<f64>)>, key: &str, f: f64| {
        let p = paper_table_2(&m, &groups, key)?;
        s.push((draw::PAPER, p.into_iter().map(|x| x * f).collect()));
        Ok::<_, InputError>(s)
    };
    let sequential = {
        let mut s = scaled("working_set_seconds", 1.0)?;
        // The sequential read of treelet's working set, one black bar per scene.
        let treelet = ["treelet".to_string()];
        let seq = matrix(
            &t,
            &["data", "view"],
            &groups,
            &treelet,
            "sequential_read_seconds",
        )?;
        s.extend(seq.into_iter().map(|(_, v)| (RGBColor(0, 0, 0), v)));
        s
    };
    let data: Vec<Vec<String>> = b.distinct("data")?.into_iter().map(|d| vec![d]).collect();
    let data_groups: Vec<String> = data.iter().map(|g| m.data_label(&g[0])).collect();
    let build_structures = b.distinct("structure")?;
    let builds = times(
        matrix(&b, &["data"], &data, &build_structures, "peak_anon_bytes")?,
        1e-6,
    );
    let budget = b
        .numbers("budget_bytes")?
        .first()
        .copied()
        .unwrap_or(f64::NAN);
    let build_caption = format!(
        "build: peak anonymous memory (budget {:.0} MB)",
        budget * 1e-6
    );
    type Series = Vec<(RGBColor, Vec<f64>)>;
    // (caption, unit, bars per structure, group labels) per panel.
    let panels: Vec<(String, &str, Series, Vec<String>)> = vec![
        (
            "time to the first image (cold)".into(),
            "seconds",
            scaled("first_image_seconds", 1.0)?,
            labels.clone(),
        ),
        (
            "working set in core (black: treelet's as a sequential read)".into(),
            "seconds",
            sequential,
            labels.clone(),
        ),
        (
            "working set (grey: the paper's)".into(),
            "GB",
            with_paper(scaled("working_set_bytes", 1e-9)?, "working_set_gb", 1.0)?,
            labels.clone(),
        ),
        (
            "frames per second, LQ (grey: the paper's)".into(),
            "fps",
            with_paper(scaled("fps_lq", 1.0)?, "fps_lq", 1.0)?,
            labels.clone(),
        ),
        (
            "frames per second, HQ (grey: the paper's)".into(),
            "fps",
            with_paper(scaled("fps_hq", 1.0)?, "fps_hq", 1.0)?,
            labels.clone(),
        ),
        (build_caption, "MB", builds, data_groups),
    ];
    let title = format!(
        "Scale (paper Table 2 at 2048³ on one machine) — {}, {}×{}",
        data_labels(&m, &t.distinct("data")?),
        m.image.0,
        m.image.1
    );
    let mut entries = box_legend(&structures);
    entries.push(Entry {
        label: "paper (2007)".into(),
        colour: draw::PAPER,
        mark: Mark::Box,
    });
    let mut out = figure!(&ctx.out, "scale", (1500, 960), |root| {
        let area = header(&root, &title, &m.machine())?;
        let area = legend(&area, &entries)?;
        for (cell, (caption, unit, series, groups)) in area.split_evenly((2, 3)).iter().zip(&panels)
        {
            bars(
                cell,
                &Bars {
                    caption,
                    y_label: unit,
                    groups,
                    series,
                    log: None,
                },
            )?;
        }
        Ok(())
    })?;
    let md_file = e.file("scale.md")?;
    let md = std::fs::read(&md_file).map_err(|err| InputError::bad(&md_file, err.to_string()))?;
    let path = ctx.out.join("scale.md");
    draw::write_atomic(&path, &md)?;
    out.push(Written { path, size: None });
    Ok(out)
}
