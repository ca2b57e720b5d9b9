//! Reading samples from a (decompressing) stream: chunk by chunk, converted to their stored
//! type, with the stream's errors mapped to [`VolumeError`]s.

use super::{convert, AnyVolume, FileType, Volume, VolumeError, VolumeMeta, Voxel};
use std::io::Read;
use std::path::Path;

/// Decode `bytes` as samples of `T` in the given byte order.
pub(crate) fn decode_samples<T: Voxel>(bytes: &[u8], le: bool) -> Vec<T> {
    bytes
        .chunks_exact(T::TYPE.size())
        .map(|c| T::from_bytes(c, le))
        .collect()
}

/// Read exactly `n` samples of `T` from `reader` (little-endian when `le`), decoding chunk by
/// chunk so no second copy of the bytes is held. With `length_known` (the stream was checked to
/// hold the bytes, e.g. a raw file of the right size) the samples are allocated at once;
/// otherwise (a compressed stream) memory grows with what was actually decoded, so a header
/// claiming a huge volume over a short stream fails with [`VolumeError::Truncated`] rather than
/// allocating it all up front. A stream that ends early or fails to decompress
/// (`UnexpectedEof`, `InvalidData`, `InvalidInput`) is reported as `Truncated`; other I/O
/// errors as [`VolumeError::Io`].
pub(crate) fn read_samples<T: Voxel>(
    path: &Path,
    reader: &mut impl Read,
    n: usize,
    le: bool,
    length_known: bool,
) -> Result<Vec<T>, VolumeError> {
    read_decoded(path, reader, n, T::TYPE.size(), length_known, |c| {
        T::from_bytes(c, le)
    })
}

/// [`read_samples`]' loop over samples of `size` bytes, each decoded by `decode`.
fn read_decoded<O>(
    path: &Path,
    reader: &mut impl Read,
    n: usize,
    size: usize,
    length_known: bool,
    decode: impl Fn(&[u8]) -> O,
) -> Result<Vec<O>, VolumeError> {
    const CHUNK: usize = 1 << 20;
    let total = n as u64 * size as u64;
    let oom = || {
        VolumeError::io(
            path,
            std::io::Error::new(
                std::io::ErrorKind::OutOfMemory,
                format!("cannot allocate memory for {total} bytes of samples"),
            ),
        )
    };
    let mut out: Vec<O> = Vec::new();
    if length_known {
        out.try_reserve_exact(n).map_err(|_| oom())?;
    }
    let mut buf = vec![0u8; n.min(CHUNK) * size];
    let mut got: u64 = 0;
    while out.len() < n {
        let want = (n - out.len()).min(CHUNK);
        let chunk = &mut buf[..want * size];
        let mut filled = 0;
        while filled < chunk.len() {
            match reader.read(&mut chunk[filled..]) {
                Ok(0) => {
                    return Err(VolumeError::Truncated {
                        path: path.to_path_buf(),
                        why: format!("got {} of {total} bytes", got + filled as u64),
                    })
                }
                Ok(k) => filled += k,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => {
                    let at = got + filled as u64;
                    return Err(stream_err(path, e, &format!("after {at} of {total} bytes")));
                }
            }
        }
        got += filled as u64;
        out.try_reserve(want).map_err(|_| oom())?;
        out.extend(chunk.chunks_exact(size).map(&decode));
    }
    out.shrink_to_fit();
    Ok(out)
}

/// Read exactly `n` samples of file type `t` from `reader` and convert them to their stored
/// type ([`FileType::stored`]), as [`read_samples`] does for the native types (the same
/// errors; memory grows with what was decoded unless `length_known`).
pub(crate) fn read_converted(
    path: &Path,
    reader: &mut impl Read,
    n: usize,
    t: FileType,
    le: bool,
    length_known: bool,
) -> Result<AnyData, VolumeError> {
    Ok(match t {
        FileType::U8 => AnyData::U8(read_samples(path, reader, n, le, length_known)?),
        FileType::U16 => AnyData::U16(read_samples(path, reader, n, le, length_known)?),
        FileType::F32 => AnyData::F32(read_samples(path, reader, n, le, length_known)?),
        FileType::I8 => {
            let mut d: Vec<u8> = read_samples(path, reader, n, le, length_known)?;
            // Two's complement plus 128 is the sign bit flipped.
            d.iter_mut().for_each(|v| *v ^= 0x80);
            AnyData::U8(d)
        }
        FileType::I16 => {
            let mut d: Vec<u16> = read_samples(path, reader, n, le, length_known)?;
            // Two's complement plus 32768 is the sign bit flipped.
            d.iter_mut().for_each(|v| *v ^= 0x8000);
            AnyData::U16(d)
        }
        // `u32`, `i32` or `f64` samples, rounded to f32.
        FileType::U32 | FileType::I32 | FileType::F64 => AnyData::F32(read_decoded(
            path,
            reader,
            n,
            t.size(),
            length_known,
            |c| convert::decode_one(t, c, le) as f32,
        )?),
    })
}

/// Samples converted to their stored type, before they become a volume.
pub(crate) enum AnyData {
    U8(Vec<u8>),
    U16(Vec<u16>),
    F32(Vec<f32>),
}

impl AnyData {
    /// The volume of these samples, carrying `meta` (its spacing is the volume's).
    pub(crate) fn into_volume(
        self,
        path: &Path,
        dims: [usize; 3],
        spacing: [f32; 3],
        meta: VolumeMeta,
    ) -> Result<AnyVolume, VolumeError> {
        let mut v: AnyVolume = match self {
            AnyData::U8(d) => Volume::from_vec_at(path, dims, spacing, d)?.into(),
            AnyData::U16(d) => Volume::from_vec_at(path, dims, spacing, d)?.into(),
            AnyData::F32(d) => Volume::from_vec_at(path, dims, spacing, d)?.into(),
        };
        v.set_meta(meta);
        Ok(v)
    }
}

/// Map an I/O error met while reading voxel data: a stream that ends early or does not
/// decompress (`UnexpectedEof`, `InvalidData`, `InvalidInput`, as `flate2` reports a damaged
/// stream or a CRC mismatch) is [`VolumeError::Truncated`]; anything else is
/// [`VolumeError::Io`]. `what` says where the reader was.
pub(crate) fn stream_err(path: &Path, e: std::io::Error, what: &str) -> VolumeError {
    match e.kind() {
        std::io::ErrorKind::UnexpectedEof
        | std::io::ErrorKind::InvalidData
        | std::io::ErrorKind::InvalidInput => VolumeError::Truncated {
            path: path.to_path_buf(),
            why: format!("{what}: {e}"),
        },
        _ => VolumeError::io(path, e),
    }
}

/// Skip `n` bytes of a (decompressing) stream; fewer available is [`VolumeError::Truncated`].
pub(crate) fn skip_bytes(
    path: &Path,
    reader: &mut impl Read,
    n: u64,
    what: &str,
) -> Result<(), VolumeError> {
    let skipped = std::io::copy(&mut reader.take(n), &mut std::io::sink())
        .map_err(|e| stream_err(path, e, what))?;
    if skipped < n {
        return Err(VolumeError::Truncated {
            path: path.to_path_buf(),
            why: format!("{what}: the stream ends after {skipped} of {n} bytes"),
        });
    }
    Ok(())
}

/// Read a gzip stream to its end, so that `flate2` checks its CRC and length: a damaged stream
/// is [`VolumeError::Truncated`]. Returns how many bytes followed what was already read.
pub(crate) fn finish_gzip(path: &Path, reader: &mut impl Read) -> Result<u64, VolumeError> {
    std::io::copy(reader, &mut std::io::sink())
        .map_err(|e| stream_err(path, e, "at the end of the gzip stream"))
}

/// Whether a gzip stream has more bytes after what was read, reading at most one of them: at
/// its end `flate2` has checked the CRC and length (a damaged stream is
/// [`VolumeError::Truncated`]); a stream that goes on is refused by the caller without being
/// inflated to its end (it may inflate to far more than the header said).
pub(crate) fn gzip_goes_on(path: &Path, reader: &mut impl Read) -> Result<bool, VolumeError> {
    let mut one = [0u8; 1];
    loop {
        match reader.read(&mut one) {
            Ok(n) => return Ok(n > 0),
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(stream_err(path, e, "at the end of the gzip stream")),
        }
    }
}
