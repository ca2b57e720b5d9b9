//! `isoaccel`: the testbed's command line.

mod commands;
mod experiment;
mod io;
mod registry;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand};

/// isoaccel — a testbed for out-of-core iso-surface ray tracing acceleration structures
/// (Friedrich et al., EGPGV 2007, and the structures it was measured against).
#[derive(Parser, Debug)]
#[command(name = "isoaccel", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Generate a synthetic data set (sphere, marschner-lobb, gyroid, rm, attractor) to a file.
    Generate(GenerateArgs),
    /// Print a volume's dims, voxel type, spacing, value range and histogram.
    Info(InfoArgs),
    /// Render an iso-surface to a PNG image.
    Render(RenderArgs),
    /// Trace the rays of a CSV file and write their first hits as CSV.
    Hits(HitsArgs),
    /// Extract the iso-surface mesh (marching tetrahedra, what the `mesh` structure traces) to
    /// a binary PLY file with per-vertex normals.
    Extract(ExtractArgs),
    /// The main job: a short run of every experiment on the default data set (rm 128³), then
    /// one summary table of the structures side by side, written to results/compare/.
    Compare(CompareArgs),
    /// Run an experiment (traversal, loading, memory, treelet-height, overall, iso-sweep, all of those,
    /// or scale),
    /// writing OUT_DIR/NAME/*.csv and NAME.json with provenance.
    Experiment(experiment::ExperimentArgs),
    /// Write a structure's file (for structures that have one).
    Build(BuildArgs),
    /// Draw the plots (PNG, SVG), tables (Markdown) and contact sheets of a results folder
    /// (the same code as `cargo run -p paper-figures`).
    Figures(paper_figures::FigureArgs),
    /// The structures of the catalog: name, what it is, its file, its parameters.
    Structures,
    /// Load a treelet file's working set for an iso-value from a cold page cache and time it
    /// against a plain sequential read of as many bytes of the same file.
    Load(LoadArgs),
}

/// Where a volume comes from.
#[derive(Args, Debug, Clone)]
pub struct VolumeArgs {
    /// Volume file: .nrrd/.nhdr, .nii/.nii.gz, or .raw (with --dims and --voxel).
    #[arg(long)]
    pub volume: PathBuf,
    /// Samples per axis of a .raw file, as X,Y,Z.
    #[arg(long, value_parser = parse_dims)]
    pub dims: Option<[usize; 3]>,
    /// Voxel type of a .raw file: u8, u16 or f32.
    #[arg(long)]
    pub voxel: Option<structures::VoxelType>,
    /// A .raw file is big-endian.
    #[arg(long)]
    pub big_endian: bool,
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
    #[arg(long, help = structure_help())]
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
    #[arg(long)]
    pub voxel: Option<structures::VoxelType>,
    /// Output file (.nrrd: attached, page-aligned header; .nhdr: detached header + .raw).
    #[arg(long)]
    pub out: PathBuf,
}

#[derive(Args, Debug)]
pub struct InfoArgs {
    /// Volume file (.nrrd, .nhdr, .nii, .nii.gz).
    pub file: PathBuf,
    /// Samples per axis of a .raw file, as X,Y,Z.
    #[arg(long, value_parser = parse_dims)]
    pub dims: Option<[usize; 3]>,
    /// Voxel type of a .raw file.
    #[arg(long)]
    pub voxel: Option<structures::VoxelType>,
    /// A .raw file is big-endian.
    #[arg(long)]
    pub big_endian: bool,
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
    /// Named view: overview or zoom.
    #[arg(long, default_value = "overview")]
    pub camera: String,
    /// Camera position in world space as X,Y,Z (overrides the named view's).
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    pub eye: Option<[f32; 3]>,
    /// Point looked at in world space as X,Y,Z.
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    pub target: Option<[f32; 3]>,
    /// Vertical field of view in degrees.
    #[arg(long)]
    pub fov: Option<f32>,
    /// Image size as WIDTHxHEIGHT.
    #[arg(long, default_value = "640x480", value_parser = parse_size)]
    pub size: (usize, usize),
    /// lq (diffuse headlight) or hq (Phong, soft shadows from an area light).
    #[arg(long, default_value = "lq")]
    pub quality: String,
    /// Frames accumulated for soft shadows (hq).
    #[arg(long, default_value_t = 16)]
    pub frames: u32,
    /// Also write per-pixel counter heat maps as PREFIX-nodes.png and PREFIX-cells.png.
    #[arg(long)]
    pub heatmaps: Option<PathBuf>,
    /// Write every round of an out-of-core render (red pixels filling in) as DIR/round-NNNN.png.
    #[arg(long)]
    pub sequence: Option<PathBuf>,
    /// After the view is complete, render it this many more times and report the median
    /// (warm) frame time and rays/s.
    #[arg(long, default_value_t = 0)]
    pub repeat: u32,
    /// Trace one ray at a time instead of packets of 4×2 pixels (the image is the same; for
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
    /// Output CSV with header ray,hit,t,x,y,z,ci,cj,ck,lod.
    #[arg(long)]
    pub out: PathBuf,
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
}

/// A volume file (no structure files).
#[derive(Args, Debug, Clone)]
pub struct RawVolumeArgs {
    /// Volume file: .nrrd/.nhdr, .nii/.nii.gz, or .raw (with --dims and --voxel).
    #[arg(long)]
    pub volume: PathBuf,
    /// Samples per axis of a .raw file, as X,Y,Z.
    #[arg(long, value_parser = parse_dims)]
    pub dims: Option<[usize; 3]>,
    /// Voxel type of a .raw file: u8, u16 or f32.
    #[arg(long)]
    pub voxel: Option<structures::VoxelType>,
    /// A .raw file is big-endian.
    #[arg(long)]
    pub big_endian: bool,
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
    #[arg(long, value_delimiter = ',', help = structures_help())]
    pub structures: Vec<String>,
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
}

#[derive(Args, Debug)]
pub struct BuildArgs {
    #[arg(help = build_help())]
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
    /// Output file.
    #[arg(long)]
    pub out: PathBuf,
}

/// `--structure`'s help: the catalog's names.
fn structure_help() -> String {
    format!(
        "Structure to trace with: {} (default: the one a structure file holds, else reference)",
        structures::catalog::names().join(", ")
    )
}

/// `--structures`' help.
pub(crate) fn structures_help() -> String {
    format!(
        "Structures, comma-separated, of: {} (default: all of them)",
        structures::catalog::names().join(", ")
    )
}

/// `build`'s structure argument: the catalog's structures with files.
fn build_help() -> String {
    format!(
        "Structure name: {} (the structures with a file)",
        structures::catalog::with_files().join(", ")
    )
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

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Generate(a) => commands::generate(a),
        Command::Info(a) => commands::info(a),
        Command::Render(a) => commands::render(a),
        Command::Hits(a) => commands::hits(a),
        Command::Extract(a) => commands::extract(a),
        Command::Compare(a) => experiment::compare::run(a),
        Command::Experiment(a) => experiment::run(&a),
        Command::Build(a) => commands::build(a),
        Command::Load(a) => commands::load(a),
        Command::Structures => commands::structures(),
        Command::Figures(a) => paper_figures::main_with(&a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("isoaccel: error: {}", error_line(&e));
            ExitCode::FAILURE
        }
    }
}

/// An error and its causes on one line, `outer: inner: ...`, leaving out a cause whose text the
/// line already ends with (errors such as `VolumeError::Io` print their source themselves, so
/// `{:#}` would say "Is a directory" twice).
fn error_line(e: &anyhow::Error) -> String {
    let mut line = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if line.ends_with(&text) {
            continue;
        }
        if !line.is_empty() {
            line.push_str(": ");
        }
        line.push_str(&text);
    }
    // One line, whatever the causes hold.
    line.replace('\n', " ")
}
