//! The catalog: every structure the testbed knows, one line each, and the one dispatch over
//! structure × voxel type that the command line, the experiments, the benches, the tests and the
//! fuzz targets go through.
//!
//! A structure provides one [`Structure`] implementation (a marker type in its module): its
//! [`Descriptor`] (name, one-line summary, its file's magic, its parameters, the settings the
//! conformance suite checks), how to build it in core, and — for a structure with a file of
//! its own — how to write, recognise and open that file. [`catalog!`](crate::catalog) lists the
//! markers once; everything else enumerates [`DESCRIPTORS`] or calls [`with_type`],
//! [`build`] or [`open`], so adding a structure is its module plus one line in that list.
//!
//! Dispatch is static: the caller's [`Visit`] is monomorphised for every structure and voxel
//! type, so traversal is never behind a virtual call.

mod file;
mod params;

use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

pub use self::file::{
    build_through_file, check_page_crcs, file_info, read_bytes, recognise, TempFile,
};
pub use self::params::{ParamDoc, Params};
use crate::accel::{Accelerator, Lod, StructureError};
use crate::volume::{AnyVolume, Volume, Voxel, VoxelType};

/// What the catalog knows of one structure, without its type.
#[derive(Clone, Copy, Debug)]
pub struct Descriptor {
    /// The name on the command line and in every result file.
    pub name: &'static str,
    /// One line for `--help` and the docs.
    pub summary: &'static str,
    /// The structure's own file, if it has one (`isoaccel build NAME`).
    pub file: Option<FileKind>,
    /// Whether data arrives after the structure is opened (rays may be missing until it has):
    /// such structures are measured from a cold page cache by the `loading` experiment.
    pub out_of_core: bool,
    /// The parameters [`Settings::params`] may set.
    pub params: &'static [ParamDoc],
    /// Settings the conformance suite checks besides the defaults (each traced like the
    /// default build).
    pub variants: &'static [Variant],
    /// The most samples of a volume the structure is meant for (`None`: any): a brute-force
    /// toy is left out of benches and experiments on larger volumes, saying so.
    pub max_samples: Option<u64>,
    /// Whether its hits are `reference`'s bit for bit (the contract). A structure whose hits
    /// only approximate them (`mesh`: triangles instead of the trilinear surface) is left out
    /// of the bit-exact checks and compared within a tolerance instead
    /// (`harness::conformance::tolerance`).
    pub exact: bool,
}

impl Descriptor {
    /// What a descriptor says unless it says otherwise: no file, in core, no parameters, no
    /// variants, any volume, exact hits. A structure's descriptor names what is its own and
    /// takes the rest from here (`..Descriptor::DEFAULT`).
    pub const DEFAULT: Descriptor = Descriptor {
        name: "",
        summary: "",
        file: None,
        out_of_core: false,
        params: &[],
        variants: &[],
        max_samples: None,
        exact: true,
    };

    /// Whether the structure is meant for a volume of `dims`.
    pub fn suits(&self, dims: [usize; 3]) -> bool {
        self.max_samples
            .is_none_or(|m| dims.iter().map(|&d| d as u64).product::<u64>() <= m)
    }
}

/// A structure file: how it is recognised.
#[derive(Clone, Copy, Debug)]
pub struct FileKind {
    /// The first 8 bytes of every such file.
    pub magic: &'static [u8; 8],
    /// The usual file name extension, without the dot.
    pub extension: &'static str,
}

/// Settings a test suite checks besides the defaults.
#[derive(Clone, Copy, Debug)]
pub struct Variant {
    /// A label for test names and messages.
    pub label: &'static str,
    /// Parameters as `key=value,key=value`.
    pub params: &'static str,
    /// An in-core budget in bytes (out-of-core structures: eviction all the time).
    pub budget_bytes: Option<u64>,
    /// Build the structure's file and open it, instead of building in core.
    pub from_file: bool,
}

impl Variant {
    /// The parameters `params`, built in core, no budget.
    pub const fn params(label: &'static str, params: &'static str) -> Variant {
        Variant {
            label,
            params,
            budget_bytes: None,
            from_file: false,
        }
    }
}

/// How a structure is to be built or opened.
#[derive(Clone, Debug, Default)]
pub struct Settings {
    /// The structure's own parameters (its [`Descriptor::params`]).
    pub params: Params,
    /// Most bytes of loaded data in core (out-of-core structures; `None`: no limit).
    pub budget_bytes: Option<u64>,
    /// Most bytes a file's build may hold in memory (an external-memory build's budget;
    /// `None`: the structure's default).
    pub build_budget_bytes: Option<u64>,
    /// Where builds report their progress (stage by stage; nowhere by default).
    pub progress: crate::progress::Progress,
    /// The level of detail to trace at (structures with levels of detail only).
    pub lod: Lod,
}

impl Settings {
    /// Default settings with `params` (`key=value,...`).
    pub fn with_params(params: &str) -> Result<Settings, StructureError> {
        Ok(Settings {
            params: Params::parse(params)?,
            ..Settings::default()
        })
    }

    /// The settings of a [`Variant`].
    pub fn of_variant(v: &Variant) -> Result<Settings, StructureError> {
        Ok(Settings {
            budget_bytes: v.budget_bytes,
            ..Settings::with_params(v.params)?
        })
    }
}

/// What writing a structure file did.
#[derive(Clone, Debug)]
pub struct Written {
    /// Seconds the build took.
    pub seconds: f64,
    /// Bytes of the file.
    pub bytes: u64,
    /// One line on what was built (levels, sizes, rates).
    pub detail: String,
}

/// What `isoaccel info` says of a structure file: its header, checked, and what else of the
/// file was checked (every checksum it has).
#[derive(Clone, Debug)]
pub struct FileInfo {
    /// The format version the header names.
    pub version: u32,
    pub voxel: VoxelType,
    pub dims: [u64; 3],
    pub spacing: [f32; 3],
    /// The volume's file type and world placement (see [`crate::format::read_placement`]).
    pub meta: crate::volume::VolumeMeta,
    /// The structure's parameters and the layout's figures, `(name, value)` in the format's
    /// order (height, layout, levels, brick sizes, ...).
    pub params: Vec<(&'static str, String)>,
    /// The value range of the data, where the file records it.
    pub value_range: Option<(f32, f32)>,
    /// Bytes of the file.
    pub bytes: u64,
    /// What was checked, all of it passed (e.g. `"header CRC and fields"`, `"2048 page
    /// CRCs"`).
    pub checked: Vec<String>,
}

/// What a structure file's header says of the volume it was built from.
#[derive(Clone, Debug)]
pub struct FileHead {
    /// The voxel type the structure holds.
    pub voxel: VoxelType,
    /// The volume's file type (so iso-values stay in the file's units) and world placement.
    pub meta: crate::volume::VolumeMeta,
}

/// One structure of the catalog: its descriptor and how to make it. Implemented by a marker
/// type in the structure's module.
pub trait Structure: 'static {
    /// What the catalog says of it.
    const DESCRIPTOR: Descriptor;

    /// The structure over voxels of type `T`.
    type Accel<T: Voxel>: Accelerator;

    /// Build the structure for `volume` in core. The default, for a structure that has only
    /// a file, writes it to a temporary name and opens it (see [`build_through_file`]).
    fn build<T: Voxel>(
        volume: &Arc<Volume<T>>,
        settings: &Settings,
    ) -> Result<Self::Accel<T>, StructureError>
    where
        Self: Sized,
    {
        build_through_file::<Self, T>(volume, settings)
    }

    /// Write the structure's file for `volume` to `out` (atomically). Only called for a
    /// structure whose descriptor has a [`FileKind`].
    fn write_file<T: Voxel>(
        volume: &Volume<T>,
        out: &Path,
        settings: &Settings,
    ) -> Result<Written, StructureError> {
        let _ = (volume, settings);
        Err(no_file(Self::DESCRIPTOR.name, out))
    }

    /// The voxel type and the volume's placement of a file that starts with this structure's
    /// magic, from its checked header.
    fn file_head(path: &Path) -> Result<FileHead, StructureError> {
        Err(no_file(Self::DESCRIPTOR.name, path))
    }

    /// The checked header of a file that starts with this structure's magic, every checksum
    /// of the file checked too (an error names the first that fails).
    fn file_info(path: &Path) -> Result<FileInfo, StructureError> {
        Err(no_file(Self::DESCRIPTOR.name, path))
    }

    /// Open a file written by [`Structure::write_file`].
    fn open_file<T: Voxel>(
        path: &Path,
        settings: &Settings,
    ) -> Result<Self::Accel<T>, StructureError> {
        let _ = settings;
        Err(no_file(Self::DESCRIPTOR.name, path))
    }
}

fn no_file(name: &str, path: &Path) -> StructureError {
    StructureError::Invalid(format!(
        "structure `{name}` has no file of its own ({})",
        path.display()
    ))
}

/// Something to do with a structure type (no value yet).
pub trait TypeVisit {
    type Out;
    fn visit<S: Structure>(self) -> Self::Out;
}

/// Something to do with a structure once it is built or opened, whatever its type and voxel
/// type. `seconds` is what building or opening took.
pub trait Visit {
    type Out;
    fn visit<A: Accelerator, T: Voxel>(self, acc: A, seconds: f64) -> Self::Out;
}

/// The catalog's entry of an in-core structure, which has no file: the marker type `$kind`
/// (documented by the attributes given) and its [`Structure`] impl, with the descriptor given
/// and `Accel<T> = $accel<T>` built by the closure-like `|volume, settings| body`.
macro_rules! in_core_entry {
    (
        $(#[$attr:meta])*
        $kind:ident for $accel:ident,
        $descriptor:expr,
        |$volume:ident, $settings:pat_param| $build:expr $(,)?
    ) => {
        $(#[$attr])*
        pub struct $kind;

        impl $crate::catalog::Structure for $kind {
            const DESCRIPTOR: $crate::catalog::Descriptor = $descriptor;
            type Accel<T: $crate::volume::Voxel> = $accel<T>;
            fn build<T: $crate::volume::Voxel>(
                $volume: &std::sync::Arc<$crate::volume::Volume<T>>,
                $settings: &$crate::catalog::Settings,
            ) -> Result<$accel<T>, $crate::accel::StructureError> {
                $build
            }
        }
    };
}
pub(crate) use in_core_entry;

/// The catalog: generates [`DESCRIPTORS`] and [`with_type`] from the list of markers.
macro_rules! catalog {
    ($($(#[$m:meta])* $kind:ty),* $(,)?) => {
        /// Every structure, in catalog order (the order of tables and figure colours).
        pub static DESCRIPTORS: &[Descriptor] = &[$($(#[$m])* <$kind as Structure>::DESCRIPTOR),*];

        /// Run `v` with the structure named `name`; `None` for a name not in the catalog.
        pub fn with_type<V: TypeVisit>(name: &str, v: V) -> Option<V::Out> {
            $(
                $(#[$m])*
                if name == <$kind as Structure>::DESCRIPTOR.name {
                    return Some(v.visit::<$kind>());
                }
            )*
            let _ = v;
            None
        }
    };
}

catalog! {
    crate::reference::ReferenceKind,
    crate::kdtree::KdTreeKind,
    crate::wald::WaldKind,
    crate::treelet::TreeletKind,
    crate::grid::GridKind,
    crate::bvh::BvhKind,
    crate::octree::OctreeKind,
    crate::mesh::MeshKind,
    #[cfg(feature = "every-cell")]
    crate::every_cell::EveryCellKind,
}

/// The names of every structure, in catalog order.
pub fn names() -> Vec<&'static str> {
    DESCRIPTORS.iter().map(|d| d.name).collect()
}

/// The descriptor of `name`, or an error listing the structures there are.
pub fn find(name: &str) -> Result<&'static Descriptor, StructureError> {
    DESCRIPTORS.iter().find(|d| d.name == name).ok_or_else(|| {
        StructureError::Invalid(format!(
            "unknown structure `{name}`; the structures available are: {}",
            names().join(", ")
        ))
    })
}

/// The structures with a file of their own.
pub fn with_files() -> Vec<&'static str> {
    DESCRIPTORS
        .iter()
        .filter(|d| d.file.is_some())
        .map(|d| d.name)
        .collect()
}

/// Check `settings` against `name`'s descriptor: parameters it knows, values that parse, a
/// level of detail only where it has levels of detail (checked once built).
fn check(d: &Descriptor, settings: &Settings) -> Result<(), StructureError> {
    settings.params.check_keys(d.name, d.params)
}

/// Apply the settings' level of detail to a structure just built or opened.
fn apply_lod<A: Accelerator>(acc: &A, lod: Lod) -> Result<(), StructureError> {
    if lod == Lod::Full {
        return Ok(());
    }
    match acc.levels_of_detail() {
        Some(l) => l.set_lod(lod),
        None => Err(StructureError::Invalid(format!(
            "structure `{}` has no levels of detail (--lod, --footprint)",
            acc.name()
        ))),
    }
}

/// Build structure `name` for `volume` in core and hand it to `v`.
pub fn build<V: Visit>(
    name: &str,
    volume: AnyVolume,
    settings: &Settings,
    v: V,
) -> Result<V::Out, StructureError> {
    let d = find(name)?;
    check(d, settings)?;
    struct Build<'a, V> {
        volume: AnyVolume,
        settings: &'a Settings,
        v: V,
    }
    fn go<S: Structure, T: Voxel, V: Visit>(
        vol: Volume<T>,
        settings: &Settings,
        v: V,
    ) -> Result<V::Out, StructureError> {
        let start = Instant::now();
        let acc = S::build(&Arc::new(vol), settings)?;
        apply_lod(&acc, settings.lod)?;
        Ok(v.visit::<_, T>(acc, start.elapsed().as_secs_f64()))
    }
    impl<V: Visit> TypeVisit for Build<'_, V> {
        type Out = Result<V::Out, StructureError>;
        fn visit<S: Structure>(self) -> Self::Out {
            crate::with_volume!(self.volume, vol => go::<S, _, V>(vol, self.settings, self.v))
        }
    }
    with_type(
        name,
        Build {
            volume,
            settings,
            v,
        },
    )
    .expect("found in the catalog")
}

/// Open structure file `path` (of the structure `name`, voxels `voxel`, as [`recognise`]
/// found) and hand it to `v`.
pub fn open<V: Visit>(
    name: &str,
    path: &Path,
    voxel: VoxelType,
    settings: &Settings,
    v: V,
) -> Result<V::Out, StructureError> {
    let d = find(name)?;
    check(d, settings)?;
    struct Open<'a, V> {
        path: &'a Path,
        voxel: VoxelType,
        settings: &'a Settings,
        v: V,
    }
    impl<V: Visit> Open<'_, V> {
        fn go<S: Structure, T: Voxel>(self) -> Result<V::Out, StructureError> {
            let start = Instant::now();
            let acc = S::open_file::<T>(self.path, self.settings)?;
            apply_lod(&acc, self.settings.lod)?;
            Ok(self.v.visit::<_, T>(acc, start.elapsed().as_secs_f64()))
        }
    }
    impl<V: Visit> TypeVisit for Open<'_, V> {
        type Out = Result<V::Out, StructureError>;
        fn visit<S: Structure>(self) -> Self::Out {
            match self.voxel {
                VoxelType::U8 => self.go::<S, u8>(),
                VoxelType::U16 => self.go::<S, u16>(),
                VoxelType::F32 => self.go::<S, f32>(),
            }
        }
    }
    with_type(
        name,
        Open {
            path,
            voxel,
            settings,
            v,
        },
    )
    .expect("found in the catalog")
}

/// Write structure `name`'s file for `volume` to `out`.
pub fn write_file(
    name: &str,
    volume: &AnyVolume,
    out: &Path,
    settings: &Settings,
) -> Result<Written, StructureError> {
    let d = find(name)?;
    if d.file.is_none() {
        return Err(StructureError::Invalid(format!(
            "structure `{name}` has no file of its own (it is built in memory when a command \
             uses it); structures with files: {}",
            with_files().join(", ")
        )));
    }
    check(d, settings)?;
    struct W<'a> {
        volume: &'a AnyVolume,
        out: &'a Path,
        settings: &'a Settings,
    }
    impl TypeVisit for W<'_> {
        type Out = Result<Written, StructureError>;
        fn visit<S: Structure>(self) -> Self::Out {
            crate::with_volume!(self.volume, v => S::write_file(v, self.out, self.settings))
        }
    }
    with_type(
        name,
        W {
            volume,
            out,
            settings,
        },
    )
    .expect("found in the catalog")
}
