//! `traversal`: per data set, structure and view: rays/s of LQ primary rays (traced in packets
//! of 4×4 rays, as the renderer does, and one ray at a time) and of HQ frames (primary plus
//! shadow rays, in packets), timed without counters; then nodes, leaves, cells, cell hits and
//! MMU requests per ray from a frame with counters; per-pixel cost images; and the
//! identical-hits check against `reference`. A structure with a `walk` parameter (`treelet`)
//! is measured a second time with `walk=generic` (the shared kd-tree walk instead of its own),
//! the same file from a cold start, into the `generic_walk_*` columns of its rows: LQ rays/s
//! single and in packets (the parameter picks the walk of both), HQ rays/s, nodes per ray.
//!
//! Files: `traversal.csv` (one row per data set, structure and view), `traversal.json`,
//! `DATA-STRUCTURE-VIEW.png`, `DATA-STRUCTURE-VIEW-{nodes,cells}.png`.

use anyhow::Result;
use harness::render::Quality;
use serde::Serialize;
use structures::accel::Query;

use super::measure::{self, per_ray, Plan, Run, View};
use super::{load_all, ratio, view_settings, Ctx};
use crate::registry;

pub const VIEWS: [&str; 2] = ["overview", "zoom"];

#[derive(Clone, Debug, Serialize)]
pub struct Row {
    pub data: String,
    pub dims: String,
    pub iso: f32,
    pub structure: String,
    pub view: String,
    pub width: usize,
    pub height: usize,
    /// LQ primary rays/s as the renderer traces them: packets of 4×4 rays.
    pub lq_rays_per_second: f64,
    pub lq_frame_seconds: f64,
    /// LQ primary rays/s traced one ray at a time.
    pub lq_single_rays_per_second: f64,
    /// Packets over single rays (LQ).
    pub packet_gain: f64,
    pub hq_rays_per_second: f64,
    pub hq_frame_seconds: f64,
    /// LQ rays/s over treelet's on the same data set and view.
    pub ratio_to_treelet: f64,
    pub ratio_to_reference: f64,
    pub nodes_per_ray: f64,
    pub leaves_per_ray: f64,
    pub cells_per_ray: f64,
    pub cell_hits_per_ray: f64,
    pub mmu_requests_per_ray: f64,
    pub mmu_misses_per_ray: f64,
    pub hits: u64,
    /// Seconds from this view's start until it was complete (cold for the first view).
    pub complete_seconds: f64,
    pub rounds: u32,
    /// Of the structure (the first view's row and the second's are the same run).
    pub open_seconds: f64,
    pub prepare_seconds: f64,
    pub reads: u64,
    pub bytes_read: u64,
    pub identical_hits: String,
    /// The walk measured above, for a structure with a `walk` parameter (else empty), and the
    /// same with `walk=generic`: single-ray LQ rays/s, LQ rays/s in packets, HQ rays/s, nodes
    /// per ray, single-ray LQ rays/s of the default walk over the generic one, and the generic
    /// walk's identical-hits check.
    pub walk: String,
    pub generic_walk_lq_rays_per_second: f64,
    pub generic_walk_lq_packet_rays_per_second: f64,
    pub generic_walk_hq_rays_per_second: f64,
    pub generic_walk_nodes_per_ray: f64,
    pub ratio_to_generic_walk: f64,
    pub generic_walk_identical_hits: String,
}

/// What `compare` takes from the experiment: the runs of the first data set.
pub struct Outcome {
    pub runs: Vec<Run>,
}

pub fn run(ctx: &Ctx) -> Result<Outcome> {
    let names = ctx.data_names(&["rm"]);
    let structures = ctx.structures(&registry::names());
    let view_names = ctx.views(&VIEWS);
    let datasets = load_all(ctx, &names)?;
    let work = ctx.work_dir()?;
    let mut rows = Vec::new();
    let mut runs = Vec::new();
    for (index, data) in datasets.iter().enumerate() {
        let query = Query::single(data.iso);
        let views: Vec<View> = view_names
            .iter()
            .map(|v| {
                Ok(View {
                    name: v.to_string(),
                    settings: view_settings(v, data, ctx.image, Quality::Lq)?,
                })
            })
            .collect::<Result<_>>()?;
        let overview = view_settings("overview", data, ctx.image, Quality::Lq)?;
        let expected = measure::expected(data, &query, &overview)?;
        let prefix = format!("{}-", data.name);
        let bar = super::progress(structures.len(), &format!("traversal {}", data.name));
        let mut data_rows = Vec::new();
        for name in &structures {
            let pre = ctx.prebuild(&bar, data, name, &work)?;
            let plan = Plan {
                query,
                views: &views,
                hq: true,
                counters: true,
                repeats: ctx.repeats(),
                hq_repeats: ctx.hq_repeats(),
                images: Some((&ctx.dir, &prefix)),
                hq_image_frames: 0,
                single: true,
                expected: Some(&expected),
            };
            let r = measure::run_structure(&pre, data, plan)?;
            let walk = registry::check_name(name)?
                .params
                .iter()
                .find(|p| p.key == "walk")
                .map(|p| p.default);
            // The same structure with the generic walk (no images: they are the same).
            let generic = match walk {
                Some(_) => {
                    let mut options = super::cold();
                    options.settings.params.set("walk", "generic");
                    let plan = Plan {
                        images: None,
                        ..plan
                    };
                    Some(registry::with_structure(
                        Some(name),
                        pre.input(data)?,
                        &options,
                        plan,
                    )??)
                }
                None => None,
            };
            pre.remove();
            for (vi, v) in r.views.iter().enumerate() {
                let g = generic.as_ref().map(|g| &g.views[vi]);
                let single =
                    |v: &measure::ViewRun| v.lq_single.map_or(f64::NAN, |t| t.rays_per_second);
                let g_lq = g.map_or(f64::NAN, single);
                data_rows.push(Row {
                    data: data.name.clone(),
                    dims: format!("{:?}", data.dims()),
                    iso: data.iso,
                    structure: r.structure.clone(),
                    view: v.view.clone(),
                    width: ctx.image.0,
                    height: ctx.image.1,
                    lq_rays_per_second: v.lq.rays_per_second,
                    lq_frame_seconds: v.lq.seconds,
                    lq_single_rays_per_second: v.lq_single.map_or(f64::NAN, |t| t.rays_per_second),
                    packet_gain: v
                        .lq_single
                        .map_or(f64::NAN, |t| ratio(v.lq.rays_per_second, t.rays_per_second)),
                    hq_rays_per_second: v.hq.map_or(f64::NAN, |t| t.rays_per_second),
                    hq_frame_seconds: v.hq.map_or(f64::NAN, |t| t.seconds),
                    ratio_to_treelet: f64::NAN,
                    ratio_to_reference: f64::NAN,
                    nodes_per_ray: per_ray(&v.counters, |t| t.nodes),
                    leaves_per_ray: per_ray(&v.counters, |t| t.leaves),
                    cells_per_ray: per_ray(&v.counters, |t| t.cells),
                    cell_hits_per_ray: per_ray(&v.counters, |t| t.cell_hits),
                    mmu_requests_per_ray: per_ray(&v.counters, |t| t.mmu_requests),
                    mmu_misses_per_ray: per_ray(&v.counters, |t| t.mmu_misses),
                    hits: v.hits,
                    complete_seconds: v.complete_seconds,
                    rounds: v.rounds,
                    open_seconds: r.open_seconds,
                    prepare_seconds: r.prepare_seconds,
                    reads: r.reads,
                    bytes_read: r.bytes_read,
                    identical_hits: r.identical_text(),
                    walk: walk.unwrap_or_default().to_string(),
                    generic_walk_lq_rays_per_second: g_lq,
                    generic_walk_lq_packet_rays_per_second: g
                        .map_or(f64::NAN, |g| g.lq.rays_per_second),
                    generic_walk_hq_rays_per_second: g
                        .and_then(|g| g.hq)
                        .map_or(f64::NAN, |t| t.rays_per_second),
                    generic_walk_nodes_per_ray: g
                        .map_or(f64::NAN, |g| per_ray(&g.counters, |t| t.nodes)),
                    ratio_to_generic_walk: ratio(single(v), g_lq),
                    generic_walk_identical_hits: generic
                        .as_ref()
                        .map_or(String::new(), |g| g.identical_text()),
                });
            }
            if index == 0 {
                runs.push(r);
            }
            bar.inc(1);
        }
        bar.finish_and_clear();
        ratios(&mut data_rows);
        rows.extend(data_rows);
    }
    let mut files = vec![ctx.csv("traversal.csv", &rows)?];
    let data_info: Vec<serde_json::Value> = datasets
        .iter()
        .map(|d| serde_json::json!({"name": d.name, "dims": d.dims(), "iso": d.iso, "origin": d.origin, "load_seconds": d.seconds}))
        .collect();
    files.push(ctx.json(
        &ctx.parameters(&names, &structures),
        &serde_json::json!({"data_sets": data_info, "views": view_names, "rows": rows}),
    )?);
    print_table(&rows);
    ctx.done(&files);
    Ok(Outcome { runs })
}

/// Fill in the ratios to treelet and reference of rows of one data set.
fn ratios(rows: &mut [Row]) {
    let rate = |rows: &[Row], s: &str, v: &str| {
        rows.iter()
            .find(|r| r.structure == s && r.view == v)
            .map_or(f64::NAN, |r| r.lq_rays_per_second)
    };
    let base: Vec<(f64, f64)> = rows
        .iter()
        .map(|r| {
            (
                rate(rows, "treelet", &r.view),
                rate(rows, "reference", &r.view),
            )
        })
        .collect();
    for (r, (t, f)) in rows.iter_mut().zip(base) {
        r.ratio_to_treelet = ratio(r.lq_rays_per_second, t);
        r.ratio_to_reference = ratio(r.lq_rays_per_second, f);
    }
}

fn print_table(rows: &[Row]) {
    println!(
        "{:<10} {:<10} {:<8} {:>11} {:>11} {:>6} {:>11} {:>7} {:>9} {:>9} {:>9} {:>8}  identical hits",
        "data",
        "structure",
        "view",
        "LQ rays/s",
        "single r/s",
        "gain",
        "HQ rays/s",
        "÷treel",
        "nodes/ray",
        "cells/ray",
        "MMU/ray",
        "compl s"
    );
    for r in rows {
        println!(
            "{:<10} {:<10} {:<8} {:>11.0} {:>11.0} {:>6.2} {:>11.0} {:>7.2} {:>9.1} {:>9.2} {:>9.2} {:>8.3}  {}",
            r.data,
            r.structure,
            r.view,
            r.lq_rays_per_second,
            r.lq_single_rays_per_second,
            r.packet_gain,
            r.hq_rays_per_second,
            r.ratio_to_treelet,
            r.nodes_per_ray,
            r.cells_per_ray,
            r.mmu_requests_per_ray,
            r.complete_seconds,
            r.identical_hits
        );
    }
    for r in rows.iter().filter(|r| !r.walk.is_empty()) {
        println!(
            "{:<10} {:<10} {:<8} {:>11.0} single-ray LQ rays/s with the generic walk ({:.2}× with {}), \
             {:.0} in packets ({:.2}×), {:.1} nodes/ray; identical hits {}",
            r.data,
            r.structure,
            r.view,
            r.generic_walk_lq_rays_per_second,
            r.ratio_to_generic_walk,
            r.walk,
            r.generic_walk_lq_packet_rays_per_second,
            ratio(r.lq_rays_per_second, r.generic_walk_lq_packet_rays_per_second),
            r.generic_walk_nodes_per_ray,
            r.generic_walk_identical_hits
        );
    }
}
