//! Disk models: replay an [`IoTrace`](structures::ooc::IoTrace)'s reads through a simple model
//! of a disk to predict how long they would take there.
//!
//! A model has a *positioning time* (seek plus rotational latency for a hard disk, command
//! latency for a solid-state disk), charged for every read that does not continue where the
//! previous read ended (another offset, or another file: another [`IoEvent::tag`]), and a
//! *transfer rate*. A read a short way *ahead* of the previous one in the same file costs the
//! lesser of a positioning time and passing over the gap at the transfer rate (the disk reads
//! through, or waits for the gap to pass under the head; a sweep that skips a few pages at a
//! time is not charged a seek per skip). Reads are replayed one after the other in the order
//! they were issued, as on a single-queue disk; the page cache, read-ahead and command queueing
//! are not modelled. The predicted time is therefore what the trace costs on that disk when
//! nothing overlaps, which is the paper's situation (one loader thread, blocking reads).
//!
//! The four models are nominal figures, not measurements (MB = 10⁶ bytes):
//!
//! | model       | positioning | transfer   | basis |
//! |-------------|-------------|------------|-------|
//! | `hdd-2007`  | 8.5 ms      | 60 MB/s    | a 7200 rpm desktop disk of 2007: ≈ 4.3 ms average seek plus 4.2 ms half a rotation, ≈ 60 MB/s sustained |
//! | `hdd-today` | 8.0 ms      | 150 MB/s   | a 7200 rpm disk of today: seek and rotation barely changed, ≈ 150 MB/s sustained |
//! | `sata-ssd`  | 0.1 ms      | 550 MB/s   | the SATA 3 interface limit; ≈ 0.1 ms read latency |
//! | `nvme`      | 0.02 ms     | 3000 MB/s  | a PCIe 3.0 ×4 NVMe disk; ≈ 20 µs read latency |

use structures::ooc::IoEvent;

/// A disk: positioning time and transfer rate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DiskModel {
    /// Short name used in result files.
    pub name: &'static str,
    /// Seconds charged for a read that does not continue the previous one.
    pub seek_seconds: f64,
    /// Sustained transfer rate, bytes per second.
    pub bytes_per_second: f64,
}

/// A hard disk of 2007 (the paper's machine).
pub const HDD_2007: DiskModel = DiskModel {
    name: "hdd-2007",
    seek_seconds: 8.5e-3,
    bytes_per_second: 60e6,
};
/// A hard disk of today.
pub const HDD_TODAY: DiskModel = DiskModel {
    name: "hdd-today",
    seek_seconds: 8.0e-3,
    bytes_per_second: 150e6,
};
/// A SATA solid-state disk.
pub const SATA_SSD: DiskModel = DiskModel {
    name: "sata-ssd",
    seek_seconds: 0.1e-3,
    bytes_per_second: 550e6,
};
/// An NVMe solid-state disk.
pub const NVME: DiskModel = DiskModel {
    name: "nvme",
    seek_seconds: 0.02e-3,
    bytes_per_second: 3000e6,
};

/// The four models, slowest first.
pub const MODELS: [DiskModel; 4] = [HDD_2007, HDD_TODAY, SATA_SSD, NVME];

/// What replaying a trace through a model predicts.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Replay {
    /// Predicted seconds for all reads, one after the other.
    pub seconds: f64,
    /// Of those, positioning and transfer.
    pub seek_seconds: f64,
    pub transfer_seconds: f64,
    /// Reads that were charged a positioning time.
    pub seeks: u64,
    /// Bytes of forward gaps passed over instead of seeking (their time is in
    /// `transfer_seconds`).
    pub skipped_bytes: u64,
    pub reads: u64,
    pub bytes: u64,
}

impl DiskModel {
    /// What reaching `e` costs after the previous read ended at `head`: (a seek?, bytes of a
    /// forward gap passed over).
    fn reach(&self, head: Option<(u32, u64)>, e: &IoEvent) -> (bool, u64) {
        match head {
            Some((tag, end)) if tag == e.tag && e.offset == end => (false, 0),
            Some((tag, end)) if tag == e.tag && e.offset > end => {
                let gap = e.offset - end;
                if (gap as f64) / self.bytes_per_second < self.seek_seconds {
                    (false, gap)
                } else {
                    (true, 0)
                }
            }
            _ => (true, 0),
        }
    }

    /// Replay `events` in order (see the module docs).
    pub fn replay(&self, events: &[IoEvent]) -> Replay {
        let mut r = Replay::default();
        // Where the previous read ended: (tag, offset).
        let mut head: Option<(u32, u64)> = None;
        for e in events {
            if e.len == 0 {
                continue;
            }
            let (seek, skipped) = self.reach(head, e);
            r.seeks += seek as u64;
            r.skipped_bytes += skipped;
            r.reads += 1;
            r.bytes += e.len;
            head = Some((e.tag, e.offset + e.len));
        }
        r.seek_seconds = r.seeks as f64 * self.seek_seconds;
        r.transfer_seconds = (r.bytes + r.skipped_bytes) as f64 / self.bytes_per_second;
        r.seconds = r.seek_seconds + r.transfer_seconds;
        r
    }

    /// The predicted time at which each read of `events` has finished (same order; empty reads
    /// finish when the previous one did).
    pub fn finish_times(&self, events: &[IoEvent]) -> Vec<f64> {
        let mut t = 0.0;
        let mut head: Option<(u32, u64)> = None;
        events
            .iter()
            .map(|e| {
                if e.len > 0 {
                    let (seek, skipped) = self.reach(head, e);
                    if seek {
                        t += self.seek_seconds;
                    }
                    t += (e.len + skipped) as f64 / self.bytes_per_second;
                    head = Some((e.tag, e.offset + e.len));
                }
                t
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ev(offset: u64, len: u64, tag: u32) -> IoEvent {
        IoEvent {
            t: 0.0,
            offset,
            len,
            tag,
        }
    }

    const DISK: DiskModel = DiskModel {
        name: "test",
        seek_seconds: 0.01,
        bytes_per_second: 1000.0,
    };

    #[test]
    fn empty_trace_costs_nothing() {
        assert_eq!(DISK.replay(&[]), Replay::default());
    }

    /// The reads of `t` finish at the times of `want` (seconds).
    fn finish_at(t: &[IoEvent], want: &[f64]) {
        let f = DISK.finish_times(t);
        for (a, b) in f.iter().zip(want) {
            assert!((a - b).abs() < 1e-12, "{f:?}");
        }
    }

    #[test]
    fn one_sequential_run_pays_one_seek() {
        // 3 reads of 100 bytes back to back: one seek (0.01 s) + 300 bytes / 1000 B/s.
        let t = [ev(0, 100, 0), ev(100, 100, 0), ev(200, 100, 0)];
        let r = DISK.replay(&t);
        assert_eq!((r.seeks, r.reads, r.bytes), (1, 3, 300));
        assert!((r.seconds - 0.31).abs() < 1e-12, "{r:?}");
        assert!((r.seek_seconds - 0.01).abs() < 1e-12);
        assert!((r.transfer_seconds - 0.3).abs() < 1e-12);
    }

    #[test]
    fn gaps_backward_reads_and_other_files_seek() {
        // 0..100, then a gap (seek), 300..400, then backwards to 100 (seek), then 200..300
        // continues it (no seek), then the same offset in another file (seek).
        let t = [
            ev(0, 100, 0),
            ev(300, 100, 0),
            ev(100, 100, 0),
            ev(200, 100, 0),
            ev(300, 100, 1),
        ];
        let r = DISK.replay(&t);
        assert_eq!(r.seeks, 4);
        assert!((r.seconds - (4.0 * 0.01 + 0.5)).abs() < 1e-12, "{r:?}");
        finish_at(&t, &[0.11, 0.22, 0.33, 0.43, 0.54]);
    }

    #[test]
    fn a_short_forward_gap_is_passed_over_not_sought() {
        // Seek 0.01 s = 10 bytes at 1000 B/s: a 5-byte gap ahead is read through (0.005 s);
        // a 5-byte gap behind is a seek; a 20-byte gap ahead is a seek.
        let t = [
            ev(0, 100, 0),
            ev(105, 100, 0),
            ev(200, 100, 0),
            ev(320, 100, 0),
        ];
        let r = DISK.replay(&t);
        assert_eq!((r.seeks, r.skipped_bytes, r.bytes), (3, 5, 400));
        assert!((r.seconds - (3.0 * 0.01 + 0.405)).abs() < 1e-12, "{r:?}");
        finish_at(&t, &[0.11, 0.215, 0.325, 0.435]);
    }

    #[test]
    fn empty_reads_are_ignored() {
        let t = [ev(0, 100, 0), ev(5000, 0, 0), ev(100, 100, 0)];
        let r = DISK.replay(&t);
        assert_eq!((r.seeks, r.reads, r.bytes), (1, 2, 200));
    }

    #[test]
    fn models_order_by_speed() {
        // 1000 scattered 4 KiB reads, each 1 MiB after the previous one's end (a gap longer
        // than any model's seek time at its rate): each model is faster than the one before.
        let t: Vec<IoEvent> = (0..1000)
            .map(|i| ev(i * (4096 + (1 << 20)), 4096, 0))
            .collect();
        let s: Vec<f64> = MODELS.iter().map(|m| m.replay(&t).seconds).collect();
        assert!(s.windows(2).all(|w| w[0] > w[1]), "{s:?}");
        // hdd-2007: 1000 × 8.5 ms + 4.096 MB / 60 MB/s.
        assert!((s[0] - (8.5 + 4.096e6 / 60e6)).abs() < 1e-9, "{s:?}");
        // Every other 4 KiB page instead: the 2007 disk reads through the 4 KiB gaps (68 µs
        // each, less than a seek): one seek, twice the bytes.
        let t: Vec<IoEvent> = (0..1000).map(|i| ev(i * 8192, 4096, 0)).collect();
        let hdd = HDD_2007.replay(&t);
        assert_eq!((hdd.seeks, hdd.skipped_bytes), (1, 999 * 4096));
        assert!(
            (hdd.seconds - (8.5e-3 + 1999.0 * 4096.0 / 60e6)).abs() < 1e-9,
            "{hdd:?}"
        );
    }
}
