//! [`PagedFile`]: a file cut into pages, read into an anonymous mapping of its size.
//!
//! The one place of `ooc` where the mapping's bytes are reached through raw pointers: each
//! `unsafe` block below says what makes it sound, each `unsafe fn` what its caller promises.
#![allow(unsafe_code)]

use std::fs::File;
use std::io;
use std::ops::Range;
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};

use memmap2::{MmapOptions, MmapRaw};

use crate::accel::StructureError;

/// A file seen as pages of `page_size` bytes (the last one may be shorter), with a private
/// anonymous mapping of the file's length as the place its pages are read into.
///
/// Byte `o` of the file lives at byte `o` of the mapping once its page was read
/// ([`PagedFile::fetch`], a `pread` straight into the mapping), so structures address it with
/// one base pointer and an offset. Pages not read are zero and take no memory; evicting a page
/// ([`PagedFile::evict`], `madvise(MADV_DONTNEED)`) frees exactly its memory and makes it zero
/// again. The mapping is never backed by the file, so a file truncated or rewritten underneath
/// is a short read or a checksum failure, never a `SIGBUS`. Resident memory is what was read
/// and not evicted ([`PagedFile::resident_bytes`] measures it).
///
/// Whether a page may be read is the caller's protocol (the pager's presence bits and
/// the rules of the module docs): [`PagedFile::bytes`], [`PagedFile::fetch`] and
/// [`PagedFile::evict`] are `unsafe` because reading a page while another thread reads into
/// it or evicts it is a data race.
#[derive(Debug)]
pub struct PagedFile {
    path: PathBuf,
    file: File,
    map: MmapRaw,
    len: usize,
    page_size: usize,
    pages: usize,
    os_page: usize,
}

impl PagedFile {
    /// The page size of the paper: 4 KiB, the operating system's page on x86.
    pub const DEFAULT_PAGE_SIZE: usize = 4096;

    /// Open `path` with pages of [`PagedFile::DEFAULT_PAGE_SIZE`] bytes.
    pub fn open(path: &Path) -> Result<PagedFile, StructureError> {
        Self::open_with_page_size(path, Self::DEFAULT_PAGE_SIZE)
    }

    /// Open `path` with pages of `page_size` bytes (at least 1; a multiple of the operating
    /// system's page size lets [`PagedFile::evict`] free exactly one page's memory).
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
        let len = file.metadata().map_err(io_err)?.len();
        let len = usize::try_from(len).map_err(|_| {
            StructureError::Invalid(format!(
                "{}: {len} bytes do not fit in the address space",
                path.display()
            ))
        })?;
        // Anonymous and private: memory is taken only by pages written (read into), and
        // `MADV_DONTNEED` frees exactly those. No swap is reserved for pages never written.
        let map = MmapOptions::new()
            .len(len.max(1))
            .no_reserve_swap()
            .map_anon()
            .map_err(io_err)?;
        // Transparent huge pages would make one page read commit 2 MiB; without them the
        // memory taken is the pages read. (Where THP is not built in, the advice fails: then
        // there are no huge pages anyway.)
        let _ = map.advise(memmap2::Advice::NoHugePage);
        Ok(PagedFile {
            path: path.to_path_buf(),
            pages: len.div_ceil(page_size),
            file,
            map: MmapRaw::from(map),
            len,
            page_size,
            os_page: rustix::param::page_size(),
        })
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Bytes of the file (when it was opened).
    #[inline]
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the file is empty.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.len == 0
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

    /// The first byte of the mapping: byte `o` of the file is at `base() + o` once its page
    /// was read. For structures that keep one pointer per frame (see [`PagedFile::bytes`]).
    #[inline]
    pub fn base(&self) -> *const u8 {
        self.map.as_ptr()
    }

    /// The bytes `range` of the file as read into the mapping; panics when it reaches beyond
    /// the end.
    ///
    /// # Safety
    ///
    /// Every page `range` overlaps must have been read ([`PagedFile::fetch`]) and must not be
    /// read into or evicted while the slice lives: the pages are present and the caller's
    /// protocol keeps them so (for [`super::Loader`] and [`super::BlockingCache`]: see the
    /// module docs, "Reading bytes"). A page never read reads as zero.
    #[inline]
    pub unsafe fn bytes(&self, range: Range<usize>) -> &[u8] {
        assert!(
            range.start <= range.end && range.end <= self.len,
            "bytes {range:?} of a file of {} bytes",
            self.len
        );
        // SAFETY: the range lies inside the mapping (checked above), which lives as long as
        // `self`; no thread writes it meanwhile (the caller's contract).
        unsafe { std::slice::from_raw_parts(self.base().add(range.start), range.len()) }
    }

    /// The bytes of `page`; panics when it is beyond the end.
    ///
    /// # Safety
    ///
    /// As for [`PagedFile::bytes`].
    #[inline]
    pub unsafe fn page(&self, page: usize) -> &[u8] {
        assert!(page < self.pages, "page {page} of {}", self.pages);
        // SAFETY: the caller's contract.
        unsafe { self.bytes(self.byte_range(page..page + 1)) }
    }

    /// The whole mapping as a [`PageView`], indexed by file offset like a `&[u8]` but holding
    /// no reference to bytes it is not asked for (loads go on in other pages meanwhile).
    ///
    /// # Safety
    ///
    /// Every byte read through the view must lie in a page that is present and kept while
    /// the view lives (as for [`PagedFile::bytes`]).
    #[inline]
    pub unsafe fn view(&self) -> PageView<'_> {
        PageView {
            base: self.base(),
            len: self.len,
            _file: std::marker::PhantomData,
        }
    }

    /// Read `range` of the file into a new buffer (`pread`, not through the mapping): for
    /// what a structure reads once at open. A file shorter than `range` is an
    /// `UnexpectedEof` error.
    pub fn read_at(&self, range: Range<usize>) -> io::Result<Vec<u8>> {
        let mut buf = vec![0u8; range.len()];
        self.file.read_exact_at(&mut buf, range.start as u64)?;
        Ok(buf)
    }

    /// Read `pages` from the file into the mapping with `pread` (a cold page cache costs disk
    /// time) and return the bytes read. Pages beyond the end are an `InvalidInput` error; a
    /// file that became shorter than when it was opened is an `UnexpectedEof` error naming
    /// both lengths (the pages are then partly written and must stay absent).
    ///
    /// # Safety
    ///
    /// No other thread may read or write the bytes of `pages` meanwhile: they are absent and
    /// this thread is the one loading them (the caller's protocol).
    pub unsafe fn fetch(&self, pages: Range<usize>) -> io::Result<usize> {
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
        // SAFETY: the range lies inside the mapping, which is writable and lives as long as
        // `self`; no other thread reads or writes these bytes while the slice lives (the
        // caller's contract), so the `&mut` is unique.
        let dst = unsafe {
            std::slice::from_raw_parts_mut(self.map.as_mut_ptr().add(range.start), range.len())
        };
        match self.file.read_exact_at(dst, range.start as u64) {
            Ok(()) => Ok(range.len()),
            Err(e) if e.kind() == io::ErrorKind::UnexpectedEof => {
                let now = self.file.metadata().map(|m| m.len());
                Err(io::Error::new(
                    io::ErrorKind::UnexpectedEof,
                    match now {
                        Ok(n) => format!(
                            "the file is {n} bytes now, shorter than the {} bytes it had when \
                             opened: it was truncated",
                            self.len
                        ),
                        Err(_) => {
                            format!("the file ended before byte {}: it was truncated", range.end)
                        }
                    },
                ))
            }
            Err(e) => Err(e),
        }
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

    /// Free the memory of `pages` (`madvise(MADV_DONTNEED)` on the anonymous mapping: the
    /// pages read as zero afterwards). Only whole operating-system pages inside the range are
    /// freed (plus the file's last, partial one), so neighbouring pages keep their bytes; with
    /// pages smaller than the operating system's, little is freed (`grid` groups its bricks
    /// into pages of 4 KiB for this).
    ///
    /// # Safety
    ///
    /// No thread may read the bytes of `pages` while or after they are evicted, until they are
    /// read again: they are absent and nobody holds them (the caller's protocol).
    pub unsafe fn evict(&self, pages: Range<usize>) -> io::Result<()> {
        let range = self.byte_range(pages);
        let start = range.start.next_multiple_of(self.os_page);
        // The last page may be partial: madvise rounds its length up to the mapping's end.
        let end = if range.end == self.len() {
            range.end
        } else {
            range.end - range.end % self.os_page
        };
        if start >= end {
            return Ok(());
        }
        // SAFETY: the range lies inside the mapping; nobody reads these bytes (the caller's
        // contract), and for a private anonymous mapping dropping them only makes them zero.
        unsafe {
            self.map
                .unchecked_advise_range(memmap2::UncheckedAdvice::DontNeed, start, end - start)
        }
    }

    /// Drop the file from the operating system's page cache
    /// (`posix_fadvise(POSIX_FADV_DONTNEED)`, no root needed; dirty or otherwise pinned pages
    /// may stay), so the next reads come from the disk. Call it before loading starts: the
    /// pages already read into the mapping stay there.
    pub fn drop_from_page_cache(&self) -> io::Result<()> {
        if self.is_empty() {
            return Ok(());
        }
        rustix::fs::fadvise(&self.file, 0, None, rustix::fs::Advice::DontNeed)?;
        Ok(())
    }

    /// Bytes of the mapping resident in memory now, measured with `mincore` over the
    /// mapping's own pages (`None` if that fails): the pages read and not evicted, in whole
    /// operating-system pages. (`/proc/self/smaps` would count whole regions, and the kernel
    /// merges neighbouring anonymous mappings into one.)
    pub fn resident_bytes(&self) -> Option<u64> {
        let pages = self.len.max(1).div_ceil(self.os_page);
        let mut vec = vec![0u8; pages];
        // SAFETY: the mapping starts at a page boundary and spans `pages` operating-system
        // pages (the kernel rounds its length up); `vec` holds one byte per page, which is
        // what `mincore` writes. It reads no byte of the mapping.
        let rc = unsafe {
            libc::mincore(
                self.map.as_mut_ptr().cast(),
                pages * self.os_page,
                vec.as_mut_ptr().cast(),
            )
        };
        if rc != 0 {
            return None;
        }
        let resident = vec.iter().filter(|&&b| b & 1 != 0).count() as u64;
        Some(resident * self.os_page as u64)
    }
}

/// A [`PagedFile`]'s mapping indexed by file offset (`view[a..b]`, `view[i]`), from
/// [`PagedFile::view`]: each index makes a slice of just the bytes asked for, so a structure
/// keeps one base pointer per frame without a reference over pages being loaded.
#[derive(Clone, Copy, Debug)]
pub struct PageView<'a> {
    base: *const u8,
    len: usize,
    _file: std::marker::PhantomData<&'a PagedFile>,
}

// SAFETY: a view only reads bytes of a mapping that lives as long as `'a`, under the contract of
// `PagedFile::view` (no byte read is written meanwhile): sharing it between threads is sharing
// a `&[u8]` of those bytes.
unsafe impl Send for PageView<'_> {}
// SAFETY: as above.
unsafe impl Sync for PageView<'_> {}

impl std::ops::Index<Range<usize>> for PageView<'_> {
    type Output = [u8];

    #[inline(always)]
    fn index(&self, r: Range<usize>) -> &[u8] {
        assert!(
            r.start <= r.end && r.end <= self.len,
            "bytes {r:?} of {}",
            self.len
        );
        // SAFETY: inside the mapping (checked), which outlives the view; the bytes are kept
        // and not written while the view lives (the contract of `PagedFile::view`).
        unsafe { std::slice::from_raw_parts(self.base.add(r.start), r.len()) }
    }
}

impl std::ops::Index<usize> for PageView<'_> {
    type Output = u8;

    #[inline(always)]
    fn index(&self, i: usize) -> &u8 {
        assert!(i < self.len, "byte {i} of {}", self.len);
        // SAFETY: as for a range.
        unsafe { &*self.base.add(i) }
    }
}
