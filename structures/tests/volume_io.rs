//! Readers and writers of `structures::volume`: round trips, hand-written files and every error
//! the readers promise.

use std::io::Write;
use std::path::{Path, PathBuf};

use structures::volume::{self, nifti, nrrd, raw, AnyVolume, Volume, VolumeError, VoxelType};

/// Asymmetric dims, so a swapped axis or a wrong memory order cannot go unnoticed.
const DIMS: [usize; 3] = [5, 3, 4];
const SPACING: [f32; 3] = [0.5, 1.25, 2.0];

fn n_samples() -> usize {
    DIMS.iter().product()
}

/// Distinct values per voxel for each type.
fn val_u8(i: usize, j: usize, k: usize) -> u8 {
    (i + 5 * j + 15 * k) as u8 * 4 + 1
}
fn val_u16(i: usize, j: usize, k: usize) -> u16 {
    (300 + i + 10 * j + 100 * k) as u16 * 97
}
fn val_f32(i: usize, j: usize, k: usize) -> f32 {
    i as f32 * 0.25 - 10.0 * j as f32 + 1000.5 * k as f32
}

/// Samples of `f` over DIMS, x fastest.
fn samples<T>(f: impl Fn(usize, usize, usize) -> T) -> Vec<T> {
    let mut v = Vec::new();
    for k in 0..DIMS[2] {
        for j in 0..DIMS[1] {
            for i in 0..DIMS[0] {
                v.push(f(i, j, k));
            }
        }
    }
    v
}

fn le_bytes_u16(v: &[u16]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}
fn be_bytes_u16(v: &[u16]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_be_bytes()).collect()
}
fn le_bytes_f32(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}
fn be_bytes_f32(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_be_bytes()).collect()
}

fn gzip(bytes: &[u8]) -> Vec<u8> {
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    e.write_all(bytes).unwrap();
    e.finish().unwrap()
}

fn write_file(path: &Path, bytes: &[u8]) {
    std::fs::write(path, bytes).unwrap();
}

/// An attached NRRD file: `header` lines (without the magic), an empty line, then `data`.
fn attached(path: &Path, header: &str, data: &[u8]) {
    let mut bytes = format!("NRRD0004\n{header}\n\n").into_bytes();
    bytes.extend_from_slice(data);
    write_file(path, &bytes);
}

/// Check every sample of a volume against `f`, and its dims.
fn check_all<T: structures::Voxel>(v: &Volume<T>, f: impl Fn(usize, usize, usize) -> T) {
    assert_eq!(v.dims(), DIMS);
    for k in 0..DIMS[2] {
        for j in 0..DIMS[1] {
            for i in 0..DIMS[0] {
                assert_eq!(v.get(i, j, k), f(i, j, k), "sample ({i}, {j}, {k})");
            }
        }
    }
}

fn as_u8(v: AnyVolume) -> Volume<u8> {
    match v {
        AnyVolume::U8(v) => v,
        other => panic!("expected a u8 volume, got {:?}", other.voxel_type()),
    }
}
fn as_u16(v: AnyVolume) -> Volume<u16> {
    match v {
        AnyVolume::U16(v) => v,
        other => panic!("expected a u16 volume, got {:?}", other.voxel_type()),
    }
}
fn as_f32(v: AnyVolume) -> Volume<f32> {
    match v {
        AnyVolume::F32(v) => v,
        other => panic!("expected an f32 volume, got {:?}", other.voxel_type()),
    }
}

/// The error of a read that must fail.
fn err(r: Result<AnyVolume, VolumeError>) -> VolumeError {
    match r {
        Ok(v) => panic!("read succeeded but should fail: {v:?}"),
        Err(e) => e,
    }
}

fn assert_msg(e: &VolumeError, needles: &[&str]) {
    let msg = e.to_string();
    for n in needles {
        assert!(msg.contains(n), "message `{msg}` should mention `{n}`");
    }
}

/// The error of a read that must fail: it matches the pattern and its message names each of
/// the needles.
macro_rules! refused {
    ($read:expr, $pattern:pat $(if $guard:expr)?, $needles:expr) => {{
        let e = err($read);
        assert!(matches!(e, $pattern $(if $guard)?), "{e:?}");
        assert_msg(&e, $needles);
        e
    }};
}

fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().unwrap()
}

/// The path `name` in a new temporary folder (which goes when the `TempDir` is dropped).
fn temp_path(name: &str) -> (tempfile::TempDir, PathBuf) {
    let dir = tmp();
    let p = dir.path().join(name);
    (dir, p)
}

/// A read that fails with a size mismatch: `actual` bytes of voxel data where `expected` are
/// needed, both numbers named in the message with the file `name`.
#[track_caller]
fn size_mismatch(r: Result<AnyVolume, VolumeError>, name: &str, expected: u64, actual: u64) {
    refused!(
        r,
        VolumeError::SizeMismatch { expected: want, actual: got, .. } if want == expected && got == actual,
        &[name, &actual.to_string(), &expected.to_string()]
    );
}

/// `p` is an NRRD file that the reader refuses with a format error naming each of `needles`.
#[track_caller]
fn bad_nrrd(p: &Path, needles: &[&str]) {
    refused!(nrrd::read_nrrd(p), VolumeError::Format { .. }, needles);
}

/// `p` is a NIfTI file that the reader refuses with a format error naming each of `needles`.
#[track_caller]
fn bad_nifti(p: &Path, needles: &[&str]) {
    refused!(nifti::read_nifti(p), VolumeError::Format { .. }, needles);
}

// ---------------------------------------------------------------------------------------------
// raw

#[test]
fn raw_round_trip_little_endian_is_mapped() {
    let (_dir, p) = temp_path("v.raw");

    write_file(&p, &samples(val_u8));
    let v = as_u8(raw::read_raw(&p, DIMS, VoxelType::U8, false).unwrap());
    check_all(&v, val_u8);
    assert!(v.is_mapped());
    assert_eq!(v.spacing(), [1.0; 3]);

    write_file(&p, &le_bytes_u16(&samples(val_u16)));
    let v = as_u16(raw::read_raw(&p, DIMS, VoxelType::U16, false).unwrap());
    check_all(&v, val_u16);
    assert!(v.is_mapped());

    write_file(&p, &le_bytes_f32(&samples(val_f32)));
    let v = as_f32(raw::read_raw(&p, DIMS, VoxelType::F32, false).unwrap());
    check_all(&v, val_f32);
    assert!(v.is_mapped());
}

#[test]
fn raw_big_endian_is_decoded() {
    let (_dir, p) = temp_path("v.raw");

    write_file(&p, &be_bytes_u16(&samples(val_u16)));
    let v = as_u16(raw::read_raw(&p, DIMS, VoxelType::U16, true).unwrap());
    check_all(&v, val_u16);
    assert!(!v.is_mapped());

    write_file(&p, &be_bytes_f32(&samples(val_f32)));
    let v = as_f32(raw::read_raw(&p, DIMS, VoxelType::F32, true).unwrap());
    check_all(&v, val_f32);

    // Byte order does not matter for 8-bit samples.
    write_file(&p, &samples(val_u8));
    let v = as_u8(raw::read_raw(&p, DIMS, VoxelType::U8, true).unwrap());
    check_all(&v, val_u8);
}

#[test]
fn raw_size_mismatch() {
    let (_dir, p) = temp_path("v.raw");
    let bytes = le_bytes_u16(&samples(val_u16));
    let need = bytes.len() as u64;

    write_file(&p, &bytes[..bytes.len() - 1]);
    size_mismatch(
        raw::read_raw(&p, DIMS, VoxelType::U16, false),
        "v.raw",
        need,
        need - 1,
    );

    // Too long is as wrong as too short (the dims or the type are not what the file holds).
    let mut longer = bytes.clone();
    longer.extend_from_slice(&[0, 0]);
    write_file(&p, &longer);
    refused!(
        raw::read_raw(&p, DIMS, VoxelType::U16, true),
        VolumeError::SizeMismatch { actual, .. } if actual == need + 2,
        &[]
    );

    // The right bytes read as the wrong type.
    write_file(&p, &bytes);
    refused!(
        raw::read_raw(&p, DIMS, VoxelType::F32, false),
        VolumeError::SizeMismatch {
            voxel: structures::volume::FileType::F32,
            ..
        },
        &["f32"]
    );
}

#[test]
fn raw_bad_dims_and_missing_file() {
    let (dir, p) = temp_path("v.raw");
    write_file(&p, &[0u8; 64]);

    refused!(
        raw::read_raw(&p, [4, 0, 4], VoxelType::U8, false),
        VolumeError::BadDims { .. },
        &["zero"]
    );

    refused!(
        raw::read_raw(&p, [4, 1, 16], VoxelType::U8, false),
        VolumeError::BadDims { .. },
        &["1-voxel-thin"]
    );

    let big = u32::MAX as usize;
    refused!(
        raw::read_raw(&p, [big, big, big], VoxelType::U8, false),
        VolumeError::BadDims { .. },
        &["overflows"]
    );

    let missing = dir.path().join("missing.raw");
    refused!(
        raw::read_raw(&missing, [4, 4, 4], VoxelType::U8, false),
        VolumeError::Io { .. },
        &["missing.raw"]
    );
}

#[test]
fn raw_non_finite_f32_is_rejected() {
    let (_dir, p) = temp_path("v.raw");
    for (bad, big_endian) in [
        (f32::NAN, false),
        (f32::INFINITY, true),
        (f32::NEG_INFINITY, false),
    ] {
        let mut v = samples(val_f32);
        // Voxel (2, 1, 3).
        v[2 + 5 * (1 + 3 * 3)] = bad;
        let bytes = if big_endian {
            be_bytes_f32(&v)
        } else {
            le_bytes_f32(&v)
        };
        write_file(&p, &bytes);
        let e = err(raw::read_raw(&p, DIMS, VoxelType::F32, big_endian));
        match &e {
            VolumeError::NonFinite { i, j, k, value, .. } => {
                assert_eq!((*i, *j, *k), (2, 1, 3));
                assert!(!value.is_finite());
            }
            other => panic!("expected NonFinite for {bad}, got {other:?}"),
        }
        assert_msg(&e, &["v.raw", "finite", "i=2, j=1, k=3"]);
    }
}

// ---------------------------------------------------------------------------------------------
// NRRD round trips

fn write_all_types(dir: &Path, ext: &str) -> [PathBuf; 3] {
    let p8 = dir.join(format!("u8.{ext}"));
    let p16 = dir.join(format!("u16.{ext}"));
    let p32 = dir.join(format!("f32.{ext}"));
    let mut v8 = Volume::from_fn(DIMS, val_u8).unwrap();
    v8.set_spacing(SPACING).unwrap();
    let mut v16 = Volume::from_fn(DIMS, val_u16).unwrap();
    v16.set_spacing(SPACING).unwrap();
    let mut v32 = Volume::from_fn(DIMS, val_f32).unwrap();
    v32.set_spacing(SPACING).unwrap();
    nrrd::write_nrrd(&p8, &v8).unwrap();
    nrrd::write_nrrd(&p16, &v16).unwrap();
    nrrd::write_nrrd(&p32, &v32).unwrap();
    [p8, p16, p32]
}

/// The volume `read` gave, as `as_t` makes it: every sample is `f`'s and the spacing
/// [`SPACING`].
#[track_caller]
fn read_back<T: structures::Voxel>(
    read: Result<AnyVolume, VolumeError>,
    as_t: fn(AnyVolume) -> Volume<T>,
    f: fn(usize, usize, usize) -> T,
) -> Volume<T> {
    let v = as_t(read.unwrap());
    check_all(&v, f);
    assert_eq!(v.spacing(), SPACING);
    v
}

#[test]
fn nrrd_round_trip_attached_is_mapped() {
    let dir = tmp();
    let [p8, p16, p32] = write_all_types(dir.path(), "nrrd");

    assert!(read_back(nrrd::read_nrrd(&p8), as_u8, val_u8).is_mapped());
    assert!(
        read_back(nrrd::read_nrrd(&p16), as_u16, val_u16).is_mapped(),
        "attached u16 from NrrdWriter is page-aligned"
    );
    assert!(
        read_back(nrrd::read_nrrd(&p32), as_f32, val_f32).is_mapped(),
        "attached f32 from NrrdWriter is page-aligned"
    );

    // `volume::open` picks the NRRD reader by name.
    let any = volume::open(&p32).unwrap();
    assert_eq!(any.voxel_type(), VoxelType::F32);
    check_all(&as_f32(any), val_f32);
}

#[test]
fn nrrd_round_trip_detached() {
    let dir = tmp();
    let [p8, p16, p32] = write_all_types(dir.path(), "nhdr");
    assert!(dir.path().join("u16.raw").exists());

    read_back(nrrd::read_nrrd(&p8), as_u8, val_u8);
    assert!(read_back(nrrd::read_nrrd(&p16), as_u16, val_u16).is_mapped());
    assert!(read_back(volume::open(&p32), as_f32, val_f32).is_mapped());
}

#[test]
fn nrrd_writer_streams_slabs() {
    let (_dir, p) = temp_path("slabs.nrrd");
    let all = samples(val_u16);
    let mut w = nrrd::NrrdWriter::<u16>::create(&p, DIMS, SPACING).unwrap();
    for slab in all.chunks(DIMS[0] * DIMS[1]) {
        w.write(slab).unwrap();
    }
    assert_eq!(w.written(), n_samples() as u64);
    w.finish().unwrap();
    read_back(nrrd::read_nrrd(&p), as_u16, val_u16);
}

// ---------------------------------------------------------------------------------------------
// Hand-written NRRD headers

#[test]
fn nrrd_big_endian_u16() {
    let (_dir, p) = temp_path("be.nrrd");
    attached(
        &p,
        "type: unsigned short\ndimension: 3\nsizes: 5 3 4\nendian: big\nencoding: raw",
        &be_bytes_u16(&samples(val_u16)),
    );
    let v = as_u16(nrrd::read_nrrd(&p).unwrap());
    check_all(&v, val_u16);
    assert_eq!(v.spacing(), [1.0; 3], "no spacing fields: spacing 1");
    assert!(!v.is_mapped());
}

#[test]
fn nrrd_gzip_encoded() {
    let (_dir, p) = temp_path("gz.nrrd");
    attached(
        &p,
        "# a comment\ntype: float\ndimension: 3\nsizes: 5 3 4\nendian: little\nencoding: gzip\n\
         spacings: 0.5 1.25 2",
        &gzip(&le_bytes_f32(&samples(val_f32))),
    );
    read_back(nrrd::read_nrrd(&p), as_f32, val_f32);

    // `gz` spelling, big-endian u16.
    attached(
        &p,
        "type: uint16\ndimension: 3\nsizes: 5 3 4\nendian: big\nencoding: gz",
        &gzip(&be_bytes_u16(&samples(val_u16))),
    );
    check_all(&as_u16(nrrd::read_nrrd(&p).unwrap()), val_u16);
}

#[test]
fn nrrd_space_directions_spacing() {
    let (_dir, p) = temp_path("dirs.nrrd");
    attached(
        &p,
        "type: uchar\ndimension: 3\nspace: right-anterior-superior\nsizes: 5 3 4\n\
         space directions: (0,0.5,0) (3,4,0) (0,0,-2)\nspace origin: (1,2,3)\nencoding: raw",
        &samples(val_u8),
    );
    let v = as_u8(nrrd::read_nrrd(&p).unwrap());
    check_all(&v, val_u8);
    assert_eq!(v.spacing(), [0.5, 5.0, 2.0]);

    // A `none` entry falls back to `spacings`, or 1 without it.
    attached(
        &p,
        "type: uchar\ndimension: 3\nsizes: 5 3 4\nspace dimension: 2\n\
         space directions: none ( 0.0 , 1.5 ) (0.25,0)\nencoding: raw",
        &samples(val_u8),
    );
    assert_eq!(nrrd::read_nrrd(&p).unwrap().spacing(), [1.0, 1.5, 0.25]);
    attached(
        &p,
        "type: uchar\ndimension: 3\nsizes: 5 3 4\nspacings: 7 nan -3\n\
         space directions: none none (0,0,4)\nencoding: raw",
        &samples(val_u8),
    );
    assert_eq!(nrrd::read_nrrd(&p).unwrap().spacing(), [7.0, 1.0, 4.0]);

    // A zero-length direction is an error naming the field.
    attached(
        &p,
        "type: uchar\ndimension: 3\nsizes: 5 3 4\n\
         space directions: (0,0,0) (1,0,0) (0,0,1)\nencoding: raw",
        &samples(val_u8),
    );
    bad_nrrd(&p, &["space directions", "zero length"]);
}

#[test]
fn nrrd_detached_relative_data_file() {
    let dir = tmp();
    let headers = dir.path().join("headers");
    std::fs::create_dir_all(headers.join("data")).unwrap();
    write_file(
        &headers.join("data").join("vol.bin"),
        &le_bytes_f32(&samples(val_f32)),
    );
    let h = headers.join("vol.nhdr");
    write_file(
        &h,
        b"NRRD0005\ntype: float\ndimension: 3\nsizes: 5 3 4\nendian: little\nencoding: raw\n\
          spacings: 0.5 1.25 2.0\ndatafile: data/vol.bin\n",
    );
    // The data file is found relative to the header's folder, not the working directory.
    let v = as_f32(nrrd::read_nrrd(&h).unwrap());
    check_all(&v, val_f32);
    assert_eq!(v.spacing(), SPACING);
    assert!(v.is_mapped());

    // `data file` spelling, big-endian, header without the final blank line is fine when
    // detached, CRLF line ends and a key/value pair.
    write_file(
        &headers.join("data").join("vol16.bin"),
        &be_bytes_u16(&samples(val_u16)),
    );
    write_file(
        &h,
        b"NRRD0004\r\nmy key:=some: value\r\ntype: ushort\r\ndimension: 3\r\nsizes: 5 3 4\r\n\
          endian: big\r\nencoding: raw\r\ndata file: ./data/vol16.bin",
    );
    check_all(&as_u16(nrrd::read_nrrd(&h).unwrap()), val_u16);

    // A missing data file names that file.
    write_file(
        &h,
        b"NRRD0004\ntype: uchar\ndimension: 3\nsizes: 5 3 4\nencoding: raw\ndata file: gone.raw\n",
    );
    refused!(nrrd::read_nrrd(&h), VolumeError::Io { .. }, &["gone.raw"]);
}

#[test]
fn nrrd_byte_and_line_skip() {
    let dir = tmp();
    let data = dir.path().join("skip.raw");
    let h = dir.path().join("skip.nhdr");
    let payload = le_bytes_u16(&samples(val_u16));

    // Two text lines, then three junk bytes, then the samples (unaligned: decoded, not mapped).
    let mut bytes = b"first line\nsecond line\nabc".to_vec();
    bytes.extend_from_slice(&payload);
    write_file(&data, &bytes);
    write_file(
        &h,
        b"NRRD0004\ntype: uint16\ndimension: 3\nsizes: 5 3 4\nendian: little\nencoding: raw\n\
          line skip: 2\nbyte skip: 3\ndata file: skip.raw\n\n",
    );
    check_all(&as_u16(nrrd::read_nrrd(&h).unwrap()), val_u16);

    // byte skip -1: the data ends the file, whatever precedes it.
    let mut bytes = vec![0xAAu8; 17];
    bytes.extend_from_slice(&payload);
    write_file(&data, &bytes);
    write_file(
        &h,
        b"NRRD0004\ntype: uint16\ndimension: 3\nsizes: 5 3 4\nendian: little\nencoding: raw\n\
          byte skip: -1\ndata file: skip.raw\n",
    );
    check_all(&as_u16(nrrd::read_nrrd(&h).unwrap()), val_u16);

    // byte skip with gzip skips decompressed bytes.
    let mut raw = vec![9u8; 6];
    raw.extend_from_slice(&payload);
    write_file(&data, &gzip(&raw));
    write_file(
        &h,
        b"NRRD0004\ntype: uint16\ndimension: 3\nsizes: 5 3 4\nendian: little\nencoding: gzip\n\
          byte skip: 6\ndata file: skip.raw\n",
    );
    check_all(&as_u16(nrrd::read_nrrd(&h).unwrap()), val_u16);

    // ... but -1 is for raw only.
    write_file(
        &h,
        b"NRRD0004\ntype: uint16\ndimension: 3\nsizes: 5 3 4\nendian: little\nencoding: gzip\n\
          byte skip: -1\ndata file: skip.raw\n",
    );
    refused!(
        nrrd::read_nrrd(&h),
        VolumeError::Format { .. },
        &["byte skip", "raw"]
    );
}

#[test]
fn nrrd_unaligned_attached_data_is_decoded() {
    let (_dir, p) = temp_path("odd.nrrd");
    // "NRRD0004\n" + this header + "\n" is an odd number of bytes: u16 data is not aligned.
    let header = "type: uint16\ndimension: 3\nsizes: 5 3 4\nendian: little\nencoding: raw\n#";
    assert_eq!((9 + header.len() + 1) % 2, 1);
    attached(&p, header, &le_bytes_u16(&samples(val_u16)));
    check_all(&as_u16(nrrd::read_nrrd(&p).unwrap()), val_u16);
}

#[test]
fn nrrd_type_spellings() {
    let (_dir, p) = temp_path("t.nrrd");
    for name in ["uchar", "unsigned char", "uint8", "uint8_t", "UCHAR"] {
        attached(
            &p,
            &format!("type: {name}\ndimension: 3\nsizes: 5 3 4\nencoding: raw"),
            &samples(val_u8),
        );
        check_all(&as_u8(nrrd::read_nrrd(&p).unwrap()), val_u8);
    }
    for name in [
        "ushort",
        "unsigned short",
        "unsigned short int",
        "uint16",
        "uint16_t",
    ] {
        attached(
            &p,
            &format!("type: {name}\ndimension: 3\nsizes: 5 3 4\nendian: little\nencoding: raw"),
            &le_bytes_u16(&samples(val_u16)),
        );
        check_all(&as_u16(nrrd::read_nrrd(&p).unwrap()), val_u16);
    }
    attached(
        &p,
        "type: float\ndimension: 3\nsizes: 5 3 4\nendian: little\nencoding: raw",
        &le_bytes_f32(&samples(val_f32)),
    );
    check_all(&as_f32(nrrd::read_nrrd(&p).unwrap()), val_f32);
}

// ---------------------------------------------------------------------------------------------
// NRRD errors

#[test]
fn nrrd_size_mismatch() {
    let (dir, p) = temp_path("short.nrrd");
    let data = le_bytes_u16(&samples(val_u16));
    let header = "type: uint16\ndimension: 3\nsizes: 5 3 4\nendian: little\nencoding: raw";
    attached(&p, header, &data[..data.len() - 2]);
    size_mismatch(nrrd::read_nrrd(&p), "short.nrrd", 120, 118);

    // The same for big-endian data and for a detached file that is too long.
    attached(
        &p,
        &header.replace("little", "big"),
        &data[..data.len() - 2],
    );
    assert!(matches!(
        err(nrrd::read_nrrd(&p)),
        VolumeError::SizeMismatch { actual: 118, .. }
    ));
    let h = dir.path().join("long.nhdr");
    let mut longer = data.clone();
    longer.push(0);
    write_file(&dir.path().join("long.raw"), &longer);
    write_file(
        &h,
        format!("NRRD0004\n{header}\ndata file: long.raw\n").as_bytes(),
    );
    // Both files are named: the dims that do not fit are the header's.
    refused!(
        nrrd::read_nrrd(&h),
        VolumeError::SizeMismatch { actual: 121, .. },
        &["long.raw", "long.nhdr"]
    );
}

#[test]
fn nrrd_unknown_type() {
    let (_dir, p) = temp_path("t.nrrd");
    for name in ["int64", "longlong", "unsigned long long", "block"] {
        attached(
            &p,
            &format!("type: {name}\ndimension: 3\nsizes: 2 2 2\nendian: little\nencoding: raw"),
            &[0u8; 64],
        );
        let e = err(nrrd::read_nrrd(&p));
        match &e {
            VolumeError::UnknownType { name: n, .. } => assert_eq!(n, name),
            other => panic!("expected UnknownType for {name}, got {other:?}"),
        }
        assert_msg(&e, &[&format!("`{name}`"), "t.nrrd"]);
    }
}

#[test]
fn nrrd_truncated_or_damaged_gzip() {
    let (_dir, p) = temp_path("gz.nrrd");
    let header = "type: float\ndimension: 3\nsizes: 5 3 4\nendian: little\nencoding: gzip";
    let compressed = gzip(&le_bytes_f32(&samples(val_f32)));

    // Cut the compressed stream at several places.
    for cut in [compressed.len() - 4, compressed.len() / 2, 12, 3] {
        attached(&p, header, &compressed[..cut]);
        let e = err(nrrd::read_nrrd(&p));
        assert!(
            matches!(e, VolumeError::Truncated { .. }),
            "cut at {cut}: {e:?}"
        );
        assert_msg(&e, &["gz.nrrd", "truncated"]);
    }

    // Damage the deflate data or the CRC: truncated, or (damaged data that inflates to more
    // bytes) refused at the first byte past the header's size.
    for at in [compressed.len() / 2, compressed.len() - 6] {
        let mut damaged = compressed.clone();
        damaged[at] ^= 0x5A;
        attached(&p, header, &damaged);
        let e = err(nrrd::read_nrrd(&p));
        assert!(
            matches!(e, VolumeError::Truncated { .. })
                || e.to_string().contains("more than the 240 bytes"),
            "damage at {at}: {e:?}"
        );
        assert_msg(&e, &["gz.nrrd"]);
    }

    // A stream that decompresses to fewer bytes than the sizes need.
    attached(&p, header, &gzip(&[0u8; 100]));
    refused!(
        nrrd::read_nrrd(&p),
        VolumeError::Truncated { .. },
        &["100 of 240 bytes"]
    );

    // ... or to more.
    attached(&p, header, &gzip(&[0u8; 241]));
    bad_nrrd(&p, &["more than the 240 bytes"]);

    // A stream that inflates far past the header's size is refused at its first extra byte,
    // not inflated to its end: its damaged trailer (CRC) is never reached, so the error is
    // "more than", not the truncation a read to the end would report.
    let mut bomb = gzip(&vec![0u8; 64 << 20]);
    let n = bomb.len();
    bomb[n - 6] ^= 0x5A;
    attached(&p, header, &bomb);
    bad_nrrd(&p, &["more than the 240 bytes"]);
}

#[test]
fn nrrd_bad_dims() {
    let (_dir, p) = temp_path("d.nrrd");
    let cases = [
        ("0 3 4", "zero"),
        ("5 1 4", "1-voxel-thin"),
        ("4294967295 4294967295 4294967295", "overflows"),
        ("4294967296 2 2", "exceeds"),
    ];
    // The error of a header with these sizes.
    let error_with = |sizes: &str| {
        attached(
            &p,
            &format!("type: uchar\ndimension: 3\nsizes: {sizes}\nencoding: raw"),
            &[0u8; 60],
        );
        err(nrrd::read_nrrd(&p))
    };
    for (sizes, why) in cases {
        let e = error_with(sizes);
        assert!(matches!(e, VolumeError::BadDims { .. }), "{sizes}: {e:?}");
        assert_msg(&e, &[why]);
    }
    // Not numbers, or the wrong count, name the field.
    for sizes in [
        "5 x 4",
        "5 -3 4",
        "5 3",
        "5 3 4 2",
        "99999999999999999999999 2 2",
    ] {
        let e = error_with(sizes);
        assert!(matches!(e, VolumeError::Format { .. }), "{sizes}: {e:?}");
        assert_msg(&e, &["`sizes`"]);
    }
}

#[test]
fn nrrd_non_finite_f32_is_rejected() {
    let (_dir, p) = temp_path("nan.nrrd");
    for (bad, encoding, endian) in [
        (f32::NAN, "raw", "little"),
        (f32::INFINITY, "raw", "big"),
        (f32::NEG_INFINITY, "gzip", "little"),
    ] {
        let mut v = samples(val_f32);
        v[4 + 5 * 2] = bad; // voxel (4, 2, 0)
        let mut bytes = if endian == "big" {
            be_bytes_f32(&v)
        } else {
            le_bytes_f32(&v)
        };
        if encoding == "gzip" {
            bytes = gzip(&bytes);
        }
        attached(
            &p,
            &format!(
                "type: float\ndimension: 3\nsizes: 5 3 4\nendian: {endian}\nencoding: {encoding}"
            ),
            &bytes,
        );
        let e = err(nrrd::read_nrrd(&p));
        assert!(
            matches!(
                e,
                VolumeError::NonFinite {
                    i: 4,
                    j: 2,
                    k: 0,
                    ..
                }
            ),
            "{bad} {encoding}: {e:?}"
        );
        assert_msg(&e, &["nan.nrrd", "finite"]);
    }
    // Through the writer, too: a volume with NaN cannot even be made.
    let e = Volume::from_vec(
        [2, 2, 2],
        [1.0; 3],
        vec![0.0, 1.0, f32::NAN, 0.0, 0.0, 0.0, 0.0, 0.0],
    )
    .unwrap_err();
    assert!(matches!(e, VolumeError::NonFinite { index: 2, .. }));
}

#[test]
fn nrrd_missing_or_bad_fields() {
    let (_dir, p) = temp_path("f.nrrd");
    let data = [0u8; 60];
    let cases: &[(&str, &[&str])] = &[
        ("type: uchar\ndimension: 3\nencoding: raw", &["required", "`sizes`"]),
        ("dimension: 3\nsizes: 5 3 4\nencoding: raw", &["required", "`type`"]),
        ("type: uchar\nsizes: 5 3 4\nencoding: raw", &["`dimension`"]),
        ("type: uchar\ndimension: 3\nsizes: 5 3 4", &["`encoding`"]),
        ("type: uchar\ndimension: 2\nsizes: 5 12\nencoding: raw", &["`dimension`", "2"]),
        ("type: uchar\ndimension: three\nsizes: 5 3 4\nencoding: raw", &["`dimension`", "three"]),
        ("type: uchar\ndimension: 3\nsizes: 5 3 4\nencoding: ascii", &["`encoding`", "ascii"]),
        ("type: uchar\ndimension: 3\nsizes: 5 3 4\nencoding: bzip2", &["`encoding`", "bzip2"]),
        ("type: uchar\ndimension: 3\nsizes: 5 3 4\nencoding: zip", &["`encoding`", "zip"]),
        ("type: ushort\ndimension: 3\nsizes: 5 3 2\nencoding: raw", &["`endian`", "u16"]),
        ("type: uchar\ndimension: 3\nsizes: 5 3 4\nendian: middle\nencoding: raw", &["`endian`", "middle"]),
        ("type: uchar\ndimension: 3\nsizes: 5 3 4\nspacings: 1 x 1\nencoding: raw", &["`spacings`", "x"]),
        ("type: uchar\ndimension: 3\nsizes: 5 3 4\nspacings: 1 0 1\nencoding: raw", &["`spacings`"]),
        ("type: uchar\ndimension: 3\nsizes: 5 3 4\nspacings: 1 1\nencoding: raw", &["`spacings`", "2 entries"]),
        ("type: uchar\ndimension: 3\nsizes: 5 3 4\nspace directions: (1,0,0) (0,1,0)\nencoding: raw", &["`space directions`", "2 entries"]),
        ("type: uchar\ndimension: 3\nsizes: 5 3 4\nspace directions: (1,0,0) (0,1) (0,0,1)\nencoding: raw", &["`space directions`", "components"]),
        ("type: uchar\ndimension: 3\nsizes: 5 3 4\nspace directions: (1,0,0 (0,1,0) (0,0,1)\nencoding: raw", &["`space directions`"]),
        ("type: uchar\ndimension: 3\nsizes: 5 3 4\nbyte skip: -2\nencoding: raw", &["`byte skip`", "-2"]),
        ("type: uchar\ndimension: 3\nsizes: 5 3 4\nline skip: many\nencoding: raw", &["`line skip`", "many"]),
        ("type: uchar\ndimension: 3\nsizes: 5 3 4\nencoding: raw\ndata file: LIST\nslice0.raw", &["`data file`", "LIST"]),
        ("type: uchar\ndimension: 3\nsizes: 5 3 4\nencoding: raw\ndata file: slice%03d.raw 0 3 1 2", &["`data file`", "format string"]),
        ("type: uchar\ntype: uchar\ndimension: 3\nsizes: 5 3 4\nencoding: raw", &["`type`", "twice", "lines 2 and 3"]),
        ("type: uchar\ndimension: 3\nsizes 5 3 4\nencoding: raw", &["line 4", "sizes 5 3 4"]),
    ];
    for (header, needles) in cases {
        attached(&p, header, &data);
        let e = err(nrrd::read_nrrd(&p));
        assert!(matches!(e, VolumeError::Format { .. }), "{header:?}: {e:?}");
        assert_msg(&e, needles);
    }
}

#[test]
fn nrrd_header_without_blank_line() {
    let (_dir, p) = temp_path("noblank.nrrd");
    // The header runs to the end of the file.
    write_file(
        &p,
        b"NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n",
    );
    bad_nrrd(&p, &["empty line", "data file"]);

    // Binary data right after the last field, with no empty line in between.
    let mut bytes =
        b"NRRD0004\ntype: float\ndimension: 3\nsizes: 2 2 2\nendian: little\nencoding: raw\n"
            .to_vec();
    bytes.extend_from_slice(&le_bytes_f32(&[1.5, -2.0, 0.1, 7.0, 1.0, 2.0, 3.0, 4.0]));
    write_file(&p, &bytes);
    bad_nrrd(&p, &["line 7", "empty line"]);
}

#[test]
fn nrrd_bad_magic_empty_file_and_huge_header() {
    let (dir, p) = temp_path("m.nrrd");
    for magic in ["NRRD0000", "NRRD004", "nrrd0004", "P5", "NRRD00045"] {
        write_file(&p, format!("{magic}\ntype: uchar\n\n").as_bytes());
        let e = err(nrrd::read_nrrd(&p));
        assert!(matches!(e, VolumeError::Format { .. }), "{magic}: {e:?}");
        assert_msg(&e, &["magic"]);
    }
    write_file(&p, &[0xFF, 0xD8, 0xFF, 0xE0, b'\n']);
    let e = err(nrrd::read_nrrd(&p));
    assert_msg(&e, &["magic"]);

    write_file(&p, b"");
    bad_nrrd(&p, &["empty file"]);

    // Comments beyond the bound: refused, not read to the end.
    let mut big = b"NRRD0004\ntype: uchar\n".to_vec();
    let comment = format!("#{}\n", "x".repeat(1022));
    while big.len() <= nrrd::MAX_HEADER_BYTES as usize + 10_000 {
        big.extend_from_slice(comment.as_bytes());
    }
    write_file(&p, &big);
    bad_nrrd(&p, &["longer than 1048576 bytes"]);

    // One endless line, too.
    let mut big = b"NRRD0004\ncontent: ".to_vec();
    big.resize(nrrd::MAX_HEADER_BYTES as usize + 100, b'y');
    write_file(&p, &big);
    let e = err(nrrd::read_nrrd(&p));
    assert_msg(&e, &["longer than 1048576 bytes"]);

    let missing = dir.path().join("missing.nrrd");
    refused!(
        nrrd::read_nrrd(&missing),
        VolumeError::Io { .. },
        &["missing.nrrd"]
    );
}

// ---------------------------------------------------------------------------------------------
// NIfTI

/// Options for a hand-written single-file NIfTI-1 image.
struct Nii {
    dim: [i16; 8],
    datatype: i16,
    bitpix: i16,
    pixdim: [f32; 8],
    vox_offset: f32,
    slope: f32,
    inter: f32,
    big_endian: bool,
}

impl Nii {
    fn new(datatype: i16, bitpix: i16) -> Self {
        Nii {
            dim: [
                3,
                DIMS[0] as i16,
                DIMS[1] as i16,
                DIMS[2] as i16,
                1,
                1,
                1,
                1,
            ],
            datatype,
            bitpix,
            pixdim: [1.0, SPACING[0], SPACING[1], SPACING[2], 1.0, 1.0, 1.0, 1.0],
            vox_offset: 352.0,
            slope: 1.0,
            inter: 0.0,
            big_endian: false,
        }
    }

    /// The 348-byte header, the 4-byte extender and `data` (already in the file's byte order).
    fn bytes(&self, data: &[u8]) -> Vec<u8> {
        let mut h = vec![0u8; 348];
        let be = self.big_endian;
        let put_i32 = |h: &mut Vec<u8>, at: usize, v: i32| {
            let b = if be { v.to_be_bytes() } else { v.to_le_bytes() };
            h[at..at + 4].copy_from_slice(&b);
        };
        let put_i16 = |h: &mut Vec<u8>, at: usize, v: i16| {
            let b = if be { v.to_be_bytes() } else { v.to_le_bytes() };
            h[at..at + 2].copy_from_slice(&b);
        };
        let put_f32 = |h: &mut Vec<u8>, at: usize, v: f32| {
            let b = if be { v.to_be_bytes() } else { v.to_le_bytes() };
            h[at..at + 4].copy_from_slice(&b);
        };
        put_i32(&mut h, 0, 348);
        for (n, d) in self.dim.iter().enumerate() {
            put_i16(&mut h, 40 + 2 * n, *d);
        }
        put_i16(&mut h, 70, self.datatype);
        put_i16(&mut h, 72, self.bitpix);
        for (n, p) in self.pixdim.iter().enumerate() {
            put_f32(&mut h, 76 + 4 * n, *p);
        }
        put_f32(&mut h, 108, self.vox_offset);
        put_f32(&mut h, 112, self.slope);
        put_f32(&mut h, 116, self.inter);
        h[123] = 2; // xyzt_units: millimetres
        h[344..348].copy_from_slice(b"n+1\0");
        h.extend_from_slice(&[0, 0, 0, 0]);
        h.resize(self.vox_offset as usize, 0);
        h.extend_from_slice(data);
        h
    }

    fn write(&self, path: &Path, data: &[u8]) {
        let bytes = self.bytes(data);
        let gz = path.to_string_lossy().ends_with(".gz");
        write_file(path, &if gz { gzip(&bytes) } else { bytes });
    }
}

#[test]
fn nifti_writer_round_trip() {
    use ndarray::Array3;
    let dir = tmp();
    let mut reference = ::nifti::NiftiHeader {
        pixdim: [1.0, SPACING[0], SPACING[1], SPACING[2], 1.0, 1.0, 1.0, 1.0],
        ..Default::default()
    };
    reference.xyzt_units = 2;
    // ndarray indexed [x, y, z], in its default (C) memory order: the writer must reorder.
    let a8 = Array3::from_shape_fn(DIMS, |(i, j, k)| val_u8(i, j, k));
    let a16 = Array3::from_shape_fn(DIMS, |(i, j, k)| val_u16(i, j, k));
    let a32 = Array3::from_shape_fn(DIMS, |(i, j, k)| val_f32(i, j, k));
    for ext in ["nii", "nii.gz"] {
        let p8 = dir.path().join(format!("u8.{ext}"));
        let p16 = dir.path().join(format!("u16.{ext}"));
        let p32 = dir.path().join(format!("f32.{ext}"));
        let w = |p: &Path| ::nifti::writer::WriterOptions::new(p);
        w(&p8)
            .reference_header(&reference)
            .write_nifti(&a8)
            .unwrap();
        w(&p16)
            .reference_header(&reference)
            .write_nifti(&a16)
            .unwrap();
        w(&p32)
            .reference_header(&reference)
            .write_nifti(&a32)
            .unwrap();
        let compressed = ext == "nii.gz";
        assert_eq!(
            std::fs::read(&p8).unwrap()[..2] == [0x1f, 0x8b],
            compressed,
            "{ext}: gzip magic"
        );

        let v = as_u8(nifti::read_nifti(&p8).unwrap());
        check_all(&v, val_u8);
        assert_eq!(v.spacing(), SPACING);
        assert_eq!(v.is_mapped(), !compressed);

        let v = as_u16(nifti::read_nifti(&p16).unwrap());
        check_all(&v, val_u16);
        assert_eq!(v.spacing(), SPACING);
        assert_eq!(v.is_mapped(), !compressed);

        let v = as_f32(volume::open(&p32).unwrap());
        check_all(&v, val_f32);
        assert_eq!(v.spacing(), SPACING);
        assert_eq!(v.is_mapped(), !compressed);
    }
}

#[test]
fn nifti_hand_written_u8_u16_f32() {
    let dir = tmp();
    for ext in ["nii", "nii.gz"] {
        let p = dir.path().join(format!("h.{ext}"));
        Nii::new(2, 8).write(&p, &samples(val_u8));
        let v = as_u8(nifti::read_nifti(&p).unwrap());
        check_all(&v, val_u8);
        assert_eq!(v.spacing(), SPACING);

        Nii::new(512, 16).write(&p, &le_bytes_u16(&samples(val_u16)));
        check_all(&as_u16(nifti::read_nifti(&p).unwrap()), val_u16);

        Nii::new(16, 32).write(&p, &le_bytes_f32(&samples(val_f32)));
        check_all(&as_f32(nifti::read_nifti(&p).unwrap()), val_f32);

        // Big-endian files (the header in that order too).
        let mut nii = Nii::new(512, 16);
        nii.big_endian = true;
        nii.write(&p, &be_bytes_u16(&samples(val_u16)));
        let v = as_u16(nifti::read_nifti(&p).unwrap());
        check_all(&v, val_u16);
        assert_eq!(v.spacing(), SPACING);
        assert!(!v.is_mapped());
        let mut nii = Nii::new(16, 32);
        nii.big_endian = true;
        nii.write(&p, &be_bytes_f32(&samples(val_f32)));
        check_all(&as_f32(nifti::read_nifti(&p).unwrap()), val_f32);

        // 4-D with a single time point; a larger vox_offset; trailing bytes are ignored.
        let mut nii = Nii::new(2, 8);
        nii.dim[0] = 4;
        nii.vox_offset = 400.0;
        let mut data = samples(val_u8);
        data.extend_from_slice(&[7, 7, 7]);
        nii.write(&p, &data);
        check_all(&as_u8(nifti::read_nifti(&p).unwrap()), val_u8);
    }
}

#[test]
fn nifti_spacing_int16_and_scaling() {
    let (_dir, p) = temp_path("s.nii");

    // Negative pixdim → absolute value; zero or NaN → 1.
    let mut nii = Nii::new(2, 8);
    nii.pixdim[1] = -0.75;
    nii.pixdim[2] = 0.0;
    nii.pixdim[3] = f32::NAN;
    nii.write(&p, &samples(val_u8));
    assert_eq!(nifti::read_nifti(&p).unwrap().spacing(), [0.75, 1.0, 1.0]);

    // int16 → u16 with the value offset 32768 (negative values included).
    let ints: Vec<i16> = samples(|i, j, k| (i + 10 * j + 100 * k) as i16 * 50);
    let mut neg = ints.clone();
    neg[1 + 5 * (2 + 3 * 3)] = -1024; // voxel (1, 2, 3)
    let neg_le: Vec<u8> = neg.iter().flat_map(|v| v.to_le_bytes()).collect();
    Nii::new(4, 16).write(&p, &neg_le);
    let any = nifti::read_nifti(&p).unwrap();
    assert_eq!(any.meta().file_type, structures::volume::FileType::I16);
    assert_eq!(any.meta().value_offset(), 32768.0);
    let v = as_u16(any);
    for (got, stored) in v.data().iter().zip(&neg) {
        assert_eq!(*got as i32, *stored as i32 + 32768);
    }
    assert_eq!(v.get(1, 2, 3), 32768 - 1024);

    // With scaling, values become f32 (negative int16 included).
    let mut nii = Nii::new(4, 16);
    nii.slope = 0.5;
    nii.inter = -3.0;
    nii.write(&p, &neg_le);
    let v = as_f32(nifti::read_nifti(&p).unwrap());
    assert!(!v.is_mapped());
    for (got, stored) in v.data().iter().zip(&neg) {
        assert_eq!(*got, *stored as f32 * 0.5 - 3.0);
    }
    assert_eq!(v.get(1, 2, 3), -515.0);

    // Slope 0 means "no scaling": the type is kept.
    let mut nii = Nii::new(512, 16);
    nii.slope = 0.0;
    nii.inter = 5.0;
    nii.write(&p, &le_bytes_u16(&samples(val_u16)));
    check_all(&as_u16(nifti::read_nifti(&p).unwrap()), val_u16);

    // Intercept only, on u8.
    let mut nii = Nii::new(2, 8);
    nii.inter = 0.25;
    nii.write(&p, &samples(val_u8));
    check_all(&as_f32(nifti::read_nifti(&p).unwrap()), |i, j, k| {
        val_u8(i, j, k) as f32 + 0.25
    });

    // Non-finite scaling is a format error.
    let mut nii = Nii::new(2, 8);
    nii.slope = f32::INFINITY;
    nii.write(&p, &samples(val_u8));
    bad_nifti(&p, &["scl_slope"]);
}

#[test]
fn nifti_errors() {
    let (dir, p) = temp_path("e.nii");
    let pz = dir.path().join("e.nii.gz");

    // Unknown datatypes name the type.
    for (code, bitpix, name) in [(1024, 64, "Int64"), (1280, 64, "Uint64")] {
        Nii::new(code, bitpix).write(&p, &vec![0u8; n_samples() * bitpix as usize / 8]);
        let e = err(nifti::read_nifti(&p));
        match &e {
            VolumeError::UnknownType { name: n, .. } => assert!(n.contains(name), "{n}"),
            other => panic!("expected UnknownType for {name}, got {other:?}"),
        }
        assert_msg(&e, &[name, &format!("datatype {code}")]);
    }

    // Several time points, a 2-D image.
    let mut nii = Nii::new(2, 8);
    nii.dim[0] = 4;
    nii.dim[4] = 2;
    nii.write(&p, &[0u8; 120]);
    bad_nifti(&p, &["dim[4]", "time point"]);
    let mut nii = Nii::new(2, 8);
    nii.dim[0] = 2;
    nii.write(&p, &[0u8; 15]);
    bad_nifti(&p, &["dim[0]", "3-D"]);

    // Thin and zero dims.
    let mut nii = Nii::new(2, 8);
    nii.dim[2] = 1;
    nii.write(&p, &[0u8; 20]);
    refused!(
        nifti::read_nifti(&p),
        VolumeError::BadDims { .. },
        &["1-voxel-thin"]
    );

    // A truncated .nii: size mismatch; a truncated .nii.gz: Truncated.
    let data = le_bytes_f32(&samples(val_f32));
    write_file(&p, &Nii::new(16, 32).bytes(&data[..data.len() - 8]));
    size_mismatch(nifti::read_nifti(&p), "e.nii", 240, 232);
    let compressed = gzip(&Nii::new(16, 32).bytes(&data));
    for cut in [compressed.len() - 5, compressed.len() / 2, 100, 10] {
        write_file(&pz, &compressed[..cut]);
        let e = err(nifti::read_nifti(&pz));
        assert!(
            matches!(e, VolumeError::Truncated { .. }),
            "cut at {cut}: {e:?}"
        );
        assert_msg(&e, &["e.nii.gz"]);
    }

    // NaN and infinity in f32 data, mapped and compressed.
    let cases: [(f32, &Path, &[&str]); 2] = [
        (f32::NAN, &p, &[]),
        (f32::INFINITY, &pz, &["inf", "finite"]),
    ];
    for (value, path, needles) in cases {
        let mut v = samples(val_f32);
        v[3 + 5] = value; // voxel (3, 1, 0)
        Nii::new(16, 32).write(path, &le_bytes_f32(&v));
        refused!(
            nifti::read_nifti(path),
            VolumeError::NonFinite {
                i: 3,
                j: 1,
                k: 0,
                ..
            },
            needles
        );
    }

    // Not NIfTI at all, a header-only file, a bad vox_offset, a missing file.
    write_file(&p, &[0u8; 400]);
    bad_nifti(&p, &["not a NIfTI file", "sizeof_hdr"]);
    let mut bytes = Nii::new(2, 8).bytes(&samples(val_u8));
    bytes[344..348].copy_from_slice(b"ni1\0");
    write_file(&p, &bytes);
    bad_nifti(&p, &["ni1"]);
    let mut nii = Nii::new(2, 8);
    nii.vox_offset = 352.0;
    let mut bytes = nii.bytes(&samples(val_u8));
    bytes[108..112].copy_from_slice(&100.0f32.to_le_bytes());
    write_file(&p, &bytes);
    bad_nifti(&p, &["vox_offset"]);
    write_file(&p, &[0u8; 10]);
    refused!(
        nifti::read_nifti(&p),
        VolumeError::Truncated { .. } | VolumeError::Format { .. },
        &[]
    );
    refused!(
        nifti::read_nifti(&dir.path().join("none.nii")),
        VolumeError::Io { .. },
        &["none.nii"]
    );
}

#[test]
fn open_unknown_extension() {
    refused!(
        volume::open(Path::new("volume.xyz")),
        VolumeError::UnknownFormat { .. },
        &["volume.xyz"]
    );
}

// ---------------------------------------------------------------------------------------------
// Property: any small volume survives write_nrrd → read_nrrd (attached and detached) and raw.

mod round_trip_property {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]
        #[test]
        fn nrrd_and_raw_round_trip(
            dims in [2usize..7, 2usize..7, 2usize..7],
            spacing in [0.01f32..100.0, 0.01f32..100.0, 0.01f32..100.0],
            seed in any::<u32>(),
            detached in any::<bool>(),
        ) {
            let dir = tmp();
            let name = if detached { "p.nhdr" } else { "p.nrrd" };
            let p = dir.path().join(name);
            let f = |i: usize, j: usize, k: usize| {
                let h = (i as u32 * 73_856_093) ^ (j as u32 * 19_349_663) ^ (k as u32 * 83_492_791) ^ seed;
                (h % 65_521) as f32 * 0.125 - 1000.0
            };
            let mut v = Volume::<f32>::from_fn(dims, f).unwrap();
            v.set_spacing(spacing).unwrap();
            nrrd::write_nrrd(&p, &v).unwrap();
            let back = as_f32(nrrd::read_nrrd(&p).unwrap());
            prop_assert_eq!(back.dims(), dims);
            prop_assert_eq!(back.spacing(), spacing);
            prop_assert!(back.is_mapped());
            prop_assert_eq!(back.data(), v.data());

            let r = dir.path().join("p.raw.bin");
            std::fs::write(&r, le_bytes_f32(v.data())).unwrap();
            let back = as_f32(raw::read_raw(&r, dims, VoxelType::F32, false).unwrap());
            prop_assert_eq!(back.data(), v.data());
        }
    }
}

/// A 1-voxel-thin slab has no cells: every way in (samples in memory, raw, NRRD attached and
/// detached) rejects it with the same message; 2×2×2 (one cell) is the smallest volume.
#[test]
fn thin_slabs_are_rejected_everywhere() {
    let thin = |e: VolumeError| {
        let m = e.to_string();
        assert!(m.contains("1-voxel-thin slab"), "{m}");
    };
    for dims in [[1, 4, 4], [4, 1, 4], [4, 4, 1], [1, 1, 1]] {
        thin(Volume::<u8>::from_fn(dims, |_, _, _| 0).unwrap_err());
        thin(Volume::<f32>::from_vec(dims, [1.0; 3], vec![0.0; 16]).unwrap_err());
    }
    let dir = tempfile::tempdir().unwrap();
    let raw_path = dir.path().join("slab.raw");
    std::fs::write(&raw_path, [7u8; 16]).unwrap();
    thin(raw::read_raw(&raw_path, [4, 4, 1], VoxelType::U8, false).unwrap_err());
    let header = "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 4 1 4\nencoding: raw\n";
    let attached = dir.path().join("slab.nrrd");
    let mut bytes = format!("{header}\n").into_bytes();
    bytes.extend([7u8; 16]);
    std::fs::write(&attached, bytes).unwrap();
    thin(volume::open(&attached).unwrap_err());
    let detached = dir.path().join("slab.nhdr");
    std::fs::write(&detached, format!("{header}data file: slab.raw\n\n")).unwrap();
    thin(volume::open(&detached).unwrap_err());
    let one_cell = Volume::<u8>::from_fn([2, 2, 2], |i, j, k| (i + j + k) as u8).unwrap();
    assert_eq!(one_cell.cell_dims(), [1, 1, 1]);
}

// ---------------------------------------------------------------------------------------------
// File types beyond u8/u16/f32, converted on load, and placement

/// Each file type's samples of `i + 3j + 9k - 20` (negative ones among them) in its own bytes (little-endian unless
/// `be`), and the stored values they must become.
fn typed_samples(t: volume::FileType, be: bool) -> (Vec<u8>, Vec<f64>) {
    use volume::FileType as F;
    let mut bytes = Vec::new();
    let mut stored = Vec::new();
    for v in samples(|i, j, k| (i + 3 * j + 9 * k) as i64 - 20) {
        macro_rules! put {
            ($x:expr) => {
                bytes.extend_from_slice(&if be {
                    $x.to_be_bytes()
                } else {
                    $x.to_le_bytes()
                })
            };
        }
        match t {
            F::U8 => put!((v + 20) as u8),
            F::I8 => put!(v as i8),
            F::U16 => put!((v + 20) as u16),
            F::I16 => put!((v * 200) as i16),
            F::U32 => put!((v + 20) as u32 + (1 << 24)),
            F::I32 => put!(v as i32 * 1000),
            F::F32 => put!(v as f32 * 0.5),
            F::F64 => put!(v as f64 * 0.25),
        }
        stored.push(match t {
            F::U8 | F::U16 => (v + 20) as f64,
            F::I8 => (v + 128) as f64,
            F::I16 => (v * 200 + 32768) as f64,
            // Above 2^24: rounded to the nearest f32 (odd values are not representable).
            F::U32 => ((v + 20) as u32 + (1 << 24)) as f32 as f64,
            F::I32 => (v * 1000) as f64,
            F::F32 => v as f64 * 0.5,
            F::F64 => v as f64 * 0.25,
        });
    }
    (bytes, stored)
}

fn stored_values(v: &AnyVolume) -> Vec<f64> {
    structures::with_volume!(v, v => v.data().iter().map(|x| structures::Voxel::to_f32(*x) as f64).collect())
}

#[test]
fn nrrd_every_file_type_converts_exactly() {
    use volume::FileType as F;
    let (_dir, p) = temp_path("t.nrrd");
    for (t, name) in [
        (F::U8, "uchar"),
        (F::I8, "signed char"),
        (F::U16, "ushort"),
        (F::I16, "short"),
        (F::U32, "unsigned int"),
        (F::I32, "int"),
        (F::F32, "float"),
        (F::F64, "double"),
    ] {
        for be in [false, true] {
            let (bytes, want) = typed_samples(t, be);
            let endian = if be { "big" } else { "little" };
            for enc in ["raw", "gzip"] {
                let data = if enc == "gzip" {
                    gzip(&bytes)
                } else {
                    bytes.clone()
                };
                attached(
                    &p,
                    &format!(
                        "type: {name}\ndimension: 3\nsizes: 5 3 4\nendian: {endian}\nencoding: {enc}"
                    ),
                    &data,
                );
                let v = nrrd::read_nrrd(&p).unwrap();
                assert_eq!(v.voxel_type(), t.stored(), "{name}");
                assert_eq!(v.meta().file_type, t);
                assert_eq!(stored_values(&v), want, "{name} {endian} {enc}");
                assert_eq!(v.meta().value_offset(), t.value_offset());
            }
        }
    }
    // An iso-value in the file's units maps to the stored one with the same offset.
    let (bytes, _) = typed_samples(F::I16, false);
    attached(
        &p,
        "type: int16\ndimension: 3\nsizes: 5 3 4\nendian: little\nencoding: raw",
        &bytes,
    );
    let v = nrrd::read_nrrd(&p).unwrap();
    assert_eq!(v.meta().stored_iso(-500.0), 32268.0);
    assert_eq!(v.meta().file_value(32268.0), -500.0);
    // A short file of a wide type names the file's type.
    attached(
        &p,
        "type: double\ndimension: 3\nsizes: 5 3 4\nendian: little\nencoding: raw",
        &vec![0u8; 60 * 8 - 1],
    );
    refused!(
        nrrd::read_nrrd(&p),
        VolumeError::SizeMismatch {
            voxel: F::F64,
            expected: 480,
            ..
        },
        &["f64", "479"]
    );
    // f64 beyond f32's range is refused, not made infinite.
    let mut big = vec![0u8; 60 * 8];
    big[..8].copy_from_slice(&1e300f64.to_le_bytes());
    attached(
        &p,
        "type: double\ndimension: 3\nsizes: 5 3 4\nendian: little\nencoding: raw",
        &big,
    );
    refused!(
        nrrd::read_nrrd(&p),
        VolumeError::NonFinite { index: 0, .. },
        &[]
    );
}

#[test]
fn nrrd_space_origin_and_directions_are_carried() {
    let (_dir, p) = temp_path("o.nrrd");
    attached(
        &p,
        "type: uchar\ndimension: 3\nsizes: 5 3 4\nencoding: raw\nspace: left-posterior-superior\n\
         space origin: (-10.5,20,3)\nspace directions: (0,-0.5,0) (2,0,0) (0,0,1.5)",
        &samples(val_u8),
    );
    let v = nrrd::read_nrrd(&p).unwrap();
    let m = v.meta();
    assert!(m.placed);
    assert_eq!(m.origin, [-10.5, 20.0, 3.0]);
    assert_eq!(
        m.directions,
        [[0.0, 2.0, 0.0], [-0.5, 0.0, 0.0], [0.0, 0.0, 1.5]]
    );
    assert_eq!(v.spacing(), [0.5, 2.0, 1.5]);
    assert!(!m.is_axis_aligned());
    // Voxel (1, 2, 3) is at origin + 1·d0 + 2·d1 + 3·d2.
    let w = m
        .world_to_voxel([-10.5 + 4.0, 20.0 - 0.5, 3.0 + 4.5])
        .unwrap();
    assert_eq!(w, [1.0, 2.0, 3.0]);
    // Without them: unplaced, axis-aligned at the spacing.
    attached(
        &p,
        "type: uchar\ndimension: 3\nsizes: 5 3 4\nencoding: raw\nspacings: 1 2 3",
        &samples(val_u8),
    );
    let v = nrrd::read_nrrd(&p).unwrap();
    assert!(!v.meta().placed && v.meta().is_axis_aligned());
    assert_eq!(v.meta().spacing(), [1.0, 2.0, 3.0]);
    // A bad origin is a clear error.
    attached(
        &p,
        "type: uchar\ndimension: 3\nsizes: 5 3 4\nencoding: raw\nspace origin: (1,nan,2)",
        &samples(val_u8),
    );
    bad_nrrd(&p, &["space origin", "nan"]);
}

#[test]
fn nifti_every_datatype_and_the_sform() {
    use volume::FileType as F;
    let (_dir, p) = temp_path("t.nii");
    for (t, code, bitpix) in [
        (F::I8, 256, 8),
        (F::I16, 4, 16),
        (F::U32, 768, 32),
        (F::I32, 8, 32),
        (F::F64, 64, 64),
    ] {
        let (bytes, want) = typed_samples(t, false);
        Nii::new(code, bitpix).write(&p, &bytes);
        let v = nifti::read_nifti(&p).unwrap();
        assert_eq!(v.meta().file_type, t);
        assert_eq!(stored_values(&v), want, "{t}");
    }
    // sform: its rows are the directions and the origin.
    let mut bytes = Nii::new(2, 8).bytes(&samples(val_u8));
    bytes[254..256].copy_from_slice(&1i16.to_le_bytes()); // sform_code
    let rows = [
        [0.0f32, -1.25, 0.0, 7.0],
        [0.5, 0.0, 0.0, -3.0],
        [0.0, 0.0, 2.0, 1.0],
    ];
    for (r, row) in rows.iter().enumerate() {
        for (c, v) in row.iter().enumerate() {
            let at = 280 + 16 * r + 4 * c;
            bytes[at..at + 4].copy_from_slice(&v.to_le_bytes());
        }
    }
    write_file(&p, &bytes);
    let v = nifti::read_nifti(&p).unwrap();
    let m = v.meta();
    assert!(m.placed);
    assert_eq!(m.origin, [7.0, -3.0, 1.0]);
    assert_eq!(
        m.directions,
        [[0.0, -1.25, 0.0], [0.5, 0.0, 0.0], [0.0, 0.0, 2.0]]
    );
    // qform: the identity rotation with qfac = -1 flips z.
    let mut bytes = Nii::new(2, 8).bytes(&samples(val_u8));
    bytes[252..254].copy_from_slice(&1i16.to_le_bytes()); // qform_code
    bytes[76..80].copy_from_slice(&(-1.0f32).to_le_bytes()); // pixdim[0] = qfac
    bytes[268..272].copy_from_slice(&5.0f32.to_le_bytes()); // qoffset_x
    write_file(&p, &bytes);
    let m = nifti::read_nifti(&p).unwrap().meta().clone();
    assert_eq!(m.origin, [5.0, 0.0, 0.0]);
    let s = SPACING.map(|v| v as f64);
    assert_eq!(
        m.directions,
        [[s[0], 0.0, 0.0], [0.0, s[1], 0.0], [0.0, 0.0, -s[2]]]
    );
    assert!(m.determinant() < 0.0);
}

#[test]
fn nifti_magic_is_checked_first() {
    let dir = tmp();
    for (name, bytes) in [
        (
            "text.nii",
            b"hello, I am a text file and not an image\n".to_vec(),
        ),
        ("short.nii", b"ab".to_vec()),
        ("text.nii.gz", b"plain text with a .nii.gz name".to_vec()),
        ("nohdr.nii", {
            let mut b = Nii::new(2, 8).bytes(&samples(val_u8));
            b[344..348].copy_from_slice(b"abc\0");
            b
        }),
    ] {
        let p = dir.path().join(name);
        write_file(&p, &bytes);
        bad_nifti(&p, &["not a NIfTI file", name]);
    }
    let p = dir.path().join("two.nii");
    let mut b = Nii::new(2, 8).bytes(&samples(val_u8));
    b[..4].copy_from_slice(&540i32.to_le_bytes());
    write_file(&p, &b);
    bad_nifti(&p, &["NIfTI-2"]);
}

#[test]
fn raw_layouts_skip_headers_and_convert() {
    use volume::FileType as F;
    let (_dir, p) = temp_path("v.bin");
    for t in F::ALL {
        for skip in [0usize, 3, 17] {
            let (bytes, want) = typed_samples(t, true);
            let mut file = vec![0xAB; skip];
            file.extend_from_slice(&bytes);
            write_file(&p, &file);
            let mut layout = raw::RawLayout::new(DIMS, t);
            layout.big_endian = true;
            layout.header_skip = skip as u64;
            layout.spacing = SPACING;
            let v = raw::read_raw_layout(&p, &layout).unwrap();
            assert_eq!(stored_values(&v), want, "{t} skip {skip}");
            assert_eq!(v.spacing(), SPACING);
            assert_eq!(v.meta().file_type, t);
        }
    }
    let mut layout = raw::RawLayout::new(DIMS, F::I16);
    layout.header_skip = 1 << 40;
    refused!(
        raw::read_raw_layout(&p, &layout),
        VolumeError::Format { .. },
        &["--header-skip", "v.bin"]
    );
    layout.header_skip = 1;
    refused!(
        raw::read_raw_layout(&p, &layout),
        VolumeError::SizeMismatch { voxel: F::I16, .. },
        &["i16"]
    );
}
