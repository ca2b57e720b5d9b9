//! What the rendering tests share: the small `rm` volume they trace and the view settings.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use harness::render::{Camera, Quality, Settings};
use structures::accel::{Accelerator, Query};
use structures::progress::Progress;
use structures::{Grid, GridOptions, GridParams, KdParams, KdTree, Volume, Wald, WaldOptions};

/// The `rm` volume (48×44×40, seed 5) the rendering tests trace.
pub fn volume() -> Arc<Volume<u8>> {
    match harness::datasets::generate("rm", [48, 44, 40], 5, structures::VoxelType::U8).unwrap() {
        structures::AnyVolume::U8(v) => Arc::new(v),
        _ => unreachable!(),
    }
}

/// What a loading test starts from: [`volume`], iso-value 16, `kdtree` of it prepared (the
/// in-core images to compare with) and a fresh folder for the structures' files.
pub struct Scene {
    pub v: Arc<Volume<u8>>,
    pub q: Query,
    pub kd: KdTree<u8>,
    pub dir: tempfile::TempDir,
}

impl Scene {
    pub fn new() -> Scene {
        let v = volume();
        let q = Query::single(16.0);
        let mut kd = KdTree::build(v.clone(), KdParams::default()).unwrap();
        kd.prepare(&q).unwrap();
        let dir = tempfile::tempdir().unwrap();
        Scene { v, q, kd, dir }
    }

    /// The file `v.{ext}` in the folder.
    pub fn path(&self, ext: &str) -> PathBuf {
        self.dir.path().join(format!("v.{ext}"))
    }
}

/// A 40×30 view of `v`: the zoom or the overview, at `quality`.
pub fn settings(v: &Volume<u8>, quality: Quality, zoom: bool) -> Settings {
    let camera = if zoom {
        Camera::zoom(v.dims(), v.spacing())
    } else {
        Camera::overview(v.dims(), v.spacing())
    };
    Settings {
        width: 40,
        height: 30,
        camera,
        quality,
        spacing: v.spacing(),
        counters: false,
        packets: true,
    }
}

/// The `wald` file at `path` opened under `budget` and prepared for `q`.
pub fn open_wald(path: &Path, budget: Option<u64>, q: &Query) -> Wald<u8> {
    let mut w = Wald::<u8>::open(
        path,
        WaldOptions {
            budget_bytes: budget,
            ..WaldOptions::default()
        },
    )
    .unwrap();
    w.prepare(q).unwrap();
    w
}

/// Write the `grid` file of `v` to `path` with bricks of 4³ samples (depth 3, lines of 2
/// samples, 2 lines per brick).
pub fn write_small_brick_grid(v: &Volume<u8>, path: &Path) {
    let params = GridParams {
        depth: 3,
        l1: 2,
        l2: 2,
    };
    structures::grid::build(v, params, path, &Progress::none()).unwrap();
}

/// The `grid` file at `path` opened under a budget of one page (bricks of 4³ samples are read
/// in pages of 4 KiB, 64 to a page) and prepared for `q`.
pub fn open_grid_one_page(path: &Path, q: &Query) -> Grid<u8> {
    let mut g = Grid::<u8>::open(
        path,
        GridOptions {
            budget_bytes: Some(4096),
        },
    )
    .unwrap();
    g.prepare(q).unwrap();
    g
}
