//! `isoaccel load`: a treelet file's working set loaded from a cold page cache, timed against
//! a plain sequential read of as many bytes of the same file.

use std::path::PathBuf;
use std::time::Instant;
use structures::accel::Tracing;

use anyhow::{bail, Result};
use harness::provenance::Provenance;
use serde::Serialize;
use structures::accel::Accelerator;

use super::shared::query_of;
use crate::io::{ensure_parent, sequential_read, write_json};
use crate::registry;
use crate::LoadArgs;

#[derive(Serialize)]
struct LoadSummary {
    provenance: Provenance,
    file: PathBuf,
    isos: Vec<f32>,
    cold: bool,
    levels: usize,
    /// Treelets needed per level, top first.
    treelets: Vec<u64>,
    /// Seconds from `prepare` until each level was complete.
    level_seconds: Vec<Option<f64>>,
    working_set_pages: u64,
    working_set_bytes: u64,
    reads: u64,
    bytes_read: u64,
    load_seconds: f64,
    sequential_read_seconds: f64,
    ratio_to_sequential: f64,
    file_bytes: u64,
}

pub fn load(a: LoadArgs) -> Result<()> {
    use structures::treelet::{self, Treelet, TreeletOptions};
    let query = query_of(&a.isos.iso)?;
    if !a.volume.exists() {
        bail!("{}: no such file", a.volume.display());
    }
    if !treelet::is_treelet_file(&a.volume) {
        bail!(
            "{}: not a treelet file; write one with `isoaccel build treelet --volume VOLUME \
             --out FILE`",
            a.volume.display()
        );
    }
    let header = treelet::layout::read_header(&a.volume)?;
    let provenance = Provenance::collect();
    let options = TreeletOptions::default();
    let cold = !a.warm;
    macro_rules! run {
        ($t:ty) => {{
            if cold {
                registry::drop_from_cache(&a.volume)?;
            }
            let mut t = Treelet::<$t>::open(&a.volume, options)?;
            let start = Instant::now();
            t.prepare(&query)?;
            let done = t.wait_complete(std::time::Duration::from_secs(24 * 3600));
            let seconds = start.elapsed().as_secs_f64();
            let report = t.load_report();
            if !done {
                bail!(
                    "{}: loading stopped: {}",
                    a.volume.display(),
                    report.error.unwrap_or_else(|| "unknown reason".into())
                );
            }
            if let Some(path) = &a.trace {
                ensure_parent(path)?;
                t.io_trace()
                    .expect("treelet traces its reads")
                    .write_csv(path)?;
            }
            (report, t.io_stats(), seconds)
        }};
    }
    let (report, io, load_seconds) = match header.geometry.voxel {
        structures::VoxelType::U8 => run!(u8),
        structures::VoxelType::U16 => run!(u16),
        structures::VoxelType::F32 => run!(f32),
    };
    if cold {
        registry::drop_from_cache(&a.volume)?;
    }
    let sequential = sequential_read(&a.volume, header.geometry.data_offset, report.bytes)?;
    let summary = LoadSummary {
        provenance,
        file: a.volume.clone(),
        isos: query.isos().to_vec(),
        cold,
        levels: header.geometry.levels.len(),
        treelets: report.treelets.clone(),
        level_seconds: report.level_seconds.clone(),
        working_set_pages: report.pages,
        working_set_bytes: report.bytes,
        reads: io.reads,
        bytes_read: io.bytes_read,
        load_seconds,
        sequential_read_seconds: sequential,
        ratio_to_sequential: load_seconds / sequential.max(1e-9),
        file_bytes: header.geometry.file_len,
    };
    let levels: Vec<String> = summary
        .level_seconds
        .iter()
        .map(|s| s.map_or("-".into(), |s| format!("{s:.3}")))
        .collect();
    let treelets: Vec<String> = summary.treelets.iter().map(|n| n.to_string()).collect();
    println!(
        "{}: iso {:?}, {} page cache: working set {} treelets ({}), {} pages, {:.1} MB \
         ({:.1} % of the file)",
        a.volume.display(),
        summary.isos,
        if cold { "cold" } else { "warm" },
        summary.treelets.iter().sum::<u64>(),
        treelets.join(" / "),
        summary.working_set_pages,
        summary.working_set_bytes as f64 / 1e6,
        100.0 * summary.working_set_bytes as f64 / summary.file_bytes as f64
    );
    println!(
        "  loaded in {:.3} s ({} reads, {:.1} MB); levels complete at {} s",
        load_seconds,
        summary.reads,
        summary.bytes_read as f64 / 1e6,
        levels.join(" / ")
    );
    println!(
        "  a sequential read of {:.1} MB of the same file: {:.3} s; loading / sequential = {:.2}",
        summary.working_set_bytes as f64 / 1e6,
        sequential,
        summary.ratio_to_sequential
    );
    if let Some(out) = &a.out {
        ensure_parent(out)?;
        write_json(out, &summary)?;
        println!("  → {}", out.display());
    }
    Ok(())
}
