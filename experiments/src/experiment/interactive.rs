//! `experiment interactive`: the interactive session as a measurement. The sessions shipped
//! under `examples/sessions/` (an LLNL-like fly-through of `rm` with two iso changes, a
//! zoom-in on the attractor) run headless, in wall-clock time, for each structure, each from a
//! cold page cache (an out-of-core structure's file is written and flushed first, then dropped
//! from the cache as it is opened; the others are built in core before the session starts).
//! Every frame's time, rays/s, levels of detail, bytes in core, missing pixels and error
//! against the final image of its view go to `frames.csv`; `interactive.csv` sums each run
//! up. Not part of `all` or `compare`: the sessions take their script time (18 s) per
//! structure, and the frames' errors as long again. `--quick` runs them on a step clock
//! instead (a frame per half second of script time, whatever the frame took: the same 36
//! frames on any machine, fps still measured per frame), in seconds.

use anyhow::{Context, Result};
use serde::Serialize;

use super::{cold, load_all, Ctx, Prebuilt};
use crate::commands::view::{script, session_on, Row, ViewArgs};

/// `--quick`: script seconds per frame (a step clock instead of the wall clock).
pub const QUICK_STEP: f64 = 0.5;

/// Samples per axis by default (`--size`).
pub const SIZE: usize = 128;

/// The shipped sessions: name, data set, script (the files themselves).
pub const SESSIONS: [(&str, &str, &str); 2] = [
    (
        "llnl-flythrough",
        "rm",
        include_str!("../../../examples/sessions/llnl-flythrough.json"),
    ),
    (
        "attractor-zoom",
        "attractor",
        include_str!("../../../examples/sessions/attractor-zoom.json"),
    ),
];

/// The structures the issue compares interactively (a measurement about them; `--structures`
/// names others).
const DEFAULT: &[&str] = &["treelet", "wald", "grid", "octree", "mesh"];

/// A frame of a session of one structure.
#[derive(Serialize)]
struct FrameRow {
    session: String,
    data: String,
    structure: String,
    time_s: f64,
    frame: u64,
    fps: f64,
    render_s: f64,
    rays_per_s: f64,
    levels_loaded: u8,
    levels_total: u8,
    bytes_in_core: u64,
    missing_pixels: u64,
    scale: usize,
    mode: &'static str,
    iso: f32,
    rmse: Option<f64>,
}

/// One session of one structure, summed up.
#[derive(Serialize)]
struct SummaryRow {
    session: String,
    data: String,
    structure: String,
    frames: usize,
    median_fps: f64,
    /// The slowest tenth of the frames is below this.
    p10_fps: f64,
    mean_rmse: f64,
    /// Frames with missing pixels (red).
    frames_missing: usize,
    open_seconds: f64,
}

fn quantile(mut v: Vec<f64>, q: f64) -> f64 {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

/// The arguments of a headless session of `structure`.
fn args(ctx: &Ctx, structure: &str, path: &std::path::Path) -> ViewArgs {
    ViewArgs {
        traced: crate::TraceArgs {
            input: crate::VolumeArgs {
                volume: path.to_path_buf(),
                raw: crate::RawLayoutArgs::default(),
                memory: ctx.args.memory,
                cold: true,
                param: Vec::new(),
            },
            structure: Some(structure.to_string()),
            walk: None,
        },
        iso: None,
        script: None,
        headless: true,
        target_fps: 10.0,
        image: ctx.args.image,
        frames: 16,
        csv: None,
        max_rounds: 100_000,
        threads: crate::ThreadsArg::default(),
    }
}

pub fn run(ctx: &Ctx) -> Result<Vec<std::path::PathBuf>> {
    let structures = ctx.structures(DEFAULT);
    let names: Vec<String> = SESSIONS.iter().map(|s| s.1.to_string()).collect();
    let datasets = load_all(ctx, &names)?;
    let work = ctx.work_dir()?;
    let (mut frames, mut summary) = (Vec::new(), Vec::new());
    for (session, data_name, text) in SESSIONS {
        let Some(data) = datasets.iter().find(|d| d.name == data_name) else {
            continue;
        };
        let mut checked = script::parse(text).with_context(|| format!("session {session}"))?;
        if ctx.args.quick {
            // The same path, a frame every half second of script time: a few seconds.
            checked.script.clock = script::Clock::Step(QUICK_STEP);
        }
        for name in &structures {
            eprintln!("interactive: {session} {name}: building ...");
            let start = std::time::Instant::now();
            let pre = Prebuilt::new(name, data, &work.0)?;
            let input = pre.input(data)?;
            let mut options = cold();
            options.settings.budget_bytes = ctx.args.memory;
            let path = pre
                .file
                .as_ref()
                .map_or_else(|| std::path::PathBuf::from(&data.name), |(p, _)| p.clone());
            eprintln!("interactive: {session} {name}: session (cold cache) ...");
            let out = session_on(
                &args(ctx, name, &path),
                input,
                options,
                Some(checked.clone()),
                true,
            )
            .with_context(|| format!("session {session}, {name}"))?;
            pre.remove();
            let rows: Vec<Row> = out.rows;
            summary.push(SummaryRow {
                session: session.to_string(),
                data: data.name.clone(),
                structure: name.clone(),
                frames: rows.len(),
                median_fps: quantile(rows.iter().map(|r| r.fps).collect(), 0.5),
                p10_fps: quantile(rows.iter().map(|r| r.fps).collect(), 0.1),
                mean_rmse: {
                    let e: Vec<f64> = rows.iter().filter_map(|r| r.rmse).collect();
                    super::ratio(e.iter().sum::<f64>(), e.len() as f64)
                },
                frames_missing: rows.iter().filter(|r| r.missing_pixels > 0).count(),
                open_seconds: start.elapsed().as_secs_f64(),
            });
            frames.extend(rows.into_iter().map(|r| FrameRow {
                session: session.to_string(),
                data: data.name.clone(),
                structure: name.clone(),
                time_s: r.time_s,
                frame: r.frame,
                fps: r.fps,
                render_s: r.render_s,
                rays_per_s: r.rays_per_s,
                levels_loaded: r.levels_loaded,
                levels_total: r.levels_total,
                bytes_in_core: r.bytes_in_core,
                missing_pixels: r.missing_pixels,
                scale: r.scale,
                mode: r.mode,
                iso: r.iso,
                rmse: r.rmse,
            }));
        }
    }
    let mut files = vec![ctx.csv("frames.csv", &frames)?];
    files.push(ctx.csv("interactive.csv", &summary)?);
    let data: Vec<String> = datasets.iter().map(|d| d.name.clone()).collect();
    files.push(ctx.json(
        &ctx.parameters(&data, &structures),
        &serde_json::json!({
            "sessions": SESSIONS.iter().map(|s| s.0).collect::<Vec<_>>(),
            "rows": summary,
        }),
    )?);
    ctx.done(&files);
    Ok(files)
}
