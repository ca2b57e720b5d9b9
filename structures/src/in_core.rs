//! What the in-core structures over a [`Volume`] share: the volume they trace and the query
//! they were last prepared for, and the parts of [`Accelerator`](crate::accel::Accelerator)
//! that only read or set those two (`in_core_methods!` writes the ones that only read them).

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

    /// `structure_bytes` of the structure's own beside the volume's samples; nothing on disk.
    pub fn memory(&self, structure_bytes: u64) -> MemoryReport {
        memory(&self.volume, structure_bytes)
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

/// `structure_bytes` of a structure's own beside the samples of `volume`, in memory; nothing
/// on disk.
pub fn memory<T: Voxel>(volume: &Volume<T>, structure_bytes: u64) -> MemoryReport {
    MemoryReport {
        structure_bytes,
        voxel_bytes: volume.byte_len(),
        disk_bytes: None,
    }
}

/// The [`Accelerator`](crate::accel::Accelerator) methods of an in-core structure named
/// `$name` that only read its volume and query: `name`, `dims`, `spacing` and `query`, and
/// with `traced: FIELD` (a [`Traced`] in that field) `prepare` too, which only keeps the
/// query; with `volume: FIELD, query: FIELD` the structure keeps them itself (and prepares
/// itself). Used inside the structure's `impl Accelerator`.
macro_rules! in_core_methods {
    ($name:literal, traced: $traced:ident) => {
        $crate::in_core::in_core_methods!($name, volume: $traced.volume, query: $traced.query);

        fn prepare(
            &mut self,
            query: &$crate::accel::Query,
        ) -> Result<$crate::accel::PrepareReport, $crate::accel::StructureError> {
            self.$traced.prepare(query)
        }
    };
    ($name:literal, volume: $($volume:ident).+, query: $($query:ident).+) => {
        $crate::accel::identity_methods!(
            self,
            $name,
            dims: self.$($volume).+.dims(),
            spacing: self.$($volume).+.spacing(),
        );

        fn query(&self) -> &$crate::accel::Query {
            &self.$($query).+
        }
    };
}
pub(crate) use in_core_methods;
