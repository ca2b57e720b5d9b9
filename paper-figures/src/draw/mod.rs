//! Drawing: the palette (one colour per structure, everywhere), the embedded font, titles and
//! legends, writing files atomically (a temporary file in the same folder, renamed into
//! place); grouped bars and line panels over any plotters backend in [`panels`], contact
//! sheets of images in [`sheet`].

mod panels;
mod sheet;

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use anyhow::{anyhow, Context, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

pub use panels::{bars, lines, time_unit, wants_log, Bars, Line, Lines};
pub use sheet::{sheet, Tile};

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
/// for colour-blind readers); a structure not listed here gets one of [`OTHERS`], chosen by a
/// hash of its name: always the same for one name, on every machine.
pub fn colour(structure: &str) -> RGBColor {
    match structure {
        "reference" => RGBColor(120, 120, 120),
        "kdtree" => RGBColor(0, 114, 178),
        "wald" => RGBColor(230, 159, 0),
        "treelet" => RGBColor(213, 94, 0),
        "grid" => RGBColor(0, 158, 115),
        "octree" => RGBColor(204, 121, 167),
        "bvh" => RGBColor(86, 180, 233),
        other => OTHERS[(fnv1a(other) % OTHERS.len() as u64) as usize],
    }
}

/// The colours of structures [`colour`] does not name: apart from the named ones, from
/// [`PAPER`] and from black (which some plots draw beside the structures).
pub const OTHERS: [RGBColor; 8] = [
    RGBColor(240, 228, 66),
    RGBColor(140, 86, 75),
    RGBColor(117, 112, 179),
    RGBColor(128, 128, 0),
    RGBColor(31, 47, 110),
    RGBColor(170, 30, 60),
    RGBColor(0, 96, 100),
    RGBColor(166, 216, 84),
];

/// The 64-bit FNV-1a hash of a name (fixed, unlike the standard library's hashers).
fn fnv1a(s: &str) -> u64 {
    s.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// The colour of the paper's numbers beside ours.
pub const PAPER: RGBColor = RGBColor(90, 90, 90);

/// A file written, and for PNG images their size.
#[derive(Clone, Debug)]
pub struct Written {
    pub path: PathBuf,
    pub size: Option<(u32, u32)>,
}

/// Write `bytes` to a temporary file beside `path`, then rename it to `path`: readers see
/// the old file or the new one, never a part. When anything fails the temporary file is
/// removed and an old `path` stays as it was.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let write = || -> std::io::Result<()> {
        let mut tmp = temp_file_in(dir)?;
        tmp.write_all(bytes)?;
        tmp.persist(path).map_err(|e| e.error)?;
        Ok(())
    };
    write().with_context(|| format!("writing {}", path.display()))
}

/// A temporary file in `dir`, deleted when dropped unpersisted. On Unix it is created with the
/// mode a plain new file gets (0666 less the umask), not the temporary file's default 0600, so
/// that the figures stay readable as before.
fn temp_file_in(dir: &Path) -> std::io::Result<tempfile::NamedTempFile> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        tempfile::Builder::new()
            .permissions(std::fs::Permissions::from_mode(0o666))
            .tempfile_in(dir)
    }
    #[cfg(not(unix))]
    {
        tempfile::NamedTempFile::new_in(dir)
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The structures the palette names.
    const NAMED: [&str; 7] = [
        "reference",
        "kdtree",
        "wald",
        "treelet",
        "grid",
        "octree",
        "bvh",
    ];

    #[test]
    fn structures_keep_their_colours_and_differ() {
        let cs: Vec<RGBColor> = NAMED.iter().map(|n| colour(n)).collect();
        for (i, a) in cs.iter().enumerate() {
            for b in &cs[i + 1..] {
                assert_ne!(a, b);
            }
        }
        assert_eq!(colour("treelet"), colour("treelet"));
        assert_eq!(colour("newone"), colour("newone"));
    }

    #[test]
    fn new_structures_get_stable_colours_of_their_own() {
        let known: Vec<RGBColor> = NAMED
            .iter()
            .map(|n| colour(n))
            .chain([PAPER, BLACK, WHITE])
            .collect();
        let names = [
            "vdb",
            "rtree",
            "sparse-grid",
            "nanovdb",
            "hashgrid",
            "bricks",
        ];
        let cs: Vec<RGBColor> = names.iter().map(|n| colour(n)).collect();
        for (n, c) in names.iter().zip(&cs) {
            assert!(OTHERS.contains(c), "{n}: {c:?}");
            assert!(!known.contains(c), "{n}: {c:?} is taken");
            // The same on every call (and machine: a fixed hash, not a seeded one).
            assert_eq!(colour(n), *c);
        }
        // Names spread over the palette instead of sharing one colour.
        let mut distinct = cs.clone();
        distinct.sort_by_key(|c| (c.0, c.1, c.2));
        distinct.dedup();
        assert!(distinct.len() >= 4, "{cs:?}");
        // Fixed values: a name keeps its colour across versions of this crate.
        assert_eq!(fnv1a(""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a("a"), 0xaf63_dc4c_8601_ec8c);
    }

    #[test]
    fn atomic_writes_replace_or_leave_the_old_file() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("f.svg");
        write_atomic(&p, b"old").unwrap();
        write_atomic(&p, b"new").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"new");
        // A path that cannot be replaced (a folder in the way): an error naming it, the
        // folder untouched and no temporary file left behind.
        let blocked = d.path().join("dir");
        std::fs::create_dir(&blocked).unwrap();
        let e = write_atomic(&blocked, b"x").unwrap_err();
        assert!(format!("{e:#}").contains("dir"), "{e:#}");
        assert!(blocked.is_dir());
        let mut left: Vec<String> = std::fs::read_dir(d.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        left.sort();
        assert_eq!(left, ["dir", "f.svg"]);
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
