//! `isoaccel generate`: a synthetic data set to a NRRD file (streamed) or a MetaImage file
//! (made in memory).

use anyhow::{bail, Result};

use crate::io::ensure_parent;
use crate::GenerateArgs;

pub fn generate(a: GenerateArgs) -> Result<()> {
    let info = harness::datasets::info(&a.name)?;
    let dims = a.dims.unwrap_or([a.size; 3]);
    let voxel = a.voxel.unwrap_or(info.default_type);
    let ext = |x: &str| a.out.extension().is_some_and(|e| e.eq_ignore_ascii_case(x));
    // What was written, as both kinds of file report it.
    let what = format!(
        "{}: {} {}×{}×{} {voxel} (seed {})",
        a.out.display(),
        a.name,
        dims[0],
        dims[1],
        dims[2],
        a.seed
    );
    if ext("mha") || ext("mhd") {
        ensure_parent(&a.out)?;
        let start = std::time::Instant::now();
        let v = harness::datasets::generate(&a.name, dims, a.seed, voxel)?;
        structures::volume::metaimage::write_metaimage(&a.out, &v)?;
        println!(
            "{what}, MetaImage, {:.2} s; default iso {}",
            start.elapsed().as_secs_f64(),
            harness::datasets::default_iso(&a.name, voxel)
        );
        return Ok(());
    }
    if !(ext("nrrd") || ext("nhdr")) {
        bail!(
            "{}: --out must end in .nrrd (one file), .nhdr (header plus .raw), .mha (MetaImage, \
             one file) or .mhd (MetaImage header plus .raw)",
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
        "{what}, {:.1} MB in {:.2} s ({:.0} MB/s); default iso {}",
        report.bytes as f64 / 1e6,
        report.seconds,
        report.mb_per_s,
        harness::datasets::default_iso(&a.name, voxel)
    );
    Ok(())
}
