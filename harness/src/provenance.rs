//! Where a result came from: command line, git revision, date, machine. Written beside every
//! result file.

use std::process::Command;
use std::time::{SystemTime, UNIX_EPOCH};

use serde::Serialize;

/// The provenance of a result.
#[derive(Clone, Debug, Serialize)]
pub struct Provenance {
    pub command_line: Vec<String>,
    pub git_revision: String,
    /// UTC, `YYYY-MM-DDTHH:MM:SSZ`.
    pub date: String,
    pub cpu: String,
    pub cores: usize,
    /// Threads of rayon's pool the result was computed with (`--threads`, `RAYON_NUM_THREADS`,
    /// or every core).
    pub threads: usize,
    pub memory_bytes: u64,
    pub os: String,
    pub isoaccel_version: String,
    /// `rustc --version` of the compiler that built the program.
    pub rustc_version: String,
    /// Cargo's profile of the build: `release` or `debug` (custom profiles by the one they
    /// inherit from), and its optimisation level.
    pub build_profile: String,
    pub opt_level: String,
    /// Whether debug assertions (and overflow checks) were on.
    pub debug_assertions: bool,
}

impl Provenance {
    /// Collect it for the running process.
    pub fn collect() -> Provenance {
        Provenance {
            command_line: std::env::args().collect(),
            git_revision: git_revision(),
            date: utc_now(),
            cpu: cpu_name(),
            cores: std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1),
            threads: rayon::current_num_threads(),
            memory_bytes: memory_bytes(),
            os: std::env::consts::OS.to_string(),
            isoaccel_version: env!("CARGO_PKG_VERSION").to_string(),
            rustc_version: env!("ISOACCEL_RUSTC_VERSION").to_string(),
            build_profile: env!("ISOACCEL_BUILD_PROFILE").to_string(),
            opt_level: env!("ISOACCEL_OPT_LEVEL").to_string(),
            debug_assertions: cfg!(debug_assertions),
        }
    }

    /// One line for the top of printed tables.
    pub fn machine_line(&self) -> String {
        format!(
            "{} · {} cores ({} threads) · {:.1} GiB · git {} · {} build, {}",
            self.cpu,
            self.cores,
            self.threads,
            self.memory_bytes as f64 / (1u64 << 30) as f64,
            &self.git_revision[..self.git_revision.len().min(10)],
            self.build_profile,
            self.rustc_version
        )
    }
}

/// The revision of the working folder's repository, or, when the program runs outside one, of
/// the repository it was built from.
fn git_revision() -> String {
    let rev_in = |dir: Option<&'static str>| {
        let mut c = Command::new("git");
        if let Some(d) = dir {
            c.args(["-C", d]);
        }
        c.args(["rev-parse", "HEAD"])
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
            .map(|rev| (rev, dir))
    };
    let built_from = env!("CARGO_MANIFEST_DIR");
    let Some((rev, dir)) = rev_in(None).or_else(|| rev_in(Some(built_from))) else {
        return "unknown".to_string();
    };
    let mut status = Command::new("git");
    if let Some(d) = dir {
        status.args(["-C", d]);
    }
    let dirty = status
        .args(["status", "--porcelain", "--untracked-files=no"])
        .output()
        .ok()
        .is_some_and(|o| !o.stdout.is_empty());
    if dirty {
        format!("{rev}-dirty")
    } else {
        rev
    }
}

/// The text after the `:` of the first line of `/proc/{file}` that starts with `key`, trimmed.
fn proc_value(file: &str, key: &str) -> Option<String> {
    let text = std::fs::read_to_string(format!("/proc/{file}")).ok()?;
    let line = text.lines().find(|l| l.starts_with(key))?;
    line.split(':').nth(1).map(|v| v.trim().to_string())
}

fn cpu_name() -> String {
    proc_value("cpuinfo", "model name").unwrap_or_else(|| std::env::consts::ARCH.to_string())
}

fn memory_bytes() -> u64 {
    proc_value("meminfo", "MemTotal:")
        .and_then(|v| v.split_whitespace().next()?.parse::<u64>().ok())
        .map(|kb| kb * 1024)
        .unwrap_or(0)
}

/// The current UTC time as `YYYY-MM-DDTHH:MM:SSZ`.
pub fn utc_now() -> String {
    let secs = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs() as i64)
        .unwrap_or(0);
    format_utc(secs)
}

/// Format seconds since the Unix epoch as `YYYY-MM-DDTHH:MM:SSZ` (proleptic Gregorian).
pub fn format_utc(secs: i64) -> String {
    let days = secs.div_euclid(86_400);
    let rem = secs.rem_euclid(86_400);
    // Civil date from days since 1970-01-01 (Howard Hinnant's well-known algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + (m <= 2) as i64;
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        (rem / 60) % 60,
        rem % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_formatting() {
        assert_eq!(format_utc(0), "1970-01-01T00:00:00Z");
        assert_eq!(format_utc(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(format_utc(1_796_980_271), "2026-12-11T09:11:11Z");
    }
}
