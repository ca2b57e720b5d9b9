//! The query a structure answers, the hit it returns and the tie rule that makes "the first hit"
//! one hit (see the contract in [`super`]).

use std::fmt;

use glam::Vec3;

use crate::ray::Ray;

/// Most iso-values one query can hold.
pub const MAX_ISOS: usize = 8;

/// What is asked of a structure: one or several iso-values at once.
#[derive(Clone, Copy, PartialEq)]
pub struct Query {
    isos: [f32; MAX_ISOS],
    len: u8,
    lo: f32,
    hi: f32,
}

impl fmt::Debug for Query {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Query").field("isos", &self.isos()).finish()
    }
}

/// A query that cannot be answered.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum QueryError {
    #[error("a query needs at least one iso-value")]
    Empty,
    #[error("at most {MAX_ISOS} iso-values at once, {0} given")]
    TooMany(usize),
    #[error("iso-value {0} is not a finite number")]
    NotFinite(f32),
}

impl Query {
    /// A query for one iso-value; panics on NaN or infinity (use [`Query::new`] for user input).
    pub fn single(iso: f32) -> Query {
        Query::new(&[iso]).expect("a finite iso-value")
    }

    /// A query for up to [`MAX_ISOS`] finite iso-values.
    pub fn new(isos: &[f32]) -> Result<Query, QueryError> {
        if isos.is_empty() {
            return Err(QueryError::Empty);
        }
        if isos.len() > MAX_ISOS {
            return Err(QueryError::TooMany(isos.len()));
        }
        if let Some(&bad) = isos.iter().find(|v| !v.is_finite()) {
            return Err(QueryError::NotFinite(bad));
        }
        let mut a = [0.0; MAX_ISOS];
        a[..isos.len()].copy_from_slice(isos);
        let lo = isos.iter().copied().fold(f32::INFINITY, f32::min);
        let hi = isos.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        Ok(Query {
            isos: a,
            len: isos.len() as u8,
            lo,
            hi,
        })
    }

    /// The iso-values, in the order given.
    #[inline]
    pub fn isos(&self) -> &[f32] {
        &self.isos[..self.len as usize]
    }

    /// Smallest and largest iso-value.
    #[inline]
    pub fn range(&self) -> (f32, f32) {
        (self.lo, self.hi)
    }

    /// Whether some iso-value lies in the closed interval `[lo, hi]` (a node or cell with that
    /// value range may contain the surface).
    #[inline(always)]
    pub fn any_in(&self, lo: f32, hi: f32) -> bool {
        if self.len == 1 {
            let v = self.isos[0];
            return v >= lo && v <= hi;
        }
        if self.hi < lo || self.lo > hi {
            return false;
        }
        self.isos().iter().any(|&v| v >= lo && v <= hi)
    }
}

/// Where a ray first meets the surface.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Ray parameter of the crossing.
    pub t: f32,
    /// The cell `(i, j, k)` the crossing was found in (at `lod`'s resolution).
    pub cell: [u32; 3],
    /// Level of detail the hit was found at: 0 is the original data.
    pub lod: u8,
    /// Index into the query's iso-values.
    pub iso_index: u8,
    /// `ray.at(t)`, in voxel space of the original data (the ray's frame).
    pub position: Vec3,
    /// Unit normal (central differences, trilinearly interpolated), towards increasing values;
    /// zero where the gradient vanishes.
    pub normal: Vec3,
}

impl Hit {
    /// Whether a crossing at `(t, cell, iso_index)` comes before this hit under the tie rule.
    #[inline(always)]
    pub fn precedes(t: f32, cell: [u32; 3], iso_index: u8, than: &Hit) -> bool {
        tie_rule(t, cell, iso_index, than.t, than.cell, than.iso_index)
    }
}

/// The tie rule: whether `(t, k, j, i, iso)` of crossing `a` is below that of crossing `b`.
#[inline(always)]
fn tie_rule(ta: f32, ca: [u32; 3], ia: u8, tb: f32, cb: [u32; 3], ib: u8) -> bool {
    if ta != tb {
        return ta < tb;
    }
    (ca[2], ca[1], ca[0], ia) < (cb[2], cb[1], cb[0], ib)
}

/// A candidate first hit being narrowed down during traversal: t, cell and iso index only;
/// position and normal are computed once at the end.
#[derive(Clone, Copy, Debug, Default)]
pub struct BestHit {
    t: f32,
    cell: [u32; 3],
    iso: u8,
    found: bool,
}

impl BestHit {
    pub fn new() -> BestHit {
        BestHit {
            t: f32::INFINITY,
            ..Default::default()
        }
    }
    /// Offer a crossing; it is kept when it precedes the current best under the tie rule.
    #[inline(always)]
    pub fn offer(&mut self, t: f32, cell: [u32; 3], iso: u8) {
        if !self.found || tie_rule(t, cell, iso, self.t, self.cell, self.iso) {
            *self = BestHit {
                t,
                cell,
                iso,
                found: true,
            };
        }
    }
    /// The t of the best crossing so far (`+inf` when none): traversal may stop once the next
    /// node or cell starts strictly after it.
    #[inline(always)]
    pub fn t(&self) -> f32 {
        self.t
    }
    #[inline(always)]
    pub fn found(&self) -> bool {
        self.found
    }
    /// What a shadow ray whose walk ended with this best crossing sees: occluded when a
    /// crossing was found (a walk that was missing data reports that itself).
    #[inline(always)]
    pub fn visibility(&self) -> Visibility {
        if self.found {
            Visibility::Occluded
        } else {
            Visibility::Clear
        }
    }
    /// `(t, cell, iso index)` of the best crossing.
    #[inline]
    pub fn get(&self) -> Option<(f32, [u32; 3], u8)> {
        self.found.then_some((self.t, self.cell, self.iso))
    }

    /// The outcome of a traversal that ended with this best crossing: a hit at LOD 0 whose
    /// normal `normal(cell, position)` computes (`None`: the samples it needs are not loaded,
    /// so the ray is [`Outcome::Missing`]), or a miss.
    #[inline]
    pub fn outcome(
        &self,
        ray: &Ray,
        normal: impl FnOnce([u32; 3], Vec3) -> Option<Vec3>,
    ) -> Outcome {
        let Some((t, cell, iso_index)) = self.get() else {
            return Outcome::Miss;
        };
        let position = ray.at(t);
        // The normal in the structure's frame (the ray's unless it was shifted into a part's,
        // `Ray::in_frame`; exact for a point in the structure's cells).
        match normal(cell, ray.to_frame(position)) {
            Some(normal) => Outcome::Hit(Hit {
                t,
                cell,
                lod: 0,
                iso_index,
                position,
                normal,
            }),
            None => Outcome::Missing,
        }
    }
}

/// What tracing a ray found.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Outcome {
    Hit(Hit),
    Miss,
    /// Data the ray needs is not loaded yet (non-blocking out-of-core structures only).
    Missing,
}

impl Outcome {
    pub fn hit(&self) -> Option<&Hit> {
        match self {
            Outcome::Hit(h) => Some(h),
            _ => None,
        }
    }
}

/// What an occlusion (shadow) ray found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Visibility {
    Occluded,
    Clear,
    Missing,
}
