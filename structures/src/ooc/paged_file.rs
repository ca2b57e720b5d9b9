//! [`PagedFile`]: a read-only memory-mapped file cut into pages.

use std::fs::File;
use std::io;
use std::ops::Range;
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};

use memmap2::Mmap;

use crate::accel::StructureError;
use crate::volume::map_file;

/// Most bytes [`PagedFile::fetch`] reads with one `pread` (so the scratch buffer stays small).
const FETCH_CHUNK: usize = 1 << 20;

/// A read-only memory-mapped file seen as pages of `page_size` bytes (the last one may be
/// shorter).
///
/// Reading bytes ([`PagedFile::bytes`]) never fails: an absent page is faulted in by the
/// operating system. What makes a page *present* for a structure is [`PagedFile::fetch`], which
/// does the real I/O (a cold page cache costs disk time), and the structure's
/// [`super::PageTable`] bit set after it.
#[derive(Debug)]
pub struct PagedFile {
    path: PathBuf,
    file: File,
    map: Mmap,
    page_size: usize,
    pages: usize,
    os_page: usize,
}

impl PagedFile {
    /// The page size of the paper: 4 KiB, the operating system's page on x86.
    pub const DEFAULT_PAGE_SIZE: usize = 4096;

    /// Map `path` read-only with pages of [`PagedFile::DEFAULT_PAGE_SIZE`] bytes.
    pub fn open(path: &Path) -> Result<PagedFile, StructureError> {
        Self::open_with_page_size(path, Self::DEFAULT_PAGE_SIZE)
    }

    /// Map `path` read-only with pages of `page_size` bytes (at least 1; a multiple of the
    /// operating system's page size lets [`PagedFile::evict`] drop exactly one page).
    pub fn open_with_page_size(path: &Path, page_size: usize) -> Result<PagedFile, StructureError> {
        if page_size == 0 {
            return Err(StructureError::Invalid(
                "the page size must be at least 1 byte".into(),
            ));
        }
        let io_err = |source| StructureError::Io {
            path: path.to_path_buf(),
            source,
        };
        let file = File::open(path).map_err(io_err)?;
        let map = map_file(path, &file)?;
        Ok(PagedFile {
            path: path.to_path_buf(),
            pages: map.len().div_ceil(page_size),
            file,
            map,
            page_size,
            os_page: rustix::param::page_size(),
        })
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Bytes of the file (as mapped).
    #[inline]
    pub fn len(&self) -> usize {
        self.map.len()
    }

    /// Whether the file is empty.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.map.is_empty()
    }

    /// Bytes per page.
    #[inline]
    pub fn page_size(&self) -> usize {
        self.page_size
    }

    /// Number of pages (the last one may be shorter than [`PagedFile::page_size`]).
    #[inline]
    pub fn page_count(&self) -> usize {
        self.pages
    }

    /// The page holding byte `offset`.
    #[inline]
    pub fn page_of(&self, offset: usize) -> usize {
        offset / self.page_size
    }

    /// The pages overlapping the byte range `bytes` (empty for an empty range).
    pub fn pages_of(&self, bytes: Range<usize>) -> Range<usize> {
        if bytes.is_empty() {
            return 0..0;
        }
        self.page_of(bytes.start)..self.page_of(bytes.end - 1) + 1
    }

    /// The byte range of `pages`, clipped to the end of the file.
    pub fn byte_range(&self, pages: Range<usize>) -> Range<usize> {
        let start = pages.start.saturating_mul(self.page_size).min(self.len());
        let end = pages.end.saturating_mul(self.page_size).min(self.len());
        start..end.max(start)
    }

    /// The bytes `range` of the file; panics when it reaches beyond the end.
    #[inline]
    pub fn bytes(&self, range: Range<usize>) -> &[u8] {
        &self.map[range]
    }

    /// The bytes of `page`; panics when it is beyond the end.
    #[inline]
    pub fn page(&self, page: usize) -> &[u8] {
        assert!(page < self.pages, "page {page} of {}", self.pages);
        &self.map[self.byte_range(page..page + 1)]
    }

    /// Do the I/O that brings `pages` into memory and return the bytes read: populate the
    /// mapping with `madvise(MADV_POPULATE_READ)` (reads what is not cached, maps it, no copy);
    /// where that fails, read them with `pread` into `scratch`, 1 MiB at a time at most (so a
    /// cold page cache costs disk time, and an I/O error is an error rather than a `SIGBUS`),
    /// then touch one byte per operating-system page of the mapping so later accesses through
    /// [`PagedFile::bytes`] find the pages mapped. Pages beyond the end are an `InvalidInput` error; a file that
    /// became shorter than mapped is an `UnexpectedEof` error (the mapping is not touched
    /// then). `scratch` is the `pread` path's buffer.
    pub fn fetch(&self, pages: Range<usize>, scratch: &mut Vec<u8>) -> io::Result<usize> {
        if pages.start >= pages.end || pages.end > self.pages {
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                format!(
                    "pages {}..{} of a file of {} pages",
                    pages.start, pages.end, self.pages
                ),
            ));
        }
        let range = self.byte_range(pages);
        // One system call that reads the pages (from the disk when they are not cached) and
        // maps them, without copying (`MADV_POPULATE_READ`, Linux 5.14). Any error (an older
        // kernel, a file that became shorter, an I/O error) falls back to the `pread` path,
        // which reports it precisely.
        let start = range.start - range.start % self.os_page;
        if self
            .map
            .advise_range(memmap2::Advice::PopulateRead, start, range.end - start)
            .is_ok()
        {
            return Ok(range.len());
        }
        scratch.resize(range.len().min(FETCH_CHUNK), 0);
        let mut at = range.start;
        while at < range.end {
            let n = (range.end - at).min(FETCH_CHUNK);
            self.file.read_exact_at(&mut scratch[..n], at as u64)?;
            at += n;
        }
        let mut at = range.start;
        while at < range.end {
            std::hint::black_box(self.map[at]);
            at += self.os_page - at % self.os_page;
        }
        std::hint::black_box(self.map[range.end - 1]);
        Ok(range.len())
    }

    /// Tell the operating system that `pages` will be read soon
    /// (`posix_fadvise(POSIX_FADV_WILLNEED)`): it starts reading them into its page cache in the
    /// background, so several reads are in flight at once and a later [`PagedFile::fetch`]
    /// mostly copies. Nothing is marked present.
    pub fn will_need(&self, pages: Range<usize>) -> io::Result<()> {
        if pages.start >= pages.end || pages.end > self.pages {
            return Ok(());
        }
        let range = self.byte_range(pages);
        let len = std::num::NonZeroU64::new(range.len() as u64);
        rustix::fs::fadvise(
            &self.file,
            range.start as u64,
            len,
            rustix::fs::Advice::WillNeed,
        )?;
        Ok(())
    }

    /// Drop `pages` from this process's mapping (`madvise(MADV_DONTNEED)`), so touching them
    /// again faults them in from the page cache or the disk. Only whole operating-system pages
    /// inside the range are dropped (plus the file's last, partial one), so neighbouring pages
    /// stay mapped.
    pub fn evict(&self, pages: Range<usize>) -> io::Result<()> {
        let range = self.byte_range(pages);
        let start = range.start.next_multiple_of(self.os_page);
        let end = if range.end == self.len() {
            range.end
        } else {
            range.end - range.end % self.os_page
        };
        if start >= end {
            return Ok(());
        }
        // SAFETY: the mapping is a read-only shared file mapping, so dropping pages only makes
        // the next access fault them in again from the file; the data seen by readers
        // (including any `&[u8]` borrowed from the map at this moment) is unchanged. The range
        // lies inside the map.
        #[allow(unsafe_code)]
        unsafe {
            self.map
                .unchecked_advise_range(memmap2::UncheckedAdvice::DontNeed, start, end - start)
        }
    }

    /// Make the next run start from a cold cache: drop the whole file from this process's
    /// mapping ([`PagedFile::evict`]; the kernel keeps mapped pages cached) and then from the
    /// operating system's page cache (`posix_fadvise(POSIX_FADV_DONTNEED)`, no root needed;
    /// dirty or otherwise pinned pages may stay). Call it before loading starts: pages a
    /// structure marked present would cost I/O again.
    pub fn drop_from_page_cache(&self) -> io::Result<()> {
        if self.is_empty() {
            return Ok(());
        }
        self.evict(0..self.pages)?;
        rustix::fs::fadvise(&self.file, 0, None, rustix::fs::Advice::DontNeed)?;
        Ok(())
    }
}
