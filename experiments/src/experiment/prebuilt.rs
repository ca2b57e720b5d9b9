//! Structures built ahead of a cold start: the file of an out-of-core structure written and
//! flushed to disk in a work folder, and the options that open it from a cold page cache.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use structures::VoxelType;

use super::{rss, Data};
use crate::registry::{self, Input};

/// A folder removed (with what is in it) when dropped.
pub struct WorkDir(pub PathBuf);

impl Drop for WorkDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A structure ready to be opened: out-of-core structures have their file written (and
/// flushed to disk) in the work folder; the others are built when opened.
pub struct Prebuilt {
    pub structure: String,
    pub file: Option<(PathBuf, VoxelType)>,
    /// Seconds to write the file.
    pub build_seconds: Option<f64>,
    /// Peak resident memory of the process while the file was written (VmHWM), and what the
    /// process held before.
    pub build_peak_rss: Option<u64>,
    /// Peak anonymous resident memory while the file was written (sampled, see
    /// [`rss::AnonPeak`]): what the build held, without the volume's mapped pages.
    pub build_peak_anon: Option<u64>,
    /// Anonymous resident memory before the build ([`rss::anon`]).
    pub anon_before: Option<u64>,
    pub rss_before: Option<u64>,
    pub disk_bytes: Option<u64>,
}

impl Prebuilt {
    /// Write the file of `structure` for `data` into `work` if it is out of core.
    pub fn new(structure: &str, data: &Data, work: &Path) -> Result<Prebuilt> {
        Self::with_params(
            structure,
            data,
            work,
            &structures::catalog::Settings::default(),
            "",
        )
    }

    /// [`Prebuilt::new`] with build parameters; `suffix` tells files apart.
    pub fn with_params(
        structure: &str,
        data: &Data,
        work: &Path,
        settings: &structures::catalog::Settings,
        suffix: &str,
    ) -> Result<Prebuilt> {
        if !registry::check_name(structure)?.out_of_core {
            return Ok(Prebuilt {
                structure: structure.to_string(),
                file: None,
                build_seconds: None,
                build_peak_rss: None,
                build_peak_anon: None,
                anon_before: None,
                rss_before: None,
                disk_bytes: None,
            });
        }
        let path = work.join(format!("{}{suffix}.{structure}", data.name));
        let rss_before = rss::current();
        let anon_before = rss::anon();
        rss::reset_peak();
        let anon = rss::AnonPeak::start(std::time::Duration::from_millis(5));
        let r = structures::catalog::write_file(structure, &data.any_volume()?, &path, settings);
        let build_peak_anon = anon.stop();
        let r = r.with_context(|| format!("building {}", path.display()))?;
        let peak = rss::peak();
        sync_file(&path)?;
        Ok(Prebuilt {
            structure: structure.to_string(),
            file: Some((path, data.volume.voxel_type())),
            build_seconds: Some(r.seconds),
            build_peak_rss: peak,
            build_peak_anon,
            anon_before,
            rss_before,
            disk_bytes: Some(r.bytes),
        })
    }

    /// The input to open it from (a cold cache is the caller's `OocOptions::cold`).
    pub fn input(&self, data: &Data) -> Result<Input> {
        Ok(match &self.file {
            Some((path, voxel)) => Input::File {
                path: path.clone(),
                structure: registry::check_name(&self.structure)?,
                voxel: *voxel,
                meta: data.volume.meta().clone(),
            },
            None => Input::Volume(data.any_volume()?),
        })
    }

    /// Remove the file (when done with it).
    pub fn remove(&self) {
        if let Some((p, _)) = &self.file {
            let _ = std::fs::remove_file(p);
        }
    }
}

/// Flush a file just written to the disk, so that dropping it from the page cache
/// (`posix_fadvise(DONTNEED)` drops clean pages only) really makes the next read cold.
pub fn sync_file(path: &Path) -> Result<()> {
    std::fs::File::open(path)
        .and_then(|f| f.sync_all())
        .with_context(|| format!("flushing {}", path.display()))
}

/// Options that open a prebuilt structure from a cold page cache.
pub fn cold() -> registry::Options {
    registry::Options {
        cold: true,
        ..registry::Options::default()
    }
}
