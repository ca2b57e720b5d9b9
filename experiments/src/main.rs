//! `isoaccel`: the testbed's command line.

mod args;
mod commands;
mod distributed;
mod experiment;
mod io;
mod iso_range;
mod progress;
mod registry;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

pub use args::*;

/// The one-paragraph description at the top of `isoaccel --help`.
const ABOUT: &str = "isoaccel: ray tracing iso-surfaces of volumes too large for memory. It \
reimplements the treelet kd-tree of Friedrich et al. (EGPGV 2007) beside the structures it was \
measured against (Wald's implicit min/max kd-tree in core and out of core, Parker and DeMarle's \
bricked min/max grid, Knoll's octree) and a BVH and a triangle mesh, all tracing the same \
trilinear surface with one cell solver, so that their hits can be compared bit for bit and \
their costs side by side. Start with `isoaccel compare` (every experiment on a generated 128³ \
volume, one summary table), or `isoaccel generate`, `info` and `render` on a volume of your own \
(NRRD, NIfTI or raw).";

#[derive(Parser, Debug)]
#[command(
    name = "isoaccel",
    version,
    about = "isoaccel: ray tracing iso-surfaces of volumes too large for memory",
    long_about = ABOUT
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Generate a synthetic data set to a NRRD file.
    Generate(GenerateArgs),
    /// Print a volume's dims, voxel type, range and histogram, or a structure file's header.
    Info(InfoArgs),
    /// Render an iso-surface to a PNG image.
    Render(RenderArgs),
    /// Trace the rays of a CSV file and write their first hits as CSV.
    Hits(HitsArgs),
    /// Extract the iso-surface mesh (what the `mesh` structure traces) to a binary PLY file.
    ///
    /// Marching tetrahedra; per-vertex normals; positions in voxel space.
    Extract(ExtractArgs),
    /// The main job: every experiment, short, on rm 128³; one summary table of the structures.
    ///
    /// The table is printed and written to results/compare/ (summary.csv, summary.json with
    /// provenance, and each experiment's folder).
    Compare(CompareArgs),
    /// Run one experiment (or all), writing OUT_DIR/NAME/*.csv and NAME.json with provenance.
    ///
    /// The experiments: traversal, loading, memory, treelet-height, overall, iso-sweep, all (those
    /// six), or, not part of all: scale (the 2048³ run), interactive (the view sessions) and
    /// distributed (over MPI processes).
    Experiment(experiment::ExperimentArgs),
    /// Write a structure's file (for structures that have one).
    Build(BuildArgs),
    /// Draw the plots, tables and contact sheets of a results folder.
    ///
    /// PNG and SVG plots, Markdown tables, contact sheets: the same code as `cargo run -p
    /// paper-figures`.
    Figures(paper_figures::FigureArgs),
    /// The structures of the catalog: name, what it is, its file, its parameters.
    Structures,
    /// Time loading a treelet file's working set cold against a sequential read of as much.
    ///
    /// The working set of the iso-values is loaded from a cold page cache and timed against a
    /// plain sequential read of as many bytes of the same file.
    Load(LoadArgs),
    /// Fly around a volume in a window while it loads (or run a scripted session headless).
    View(commands::view::ViewArgs),
}

/// The `--threads` of the command, if it takes one and it was given.
fn threads_of(c: &Command) -> Option<u64> {
    match c {
        Command::Generate(a) => a.threads.threads,
        Command::Render(a) => a.threads.threads,
        Command::Hits(a) => a.threads.threads,
        Command::Extract(a) => a.threads.threads,
        Command::Compare(a) => a.threads.threads,
        Command::Experiment(a) => a.threads.threads,
        Command::Build(a) => a.threads.threads,
        Command::Load(a) => a.threads.threads,
        Command::View(a) => a.threads.threads,
        Command::Info(_) | Command::Figures(_) | Command::Structures => None,
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // One pool of --threads threads for the whole command: every parallel loop (rendering,
    // builds, generation) runs in rayon's global pool, and the provenance records its size.
    if let Some(n) = threads_of(&cli.command) {
        if let Err(e) = rayon::ThreadPoolBuilder::new()
            .num_threads(n as usize)
            .build_global()
        {
            eprintln!("isoaccel: error: --threads {n}: cannot start the threads: {e}");
            return ExitCode::FAILURE;
        }
    }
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
        Command::View(a) => commands::view(a),
        Command::Structures => commands::structures(),
        Command::Figures(a) => paper_figures::main_with(&a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        // The processes of a distributed run stop together; rank 0 has said why.
        Err(e) if e.is::<distributed::Quiet>() => ExitCode::FAILURE,
        Err(e) => {
            print_error(&e);
            ExitCode::FAILURE
        }
    }
}

/// The command's error on standard error, as one line.
pub(crate) fn print_error(e: &anyhow::Error) {
    eprintln!("isoaccel: error: {}", error_line(e));
}

/// An error and its causes on one line, `outer: inner: ...`, leaving out a cause whose text the
/// line already ends with (errors such as `VolumeError::Io` print their source themselves, so
/// `{:#}` would say "Is a directory" twice).
pub(crate) fn error_line(e: &anyhow::Error) -> String {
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
