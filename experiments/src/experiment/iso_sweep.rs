//! `iso-sweep`: what a change of iso-value costs. For 8 iso-values in a row (the sweep of the
//! `memory` experiment: the data set's own first, then evenly over its value range), per
//! structure: the time from `prepare` for the new iso-value until the overview is complete
//! (the first complete image), a frame timed after that, and the total over the sweep.
//!
//! Each structure is opened once (the out-of-core ones from a cold page cache) and swept: pass
//! `cold` (the first sweep: files read from disk, caches empty), then, for the out-of-core
//! structures, pass `warm` (the same iso-values again, on the same structure: what is in its
//! caches or the page cache stays). An in-core structure has nothing to warm: its second
//! sweep would repeat the first (`mesh` pays its extraction and BVH build on every iso-value
//! either way; its rows carry the triangles and both times).
//!
//! From the rows: per structure the mean latency `L` of an iso change and the mean frame time
//! `F`; a structure with `L > L_treelet` and `F < F_treelet` is ahead of treelet once an
//! iso-value is kept for more than `(L − L_treelet) / (F_treelet − F)` frames (the
//! `break_even_frames` column; NaN when one of the two is ahead either way).
//!
//! Files: `iso_sweep.csv` (per structure, pass and iso-value), `sweep.csv` (per structure and
//! pass), `iso-sweep.json`.

use std::time::Instant;

use anyhow::Result;
use harness::render::{render_frame, Quality, Settings};
use serde::Serialize;
use structures::accel::{Accelerator, Query};
use structures::Voxel;

use super::measure::complete;
use super::{load_all, memory::iso_sweep, view_settings, Ctx};
use crate::registry::{self, Source, Visit};

/// Iso-values per sweep.
pub const ISOS: usize = 8;

#[derive(Clone, Debug, Serialize)]
pub struct IsoRow {
    pub data: String,
    pub structure: String,
    pub pass: String,
    pub iso_index: usize,
    pub iso: f32,
    pub prepare_seconds: f64,
    /// `mesh`: triangles, and the two parts of its `prepare` (NaN for other structures).
    pub triangles: f64,
    pub extraction_seconds: f64,
    pub bvh_build_seconds: f64,
    /// From `prepare` until the overview was complete.
    pub first_image_seconds: f64,
    /// One frame of the complete view.
    pub frame_seconds: f64,
    pub hits: u64,
}

#[derive(Clone, Debug, Serialize)]
pub struct SweepRow {
    pub data: String,
    pub structure: String,
    pub pass: String,
    pub isos: usize,
    /// Mean over the sweep of the time to the first complete image.
    pub mean_first_image_seconds: f64,
    pub max_first_image_seconds: f64,
    pub mean_frame_seconds: f64,
    /// The whole sweep: every iso-value's first complete image.
    pub total_seconds: f64,
    /// Latency over treelet's of the same pass.
    pub latency_ratio_to_treelet: f64,
    /// Frames per iso-value beyond which this structure is ahead of treelet (see the module
    /// docs).
    pub break_even_frames: f64,
}

struct Sweep<'a> {
    settings: Settings,
    isos: &'a [f32],
    passes: usize,
}

/// One iso-value: (prepare seconds, details, first image seconds, frame seconds, hits).
type IsoOut = (f64, Vec<(&'static str, f64)>, f64, f64, u64);

impl Visit for Sweep<'_> {
    type Out = Result<Vec<Vec<IsoOut>>>;
    fn visit<A: Accelerator, T: Voxel>(self, mut acc: A, _: Source) -> Self::Out {
        let mut passes = Vec::new();
        for _ in 0..self.passes {
            let mut out = Vec::new();
            for &iso in self.isos {
                let start = Instant::now();
                let prep = acc.prepare(&Query::single(iso))?;
                let (f, _, _) = complete(&acc, &self.settings)?;
                let first = start.elapsed().as_secs_f64();
                let frame = render_frame(&acc, &self.settings, 0).seconds;
                out.push((prep.seconds, prep.details, first, frame, f.hits));
            }
            passes.push(out);
        }
        Ok(passes)
    }
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 {
        f64::NAN
    } else {
        s / n as f64
    }
}

pub fn run(ctx: &Ctx) -> Result<()> {
    let names = ctx.data_names(&["rm"]);
    let structures = ctx.structures(&registry::names());
    let datasets = load_all(ctx, &names)?;
    let work = ctx.work_dir()?;
    let image = (ctx.image.0.min(320), ctx.image.1.min(240));
    let (mut rows, mut sweeps) = (Vec::new(), Vec::new());
    for data in &datasets {
        let settings = view_settings("overview", data, image, Quality::Lq)?;
        let isos = iso_sweep(data, ISOS);
        let first_sweep = sweeps.len();
        let bar = super::progress(structures.len(), &format!("iso-sweep {}", data.name));
        for name in bar.clone().wrap_iter(structures.iter()) {
            let pre = ctx.prebuild(&bar, data, name, &work)?;
            let sweep = Sweep {
                settings,
                isos: &isos,
                passes: if pre.file.is_some() { 2 } else { 1 },
            };
            let passes =
                registry::with_structure(Some(name), pre.input(data)?, &super::cold(), sweep)??;
            pre.remove();
            for (pass, out) in ["cold", "warm"].iter().zip(&passes) {
                for (n, (iso, (prep, details, first, frame, hits))) in
                    isos.iter().zip(out).enumerate()
                {
                    let get = |k: &str| {
                        details
                            .iter()
                            .find(|(d, _)| *d == k)
                            .map_or(f64::NAN, |d| d.1)
                    };
                    rows.push(IsoRow {
                        data: data.name.clone(),
                        structure: name.clone(),
                        pass: pass.to_string(),
                        iso_index: n,
                        iso: *iso,
                        prepare_seconds: *prep,
                        triangles: get("triangles"),
                        extraction_seconds: get("extraction_seconds"),
                        bvh_build_seconds: get("bvh_build_seconds"),
                        first_image_seconds: *first,
                        frame_seconds: *frame,
                        hits: *hits,
                    });
                }
                sweeps.push(SweepRow {
                    data: data.name.clone(),
                    structure: name.clone(),
                    pass: pass.to_string(),
                    isos: out.len(),
                    mean_first_image_seconds: mean(out.iter().map(|o| o.2)),
                    max_first_image_seconds: out.iter().map(|o| o.2).fold(0.0, f64::max),
                    mean_frame_seconds: mean(out.iter().map(|o| o.3)),
                    total_seconds: out.iter().map(|o| o.2).sum(),
                    latency_ratio_to_treelet: f64::NAN,
                    break_even_frames: f64::NAN,
                });
            }
        }
        bar.finish_and_clear();
        // Against treelet's sweep of the same pass.
        let these = &mut sweeps[first_sweep..];
        for pass in ["cold", "warm"] {
            let Some(t) = these
                .iter()
                .find(|s| s.structure == "treelet" && s.pass == pass)
                .map(|t| (t.mean_first_image_seconds, t.mean_frame_seconds))
            else {
                continue;
            };
            for s in these.iter_mut().filter(|s| s.pass == pass) {
                s.latency_ratio_to_treelet = super::ratio(s.mean_first_image_seconds, t.0);
                let (dl, df) = (s.mean_first_image_seconds - t.0, t.1 - s.mean_frame_seconds);
                s.break_even_frames = if dl > 0.0 && df > 0.0 {
                    dl / df
                } else {
                    f64::NAN
                };
            }
        }
    }
    let files = vec![
        ctx.csv("iso_sweep.csv", &rows)?,
        ctx.csv("sweep.csv", &sweeps)?,
        ctx.json(
            &ctx.parameters(&names, &structures),
            &serde_json::json!({"view": "overview", "image": image, "isos": ISOS,
                                "rows": rows, "sweeps": sweeps}),
        )?,
    ];
    println!(
        "{:<10} {:<10} {:<5} {:>13} {:>10} {:>10} {:>9} {:>11}",
        "data", "structure", "pass", "iso change s", "frame s", "sweep s", "÷treelet", "break-even"
    );
    for s in &sweeps {
        println!(
            "{:<10} {:<10} {:<5} {:>13.4} {:>10.4} {:>10.3} {:>9.2} {:>11}",
            s.data,
            s.structure,
            s.pass,
            s.mean_first_image_seconds,
            s.mean_frame_seconds,
            s.total_seconds,
            s.latency_ratio_to_treelet,
            // No break-even (one of the two is ahead either way): `-`, not NaN.
            if s.break_even_frames.is_nan() {
                "-".to_string()
            } else {
                format!("{:.1}", s.break_even_frames)
            }
        );
    }
    ctx.done(&files);
    Ok(())
}
