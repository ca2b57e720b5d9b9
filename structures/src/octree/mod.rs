//! `octree`: the branch-on-need min/max octree of Knoll et al. ("Interactive Isosurface Ray
//! Tracing of Large Octree Volumes", IEEE RT 2006), which is at once the (losslessly
//! compressed) data and the acceleration structure, with the level-of-detail idea of its
//! multiresolution extension (Knoll, Wald, Hansen 2007/2009: stop early in the tree).
//!
//! # What we took from the papers
//!
//! * One tree that *is* the volume: interior nodes keep, per child, the child's min and max
//!   and where the child is; a child whose values are all equal is a constant leaf that takes no
//!   further space (this is the lossless compression: uniform regions collapse); the bottom
//!   level holds bricks of 2³ voxels ("caps").
//! * Branch-on-need over arbitrary dims: the root covers the next power of two, and children
//!   that lie wholly outside the volume are not stored at all (they cost a range in their
//!   parent marking them empty, never a subtree), so no padding of the data is stored.
//! * Front-to-back traversal, children ordered by the ray's crossings of the node's three split
//!   planes, children culled when no iso-value lies in their interval.
//! * LOD by stopping the descent at a chosen depth, or where a node's projected size falls
//!   below the pixel footprint.
//!
//! # What we chose
//!
//! * **Corner values across node borders: neighbour lookup, not overlap.** A cell whose lower
//!   corner lies in a brick needs samples of up to seven neighbouring bricks. Storing the
//!   overlap (Knoll's kernel width) would make a brick 3³ instead of 2³ samples, 3.4× the raw
//!   size of every non-constant region, which defeats the compression. So bricks hold only
//!   their own 2³ voxels; for a leaf's 3³ block each neighbour brick it needs is found by
//!   descending from the lowest common ancestor of the two bricks, taken from the traversal
//!   path (the walk keeps the node of every level on its way down; in a depth-first walk those
//!   are still the ancestors of every node popped from the stack), so a neighbour usually costs
//!   one to three node reads. Why not overlap: see the sizes below. Only the *ranges* include the layer: a
//!   child's `[min, max]` covers its own voxels and the +1 layer its cells need (clipped to the
//!   volume), so culling is exact for the trilinear field, and "constant" (`min == max`) means
//!   the child's voxels and that layer are all one value — every cell it owns is constant.
//! * **Node layout** (see [`mod@file`]): `u32 first, u8 mask, 8 × [min, max, rep]` in the voxel
//!   type: 29 bytes for u8, 53 for u16, 101 for f32. Stored children (`min < max`) lie one after
//!   another from `first` (`mask` and a popcount find child `c`), in breadth-first order; bricks
//!   are 8 voxels. For a volume without uniform regions the nodes add `(5 + 24 b)/64 · 8/7`
//!   bytes per voxel to the `b` bytes of the bricks: 1.52× raw for u8, 1.47× for u16, 1.45×
//!   for f32 (measured 1.518× for u8 noise and for `gyroid`, which has no uniform region; the
//!   tests check these bounds; files add a 4 KiB header). The rep costs 8 of the 24 b bytes.
//! * **LOD representative value: the sample at the node's lower corner** (`rep`), kept per
//!   child in the parent, not the average. At LOD `L` (nodes of `2^L` voxels) the field is the
//!   trilinear interpolant of the volume subsampled with stride `2^L`: the coarse cell of node
//!   `p` has the `rep`s of nodes `p + {0,1}³` as corners, and is traced with the one solver on
//!   the ray scaled by `2^-L` (same t). Those corners are samples at `p·2^L + {0, 2^L}³`, which
//!   all lie in node `p`'s range (the +1 layer contains the far corner), so min/max culling
//!   stays exact at every LOD and a LOD hit never touches finer data. Averages would be
//!   smoother but lie outside the node ranges, so culling would drop coarse cells at node
//!   borders (holes). The coarse grid has `⌈dims / 2^L⌉` samples per axis; the slab beyond its
//!   last sample (fewer than `2^L` voxels at the far faces) is not part of a LOD `L` surface.
//!   So a LOD `L` hit is `reference`'s hit on the subsampled volume for the scaled ray (the
//!   tests check t, cell, iso index and normal: 500 of 500 random rays agree at L = 1, 2, 3).
//!   A LOD hit reports `lod = L`, `cell` = the coarse cell, `position = ray.at(t)` in voxel
//!   space, and the normal of the coarse grid's central differences; candidates are ordered by
//!   the tie rule on `(t, coarse cell, iso index)`.
//! * **LOD through the trait**: [`LevelsOfDetail::set_lod`] (the CLI's `render --lod N` and
//!   `--footprint PIXELS`; `render --lod-images DIR` asks for the `cap` coarsest of the
//!   `root_e` levels, LOD `root_e - cap`, one image per level).
//! * **Footprint rule**: stop at a node of `s = 2^e` voxels when `s ≤ angle · t0 · |dir|` (its
//!   size is below the footprint of a pixel of `angle` radians at its entry distance in voxel
//!   units). Different nodes of one ray may stop at different levels.
//! * At LOD 0 (the default) every hit is bit-identical to `reference`: cells get exactly their
//!   voxel values, go through [`test_cell`], normals come from a [`NormalBlock`] gathered out
//!   of the tree, node intervals come from [`Ray::plane_t`] with exact `min`/`max` (so a node's
//!   interval contains the clipped interval of each of its cells), and a node is skipped only
//!   when it starts strictly after the best crossing.
//! * In core the body is a `Vec<u8>`; a file maps it with memmap2; the traversal is the same
//!   code over `&[u8]`. Opening checks a CRC-32 of the header and of the body and validates
//!   every node's child index, mask and empty children, so the walk cannot index out of bounds.
//!   (A crafted file with a matching CRC but wrong ranges can give a wrong image; it cannot make
//!   the walk read out of bounds or panic.)
//! * **Leaves**: a brick's 8 cells are treated as its children: the same split intervals skip
//!   the cells the ray does not pass through (bit-identical to the solver's own clipping), and
//!   only the neighbour bricks those cells reach into are fetched.
//!
//! # Measured (`cargo run --release --example octree_figures -- 512`, u8, 2 cores shared with
//! another engineer's builds: load 3–5, so rates vary by ±30 % between runs)
//!
//! | volume (512³) | nodes | bricks | bytes | of raw | B/voxel | build |
//! |---|---|---|---|---|---|---|
//! | `rm` (now `rm-plateau`) | 242 981 | 870 928 | 14.0 MB | 0.104 | 0.104 | 0.45–0.83 s |
//! | `attractor` | 44 043 | 200 210 | 2.9 MB | 0.021 | 0.021 | 0.36–1.0 s |
//! | `gyroid` (no uniform region) | 2 396 745 | 16 777 192 | 203.7 MB | 1.518 | 1.518 | 1.2–2.5 s |
//! | white noise | 2 396 745 | 16 777 216 | 203.7 MB | 1.518 | 1.518 | 1.6–2.5 s |
//!
//! (Measured before `rm` became the turbulent field: the `rm` rows here are `rm-plateau`'s;
//! the turbulent `rm` is 0.447 of raw at 256³, `rm-plateau` 0.179 there, see the datasets
//! module.) For the real LLNL time-step 270 (2048² × 1920, 8-bit, 7.5 GiB raw), what is
//! verified here: Friedrich et al. 2007 (§2) give "approximately 2.5 GB" for Knoll's
//! octree-compressed data, about a third of raw. Not verified against the paper itself: the
//! caption of Knoll et al. 2006's Figure 1, as indexed by a third party, says the data (the
//! LLNL and the heptane volumes) occupy "less than one quarter" of the original array; which
//! layout and time-step that figure counts, and any table of per-data-set sizes, we could not
//! check. `rm-plateau` is about a tenth (`kdtree` holds 268 MB of ranges next to the 134 MB
//! volume; the `wald` file is 205 MB, `grid` 135 MB).
//! Rays/s against `kdtree` (leaves of one cell), 160×120 rays, one thread, passes interleaved
//! with kdtree's, best of seven (last run; earlier runs in brackets): `rm` overview 1.10×
//! (0.95–1.08), zoom 0.73× (0.59–0.69); `attractor` 0.77× (0.81–0.94) and 0.81× (0.80);
//! `gyroid` 0.89× (0.88) and 0.64× (0.60). The octree visits a quarter of kdtree's nodes (`rm`
//! zoom: 30.7 against 127.2 per ray) and about the same number of cells (4.43 against 4.21),
//! but a node reads up to four child entries and a leaf locates up to seven neighbour bricks,
//! so a node visit costs several kd-node visits. LOD 1–3 pays little: at LOD 1 the coarse
//! cells are as many as the bricks they replace, and a LOD normal needs 64 rep lookups; LOD 3
//! gave 1.1–1.3× of full resolution on the overviews and 0.95–1.1× on the zooms.
//!
//! Knoll's ray packets: `packet.rs` (the renderer's default path). What is not from the papers
//! and not done: SIMD lanes in the packet (the lanes are plain loops), the 1.1–4.7 fps figures;
//! an out-of-core loader (the file is mapped and the OS
//! pages it in; there is no budget or MMU).

pub mod file;

use std::mem::MaybeUninit;
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use crate::accel::{
    each_ray, Accelerator, BestHit, Hit, LevelsOfDetail, MemoryReport, Outcome, PrepareReport,
    Query, RayCounters, Stats, StructureError, Visibility,
};
use crate::cell::{test_cell, CellCorners, NormalBlock};
use crate::ray::Ray;
use crate::stack::Stack;
use crate::volume::{Volume, Voxel};

use self::file::{Body, Layout};

/// Largest root exponent (dims below 2^32 per axis).
const MAX_E: usize = 33;
/// `REACH[c]`: the bricks `p + d` (bit `d = x | y<<1 | z<<2`) whose voxels cell `c` of brick
/// `p` needs: every `d ≤ c` componentwise.
const REACH: [u8; 8] = {
    let mut r = [0u8; 8];
    let mut c = 0;
    while c < 8 {
        let mut d = 0;
        while d < 8 {
            if d & c == d {
                r[c] |= 1 << d;
            }
            d += 1;
        }
        c += 1;
    }
    r
};
/// Pending children: at most 7 per level.
const STACK: usize = 8 * (MAX_E + 1);

pub use crate::accel::Lod;

/// A [`Lod`] in one atomic word (so it can change through `&self`, between frames): the kind
/// in the high half, the level or the angle's bits in the low half.
fn pack_lod(lod: Lod) -> u64 {
    match lod {
        Lod::Full => 0,
        Lod::Level(l) => 1 << 32 | l as u64,
        Lod::Footprint { angle } => 2 << 32 | angle.to_bits() as u64,
    }
}

fn unpack_lod(w: u64) -> Lod {
    match w >> 32 {
        1 => Lod::Level(w as u8),
        2 => Lod::Footprint {
            angle: f32::from_bits(w as u32),
        },
        _ => Lod::Full,
    }
}

/// How a child is held.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Ref<T> {
    /// Outside the volume.
    Empty,
    /// All its voxels (and the layer its cells need) have this value.
    Const(T),
    /// Interior node index.
    Node(u32),
    /// Brick index.
    Brick(u32),
}

/// A child's entry in its parent.
#[derive(Clone, Copy, Debug)]
struct Child<T> {
    min: T,
    max: T,
    rep: T,
    r: Ref<T>,
}

/// A node waiting on the traversal stack.
#[derive(Clone, Copy)]
struct Entry<T> {
    r: Ref<T>,
    rep: T,
    e: u32,
    p: [u32; 3],
    t0: f32,
    t1: f32,
}

/// The node of every exponent on the way down to the current one.
type WalkPath<T> = [(Ref<T>, [u32; 3], T); MAX_E + 1];

/// Sizes of a built octree.
#[derive(Clone, Debug, PartialEq)]
pub struct OctreeReport {
    pub dims: [u64; 3],
    pub levels: u32,
    pub nodes: u64,
    pub bricks: u64,
    pub node_bytes: u64,
    pub brick_bytes: u64,
    /// Nodes + bricks.
    pub body_bytes: u64,
    /// The volume's samples.
    pub raw_bytes: u64,
}

impl OctreeReport {
    pub fn bytes_per_voxel(&self) -> f64 {
        self.body_bytes as f64 / self.dims.iter().product::<u64>() as f64
    }
    pub fn ratio(&self) -> f64 {
        self.body_bytes as f64 / self.raw_bytes as f64
    }
}

impl std::fmt::Display for OctreeReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} levels, {} nodes of {} B, {} bricks of {} B: {:.1} MB = {:.3} of raw {:.1} MB ({:.3} B/voxel)",
            self.levels,
            self.nodes,
            self.node_bytes,
            self.bricks,
            self.brick_bytes,
            self.body_bytes as f64 / 1e6,
            self.ratio(),
            self.raw_bytes as f64 / 1e6,
            self.bytes_per_voxel()
        )
    }
}

/// The branch-on-need min/max octree (module docs).
pub struct Octree<T: Voxel> {
    layout: Layout,
    body: Body,
    root: Child<T>,
    /// Nodes per axis at each exponent.
    grids: Vec<[u64; 3]>,
    query: Query,
    /// The level of detail of traversals ([`pack_lod`]).
    lod: std::sync::atomic::AtomicU64,
    build_seconds: f64,
    disk_bytes: Option<u64>,
}

impl<T: Voxel> Octree<T> {
    /// Build the octree of `volume` in core.
    pub fn build(volume: Arc<Volume<T>>) -> Result<Octree<T>, StructureError> {
        Octree::build_with(volume, &crate::progress::Progress::none())
    }

    /// [`Octree::build`], reporting its progress to `progress`.
    pub fn build_with(
        volume: Arc<Volume<T>>,
        progress: &crate::progress::Progress,
    ) -> Result<Octree<T>, StructureError> {
        let start = Instant::now();
        let (layout, body) = file::build_body_with(&*volume, progress);
        let mut o = Octree::from_parts(layout, Body::Owned(body))?;
        o.build_seconds = start.elapsed().as_secs_f64();
        Ok(o)
    }

    /// Write the octree of `volume` to `path` (temporary name, then renamed).
    pub fn write(volume: &Volume<T>, path: &Path) -> Result<OctreeReport, StructureError> {
        Octree::write_with(volume, path, &crate::progress::Progress::none())
    }

    /// [`Octree::write`], reporting its progress to `progress`.
    pub fn write_with(
        volume: &Volume<T>,
        path: &Path,
        progress: &crate::progress::Progress,
    ) -> Result<OctreeReport, StructureError> {
        let (layout, body) = file::build_body_with(volume, progress);
        file::write(path, &layout, &body)?;
        Ok(report_of(&layout))
    }

    /// Open an `octree` file (memory-mapped; checked and validated).
    pub fn open(path: &Path) -> Result<Octree<T>, StructureError> {
        let start = Instant::now();
        let (layout, body) = file::open::<T>(path)?;
        let mut o = Octree::from_parts(layout, body)?;
        o.disk_bytes = Some(file::HEADER_BYTES as u64 + o.layout.body_len());
        o.build_seconds = start.elapsed().as_secs_f64();
        Ok(o)
    }

    /// Write `volume`'s octree to `path` and open it.
    pub fn build_and_open(volume: &Volume<T>, path: &Path) -> Result<Octree<T>, StructureError> {
        Octree::write(volume, path)?;
        Octree::open(path)
    }

    fn from_parts(layout: Layout, body: Body) -> Result<Octree<T>, StructureError> {
        if let Body::Owned(b) = &body {
            file::validate::<T>(&layout, b, Path::new("<memory>"))?;
        }
        let v = |x: f64| T::from_f32_saturating(x as f32);
        let [mn, mx, rep] = layout.root.map(v);
        let r = if mn < mx {
            Ref::Node(0)
        } else {
            Ref::Const(mn)
        };
        let grids = (0..=layout.root_e).map(|e| layout.grid(e)).collect();
        Ok(Octree {
            root: Child {
                min: mn,
                max: mx,
                rep,
                r,
            },
            layout,
            body,
            grids,
            query: Query::single(0.0),
            lod: std::sync::atomic::AtomicU64::new(pack_lod(Lod::Full)),
            build_seconds: 0.0,
            disk_bytes: None,
        })
    }

    /// Seconds the build (or open) took.
    pub fn build_seconds(&self) -> f64 {
        self.build_seconds
    }

    /// Header fields of the tree.
    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    /// Node and byte counts.
    pub fn report(&self) -> OctreeReport {
        report_of(&self.layout)
    }

    /// Levels of the tree (the root's exponent: LOD levels 1 to `levels - 1` are usable).
    pub fn levels(&self) -> u32 {
        self.layout.root_e
    }

    /// Every voxel, decompressed from the tree.
    pub fn decompress(&self) -> Volume<T> {
        let d = self.layout.volume.dims;
        let n = (d[0] * d[1] * d[2]) as usize;
        let mut out = vec![T::default(); n];
        let od = d.map(|x| x as usize);
        self.fill(
            self.root.r,
            self.root.rep,
            self.layout.root_e,
            [0; 3],
            0,
            [0; 3],
            d,
            &mut out,
            od,
        );
        let mut v = Volume::from_vec(od, [1.0; 3], out).expect("the tree's own dims");
        v.set_spacing(self.layout.volume.spacing)
            .expect("checked spacing");
        v
    }
}

fn report_of(l: &Layout) -> OctreeReport {
    OctreeReport {
        dims: l.volume.dims,
        levels: l.root_e,
        nodes: l.nodes,
        bricks: l.bricks,
        node_bytes: l.node_bytes() as u64,
        brick_bytes: l.brick_bytes() as u64,
        body_bytes: l.body_len(),
        raw_bytes: l.volume.dims.iter().product::<u64>() * l.volume.voxel.size() as u64,
    }
}

impl<T: Voxel> Accelerator for Octree<T> {
    crate::accel::identity_methods!(
        self,
        "octree",
        dims: self.layout.volume.dims.map(|d| d as usize),
        spacing: self.layout.volume.spacing,
    );

    fn memory(&self) -> MemoryReport {
        MemoryReport {
            structure_bytes: self.layout.bricks_offset(),
            voxel_bytes: self.layout.body_len() - self.layout.bricks_offset(),
            disk_bytes: self.disk_bytes,
        }
    }

    fn prepare(&mut self, query: &Query) -> Result<PrepareReport, StructureError> {
        self.query = *query;
        Ok(PrepareReport::default())
    }

    fn query(&self) -> &Query {
        &self.query
    }

    fn intersect<S: Stats>(&self, ray: &Ray, stats: &mut S) -> Outcome {
        let (best, e) = stats.counted(|c| self.walk(ray, c, false));
        self.outcome(ray, &best, e)
    }

    fn occluded<S: Stats>(&self, ray: &Ray, stats: &mut S) -> Visibility {
        let (best, _) = stats.counted(|c| self.walk(ray, c, true));
        best.visibility()
    }

    fn intersect_packet<S: Stats>(&self, rays: &[Ray], out: &mut [Outcome], stats: &mut S) {
        if !self.walks_packets::<S>() {
            return each_ray(rays, out, |ray| self.intersect(ray, stats));
        }
        self.each_packet(rays, out, false, |ray, best| self.outcome(ray, best, 0));
    }

    fn occluded_packet<S: Stats>(&self, rays: &[Ray], out: &mut [Visibility], stats: &mut S) {
        if !self.walks_packets::<S>() {
            return each_ray(rays, out, |ray| self.occluded(ray, stats));
        }
        self.each_packet(rays, out, true, |_, best| best.visibility());
    }

    fn levels_of_detail(&self) -> Option<&dyn LevelsOfDetail> {
        Some(self)
    }
}

impl<T: Voxel> LevelsOfDetail for Octree<T> {
    /// The root's exponent: LOD levels 1 to `levels - 1` are usable.
    fn levels(&self) -> u32 {
        self.layout.root_e
    }

    fn lod(&self) -> Lod {
        unpack_lod(self.lod.load(std::sync::atomic::Ordering::Relaxed))
    }

    fn set_lod(&self, lod: Lod) -> Result<(), StructureError> {
        let lod = match lod {
            Lod::Level(0) => Lod::Full,
            Lod::Level(l) => Lod::Level(l.min(self.layout.root_e.saturating_sub(1).max(1) as u8)),
            Lod::Footprint { angle } if !(angle > 0.0 && angle.is_finite()) => {
                return Err(StructureError::Invalid(format!(
                    "a footprint angle must be positive and finite, not {angle}"
                )))
            }
            other => other,
        };
        self.lod
            .store(pack_lod(lod), std::sync::atomic::Ordering::Relaxed);
        Ok(())
    }
}

/// The catalog's entry for [`Octree`].
pub struct OctreeKind;

impl crate::catalog::Structure for OctreeKind {
    const DESCRIPTOR: crate::catalog::Descriptor = crate::catalog::Descriptor {
        name: "octree",
        summary: "Knoll et al. 2006: a lossless branch-on-need min/max octree, with LOD",
        file: Some(crate::catalog::FileKind {
            magic: file::MAGIC,
            extension: "octree",
        }),
        variants: &[crate::catalog::Variant {
            from_file: true,
            ..crate::catalog::Variant::params("file", "")
        }],
        ..crate::catalog::Descriptor::DEFAULT
    };
    type Accel<T: Voxel> = Octree<T>;
    /// In core: the same body a file holds, in a `Vec<u8>`.
    fn build<T: Voxel>(
        volume: &Arc<Volume<T>>,
        s: &crate::catalog::Settings,
    ) -> Result<Octree<T>, StructureError> {
        Octree::build_with(volume.clone(), &s.progress)
    }
    fn write_file<T: Voxel>(
        volume: &Volume<T>,
        out: &Path,
        s: &crate::catalog::Settings,
    ) -> Result<crate::catalog::Written, StructureError> {
        let start = Instant::now();
        let r = Octree::write_with(volume, out, &s.progress)?;
        Ok(crate::catalog::Written {
            seconds: start.elapsed().as_secs_f64(),
            bytes: r.body_bytes + file::HEADER_BYTES as u64,
            detail: r.to_string(),
        })
    }
    fn file_head(path: &Path) -> Result<crate::catalog::FileHead, StructureError> {
        Ok(file::read_header(path)?.volume.into())
    }
    fn file_info(path: &Path) -> Result<crate::catalog::FileInfo, StructureError> {
        let l = file::read_header(path)?;
        // Opening checks the body's CRC and validates every node and brick.
        struct Opened;
        impl crate::catalog::Visit for Opened {
            type Out = ();
            fn visit<A: Accelerator, T: Voxel>(self, _: A, _: f64) {}
        }
        crate::catalog::open(
            Self::DESCRIPTOR.name,
            path,
            l.volume.voxel,
            &crate::catalog::Settings::default(),
            Opened,
        )?;
        Ok(crate::catalog::FileInfo {
            version: file::VERSION,
            voxel: l.volume.voxel,
            dims: l.volume.dims,
            spacing: l.volume.spacing,
            meta: l.volume.meta.clone(),
            params: vec![
                (
                    "levels",
                    format!("{} (root of {}³ voxels)", l.root_e, 1u64 << l.root_e),
                ),
                ("nodes", l.nodes.to_string()),
                ("bricks", format!("{} of 2³ voxels", l.bricks)),
            ],
            value_range: Some((l.root[0] as f32, l.root[1] as f32)),
            bytes: file::HEADER_BYTES as u64 + l.body_len(),
            checked: vec![
                "header CRC and fields".into(),
                "body CRC".into(),
                "every node and brick validated".into(),
            ],
        })
    }
    fn open_file<T: Voxel>(
        path: &Path,
        _: &crate::catalog::Settings,
    ) -> Result<Octree<T>, StructureError> {
        Octree::open(path)
    }
}

mod hit;
mod packet;
#[cfg(test)]
mod tests;
mod walk;
