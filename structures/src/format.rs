//! What every structure file format shares (`treelet`, `wald`, `grid`, `octree`).
//!
//! * **A header page** that starts with 8 magic bytes and a little-endian u32 format version,
//!   then the format's own little-endian fields, then a CRC-32 of everything before it (at
//!   `crc_at`), zero-padded to the header's size. [`Fields`] writes one, [`read_header_page`]
//!   checks length, magic, version and CRC, and [`Head`] reads fields from the checked bytes.
//! * **A voxel code**: the voxel type as a small integer, counted from a format's first code
//!   ([`voxel_code`], [`voxel_of`]); `wald`, `grid` and `octree` count from 0, `treelet` from 1.
//! * **Checks of the fields every format has**: dims ([`crate::volume::check_dims`]) and a
//!   positive, finite spacing ([`check_spacing`]).
//! * **Atomic writes**: [`write_atomically`] (to `NAME.tmp-PID`, fsync, rename).
//!
//! Each format keeps its own field order and version; this module only writes and reads them.

use std::path::Path;

use crate::accel::StructureError;

use crate::volume::{VolumeError, VoxelType};
use std::path::PathBuf;

/// The error of a file whose contents are wrong.
pub fn bad(path: &Path, why: impl Into<String>) -> StructureError {
    StructureError::Format {
        path: path.to_path_buf(),
        why: why.into(),
    }
}

/// A header being written: magic, version, then fields in order, little-endian.
pub struct Fields(Vec<u8>);

impl Fields {
    /// A header of a format with `magic` and `version`.
    pub fn new(magic: &[u8; 8], version: u32) -> Fields {
        let mut b = Vec::with_capacity(4096);
        b.extend_from_slice(magic);
        b.extend_from_slice(&version.to_le_bytes());
        Fields(b)
    }

    pub fn u8(&mut self, v: u8) -> &mut Fields {
        self.0.push(v);
        self
    }

    pub fn u32(&mut self, v: u32) -> &mut Fields {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }

    pub fn u64(&mut self, v: u64) -> &mut Fields {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }

    pub fn f32(&mut self, v: f32) -> &mut Fields {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }

    pub fn f64(&mut self, v: f64) -> &mut Fields {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// Several u32 fields.
    pub fn u32s(&mut self, v: &[u32]) -> &mut Fields {
        v.iter().for_each(|&x| {
            self.u32(x);
        });
        self
    }

    /// Several u64 fields.
    pub fn u64s(&mut self, v: &[u64]) -> &mut Fields {
        v.iter().for_each(|&x| {
            self.u64(x);
        });
        self
    }

    /// Several f32 fields.
    pub fn f32s(&mut self, v: &[f32]) -> &mut Fields {
        v.iter().for_each(|&x| {
            self.f32(x);
        });
        self
    }

    /// `n` zero bytes (reserved).
    pub fn zeros(&mut self, n: usize) -> &mut Fields {
        self.0.resize(self.0.len() + n, 0);
        self
    }

    /// Bytes written so far.
    pub fn len(&self) -> usize {
        self.0.len()
    }

    /// Whether nothing but magic and version is written (never: kept for clippy's sake).
    pub fn is_empty(&self) -> bool {
        self.0.len() <= 12
    }

    /// The header: the CRC-32 of the fields appended (they must end at `crc_at`), then zeros
    /// up to `header_bytes`.
    pub fn seal(mut self, crc_at: usize, header_bytes: usize) -> Vec<u8> {
        assert_eq!(
            self.0.len(),
            crc_at,
            "the header's fields end where its CRC goes"
        );
        let crc = crc32fast::hash(&self.0);
        self.u32(crc);
        assert!(self.0.len() <= header_bytes, "the header fits its page");
        self.0.resize(header_bytes, 0);
        self.0
    }
}

/// Fields read from a checked header, by byte offset.
pub struct Head<'a>(pub &'a [u8]);

impl Head<'_> {
    pub fn u8(&self, o: usize) -> u8 {
        self.0[o]
    }

    pub fn u32(&self, o: usize) -> u32 {
        u32::from_le_bytes(self.0[o..o + 4].try_into().expect("4 bytes"))
    }

    pub fn u64(&self, o: usize) -> u64 {
        u64::from_le_bytes(self.0[o..o + 8].try_into().expect("8 bytes"))
    }

    pub fn f32(&self, o: usize) -> f32 {
        f32::from_le_bytes(self.0[o..o + 4].try_into().expect("4 bytes"))
    }

    pub fn f64(&self, o: usize) -> f64 {
        f64::from_le_bytes(self.0[o..o + 8].try_into().expect("8 bytes"))
    }

    /// `N` u64 fields from `o`.
    pub fn u64s<const N: usize>(&self, o: usize) -> [u64; N] {
        std::array::from_fn(|n| self.u64(o + 8 * n))
    }

    /// `N` u32 fields from `o`.
    pub fn u32s<const N: usize>(&self, o: usize) -> [u32; N] {
        std::array::from_fn(|n| self.u32(o + 4 * n))
    }

    /// `N` f32 fields from `o`.
    pub fn f32s<const N: usize>(&self, o: usize) -> [f32; N] {
        std::array::from_fn(|n| self.f32(o + 4 * n))
    }
}

/// The code of voxel type `v` in a format whose codes start at `first`.
pub fn voxel_code(v: VoxelType, first: u32) -> u32 {
    first
        + match v {
            VoxelType::U8 => 0,
            VoxelType::U16 => 1,
            VoxelType::F32 => 2,
        }
}

/// The voxel type of `code` in a format whose codes start at `first`, or an error naming it.
pub fn voxel_of(path: &Path, code: u32, first: u32) -> Result<VoxelType, StructureError> {
    match code.checked_sub(first) {
        Some(0) => Ok(VoxelType::U8),
        Some(1) => Ok(VoxelType::U16),
        Some(2) => Ok(VoxelType::F32),
        _ => Err(bad(path, format!("unknown voxel type code {code}"))),
    }
}

/// Whether the file at `path` starts with the 8 bytes `magic` (a file that cannot be read
/// starts with nothing).
pub fn has_magic(path: &Path, magic: &[u8; 8]) -> bool {
    use std::io::Read;
    let mut m = [0u8; 8];
    std::fs::File::open(path)
        .and_then(|mut f| f.read_exact(&mut m))
        .is_ok()
        && &m == magic
}

/// Why a sample spacing is unusable (`None`: finite and positive on every axis).
pub fn spacing_problem(spacing: [f32; 3]) -> Option<String> {
    (!spacing.iter().all(|s| s.is_finite() && *s > 0.0))
        .then(|| format!("spacing {spacing:?} is not positive and finite"))
}

/// Check a structure header's sample spacing: finite and positive on every axis.
pub fn check_spacing(path: &Path, spacing: [f32; 3]) -> Result<(), StructureError> {
    match spacing_problem(spacing) {
        None => Ok(()),
        Some(why) => Err(bad(path, why)),
    }
}

/// Read the header page of a structure file and check what every structure file shares: the
/// file is at least `header_bytes` long, starts with `magic`, has format `version` (a u32 at
/// byte 8), and the CRC-32 of its first `crc_at` bytes equals the u32 stored at `crc_at`.
/// Returns the header bytes and the file's length. `kind` names the format in errors.
pub fn read_header_page(
    path: &Path,
    kind: &str,
    magic: &[u8; 8],
    version: u32,
    header_bytes: usize,
    crc_at: usize,
) -> Result<(Vec<u8>, u64), StructureError> {
    use std::io::Read;
    let io = |e: std::io::Error| StructureError::Io {
        path: path.to_path_buf(),
        source: e,
    };
    let mut f = std::fs::File::open(path).map_err(io)?;
    let len = f.metadata().map_err(io)?.len();
    let mut head = vec![0u8; header_bytes];
    f.read_exact(&mut head).map_err(|_| {
        bad(
            path,
            format!("file of {len} bytes is shorter than the {header_bytes}-byte header"),
        )
    })?;
    if &head[..8] != magic {
        return Err(bad(path, format!("not a {kind} file (wrong magic bytes)")));
    }
    let h = Head(&head);
    if h.u32(8) != version {
        return Err(bad(
            path,
            format!(
                "{kind} format version {}, this build reads {version}",
                h.u32(8)
            ),
        ));
    }
    if crc32fast::hash(&head[..crc_at]) != h.u32(crc_at) {
        return Err(bad(
            path,
            "header checksum mismatch: the header is corrupted",
        ));
    }
    Ok((head, len))
}

/// Write `data` to `path` atomically: to a temporary name in the same folder, then renamed, so
/// an interrupted write never leaves a partial file under the final name.
pub fn write_atomically(
    path: &Path,
    write: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> std::io::Result<()>,
) -> Result<(), VolumeError> {
    let tmp = temp_name(path);
    let result = (|| {
        let file = std::fs::File::create(&tmp)?;
        let mut w = std::io::BufWriter::with_capacity(1 << 20, file);
        write(&mut w)?;
        let file = w.into_inner().map_err(|e| e.into_error())?;
        file.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(VolumeError::io(path, e));
    }
    Ok(())
}

/// Remove the temporary files of `path` (see [`temp_name`]) left by writers that no longer
/// run (a build killed part way cannot remove its own), and return their names. A temporary
/// file of a process still alive (`/proc/PID` exists) is left alone, and so is every one where
/// there is no `/proc` to ask.
pub fn remove_stale_temps(path: &Path) -> Vec<PathBuf> {
    let Some(name) = path.file_name().map(|n| n.to_string_lossy().into_owned()) else {
        return Vec::new();
    };
    // Without /proc (not Linux) nobody can tell a dead writer from a live one: keep all.
    if !Path::new("/proc/self").exists() {
        return Vec::new();
    }
    let prefix = format!("{name}.tmp-");
    let dir = match path.parent().filter(|p| !p.as_os_str().is_empty()) {
        Some(d) => d.to_path_buf(),
        None => PathBuf::from("."),
    };
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return Vec::new();
    };
    let mut removed = Vec::new();
    for e in entries.flatten() {
        let file = e.file_name().to_string_lossy().into_owned();
        let Some(pid) = file
            .strip_prefix(&prefix)
            .and_then(|p| p.parse::<u32>().ok())
        else {
            continue;
        };
        let alive = pid == std::process::id() || Path::new(&format!("/proc/{pid}")).exists();
        if !alive && std::fs::remove_file(e.path()).is_ok() {
            removed.push(e.path());
        }
    }
    removed
}

/// The temporary name a file is written under before it is renamed to `path`.
pub fn temp_name(path: &Path) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(format!(".tmp-{}", std::process::id()));
    path.with_file_name(name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sealed_header_reads_back_and_a_changed_byte_fails_its_crc() {
        let mut f = Fields::new(b"ISOTEST\0", 7);
        f.u32(voxel_code(VoxelType::U16, 0))
            .u64s(&[5, 6, 7])
            .f32s(&[1.0, 2.0, 0.5])
            .u8(9);
        let crc_at = f.len();
        let bytes = f.seal(crc_at, 128);
        assert_eq!(bytes.len(), 128);
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("h");
        std::fs::write(&p, &bytes).unwrap();
        let (head, len) = read_header_page(&p, "test", b"ISOTEST\0", 7, 128, crc_at).unwrap();
        assert_eq!(len, 128);
        let h = Head(&head);
        assert_eq!(voxel_of(&p, h.u32(12), 0).unwrap(), VoxelType::U16);
        assert_eq!(h.u64s::<3>(16), [5, 6, 7]);
        assert_eq!(h.f32s::<3>(40), [1.0, 2.0, 0.5]);
        assert_eq!(h.u8(52), 9);
        let e = read_header_page(&p, "test", b"ISOTEST\0", 8, 128, crc_at).unwrap_err();
        assert!(e.to_string().contains("version 7"), "{e}");
        let mut broken = bytes.clone();
        broken[20] ^= 1;
        std::fs::write(&p, &broken).unwrap();
        let e = read_header_page(&p, "test", b"ISOTEST\0", 7, 128, crc_at).unwrap_err();
        assert!(e.to_string().contains("checksum"), "{e}");
        let e = read_header_page(&p, "other", b"ISOOTHR\0", 7, 128, crc_at).unwrap_err();
        assert!(e.to_string().contains("not a other file"), "{e}");
        assert!(voxel_of(&p, 0, 1).is_err() && voxel_of(&p, 3, 0).is_err());
        assert_eq!(voxel_of(&p, 3, 1).unwrap(), VoxelType::F32);
        assert!(check_spacing(&p, [1.0, 0.0, 1.0]).is_err());
        assert!(check_spacing(&p, [1.0, f32::NAN, 1.0]).is_err());
        assert!(check_spacing(&p, [1.0, 2.0, 3.0]).is_ok());
    }
}
