//! Packet traversal of the implicit min/max kd-tree: up to [`LANES`] rays walk the tree
//! together, each node read once for all of them.
//!
//! # What the papers say
//!
//! Wald et al. (TVCG 2005, §5) trace the implicit kd-tree with SIMD packets of coherent rays:
//! a packet descends into a child if any of its active rays needs that child, and each ray
//! keeps its own t-interval and its own early termination. The order is front to back for the
//! packet, which is only well defined when its rays agree on the sign of their direction along
//! every axis. The gain is that a node's value range (and, at a leaf, a cell's corners) is
//! fetched once per packet instead of once per ray: the single-ray walk of this crate is bound
//! by the latency of those loads (profile in the closing notes of issue 19).
//!
//! # What we chose where they are silent
//!
//! * **Bit-identical to the single-ray walk.** Per ray, the packet walk does exactly the
//!   single-ray walk's arithmetic ([`Ray::plane_t`], `f32::min`/`max`, the same comparisons)
//!   on the same nodes in the same order, so each ray reaches the same leaves with the same best
//!   crossing so far, and offers the same cells to the same solver. A ray is active in a node
//!   when its interval there has positive length and starts no later than its best crossing:
//!   the two conditions under which the single-ray walk visits that node.
//! * **Which rays form a packet.** Rays whose direction has a zero component, or whose signs
//!   differ from the packet's first such ray, are traced by the single-ray walk (the result is
//!   the same; only the sharing is lost). Camera rays of a small pixel block nearly always
//!   agree.
//! * **One ray left.** When only one ray of the packet is active in a node, the rest of that
//!   subtree is that ray's single-ray walk (`walk::walk_from`, from the same node with the same
//!   interval and best crossing), which does what its own walk would and costs one lane, not
//!   all of them; the packet then goes on with the rest of its stack. Far from the eye, rays a
//!   pixel apart part ways within the tree's last levels, so this is where most nodes of
//!   overview packets are walked.
//! * **Missing data.** When a node, a treelet or a cell's corners are not present, every ray
//!   active there is missing, as it would be alone: it would have asked for the same data at
//!   the same point of its walk.
//! * **Lanes in plain arrays.** Per-lane state is `[f32; LANES]` and masks are bits of a `u8`;
//!   the lane loops are simple enough for the compiler to vectorise for the target (SSE2 by
//!   default; `-C target-cpu=native` gives AVX2 or AVX-512). The cell solver runs once per
//!   active ray and spanning cell, on the shared corners.
//! * **No counters.** The packet walk keeps none: a node visit is a property of one ray's walk.
//!   Structures trace single rays when their [`Stats`](crate::accel::Stats) are enabled.

use super::core::{Leaf, NodeSource, Schedule, MAX_LEVELS};
use super::walk::{self, MissingData, WalkResult};
use crate::accel::{BestHit, Query, RayCounters};
use crate::cell::{corners_span, intersect_cell_query};
use crate::ray::Ray;
use crate::stack::Stack;
use crate::volume::Voxel;

/// Rays per packet.
pub const LANES: usize = 8;

/// A set of lanes, bit `l` for lane `l`.
pub type Lanes = u8;

/// The lanes of `mask`, lowest first.
#[inline(always)]
pub fn lanes(mut mask: Lanes) -> impl Iterator<Item = usize> {
    std::iter::from_fn(move || {
        if mask == 0 {
            return None;
        }
        let l = mask.trailing_zeros() as usize;
        mask &= mask - 1;
        Some(l)
    })
}

/// Call `f` on each run of up to [`LANES`] rays and their outputs (`out` at least as long as
/// `rays`).
#[inline]
pub fn for_packets<O>(rays: &[Ray], out: &mut [O], mut f: impl FnMut(&[Ray], &mut [O])) {
    assert!(out.len() >= rays.len(), "one output per ray");
    for (rs, os) in rays.chunks(LANES).zip(out.chunks_mut(LANES)) {
        f(rs, os);
    }
}

/// What a leaf test of a packet works on.
pub struct PacketWork<'a> {
    pub query: &'a Query,
    pub rays: &'a [Ray; LANES],
    /// The lanes active at this leaf.
    pub mask: Lanes,
    pub best: &'a mut [BestHit; LANES],
    /// Counters the [`NodeSource`] calls need (discarded).
    pub c: &'a mut RayCounters,
}

/// Test every cell of a leaf for the packet's active rays: each cell's corners are read once
/// and, when they span an iso-value, handed to the solver once per active ray (the default
/// [`NodeSource::leaf_packet`]). Returns the lanes whose data was missing (all active ones,
/// or none).
#[inline(always)]
pub fn test_leaf_cells_packet<T: Voxel, S: NodeSource<T> + ?Sized>(
    schedule: &Schedule,
    source: &S,
    leaf: &Leaf<S::Cursor>,
    w: &mut PacketWork<'_>,
) -> Lanes {
    let (lo, hi) = schedule.leaf_cell_range(leaf.parts);
    for k in lo[2]..hi[2] {
        for j in lo[1]..hi[1] {
            for i in lo[0]..hi[0] {
                let cell = [i as u32, j as u32, k as u32];
                let Some(corners) = source.corners(leaf, cell, w.c) else {
                    return w.mask;
                };
                if !corners_span(&corners, w.query) {
                    continue;
                }
                for l in lanes(w.mask) {
                    if let Some((t, iso)) =
                        intersect_cell_query(&w.rays[l], cell, &corners, w.query)
                    {
                        w.best[l].offer(t, cell, iso);
                    }
                }
            }
        }
    }
    0
}

/// A pending far child of the packet walk.
#[derive(Clone, Copy)]
struct Entry<C> {
    at: C,
    index: u64,
    parts: [u32; 3],
    level: u32,
    mask: Lanes,
    t0: [f32; LANES],
    t1: [f32; LANES],
}

/// The lanes of `rays` the packet walk takes (the others go through the single-ray walk):
/// rays without a zero direction component whose signs match those of the first such ray.
pub fn packet_lanes(rays: &[Ray]) -> Lanes {
    let signs = |r: &Ray| -> Option<u8> {
        let d = r.dir.to_array();
        if d.contains(&0.0) {
            return None;
        }
        Some((d[0] < 0.0) as u8 | ((d[1] < 0.0) as u8) << 1 | ((d[2] < 0.0) as u8) << 2)
    };
    let mut first = None;
    let mut mask = 0;
    for (l, r) in rays.iter().enumerate().take(LANES) {
        let Some(s) = signs(r) else { continue };
        if *first.get_or_insert(s) == s {
            mask |= 1 << l;
        }
    }
    mask
}

/// The first crossings of up to [`LANES`] rays: `out[l]` is exactly what
/// [`walk_to`](super::walk::walk_to) returns for `rays[l]` (same arguments otherwise). Rays the
/// packet cannot take (see [`packet_lanes`]) are walked one by one.
#[allow(clippy::too_many_arguments)]
pub fn walk_packet_to<T: Voxel, S: NodeSource<T>>(
    schedule: &Schedule,
    leaf_level: u32,
    source: &S,
    query: &Query,
    rays: &[Ray],
    any_hit: bool,
    out: &mut [WalkResult],
) {
    assert!(rays.len() <= LANES && out.len() >= rays.len());
    let take = packet_lanes(rays);
    let mut c = RayCounters::default();
    for (l, ray) in rays.iter().enumerate() {
        if take & (1 << l) == 0 {
            out[l] =
                super::walk::walk_to(schedule, leaf_level, source, query, ray, &mut c, any_hit);
        }
    }
    if take == 0 {
        return;
    }
    // Unused lanes repeat a packet ray with an empty mask: finite arithmetic, never read.
    let first = take.trailing_zeros() as usize;
    let packet: [Ray; LANES] = std::array::from_fn(|l| {
        if take & (1 << l) != 0 {
            rays[l]
        } else {
            rays[first]
        }
    });
    let (best, missing) = walk_lanes(schedule, leaf_level, source, query, &packet, take, any_hit);
    for l in lanes(take) {
        out[l] = if missing & (1 << l) != 0 {
            Err(MissingData)
        } else {
            Ok(best[l])
        };
    }
}

/// The packet walk proper over the lanes `take` of `rays` (all with the same direction signs
/// and no zero component). Returns each lane's best crossing and the lanes that met missing
/// data.
#[inline]
fn walk_lanes<T: Voxel, S: NodeSource<T>>(
    schedule: &Schedule,
    leaf_level: u32,
    source: &S,
    query: &Query,
    rays: &[Ray; LANES],
    take: Lanes,
    any_hit: bool,
) -> ([BestHit; LANES], Lanes) {
    let mut best = [BestHit::new(); LANES];
    // `best[l].t()`, lane by lane, for the visit test.
    let mut best_t = [f32::INFINITY; LANES];
    let mut missing: Lanes = 0;
    let mut c = RayCounters::default();
    let cells = schedule.cells();
    let hi = [cells[0] as f32, cells[1] as f32, cells[2] as f32];
    let mut t0 = [0f32; LANES];
    let mut t1 = [0f32; LANES];
    let mut mask: Lanes = 0;
    for l in 0..LANES {
        (t0[l], t1[l]) = rays[l].clip_box([0.0; 3], hi);
        if t0[l].partial_cmp(&t1[l]) == Some(std::cmp::Ordering::Less) {
            mask |= 1 << l;
        }
    }
    mask &= take;
    if mask == 0 {
        return (best, missing);
    }
    // Per-axis lanes of origin and 1/d; the direction signs are the packet's.
    let o: [[f32; LANES]; 3] = std::array::from_fn(|a| std::array::from_fn(|l| rays[l].origin[a]));
    // Each lane's frame offset (`Ray::in_frame`; zero unless the tree is a part's).
    let sh: [[f32; LANES]; 3] =
        std::array::from_fn(|a| std::array::from_fn(|l| rays[l].shift()[a]));
    let inv: [[f32; LANES]; 3] =
        std::array::from_fn(|a| std::array::from_fn(|l| rays[l].inv_dir()[a]));
    let lead = mask.trailing_zeros() as usize;
    let positive: [bool; 3] = std::array::from_fn(|a| rays[lead].dir[a] > 0.0);
    let mut slots = Stack::<Entry<S::Cursor>, { MAX_LEVELS + 1 }>::slots();
    let mut stack = Stack::new(&mut slots);
    let mut cur = Entry {
        at: source.root(),
        index: 0,
        parts: [0; 3],
        level: 0,
        mask,
        t0,
        t1,
    };
    let mut done: Lanes = 0; // any-hit lanes that found a crossing
    'walk: loop {
        // The lanes that visit `cur`: interval of positive length (its mask), not yet
        // finished, starting no later than their best crossing.
        // Over all lanes without branches (a mask of compares; lanes outside the mask are
        // dropped after).
        let mut keep: Lanes = 0;
        for (l, (&t0, &bt)) in cur.t0.iter().zip(&best_t).enumerate() {
            keep |= ((t0 <= bt) as Lanes) << l;
        }
        let m = keep & cur.mask & !missing & !done;
        if m.is_power_of_two() && cur.level < leaf_level {
            // One ray left in this subtree: the single-ray walk, from here on exactly what
            // that ray's own walk does (one lane's loop is cheaper than all lanes').
            let l = m.trailing_zeros() as usize;
            let start = walk::Entry {
                at: cur.at,
                index: cur.index,
                parts: cur.parts,
                level: cur.level,
                t0: cur.t0[l],
                t1: cur.t1[l],
            };
            let r = walk::walk_from(
                schedule,
                leaf_level,
                source,
                query,
                &rays[l],
                &mut c,
                any_hit,
                start,
                &mut best[l],
            );
            best_t[l] = best[l].t();
            if r.is_err() {
                missing |= m;
            } else if any_hit && best[l].found() {
                done |= m;
            }
        } else if m != 0 {
            match source.enter(cur.at, cur.level, cur.index, &mut c) {
                None => missing |= m,
                Some(at) if cur.level == leaf_level => {
                    let leaf = Leaf::new(at, cur.level, cur.index, cur.parts);
                    let mut work = PacketWork {
                        query,
                        rays,
                        mask: m,
                        best: &mut best,
                        c: &mut c,
                    };
                    missing |= source.leaf_packet(schedule, &leaf, &mut work) & m;
                    for l in lanes(m) {
                        best_t[l] = best[l].t();
                        if any_hit && best[l].found() {
                            done |= 1 << l;
                        }
                    }
                }
                Some(at) => match source.node(at, cur.level, cur.index, &mut c) {
                    None => missing |= m,
                    Some([mn, mx]) if query.any_in(mn, mx) => {
                        let walk::Split {
                            axis: a,
                            plane: split,
                            low: lp,
                            high: hp,
                        } = walk::Split::of(schedule, cur.level as usize, cur.parts);
                        let low = Entry {
                            at,
                            level: cur.level + 1,
                            index: 2 * cur.index,
                            parts: lp,
                            mask: 0,
                            ..cur
                        };
                        let high = Entry {
                            index: 2 * cur.index + 1,
                            parts: hp,
                            ..low
                        };
                        let (mut near, mut far) = if positive[a] {
                            (low, high)
                        } else {
                            (high, low)
                        };
                        let (mut go_near, mut go_far) = (0u8, 0u8);
                        for l in 0..LANES {
                            // `Ray::plane_t`, lane by lane.
                            let ts = ((split + sh[a][l]) - o[a][l]) * inv[a][l];
                            near.t1[l] = cur.t1[l].min(ts);
                            far.t0[l] = cur.t0[l].max(ts);
                            go_near |= ((ts > cur.t0[l]) as u8) << l;
                            go_far |= ((ts < cur.t1[l]) as u8) << l;
                        }
                        near.mask = go_near & m;
                        far.mask = go_far & m;
                        if near.mask != 0 {
                            if far.mask != 0 {
                                stack.push(far);
                            }
                            cur = near;
                            continue 'walk;
                        } else if far.mask != 0 {
                            cur = far;
                            continue 'walk;
                        }
                    }
                    Some(_) => {}
                },
            }
        }
        // At most one entry is pushed per level on the way down: the stack holds them all.
        match stack.pop() {
            Some(next) => cur = next,
            None => break,
        }
    }
    (best, missing)
}
