//! What the tests of the structure files share: a small volume with distinct-looking samples,
//! and the message of an open that must fail.

use std::fmt::Display;
use std::path::Path;

use structures::{Volume, Voxel};

/// A volume of `dims` whose sample at (i, j, k) is `(w·(i, j, k)) % modulus`: no axis looks
/// like another, so a swapped axis or a wrong memory order shows.
pub fn weighted<T: Voxel + TryFrom<usize>>(
    dims: [usize; 3],
    w: [usize; 3],
    modulus: usize,
) -> Volume<T> {
    Volume::from_fn(dims, |i, j, k| {
        let s = (i * w[0] + j * w[1] + k * w[2]) % modulus;
        T::try_from(s).unwrap_or_else(|_| panic!("{s} does not fit the voxel type"))
    })
    .unwrap()
}

/// The message of the error with which opening `p` failed, as `opened` tells.
pub fn open_err<S, E: Display>(p: &Path, opened: Result<S, E>) -> String {
    match opened {
        Ok(_) => panic!("{} opened", p.display()),
        Err(e) => e.to_string(),
    }
}

/// Each cut of the file `good` written to `bad` is refused, as shorter than a header or as
/// truncated.
pub fn cuts_are_refused(
    good: &[u8],
    bad: &Path,
    cuts: &[usize],
    open_err: impl Fn(&Path) -> String,
) {
    for &cut in cuts {
        std::fs::write(bad, &good[..cut]).unwrap();
        let e = open_err(bad);
        assert!(
            e.contains("shorter than") || e.contains("truncated"),
            "cut {cut}: {e}"
        );
    }
}
