//! What every structure file format shares (`treelet`, `wald`, `grid`, `octree`).
//!
//! * **A header page** that starts with 8 magic bytes and a little-endian u32 format version,
//!   then the format's own little-endian fields, then a CRC-32 of everything before it (at
//!   `crc_at`), zero-padded to the header's size. [`Fields`] writes one, [`read_header_page`]
//!   checks length, magic, version and CRC, and [`Head`] reads fields from the checked bytes.
//! * **A voxel code**: the voxel type as a small integer, counted from a format's first code
//!   ([`voxel_code`], [`voxel_of`]); `wald`, `grid` and `octree` count from 0, `treelet` from 1.
//! * **Checks of the fields every format has**: dims ([`crate::volume::check_dims`]) and a
//!   positive, finite spacing ([`check_spacing`]).
//! * **The placement block**: what the volume was in its own file — the sample type before
//!   conversion (so an `i16` CT's iso-values stay in Hounsfield units with a structure file),
//!   its world origin and axes — in 112 bytes at [`PLACEMENT_AT`] of every header page, with
//!   its own magic and CRC ([`Fields::seal_placed`], [`read_placement`]). A header of an
//!   earlier build has zeros there and reads as unplaced data of the structure's voxel type,
//!   so files written before the block existed still open (same format version).
//! * **The volume's fields** of the `wald`, `grid` and `octree` headers: voxel code, dims and
//!   spacing at bytes 12..52, and the placement block ([`VolumeFields`]).
//! * **Atomic writes**: [`write_atomically`] (to `NAME.tmp-PID`, fsync, rename).
//!
//! Each format keeps its own field order and version; this module only writes and reads them.

use std::path::Path;

use crate::accel::StructureError;
use crate::part::PartOf;

use crate::volume::{FileType, VolumeError, VolumeMeta, VoxelType};
use std::path::PathBuf;

/// The error of a file whose contents are wrong.
pub fn bad(path: &Path, why: impl Into<String>) -> StructureError {
    StructureError::Format {
        path: path.to_path_buf(),
        why: why.into(),
    }
}

/// The setters of [`Fields`]: per type, one field (`$one`) and, where named, several (`$many`),
/// little-endian.
macro_rules! le_fields {
    ($($one:ident $(, $many:ident)?: $t:ty;)*) => {$(
        pub fn $one(&mut self, v: $t) -> &mut Fields {
            self.0.extend_from_slice(&v.to_le_bytes());
            self
        }
        $(
            #[doc = concat!("Several ", stringify!($t), " fields.")]
            pub fn $many(&mut self, v: &[$t]) -> &mut Fields {
                v.iter().for_each(|&x| {
                    self.$one(x);
                });
                self
            }
        )?
    )*};
}

/// A header being written: magic, version, then fields in order, little-endian.
pub struct Fields(Vec<u8>);

impl Fields {
    /// A header of a format with `magic` and `version`.
    pub fn new(magic: &[u8; 8], version: u32) -> Fields {
        let mut b = Vec::with_capacity(4096);
        b.extend_from_slice(magic);
        b.extend_from_slice(&version.to_le_bytes());
        Fields(b)
    }

    pub fn u8(&mut self, v: u8) -> &mut Fields {
        self.0.push(v);
        self
    }

    le_fields! {
        u32, u32s: u32;
        u64, u64s: u64;
        f32, f32s: f32;
        f64: f64;
    }

    /// `n` zero bytes (reserved).
    pub fn zeros(&mut self, n: usize) -> &mut Fields {
        self.0.resize(self.0.len() + n, 0);
        self
    }

    /// Bytes written so far.
    pub fn len(&self) -> usize {
        self.0.len()
    }

    /// Whether nothing but magic and version is written (never: kept for clippy's sake).
    pub fn is_empty(&self) -> bool {
        self.0.len() <= 12
    }

    /// The header: the CRC-32 of the fields appended (they must end at `crc_at`), then zeros
    /// up to `header_bytes`.
    pub fn seal(mut self, crc_at: usize, header_bytes: usize) -> Vec<u8> {
        assert_eq!(
            self.0.len(),
            crc_at,
            "the header's fields end where its CRC goes"
        );
        let crc = crc32fast::hash(&self.0);
        self.u32(crc);
        assert!(self.0.len() <= header_bytes, "the header fits its page");
        self.0.resize(header_bytes, 0);
        self.0
    }

    /// [`Fields::seal`] with the placement block of `meta` at [`PLACEMENT_AT`], and before it
    /// the part block at [`PART_AT`] when `meta` names a part ([`crate::part`]; zeros
    /// otherwise): in the zero padding after the CRC when the fields end before them (`wald`,
    /// `grid`, `octree`), or in the reserved zeros the fields' CRC covers when they reach past
    /// them (`treelet`, whose CRC ends its page).
    pub fn seal_placed(mut self, crc_at: usize, header_bytes: usize, meta: &VolumeMeta) -> Vec<u8> {
        let mut blocks = part_block(meta.part.as_ref()).to_vec();
        blocks.extend_from_slice(&placement_block(meta));
        let at = PART_AT..PLACEMENT_AT + PLACEMENT_BYTES;
        assert!(
            header_bytes >= at.end,
            "the header page has room for the placement"
        );
        if crc_at + 4 <= at.start {
            let mut page = self.seal(crc_at, header_bytes);
            page[at].copy_from_slice(&blocks);
            page
        } else {
            assert!(
                crc_at >= at.end && self.0.len() >= at.end,
                "the placement blocks are either after the CRC or inside the fields"
            );
            assert!(
                self.0[at.clone()].iter().all(|&b| b == 0),
                "the placement blocks go where the fields are reserved zeros"
            );
            self.0[at].copy_from_slice(&blocks);
            self.seal(crc_at, header_bytes)
        }
    }
}

/// Where the part block starts in a structure file's header page: right before the
/// placement block.
pub const PART_AT: usize = PLACEMENT_AT - PART_BYTES;
/// Bytes of the part block: magic (8), part number (u32), parts (u32), the whole volume's
/// samples per axis (3 u32), reserved zeros, CRC-32 of what precedes it (4).
pub const PART_BYTES: usize = 64;
const PART_MAGIC: &[u8; 8] = b"ISOPART\0";

fn part_block(part: Option<&PartOf>) -> [u8; PART_BYTES] {
    let mut b = [0u8; PART_BYTES];
    let Some(p) = part else {
        return b;
    };
    b[..8].copy_from_slice(PART_MAGIC);
    for (n, v) in [p.index, p.count, p.dims[0], p.dims[1], p.dims[2]]
        .iter()
        .enumerate()
    {
        b[8 + 4 * n..12 + 4 * n].copy_from_slice(&v.to_le_bytes());
    }
    let crc = crc32fast::hash(&b[..PART_BYTES - 4]);
    b[PART_BYTES - 4..].copy_from_slice(&crc.to_le_bytes());
    b
}

/// The part a checked header page names (`None`: zeros, a whole volume's structure), for a
/// structure of `dims` samples: a block that is there must be whole (its CRC) and describe a
/// part of exactly those samples.
fn read_part(path: &Path, page: &[u8], dims: [usize; 3]) -> Result<Option<PartOf>, StructureError> {
    let b = &page[PART_AT..PART_AT + PART_BYTES];
    if b.iter().all(|&x| x == 0) {
        return Ok(None);
    }
    let crc_at = PART_BYTES - 4;
    if &b[..8] != PART_MAGIC || crc32fast::hash(&b[..crc_at]) != Head(b).u32(crc_at) {
        return Err(bad(
            path,
            "the header's part block (which part of which volume) is corrupted",
        ));
    }
    let h = Head(b);
    let whole = [h.u32(16), h.u32(20), h.u32(24)].map(|d| d as usize);
    let part = PartOf::new(h.u32(8), h.u32(12), whole).map_err(|e| bad(path, e.to_string()))?;
    if part.part_dims() != dims {
        return Err(bad(
            path,
            format!(
                "its part block says part {}/{} of {:?} samples, which has {:?} samples, but \
                 the structure has {dims:?}",
                part.index,
                part.count,
                part.dims,
                part.part_dims()
            ),
        ));
    }
    Ok(Some(part))
}

/// Where the placement block starts in a structure file's header page (every format's
/// header page is 4096 bytes; the treelet's level table ends before it for any dims).
pub const PLACEMENT_AT: usize = 3968;
/// Bytes of the placement block: magic (8), file type (1), placed (1), reserved (2), origin
/// (3 f64), directions (9 f64, row-major), CRC-32 of what precedes it (4).
pub const PLACEMENT_BYTES: usize = 112;
const PLACEMENT_MAGIC: &[u8; 8] = b"ISOPLACE";

/// The code of a file type in the placement block (fixed: part of the file formats).
fn file_type_code(t: FileType) -> u8 {
    match t {
        FileType::U8 => 1,
        FileType::I8 => 2,
        FileType::U16 => 3,
        FileType::I16 => 4,
        FileType::U32 => 5,
        FileType::I32 => 6,
        FileType::F32 => 7,
        FileType::F64 => 8,
    }
}

fn placement_block(meta: &VolumeMeta) -> [u8; PLACEMENT_BYTES] {
    let mut b = Vec::with_capacity(PLACEMENT_BYTES);
    b.extend_from_slice(PLACEMENT_MAGIC);
    b.extend_from_slice(&[file_type_code(meta.file_type), meta.placed as u8, 0, 0]);
    for v in meta.origin.iter().chain(meta.directions.iter().flatten()) {
        b.extend_from_slice(&v.to_le_bytes());
    }
    let crc = crc32fast::hash(&b);
    b.extend_from_slice(&crc.to_le_bytes());
    b.try_into().expect("the block's size")
}

/// The placement a checked header page holds (see [`Fields::seal_placed`]) for a structure of
/// `voxel` samples with `spacing`. A page without a block (zeros: written before the block
/// existed) reads as [`VolumeMeta::unplaced`] of the voxel type itself; a block that is there
/// must be whole (its CRC) and name a file type stored as `voxel`. Its origin and axes are
/// given back as the volume had them, unchecked beyond that: a volume's reader accepts axes
/// whose lengths differ from its spacing (a NIfTI sform scaled unlike `pixdim`) or that are
/// singular, and its structure file must open wherever the volume does (a singular placement
/// is refused where it is used, by `--eye`/`--target`).
pub fn read_placement(
    path: &Path,
    page: &[u8],
    voxel: VoxelType,
    spacing: [f32; 3],
    dims: [usize; 3],
) -> Result<VolumeMeta, StructureError> {
    let Some(b) = page.get(PLACEMENT_AT..PLACEMENT_AT + PLACEMENT_BYTES) else {
        return Err(bad(path, "header page too short for its placement block"));
    };
    let part = read_part(path, page, dims)?;
    if b.iter().all(|&x| x == 0) {
        return Ok(VolumeMeta {
            part,
            ..VolumeMeta::unplaced(FileType::of(voxel), spacing)
        });
    }
    let crc_at = PLACEMENT_BYTES - 4;
    if &b[..8] != PLACEMENT_MAGIC || crc32fast::hash(&b[..crc_at]) != Head(b).u32(crc_at) {
        return Err(bad(
            path,
            "the header's placement block (origin, axes, file type) is corrupted",
        ));
    }
    let file_type = FileType::ALL
        .into_iter()
        .find(|&t| file_type_code(t) == b[8])
        .ok_or_else(|| {
            bad(
                path,
                format!("unknown file type code {} in its placement", b[8]),
            )
        })?;
    if file_type.stored() != voxel {
        return Err(bad(
            path,
            format!("its placement names {file_type} data, which is not stored as {voxel}"),
        ));
    }
    let h = Head(b);
    let origin = [0, 1, 2].map(|a| h.f64(12 + 8 * a));
    let directions = [0, 1, 2].map(|r| [0, 1, 2].map(|c| h.f64(36 + 8 * (3 * r + c))));
    let meta = VolumeMeta {
        file_type,
        origin,
        directions,
        placed: b[9] != 0,
        part,
    };
    if b[9] > 1 {
        return Err(bad(
            path,
            format!("its placement flag is {}, not 0 or 1", b[9]),
        ));
    }
    Ok(meta)
}

/// Fields read from a checked header, by byte offset.
pub struct Head<'a>(pub &'a [u8]);

impl Head<'_> {
    pub fn u8(&self, o: usize) -> u8 {
        self.0[o]
    }

    pub fn u32(&self, o: usize) -> u32 {
        u32::from_le_bytes(self.0[o..o + 4].try_into().expect("4 bytes"))
    }

    pub fn u64(&self, o: usize) -> u64 {
        u64::from_le_bytes(self.0[o..o + 8].try_into().expect("8 bytes"))
    }

    pub fn f32(&self, o: usize) -> f32 {
        f32::from_le_bytes(self.0[o..o + 4].try_into().expect("4 bytes"))
    }

    pub fn f64(&self, o: usize) -> f64 {
        f64::from_le_bytes(self.0[o..o + 8].try_into().expect("8 bytes"))
    }

    /// `N` u64 fields from `o`.
    pub fn u64s<const N: usize>(&self, o: usize) -> [u64; N] {
        std::array::from_fn(|n| self.u64(o + 8 * n))
    }

    /// `N` u32 fields from `o`.
    pub fn u32s<const N: usize>(&self, o: usize) -> [u32; N] {
        std::array::from_fn(|n| self.u32(o + 4 * n))
    }

    /// `N` f32 fields from `o`.
    pub fn f32s<const N: usize>(&self, o: usize) -> [f32; N] {
        std::array::from_fn(|n| self.f32(o + 4 * n))
    }
}

/// The code of voxel type `v` in a format whose codes start at `first`.
pub fn voxel_code(v: VoxelType, first: u32) -> u32 {
    first
        + match v {
            VoxelType::U8 => 0,
            VoxelType::U16 => 1,
            VoxelType::F32 => 2,
        }
}

/// The voxel type of `code` in a format whose codes start at `first`, or an error naming it.
pub fn voxel_of(path: &Path, code: u32, first: u32) -> Result<VoxelType, StructureError> {
    match code.checked_sub(first) {
        Some(0) => Ok(VoxelType::U8),
        Some(1) => Ok(VoxelType::U16),
        Some(2) => Ok(VoxelType::F32),
        _ => Err(bad(path, format!("unknown voxel type code {code}"))),
    }
}

/// Whether the file at `path` starts with the 8 bytes `magic` (a file that cannot be read
/// starts with nothing).
pub fn has_magic(path: &Path, magic: &[u8; 8]) -> bool {
    use std::io::Read;
    let mut m = [0u8; 8];
    std::fs::File::open(path)
        .and_then(|mut f| f.read_exact(&mut m))
        .is_ok()
        && &m == magic
}

/// Why a sample spacing is unusable (`None`: finite and positive on every axis).
pub fn spacing_problem(spacing: [f32; 3]) -> Option<String> {
    (!spacing.iter().all(|s| s.is_finite() && *s > 0.0))
        .then(|| format!("spacing {spacing:?} is not positive and finite"))
}

/// Check a structure header's sample spacing: finite and positive on every axis.
pub fn check_spacing(path: &Path, spacing: [f32; 3]) -> Result<(), StructureError> {
    match spacing_problem(spacing) {
        None => Ok(()),
        Some(why) => Err(bad(path, why)),
    }
}

/// The check that a file holding `stored` voxels is opened as `T` (an error naming both).
pub fn check_voxel<T: crate::volume::Voxel>(
    path: &Path,
    stored: VoxelType,
) -> Result<(), StructureError> {
    if stored == T::TYPE {
        Ok(())
    } else {
        Err(bad(
            path,
            format!("holds {stored} voxels, opened as {}", T::TYPE),
        ))
    }
}

/// What the header of a `wald`, `grid` or `octree` file says of the volume it was built from:
/// the voxel type (code from 0), dims and spacing at bytes 12..52 of the header page, right
/// after the magic and version, and the placement block ([`Fields::seal_placed`]).
#[derive(Clone, Debug, PartialEq)]
pub struct VolumeFields {
    pub voxel: VoxelType,
    pub dims: [u64; 3],
    pub spacing: [f32; 3],
    /// The volume's file type and world placement (the header's placement block).
    pub meta: VolumeMeta,
}

impl VolumeFields {
    /// The fields of `volume`.
    pub fn of<T: crate::volume::Voxel>(volume: &crate::volume::Volume<T>) -> VolumeFields {
        VolumeFields {
            voxel: T::TYPE,
            dims: volume.dims().map(|d| d as u64),
            spacing: volume.spacing(),
            meta: volume.meta().clone(),
        }
    }

    /// Unplaced samples of `voxel`, spacing 1 (a layout before its volume is known).
    pub fn unit(voxel: VoxelType, dims: [u64; 3]) -> VolumeFields {
        VolumeFields {
            voxel,
            dims,
            spacing: [1.0; 3],
            meta: VolumeMeta::unplaced(FileType::of(voxel), [1.0; 3]),
        }
    }

    /// Append the voxel code, dims and spacing (bytes 12..52) to the magic and version.
    pub fn write<'f>(&self, f: &'f mut Fields) -> &'f mut Fields {
        assert_eq!(
            f.len(),
            12,
            "the volume's fields follow the magic and version"
        );
        f.u32(voxel_code(self.voxel, 0))
            .u64s(&self.dims)
            .f32s(&self.spacing)
    }

    /// Read and check them from the checked header page `page` of the file at `path`: a known
    /// voxel code, dims [`crate::volume::check_dims`] accepts, a spacing [`check_spacing`]
    /// accepts, a placement block [`read_placement`] accepts.
    pub fn read(path: &Path, page: &[u8]) -> Result<VolumeFields, StructureError> {
        let h = Head(page);
        let voxel = voxel_of(path, h.u32(12), 0)?;
        let dims = h.u64s::<3>(16);
        crate::volume::check_dims(dims, voxel).map_err(|e| bad(path, e.to_string()))?;
        let spacing = h.f32s::<3>(40);
        check_spacing(path, spacing)?;
        let meta = read_placement(path, page, voxel, spacing, dims.map(|d| d as usize))?;
        Ok(VolumeFields {
            voxel,
            dims,
            spacing,
            meta,
        })
    }
}

impl From<VolumeFields> for crate::catalog::FileHead {
    fn from(v: VolumeFields) -> Self {
        crate::catalog::FileHead {
            voxel: v.voxel,
            meta: v.meta,
        }
    }
}

/// Read the header page of a structure file and check what every structure file shares: the
/// file is at least `header_bytes` long, starts with `magic`, has format `version` (a u32 at
/// byte 8), and the CRC-32 of its first `crc_at` bytes equals the u32 stored at `crc_at`.
/// Returns the header bytes and the file's length. `kind` names the format in errors.
pub fn read_header_page(
    path: &Path,
    kind: &str,
    magic: &[u8; 8],
    version: u32,
    header_bytes: usize,
    crc_at: usize,
) -> Result<(Vec<u8>, u64), StructureError> {
    use std::io::Read;
    let io = |e: std::io::Error| StructureError::Io {
        path: path.to_path_buf(),
        source: e,
    };
    let mut f = std::fs::File::open(path).map_err(io)?;
    let len = f.metadata().map_err(io)?.len();
    let mut head = vec![0u8; header_bytes];
    f.read_exact(&mut head).map_err(|_| {
        bad(
            path,
            format!("file of {len} bytes is shorter than the {header_bytes}-byte header"),
        )
    })?;
    if &head[..8] != magic {
        return Err(bad(path, format!("not a {kind} file (wrong magic bytes)")));
    }
    let h = Head(&head);
    if h.u32(8) != version {
        return Err(bad(
            path,
            format!(
                "{kind} format version {}, this build reads {version}",
                h.u32(8)
            ),
        ));
    }
    if crc32fast::hash(&head[..crc_at]) != h.u32(crc_at) {
        return Err(bad(
            path,
            "header checksum mismatch: the header is corrupted",
        ));
    }
    Ok((head, len))
}

/// Write `data` to `path` atomically: to a temporary name in the same folder, then renamed, so
/// an interrupted write never leaves a partial file under the final name.
pub fn write_atomically(
    path: &Path,
    write: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> std::io::Result<()>,
) -> Result<(), VolumeError> {
    let tmp = temp_name(path);
    let result = (|| {
        let file = std::fs::File::create(&tmp)?;
        let mut w = std::io::BufWriter::with_capacity(1 << 20, file);
        write(&mut w)?;
        let file = w.into_inner().map_err(|e| e.into_error())?;
        file.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(VolumeError::io(path, e));
    }
    Ok(())
}

/// Remove the temporary files of `path` (see [`temp_name`]) left by writers that no longer
/// run (a build killed part way cannot remove its own), and return their names. A temporary
/// file of a process still alive (`/proc/PID` exists) is left alone, and so is every one where
/// there is no `/proc` to ask.
pub fn remove_stale_temps(path: &Path) -> Vec<PathBuf> {
    let Some(name) = path.file_name().map(|n| n.to_string_lossy().into_owned()) else {
        return Vec::new();
    };
    // Without /proc (not Linux) nobody can tell a dead writer from a live one: keep all.
    if !Path::new("/proc/self").exists() {
        return Vec::new();
    }
    let prefix = format!("{name}.tmp-");
    let dir = match path.parent().filter(|p| !p.as_os_str().is_empty()) {
        Some(d) => d.to_path_buf(),
        None => PathBuf::from("."),
    };
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return Vec::new();
    };
    let mut removed = Vec::new();
    for e in entries.flatten() {
        let file = e.file_name().to_string_lossy().into_owned();
        let Some(pid) = file
            .strip_prefix(&prefix)
            .and_then(|p| p.parse::<u32>().ok())
        else {
            continue;
        };
        let alive = pid == std::process::id() || Path::new(&format!("/proc/{pid}")).exists();
        if !alive && std::fs::remove_file(e.path()).is_ok() {
            removed.push(e.path());
        }
    }
    removed
}

/// The temporary name a file is written under before it is renamed to `path`.
pub fn temp_name(path: &Path) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(format!(".tmp-{}", std::process::id()));
    path.with_file_name(name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sealed_header_reads_back_and_a_changed_byte_fails_its_crc() {
        let mut f = Fields::new(b"ISOTEST\0", 7);
        f.u32(voxel_code(VoxelType::U16, 0))
            .u64s(&[5, 6, 7])
            .f32s(&[1.0, 2.0, 0.5])
            .u8(9);
        let crc_at = f.len();
        let bytes = f.seal(crc_at, 128);
        assert_eq!(bytes.len(), 128);
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("h");
        std::fs::write(&p, &bytes).unwrap();
        let (head, len) = read_header_page(&p, "test", b"ISOTEST\0", 7, 128, crc_at).unwrap();
        assert_eq!(len, 128);
        let h = Head(&head);
        assert_eq!(voxel_of(&p, h.u32(12), 0).unwrap(), VoxelType::U16);
        assert_eq!(h.u64s::<3>(16), [5, 6, 7]);
        assert_eq!(h.f32s::<3>(40), [1.0, 2.0, 0.5]);
        assert_eq!(h.u8(52), 9);
        let e = read_header_page(&p, "test", b"ISOTEST\0", 8, 128, crc_at).unwrap_err();
        assert!(e.to_string().contains("version 7"), "{e}");
        let mut broken = bytes.clone();
        broken[20] ^= 1;
        std::fs::write(&p, &broken).unwrap();
        let e = read_header_page(&p, "test", b"ISOTEST\0", 7, 128, crc_at).unwrap_err();
        assert!(e.to_string().contains("checksum"), "{e}");
        let e = read_header_page(&p, "other", b"ISOOTHR\0", 7, 128, crc_at).unwrap_err();
        assert!(e.to_string().contains("not a other file"), "{e}");
        assert!(voxel_of(&p, 0, 1).is_err() && voxel_of(&p, 3, 0).is_err());
        assert_eq!(voxel_of(&p, 3, 1).unwrap(), VoxelType::F32);
        assert!(check_spacing(&p, [1.0, 0.0, 1.0]).is_err());
        assert!(check_spacing(&p, [1.0, f32::NAN, 1.0]).is_err());
        assert!(check_spacing(&p, [1.0, 2.0, 3.0]).is_ok());
    }

    const DIMS: [usize; 3] = [4, 5, 6];

    fn placed_ct() -> VolumeMeta {
        VolumeMeta {
            file_type: FileType::I16,
            origin: [-100.0, 50.5, 20.0],
            directions: [[0.0, -0.5, 0.0], [0.5, 0.0, 0.0], [0.0, 0.0, 2.0]],
            placed: true,
            part: None,
        }
    }

    #[test]
    fn the_placement_block_reads_back_after_the_crc_and_inside_the_fields() {
        let p = Path::new("t");
        let meta = placed_ct();
        let spacing = [0.5, 0.5, 2.0];
        // After the CRC, in the padding (wald, grid, octree).
        let mut f = Fields::new(b"ISOTEST\0", 1);
        f.u32(7);
        let short = f.seal_placed(16, 4096, &meta);
        assert_eq!(short.len(), 4096);
        assert_eq!(Head(&short).u32(16), crc32fast::hash(&short[..16]));
        // Inside the fields the CRC covers (treelet: its CRC ends the page).
        let mut f = Fields::new(b"ISOTEST\0", 1);
        f.zeros(4092 - 12);
        let long = f.seal_placed(4092, 4096, &meta);
        assert_eq!(Head(&long).u32(4092), crc32fast::hash(&long[..4092]));
        for page in [&short, &long] {
            assert_eq!(
                read_placement(p, page, VoxelType::U16, spacing, DIMS).unwrap(),
                meta
            );
            // Another voxel type does not fit it.
            let e = read_placement(p, page, VoxelType::U8, spacing, DIMS).unwrap_err();
            assert!(e.to_string().contains("not stored as u8"), "{e}");
            // Any changed byte of the block is caught by its CRC.
            for at in [
                PLACEMENT_AT,
                PLACEMENT_AT + 8,
                PLACEMENT_AT + 40,
                PLACEMENT_AT + 111,
            ] {
                let mut broken = page.clone();
                broken[at] ^= 0x10;
                let e = read_placement(p, &broken, VoxelType::U16, spacing, DIMS).unwrap_err();
                assert!(e.to_string().contains("placement"), "{e}");
            }
        }
        // A header of an earlier build: zeros there, the voxel type's own unplaced meta.
        let old = vec![0u8; 4096];
        let m = read_placement(p, &old, VoxelType::F32, [2.0; 3], DIMS).unwrap();
        assert_eq!(m, VolumeMeta::unplaced(FileType::F32, [2.0; 3]));
        assert!(read_placement(p, &old[..100], VoxelType::F32, [2.0; 3], DIMS).is_err());
    }

    #[test]
    fn a_placement_reads_back_as_the_volume_had_it_singular_or_scaled_axes_too() {
        let p = Path::new("t");
        for odd in [
            // Singular axes (a NIfTI sform of zeros with sform_code > 0 reads like this).
            VolumeMeta {
                directions: [[0.5, 0.5, 0.0], [0.5, 0.5, 0.0], [0.0, 0.0, 2.0]],
                ..placed_ct()
            },
            // Axes scaled unlike the spacing (an sform that disagrees with pixdim).
            VolumeMeta {
                directions: [[0.7, 0.0, 0.0], [0.0, 0.7, 0.0], [0.0, 0.0, 2.5]],
                ..placed_ct()
            },
        ] {
            let mut f = Fields::new(b"ISOTEST\0", 1);
            f.u32(7);
            let page = f.seal_placed(16, 4096, &odd);
            let got = read_placement(p, &page, VoxelType::U16, [0.5, 0.5, 2.0], DIMS).unwrap();
            assert_eq!(got, odd);
        }
    }

    #[test]
    fn a_part_block_reads_back_and_is_checked_against_the_structures_dims() {
        let p = Path::new("t");
        let part = PartOf::new(1, 3, [4, 5, 20]).unwrap();
        let dims = part.part_dims();
        let meta = VolumeMeta {
            part: Some(part),
            ..placed_ct()
        };
        for (crc_at, fields) in [(16, 16), (4092, 4092)] {
            let mut f = Fields::new(b"ISOTEST\0", 1);
            f.zeros(fields - 12);
            let page = f.seal_placed(crc_at, 4096, &meta);
            let got = read_placement(p, &page, VoxelType::U16, [0.5, 0.5, 2.0], dims).unwrap();
            assert_eq!(got, meta);
            // A structure of other dims than the part's is refused.
            let e =
                read_placement(p, &page, VoxelType::U16, [0.5, 0.5, 2.0], [4, 5, 6]).unwrap_err();
            assert!(e.to_string().contains("part 1/3"), "{e}");
            // Any changed byte of the block is caught.
            for at in [PART_AT, PART_AT + 9, PART_AT + 20, PART_AT + 63] {
                let mut broken = page.clone();
                broken[at] ^= 0x04;
                let e =
                    read_placement(p, &broken, VoxelType::U16, [0.5, 0.5, 2.0], dims).unwrap_err();
                assert!(e.to_string().contains("part block"), "{e}");
            }
        }
    }
}
