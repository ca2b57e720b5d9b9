//! The memory experiment's plots, per data set: the working set against the iso-value, and
//! each structure's footprint in core and on disk (`memory/working_set.csv`, `memory.csv`).

use anyhow::Result;

use super::{columns, line, per_data, plot, slug, structure_legend, Ctx, Panel};
use crate::draw::{self, Bars, Line, Lines, Mark, Written};
use crate::input::InputError;

/// Working set against iso-value (memory: working_set.csv).
pub fn memory_working_set(ctx: &Ctx) -> Result<Vec<Written>> {
    let (_, ws, m) = ctx.open("memory", "working_set.csv")?;
    per_data(&ws, |data, w| {
        let structures = w.distinct("structure")?;
        let l: Vec<Line> = structures
            .iter()
            .map(|s| {
                let mut l = line(&w, s, ("iso", "working_set_bytes"), |b| b / 1e6)?;
                l.points.sort_by(|a, b| a.0.total_cmp(&b.0));
                l.dots = true;
                Ok(l)
            })
            .collect::<Result<_, InputError>>()?;
        let title = format!(
            "Working set against iso-value — {}, overview",
            m.data_label(data)
        );
        let panel = Panel::Lines(Lines {
            caption: "bytes in core once the overview is complete (cold start per iso-value)",
            x_label: "iso-value",
            y_label: "working set (MB)",
            lines: &l,
            log_y: None,
            y_from_zero: true,
        });
        let name = format!("memory-working-set-{}", slug(data));
        let entries = structure_legend(&structures, Mark::Line);
        plot(
            ctx,
            &m,
            &name,
            ((1000, 640), (1, 1)),
            &title,
            &entries,
            &[panel],
        )
    })
}

/// Memory and disk footprint per structure (memory: memory.csv).
pub fn memory_footprint(ctx: &Ctx) -> Result<Vec<Written>> {
    let (_, mem, m) = ctx.open("memory", "memory.csv")?;
    per_data(&mem, |data, t| {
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
        let cols: Vec<&str> = groups.iter().map(|g| g.0).collect();
        let series = columns(&t, &structures, &cols, |b| b / 1e6)?;
        let (lo, hi) = series
            .iter()
            .flat_map(|s| s.1.iter().copied())
            .filter(|v| v.is_finite() && *v > 0.0)
            .fold((f64::INFINITY, 0.0f64), |(a, b), v| (a.min(v), b.max(v)));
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
        let panel = Panel::Bars(Bars {
            caption: &caption,
            y_label: "MB",
            groups: &labels,
            series: &series,
            log: Some(hi / lo > 10.0),
        });
        let name = format!("memory-footprint-{}", slug(data));
        let entries = structure_legend(&structures, Mark::Box);
        let title = format!("Memory and disk footprint — {}", m.data_label(data));
        plot(
            ctx,
            &m,
            &name,
            ((1100, 660), (1, 1)),
            &title,
            &entries,
            &[panel],
        )
    })
}
