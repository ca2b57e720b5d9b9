//! `overall`: the paper's Table 2 for every structure. Scenes: `rm` (iso 16) and `attractor`
//! (iso 25), zoom and overview, at 640×480 by default. Per scene and structure, from a cold
//! start (out-of-core files written once per data set, opened cold for each scene; in-core
//! structures built for each scene): loading time (from `prepare` until the view is complete
//! at the finest level), working set (bytes in core then), frames/s LQ and HQ (one shadow ray
//! per pixel and frame, as one frame of the paper's progressive soft shadows), median, without
//! counters. The paper's numbers are in the JSON file (`paper_table_2`) for reading side by
//! side.
//!
//! Images (paper Figure 4), of `treelet` (or the first structure when it is not run):
//! `DATA-STRUCTURE-VIEW.png` (LQ) and `DATA-STRUCTURE-VIEW-hq.png` (HQ, 16 frames of soft
//! shadows averaged), rendered after the timings.
//!
//! Files: `overall.csv` (a row per scene and structure), `overall.json`, the images.

use anyhow::Result;
use harness::render::Quality;
use serde::Serialize;
use structures::accel::Query;

use super::measure::{self, Plan, View};
use super::{load_all, mb, view_settings, Ctx, Prebuilt};
use crate::registry;

/// Frames averaged for the HQ images (progressive soft shadows).
pub const HQ_IMAGE_FRAMES: u32 = 16;

/// One scene of the paper's Table 2 (treelets of height 9, 640×480).
#[derive(Clone, Copy, Debug, Serialize)]
pub struct PaperRow {
    pub scene: &'static str,
    /// Our data set and view that stand for it.
    pub data: &'static str,
    pub view: &'static str,
    pub iso: f32,
    pub loading_minutes: f64,
    pub working_set_gb: f64,
    pub fps_lq: f64,
    pub fps_hq: f64,
}

/// The machine of the paper's Table 2.
pub const PAPER_MACHINE: &str = "dual-core Opteron 275, 2 render threads, 640×480";

/// The paper's Table 2 (Friedrich et al. 2007): LLNL (2048×2048×1920, 7.5 GB) and Attractor.
pub const PAPER_TABLE_2: [PaperRow; 4] = [
    PaperRow {
        scene: "LLNL zoom",
        data: "rm",
        view: "zoom",
        iso: 16.0,
        loading_minutes: 5.0,
        working_set_gb: 6.1,
        fps_lq: 2.7,
        fps_hq: 1.3,
    },
    PaperRow {
        scene: "LLNL overview",
        data: "rm",
        view: "overview",
        iso: 16.0,
        loading_minutes: 5.0,
        working_set_gb: 6.1,
        fps_lq: 2.3,
        fps_hq: 1.2,
    },
    PaperRow {
        scene: "Attractor zoom",
        data: "attractor",
        view: "zoom",
        iso: 25.0,
        loading_minutes: 4.0,
        working_set_gb: 2.1,
        fps_lq: 3.1,
        fps_hq: 1.6,
    },
    PaperRow {
        scene: "Attractor overview",
        data: "attractor",
        view: "overview",
        iso: 25.0,
        loading_minutes: 4.0,
        working_set_gb: 2.1,
        fps_lq: 3.5,
        fps_hq: 1.9,
    },
];

#[derive(Clone, Debug, Serialize)]
pub struct Row {
    pub data: String,
    pub view: String,
    pub iso: f32,
    pub structure: String,
    pub width: usize,
    pub height: usize,
    pub build_seconds: f64,
    pub loading_seconds: f64,
    pub working_set_bytes: u64,
    pub fps_lq: f64,
    pub fps_hq: f64,
    pub rays_per_second_lq: f64,
    pub rays_per_second_hq: f64,
}

pub fn run(ctx: &Ctx) -> Result<Vec<Row>> {
    let names = ctx.data_names(&["rm", "attractor"]);
    let structures = ctx.structures(&registry::names());
    let views_wanted = ctx.views(&["zoom", "overview"]);
    let datasets = load_all(ctx, &names)?;
    let work = ctx.work_dir()?;
    let mut rows = Vec::new();
    // The images of paper Figure 4 come from one structure (they are the same for all).
    let imaged = if structures.iter().any(|s| s == "treelet") {
        "treelet"
    } else {
        structures.first().map_or("", String::as_str)
    };
    for data in &datasets {
        let query = Query::single(data.iso);
        let prefix = format!("{}-", data.name);
        let bar = super::progress(structures.len(), &format!("overall {}", data.name));
        for name in bar.clone().wrap_iter(structures.iter()) {
            bar.set_message(name.clone());
            let pre = Prebuilt::new(name, data, &work.0)?;
            for view in &views_wanted {
                let view = view.as_str();
                eprintln!("overall: {} {view} {name} ...", data.name);
                let views = [View {
                    name: view.to_string(),
                    settings: view_settings(view, data, ctx.image, Quality::Lq)?,
                }];
                let plan = Plan {
                    query,
                    views: &views,
                    hq: true,
                    counters: false,
                    repeats: ctx.repeats(),
                    hq_repeats: ctx.hq_repeats(),
                    images: (name == imaged).then_some((ctx.dir.as_path(), prefix.as_str())),
                    hq_image_frames: HQ_IMAGE_FRAMES,
                    single: false,
                    expected: None,
                };
                let r = measure::run_structure(&pre, data, plan)?;
                let v = &r.views[0];
                let hq = v.hq.unwrap_or_default();
                rows.push(Row {
                    data: data.name.clone(),
                    view: view.to_string(),
                    iso: data.iso,
                    structure: r.structure.clone(),
                    width: ctx.image.0,
                    height: ctx.image.1,
                    build_seconds: pre.build_seconds.unwrap_or(r.open_seconds),
                    loading_seconds: r.complete_seconds,
                    working_set_bytes: r.loaded_bytes,
                    fps_lq: v.lq.fps,
                    fps_hq: hq.fps,
                    rays_per_second_lq: v.lq.rays_per_second,
                    rays_per_second_hq: hq.rays_per_second,
                });
            }
            pre.remove();
        }
        bar.finish_and_clear();
    }
    let files = vec![
        ctx.csv("overall.csv", &rows)?,
        ctx.json(
            &ctx.parameters(&names, &structures),
            &serde_json::json!({
                "paper_table_2": {"machine": PAPER_MACHINE, "rows": PAPER_TABLE_2},
                "rows": rows,
            }),
        )?,
    ];
    println!(
        "{:<10} {:<8} {:<10} {:>9} {:>10} {:>8} {:>8}",
        "data", "view", "structure", "load s", "WS MB", "fps LQ", "fps HQ"
    );
    for r in &rows {
        println!(
            "{:<10} {:<8} {:<10} {:>9.3} {:>10.2} {:>8.2} {:>8.2}",
            r.data,
            r.view,
            r.structure,
            r.loading_seconds,
            mb(r.working_set_bytes),
            r.fps_lq,
            r.fps_hq
        );
    }
    ctx.done(&files);
    Ok(rows)
}
