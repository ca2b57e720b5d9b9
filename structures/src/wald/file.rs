//! The `wald` file: header, kd-tree node ranges in depth-first order, brick table, bricks.
//!
//! ```text
//! page 0            header (HEADER_BYTES, CRC-32 over everything before the checksum)
//! nodes_offset      [min, max] of every inner node in depth-first pre-order (page-aligned)
//! table_offset      per brick: u64 offset, u32 lo[3] (first sample), u32 size[3] (samples)
//! bricks_offset     bricks one after another (aligned to the voxel size); samples x fastest
//! crc_offset        CRC-32 (u32) of every page from nodes_offset to crc_offset (page-aligned);
//!                   the table's own CRC-32 is in the header
//! ```
//! The brick table's pages are checked when the file is opened, node and brick pages by the
//! loader as they are read ([`crate::ooc::PageCrcs`]): a corrupted page is never used, the
//! ray stays missing and [`crate::ooc::Loader::error`] names the page (version 2; version 1
//! had no page checksums).
//! All numbers little-endian. A brick is the samples of the cells of one kd-tree node at the
//! brick level (the shallowest level whose nodes' samples fit in one page), so a leaf's cells
//! always lie in one brick; a brick may straddle two pages, so a cell access asks the MMU for
//! the one or two pages its eight corners lie on, and a normal's sample for its own page.
//! (Padding each brick to its own page, tried first, made the file 2.27× the raw volume for
//! `rm` 512³, against 1.53× now; starting a brick on the next page only when it does not fit
//! the rest of the current one comes to the same, since bricks average 2 587 bytes. See the
//! module docs of [`crate::wald`].)

use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use crate::accel::StructureError;
use crate::format::{bad, read_header_page, write_atomically, Fields, Head, VolumeFields};
use crate::kdtree::{build_ranges, heap_index, Schedule};
use crate::ooc::PageCrcs;
use crate::volume::{Volume, Voxel, VoxelType};

/// First bytes of a `wald` file.
pub const MAGIC: &[u8; 8] = b"ISOWALD\0";
/// Format version.
pub const VERSION: u32 = 2;
/// Page size of the layout and of the MMU.
pub const PAGE: usize = 4096;
/// Bytes of the header region (one page).
pub const HEADER_BYTES: usize = PAGE;
/// Bytes of one brick-table entry.
pub const TABLE_ENTRY: usize = 8 + 12 + 12;

/// One brick: where it is and which samples it holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Brick {
    /// Byte offset in the file (0 for an empty brick).
    pub offset: u64,
    /// First sample (inclusive) per axis.
    pub lo: [u32; 3],
    /// Samples per axis (0 for an empty brick).
    pub size: [u32; 3],
}

/// The header of a `wald` file.
#[derive(Clone, Debug, PartialEq)]
pub struct Header {
    pub volume: VolumeFields,
    pub leaf_cells: u32,
    pub levels: u32,
    pub brick_level: u32,
    pub nodes_offset: u64,
    pub nodes_bytes: u64,
    pub table_offset: u64,
    pub bricks: u64,
    pub bricks_offset: u64,
    pub bricks_bytes: u64,
    /// Where the page checksum table starts (the end of the bricks).
    pub crc_offset: u64,
    /// CRC-32 of the page checksum table.
    pub crc_table_crc: u32,
    pub file_len: u64,
}

impl Header {
    /// Pages covered by the checksum table: the nodes, the brick table and the bricks.
    pub fn checked_pages(&self) -> std::ops::Range<usize> {
        (self.nodes_offset / PAGE as u64) as usize..(self.crc_offset / PAGE as u64) as usize
    }
}

/// Where the header's CRC-32 is stored (it covers the bytes before it).
const CRC_AT: usize = 8 + 4 + 4 + 24 + 12 + 16 + 64 + 4;

fn round_up(v: u64, to: u64) -> u64 {
    v.div_ceil(to) * to
}

/// The shallowest level whose nodes' samples fit in one page.
pub fn brick_level(schedule: &Schedule, voxel: VoxelType) -> u32 {
    let cells = schedule.cells();
    for l in 0..=schedule.levels() {
        let d = schedule.depths_at(l);
        let samples: u64 = (0..3)
            .map(|a| cells[a].div_ceil(1u64 << d[a]) + 1)
            .product();
        if samples * voxel.size() as u64 <= PAGE as u64 {
            return l as u32;
        }
    }
    schedule.levels() as u32
}

/// The brick of each node at the brick level, one after another from `start`.
fn layout_bricks(
    schedule: &Schedule,
    level: u32,
    voxel: VoxelType,
    start: u64,
) -> (Vec<Brick>, u64) {
    let n = 1u64 << level;
    let mut bricks = Vec::with_capacity(n as usize);
    let mut at = start;
    for b in 0..n {
        let (lo, hi) = schedule.node_cells(level as usize, b);
        if (0..3).any(|a| lo[a] >= hi[a]) {
            bricks.push(Brick::default());
            continue;
        }
        let size: [u32; 3] = std::array::from_fn(|a| (hi[a] - lo[a] + 1) as u32);
        let bytes = size.iter().map(|&s| s as u64).product::<u64>() * voxel.size() as u64;
        at = round_up(at, voxel.size() as u64);
        bricks.push(Brick {
            offset: at,
            lo: lo.map(|v| v as u32),
            size,
        });
        at += bytes;
    }
    (bricks, at)
}

fn header_bytes(h: &Header) -> Vec<u8> {
    let mut f = Fields::new(MAGIC, VERSION);
    h.volume
        .write(&mut f)
        .u32s(&[h.leaf_cells, h.levels, h.brick_level, PAGE as u32])
        .u64s(&[
            h.nodes_offset,
            h.nodes_bytes,
            h.table_offset,
            h.bricks,
            h.bricks_offset,
            h.bricks_bytes,
            h.file_len,
            h.crc_offset,
        ])
        .u32(h.crc_table_crc);
    f.seal_placed(CRC_AT, HEADER_BYTES, &h.volume.meta)
}

/// The CRC-32 of every page from `start` on, of bytes written in order.
struct PageSums {
    start: u64,
    at: u64,
    hasher: crc32fast::Hasher,
    table: Vec<u8>,
}

impl PageSums {
    fn new(start: u64) -> PageSums {
        PageSums {
            start,
            at: 0,
            hasher: crc32fast::Hasher::new(),
            table: Vec::new(),
        }
    }
    /// Bytes written from `at` (the writer's position) on.
    fn add(&mut self, mut at: u64, mut bytes: &[u8]) {
        while !bytes.is_empty() {
            if at < self.start {
                let skip = ((self.start - at) as usize).min(bytes.len());
                at += skip as u64;
                bytes = &bytes[skip..];
                continue;
            }
            let room = PAGE - (self.at % PAGE as u64) as usize;
            let n = room.min(bytes.len());
            self.hasher.update(&bytes[..n]);
            self.at += n as u64;
            at += n as u64;
            bytes = &bytes[n..];
            if self.at.is_multiple_of(PAGE as u64) {
                let h = std::mem::take(&mut self.hasher).finalize();
                self.table.extend_from_slice(&h.to_le_bytes());
            }
        }
    }
    /// The table (the body ends on a page boundary).
    fn finish(self) -> Vec<u8> {
        debug_assert_eq!(self.at % PAGE as u64, 0, "the body ends on a page boundary");
        self.table
    }
}

/// A writer that knows its position, for padding to offsets, and sums its pages.
struct Counting<'a, W: Write> {
    w: &'a mut W,
    written: u64,
    sums: &'a mut PageSums,
}

impl<W: Write> Counting<'_, W> {
    fn put(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        self.sums.add(self.written, bytes);
        self.written += bytes.len() as u64;
        self.w.write_all(bytes)
    }
    fn pad_to(&mut self, offset: u64) -> std::io::Result<()> {
        debug_assert!(offset >= self.written, "layout goes backwards");
        let zeros = vec![0u8; (offset - self.written) as usize];
        self.put(&zeros)
    }
}

/// The schedule, bricks and header (spacing 1, no checksum yet) of a `wald` file.
struct Layout {
    schedule: Schedule,
    bricks: Vec<Brick>,
    header: Header,
}

fn layout(dims: [u64; 3], voxel: VoxelType, leaf_cells: u32) -> Result<Layout, StructureError> {
    crate::volume::check_dims(dims, voxel)?;
    let cells = dims.map(|d| d as usize - 1);
    let schedule = Schedule::new(cells, leaf_cells)?;
    let levels = schedule.levels() as u32;
    let blevel = brick_level(&schedule, voxel);
    let size = voxel.size() as u64;
    let nodes_offset = HEADER_BYTES as u64;
    let nodes_bytes = schedule.inner_nodes() as u64 * 2 * size;
    let table_offset = round_up(nodes_offset + nodes_bytes, PAGE as u64);
    let nbricks = 1u64 << blevel;
    let bricks_offset = round_up(table_offset + nbricks * TABLE_ENTRY as u64, PAGE as u64);
    let (bricks, end) = layout_bricks(&schedule, blevel, voxel, bricks_offset);
    let crc_offset = round_up(end, PAGE as u64);
    let checked_pages = (crc_offset - nodes_offset) / PAGE as u64;
    let header = Header {
        volume: VolumeFields::unit(voxel, dims),
        leaf_cells,
        levels,
        brick_level: blevel,
        nodes_offset,
        nodes_bytes,
        table_offset,
        bricks: nbricks,
        bricks_offset,
        bricks_bytes: crc_offset - bricks_offset,
        crc_offset,
        crc_table_crc: 0,
        file_len: crc_offset + 4 * checked_pages,
    };
    Ok(Layout {
        schedule,
        bricks,
        header,
    })
}

/// What building a `wald` file of a volume takes, before building it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Plan {
    /// Bytes of the file.
    pub file_len: u64,
    /// Bytes the build holds in memory: every inner node's range (computed before the file is
    /// written in depth-first order), the brick table, and the page checksums (the volume's
    /// mapping not counted).
    pub memory: u64,
}

/// The [`Plan`] of a `dims` volume of `voxel` samples with leaves of `leaf_cells`³ cells.
pub fn plan(dims: [u64; 3], voxel: VoxelType, leaf_cells: u32) -> Result<Plan, StructureError> {
    let l = layout(dims, voxel, leaf_cells)?;
    let h = &l.header;
    let pages = (h.crc_offset - h.nodes_offset) / PAGE as u64;
    Ok(Plan {
        file_len: h.file_len,
        memory: h.nodes_bytes
            + l.bricks.len() as u64 * std::mem::size_of::<Brick>() as u64
            + 4 * pages,
    })
}

/// What [`build`] wrote.
#[derive(Clone, Debug)]
pub struct BuildReport {
    pub header: Header,
    pub seconds: f64,
}

/// Write the `wald` file of `volume` to `path` (temporary name, then renamed), reporting each
/// stage's progress to `progress` ([`Progress::none`](crate::progress::Progress::none) for none).
pub fn build<T: Voxel>(
    volume: &Volume<T>,
    leaf_cells: u32,
    path: &Path,
    progress: &crate::progress::Progress,
) -> Result<BuildReport, StructureError> {
    let start = std::time::Instant::now();
    let Layout {
        schedule,
        bricks,
        mut header,
    } = layout(volume.dims().map(|d| d as u64), T::TYPE, leaf_cells)?;
    header.volume = VolumeFields::of(volume);
    let ranges = progress.whole("wald: node ranges", || build_ranges(volume, &schedule));
    let (levels, size) = (header.levels, T::TYPE.size() as u64);
    let (nodes_offset, table_offset) = (header.nodes_offset, header.table_offset);
    let (bricks_offset, crc_offset) = (header.bricks_offset, header.crc_offset);
    // The body is written first; the page checksums, computed as it goes, follow it, and the
    // header (which holds the table's checksum) is written last, at the start.
    write_atomically(path, |w| {
        use std::io::{Seek, SeekFrom};
        let mut pages = PageSums::new(nodes_offset);
        let mut out = Counting {
            w: &mut *w,
            written: 0,
            sums: &mut pages,
        };
        out.put(&vec![0u8; HEADER_BYTES])?;
        // Node ranges in depth-first pre-order.
        let mut buf = Vec::with_capacity(1 << 16);
        let mut elem = vec![0u8; size as usize];
        let mut stack: Vec<(u32, u64)> = Vec::with_capacity(levels as usize + 1);
        if levels > 0 {
            stack.push((0, 0));
        }
        while let Some((l, i)) = stack.pop() {
            let [mn, mx] = ranges[heap_index(l, i)];
            for v in [mn, mx] {
                v.write_le(&mut elem);
                buf.extend_from_slice(&elem);
            }
            if buf.len() >= 1 << 16 {
                out.put(&buf)?;
                buf.clear();
            }
            if l + 1 < levels {
                stack.push((l + 1, 2 * i + 1));
                stack.push((l + 1, 2 * i));
            }
        }
        out.put(&buf)?;
        buf.clear();
        out.pad_to(table_offset)?;
        for b in &bricks {
            buf.extend_from_slice(&b.offset.to_le_bytes());
            for v in b.lo.iter().chain(&b.size) {
                buf.extend_from_slice(&v.to_le_bytes());
            }
        }
        out.put(&buf)?;
        buf.clear();
        out.pad_to(bricks_offset)?;
        let data = volume.data();
        let [nx, ny, _] = volume.dims();
        let step = progress.step("wald: bricks", bricks.len() as u64);
        for b in bricks.iter() {
            step.inc(1);
            if b.size[0] == 0 {
                continue;
            }
            out.pad_to(b.offset)?;
            for k in 0..b.size[2] as usize {
                for j in 0..b.size[1] as usize {
                    let row = ((b.lo[2] as usize + k) * ny + b.lo[1] as usize + j) * nx
                        + b.lo[0] as usize;
                    for &v in &data[row..row + b.size[0] as usize] {
                        v.write_le(&mut elem);
                        buf.extend_from_slice(&elem);
                    }
                }
            }
            out.put(&buf)?;
            buf.clear();
        }
        out.pad_to(crc_offset)?;
        let table = pages.finish();
        header.crc_table_crc = crc32fast::hash(&table);
        w.write_all(&table)?;
        w.seek(SeekFrom::Start(0))?;
        w.write_all(&header_bytes(&header))?;
        w.seek(SeekFrom::End(0))?;
        Ok(())
    })?;
    Ok(BuildReport {
        header,
        seconds: start.elapsed().as_secs_f64(),
    })
}

/// Whether `path` starts with the `wald` magic.
pub fn is_wald_file(path: &Path) -> bool {
    crate::format::has_magic(path, MAGIC)
}

/// Read and check the header, the page checksum table and the brick table of a `wald` file.
pub fn read_meta(path: &Path) -> Result<(Header, Vec<Brick>, PageCrcs), StructureError> {
    let io = |e: std::io::Error| StructureError::Io {
        path: PathBuf::from(path),
        source: e,
    };
    let (head, actual_len) = read_header_page(path, "wald", MAGIC, VERSION, HEADER_BYTES, CRC_AT)?;
    let mut f = std::fs::File::open(path).map_err(io)?;
    let h = Head(&head);
    let [leaf_cells, levels, blevel, page] = h.u32s::<4>(52);
    if page as usize != PAGE {
        return Err(bad(path, format!("page size {page}, expected {PAGE}")));
    }
    let volume = VolumeFields::read(path, &head)?;
    let (voxel, dims) = (volume.voxel, volume.dims);
    let v = h.u64s::<8>(68);
    let header = Header {
        volume,
        leaf_cells,
        levels,
        brick_level: blevel,
        nodes_offset: v[0],
        nodes_bytes: v[1],
        table_offset: v[2],
        bricks: v[3],
        bricks_offset: v[4],
        bricks_bytes: v[5],
        file_len: v[6],
        crc_offset: v[7],
        crc_table_crc: h.u32(132),
    };
    if header.file_len != actual_len {
        return Err(bad(
            path,
            format!(
                "file is {actual_len} bytes, its header says {} (truncated?)",
                header.file_len
            ),
        ));
    }
    let cells = dims.map(|d| (d - 1) as usize);
    let schedule = Schedule::new(cells, leaf_cells).map_err(|e| bad(path, e.to_string()))?;
    let size = voxel.size() as u64;
    let expect_bricks = brick_level(&schedule, voxel);
    // In u128, so that no field can overflow the arithmetic; every offset lies in the file.
    let w = |v: u64| v as u128;
    let h = &header;
    let checks = [
        ("levels", levels as usize == schedule.levels()),
        ("brick level", blevel == expect_bricks),
        ("nodes offset", h.nodes_offset == HEADER_BYTES as u64),
        (
            "nodes bytes",
            w(h.nodes_bytes) == w(schedule.inner_nodes() as u64) * 2 * w(size),
        ),
        (
            "brick table offset",
            w(h.table_offset) >= w(h.nodes_offset) + w(h.nodes_bytes)
                && h.table_offset.is_multiple_of(PAGE as u64),
        ),
        ("brick count", h.bricks == 1u64 << blevel.min(63)),
        (
            "bricks offset",
            w(h.bricks_offset) >= w(h.table_offset) + w(h.bricks) * TABLE_ENTRY as u128
                && h.bricks_offset.is_multiple_of(PAGE as u64),
        ),
        (
            "bricks bytes or checksum table offset",
            w(h.bricks_offset) + w(h.bricks_bytes) == w(h.crc_offset)
                && h.crc_offset.is_multiple_of(PAGE as u64),
        ),
        (
            "file length",
            w(h.crc_offset) + 4 * (w(h.crc_offset) - w(h.nodes_offset)) / PAGE as u128
                == w(h.file_len),
        ),
    ];
    if let Some((field, _)) = checks.iter().find(|(_, ok)| !ok) {
        return Err(bad(
            path,
            format!("header fields are inconsistent with the volume's kd-tree ({field})"),
        ));
    }
    let crcs = read_page_crcs(path, &header)?;
    // The brick table's pages, checked against their checksums.
    let table_pages = (header.table_offset as usize / PAGE)
        ..(header.table_offset as usize + header.bricks as usize * TABLE_ENTRY).div_ceil(PAGE);
    let mut table = vec![0u8; table_pages.len() * PAGE];
    std::io::Seek::seek(&mut f, std::io::SeekFrom::Start(header.table_offset)).map_err(io)?;
    f.read_exact(&mut table).map_err(io)?;
    for (n, page) in table.chunks_exact(PAGE).enumerate() {
        if !crcs.matches(table_pages.start + n, page) {
            return Err(bad(
                path,
                format!(
                    "page {} of the brick table fails its checksum: the file is corrupted",
                    table_pages.start + n
                ),
            ));
        }
    }
    table.truncate(header.bricks as usize * TABLE_ENTRY);
    let mut bricks = Vec::with_capacity(header.bricks as usize);
    for (b, e) in table.chunks_exact(TABLE_ENTRY).enumerate() {
        let offset = u64::from_le_bytes(e[0..8].try_into().unwrap());
        let w = |o: usize| u32::from_le_bytes(e[o..o + 4].try_into().unwrap());
        let brick = Brick {
            offset,
            lo: [w(8), w(12), w(16)],
            size: [w(20), w(24), w(28)],
        };
        // The brick must be the node's box and lie in the brick region (in u128: the sizes
        // of a corrupted entry may overflow u64).
        let (lo, hi) = schedule.node_cells(blevel as usize, b as u64);
        let empty = (0..3).any(|a| lo[a] >= hi[a]);
        let bytes = brick.size.iter().map(|&s| s as u128).product::<u128>() * size as u128;
        let good = if empty {
            brick == Brick::default()
        } else {
            (0..3).all(|a| brick.lo[a] as u64 == lo[a] && brick.size[a] as u64 == hi[a] - lo[a] + 1)
                && offset >= header.bricks_offset
                && offset as u128 + bytes <= header.crc_offset as u128
                && offset.is_multiple_of(size)
        };
        if !good {
            return Err(bad(
                path,
                format!("brick {b} of the brick table is corrupted"),
            ));
        }
        bricks.push(brick);
    }
    Ok((header, bricks, crcs))
}

/// Read the page checksum table of a checked header and verify it against its checksum.
fn read_page_crcs(path: &Path, h: &Header) -> Result<PageCrcs, StructureError> {
    let pages = h.checked_pages();
    let table = crate::catalog::read_bytes(path, h.crc_offset, pages.len() as u64 * 4)?;
    if crc32fast::hash(&table) != h.crc_table_crc {
        return Err(bad(path, "page checksum table is corrupted"));
    }
    Ok(PageCrcs::from_le_bytes(pages.start, &table))
}
