use super::shade::background;
use super::*;
use glam::Vec3;
use std::sync::Arc;
use structures::{Query, Reference, Volume};

fn sphere_ref() -> Reference<f32> {
    let c = Vec3::splat(8.0);
    let v = Volume::<f32>::from_fn([17, 17, 17], |i, j, k| {
        (Vec3::new(i as f32, j as f32, k as f32) - c).length()
    })
    .unwrap();
    let mut r = Reference::new(Arc::new(v));
    structures::Accelerator::prepare(&mut r, &Query::single(5.0)).unwrap();
    r
}

/// A `width`×`height` view of [`sphere_ref`] by `camera` (`Camera::overview` or `zoom`), with
/// packets.
fn sphere_view(
    width: usize,
    height: usize,
    camera: fn([usize; 3], [f32; 3]) -> Camera,
    quality: Quality,
    counters: bool,
) -> Settings {
    Settings {
        width,
        height,
        camera: camera([17; 3], [1.0; 3]),
        quality,
        spacing: [1.0; 3],
        counters,
        packets: true,
    }
}

#[test]
fn sphere_frame_hits_the_middle_not_the_corners() {
    let r = sphere_ref();
    let s = sphere_view(40, 30, Camera::overview, Quality::Lq, true);
    let f = render_frame(&r, &s, 0);
    let centre = f.rgb[15 * 40 + 20];
    assert_ne!(centre, background(15, 30), "centre pixel misses the sphere");
    assert_eq!(f.rgb[0], background(0, 30), "corner pixel hits something");
    assert!(f.hits > 40 && f.hits < 600, "{} hits", f.hits);
    assert_eq!(f.missing, 0);
    let cs = f.counters.as_ref().unwrap();
    assert!(cs[15 * 40 + 20].cells > 0);
    assert_eq!(f.totals.rays, 1200);
    assert!(f.heat_map(|c| c.nodes).is_some());
}

#[test]
fn hq_accumulates_and_traces_shadow_rays() {
    let r = sphere_ref();
    let s = sphere_view(24, 24, Camera::overview, Quality::Hq, false);
    let mut seen = 0;
    let until = Completion {
        max_rounds: 1,
        wait: std::time::Duration::ZERO,
    };
    let p = render_progressive(&r, &s, 4, until, |_, _| seen += 1);
    assert_eq!(seen, 4);
    assert_eq!(p.rounds, [1; 4], "in-core frames take one round each");
    let f = p.frame;
    assert!(f.rays > 4 * 24 * 24, "no shadow rays: {}", f.rays);
}

#[test]
fn difference_of_identical_frames_is_zero() {
    let r = sphere_ref();
    let s = sphere_view(16, 16, Camera::zoom, Quality::Lq, false);
    let a = render_frame(&r, &s, 0);
    let b = render_frame(&r, &s, 0);
    assert_eq!(a.difference(&b), (0.0, 0.0));
    let mut c = b.clone();
    c.rgb[0] = [1.0, 1.0, 1.0];
    let (rmse, wrong) = a.difference(&c);
    assert!(rmse > 0.0 && (wrong - 1.0 / 256.0).abs() < 1e-12);
}

#[test]
fn save_png_replaces_the_file_whole_or_not_at_all() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("a.png");
    let img = ::image::RgbImage::from_pixel(3, 2, ::image::Rgb([10, 20, 30]));
    save_png(&img, &path).unwrap();
    let back = ::image::open(&path).unwrap().to_rgb8();
    assert_eq!(back, img);
    // An image the encoder refuses (no pixels) leaves the old file and no temporary file.
    let before = std::fs::read(&path).unwrap();
    assert!(save_png(&::image::RgbImage::new(0, 0), &path).is_err());
    assert_eq!(std::fs::read(&path).unwrap(), before);
    let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().flatten().collect();
    assert_eq!(names.len(), 1, "{names:?}");
}
