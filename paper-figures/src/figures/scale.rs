//! The scale experiment's plot (2048³ under one memory budget, beside the paper's Table 2)
//! and its own table copied beside it (`scale/scale.csv`, `builds.csv`, `scale.json`,
//! `scale.md`).

use anyhow::Result;
use plotters::prelude::*;

use super::{
    across, matrix, plot, rows, scene_matrix, scenes, structure_legend, times, Ctx, Panel, Series,
};
use crate::draw::{self, Entry, Mark, Written};
use crate::input::{InputError, Meta};

/// The paper's Table 2 value `key` for each scene group (data, view), NaN where it has none.
fn paper_table_2(m: &Meta, groups: &[Vec<String>], key: &str) -> Result<Vec<f64>, InputError> {
    let rows = m.json["paper_table_2"]["rows"]
        .as_array()
        .ok_or_else(|| InputError::bad(&m.file, "no `paper_table_2.rows`"))?;
    Ok(groups
        .iter()
        .map(|g| {
            rows.iter()
                .find(|r| r["data"] == g[0].as_str() && r["view"] == g[1].as_str())
                .and_then(|r| r[key].as_f64())
                .unwrap_or(f64::NAN)
        })
        .collect())
}

/// The `scale` run (2048³ under one memory budget): per scene and structure the first image,
/// the working set's arrival against a sequential read, the working set, fps LQ and HQ beside
/// the paper's Table 2; per data set and structure the build's peak anonymous memory against
/// the budget. Its own `scale.md` is copied beside it.
pub fn scale(ctx: &Ctx) -> Result<Vec<Written>> {
    let e = ctx.experiment("scale");
    let t = rows(&e, "scale.csv")?;
    let b = rows(&e, "builds.csv")?;
    let m = e.meta()?;
    let structures = t.distinct("structure")?;
    let (groups, labels) = scenes(&t, &m)?;
    let scaled = |col: &str, f: f64| -> Result<Series, InputError> {
        Ok(times(scene_matrix(&t, &groups, &structures, col)?, f))
    };
    let with_paper = |mut s: Series, key: &str| {
        s.push((draw::PAPER, paper_table_2(&m, &groups, key)?));
        Ok::<_, InputError>(s)
    };
    let mut sequential = scaled("working_set_seconds", 1.0)?;
    // The sequential read of treelet's working set, one black bar per scene.
    let treelet = ["treelet".to_string()];
    let seq = scene_matrix(&t, &groups, &treelet, "sequential_read_seconds")?;
    sequential.extend(seq.into_iter().map(|(_, v)| (RGBColor(0, 0, 0), v)));
    let first = scaled("first_image_seconds", 1.0)?;
    let working_set = with_paper(scaled("working_set_bytes", 1e-9)?, "working_set_gb")?;
    let fps_lq = with_paper(scaled("fps_lq", 1.0)?, "fps_lq")?;
    let fps_hq = with_paper(scaled("fps_hq", 1.0)?, "fps_hq")?;
    let data: Vec<Vec<String>> = b.distinct("data")?.into_iter().map(|d| vec![d]).collect();
    let data_groups: Vec<String> = data.iter().map(|g| m.data_label(&g[0])).collect();
    let build_structures = b.distinct("structure")?;
    let builds = times(
        matrix(&b, &["data"], &data, &build_structures, "peak_anon_bytes")?,
        1e-6,
    );
    let budget = b
        .numbers("budget_bytes")?
        .first()
        .copied()
        .unwrap_or(f64::NAN);
    let build_caption = format!(
        "build: peak anonymous memory (budget {:.0} MB)",
        budget * 1e-6
    );
    let panels = [
        Panel::bars("time to the first image (cold)", "seconds", &labels, &first),
        Panel::bars(
            "working set in core (black: treelet's as a sequential read)",
            "seconds",
            &labels,
            &sequential,
        ),
        Panel::bars(
            "working set (grey: the paper's)",
            "GB",
            &labels,
            &working_set,
        ),
        Panel::bars(
            "frames per second, LQ (grey: the paper's)",
            "fps",
            &labels,
            &fps_lq,
        ),
        Panel::bars(
            "frames per second, HQ (grey: the paper's)",
            "fps",
            &labels,
            &fps_hq,
        ),
        Panel::bars(&build_caption, "MB", &data_groups, &builds),
    ];
    let title = format!(
        "Scale (paper Table 2 at 2048³ on one machine) — {}",
        across(&m, &t)?
    );
    let mut entries = structure_legend(&structures, Mark::Box);
    entries.push(Entry {
        label: "paper (2007)".into(),
        colour: draw::PAPER,
        mark: Mark::Box,
    });
    let mut out = plot(
        ctx,
        &m,
        "scale",
        ((1500, 960), (2, 3)),
        &title,
        &entries,
        &panels,
    )?;
    let md_file = e.file("scale.md")?;
    let md = std::fs::read(&md_file).map_err(|err| InputError::bad(&md_file, err.to_string()))?;
    out.push(ctx.write("scale.md", &md)?);
    Ok(out)
}
