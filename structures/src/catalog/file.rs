//! Structure files as files: recognising one by its magic, its checked header and checksums,
//! and temporary files for structures that are built through one.

use std::path::{Path, PathBuf};

use super::{
    with_type, Descriptor, FileHead, FileInfo, Settings, Structure, TypeVisit, DESCRIPTORS,
};
use crate::accel::StructureError;
use crate::volume::{Volume, Voxel};

/// The structure whose file `path` is, by its magic bytes, and what its checked header says
/// of the volume (voxel type, file type, placement); `None` when no structure's magic matches
/// (the file is something else, e.g. a volume). A file that has a structure's magic but a bad
/// header is an error.
pub fn recognise(path: &Path) -> Result<Option<(&'static Descriptor, FileHead)>, StructureError> {
    recognise_as(path)
}

/// The structure whose file `path` is and the file's [`FileInfo`] (every checksum checked);
/// `None` when no structure's magic matches.
pub fn file_info(path: &Path) -> Result<Option<(&'static Descriptor, FileInfo)>, StructureError> {
    recognise_as(path)
}

/// The structure whose magic bytes start the file at `path`, and `R` of the file read by it.
fn recognise_as<R: ReadOfFile>(
    path: &Path,
) -> Result<Option<(&'static Descriptor, R)>, StructureError> {
    use std::io::Read;
    let mut head = [0u8; 8];
    let n = match std::fs::File::open(path) {
        Ok(mut f) => f.read(&mut head).unwrap_or(0),
        Err(_) => return Ok(None),
    };
    if n < 8 {
        return Ok(None);
    }
    let Some(d) = DESCRIPTORS
        .iter()
        .find(|d| d.file.is_some_and(|f| f.magic == &head))
    else {
        return Ok(None);
    };
    Ok(Some((d, read_as(d, path)?)))
}

/// What is read of a structure's file by the structure's own code: its checked header
/// ([`FileHead`]) or all of it with every checksum ([`FileInfo`]).
trait ReadOfFile: Sized {
    fn read<S: Structure>(path: &Path) -> Result<Self, StructureError>;
}

impl ReadOfFile for FileHead {
    fn read<S: Structure>(path: &Path) -> Result<Self, StructureError> {
        S::file_head(path)
    }
}

impl ReadOfFile for FileInfo {
    fn read<S: Structure>(path: &Path) -> Result<Self, StructureError> {
        S::file_info(path)
    }
}

/// `R` of the file at `path`, read by the structure `d` (of the catalog).
fn read_as<R: ReadOfFile>(d: &Descriptor, path: &Path) -> Result<R, StructureError> {
    struct Read<'a, R>(&'a Path, std::marker::PhantomData<R>);
    impl<R: ReadOfFile> TypeVisit for Read<'_, R> {
        type Out = Result<R, StructureError>;
        fn visit<S: Structure>(self) -> Self::Out {
            R::read::<S>(self.0)
        }
    }
    with_type(d.name, Read(path, std::marker::PhantomData)).expect("a descriptor of the catalog")
}

/// `len` bytes of the file at `path` from `offset` (a short file is an error naming it).
pub fn read_bytes(path: &Path, offset: u64, len: u64) -> Result<Vec<u8>, StructureError> {
    use std::io::{Read, Seek, SeekFrom};
    let io = |source| StructureError::Io {
        path: path.to_path_buf(),
        source,
    };
    let len = usize::try_from(len).map_err(|_| crate::format::bad(path, "a table too large"))?;
    let mut f = std::fs::File::open(path).map_err(io)?;
    f.seek(SeekFrom::Start(offset)).map_err(io)?;
    let mut buf = vec![0u8; len];
    f.read_exact(&mut buf).map_err(io)?;
    Ok(buf)
}

/// Check every page of the file at `path` (pages of `page` bytes) that `crcs` covers against
/// its checksum, reading the file once from the start; the pages checked, or an error naming
/// the first page that fails.
pub fn check_page_crcs(
    path: &Path,
    crcs: &crate::ooc::PageCrcs,
    page: usize,
) -> Result<u64, StructureError> {
    use std::io::Read;
    let io = |source| StructureError::Io {
        path: path.to_path_buf(),
        source,
    };
    let end = crcs.first + crcs.crcs.len();
    let mut f = std::io::BufReader::new(std::fs::File::open(path).map_err(io)?);
    let mut buf = vec![0u8; page.max(1)];
    let mut checked = 0u64;
    for p in 0..end {
        // A whole page, or what is left of the file.
        let mut got = 0;
        while got < buf.len() {
            let n = f.read(&mut buf[got..]).map_err(io)?;
            if n == 0 {
                break;
            }
            got += n;
        }
        if p < crcs.first {
            continue;
        }
        if got == 0 {
            return Err(crate::format::bad(
                path,
                format!("the file ends before page {p}, which its checksum table covers"),
            ));
        }
        if !crcs.matches_page(p, page, &buf[..got]) {
            return Err(crate::format::bad(
                path,
                format!(
                    "page {p} (bytes {}..{}) fails its checksum: the file is corrupted",
                    p as u64 * page as u64,
                    p as u64 * page as u64 + got as u64
                ),
            ));
        }
        checked += 1;
    }
    Ok(checked)
}

/// A temporary structure file, removed when dropped (an open mapping keeps its data).
pub struct TempFile(pub PathBuf);

impl TempFile {
    /// A fresh name in the temporary folder for a file of `kind`.
    pub fn new(kind: &str) -> TempFile {
        use std::sync::atomic::{AtomicUsize, Ordering};
        static N: AtomicUsize = AtomicUsize::new(0);
        let n = N.fetch_add(1, Ordering::Relaxed);
        TempFile(std::env::temp_dir().join(format!("isoaccel-{}-{n}.{kind}", std::process::id())))
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

/// [`Structure::build`] for a structure that has only a file: write it to a temporary name,
/// drop it from the page cache (a file just written is cached; a run starts cold, as from
/// disk), open it and remove the name (the open mapping keeps the data).
pub fn build_through_file<S: Structure, T: Voxel>(
    volume: &Volume<T>,
    settings: &Settings,
) -> Result<S::Accel<T>, StructureError> {
    let name = S::DESCRIPTOR.name;
    let tmp = TempFile::new(name);
    S::write_file(volume, &tmp.0, settings)?;
    crate::ooc::PagedFile::open(&tmp.0)?
        .drop_from_page_cache()
        .map_err(|e| StructureError::Io {
            path: tmp.0.clone(),
            source: e,
        })?;
    S::open_file(&tmp.0, settings)
}
