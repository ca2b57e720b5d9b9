//! Images: a frame as 8-bit sRGB, counter heat maps, image differences, and PNG files.

use std::path::Path;

use structures::accel::RayCounters;
use structures::volume::VolumeError;

use super::Frame;

fn to_srgb8(v: f32) -> u8 {
    let v = v.clamp(0.0, 1.0);
    let s = if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    };
    (s * 255.0 + 0.5) as u8
}

impl Frame {
    /// The frame as an 8-bit sRGB image.
    pub fn to_image(&self) -> image::RgbImage {
        image::RgbImage::from_fn(self.width as u32, self.height as u32, |x, y| {
            let c = self.rgb[y as usize * self.width + x as usize];
            image::Rgb([to_srgb8(c[0]), to_srgb8(c[1]), to_srgb8(c[2])])
        })
    }

    /// A heat map of one per-pixel counter (`None` when counters were not kept), scaled to the
    /// frame's maximum; black is zero.
    pub fn heat_map(&self, counter: fn(&RayCounters) -> u32) -> Option<image::RgbImage> {
        let cs = self.counters.as_ref()?;
        let max = cs.iter().map(counter).max().unwrap_or(0).max(1) as f32;
        Some(image::RgbImage::from_fn(
            self.width as u32,
            self.height as u32,
            |x, y| {
                let v = counter(&cs[y as usize * self.width + x as usize]) as f32 / max;
                image::Rgb(heat(v))
            },
        ))
    }

    /// Root-mean-square difference of two frames' colours (8-bit sRGB units) and the fraction
    /// of pixels that differ by more than 1/255 in some channel ([`image_difference`]).
    pub fn difference(&self, other: &Frame) -> (f64, f64) {
        image_difference(&self.to_image(), &other.to_image())
    }
}

/// Root-mean-square difference of two images of the same size (8-bit units) and the fraction
/// of pixels that differ by more than 1 in some channel.
pub fn image_difference(a: &image::RgbImage, b: &image::RgbImage) -> (f64, f64) {
    assert_eq!(a.dimensions(), b.dimensions(), "images of different sizes");
    let mut se = 0.0f64;
    let mut wrong = 0usize;
    for (p, q) in a.pixels().zip(b.pixels()) {
        let mut differs = false;
        for c in 0..3 {
            let d = p[c] as f64 - q[c] as f64;
            se += d * d;
            differs |= d.abs() > 1.0;
        }
        wrong += differs as usize;
    }
    let n = (a.width() as f64 * a.height() as f64).max(1.0);
    ((se / (3.0 * n)).sqrt(), wrong as f64 / n)
}

/// A perceptually ordered dark-to-bright colour ramp (black, purple, orange, yellow-white).
pub fn heat(v: f32) -> [u8; 3] {
    const STOPS: [(f32, [f32; 3]); 5] = [
        (0.0, [0.0, 0.0, 0.0]),
        (0.25, [0.30, 0.05, 0.45]),
        (0.5, [0.75, 0.20, 0.35]),
        (0.75, [0.98, 0.55, 0.10]),
        (1.0, [0.99, 0.98, 0.75]),
    ];
    let v = v.clamp(0.0, 1.0);
    for w in STOPS.windows(2) {
        let ((a, ca), (b, cb)) = (w[0], w[1]);
        if v <= b {
            let s = (v - a) / (b - a);
            let c: [f32; 3] = std::array::from_fn(|i| ca[i] + (cb[i] - ca[i]) * s);
            return c.map(|x| (x * 255.0 + 0.5) as u8);
        }
    }
    [252, 250, 191]
}

/// Save an image as PNG with [`write_atomically`](structures::volume::write_atomically): under
/// a temporary name, then renamed into place. On an error the file that was there is unchanged
/// and no temporary file is left.
pub fn save_png(img: &image::RgbImage, path: &Path) -> Result<(), VolumeError> {
    structures::volume::write_atomically(path, |w| {
        img.write_to(w, image::ImageFormat::Png)
            .map_err(std::io::Error::other)
    })
}
