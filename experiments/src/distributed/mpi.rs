//! The MPI transport (rsmpi over the system's MPI): the collectives of [`super::Transport`],
//! the reductions with user operators over plain-word records.

use anyhow::{anyhow, Result};
use harness::render::{combine_pixels, PixelWords};
use mpi::collective::UserOperation;
use mpi::topology::SimpleCommunicator;
use mpi::traits::*;
use structures::part::{self, HitRecord};

/// A hit record as an MPI datatype (twelve contiguous u32).
#[derive(Equivalence, Clone, Copy)]
#[repr(C)]
struct Hits {
    w: [u32; 12],
}

/// A pixel of a share as an MPI datatype (four contiguous u32).
#[derive(Equivalence, Clone, Copy)]
#[repr(C)]
struct Pixel {
    w: [u32; 4],
}

pub(super) struct Mpi {
    // Dropped last: finalises MPI.
    world: SimpleCommunicator,
    _universe: mpi::environment::Universe,
}

impl Mpi {
    pub(super) fn init() -> Result<Mpi> {
        let universe = mpi::initialize().ok_or_else(|| {
            anyhow!("MPI was already initialised in this process, or cannot be started")
        })?;
        Ok(Mpi {
            world: universe.world(),
            _universe: universe,
        })
    }
}

impl super::Transport for Mpi {
    fn rank(&self) -> usize {
        self.world.rank() as usize
    }
    fn size(&self) -> usize {
        self.world.size() as usize
    }
    fn all_hits(&mut self, records: &mut [HitRecord]) {
        let send: Vec<Hits> = records.iter().map(|&w| Hits { w }).collect();
        let mut recv = send.clone();
        let op = UserOperation::commutative(|from, into| {
            let from: &[Hits] = from.downcast().expect("hit records");
            let into: &mut [Hits] = into.downcast().expect("hit records");
            for (a, b) in from.iter().zip(into.iter_mut()) {
                part::combine_hits(&a.w, &mut b.w);
            }
        });
        self.world.all_reduce_into(&send[..], &mut recv[..], &op);
        for (r, h) in records.iter_mut().zip(&recv) {
            *r = h.w;
        }
    }
    fn all_visibility(&mut self, words: &mut [u32]) {
        let send = words.to_vec();
        let op = UserOperation::commutative(|from, into| {
            let from: &[u32] = from.downcast().expect("visibility words");
            let into: &mut [u32] = into.downcast().expect("visibility words");
            for (a, b) in from.iter().zip(into.iter_mut()) {
                part::combine_visibility(*a, b);
            }
        });
        self.world.all_reduce_into(&send[..], words, &op);
    }
    fn gather_pixels(&mut self, pixels: &mut [PixelWords]) {
        let send: Vec<Pixel> = pixels.iter().map(|&w| Pixel { w }).collect();
        let op = UserOperation::commutative(|from, into| {
            let from: &[Pixel] = from.downcast().expect("pixels");
            let into: &mut [Pixel] = into.downcast().expect("pixels");
            for (a, b) in from.iter().zip(into.iter_mut()) {
                combine_pixels(&a.w, &mut b.w);
            }
        });
        let root = self.world.process_at_rank(0);
        if self.world.rank() == 0 {
            let mut recv = send.clone();
            root.reduce_into_root(&send[..], &mut recv[..], &op);
            for (p, q) in pixels.iter_mut().zip(&recv) {
                *p = q.w;
            }
        } else {
            root.reduce_into(&send[..], &op);
        }
    }
    fn all_gather(&mut self, mine: &[u8]) -> Vec<u8> {
        let mut all = vec![0u8; mine.len() * self.size()];
        self.world.all_gather_into(mine, &mut all[..]);
        all
    }
    fn host(&self) -> String {
        mpi::environment::processor_name().unwrap_or_else(|_| "?".into())
    }
}
