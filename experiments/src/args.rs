//! The command line's arguments: the argument structs of the commands, the value parsers they
//! share and the named choices (`--camera`, `--quality`).

use std::path::PathBuf;

use clap::builder::{PossibleValue, PossibleValuesParser, TypedValueParser};
use clap::{Args, ValueEnum};

/// Where a volume comes from.
#[derive(Args, Debug, Clone)]
pub struct VolumeArgs {
    /// Volume file: .nrrd/.nhdr, .nii/.nii.gz, .mha/.mhd, .vtk, .vti, or raw .raw/.bin/.dat
    /// (with --dims and --voxel).
    #[arg(long)]
    pub volume: PathBuf,
    #[command(flatten)]
    pub raw: RawLayoutArgs,
    /// In-core memory budget of out-of-core structures (bytes; K, M, G suffixes), e.g. 64M.
    #[arg(long, value_parser = parse_bytes)]
    pub memory: Option<u64>,
    /// Start out-of-core structures from a cold page cache (their file is dropped from the OS
    /// cache first; always done for a structure file built on the fly).
    #[arg(long)]
    pub cold: bool,
    /// A parameter of the structure as KEY=VALUE (repeatable; `isoaccel structures` lists
    /// each structure's parameters).
    #[arg(long = "param", value_name = "KEY=VALUE")]
    pub param: Vec<String>,
}

/// A volume and the structure to trace it with.
#[derive(Args, Debug, Clone)]
pub struct TraceArgs {
    #[command(flatten)]
    pub input: VolumeArgs,
    #[arg(long, help = structure_help(), value_parser = structure_parser(false))]
    pub structure: Option<String>,
    /// treelet: the traversal, specialised (the paper's, default) or generic (the kd-tree
    /// walk kdtree and wald share); the same hits (--param walk=generic).
    #[arg(long, value_parser = ["specialised", "generic"])]
    pub walk: Option<String>,
}

/// The iso-values of a command that takes several.
#[derive(Args, Debug, Clone)]
pub struct IsoArgs {
    /// Iso-value(s), comma-separated.
    #[arg(
        long,
        value_delimiter = ',',
        required = true,
        allow_hyphen_values = true
    )]
    pub iso: Vec<f32>,
}

#[derive(Args, Debug)]
pub struct GenerateArgs {
    /// Data set name.
    #[arg(value_parser = dataset_parser())]
    pub name: String,
    /// Samples per axis (a cube); see --dims for other shapes.
    #[arg(long, default_value_t = 128)]
    pub size: usize,
    /// Samples per axis as X,Y,Z (overrides --size).
    #[arg(long, value_parser = parse_dims)]
    pub dims: Option<[usize; 3]>,
    /// Seed of the data set's random parts.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Voxel type (default: the data set's own).
    #[arg(long, value_parser = voxel_parser())]
    pub voxel: Option<structures::VoxelType>,
    /// Output file (.nrrd: attached, page-aligned header; .nhdr: detached header + .raw;
    /// .mha: MetaImage; .mhd: MetaImage header + .raw).
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub threads: ThreadsArg,
}

#[derive(Args, Debug)]
#[command(group = clap::ArgGroup::new("input").required(true).args(["file", "volume"]))]
pub struct InfoArgs {
    /// Volume file (.nrrd, .nhdr, .nii, .nii.gz, .mha, .mhd, .vtk, .vti, or raw .raw/.bin/.dat
    /// with --dims and --voxel), or a structure file (.treelet, .wald, .grid, .octree: its
    /// header is printed and its checksums checked).
    pub file: Option<PathBuf>,
    /// The same file as --volume, as every other command takes it.
    #[arg(long)]
    pub volume: Option<PathBuf>,
    #[command(flatten)]
    pub raw: RawLayoutArgs,
}

#[derive(Args, Debug)]
pub struct RenderArgs {
    #[command(flatten)]
    pub traced: TraceArgs,
    /// Iso-value(s), comma-separated (several at once are allowed).
    #[arg(
        long,
        value_delimiter = ',',
        required = true,
        allow_hyphen_values = true
    )]
    pub iso: Vec<f32>,
    /// Named view.
    #[arg(long, value_enum, default_value_t = View::Overview)]
    pub camera: View,
    /// Camera position in world space as X,Y,Z (overrides the named view's; the volume's
    /// origin and orientation, when its file gives them, place it in world space).
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    pub eye: Option<[f32; 3]>,
    /// Point looked at in world space as X,Y,Z.
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    pub target: Option<[f32; 3]>,
    /// Vertical field of view in degrees.
    #[arg(long)]
    pub fov: Option<f32>,
    /// Image size as WIDTHxHEIGHT (default 640x480).
    #[arg(long, value_parser = parse_size)]
    pub image: Option<(usize, usize)>,
    /// The image size by its old name (deprecated: --size means samples per axis in generate,
    /// compare and experiment; use --image).
    #[arg(long = "size", hide = true, value_parser = parse_size, conflicts_with = "image")]
    pub size_deprecated: Option<(usize, usize)>,
    /// Shading.
    #[arg(long, value_enum, default_value_t = QualityArg::Lq)]
    pub quality: QualityArg,
    /// Frames accumulated for soft shadows (hq).
    #[arg(long, default_value_t = 16)]
    pub frames: u32,
    /// Also write per-pixel counter heat maps as PREFIX-nodes.png and PREFIX-cells.png, and print
    /// the counters' means per pixel (nodes, leaves, cells to the solver, crossings, MMU requests).
    #[arg(long)]
    pub heatmaps: Option<PathBuf>,
    /// Write every round of an out-of-core render (red pixels filling in) as DIR/round-NNNN.png.
    #[arg(long)]
    pub sequence: Option<PathBuf>,
    /// After the view is complete, render it this many more times and report the median
    /// (warm) frame time and rays/s.
    #[arg(long, default_value_t = 0)]
    pub repeat: u32,
    /// Trace one ray at a time instead of packets of 4×4 pixels (the image is the same; for
    /// measuring what packets gain).
    #[arg(long)]
    pub single_rays: bool,
    /// Write the I/O trace of an out-of-core structure (CSV: t,offset,len,tag).
    #[arg(long)]
    pub trace: Option<PathBuf>,
    /// Once complete, also render every level of detail on its own (structures with levels
    /// of detail) as DIR/lod-K.png, K = 0 the original data.
    #[arg(long)]
    pub lod_images: Option<PathBuf>,
    /// Most rounds of re-tracing missing pixels before giving up.
    #[arg(long, default_value_t = 100_000)]
    pub max_rounds: u32,
    /// Level of detail N levels above the finest (0: full resolution), for structures with
    /// levels of detail: octree (nodes of 2^N voxels), treelet (its N-th coarser level).
    #[arg(long)]
    pub lod: Option<u8>,
    /// Stop at nodes smaller than this many pixels (per-ray footprint rule; octree).
    #[arg(long)]
    pub footprint: Option<f32>,
    /// Output PNG.
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub distributed: DistributedArgs,
    #[command(flatten)]
    pub threads: ThreadsArg,
}

/// `--distributed` of `render` and `hits`.
#[derive(Args, Debug, Clone, Default)]
pub struct DistributedArgs {
    /// Run over MPI processes (under `mpirun -n R`; a build with `--features mpi`): `data`,
    /// each process holds one part of the volume (`build --part r/R`; `{rank}` in --volume is
    /// the process's number), or `image`, each renders a share of the tiles of the same
    /// structure file. The result is the one-process result bit for bit.
    #[arg(long, value_enum)]
    pub distributed: Option<crate::distributed::Mode>,
    /// With --distributed: write the run's figures as JSON (times, bytes loaded per process,
    /// reduction calls, bytes and seconds).
    #[arg(long, requires = "distributed")]
    pub report: Option<PathBuf>,
}

#[derive(Args, Debug)]
pub struct HitsArgs {
    #[command(flatten)]
    pub traced: TraceArgs,
    #[command(flatten)]
    pub isos: IsoArgs,
    /// Rays: CSV with header ox,oy,oz,dx,dy,dz (voxel coordinates; t from 0 to infinity).
    #[arg(long)]
    pub rays: PathBuf,
    /// Output CSV with header ray,hit,t,x,y,z,ci,cj,ck,lod,iso,nx,ny,nz (iso: the index of the
    /// hit's iso-value in --iso; n: the unit normal, towards increasing values).
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub distributed: DistributedArgs,
    #[command(flatten)]
    pub threads: ThreadsArg,
}

#[derive(Args, Debug)]
pub struct ExtractArgs {
    #[command(flatten)]
    pub volume: RawVolumeArgs,
    #[command(flatten)]
    pub isos: IsoArgs,
    /// Output PLY (binary little-endian; positions in voxel space, per-vertex normals).
    #[arg(long)]
    pub out: PathBuf,
    /// Also build the mesh structure's BVH and report its time and bytes.
    #[arg(long)]
    pub bvh: bool,
    #[command(flatten)]
    pub threads: ThreadsArg,
}

/// The layout of a raw volume file (.raw, .bin, .dat; the other formats give it in their
/// header).
#[derive(Args, Debug, Clone, Default)]
pub struct RawLayoutArgs {
    /// Samples per axis of a raw file, as X,Y,Z.
    #[arg(long, value_parser = parse_dims)]
    pub dims: Option<[usize; 3]>,
    /// Voxel type of a raw file (i8, i16: stored with an offset, iso-values stay in the file's
    /// units; u32, i32, f64: stored as f32).
    #[arg(long, value_parser = file_type_parser())]
    pub voxel: Option<structures::volume::FileType>,
    /// A raw file is big-endian.
    #[arg(long)]
    pub big_endian: bool,
    /// Bytes to skip at the start of a raw file (another program's header).
    #[arg(long, value_name = "BYTES")]
    pub header_skip: Option<u64>,
    /// World-space size of a voxel step of a raw file, as X,Y,Z (default 1,1,1).
    #[arg(long, value_parser = parse_vec3)]
    pub spacing: Option<[f32; 3]>,
}

impl RawLayoutArgs {
    /// Whether any flag of a raw layout was given.
    pub fn any(&self) -> bool {
        self.dims.is_some()
            || self.voxel.is_some()
            || self.big_endian
            || self.header_skip.is_some()
            || self.spacing.is_some()
    }
}

/// A volume file (no structure files).
#[derive(Args, Debug, Clone)]
pub struct RawVolumeArgs {
    /// Volume file: .nrrd/.nhdr, .nii/.nii.gz, .mha/.mhd, .vtk, .vti, or raw .raw/.bin/.dat
    /// (with --dims and --voxel).
    #[arg(long)]
    pub volume: PathBuf,
    #[command(flatten)]
    pub raw: RawLayoutArgs,
}

#[derive(Args, Debug)]
pub struct CompareArgs {
    /// Samples per axis of the default `rm` data set.
    #[arg(long, default_value_t = 128)]
    pub size: usize,
    /// Iso-value.
    #[arg(long, default_value_t = 16.0, allow_negative_numbers = true)]
    pub iso: f32,
    /// Image size as WIDTHxHEIGHT.
    #[arg(long, default_value = "640x480", value_parser = parse_size)]
    pub image: (usize, usize),
    /// Folder for the results.
    #[arg(long, default_value = "results/compare")]
    pub out_dir: PathBuf,
    #[arg(long, value_delimiter = ',', help = structures_help(), value_parser = structure_parser(false))]
    pub structures: Vec<String>,
    #[command(flatten)]
    pub threads: ThreadsArg,
}

#[derive(Args, Debug)]
pub struct LoadArgs {
    /// A treelet file (`isoaccel build treelet`).
    #[arg(long)]
    pub volume: PathBuf,
    #[command(flatten)]
    pub isos: IsoArgs,
    /// Load from the page cache as it is instead of dropping the file from it first.
    #[arg(long)]
    pub warm: bool,
    /// Write the I/O trace (CSV: t,offset,len,tag).
    #[arg(long)]
    pub trace: Option<PathBuf>,
    /// Write the figures as JSON (with provenance).
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub threads: ThreadsArg,
}

#[derive(Args, Debug)]
pub struct BuildArgs {
    #[arg(help = build_help(), value_parser = structure_parser(true))]
    pub name: String,
    #[command(flatten)]
    pub input: VolumeArgs,
    /// grid: levels of the macrocell hierarchy including the cells (default 3; the same as
    /// --param depth=N).
    #[arg(long)]
    pub grid_depth: Option<u32>,
    /// grid: brick edges as L1xL2 (samples per level-1 brick, level-1 bricks per level-2
    /// brick; powers of two; default 4x4; --param bricks=L1xL2).
    #[arg(long, value_parser = parse_size)]
    pub grid_bricks: Option<(usize, usize)>,
    /// treelet: kd-tree levels per treelet (3 to 12; the paper's best is 9; --param height=N).
    #[arg(long)]
    pub height: Option<u32>,
    /// treelet: the compact layout (leaves of 2³ cells, records packed back to back) instead
    /// of the paper's (--param layout=compact).
    #[arg(long)]
    pub compact: bool,
    /// Build part R of N (as R/N, from 0) of the volume, for `render --distributed data`: a
    /// slab of about 1/N of the cell layers along z, with the sample layers its normals read;
    /// `{rank}` in --out is R.
    #[arg(long, value_parser = parse_part, value_name = "R/N")]
    pub part: Option<(u32, u32)>,
    /// Output file.
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub threads: ThreadsArg,
}

/// `--part R/N`.
fn parse_part(s: &str) -> Result<(u32, u32), String> {
    let (r, n) = s
        .split_once('/')
        .ok_or_else(|| format!("expected R/N (part R of N, from 0), got `{s}`"))?;
    let r: u32 = r
        .trim()
        .parse()
        .map_err(|_| format!("bad part number `{r}`"))?;
    let n: u32 = n
        .trim()
        .parse()
        .map_err(|_| format!("bad number of parts `{n}`"))?;
    if n == 0 || r >= n {
        return Err(format!("part {r}/{n}: R must be below N (parts 0 to N-1)"));
    }
    Ok((r, n))
}

/// `--structure`'s help (clap lists the catalog's names after it).
fn structure_help() -> String {
    "Structure to trace with (default: the one a structure file holds, else reference)".into()
}

/// `--structures`' help.
pub(crate) fn structures_help() -> String {
    "Structures, comma-separated (default: all of them)".into()
}

/// `build`'s structure argument.
fn build_help() -> String {
    "Structure to write the file of: those with a file of their own (the others are built in \
     memory by the commands that use them)"
        .into()
}

/// The structures of the catalog as the possible values of an argument (`with_file`: only
/// those with a file of their own), each with its summary: `--help` lists them and a typo gets
/// a suggestion. A new structure is its catalog line; nothing here names one.
pub(crate) fn structure_parser(with_file: bool) -> PossibleValuesParser {
    PossibleValuesParser::new(
        structures::catalog::DESCRIPTORS
            .iter()
            .filter(|d| !with_file || d.file.is_some())
            .map(|d| PossibleValue::new(d.name).help(d.summary)),
    )
}

/// The data sets `generate` (and the experiments' `--data`) know, each with its description.
pub(crate) fn dataset_parser() -> PossibleValuesParser {
    PossibleValuesParser::new(
        harness::datasets::datasets()
            .iter()
            .map(|d| PossibleValue::new(d.name).help(d.description)),
    )
}

/// `--voxel`: the voxel types of the structures, by name.
pub(crate) fn file_type_parser() -> impl TypedValueParser<Value = structures::volume::FileType> {
    PossibleValuesParser::new(
        structures::volume::FileType::ALL
            .iter()
            .map(|t| PossibleValue::new(t.name())),
    )
    .try_map(|s| s.parse::<structures::volume::FileType>())
}

pub(crate) fn voxel_parser() -> impl TypedValueParser<Value = structures::VoxelType> {
    PossibleValuesParser::new(
        structures::VoxelType::ALL
            .iter()
            .map(|t| PossibleValue::new(t.name())),
    )
    .try_map(|s| s.parse::<structures::VoxelType>())
}

/// A named view of the data set (`--camera`, `--views`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum View {
    /// The whole volume from outside.
    Overview,
    /// A close-up of part of the surface.
    Zoom,
}

impl View {
    /// The name on the command line and in results.
    pub fn name(self) -> &'static str {
        match self {
            View::Overview => "overview",
            View::Zoom => "zoom",
        }
    }
}

/// `--quality`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum QualityArg {
    /// Diffuse headlight, one frame.
    Lq,
    /// Phong with soft shadows from an area light, --frames frames averaged.
    Hq,
}

impl QualityArg {
    pub fn name(self) -> &'static str {
        match self {
            QualityArg::Lq => "lq",
            QualityArg::Hq => "hq",
        }
    }
}

/// `--threads N` of the commands that render or build.
#[derive(Args, Debug, Clone, Default)]
pub struct ThreadsArg {
    /// Threads to render and build with (default: all cores, or RAYON_NUM_THREADS); recorded
    /// in the provenance of every result.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=4096))]
    pub threads: Option<u64>,
}

fn parse_dims(s: &str) -> Result<[usize; 3], String> {
    let v: Vec<&str> = s.split([',', 'x']).collect();
    if v.len() != 3 {
        return Err(format!("expected X,Y,Z, got `{s}`"));
    }
    let mut out = [0usize; 3];
    for (o, p) in out.iter_mut().zip(&v) {
        *o = p
            .trim()
            .parse()
            .map_err(|_| format!("`{p}` is not a whole number"))?;
    }
    Ok(out)
}

pub(crate) fn parse_bytes(s: &str) -> Result<u64, String> {
    let t = s.trim();
    let (num, mult) = match t.chars().last() {
        Some('K' | 'k') => (&t[..t.len() - 1], 1u64 << 10),
        Some('M' | 'm') => (&t[..t.len() - 1], 1 << 20),
        Some('G' | 'g') => (&t[..t.len() - 1], 1 << 30),
        _ => (t, 1),
    };
    let n: u64 = num
        .parse()
        .map_err(|_| format!("`{s}` is not a byte count (e.g. 4096, 64M, 2G)"))?;
    n.checked_mul(mult)
        .filter(|&b| b > 0)
        .ok_or_else(|| format!("`{s}` must be positive and below 2^64 bytes"))
}

fn parse_vec3(s: &str) -> Result<[f32; 3], String> {
    let v: Vec<&str> = s.split(',').collect();
    if v.len() != 3 {
        return Err(format!("expected X,Y,Z, got `{s}`"));
    }
    let mut out = [0f32; 3];
    for (o, p) in out.iter_mut().zip(&v) {
        let x: f32 = p
            .trim()
            .parse()
            .map_err(|_| format!("`{p}` is not a number"))?;
        if !x.is_finite() {
            return Err(format!("`{p}` is not finite"));
        }
        *o = x;
    }
    Ok(out)
}

pub(crate) fn parse_size(s: &str) -> Result<(usize, usize), String> {
    let (w, h) = s
        .split_once('x')
        .ok_or_else(|| format!("expected WIDTHxHEIGHT, got `{s}`"))?;
    let w: usize = w.parse().map_err(|_| format!("bad width `{w}`"))?;
    let h: usize = h.parse().map_err(|_| format!("bad height `{h}`"))?;
    if w == 0 || h == 0 || w > 16384 || h > 16384 {
        return Err(format!(
            "image size {w}x{h} must be between 1 and 16384 per side"
        ));
    }
    Ok((w, h))
}
