//! The renderer: a pinhole camera, rayon over 16×16 tiles, LQ (diffuse headlight) and HQ (Phong
//! with shadow rays to an area light, soft shadows accumulated over frames as the paper's
//! Figure 4), pixels whose data is not loaded painted red, and per-pixel counter images (as
//! pbrt's pixel statistics).
//!
//! The camera lives in world space (voxel space × spacing); rays are mapped to voxel space for
//! the structures, which keeps their t (a linear map), and normals are mapped back.
//!
//! Its rooms: `camera` (the camera, the world box, a view's rays), `shade` (LQ/HQ shading, the
//! area light and its jitter, the background), `frame` (what to render, frames, the tile loop,
//! progressive and out-of-core rendering), `distributed` (a frame over the parts of a volume,
//! and the pixels of shared tiles, for rendering over several processes) and `image` (sRGB,
//! heat maps, differences, PNG). Every
//! item is re-exported here, so `harness::render::X` names it whichever room it lives in.

mod camera;
mod distributed;
mod frame;
mod image;
mod shade;

pub use camera::{view_ray_blocks, view_rays, world_box, Camera, Pixels, PACKET_H, PACKET_W};
pub use distributed::{
    assemble, combine_pixels, pixel_words, render_parts_until_complete, Group, LocalGroup,
    PixelWords,
};
pub use frame::{
    progressive_over, render_complete, render_frame, render_frame_until_complete,
    render_progressive, render_progressive_from, render_share_until_complete,
    render_until_complete, Complete, Completion, Frame, Incomplete, Progressive, Settings, Share,
    PIXEL_BACKGROUND, PIXEL_HIT, PIXEL_MISSING, STALL_ROUNDS, TILE,
};
pub use image::{heat, image_difference, save_png};
pub use shade::Quality;

#[cfg(test)]
mod tests;
