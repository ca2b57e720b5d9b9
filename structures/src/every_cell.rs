//! `every-cell`: the toy structure of the catalog test (`experiments/tests/catalog.rs`),
//! compiled only with the `every-cell` feature (the workspace's tests turn it on).
//!
//! It exists to prove that a new structure is its module plus one line in the catalog: with
//! this file and its line in [`crate::catalog`], it appears in `isoaccel --help`, `compare`,
//! the conformance suite, the benches and the figures. It hands every cell of the volume to
//! the one solver and keeps the first crossing under the tie rule: no acceleration at all, so
//! use it on small volumes only.

use crate::accel::{Accelerator, BestHit, MemoryReport, Outcome, Stats};
use crate::catalog::Descriptor;
use crate::cell::test_cell;
use crate::in_core::Traced;
use crate::ray::Ray;
use crate::volume::Voxel;

/// Every cell, tested one after another.
pub struct EveryCell<T: Voxel> {
    traced: Traced<T>,
}

impl<T: Voxel> Accelerator for EveryCell<T> {
    crate::in_core::in_core_methods!("every-cell", traced: traced);

    fn memory(&self) -> MemoryReport {
        self.traced.memory(0)
    }

    fn intersect<S: Stats>(&self, ray: &Ray, stats: &mut S) -> Outcome {
        let mut best = BestHit::new();
        let volume = &self.traced.volume;
        let cd = volume.cell_dims();
        stats.counted(|c| {
            for k in 0..cd[2] as u32 {
                for j in 0..cd[1] as u32 {
                    for i in 0..cd[0] as u32 {
                        c.nodes += 1;
                        let cell = [i, j, k];
                        let corners = volume.cell_corners(cell);
                        test_cell(ray, cell, &corners, &self.traced.query, &mut best, c);
                    }
                }
            }
        });
        self.traced.outcome(ray, &best)
    }
}

crate::catalog::in_core_entry! {
    /// The catalog's entry for [`EveryCell`].
    EveryCellKind for EveryCell,
    Descriptor {
        name: "every-cell",
        summary: "the catalog test's toy: every cell handed to the solver (small volumes only)",
        max_samples: Some(24 * 24 * 24),
        ..Descriptor::DEFAULT
    },
    |volume, _| {
        Ok(EveryCell {
            traced: Traced::new(volume.clone()),
        })
    },
}
