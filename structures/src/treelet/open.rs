//! Opening a treelet file: the header and CRC table checked, the level table turned into the
//! traversal's per-level constants, the page cache and the loader started.

use std::path::Path;
use std::sync::atomic::AtomicU32;
use std::sync::{Arc, Mutex};

use super::layout::{self, RECORD_HEAD};
use super::loader::{Swept, TreeletSweep};
use super::{specialised, LevelTraversal, Shared, Treelet, TreeletOptions, Walk, PAGE};
use crate::accel::{Query, StructureError};
use crate::ooc::{BlockingCache, CacheConfig, PageCrcs, PagedFile, Sweeper};
use crate::volume::Voxel;

impl<T: Voxel> Treelet<T> {
    /// Open a treelet file; its voxel type must be `T`. Checks the header and the CRC table;
    /// data pages are checked as they are loaded.
    pub fn open(path: &Path, options: TreeletOptions) -> Result<Treelet<T>, StructureError> {
        let header = layout::read_header(path)?;
        let header_quant = header.quant;
        let bad = |why: String| StructureError::Format {
            path: path.to_path_buf(),
            why,
        };
        let g = &header.geometry;
        crate::format::check_voxel::<T>(path, g.voxel)?;
        let file = PagedFile::open_with_page_size(path, PAGE)?;
        let table = file
            .read_at(PAGE..g.data_offset as usize)
            .map_err(|source| StructureError::Io {
                path: path.to_path_buf(),
                source,
            })?;
        if crc32fast::hash(&table) != header.crc_table_crc {
            return Err(bad("page checksum table is corrupted".into()));
        }
        let checked_pages = g.data_pages() as usize;
        let crcs = PageCrcs::from_le_bytes(
            (g.data_offset / PAGE as u64) as usize,
            &table[..4 * checked_pages],
        );
        // The cache evicts pages of earlier queries only (a query's pages are noted as used in
        // its epoch: `keep_epoch`), least recently queried first, to stay within the budget;
        // the sweep keeps the current query's pages within it. The top treelet is always
        // loaded, so the cache's budget is at least its pages.
        let top_pages = {
            let l = &g.levels[0];
            let o = l.record_offset(0);
            (o + l.record - 1) / PAGE as u64 - o / PAGE as u64 + 1
        };
        let cache = BlockingCache::new(
            file,
            CacheConfig {
                crcs: Some(crcs),
                budget_bytes: options.budget_bytes.map(|b| b.max(top_pages * PAGE as u64)),
                keep_epoch: true,
                ..CacheConfig::default()
            },
        )?;
        let s = &g.schedule;
        let vs = g.voxel.size();
        let n = g.levels.len();
        let rt: Vec<LevelTraversal> = g
            .levels
            .iter()
            .enumerate()
            .map(|(t, l)| {
                let bx = l.block[0] as usize * vs;
                let by = l.block[1] as usize * bx;
                LevelTraversal {
                    root: l.root,
                    bottom: l.bottom(),
                    finest: t == n - 1,
                    root_splits: s.depths_at(l.root as usize),
                    bottom_splits: s.depths_at(l.bottom() as usize),
                    voxels: RECORD_HEAD + l.stored_nodes as usize * vs,
                    strides: [vs, bx, by],
                    per_page_magic: if l.per_page > 0 {
                        (1u128 << 64).div_ceil(l.per_page as u128)
                    } else {
                        0
                    },
                    layout: *l,
                }
            })
            .collect();
        let kd_levels = s.levels() + 1;
        let mut root_of = [u32::MAX; crate::kdtree::core::MAX_LEVELS + 1];
        debug_assert!(kd_levels <= root_of.len());
        for (t, l) in g.levels.iter().enumerate() {
            root_of[l.root as usize] = t as u32;
        }
        if n > specialised::MAX_TREELET_LEVELS {
            return Err(bad(format!(
                "{n} treelet levels (at most {})",
                specialised::MAX_TREELET_LEVELS
            )));
        }
        let mut splits = [(0u8, 0u8); crate::kdtree::core::MAX_LEVELS + 1];
        for (l, slot) in splits.iter_mut().enumerate().take(s.levels()) {
            let a = s.axis(l);
            *slot = (a as u8, s.depths_at(l)[a] as u8 + 1);
        }
        let shared = Arc::new(Shared {
            cache,
            checked_pages,
            rt,
            budget: options.budget_bytes,
            frame_levels: AtomicU32::new(1),
            cap: AtomicU32::new(u32::MAX),
            report: Mutex::new(Swept::default()),
            needed: Mutex::new(Vec::new()),
            #[cfg(feature = "fault-injection")]
            hold: std::sync::atomic::AtomicBool::new(false),
            header,
        });
        let step = TreeletSweep {
            shared: shared.clone(),
            current: Vec::new(),
            pages: 0,
        };
        let loader =
            Sweeper::new(n as u32, "treelet-loader", step).map_err(|e| StructureError::Io {
                path: path.to_path_buf(),
                source: e,
            })?;
        let mut t = Treelet {
            shared,
            root_of,
            code_ranges: Box::new(std::array::from_fn(|b| header_quant.read(&[b as u8], 1))),
            splits,
            code_in_query: Box::new([false; 256]),
            walk: Walk::default(),
            query: Query::single(0.0),
            loader,
            _voxel: std::marker::PhantomData,
        };
        t.set_query(Query::single(0.0));
        Ok(t)
    }
}
