//! The synchronisation primitives of the out-of-core machinery: `std`'s, or [loom]'s when
//! built with `RUSTFLAGS="--cfg loom"`, so that `tests/loom.rs` can run the real
//! [`super::PageTable`], [`super::Loader`], pager, [`super::BlockingCache`] and
//! [`super::Sweeper`] under loom's exhaustive scheduler (every interleaving of the threads,
//! within a preemption bound, and every outcome the memory orderings allow).
//!
//! `Arc` and the I/O trace's mutex stay `std`'s: nothing is decided through them while another
//! thread can interleave (the trace lock is held for a push, with no loom operation inside).
//!
//! [loom]: https://docs.rs/loom

#[cfg(loom)]
pub(crate) use loom::sync::atomic::{fence, AtomicU32, AtomicU64, AtomicUsize, Ordering};
#[cfg(loom)]
pub(crate) use loom::sync::{Condvar, Mutex, MutexGuard};
#[cfg(loom)]
pub(crate) use loom::thread::{Builder, JoinHandle};

#[cfg(not(loom))]
#[allow(unused_imports)]
pub(crate) use std::sync::atomic::{fence, AtomicU32, AtomicU64, AtomicUsize, Ordering};
#[cfg(not(loom))]
pub(crate) use std::sync::{Condvar, Mutex, MutexGuard};
#[cfg(not(loom))]
pub(crate) use std::thread::{Builder, JoinHandle};
