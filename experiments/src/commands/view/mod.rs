//! `isoaccel view`: the interactive session of the treelet paper in a window (winit's event
//! loop, softbuffer's CPU framebuffer), or a scripted session headless.
//!
//! Rooms: `session` (the state machine without a window: camera, iso-value, modes, adaptive
//! resolution, progressive HQ, per-frame statistics; `session/shown.rs`: the frame as shown,
//! heads-up lines, help, heat map, saves), `run` (one structure's
//! frame loop inside the catalog's visit, the final image of a script, the frames' errors),
//! `script` (the JSON script and keyframe interpolation), `nav` (orbit, pan, dolly, fly),
//! `hud` (a 5×7 bitmap font), `window` (the window as a [`run::Frontend`]).
//!
//! Choices:
//! * Frames are `harness::render`'s, one round each: an out-of-core structure shows what is
//!   loaded (red pixels, coarse levels) and its loader fills in between frames. The final
//!   image of a script and the reference images of the frames' errors are made as `render`
//!   makes its image ([`run::complete`]), so a script's final PNG is byte for byte `render`'s.
//! * The window's thread renders (rayon renders in parallel under it) and pumps the window's
//!   events between frames; a long build or `prepare` (mesh extraction) blocks the window.
//! * Tab cycles through the catalog's structures in catalog order (those meant for the
//!   volume's size; a structure file traces only as its own structure); a structure that
//!   cannot be opened is skipped with a note. Each switch builds (or opens) the structure
//!   again: nothing is cached between switches.
//! * While the camera moves, LQ frames are rendered at 1, 1/2 or 1/4 of the window's size to
//!   keep `--target-fps`, and upscaled (nearest); at rest, full size, and with HQ at rest on
//!   (the default in a window, `L` toggles, `hq_at_rest` in scripts) progressive HQ frames are
//!   averaged (a frame with data missing is shown but not averaged).
//! * The error of a frame (`rmse` in the CSV) is against the complete image of the same
//!   camera, iso-value and size (LQ; HQ of `--frames` frames for an HQ frame), rendered after
//!   the structure is left, with the script's clock stopped; heat-map frames have none.

mod hud;
mod nav;
mod run;
pub mod script;
mod session;
mod window;

use std::path::PathBuf;

use anyhow::{anyhow, bail, Context, Result};
use clap::Args;

use super::shared::{check_structure, open_input, trace_options, Stamp};
use crate::registry::{self, Input};
use crate::TraceArgs;
use run::{Clock, Frontend, Headless, Next, Part};
use session::{Config, Session};

pub use session::Row;

/// `isoaccel view`.
#[derive(Args, Debug)]
pub struct ViewArgs {
    #[command(flatten)]
    pub traced: TraceArgs,
    /// Iso-value at the start, in the file's units (default: the script's, or the middle of
    /// the volume's value range).
    #[arg(long, allow_hyphen_values = true)]
    pub iso: Option<f32>,
    /// A scripted session (JSON: camera keyframes, iso changes, structure switches, keys,
    /// saves); the program ends when the script does.
    #[arg(long)]
    pub script: Option<PathBuf>,
    /// Run the script without a window (no display needed).
    #[arg(long, requires = "script")]
    pub headless: bool,
    /// Frame rate the resolution adapts to while the camera moves.
    #[arg(long, default_value_t = 10.0)]
    pub target_fps: f64,
    /// Window (frame) size as WIDTHxHEIGHT (default: the script's, or 640x480).
    #[arg(long, value_parser = crate::parse_size)]
    pub image: Option<(usize, usize)>,
    /// HQ frames averaged when the camera rests.
    #[arg(long, default_value_t = 16)]
    pub frames: u32,
    /// Write the per-frame statistics as CSV (with each frame's error against the final image
    /// of its view).
    #[arg(long)]
    pub csv: Option<PathBuf>,
    /// Most rounds of re-tracing missing pixels for a complete image.
    #[arg(long, default_value_t = 100_000)]
    pub max_rounds: u32,
    #[command(flatten)]
    pub threads: crate::ThreadsArg,
}

/// File units to the values a structure stores.
type ToStored = Box<dyn Fn(f32) -> f32>;

/// The structure a volume opens as when none is asked for.
const DEFAULT_STRUCTURE: &str = "kdtree";

/// What a session made: a row per frame.
pub struct Outcome {
    pub rows: Vec<Row>,
}

pub fn view(a: ViewArgs) -> Result<()> {
    let out = run_session(&a)?;
    if let Some(p) = &a.csv {
        crate::io::ensure_parent(p)?;
        crate::io::write_csv(p, &out.rows).with_context(|| format!("writing {}", p.display()))?;
        println!("{}: {} frames", p.display(), out.rows.len());
    }
    Ok(())
}

/// The structures Tab cycles through for `input`.
fn cycle_of(input: &Input) -> Vec<&'static str> {
    match input {
        Input::File { structure, .. } => vec![structure.name],
        Input::Volume(v) => structures::catalog::DESCRIPTORS
            .iter()
            .filter(|d| d.suits(v.dims()))
            .map(|d| d.name)
            .collect(),
    }
}

/// Run a session (a window unless `--headless`) to its end.
pub fn run_session(a: &ViewArgs) -> Result<Outcome> {
    check_structure(&a.traced)?;
    let script = a.script.as_deref().map(script::load).transpose()?;
    let stamp = Stamp::take(&a.traced.input.volume)?;
    let input = open_input(&a.traced.input)?;
    let errors = a.csv.is_some();
    let out = session_on(a, input, trace_options(&a.traced)?, script, errors)?;
    stamp.check()?;
    Ok(out)
}

/// A session of `input` (opened with `options`) with the settings of `a` and a checked
/// script (the `interactive` experiment comes in here with a prebuilt structure file);
/// `errors`: each frame's error against the final image of its view, in its row.
pub fn session_on(
    a: &ViewArgs,
    input: Input,
    options: registry::Options,
    script: Option<script::Checked>,
    errors: bool,
) -> Result<Outcome> {
    if !(a.target_fps.is_finite() && a.target_fps > 0.0) {
        bail!(
            "--target-fps must be a positive number, got {}",
            a.target_fps
        );
    }
    if a.frames == 0 {
        bail!("--frames must be at least 1");
    }
    // Iso-values in the file's units and world points, for volumes and structure files alike
    // (a structure file's header keeps its volume's file type and placement).
    let placement = input.meta().clone();
    let range = match &input {
        Input::Volume(v) => {
            let (lo, hi) = v.value_range_f32();
            Some((
                placement.file_value(lo) as f32,
                placement.file_value(hi) as f32,
            ))
        }
        Input::File { .. } => None,
    };
    let to_stored: ToStored = {
        let m = placement.clone();
        Box::new(move |i| m.stored_iso(i))
    };
    let iso = match (a.iso, script.as_ref().and_then(|s| s.script.iso), range) {
        (Some(i), _, _) | (None, Some(i), _) => i,
        (None, None, Some((lo, hi))) => (lo + hi) * 0.5,
        (None, None, None) => bail!(
            "{}: a structure file has no value range to start from; give --iso",
            a.traced.input.volume.display()
        ),
    };
    let check_iso = |v: f32, what: &str| -> Result<()> {
        if !v.is_finite() {
            bail!("{what}: iso {v} is not a finite number");
        }
        if let Some((lo, hi)) = range {
            if v < lo || v > hi {
                bail!("{what}: iso {v} is outside the volume's range [{lo}, {hi}]");
            }
        }
        Ok(())
    };
    check_iso(
        iso,
        if a.iso.is_some() {
            "--iso"
        } else {
            "the script"
        },
    )?;
    if let Some(s) = &script {
        for (k, (_, cue)) in s.cues.iter().enumerate() {
            if let script::Cue::Iso(v) = cue {
                check_iso(*v, &format!("--script: cue {k} (in time order)"))?;
            }
        }
    }
    let cycle = cycle_of(&input);
    let size = a
        .image
        .or(script
            .as_ref()
            .and_then(|s| s.script.image.map(|[w, h]| (w, h))))
        .unwrap_or((640, 480));
    let cfg = Config {
        target_fps: a.target_fps,
        hq_frames: a.frames,
        hq_at_rest: script.as_ref().is_none_or(|s| s.script.hq_at_rest),
        budget: a.traced.input.memory,
        keep_images: errors,
        continuous: script.is_some(),
    };
    let dims = match &input {
        Input::Volume(v) => v.dims(),
        Input::File { .. } => [2; 3],
    };
    let mut session = Session::new(cfg, dims, [1.0; 3], iso);
    session.range = range;
    session.size = size;
    let mut front: Box<dyn Frontend> = if a.headless {
        Box::new(Headless)
    } else {
        Box::new(
            window::Window::open(size).map_err(|e| anyhow!("view: cannot open a window: {e}"))?,
        )
    };
    let mut clock = Clock::new(match script.as_ref().map(|s| s.script.clock) {
        Some(script::Clock::Step(s)) => Some(s),
        _ => None,
    });
    let (mut cue, mut keys) = (0usize, None);
    let place =
        |p: [f32; 3], spacing: [f32; 3]| super::render::render_point(p, spacing, &placement);
    // A volume without a structure asked for opens as `kdtree` (in core, built in a moment and
    // among the fastest to trace), not as `render`'s default `reference`, whose brute-force
    // walk through every cell is no place to start flying from; a structure file opens as
    // what it holds.
    let mut want: Option<String> = a
        .traced
        .structure
        .clone()
        .or(script.as_ref().and_then(|s| s.script.structure.clone()))
        .or_else(|| matches!(input, Input::Volume(_)).then(|| DEFAULT_STRUCTURE.to_string()));
    let mut failures = 0usize;
    loop {
        let next_input = input.clone();
        let part = Part {
            session: &mut session,
            front: front.as_mut(),
            clock: &mut clock,
            script: script.as_ref(),
            keys: &mut keys,
            place: &place,
            cue: &mut cue,
            cycle: &cycle,
            to_stored: to_stored.as_ref(),
            max_rounds: a.max_rounds,
        };
        match registry::with_structure(want.as_deref(), next_input, &options, part) {
            Ok(Ok(Next::Quit)) => break,
            Ok(Ok(Next::Switch(n))) => {
                failures = 0;
                session.note(format!("opening {n}"));
                want = Some(n);
            }
            Ok(Err(e)) => return Err(e),
            Err(e) => {
                // The first structure must open; a switch to one that cannot skips it.
                let Some(failed) = want.clone().filter(|_| !session.structure.is_empty()) else {
                    return Err(e);
                };
                failures += 1;
                if failures > cycle.len() {
                    return Err(e.context("no structure of the cycle opens"));
                }
                session.note(format!(
                    "{failed}: cannot open ({}); skipped",
                    crate::error_line(&e)
                ));
                let at = cycle.iter().position(|&c| c == failed).unwrap_or(0);
                want = Some(cycle[(at + 1) % cycle.len()].to_string());
            }
        }
    }
    Ok(Outcome { rows: session.rows })
}
