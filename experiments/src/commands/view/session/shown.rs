//! What a frame shows: the rendered image upscaled into the display buffer with the
//! heads-up lines and the help overlay, heat-map colours, and saving the frame as rendered
//! (`P`, `save`) or as shown (`screenshot`).

use harness::render::Frame;
use std::time::Instant;

use super::super::hud;
use super::{Row, Session, NOTE_SECONDS};

impl Session {
    /// The frame as rendered, upscaled to the size shown, without the heads-up lines.
    pub(super) fn save(&mut self, path: Option<std::path::PathBuf>) {
        let Some(img) = &self.rendered else {
            self.note("save: no frame yet");
            return;
        };
        let (w, h) = self.size;
        let img = if img.dimensions() == (w as u32, h as u32) {
            img.clone()
        } else {
            image::imageops::resize(img, w as u32, h as u32, image::imageops::Nearest)
        };
        let path = path.unwrap_or_else(|| {
            self.saves += 1;
            std::path::PathBuf::from(format!("view-{}-{:03}.png", self.structure, self.saves))
        });
        let r = harness::render::save_png(&img, &path);
        self.note(match r {
            Ok(()) => format!("saved {}", path.display()),
            Err(e) => format!("save {}: {e}", path.display()),
        });
    }

    /// The frame as shown, heads-up lines and all.
    pub(super) fn screenshot(&mut self, path: &std::path::Path) {
        let (w, h) = self.size;
        if self.display.len() != w * h {
            self.note("screenshot: no frame yet");
            return;
        }
        let img = image::RgbImage::from_fn(w as u32, h as u32, |x, y| {
            let p = self.display[y as usize * w + x as usize];
            image::Rgb([(p >> 16) as u8, (p >> 8) as u8, p as u8])
        });
        let r = harness::render::save_png(&img, path);
        self.note(match r {
            Ok(()) => format!("screenshot {}", path.display()),
            Err(e) => format!("screenshot {}: {e}", path.display()),
        });
    }

    /// Draw `img` upscaled into the display buffer with the heads-up lines of `row`.
    pub(super) fn compose(&mut self, img: &image::RgbImage, row: &Row) {
        let (w, h) = self.size;
        self.display.resize(w * h, 0);
        let (iw, ih) = (img.width() as usize, img.height() as usize);
        for y in 0..h {
            let sy = (y * ih / h).min(ih - 1);
            for x in 0..w {
                let sx = (x * iw / w).min(iw - 1);
                let p = img.get_pixel(sx as u32, sy as u32);
                self.display[y * w + x] = (p[0] as u32) << 16 | (p[1] as u32) << 8 | p[2] as u32;
            }
        }
        let cols = hud::columns(w, hud::scale_for(w));
        let mut lines = hud::wrap(&self.hud_line(row), " | ", cols);
        if let Some(t) = &self.typing {
            lines.push(format!("iso: {t}_  (Enter sets it, Esc cancels)"));
        }
        let now = Instant::now();
        self.notes
            .retain(|(_, at)| now.duration_since(*at).as_secs_f64() < NOTE_SECONDS);
        for (n, _) in &self.notes {
            lines.extend(hud::wrap(n, " ", cols));
        }
        let below = hud::draw_lines(&mut self.display, (w, h), 0, &lines, 0x00ff_ff80);
        if self.help {
            let help: Vec<String> = HELP.iter().map(|s| s.to_string()).collect();
            hud::draw_lines(&mut self.display, (w, h), below + 4, &help, 0x00ff_ffff);
        }
    }

    /// The heads-up line of a frame.
    pub fn hud_line(&self, r: &Row) -> String {
        let mb = |b: u64| b as f64 / 1e6;
        let budget = self
            .cfg
            .budget
            .map_or("-".to_string(), |b| format!("{:.0}", mb(b)));
        let mode = match r.mode {
            "hq" => format!(
                "HQ {}/{}",
                self.accum.as_ref().map_or(0, |a| a.k),
                self.cfg.hq_frames
            ),
            "heat" => "HEAT nodes+cells".to_string(),
            _ => "LQ".to_string(),
        };
        format!(
            "{} | {:.1} fps | {:.2} Mrays/s | iso {} | levels {}/{} | {:.1}/{} MB | missing {} | \
             {:.0} ms | 1/{} res {} | F1 help",
            r.structure,
            if r.fps.is_finite() { r.fps } else { 0.0 },
            r.rays_per_s / 1e6,
            r.iso,
            r.levels_loaded,
            r.levels_total,
            mb(r.bytes_in_core),
            budget,
            r.missing_pixels,
            r.render_s * 1e3,
            r.scale,
            mode
        )
    }
}

/// A heat-map frame: its colours replaced by the heat of nodes + cells per pixel.
pub(super) fn heat_into(f: &mut Frame) {
    let Some(cs) = &f.counters else { return };
    let max = cs
        .iter()
        .map(|c| c.nodes + c.cells)
        .max()
        .unwrap_or(0)
        .max(1) as f32;
    for (p, c) in f.rgb.iter_mut().zip(cs) {
        let h = harness::render::heat((c.nodes + c.cells) as f32 / max);
        // Back to linear, so that the frame's sRGB conversion gives the ramp's bytes.
        *p = h.map(|v| srgb_to_linear(v as f32 / 255.0));
    }
}

fn srgb_to_linear(s: f32) -> f32 {
    if s <= 0.04045 {
        s / 12.92
    } else {
        ((s + 0.055) / 1.055).powf(2.4)
    }
}

/// The help overlay (F1).
const HELP: &[&str] = &[
    "left drag: orbit   right/middle drag: pan   wheel: dolly",
    "W/S: forward/back  A/D: left/right  Q/E: down/up",
    "R: reset   1: overview   2: zoom",
    "Up/Down: iso step   I: type an iso-value, Enter",
    "Tab: next structure   H: heat map (nodes+cells)",
    "L: HQ at rest on/off   P: save PNG   F1: help",
    "Esc: quit",
];
