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
//! * **Lanes in plain arrays.** Per-lane state is `[f32; LANES]` and masks are bits of a `u16`;
//!   the lane arithmetic is simple enough for the compiler to vectorise for the target (SSE2
//!   by default; `-C target-cpu=native` gives AVX2 or AVX-512). The lane compares that make
//!   masks are explicit 4-lane SSE compares on x86-64, one per four lanes (`lanes_where!`):
//!   the compiler's own vectorisation of them cost 14–19 % of treelet's packet rays/s
//!   (measured there). The cell solver runs once per active ray and spanning cell, on the
//!   shared corners (a solver over the lanes measured slower: [`crate::cell`]'s docs).
//! * **16 lanes, 4×4 pixels.** The renderer's packets were 4×2 pixels in 8 lanes; 4×4 in 16
//!   lanes walks each node once for twice the rays. Measured (`render --repeat 5 --threads 1`,
//!   rm 512³, iso 16, best of 3–4 rounds alternating the binaries, zoom / overview): kdtree
//!   1.14× / 1.06×, wald 1.16× / 1.05×, treelet 1.10× / 1.02×, octree 1.11× / 1.08×, bvh
//!   0.99× / 0.99×. Far from the eye the rays of a block part ways sooner and the extra lanes
//!   mostly ride along, which is why overview gains less.
//! * **No counters.** The packet walk keeps none: a node visit is a property of one ray's walk.
//!   Structures trace single rays when their [`Stats`](crate::accel::Stats) are enabled.

use super::core::{Leaf, NodeSource, Schedule, MAX_LEVELS};
use super::walk::{self, MissingData, Span, WalkResult};
use crate::accel::{BestHit, Query, RayCounters};
use crate::cell::{cell_interval, corners_span, intersect_cell_query_in};
use crate::ray::Ray;
use crate::stack::Stack;
use crate::volume::Voxel;

/// Rays per packet.
pub const LANES: usize = 16;

/// A set of lanes, bit `l` for lane `l`.
pub type Lanes = u16;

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
                // Unlike the single walk, the corners before the rays' intervals: one read
                // for the packet against an interval per lane, and most cells of a leaf span
                // no iso-value (asking the intervals first measured slower on the rm 512
                // overview).
                let (passing, spans) = cell_intervals(w.rays, w.mask, cell);
                for l in lanes(passing) {
                    if let Some((t, iso)) =
                        intersect_cell_query_in(&w.rays[l], cell, spans[l], &corners, w.query)
                    {
                        w.best[l].offer(t, cell, iso);
                    }
                }
            }
        }
    }
    0
}

/// The lanes of `mask` whose ray passes through `cell`, and each one's interval in it
/// ([`cell_interval`]; lanes outside the returned mask have a placeholder).
#[inline(always)]
pub(crate) fn cell_intervals(
    rays: &[Ray; LANES],
    mask: Lanes,
    cell: [u32; 3],
) -> (Lanes, [(f32, f32); LANES]) {
    let mut spans = [(0.0, 0.0); LANES];
    let mut passing = 0;
    for l in lanes(mask) {
        if let Some(span) = cell_interval(&rays[l], cell) {
            spans[l] = span;
            passing |= 1 << l;
        }
    }
    (passing, spans)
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

/// Trace up to [`LANES`] rays (`any_hit`: shadow rays): those the packet walk cannot take
/// ([`packet_lanes`]) one by one with `single`, the others together with `walk`, which gets
/// the packet (its unused lanes repeat a packet ray: finite arithmetic, never read), the lanes
/// taken and the results to fill in.
#[inline(always)]
pub(crate) fn trace_lanes(
    rays: &[Ray],
    out: &mut [WalkResult],
    any_hit: bool,
    mut single: impl FnMut(&Ray) -> WalkResult,
    walk: impl FnOnce(&[Ray; LANES], Lanes, &mut LaneResults),
) {
    assert!(rays.len() <= LANES && out.len() >= rays.len());
    let take = packet_lanes(rays);
    for (l, ray) in rays.iter().enumerate() {
        if take & (1 << l) == 0 {
            out[l] = single(ray);
        }
    }
    if take == 0 {
        return;
    }
    let first = take.trailing_zeros() as usize;
    let packet: [Ray; LANES] = std::array::from_fn(|l| {
        if take & (1 << l) != 0 {
            rays[l]
        } else {
            rays[first]
        }
    });
    let mut st = LaneResults::new(any_hit);
    walk(&packet, take, &mut st);
    for l in lanes(take) {
        out[l] = if st.missing & (1 << l) != 0 {
            Err(MissingData)
        } else {
            Ok(st.best[l])
        };
    }
}

/// A node of a packet walk: the single-ray walk's node `n` (whose own interval is not used),
/// the lanes that pass through it and each lane's interval in it.
#[derive(Clone, Copy)]
pub(crate) struct Packet<N> {
    pub(crate) n: N,
    pub(crate) mask: Lanes,
    pub(crate) t0: [f32; LANES],
    pub(crate) t1: [f32; LANES],
}

impl<N: Span> Packet<N> {
    /// The node `n` with the lanes `mask` and their intervals `t0..t1`.
    #[inline(always)]
    pub(crate) fn new(n: N, mask: Lanes, [t0, t1]: [[f32; LANES]; 2]) -> Packet<N> {
        Packet { n, mask, t0, t1 }
    }

    /// This packet made a copy of `e`, field by field (copied whole, the compiler calls
    /// `memcpy`: 3 % of a treelet packet walk's samples at zoom).
    #[inline(always)]
    pub(crate) fn assign(&mut self, e: &Packet<N>) {
        self.n = e.n;
        self.mask = e.mask;
        self.t0 = e.t0;
        self.t1 = e.t1;
    }

    /// The single-ray node of lane `l`.
    #[inline(always)]
    pub(crate) fn lane(&self, l: usize) -> N {
        let mut n = self.n;
        let (t0, t1) = n.t();
        (*t0, *t1) = (self.t0[l], self.t1[l]);
        n
    }
}

/// A packet's rays by axis, as its split steps read them: origins, frame offsets
/// (`Ray::in_frame`; zero unless the tree is a part's) and 1/d per lane, and the packet's
/// direction signs (those of lane `lead`; every lane has them).
pub(crate) struct PacketRays {
    o: [[f32; LANES]; 3],
    sh: [[f32; LANES]; 3],
    inv: [[f32; LANES]; 3],
    positive: [bool; 3],
}

impl PacketRays {
    #[inline(always)]
    pub(crate) fn of(rays: &[Ray; LANES], lead: usize) -> PacketRays {
        PacketRays {
            o: std::array::from_fn(|a| std::array::from_fn(|l| rays[l].origin[a])),
            sh: std::array::from_fn(|a| std::array::from_fn(|l| rays[l].shift()[a])),
            inv: std::array::from_fn(|a| std::array::from_fn(|l| rays[l].inv_dir()[a])),
            positive: std::array::from_fn(|a| rays[lead].dir[a] > 0.0),
        }
    }

    /// The split step of the lanes `m` of the node `cur`, across `plane` on axis `a`, into
    /// its children `low` and `high`: per lane, `Ray::plane_t` and the single walk's
    /// `split_step` (the same `min`/`max` and comparisons). `cur` becomes the child to walk
    /// next (the near one when both are needed, the far one pushed); returns false, `cur`
    /// untouched, when no lane goes on.
    ///
    /// In place: `cur` is changed where its child differs and the far child is written once,
    /// onto the stack. Building both children as packets and returning one (an earlier form)
    /// copied whole packets (two 64-byte interval arrays and the node) several times per
    /// split, and its lane loops, written with `std::array::from_fn`, stayed out of line (6 %
    /// of a treelet packet walk's samples at zoom). Measured (`render --repeat 5 --threads 1`,
    /// rm 512³, iso 16, 3–4 rounds, images identical), with the in-place copy of a popped
    /// entry (`Packet::assign`): kdtree 1.10× (zoom) and 1.05× (overview), treelet
    /// 1.06–1.08× and 1.02–1.05×, wald unchanged.
    #[inline(always)]
    pub(crate) fn split<N: Span, const K: usize>(
        &self,
        a: usize,
        plane: f32,
        cur: &mut Packet<N>,
        m: Lanes,
        [low, high]: [N; 2],
        stack: &mut Stack<'_, Packet<N>, K>,
    ) -> bool {
        let (near, far) = if self.positive[a] {
            (low, high)
        } else {
            (high, low)
        };
        // `Ray::plane_t`, lane by lane.
        let (sh, o, inv) = (&self.sh[a], &self.o[a], &self.inv[a]);
        let mut ts = [0.0f32; LANES];
        for (l, t) in ts.iter_mut().enumerate() {
            *t = ((plane + sh[l]) - o[l]) * inv[l];
        }
        // `ts > t0` and `ts < t1`.
        let (t0, t1) = (&cur.t0, &cur.t1);
        let go_near = lanes_where!(t0 < ts) & m;
        let go_far = lanes_where!(ts < t1) & m;
        let far_t0 = |t0: &[f32; LANES]| -> [f32; LANES] {
            let mut f = [0.0f32; LANES];
            for (l, f) in f.iter_mut().enumerate() {
                *f = t0[l].max(ts[l]);
            }
            f
        };
        match (go_near != 0, go_far != 0) {
            (true, go_on) => {
                if go_on {
                    stack.push(Packet {
                        n: far,
                        mask: go_far,
                        t0: far_t0(&cur.t0),
                        t1: cur.t1,
                    });
                }
                cur.n = near;
                cur.mask = go_near;
                for (t1, ts) in cur.t1.iter_mut().zip(&ts) {
                    *t1 = t1.min(*ts);
                }
                true
            }
            (false, true) => {
                cur.n = far;
                cur.mask = go_far;
                cur.t0 = far_t0(&cur.t0);
                true
            }
            (false, false) => false,
        }
    }
}

/// What a packet walk has found per lane: each lane's best crossing (and its t, lane by lane,
/// for the visit test), the lanes that met missing data and the any-hit lanes that are done.
pub(crate) struct LaneResults {
    pub(crate) best: [BestHit; LANES],
    best_t: [f32; LANES],
    pub(crate) missing: Lanes,
    done: Lanes,
    pub(crate) any_hit: bool,
}

impl LaneResults {
    #[inline(always)]
    pub(crate) fn new(any_hit: bool) -> LaneResults {
        LaneResults {
            best: [BestHit::new(); LANES],
            best_t: [f32::INFINITY; LANES],
            missing: 0,
            done: 0,
            any_hit,
        }
    }

    /// The lanes of `mask` (those whose interval in a node has positive length) that visit the
    /// node, whose intervals start at `t0`: not missing, not done, starting no later than their
    /// best crossing (the compares over all lanes without branches).
    #[inline(always)]
    pub(crate) fn visiting(&self, t0: &[f32; LANES], mask: Lanes) -> Lanes {
        let best_t = &self.best_t;
        lanes_where!(t0 <= best_t) & mask & !self.missing & !self.done
    }

    /// After the lanes `m` tested a leaf: their best t, and the any-hit ones with a crossing
    /// done.
    #[inline(always)]
    pub(crate) fn settle(&mut self, m: Lanes) {
        for l in lanes(m) {
            self.best_t[l] = self.best[l].t();
            if self.any_hit && self.best[l].found() {
                self.done |= 1 << l;
            }
        }
    }

    /// After lane `l` walked a subtree alone (its single-ray walk) with the outcome `r`:
    /// missing, or settled as after a leaf.
    #[inline(always)]
    pub(crate) fn settle_one(&mut self, l: usize, r: Result<(), MissingData>) {
        if r.is_err() {
            self.missing |= 1 << l;
            self.best_t[l] = self.best[l].t();
        } else {
            self.settle(1 << l);
        }
    }
}

/// A lane-wise comparison of two packets' values as a [`Lanes`] mask: `lanes_where!(a < b)`
/// or `lanes_where!(a <= b)` (`a`, `b`: `[f32; LANES]` or references to them; false where
/// either is NaN, as the scalar operator).
///
/// On x86-64, a 4-lane compare and its sign mask per group of four lanes (SSE, which every
/// x86-64 CPU has); elsewhere the loop over the lanes. On x86-64 the compiler turned that loop
/// (for the visit test, then of 8 lanes) into one scalar compare, a 4-lane compare of lanes 1
/// to 4 and three scalar ones, and that 4-lane load straddles the two 4-lane stores that wrote
/// the packet's `t0`, which the CPU cannot forward: the profile of treelet's packet walk put
/// 8 % of its samples on that one load. Measured with 8 lanes (`render --repeat 5 --threads
/// 1`, rm 512³, iso 16, three rounds alternating the binaries, images identical): the visit
/// test's compare by groups gave treelet's packets 1.12× (overview) and 1.15× (zoom), the
/// split step's masks made the same way 1.17× and 1.24× in all; kdtree 1.05× and 1.08×, wald
/// 1.03× and 1.02×.
macro_rules! lanes_where {
    ($a:ident < $b:ident) => {
        $crate::kdtree::packet::lane_mask!($a, $b, _mm_cmplt_ps, <)
    };
    ($a:ident <= $b:ident) => {
        $crate::kdtree::packet::lane_mask!($a, $b, _mm_cmple_ps, <=)
    };
}
pub(crate) use lanes_where;

#[cfg(all(target_arch = "x86_64", target_feature = "sse"))]
macro_rules! lane_mask {
    ($a:expr, $b:expr, $simd:ident, $op:tt) => {{
        use std::arch::x86_64::{_mm_movemask_ps, _mm_setr_ps, $simd};
        use $crate::kdtree::packet::{Lanes, LANES};
        const { assert!(LANES % 4 == 0) };
        let a: &[f32; LANES] = &$a;
        let b: &[f32; LANES] = &$b;
        let mut m: Lanes = 0;
        for h in 0..LANES / 4 {
            // SAFETY: SSE is enabled for the target (the cfg of this macro; every x86-64 CPU
            // has it), and these intrinsics read only their arguments.
            let q = unsafe {
                let group = |x: &[f32; LANES]| {
                    _mm_setr_ps(x[4 * h], x[4 * h + 1], x[4 * h + 2], x[4 * h + 3])
                };
                _mm_movemask_ps($simd(group(a), group(b)))
            };
            m |= (q as Lanes) << (4 * h);
        }
        m
    }};
}

#[cfg(not(all(target_arch = "x86_64", target_feature = "sse")))]
macro_rules! lane_mask {
    ($a:expr, $b:expr, $simd:ident, $op:tt) => {{
        use $crate::kdtree::packet::{Lanes, LANES};
        let a: &[f32; LANES] = &$a;
        let b: &[f32; LANES] = &$b;
        let mut m: Lanes = 0;
        for l in 0..LANES {
            m |= ((a[l] $op b[l]) as Lanes) << l;
        }
        m
    }};
}
pub(crate) use lane_mask;

/// The lanes of `take` whose ray crosses the tree's box ([`Schedule::clip`]) and each one's
/// interval in it: the root's lanes.
#[inline(always)]
pub(crate) fn clip_lanes(
    schedule: &Schedule,
    rays: &[Ray; LANES],
    take: Lanes,
) -> (Lanes, [[f32; LANES]; 2]) {
    let mut t = [[0f32; LANES]; 2];
    let mut mask: Lanes = 0;
    for l in lanes(take) {
        if let Some((t0, t1)) = schedule.clip(&rays[l]) {
            (t[0][l], t[1][l]) = (t0, t1);
            mask |= 1 << l;
        }
    }
    (mask, t)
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
    let mut c = RayCounters::default();
    trace_lanes(
        rays,
        out,
        any_hit,
        |ray| super::walk::walk_to(schedule, leaf_level, source, query, ray, &mut c, any_hit),
        |packet, take, st| walk_lanes(schedule, leaf_level, source, query, packet, take, st),
    );
}

/// The packet walk proper over the lanes `take` of `rays` (all with the same direction signs
/// and no zero component), into `st`.
#[inline]
fn walk_lanes<T: Voxel, S: NodeSource<T>>(
    schedule: &Schedule,
    leaf_level: u32,
    source: &S,
    query: &Query,
    rays: &[Ray; LANES],
    take: Lanes,
    st: &mut LaneResults,
) {
    let (mask, t) = clip_lanes(schedule, rays, take);
    if mask == 0 {
        return;
    }
    let any_hit = st.any_hit;
    let mut c = RayCounters::default();
    let p = PacketRays::of(rays, mask.trailing_zeros() as usize);
    let mut slots = Stack::<Packet<walk::Entry<S::Cursor>>, { MAX_LEVELS + 1 }>::slots();
    let mut stack = Stack::new(&mut slots);
    let root = walk::Entry {
        at: source.root(),
        index: 0,
        parts: [0; 3],
        level: 0,
        t0: 0.0,
        t1: 0.0,
    };
    let mut cur = Packet::new(root, mask, t);
    'walk: loop {
        // The lanes that visit `cur` (see `LaneResults::visiting`).
        let m = st.visiting(&cur.t0, cur.mask);
        let n = cur.n;
        if m.is_power_of_two() && n.level < leaf_level {
            // One ray left in this subtree: the single-ray walk, from here on exactly what
            // that ray's own walk does (one lane's loop is cheaper than all lanes').
            let l = m.trailing_zeros() as usize;
            let r = walk::walk_from(
                schedule,
                leaf_level,
                source,
                query,
                &rays[l],
                &mut c,
                any_hit,
                cur.lane(l),
                &mut st.best[l],
            );
            st.settle_one(l, r);
        } else if m != 0 {
            match source.enter(n.at, n.level, n.index, &mut c) {
                None => st.missing |= m,
                Some(at) if n.level == leaf_level => {
                    let leaf = Leaf::new(at, n.level, n.index, n.parts);
                    let mut work = PacketWork {
                        query,
                        rays,
                        mask: m,
                        best: &mut st.best,
                        c: &mut c,
                    };
                    st.missing |= source.leaf_packet(schedule, &leaf, &mut work) & m;
                    st.settle(m);
                }
                Some(at) => match source.node(at, n.level, n.index, &mut c) {
                    None => st.missing |= m,
                    Some([mn, mx]) if query.any_in(mn, mx) => {
                        let walk::Split {
                            axis: a,
                            plane: split,
                            low: lp,
                            high: hp,
                        } = walk::Split::of(schedule, n.level as usize, n.parts);
                        let low = walk::Entry {
                            at,
                            level: n.level + 1,
                            index: 2 * n.index,
                            parts: lp,
                            ..n
                        };
                        let high = walk::Entry {
                            index: 2 * n.index + 1,
                            parts: hp,
                            ..low
                        };
                        if p.split(a, split, &mut cur, m, [low, high], &mut stack) {
                            continue 'walk;
                        }
                    }
                    Some(_) => {}
                },
            }
        }
        // At most one entry is pushed per level on the way down: the stack holds them all.
        match stack.pop_ref() {
            Some(next) => cur.assign(next),
            None => break,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The lane compares give the scalar operators' answers lane by lane, NaN, signed zeros
    /// and infinities included, on every target.
    #[test]
    fn lane_compares_are_the_scalar_operators() {
        let values = [
            f32::NEG_INFINITY,
            -1.5,
            -0.0,
            0.0,
            f32::MIN_POSITIVE,
            1.0,
            1.0 + f32::EPSILON,
            f32::INFINITY,
            f32::NAN,
        ];
        // Every pair of values, in every lane position, among other lanes' values.
        for (n, &x) in values.iter().enumerate() {
            for (k, &y) in values.iter().enumerate() {
                for lane in 0..LANES {
                    let a: [f32; LANES] =
                        std::array::from_fn(|l| if l == lane { x } else { values[(n + l) % 9] });
                    let b: [f32; LANES] = std::array::from_fn(|l| {
                        if l == lane {
                            y
                        } else {
                            values[(k + 2 * l) % 9]
                        }
                    });
                    let (a, b) = (&a, &b);
                    let want = |op: fn(&f32, &f32) -> bool| -> Lanes {
                        (0..LANES).fold(0, |m, l| m | ((op(&a[l], &b[l]) as Lanes) << l))
                    };
                    assert_eq!(lanes_where!(a < b), want(f32::lt), "{a:?} < {b:?}");
                    assert_eq!(lanes_where!(a <= b), want(f32::le), "{a:?} <= {b:?}");
                }
            }
        }
    }
}
