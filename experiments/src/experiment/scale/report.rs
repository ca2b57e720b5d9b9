//! What the scale run writes: its CSV files, the markdown table beside the paper's Table 2,
//! and the memory cgroup the run was under.

use std::path::Path;

use anyhow::{Context, Result};
use serde::Serialize;

use super::{treelet_params, Outcome, MEMORY};
use crate::experiment::overall::{PAPER_MACHINE, PAPER_TABLE_2};
use crate::experiment::{mb, Ctx};

/// The memory cgroup this process runs in, if any: its limit and peak usage (page cache
/// included), so that a run under a hard limit (`memory.limit_in_bytes`, cgroup v1, or
/// `memory.max`, v2) says so in its results.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Cgroup {
    pub path: String,
    pub limit_bytes: Option<u64>,
    pub max_usage_bytes: Option<u64>,
    /// Times the limit was hit (v1 `memory.failcnt`).
    pub failcnt: Option<u64>,
}

/// Read [`Cgroup`] from `/proc/self/cgroup` (Linux), `None` elsewhere.
pub fn cgroup() -> Option<Cgroup> {
    let text = std::fs::read_to_string("/proc/self/cgroup").ok()?;
    let read = |p: String| -> Option<u64> { std::fs::read_to_string(p).ok()?.trim().parse().ok() };
    for line in text.lines() {
        let mut parts = line.splitn(3, ':');
        let (_, controllers, path) = (parts.next()?, parts.next()?, parts.next()?);
        if controllers.split(',').any(|c| c == "memory") {
            let dir = format!("/sys/fs/cgroup/memory{path}");
            return Some(Cgroup {
                path: path.to_string(),
                limit_bytes: read(format!("{dir}/memory.limit_in_bytes")),
                max_usage_bytes: read(format!("{dir}/memory.max_usage_in_bytes")),
                failcnt: read(format!("{dir}/memory.failcnt")),
            });
        }
        if controllers.is_empty() {
            let dir = format!("/sys/fs/cgroup{path}");
            if Path::new(&format!("{dir}/memory.max")).exists() {
                return Some(Cgroup {
                    path: path.to_string(),
                    limit_bytes: read(format!("{dir}/memory.max")),
                    max_usage_bytes: read(format!("{dir}/memory.peak")),
                    failcnt: None,
                });
            }
        }
    }
    None
}

/// The markdown table: our rows beside the paper's Table 2.
pub fn markdown(ctx: &Ctx, out: &Outcome) -> String {
    let mut s = format!(
        "# scale: {}³ beside the paper's Table 2\n\n\
         Ours: {} ({} cores), {}, image {}×{}, memory budget {} MiB, `isoaccel experiment scale \
         --size {}`. Paper: {PAPER_MACHINE}, LLNL 2048×2048×1920 and the Attractor, treelets of \
         height 9. Loading is from a cold page cache until the view is complete (rendering \
         included); the working set is the bytes in core then, \"in core\" the time they took to \
         arrive, beside a plain sequential read of as many bytes of the same file, cold; fps is \
         the median of the timed frames (HQ: one shadow ray per pixel).\n\n",
        ctx.size,
        ctx.provenance.cpu,
        ctx.provenance.cores,
        ctx.provenance.date,
        ctx.image.0,
        ctx.image.1,
        ctx.args.memory.unwrap_or(MEMORY) >> 20,
        ctx.size,
    );
    s.push_str(
        "| scene | structure | first image s | loading (paper) | working set GB (paper) | \
         in core s / sequential read s | fps LQ (paper) | fps HQ (paper) | LQ ours/paper |\n\
         |---|---|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for p in &PAPER_TABLE_2 {
        for r in out
            .rows
            .iter()
            .filter(|r| r.data == p.data && r.view == p.view)
        {
            if !r.error.is_empty() {
                s.push_str(&format!(
                    "| {} | {} | failed: {} | | | | | | |\n",
                    p.scene,
                    r.structure,
                    r.error.replace('|', "/")
                ));
                continue;
            }
            s.push_str(&format!(
                "| {} | {} | {:.3} | {:.1} s ({} min) | {:.2} ({}) | {:.2} / {:.2} | {:.2} ({}) | {:.2} ({}) | {:.1}× |\n",
                p.scene,
                r.structure,
                r.first_image_seconds,
                r.loading_seconds,
                p.loading_minutes,
                r.working_set_bytes as f64 / 1e9,
                p.working_set_gb,
                r.working_set_seconds,
                r.sequential_read_seconds,
                r.fps_lq,
                p.fps_lq,
                r.fps_hq,
                p.fps_hq,
                r.fps_lq / p.fps_lq
            ));
        }
    }
    s.push_str(
        "\n| data | structure | build s | peak anonymous MB | VmHWM MB | within budget | disk GB \
         | × raw | note |\n|---|---|---:|---:|---:|---|---:|---:|---|\n",
    );
    for b in &out.builds {
        s.push_str(&format!(
            "| {} | {} | {:.1} | {:.0} | {:.0} | {} | {:.2} | {:.2} | {} |\n",
            b.data,
            b.structure,
            b.build_seconds,
            mb(b.peak_anon_bytes),
            mb(b.peak_rss_bytes),
            if b.within_budget { "yes" } else { "no" },
            b.disk_bytes as f64 / 1e9,
            b.disk_bytes as f64 / b.raw_bytes as f64,
            b.error.replace('|', "/")
        ));
    }
    s
}

pub(super) fn write(
    ctx: &Ctx,
    names: &[String],
    structures: &[String],
    memory: u64,
    out: &Outcome,
) -> Result<()> {
    let mut md = markdown(ctx, out);
    if let Some(c) = cgroup().filter(|c| c.limit_bytes.is_some_and(|l| l < 1 << 50)) {
        md.push_str(&format!(
            "\nThe run was in the memory cgroup `{}`: limit {} MiB (page cache included), \
             peak usage {} MiB, limit hit {} times.\n",
            c.path,
            c.limit_bytes.unwrap_or(0) >> 20,
            c.max_usage_bytes.unwrap_or(0) >> 20,
            c.failcnt.map_or("?".into(), |n| n.to_string())
        ));
    }
    let md_path = ctx.dir.join("scale.md");
    let files = vec![
        ctx.csv("builds.csv", &out.builds)?,
        ctx.csv("scale.csv", &out.rows)?,
        ctx.csv("levels.csv", &out.levels)?,
        ctx.csv("data.csv", &out.data)?,
        {
            structures::volume::write_atomically(&md_path, |w| {
                use std::io::Write;
                w.write_all(md.as_bytes())
            })
            .with_context(|| format!("writing {}", md_path.display()))?;
            md_path
        },
        ctx.json(
            &ctx.parameters(names, structures),
            &serde_json::json!({
                "memory_budget_bytes": memory,
                "cgroup": cgroup(),
                "treelet": {"height": treelet_params(ctx).height, "layout": treelet_params(ctx).layout.to_string()},
                "paper_table_2": {"machine": PAPER_MACHINE, "rows": PAPER_TABLE_2},
                "data": out.data,
                "builds": out.builds,
                "rows": out.rows,
                "levels": out.levels,
            }),
        )?,
    ];
    println!("{md}");
    ctx.done(&files);
    Ok(())
}
