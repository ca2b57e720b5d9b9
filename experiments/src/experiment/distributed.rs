//! `experiment distributed`: rendering over MPI processes against one process. For each file
//! structure, view and R = 1, 2 and one more than the machine's cores (oversubscribed, and
//! marked so), `mpirun -n R isoaccel render --distributed data` on R parts (built here with
//! `structures::part`) and `--distributed image` on the whole structure file, each from a cold
//! page cache, with `--repeat` warm frames; and the same render in one plain process. Each row:
//! frames per second (warm median), time to the first image, bytes loaded per process, the
//! reductions of one frame (calls, bytes this process hands to them, seconds in them), and
//! whether the image is the one-process image byte for byte. The plain process's time to the
//! first image is its whole run without warm frames (start, open, cold load, the complete
//! view, the PNG); a distributed run's is rank 0's from its start, MPI's start-up included, to
//! the assembled image (not the launch by `mpirun`). Not part of `all` or `compare`
//! (it needs a build with `--features mpi` and an `mpirun`).
//!
//! Every process gets `cores / R` threads (at least one), so that R processes share the cores
//! one process would use; `--threads` overrides that. OpenMPI's `mpirun` is given
//! `--bind-to none` (its default binds a process to one core) and, where R exceeds the cores,
//! `--oversubscribe`.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use structures::catalog::{self, Settings};
use structures::part::PartOf;

use super::{load_all, mb, Ctx};

/// Samples per axis by default (`--size`).
pub const SIZE: usize = 128;

/// The structures by default: every structure with a file.
fn default_structures() -> Vec<&'static str> {
    catalog::with_files()
}

/// One run.
#[derive(Serialize, Clone)]
struct Row {
    data: String,
    structure: String,
    view: String,
    /// `one-process`, `data` or `image`.
    mode: String,
    ranks: usize,
    /// More processes than cores.
    oversubscribed: bool,
    threads_per_rank: usize,
    fps: f64,
    frame_s: f64,
    first_image_s: f64,
    /// Bytes loaded by the structure, per process (the largest and all, `;`-separated; empty
    /// for the plain process, whose `render` does not report them).
    loaded_max_bytes: Option<u64>,
    loaded_bytes: String,
    /// Bytes of the structure file(s) one process opens (its part, or the whole).
    file_bytes_per_rank: u64,
    reductions_per_frame: u64,
    reduction_bytes_per_frame: u64,
    reduction_s_per_frame: f64,
    hits: u64,
    /// The image is the one-process image byte for byte.
    identical: bool,
}

/// What `render --report` writes (the fields read here).
#[derive(Deserialize)]
struct Report {
    first_image_seconds: f64,
    frame_seconds: Option<f64>,
    frame_traffic: Option<Traffic>,
    loaded_bytes: Vec<u64>,
    hits: u64,
}

#[derive(Deserialize)]
struct Traffic {
    calls: u64,
    bytes: u64,
    seconds: f64,
}

/// The `mpirun` to start processes with, and whether it is OpenMPI's (which takes
/// `--bind-to none` and `--oversubscribe`).
fn mpirun() -> Result<(PathBuf, bool)> {
    let exe = std::env::var_os("MPIRUN")
        .map(PathBuf::from)
        .unwrap_or_else(|| "mpirun".into());
    let out = Command::new(&exe)
        .arg("--version")
        .output()
        .with_context(|| {
            format!(
                "{}: cannot be started; experiment distributed needs MPI's launcher (Debian: \
             openmpi-bin; or MPIRUN=path)",
                exe.display()
            )
        })?;
    let text =
        String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    Ok((exe, text.contains("Open MPI") || text.contains("OpenRTE")))
}

pub fn run(ctx: &Ctx) -> Result<Vec<PathBuf>> {
    let me = std::env::current_exe().context("the isoaccel binary's path")?;
    // This binary must have MPI: ask it (a one-process run says so at once otherwise).
    if !cfg!(feature = "mpi") {
        bail!(
            "experiment distributed: this isoaccel was built without MPI; build it with \
             `cargo build --release -p experiments --features mpi` and run it again"
        );
    }
    let (launcher, openmpi) = mpirun()?;
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let structures = ctx.structures(&default_structures());
    for s in &structures {
        if catalog::find(s)?.file.is_none() {
            bail!("--structures: `{s}` has no file of its own; distributed runs open files");
        }
    }
    let names = ctx.data_names(&["rm"]);
    let datasets = load_all(ctx, &names)?;
    let views = ctx.views(&["overview"]);
    let work = ctx.work_dir()?;
    let mut ranks = vec![1, 2, cores + 1];
    ranks.dedup();
    let repeat = ctx.repeats();
    let (w, h) = ctx.image;
    let mut rows = Vec::new();
    for d in &datasets {
        for name in &structures {
            let settings = Settings::default();
            let whole = work.0.join(format!("{}.{name}", d.name));
            let t = Instant::now();
            catalog::write_file(name, &d.volume, &whole, &settings)?;
            eprintln!(
                "distributed: {} {name}: built in {:.1} s",
                d.name,
                t.elapsed().as_secs_f64()
            );
            let mut part_files: Vec<(usize, String, u64)> = Vec::new();
            for &r in &ranks {
                let pattern = work.0.join(format!("{}.{r}parts.{{rank}}.{name}", d.name));
                let mut biggest = 0;
                for index in 0..r {
                    let part = PartOf::new(index as u32, r as u32, d.dims())?;
                    let piece = part.cut_any(&d.volume)?;
                    let path = crate::distributed::rank_path(&pattern, index);
                    catalog::write_file(name, &piece, &path, &settings)?;
                    biggest = biggest.max(std::fs::metadata(&path)?.len());
                }
                part_files.push((r, pattern.to_string_lossy().into_owned(), biggest));
            }
            let whole_bytes = std::fs::metadata(&whole)?.len();
            for view in &views {
                let common = |out: &Path, threads: usize| -> Vec<String> {
                    [
                        "render",
                        "--iso",
                        &d.iso.to_string(),
                        "--camera",
                        view,
                        "--image",
                        &format!("{w}x{h}"),
                        "--repeat",
                        &repeat.to_string(),
                        "--cold",
                        "--threads",
                        &threads.to_string(),
                        "--out",
                    ]
                    .iter()
                    .map(|s| s.to_string())
                    .chain([out.to_string_lossy().into_owned()])
                    .collect()
                };
                // One plain process, all cores.
                let one_png = work.0.join(format!("{}-{name}-{view}-one.png", d.name));
                let threads_one = ctx.args.threads.threads.map_or(cores, |t| t as usize);
                let plain = |repeat: bool| -> Result<(f64, String)> {
                    let mut args = common(&one_png, threads_one);
                    if !repeat {
                        let at = args.iter().position(|a| a == "--repeat").expect("--repeat");
                        args.drain(at..at + 2);
                    }
                    let t = Instant::now();
                    let out = Command::new(&me)
                        .args(args)
                        .args(["--volume", &whole.to_string_lossy()])
                        .output()?;
                    if !out.status.success() {
                        bail!(
                            "one-process render of {name} failed: {}",
                            String::from_utf8_lossy(&out.stderr)
                        );
                    }
                    Ok((
                        t.elapsed().as_secs_f64(),
                        String::from_utf8_lossy(&out.stdout).into_owned(),
                    ))
                };
                // The time to the first image: the whole process without warm frames (start,
                // open, cold load, the view complete, the PNG); then the warm frames.
                let (first, _) = plain(false)?;
                let (_, text) = plain(true)?;
                let frame_s = warm_median(&text).unwrap_or(f64::NAN);
                let one = std::fs::read(&one_png)?;
                rows.push(Row {
                    data: d.name.clone(),
                    structure: name.clone(),
                    view: view.clone(),
                    mode: "one-process".into(),
                    ranks: 1,
                    oversubscribed: false,
                    threads_per_rank: threads_one,
                    fps: 1.0 / frame_s,
                    frame_s,
                    first_image_s: first,
                    loaded_max_bytes: None,
                    loaded_bytes: String::new(),
                    file_bytes_per_rank: whole_bytes,
                    reductions_per_frame: 0,
                    reduction_bytes_per_frame: 0,
                    reduction_s_per_frame: 0.0,
                    hits: hits_of(&text).unwrap_or(0),
                    identical: true,
                });
                for (r, pattern, part_bytes) in &part_files {
                    for mode in ["data", "image"] {
                        let threads = ctx
                            .args
                            .threads
                            .threads
                            .map_or((cores / r).max(1), |t| t as usize);
                        let png = work
                            .0
                            .join(format!("{}-{name}-{view}-{mode}-{r}.png", d.name));
                        let report = work
                            .0
                            .join(format!("{}-{name}-{view}-{mode}-{r}.json", d.name));
                        let volume = if mode == "data" {
                            pattern.clone()
                        } else {
                            whole.to_string_lossy().into_owned()
                        };
                        let mut cmd = Command::new(&launcher);
                        // OpenMPI refuses to start as root without these (the VMs run as root).
                        cmd.env("OMPI_ALLOW_RUN_AS_ROOT", "1")
                            .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1");
                        if openmpi {
                            cmd.args(["--bind-to", "none"]);
                            if *r > cores {
                                cmd.arg("--oversubscribe");
                            }
                        }
                        cmd.args(["-n", &r.to_string()])
                            .arg(&me)
                            .args(common(&png, threads))
                            .args(["--volume", &volume, "--distributed", mode, "--report"])
                            .arg(&report);
                        let out = cmd.output()?;
                        if !out.status.success() {
                            bail!(
                                "mpirun -n {r} render --distributed {mode} of {name} failed: {}{}",
                                String::from_utf8_lossy(&out.stdout),
                                String::from_utf8_lossy(&out.stderr)
                            );
                        }
                        let rep: Report = serde_json::from_slice(&std::fs::read(&report)?)
                            .with_context(|| format!("reading {}", report.display()))?;
                        let frame_s = rep.frame_seconds.unwrap_or(f64::NAN);
                        let traffic = rep.frame_traffic.unwrap_or(Traffic {
                            calls: 0,
                            bytes: 0,
                            seconds: 0.0,
                        });
                        let row = Row {
                            data: d.name.clone(),
                            structure: name.clone(),
                            view: view.clone(),
                            mode: mode.into(),
                            ranks: *r,
                            oversubscribed: *r > cores,
                            threads_per_rank: threads,
                            fps: 1.0 / frame_s,
                            frame_s,
                            first_image_s: rep.first_image_seconds,
                            loaded_max_bytes: rep.loaded_bytes.iter().copied().max(),
                            loaded_bytes: rep
                                .loaded_bytes
                                .iter()
                                .map(|b| b.to_string())
                                .collect::<Vec<_>>()
                                .join(";"),
                            file_bytes_per_rank: if mode == "data" {
                                *part_bytes
                            } else {
                                whole_bytes
                            },
                            reductions_per_frame: traffic.calls,
                            reduction_bytes_per_frame: traffic.bytes,
                            reduction_s_per_frame: traffic.seconds,
                            hits: rep.hits,
                            identical: std::fs::read(&png)? == one,
                        };
                        eprintln!(
                            "distributed: {} {name} {view} {mode} ×{r}{}: {:.2} fps, first image \
                             {:.2} s, {:.1} MB loaded at most, {:.1} MB reduced per frame, \
                             identical: {}",
                            d.name,
                            if row.oversubscribed {
                                " (oversubscribed)"
                            } else {
                                ""
                            },
                            row.fps,
                            row.first_image_s,
                            mb(row.loaded_max_bytes.unwrap_or(0)),
                            mb(row.reduction_bytes_per_frame),
                            row.identical
                        );
                        rows.push(row);
                    }
                }
            }
        }
    }
    let mut files = vec![ctx.csv("distributed.csv", &rows)?];
    let data: Vec<String> = datasets.iter().map(|d| d.name.clone()).collect();
    files.push(ctx.json(
        &ctx.parameters(&data, &structures),
        &serde_json::json!({ "cores": cores, "ranks": ranks, "rows": rows }),
    )?);
    ctx.done(&files);
    Ok(files)
}

/// The median warm frame time `render --repeat` prints.
fn warm_median(text: &str) -> Option<f64> {
    let line = text.lines().find(|l| l.contains("warm: median frame"))?;
    line.split("median frame ")
        .nth(1)?
        .split(' ')
        .next()?
        .parse()
        .ok()
}

/// The hit count of `render`'s summary line.
fn hits_of(text: &str) -> Option<u64> {
    let line = text.lines().next()?;
    let before = line.split(" hits").next()?;
    before.rsplit(' ').next()?.parse().ok()
}
