//! Progress of long steps (a structure's build, a data set's generation), reported to a sink
//! the caller hands in: the command line draws bars with it on a terminal; this crate draws
//! nothing itself.
//!
//! A build asks its [`Progress`] for a [`Step`] per stage (`"levels of detail"`, `"bricks"`,
//! ...), with the stage's total units, and counts units done (from any thread); the step ends
//! when it is dropped. Without a sink ([`Progress::none`], the default) all of it costs a
//! branch.

use std::fmt;
use std::sync::Arc;

/// Where progress goes: implemented by the caller (e.g. a progress bar).
pub trait ProgressSink: Send + Sync {
    /// A step begins: what it does and how many units it has.
    fn begin(&self, what: &str, total: u64);
    /// `n` more units of the current step are done.
    fn advance(&self, n: u64);
    /// The current step is over.
    fn end(&self);
}

/// A build's progress: a sink, or none.
#[derive(Clone, Default)]
pub struct Progress(Option<Arc<dyn ProgressSink>>);

impl fmt::Debug for Progress {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(if self.0.is_some() {
            "Progress(reported)"
        } else {
            "Progress(none)"
        })
    }
}

impl Progress {
    /// Progress reported to nobody.
    pub fn none() -> Progress {
        Progress(None)
    }

    /// Progress reported to `sink`.
    pub fn to(sink: Arc<dyn ProgressSink>) -> Progress {
        Progress(Some(sink))
    }

    /// Whether anybody listens.
    pub fn is_reported(&self) -> bool {
        self.0.is_some()
    }

    /// A step of `total` units doing `what`; it ends when dropped.
    pub fn step(&self, what: &str, total: u64) -> Step<'_> {
        if let Some(s) = &self.0 {
            s.begin(what, total);
        }
        Step(self.0.as_deref())
    }

    /// A step of one unit doing `what`: `f`, reported done when it returns.
    pub fn whole<R>(&self, what: &str, f: impl FnOnce() -> R) -> R {
        let step = self.step(what, 1);
        let r = f();
        step.inc(1);
        r
    }
}

/// One step of a [`Progress`]: count its units with [`Step::inc`] (from any thread).
pub struct Step<'a>(Option<&'a dyn ProgressSink>);

impl Step<'_> {
    /// `n` more units are done.
    #[inline]
    pub fn inc(&self, n: u64) {
        if let Some(s) = self.0 {
            s.advance(n);
        }
    }
}

impl Drop for Step<'_> {
    fn drop(&mut self) {
        if let Some(s) = self.0 {
            s.end();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Mutex;

    #[derive(Default)]
    struct Log(Mutex<Vec<String>>);

    impl ProgressSink for Log {
        fn begin(&self, what: &str, total: u64) {
            self.0.lock().unwrap().push(format!("begin {what} {total}"));
        }
        fn advance(&self, n: u64) {
            self.0.lock().unwrap().push(format!("+{n}"));
        }
        fn end(&self) {
            self.0.lock().unwrap().push("end".into());
        }
    }

    #[test]
    fn steps_reach_the_sink_in_order_and_end_when_dropped() {
        let log = Arc::new(Log::default());
        let p = Progress::to(log.clone());
        assert!(p.is_reported());
        {
            let s = p.step("bricks", 3);
            s.inc(1);
            s.inc(2);
        }
        let _ = p.step("nodes", 0);
        assert_eq!(
            *log.0.lock().unwrap(),
            ["begin bricks 3", "+1", "+2", "end", "begin nodes 0", "end"]
        );
        // Without a sink nothing happens (and nothing needs one).
        let none = Progress::none();
        assert!(!none.is_reported());
        none.step("x", 1).inc(1);
        assert_eq!(format!("{none:?}"), "Progress(none)");
    }
}
