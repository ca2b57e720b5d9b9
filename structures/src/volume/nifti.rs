//! NIfTI-1 volumes (`.nii`, `.nii.gz`), read with the `nifti` crate.

use std::path::Path;

use super::{AnyVolume, VolumeError};

/// Read a NIfTI-1 file.
pub fn read_nifti(path: &Path) -> Result<AnyVolume, VolumeError> {
    let _ = path;
    todo!("NIfTI reader")
}
