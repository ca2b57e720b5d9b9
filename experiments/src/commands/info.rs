//! `isoaccel info`: a volume's dims, voxel type, spacing, value range and histogram; or a
//! structure file's header (format version, dims, voxel type, parameters, bytes) with every
//! checksum of the file checked.

use std::path::Path;

use anyhow::{bail, Result};
use structures::volume::VolumeMeta;
use structures::{with_volume, Volume, Voxel};

use super::shared::{open_volume, regular_file};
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

/// Print a structure file's header; `false` when `path` is no structure file.
fn structure_file(path: &Path, a: &InfoArgs) -> Result<bool> {
    let Some((d, f)) = structures::catalog::file_info(path)? else {
        return Ok(false);
    };
    if a.raw.dims.is_some() || a.raw.voxel.is_some() || a.raw.big_endian {
        bail!(
            "{}: is a {} file, whose header gives its layout; --dims, --voxel and --big-endian \
             are for .raw files only (drop those flags)",
            path.display(),
            d.name
        );
    }
    let [x, y, z] = f.dims;
    println!("file:       {}", path.display());
    println!(
        "structure:  {} ({}), file format version {}",
        d.name, d.summary, f.version
    );
    println!(
        "dims:       {x} × {y} × {z} ({} samples)",
        (x as u128) * (y as u128) * (z as u128)
    );
    println!("voxel:      {}", f.voxel);
    println!(
        "spacing:    {} {} {}",
        f.spacing[0], f.spacing[1], f.spacing[2]
    );
    placement(&f.meta, 12);
    if let Some(p) = f.meta.part {
        let (c0, c1) = p.owned_layers();
        let (first, end) = p.sample_layers();
        println!(
            "part:       {}/{} of a volume of {} × {} × {} samples: cell layers {c0}..{c1} along z, \
             from its samples {first}..{end} (render --distributed data)",
            p.index, p.count, p.dims[0], p.dims[1], p.dims[2]
        );
    }
    if let Some((lo, hi)) = f.value_range {
        range(&f.meta, lo, hi, 12);
    }
    for (k, v) in &f.params {
        println!("{:<11} {v}", format!("{k}:"));
    }
    println!("file bytes: {} ({:.1} MB)", f.bytes, f.bytes as f64 / 1e6);
    println!("checksums:  OK ({})", f.checked.join(", "));
    Ok(true)
}

/// The stored value range `lo .. hi`, in the file's units (and stored, when they differ);
/// the label padded to `w` columns.
fn range(m: &VolumeMeta, lo: f32, hi: f32, w: usize) {
    let label = format!("{:<w$}", "range: ");
    if m.value_offset() != 0.0 {
        println!(
            "{label}{} .. {} (in the file's units; stored {lo} .. {hi})",
            m.file_value(lo),
            m.file_value(hi)
        );
    } else {
        println!("{label}{lo} .. {hi}");
    }
}

/// The volume's file type when it is converted on load, and where it sits in world space,
/// and what of it the commands use; labels padded to `w` columns.
fn placement(m: &VolumeMeta, w: usize) {
    let line = |label: &str, text: String| println!("{:<w$}{text}", format!("{label}: "));
    if !m.file_type.is_native() {
        line(
            "file type",
            format!(
                "{} ({}); iso-values are in the file's units",
                m.file_type,
                m.file_type.conversion()
            ),
        );
    }
    if !m.placed {
        line(
            "world",
            "origin 0 0 0, axes along x, y, z (the file gives no placement)".into(),
        );
        return;
    }
    let o = m.origin;
    line("origin", format!("{} {} {}", o[0], o[1], o[2]));
    for (c, axis) in ["i", "j", "k"].iter().enumerate() {
        let d = &m.directions;
        line(
            &format!("axis {axis}"),
            format!(
                "{} {} {} (world step of one voxel)",
                d[0][c], d[1][c], d[2][c]
            ),
        );
    }
    if m.is_axis_aligned() {
        line(
            "world",
            "axis-aligned; render's --eye/--target are world coordinates".into(),
        );
    } else {
        line(
            "world",
            format!(
                "rotated{}: rendered in the volume's own frame, with --eye/--target mapped \
                 into it; hits are in voxel space",
                if m.determinant() < 0.0 {
                    " and mirrored"
                } else {
                    ""
                }
            ),
        );
    }
}

pub fn info(a: InfoArgs) -> Result<()> {
    let path = match (&a.file, &a.volume) {
        (Some(p), None) | (None, Some(p)) => p.clone(),
        // clap's group allows exactly one of them.
        _ => bail!("give the file once: as `info FILE` or `info --volume FILE`"),
    };
    regular_file(&path)?;
    if structure_file(&path, &a)? {
        return Ok(());
    }
    let v = open_volume(&path, &a.raw)?;
    let d = v.dims();
    let s = v.spacing();
    let (lo, hi) = v.value_range_f32();
    let meta = v.meta().clone();
    let n = d[0] * d[1] * d[2];
    println!("file:     {}", path.display());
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
    placement(&meta, 10);
    println!(
        "storage:  {}",
        if v.is_mapped() {
            "memory-mapped file"
        } else {
            "in memory"
        }
    );
    range(&meta, lo, hi, 10);
    let bins = 16;
    let h = with_volume!(&v, vol => histogram(vol, lo, hi, bins));
    let max = *h.iter().max().unwrap_or(&1).max(&1);
    println!("histogram ({bins} bins of {:.4}):", (hi - lo) / bins as f32);
    for (b, &c) in h.iter().enumerate() {
        let from = meta.file_value(lo + (hi - lo) * b as f32 / bins as f32);
        let bar = "#".repeat(((c as f64 / max as f64) * 50.0).round() as usize);
        println!("  {from:>12.4}  {c:>12}  {bar}");
    }
    Ok(())
}
