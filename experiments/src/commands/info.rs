//! `isoaccel info`: a volume's dims, voxel type, spacing, value range and histogram.

use anyhow::Result;
use structures::{with_volume, Volume, Voxel};

use super::shared::open_volume;
use crate::InfoArgs;

fn histogram<T: Voxel>(v: &Volume<T>, lo: f32, hi: f32, bins: usize) -> Vec<u64> {
    let mut h = vec![0u64; bins];
    let span = (hi - lo).max(f32::MIN_POSITIVE);
    for &x in v.data() {
        let b = (((x.to_f32() - lo) / span) * bins as f32) as usize;
        h[b.min(bins - 1)] += 1;
    }
    h
}

pub fn info(a: InfoArgs) -> Result<()> {
    let v = open_volume(&a.file, a.dims, a.voxel, a.big_endian)?;
    let d = v.dims();
    let s = v.spacing();
    let (lo, hi) = v.value_range_f32();
    let n = d[0] * d[1] * d[2];
    println!("file:     {}", a.file.display());
    println!(
        "dims:     {} × {} × {} ({} samples, {} cells)",
        d[0],
        d[1],
        d[2],
        n,
        (d[0] - 1) * (d[1] - 1) * (d[2] - 1)
    );
    println!(
        "voxel:    {} ({} bytes each, {:.1} MB)",
        v.voxel_type(),
        v.voxel_type().size(),
        (n * v.voxel_type().size()) as f64 / 1e6
    );
    println!("spacing:  {} {} {}", s[0], s[1], s[2]);
    println!(
        "storage:  {}",
        if v.is_mapped() {
            "memory-mapped file"
        } else {
            "in memory"
        }
    );
    println!("range:    {lo} .. {hi}");
    let bins = 16;
    let h = with_volume!(&v, vol => histogram(vol, lo, hi, bins));
    let max = *h.iter().max().unwrap_or(&1).max(&1);
    println!("histogram ({bins} bins of {:.4}):", (hi - lo) / bins as f32);
    for (b, &c) in h.iter().enumerate() {
        let from = lo + (hi - lo) * b as f32 / bins as f32;
        let bar = "#".repeat(((c as f64 / max as f64) * 50.0).round() as usize);
        println!("  {from:>12.4}  {c:>12}  {bar}");
    }
    Ok(())
}
