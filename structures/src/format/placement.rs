//! The part and placement blocks of a structure file's header page: which part of a bigger
//! volume the samples are, and what the volume was in its own file (sample type, origin, axes).

use std::path::Path;

use super::{bad, Head};
use crate::accel::StructureError;
use crate::part::PartOf;
use crate::volume::{FileType, VolumeMeta, VoxelType};

/// Where the part block starts in a structure file's header page: right before the
/// placement block.
pub const PART_AT: usize = PLACEMENT_AT - PART_BYTES;
/// Bytes of the part block: magic (8), part number (u32), parts (u32), the whole volume's
/// samples per axis (3 u32), reserved zeros, CRC-32 of what precedes it (4).
pub const PART_BYTES: usize = 64;
const PART_MAGIC: &[u8; 8] = b"ISOPART\0";

pub(super) fn part_block(part: Option<&PartOf>) -> [u8; PART_BYTES] {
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

pub(super) fn placement_block(meta: &VolumeMeta) -> [u8; PLACEMENT_BYTES] {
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

/// The placement a checked header page holds (see [`Fields::seal_placed`](super::Fields::seal_placed)) for a structure of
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
