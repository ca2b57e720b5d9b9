//! Contact sheets of the images the experiments wrote: traversal's images and heat maps of
//! every structure side by side, loading's levels of detail and wald's missing data filling
//! in, and overall's scenes in LQ and HQ (paper Figures 1 and 4).

use anyhow::Result;

use super::{each, overview, per_data, rows, scene_matrix, scenes, slug, Ctx};
use crate::draw::{self, Tile, Written};
use crate::input::{InputError, Meta, Table};

/// The rendered image and the per-pixel cost heat maps (nodes, cells) of every structure side
/// by side, one sheet per data set and view (traversal's images).
pub fn heatmaps(ctx: &Ctx) -> Result<Vec<Written>> {
    let (e, t, m) = ctx.open("traversal", "traversal.csv")?;
    let structures = t.distinct("structure")?;
    let (groups, _) = scenes(&t, &m)?;
    let nodes = scene_matrix(&t, &groups, &structures, "nodes_per_ray")?;
    let cells = scene_matrix(&t, &groups, &structures, "cells_per_ray")?;
    let mut out = Vec::new();
    for (gi, g) in groups.iter().enumerate() {
        let (data, view) = (&g[0], &g[1]);
        let mut tiles = Vec::new();
        for (kind, per_ray) in [
            ("", None),
            ("-nodes", Some(&nodes)),
            ("-cells", Some(&cells)),
        ] {
            for (si, s) in structures.iter().enumerate() {
                let image = e.image(&format!("{data}-{s}-{view}{kind}.png"))?;
                let label = match per_ray {
                    None => s.clone(),
                    Some(mx) => format!("{s}: {} per ray", draw::fmt_num(mx[si].1[gi])),
                };
                tiles.push(Tile { image, label });
            }
        }
        let title = format!(
            "Image and per-pixel cost of every structure — {} {view}",
            m.data_label(data)
        );
        let sub = format!(
            "{} · heat maps black = 0, each scaled to its own maximum",
            m.machine()
        );
        out.push(draw::sheet(
            &ctx.out,
            &format!("heatmaps-{}-{view}", slug(data)),
            &title,
            &sub,
            &tiles,
            structures.len(),
            &["image".into(), "nodes".into(), "cells".into()],
        )?);
    }
    Ok(out)
}

/// A sheet of frames one after the other, four to a row, under `title` and the machine line.
fn frames_sheet(
    ctx: &Ctx,
    m: &Meta,
    name: &str,
    title: &str,
    tiles: &[Tile],
) -> Result<Vec<Written>> {
    let cols = tiles.len().min(4);
    let sheet = draw::sheet(&ctx.out, name, title, &m.machine(), tiles, cols, &[])?;
    Ok(vec![sheet])
}

/// A contact sheet of the frames of `structure` that the loading experiment wrote as images.
fn frame_sheet(
    ctx: &Ctx,
    structure: &str,
    name: &str,
    what: &str,
    label: impl Fn(&Table, usize) -> Result<String, InputError>,
) -> Result<Vec<Written>> {
    let (e, frames, m) = ctx.open("loading", "frames.csv")?;
    let out = per_data(&frames, |data, f| {
        let f = f.filter("structure", structure)?;
        let images = f.strings("image")?;
        let mut tiles = Vec::new();
        for (i, img) in images.iter().enumerate() {
            if img.is_empty() {
                continue;
            }
            tiles.push(Tile {
                image: e.image(img)?,
                label: label(&f, i)?,
            });
        }
        if tiles.is_empty() {
            return Ok(Vec::new());
        }
        let title = format!("{what} — {}", overview(&m, data));
        frames_sheet(ctx, &m, &format!("{name}-{}", slug(data)), &title, &tiles)
    })?;
    if out.is_empty() {
        return Err(InputError::bad(
            &frames.file,
            format!("no frame images of `{structure}` (an older results folder, or {structure} not run)"),
        )
        .into());
    }
    Ok(out)
}

/// Paper Figure 1: the loaded view at each level of detail on its own, coarse to fine, with
/// the time each level became usable (loading: lod_images.csv, levels.csv).
pub fn lod_sequence(ctx: &Ctx) -> Result<Vec<Written>> {
    let e = ctx.experiment("loading");
    let lods = rows(&e, "lod_images.csv")?;
    let levels = e.table("levels.csv")?;
    let m = e.meta()?;
    per_data(&lods, |data, d| {
        let lv = levels.filter("data", data)?;
        each(&d, "structure", |structure, t| {
            let l = lv.filter("structure", structure)?;
            let (usable_n, usable_t) = (l.numbers("levels_loaded")?, l.numbers("seconds")?);
            let (used, all, hits) = (
                t.numbers("levels_used")?,
                t.numbers("lod_levels")?,
                t.numbers("hits")?,
            );
            let images = t.strings("image")?;
            let mut tiles = Vec::new();
            for i in 0..images.len() {
                let when = usable_n
                    .iter()
                    .position(|&n| n == used[i])
                    .map_or(String::new(), |k| {
                        format!(" · usable at {:.3} s", usable_t[k])
                    });
                tiles.push(Tile {
                    image: e.image(&images[i])?,
                    label: format!(
                        "{} of {} levels{when} · {} hits",
                        used[i],
                        all[i],
                        draw::fmt_num(hits[i])
                    ),
                });
            }
            let title = format!(
                "{structure}: the view at each level of detail, coarse to fine (paper Figure 1) \
                 — {}",
                overview(&m, data)
            );
            let name = if structure == "treelet" {
                format!("lod-sequence-{}", slug(data))
            } else {
                format!("lod-sequence-{}-{}", slug(structure), slug(data))
            };
            frames_sheet(ctx, &m, &name, &title, &tiles)
        })
    })
}

/// wald's missing data (red pixels) filling in, round by round.
pub fn wald_missing(ctx: &Ctx) -> Result<Vec<Written>> {
    frame_sheet(
        ctx,
        "wald",
        "wald-missing",
        "wald: missing data (red) filling in round by round",
        |t, i| {
            let (r, s, miss) = (
                t.numbers("round")?[i],
                t.numbers("seconds")?[i],
                t.numbers("missing_pixels")?[i],
            );
            Ok(format!("round {r} · {s:.3} s · {miss} red"))
        },
    )
}

/// Paper Figure 4: the scenes of `overall` in LQ and in HQ with soft shadows.
pub fn hq_images(ctx: &Ctx) -> Result<Vec<Written>> {
    let (e, t, m) = ctx.open("overall", "overall.csv")?;
    let structures = t.distinct("structure")?;
    let imaged = if structures.iter().any(|s| s == "treelet") {
        "treelet".to_string()
    } else {
        structures[0].clone()
    };
    let (groups, _) = scenes(&t, &m)?;
    let mut tiles = Vec::new();
    for (kind, what) in [("", "LQ"), ("-hq", "HQ")] {
        for g in &groups {
            let (data, view) = (&g[0], &g[1]);
            tiles.push(Tile {
                image: e.image(&format!("{data}-{imaged}-{view}{kind}.png"))?,
                label: format!("{} {view} · {what}", m.data_label(data)),
            });
        }
    }
    let title = format!(
        "LQ and HQ with soft shadows (paper Figure 4) — {imaged}, {}×{}",
        m.image.0, m.image.1
    );
    let sub = format!(
        "{} · HQ: Phong, 16 frames of area-light shadows averaged",
        m.machine()
    );
    Ok(vec![draw::sheet(
        &ctx.out,
        "figure4-hq",
        &title,
        &sub,
        &tiles,
        groups.len(),
        &["LQ".into(), "HQ".into()],
    )?])
}
