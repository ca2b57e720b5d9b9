//! `isoaccel hits`: the first hits of the rays of a CSV file, as CSV.

use std::path::{Path, PathBuf};
use structures::accel::Tracing;

use anyhow::{anyhow, bail, Context, Result};
use glam::Vec3;
use serde::Serialize;
use structures::accel::{Accelerator, Outcome, Query};
use structures::{Ray, Voxel};

use super::shared::{
    check_structure, open_input, query_of, stored_isos, trace_options, warn_iso_range, Stamp,
};
use crate::io::{ensure_parent, write_csv};
use crate::registry::{self, Source, Visit};
use crate::HitsArgs;

#[derive(Debug, Serialize)]
pub(super) struct HitRow {
    ray: usize,
    pub(super) hit: u8,
    t: Option<f32>,
    x: Option<f32>,
    y: Option<f32>,
    z: Option<f32>,
    ci: Option<u32>,
    cj: Option<u32>,
    ck: Option<u32>,
    lod: Option<u8>,
    // New columns go at the end (programs read the ones before by position).
    /// Index of the hit's iso-value in `--iso`.
    iso: Option<u8>,
    /// The unit normal at the hit (towards increasing values; zero where the gradient vanishes).
    nx: Option<f32>,
    ny: Option<f32>,
    nz: Option<f32>,
}

impl HitRow {
    /// The row of ray number `ray`; an error for a ray whose data is missing.
    pub(super) fn of(ray: usize, o: &Outcome) -> Result<HitRow> {
        Ok(match o {
            Outcome::Hit(h) => HitRow {
                ray,
                hit: 1,
                t: Some(h.t),
                x: Some(h.position.x),
                y: Some(h.position.y),
                z: Some(h.position.z),
                ci: Some(h.cell[0]),
                cj: Some(h.cell[1]),
                ck: Some(h.cell[2]),
                lod: Some(h.lod),
                iso: Some(h.iso_index),
                nx: Some(h.normal.x),
                ny: Some(h.normal.y),
                nz: Some(h.normal.z),
            },
            Outcome::Miss => HitRow {
                ray,
                hit: 0,
                t: None,
                x: None,
                y: None,
                z: None,
                ci: None,
                cj: None,
                ck: None,
                lod: None,
                iso: None,
                nx: None,
                ny: None,
                nz: None,
            },
            Outcome::Missing => bail!("ray {ray}: data still missing at full residency"),
        })
    }
}

pub(super) fn read_rays(path: &Path) -> Result<Vec<Ray>> {
    let mut r = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .flexible(true) // a row with the wrong number of fields gets the message below
        .from_path(path)
        .with_context(|| format!("opening {}", path.display()))?;
    let headers = r.headers()?.clone();
    let want = ["ox", "oy", "oz", "dx", "dy", "dz"];
    if headers.iter().collect::<Vec<_>>() != want {
        bail!(
            "{}: header must be `{}`, found `{}`",
            path.display(),
            want.join(","),
            headers.iter().collect::<Vec<_>>().join(",")
        );
    }
    let mut rays = Vec::new();
    for (n, record) in r.records().enumerate() {
        let at = || format!("{}: ray {n} (line {})", path.display(), n + 2);
        let record = record.with_context(at)?;
        if record.len() != want.len() {
            bail!(
                "{}: has {} fields, expected {}",
                at(),
                record.len(),
                want.len()
            );
        }
        let mut vals = [0f32; 6];
        for ((v, field), column) in vals.iter_mut().zip(record.iter()).zip(want) {
            *v = field
                .parse()
                .map_err(|_| anyhow!("{}: {column} is `{field}`, not a number", at()))?;
            if !v.is_finite() {
                bail!("{}: {column} is `{field}`, not a finite number", at());
            }
        }
        let [ox, oy, oz, dx, dy, dz] = vals;
        // `Ray::new` flushes subnormal components to zero (the contract), so a direction of
        // subnormals only is zero too.
        let ray = Ray::infinite(Vec3::new(ox, oy, oz), Vec3::new(dx, dy, dz));
        if ray.dir == Vec3::ZERO {
            bail!(
                "{}: the direction (dx,dy,dz) is zero (components below {:e} count as zero)",
                at(),
                f32::MIN_POSITIVE
            );
        }
        rays.push(ray);
    }
    Ok(rays)
}

struct HitsJob {
    rays: Vec<Ray>,
    query: Query,
    out: PathBuf,
}

impl Visit for HitsJob {
    type Out = Result<()>;
    fn visit<A: Accelerator, T: Voxel>(self, mut acc: A, _src: Source) -> Result<()> {
        use rayon::prelude::*;
        acc.prepare(&self.query)?;
        // At full residency: structures that load everything a query needs (treelet) finish
        // loading first; a ray whose data is missing is traced again once it is loaded.
        if !acc.wait_complete(std::time::Duration::from_secs(24 * 3600)) {
            if let Some(why) = acc.load_error() {
                bail!("{}: loading failed: {why}", acc.name());
            }
            bail!(
                "{}: loading stopped before it was complete ({} of {} levels); is --memory too \
                 small?",
                acc.name(),
                acc.residency().lod_loaded,
                acc.residency().lod_levels
            );
        }
        let outcomes: Vec<Outcome> = self
            .rays
            .par_iter()
            .map(|r| {
                harness::conformance::trace_complete(&acc, r, harness::conformance::TRACE_TRIES)
            })
            .collect();
        if let Some(why) = acc.load_error() {
            bail!("{}: loading failed: {why}", acc.name());
        }
        let writing = || format!("writing {}", self.out.display());
        let rows = outcomes
            .iter()
            .enumerate()
            .map(|(ray, o)| HitRow::of(ray, o))
            .collect::<Result<Vec<_>>>()
            .with_context(writing)?;
        let hits = rows.iter().filter(|r| r.hit == 1).count();
        write_csv(&self.out, &rows).with_context(writing)?;
        println!(
            "{}: {} rays, {} hits ({})",
            self.out.display(),
            self.rays.len(),
            hits,
            acc.name()
        );
        Ok(())
    }
}

pub fn hits(a: HitsArgs) -> Result<()> {
    if let Some(mode) = a.distributed.distributed {
        return super::distributed::hits(&a, mode);
    }
    crate::distributed::local_path(&a.traced.input.volume, None)?;
    check_structure(&a.traced)?;
    query_of(&a.isos.iso)?;
    let rays = read_rays(&a.rays)?;
    let stamp = Stamp::take(&a.traced.input.volume)?;
    let input = open_input(&a.traced.input)?;
    let query = query_of(&stored_isos(&input, &a.isos.iso))?;
    warn_iso_range(&input, &a.traced.input.volume, &a.isos.iso);
    ensure_parent(&a.out)?;
    registry::with_structure(
        a.traced.structure.as_deref(),
        input,
        &trace_options(&a.traced)?,
        HitsJob {
            rays,
            query,
            out: a.out.clone(),
        },
    )??;
    stamp.check()
}
