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

use crate::accel::{
    Accelerator, BestHit, Hit, MemoryReport, Outcome, PrepareReport, Query, RayCounters, Residency,
    Stats, StructureError,
};
use crate::cell::{corners_span, intersect_cell_query, normal_at};
use crate::ray::Ray;
use crate::volume::{Volume, Voxel};

/// Brute-force 3D-DDA over the cell grid.
pub struct Reference<T: Voxel> {
    volume: Arc<Volume<T>>,
    query: Query,
}

impl<T: Voxel> Reference<T> {
    /// The reference over a volume, prepared for nothing yet (iso 0 until [`Accelerator::prepare`]).
    pub fn new(volume: Arc<Volume<T>>) -> Self {
        Reference {
            volume,
            query: Query::single(0.0),
        }
    }

    /// The volume traced.
    pub fn volume(&self) -> &Arc<Volume<T>> {
        &self.volume
    }
}

/// The DDA state along one axis.
#[derive(Clone, Copy)]
struct Axis {
    col: i64,
    step: i64,
    next_t: f32,
}

/// The cell column along axis `a` that contains the ray at `t_enter`, decided by plane
/// crossings so that it agrees with the solver's own cell intervals.
fn start_column(ray: &Ray, a: usize, guess: f32, cells: i64, t_enter: f32) -> i64 {
    let mut col = (guess.floor() as i64).clamp(0, cells - 1);
    let d = ray.dir[a];
    if d > 0.0 {
        while col < cells - 1 && ray.plane_t(a, (col + 1) as f32) <= t_enter {
            col += 1;
        }
        while col > 0 && ray.plane_t(a, col as f32) > t_enter {
            col -= 1;
        }
    } else if d < 0.0 {
        while col > 0 && ray.plane_t(a, col as f32) <= t_enter {
            col -= 1;
        }
        while col < cells - 1 && ray.plane_t(a, (col + 1) as f32) > t_enter {
            col += 1;
        }
    }
    col
}

impl<T: Voxel> Accelerator for Reference<T> {
    fn name(&self) -> &'static str {
        "reference"
    }

    fn dims(&self) -> [usize; 3] {
        self.volume.dims()
    }

    fn memory(&self) -> MemoryReport {
        MemoryReport {
            structure_bytes: 0,
            voxel_bytes: self.volume.byte_len(),
            disk_bytes: None,
        }
    }

    fn prepare(&mut self, query: &Query) -> Result<PrepareReport, StructureError> {
        self.query = *query;
        Ok(PrepareReport::default())
    }

    fn query(&self) -> &Query {
        &self.query
    }

    fn intersect<S: Stats>(&self, ray: &Ray, stats: &mut S) -> Outcome {
        let mut c = RayCounters::default();
        let best = self.walk(ray, &mut c);
        stats.record(&c);
        match best.get() {
            Some((t, cell, iso_index)) => {
                let position = ray.at(t);
                Outcome::Hit(Hit {
                    t,
                    cell,
                    lod: 0,
                    iso_index,
                    position,
                    normal: normal_at(&*self.volume, cell, position),
                })
            }
            None => Outcome::Miss,
        }
    }

    fn residency(&self) -> Residency {
        Residency::in_core(self.volume.byte_len())
    }
}

impl<T: Voxel> Reference<T> {
    fn walk(&self, ray: &Ray, c: &mut RayCounters) -> BestHit {
        let mut best = BestHit::new();
        let vol = &*self.volume;
        let (lo, hi) = self.bounds();
        let (t_enter, t_exit) = ray.clip_box(lo, hi);
        if t_enter.partial_cmp(&t_exit) != Some(std::cmp::Ordering::Less) {
            return best;
        }
        let cells = vol.cell_dims().map(|n| n as i64);
        let p = ray.at(t_enter);
        let mut axes = [Axis {
            col: 0,
            step: 0,
            next_t: f32::INFINITY,
        }; 3];
        // Axes along which the ray lies in an interior cell face: both neighbours are visited.
        let mut dual_mask = 0usize;
        for a in 0..3 {
            let d = ray.dir[a];
            let ax = &mut axes[a];
            if d == 0.0 {
                let o = ray.origin[a];
                ax.col = (o.floor() as i64).clamp(0, cells[a] - 1);
                if o.fract() == 0.0 && o > 0.0 && o < cells[a] as f32 {
                    dual_mask |= 1 << a;
                }
            } else {
                ax.col = start_column(ray, a, p[a], cells[a], t_enter);
                ax.step = if d > 0.0 { 1 } else { -1 };
                let plane = if d > 0.0 { ax.col + 1 } else { ax.col };
                ax.next_t = ray.plane_t(a, plane as f32);
            }
        }
        let query = &self.query;
        loop {
            c.nodes += 1;
            c.leaves += 1;
            for mask in 0..8usize {
                if mask & !dual_mask != 0 {
                    continue;
                }
                let cell = [
                    (axes[0].col - (mask & 1) as i64) as u32,
                    (axes[1].col - ((mask >> 1) & 1) as i64) as u32,
                    (axes[2].col - ((mask >> 2) & 1) as i64) as u32,
                ];
                let corners = vol.cell_corners(cell);
                if !corners_span(&corners, query) {
                    continue;
                }
                c.cells += 1;
                if let Some((t, iso)) = intersect_cell_query(ray, cell, &corners, query) {
                    c.cell_hits += 1;
                    best.offer(t, cell, iso);
                }
            }
            // Step along the axis whose next plane comes first (x before y before z on ties).
            let mut a = 0;
            for b in 1..3 {
                if axes[b].next_t < axes[a].next_t {
                    a = b;
                }
            }
            let tn = axes[a].next_t;
            if tn > t_exit || tn > best.t() || tn.is_infinite() {
                break;
            }
            let ax = &mut axes[a];
            ax.col += ax.step;
            if ax.col < 0 || ax.col >= cells[a] {
                break;
            }
            let plane = if ax.step > 0 { ax.col + 1 } else { ax.col };
            ax.next_t = ray.plane_t(a, plane as f32);
        }
        best
    }
}
