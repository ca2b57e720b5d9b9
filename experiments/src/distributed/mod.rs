//! `--distributed`: `render` and `hits` over MPI processes (`mpirun -n R isoaccel …`), built
//! with the cargo feature `mpi` (the default build has no MPI and says so).
//!
//! * **data** (sort-last): process `r` opens its part of the volume (`isoaccel build NAME
//!   --part r/R`; `{rank}` in `--volume` is replaced by `r`), traces every pixel or ray
//!   against it, and the first hits are combined with one all-reduction whose operator is
//!   the testbed's tie rule (`structures::part`); shadow rays with a second (occluded if any
//!   part is). The image and the hits are the one-process ones bit for bit
//!   (`harness::render::render_parts_until_complete`).
//! * **image** (sort-first): every process opens the same structure file and renders the
//!   tiles `r, r + R, …`; rank 0 assembles the image from every process's pixels; `hits` traces
//!   rays `r, r + R, …` and combines them the same way.
//!
//! Every step that can fail on one process (opening its file, preparing, loading, a missing
//! pixel) ends in [`Dist::agree`], a collective every process calls: all go on, or all stop,
//! rank 0 printing each failed process's error before any process returns, all then exiting
//! quietly — never a process left waiting in a reduction its peers will not join.

#[cfg(feature = "mpi")]
mod mpi;

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{anyhow, bail, Result};
use harness::render::{Group, PixelWords};
use serde::Serialize;
use structures::part::HitRecord;

/// How the processes share the work.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Sort-last: each process holds one part of the volume and traces every ray.
    Data,
    /// Sort-first: each process holds the whole structure and traces a share of the rays.
    Image,
}

impl Mode {
    pub fn name(self) -> &'static str {
        match self {
            Mode::Data => "data",
            Mode::Image => "image",
        }
    }
}

/// The collectives a distributed run needs, over some transport (MPI).
pub(crate) trait Transport {
    fn rank(&self) -> usize;
    fn size(&self) -> usize;
    fn all_hits(&mut self, records: &mut [HitRecord]);
    fn all_visibility(&mut self, words: &mut [u32]);
    fn gather_pixels(&mut self, pixels: &mut [PixelWords]);
    /// Every process's `mine` (the same length on each), rank 0's first.
    fn all_gather(&mut self, mine: &[u8]) -> Vec<u8>;
    /// The processor (host) name.
    fn host(&self) -> String;
}

/// The error every process stops with when a step failed somewhere: rank 0 has printed what
/// failed (in [`Dist::agree`]), so none prints a message of its own.
#[derive(Debug)]
pub struct Quiet;

impl std::fmt::Display for Quiet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "stopped with the other processes (rank 0 says why)")
    }
}

impl std::error::Error for Quiet {}

/// The reduction traffic of a run: collective calls, the bytes this process handed to them
/// (the payload; what crosses the network depends on MPI's algorithm, about `log2 R` times it
/// for a reduction tree), and the seconds spent in them (waiting for slower peers included).
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct Traffic {
    pub calls: u64,
    pub bytes: u64,
    pub seconds: f64,
}

/// One process of a distributed run.
pub struct Dist {
    pub mode: Mode,
    transport: Box<dyn Transport>,
    /// Since the last [`Dist::take_traffic`].
    traffic: Traffic,
}

/// Bytes of one process's message in [`Dist::agree`]: a status byte, the length, the text.
const MESSAGE: usize = 1024;

impl Dist {
    /// Start MPI (this process must run under `mpirun`, or alone as one process).
    pub fn init(mode: Mode) -> Result<Dist> {
        #[cfg(feature = "mpi")]
        {
            Ok(Dist {
                mode,
                transport: Box::new(mpi::Mpi::init()?),
                traffic: Traffic::default(),
            })
        }
        #[cfg(not(feature = "mpi"))]
        {
            let _ = mode;
            bail!(
                "--distributed: this isoaccel was built without MPI; build it with `cargo build \
                 --release --features mpi` (a system MPI is needed: Debian's libopenmpi-dev \
                 openmpi-bin libclang-dev) and run it under `mpirun -n R`"
            )
        }
    }

    pub fn rank(&self) -> usize {
        self.transport.rank()
    }

    pub fn size(&self) -> usize {
        self.transport.size()
    }

    pub fn host(&self) -> String {
        self.transport.host()
    }

    /// The traffic since the last call, and zero again.
    pub fn take_traffic(&mut self) -> Traffic {
        std::mem::take(&mut self.traffic)
    }

    /// Every process's `local` outcome of the same step: `Ok` on every process when every
    /// process succeeded and all say the same `fingerprint` (what must agree: the structure,
    /// the volume, the parts); otherwise the same decision everywhere: rank 0 prints an error
    /// naming each process that failed and why (or the first that disagrees), and every
    /// process returns [`Quiet`] once it has.
    pub fn agree<T>(&mut self, local: Result<(String, T)>) -> Result<T> {
        let mut msg = vec![0u8; MESSAGE];
        let (status, text) = match &local {
            Ok((fingerprint, _)) => (0u8, fingerprint.clone()),
            Err(e) => (1u8, crate::error_line(e)),
        };
        let mut bytes = text.into_bytes();
        bytes.truncate(MESSAGE - 3);
        msg[0] = status;
        msg[1..3].copy_from_slice(&(bytes.len() as u16).to_le_bytes());
        msg[3..3 + bytes.len()].copy_from_slice(&bytes);
        let all = self.transport.all_gather(&msg);
        let each: Vec<(u8, String)> = all
            .chunks(MESSAGE)
            .map(|m| {
                let len = u16::from_le_bytes([m[1], m[2]]) as usize;
                (m[0], String::from_utf8_lossy(&m[3..3 + len]).into_owned())
            })
            .collect();
        let failed: Vec<String> = each
            .iter()
            .enumerate()
            .filter(|(_, (s, _))| *s != 0)
            .map(|(r, (_, why))| format!("rank {r}: {why}"))
            .collect();
        let why = if !failed.is_empty() {
            Some(failed.join("; "))
        } else {
            each.iter()
                .enumerate()
                .find(|(_, (_, f))| *f != each[0].1)
                .map(|(r, (_, f))| format!("rank {r} has {f}, rank 0 has {}", each[0].1))
        };
        let Some(why) = why else {
            // Every process succeeded (this one too) and all agree.
            return local.map(|(_, v)| v);
        };
        if self.rank() == 0 {
            crate::print_error(&anyhow!("{why}"));
        }
        // One more collective before anyone returns: mpirun aborts the job when the first
        // process exits with an error, which must not be before rank 0 has said why (a process
        // unwinding to `main` first drops its structure and MPI).
        self.transport.all_gather(&[0]);
        Err(Quiet.into())
    }

    /// Every process's `mine` (the same length on each), rank 0's first.
    pub fn all_bytes(&mut self, mine: &[u8]) -> Vec<u8> {
        self.transport.all_gather(mine)
    }

    /// Every process's `v`, rank 0's first.
    pub fn all_u64(&mut self, v: u64) -> Vec<u64> {
        self.transport
            .all_gather(&v.to_le_bytes())
            .chunks(8)
            .map(|c| u64::from_le_bytes(c.try_into().expect("8 bytes")))
            .collect()
    }

    fn count<R>(&mut self, bytes: usize, f: impl FnOnce(&mut dyn Transport) -> R) -> R {
        let start = Instant::now();
        let r = f(self.transport.as_mut());
        self.traffic.calls += 1;
        self.traffic.bytes += bytes as u64;
        self.traffic.seconds += start.elapsed().as_secs_f64();
        r
    }
}

impl Group for Dist {
    fn rank(&self) -> usize {
        self.transport.rank()
    }
    fn size(&self) -> usize {
        self.transport.size()
    }
    fn all_hits(&mut self, records: &mut [HitRecord]) {
        self.count(std::mem::size_of_val(records), |t| t.all_hits(records))
    }
    fn all_visibility(&mut self, words: &mut [u32]) {
        self.count(std::mem::size_of_val(words), |t| t.all_visibility(words))
    }
    fn gather_pixels(&mut self, pixels: &mut [PixelWords]) {
        self.count(std::mem::size_of_val(pixels), |t| t.gather_pixels(pixels))
    }
}

/// `path` with every `{rank}` replaced by `rank`.
pub fn rank_path(path: &Path, rank: usize) -> PathBuf {
    PathBuf::from(path.to_string_lossy().replace("{rank}", &rank.to_string()))
}

/// `path` for `rank` of a distributed run; an error for `{rank}` outside one.
pub fn local_path(path: &Path, dist: Option<&Dist>) -> Result<PathBuf> {
    match dist {
        Some(d) => Ok(rank_path(path, d.rank())),
        None if path.to_string_lossy().contains("{rank}") => bail!(
            "{}: `{{rank}}` in a path is the process's number in a --distributed run (or the \
             part's with build --part)",
            path.display()
        ),
        None => Ok(path.to_path_buf()),
    }
}
