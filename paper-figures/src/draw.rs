//! Drawing: the palette (one colour per structure, everywhere), the embedded font, titles and
//! legends, grouped bars and line panels over any plotters backend, contact sheets of images,
//! and writing files under a temporary name before renaming them into place.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use anyhow::{anyhow, Context, Result};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// The font family every figure uses: DejaVu Sans (embedded through the `dejavu` crate and
/// registered with plotters' `ab_glyph` text renderer under this name, so no system font is
/// needed).
pub const FONT: &str = "sans-serif";

/// Register the embedded font (once; every drawing function calls it first).
pub fn register_fonts() -> Result<()> {
    static DONE: OnceLock<std::result::Result<(), String>> = OnceLock::new();
    DONE.get_or_init(|| {
        let r = plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular())
            .and_then(|()| {
                plotters::style::register_font(FONT, FontStyle::Bold, dejavu::sans::bold())
            });
        r.map_err(|_| "the embedded DejaVu Sans font does not parse".to_string())
    })
    .clone()
    .map_err(|e| anyhow!(e))
}

/// The colour of a structure, the same in every plot (Okabe–Ito colours, which stay apart
/// for colour-blind readers); a structure not listed gets one of the rest by its name.
pub fn colour(structure: &str) -> RGBColor {
    match structure {
        "reference" => RGBColor(120, 120, 120),
        "kdtree" => RGBColor(0, 114, 178),
        "wald" => RGBColor(230, 159, 0),
        "treelet" => RGBColor(213, 94, 0),
        "grid" => RGBColor(0, 158, 115),
        "octree" => RGBColor(204, 121, 167),
        "bvh" => RGBColor(86, 180, 233),
        other => {
            const REST: [RGBColor; 4] = [
                RGBColor(0, 0, 0),
                RGBColor(240, 228, 66),
                RGBColor(140, 86, 75),
                RGBColor(100, 60, 160),
            ];
            let h = other
                .bytes()
                .fold(0usize, |h, b| h.wrapping_mul(31).wrapping_add(b as usize));
            REST[h % REST.len()]
        }
    }
}

/// The colour of the paper's numbers beside ours.
pub const PAPER: RGBColor = RGBColor(90, 90, 90);

/// A file written, and for PNG images their size.
#[derive(Clone, Debug)]
pub struct Written {
    pub path: PathBuf,
    pub size: Option<(u32, u32)>,
}

/// Write `bytes` to `path.tmp-PID`, then rename it to `path`.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let mut tmp = path.as_os_str().to_os_string();
    tmp.push(format!(".tmp-{}", std::process::id()));
    let tmp = PathBuf::from(tmp);
    let r = std::fs::write(&tmp, bytes).and_then(|()| std::fs::rename(&tmp, path));
    if r.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    r.with_context(|| format!("writing {}", path.display()))
}

/// An RGB buffer as PNG, written atomically.
pub fn write_png(path: &Path, buf: Vec<u8>, (w, h): (u32, u32)) -> Result<Written> {
    let img = image::RgbImage::from_raw(w, h, buf)
        .ok_or_else(|| anyhow!("{}: image buffer of the wrong size", path.display()))?;
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )
    .with_context(|| format!("encoding {}", path.display()))?;
    write_atomic(path, &bytes)?;
    Ok(Written {
        path: path.to_path_buf(),
        size: Some((w, h)),
    })
}

/// A plot drawn twice, to `OUT/NAME.svg` and `OUT/NAME.png`: `figure!(out, name, (w, h),
/// |root| { ...; Ok(()) })`, the body an expression of type `anyhow::Result<()>` that draws on
/// `root` (a `DrawingArea` of either backend). Evaluates to `Result<Vec<Written>>`.
#[macro_export]
macro_rules! figure {
    ($out:expr, $name:expr, $size:expr, |$root:ident| $body:expr) => {{
        let size: (u32, u32) = $size;
        let name: &str = $name;
        let out: &std::path::Path = $out;
        let draw = || -> anyhow::Result<Vec<$crate::draw::Written>> {
            $crate::draw::register_fonts()?;
            let mut svg = String::new();
            {
                let $root =
                    plotters::prelude::SVGBackend::with_string(&mut svg, size).into_drawing_area();
                let r: anyhow::Result<()> = $body;
                r?;
                $root.present().map_err($crate::draw::pe)?;
            }
            let mut buf = vec![0u8; size.0 as usize * size.1 as usize * 3];
            {
                let $root = plotters::prelude::BitMapBackend::with_buffer(&mut buf, size)
                    .into_drawing_area();
                let r: anyhow::Result<()> = $body;
                r?;
                $root.present().map_err($crate::draw::pe)?;
            }
            let svg_path = out.join(format!("{name}.svg"));
            $crate::draw::write_atomic(&svg_path, svg.as_bytes())?;
            let png = $crate::draw::write_png(&out.join(format!("{name}.png")), buf, size)?;
            Ok(vec![
                $crate::draw::Written {
                    path: svg_path,
                    size: None,
                },
                png,
            ])
        };
        draw()
    }};
}

/// A drawing error as `anyhow`.
pub fn pe<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow!("drawing: {e}")
}

fn text_style(size: u32, colour: RGBColor, pos: Pos) -> TextStyle<'static> {
    TextStyle {
        font: (FONT, size).into_font(),
        color: colour.to_backend_color(),
        pos,
    }
}

/// Fill `root` white, draw a title and the machine line under it; the area below.
pub fn header<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    subtitle: &str,
) -> Result<DrawingArea<DB, Shift>> {
    root.fill(&WHITE).map_err(pe)?;
    titles(root, title, subtitle)?;
    Ok(root.split_vertically(60).1)
}

/// The title (bold) and the machine line under it, centred at the top of `root`.
fn titles<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    subtitle: &str,
) -> Result<()> {
    let (w, _) = root.dim_in_pixel();
    let top = Pos::new(HPos::Center, VPos::Top);
    let bold = TextStyle::from((FONT, 22).into_font().style(FontStyle::Bold))
        .color(&BLACK)
        .pos(top);
    root.draw(&Text::new(title.to_string(), (w as i32 / 2, 8), bold))
        .map_err(pe)?;
    root.draw(&Text::new(
        subtitle.to_string(),
        (w as i32 / 2, 36),
        text_style(14, RGBColor(80, 80, 80), top),
    ))
    .map_err(pe)?;
    Ok(())
}

/// How a legend entry is drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mark {
    Box,
    Line,
    Dashed,
    Dot,
    /// A line holding each value until the next point (in plots; a line in legends).
    Step,
}

/// One legend entry.
#[derive(Clone, Debug)]
pub struct Entry {
    pub label: String,
    pub colour: RGBColor,
    pub mark: Mark,
}

impl Entry {
    pub fn structure(name: &str, mark: Mark) -> Entry {
        Entry {
            label: name.to_string(),
            colour: colour(name),
            mark,
        }
    }
}

/// A row of legend entries across the top of `area`; the area below.
pub fn legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[Entry],
) -> Result<DrawingArea<DB, Shift>> {
    let (w, _) = area.dim_in_pixel();
    let font = text_style(15, BLACK, Pos::default());
    let widths: Vec<i32> = entries
        .iter()
        .map(|e| {
            let (tw, _) = area.estimate_text_size(&e.label, &font).unwrap_or((60, 15));
            tw as i32 + 40
        })
        .collect();
    let total: i32 = widths.iter().sum();
    let mut x = ((w as i32 - total) / 2).max(4);
    let y = 14;
    for (e, width) in entries.iter().zip(widths) {
        match e.mark {
            Mark::Box => area
                .draw(&Rectangle::new(
                    [(x, y - 6), (x + 22, y + 6)],
                    e.colour.filled(),
                ))
                .map_err(pe)?,
            Mark::Line | Mark::Step => area
                .draw(&PathElement::new(
                    vec![(x, y), (x + 22, y)],
                    e.colour.stroke_width(3),
                ))
                .map_err(pe)?,
            Mark::Dot => area
                .draw(&Circle::new((x + 11, y), 4, e.colour.filled()))
                .map_err(pe)?,
            Mark::Dashed => {
                for k in 0..3 {
                    let x0 = x + k * 9;
                    area.draw(&PathElement::new(
                        vec![(x0, y), (x0 + 5, y)],
                        e.colour.stroke_width(3),
                    ))
                    .map_err(pe)?;
                }
            }
        }
        area.draw(&Text::new(
            e.label.clone(),
            (x + 28, y),
            text_style(15, BLACK, Pos::new(HPos::Left, VPos::Center)),
        ))
        .map_err(pe)?;
        x += width;
    }
    Ok(area.split_vertically(30).1)
}

/// A number for an axis: 1.5k, 2M, 0.05.
pub fn fmt_num(v: f64) -> String {
    let a = v.abs();
    let trim = |s: String| {
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    };
    if a == 0.0 {
        "0".into()
    } else if a >= 1e9 {
        trim(format!("{:.2}", v / 1e9)) + "G"
    } else if a >= 1e6 {
        trim(format!("{:.2}", v / 1e6)) + "M"
    } else if a >= 1e4 {
        trim(format!("{:.1}", v / 1e3)) + "k"
    } else if a >= 1.0 {
        trim(format!("{v:.2}"))
    } else if a >= 1e-3 {
        trim(format!("{v:.4}"))
    } else {
        format!("{v:.0e}")
    }
}

/// Scale the x values of `lines` (seconds) to milliseconds when they all stay below one
/// second; the unit.
pub fn time_unit(lines: &mut [Line]) -> &'static str {
    let max = lines
        .iter()
        .flat_map(|l| l.points.iter().map(|p| p.0))
        .filter(|x| x.is_finite())
        .fold(0.0f64, f64::max);
    if max < 1.0 {
        for l in lines.iter_mut() {
            for p in &mut l.points {
                p.0 *= 1e3;
            }
        }
        "ms"
    } else {
        "s"
    }
}

/// The positive finite values' range, if any.
fn positive_range(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    values
        .filter(|v| v.is_finite() && *v > 0.0)
        .fold(None, |r, v| match r {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

/// Whether a value axis over `lo..hi` (positive) is drawn on a log scale: when it spans more
/// than two decades.
pub fn wants_log(lo: f64, hi: f64) -> bool {
    hi / lo > 100.0
}

/// Write "no data" in the middle of an empty panel (with its caption).
fn empty_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, caption: &str) -> Result<()> {
    let (w, h) = area.dim_in_pixel();
    area.draw(&Text::new(
        caption.to_string(),
        (w as i32 / 2, 10),
        text_style(17, BLACK, Pos::new(HPos::Center, VPos::Top)),
    ))
    .map_err(pe)?;
    area.draw(&Text::new(
        "no data".to_string(),
        (w as i32 / 2, h as i32 / 2),
        text_style(
            15,
            RGBColor(120, 120, 120),
            Pos::new(HPos::Center, VPos::Center),
        ),
    ))
    .map_err(pe)?;
    Ok(())
}

/// A grouped bar chart: one group per label (a `\n` breaks a label in two lines), one bar per
/// series in each group (NaN or, on a log axis, non-positive: no bar).
pub struct Bars<'a> {
    pub caption: &'a str,
    pub y_label: &'a str,
    pub groups: &'a [String],
    /// (colour, value per group).
    pub series: &'a [(RGBColor, Vec<f64>)],
    /// A log value axis; `None`: when the values span more than two decades.
    pub log: Option<bool>,
}

pub fn bars<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, b: &Bars<'_>) -> Result<()> {
    let Some((lo, hi)) = positive_range(b.series.iter().flat_map(|s| s.1.iter().copied())) else {
        return empty_panel(area, b.caption);
    };
    let g = b.groups.len().max(1) as f64;
    let x = -0.5..g - 0.5;
    let mut builder = ChartBuilder::on(area);
    builder
        .caption(b.caption, (FONT, 17))
        .margin(10)
        .x_label_area_size(44)
        .y_label_area_size(72);
    if b.log.unwrap_or_else(|| wants_log(lo, hi)) {
        let (y0, y1) = (lo / 2.0, hi * 2.0);
        let mut chart = builder
            .build_cartesian_2d(x, (y0..y1).log_scale())
            .map_err(pe)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(0)
            .y_desc(format!("{} (log)", b.y_label))
            .y_label_formatter(&|v| fmt_num(*v))
            .label_style((FONT, 13))
            .axis_desc_style((FONT, 15))
            .draw()
            .map_err(pe)?;
        let rects = bar_rects(b, y0);
        chart.draw_series(rects).map_err(pe)?;
        group_labels(area, b.groups, |gx| chart.backend_coord(&(gx, y0)))
    } else {
        let y1 = hi * 1.12;
        let mut chart = builder.build_cartesian_2d(x, 0.0..y1).map_err(pe)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(0)
            .y_desc(b.y_label)
            .y_label_formatter(&|v| fmt_num(*v))
            .label_style((FONT, 13))
            .axis_desc_style((FONT, 15))
            .draw()
            .map_err(pe)?;
        chart.draw_series(bar_rects(b, 0.0)).map_err(pe)?;
        group_labels(area, b.groups, |gx| chart.backend_coord(&(gx, 0.0)))
    }
}

fn bar_rects(b: &Bars<'_>, base: f64) -> Vec<Rectangle<(f64, f64)>> {
    let n = b.series.len().max(1) as f64;
    let width = 0.8 / n;
    let mut out = Vec::new();
    for (j, (c, values)) in b.series.iter().enumerate() {
        for (gi, &v) in values.iter().enumerate() {
            if !(v.is_finite() && v > base) {
                continue;
            }
            let x0 = gi as f64 - 0.4 + j as f64 * width;
            out.push(Rectangle::new(
                [(x0 + width * 0.06, base), (x0 + width * 0.94, v)],
                c.filled(),
            ));
        }
    }
    out
}

/// Group labels under the x axis at the groups' centres (`at` maps a group's x to pixels).
fn group_labels<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    groups: &[String],
    at: impl Fn(f64) -> (i32, i32),
) -> Result<()> {
    let (bx, by) = area.get_base_pixel();
    for (gi, label) in groups.iter().enumerate() {
        let (px, py) = at(gi as f64);
        for (k, line) in label.split('\n').enumerate() {
            area.draw(&Text::new(
                line.to_string(),
                (px - bx, py - by + 6 + 16 * k as i32),
                text_style(14, BLACK, Pos::new(HPos::Center, VPos::Top)),
            ))
            .map_err(pe)?;
        }
    }
    Ok(())
}

/// One line of a line panel.
#[derive(Clone, Debug)]
pub struct Line {
    pub colour: RGBColor,
    pub points: Vec<(f64, f64)>,
    pub mark: Mark,
    /// Draw a dot at every point too.
    pub dots: bool,
}

/// A line panel: x and y linear, or y on a log scale when it spans more than two decades
/// (`log_y: None`), or as given.
pub struct Lines<'a> {
    pub caption: &'a str,
    pub x_label: &'a str,
    pub y_label: &'a str,
    pub lines: &'a [Line],
    pub log_y: Option<bool>,
    /// Start the y axis at zero (linear axes).
    pub y_from_zero: bool,
}

pub fn lines<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, l: &Lines<'_>) -> Result<()> {
    let finite = |p: &&(f64, f64)| p.0.is_finite() && p.1.is_finite();
    let xs: Vec<f64> = l
        .lines
        .iter()
        .flat_map(|k| k.points.iter().filter(finite).map(|p| p.0))
        .collect();
    if xs.is_empty() {
        return empty_panel(area, l.caption);
    }
    let x0 = xs.iter().copied().fold(f64::INFINITY, f64::min);
    let mut x1 = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if x1 <= x0 {
        x1 = x0 + 1.0;
    }
    let pad = (x1 - x0) * 0.03;
    let xr = (x0 - pad)..(x1 + pad);
    let ys = l
        .lines
        .iter()
        .flat_map(|k| k.points.iter().filter(finite).map(|p| p.1));
    let pos = positive_range(ys.clone());
    let (ymin, ymax) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| {
        (a.min(y), b.max(y))
    });
    let log = match (l.log_y, pos) {
        (Some(b), Some(_)) => b,
        (None, Some((lo, hi))) => wants_log(lo, hi),
        _ => false,
    };
    let mut builder = ChartBuilder::on(area);
    builder
        .caption(l.caption, (FONT, 17))
        .margin(10)
        .x_label_area_size(44)
        .y_label_area_size(72);
    if log {
        let (lo, hi) = pos.unwrap_or((1.0, 10.0));
        let mut chart = builder
            .build_cartesian_2d(xr, ((lo / 1.5)..(hi * 1.5)).log_scale())
            .map_err(pe)?;
        chart
            .configure_mesh()
            .x_desc(l.x_label)
            .x_labels(7)
            .y_desc(format!("{} (log)", l.y_label))
            .x_label_formatter(&|v| fmt_num(*v))
            .y_label_formatter(&|v| fmt_num(*v))
            .label_style((FONT, 13))
            .axis_desc_style((FONT, 15))
            .draw()
            .map_err(pe)?;
        for k in l.lines {
            let pts: Vec<(f64, f64)> = k
                .points
                .iter()
                .copied()
                .filter(|p| p.0.is_finite() && p.1.is_finite() && p.1 > 0.0)
                .collect();
            draw_line(&mut chart, k, pts)?;
        }
    } else {
        let mut lo = if l.y_from_zero { ymin.min(0.0) } else { ymin };
        let mut hi = ymax;
        if hi <= lo {
            hi = lo + 1.0;
            lo -= 1.0;
        }
        let pad = (hi - lo) * 0.06;
        let lo = if l.y_from_zero && lo >= 0.0 {
            lo
        } else {
            lo - pad
        };
        let mut chart = builder.build_cartesian_2d(xr, lo..hi + pad).map_err(pe)?;
        chart
            .configure_mesh()
            .x_desc(l.x_label)
            .x_labels(7)
            .y_desc(l.y_label)
            .x_label_formatter(&|v| fmt_num(*v))
            .y_label_formatter(&|v| fmt_num(*v))
            .label_style((FONT, 13))
            .axis_desc_style((FONT, 15))
            .draw()
            .map_err(pe)?;
        for k in l.lines {
            let pts: Vec<(f64, f64)> = k.points.iter().copied().filter(|p| finite(&p)).collect();
            draw_line(&mut chart, k, pts)?;
        }
    }
    Ok(())
}

fn draw_line<DB: DrawingBackend, Y>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<RangedCoordf64, Y>>,
    k: &Line,
    pts: Vec<(f64, f64)>,
) -> Result<()>
where
    Y: plotters::coord::ranged1d::Ranged<ValueType = f64>,
{
    let style = k.colour.stroke_width(2);
    match k.mark {
        Mark::Dashed => {
            chart
                .draw_series(DashedLineSeries::new(pts.clone(), 6, 4, style))
                .map_err(pe)?;
        }
        Mark::Step => {
            let mut steps = Vec::with_capacity(pts.len() * 2);
            for (i, p) in pts.iter().enumerate() {
                if i > 0 {
                    steps.push((p.0, pts[i - 1].1));
                }
                steps.push(*p);
            }
            chart
                .draw_series(LineSeries::new(steps, style))
                .map_err(pe)?;
        }
        _ => {
            chart
                .draw_series(LineSeries::new(pts.clone(), style))
                .map_err(pe)?;
        }
    }
    if k.dots {
        chart
            .draw_series(
                pts.into_iter()
                    .map(|p| Circle::new(p, 3, k.colour.filled())),
            )
            .map_err(pe)?;
    }
    Ok(())
}

/// An image with a caption under it, for a contact sheet.
pub struct Tile {
    pub image: image::RgbImage,
    pub label: String,
}

/// Images side by side, `cols` to a row, each with its caption, under a title; written as
/// `OUT/NAME.png`. Images smaller than 320 pixels across are enlarged (by whole pixels) so
/// that their captions fit. `row_labels` go left of each row.
pub fn sheet(
    out: &Path,
    name: &str,
    title: &str,
    subtitle: &str,
    tiles: &[Tile],
    cols: usize,
    row_labels: &[String],
) -> Result<Written> {
    register_fonts()?;
    let cols = cols.max(1);
    let tw = tiles.iter().map(|t| t.image.width()).max().unwrap_or(1);
    let th = tiles.iter().map(|t| t.image.height()).max().unwrap_or(1);
    let scale = (320 / tw.max(1)).max(1);
    let (cw, ch) = (tw * scale, th * scale);
    let rows = tiles.len().div_ceil(cols) as u32;
    let gap = 10u32;
    let caption_h = 26u32;
    let left = if row_labels.is_empty() { gap } else { 110 };
    let top = 70u32;
    // Wide enough for the title and subtitle too (about 13 and 8 pixels per character at
    // their sizes), so that neither is cut at the edges.
    let text_w = (title.chars().count() as u32 * 13).max(subtitle.chars().count() as u32 * 8) + 40;
    let content_w = left + cols as u32 * (cw + gap);
    let w = content_w.max(640).max(text_w);
    // The tiles (and their row labels) are centred in a sheet made wider than they are.
    let left = left + (w - content_w) / 2;
    let h = top + rows * (ch + caption_h + gap) + gap;
    let mut buf = vec![255u8; w as usize * h as usize * 3];
    let mut origins = Vec::new();
    for (n, t) in tiles.iter().enumerate() {
        let (r, c) = ((n / cols) as u32, (n % cols) as u32);
        let (ox, oy) = (left + c * (cw + gap), top + r * (ch + caption_h + gap));
        origins.push((ox, oy));
        for y in 0..t.image.height() * scale {
            for x in 0..t.image.width() * scale {
                let p = t.image.get_pixel(x / scale, y / scale);
                let i = ((oy + y) as usize * w as usize + (ox + x) as usize) * 3;
                buf[i..i + 3].copy_from_slice(&p.0);
            }
        }
    }
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        let top_pos = Pos::new(HPos::Center, VPos::Top);
        titles(&root, title, subtitle)?;
        for (t, (ox, oy)) in tiles.iter().zip(&origins) {
            root.draw(&Text::new(
                t.label.clone(),
                ((ox + cw / 2) as i32, (oy + ch + 5) as i32),
                text_style(14, BLACK, top_pos),
            ))
            .map_err(pe)?;
        }
        for (r, label) in row_labels.iter().enumerate() {
            let y = top + r as u32 * (ch + caption_h + gap) + ch / 2;
            root.draw(&Text::new(
                label.clone(),
                (left as i32 - 8, y as i32),
                text_style(15, BLACK, Pos::new(HPos::Right, VPos::Center)),
            ))
            .map_err(pe)?;
        }
        root.present().map_err(pe)?;
    }
    write_png(&out.join(format!("{name}.png")), buf, (w, h))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn structures_keep_their_colours_and_differ() {
        let names = [
            "reference",
            "kdtree",
            "wald",
            "treelet",
            "grid",
            "octree",
            "bvh",
        ];
        let cs: Vec<RGBColor> = names.iter().map(|n| colour(n)).collect();
        for (i, a) in cs.iter().enumerate() {
            for b in &cs[i + 1..] {
                assert_ne!(a, b);
            }
        }
        assert_eq!(colour("treelet"), colour("treelet"));
        assert_eq!(colour("newone"), colour("newone"));
    }

    #[test]
    fn axis_numbers_are_short() {
        assert_eq!(fmt_num(0.0), "0");
        assert_eq!(fmt_num(1_500_000.0), "1.5M");
        assert_eq!(fmt_num(25_000.0), "25k");
        assert_eq!(fmt_num(2.5), "2.5");
        assert_eq!(fmt_num(0.05), "0.05");
        assert_eq!(fmt_num(3.0), "3");
    }

    #[test]
    fn log_axes_only_over_decades() {
        assert!(!wants_log(1.0, 50.0));
        assert!(wants_log(1.0, 1000.0));
    }
}
