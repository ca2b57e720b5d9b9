//! The script of a scripted session (`isoaccel view --script FILE`): JSON read with serde,
//! checked as a whole before the session starts (every problem names the field and its place),
//! and the camera at any time by linear interpolation between keyframes.
//!
//! ```json
//! {
//!   "image": [320, 240],
//!   "clock": "wall",
//!   "iso": 16,
//!   "end": 8.0,
//!   "camera": [
//!     { "t": 0, "view": "overview" },
//!     { "t": 4, "eye": [300, -200, 250], "target": [64, 64, 64], "fov": 40 },
//!     { "t": 8, "view": "zoom" }
//!   ],
//!   "events": [
//!     { "t": 2.5, "iso": 20 },
//!     { "t": 5, "structure": "wald" },
//!     { "t": 6, "key": "H" },
//!     { "t": 7, "screenshot": "shot.png" }
//!   ],
//!   "final": { "quality": "lq", "frames": 16, "save": "final.png" }
//! }
//! ```
//!
//! * `clock`: `"wall"` (default: script time is wall-clock time since the session started, so
//!   slow frames skip ahead as a user would see) or `{"step": S}` (every frame advances the
//!   script by S seconds: the same frames on any machine, for tests).
//! * `camera`: keyframes at increasing `t`; each is a named `view` (`overview`, `zoom`), or an
//!   `eye` and a `target` (world space, as `render --eye/--target`), or a view with `eye`,
//!   `target` or `fov` overriding it. Between keyframes eye, target and field of view are
//!   interpolated linearly (`eye_box` and `target_box` give them as fractions of the
//!   volume's world box instead, so that one script fits a volume of any size); before the first and after the last the camera holds. Without
//!   keyframes the camera is the window's (keys and mouse).
//! * `events`: at time `t`, exactly one of `iso` (file units), `structure` (a catalog name),
//!   `key` (a key of the viewer's key table, as the window would send it: see [`KEYS`]),
//!   `save` (the current frame as rendered, PNG) or `screenshot` (the frame as shown, with the
//!   heads-up line, PNG).
//! * `end`: when the session ends (default: the last keyframe or event). Then the final image
//!   of the view is rendered as `isoaccel render` renders it (until complete, `final.quality`,
//!   `final.frames` HQ frames) and written to `final.save` if given; the program exits.
//! * `hq_at_rest`: render progressive HQ while the camera rests (default false in scripts).

use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context, Result};
use glam::Vec3;
use harness::render::Camera;
use serde::Deserialize;

/// The keys a script's `key` event may name: the viewer's key table.
pub const KEYS: &[&str] = &[
    "W", "A", "S", "D", "Q", "E", "R", "1", "2", "Up", "Down", "Tab", "H", "F1", "P", "L",
];

/// A script as read from its file. A field left out is `None` (serde's rule for `Option`) or
/// its `#[serde(default)]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Script {
    /// Frame size as `[width, height]` (default: `--image`, or the window's size).
    pub image: Option<[usize; 2]>,
    #[serde(default)]
    pub clock: Clock,
    /// The iso-value at the start (file units; default `--iso`).
    pub iso: Option<f32>,
    /// The structure at the start (default `--structure`).
    pub structure: Option<String>,
    pub end: Option<f64>,
    #[serde(default)]
    pub camera: Vec<Keyframe>,
    #[serde(default)]
    pub events: Vec<Event>,
    #[serde(default, rename = "final")]
    pub final_image: FinalImage,
    #[serde(default)]
    pub hq_at_rest: bool,
}

/// How script time advances.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields, rename_all = "lowercase")]
pub enum Clock {
    /// Wall-clock seconds since the session started.
    #[default]
    Wall,
    /// A fixed number of script seconds per frame.
    Step(f64),
}

/// A camera keyframe.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Keyframe {
    pub t: f64,
    pub view: Option<String>,
    pub eye: Option<[f32; 3]>,
    pub target: Option<[f32; 3]>,
    pub fov: Option<f32>,
    /// Eye and target as fractions of the volume's world box (0 to 1 per axis inside it):
    /// the same path on a volume of any size.
    pub eye_box: Option<[f32; 3]>,
    pub target_box: Option<[f32; 3]>,
}

/// A timed event, as written: exactly one action field is set.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Event {
    pub t: f64,
    pub iso: Option<f32>,
    pub structure: Option<String>,
    pub key: Option<String>,
    pub save: Option<PathBuf>,
    pub screenshot: Option<PathBuf>,
}

/// What an event does, once checked.
#[derive(Debug, Clone, PartialEq)]
pub enum Cue {
    Iso(f32),
    Structure(String),
    /// A name of [`KEYS`].
    Key(&'static str),
    Save(PathBuf),
    Screenshot(PathBuf),
}

/// The image made when a script ends.
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct FinalImage {
    /// `lq` (default) or `hq`.
    pub quality: Option<String>,
    /// HQ frames averaged (default 16, as `render --frames`).
    pub frames: Option<u32>,
    /// Where to write it (PNG).
    pub save: Option<PathBuf>,
}

impl FinalImage {
    /// Whether the final image is HQ.
    pub fn hq(&self) -> bool {
        self.quality.as_deref() == Some("hq")
    }
}

/// A checked script: events sorted by time, each with its cue.
#[derive(Debug, Clone)]
pub struct Checked {
    pub script: Script,
    pub cues: Vec<(f64, Cue)>,
    /// When the session ends.
    pub end: f64,
}

/// Read and check a script file.
pub fn load(path: &Path) -> Result<Checked> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("--script {}: cannot read it", path.display()))?;
    parse(&text).with_context(|| format!("--script {}", path.display()))
}

/// Parse and check a script's text.
pub fn parse(text: &str) -> Result<Checked> {
    let script: Script =
        serde_json::from_str(text).map_err(|e| anyhow!("not a session script: {e}"))?;
    check(script)
}

fn finite_time(t: f64, what: &str) -> Result<()> {
    if !(t.is_finite() && t >= 0.0) {
        bail!("{what}: t must be a time of at least 0 seconds, got {t}");
    }
    Ok(())
}

fn check(script: Script) -> Result<Checked> {
    if let Some([w, h]) = script.image {
        if w == 0 || h == 0 || w > 16384 || h > 16384 {
            bail!("image: {w}x{h} must be between 1 and 16384 pixels per side");
        }
    }
    if let Clock::Step(s) = script.clock {
        if !(s.is_finite() && s > 0.0) {
            bail!("clock: step must be a positive number of seconds, got {s}");
        }
    }
    if let Some(i) = script.iso {
        if !i.is_finite() {
            bail!("iso: {i} is not a finite number");
        }
    }
    if let Some(s) = &script.structure {
        crate::registry::check_name(s).context("structure")?;
    }
    let mut last = -1.0f64;
    for (k, f) in script.camera.iter().enumerate() {
        let what = format!("camera[{k}]");
        finite_time(f.t, &what)?;
        if f.t <= last {
            bail!(
                "{what}: keyframe times must increase (t {} after {last})",
                f.t
            );
        }
        last = f.t;
        match &f.view {
            Some(v) if v != "overview" && v != "zoom" => {
                bail!("{what}: unknown view `{v}` (expected overview or zoom)")
            }
            None if (f.eye.is_none() && f.eye_box.is_none())
                || (f.target.is_none() && f.target_box.is_none()) =>
            {
                bail!("{what}: give a view (overview, zoom), or both eye and target")
            }
            _ => {}
        }
        if (f.eye.is_some() && f.eye_box.is_some())
            || (f.target.is_some() && f.target_box.is_some())
        {
            bail!("{what}: give eye or eye_box, target or target_box, not both");
        }
        for (name, p) in [
            ("eye", f.eye),
            ("target", f.target),
            ("eye_box", f.eye_box),
            ("target_box", f.target_box),
        ] {
            if p.is_some_and(|p| p.iter().any(|c| !c.is_finite())) {
                bail!("{what}: {name} must be three finite numbers");
            }
        }
        if f.eye.is_some() && f.eye == f.target {
            bail!("{what}: eye and target are the same point");
        }
        if let Some(fov) = f.fov {
            if !(fov > 0.0 && fov < 180.0) {
                bail!("{what}: fov must be between 0 and 180 degrees, got {fov}");
            }
        }
    }
    let mut cues = Vec::new();
    for (k, e) in script.events.iter().enumerate() {
        let what = format!("events[{k}]");
        finite_time(e.t, &what)?;
        let mut set: Vec<Cue> = Vec::new();
        if let Some(i) = e.iso {
            if !i.is_finite() {
                bail!("{what}: iso {i} is not a finite number");
            }
            set.push(Cue::Iso(i));
        }
        if let Some(s) = &e.structure {
            crate::registry::check_name(s).with_context(|| format!("{what}: structure"))?;
            set.push(Cue::Structure(s.clone()));
        }
        if let Some(key) = &e.key {
            let Some(&known) = KEYS.iter().find(|k| k.eq_ignore_ascii_case(key)) else {
                bail!(
                    "{what}: unknown key `{key}` (the keys: {})",
                    KEYS.join(", ")
                );
            };
            set.push(Cue::Key(known));
        }
        for (name, p, cue) in [
            ("save", &e.save, Cue::Save as fn(PathBuf) -> Cue),
            ("screenshot", &e.screenshot, Cue::Screenshot),
        ] {
            if let Some(p) = p {
                png_name(p, &format!("{what}: {name}"))?;
                set.push(cue(p.clone()));
            }
        }
        if set.len() != 1 {
            bail!(
                "{what}: give exactly one of iso, structure, key, save, screenshot (got {})",
                set.len()
            );
        }
        cues.push((e.t, set.remove(0)));
    }
    // Stable: events at the same time keep their order in the file.
    cues.sort_by(|a, b| a.0.total_cmp(&b.0));
    let f = &script.final_image;
    if let Some(q) = &f.quality {
        if q != "lq" && q != "hq" {
            bail!("final: quality `{q}` (expected lq or hq)");
        }
    }
    if f.frames == Some(0) {
        bail!("final: frames must be at least 1");
    }
    if let Some(p) = &f.save {
        png_name(p, "final: save")?;
    }
    let latest = script
        .camera
        .iter()
        .map(|k| k.t)
        .chain(cues.iter().map(|c| c.0))
        .fold(0.0f64, f64::max);
    let end = match script.end {
        Some(e) => {
            finite_time(e, "end")?;
            if e < latest {
                bail!("end: {e} s is before the last keyframe or event ({latest} s)");
            }
            e
        }
        None => latest,
    };
    Ok(Checked { script, cues, end })
}

fn png_name(p: &Path, what: &str) -> Result<()> {
    if !p.extension().is_some_and(|e| e.eq_ignore_ascii_case("png")) {
        bail!("{what}: {} is not a .png name", p.display());
    }
    Ok(())
}

/// A keyframe's camera: its view (or `overview`) with `eye`, `target` and `fov` overriding it;
/// `place` maps a world-space point into the renderer's frame (as `render --eye` does).
pub fn keyframe_camera(
    k: &Keyframe,
    dims: [usize; 3],
    spacing: [f32; 3],
    place: &dyn Fn([f32; 3]) -> Result<Vec3>,
) -> Result<Camera> {
    let name = k.view.as_deref().unwrap_or("overview");
    let mut cam = Camera::named(name, dims, spacing)
        .ok_or_else(|| anyhow!("camera: the renderer has no view `{name}`"))?;
    if let Some(e) = k.eye {
        cam.eye = place(e)?;
    }
    if let Some(t) = k.target {
        cam.target = place(t)?;
    }
    let (lo, hi) = harness::render::world_box(dims, spacing);
    if let Some(e) = k.eye_box {
        cam.eye = lo + (hi - lo) * Vec3::from(e);
    }
    if let Some(t) = k.target_box {
        cam.target = lo + (hi - lo) * Vec3::from(t);
    }
    if let Some(f) = k.fov {
        cam.fov_y = f;
    }
    if cam.eye == cam.target {
        bail!("camera at t {}: eye and target are the same point", k.t);
    }
    Ok(cam)
}

/// The camera at time `t` of keyframes `(time, camera)` in increasing time (`None`: no
/// keyframes). Linear in eye, target and field of view; holds before the first and after the
/// last; exactly a keyframe's camera at its time.
pub fn camera_at(keys: &[(f64, Camera)], t: f64) -> Option<Camera> {
    let first = keys.first()?;
    if t <= first.0 {
        return Some(first.1);
    }
    for w in keys.windows(2) {
        let ((t0, a), (t1, b)) = (w[0], w[1]);
        if t < t1 {
            let s = ((t - t0) / (t1 - t0)) as f32;
            return Some(Camera {
                eye: a.eye.lerp(b.eye, s),
                target: a.target.lerp(b.target, s),
                up: a.up,
                fov_y: a.fov_y + (b.fov_y - a.fov_y) * s,
            });
        }
    }
    keys.last().map(|k| k.1)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn err(text: &str) -> String {
        format!("{:#}", parse(text).unwrap_err())
    }

    #[test]
    fn a_full_script_parses_and_sorts_its_events() {
        let c = parse(
            r#"{"clock": {"step": 0.5}, "camera": [{"t": 0, "view": "overview"},
                {"t": 2, "eye": [1,2,3], "target": [0,0,0]}],
                "events": [{"t": 1.5, "key": "tab"}, {"t": 1, "iso": 20},
                {"t": 3, "save": "a.png"}], "final": {"quality": "hq", "frames": 4}}"#,
        )
        .unwrap();
        assert_eq!(c.script.clock, Clock::Step(0.5));
        assert_eq!(c.end, 3.0);
        assert_eq!(c.cues[0], (1.0, Cue::Iso(20.0)));
        assert_eq!(c.cues[1], (1.5, Cue::Key("Tab")));
        assert!(c.script.final_image.hq());
    }

    #[test]
    fn bad_scripts_name_their_problem() {
        assert!(err("{").contains("not a session script"));
        assert!(err(r#"{"camra": []}"#).contains("unknown field `camra`"));
        assert!(err(r#"{"events": [{"t": 1, "key": "F13"}]}"#).contains("unknown key `F13`"));
        assert!(err(r#"{"events": [{"t": 1}]}"#).contains("exactly one of"));
        assert!(err(r#"{"events": [{"t": 1, "iso": 2, "key": "H"}]}"#).contains("exactly one"));
        assert!(err(r#"{"events": [{"t": -1, "iso": 2}]}"#).contains("events[0]: t must be"));
        assert!(err(r#"{"events": [{"t": 1, "structure": "nope"}]}"#).contains("nope"));
        assert!(err(r#"{"camera": [{"t": 1, "view": "top"}]}"#).contains("unknown view `top`"));
        assert!(err(r#"{"camera": [{"t": 1, "eye": [1,1,1]}]}"#).contains("both eye and target"));
        assert!(
            err(r#"{"camera": [{"t": 1, "view": "zoom"}, {"t": 1, "view": "zoom"}]}"#)
                .contains("must increase")
        );
        assert!(err(r#"{"clock": {"step": 0}}"#).contains("step must be a positive"));
        assert!(err(r#"{"end": 1, "events": [{"t": 2, "iso": 1}]}"#).contains("before the last"));
        assert!(err(r#"{"final": {"save": "x.jpg"}}"#).contains("not a .png name"));
        assert!(err(r#"{"final": {"quality": "best"}}"#).contains("quality `best`"));
    }

    #[test]
    fn cameras_interpolate_between_keyframes_and_hold_outside() {
        let a = Camera::overview([8; 3], [1.0; 3]);
        let b = Camera {
            eye: a.eye + Vec3::new(10.0, 0.0, 0.0),
            fov_y: 60.0,
            ..a
        };
        let keys = [(1.0, a), (3.0, b)];
        assert_eq!(camera_at(&keys, 0.0), Some(a));
        assert_eq!(camera_at(&keys, 1.0), Some(a));
        let mid = camera_at(&keys, 2.0).unwrap();
        assert!((mid.eye - (a.eye + Vec3::new(5.0, 0.0, 0.0))).length() < 1e-4);
        assert!((mid.fov_y - 50.0).abs() < 1e-4);
        assert_eq!(camera_at(&keys, 3.0), Some(b));
        assert_eq!(camera_at(&keys, 9.0), Some(b));
        assert_eq!(camera_at(&[], 1.0), None);
    }
}
