//! `isoaccel generate`: a synthetic data set to a NRRD file.

use anyhow::{bail, Result};

use crate::io::ensure_parent;
use crate::GenerateArgs;

pub fn generate(a: GenerateArgs) -> Result<()> {
    let info = harness::datasets::info(&a.name)?;
    let dims = a.dims.unwrap_or([a.size; 3]);
    let voxel = a.voxel.unwrap_or(info.default_type);
    let nrrd = a
        .out
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("nrrd") || e.eq_ignore_ascii_case("nhdr"));
    if !nrrd {
        bail!(
            "{}: --out must end in .nrrd (one file) or .nhdr (header plus .raw); \
             generate writes NRRD only",
            a.out.display()
        );
    }
    ensure_parent(&a.out)?;
    let report = harness::datasets::generate_to_file(
        &a.name,
        dims,
        a.seed,
        voxel,
        &a.out,
        &crate::progress::reported(),
    )?;
    println!(
        "{}: {} {}×{}×{} {} (seed {}), {:.1} MB in {:.2} s ({:.0} MB/s); default iso {}",
        a.out.display(),
        a.name,
        dims[0],
        dims[1],
        dims[2],
        voxel,
        a.seed,
        report.bytes as f64 / 1e6,
        report.seconds,
        report.mb_per_s,
        harness::datasets::default_iso(&a.name, voxel)
    );
    Ok(())
}
