//! The counters a structure keeps per ray and where they go; [`NoStats`] compiles to nothing.

/// Counters of one ray, kept in locals by a structure and flushed once per ray.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RayCounters {
    /// Node visits (see the module docs).
    pub nodes: u32,
    /// Leaves reached.
    pub leaves: u32,
    /// Cells handed to the solver: cells the ray passes through whose corners span an
    /// iso-value, each at most once ([`crate::cell::cell_interval`]).
    pub cells: u32,
    /// Solver calls that found a crossing.
    pub cell_hits: u32,
    /// Requests to a memory-management unit (out-of-core structures).
    pub mmu_requests: u32,
    /// Of those, requests for data not present.
    pub mmu_misses: u32,
}

/// Add every per-ray counter of `$src` to the same-named one of `$dst`, widened to `$t`
/// ([`RayCounters`] into [`Totals`], or into another [`RayCounters`]).
macro_rules! add_counters {
    ($dst:expr, $src:expr, $t:ty) => {{
        let (d, s) = ($dst, $src);
        d.nodes += <$t>::from(s.nodes);
        d.leaves += <$t>::from(s.leaves);
        d.cells += <$t>::from(s.cells);
        d.cell_hits += <$t>::from(s.cell_hits);
        d.mmu_requests += <$t>::from(s.mmu_requests);
        d.mmu_misses += <$t>::from(s.mmu_misses);
    }};
}

/// Where counters go. Pass [`NoStats`] for timing: it compiles to nothing.
pub trait Stats {
    /// Whether counting is on; structures may skip work that only feeds counters when false.
    const ENABLED: bool;
    /// Record the counters of one ray.
    fn record(&mut self, ray: &RayCounters);

    /// Trace one ray with fresh counters (`trace` counts into them), then record them.
    #[inline(always)]
    fn counted<R>(&mut self, trace: impl FnOnce(&mut RayCounters) -> R) -> R {
        let mut c = RayCounters::default();
        let r = trace(&mut c);
        self.record(&c);
        r
    }
}

/// Discards everything; zero-sized.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoStats;

impl Stats for NoStats {
    const ENABLED: bool = false;
    #[inline(always)]
    fn record(&mut self, _: &RayCounters) {}
}

/// Sums over many rays.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Totals {
    pub rays: u64,
    pub nodes: u64,
    pub leaves: u64,
    pub cells: u64,
    pub cell_hits: u64,
    pub mmu_requests: u64,
    pub mmu_misses: u64,
}

impl Stats for Totals {
    const ENABLED: bool = true;
    #[inline]
    fn record(&mut self, r: &RayCounters) {
        self.merge(&Totals::from(r));
    }
}

impl From<&RayCounters> for Totals {
    /// The totals of one ray.
    fn from(r: &RayCounters) -> Totals {
        let mut t = Totals {
            rays: 1,
            ..Totals::default()
        };
        add_counters!(&mut t, r, u64);
        t
    }
}

impl Totals {
    /// Add another set of totals (e.g. from another render thread).
    #[inline]
    pub fn merge(&mut self, o: &Totals) {
        self.rays += o.rays;
        add_counters!(&mut *self, o, u64);
    }
    /// Average per ray of a counter.
    pub fn per_ray(&self, v: u64) -> f64 {
        if self.rays == 0 {
            0.0
        } else {
            v as f64 / self.rays as f64
        }
    }
}

/// Keeps the sum of the counters of the rays recorded since the last [`PerRay::take`]; used for
/// per-pixel counter images (a pixel's primary and shadow rays together).
#[derive(Clone, Copy, Debug, Default)]
pub struct PerRay(pub RayCounters);

impl Stats for PerRay {
    const ENABLED: bool = true;
    #[inline]
    fn record(&mut self, r: &RayCounters) {
        add_counters!(&mut self.0, r, u32);
    }
}

impl PerRay {
    pub fn take(&mut self) -> RayCounters {
        std::mem::take(&mut self.0)
    }
}
