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
    fn visit<A: Accelerator, T: Voxel>(self, acc: A, volume: &Arc<Volume<T>>) -> Self::Out;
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
        match name {
            "reference" => Ok(v.visit(Reference::new(vol.clone()), &vol)),
            "kdtree" => Ok(v.visit(KdTree::build(vol.clone(), KdParams::default())?, &vol)),
            _ => unreachable!("check_name admits only built structures"),
        }
    })
}
