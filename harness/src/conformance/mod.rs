//! The identical-hits check: test volumes, iso-values and rays made from a seed, the
//! brute-force oracle that tests every cell, and the bit-for-bit comparison of outcomes.
//!
//! `tests/conformance.rs` drives these with proptest for every structure; `isoaccel compare`
//! uses them for its identical-hits column. Everything here is deterministic from its seed.

mod generate;
mod parts;
mod sampling;
#[cfg(test)]
mod tests;
pub mod tolerance;

use glam::Vec3;
use structures::accel::Tracing;
use structures::accel::{Accelerator, BestHit, NoStats, Outcome, PerRay, Query, Visibility};
use structures::catalog::{self, Settings};
use structures::cell::{cell_interval, corners_span, intersect_cell_query, normal_at};
use structures::{AnyVolume, Ray, Volume, Voxel, VoxelType};

pub use self::generate::{
    from_unit, ray_bundle, test_query, test_ray, test_rays, test_volume, RayKind, Rng, VolumeKind,
    BUNDLE,
};
pub use self::parts::{check_parts, face_rays};
pub use self::sampling::{
    agrees_with_sampling, boundary_tolerance, sampled_crossings, SampledCrossing, SAMPLES_PER_CELL,
};

/// The contract's first hit found by testing every cell of the volume: the oracle against
/// which `reference` itself is checked.
pub fn brute_force<T: Voxel>(volume: &Volume<T>, query: &Query, ray: &Ray) -> Outcome {
    let mut best = BestHit::new();
    let cd = volume.cell_dims();
    for k in 0..cd[2] as u32 {
        for j in 0..cd[1] as u32 {
            for i in 0..cd[0] as u32 {
                let cell = [i, j, k];
                let corners = volume.cell_corners(cell);
                if !corners_span(&corners, query) {
                    continue;
                }
                if let Some((t, iso)) = intersect_cell_query(ray, cell, &corners, query) {
                    best.offer(t, cell, iso);
                }
            }
        }
    }
    best.outcome(ray, |cell, p| Some(normal_at(volume, cell, p)))
}

/// How many cells of `volume` the ray passes through ([`cell_interval`]) whose corner values
/// span one of the query's iso-values: the most cells a structure may hand the solver for the
/// ray (its `cells` counter), as each such cell is handed over at most once and no other is.
pub fn cells_passed<T: Voxel>(volume: &Volume<T>, query: &Query, ray: &Ray) -> u32 {
    let cd = volume.cell_dims();
    let mut n = 0;
    for k in 0..cd[2] as u32 {
        for j in 0..cd[1] as u32 {
            for i in 0..cd[0] as u32 {
                let cell = [i, j, k];
                if cell_interval(ray, cell).is_some()
                    && corners_span(&volume.cell_corners(cell), query)
                {
                    n += 1;
                }
            }
        }
    }
    n
}

/// `Ok` when two outcomes are identical bit for bit (t, cell, LOD, iso index, position and
/// normal); otherwise a description of the difference.
pub fn same_outcome(got: &Outcome, want: &Outcome) -> Result<(), String> {
    fn bits(v: Vec3) -> [u32; 3] {
        [v.x.to_bits(), v.y.to_bits(), v.z.to_bits()]
    }
    match (got, want) {
        (Outcome::Hit(a), Outcome::Hit(b)) => {
            if a.t.to_bits() == b.t.to_bits()
                && a.cell == b.cell
                && a.lod == b.lod
                && a.iso_index == b.iso_index
                && bits(a.position) == bits(b.position)
                && bits(a.normal) == bits(b.normal)
            {
                Ok(())
            } else {
                Err(format!("hit differs: got {a:?}, want {b:?}"))
            }
        }
        (a, b) if a == b => Ok(()),
        (a, b) => Err(format!("outcome differs: got {a:?}, want {b:?}")),
    }
}

/// Cases per property of a property test: `PROPTEST_CASES` when it is set to a number, else
/// `default`.
pub fn proptest_cases(default: u32) -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// Trace `ray` until its outcome is not [`Outcome::Missing`]: out-of-core structures load what
/// a missing ray asked for, and [`Tracing::wait_complete`] waits for that. Gives up (and
/// returns `Missing`) after `tries` rounds.
pub fn trace_complete<A: Accelerator>(acc: &A, ray: &Ray, tries: usize) -> Outcome {
    ray_complete(acc, tries, Outcome::Missing, || {
        acc.intersect(ray, &mut NoStats)
    })
}

/// [`trace_complete`] for shadow rays.
pub fn occluded_complete<A: Accelerator>(acc: &A, ray: &Ray, tries: usize) -> Visibility {
    ray_complete(acc, tries, Visibility::Missing, || {
        acc.occluded(ray, &mut NoStats)
    })
}

/// What `trace` gives for one ray, traced again while it is `missing` (see
/// [`until_complete`]).
fn ray_complete<A: Accelerator, O: Copy + PartialEq>(
    acc: &A,
    tries: usize,
    missing: O,
    mut trace: impl FnMut() -> O,
) -> O {
    let mut out = missing;
    until_complete(acc, tries, &mut out, |o| *o = trace(), |o| *o == missing);
    out
}

/// Trace into `out` with `trace`, and again after waiting for the structure's loads while
/// `missing(out)` (at most `tries` rounds more).
fn until_complete<A: Accelerator, O: ?Sized>(
    acc: &A,
    tries: usize,
    out: &mut O,
    mut trace: impl FnMut(&mut O),
    missing: impl Fn(&O) -> bool,
) {
    trace(out);
    for _ in 0..tries {
        if !missing(out) {
            break;
        }
        acc.wait_complete(std::time::Duration::from_secs(10));
        trace(out);
    }
}

/// The visibility of a shadow ray along a ray whose first hit is `o`: occluded exactly where
/// it hits.
pub fn visibility_of(o: &Outcome) -> Visibility {
    match o {
        Outcome::Hit(_) => Visibility::Occluded,
        Outcome::Miss => Visibility::Clear,
        Outcome::Missing => Visibility::Missing,
    }
}

/// Rounds of loading a ray may take in [`compare_structures`]: a ray needs at most one page per
/// node level and a few bricks, so this bound is never the reason for a failure.
pub const TRACE_TRIES: usize = 1000;

/// Trace `rays` through `subject` and `oracle` (both prepared for the same query) and report
/// the first ray whose outcomes differ. Out-of-core subjects are traced until complete.
pub fn compare_structures<A: Accelerator, B: Accelerator>(
    subject: &A,
    oracle: &B,
    rays: &[Ray],
) -> Result<(), String> {
    let want: Vec<Outcome> = rays
        .iter()
        .map(|r| oracle.intersect(r, &mut NoStats))
        .collect();
    compare_outcomes(subject, &want, rays)
        .and_then(|()| compare_packets(subject, &want, rays))
        .map_err(|e| format!("{e} (oracle {})", oracle.name()))
}

/// Trace `rays` through `subject` (prepared) and report the first ray whose outcome differs
/// from `want`; shadow rays must be occluded exactly where `want` is a hit.
pub fn compare_outcomes<A: Accelerator>(
    subject: &A,
    want: &[Outcome],
    rays: &[Ray],
) -> Result<(), String> {
    for (n, (ray, want)) in rays.iter().zip(want).enumerate() {
        let got = trace_complete(subject, ray, TRACE_TRIES);
        let context = || {
            format!(
                "ray {n} {ray:?} ({}, query {:?})",
                subject.name(),
                subject.query()
            )
        };
        same_outcome(&got, want).map_err(|e| format!("{}: {e}", context()))?;
        let vis = occluded_complete(subject, ray, TRACE_TRIES);
        let want_vis = visibility_of(want);
        if vis != want_vis {
            return Err(format!(
                "{}: occluded says {vis:?}, intersect of the oracle {want:?}",
                context()
            ));
        }
    }
    Ok(())
}

/// [`trace_complete`] of a packet: traced with [`Accelerator::intersect_packet`] until no ray
/// is missing (or `tries` rounds).
pub fn trace_packet_complete<A: Accelerator>(acc: &A, rays: &[Ray], tries: usize) -> Vec<Outcome> {
    let trace = |o: &mut [Outcome]| acc.intersect_packet(rays, o, &mut NoStats);
    packet_complete(
        acc,
        rays.len(),
        tries,
        Outcome::Miss,
        Outcome::Missing,
        trace,
    )
}

/// [`trace_packet_complete`] for shadow rays ([`Accelerator::occluded_packet`]).
pub fn occluded_packet_complete<A: Accelerator>(
    acc: &A,
    rays: &[Ray],
    tries: usize,
) -> Vec<Visibility> {
    let trace = |o: &mut [Visibility]| acc.occluded_packet(rays, o, &mut NoStats);
    packet_complete(
        acc,
        rays.len(),
        tries,
        Visibility::Clear,
        Visibility::Missing,
        trace,
    )
}

/// The `n` results of a packet, starting as `init`, filled by `trace` until none is `missing`
/// (see [`until_complete`]).
fn packet_complete<A: Accelerator, O: Copy + PartialEq>(
    acc: &A,
    n: usize,
    tries: usize,
    init: O,
    missing: O,
    trace: impl FnMut(&mut [O]),
) -> Vec<O> {
    let mut out = vec![init; n];
    until_complete(acc, tries, &mut out[..], trace, |o| o.contains(&missing));
    out
}

/// The packet paths must give each ray exactly its single-ray outcome (`want`, which
/// [`compare_outcomes`] has checked): `rays` cut into packets of [`BUNDLE`] in their order (the
/// bundles of [`test_rays`] are whole packets), and again grouped by the signs of their
/// directions (packets of random rays that the packet walk takes whole).
pub fn compare_packets<A: Accelerator>(
    subject: &A,
    want: &[Outcome],
    rays: &[Ray],
) -> Result<(), String> {
    let sign = |r: &Ray| {
        let d = r.dir.to_array();
        (d.contains(&0.0), d.map(|v| v < 0.0))
    };
    let mut by_sign: Vec<usize> = (0..rays.len()).collect();
    by_sign.sort_by_key(|&n| sign(&rays[n]));
    let in_order: Vec<usize> = (0..rays.len()).collect();
    for (how, order) in [("in order", &in_order), ("by direction signs", &by_sign)] {
        for packet in order.chunks(BUNDLE) {
            let rs: Vec<Ray> = packet.iter().map(|&n| rays[n]).collect();
            let got = trace_packet_complete(subject, &rs, TRACE_TRIES);
            let vis = occluded_packet_complete(subject, &rs, TRACE_TRIES);
            for (m, &n) in packet.iter().enumerate() {
                let context = || {
                    format!(
                        "packet ({how}) of rays {packet:?}, ray {n} {:?} ({}, query {:?})",
                        rays[n],
                        subject.name(),
                        subject.query()
                    )
                };
                same_outcome(&got[m], &want[n]).map_err(|e| format!("{}: {e}", context()))?;
                let want_vis = match want[n] {
                    Outcome::Hit(_) => Visibility::Occluded,
                    Outcome::Miss => Visibility::Clear,
                    Outcome::Missing => Visibility::Missing,
                };
                if vis[m] != want_vis {
                    return Err(format!(
                        "{}: occluded_packet says {:?}, intersect of the oracle {:?}",
                        context(),
                        vis[m],
                        want[n]
                    ));
                }
            }
        }
    }
    Ok(())
}

/// How one structure of the catalog is checked: its name, settings, and whether it is opened
/// from its file.
#[derive(Clone, Debug)]
pub struct Subject {
    pub name: &'static str,
    pub label: String,
    pub settings: Settings,
    pub from_file: bool,
}

/// Every structure of the catalog whose hits are bit-exact ([`Descriptor::exact`]) with its
/// default settings, then with each of its descriptor's
/// [`Variant`](structures::catalog::Variant)s; `reference` (the oracle) left out.
///
/// [`Descriptor::exact`]: structures::catalog::Descriptor::exact
pub fn catalog_subjects() -> Vec<Subject> {
    subjects(|d| d.exact && d.name != "reference")
}

/// The structures whose hits only approximate `reference`'s (`exact: false`), with their
/// defaults and variants: compared within a tolerance ([`tolerance`], [`check_tolerance`]).
pub fn approximate_subjects() -> Vec<Subject> {
    subjects(|d| !d.exact)
}

fn subjects(keep: impl Fn(&catalog::Descriptor) -> bool) -> Vec<Subject> {
    let mut out = Vec::new();
    for d in catalog::DESCRIPTORS.iter().filter(|d| keep(d)) {
        out.push(Subject {
            name: d.name,
            label: d.name.to_string(),
            settings: Settings::default(),
            from_file: false,
        });
        for v in d.variants {
            out.push(Subject {
                name: d.name,
                label: format!("{} {}", d.name, v.label),
                settings: Settings::of_variant(v).expect("a catalog variant's settings parse"),
                from_file: v.from_file,
            });
        }
    }
    out
}

/// Prepares a structure for a query and compares it with the oracle's outcomes.
struct Compare<'a> {
    query: &'a Query,
    rays: &'a [Ray],
    want: &'a [Outcome],
    /// [`cells_passed`] of each ray.
    passed: &'a [u32],
}

impl catalog::Visit for Compare<'_> {
    type Out = Result<(), String>;
    fn visit<A: Accelerator, T: Voxel>(self, mut acc: A, _: f64) -> Self::Out {
        prepared(&mut acc, self.query)?;
        compare_outcomes(&acc, self.want, self.rays)?;
        compare_packets(&acc, self.want, self.rays)?;
        cells_within_passed(&acc, self.rays, self.passed)
    }
}

/// Each ray's `cells` counter of `acc` (complete) is at most the cells it passes through that
/// span an iso-value (`passed`, [`cells_passed`]): a structure reads and solves no cell the ray
/// does not pass through, and none twice.
fn cells_within_passed<A: Accelerator>(
    acc: &A,
    rays: &[Ray],
    passed: &[u32],
) -> Result<(), String> {
    for (n, (ray, &most)) in rays.iter().zip(passed).enumerate() {
        let mut c = PerRay::default();
        let _ = acc.intersect(ray, &mut c);
        let c = c.take();
        if c.cells > most {
            return Err(format!(
                "{}: ray {n} {ray:?} handed {} cells to the solver; it passes through {most} that span an iso-value",
                acc.name(),
                c.cells
            ));
        }
    }
    Ok(())
}

/// Prepare `acc` for `query` and wait (at most 60 s) until it has loaded all it will.
fn prepared<A: Accelerator>(acc: &mut A, query: &Query) -> Result<(), String> {
    acc.prepare(query).map_err(|e| e.to_string())?;
    if !acc.wait_complete(std::time::Duration::from_secs(60)) {
        return Err(format!("{}: not complete after 60 s", acc.name()));
    }
    Ok(())
}

/// `reference`'s outcomes for `rays` on `volume`.
pub fn reference_outcomes(
    volume: &AnyVolume,
    query: &Query,
    rays: &[Ray],
) -> Result<Vec<Outcome>, String> {
    catalog::build(
        "reference",
        volume.clone(),
        &Settings::default(),
        Outcomes { query, rays },
    )
    .map_err(|e| e.to_string())?
}

/// Traces the rays with a structure prepared for a query, once it is complete (at once for an
/// in-core structure such as the oracle).
struct Outcomes<'a> {
    query: &'a Query,
    rays: &'a [Ray],
}

impl catalog::Visit for Outcomes<'_> {
    type Out = Result<Vec<Outcome>, String>;
    fn visit<A: Accelerator, T: Voxel>(self, mut acc: A, _: f64) -> Self::Out {
        acc.prepare(self.query).map_err(|e| e.to_string())?;
        if !acc.wait_complete(std::time::Duration::from_secs(60)) {
            return Err(format!("{}: not complete after 60 s", acc.name()));
        }
        Ok(self
            .rays
            .iter()
            .map(|r| trace_complete(&acc, r, TRACE_TRIES))
            .collect())
    }
}

/// Compare `subject` (built in core) with the oracle's outcomes `want` for `rays` on `volume`
/// within `rule`: the agreement, or what fails.
pub fn check_tolerance(
    subject: &Subject,
    volume: &AnyVolume,
    query: &Query,
    rays: &[Ray],
    want: &[Outcome],
    rule: &tolerance::Rule,
) -> Result<tolerance::Agreement, String> {
    let named = |e: String| format!("{}: {e}", subject.label);
    let got = catalog::build(
        subject.name,
        volume.clone(),
        &subject.settings,
        Outcomes { query, rays },
    )
    .map_err(|e| named(e.to_string()))?
    .map_err(named)?;
    let a = tolerance::Agreement::of(rays, &got, want);
    a.check(rule).map_err(named)?;
    Ok(a)
}

/// Check `subject` against the oracle's outcomes `want` for `rays` on `volume`.
pub fn check_subject(
    subject: &Subject,
    volume: &AnyVolume,
    query: &Query,
    rays: &[Ray],
    want: &[Outcome],
) -> Result<(), String> {
    let passed: Vec<u32> = rays
        .iter()
        .map(|r| structures::with_volume!(volume, v => cells_passed(v, query, r)))
        .collect();
    let compare = Compare {
        query,
        rays,
        want,
        passed: &passed,
    };
    let named = |e: String| format!("{}: {e}", subject.label);
    if subject.from_file {
        let tmp = catalog::TempFile::new(subject.name);
        catalog::write_file(subject.name, volume, &tmp.0, &subject.settings)
            .map_err(|e| named(e.to_string()))?;
        let (d, head) = catalog::recognise(&tmp.0)
            .map_err(|e| named(e.to_string()))?
            .ok_or_else(|| named("its file is not recognised".into()))?;
        if head.meta != *volume.meta() {
            return Err(named(format!(
                "its file's placement {:?} is not the volume's {:?}",
                head.meta,
                volume.meta()
            )));
        }
        catalog::open(d.name, &tmp.0, head.voxel, &subject.settings, compare)
            .map_err(|e| named(e.to_string()))?
            .map_err(named)
    } else {
        catalog::build(subject.name, volume.clone(), &subject.settings, compare)
            .map_err(|e| named(e.to_string()))?
            .map_err(named)
    }
}
