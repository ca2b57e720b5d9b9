//! What the command line and the experiments know of a structure, over
//! [`structures::catalog`]: a `--volume` argument as a volume or a structure file, and one
//! call that builds or opens a structure and hands it to a [`Visit`]. Nothing here names a
//! structure: a new one is its module and its line in the catalog.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use structures::accel::Accelerator;
use structures::catalog::{self, Descriptor, Settings};
use structures::volume::VolumeMeta;
use structures::{AnyVolume, Voxel, VoxelType};

/// Every structure's name, in catalog order.
pub fn names() -> Vec<&'static str> {
    catalog::names()
}

/// What the caller knows of a structure it was handed.
pub struct Source {
    pub dims: [usize; 3],
    pub spacing: [f32; 3],
    /// Seconds to build (or open) the structure.
    pub build_seconds: f64,
}

/// Something to do with a structure once it is built, whatever its type and voxel type.
pub trait Visit {
    type Out;
    fn visit<A: Accelerator, T: Voxel>(self, acc: A, source: Source) -> Self::Out;
}

/// A clear error for a name that is not in the catalog.
pub fn check_name(name: &str) -> Result<&'static Descriptor> {
    Ok(catalog::find(name)?)
}

/// A `--volume` argument: a volume, or a structure file written by `isoaccel build`.
#[derive(Clone)]
pub enum Input {
    Volume(AnyVolume),
    /// A structure file, the structure it holds and its voxel type.
    File {
        path: PathBuf,
        structure: &'static Descriptor,
        voxel: VoxelType,
        /// The volume's file type and placement, from the file's header.
        meta: VolumeMeta,
    },
}

impl Input {
    /// Recognise a structure file by its magic bytes (its header checked); anything else is
    /// opened as a volume by `open_volume`.
    pub fn open(path: &Path, open_volume: impl FnOnce() -> Result<AnyVolume>) -> Result<Input> {
        match catalog::recognise(path)? {
            Some((structure, head)) => Ok(Input::File {
                path: path.to_path_buf(),
                structure,
                voxel: head.voxel,
                meta: head.meta,
            }),
            None => Ok(Input::Volume(open_volume()?)),
        }
    }

    /// The volume's file type and placement: the volume's own, or what the structure file's
    /// header kept of the volume it was built from.
    pub fn meta(&self) -> &VolumeMeta {
        match self {
            Input::Volume(v) => v.meta(),
            Input::File { meta, .. } => meta,
        }
    }

    /// The structure a structure file holds.
    pub fn structure(&self) -> Option<&'static str> {
        match self {
            Input::Volume(_) => None,
            Input::File { structure, .. } => Some(structure.name),
        }
    }
}

/// How a structure is built or opened, and whether from a cold page cache.
#[derive(Clone, Debug, Default)]
pub struct Options {
    pub settings: Settings,
    /// Drop a given structure file from the OS page cache before opening it (a file built on
    /// the fly always starts cold).
    pub cold: bool,
}

/// Drop `path` from the OS page cache (cold-cache measurements).
pub fn drop_from_cache(path: &Path) -> Result<()> {
    structures::ooc::PagedFile::open(path)?
        .drop_from_page_cache()
        .with_context(|| format!("dropping {} from the page cache", path.display()))
}

/// Hands the structure to the caller's [`Visit`] with its [`Source`].
struct WithSource<V>(V);

impl<V: Visit> catalog::Visit for WithSource<V> {
    type Out = V::Out;
    fn visit<A: Accelerator, T: Voxel>(self, acc: A, seconds: f64) -> V::Out {
        let source = Source {
            dims: acc.dims(),
            spacing: acc.spacing(),
            build_seconds: seconds,
        };
        self.0.visit::<A, T>(acc, source)
    }
}

/// Build (or open) structure `name` (or the one the input file holds; `reference` for a volume
/// when none is named) and hand it to `v`. A structure that has only a file, given a volume,
/// builds its file in the temporary folder and starts cold.
pub fn with_structure<V: Visit>(
    name: Option<&str>,
    input: Input,
    options: &Options,
    v: V,
) -> Result<V::Out> {
    let name = match (name, input.structure()) {
        (Some(n), Some(f)) if n != f => {
            bail!("the input is a `{f}` file; it can only be traced with --structure {f}")
        }
        (Some(n), _) => n,
        (None, Some(f)) => f,
        (None, None) => "reference",
    };
    check_name(name)?;
    Ok(match input {
        Input::File { path, voxel, .. } => {
            if options.cold {
                drop_from_cache(&path)?;
            }
            catalog::open(name, &path, voxel, &options.settings, WithSource(v))?
        }
        Input::Volume(volume) => catalog::build(name, volume, &options.settings, WithSource(v))?,
    })
}
