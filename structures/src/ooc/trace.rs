//! [`IoTrace`]: every read a structure did, for analysis and disk-model replay.

use std::io::Write;
use std::path::Path;
use std::sync::Mutex;
use std::time::Instant;

use crate::volume::{write_atomically, VolumeError};

/// One read: when it started, where, how much and what it was for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IoEvent {
    /// Seconds since the trace was created, when the read started.
    pub t: f64,
    /// Byte offset in the file.
    pub offset: u64,
    /// Bytes read.
    pub len: u64,
    /// Chosen by the structure (e.g. which file, LOD level or kind of data).
    pub tag: u32,
}

/// The reads of one run, in the order they were issued.
///
/// Only loading threads write (once per read, under a mutex), so recording is cheap next to
/// the read itself.
#[derive(Debug)]
pub struct IoTrace {
    start: Instant,
    events: Mutex<Vec<IoEvent>>,
}

impl Default for IoTrace {
    fn default() -> Self {
        IoTrace::new()
    }
}

impl IoTrace {
    /// An empty trace whose clock starts now.
    pub fn new() -> IoTrace {
        IoTrace {
            start: Instant::now(),
            events: Mutex::new(Vec::new()),
        }
    }

    /// Seconds since the trace was created.
    pub fn now(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    /// Record a read of `len` bytes at `offset` that started at `t` (from [`IoTrace::now`]).
    pub fn record(&self, t: f64, offset: u64, len: u64, tag: u32) {
        self.lock().push(IoEvent {
            t,
            offset,
            len,
            tag,
        });
    }

    /// A copy of the events so far.
    pub fn events(&self) -> Vec<IoEvent> {
        self.lock().clone()
    }

    /// Bytes read so far.
    pub fn bytes(&self) -> u64 {
        self.lock().iter().map(|e| e.len).sum()
    }

    /// Reads so far.
    pub fn reads(&self) -> usize {
        self.lock().len()
    }

    /// Write the events as CSV (`t,offset,len,tag`), atomically (a temporary name, then
    /// renamed).
    pub fn write_csv(&self, path: &Path) -> Result<(), VolumeError> {
        let events = self.events();
        write_atomically(path, |w| {
            writeln!(w, "t,offset,len,tag")?;
            for e in &events {
                writeln!(w, "{:.9},{},{},{}", e.t, e.offset, e.len, e.tag)?;
            }
            Ok(())
        })
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Vec<IoEvent>> {
        // A panic while holding the lock cannot leave a Vec of plain events inconsistent.
        self.events.lock().unwrap_or_else(|e| e.into_inner())
    }
}
