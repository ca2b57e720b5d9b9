//! The paper's treelet traversal for packets: the specialised walk (`specialised.rs`) with up
//! to [`LANES`] rays at once.
//!
//! # What the papers say
//!
//! Friedrich et al. (§3.2.1) trace single rays; the kd-tree they compare against (Wald et al.,
//! TVCG 2005, §5) traces SIMD packets: a packet descends into a child if any of its active rays
//! needs it, each ray keeping its own interval and early termination. The treelet file is that
//! kd-tree cut into treelets, so the packet walk of the kd-tree family (`kdtree::packet`)
//! carries over; what the specialised walk adds carries over too: one treelet at a time, a node
//! is its heap position in the treelet's record, one MMU check per treelet entered.
//!
//! # What we chose where they are silent
//!
//! * **Bit-identical to the specialised single-ray walk**, by the kd packet walk's argument:
//!   per ray, the same arithmetic (`Ray::plane_t` lane by lane, `f32::min`/`max`, the same
//!   comparisons) on the same nodes in the same order; a ray is active in a node when its
//!   interval there has positive length and starts no later than its best crossing. The lane
//!   steps (clip, split, visit test, results) are the kd packet walk's own
//!   (`kdtree::packet`: `PacketRays::split`, `LaneResults`); the node's range, its split and
//!   its children's places, the child treelet's frame and a leaf's cells and corners are the
//!   single walk's ([`Walker`]), computed once for the packet.
//! * **One MMU check per treelet per packet.** When a child treelet is not present, every ray
//!   active at its root is missing, as each would be alone (it would have entered that
//!   treelet at the same point of its walk).
//! * **Frames by level**, as in the single walk: the packet's pending entries name their
//!   treelet by its level. The frames are filled once per packet rather than left
//!   uninitialised (the single walk's per-ray saving), so this walk has no `unsafe`.
//! * **One ray left**: the rest of that subtree is that ray's single-ray walk
//!   ([`Walker::walk_from`], from the same node, frame and best crossing), then the packet goes
//!   on with its stack.
//! * Which rays form a packet (`kdtree::packet::packet_lanes`: no zero direction component,
//!   the signs of the first such ray) and no counters: as the kd packet walk.
//! * **Measured**: 0.93–0.97× the generic packet walk's rays/s before the packet lane masks
//!   became SSE compares, 1.02–1.03× after (the treelet module docs); kept so that `walk` names the traversal of both paths and the paper's claim is tested
//!   where the renderer spends its time.

use super::{At, Node, Walker, MAX_TREELET_LEVELS};
use crate::accel::RayCounters;
use crate::kdtree::core::MAX_LEVELS;
use crate::kdtree::packet::{
    cell_intervals, clip_lanes, lanes, trace_lanes, LaneResults, Lanes, Packet, PacketRays,
};
use crate::kdtree::{WalkResult, LANES};
use crate::ray::Ray;
use crate::stack::Stack;
use crate::treelet::Treelet;
use crate::volume::Voxel;

impl<T: Voxel> Treelet<T> {
    /// The specialised walk of up to [`LANES`] rays over the levels `0..=t_last`: `out[l]` is
    /// exactly what `walk_specialised` returns for `rays[l]`. Rays the packet cannot take
    /// (`kdtree::packet::packet_lanes`) are walked one by one.
    pub(in crate::treelet) fn walk_packet_specialised(
        &self,
        t_last: usize,
        rays: &[Ray],
        any_hit: bool,
        out: &mut [WalkResult],
    ) {
        let mut c = RayCounters::default();
        let w = self.walker(t_last);
        trace_lanes(
            rays,
            out,
            any_hit,
            |ray| self.walk_specialised::<false>(t_last, ray, &mut c, any_hit),
            |packet, take, st| w.walk_lanes(packet, take, st),
        );
    }
}

impl<T: Voxel> Walker<'_, T> {
    /// The packet walk proper over the lanes `take` of `rays` (all with the same direction
    /// signs and no zero component), into `st`.
    #[inline]
    fn walk_lanes(&self, rays: &[Ray; LANES], take: Lanes, st: &mut LaneResults) {
        let (mask, t) = clip_lanes(self.v.schedule, rays, take);
        if mask == 0 {
            return;
        }
        let any_hit = st.any_hit;
        let mut c = RayCounters::default();
        let Ok(mut fr) = self.enter::<false>(0, 0, [0; 3], &mut c) else {
            st.missing = mask;
            return;
        };
        let p = PacketRays::of(rays, mask.trailing_zeros() as usize);
        // One frame per treelet level (once per packet: filled, not left uninitialised as in
        // the single walk, whose per-ray cost that is).
        let mut frames = [fr; MAX_TREELET_LEVELS];
        let mut slots = Stack::<Packet<Node>, { MAX_LEVELS + 1 }>::slots();
        let mut stack = Stack::new(&mut slots);
        let root = Node {
            local: 0,
            level: 0,
            frame: 0,
            parts: [0; 3],
            t0: 0.0,
            t1: 0.0,
        };
        let mut cur = Packet::new(root, mask, t);
        'walk: loop {
            // The lanes that visit `cur` (see `LaneResults::visiting`).
            let m = st.visiting(&cur.t0, cur.mask);
            if m.is_power_of_two() {
                // One ray left in this subtree: its single-ray walk from here on.
                let l = m.trailing_zeros() as usize;
                let r = self.walk_from::<false>(
                    &rays[l],
                    &mut c,
                    any_hit,
                    cur.lane(l),
                    fr,
                    &mut st.best[l],
                );
                st.settle_one(l, r);
            } else if m != 0 {
                // The node, tested again as the root of the child treelet it enters.
                'node: loop {
                    if (cur.n.level as u32) < fr.end {
                        if !self.node_in_query(fr.base, cur.n.local) {
                            break 'node;
                        }
                        let n = cur.n;
                        let ch = self.children(n, n.local, n.level, n.parts, Node::at);
                        let children = [ch.low, ch.high];
                        if !p.split(ch.axis, ch.plane, &mut cur, m, children, &mut stack) {
                            break 'node;
                        }
                        continue 'walk;
                    }
                    if (fr.t as usize) < self.t_last {
                        // The root of a child treelet: one MMU request for the packet.
                        let (t, id) = Walker::<T>::child_treelet(&fr, cur.n.local);
                        let Ok(child) = self.enter::<false>(t, id, cur.n.parts, &mut c) else {
                            st.missing |= m;
                            break 'node;
                        };
                        fr = child;
                        frames[t] = fr;
                        cur.n.local = 0;
                        cur.n.frame = t as u16;
                        continue 'node;
                    }
                    // A leaf: each spanning cell's corners read once, the solver per lane.
                    let best = &mut st.best;
                    self.leaf_cells_spanning(
                        &fr,
                        cur.n.local,
                        cur.n.parts,
                        // The corners before the lanes' intervals, as the kd packet
                        // walk's leaf test does (`kdtree::packet::test_leaf_cells_packet`).
                        |_| Some(()),
                        |cell, corners, at| match at {
                            At::Finest(()) => {
                                let (passing, spans) = cell_intervals(rays, m, cell);
                                for l in lanes(passing) {
                                    let at = At::Finest(spans[l]);
                                    if let Some((t, iso)) = self.solve(&rays[l], cell, corners, at)
                                    {
                                        best[l].offer(t, cell, iso);
                                    }
                                }
                            }
                            At::Box(lo, hi) => {
                                for l in lanes(m) {
                                    let at = At::Box(lo, hi);
                                    if let Some((t, iso)) = self.solve(&rays[l], cell, corners, at)
                                    {
                                        best[l].offer(t, cell, iso);
                                    }
                                }
                            }
                        },
                    );
                    st.settle(m);
                    break 'node;
                }
            }
            // At most one entry is pushed per kd level on the way down: the stack holds them.
            match stack.pop_ref() {
                Some(next) => cur.assign(next),
                None => break,
            }
            if cur.n.frame as u32 != fr.t {
                // An entry of treelet level `f` was pushed while the packet walked the frame
                // of level `f`; that frame is only written again on entering a child of level
                // `f - 1`, at the top of the stack, after every pending entry of level `f`.
                fr = frames[cur.n.frame as usize];
            }
        }
    }
}
