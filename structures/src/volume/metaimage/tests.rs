use super::*;

fn volume_u16() -> AnyVolume {
    let mut v =
        Volume::<u16>::from_fn([5, 4, 3], |i, j, k| (i * 300 + j * 70 + k * 9000) as u16).unwrap();
    v.set_spacing([0.5, 1.0, 2.5]).unwrap();
    v.into()
}

fn samples(v: &AnyVolume) -> Vec<f32> {
    crate::with_volume!(v, v => v.data().iter().map(|x| x.to_f32()).collect())
}

#[test]
fn round_trip_mha_and_mhd_for_every_stored_type() {
    let dir = tempfile::tempdir().unwrap();
    let u16v = volume_u16();
    let u8v: AnyVolume = Volume::<u8>::from_fn([3, 3, 2], |i, j, k| (i + 3 * j + 9 * k) as u8)
        .unwrap()
        .into();
    let f32v: AnyVolume =
        Volume::<f32>::from_fn([2, 3, 4], |i, j, k| i as f32 - 0.25 * (j * k) as f32)
            .unwrap()
            .into();
    for v in [u8v, u16v, f32v] {
        for name in ["v.mha", "v.mhd"] {
            let p = dir.path().join(name);
            write_metaimage(&p, &v).unwrap();
            let back = read_metaimage(&p).unwrap();
            assert_eq!(back.voxel_type(), v.voxel_type());
            assert_eq!(back.dims(), v.dims());
            assert_eq!(back.spacing(), v.spacing());
            assert_eq!(samples(&back), samples(&v));
            assert!(!back.meta().placed);
        }
    }
    assert!(dir.path().join("v.raw").exists());
}

#[test]
fn signed_and_placed_volumes_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("ct.mha");
    // Hand-written: MET_SHORT big-endian, an offset and a rotation.
    let values: Vec<i16> = (0..24).map(|i| i * 100 - 1000).collect();
    let mut bytes = b"ObjectType = Image\nNDims = 3\nDimSize = 2 3 4\nElementType = MET_SHORT\n\
        ElementSpacing = 1 2 3\nOffset = -5 6.5 7\nTransformMatrix = 0 1 0 -1 0 0 0 0 1\n\
        BinaryData = True\nBinaryDataByteOrderMSB = True\nElementDataFile = LOCAL\n"
        .to_vec();
    for v in &values {
        bytes.extend_from_slice(&v.to_be_bytes());
    }
    std::fs::write(&p, &bytes).unwrap();
    let v = read_metaimage(&p).unwrap();
    assert_eq!(v.meta().file_type, FileType::I16);
    let want: Vec<f32> = values.iter().map(|&x| x as f32 + 32768.0).collect();
    assert_eq!(samples(&v), want);
    let m = v.meta().clone();
    assert_eq!(m.origin, [-5.0, 6.5, 7.0]);
    assert_eq!(
        m.directions,
        [[0.0, -2.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 3.0]]
    );
    // Written back: still MET_SHORT, the same values and placement.
    let q = dir.path().join("back.mha");
    write_metaimage(&q, &v).unwrap();
    let text = std::fs::read(&q).unwrap();
    assert!(String::from_utf8_lossy(&text).contains("ElementType = MET_SHORT"));
    let back = read_metaimage(&q).unwrap();
    assert_eq!(samples(&back), want);
    assert_eq!(back.meta(), &m);
}

#[test]
fn compressed_and_header_size() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("z.mha");
    let data: Vec<u8> = (0..24u8).collect();
    let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::default());
    z.write_all(&data).unwrap();
    let stream = z.finish().unwrap();
    let head = "NDims = 3\nDimSize = 2 3 4\nElementType = MET_UCHAR\nCompressedData = True\n\
                CompressedDataSize = 10\nElementDataFile = LOCAL\n";
    let mut bytes = head.as_bytes().to_vec();
    bytes.extend_from_slice(&stream);
    std::fs::write(&p, &bytes).unwrap();
    assert_eq!(
        samples(&read_metaimage(&p).unwrap()),
        data.iter().map(|&x| x as f32).collect::<Vec<_>>()
    );
    // Cut or too long: errors naming the file.
    std::fs::write(&p, &bytes[..bytes.len() - 3]).unwrap();
    let e = read_metaimage(&p).unwrap_err().to_string();
    assert!(e.contains("z.mha") && e.contains("ends early"), "{e}");
    let mut long = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::default());
    long.write_all(&[0u8; 25]).unwrap();
    let mut bytes = head.as_bytes().to_vec();
    bytes.extend_from_slice(&long.finish().unwrap());
    std::fs::write(&p, &bytes).unwrap();
    let e = read_metaimage(&p).unwrap_err().to_string();
    assert!(e.contains("more than the 24 bytes"), "{e}");
    // A detached file with a header of its own, skipped by HeaderSize.
    let h = dir.path().join("d.mhd");
    std::fs::write(
        &h,
        "NDims = 3\nDimSize = 2 3 4\nElementType = MET_UCHAR\nHeaderSize = 5\nElementDataFile = d.dat\n",
    )
    .unwrap();
    let mut raw = vec![9u8; 5];
    raw.extend_from_slice(&data);
    std::fs::write(dir.path().join("d.dat"), &raw).unwrap();
    assert_eq!(samples(&read_metaimage(&h).unwrap())[23], 23.0);
    std::fs::write(dir.path().join("d.dat"), &raw[..20]).unwrap();
    let e = read_metaimage(&h).unwrap_err().to_string();
    assert!(
        e.contains("d.dat") && e.contains("d.mhd") && e.contains("needs"),
        "{e}"
    );
}

#[test]
fn bad_headers_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("b.mha");
    let ok = "NDims = 3\nDimSize = 2 3 4\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n";
    for (text, needle) in [
        ("", "not a MetaImage file"),
        ("\u{1}\u{2}binary junk\n", "not a MetaImage file"),
        ("NRRD0004\ntype: uchar\n", "not a MetaImage file"),
        ("NDims = 3\nDimSize = 2 3 4\n", "ElementDataFile"),
        ("NDims = 2\nDimSize = 2 3\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n", "only 3-D"),
        ("NDims = 3\nDimSize = 2 3 4\nElementType = MET_LONG_LONG\nElementDataFile = LOCAL\n", "MET_LONG_LONG"),
        ("NDims = 3\nDimSize = 2 1 4\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n", "at least 2"),
        ("NDims = 3\nDimSize = 99999 99999 99999\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n", "needs"),
        ("NDims = 3\nNDims = 3\nElementDataFile = LOCAL\n", "twice"),
        ("NDims = 3\nDimSize = 2 3 4\nElementType = MET_UCHAR\nElementSpacing = 1 0 1\nElementDataFile = LOCAL\n", "zero"),
        ("NDims = 3\nDimSize = 2 3 4\nElementType = MET_UCHAR\nBinaryData = False\nElementDataFile = LOCAL\n", "ASCII"),
        ("NDims = 3\nDimSize = 2 3 4\nElementType = MET_UCHAR\nTransformMatrix = 0 0 0 0 0 0 0 0 0\nElementDataFile = LOCAL\n", "singular"),
        ("NDims = 3\nDimSize = 2 3 4\nElementType = MET_UCHAR\nElementDataFile = LIST\n", "several"),
        ("NDims = 3\nDimSize = 2 3 4\nElementType = MET_UCHAR\nElementDataFile = missing.raw\n", "missing.raw"),
        (ok, "needs"),
    ] {
        std::fs::write(&p, text).unwrap();
        let e = read_metaimage(&p).unwrap_err().to_string();
        assert!(e.contains("b.mha") || e.contains("missing.raw"), "{e}");
        assert!(e.contains(needle), "{text:?}: {e}");
    }
    // A header without an end, longer than the bound.
    let endless: String = (0..10_000).map(|i| format!("Key{i} = x\n")).collect();
    std::fs::write(&p, endless).unwrap();
    let e = read_metaimage(&p).unwrap_err().to_string();
    assert!(e.contains("longer than"), "{e}");
}
