//! Parts of a volume for data-parallel (sort-last) rendering, and the rule that combines the
//! parts' answers into the whole volume's, bit for bit.
//!
//! # Decomposition
//!
//! A volume of `nz` samples along z has `nz - 1` cell layers. Part `r` of `R` *owns* the cell
//! layers `[c0, c1)` with `c0 = r·(nz−1)/R` and `c1 = (r+1)·(nz−1)/R` (integer division: slabs
//! differ by at most one layer). Its structure is built over the samples `[c0 − 1, c1 + 2)`
//! (clamped to the volume): the owned cells' corners plus one more sample layer on each side,
//! which the central-difference normals of the owned cells read. So a part holds about `1/R`
//! of the volume plus two sample layers. Slabs, not bricks: a slab has neighbours on two faces
//! only, and its frame differs from the volume's by a z offset alone.
//!
//! # Identical hits
//!
//! A ray is traced against a part in the volume's frame: [`Ray::in_frame`] gives it the part's
//! offset, which every plane formula adds to the structure's integer coordinates (exact), so
//! the cells' intervals and the solver's cubics are the whole volume's numbers. The ray's
//! t-range is clipped to the owned box (`z ∈ [c0, c1]`, the whole volume in x and y) with the
//! same plane formula; a cell the ray crosses keeps its interval (`max`/`min` with planes it
//! already has), and the one extra sample layer on each side is met in a point only, which
//! reports nothing (the solver's rule). One case remains: a ray that does not move along z
//! and lies exactly in a slab face passes through both neighbouring layers. Then a part may
//! find its first crossing in the neighbour's layer (with a normal from one-sided
//! differences). [`PartOf::outcome`] turns such a hit into a miss: the part that owns the
//! first crossing's cell sees it too, as its own first crossing, because the cells a part
//! sees are a subset of the volume's cells along the ray.
//!
//! The parts' outcomes are then combined by [`combine_hits`]: the first hit under the tie rule
//! on `(t, k, j, i, iso)` in volume cells ([`Hit::precedes`]), "missing" if any part is
//! missing data; shadow rays by [`combine_visibility`] (occluded if any part is). Both are
//! commutative and associative, as an MPI reduction operator must be. Every part of a
//! distributed run must be at full resolution (levels of detail: hits at coarse levels are in
//! coarse cells, whose frames do not line up with the slabs).

use glam::Vec3;

use crate::accel::{Hit, Outcome, Visibility};
use crate::ray::Ray;
use crate::volume::{AnyVolume, Volume, VolumeError, Voxel};

/// Which part of which volume a structure holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PartOf {
    /// This part's number, from 0.
    pub index: u32,
    /// Parts in all.
    pub count: u32,
    /// Samples per axis of the whole volume.
    pub dims: [u32; 3],
}

/// Why a decomposition cannot be made.
#[derive(Debug, thiserror::Error)]
#[error("--part {index}/{count} of a volume of {dims:?} samples: {why}")]
pub struct PartError {
    pub index: u32,
    pub count: u32,
    pub dims: [u32; 3],
    pub why: String,
}

impl PartOf {
    /// Part `index` of `count` of a volume of `dims` samples: `count` at most the volume's
    /// cell layers along z, each dims below 2^24 (the exact range of f32 coordinates).
    pub fn new(index: u32, count: u32, dims: [usize; 3]) -> Result<PartOf, PartError> {
        let d32 = dims.map(|d| d.min(u32::MAX as usize) as u32);
        let err = |why: String| PartError {
            index,
            count,
            dims: d32,
            why,
        };
        if count == 0 || index >= count {
            return Err(err(format!(
                "the part number must be below the number of parts (0 to {})",
                count.saturating_sub(1)
            )));
        }
        if dims.iter().any(|d| !(2..1 << 24).contains(d)) {
            return Err(err(
                "each axis needs 2 to 2^24 − 1 samples to be cut into parts".into(),
            ));
        }
        let layers = dims[2] - 1;
        if count as usize > layers {
            return Err(err(format!(
                "{count} parts of a volume with {layers} cell layers along z: at most {layers} \
                 parts"
            )));
        }
        Ok(PartOf {
            index,
            count,
            dims: d32,
        })
    }

    /// The cell layers along z this part owns: `[c0, c1)` in volume cells.
    pub fn owned_layers(&self) -> (u32, u32) {
        let layers = (self.dims[2] - 1) as u64;
        let at = |r: u32| (r as u64 * layers / self.count as u64) as u32;
        (at(self.index), at(self.index + 1))
    }

    /// The volume's samples along z the part's structure holds: `[first, end)`.
    pub fn sample_layers(&self) -> (u32, u32) {
        let (c0, c1) = self.owned_layers();
        (c0.saturating_sub(1), (c1 + 2).min(self.dims[2]))
    }

    /// Samples per axis of the part.
    pub fn part_dims(&self) -> [usize; 3] {
        let (first, end) = self.sample_layers();
        [
            self.dims[0] as usize,
            self.dims[1] as usize,
            (end - first) as usize,
        ]
    }

    /// Where the part's frame starts in the volume's: its first sample, in volume samples.
    pub fn shift(&self) -> [u32; 3] {
        [0, 0, self.sample_layers().0]
    }

    /// The part of `volume` (which must be the whole volume: its dims are checked), as a
    /// volume of its own: the same spacing, and the volume's placement with this part named
    /// in it (its structure file's header keeps both).
    pub fn cut<T: Voxel>(&self, volume: &Volume<T>) -> Result<Volume<T>, VolumeError> {
        let dims = volume.dims();
        if dims.map(|d| d as u32) != self.dims {
            return Err(VolumeError::BadDims {
                path: None,
                dims: dims.map(|d| d as u64),
                why: format!(
                    "part {}/{} was made for a volume of {:?} samples",
                    self.index, self.count, self.dims
                ),
            });
        }
        let (first, end) = self.sample_layers();
        let layer = dims[0] * dims[1];
        let data = volume.data()[first as usize * layer..end as usize * layer].to_vec();
        let mut part = Volume::from_vec(self.part_dims(), volume.spacing(), data)?;
        let mut meta = volume.meta().clone();
        meta.part = Some(*self);
        part.set_meta(meta);
        Ok(part)
    }

    /// [`PartOf::cut`] of a volume of any voxel type.
    pub fn cut_any(&self, volume: &AnyVolume) -> Result<AnyVolume, VolumeError> {
        Ok(match volume {
            AnyVolume::U8(v) => AnyVolume::U8(self.cut(v)?),
            AnyVolume::U16(v) => AnyVolume::U16(self.cut(v)?),
            AnyVolume::F32(v) => AnyVolume::F32(self.cut(v)?),
        })
    }

    /// `ray` (in the volume's frame) as this part traces it: in the part's frame, its t-range
    /// clipped to the owned slab. `None` when it does not pass through the slab over an
    /// interval of positive length (it crosses no owned cell then).
    #[inline]
    pub fn ray(&self, ray: &Ray) -> Option<Ray> {
        let r = ray.in_frame(self.shift());
        let (c0, c1) = self.owned_layers();
        let first = self.sample_layers().0;
        let lo = [0.0, 0.0, (c0 - first) as f32];
        let hi = [
            (self.dims[0] - 1) as f32,
            (self.dims[1] - 1) as f32,
            (c1 - first) as f32,
        ];
        let (t0, t1) = r.clip_box(lo, hi);
        (t0 < t1).then(|| r.with_range(t0, t1))
    }

    /// [`PartOf::ray`], or for a ray that crosses no owned cell the ray in the part's frame
    /// with an empty range, which every path (single rays, packets, shadow rays) reports as a
    /// miss (clear): a packet of a part's rays keeps all its lanes.
    #[inline]
    pub fn lane(&self, ray: &Ray) -> Ray {
        self.ray(ray)
            .unwrap_or_else(|| ray.in_frame(self.shift()).with_range(1.0, 0.0))
    }

    /// Whether the part owns its cell `cell` (in the part's frame).
    #[inline]
    pub fn owns(&self, cell: [u32; 3]) -> bool {
        let (c0, c1) = self.owned_layers();
        let k = cell[2] + self.sample_layers().0;
        (c0..c1).contains(&k)
    }

    /// A part's outcome in the volume's terms: a hit's cell in volume cells; a hit in a cell
    /// the part does not own becomes a miss (see the module docs). Hits must be at full
    /// resolution (`lod` 0).
    #[inline]
    pub fn outcome(&self, o: Outcome) -> Outcome {
        match o {
            Outcome::Hit(h) => {
                debug_assert_eq!(h.lod, 0, "parts are traced at full resolution");
                if !self.owns(h.cell) {
                    return Outcome::Miss;
                }
                let s = self.shift();
                Outcome::Hit(Hit {
                    cell: [h.cell[0] + s[0], h.cell[1] + s[1], h.cell[2] + s[2]],
                    ..h
                })
            }
            other => other,
        }
    }
}

/// One ray's outcome as plain words, for a reduction over processes: [`NONE`] (no
/// answer: a ray another rank traces), a miss, missing data, or a hit with every field of
/// [`Hit`] (f32 as its bits).
pub type HitRecord = [u32; 12];

const KIND_MISS: u32 = 1;
const KIND_HIT: u32 = 2;
const KIND_MISSING: u32 = 3;

/// The record of no answer: [`combine_hits`] with it gives the other record.
pub const NONE: HitRecord = [0; 12]; // kind 0

/// The record of an outcome.
pub fn record(o: &Outcome) -> HitRecord {
    let mut w = NONE;
    match o {
        Outcome::Miss => w[0] = KIND_MISS,
        Outcome::Missing => w[0] = KIND_MISSING,
        Outcome::Hit(h) => {
            w[0] = KIND_HIT;
            w[1] = h.t.to_bits();
            w[2..5].copy_from_slice(&h.cell);
            w[5] = h.iso_index as u32 | (h.lod as u32) << 8;
            for a in 0..3 {
                w[6 + a] = h.position[a].to_bits();
                w[9 + a] = h.normal[a].to_bits();
            }
        }
    }
    w
}

/// The outcome of a record; `None` for [`NONE`] or a record no [`record`] made.
pub fn outcome_of(w: &HitRecord) -> Option<Outcome> {
    let f = |i: usize| f32::from_bits(w[i]);
    match w[0] {
        KIND_MISS => Some(Outcome::Miss),
        KIND_MISSING => Some(Outcome::Missing),
        KIND_HIT => Some(Outcome::Hit(Hit {
            t: f(1),
            cell: [w[2], w[3], w[4]],
            iso_index: (w[5] & 0xff) as u8,
            lod: (w[5] >> 8) as u8,
            position: Vec3::new(f(6), f(7), f(8)),
            normal: Vec3::new(f(9), f(10), f(11)),
        })),
        _ => None,
    }
}

/// Whether record `a` wins over `b`: missing data over everything, then hits in the tie rule's
/// order (ties of the rule, which parts never produce as they own disjoint cells, by the
/// remaining words), then a miss, then no answer. A total order, so taking the winner is
/// commutative and associative.
fn wins(a: &HitRecord, b: &HitRecord) -> bool {
    let rank = |k: u32| match k {
        KIND_MISSING => 3,
        KIND_HIT => 2,
        KIND_MISS => 1,
        _ => 0,
    };
    let (ra, rb) = (rank(a[0]), rank(b[0]));
    if ra != rb {
        return ra > rb;
    }
    if a[0] != KIND_HIT {
        return false;
    }
    let (ta, tb) = (f32::from_bits(a[1]), f32::from_bits(b[1]));
    let (ka, kb) = ([a[2], a[3], a[4]], [b[2], b[3], b[4]]);
    let (ia, ib) = ((a[5] & 0xff) as u8, (b[5] & 0xff) as u8);
    let probe = Hit {
        t: tb,
        cell: kb,
        lod: 0,
        iso_index: ib,
        position: Vec3::ZERO,
        normal: Vec3::ZERO,
    };
    if Hit::precedes(ta, ka, ia, &probe) {
        return true;
    }
    let back = Hit {
        t: ta,
        cell: ka,
        iso_index: ia,
        ..probe
    };
    if Hit::precedes(tb, kb, ib, &back) {
        return false;
    }
    a[5..] < b[5..]
}

/// The reduction of hit records: `into` becomes the winner of `from` and `into` (see the
/// module docs).
#[inline]
pub fn combine_hits(from: &HitRecord, into: &mut HitRecord) {
    if wins(from, into) {
        *into = *from;
    }
}

/// One shadow ray's visibility as a word for a reduction (0: no answer).
pub fn visibility_word(v: Visibility) -> u32 {
    match v {
        Visibility::Clear => 1,
        Visibility::Missing => 2,
        Visibility::Occluded => 3,
    }
}

/// The visibility of a word; `None` for no answer.
pub fn visibility_of(w: u32) -> Option<Visibility> {
    match w {
        1 => Some(Visibility::Clear),
        2 => Some(Visibility::Missing),
        3 => Some(Visibility::Occluded),
        _ => None,
    }
}

/// The reduction of visibility words: occluded if any part is (a crossing blocks the ray
/// whatever else is missing), else missing if any part is, else clear.
#[inline]
pub fn combine_visibility(from: u32, into: &mut u32) {
    *into = (*into).max(from.min(3));
}
