//! Resident memory of this process (Linux `/proc/self/status`); `None` elsewhere.

fn status_kb(field: &str) -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with(field))?;
    line.split_whitespace().nth(1)?.parse::<u64>().ok()
}
/// Bytes resident now (VmRSS).
pub fn current() -> Option<u64> {
    status_kb("VmRSS:").map(|k| k * 1024)
}
/// The peak resident bytes since the last [`reset_peak`] (VmHWM).
pub fn peak() -> Option<u64> {
    status_kb("VmHWM:").map(|k| k * 1024)
}
/// Reset the peak to the current resident size (writing 5 to `/proc/self/clear_refs`,
/// Linux ≥ 4.0); returns whether it worked.
pub fn reset_peak() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}
/// Anonymous bytes resident now (RssAnon: the heap and stacks, not mapped files, whose
/// pages are page cache the kernel may take back).
pub fn anon() -> Option<u64> {
    status_kb("RssAnon:").map(|k| k * 1024)
}

/// The largest [`anon`] seen by a thread that reads it every few milliseconds (the kernel
/// keeps no peak of it), from [`AnonPeak::start`] to [`AnonPeak::stop`].
pub struct AnonPeak {
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    thread: std::thread::JoinHandle<Option<u64>>,
}

impl AnonPeak {
    /// Start sampling every `period`.
    pub fn start(period: std::time::Duration) -> AnonPeak {
        use std::sync::atomic::{AtomicBool, Ordering};
        let stop = std::sync::Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let thread = std::thread::spawn(move || {
            let mut peak = anon();
            loop {
                peak = peak.max(anon());
                if flag.load(Ordering::Acquire) {
                    return peak;
                }
                std::thread::sleep(period);
            }
        });
        AnonPeak { stop, thread }
    }
    /// Stop; the peak, `None` where RssAnon cannot be read.
    pub fn stop(self) -> Option<u64> {
        self.stop.store(true, std::sync::atomic::Ordering::Release);
        self.thread.join().unwrap_or(None)
    }
}
