//! The `grid` file: its header, where its parts go, and what a build of it takes.

use super::*;
use crate::format::{read_header_page, Fields, Head, VolumeFields};

/// The header of a `grid` file.
#[derive(Clone, Debug, PartialEq)]
pub struct Header {
    pub volume: VolumeFields,
    pub depth: u32,
    pub l1: u32,
    pub l2: u32,
    pub macro_offset: u64,
    pub macro_bytes: u64,
    pub bricks_offset: u64,
    pub bricks: u64,
    pub file_len: u64,
    /// CRC-32 of the macrocell hierarchy (checked when it is read, at open).
    pub macro_crc: u32,
    /// Where the brick checksum table (a u32 CRC-32 per brick) starts: after the bricks.
    pub crc_offset: u64,
    /// CRC-32 of the brick checksum table.
    pub crc_table_crc: u32,
}

pub(super) const CRC_AT: usize = 8 + 4 + 4 + 24 + 12 + 12 + 40 + 4 + 8 + 4;

pub(super) fn header_bytes(h: &Header) -> Vec<u8> {
    let mut f = Fields::new(MAGIC, VERSION);
    h.volume
        .write(&mut f)
        .u32s(&[h.depth, h.l1, h.l2])
        .u64s(&[
            h.macro_offset,
            h.macro_bytes,
            h.bricks_offset,
            h.bricks,
            h.file_len,
        ])
        .u32(h.macro_crc)
        .u64(h.crc_offset)
        .u32(h.crc_table_crc);
    f.seal_placed(CRC_AT, HEADER_BYTES, &h.volume.meta)
}

/// Where the parts of a grid file go.
pub(super) struct FileLayout {
    pub(super) shape: Shape,
    pub(super) tables: Tables,
    pub(super) brick_bytes: u64,
    pub(super) macro_bytes: u64,
    pub(super) bricks_offset: u64,
    pub(super) nbricks: u64,
    pub(super) crc_offset: u64,
    pub(super) file_len: u64,
}

pub(super) fn file_layout(
    dims: [u64; 3],
    voxel: VoxelType,
    params: GridParams,
) -> Result<FileLayout, StructureError> {
    crate::volume::check_dims(dims, voxel)?;
    let shape = Shape::new(dims.map(|n| n - 1), params.depth)?;
    check_bricking(params.l1, params.l2)?;
    let tables = Tables::new(
        dims.map(|d| d as usize),
        params.l1 as usize,
        params.l2 as usize,
    );
    let size = voxel.size() as u64;
    let brick_bytes = tables.brick_samples() as u64 * size;
    let macro_bytes: u64 = (0..shape.depth as usize - 1)
        .map(|k| shape.level_len(k) as u64 * 2 * size)
        .sum();
    let bricks_offset = (HEADER_BYTES as u64 + macro_bytes).div_ceil(brick_bytes) * brick_bytes;
    let nbricks = tables.brick_count();
    let crc_offset = bricks_offset + nbricks * brick_bytes;
    Ok(FileLayout {
        shape,
        tables,
        brick_bytes,
        macro_bytes,
        bricks_offset,
        nbricks,
        crc_offset,
        file_len: crc_offset + 4 * nbricks,
    })
}

/// What building a grid file takes, before building it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Plan {
    /// Bytes of the file.
    pub file_len: u64,
    /// Bytes the build holds in memory: the macrocell levels twice (as built and encoded), the
    /// brick checksums and the index tables (the volume's mapping not counted).
    pub memory: u64,
}

/// The [`Plan`] of a `dims` volume of `voxel` samples built with `params`.
pub fn plan(dims: [u64; 3], voxel: VoxelType, params: GridParams) -> Result<Plan, StructureError> {
    let l = file_layout(dims, voxel, params)?;
    let tables: u64 = dims.iter().map(|&d| d * 8).sum();
    Ok(Plan {
        file_len: l.file_len,
        memory: 2 * l.macro_bytes + 4 * l.nbricks + tables + l.brick_bytes,
    })
}

/// Whether `path` starts with the `grid` magic.
pub fn is_grid_file(path: &Path) -> bool {
    crate::format::has_magic(path, MAGIC)
}

/// Read and check a `grid` file's header (and nothing else).
pub fn read_header(path: &Path) -> Result<Header, StructureError> {
    let (head, actual) = read_header_page(path, "grid", MAGIC, VERSION, HEADER_BYTES, CRC_AT)?;
    let f = Head(&head);
    let h = Header {
        volume: VolumeFields::read(path, &head)?,
        depth: f.u32(52),
        l1: f.u32(56),
        l2: f.u32(60),
        macro_offset: f.u64(64),
        macro_bytes: f.u64(72),
        bricks_offset: f.u64(80),
        bricks: f.u64(88),
        file_len: f.u64(96),
        macro_crc: f.u32(104),
        crc_offset: f.u64(108),
        crc_table_crc: f.u32(116),
    };
    check_bricking(h.l1, h.l2).map_err(|e| bad(path, e.to_string()))?;
    let (voxel, dims) = (h.volume.voxel, h.volume.dims);
    if h.file_len != actual {
        return Err(bad(
            path,
            format!(
                "file is {actual} bytes, its header says {} (truncated?)",
                h.file_len
            ),
        ));
    }
    let shape = Shape::new(dims.map(|d| d - 1), h.depth).map_err(|e| bad(path, e.to_string()))?;
    let size = voxel.size() as u64;
    // Sizes from the dims alone (bounded by `check_dims`, so no overflow in u128), checked
    // against the header and the file's length before anything is allocated from them.
    let edge = (h.l1 * h.l2) as u64;
    let bricks: u128 = dims.iter().map(|&d| d.div_ceil(edge) as u128).product();
    let brick_bytes = (edge * edge * edge * size) as u128;
    let macro_bytes: u128 = (0..shape.depth as usize - 1)
        .map(|k| shape.blocks[k].iter().map(|&b| b as u128).product::<u128>() * 2 * size as u128)
        .sum();
    let w = |v: u64| v as u128;
    let checks = [
        ("macrocell offset", h.macro_offset == HEADER_BYTES as u64),
        ("macrocell bytes", w(h.macro_bytes) == macro_bytes),
        (
            "bricks offset",
            w(h.bricks_offset) % brick_bytes == 0
                && w(h.bricks_offset) >= w(h.macro_offset) + w(h.macro_bytes)
                && w(h.bricks_offset) < w(h.macro_offset) + w(h.macro_bytes) + brick_bytes,
        ),
        ("brick count", w(h.bricks) == bricks),
        (
            "checksum table offset",
            w(h.crc_offset) == w(h.bricks_offset) + bricks * brick_bytes,
        ),
        ("file length", w(h.file_len) == w(h.crc_offset) + 4 * bricks),
    ];
    if let Some((field, _)) = checks.iter().find(|(_, ok)| !ok) {
        return Err(bad(
            path,
            format!("header fields are inconsistent with the volume's shape ({field})"),
        ));
    }
    Ok(h)
}
