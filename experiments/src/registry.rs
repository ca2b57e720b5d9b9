//! The structures the command line knows, and how to build or open one.
//!
//! Adding a structure: its name in [`BUILT`] (and [`WITH_FILES`] if it has a file), one arm in
//! [`with_structure`], and, for a file, one arm in [`Input::open`] and [`build_file`].

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use anyhow::{anyhow, bail, Context, Result};
use structures::accel::Accelerator;
use structures::grid::{self, Grid, GridOptions, GridParams};
use structures::octree::{self, Lod, Octree, OctreeParams};
use structures::treelet::{self, Treelet, TreeletOptions, TreeletParams};
use structures::wald::{self, Wald, WaldOptions, WaldParams};
use structures::{
    with_volume, AnyVolume, BrickBvh, BvhParams, KdParams, KdTree, Reference, Volume, Voxel,
    VoxelType,
};

/// Structures that can be used now.
pub const BUILT: &[&str] = &[
    "reference",
    "kdtree",
    "wald",
    "treelet",
    "grid",
    "bvh",
    "octree",
];

/// Structures the testbed will have, not built yet.
pub const PLANNED: &[&str] = &[];

/// Structures with a file of their own (`isoaccel build NAME`).
pub const WITH_FILES: &[&str] = &["wald", "treelet", "grid", "octree"];

/// What the structure is built from, and what the caller knows of the volume.
pub struct Source<'a, T: Voxel> {
    /// The volume, when the input was one (a structure file has none in core). No visitor
    /// reads it now (the experiments compute the oracle's hits before they build).
    #[allow(dead_code)]
    pub volume: Option<&'a Arc<Volume<T>>>,
    pub dims: [usize; 3],
    pub spacing: [f32; 3],
    /// Seconds to build (or open) the structure.
    pub build_seconds: f64,
}

/// Something to do with a structure once it is built, whatever its type and voxel type.
pub trait Visit {
    type Out;
    fn visit<A: Accelerator, T: Voxel>(self, acc: A, source: Source<'_, T>) -> Self::Out;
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
    if PLANNED.is_empty() {
        bail!(
            "unknown structure `{name}`; the structures available are: {}",
            BUILT.join(", ")
        );
    }
    bail!(
        "unknown structure `{name}`; the structures available now are: {} (planned: {})",
        BUILT.join(", "),
        PLANNED.join(", ")
    );
}

/// A `--volume` argument: a volume, or a structure file written by `isoaccel build`.
pub enum Input {
    Volume(AnyVolume),
    /// A `wald` file and its voxel type.
    Wald(PathBuf, VoxelType),
    /// A `grid` file and its voxel type.
    Grid(PathBuf, VoxelType),
    /// A `treelet` file and its voxel type.
    Treelet(PathBuf, VoxelType),
    /// An `octree` file and its voxel type.
    Octree(PathBuf, VoxelType),
}

impl Input {
    /// Recognise a structure file by its header; anything else is opened as a volume by
    /// `open_volume`.
    pub fn open(path: &Path, open_volume: impl FnOnce() -> Result<AnyVolume>) -> Result<Input> {
        if wald::is_wald_file(path) {
            let (header, _, _) = wald::file::read_meta(path)?;
            return Ok(Input::Wald(path.to_path_buf(), header.voxel));
        }
        if grid::is_grid_file(path) {
            let header = grid::read_header(path)?;
            return Ok(Input::Grid(path.to_path_buf(), header.voxel));
        }
        if treelet::is_treelet_file(path) {
            let header = treelet::layout::read_header(path)?;
            return Ok(Input::Treelet(path.to_path_buf(), header.geometry.voxel));
        }
        if octree::file::is_octree_file(path) {
            let layout = octree::file::read_header(path)?;
            return Ok(Input::Octree(path.to_path_buf(), layout.voxel));
        }
        Ok(Input::Volume(open_volume()?))
    }

    /// The structure a structure file holds.
    pub fn structure(&self) -> Option<&'static str> {
        match self {
            Input::Volume(_) => None,
            Input::Wald(..) => Some("wald"),
            Input::Grid(..) => Some("grid"),
            Input::Treelet(..) => Some("treelet"),
            Input::Octree(..) => Some("octree"),
        }
    }
}

/// Options for the out-of-core structures.
#[derive(Clone, Debug, Default)]
pub struct OocOptions {
    /// In-core memory budget in bytes.
    pub budget_bytes: Option<u64>,
    /// Drop a given structure file from the OS page cache before opening it.
    pub cold: bool,
    /// Level of detail of `octree` (other structures refuse anything but full resolution).
    pub lod: Lod,
}

/// Drop `path` from the OS page cache (cold-cache measurements).
pub fn drop_from_cache(path: &Path) -> Result<()> {
    structures::ooc::PagedFile::open(path)?
        .drop_from_page_cache()
        .with_context(|| format!("dropping {} from the page cache", path.display()))
}

/// A temporary structure file, removed when dropped.
struct TempFile(PathBuf);

impl Drop for TempFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

fn temp_structure_file(name: &str) -> TempFile {
    use std::sync::atomic::{AtomicUsize, Ordering};
    static N: AtomicUsize = AtomicUsize::new(0);
    let n = N.fetch_add(1, Ordering::Relaxed);
    TempFile(std::env::temp_dir().join(format!("isoaccel-{}-{n}.{name}", std::process::id())))
}

/// Build (or open) structure `name` (or the one the input file holds) and hand it to `v`.
/// A structure with a file that is given a volume builds its file in the temporary folder
/// and removes it once opened (the open mapping keeps the data).
pub fn with_structure<V: Visit>(
    name: Option<&str>,
    input: Input,
    ooc: &OocOptions,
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
    if ooc.lod != Lod::Full && name != "octree" {
        bail!("--lod and --footprint apply to --structure octree only, not `{name}`");
    }
    let options = WaldOptions {
        budget_bytes: ooc.budget_bytes,
        ..WaldOptions::default()
    };
    let grid_options = GridOptions {
        budget_bytes: ooc.budget_bytes,
    };
    let treelet_options = TreeletOptions {
        budget_bytes: ooc.budget_bytes,
    };
    let start = Instant::now();
    match input {
        Input::Octree(path, voxel) => {
            if ooc.cold {
                drop_from_cache(&path)?;
            }
            macro_rules! open_octree {
                ($t:ty) => {{
                    let mut acc = Octree::<$t>::open(&path)?;
                    acc.set_lod(ooc.lod);
                    let l = acc.layout().clone();
                    let source = Source {
                        volume: None::<&Arc<Volume<$t>>>,
                        dims: l.dims.map(|d| d as usize),
                        spacing: l.spacing,
                        build_seconds: start.elapsed().as_secs_f64(),
                    };
                    Ok(v.visit(acc, source))
                }};
            }
            match voxel {
                VoxelType::U8 => open_octree!(u8),
                VoxelType::U16 => open_octree!(u16),
                VoxelType::F32 => open_octree!(f32),
            }
        }
        Input::Wald(path, voxel) | Input::Grid(path, voxel) | Input::Treelet(path, voxel) => {
            if ooc.cold {
                drop_from_cache(&path)?;
            }
            // One macro for every structure file: the structure's type and its options.
            macro_rules! open {
                ($s:ident, $t:ty, $opts:expr) => {{
                    let acc = $s::<$t>::open(&path, $opts)?;
                    let source = Source {
                        volume: None::<&Arc<Volume<$t>>>,
                        dims: acc.dims(),
                        spacing: acc.spacing(),
                        build_seconds: start.elapsed().as_secs_f64(),
                    };
                    Ok(v.visit(acc, source))
                }};
            }
            match (name, voxel) {
                ("wald", VoxelType::U8) => open!(Wald, u8, options),
                ("wald", VoxelType::U16) => open!(Wald, u16, options),
                ("wald", VoxelType::F32) => open!(Wald, f32, options),
                ("grid", VoxelType::U8) => open!(Grid, u8, grid_options),
                ("grid", VoxelType::U16) => open!(Grid, u16, grid_options),
                ("grid", VoxelType::F32) => open!(Grid, f32, grid_options),
                ("treelet", VoxelType::U8) => open!(Treelet, u8, treelet_options),
                ("treelet", VoxelType::U16) => open!(Treelet, u16, treelet_options),
                ("treelet", VoxelType::F32) => open!(Treelet, f32, treelet_options),
                _ => unreachable!("a structure file is traced with its own structure"),
            }
        }
        Input::Volume(volume) => with_volume!(volume, vol => {
            let vol = Arc::new(vol);
            let source = |start: Instant| Source {
                volume: Some(&vol),
                dims: vol.dims(),
                spacing: vol.spacing(),
                build_seconds: start.elapsed().as_secs_f64(),
            };
            match name {
                "reference" => {
                    let acc = Reference::new(vol.clone());
                    Ok(v.visit(acc, source(start)))
                }
                "kdtree" => {
                    let acc = KdTree::build(vol.clone(), KdParams::default())?;
                    Ok(v.visit(acc, source(start)))
                }
                "bvh" => {
                    // Brick ranges here; the BVH itself is rebuilt in `prepare`.
                    let acc = BrickBvh::build(vol.clone(), BvhParams::default())?;
                    Ok(v.visit(acc, source(start)))
                }
                "wald" => {
                    let tmp = temp_structure_file("wald");
                    wald::build(&vol, WaldParams::default().leaf_cells, &tmp.0)
                        .with_context(|| format!("building a wald file in {}", tmp.0.display()))?;
                    // A file just written is in the page cache: start cold, as from disk.
                    drop_from_cache(&tmp.0)?;
                    let acc = open_wald_like(&vol, &tmp.0, options)?;
                    drop(tmp);
                    Ok(v.visit(acc, source(start)))
                }
                "octree" => {
                    // In core: the same body a file holds, in a Vec<u8>.
                    let mut acc = Octree::build(vol.clone(), OctreeParams::default())?;
                    acc.set_lod(ooc.lod);
                    Ok(v.visit(acc, source(start)))
                }
                "treelet" => {
                    let tmp = temp_structure_file("treelet");
                    treelet::build(
                        &vol,
                        TreeletParams::default(),
                        &tmp.0,
                        treelet::BuildOptions::default(),
                    )
                    .with_context(|| format!("building a treelet file in {}", tmp.0.display()))?;
                    drop_from_cache(&tmp.0)?;
                    let acc = open_treelet_like(&vol, &tmp.0, treelet_options)?;
                    drop(tmp);
                    Ok(v.visit(acc, source(start)))
                }
                "grid" => {
                    let tmp = temp_structure_file("grid");
                    grid::build(&vol, GridParams::default(), &tmp.0)
                        .with_context(|| format!("building a grid file in {}", tmp.0.display()))?;
                    drop_from_cache(&tmp.0)?;
                    let acc = open_grid_like(&vol, &tmp.0, grid_options)?;
                    drop(tmp);
                    Ok(v.visit(acc, source(start)))
                }
                _ => unreachable!("check_name admits only built structures"),
            }
        }),
    }
}

/// Open a `wald` file of the same voxel type as `_volume`.
fn open_wald_like<T: Voxel>(
    _volume: &Volume<T>,
    path: &Path,
    options: WaldOptions,
) -> Result<Wald<T>> {
    Ok(Wald::<T>::open(path, options)?)
}

/// Open a `grid` file of the same voxel type as `_volume`.
fn open_grid_like<T: Voxel>(
    _volume: &Volume<T>,
    path: &Path,
    options: GridOptions,
) -> Result<Grid<T>> {
    Ok(Grid::<T>::open(path, options)?)
}

/// Open a `treelet` file of the same voxel type as `_volume`.
fn open_treelet_like<T: Voxel>(
    _volume: &Volume<T>,
    path: &Path,
    options: TreeletOptions,
) -> Result<Treelet<T>> {
    Ok(Treelet::<T>::open(path, options)?)
}

/// How `build_file` builds each structure's file.
pub struct BuildParams {
    pub grid: GridParams,
    pub treelet: TreeletParams,
    pub treelet_build: treelet::BuildOptions,
}

/// What `build_file` wrote.
pub struct BuildSummary {
    pub seconds: f64,
    pub bytes: u64,
    pub detail: String,
}

/// Write the file of structure `name` for `volume` to `out`.
pub fn build_file(
    name: &str,
    volume: AnyVolume,
    out: &Path,
    params: BuildParams,
) -> Result<BuildSummary> {
    check_name(name)?;
    if !WITH_FILES.contains(&name) {
        bail!(
            "structure `{name}` has no file of its own (it is built in memory when a command \
             uses it); structures with files: {}",
            WITH_FILES.join(", ")
        );
    }
    match name {
        "wald" => {
            let report =
                with_volume!(&volume, v => wald::build(v, WaldParams::default().leaf_cells, out))?;
            let h = &report.header;
            Ok(BuildSummary {
                seconds: report.seconds,
                bytes: h.file_len,
                detail: format!(
                    "{} kd levels, leaves of ≤{}³ cells, {} bricks at level {}, nodes {:.1} MB",
                    h.levels,
                    h.leaf_cells,
                    h.bricks,
                    h.brick_level,
                    h.nodes_bytes as f64 / 1e6
                ),
            })
        }
        "grid" => {
            let r = with_volume!(&volume, v => grid::build(v, params.grid, out))?;
            let h = &r.header;
            Ok(BuildSummary {
                seconds: r.seconds,
                bytes: h.file_len,
                detail: format!(
                    "depth {}, {} bricks of {}³ samples ({}³ lines), macrocells {:.3} MB ({:.5} bytes/voxel)",
                    h.depth,
                    h.bricks,
                    h.l1 * h.l2,
                    h.l1,
                    r.macro_bytes as f64 / 1e6,
                    r.macro_bytes as f64 / h.dims.iter().product::<u64>() as f64
                ),
            })
        }
        "treelet" => {
            let p = params.treelet;
            let r = with_volume!(&volume, v => treelet::build(v, p, out, params.treelet_build))?;
            let levels: Vec<String> = r.treelets.iter().map(|n| n.to_string()).collect();
            Ok(BuildSummary {
                seconds: r.total_seconds,
                bytes: r.disk_bytes,
                detail: format!(
                    "height {}, {} layout, {} levels of treelets ({}), {:.2}× the raw volume; \
                     {:.1} MB/s of raw voxels; LOD {:.2} s, ranges {:.2} s, treelets {:.2} s; \
                     planned memory {:.1} MB",
                    p.height,
                    p.layout,
                    r.treelets.len(),
                    levels.join(" / "),
                    r.disk_bytes as f64 / r.raw_bytes as f64,
                    r.raw_bytes as f64 / 1e6 / r.total_seconds.max(1e-9),
                    r.lod_seconds,
                    r.ranges_seconds,
                    r.write_seconds,
                    r.planned_memory as f64 / 1e6
                ),
            })
        }
        "octree" => {
            let start = Instant::now();
            let r = with_volume!(&volume, v => Octree::write(v, OctreeParams::default(), out))?;
            Ok(BuildSummary {
                seconds: start.elapsed().as_secs_f64(),
                bytes: r.body_bytes + octree::file::HEADER_BYTES as u64,
                detail: r.to_string(),
            })
        }
        other => Err(anyhow!("no file format for `{other}`")),
    }
}
