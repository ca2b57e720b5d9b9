//! The entry points the fuzz targets drive, shared with the stable tests of the root crate
//! (`tests/fuzz_regressions.rs` and `tests/bad_files.rs` include this file by path), so that
//! a crash found by `cargo fuzz` is replayed by exactly the same calls on stable Rust.
//!
//! Every function takes the fuzzer's bytes, writes them to files in a fresh scratch folder
//! (every parser reads from a path) and runs the parser, and for structure files `open`,
//! `prepare` and a fixed set of rays. It returns what happened: `Ok` with a summary, or `Err`
//! with the error's message. It must never panic, hang or read out of bounds.
//!
//! The first byte of a structure-file input is a control byte and the rest is the file: bit 0
//! recomputes the header checksum (so mutated header fields reach the field checks instead of
//! stopping at the checksum), bit 1 also recomputes every body checksum (so mutated node
//! ranges, tables and voxels reach traversal). [`fix_checksums`] does this for any bytes.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use glam::Vec3;
use structures::volume::{metaimage, nifti, nrrd, raw, vtk};
use structures::Tracing;
use structures::{
    Accelerator, AnyVolume, Grid, GridOptions, NoStats, Octree, Outcome, Query, Ray, Treelet,
    TreeletOptions, Voxel, Wald, WaldOptions,
};

/// The structure file formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    Treelet,
    Wald,
    Grid,
    Octree,
}

impl Kind {
    pub const ALL: [Kind; 4] = [Kind::Treelet, Kind::Wald, Kind::Grid, Kind::Octree];
    pub fn name(self) -> &'static str {
        match self {
            Kind::Treelet => "treelet",
            Kind::Wald => "wald",
            Kind::Grid => "grid",
            Kind::Octree => "octree",
        }
    }
}

/// A scratch folder, removed when dropped.
pub struct Scratch(PathBuf);

impl Scratch {
    pub fn new() -> Scratch {
        static N: AtomicU64 = AtomicU64::new(0);
        let dir = std::env::temp_dir().join(format!(
            "isoaccel-fuzz-{}-{}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        std::fs::create_dir_all(&dir).expect("scratch folder");
        Scratch(dir)
    }
    /// Write `bytes` to `name` in the folder.
    pub fn file(&self, name: &str, bytes: &[u8]) -> PathBuf {
        let p = self.0.join(name);
        std::fs::write(&p, bytes).expect("scratch file");
        p
    }
    /// Write a volume file of a format with an attached and a detached form: control bit 0
    /// clear, `bytes` as the attached file `attached`; set, the bytes before the first NUL as
    /// the detached header `header` and those after it as its data file `data`. Its path.
    fn attached_or_detached(
        &self,
        control: u8,
        bytes: &[u8],
        attached: &str,
        (header, data): (&str, &str),
    ) -> PathBuf {
        if control & 1 == 0 {
            return self.file(attached, bytes);
        }
        let cut = bytes.iter().position(|&b| b == 0).unwrap_or(bytes.len());
        self.file(data, bytes.get(cut + 1..).unwrap_or(&[]));
        self.file(header, &bytes[..cut])
    }
}

impl Default for Scratch {
    fn default() -> Self {
        Scratch::new()
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// What a volume reader returned: dims, type and value range (reading the range touches
/// every sample, so a mapping that is too short would fault here), or the error's message.
fn summary<E: std::fmt::Display>(read: Result<AnyVolume, E>) -> Result<String, String> {
    read.map(|v| {
        let (lo, hi) = v.value_range_f32();
        format!("{:?} {} [{lo}, {hi}]", v.dims(), v.voxel_type())
    })
    .map_err(|e| e.to_string())
}

fn split_control(data: &[u8]) -> (u8, &[u8]) {
    match data.split_first() {
        Some((&c, rest)) => (c, rest),
        None => (0, &[]),
    }
}

/// NRRD: control bit 0 clear: the rest is an attached `.nrrd`; set: the bytes before the first
/// NUL are a detached `v.nhdr` and the bytes after it its data file `v.raw` (seeds name it in
/// their `data file` field; bit 1 names the data file `v.raw.gz` instead).
pub fn nrrd(data: &[u8]) -> Result<String, String> {
    let (control, rest) = split_control(data);
    let data_name = if control & 2 == 0 {
        "v.raw"
    } else {
        "v.raw.gz"
    };
    let dir = Scratch::new();
    let path = dir.attached_or_detached(control, rest, "v.nrrd", ("v.nhdr", data_name));
    summary(nrrd::read_nrrd(&path))
}

/// NIfTI: control bit 0 picks `.nii.gz` (the rest must be gzip) over `.nii`.
pub fn nifti(data: &[u8]) -> Result<String, String> {
    let (control, rest) = split_control(data);
    let dir = Scratch::new();
    let name = if control & 1 == 0 {
        "v.nii"
    } else {
        "v.nii.gz"
    };
    summary(nifti::read_nifti(&dir.file(name, rest)))
}

/// MetaImage: control bit 0 clear: the rest is a `.mha`; set: the bytes before the first NUL
/// are a detached `v.mhd` and the bytes after it its data file `v.raw`.
pub fn metaimage(data: &[u8]) -> Result<String, String> {
    let (control, rest) = split_control(data);
    let dir = Scratch::new();
    let path = dir.attached_or_detached(control, rest, "v.mha", ("v.mhd", "v.raw"));
    summary(metaimage::read_metaimage(&path))
}

/// Legacy VTK: the input is a `.vtk` file.
pub fn vtk(data: &[u8]) -> Result<String, String> {
    let dir = Scratch::new();
    summary(vtk::read_vtk(&dir.file("v.vtk", data)))
}

/// VTK XML ImageData: the input is a `.vti` file.
pub fn vti(data: &[u8]) -> Result<String, String> {
    let dir = Scratch::new();
    summary(vtk::read_vti(&dir.file("v.vti", data)))
}

/// Raw: bytes 0–2 are the dims (0 to 255 each), byte 3 the voxel type (mod 3) and, in bit 7,
/// big-endian; the rest is the file.
pub fn raw(data: &[u8]) -> Result<String, String> {
    if data.len() < 4 {
        return Err("input too short".into());
    }
    let dims = [data[0] as usize, data[1] as usize, data[2] as usize];
    let voxel = structures::VoxelType::ALL[(data[3] & 3) as usize % 3];
    let big = data[3] & 0x80 != 0;
    let dir = Scratch::new();
    summary(raw::read_raw(
        &dir.file("v.raw", &data[4..]),
        dims,
        voxel,
        big,
    ))
}

/// A structure file: control byte (see the module docs), then the file.
pub fn structure(kind: Kind, data: &[u8]) -> Result<Vec<Outcome>, String> {
    let (control, rest) = split_control(data);
    let mut bytes = rest.to_vec();
    if control & 3 != 0 {
        fix_checksums(kind, &mut bytes, control & 2 != 0);
    }
    let dir = Scratch::new();
    let path = dir.file(&format!("v.{}", kind.name()), &bytes);
    open_and_trace(kind, &path)
}

/// Open the structure file at `path` with the voxel type its header names, prepare it for
/// [`ISOS`] and trace [`rays`], re-tracing missing rays while loading goes on. A load error
/// (a page failing its checksum, say) is returned as `Err`; so is a ray still missing.
pub fn open_and_trace(kind: Kind, path: &Path) -> Result<Vec<Outcome>, String> {
    let head = std::fs::read(path).map_err(|e| e.to_string())?;
    let code = head.get(12).copied().unwrap_or(0);
    // Voxel type codes: treelet 1..=3, the others 0..=2.
    let t = match kind {
        Kind::Treelet => code.wrapping_sub(1),
        _ => code,
    };
    match t {
        1 => open_typed::<u16>(kind, path),
        2 => open_typed::<f32>(kind, path),
        _ => open_typed::<u8>(kind, path),
    }
}

/// Iso-values every seed volume crosses (their values lie in 0..=250).
pub const ISOS: [f32; 3] = [40.0, 100.0, 160.5];

fn open_typed<T: Voxel>(kind: Kind, path: &Path) -> Result<Vec<Outcome>, String> {
    let e = |e: structures::StructureError| e.to_string();
    match kind {
        Kind::Treelet => trace(Treelet::<T>::open(path, TreeletOptions::default()).map_err(e)?),
        Kind::Wald => trace(Wald::<T>::open(path, WaldOptions::default()).map_err(e)?),
        Kind::Grid => trace(Grid::<T>::open(path, GridOptions::default()).map_err(e)?),
        Kind::Octree => trace(Octree::<T>::open(path).map_err(e)?),
    }
}

/// Trace [`rays`] through `a` prepared for [`ISOS`]; a load error ([`Accelerator::load_error`])
/// or a ray that stays missing is an `Err`.
fn trace<A: Accelerator>(mut a: A) -> Result<Vec<Outcome>, String> {
    let error = |a: &A| a.load_error();
    let q = Query::new(&ISOS).map_err(|e| e.to_string())?;
    a.prepare(&q).map_err(|e| e.to_string())?;
    // Out-of-core structures trace at the levels of detail loaded so far: wait for all.
    a.wait_complete(Duration::from_secs(10));
    if let Some(e) = error(&a) {
        return Err(e);
    }
    a.frame_start();
    let mut out = Vec::new();
    for ray in rays(a.dims()) {
        let mut o = a.intersect(&ray, &mut NoStats);
        for _ in 0..50 {
            if o != Outcome::Missing || error(&a).is_some() {
                break;
            }
            a.wait_complete(Duration::from_secs(2));
            o = a.intersect(&ray, &mut NoStats);
        }
        if o == Outcome::Missing {
            return Err(error(&a).unwrap_or_else(|| "a ray stayed missing".into()));
        }
        out.push(o);
    }
    if let Some(e) = error(&a) {
        return Err(e);
    }
    Ok(out)
}

/// A fixed set of rays into a volume of `dims` samples: from points around it towards points
/// inside, and along the axes through the middle (rays in cell faces).
pub fn rays(dims: [usize; 3]) -> Vec<Ray> {
    let hi = Vec3::new(
        dims[0] as f32 - 1.0,
        dims[1] as f32 - 1.0,
        dims[2] as f32 - 1.0,
    );
    let c = hi * 0.5;
    let r = hi.length() + 2.0;
    let mut out = Vec::new();
    let mut s = 0x9E37_79B9_7F4A_7C15u64;
    let mut unit = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 40) as f32 / (1u64 << 24) as f32
    };
    for _ in 0..40 {
        let d = Vec3::new(unit() - 0.5, unit() - 0.5, unit() - 0.5);
        let d = if d.length() < 1e-3 {
            Vec3::X
        } else {
            d.normalize()
        };
        let origin = c + d * r;
        let target = Vec3::new(unit(), unit(), unit()) * hi;
        out.push(Ray::infinite(origin, (target - origin).normalize()));
    }
    for a in 0..3 {
        let mut o = c;
        o[a] = -1.0;
        let mut d = Vec3::ZERO;
        d[a] = 1.0;
        out.push(Ray::infinite(o.floor(), d));
        out.push(Ray::infinite(o, d));
    }
    out
}

fn u32_at(b: &[u8], o: usize) -> Option<u32> {
    Some(u32::from_le_bytes(
        b.get(o..o.checked_add(4)?)?.try_into().ok()?,
    ))
}
fn u64_at(b: &[u8], o: usize) -> Option<u64> {
    Some(u64::from_le_bytes(
        b.get(o..o.checked_add(8)?)?.try_into().ok()?,
    ))
}
fn put_u32(b: &mut [u8], o: usize, v: u32) {
    if let Some(s) = b.get_mut(o..o + 4) {
        s.copy_from_slice(&v.to_le_bytes());
    }
}
fn range(b: &[u8], start: u64, len: u64) -> Option<std::ops::Range<usize>> {
    let start = usize::try_from(start).ok()?;
    let end = start.checked_add(usize::try_from(len).ok()?)?;
    (end <= b.len()).then_some(start..end)
}

/// Recompute the checksums of a structure file as its writer would, from whatever its header
/// fields say (fields out of range leave the checksums they point at alone): the body's
/// checksums when `body` (page or brick tables and their own checksums, the macrocell and
/// octree body checksums), then always the header's.
pub fn fix_checksums(kind: Kind, b: &mut [u8], body: bool) {
    const PAGE: u64 = 4096;
    let page = PAGE as usize;
    match kind {
        Kind::Treelet => {
            if body {
                let data = u64_at(b, 80).unwrap_or(0);
                if data >= 2 * PAGE && data.is_multiple_of(PAGE) && data <= b.len() as u64 {
                    let table = page..data as usize;
                    let pages = (b.len() - data as usize) / page;
                    let count = pages.min(table.len() / 4);
                    put_block_crcs(b, data as usize, page, count, table, 68);
                }
            }
            put_header_crc(b, page - 4);
        }
        Kind::Wald => {
            if body {
                let first = u64_at(b, 68).unwrap_or(0);
                let table = u64_at(b, 124).unwrap_or(0);
                if first.is_multiple_of(PAGE) && table.is_multiple_of(PAGE) && first <= table {
                    let pages = (table - first) / PAGE;
                    if let (Some(t), Some(f)) = (range(b, table, 4 * pages), range(b, first, 0)) {
                        put_block_crcs(b, f.start, page, pages as usize, t, 132);
                    }
                }
            }
            put_header_crc(b, 136);
        }
        Kind::Grid => {
            if body {
                if let Some(m) = range(b, u64_at(b, 64).unwrap_or(0), u64_at(b, 72).unwrap_or(0)) {
                    put_crc(b, m, 104);
                }
                let size = match u32_at(b, 12) {
                    Some(1) => 2u64,
                    Some(2) => 4,
                    _ => 1,
                };
                let edge = (u32_at(b, 56).unwrap_or(0) as u64)
                    .saturating_mul(u32_at(b, 60).unwrap_or(0) as u64)
                    .min(1 << 10);
                let brick = edge.pow(3) * size;
                let (start, n) = (u64_at(b, 80).unwrap_or(0), u64_at(b, 88).unwrap_or(0));
                let bricks = n.checked_mul(brick).and_then(|l| range(b, start, l));
                let table = n
                    .checked_mul(4)
                    .and_then(|l| range(b, u64_at(b, 108).unwrap_or(0), l));
                if let (Some(bricks), Some(t), true) = (bricks, table, brick > 0) {
                    put_block_crcs(b, bricks.start, brick as usize, n as usize, t, 116);
                }
            }
            put_header_crc(b, 120);
        }
        Kind::Octree => {
            if body && b.len() >= page {
                put_crc(b, page..b.len(), 116);
            }
            put_header_crc(b, 144);
        }
    }
}

/// Write the CRC of `b[r]` at `at`.
fn put_crc(b: &mut [u8], r: std::ops::Range<usize>, at: usize) {
    let c = crc32fast::hash(&b[r]);
    put_u32(b, at, c);
}

/// Write the header's CRC (of the `at` bytes before it) at `at`, when the file reaches past it.
fn put_header_crc(b: &mut [u8], at: usize) {
    if b.len() >= at + 4 {
        put_crc(b, 0..at, at);
    }
}

/// Write the CRC of each of `count` blocks of `len` bytes from `first` into `table` (4 bytes a
/// block), then the table's own CRC at `at`.
fn put_block_crcs(
    b: &mut [u8],
    first: usize,
    len: usize,
    count: usize,
    table: std::ops::Range<usize>,
    at: usize,
) {
    for k in 0..count {
        let o = first + k * len;
        put_crc(b, o..o + len, table.start + 4 * k);
    }
    put_crc(b, table, at);
}

/// The fuzz target behind each corpus folder name (`fuzz/corpus/<name>/`).
pub fn run_target(name: &str, data: &[u8]) -> Option<Result<String, String>> {
    let structure = |k: Kind| Some(structure(k, data).map(|o| format!("{} rays", o.len())));
    match name {
        "nrrd" => Some(nrrd(data)),
        "nifti" => Some(nifti(data)),
        "raw" => Some(raw(data)),
        "metaimage" => Some(metaimage(data)),
        "vtk" => Some(vtk(data)),
        "vti" => Some(vti(data)),
        "treelet" => structure(Kind::Treelet),
        "wald" => structure(Kind::Wald),
        "grid" => structure(Kind::Grid),
        "octree" => structure(Kind::Octree),
        _ => None,
    }
}

/// The samples of `v` as little-endian bytes (a raw file's contents): the fixtures of the seed
/// corpora (`examples/fuzz_seeds.rs`) and of `tests/bad_files.rs`.
pub fn le_bytes<T: Voxel>(v: &structures::Volume<T>) -> Vec<u8> {
    let s = T::TYPE.size();
    let mut out = vec![0u8; v.data().len() * s];
    for (x, o) in v.data().iter().zip(out.chunks_exact_mut(s)) {
        x.write_le(o);
    }
    out
}

/// A NIfTI-1 single file (`n+1`: 352-byte header, little-endian, scale slope 1) holding `data`
/// of NIfTI `datatype` and `bitpix`, with voxel size `spacing`: a fixture like [`le_bytes`].
pub fn nifti_file(
    dims: [usize; 3],
    spacing: [f32; 3],
    datatype: i16,
    bitpix: i16,
    data: &[u8],
) -> Vec<u8> {
    let mut h = vec![0u8; 352];
    h[0..4].copy_from_slice(&348i32.to_le_bytes());
    let dim: [i16; 8] = [
        3,
        dims[0] as i16,
        dims[1] as i16,
        dims[2] as i16,
        1,
        1,
        1,
        1,
    ];
    for (n, d) in dim.iter().enumerate() {
        h[40 + 2 * n..42 + 2 * n].copy_from_slice(&d.to_le_bytes());
    }
    h[70..72].copy_from_slice(&datatype.to_le_bytes());
    h[72..74].copy_from_slice(&bitpix.to_le_bytes());
    let pixdim = [1.0, spacing[0], spacing[1], spacing[2], 1.0, 1.0, 1.0, 1.0];
    for (n, p) in pixdim.iter().enumerate() {
        h[76 + 4 * n..80 + 4 * n].copy_from_slice(&f32::to_le_bytes(*p));
    }
    h[108..112].copy_from_slice(&352f32.to_le_bytes());
    h[112..116].copy_from_slice(&1f32.to_le_bytes());
    h[344..348].copy_from_slice(b"n+1\0");
    h.extend_from_slice(data);
    h
}
