//! What treelet is to its callers: the [`Accelerator`] (single rays and packets through the
//! walk its `walk` parameter chose), [`LevelsOfDetail`] (the level cap) and [`OutOfCore`] (the
//! sweep's residency, frames, trace, errors).

use super::*;

impl<T: Voxel> Accelerator for Treelet<T> {
    crate::accel::identity_methods!(
        self,
        "treelet",
        dims: self.geometry().dims.map(|d| d as usize),
        spacing: Treelet::spacing(self),
    );

    fn memory(&self) -> MemoryReport {
        let sh = &self.shared;
        MemoryReport {
            structure_bytes: (sh.checked_pages * 4 + sh.cache.pages().byte_size()) as u64,
            voxel_bytes: sh.cache.pages().count_present() as u64 * PAGE as u64,
            disk_bytes: Some(self.geometry().file_len),
        }
    }

    fn prepare(&mut self, query: &Query) -> Result<PrepareReport, StructureError> {
        let start = Instant::now();
        self.set_query(*query);
        let sh = &*self.shared;
        // The sweeper stops the running sweep and waits until it has stopped; the top treelet
        // is loaded before anything is traced; then the sweeper hands the loader the new query.
        // A new epoch per query: the pages the new query's sweep loads or finds present are
        // noted in it and kept; pages only earlier queries used may be evicted (LRU by query).
        self.loader.prepare(*query, || {
            sh.cache.advance_epoch();
            sh.load_top()
        })?;
        // A loader thread that panicked has ended: nothing would load the other levels.
        if let Some(why) = self.loader.panicked() {
            return Err(StructureError::Invalid(format!(
                "{}: {why}",
                sh.cache.file().path().display()
            )));
        }
        Ok(PrepareReport {
            seconds: start.elapsed().as_secs_f64(),
            ..PrepareReport::default()
        })
    }

    fn query(&self) -> &Query {
        &self.query
    }

    fn intersect<S: Stats>(&self, ray: &Ray, stats: &mut S) -> Outcome {
        let (best, t) = stats.counted(|c| self.walk::<S>(ray, c, false));
        self.outcome(ray, best, t)
    }

    fn occluded<S: Stats>(&self, ray: &Ray, stats: &mut S) -> Visibility {
        let (best, _) = stats.counted(|c| self.walk::<S>(ray, c, true));
        visibility(best)
    }

    fn intersect_packet<S: Stats>(&self, rays: &[Ray], out: &mut [Outcome], stats: &mut S) {
        if S::ENABLED {
            return each_ray(rays, out, |ray| self.intersect(ray, stats));
        }
        for_packets(rays, out, |rs, os| {
            let mut w = [Ok(BestHit::new()); LANES];
            let t = self.walk_packet(rs, false, &mut w);
            for ((r, o), w) in rs.iter().zip(os).zip(w) {
                *o = self.outcome(r, w, t);
            }
        });
    }

    fn occluded_packet<S: Stats>(&self, rays: &[Ray], out: &mut [Visibility], stats: &mut S) {
        if S::ENABLED {
            return each_ray(rays, out, |ray| self.occluded(ray, stats));
        }
        for_packets(rays, out, |rs, os| {
            let mut w = [Ok(BestHit::new()); LANES];
            self.walk_packet(rs, true, &mut w);
            for (o, w) in os.iter_mut().zip(w) {
                *o = visibility(w);
            }
        });
    }

    fn out_of_core(&self) -> Option<&dyn OutOfCore> {
        Some(self)
    }

    fn levels_of_detail(&self) -> Option<&dyn LevelsOfDetail> {
        Some(self)
    }
}

/// The visibility a shadow ray's walk found.
fn visibility(best: Result<BestHit, MissingData>) -> Visibility {
    match best {
        Ok(b) => b.visibility(),
        Err(MissingData) => Visibility::Missing,
    }
}

impl<T: Voxel> Treelet<T> {
    /// The outcome of a walk of `ray` that stopped at level of detail `t`.
    fn outcome(&self, ray: &Ray, best: Result<BestHit, MissingData>, t: usize) -> Outcome {
        let Ok(best) = best else {
            return Outcome::Missing;
        };
        let rt = &self.shared.rt[t];
        if rt.finest {
            return best.outcome(ray, |cell, p| self.finest_normal(cell, p));
        }
        match best.get() {
            None => Outcome::Miss,
            Some((th, cell, iso_index)) => {
                let position = ray.at(th);
                Outcome::Hit(Hit {
                    t: th,
                    cell,
                    lod: (self.shared.rt.len() - 1 - t) as u8,
                    iso_index,
                    position,
                    normal: self.lod_normal(t, cell, ray.to_frame(position)),
                })
            }
        }
    }
}

impl<T: Voxel> LevelsOfDetail for Treelet<T> {
    fn levels(&self) -> u32 {
        Treelet::levels(self)
    }

    fn lod(&self) -> Lod {
        let levels = Treelet::levels(self);
        match self.shared.cap.load(Ordering::Relaxed) {
            cap if cap < levels => Lod::Level((levels - cap).min(255) as u8),
            _ => Lod::Full,
        }
    }

    /// `Level(L)` traces the `levels - L` coarsest levels (at least the top one); treelet has
    /// no footprint rule.
    fn set_lod(&self, lod: Lod) -> Result<(), StructureError> {
        let levels = Treelet::levels(self);
        match lod {
            Lod::Full | Lod::Level(0) => self.set_level_cap(None),
            Lod::Level(l) => self.set_level_cap(Some(levels.saturating_sub(l as u32).max(1))),
            Lod::Footprint { .. } => {
                return Err(StructureError::Invalid(
                    "treelet has levels of detail but no footprint rule (use --lod)".into(),
                ))
            }
        }
        Ok(())
    }
}

impl<T: Voxel> OutOfCore for Treelet<T> {
    fn residency(&self) -> Residency {
        let sh = &self.shared;
        let levels = sh.rt.len() as u32;
        let loaded = self.loader.levels_done();
        let r = lock(&sh.report);
        Residency {
            complete: loaded >= levels,
            loaded_bytes: sh.cache.pages().count_present() as u64 * PAGE as u64,
            // The sweep is over once the last level is complete.
            needed_bytes: (loaded >= levels).then_some(r.bytes),
            lod_loaded: loaded.min(255) as u8,
            lod_levels: levels.min(255) as u8,
        }
    }

    fn frame_start(&self) {
        let sh = &self.shared;
        sh.frame_levels
            .store(self.loader.levels_done().max(1), Ordering::Release);
    }

    fn mapping_resident_bytes(&self) -> Option<u64> {
        self.shared.cache.file().resident_bytes()
    }

    fn load_error(&self) -> Option<String> {
        self.loader.error()
    }

    fn io_trace(&self) -> &IoTrace {
        self.shared.cache.trace()
    }

    fn wait_complete(&self, timeout: Duration) -> bool {
        if !self.loader.wait_complete(timeout) {
            return false;
        }
        self.frame_start();
        true
    }
}
