//! The grid's packet traversal: up to [`LANES`] rays walk the macrocell hierarchy together,
//! a macrocell's range and a cell's corners read once for the rays that are in it at once.
//!
//! # What the papers say, and what we chose
//!
//! Parker et al. trace single rays; Wald et al.'s coherent grid traversal (SIGGRAPH 2006) walks
//! a packet's frustum slice by slice, a different order of cells. We keep the one exact DDA per
//! ray (the cells each ray visits, and their order, are those of its single-ray walk, so its
//! hits are bit-identical without any appeal to the tie rule) and share what rays of a packet
//! read at the same time:
//!
//! * At each level, every active ray has its own [`Dda`] over the parent macrocell. The packet
//!   takes the ray whose current block it leaves first (the front one along coherent rays), and
//!   every ray whose current block is the same block: that block's range (or cell corners) is
//!   read once for them, the level below is walked for them as a packet, and each of them steps
//!   its own DDA. Rays in a block face (a [`Dda::dual_mask`]) go alone.
//! * When one ray is left at a level, it finishes that level with the single-ray code
//!   ([`Grid::level_walk`]).
//! * Shadow rays leave the packet at their first crossing; a ray whose data is missing (an I/O
//!   error or a bad brick) leaves it missing, as alone.
//! * The packet holds one pinned page at a time (its last brick, as a single ray does) and lets
//!   go of it before a ray of it walks on alone.

use super::walk::WalkEnd;
use super::*;
use crate::kdtree::packet::{lanes, Lanes, LANES};

const ALONE_AT_CELLS: bool = false;

/// The lanes of a packet walk that have ended: data missing, or (shadow rays) a crossing found.
pub(super) struct PacketEnd {
    any_hit: bool,
    pub failed: Lanes,
    found: Lanes,
}

impl PacketEnd {
    #[inline(always)]
    fn stopped(&self) -> Lanes {
        self.failed | self.found
    }
}

impl<T: Voxel> Grid<T> {
    /// Walk up to [`LANES`] rays together (module docs); lane `l` gets in `best[l]` what
    /// [`Grid::walk`] gives `rays[l]`; the returned lanes are those whose data was missing.
    pub(super) fn walk_packet(
        &self,
        rays: &[Ray],
        any_hit: bool,
        best: &mut [BestHit; LANES],
    ) -> Lanes {
        assert!(rays.len() <= LANES, "at most LANES rays per packet");
        let mut end = PacketEnd {
            any_hit,
            failed: 0,
            found: 0,
        };
        let mask = ((1u32 << rays.len()) - 1) as Lanes;
        let mut c = RayCounters::default();
        self.level_packet(
            0,
            [0; 3],
            self.shape.cells,
            rays,
            mask,
            best,
            &mut c,
            &mut end,
        );
        end.failed
    }

    /// Level `k` over the cells `[lo, hi)` for the lanes of `mask`.
    #[allow(clippy::too_many_arguments)]
    fn level_packet(
        &self,
        k: usize,
        lo: [u64; 3],
        hi: [u64; 3],
        rays: &[Ray],
        mask: Lanes,
        best: &mut [BestHit; LANES],
        c: &mut RayCounters,
        end: &mut PacketEnd,
    ) {
        let e = self.shape.extent[k];
        let mut dda = [None::<Dda>; LANES];
        let mut live: Lanes = 0;
        for l in lanes(mask) {
            let r = &rays[l];
            dda[l] = Dda::new(r, lo, hi, e, r.t_min, r.t_max);
            if dda[l].is_some() {
                live |= 1 << l;
            }
        }
        let last_level = k + 1 == self.shape.depth as usize;
        let mut last = None;
        loop {
            live &= !end.stopped();
            if live == 0 {
                return;
            }
            if live.count_ones() == 1 || (ALONE_AT_CELLS && last_level) {
                // The packet's pin goes first (the ray may ask for another page).
                drop(last.take());
                for l in lanes(live) {
                    let Some(d) = dda[l] else { continue };
                    let mut w = WalkEnd {
                        any_hit: end.any_hit,
                        failed: false,
                        found: false,
                    };
                    self.level_walk(k, d, &rays[l], &mut best[l], c, &mut w);
                    end.failed |= (w.failed as Lanes) << l;
                    end.found |= (w.found as Lanes) << l;
                }
                return;
            }
            // The ray whose current block ends first, and every ray in that block.
            let mut lead = live.trailing_zeros() as usize;
            let mut lead_t = f32::INFINITY;
            for l in lanes(live) {
                let Some(d) = &dda[l] else { continue };
                if d.next_t() < lead_t {
                    lead = l;
                    lead_t = d.next_t();
                }
            }
            let Some(d0) = dda[lead] else { return };
            let mut group: Lanes = 1 << lead;
            if d0.dual_mask() == 0 {
                for l in lanes(live & !group) {
                    if let Some(d) = &dda[l] {
                        if d.dual_mask() == 0 && d.block() == d0.block() {
                            group |= 1 << l;
                        }
                    }
                }
            }
            with_duals(d0.block(), d0.dual_mask(), |b| {
                let g = group & !end.stopped();
                if g == 0 {
                    return;
                }
                let (clo, chi) = d0.cells_of(b);
                if last_level {
                    let cell = clo.map(|v| v as u32);
                    let Some(corners) = self.corners(cell, &mut last, c) else {
                        end.failed |= g;
                        return;
                    };
                    for l in lanes(g) {
                        test_cell(&rays[l], cell, &corners, &self.query, &mut best[l], c);
                        if end.any_hit && best[l].found() {
                            end.found |= 1 << l;
                        }
                    }
                } else {
                    let gd = self.shape.blocks[k];
                    let m: [u64; 3] = std::array::from_fn(|a| clo[a] / e[a]);
                    let [mn, mx] = self.levels[k][(m[0] + gd[0] * (m[1] + gd[1] * m[2])) as usize];
                    if self.query.any_in(mn.to_f32(), mx.to_f32()) {
                        self.level_packet(k + 1, clo, chi, rays, g, best, c, end);
                    }
                }
            });
            for l in lanes(group) {
                let stepped = match &mut dda[l] {
                    Some(d) => end.stopped() & (1 << l) == 0 && d.step(&rays[l], best[l].t()),
                    None => false,
                };
                if !stepped {
                    live &= !(1 << l);
                }
            }
        }
    }
}
