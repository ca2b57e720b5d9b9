//! Write PNG previews of a data set: the x–z slice at mid-y, the x–y slice at mid-z and the
//! maximum projection along y, as 8-bit grey images.
//!
//! `cargo run -p harness --example dataset_preview -- NAME N [SEED] [OUT_PREFIX]`

use harness::datasets;
use structures::volume::{AnyVolume, VoxelType};

mod common;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = common::args(2, "usage: dataset_preview NAME N [SEED] [OUT_PREFIX]");
    let name = &args[0];
    let n: usize = args[1].parse()?;
    let seed: u64 = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(1);
    let prefix = args
        .get(3)
        .cloned()
        .unwrap_or_else(|| format!("/tmp/{name}-{n}"));
    let AnyVolume::U8(v) = datasets::generate(name, [n, n, n], seed, VoxelType::U8)? else {
        unreachable!("asked for u8")
    };
    let save = |suffix: &str, f: &dyn Fn(u32, u32) -> u8| -> Result<(), image::ImageError> {
        let img = image::GrayImage::from_fn(n as u32, n as u32, |x, y| image::Luma([f(x, y)]));
        let path = format!("{prefix}-{suffix}.png");
        img.save(&path)?;
        println!("{path}");
        Ok(())
    };
    let top = n as u32 - 1;
    save("xz", &|x, y| v.get(x as usize, n / 2, (top - y) as usize))?;
    save("xy", &|x, y| v.get(x as usize, y as usize, n / 2))?;
    save("mip-y", &|x, y| {
        (0..n)
            .map(|j| v.get(x as usize, j, (top - y) as usize))
            .max()
            .unwrap_or(0)
    })?;
    let iso = datasets::default_iso(name, VoxelType::U8);
    save("iso-xz", &|x, y| {
        if (v.get(x as usize, n / 2, (top - y) as usize) as f32) < iso {
            0
        } else {
            255
        }
    })?;
    Ok(())
}
