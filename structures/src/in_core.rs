//! What the in-core structures over a [`Volume`] share: the volume they trace and the query
//! they were last prepared for, and the parts of [`Accelerator`](crate::accel::Accelerator)
//! that only read or set those two.

use std::sync::Arc;

use crate::accel::{BestHit, MemoryReport, Outcome, PrepareReport, Query, StructureError};
use crate::cell::volume_normal_at;
use crate::ray::Ray;
use crate::volume::{Volume, Voxel};

/// A volume in memory and the query a structure over it was last prepared for.
pub struct Traced<T: Voxel> {
    pub volume: Arc<Volume<T>>,
    pub query: Query,
}

impl<T: Voxel> Traced<T> {
    /// Over `volume`, prepared for nothing yet (iso 0 until the structure is prepared).
    pub fn new(volume: Arc<Volume<T>>) -> Self {
        Traced {
            volume,
            query: Query::single(0.0),
        }
    }

    /// Samples per axis of the volume.
    pub fn dims(&self) -> [usize; 3] {
        self.volume.dims()
    }

    /// The volume's sample spacing.
    pub fn spacing(&self) -> [f32; 3] {
        self.volume.spacing()
    }

    /// `structure_bytes` of the structure's own beside the volume's samples; nothing on disk.
    pub fn memory(&self, structure_bytes: u64) -> MemoryReport {
        MemoryReport {
            structure_bytes,
            voxel_bytes: self.volume.byte_len(),
            disk_bytes: None,
        }
    }

    /// Keep `query`, for structures that build nothing per iso-value.
    pub fn prepare(&mut self, query: &Query) -> Result<PrepareReport, StructureError> {
        self.query = *query;
        Ok(PrepareReport::default())
    }

    /// The outcome of `best` for `ray`, its normal from the volume's gradient.
    pub fn outcome(&self, ray: &Ray, best: &BestHit) -> Outcome {
        best.outcome(ray, |cell, p| Some(volume_normal_at(&self.volume, cell, p)))
    }
}
