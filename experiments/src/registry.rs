//! The structures the command line knows, and how to build one over a volume.
//!
//! Adding a structure: one arm in [`with_structure`] and its name in [`BUILT`].

use std::sync::Arc;

use anyhow::{bail, Result};
use structures::accel::Accelerator;
use structures::{with_volume, AnyVolume, KdParams, KdTree, Reference, Volume, Voxel};

/// Structures that can be used now.
pub const BUILT: &[&str] = &["reference", "kdtree"];

/// Structures the testbed will have, not built yet.
pub const PLANNED: &[&str] = &["wald", "treelet", "grid", "octree", "bvh"];

/// Something to do with a structure once it is built, whatever its type and voxel type.
pub trait Visit {
    type Out;
    /// `build_seconds`: how long building `acc` over `volume` took.
    fn visit<A: Accelerator, T: Voxel>(
        self,
        acc: A,
        volume: &Arc<Volume<T>>,
        build_seconds: f64,
    ) -> Self::Out;
}

/// A clear error for a name that is not a built structure.
pub fn check_name(name: &str) -> Result<()> {
    if BUILT.contains(&name) {
        return Ok(());
    }
    if PLANNED.contains(&name) {
        bail!(
            "structure `{name}` is not built yet; the structures available now are: {}",
            BUILT.join(", ")
        );
    }
    bail!(
        "unknown structure `{name}`; the structures available now are: {} (planned: {})",
        BUILT.join(", "),
        PLANNED.join(", ")
    );
}

/// Build structure `name` over `volume` and hand it to `v`.
pub fn with_structure<V: Visit>(name: &str, volume: AnyVolume, v: V) -> Result<V::Out> {
    check_name(name)?;
    with_volume!(volume, vol => {
        let vol = Arc::new(vol);
        let start = std::time::Instant::now();
        match name {
            "reference" => {
                let acc = Reference::new(vol.clone());
                Ok(v.visit(acc, &vol, start.elapsed().as_secs_f64()))
            }
            "kdtree" => {
                let acc = KdTree::build(vol.clone(), KdParams::default())?;
                Ok(v.visit(acc, &vol, start.elapsed().as_secs_f64()))
            }
            _ => unreachable!("check_name admits only built structures"),
        }
    })
}
