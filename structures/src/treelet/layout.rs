//! The geometry of a treelet file: which kd-tree levels each treelet level spans, the size and
//! place of every treelet record, the quantization of node ranges, and the header.
//!
//! ```text
//! page 0                 header (level table; CRC-32 over everything before the checksum)
//! pages 1 ..             CRC-32 of every page from `data_offset` on (u32 each)
//! data_offset ..         level 0 (the top treelet), level 1, …, the finest level;
//!                        each level starts on a page boundary, treelets in breadth-first order
//! ```
//!
//! A treelet record (paper Figure 2, fields reordered so the fixed-size ones come first):
//!
//! ```text
//! id: u64 | w, b, h: 3 × u64 (samples of its block) | node ranges | voxel block
//! ```
//!
//! * **Node ranges**: the treelet's nodes in heap order (its root first), one quantized
//!   `[min, max]` pair of `size_of::<T>()` bytes each ([`Quant`]). The finest level does not
//!   store its bottom nodes: they are the cells (or 2³-cell leaves) whose ranges come from the
//!   voxels.
//! * **Voxel block**: the samples of the treelet's region at its level of detail, plus one
//!   outer layer for central differences (clamped to the volume: a block at the border is
//!   smaller). x fastest, with the level's largest block as strides, so a sample's place is a
//!   multiply-add; unused samples are zero. `w, b, h` are the samples actually held.
//! * **Packing**: [`Layout::Paper`] puts as many whole records in a page as fit and pads a
//!   larger record to whole pages (paper §3.1); [`Layout::Compact`] puts records back to back
//!   (a record may straddle pages) and ends kd-tree leaves at 2³ cells.

use crate::accel::StructureError;
use crate::kdtree::Schedule;
use crate::volume::VoxelType;

/// First bytes of a treelet file.
pub const MAGIC: &[u8; 8] = b"ISOTRLT\0";
/// Format version.
pub const VERSION: u32 = 1;
/// The page size of the file and of the bit-table (the paper's 4 KiB).
pub const PAGE: usize = 4096;
/// Bytes of the fixed part of a record: id and block dimensions.
pub const RECORD_HEAD: usize = 8 + 24;
/// Smallest and largest treelet height.
pub const HEIGHTS: std::ops::RangeInclusive<u32> = 3..=12;
const HEADER_FIXED: usize = 96;
const LEVEL_ENTRY: usize = 64;
const CRC_AT: usize = PAGE - 4;

/// How treelets are laid out.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Layout {
    /// The paper's: kd-tree leaves are cells; whole records per page, larger ones padded to
    /// whole pages.
    Paper,
    /// Ours: kd-tree leaves of up to 2³ cells (so a finest treelet covers 8× the cells for the
    /// same node count and its outer layer costs less), records back to back.
    Compact,
}

impl Layout {
    /// Most cells per kd-tree leaf per axis.
    pub fn leaf_cells(self) -> u32 {
        match self {
            Layout::Paper => 1,
            Layout::Compact => 2,
        }
    }
    fn code(self) -> u8 {
        match self {
            Layout::Paper => 0,
            Layout::Compact => 1,
        }
    }
    fn from_code(c: u8) -> Option<Layout> {
        match c {
            0 => Some(Layout::Paper),
            1 => Some(Layout::Compact),
            _ => None,
        }
    }
}

impl std::fmt::Display for Layout {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Layout::Paper => "paper",
            Layout::Compact => "compact",
        })
    }
}

/// Conservative quantization of node ranges to half the voxel's bits (paper §3.1): a code `c`
/// stands for the values `[lo(c), hi(c)]`; a minimum is stored as the largest code whose `lo`
/// is at most the value (floor), a maximum as the smallest code whose `hi` is at least the
/// value (ceiling). For integers the buckets are exact (`u8`: 16 values per code). For `f32`
/// they divide the volume's value range into 65 536 buckets; encoding checks its answer with
/// the same f32 arithmetic the traversal decodes with, so rounding cannot make a range too
/// small.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quant {
    pub base: f32,
    pub step: f32,
    pub hi_off: f32,
    /// Largest code (`2^bits - 1`).
    pub max_code: u32,
}

impl Quant {
    /// The quantizer for `voxel` data whose values lie in `[vmin, vmax]`.
    pub fn new(voxel: VoxelType, vmin: f32, vmax: f32) -> Quant {
        match voxel {
            VoxelType::U8 => Quant {
                base: 0.0,
                step: 16.0,
                hi_off: 15.0,
                max_code: 15,
            },
            VoxelType::U16 => Quant {
                base: 0.0,
                step: 256.0,
                hi_off: 255.0,
                max_code: 255,
            },
            VoxelType::F32 => {
                let max_code = 65535u32;
                let range = (vmax as f64 - vmin as f64).max(0.0);
                let mut step = if range > 0.0 {
                    (range / (max_code as f64 + 1.0)) as f32
                } else {
                    1.0
                };
                if step <= 0.0 || !step.is_finite() {
                    step = f32::MIN_POSITIVE;
                }
                let mut q = Quant {
                    base: vmin,
                    step,
                    hi_off: step,
                    max_code,
                };
                // The last bucket must reach the largest value.
                while q.hi(max_code) < vmax {
                    q.step = q.step * (1.0 + 1e-6) + f32::MIN_POSITIVE;
                    q.hi_off = q.step;
                }
                q
            }
        }
    }

    /// Smallest value of code `c`.
    #[inline(always)]
    pub fn lo(&self, c: u32) -> f32 {
        self.base + c as f32 * self.step
    }
    /// Largest value of code `c`.
    #[inline(always)]
    pub fn hi(&self, c: u32) -> f32 {
        self.base + c as f32 * self.step + self.hi_off
    }

    /// Whether codes are exact integer buckets (`u8`, `u16`): `c = v / step`.
    #[inline(always)]
    fn integer(&self) -> bool {
        self.base == 0.0 && self.hi_off == self.step - 1.0
    }

    /// The code of a minimum (floor).
    #[inline]
    pub fn encode_min(&self, v: f32) -> u32 {
        if self.integer() && v >= 0.0 {
            return ((v as u32) / self.step as u32).min(self.max_code);
        }
        let guess = ((v as f64 - self.base as f64) / self.step as f64).floor();
        let mut c = guess.clamp(0.0, self.max_code as f64) as u32;
        while c > 0 && self.lo(c) > v {
            c -= 1;
        }
        while c < self.max_code && self.lo(c + 1) <= v {
            c += 1;
        }
        c
    }

    /// The code of a maximum (ceiling).
    #[inline]
    pub fn encode_max(&self, v: f32) -> u32 {
        if self.integer() && v >= 0.0 && v.fract() == 0.0 {
            return ((v as u32) / self.step as u32).min(self.max_code);
        }
        let guess = ((v as f64 - self.base as f64) / self.step as f64).floor();
        let mut c = guess.clamp(0.0, self.max_code as f64) as u32;
        while c < self.max_code && self.hi(c) < v {
            c += 1;
        }
        while c > 0 && self.hi(c - 1) >= v {
            c -= 1;
        }
        c
    }

    /// Encode the range `[mn, mx]` into `out` (`size` bytes: the voxel size). An empty range
    /// (`mn > mx`) gets codes whose decoded range is empty too.
    #[inline]
    pub fn write(&self, mn: f32, mx: f32, out: &mut [u8]) {
        if out.len() == 1 && self.step == 16.0 && self.integer() {
            // u8 data: ranges of u8 samples are integers in 0..=255, and the codes are the
            // high nibbles (the general path below gives the same; it was 14 % of the treelet
            // stage's profile).
            let (lo, hi) = (mn as u32, mx as u32);
            if mn <= mx && mn >= 0.0 && mx <= 255.0 && lo as f32 == mn && hi as f32 == mx {
                let (a, b) = (lo >> 4, hi >> 4);
                out[0] = (a | (b << 4)) as u8;
                return;
            }
        }
        let (a, b) = if mn > mx {
            (self.max_code, 0)
        } else {
            (self.encode_min(mn), self.encode_max(mx))
        };
        match out.len() {
            1 => out[0] = (a | (b << 4)) as u8,
            2 => {
                out[0] = a as u8;
                out[1] = b as u8;
            }
            _ => {
                out[..2].copy_from_slice(&(a as u16).to_le_bytes());
                out[2..4].copy_from_slice(&(b as u16).to_le_bytes());
            }
        }
    }

    /// Decode a range written by [`Quant::write`] with `size` bytes.
    #[inline(always)]
    pub fn read(&self, bytes: &[u8], size: usize) -> [f32; 2] {
        let (a, b) = match size {
            1 => ((bytes[0] & 15) as u32, (bytes[0] >> 4) as u32),
            2 => (bytes[0] as u32, bytes[1] as u32),
            _ => (
                u16::from_le_bytes([bytes[0], bytes[1]]) as u32,
                u16::from_le_bytes([bytes[2], bytes[3]]) as u32,
            ),
        };
        [self.lo(a), self.hi(b)]
    }
}

/// One treelet level.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Level {
    /// kd-tree level of the treelets' roots.
    pub root: u32,
    /// kd-tree levels a treelet spans (its height).
    pub height: u32,
    /// Treelets in the level (`2^root`).
    pub count: u64,
    /// Node ranges stored per treelet.
    pub stored_nodes: u32,
    /// Largest block, samples per axis (the strides of every block of the level).
    pub block: [u32; 3],
    /// Bytes of one record.
    pub record: u64,
    /// Records per page ([`Layout::Paper`] with records of at most a page), else 0.
    pub per_page: u64,
    /// Byte offset of the level in the file (page-aligned).
    pub offset: u64,
    /// Bytes of the level, whole pages.
    pub bytes: u64,
}

impl Level {
    /// kd-tree level of the treelets' bottom nodes (cells of this level of detail).
    pub fn bottom(&self) -> u32 {
        self.root + self.height - 1
    }
    /// Byte offset of the record of treelet `id` within the file.
    #[inline(always)]
    pub fn record_offset(&self, id: u64) -> u64 {
        match id.checked_div(self.per_page) {
            Some(page) => self.offset + page * PAGE as u64 + (id % self.per_page) * self.record,
            // Records padded to whole pages, or packed back to back.
            None => self.offset + id * self.record,
        }
    }
    /// Bytes of the voxel block of one record.
    pub fn block_samples(&self) -> u64 {
        self.block.iter().map(|&b| b as u64).product()
    }
}

/// Everything about a file's layout that follows from the volume's dims and the parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct Geometry {
    pub dims: [u64; 3],
    pub voxel: VoxelType,
    pub height: u32,
    pub layout: Layout,
    pub schedule: Schedule,
    pub levels: Vec<Level>,
    /// Byte offset of the first level (after the header page and the CRC table).
    pub data_offset: u64,
    /// Length of the file.
    pub file_len: u64,
}

impl Geometry {
    /// The layout for a volume of `dims` samples.
    pub fn new(
        dims: [u64; 3],
        voxel: VoxelType,
        height: u32,
        layout: Layout,
    ) -> Result<Geometry, StructureError> {
        if !HEIGHTS.contains(&height) {
            return Err(StructureError::Invalid(format!(
                "treelet height {height} is out of range: use {} to {}",
                HEIGHTS.start(),
                HEIGHTS.end()
            )));
        }
        if dims.iter().any(|&d| d < 2) {
            return Err(StructureError::Invalid(format!(
                "a volume of {dims:?} samples has no cells (every axis needs at least 2 samples)"
            )));
        }
        let cells = dims.map(|d| (d - 1) as usize);
        let schedule = Schedule::new(cells, layout.leaf_cells())?;
        let node_levels = schedule.levels() as u32 + 1; // inner levels and the leaves
        let count = node_levels.div_ceil(height);
        let top = node_levels - (count - 1) * height;
        let vs = voxel.size() as u64;
        let mut levels = Vec::with_capacity(count as usize);
        let mut root = 0u32;
        for t in 0..count {
            let h = if t == 0 { top } else { height };
            let finest = t == count - 1;
            let stored_nodes = if finest {
                (1u32 << (h - 1)) - 1
            } else {
                (1u32 << h) - 1
            };
            let bottom = root + h - 1;
            let dr = schedule.depths_at(root as usize);
            let db = schedule.depths_at(bottom as usize);
            let block: [u32; 3] = std::array::from_fn(|a| {
                let parts = 1u64 << (db[a] - dr[a]);
                let width = if finest {
                    // Cells of the region: at most leaf_cells per bottom part.
                    (parts * layout.leaf_cells() as u64).min(cells[a] as u64)
                } else {
                    parts
                };
                // Samples of the region (width + 1) and one layer on each side, but never
                // more than the volume (or the level of detail) has.
                let available = if finest {
                    cells[a] as u64 + 1
                } else {
                    (1u64 << db[a]) + 1
                };
                (width + 3).min(available) as u32
            });
            let samples: u64 = block.iter().map(|&b| b as u64).product();
            let record = RECORD_HEAD as u64 + (stored_nodes as u64 + samples) * vs;
            let page = PAGE as u64;
            // Checked: the dims of a (corrupted) header may imply more than 2^64 bytes.
            let too_big = || {
                StructureError::Invalid(format!(
                    "a treelet file of {dims:?} samples at height {height} would exceed 2^64 bytes"
                ))
            };
            let n = 1u64
                .checked_shl(root)
                .filter(|_| root < 64)
                .ok_or_else(too_big)?;
            let (per_page, record, bytes) = match layout {
                Layout::Paper if record <= page => {
                    let per = page / record;
                    (per, record, n.div_ceil(per).checked_mul(page))
                }
                Layout::Paper => {
                    let padded = record.div_ceil(page) * page;
                    (0, padded, n.checked_mul(padded))
                }
                Layout::Compact => (
                    0,
                    record,
                    n.checked_mul(record).map(|b| b.div_ceil(page) * page),
                ),
            };
            let bytes = bytes.ok_or_else(too_big)?;
            levels.push(Level {
                root,
                height: h,
                count: n,
                stored_nodes,
                block,
                record,
                per_page,
                offset: 0,
                bytes,
            });
            root += h;
        }
        let too_big = || {
            StructureError::Invalid(format!(
                "a treelet file of {dims:?} samples at height {height} would exceed 2^64 bytes"
            ))
        };
        let data_bytes = levels
            .iter()
            .try_fold(0u64, |s, l| s.checked_add(l.bytes))
            .ok_or_else(too_big)?;
        let data_pages = data_bytes / PAGE as u64;
        let crc_pages = (data_pages * 4).div_ceil(PAGE as u64);
        let data_offset = PAGE as u64 * (1 + crc_pages);
        let mut at = data_offset;
        for l in &mut levels {
            l.offset = at;
            at = at.checked_add(l.bytes).ok_or_else(too_big)?;
        }
        Ok(Geometry {
            dims,
            voxel,
            height,
            layout,
            schedule,
            levels,
            data_offset,
            file_len: at,
        })
    }

    /// Pages of data (covered by the CRC table).
    pub fn data_pages(&self) -> u64 {
        (self.file_len - self.data_offset) / PAGE as u64
    }

    /// Cells per axis of the finest level.
    pub fn cells(&self) -> [u64; 3] {
        self.dims.map(|d| d - 1)
    }

    /// The first sample per axis of treelet `id`'s block at level `t`, in the level's sample
    /// index space (voxels for the finest level, part boundaries for coarser ones), the
    /// region's first and last sample, and the block's sample count.
    pub fn block_of(&self, t: usize, id: u64) -> BlockPlace {
        let lev = &self.levels[t];
        let s = &self.schedule;
        let finest = t == self.levels.len() - 1;
        let p = s.parts(lev.root as usize, id);
        let dr = s.depths_at(lev.root as usize);
        let db = s.depths_at(lev.bottom() as usize);
        let mut place = BlockPlace::default();
        for a in 0..3 {
            let (lo, hi, last) = if finest {
                (
                    s.boundary(a, p[a], dr[a]),
                    s.boundary(a, p[a] + 1, dr[a]),
                    s.cells()[a],
                )
            } else {
                let shift = db[a] - dr[a];
                (p[a] << shift, (p[a] + 1) << shift, 1u64 << db[a])
            };
            let first = lo.saturating_sub(1);
            let end = (hi + 1).min(last);
            place.region_lo[a] = lo;
            place.region_hi[a] = hi;
            place.first[a] = first;
            place.samples[a] = (end - first + 1) as u32;
        }
        place
    }
}

/// Where a treelet's block lies (see [`Geometry::block_of`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BlockPlace {
    /// First and one-past-last cell (or part) of the region.
    pub region_lo: [u64; 3],
    pub region_hi: [u64; 3],
    /// First sample held.
    pub first: [u64; 3],
    /// Samples held per axis.
    pub samples: [u32; 3],
}

mod header;
pub use header::{read_header, Header};

#[cfg(test)]
mod tests;
