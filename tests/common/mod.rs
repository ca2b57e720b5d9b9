//! What the rendering tests share: the small `rm` volume they trace and the view settings.

use std::sync::Arc;

use harness::render::{Camera, Quality, Settings};
use structures::Volume;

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
