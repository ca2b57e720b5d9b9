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
use crate::volume::{FileType, VolumeMeta, VoxelType};

mod atomic;
mod placement;

pub use atomic::{remove_stale_temps, temp_name, write_atomically};
use placement::{part_block, placement_block};
pub use placement::{read_placement, PART_AT, PART_BYTES, PLACEMENT_AT, PLACEMENT_BYTES};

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

#[cfg(test)]
mod tests;
