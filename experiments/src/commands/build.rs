//! `isoaccel build`: a structure's file.

use anyhow::{bail, Result};

use super::shared::{ooc_options, open_input, Stamp};
use crate::io::ensure_parent;
use crate::registry::{self, Input};
use crate::BuildArgs;
use structures::part::PartOf;

pub fn build(a: BuildArgs) -> Result<()> {
    let d = registry::check_name(&a.name)?;
    if d.file.is_none() {
        bail!(
            "structure `{}` has no file of its own (it is built in memory when a command uses \
             it); structures with files: {}; nothing was written to {}",
            a.name,
            structures::catalog::with_files().join(", "),
            a.out.display()
        );
    }
    let out = match a.part {
        Some((r, _)) => crate::distributed::rank_path(&a.out, r as usize),
        None => crate::distributed::local_path(&a.out, None)?,
    };
    let a = BuildArgs { out, ..a };
    let stamp = Stamp::take(&a.input.volume)?;
    let volume = match open_input(&a.input)? {
        Input::Volume(v) => v,
        Input::File { path, .. } => {
            bail!(
                "{}: is already a structure file, not a volume",
                path.display()
            )
        }
    };
    // A part of the volume, for data-parallel rendering (its header names the part).
    let volume = match a.part {
        Some((r, n)) => {
            let part = PartOf::new(r, n, volume.dims())?;
            let (c0, c1) = part.owned_layers();
            let (first, end) = part.sample_layers();
            println!(
                "part {r}/{n}: cell layers {c0}..{c1} along z of {}, from the samples {first}..{end}",
                volume.dims()[2] - 1
            );
            part.cut_any(&volume)?
        }
        None => volume,
    };
    if a.out.is_dir() {
        bail!("{}: --out is a folder", a.out.display());
    }
    ensure_parent(&a.out)?;
    let mut settings = ooc_options(&a.input)?.settings;
    // The structure-specific flags are parameters by another name.
    if let Some(depth) = a.grid_depth {
        settings.params.set("depth", depth);
    }
    if let Some((l1, l2)) = a.grid_bricks {
        settings.params.set("bricks", format!("{l1}x{l2}"));
    }
    if let Some(h) = a.height {
        settings.params.set("height", h);
    }
    if a.compact {
        settings.params.set("layout", "compact");
    }
    // For a build, --memory is the build's budget (treelet's external-memory pre-process).
    settings.build_budget_bytes = settings.budget_bytes.take();
    settings.progress = crate::progress::reported();
    let report = structures::catalog::write_file(&a.name, &volume, &a.out, &settings)?;
    // A volume changed during the build makes a file of neither version: remove it.
    if let Err(e) = stamp.check() {
        let _ = std::fs::remove_file(&a.out);
        return Err(e.context(format!("{} was not kept", a.out.display())));
    }
    println!(
        "{}: {} file, {:.1} MB, built in {:.2} s ({})",
        a.out.display(),
        a.name,
        report.bytes as f64 / 1e6,
        report.seconds,
        report.detail
    );
    Ok(())
}
