//! The octree's packet traversal: up to [`LANES`] rays walk the tree together, each node's
//! child entries and each brick's 3³ block read once for all of them.
//!
//! # What the paper says
//!
//! Knoll et al. (RT 2006, §4) trace the octree with SIMD packets of coherent rays, the
//! kd-tree packet scheme of Wald et al. carried over: a packet descends into a child if any of
//! its active rays passes through it, and each ray keeps its own interval and early exit. Their
//! figures (1.1–4.7 fps on 16 cores) are for packets.
//!
//! # What we chose where it is silent
//!
//! * **Bit-identical to the single-ray walk, in any child order.** Per ray, the packet walk does
//!   the single-ray walk's arithmetic ([`Octree::split`] on the ray's own interval, the same
//!   comparisons, [`test_cell`]'s solver on the same corners). An octree node's eight children
//!   are not ordered alike for all rays of a packet (the order of two children that differ in
//!   two axes depends on the ray), so the packet visits children in the order of their earliest
//!   entry over the packet's rays, and a ray's walk may then meet its cells in another order
//!   than alone. That does not change its result: a ray is active in a node when its interval
//!   there is non-empty and starts no later than its best crossing so far (the two conditions
//!   under which the single-ray walk visits a node), so every cell that could hold its first
//!   crossing is offered to it, and [`BestHit::offer`]'s tie rule is a total order, so the
//!   best of the same set of crossings is the same crossing.
//! * **The hit's path is found again, not kept.** The normal's neighbour lookups start from the
//!   path of the brick the crossing lies in (its ancestors, exponent 1 to the root). The walk
//!   does not copy its path for each lane at each better crossing: [`Octree::hit_path`]
//!   descends from the root to the hit's brick once, after the walk, for the lanes that hit;
//!   a node's path in the walk is that same chain of ancestors (a node popped from the stack
//!   is a child of a node on the current path), so the normal reads the same nodes. Keeping a
//!   34-entry path per lane cost 5 % of an overview packet profile in its initialisation alone;
//!   without it (`render --repeat 5 --threads 1`, rm 512³, iso 16, best of 4 / 6 interleaved
//!   runs) overview packets 1.08 M → 1.15 M rays/s (1.07×), zoom 342 k → 341 k (1.00×: more
//!   hits per packet, each descending again), images identical. The single-ray walk
//!   ([`Octree::walk`]) does the same, down to the hit's exponent for a LOD hit: overview
//!   single rays 926 k → 957 k (1.03×, best of 6), zoom packets 277 k → 278 k.
//! * **One ray left.** When only one ray of the packet is still active in a node, the rest of
//!   that subtree is its single-ray walk ([`Octree::walk_from`], the same code as
//!   [`Octree::walk`]), which costs one lane instead of all of them.
//! * **Shadow rays** (`any_hit`) leave the packet once they have found a crossing, as the
//!   single-ray walk stops there.
//! * **Full resolution only.** With a level of detail (`Lod::Level`, `Lod::Footprint`) the
//!   rays are traced one by one: the footprint rule stops each ray at its own level.
//! * **No counters**, as in the kd-tree packet walk: structures trace single rays when their
//!   [`Stats`](crate::accel::Stats) are enabled.
//! * **What packets gain here, measured: little.** Packets run 1.08× the single-ray rate on
//!   the overview and 1.28× on the zoom (rm 512³, iso 16, `render --repeat 3 --threads 1`,
//!   best of 2, one series with the other structures). A software-clock profile of the
//!   overview packets (`perf record -e cpu-clock -F 2000`, 15 frames; shares of the samples
//!   spent tracing) says why. What a packet shares is a node's child entries and a brick's 3³
//!   block, read once for all its lanes; what stays per lane is each lane's split of the node
//!   into eight child intervals ([`Octree::split`]: three plane distances, eight chains of
//!   `max` and of `min`, eight compares), as large as in the single walk, and most of a node's
//!   cost: the packet walk is 50 % of the samples. Doing that split for all lanes at once, in
//!   lane-major arrays the compiler vectorises, moved the walk's share by ~5 % of itself and
//!   the rays/s within noise (overview 0.97×, zoom 1.02×, best of 5 interleaved runs; not
//!   kept). A kd-tree node is one plane per lane, so there the shared read weighs more. The
//!   rest a packet cannot share: 16 % of the samples are one-lane subtrees (rays a pixel apart
//!   that parted) walked by the single walk, 21 % the hits' normals (each hit's 4³ block
//!   gathered brick by brick through the tree, the path found again), 6 % the cell solver
//!   run per lane. Packets save only on the shared reads within the walk's half of the time,
//!   so the 2× is out of reach for this walk.

use super::walk::SingleWalk;
use super::*;
use crate::accel::Stats;
use crate::cell::{corners_span, intersect_cell_query};
use crate::kdtree::packet::{for_packets, lanes, Lanes, LANES};

/// A node waiting on the packet's stack: the node, the lanes that pass through it, and each of
/// those lanes' interval in it.
#[derive(Clone, Copy)]
struct PacketEntry<T> {
    r: Ref<T>,
    rep: T,
    e: u32,
    p: [u32; 3],
    mask: Lanes,
    t0: [f32; LANES],
    t1: [f32; LANES],
}

impl<T: Voxel> PacketEntry<T> {
    /// The single-ray entry of lane `l`.
    #[inline(always)]
    fn lane(&self, l: usize) -> Entry<T> {
        Entry {
            r: self.r,
            rep: self.rep,
            e: self.e,
            p: self.p,
            t0: self.t0[l],
            t1: self.t1[l],
        }
    }
}

impl<T: Voxel> Octree<T> {
    /// Whether packets take the packet walk: at full resolution, without counters (module docs).
    pub(super) fn walks_packets<S: Stats>(&self) -> bool {
        !S::ENABLED && LevelsOfDetail::lod(self) == Lod::Full
    }

    /// `out[i] = finish(&rays[i], best)` after the packet walk of each run of up to [`LANES`]
    /// rays (`any_hit` for shadow rays), `best` the ray's best crossing.
    pub(super) fn each_packet<O>(
        &self,
        rays: &[Ray],
        out: &mut [O],
        any_hit: bool,
        finish: impl Fn(&Ray, &BestHit) -> O,
    ) {
        for_packets(rays, out, |rs, os| {
            let mut best = [BestHit::new(); LANES];
            self.walk_packet(rs, any_hit, &mut best);
            for ((ray, o), best) in rs.iter().zip(os).zip(&best) {
                *o = finish(ray, best);
            }
        });
    }

    /// Walk up to [`LANES`] rays together at full resolution (module docs); lane `l`'s result
    /// is what [`Octree::walk`] gives `rays[l]` (exponent 0).
    pub(super) fn walk_packet(&self, rays: &[Ray], any_hit: bool, best: &mut [BestHit; LANES]) {
        assert!(rays.len() <= LANES, "at most LANES rays per packet");
        let mut cur = PacketEntry {
            r: self.root.r,
            rep: self.root.rep,
            e: self.layout.root_e,
            p: [0; 3],
            mask: 0,
            t0: [0.0; LANES],
            t1: [0.0; LANES],
        };
        for (l, ray) in rays.iter().enumerate() {
            if let Some(root) = self.root_entry(ray) {
                cur.mask |= 1 << l;
                cur.t0[l] = root.t0;
                cur.t1[l] = root.t1;
            }
        }
        let cells = self.layout.volume.dims.map(|x| x - 1);
        let query = &self.query;
        let mut c = RayCounters::default();
        let mut path = [(Ref::<T>::Empty, [0u32; 3], T::MIN); MAX_E + 1];
        let mut slots = Stack::<PacketEntry<T>, STACK>::slots();
        let mut stack = Stack::new(&mut slots);
        // Shadow rays that have found a crossing.
        let mut done: Lanes = 0;
        'walk: loop {
            'node: {
                let mut act: Lanes = 0;
                for l in lanes(cur.mask & !done) {
                    // The single-ray walk skips a node when `t0 > best.t()` (false for NaN).
                    if cur.t0[l].partial_cmp(&best[l].t()) != Some(std::cmp::Ordering::Greater) {
                        act |= 1 << l;
                    }
                }
                if act == 0 {
                    break 'node;
                }
                let e = cur.e;
                if act.count_ones() == 1 {
                    let l = act.trailing_zeros() as usize;
                    let mut best_e = 0u32;
                    let mut w = SingleWalk {
                        best: &mut best[l],
                        best_e: &mut best_e,
                        path: &mut path,
                        c: &mut c,
                        any_hit,
                    };
                    self.walk_from(&rays[l], cur.lane(l), &mut w);
                    if any_hit && best[l].found() {
                        done |= 1 << l;
                    }
                    break 'node;
                }
                path[e as usize] = (cur.r, cur.p, cur.rep);
                let p = cur.p.map(|x| x as u64);
                let mut iv = [[(0.0f32, 0.0f32); 8]; LANES];
                for l in lanes(act) {
                    iv[l] = Self::split(&rays[l], e, p, cur.t0[l], cur.t1[l]);
                }
                // The lanes passing through each child (or cell, at a brick).
                let mut through = [0 as Lanes; 8];
                for (ci, m) in through.iter_mut().enumerate() {
                    for l in lanes(act) {
                        let (s, t) = iv[l][ci];
                        if s.partial_cmp(&t) == Some(std::cmp::Ordering::Less) {
                            *m |= 1 << l;
                        }
                    }
                }
                if e == 1 {
                    // The brick's cells are its "children" (see the single-ray walk): the
                    // neighbour bricks any lane's passed cells reach into, fetched once.
                    let mut needed = 0u8;
                    for (ci, &m) in through.iter().enumerate() {
                        if m != 0 {
                            needed |= REACH[ci];
                        }
                    }
                    let mut block = [T::default(); 27];
                    self.leaf_block(&path, p, needed, &mut block);
                    let lo = p.map(|x| 2 * x);
                    for (ci, &m) in through.iter().enumerate() {
                        let (i, j, k) = (ci & 1, (ci >> 1) & 1, ci >> 2);
                        let cell = [lo[0] + i as u64, lo[1] + j as u64, lo[2] + k as u64];
                        if m == 0 || (0..3).any(|a| cell[a] >= cells[a]) {
                            continue;
                        }
                        let corners: CellCorners = std::array::from_fn(|n| {
                            let (x, y, z) = (i + (n & 1), j + ((n >> 1) & 1), k + (n >> 2));
                            block[x + 3 * (y + 3 * z)].to_f32()
                        });
                        // `test_cell` per lane, its span test hoisted (the same corners).
                        if !corners_span(&corners, query) {
                            continue;
                        }
                        let cell = cell.map(|x| x as u32);
                        for l in lanes(m) {
                            if let Some((t, iso)) =
                                intersect_cell_query(&rays[l], cell, &corners, query)
                            {
                                best[l].offer(t, cell, iso);
                            }
                        }
                    }
                } else {
                    let mut kids = [MaybeUninit::<(f32, PacketEntry<T>)>::uninit(); 8];
                    let mut nk = 0usize;
                    for (ci, &m) in through.iter().enumerate() {
                        if m == 0 {
                            continue;
                        }
                        let ch = self.child(cur.r, e, cur.p, ci);
                        if matches!(ch.r, Ref::Empty)
                            || !query.any_in(ch.min.to_f32(), ch.max.to_f32())
                        {
                            continue;
                        }
                        let mut entry = PacketEntry {
                            r: ch.r,
                            rep: ch.rep,
                            e: e - 1,
                            p: std::array::from_fn(|a| 2 * cur.p[a] + ((ci >> a) & 1) as u32),
                            mask: m,
                            t0: [0.0; LANES],
                            t1: [0.0; LANES],
                        };
                        let mut first = f32::INFINITY;
                        for l in lanes(m) {
                            (entry.t0[l], entry.t1[l]) = iv[l][ci];
                            first = first.min(iv[l][ci].0);
                        }
                        // Insertion by the packet's earliest entry (front to back).
                        let mut at = nk;
                        while at > 0 {
                            // SAFETY: slots below `nk` were written.
                            let prev = unsafe { kids[at - 1].assume_init() };
                            if prev.0 <= first {
                                break;
                            }
                            kids[at].write(prev);
                            at -= 1;
                        }
                        kids[at].write((first, entry));
                        nk += 1;
                    }
                    if nk > 0 {
                        for k in (1..nk).rev() {
                            // SAFETY: slots below `nk` were written.
                            stack.push(unsafe { kids[k].assume_init() }.1);
                        }
                        // SAFETY: nk > 0, slot 0 was written.
                        cur = unsafe { kids[0].assume_init() }.1;
                        continue 'walk;
                    }
                }
                if any_hit {
                    for l in lanes(act) {
                        if best[l].found() {
                            done |= 1 << l;
                        }
                    }
                }
            }
            // A node pushes at most 7 children and the walk descends at most `root_e ≤ MAX_E`
            // levels: fewer than 7 · (MAX_E + 1) < STACK entries are ever pending.
            match stack.pop() {
                Some(next) => cur = next,
                None => break,
            }
        }
    }
}
