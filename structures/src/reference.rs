//! `reference`: the oracle. A 3D-DDA through every cell along the ray, each cell whose corner
//! values span an iso-value handed to the one solver. No acceleration at all: every other
//! structure must return exactly what this one returns.
//!
//! The DDA is exact with respect to the contract in [`crate::accel`]: the starting cell is
//! found by comparing plane crossings (not by rounding a position), ties between axes step one
//! axis at a time (the cell touched in a single point is skipped by the solver), a ray lying in
//! a cell face visits both cells that share it, and the walk goes on while the next cell starts
//! no later than the best crossing found (so equal-t crossings in later cells are seen and the
//! tie rule decides).

use std::sync::Arc;

use crate::accel::{Accelerator, BestHit, MemoryReport, Outcome, RayCounters, Stats};
use crate::cell::test_cell;
use crate::dda::{with_duals, Dda};
use crate::in_core::Traced;
use crate::ray::Ray;
use crate::volume::{Volume, Voxel};

/// Brute-force 3D-DDA over the cell grid.
pub struct Reference<T: Voxel> {
    traced: Traced<T>,
}

impl<T: Voxel> Reference<T> {
    /// The reference over a volume, prepared for nothing yet (iso 0 until [`Accelerator::prepare`]).
    pub fn new(volume: Arc<Volume<T>>) -> Self {
        Reference {
            traced: Traced::new(volume),
        }
    }

    /// The volume traced.
    pub fn volume(&self) -> &Arc<Volume<T>> {
        &self.traced.volume
    }
}

impl<T: Voxel> Accelerator for Reference<T> {
    crate::in_core::in_core_methods!("reference", traced: traced);

    fn memory(&self) -> MemoryReport {
        self.traced.memory(0)
    }

    fn intersect<S: Stats>(&self, ray: &Ray, stats: &mut S) -> Outcome {
        let best = stats.counted(|c| self.walk(ray, c));
        self.traced.outcome(ray, &best)
    }
}

impl<T: Voxel> Reference<T> {
    fn walk(&self, ray: &Ray, c: &mut RayCounters) -> BestHit {
        let mut best = BestHit::new();
        let vol = &*self.traced.volume;
        let cells = vol.cell_dims().map(|n| n as u64);
        let Some(mut dda) = Dda::new(ray, [0; 3], cells, [1; 3], ray.t_min, ray.t_max) else {
            return best;
        };
        let query = &self.traced.query;
        loop {
            c.nodes += 1;
            c.leaves += 1;
            with_duals(dda.block(), dda.dual_mask(), |b| {
                let cell = b.map(|v| v as u32);
                let corners = vol.cell_corners(cell);
                test_cell(ray, cell, &corners, query, &mut best, c);
            });
            if !dda.step(ray, best.t()) {
                break;
            }
        }
        best
    }
}

crate::catalog::in_core_entry! {
    /// The catalog's entry for [`Reference`].
    ReferenceKind for Reference,
    crate::catalog::Descriptor {
        name: "reference",
        summary: "the oracle: a 3D-DDA through every cell, no culling",
        ..crate::catalog::Descriptor::DEFAULT
    },
    |volume, _| Ok(Reference::new(volume.clone())),
}
