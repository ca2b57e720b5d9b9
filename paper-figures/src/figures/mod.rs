//! The figures, one function each, from the experiments' files (see the crate docs for the
//! list), one file per experiment: [`traversal`], [`loading`], [`memory`], [`treelet_height`],
//! [`overall`], [`scale`], and [`images`] for the contact sheets of their images. Each returns
//! the files it wrote, or an error: an [`InputError`] when its inputs are missing or unusable
//! (the figure is skipped), anything else when writing failed.
//!
//! What the figures share is here: reading a table that must have rows, one data set at a
//! time ([`per_data`]), a value per structure and scene ([`matrix`]), titles and legends, and
//! drawing a plot of panels under a title and a legend ([`plot`]).

mod images;
mod interactive;
mod loading;
mod memory;
mod overall;
mod scale;
mod traversal;
mod treelet_height;

use std::path::PathBuf;

use anyhow::Result;
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::draw::{self, colour, header, legend, Bars, Entry, Line, Lines, Mark, Written};
use crate::figure;
use crate::input::{Experiment, InputError, Meta, Table};

pub use images::{heatmaps, hq_images, lod_sequence, wald_missing};
pub use interactive::interactive;
pub use loading::{loading_bytes, loading_error};
pub use memory::{memory_footprint, memory_working_set};
pub use overall::overall;
pub use scale::scale;
pub use traversal::{traversal_cost, traversal_rays};
pub use treelet_height::treelet_height;

/// Where the results are and where the figures go.
pub struct Ctx {
    pub results: PathBuf,
    pub out: PathBuf,
}

impl Ctx {
    fn experiment(&self, name: &'static str) -> Experiment {
        Experiment::new(&self.results, name)
    }

    /// Experiment `name`'s folder, its table `file` (which must have rows) and its JSON file.
    fn open(&self, name: &'static str, file: &str) -> Result<(Experiment, Table, Meta)> {
        let e = self.experiment(name);
        let t = rows(&e, file)?;
        let m = e.meta()?;
        Ok((e, t, m))
    }

    /// `OUT/name` holding `bytes` (a Markdown table beside the plots).
    fn write(&self, name: &str, bytes: &[u8]) -> Result<Written> {
        let path = self.out.join(name);
        draw::write_atomic(&path, bytes)?;
        Ok(Written { path, size: None })
    }
}

/// A table that must have rows.
fn rows(e: &Experiment, file: &str) -> Result<Table, InputError> {
    let t = e.table(file)?;
    if t.is_empty() {
        return Err(InputError::bad(&t.file, "no rows"));
    }
    Ok(t)
}

/// A file-name-safe form of a data set's name.
fn slug(s: &str) -> String {
    s.chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '-' })
        .collect()
}

/// For each distinct value of column `col` of `t` (in the order it first appears): `draw` of
/// the value and the rows holding it; the files written by all of them.
fn each(
    t: &Table,
    col: &str,
    mut draw: impl FnMut(&str, Table) -> Result<Vec<Written>>,
) -> Result<Vec<Written>> {
    let mut out = Vec::new();
    for value in t.distinct(col)? {
        let rows = t.filter(col, &value)?;
        out.extend(draw(&value, rows)?);
    }
    Ok(out)
}

/// The figures drawn once per data set: `draw` of each data set of `t` and its rows.
fn per_data(
    t: &Table,
    draw: impl FnMut(&str, Table) -> Result<Vec<Written>>,
) -> Result<Vec<Written>> {
    each(t, "data", draw)
}

/// Bars per structure: a colour and a value per group.
type Series = Vec<(RGBColor, Vec<f64>)>;

/// The value of column `col` for each structure (in `structures`' order) and each group, a
/// group being the rows whose `keys` columns equal the group's values.
fn matrix(
    t: &Table,
    keys: &[&str],
    groups: &[Vec<String>],
    structures: &[String],
    col: &str,
) -> Result<Series, InputError> {
    let key_cols: Vec<Vec<String>> = keys
        .iter()
        .map(|k| t.strings(k))
        .collect::<Result<_, _>>()?;
    let st = t.strings("structure")?;
    let v = t.numbers(col)?;
    Ok(structures
        .iter()
        .map(|s| {
            let values = groups
                .iter()
                .map(|g| {
                    (0..v.len())
                        .find(|&i| &st[i] == s && key_cols.iter().zip(g).all(|(c, k)| &c[i] == k))
                        .map_or(f64::NAN, |i| v[i])
                })
                .collect();
            (colour(s), values)
        })
        .collect())
}

/// [`matrix`] over the scenes of [`scenes`] (data, view).
fn scene_matrix(
    t: &Table,
    groups: &[Vec<String>],
    structures: &[String],
    col: &str,
) -> Result<Series, InputError> {
    matrix(t, &["data", "view"], groups, structures, col)
}

/// For each structure, the columns `cols` of its first row (NaN where it has none), each
/// value mapped by `f`.
fn columns(
    t: &Table,
    structures: &[String],
    cols: &[&str],
    f: impl Fn(f64) -> f64,
) -> Result<Series, InputError> {
    let st = t.strings("structure")?;
    let values: Vec<Vec<f64>> = t.number_columns(cols)?;
    Ok(structures
        .iter()
        .map(|s| {
            let i = st.iter().position(|x| x == s);
            let row = values.iter().map(|c| i.map_or(f64::NAN, |i| f(c[i])));
            (colour(s), row.collect())
        })
        .collect())
}

/// `series` with every value multiplied by `f` (units: bytes to MB, ...).
fn times(mut series: Series, f: f64) -> Series {
    for (_, v) in &mut series {
        v.iter_mut().for_each(|x| *x *= f);
    }
    series
}

/// The line of `structure`'s rows of `t`: column `x` against column `y`, each y mapped by
/// `f`; drawn plain, without dots.
fn line(
    t: &Table,
    structure: &str,
    (x, y): (&str, &str),
    f: impl Fn(f64) -> f64,
) -> Result<Line, InputError> {
    let t = t.filter("structure", structure)?;
    let points = t
        .numbers(x)?
        .into_iter()
        .zip(t.numbers(y)?)
        .map(|(x, y)| (x, f(y)))
        .collect();
    Ok(Line {
        colour: colour(structure),
        points,
        mark: Mark::Line,
        dots: false,
    })
}

/// The distinct (data, view) pairs of a table, in order, and their labels.
fn scenes(t: &Table, m: &Meta) -> Result<(Vec<Vec<String>>, Vec<String>), InputError> {
    let d = t.strings("data")?;
    let v = t.strings("view")?;
    let mut groups: Vec<Vec<String>> = Vec::new();
    for (a, b) in d.iter().zip(&v) {
        let g = vec![a.clone(), b.clone()];
        if !groups.contains(&g) {
            groups.push(g);
        }
    }
    let labels = groups
        .iter()
        .map(|g| format!("{}\n{}", m.data_label(&g[0]), g[1]))
        .collect();
    Ok((groups, labels))
}

/// The end of a title over every data set of `t`: `rm 64³, attractor 64³, 640×480`.
fn across(m: &Meta, t: &Table) -> Result<String, InputError> {
    let labels: Vec<String> = t
        .distinct("data")?
        .iter()
        .map(|d| m.data_label(d))
        .collect();
    Ok(format!(
        "{}, {}×{}",
        labels.join(", "),
        m.image.0,
        m.image.1
    ))
}

/// The end of a title over one data set's overview: `rm 64³, overview 640×480`.
fn overview(m: &Meta, data: &str) -> String {
    format!(
        "{}, overview {}×{}",
        m.data_label(data),
        m.image.0,
        m.image.1
    )
}

/// A legend entry per structure, all drawn as `mark`.
fn structure_legend(structures: &[String], mark: Mark) -> Vec<Entry> {
    structures
        .iter()
        .map(|s| Entry::structure(s, mark))
        .collect()
}

/// One panel of a plot.
enum Panel<'a> {
    Bars(Bars<'a>),
    Lines(Lines<'a>),
    Height(&'a treelet_height::HeightPanel),
}

impl<'a> Panel<'a> {
    /// Bars on a value axis that goes logarithmic when the values span decades.
    fn bars(
        caption: &'a str,
        y_label: &'a str,
        groups: &'a [String],
        series: &'a [(RGBColor, Vec<f64>)],
    ) -> Panel<'a> {
        Panel::Bars(Bars {
            caption,
            y_label,
            groups,
            series,
            log: None,
        })
    }

    /// Lines on linear axes, y from zero.
    fn lines(caption: &'a str, x_label: &'a str, y_label: &'a str, lines: &'a [Line]) -> Panel<'a> {
        Panel::Lines(Lines {
            caption,
            x_label,
            y_label,
            lines,
            log_y: Some(false),
            y_from_zero: true,
        })
    }

    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<()> {
        match self {
            Panel::Bars(b) => draw::bars(area, b),
            Panel::Lines(l) => draw::lines(area, l),
            Panel::Height(p) => treelet_height::height_panel(area, p),
        }
    }
}

/// A plot's size in pixels and its grid of panels (rows, columns; filled row by row).
type Layout = ((u32, u32), (usize, usize));

/// Six panels, 2 by 3.
const WIDE: Layout = ((1500, 900), (2, 3));

/// A plot of bar panels over the scenes of a table (data, view): its name, size, title and
/// grid, and per panel `(column, caption, unit, factor)`: every structure's value of the
/// column per scene, times the factor.
struct ScenePlot<'a> {
    name: &'a str,
    layout: Layout,
    title: String,
    panels: &'a [(&'a str, &'a str, &'a str, f64)],
}

/// Draw `p` from the rows of `t`, with a legend of its structures.
fn scene_plot(ctx: &Ctx, t: &Table, m: &Meta, p: &ScenePlot<'_>) -> Result<Vec<Written>> {
    let structures = t.distinct("structure")?;
    let (groups, labels) = scenes(t, m)?;
    let series: Vec<Series> = p
        .panels
        .iter()
        .map(|(c, _, _, f)| Ok(times(scene_matrix(t, &groups, &structures, c)?, *f)))
        .collect::<Result<_, InputError>>()?;
    let panels: Vec<Panel> = p
        .panels
        .iter()
        .zip(&series)
        .map(|((_, caption, unit, _), s)| Panel::bars(caption, unit, &labels, s))
        .collect();
    let entries = structure_legend(&structures, Mark::Box);
    plot(ctx, m, p.name, p.layout, &p.title, &entries, &panels)
}

/// A plot drawn as `OUT/NAME.svg` and `OUT/NAME.png`: the title with the machine line under
/// it, a legend, and the panels on the layout's grid.
fn plot(
    ctx: &Ctx,
    m: &Meta,
    name: &str,
    (size, grid): Layout,
    title: &str,
    entries: &[Entry],
    panels: &[Panel<'_>],
) -> Result<Vec<Written>> {
    let machine = m.machine();
    figure!(&ctx.out, name, size, |root| {
        let area = header(&root, title, &machine)?;
        let area = legend(&area, entries)?;
        for (cell, panel) in area.split_evenly(grid).iter().zip(panels) {
            panel.draw(cell)?;
        }
        Ok(())
    })
}
