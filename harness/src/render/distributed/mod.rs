//! Frames over several processes.
//!
//! **Data-parallel** ([`render_parts_until_complete`]): every process holds one part of the
//! volume ([`structures::part`]) and traces every pixel against it. A round traces the primary
//! rays of the pixels still to do, combines every process's records with one all-reduction
//! ([`Group::all_hits`]: the first hit under the tie rule, in volume cells), shades the
//! combined hits — the same [`surface`] as one process, on the same hit bits — traces the
//! shadow rays that shading asks for against the part, and combines their visibility with a
//! second all-reduction (occluded if any part is). Every process then holds the same frame, so
//! every process takes the same decisions (another round for missing pixels, stop) without
//! more messages. The image is the one-process image bit for bit: the same rays, the combined
//! hit is the whole volume's (see [`structures::part`]), the same shading.
//!
//! **Image-parallel** ([`render_share_until_complete`](super::render_share_until_complete) and
//! [`assemble`]): every process holds the whole structure and renders its share of the tiles;
//! the shares' pixels are then combined into one image ([`pixel_words`], [`combine_pixels`]:
//! each pixel comes from the one process that rendered it, so nothing is added or rounded).

use std::time::{Duration, Instant};

use rayon::prelude::*;
use structures::accel::{Accelerator, NoStats, Outcome, Tracing, Visibility};
use structures::part::{self, HitRecord, PartOf};
use structures::Ray;

use super::frame::STALL_ROUNDS;
use super::shade::{finish, surface, Mapping, Pending};
use super::{Frame, Settings, Share, PIXEL_BACKGROUND, PIXEL_HIT, PIXEL_MISSING, TILE};

/// The processes rendering one frame together, and their collective operations. Every
/// process calls the same operations in the same order with buffers of the same length
/// (the MPI contract of a collective).
pub trait Group {
    /// This process's number, from 0.
    fn rank(&self) -> usize;
    /// Processes in all.
    fn size(&self) -> usize;
    /// Every process's `records` combined element by element with
    /// [`part::combine_hits`], into every process's `records`.
    fn all_hits(&mut self, records: &mut [HitRecord]);
    /// Every process's `words` combined with [`part::combine_visibility`], into every
    /// process's `words`.
    fn all_visibility(&mut self, words: &mut [u32]);
    /// Every process's `pixels` combined with [`combine_pixels`], into process 0's (the
    /// others' are unspecified after the call).
    fn gather_pixels(&mut self, pixels: &mut [PixelWords]);
}

/// One pixel for the image-parallel assembly: 0 for a pixel another process rendered, else
/// its state + 1 and its colour's bits.
pub type PixelWords = [u32; 4];

/// The pixels of `f` that `share` rendered, as words for [`Group::gather_pixels`].
pub fn pixel_words(f: &Frame, share: Share) -> Vec<PixelWords> {
    let tiles_x = f.width.div_ceil(TILE);
    (0..f.width * f.height)
        .map(|p| {
            let (x, y) = (p % f.width, p / f.width);
            if !share.has((y / TILE) * tiles_x + x / TILE) {
                return [0; 4];
            }
            let c = f.rgb[p];
            [
                f.state[p] as u32 + 1,
                c[0].to_bits(),
                c[1].to_bits(),
                c[2].to_bits(),
            ]
        })
        .collect()
}

/// The reduction of pixel words: the rendered pixel over an unrendered one (exactly one
/// process renders each pixel).
#[inline]
pub fn combine_pixels(from: &PixelWords, into: &mut PixelWords) {
    if into[0] == 0 {
        *into = *from;
    }
}

/// Put the gathered `pixels` into `f` (its colours, states, hit and missing counts).
pub fn assemble(f: &mut Frame, pixels: &[PixelWords]) {
    for (p, w) in pixels.iter().enumerate() {
        f.state[p] = w[0].saturating_sub(1) as u8;
        f.rgb[p] = [
            f32::from_bits(w[1]),
            f32::from_bits(w[2]),
            f32::from_bits(w[3]),
        ];
    }
    f.hits = f.state.iter().filter(|&&v| v == PIXEL_HIT).count() as u64;
    f.missing = f.state.iter().filter(|&&v| v == PIXEL_MISSING).count() as u64;
}

/// Render frame number `frame` data-parallel: this process's structure `acc` holds `part`, the
/// others of `group` the other parts. Rounds re-trace the pixels still missing, as
/// [`render_frame_until_complete`](super::render_frame_until_complete) does, at most
/// `max_rounds`, or until [`STALL_ROUNDS`] rounds bring no progress; waits up to `wait` for
/// the loader between rounds. Returns the frame (the same on every process; `rays` are this
/// process's) and the rounds. Per-pixel counters are not kept (`s.counters` is ignored).
pub fn render_parts_until_complete<A: Accelerator, G: Group>(
    acc: &A,
    part: &PartOf,
    s: &Settings,
    frame: u32,
    max_rounds: u32,
    wait: Duration,
    group: &mut G,
) -> (Frame, u32) {
    assert!(s.width > 0 && s.height > 0, "image size must be positive");
    let n = s.width * s.height;
    let map = Mapping::new(s);
    let mut f = Frame::blank(s.width, s.height);
    let start = Instant::now();
    let mut todo: Vec<usize> = (0..n).collect();
    let (mut rounds, mut fewest, mut since) = (0, u64::MAX, 0);
    loop {
        let residency = acc.residency();
        acc.frame_start();
        // Primary rays of the pixels to do, against this part: in packets of consecutive
        // pixels (`s.packets`; bit-identical to single rays), else one by one.
        let mut records = vec![part::NONE; todo.len()];
        records
            .par_chunks_mut(PACKET)
            .zip(todo.par_chunks(PACKET))
            .for_each(|(out, pixels)| {
                let rays: Vec<Ray> = pixels
                    .iter()
                    .map(|&p| map.primary(p % s.width, p / s.width).2)
                    .collect();
                let mut got = [Outcome::Miss; PACKET];
                let got = &mut got[..rays.len()];
                let packet =
                    |r: &[Ray], o: &mut [Outcome]| acc.intersect_packet(r, o, &mut NoStats);
                let single = |r: &Ray| acc.intersect(r, &mut NoStats);
                in_part(part, &rays, got, s.packets, packet, single);
                for (w, o) in out.iter_mut().zip(got) {
                    *w = part::record(&part.outcome(*o));
                }
            });
        group.all_hits(&mut records);
        // Shade the combined hits; the shadow rays they need, against this part.
        let pending: Vec<Pending> = todo
            .par_iter()
            .zip(&records)
            .map(|(&p, w)| {
                let (x, y) = (p % s.width, p / s.width);
                let (o, d, _) = map.primary(x, y);
                let outcome = part::outcome_of(w).unwrap_or(Outcome::Missing);
                surface(s, &map, (x, y, frame), (o, d), &outcome)
            })
            .collect();
        let shadow_rays: Vec<Ray> = pending
            .iter()
            .filter_map(|q| match q {
                Pending::Shadow { ray, .. } => Some(*ray),
                Pending::Done(..) => None,
            })
            .collect();
        let mut shadow = vec![0u32; shadow_rays.len()];
        shadow
            .par_chunks_mut(PACKET)
            .zip(shadow_rays.par_chunks(PACKET))
            .for_each(|(out, rays)| {
                let mut vis = [Visibility::Clear; PACKET];
                let packet =
                    |r: &[Ray], v: &mut [Visibility]| acc.occluded_packet(r, v, &mut NoStats);
                let single = |r: &Ray| acc.occluded(r, &mut NoStats);
                let n = rays.len();
                in_part(part, rays, &mut vis[..n], s.packets, packet, single);
                for (w, v) in out.iter_mut().zip(vis) {
                    *w = part::visibility_word(v);
                }
            });
        let shadows = shadow.len() as u64;
        group.all_visibility(&mut shadow);
        let mut vis = shadow.iter();
        for (&p, q) in todo.iter().zip(&pending) {
            let (c, hit, missing) = match *q {
                Pending::Done(c, hit, missing) => (c, hit, missing),
                Pending::Shadow { shadowed, lit, .. } => {
                    let w = *vis.next().expect("one word per shadow ray");
                    finish(
                        shadowed,
                        lit,
                        part::visibility_of(w).unwrap_or(Visibility::Missing),
                    )
                }
            };
            f.rgb[p] = c;
            f.state[p] = if missing {
                PIXEL_MISSING
            } else if hit {
                PIXEL_HIT
            } else {
                PIXEL_BACKGROUND
            };
        }
        f.rays += todo.len() as u64 + shadows;
        f.lod_loaded = residency.lod_loaded;
        f.lod_levels = residency.lod_levels;
        rounds += 1;
        todo.retain(|&p| f.state[p] == PIXEL_MISSING);
        let missing = todo.len() as u64;
        if missing < fewest {
            (fewest, since) = (missing, 0);
        } else {
            since += 1;
        }
        if missing == 0 || rounds >= max_rounds || since >= STALL_ROUNDS {
            break;
        }
        acc.wait_complete(wait);
    }
    f.hits = f.state.iter().filter(|&&v| v == PIXEL_HIT).count() as u64;
    f.missing = todo.len() as u64;
    f.seconds = start.elapsed().as_secs_f64();
    (f, rounds)
}

/// Rays traced together against a part (at most [`PACKET`]).
const PACKET: usize = structures::kdtree::LANES;

/// `rays` (in the volume's frame) traced in the part's frame ([`PartOf::lane`]) into `out`:
/// all at once with `packet` when `packets`, else one by one with `single`.
fn in_part<O>(
    part: &PartOf,
    rays: &[Ray],
    out: &mut [O],
    packets: bool,
    packet: impl FnOnce(&[Ray], &mut [O]),
    single: impl Fn(&Ray) -> O,
) {
    let local: Vec<Ray> = rays.iter().map(|r| part.lane(r)).collect();
    if packets {
        packet(&local, out);
    } else {
        for (o, r) in out.iter_mut().zip(&local) {
            *o = single(r);
        }
    }
}

/// A [`Group`] of threads in one process (one [`LocalGroup`] per thread, from
/// [`LocalGroup::new`]): the collectives through shared memory and a barrier. For checking a
/// distributed run without MPI, and for simulating several ranks on one machine.
pub struct LocalGroup {
    rank: usize,
    shared: std::sync::Arc<Shared>,
}

struct Shared {
    size: usize,
    barrier: std::sync::Barrier,
    hits: std::sync::Mutex<Option<Vec<HitRecord>>>,
    vis: std::sync::Mutex<Option<Vec<u32>>>,
    pixels: std::sync::Mutex<Option<Vec<PixelWords>>>,
}

impl LocalGroup {
    /// The `size` members of a new group, rank 0 first.
    pub fn new(size: usize) -> Vec<LocalGroup> {
        assert!(size > 0, "a group has members");
        let shared = std::sync::Arc::new(Shared {
            size,
            barrier: std::sync::Barrier::new(size),
            hits: Default::default(),
            vis: Default::default(),
            pixels: Default::default(),
        });
        (0..size)
            .map(|rank| LocalGroup {
                rank,
                shared: shared.clone(),
            })
            .collect()
    }

    /// Combine every member's `buf` into `slot`, then copy the result back to every member.
    fn all<T: Copy>(
        &self,
        slot: &std::sync::Mutex<Option<Vec<T>>>,
        buf: &mut [T],
        combine: impl Fn(&T, &mut T),
    ) {
        let lock = || slot.lock().unwrap_or_else(|e| e.into_inner());
        {
            let mut g = lock();
            match &mut *g {
                None => *g = Some(buf.to_vec()),
                Some(acc) => {
                    assert_eq!(acc.len(), buf.len(), "every member gives as many elements");
                    for (from, into) in buf.iter().zip(acc.iter_mut()) {
                        combine(from, into);
                    }
                }
            }
        }
        self.shared.barrier.wait();
        buf.copy_from_slice(lock().as_ref().expect("combined"));
        self.shared.barrier.wait();
        if self.rank == 0 {
            *lock() = None;
        }
        self.shared.barrier.wait();
    }
}

impl Group for LocalGroup {
    fn rank(&self) -> usize {
        self.rank
    }
    fn size(&self) -> usize {
        self.shared.size
    }
    fn all_hits(&mut self, records: &mut [HitRecord]) {
        self.all(&self.shared.hits, records, part::combine_hits);
    }
    fn all_visibility(&mut self, words: &mut [u32]) {
        self.all(&self.shared.vis, words, |a, b| {
            part::combine_visibility(*a, b)
        });
    }
    fn gather_pixels(&mut self, pixels: &mut [PixelWords]) {
        self.all(&self.shared.pixels, pixels, combine_pixels);
    }
}

#[cfg(test)]
mod tests;
