//! Frames: what to render, the tile loop over rayon, single and progressive frames, and the
//! out-of-core loop that re-traces missing pixels until the view is complete.

use std::time::{Duration, Instant};
use structures::accel::Tracing;

use rayon::prelude::*;
use structures::accel::{Accelerator, NoStats, PerRay, RayCounters, Stats, Totals};

use super::shade::{finish, shade, surface, Mapping, Pending};
use super::{Camera, Quality, PACKET_H, PACKET_W};
use structures::accel::{Outcome, Visibility};
use structures::Ray;

/// Tile edge in pixels.
pub const TILE: usize = 16;
/// What to render.
#[derive(Clone, Copy, Debug)]
pub struct Settings {
    pub width: usize,
    pub height: usize,
    pub camera: Camera,
    pub quality: Quality,
    /// World-space size of a voxel step per axis.
    pub spacing: [f32; 3],
    /// Keep per-pixel counters (slower than not; rays are then traced one by one, since
    /// counters are per ray).
    pub counters: bool,
    /// Trace blocks of [`PACKET_W`] × [`PACKET_H`] pixels as packets
    /// ([`Accelerator::intersect_packet`], then `occluded_packet` for their shadow rays);
    /// `false`: one ray at a time. The image is the same either way, bit for bit.
    pub packets: bool,
}

/// One rendered frame.
#[derive(Clone, Debug)]
pub struct Frame {
    pub width: usize,
    pub height: usize,
    /// Linear RGB in [0, 1], row-major, y down.
    pub rgb: Vec<[f32; 3]>,
    /// Per-pixel counters (primary and shadow rays together), when asked for: a pixel's are
    /// those of the round that traced it last.
    pub counters: Option<Vec<RayCounters>>,
    /// Counters summed over the frame (zero unless `counters`).
    pub totals: Totals,
    /// Rays traced (primary plus shadow).
    pub rays: u64,
    /// Pixels whose primary ray hit the surface.
    pub hits: u64,
    /// Pixels painted red: their data was not loaded yet.
    pub missing: u64,
    /// Per pixel: [`PIXEL_BACKGROUND`], [`PIXEL_HIT`] or [`PIXEL_MISSING`].
    pub state: Vec<u8>,
    /// Wall-clock seconds of the frame.
    pub seconds: f64,
    /// Levels of detail usable when the frame started (a lower bound of those its rays used;
    /// [`Residency::lod_loaded`](structures::Residency)), and the structure's levels in all.
    pub lod_loaded: u8,
    pub lod_levels: u8,
}

impl Frame {
    /// A frame of `width × height` pixels not traced yet: black, background, no rays.
    pub fn blank(width: usize, height: usize) -> Frame {
        let n = width * height;
        Frame {
            width,
            height,
            rgb: vec![[0.0; 3]; n],
            counters: None,
            totals: Totals::default(),
            rays: 0,
            hits: 0,
            missing: 0,
            state: vec![PIXEL_BACKGROUND; n],
            seconds: 0.0,
            lod_loaded: 0,
            lod_levels: 0,
        }
    }
}

/// A pixel whose primary ray missed the surface.
pub const PIXEL_BACKGROUND: u8 = 0;
/// A pixel whose primary ray hit the surface.
pub const PIXEL_HIT: u8 = 1;
/// A pixel whose data was not loaded yet (painted red).
pub const PIXEL_MISSING: u8 = 2;

/// What one tile traced: the frame index, colour and state of each pixel it traced (pixels
/// kept from the previous round are not in it), their counters when asked for, and its sums.
struct TileOut {
    pixels: Vec<(usize, [f32; 3], u8)>,
    counters: Vec<RayCounters>,
    totals: Totals,
    rays: u64,
}

/// Which tiles of a frame a process renders (image-parallel rendering): tiles `rank`,
/// `rank + ranks`, `rank + 2·ranks`, … in row-major tile order; [`Share::ALL`] renders all.
/// The pixels of other tiles are left black with [`PIXEL_BACKGROUND`] state and no rays.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Share {
    pub rank: usize,
    pub ranks: usize,
}

impl Share {
    /// Every tile: one process.
    pub const ALL: Share = Share { rank: 0, ranks: 1 };

    /// Whether tile number `tile` is this share's.
    #[inline]
    pub fn has(&self, tile: usize) -> bool {
        tile % self.ranks == self.rank
    }
}

/// Which pixels of a frame a round traces.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Retrace {
    /// Every pixel.
    All,
    /// Only the pixels the previous round left missing; the others keep their colour.
    Missing,
}

/// Pixels of a packet: a block of `PACKET_W × PACKET_H` traced together (primary rays, then
/// their shadow rays) through [`Accelerator::intersect_packet`]; that they fill a packet's
/// lanes is checked where they are defined.
const PACKET: usize = PACKET_W * PACKET_H;
const _: () = assert!(TILE.is_multiple_of(PACKET_W) && TILE.is_multiple_of(PACKET_H));

fn render_tile<A: Accelerator>(
    acc: &A,
    s: &Settings,
    map: &Mapping,
    index: usize,
    frame: u32,
    keep: Option<&[u8]>,
) -> TileOut {
    let tiles_x = s.width.div_ceil(TILE);
    let (x0, y0) = ((index % tiles_x) * TILE, (index / tiles_x) * TILE);
    let (x1, y1) = ((x0 + TILE).min(s.width), (y0 + TILE).min(s.height));
    let n = (x1 - x0) * (y1 - y0);
    let mut out = TileOut {
        pixels: Vec::with_capacity(n),
        counters: Vec::with_capacity(if s.counters { n } else { 0 }),
        totals: Totals::default(),
        rays: 0,
    };
    let put =
        |out: &mut TileOut, (x, y): (usize, usize), (c, hit, missing): ([f32; 3], bool, bool)| {
            let state = if missing {
                PIXEL_MISSING
            } else if hit {
                PIXEL_HIT
            } else {
                PIXEL_BACKGROUND
            };
            out.pixels.push((y * s.width + x, c, state));
        };
    // The pixels to trace, in blocks; a pixel that is final in the previous round keeps its
    // colour (it is not traced, and the frame keeps what it holds there).
    let mut block = Vec::with_capacity(PACKET);
    for by in (y0..y1).step_by(PACKET_H) {
        for bx in (x0..x1).step_by(PACKET_W) {
            block.clear();
            for y in by..(by + PACKET_H).min(y1) {
                for x in bx..(bx + PACKET_W).min(x1) {
                    if keep.is_none_or(|k| k[y * s.width + x] == PIXEL_MISSING) {
                        block.push((x, y));
                    }
                }
            }
            if s.counters || !s.packets {
                // Counters are per ray: single rays.
                for &(x, y) in &block {
                    let r = if s.counters {
                        let mut px = PerRay::default();
                        let r = shade(acc, s, map, (x, y, frame), &mut px, &mut out.rays);
                        let pc = px.take();
                        out.totals.record(&pc);
                        out.counters.push(pc);
                        r
                    } else {
                        shade(acc, s, map, (x, y, frame), &mut NoStats, &mut out.rays)
                    };
                    put(&mut out, (x, y), r);
                }
            } else {
                for (xy, r) in shade_packet(acc, s, map, &block, frame, &mut out.rays) {
                    put(&mut out, xy, r);
                }
            }
        }
    }
    out
}

/// Shade the pixels of `block` (at most [`PACKET`]) of `frame` with packets of rays: the
/// primary rays together, then the shadow rays of those that need one. Returns each pixel with
/// what [`shade`] returns for it.
fn shade_packet<A: Accelerator>(
    acc: &A,
    s: &Settings,
    map: &Mapping,
    block: &[(usize, usize)],
    frame: u32,
    rays: &mut u64,
) -> impl Iterator<Item = ((usize, usize), ([f32; 3], bool, bool))> {
    let n = block.len();
    debug_assert!(n <= PACKET);
    let mut primary = [Ray::infinite(glam::Vec3::ZERO, glam::Vec3::X); PACKET];
    let mut od = [(glam::Vec3::ZERO, glam::Vec3::ZERO); PACKET];
    for (m, &(x, y)) in block.iter().enumerate() {
        let (o, d, r) = map.primary(x, y);
        (od[m], primary[m]) = ((o, d), r);
    }
    let mut hits = [Outcome::Miss; PACKET];
    acc.intersect_packet(&primary[..n], &mut hits[..n], &mut NoStats);
    *rays += n as u64;
    let mut done = [([0.0f32; 3], false, false); PACKET];
    let mut shadow = [primary[0]; PACKET];
    let mut waiting = [(0usize, glam::Vec3::ZERO, glam::Vec3::ZERO); PACKET];
    let mut w = 0;
    for (m, &(x, y)) in block.iter().enumerate() {
        match surface(s, map, (x, y, frame), od[m], &hits[m]) {
            Pending::Done(c, hit, missing) => done[m] = (c, hit, missing),
            Pending::Shadow { ray, shadowed, lit } => {
                shadow[w] = ray;
                waiting[w] = (m, shadowed, lit);
                w += 1;
            }
        }
    }
    if w > 0 {
        let mut vis = [Visibility::Clear; PACKET];
        acc.occluded_packet(&shadow[..w], &mut vis[..w], &mut NoStats);
        *rays += w as u64;
        for (&(m, shadowed, lit), v) in waiting[..w].iter().zip(vis) {
            done[m] = finish(shadowed, lit, v);
        }
    }
    let block: [(usize, usize); PACKET] =
        std::array::from_fn(|m| block.get(m).copied().unwrap_or_default());
    (0..n).map(move |m| (block[m], done[m]))
}

/// Render one frame (frame number `frame` chooses the area-light samples in HQ).
pub fn render_frame<A: Accelerator>(acc: &A, s: &Settings, frame: u32) -> Frame {
    render_frame_over(acc, s, frame, None, Retrace::All, Share::ALL)
}

/// Rounds without fewer missing pixels after which [`render_until_complete`] gives up: a
/// memory budget smaller than one ray's working set never lets that ray complete.
pub const STALL_ROUNDS: u32 = 200;

/// Render until no pixel is missing (out-of-core structures): each round re-traces only the
/// pixels still missing and keeps the others, then waits up to `wait` for the loader before
/// the next round. `on_round` sees every round's frame (red pixels filling in). Returns the
/// final frame and the number of rounds; stops after `max_rounds`, or after [`STALL_ROUNDS`]
/// rounds without progress, even if pixels are still missing (check [`Frame::missing`]).
/// In-core structures finish in one round. A structure with levels of detail is rendered
/// whole once per level as its levels complete (the coarse-to-fine sequence of the treelet
/// paper's Figure 1), until the finest is complete or its loading stops.
pub fn render_until_complete<A: Accelerator>(
    acc: &A,
    s: &Settings,
    max_rounds: u32,
    wait: Duration,
    on_round: impl FnMut(u32, &Frame),
) -> (Frame, u32) {
    render_frame_until_complete(acc, s, 0, max_rounds, wait, on_round)
}

/// [`render_until_complete`] of frame number `frame` (its area-light samples in HQ).
pub fn render_frame_until_complete<A: Accelerator>(
    acc: &A,
    s: &Settings,
    frame: u32,
    max_rounds: u32,
    wait: Duration,
    on_round: impl FnMut(u32, &Frame),
) -> (Frame, u32) {
    render_share_until_complete(acc, s, frame, Share::ALL, max_rounds, wait, on_round)
}

/// [`render_frame_until_complete`] of the tiles of `share` only (image-parallel rendering).
pub fn render_share_until_complete<A: Accelerator>(
    acc: &A,
    s: &Settings,
    frame: u32,
    share: Share,
    max_rounds: u32,
    wait: Duration,
    mut on_round: impl FnMut(u32, &Frame),
) -> (Frame, u32) {
    // A structure with levels of detail (`treelet`) never misses a pixel: it renders the
    // levels loaded so far. Its image is rendered whole again while the frame shown was
    // rendered with fewer than all levels.
    let mut f = render_frame_over(acc, s, frame, None, Retrace::All, share);
    on_round(0, &f);
    let mut rounds = 1;
    let (mut fewest, mut since) = (f.missing, 0);
    loop {
        let lod_pending = f.lod_loaded < f.lod_levels;
        if (f.missing == 0 && !lod_pending) || rounds >= max_rounds || since >= STALL_ROUNDS {
            break;
        }
        let retrace = if lod_pending {
            // Wait until more levels are usable than the frame had (or all are), as long as
            // bytes keep arriving, then render every pixel again.
            let (mut bytes, mut idle) = (acc.residency().loaded_bytes, 0);
            while acc.residency().lod_loaded <= f.lod_loaded && !acc.wait_complete(wait) {
                let now = acc.residency().loaded_bytes;
                idle = if now == bytes { idle + 1 } else { 0 };
                bytes = now;
                if idle >= STALL_ROUNDS {
                    break;
                }
            }
            if acc.residency().lod_loaded <= f.lod_loaded {
                since = STALL_ROUNDS; // loading has stopped (an error or a budget)
            }
            Retrace::All
        } else {
            acc.wait_complete(wait);
            Retrace::Missing
        };
        // The round draws into the frame shown so far: one frame in memory, not two.
        let (rays, seconds, mut totals) = (f.rays, f.seconds, f.totals);
        let next = render_frame_over(acc, s, frame, Some(f), retrace, share);
        totals.merge(&next.totals);
        f = Frame {
            rays: rays + next.rays,
            seconds: seconds + next.seconds,
            totals,
            ..next
        };
        on_round(rounds, &f);
        rounds += 1;
        if lod_pending {
            continue;
        }
        if f.missing < fewest {
            (fewest, since) = (f.missing, 0);
        } else {
            since += 1;
        }
    }
    (f, rounds)
}

/// One round of frame number `frame`: into `base` (the previous round's frame, whose buffers
/// it reuses) or a new frame. With [`Retrace::Missing`] only the pixels `base` has missing are
/// traced and the others keep their colour, state and counters (those of the round that traced
/// them). The frame returned has this round's `rays`, `seconds` and `totals`, and `hits` and
/// `missing` over all its pixels.
fn render_frame_over<A: Accelerator>(
    acc: &A,
    s: &Settings,
    frame: u32,
    base: Option<Frame>,
    retrace: Retrace,
    share: Share,
) -> Frame {
    assert!(s.width > 0 && s.height > 0, "image size must be positive");
    let start = Instant::now();
    // Read before `frame_start`, which may only see more levels.
    let residency = acc.residency();
    acc.frame_start();
    let map = Mapping::new(s);
    let n = s.width * s.height;
    let mut f = base.unwrap_or_else(|| Frame::blank(s.width, s.height));
    assert!(
        f.width == s.width && f.height == s.height && f.rgb.len() == n && f.state.len() == n,
        "a round draws into a frame of its own size"
    );
    if s.counters && f.counters.is_none() {
        f.counters = Some(vec![RayCounters::default(); n]);
    }
    // The states of the previous round, read by every tile while they write the frame.
    let keep = (retrace == Retrace::Missing).then(|| f.state.clone());
    let tiles = s.width.div_ceil(TILE) * s.height.div_ceil(TILE);
    // Each tile writes its pixels into the frame as it finishes: only the tiles being traced
    // hold pixels of their own.
    let sink = std::sync::Mutex::new((
        &mut f.rgb,
        &mut f.state,
        f.counters.as_mut(),
        Totals::default(),
        0u64,
    ));
    (0..tiles)
        .into_par_iter()
        .filter(|&i| share.has(i))
        .for_each(|i| {
            let t = render_tile(acc, s, &map, i, frame, keep.as_deref());
            let mut g = sink.lock().unwrap_or_else(|e| e.into_inner());
            let (rgb, state, counters, totals, rays) = &mut *g;
            for (k, &(p, c, st)) in t.pixels.iter().enumerate() {
                rgb[p] = c;
                state[p] = st;
                if let Some(cs) = counters.as_mut() {
                    cs[p] = t.counters[k];
                }
            }
            totals.merge(&t.totals);
            *rays += t.rays;
        });
    let (_, _, _, totals, rays) = sink.into_inner().unwrap_or_else(|e| e.into_inner());
    f.totals = totals;
    f.rays = rays;
    f.hits = f.state.iter().filter(|&&v| v == PIXEL_HIT).count() as u64;
    f.missing = f.state.iter().filter(|&&v| v == PIXEL_MISSING).count() as u64;
    f.lod_loaded = residency.lod_loaded;
    f.lod_levels = residency.lod_levels;
    f.seconds = start.elapsed().as_secs_f64();
    f
}

/// How long [`render_progressive`] re-traces the missing pixels of each frame: at most
/// `max_rounds` rounds, waiting up to `wait` for the loader between rounds (as
/// [`render_until_complete`]).
#[derive(Clone, Copy, Debug)]
pub struct Completion {
    pub max_rounds: u32,
    pub wait: Duration,
}

/// What [`render_progressive`] made: the average of the complete frames, and the rounds each
/// frame took (one per frame in-core).
#[derive(Clone, Debug)]
pub struct Progressive {
    /// The running average. [`Frame::missing`] is 0 when every frame completed; otherwise it is
    /// the missing pixels of the frame that did not (the last of `rounds`), which is not in the
    /// average.
    pub frame: Frame,
    /// Rounds per frame, frame 0 first; as many as frames rendered.
    pub rounds: Vec<u32>,
}

impl Progressive {
    /// Whether every frame was complete (no pixel missing) before it was averaged in.
    pub fn complete(&self) -> bool {
        self.frame.missing == 0
    }
}

/// Render `frames` frames and average them (progressive soft shadows in HQ); `on_frame` sees
/// the running average after each frame. Every frame is rendered until complete (its missing
/// pixels re-traced round by round, as [`render_until_complete`], with the frame's own light
/// samples) before it is averaged in, so an out-of-core structure averages the same frames as
/// an in-core one. Stops at the first frame that does not complete within `until`.
pub fn render_progressive<A: Accelerator>(
    acc: &A,
    s: &Settings,
    frames: u32,
    until: Completion,
    mut on_frame: impl FnMut(u32, &Frame),
) -> Progressive {
    let first = render_frame_until_complete(acc, s, 0, until.max_rounds, until.wait, |_, _| {});
    on_frame(0, &first.0);
    render_progressive_from(acc, s, first, frames, until, on_frame)
}

/// [`render_progressive`] from frame 0 already rendered until complete (`first`: the frame and
/// its rounds, as [`render_until_complete`] returns them).
pub fn render_progressive_from<A: Accelerator>(
    acc: &A,
    s: &Settings,
    first: (Frame, u32),
    frames: u32,
    until: Completion,
    on_frame: impl FnMut(u32, &Frame),
) -> Progressive {
    let next = |k| render_frame_until_complete(acc, s, k, until.max_rounds, until.wait, |_, _| {});
    progressive_over(first, frames, next, on_frame)
}

/// The average of frame 0 (`first`, rendered until complete, and its rounds) and frames
/// `1..frames` as `next(k)` renders them until complete: [`render_progressive_from`] for any
/// way of rendering a frame (a share of the tiles, the parts of a distributed volume).
pub fn progressive_over(
    first: (Frame, u32),
    frames: u32,
    mut next: impl FnMut(u32) -> (Frame, u32),
    mut on_frame: impl FnMut(u32, &Frame),
) -> Progressive {
    let (mut acc_frame, r0) = first;
    let mut rounds = vec![r0];
    if acc_frame.missing > 0 {
        return Progressive {
            frame: acc_frame,
            rounds,
        };
    }
    for k in 1..frames.max(1) {
        let (f, r) = next(k);
        rounds.push(r);
        acc_frame.totals.merge(&f.totals);
        acc_frame.rays += f.rays;
        acc_frame.seconds += f.seconds;
        if f.missing > 0 {
            acc_frame.missing = f.missing;
            break;
        }
        let w = 1.0 / (k + 1) as f32;
        for (a, b) in acc_frame.rgb.iter_mut().zip(&f.rgb) {
            for c in 0..3 {
                a[c] += (b[c] - a[c]) * w;
            }
        }
        acc_frame.hits = f.hits;
        on_frame(k, &acc_frame);
    }
    Progressive {
        frame: acc_frame,
        rounds,
    }
}

/// Why [`render_complete`] could not make a view complete.
#[derive(Debug, thiserror::Error)]
pub enum Incomplete {
    #[error("{structure}: loading failed: {why}")]
    LoadFailed { structure: String, why: String },
    #[error(
        "{structure}: view not complete after {rounds} rounds ({missing} pixels missing, \
         {loaded} of {levels} levels of detail); is --memory too small for the view?"
    )]
    Stalled {
        structure: String,
        rounds: u32,
        missing: u64,
        loaded: u8,
        levels: u8,
    },
    #[error("{structure}: HQ frame {frame} of {frames} did not complete; is --memory too small?")]
    Frame {
        structure: String,
        frame: usize,
        frames: u32,
    },
}

/// A view made complete by [`render_complete`].
#[derive(Clone, Debug)]
pub struct Complete {
    /// The frame (the average of `frames` frames in HQ).
    pub frame: Frame,
    /// Rounds per frame, frame 0 first.
    pub rounds: Vec<u32>,
    /// Seconds to the end of frame 0's first round.
    pub first_round_seconds: f64,
}

/// Render `s` until no pixel is missing and every level of detail is in (out-of-core
/// structures), then `frames - 1` more frames the same way averaged in (HQ's soft shadows):
/// the image `render` makes, or why it cannot be made (a loader's error, no progress within
/// `until`).
pub fn render_complete<A: Accelerator>(
    acc: &A,
    s: &Settings,
    frames: u32,
    until: Completion,
) -> Result<Complete, Incomplete> {
    let start = Instant::now();
    let mut first = None;
    let (f, r0) = render_until_complete(acc, s, until.max_rounds, until.wait, |_, _| {
        first.get_or_insert(start.elapsed().as_secs_f64());
    });
    let structure = || acc.name().to_string();
    if let Some(why) = acc.load_error() {
        return Err(Incomplete::LoadFailed {
            structure: structure(),
            why,
        });
    }
    if f.missing > 0 || f.lod_loaded < f.lod_levels {
        return Err(Incomplete::Stalled {
            structure: structure(),
            rounds: r0,
            missing: f.missing,
            loaded: f.lod_loaded,
            levels: f.lod_levels,
        });
    }
    let p = render_progressive_from(acc, s, (f, r0), frames, until, |_, _| {});
    if !p.complete() {
        return Err(Incomplete::Frame {
            structure: structure(),
            frame: p.rounds.len(),
            frames,
        });
    }
    Ok(Complete {
        frame: p.frame,
        rounds: p.rounds,
        first_round_seconds: first.unwrap_or(0.0),
    })
}
