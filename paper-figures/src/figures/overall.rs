//! The overall experiment's plot: paper Table 2 for every structure and scene, and its
//! Markdown table beside the paper's (`overall/overall.csv`, `overall.json`). Its images
//! (paper Figure 4) are drawn in [`super::images`].

use anyhow::Result;

use super::{across, scene_plot, Ctx, ScenePlot};
use crate::draw::Written;

/// Paper Table 2 for every structure as plots and a Markdown table (overall).
pub fn overall(ctx: &Ctx) -> Result<Vec<Written>> {
    let (_, t, m) = ctx.open("overall", "overall.csv")?;
    let p = ScenePlot {
        name: "overall",
        layout: ((1300, 960), (2, 2)),
        title: format!("Overall (paper Table 2) — {}", across(&m, &t)?),
        panels: &[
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
        ],
    };
    let mut out = scene_plot(ctx, &t, &m, &p)?;
    let md = crate::tables::overall(&m, &t)?;
    out.push(ctx.write("overall.md", md.as_bytes())?);
    Ok(out)
}
