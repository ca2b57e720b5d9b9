//! [`Sweeper`]: a loader thread that makes levels complete one after another for the current
//! query, and starts over when the query changes. It is the treelet loader of Friedrich et al.
//! 2007 (§3.2.2: the first level loaded before rendering, a thread sweeping the levels, the
//! render threads told when a level is complete) without what is the structure's: which pages
//! a level needs is the [`SweepStep`] the structure plugs in.
//!
//! # The protocol
//!
//! * **The query and its generation.** `control` (a mutex) holds the query for the sweeper
//!   thread, a generation counter and a stop flag; every change of the query (and the stop)
//!   raises the generation, mirrored in an atomic so a running step can check it between
//!   pieces of work without the lock ([`Sweep::is_stale`]): a step that sees a newer generation
//!   gives up ([`StepOutcome::Abandoned`]). The thread waits on `wake` for a generation it has
//!   not seen yet.
//! * **One sweep at a time, never during a prepare.** The thread holds `sweep_lock` for a whole
//!   sweep. [`Sweeper::prepare`] raises the generation with no query (the running sweep stops
//!   at its next check), takes `sweep_lock` (so it waits until that sweep has stopped), resets
//!   what was published, runs the caller's top-level load, publishes level 0, raises the
//!   generation again with the new query and only then releases the lock and wakes the thread.
//!   The thread checks, once it holds `sweep_lock`, that the generation it took the query from
//!   is still current, so a query replaced in between is never swept.
//! * **Publication.** A level is published when its step returned
//!   [`StepOutcome::Complete`] and the generation is still the sweep's: under the `status`
//!   lock, the count of complete levels is stored (`Release`; render threads read it with
//!   `Acquire` at [`Sweeper::levels_done`], so they see everything the step did first), the
//!   time since [`Sweeper::prepare`] is noted and `changed` is signalled.
//!   [`Sweeper::wait_complete`] waits on `changed` under the same lock until every level is
//!   published or the sweep failed. `prepare` resets the count and the status while it holds
//!   `sweep_lock`, so nothing of an old sweep is published for the new query.
//! * **A panicking step.** A step that panics (a bug: a step reports what it cannot do as
//!   [`StepOutcome::Failed`]) is caught on the sweeper thread: the sweep fails with the panic's
//!   message at once ([`Sweeper::error`], and [`Sweeper::wait_complete`] returns), and the
//!   thread ends, since the step may be left half-way. The failure stays: every later
//!   [`Sweeper::prepare`] keeps it as the error ([`Sweeper::panicked`]) and sweeps nothing.
//!
//! `tests/loom.rs` checks this protocol under loom.

use std::time::{Duration, Instant};

use std::sync::Arc;

use super::pager::{lock, wait_for};
use super::panic_message;
use super::sync::{AtomicU32, AtomicU64, Builder, Condvar, JoinHandle, Mutex, Ordering};

/// What a structure does for one level of a sweep (see the module docs).
pub trait SweepStep<Q>: Send + 'static {
    /// A sweep for `query` starts; level 0 is complete ([`Sweeper::prepare`]'s top-level load
    /// made it so).
    fn begin(&mut self, query: &Q);

    /// Make level `level` (1 up to the last) complete for `query`. Check
    /// [`Sweep::is_stale`] between pieces of work and return [`StepOutcome::Abandoned`] once
    /// it is true.
    fn level(&mut self, level: u32, query: &Q, sweep: &Sweep<'_>) -> StepOutcome;
}

/// How a step ended.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum StepOutcome {
    /// The level is complete (published unless the query changed meanwhile).
    Complete,
    /// The query changed: the sweep ends, nothing is published.
    Abandoned,
    /// The sweep stops here, for this reason ([`Sweeper::error`]); the levels published so far
    /// stay.
    Failed(String),
}

/// What a running step can ask of its sweep.
pub struct Sweep<'a> {
    generation: &'a AtomicU64,
    current: u64,
}

impl Sweep<'_> {
    /// Whether the query changed (or the sweeper is stopping) since this sweep began.
    #[inline]
    pub fn is_stale(&self) -> bool {
        self.generation.load(Ordering::Acquire) != self.current
    }
}

/// What was published for the current query.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SweepStatus {
    /// Seconds from [`Sweeper::prepare`] until each level was complete (`None`: not yet).
    pub level_seconds: Vec<Option<f64>>,
    /// Whether every level is complete.
    pub finished: bool,
    /// Why the sweep stopped early, if it did.
    pub error: Option<String>,
}

struct Control<Q> {
    query: Option<Q>,
    generation: u64,
    stop: bool,
}

struct Status {
    start: Instant,
    level_seconds: Vec<Option<f64>>,
    error: Option<String>,
    /// Set when a step panicked: the thread has ended, and this is every later sweep's error.
    panicked: Option<String>,
}

struct Shared<Q> {
    levels: u32,
    control: Mutex<Control<Q>>,
    wake: Condvar,
    /// Held by the sweeper thread during a sweep, and by `prepare` while it resets the state.
    sweep_lock: Mutex<()>,
    /// `control.generation`, readable without the lock.
    generation: AtomicU64,
    /// Levels complete for the current query.
    done: AtomicU32,
    status: Mutex<Status>,
    /// Signalled when a level is published or the sweep fails.
    changed: Condvar,
}

/// A sweeper thread over `levels` levels, running a [`SweepStep`] (see the module docs).
/// Dropping it stops the sweep at the step's next check and joins the thread.
pub struct Sweeper<Q> {
    shared: Arc<Shared<Q>>,
    thread: Option<JoinHandle<()>>,
}

impl<Q: Clone + Send + 'static> Sweeper<Q> {
    /// Start the thread (named `name`); it waits for the first [`Sweeper::prepare`].
    pub fn new<S: SweepStep<Q>>(levels: u32, name: &str, step: S) -> std::io::Result<Self> {
        let shared = Arc::new(Shared {
            levels,
            control: Mutex::new(Control {
                query: None,
                generation: 0,
                stop: false,
            }),
            wake: Condvar::new(),
            sweep_lock: Mutex::new(()),
            generation: AtomicU64::new(0),
            done: AtomicU32::new(0),
            status: Mutex::new(Status {
                start: Instant::now(),
                level_seconds: Vec::new(),
                error: None,
                panicked: None,
            }),
            changed: Condvar::new(),
        });
        let sh = shared.clone();
        let thread = Builder::new()
            .name(name.into())
            .spawn(move || sh.run(step))?;
        Ok(Sweeper {
            shared,
            thread: Some(thread),
        })
    }

    /// Hand over a new query: stop the running sweep and wait until it has stopped, reset what
    /// was published, run `top` (the caller makes level 0 complete, e.g. loads it), publish
    /// level 0, then start a sweep of the other levels for `query`. When `top` fails, nothing is
    /// swept (until the next `prepare`) and its error is returned.
    pub fn prepare<E>(&self, query: Q, top: impl FnOnce() -> Result<(), E>) -> Result<(), E> {
        let sh = &*self.shared;
        let start = Instant::now();
        sh.set_query(None);
        let sweeping = lock(&sh.sweep_lock);
        sh.done.store(0, Ordering::Release);
        {
            let mut s = lock(&sh.status);
            let panicked = s.panicked.take();
            *s = Status {
                start,
                level_seconds: vec![None; sh.levels as usize],
                error: panicked.clone(),
                panicked,
            };
        }
        top()?;
        sh.publish(1);
        sh.set_query(Some(query));
        drop(sweeping);
        sh.wake.notify_all();
        Ok(())
    }

    /// Levels complete for the current query (`Acquire`: what their steps did is visible).
    #[inline]
    pub fn levels_done(&self) -> u32 {
        self.shared.done.load(Ordering::Acquire)
    }

    /// The number of levels.
    pub fn levels(&self) -> u32 {
        self.shared.levels
    }

    /// Why the sweep for the current query stopped early, if it did.
    pub fn error(&self) -> Option<String> {
        lock(&self.shared.status).error.clone()
    }

    /// Why the sweeper thread ended, if a step panicked (see the module docs): nothing is
    /// swept any more.
    pub fn panicked(&self) -> Option<String> {
        lock(&self.shared.status).panicked.clone()
    }

    /// What was published for the current query.
    pub fn status(&self) -> SweepStatus {
        let s = lock(&self.shared.status);
        SweepStatus {
            level_seconds: s.level_seconds.clone(),
            finished: self.levels_done() >= self.shared.levels,
            error: s.error.clone(),
        }
    }

    /// Wait until every level is complete (`true`), the sweep failed or `timeout` passed.
    pub fn wait_complete(&self, timeout: Duration) -> bool {
        let sh = &*self.shared;
        let deadline = Instant::now() + timeout;
        wait_for(&sh.status, &sh.changed, deadline, |s| {
            let complete = sh.done.load(Ordering::Acquire) >= sh.levels;
            (complete || s.error.is_some()).then_some(complete)
        })
    }
}

impl<Q> Drop for Sweeper<Q> {
    fn drop(&mut self) {
        {
            // A sweep in progress stops at its next check of the generation.
            let mut c = lock(&self.shared.control);
            c.stop = true;
            c.generation += 1;
            self.shared
                .generation
                .store(c.generation, Ordering::Release);
        }
        self.shared.wake.notify_all();
        if let Some(h) = self.thread.take() {
            let _ = h.join();
        }
    }
}

impl<Q: Clone> Shared<Q> {
    /// A new generation, with `query` for the thread (`None`: nothing to sweep).
    fn set_query(&self, query: Option<Q>) {
        let mut c = lock(&self.control);
        c.generation += 1;
        c.query = query;
        self.generation.store(c.generation, Ordering::Release);
    }

    /// Levels `0..levels` are complete.
    fn publish(&self, levels: u32) {
        let mut s = lock(&self.status);
        self.done.store(levels, Ordering::Release);
        let secs = s.start.elapsed().as_secs_f64();
        if let Some(slot) = s.level_seconds.get_mut(levels as usize - 1) {
            *slot = Some(secs);
        }
        drop(s);
        self.changed.notify_all();
    }

    fn fail(&self, why: String) {
        lock(&self.status).error = Some(why);
        self.changed.notify_all();
    }

    /// The sweeper thread.
    fn run<S: SweepStep<Q>>(&self, mut step: S) {
        let mut seen = 0u64;
        loop {
            let (generation, query) = {
                let mut c = lock(&self.control);
                while !c.stop && c.generation == seen {
                    c = self.wake.wait(c).unwrap_or_else(|e| e.into_inner());
                }
                if c.stop {
                    return;
                }
                (c.generation, c.query.clone())
            };
            seen = generation;
            if let Some(q) = query {
                let _sweeping = lock(&self.sweep_lock);
                if self.generation.load(Ordering::Acquire) == generation {
                    // The step is the structure's code: a panic in it must not leave
                    // `wait_complete` waiting for a thread that is gone.
                    let swept = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                        self.sweep(&mut step, generation, &q)
                    }));
                    if let Err(payload) = swept {
                        let why =
                            format!("the loader thread panicked: {}", panic_message(&*payload));
                        lock(&self.status).panicked = Some(why.clone());
                        self.fail(why);
                        return;
                    }
                }
            }
        }
    }

    /// One sweep for `query` (generation `current`); returns early when the query changes.
    fn sweep<S: SweepStep<Q>>(&self, step: &mut S, current: u64, query: &Q) {
        let sweep = Sweep {
            generation: &self.generation,
            current,
        };
        step.begin(query);
        for level in 1..self.levels {
            match step.level(level, query, &sweep) {
                StepOutcome::Complete => {}
                StepOutcome::Abandoned => return,
                StepOutcome::Failed(why) => return self.fail(why),
            }
            if sweep.is_stale() {
                return;
            }
            self.publish(level + 1);
        }
    }
}
