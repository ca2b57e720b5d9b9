//! What the commands share: opening a volume or an input (volume or structure file), the
//! structure settings and iso-values of the flags, and the stamp that catches an input file
//! changed while a command read it.

use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context, Result};
use structures::accel::Query;
use structures::volume::{self, raw};
use structures::AnyVolume;

use crate::registry::{Input, Options};
use crate::{RawLayoutArgs, TraceArgs, VolumeArgs};

/// The extensions of raw (headerless) volume files.
pub(super) const RAW_EXTENSIONS: [&str; 3] = ["raw", "bin", "dat"];

/// Open a volume file; a raw file (`.raw`, `.bin`, `.dat`) needs dims and voxel type.
pub(super) fn open_volume(path: &Path, layout: &RawLayoutArgs) -> Result<AnyVolume> {
    regular_file(path)?;
    let is_raw = path
        .extension()
        .is_some_and(|e| RAW_EXTENSIONS.iter().any(|r| e.eq_ignore_ascii_case(r)));
    let v = if is_raw {
        let (Some(dims), Some(voxel)) = (layout.dims, layout.voxel) else {
            bail!(
                "{}: a raw file (.raw, .bin, .dat) needs --dims X,Y,Z and --voxel u8|i8|u16|i16|u32|i32|f32|f64",
                path.display()
            );
        };
        let mut l = raw::RawLayout::new(dims, voxel);
        l.big_endian = layout.big_endian;
        l.header_skip = layout.header_skip.unwrap_or(0);
        l.spacing = layout.spacing.unwrap_or([1.0; 3]);
        raw::read_raw_layout(path, &l)?
    } else {
        // The file's header says its dims and type: flags that would be ignored are an error,
        // so that nobody believes they were used.
        if layout.any() {
            bail!(
                "{}: --dims, --voxel, --big-endian, --header-skip and --spacing are for raw files (.raw, .bin, .dat) only; this file's header gives its layout (drop those flags)",
                path.display()
            );
        }
        volume::open(path)?
    };
    Ok(v)
}

pub(super) fn open_input(a: &VolumeArgs) -> Result<Input> {
    regular_file(&a.volume)?;
    Input::open(&a.volume, || open_volume(&a.volume, &a.raw))
}

/// The iso-values as the stored samples see them: a volume read from `i8`/`i16` data is
/// stored with an offset ([`structures::volume::VolumeMeta::stored_iso`]); the user's
/// iso-values are in the file's units. A structure file's header keeps the file type of the
/// volume it was built from, so the same iso-values mean the same surface with it.
pub(super) fn stored_isos(input: &Input, isos: &[f32]) -> Vec<f32> {
    let meta = input.meta();
    isos.iter().map(|&i| meta.stored_iso(i)).collect()
}

/// [`ooc_options`] of a traced input, with the structure flags that are parameters by another
/// name (`--walk`).
pub(super) fn trace_options(a: &TraceArgs) -> Result<Options> {
    let mut o = ooc_options(&a.input)?;
    if let Some(w) = &a.walk {
        o.settings.params.set("walk", w);
    }
    Ok(o)
}

/// The structure asked for, if one is, is in the catalog.
pub(super) fn check_structure(a: &TraceArgs) -> Result<()> {
    if let Some(name) = &a.structure {
        crate::registry::check_name(name)?;
    }
    Ok(())
}

/// An error unless `path` is a regular file (or a link to one): reading a FIFO would wait for
/// a writer forever, and a folder or device is no volume.
pub(super) fn regular_file(path: &Path) -> Result<()> {
    match std::fs::metadata(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            bail!("{}: no such file", path.display())
        }
        Err(e) => Err(anyhow::Error::new(e).context(format!("{}", path.display()))),
        Ok(m) if m.is_file() => Ok(()),
        Ok(m) if m.is_dir() => bail!("{}: is a folder, not a file", path.display()),
        Ok(_) => bail!(
            "{}: is not a regular file (a FIFO, socket or device); give a volume or structure file",
            path.display()
        ),
    }
}

/// The structure settings of `--memory` and `--param KEY=VALUE`.
pub(super) fn ooc_options(a: &VolumeArgs) -> Result<Options> {
    let mut settings = structures::catalog::Settings {
        budget_bytes: a.memory,
        ..Default::default()
    };
    for p in &a.param {
        settings.params.push_pair(p).context("--param")?;
    }
    Ok(Options {
        settings,
        cold: a.cold,
    })
}

/// Warn on stderr about iso-values outside the value range of a volume input (no surface: a
/// blank image, every ray missing). Structure files are not scanned.
pub(super) fn warn_iso_range(input: &Input, path: &Path, isos: &[f32]) {
    if let Input::Volume(v) = input {
        warn_volume_iso_range(v, path, isos);
    }
}

/// [`warn_iso_range`] for a volume.
pub(super) fn warn_volume_iso_range(v: &AnyVolume, path: &Path, isos: &[f32]) {
    // In the file's units, as the iso-values are.
    let (lo, hi) = v.value_range_f32();
    let m = v.meta();
    let range = (m.file_value(lo) as f32, m.file_value(hi) as f32);
    crate::iso_range::warn_once(crate::iso_range::warning(
        &path.display().to_string(),
        isos,
        range,
        &crate::iso_range::suggestion_for_file(range),
    ));
}

pub(super) fn query_of(isos: &[f32]) -> Result<Query> {
    Query::new(isos).map_err(|e| anyhow!("--iso: {e}"))
}

/// What an input file looked like when a command began (length and modification time), so
/// that a file changed underneath the command — rewritten, truncated, or appended to by another
/// program while its map or loader was reading it — is reported instead of trusted. (A
/// detached `.nhdr` header's data file is not stamped; the checksums of the structure files
/// catch changed pages as they are loaded.)
pub(super) struct Stamp {
    path: PathBuf,
    len: u64,
    modified: Option<std::time::SystemTime>,
}

impl Stamp {
    pub(super) fn take(path: &Path) -> Result<Stamp> {
        regular_file(path)?;
        let m = std::fs::metadata(path).with_context(|| format!("{}", path.display()))?;
        Ok(Stamp {
            path: path.to_path_buf(),
            len: m.len(),
            modified: m.modified().ok(),
        })
    }

    /// An error when the file is no longer what it was.
    pub(super) fn check(&self) -> Result<()> {
        let now = std::fs::metadata(&self.path).ok();
        let same = now
            .as_ref()
            .is_some_and(|m| m.len() == self.len && m.modified().ok() == self.modified);
        if !same {
            let what = match now {
                None => "it is gone".to_string(),
                Some(m) if m.len() != self.len => {
                    format!("its size went from {} to {} bytes", self.len, m.len())
                }
                Some(_) => "it was rewritten".to_string(),
            };
            bail!(
                "{}: the file changed while this command was reading it ({what}); what was \
                 computed from it cannot be trusted: run the command again on a file nothing \
                 else writes",
                self.path.display()
            );
        }
        Ok(())
    }
}

/// `render`'s `--out`: a name ending in `.png`.
pub(super) fn png_out(out: &Path) -> Result<()> {
    if !out
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("png"))
    {
        bail!(
            "--out {}: render writes a PNG image; give the file a .png name",
            out.display()
        );
    }
    Ok(())
}
