//! Contact sheets: images side by side with their captions, under a title.

use std::path::Path;

use anyhow::Result;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::{pe, register_fonts, text_style, titles, write_png, Written};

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
