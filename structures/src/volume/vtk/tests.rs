use super::*;
use std::io::Write;

const DIMS: [usize; 3] = [3, 2, 4];

fn values() -> Vec<i16> {
    (0..24).map(|i| i * 37 - 400).collect()
}

fn stored(v: &AnyVolume) -> Vec<f64> {
    crate::with_volume!(v, v => v.data().iter().map(|x| crate::Voxel::to_f32(*x) as f64).collect())
}

fn want() -> Vec<f64> {
    values().iter().map(|&v| v as f64 + 32768.0).collect()
}

fn b64(bytes: &[u8]) -> String {
    use base64::Engine;
    base64::engine::general_purpose::STANDARD.encode(bytes)
}

fn le_data() -> Vec<u8> {
    values().iter().flat_map(|v| v.to_le_bytes()).collect()
}

fn legacy(binary: bool) -> Vec<u8> {
    let mut b = format!(
        "# vtk DataFile Version 3.0\na test\n{}\nDATASET STRUCTURED_POINTS\nDIMENSIONS 3 2 4\n\
         ORIGIN 1 -2 3.5\nSPACING 0.5 1 2\nPOINT_DATA 24\nSCALARS ct short 1\nLOOKUP_TABLE default\n",
        if binary { "BINARY" } else { "ASCII" }
    )
    .into_bytes();
    if binary {
        for v in values() {
            b.extend_from_slice(&v.to_be_bytes());
        }
        b.push(b'\n');
    } else {
        let t: Vec<String> = values().iter().map(|v| v.to_string()).collect();
        b.extend_from_slice(t.join(" ").as_bytes());
        b.extend_from_slice(b"\nSCALARS other float\nLOOKUP_TABLE default\n1 2 3\n");
    }
    b
}

#[test]
fn legacy_ascii_and_binary() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("v.vtk");
    for binary in [false, true] {
        std::fs::write(&p, legacy(binary)).unwrap();
        let v = read_vtk(&p).unwrap();
        assert_eq!(v.dims(), DIMS);
        assert_eq!(v.spacing(), [0.5, 1.0, 2.0]);
        assert_eq!(v.meta().file_type, FileType::I16);
        assert_eq!(v.meta().origin, [1.0, -2.0, 3.5]);
        assert_eq!(stored(&v), want());
    }
    // Cut anywhere: an error naming the file.
    let good = legacy(true);
    for cut in [0, 10, 30, 60, 120, good.len() - 5] {
        std::fs::write(&p, &good[..cut]).unwrap();
        let e = read_vtk(&p).unwrap_err().to_string();
        assert!(e.contains("v.vtk"), "{cut}: {e}");
    }
    for (from, to, needle) in [
        ("# vtk DataFile", "# xyz DataFile", "not a VTK file"),
        ("STRUCTURED_POINTS", "STRUCTURED_GRID", "STRUCTURED_GRID"),
        ("short 1", "long 1", "`long`"),
        ("short 1", "short 3", "components"),
        ("POINT_DATA 24", "POINT_DATA 25", "POINT_DATA"),
        ("DIMENSIONS 3 2 4", "DIMENSIONS 3 1 4", "at least 2"),
        ("SPACING 0.5 1 2", "SPACING 0 1 2", "spacing"),
        ("LOOKUP_TABLE", "COLOR_TABLE", "LOOKUP_TABLE"),
    ] {
        let text = String::from_utf8_lossy(&legacy(false)).replace(from, to);
        std::fs::write(&p, text).unwrap();
        let e = read_vtk(&p).unwrap_err().to_string();
        assert!(e.contains("v.vtk") && e.contains(needle), "{to}: {e}");
    }
}

fn vti(format: &str, payload: &str, compressor: &str, header: &str, appended: &[u8]) -> Vec<u8> {
    let mut b = format!(
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"ImageData\" version=\"1.0\" byte_order=\"LittleEndian\" \
         header_type=\"{header}\"{compressor}>\n  <ImageData WholeExtent=\"0 2 1 2 0 3\" Origin=\"10 0 0\" Spacing=\"1 2 3\">\n\
         <Piece Extent=\"0 2 1 2 0 3\">\n<PointData Scalars=\"ct\">\n\
         <DataArray type=\"Float32\" Name=\"other\" format=\"ascii\">1 2</DataArray>\n\
         <DataArray type=\"Int16\" Name=\"ct\" format=\"{format}\" offset=\"0\">{payload}</DataArray>\n\
         </PointData>\n</Piece>\n</ImageData>\n"
    )
    .into_bytes();
    if !appended.is_empty() {
        b.extend_from_slice(b"<AppendedData encoding=\"raw\">\n_");
        b.extend_from_slice(appended);
        b.extend_from_slice(b"\n</AppendedData>\n");
    }
    b.extend_from_slice(b"</VTKFile>\n");
    b
}

fn zlib(bytes: &[u8]) -> Vec<u8> {
    let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::default());
    z.write_all(bytes).unwrap();
    z.finish().unwrap()
}

#[test]
fn xml_ascii_binary_compressed_and_appended() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("v.vti");
    let data = le_data();
    let ascii: Vec<String> = values().iter().map(|v| v.to_string()).collect();
    let mut plain32 = (data.len() as u32).to_le_bytes().to_vec();
    plain32.extend_from_slice(&data);
    let mut plain64 = (data.len() as u64).to_le_bytes().to_vec();
    plain64.extend_from_slice(&data);
    // Two zlib blocks of 32 and 16 bytes.
    let (z1, z2) = (zlib(&data[..32]), zlib(&data[32..]));
    let mut zhead = Vec::new();
    for v in [2u32, 32, 16, z1.len() as u32, z2.len() as u32] {
        zhead.extend_from_slice(&v.to_le_bytes());
    }
    let zbody = [z1.clone(), z2.clone()].concat();
    let zc = " compressor=\"vtkZLibDataCompressor\"";
    let files = [
        vti("ascii", &ascii.join(" "), "", "UInt32", &[]),
        vti("binary", &b64(&plain32), "", "UInt32", &[]),
        // Header and data encoded separately, as VTK writes them.
        vti(
            "binary",
            &(b64(&plain64[..8]) + &b64(&data)),
            "",
            "UInt64",
            &[],
        ),
        vti("binary", &(b64(&zhead) + &b64(&zbody)), zc, "UInt32", &[]),
        vti("appended", "", "", "UInt32", &plain32),
        vti(
            "appended",
            "",
            zc,
            "UInt32",
            &[zhead.clone(), zbody.clone()].concat(),
        ),
    ];
    for (n, f) in files.iter().enumerate() {
        std::fs::write(&p, f).unwrap();
        let v = read_vti(&p).unwrap_or_else(|e| panic!("file {n}: {e}"));
        assert_eq!(v.dims(), DIMS, "file {n}");
        assert_eq!(v.spacing(), [1.0, 2.0, 3.0]);
        assert_eq!(stored(&v), want(), "file {n}");
        // The extent starts at j = 1: voxel (0,0,0) is one y step from Origin.
        assert_eq!(v.meta().origin, [10.0, 2.0, 0.0]);
        // Cut anywhere: an error naming the file, never a panic (a cut of closing tags
        // only leaves the same samples).
        for cut in (0..f.len()).step_by(37) {
            std::fs::write(&p, &f[..cut]).unwrap();
            match read_vti(&p) {
                Ok(v) => assert_eq!(stored(&v), want(), "file {n} cut {cut}"),
                Err(e) => assert!(e.to_string().contains("v.vti"), "file {n} cut {cut}: {e}"),
            }
        }
    }
    for (file, needle) in [
        (vti("ascii", "1 2 3", "", "UInt32", &[]), "of 24 samples"),
        (
            vti(
                "ascii",
                &ascii.join(" "),
                " compressor=\"lz4\"",
                "UInt32",
                &[],
            ),
            "lz4",
        ),
        (
            vti("binary", &b64(&plain32[..20]), "", "UInt32", &[]),
            "ends",
        ),
        (vti("binary", "!!!!", "", "UInt32", &[]), "base64"),
        (vti("appended", "", "", "UInt32", &[1, 0, 0, 0]), "need 48"),
        (b"<html>hello</html>".to_vec(), "not a VTK XML"),
    ] {
        std::fs::write(&p, &file).unwrap();
        let e = read_vti(&p).unwrap_err().to_string();
        assert!(e.contains("v.vti") && e.contains(needle), "{needle}: {e}");
    }
}
