//! `memory`: per structure, bytes in core, on disk, and the working set for each iso-value of a
//! sweep; build time and peak resident memory of the build.
//!
//! In-core structures are built once and prepared for each iso-value. Out-of-core structures
//! (`treelet`, `wald`, `grid`) write their file once and open it from a cold page cache for
//! each iso-value, so each working set starts from nothing. The working set is what is in core
//! once the overview is complete: `Residency::loaded_bytes` (for in-core structures all their
//! bytes); "in core" is `MemoryReport::structure_bytes + voxel_bytes` then.
//!
//! The build's own memory is what it took from the operating system: the peak of the
//! process's anonymous resident memory while it ran (RssAnon, sampled every millisecond by
//! [`rss::AnonPeak`]) minus that before it (`build_anon_growth_bytes`). It is a lower bound:
//! heap memory freed by an earlier step and reused by the build is resident already and not
//! counted (at 128³ most builds fit in it and grow by nothing). The process's peak resident
//! size (VmHWM after resetting it through `/proc/self/clear_refs`) and its size before the
//! build stay in the rows as they were; they include the data set and all that earlier steps
//! left resident, so they do not isolate the build.
//!
//! Files: `memory.csv` (a row per structure), `working_set.csv` (per structure and
//! iso-value), `memory.json`.

use anyhow::Result;
use harness::render::{Quality, Settings};
use serde::Serialize;
use structures::accel::Tracing;
use structures::accel::{Accelerator, Query};
use structures::Voxel;

use super::measure::complete;
use super::{load_all, mb, rss, view_settings, Ctx, Data};
use crate::registry::{self, Source, Visit};

#[derive(Clone, Debug, Serialize)]
pub struct Row {
    pub data: String,
    pub structure: String,
    /// In core once the overview at the default iso-value is complete.
    pub in_core_bytes: u64,
    pub structure_bytes: u64,
    pub voxel_bytes: u64,
    pub disk_bytes: Option<u64>,
    pub raw_volume_bytes: u64,
    pub build_seconds: f64,
    pub build_peak_rss_bytes: Option<u64>,
    pub rss_before_build_bytes: Option<u64>,
    /// Peak anonymous resident bytes while the build ran (sampled) and before it.
    pub build_peak_anon_bytes: Option<u64>,
    pub anon_before_build_bytes: Option<u64>,
    /// `build_peak_anon_bytes - anon_before_build_bytes`: what the build took from the
    /// operating system (a lower bound of its own memory; see the module docs).
    pub build_anon_growth_bytes: Option<u64>,
    /// Smallest and largest working set over the sweep.
    pub working_set_min_bytes: u64,
    pub working_set_max_bytes: u64,
}

#[derive(Clone, Debug, Serialize)]
pub struct IsoRow {
    pub data: String,
    pub structure: String,
    pub iso: f32,
    pub working_set_bytes: u64,
    pub in_core_bytes: u64,
    pub prepare_seconds: f64,
    /// From `prepare` (cold for out-of-core structures) until the overview was complete.
    pub complete_seconds: f64,
    pub hits: u64,
}

/// What one iso-value gave.
struct IsoOut {
    working_set: u64,
    memory: structures::MemoryReport,
    prepare_seconds: f64,
    complete_seconds: f64,
    hits: u64,
}

impl IsoOut {
    fn in_core(&self) -> u64 {
        self.memory.structure_bytes + self.memory.voxel_bytes
    }
}

struct Sweep<'a> {
    settings: Settings,
    isos: &'a [f32],
    /// Sampling the build's anonymous memory (in-core structures: the build happens just
    /// before `visit`).
    anon: Option<rss::AnonPeak>,
}

impl Visit for Sweep<'_> {
    type Out = Result<(Vec<IsoOut>, f64, Option<u64>, Option<u64>)>;
    fn visit<A: Accelerator, T: Voxel>(
        self,
        mut acc: A,
        src: Source,
    ) -> Result<(Vec<IsoOut>, f64, Option<u64>, Option<u64>)> {
        // The build has just finished: its peaks.
        let anon_peak = self.anon.and_then(rss::AnonPeak::stop);
        let peak = rss::peak();
        let mut out = Vec::new();
        for &iso in self.isos {
            let start = std::time::Instant::now();
            let prep = acc.prepare(&Query::single(iso))?;
            let (f, _, _) = complete(&acc, &self.settings)?;
            let secs = start.elapsed().as_secs_f64();
            out.push(IsoOut {
                working_set: acc.residency().loaded_bytes,
                memory: acc.memory(),
                prepare_seconds: prep.seconds,
                complete_seconds: secs,
                hits: f.hits,
            });
        }
        Ok((out, src.build_seconds, peak, anon_peak))
    }
}

/// The iso-values of the sweep: the data set's own first, then evenly over its value range.
pub fn iso_sweep(data: &Data, n: usize) -> Vec<f32> {
    let (lo, hi) = data.volume.value_range_f32();
    let mut v = vec![data.iso];
    for k in 1..=n.saturating_sub(1) {
        let x = lo + (hi - lo) * k as f32 / n as f32;
        if (x - data.iso).abs() > 1e-3 * (hi - lo).max(1e-6) {
            v.push(x);
        }
    }
    v
}

pub struct Outcome {
    pub rows: Vec<Row>,
}

pub fn run(ctx: &Ctx) -> Result<Outcome> {
    let names = ctx.data_names(&["rm"]);
    let structures = ctx.structures(&registry::names());
    let datasets = load_all(ctx, &names)?;
    let work = ctx.work_dir()?;
    let (mut rows, mut iso_rows) = (Vec::new(), Vec::new());
    let image = (ctx.image.0.min(320), ctx.image.1.min(240));
    for data in &datasets {
        let settings = view_settings("overview", data, image, Quality::Lq)?;
        let isos = iso_sweep(data, if ctx.args.quick { 3 } else { 8 });
        let bar = super::progress(structures.len(), &format!("memory {}", data.name));
        for name in bar.clone().wrap_iter(structures.iter()) {
            let pre = ctx.prebuild(&bar, data, name, &work)?;
            let mut per_iso: Vec<IsoOut> = Vec::new();
            let (build_seconds, peak, rss_before, anon_peak, anon_before);
            if pre.file.is_some() {
                // One cold open per iso-value.
                for &iso in &isos {
                    let sweep = Sweep {
                        settings,
                        isos: std::slice::from_ref(&iso),
                        anon: None,
                    };
                    let (o, _, _, _) = registry::with_structure(
                        Some(name),
                        pre.input(data)?,
                        &super::cold(),
                        sweep,
                    )??;
                    per_iso.extend(o);
                }
                build_seconds = pre.build_seconds.unwrap_or(f64::NAN);
                peak = pre.build_peak_rss;
                rss_before = pre.rss_before;
                anon_peak = pre.build_peak_anon;
                anon_before = pre.anon_before;
            } else {
                let input = pre.input(data)?;
                rss_before = rss::current();
                anon_before = rss::anon();
                rss::reset_peak();
                let sweep = Sweep {
                    settings,
                    isos: &isos,
                    anon: Some(rss::AnonPeak::start(std::time::Duration::from_millis(1))),
                };
                let (o, b, p, a) =
                    registry::with_structure(Some(name), input, &super::cold(), sweep)??;
                per_iso = o;
                build_seconds = b;
                peak = p;
                anon_peak = a;
            }
            pre.remove();
            // The figures at the data set's own iso-value (the first of the sweep).
            let memory = per_iso[0].memory.clone();
            let ws: Vec<u64> = per_iso.iter().map(|o| o.working_set).collect();
            for (iso, o) in isos.iter().zip(&per_iso) {
                iso_rows.push(IsoRow {
                    data: data.name.clone(),
                    structure: name.clone(),
                    iso: *iso,
                    working_set_bytes: o.working_set,
                    in_core_bytes: o.in_core(),
                    prepare_seconds: o.prepare_seconds,
                    complete_seconds: o.complete_seconds,
                    hits: o.hits,
                });
            }
            rows.push(Row {
                data: data.name.clone(),
                structure: name.clone(),
                in_core_bytes: per_iso[0].in_core(),
                structure_bytes: memory.structure_bytes,
                voxel_bytes: memory.voxel_bytes,
                disk_bytes: pre.disk_bytes.or(memory.disk_bytes),
                raw_volume_bytes: data.raw_bytes(),
                build_seconds,
                build_peak_rss_bytes: peak,
                rss_before_build_bytes: rss_before,
                build_peak_anon_bytes: anon_peak,
                anon_before_build_bytes: anon_before,
                build_anon_growth_bytes: anon_peak
                    .zip(anon_before)
                    .map(|(p, b)| p.saturating_sub(b)),
                working_set_min_bytes: ws.iter().copied().min().unwrap_or(0),
                working_set_max_bytes: ws.iter().copied().max().unwrap_or(0),
            });
        }
        bar.finish_and_clear();
    }
    let files = vec![
        ctx.csv("memory.csv", &rows)?,
        ctx.csv("working_set.csv", &iso_rows)?,
        ctx.json(
            &ctx.parameters(&names, &structures),
            &serde_json::json!({"view": "overview", "image": image, "rows": rows, "working_sets": iso_rows}),
        )?,
    ];
    println!(
        "{:<10} {:<10} {:>11} {:>11} {:>10} {:>9} {:>14}",
        "data", "structure", "in core MB", "on disk MB", "WS max MB", "build s", "build +anon MB"
    );
    // `-` where a figure does not apply (no file) or could not be read.
    let mb_or_dash =
        |b: Option<u64>, prec: usize| b.map_or("-".to_string(), |b| format!("{:.prec$}", mb(b)));
    for r in &rows {
        println!(
            "{:<10} {:<10} {:>11.2} {:>11} {:>10.2} {:>9.3} {:>14}",
            r.data,
            r.structure,
            mb(r.in_core_bytes),
            mb_or_dash(r.disk_bytes, 2),
            mb(r.working_set_max_bytes),
            r.build_seconds,
            mb_or_dash(r.build_anon_growth_bytes, 1)
        );
    }
    ctx.done(&files);
    Ok(Outcome { rows })
}
