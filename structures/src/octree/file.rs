//! The `octree` body layout, its builder, the file (header + body) and the validating pass.
//!
//! ```text
//! body = nodes ++ bricks (one byte buffer: a Vec<u8> in core, a memory map of a file)
//! node   (NB = 5 + 24·b bytes, b = voxel size): u32 first, u8 mask,
//!        8 × [min, max, rep] of the children in the voxel type (child c = x | y<<1 | z<<2)
//! brick  (8·b bytes): the 2³ voxels of a bottom-level node, x fastest
//!
//! file   = page 0: header (HEADER_BYTES, CRC-32 over everything before the checksum)
//!          page 1…: the body
//! ```
//! A child is *empty* (outside the volume) when `min > max`, *constant* when `min == max` (no
//! storage: all its voxels and the layer its cells need equal `min`), *stored* when
//! `min < max`; bit `c` of `mask` is set for stored children, which lie one after another from
//! `first` (in the node array for children at exponent ≥ 2, in the brick array for exponent
//! 1). Nodes are in breadth-first order, so `first` of node `n` is the number of stored
//! children of the nodes before it plus the nodes of the levels above the children's.
//! All numbers little-endian.

use std::path::{Path, PathBuf};

use crate::accel::StructureError;
pub(crate) use crate::format::bad;
use crate::format::{read_header_page, write_atomically, Fields, Head, VolumeFields};
use crate::volume::{Volume, Voxel, VoxelType};

/// First bytes of an `octree` file.
pub const MAGIC: &[u8; 8] = b"ISOOCTR\0";
/// Format version.
pub const VERSION: u32 = 1;
/// Bytes of the header region (one page); the body starts here.
pub const HEADER_BYTES: usize = 4096;
/// Where the header's CRC-32 is stored (it covers the bytes before it).
const CRC_AT: usize = 144;

/// The shape of an octree body: everything needed to address it.
#[derive(Clone, Debug, PartialEq)]
pub struct Layout {
    pub volume: VolumeFields,
    /// Exponent of the root: it covers `2^root_e` voxels per axis (≥ 2).
    pub root_e: u32,
    /// Interior nodes stored.
    pub nodes: u64,
    /// Bricks stored.
    pub bricks: u64,
    /// The root's `[min, max, rep]` as f64 (exact for every voxel type).
    pub root: [f64; 3],
    /// CRC-32 of the body.
    pub body_crc: u32,
}

impl Layout {
    /// Bytes of one interior node.
    pub fn node_bytes(&self) -> usize {
        5 + 24 * self.volume.voxel.size()
    }
    /// Bytes of one brick.
    pub fn brick_bytes(&self) -> usize {
        8 * self.volume.voxel.size()
    }
    /// Byte offset of the bricks in the body.
    pub fn bricks_offset(&self) -> u64 {
        self.nodes * self.node_bytes() as u64
    }
    /// Bytes of the body.
    pub fn body_len(&self) -> u64 {
        self.bricks_offset() + self.bricks * self.brick_bytes() as u64
    }
    /// Nodes per axis at exponent `e`: `⌈dims / 2^e⌉`.
    pub fn grid(&self, e: u32) -> [u64; 3] {
        self.volume.dims.map(|d| d.div_ceil(1u64 << e))
    }
}

/// The smallest root exponent (at least 2) whose node covers every axis.
pub fn root_exponent(dims: [u64; 3]) -> u32 {
    let m = dims.iter().copied().max().unwrap_or(2);
    let mut e = 2;
    while (1u64 << e) < m {
        e += 1;
    }
    e
}

/// `[min, max, rep]` per node of one level, dense over `grid` (x fastest).
struct Level<T> {
    grid: [u64; 3],
    v: Vec<[T; 3]>,
}

impl<T: Voxel> Level<T> {
    #[inline]
    fn at(&self, p: [u64; 3]) -> Option<[T; 3]> {
        if (0..3).any(|a| p[a] >= self.grid[a]) {
            return None;
        }
        Some(self.v[(p[0] + self.grid[0] * (p[1] + self.grid[1] * p[2])) as usize])
    }
}

/// Build the body of `volume`'s octree: `(layout, body bytes)`.
pub fn build_body<T: Voxel>(volume: &Volume<T>) -> (Layout, Vec<u8>) {
    build_body_with(volume, &crate::progress::Progress::none())
}

/// [`build_body`], reporting each stage's progress to `progress`.
pub fn build_body_with<T: Voxel>(
    volume: &Volume<T>,
    progress: &crate::progress::Progress,
) -> (Layout, Vec<u8>) {
    use rayon::prelude::*;
    let dims = volume.dims().map(|d| d as u64);
    let root_e = root_exponent(dims);
    let data = volume.data();
    let (nx, ny) = (dims[0] as usize, dims[1] as usize);
    // Exponent 1: the bricks. Range over the samples the brick's cells need (its own 2³ and
    // the +1 layer, clipped to the volume); rep = the voxel at the brick's lower corner.
    let g1 = dims.map(|d| d.div_ceil(2));
    let mut l1 = vec![[T::MAX, T::MIN, T::MIN]; (g1[0] * g1[1] * g1[2]) as usize];
    let step = progress.step("octree: brick ranges", g1[2]);
    l1.par_chunks_mut((g1[0] * g1[1]) as usize)
        .enumerate()
        .for_each(|(pz, slab)| {
            step.inc(1);
            for py in 0..g1[1] as usize {
                for px in 0..g1[0] as usize {
                    let lo = [2 * px, 2 * py, 2 * pz];
                    let hi = [
                        (lo[0] + 3).min(nx),
                        (lo[1] + 3).min(ny),
                        (lo[2] + 3).min(dims[2] as usize),
                    ];
                    let (mut mn, mut mx) = (T::MAX, T::MIN);
                    for k in lo[2]..hi[2] {
                        for j in lo[1]..hi[1] {
                            let row = (k * ny + j) * nx;
                            for &v in &data[row + lo[0]..row + hi[0]] {
                                mn = mn.min_v(v);
                                mx = mx.max_v(v);
                            }
                        }
                    }
                    let rep = data[(lo[2] * ny + lo[1]) * nx + lo[0]];
                    slab[py * g1[0] as usize + px] = [mn, mx, rep];
                }
            }
        });
    drop(step);
    let mut levels: Vec<Level<T>> = vec![Level { grid: g1, v: l1 }];
    // Upper levels: the union of the children's ranges, rep of child 0 (the same corner); then
    // the nodes breadth-first, a level at a time.
    let step = progress.step("octree: levels", 2 * root_e as u64);
    for _e in 2..=root_e {
        step.inc(1);
        let below = levels.last().expect("level 1 exists");
        let g = below.grid.map(|n| n.div_ceil(2));
        let mut v = vec![[T::MAX, T::MIN, T::MIN]; (g[0] * g[1] * g[2]) as usize];
        v.par_chunks_mut((g[0] * g[1]) as usize)
            .enumerate()
            .for_each(|(pz, slab)| {
                for py in 0..g[1] {
                    for px in 0..g[0] {
                        let p = [px, py, pz as u64];
                        let (mut mn, mut mx) = (T::MAX, T::MIN);
                        for c in 0..8u64 {
                            let q = child(p, c);
                            if let Some([a, b, _]) = below.at(q) {
                                mn = mn.min_v(a);
                                mx = mx.max_v(b);
                            }
                        }
                        let rep = below.at([2 * p[0], 2 * p[1], 2 * p[2]]).expect("child 0")[2];
                        slab[(py * g[0] + px) as usize] = [mn, mx, rep];
                    }
                }
            });
        levels.push(Level { grid: g, v });
    }
    let level = |e: u32| &levels[e as usize - 1];
    let root = level(root_e).at([0; 3]).expect("the root exists");
    let b = T::TYPE.size();
    let nb = 5 + 24 * b;
    let mut nodes: Vec<u8> = Vec::new();
    let mut bricks: Vec<[u64; 3]> = Vec::new();
    let mut count = 0u64;
    let mut elem = vec![0u8; b];
    // Breadth-first: the stored nodes of the current level, in storage order.
    let mut current: Vec<[u64; 3]> = if root[0] < root[1] {
        vec![[0; 3]]
    } else {
        Vec::new()
    };
    let mut e = root_e;
    let mut base_next = current.len() as u64;
    while !current.is_empty() {
        let mut next: Vec<[u64; 3]> = Vec::new();
        for p in &current {
            let first = if e > 2 {
                base_next + next.len() as u64
            } else {
                bricks.len() as u64
            };
            nodes.extend_from_slice(&(first as u32).to_le_bytes());
            let mask_at = nodes.len();
            nodes.push(0);
            let mut mask = 0u8;
            for c in 0..8u64 {
                let q = child(*p, c);
                let entry = level(e - 1).at(q).unwrap_or([T::MAX, T::MIN, T::MIN]);
                for v in entry {
                    v.write_le(&mut elem);
                    nodes.extend_from_slice(&elem);
                }
                if entry[0] < entry[1] {
                    mask |= 1 << c;
                    if e > 2 {
                        next.push(q);
                    } else {
                        bricks.push(q);
                    }
                }
            }
            nodes[mask_at] = mask;
            count += 1;
        }
        debug_assert_eq!(nodes.len() as u64, count * nb as u64);
        base_next = count + next.len() as u64;
        current = next;
        e -= 1;
        step.inc(1);
    }
    drop(step);
    // Bricks: their 2³ voxels; voxels outside the volume are stored as 0 (never read).
    let mut body = nodes;
    body.reserve(bricks.len() * 8 * b);
    for q in &bricks {
        for c in 0..8u64 {
            let v = [
                2 * q[0] + (c & 1),
                2 * q[1] + ((c >> 1) & 1),
                2 * q[2] + (c >> 2),
            ];
            let x = if (0..3).all(|a| v[a] < dims[a]) {
                volume.get(v[0] as usize, v[1] as usize, v[2] as usize)
            } else {
                T::default()
            };
            x.write_le(&mut elem);
            body.extend_from_slice(&elem);
        }
    }
    let layout = Layout {
        volume: VolumeFields::of(volume),
        root_e,
        nodes: count,
        bricks: bricks.len() as u64,
        root: root.map(|v| v.to_f32() as f64),
        body_crc: crc32fast::hash(&body),
    };
    (layout, body)
}

fn header_bytes(l: &Layout) -> Vec<u8> {
    let mut f = Fields::new(MAGIC, VERSION);
    l.volume
        .write(&mut f) // 12..52
        .u32(l.root_e) // 52
        .u32(l.node_bytes() as u32) // 56
        .u64s(&[l.nodes, l.bricks, HEADER_BYTES as u64, l.body_len()]); // 60, 68, 76, 84
    for v in l.root {
        f.f64(v); // 92, 100, 108
    }
    f.u32(l.body_crc) // 116
        .zeros(CRC_AT - 120); // reserved
    f.seal_placed(CRC_AT, HEADER_BYTES, &l.volume.meta)
}

/// Write `layout` and `body` as an `octree` file (temporary name, then renamed).
pub fn write(path: &Path, layout: &Layout, body: &[u8]) -> Result<(), StructureError> {
    write_atomically(path, |w| {
        use std::io::Write;
        w.write_all(&header_bytes(layout))?;
        w.write_all(body)
    })?;
    Ok(())
}

/// Whether `path` starts with the `octree` magic.
pub fn is_octree_file(path: &Path) -> bool {
    crate::format::has_magic(path, MAGIC)
}

/// Read and check the header of an `octree` file (magic, version, header CRC, fields, length).
pub fn read_header(path: &Path) -> Result<Layout, StructureError> {
    let (h, len) = read_header_page(path, "octree", MAGIC, VERSION, HEADER_BYTES, CRC_AT)?;
    let f = Head(&h);
    let (u32_at, u64_at, f64_at) = (|o| f.u32(o), |o| f.u64(o), |o| f.f64(o));
    let volume = VolumeFields::read(path, &h)?;
    let dims = volume.dims;
    let layout = Layout {
        volume,
        root_e: u32_at(52),
        nodes: u64_at(60),
        bricks: u64_at(68),
        root: [f64_at(92), f64_at(100), f64_at(108)],
        body_crc: u32_at(116),
    };
    let body_len = u64_at(84);
    let checks = [
        ("root exponent", layout.root_e == root_exponent(dims)),
        ("node bytes", u32_at(56) as usize == layout.node_bytes()),
        ("body offset", u64_at(76) == HEADER_BYTES as u64),
        ("node count", layout.nodes < (1 << 32)),
        ("brick count", layout.bricks < (1 << 32)),
        (
            "body length",
            layout
                .nodes
                .checked_mul(layout.node_bytes() as u64)
                .and_then(|n| {
                    n.checked_add(layout.bricks.checked_mul(layout.brick_bytes() as u64)?)
                })
                == Some(body_len),
        ),
    ];
    if let Some((field, _)) = checks.iter().find(|(_, ok)| !ok) {
        return Err(bad(
            path,
            format!("header fields are inconsistent with each other ({field})"),
        ));
    }
    if len != HEADER_BYTES as u64 + body_len {
        return Err(bad(
            path,
            format!(
                "file is {len} bytes, its header says {} (truncated?)",
                HEADER_BYTES as u64 + body_len
            ),
        ));
    }
    Ok(layout)
}

/// Check a body against its layout, so that traversal never reads out of bounds and never
/// meets a value it cannot order: the CRC-32, then one breadth-first pass over every node
/// (each `first` is where the breadth-first order puts the node's children, each mask
/// matches its children's ranges, children are empty exactly where they lie outside the
/// volume, f32 values are finite, each node's children's ranges add up to the range its
/// parent records for it and child 0 has the node's representative value, each brick's voxels
/// lie in its range) and the counts at the end. So a corrupted value that the checksum was
/// made to match is still caught, unless it moves a value within its node's range. `path`
/// names the body in errors.
pub fn validate<T: Voxel>(layout: &Layout, body: &[u8], path: &Path) -> Result<(), StructureError> {
    crate::format::check_voxel::<T>(path, layout.volume.voxel)?;
    if body.len() as u64 != layout.body_len() {
        return Err(bad(path, "body length differs from the header's"));
    }
    if crc32fast::hash(body) != layout.body_crc {
        return Err(bad(
            path,
            "body checksum mismatch: the nodes or bricks are corrupted",
        ));
    }
    let b = T::TYPE.size();
    let nb = layout.node_bytes();
    let read = |o: usize| T::from_bytes(&body[o..o + b], true);
    let finite = |v: f64| v.is_finite();
    let [rmin, rmax, rrep] = layout.root;
    if !(finite(rmin) && finite(rmax) && finite(rrep) && rmin <= rmax) {
        return Err(bad(path, "the root's value range is not valid"));
    }
    // Each stored node with the `[min, max, rep]` its parent (the header, for the root) records
    // for it: its children's ranges must add up to that range, and child 0 (the same corner)
    // must have the same rep.
    let mut current: Vec<([u64; 3], [f64; 3])> = if rmin < rmax {
        vec![([0; 3], layout.root)]
    } else {
        Vec::new()
    };
    if current.is_empty() && (layout.nodes != 0 || layout.bricks != 0) {
        return Err(bad(path, "a constant volume has no nodes or bricks"));
    }
    let mut e = layout.root_e;
    let mut n = 0u64;
    let mut bricks = 0u64;
    // The stored bricks with what their parents record for them.
    let mut brick_ranges: Vec<([u64; 3], [f64; 3])> = Vec::new();
    let mut base_next = current.len() as u64;
    let f = |v: T| v.to_f32() as f64;
    while !current.is_empty() {
        if e < 2 {
            return Err(bad(path, "the tree is deeper than its dims allow"));
        }
        let g = layout.grid(e - 1);
        let mut next: Vec<([u64; 3], [f64; 3])> = Vec::new();
        for (p, want) in &current {
            if n >= layout.nodes {
                return Err(bad(
                    path,
                    format!(
                        "the tree has more nodes than the {} of the header",
                        layout.nodes
                    ),
                ));
            }
            let o = (n * nb as u64) as usize;
            let first = u32::from_le_bytes(body[o..o + 4].try_into().expect("4 bytes")) as u64;
            let mask = body[o + 4];
            let expect = if e > 2 {
                base_next + next.len() as u64
            } else {
                bricks
            };
            if first != expect {
                return Err(bad(
                    path,
                    format!("node {n}: child index {first}, expected {expect}"),
                ));
            }
            let mut m = 0u8;
            let (mut umin, mut umax) = (f64::INFINITY, f64::NEG_INFINITY);
            for c in 0..8u64 {
                let q = child(*p, c);
                let at = o + 5 + 3 * b * c as usize;
                let (mn, mx, rep) = (read(at), read(at + b), read(at + 2 * b));
                if T::TYPE == VoxelType::F32
                    && ![mn, mx, rep].iter().all(|v| v.to_f32().is_finite())
                {
                    return Err(bad(
                        path,
                        format!("node {n}: child {c} has a non-finite value"),
                    ));
                }
                let inside = (0..3).all(|a| q[a] < g[a]);
                if inside != (mn <= mx) {
                    return Err(bad(
                        path,
                        format!("node {n}: child {c} is empty where the volume is not, or not empty outside it"),
                    ));
                }
                if inside {
                    umin = umin.min(f(mn));
                    umax = umax.max(f(mx));
                }
                if c == 0 && f(rep) != want[2] {
                    return Err(bad(
                        path,
                        format!("node {n}: child 0's representative value differs from the node's"),
                    ));
                }
                if mn < mx {
                    m |= 1 << c;
                    let entry = (q, [f(mn), f(mx), f(rep)]);
                    if e > 2 {
                        next.push(entry);
                    } else {
                        brick_ranges.push(entry);
                        bricks += 1;
                    }
                }
            }
            if [umin, umax] != [want[0], want[1]] {
                return Err(bad(
                    path,
                    format!(
                        "node {n}: its children's values span [{umin}, {umax}], its parent records [{}, {}]",
                        want[0], want[1]
                    ),
                ));
            }
            if m != mask {
                return Err(bad(
                    path,
                    format!("node {n}: child mask {mask:#04x}, expected {m:#04x}"),
                ));
            }
            n += 1;
        }
        base_next = n + next.len() as u64;
        current = next;
        e -= 1;
    }
    if n != layout.nodes || bricks != layout.bricks {
        return Err(bad(
            path,
            format!(
                "the tree has {n} nodes and {bricks} bricks, the header says {} and {}",
                layout.nodes, layout.bricks
            ),
        ));
    }
    // Every brick voxel inside the volume lies in the brick's range (which also covers the
    // layer its cells need from the neighbours), and the rep is the voxel at its corner.
    let start = layout.bricks_offset() as usize;
    for (k, (q, want)) in brick_ranges.iter().enumerate() {
        let o = start + k * layout.brick_bytes();
        for c in 0..8usize {
            let v = [
                2 * q[0] + (c as u64 & 1),
                2 * q[1] + ((c as u64 >> 1) & 1),
                2 * q[2] + (c as u64 >> 2),
            ];
            let x = f(read(o + c * b));
            if !x.is_finite() {
                return Err(bad(path, format!("brick {k} holds a non-finite sample")));
            }
            let inside = (0..3).all(|a| v[a] < layout.volume.dims[a]);
            if inside && !(want[0] <= x && x <= want[1]) || c == 0 && x != want[2] {
                return Err(bad(
                    path,
                    format!("brick {k}: voxel {c} ({x}) does not match the brick's recorded range or representative value"),
                ));
            }
        }
    }
    Ok(())
}

/// A body's bytes: owned (in core) or a memory map of a file.
pub(crate) enum Body {
    Owned(Vec<u8>),
    Mapped(memmap2::Mmap),
}

impl Body {
    #[inline(always)]
    pub(crate) fn bytes(&self) -> &[u8] {
        match self {
            Body::Owned(v) => v,
            Body::Mapped(m) => &m[HEADER_BYTES..],
        }
    }
}

/// Open and check an `octree` file: header, memory map, body CRC and the validating pass.
pub(crate) fn open<T: Voxel>(path: &Path) -> Result<(Layout, Body), StructureError> {
    let layout = read_header(path)?;
    let io = |e: std::io::Error| StructureError::Io {
        path: PathBuf::from(path),
        source: e,
    };
    let f = std::fs::File::open(path).map_err(io)?;
    // SAFETY: the map is read-only and private to this process; as for every memory-mapped
    // structure file here, the file must not be truncated or rewritten in place while open
    // (files are only ever replaced by rename, which keeps the mapped inode).
    let map = unsafe { memmap2::Mmap::map(&f) }.map_err(io)?;
    if (map.len() as u64) < HEADER_BYTES as u64 + layout.body_len() {
        return Err(bad(path, "file shrank while being opened"));
    }
    let body = Body::Mapped(map);
    validate::<T>(&layout, body.bytes(), path)?;
    Ok((layout, body))
}

/// Child `c` (0 to 7: bit 0 the x half, bit 1 the y half, bit 2 the z half) of the node at `p`,
/// in the level below.
fn child(p: [u64; 3], c: u64) -> [u64; 3] {
    [
        2 * p[0] + (c & 1),
        2 * p[1] + ((c >> 1) & 1),
        2 * p[2] + (c >> 2),
    ]
}
