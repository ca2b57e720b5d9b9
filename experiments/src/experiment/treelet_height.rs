//! `treelet-height`: the paper's Table 1. For treelet heights 3, 6, 9 and 12 (the paper's
//! layout): pre-process time (the whole build, from the volume in memory to the file flushed),
//! disk space, working set of the iso-value, loading time from a cold page cache (until every
//! level is in), its replay on the 2007 hard disk, and rays/s and frames/s of the overview
//! once loaded (LQ, median, without counters). The paper's numbers for LLNL are in the JSON
//! file beside ours (`paper_table_1`), for reading side by side, not for comparison of values:
//! the volume, machine and disk differ.
//!
//! Files: `treelet_height.csv` (a row per height), `treelet-height.json`.

use anyhow::Result;
use harness::disk_model;
use harness::render::Quality;
use serde::Serialize;
use structures::accel::Tracing;
use structures::accel::{Accelerator, Query};
use structures::Voxel;

use super::measure::{complete, time_frames};
use super::{load_all, mb, view_settings, Ctx, Prebuilt};
use crate::registry::{self, Source, Visit};

pub const HEIGHTS: [u32; 4] = [3, 6, 9, 12];

#[derive(Clone, Debug, Serialize)]
pub struct Row {
    pub data: String,
    pub height: u32,
    pub preprocess_seconds: f64,
    pub build_peak_rss_bytes: Option<u64>,
    pub disk_bytes: u64,
    pub disk_over_raw: f64,
    pub working_set_bytes: u64,
    pub loading_seconds: f64,
    pub predicted_hdd_2007_seconds: f64,
    pub reads: u64,
    pub bytes_read: u64,
    pub lod_levels: u8,
    pub rays_per_second: f64,
    pub fps: f64,
}

struct Job {
    settings: harness::render::Settings,
    query: Query,
    repeats: usize,
}

/// (loading seconds, working set, reads, bytes, predicted, levels, rays/s, fps)
type Out = (f64, u64, u64, u64, f64, u8, f64, f64);

impl Visit for Job {
    type Out = Result<Out>;
    fn visit<A: Accelerator, T: Voxel>(self, mut acc: A, _src: Source) -> Result<Out> {
        let start = std::time::Instant::now();
        acc.prepare(&self.query)?;
        if !acc.wait_complete(std::time::Duration::from_secs(24 * 3600)) {
            anyhow::bail!("treelet: loading did not complete");
        }
        let loading = start.elapsed().as_secs_f64();
        let working_set = acc.residency().loaded_bytes;
        let events = acc.io_trace().map(|t| t.events()).unwrap_or_default();
        let predicted = disk_model::HDD_2007.replay(&events);
        let (f, _, _) = complete(&acc, &self.settings)?;
        let (t, _) = time_frames(&acc, &self.settings, self.repeats);
        Ok((
            loading,
            working_set,
            predicted.reads,
            predicted.bytes,
            predicted.seconds,
            f.lod_levels,
            t.rays_per_second,
            t.fps,
        ))
    }
}

pub fn run(ctx: &Ctx) -> Result<Vec<Row>> {
    let names = ctx.data_names(&["rm"]);
    let datasets = load_all(ctx, &names)?;
    let work = ctx.work_dir()?;
    let mut rows = Vec::new();
    for data in &datasets {
        let settings = view_settings("overview", data, ctx.image, Quality::Lq)?;
        let query = Query::single(data.iso);
        for height in HEIGHTS {
            eprintln!("treelet-height: {} height {height} ...", data.name);
            let params = structures::catalog::Settings::with_params(&format!(
                "height={height},layout=paper"
            ))?;
            let start = std::time::Instant::now();
            let pre =
                Prebuilt::with_params("treelet", data, &work.0, &params, &format!("-h{height}"))?;
            let preprocess = start.elapsed().as_secs_f64();
            let job = Job {
                settings,
                query,
                repeats: ctx.repeats(),
            };
            let (loading, ws, reads, bytes, predicted, levels, rate, fps) =
                registry::with_structure(Some("treelet"), pre.input(data)?, &super::cold(), job)??;
            pre.remove();
            let disk = pre.disk_bytes.unwrap_or(0);
            rows.push(Row {
                data: data.name.clone(),
                height,
                preprocess_seconds: preprocess,
                build_peak_rss_bytes: pre.build_peak_rss,
                disk_bytes: disk,
                disk_over_raw: disk as f64 / data.raw_bytes() as f64,
                working_set_bytes: ws,
                loading_seconds: loading,
                predicted_hdd_2007_seconds: predicted,
                reads,
                bytes_read: bytes,
                lod_levels: levels,
                rays_per_second: rate,
                fps,
            });
        }
    }
    let paper = serde_json::json!([
        {"height": 3, "preprocess_hours": 17, "disk_gb": 292, "working_set_gb": 16.0, "loading_minutes": 120, "fps": 1.0},
        {"height": 6, "preprocess_hours": 3, "disk_gb": 66, "working_set_gb": 10.0, "loading_minutes": 30, "fps": 1.8},
        {"height": 9, "preprocess_hours": 1, "disk_gb": 33, "working_set_gb": 6.1, "loading_minutes": 5, "fps": 2.5},
    ]);
    let files = vec![
        ctx.csv("treelet_height.csv", &rows)?,
        ctx.json(
            &ctx.parameters(&names, &["treelet".to_string()]),
            &serde_json::json!({
                "view": "overview", "layout": "paper",
                "paper_table_1": {"data": "LLNL 2048×2048×1920 u8, iso 16", "rows": paper},
                "rows": rows,
            }),
        )?,
    ];
    println!(
        "{:<10} {:>6} {:>11} {:>10} {:>8} {:>10} {:>10} {:>10} {:>11} {:>7}",
        "data",
        "height",
        "preproc s",
        "disk MB",
        "disk/raw",
        "WS MB",
        "load s",
        "hdd07 s",
        "rays/s",
        "fps"
    );
    for r in &rows {
        println!(
            "{:<10} {:>6} {:>11.3} {:>10.2} {:>8.2} {:>10.2} {:>10.3} {:>10.3} {:>11.0} {:>7.1}",
            r.data,
            r.height,
            r.preprocess_seconds,
            mb(r.disk_bytes),
            r.disk_over_raw,
            mb(r.working_set_bytes),
            r.loading_seconds,
            r.predicted_hdd_2007_seconds,
            r.rays_per_second,
            r.fps
        );
    }
    ctx.done(&files);
    Ok(rows)
}
