//! What the rendering tests share: the small `rm` volume they trace and the view settings.

use std::path::Path;
use std::sync::Arc;

use harness::render::{Camera, Quality, Settings};
use structures::accel::{Accelerator, Query};
use structures::{GridParams, Volume, Wald, WaldOptions};

/// The `rm` volume (48×44×40, seed 5) the rendering tests trace.
pub fn volume() -> Arc<Volume<u8>> {
    match harness::datasets::generate("rm", [48, 44, 40], 5, structures::VoxelType::U8).unwrap() {
        structures::AnyVolume::U8(v) => Arc::new(v),
        _ => unreachable!(),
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
    structures::grid::build(v, params, path).unwrap();
}
