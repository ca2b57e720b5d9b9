//! The one real volume the testbed uses: the `ch2better` MRI template (301×370×316, u8,
//! spacing 0.5 mm; values 0–130, the background 0, the skull-stripped brain above ≈ 50) that
//! Debian's `mricron-data` package installs (`apt-get install mricron-data`). It is never
//! downloaded; benches and experiments skip it with a message when it is absent.

use std::path::PathBuf;

/// Where `mricron-data` installs the template.
pub const DEBIAN_PATH: &str = "/usr/share/mricron/templates/ch2better.nii.gz";

/// The environment variable that points at another copy of the file.
pub const ENV: &str = "ISOACCEL_MRI";

/// The name the command line and the benches use for it.
pub const NAME: &str = "mri";

/// An iso-value on the brain's outer surface.
pub const ISO: f32 = 60.0;

/// The file, if it is installed (`$ISOACCEL_MRI` first, then [`DEBIAN_PATH`]).
pub fn path() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os(ENV).map(PathBuf::from) {
        return p.is_file().then_some(p);
    }
    let p = PathBuf::from(DEBIAN_PATH);
    p.is_file().then_some(p)
}

/// Why the MRI volume is skipped, for messages.
pub fn missing_message() -> String {
    format!(
        "skipping the MRI volume: {DEBIAN_PATH} is absent (install Debian's mricron-data, \
         `apt-get install mricron-data`, or set {ENV} to a copy of ch2better.nii.gz)"
    )
}
