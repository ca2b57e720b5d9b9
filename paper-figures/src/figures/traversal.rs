//! The traversal experiment's plots: rays per second and the cost per ray behind them, for
//! every structure, data set and view (`traversal/traversal.csv`). Its images are drawn as
//! contact sheets in [`super::images`].

use anyhow::Result;

use super::{across, scene_plot, Ctx, Layout, ScenePlot};
use crate::draw::Written;

/// The traversal plot `name` of `panels` (see [`ScenePlot`]) under `what`.
fn traversal_plot(
    ctx: &Ctx,
    name: &str,
    layout: Layout,
    what: &str,
    panels: &[(&str, &str, &str, f64)],
) -> Result<Vec<Written>> {
    let (_, t, m) = ctx.open("traversal", "traversal.csv")?;
    let title = format!("{what} — {} images", across(&m, &t)?);
    let p = ScenePlot {
        name,
        layout,
        title,
        panels,
    };
    scene_plot(ctx, &t, &m, &p)
}

/// Rays/s of every structure, data set and view, LQ and HQ (traversal.csv).
pub fn traversal_rays(ctx: &Ctx) -> Result<Vec<Written>> {
    traversal_plot(
        ctx,
        "traversal-rays",
        ((1300, 620), (1, 2)),
        "Rays per second",
        &[
            (
                "lq_rays_per_second",
                "LQ: primary rays (median frame, no counters)",
                "rays/s",
                1.0,
            ),
            (
                "hq_rays_per_second",
                "HQ: primary + shadow rays",
                "rays/s",
                1.0,
            ),
        ],
    )
}

/// Cost per ray: nodes, leaves, cells, MMU requests (traversal.csv, the counted frame).
pub fn traversal_cost(ctx: &Ctx) -> Result<Vec<Written>> {
    traversal_plot(
        ctx,
        "traversal-cost",
        ((1300, 960), (2, 2)),
        "Cost per ray (LQ primary rays)",
        &[
            (
                "nodes_per_ray",
                "nodes visited per ray (kd-tree, macrocell, BVH, octree)",
                "nodes/ray",
                1.0,
            ),
            (
                "leaves_per_ray",
                "leaves visited per ray",
                "leaves/ray",
                1.0,
            ),
            (
                "cells_per_ray",
                "cells intersected per ray",
                "cells/ray",
                1.0,
            ),
            (
                "mmu_requests_per_ray",
                "MMU / page requests per ray (out of core)",
                "requests/ray",
                1.0,
            ),
        ],
    )
}
