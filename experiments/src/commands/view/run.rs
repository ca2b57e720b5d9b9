//! One structure's part of a session: the frame loop inside the catalog's visit (so traversal
//! stays statically dispatched), fed by the front end's inputs and the script's cues; the
//! final image of a script (rendered as `isoaccel render` renders it); and the error of every
//! frame shown against the final image of its view, computed when the structure is left.

use std::collections::HashMap;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Result};
use glam::Vec3;
use harness::render::{
    image_difference, render_complete, Camera, Completion, Frame, Quality, Settings,
};
use structures::accel::{Accelerator, Query, Tracing};
use structures::Voxel;

use super::script::{camera_at, keyframe_camera, Checked, Cue};
use super::session::{Action, Flow, Session};
use crate::registry::{Source, Visit};

/// Where inputs come from and frames go: a window, or nothing (headless).
pub trait Frontend {
    /// The inputs since the last call; waits up to `wait` for one when given (an idle window).
    fn poll(&mut self, wait: Option<Duration>) -> Result<Vec<Action>>;
    /// Show a frame of `size` pixels (`0x00RRGGBB`, row-major).
    fn present(&mut self, pixels: &[u32], size: (usize, usize)) -> Result<()>;
}

/// No window: a scripted session's frames are rendered, measured and dropped.
pub struct Headless;

impl Frontend for Headless {
    fn poll(&mut self, _wait: Option<Duration>) -> Result<Vec<Action>> {
        Ok(Vec::new())
    }
    fn present(&mut self, _pixels: &[u32], _size: (usize, usize)) -> Result<()> {
        Ok(())
    }
}

/// Script time: wall-clock seconds since the start (less the time spent on error images), or
/// a fixed step per frame.
pub struct Clock {
    start: Instant,
    paused: Duration,
    step: Option<f64>,
    frames: u64,
}

impl Clock {
    pub fn new(step: Option<f64>) -> Clock {
        Clock {
            start: Instant::now(),
            paused: Duration::ZERO,
            step,
            frames: 0,
        }
    }
    pub fn now(&self) -> f64 {
        match self.step {
            Some(s) => self.frames as f64 * s,
            None => (self.start.elapsed().saturating_sub(self.paused)).as_secs_f64(),
        }
    }
    fn tick(&mut self) {
        self.frames += 1;
    }
}

/// What the driver does when a structure's part ends.
pub enum Next {
    Switch(String),
    Quit,
}

/// Everything one structure's part works with.
pub struct Part<'a> {
    pub session: &'a mut Session,
    pub front: &'a mut dyn Frontend,
    pub clock: &'a mut Clock,
    pub script: Option<&'a Checked>,
    /// The script's keyframes as cameras (empty: the camera is the user's), made at the first
    /// structure's open, when the dims are known.
    pub keys: &'a mut Option<Vec<(f64, Camera)>>,
    /// A world-space point of the script into the renderer's frame (as `render --eye`).
    pub place: &'a dyn Fn([f32; 3], [f32; 3]) -> Result<Vec3>,
    /// The next script cue.
    pub cue: &'a mut usize,
    /// The structures Tab cycles through, in catalog order.
    pub cycle: &'a [&'static str],
    /// File units to the stored values the structures hold.
    pub to_stored: &'a dyn Fn(f32) -> f32,
    pub max_rounds: u32,
}

fn prepare<A: Accelerator>(acc: &mut A, iso: f32, to_stored: &dyn Fn(f32) -> f32) -> Result<f64> {
    let q = Query::new(&[to_stored(iso)]).map_err(|e| anyhow!("iso {iso}: {e}"))?;
    let t = Instant::now();
    acc.prepare(&q)?;
    Ok(t.elapsed().as_secs_f64())
}

/// The image `render` makes of `s` (`frames` frames averaged in HQ), every frame complete, at
/// most `max_rounds` rounds each (a script's final frame, the frames' reference images).
pub fn complete<A: Accelerator>(
    acc: &A,
    s: &Settings,
    frames: u32,
    max_rounds: u32,
) -> Result<Frame> {
    let until = Completion {
        max_rounds,
        wait: Duration::from_millis(20),
    };
    Ok(render_complete(acc, s, frames, until)?.frame)
}

impl Part<'_> {
    /// The next structure for a switch (`None`: the one after the current in the cycle), or
    /// `None` with a note when there is no other.
    fn target(&mut self, want: Option<String>) -> Option<String> {
        let cur = self.session.structure.clone();
        match want {
            Some(n) if n == cur => None,
            Some(n) if self.cycle.contains(&n.as_str()) => Some(n),
            Some(n) => {
                self.session.note(format!("{n} cannot trace this input"));
                None
            }
            None => {
                let at = self.cycle.iter().position(|&c| c == cur).unwrap_or(0);
                let next = self.cycle[(at + 1) % self.cycle.len().max(1)];
                if next == cur {
                    self.session
                        .note(format!("only {cur} can trace this input"));
                    None
                } else {
                    Some(next.to_string())
                }
            }
        }
    }

    /// The error of every frame shown with this structure against the final image of its
    /// view (same size, camera and iso-value; LQ, or HQ of `hq_frames` frames for HQ frames).
    /// Views shared by frames are rendered once. The clock stands still meanwhile.
    fn errors<A: Accelerator>(&mut self, acc: &mut A) -> Result<()> {
        let shown = std::mem::take(&mut self.session.shown);
        if shown.is_empty() {
            return Ok(());
        }
        let paused = Instant::now();
        let mut by_view: HashMap<(Vec<u32>, bool), Vec<usize>> = HashMap::new();
        for (k, s) in shown.iter().enumerate() {
            let c = s.camera;
            let mut key: Vec<u32> = [c.eye, c.target, c.up]
                .iter()
                .flat_map(|v: &Vec3| v.to_array())
                .map(f32::to_bits)
                .collect();
            key.extend([c.fov_y.to_bits(), s.iso.to_bits()]);
            by_view.entry((key, s.hq)).or_default().push(k);
        }
        let mut groups: Vec<Vec<usize>> = by_view.into_values().collect();
        // By iso-value, so that each is prepared once.
        groups.sort_by(|a, b| shown[a[0]].iso.total_cmp(&shown[b[0]].iso));
        let mut prepared = None;
        for g in groups {
            let first = &shown[g[0]];
            if prepared != Some(first.iso) {
                prepare(acc, first.iso, self.to_stored)?;
                prepared = Some(first.iso);
            }
            let quality = if first.hq { Quality::Hq } else { Quality::Lq };
            let frames = if first.hq {
                self.session.cfg.hq_frames
            } else {
                1
            };
            let (w, h) = first.image.dimensions();
            let s = Settings {
                width: w as usize,
                height: h as usize,
                camera: first.camera,
                quality,
                spacing: self.session.spacing,
                counters: false,
                packets: true,
            };
            let reference = complete(acc, &s, frames, self.max_rounds)?.to_image();
            for &k in &g {
                let (rmse, _) = image_difference(&shown[k].image, &reference);
                self.session.rows[shown[k].row].rmse = Some(rmse);
            }
        }
        self.clock.paused += paused.elapsed();
        Ok(())
    }

    /// Leave this structure: the frames' errors first.
    fn leave<A: Accelerator>(&mut self, acc: &mut A, next: Next) -> Result<Next> {
        self.errors(acc)?;
        Ok(next)
    }

    /// The final image of the script, written where its `final.save` says.
    fn finish<A: Accelerator>(&mut self, acc: &mut A, script: &Checked) -> Result<()> {
        let f = &script.script.final_image;
        let frames = if f.hq() {
            f.frames.unwrap_or(16).max(1)
        } else {
            1
        };
        let s = self
            .session
            .settings(if f.hq() { Quality::Hq } else { Quality::Lq }, 1, false);
        let frame = complete(acc, &s, frames, self.max_rounds)?;
        let image = frame.to_image();
        if let Some(p) = &f.save {
            crate::io::ensure_parent(p)?;
            harness::render::save_png(&image, p)
                .map_err(|e| anyhow!("final: save {}: {e}", p.display()))?;
            println!(
                "{}: {} {}×{} {} iso {}: final image, {} hits",
                p.display(),
                acc.name(),
                s.width,
                s.height,
                if f.hq() { "hq" } else { "lq" },
                self.session.iso,
                frame.hits
            );
        }
        Ok(())
    }

    fn cue_action(cue: &Cue) -> Action {
        match cue {
            Cue::Iso(v) => Action::Iso(*v),
            Cue::Structure(s) => Action::Structure(Some(s.clone())),
            Cue::Key(k) => Action::Key(k),
            Cue::Save(p) => Action::Save(Some(p.clone())),
            Cue::Screenshot(p) => Action::Screenshot(p.clone()),
        }
    }
}

impl Visit for Part<'_> {
    type Out = Result<Next>;
    fn visit<A: Accelerator, T: Voxel>(mut self, mut acc: A, src: Source) -> Result<Next> {
        let name = acc.name();
        self.session.place(src.dims, src.spacing);
        if self.keys.is_none() {
            let mut keys = Vec::new();
            for k in self.script.map_or(&[][..], |s| &s.script.camera[..]) {
                let place = |p| (self.place)(p, src.spacing);
                keys.push((k.t, keyframe_camera(k, src.dims, src.spacing, &place)?));
            }
            *self.keys = Some(keys);
        }
        self.session.switched(name);
        let seconds = prepare(&mut acc, self.session.iso, self.to_stored)?;
        self.session.iso_changed = false;
        self.session.note(format!(
            "{name}: opened in {:.2} s, prepared in {:.2} s",
            src.build_seconds, seconds
        ));
        loop {
            let wait = (self.session.idle && !self.session.cfg.continuous)
                .then_some(Duration::from_millis(50));
            let mut actions = self.front.poll(wait)?;
            let t = self.clock.now();
            if let Some(script) = self.script {
                while let Some((at, cue)) = script.cues.get(*self.cue) {
                    if *at > t {
                        break;
                    }
                    *self.cue += 1;
                    let switch = matches!(cue, Cue::Structure(_));
                    actions.push(Self::cue_action(cue));
                    if switch {
                        break;
                    }
                }
            }
            for a in actions {
                match self.session.apply(a) {
                    Flow::Continue => {}
                    Flow::Quit => return self.leave(&mut acc, Next::Quit),
                    Flow::Switch(want) => {
                        if let Some(n) = self.target(want) {
                            return self.leave(&mut acc, Next::Switch(n));
                        }
                    }
                }
            }
            if let Some(c) = camera_at(self.keys.as_deref().unwrap_or(&[]), t) {
                self.session.camera = c;
            }
            if self.session.iso_changed {
                self.session.iso_changed = false;
                let s = prepare(&mut acc, self.session.iso, self.to_stored)?;
                if s > 0.05 {
                    self.session.note(format!(
                        "{name}: iso {} prepared in {s:.2} s",
                        self.session.iso
                    ));
                }
            }
            if let Some(script) = self.script {
                if t >= script.end {
                    self.finish(&mut acc, script)?;
                    return self.leave(&mut acc, Next::Quit);
                }
            }
            if self.session.frame(&acc, t) {
                self.front
                    .present(&self.session.display, self.session.size)?;
                self.clock.tick();
            }
            if let Some(why) = acc.load_error() {
                bail!("{name}: loading failed: {why}");
            }
        }
    }
}
