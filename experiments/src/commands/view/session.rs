//! The viewer's state machine, independent of any window: the camera, the iso-value, the
//! modes (heat map, help, HQ at rest), what an input does ([`Action`] → [`Flow`]), which frame
//! to render next (LQ at an adaptive resolution while moving, progressive HQ when the camera
//! rests, counters for the heat map), the frame as shown (upscaled, with the heads-up lines),
//! and one [`Row`] of statistics per frame.
//!
//! Frames are rendered by the renderer of `isoaccel render` (`harness::render`): one round per
//! frame, so an out-of-core structure shows what it has (wald's red pixels filling in,
//! treelet's coarse levels first) while its loader works.

use std::collections::VecDeque;
use std::time::Instant;

use harness::render::{render_frame, Camera, Frame, Quality, Settings};
use serde::Serialize;
use structures::accel::{Accelerator, Tracing};

use super::nav;

mod shown;
use shown::heat_into;

/// How the session renders.
#[derive(Clone, Debug)]
pub struct Config {
    /// Frame rate the adaptive resolution aims at while the camera moves.
    pub target_fps: f64,
    /// HQ frames averaged when the camera rests.
    pub hq_frames: u32,
    /// Whether the camera at rest gets progressive HQ.
    pub hq_at_rest: bool,
    /// The out-of-core budget, for the heads-up line.
    pub budget: Option<u64>,
    /// Keep what each frame showed, for its error against the final image of its view.
    pub keep_images: bool,
    /// Render every frame even when the image cannot change (scripted sessions measure a
    /// continuously rendering viewer); a window idles instead.
    pub continuous: bool,
}

/// An input, from the window or a script.
#[derive(Clone, Debug, PartialEq)]
pub enum Action {
    /// Drag with the left button, pixels.
    Orbit(f32, f32),
    /// Drag with the right or middle button, pixels.
    Pan(f32, f32),
    /// Wheel steps (positive: towards the target).
    Dolly(f32),
    /// A key of the key table ([`super::script::KEYS`]), or `I` (type an iso-value).
    Key(&'static str),
    /// A character typed (while an iso-value is being typed).
    Char(char),
    Enter,
    Backspace,
    Escape,
    Resize(usize, usize),
    /// Set the iso-value (file units).
    Iso(f32),
    /// Switch to a structure (`None`: the next one).
    Structure(Option<String>),
    /// Save the current frame as rendered (no heads-up line) as PNG (`None`: a new name).
    Save(Option<std::path::PathBuf>),
    /// Save the frame as shown, with the heads-up lines.
    Screenshot(std::path::PathBuf),
    Close,
}

/// What the driver does after an action.
#[derive(Debug, PartialEq)]
pub enum Flow {
    Continue,
    Switch(Option<String>),
    Quit,
}

/// One frame's statistics (a CSV row).
#[derive(Clone, Debug, Serialize)]
pub struct Row {
    /// Session time, seconds (script time; wall-clock unless the script steps).
    pub time_s: f64,
    pub frame: u64,
    pub structure: String,
    /// Frames per second: one over the wall-clock time since the previous frame was shown.
    pub fps: f64,
    /// Seconds the renderer took for the frame.
    pub render_s: f64,
    pub rays_per_s: f64,
    pub rays: u64,
    pub hits: u64,
    pub levels_loaded: u8,
    pub levels_total: u8,
    pub bytes_in_core: u64,
    pub missing_pixels: u64,
    /// 1, 2 or 4: the frame was rendered at 1/scale of the size shown.
    pub scale: usize,
    /// `lq`, `hq` or `heat`.
    pub mode: &'static str,
    pub iso: f32,
    /// RMS difference (8-bit sRGB units) against the final image of the frame's view (empty
    /// for heat-map frames, and when no images were kept).
    pub rmse: Option<f64>,
}

/// What a frame showed, for its error once the session is over.
#[derive(Clone, Debug)]
pub struct Shown {
    pub row: usize,
    pub camera: Camera,
    pub iso: f32,
    pub hq: bool,
    pub image: image::RgbImage,
}

/// The image being accumulated at rest.
struct Accum {
    frame: Frame,
    /// HQ frames averaged into it.
    k: u32,
}

/// The viewer's state.
pub struct Session {
    pub cfg: Config,
    pub dims: [usize; 3],
    pub spacing: [f32; 3],
    pub camera: Camera,
    /// The camera of the last frame rendered (the camera rests when it is unchanged).
    last_camera: Option<Camera>,
    /// File units.
    pub iso: f32,
    /// The volume's value range in file units (unknown for structure files).
    pub range: Option<(f32, f32)>,
    /// The iso-value changed and the structure must be prepared again.
    pub iso_changed: bool,
    pub heat: bool,
    pub help: bool,
    pub size: (usize, usize),
    /// Resolution divisor while moving: 1, 2 or 4.
    pub scale: usize,
    typing: Option<String>,
    accum: Option<Accum>,
    /// Heads-up notes and when they were posted.
    notes: VecDeque<(String, Instant)>,
    pub structure: String,
    /// The frame shown last: the frame as rendered (sRGB, at its size), and as displayed.
    pub rendered: Option<image::RgbImage>,
    pub display: Vec<u32>,
    pub rows: Vec<Row>,
    pub shown: Vec<Shown>,
    last_present: Option<Instant>,
    saves: u32,
    /// The image cannot change until something does (idle in a window).
    pub idle: bool,
}

/// How long a heads-up note stays.
const NOTE_SECONDS: f64 = 6.0;

impl Session {
    pub fn new(cfg: Config, dims: [usize; 3], spacing: [f32; 3], iso: f32) -> Session {
        Session {
            cfg,
            dims,
            spacing,
            camera: Camera::overview(dims, spacing),
            last_camera: None,
            iso,
            range: None,
            iso_changed: false,
            heat: false,
            help: false,
            size: (640, 480),
            scale: 1,
            typing: None,
            accum: None,
            notes: VecDeque::new(),
            structure: String::new(),
            rendered: None,
            display: Vec::new(),
            rows: Vec::new(),
            shown: Vec::new(),
            last_present: None,
            saves: 0,
            idle: false,
        }
    }

    /// The volume of the structure opened: a new one (a structure file's, known once open)
    /// resets the camera.
    pub fn place(&mut self, dims: [usize; 3], spacing: [f32; 3]) {
        if (dims, spacing) != (self.dims, self.spacing) {
            (self.dims, self.spacing) = (dims, spacing);
            self.camera = Camera::overview(dims, spacing);
        }
    }

    /// The world-box diagonal (the scale of camera steps).
    fn diagonal(&self) -> f32 {
        let (lo, hi) = harness::render::world_box(self.dims, self.spacing);
        (hi - lo).length().max(1e-3)
    }

    /// Post a heads-up note (also printed on stderr).
    pub fn note(&mut self, text: impl Into<String>) {
        let text = text.into();
        eprintln!("view: {text}");
        self.notes.push_back((text, Instant::now()));
        while self.notes.len() > 3 {
            self.notes.pop_front();
        }
    }

    /// The image changes from the next frame on: start over (no idling, no accumulation).
    fn changed(&mut self) {
        self.idle = false;
        self.accum = None;
    }

    /// Set the iso-value (file units), checked against the volume's range.
    pub fn set_iso(&mut self, v: f32) -> Result<(), String> {
        if !v.is_finite() {
            return Err(format!("iso {v} is not a finite number"));
        }
        if let Some((lo, hi)) = self.range {
            if v < lo || v > hi {
                return Err(format!(
                    "iso {v} is outside the volume's range [{lo}, {hi}]"
                ));
            }
        }
        if v != self.iso {
            self.iso = v;
            self.iso_changed = true;
            self.changed();
        }
        Ok(())
    }

    /// One key step of the iso-value: 1/64 of the range (1 without a range).
    fn iso_step(&mut self, up: bool) {
        let step = self
            .range
            .map_or(1.0, |(lo, hi)| ((hi - lo) / 64.0).max(1e-6));
        let mut v = self.iso + if up { step } else { -step };
        if let Some((lo, hi)) = self.range {
            v = v.clamp(lo, hi);
        }
        if let Err(e) = self.set_iso(v) {
            self.note(e);
        }
    }

    /// Apply one input.
    pub fn apply(&mut self, a: Action) -> Flow {
        if self.typing.is_some() {
            match a {
                Action::Char(c) if c.is_ascii_digit() || "+-.eE".contains(c) => {
                    self.typing.as_mut().expect("typing").push(c);
                    self.idle = false;
                    return Flow::Continue;
                }
                Action::Backspace => {
                    self.typing.as_mut().expect("typing").pop();
                    self.idle = false;
                    return Flow::Continue;
                }
                Action::Enter => {
                    let text = self.typing.take().unwrap_or_default();
                    self.idle = false;
                    match text.trim().parse::<f32>() {
                        Ok(v) => {
                            if let Err(e) = self.set_iso(v) {
                                self.note(e);
                            }
                        }
                        Err(_) => self.note(format!("iso: `{text}` is not a number")),
                    }
                    return Flow::Continue;
                }
                Action::Escape => {
                    self.typing = None;
                    self.idle = false;
                    return Flow::Continue;
                }
                Action::Char(_) => return Flow::Continue,
                _ => {}
            }
        }
        let diag = self.diagonal();
        match a {
            Action::Orbit(dx, dy) => nav::orbit(&mut self.camera, dx, dy),
            Action::Pan(dx, dy) => nav::pan(&mut self.camera, dx, dy, self.size.1),
            Action::Dolly(s) => nav::dolly(&mut self.camera, s, diag),
            Action::Key(k) => return self.key(k, diag),
            // A character key outside iso typing is the key of the key table.
            Action::Char(c) => {
                let up = c.to_ascii_uppercase().to_string();
                if let Some(k) = super::script::KEYS.iter().chain(&["I"]).find(|k| **k == up) {
                    return self.key(k, diag);
                }
            }
            Action::Enter | Action::Backspace => {}
            Action::Escape | Action::Close => return Flow::Quit,
            Action::Resize(w, h) => {
                if (w, h) != self.size && w > 0 && h > 0 {
                    self.size = (w, h);
                    self.changed();
                }
            }
            Action::Iso(v) => {
                if let Err(e) = self.set_iso(v) {
                    self.note(e);
                }
            }
            Action::Structure(s) => return Flow::Switch(s),
            Action::Save(p) => self.save(p),
            Action::Screenshot(p) => self.screenshot(&p),
        }
        Flow::Continue
    }

    fn key(&mut self, k: &str, diag: f32) -> Flow {
        let c = &mut self.camera;
        match k {
            "W" => nav::fly(c, 1.0, 0.0, 0.0, diag),
            "S" => nav::fly(c, -1.0, 0.0, 0.0, diag),
            "A" => nav::fly(c, 0.0, -1.0, 0.0, diag),
            "D" => nav::fly(c, 0.0, 1.0, 0.0, diag),
            "Q" => nav::fly(c, 0.0, 0.0, -1.0, diag),
            "E" => nav::fly(c, 0.0, 0.0, 1.0, diag),
            "R" | "1" => *c = Camera::overview(self.dims, self.spacing),
            "2" => *c = Camera::zoom(self.dims, self.spacing),
            "Up" => self.iso_step(true),
            "Down" => self.iso_step(false),
            "Tab" => return Flow::Switch(None),
            "H" => {
                self.heat = !self.heat;
                self.changed();
            }
            "F1" => {
                self.help = !self.help;
                self.idle = false;
            }
            "L" => {
                self.cfg.hq_at_rest = !self.cfg.hq_at_rest;
                self.changed();
            }
            "P" => self.save(None),
            "I" => {
                self.typing = Some(String::new());
                self.idle = false;
            }
            _ => {}
        }
        Flow::Continue
    }

    /// The structure changed: nothing accumulated is valid.
    pub fn switched(&mut self, name: &str) {
        self.structure = name.to_string();
        self.last_camera = None;
        self.changed();
    }

    /// The render settings of a frame of `quality` at 1/`scale` of the size shown.
    pub fn settings(&self, quality: Quality, scale: usize, counters: bool) -> Settings {
        let (w, h) = self.size;
        Settings {
            width: w.div_ceil(scale).max(1),
            height: h.div_ceil(scale).max(1),
            camera: self.camera,
            quality,
            spacing: self.spacing,
            counters,
            packets: true,
        }
    }

    /// Render the next frame and show it: returns false when there was nothing to render (the
    /// image is final and the session idles).
    pub fn frame<A: Accelerator>(&mut self, acc: &A, time_s: f64) -> bool {
        let moving = self.last_camera.is_some_and(|c| c != self.camera);
        if moving || self.last_camera.is_none() {
            self.changed();
        }
        if self.idle && !self.cfg.continuous {
            return false;
        }
        self.last_camera = Some(self.camera);
        let rest = !moving;
        let (mode, f, scale) = if self.heat {
            let s = self.settings(Quality::Lq, self.scale_for(moving), true);
            let mut f = render_frame(acc, &s, 0);
            heat_into(&mut f);
            if !moving && f.missing == 0 && f.lod_loaded >= f.lod_levels {
                self.idle = true;
            }
            ("heat", f, self.scale_for(moving))
        } else if rest && self.cfg.hq_at_rest {
            let k = self.accum.as_ref().map_or(0, |a| a.k);
            let s = self.settings(Quality::Hq, 1, false);
            let f = render_frame(acc, &s, k);
            let complete = f.missing == 0 && f.lod_loaded >= f.lod_levels;
            let shown = match self.accum.take() {
                Some(mut a) if complete => {
                    let w = 1.0 / (a.k + 1) as f32;
                    for (p, q) in a.frame.rgb.iter_mut().zip(&f.rgb) {
                        for c in 0..3 {
                            p[c] += (q[c] - p[c]) * w;
                        }
                    }
                    a.k += 1;
                    let stats = Frame {
                        rgb: a.frame.rgb.clone(),
                        ..f
                    };
                    self.accum = Some(a);
                    stats
                }
                None if complete => {
                    self.accum = Some(Accum {
                        frame: f.clone(),
                        k: 1,
                    });
                    f
                }
                // Missing data: show the frame, accumulate from the next complete one.
                _ => f,
            };
            if self
                .accum
                .as_ref()
                .is_some_and(|a| a.k >= self.cfg.hq_frames)
            {
                self.idle = true;
            }
            ("hq", shown, 1)
        } else {
            let scale = self.scale_for(moving);
            let s = self.settings(Quality::Lq, scale, false);
            let f = render_frame(acc, &s, 0);
            if moving {
                self.adapt(f.seconds);
            }
            if !moving && f.missing == 0 && f.lod_loaded >= f.lod_levels {
                self.idle = true;
            }
            ("lq", f, scale)
        };
        let now = Instant::now();
        let fps = self.last_present.map_or(f64::NAN, |t| {
            1.0 / now.duration_since(t).as_secs_f64().max(1e-9)
        });
        self.last_present = Some(now);
        let residency = acc.residency();
        let row = Row {
            time_s,
            frame: self.rows.len() as u64,
            structure: self.structure.clone(),
            fps,
            render_s: f.seconds,
            rays_per_s: f.rays as f64 / f.seconds.max(1e-9),
            rays: f.rays,
            hits: f.hits,
            levels_loaded: f.lod_loaded,
            levels_total: f.lod_levels,
            bytes_in_core: residency.loaded_bytes,
            missing_pixels: f.missing,
            scale,
            mode,
            iso: self.iso,
            rmse: None,
        };
        let img = f.to_image();
        self.compose(&img, &row);
        if self.cfg.keep_images && mode != "heat" {
            let (w, h) = self.size;
            let full = if scale == 1 {
                img.clone()
            } else {
                image::imageops::resize(&img, w as u32, h as u32, image::imageops::Nearest)
            };
            self.shown.push(Shown {
                row: self.rows.len(),
                camera: self.camera,
                iso: self.iso,
                hq: mode == "hq",
                image: full,
            });
        }
        self.rendered = Some(img);
        self.rows.push(row);
        true
    }

    /// The resolution divisor of the next frame: full size at rest.
    fn scale_for(&self, moving: bool) -> usize {
        if moving {
            self.scale
        } else {
            1
        }
    }

    /// Adapt the resolution to the target frame rate: halve it when a frame was too slow,
    /// double it when one at twice the resolution (four times the rays) would still be fast
    /// enough with a margin.
    fn adapt(&mut self, seconds: f64) {
        let budget = 1.0 / self.cfg.target_fps.max(0.1);
        if seconds > budget && self.scale < 4 {
            self.scale *= 2;
        } else if seconds * 5.0 < budget && self.scale > 1 {
            self.scale /= 2;
        }
    }
}

#[cfg(test)]
mod tests;
