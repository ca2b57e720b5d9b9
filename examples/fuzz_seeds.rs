//! Write the seed corpora of the fuzz targets: small valid files of every format, each behind
//! the control byte its target reads (see `fuzz/src/lib.rs`), into `fuzz/corpus/<target>/`.
//!
//! `cargo run --example fuzz_seeds` (from the repository's root). The files are committed; run
//! this again after a format change.

#[path = "../fuzz/src/lib.rs"]
#[allow(dead_code)]
mod fuzz;

use std::io::Write;
use std::path::{Path, PathBuf};

use structures::progress::Progress;
use structures::volume::nrrd;
use structures::{
    grid, treelet, wald, AnyVolume, GridParams, Layout, Octree, TreeletParams, Volume, Voxel,
    VoxelType,
};

/// A smooth field with values in 0..=250 (a blob around a point off the centre).
fn volume<T: Voxel>(dims: [usize; 3]) -> Volume<T> {
    let c = [
        dims[0] as f32 * 0.45,
        dims[1] as f32 * 0.55,
        dims[2] as f32 * 0.5,
    ];
    let r = dims.iter().copied().max().unwrap_or(2) as f32 * 0.6;
    Volume::from_fn(dims, |i, j, k| {
        let d = ((i as f32 - c[0]).powi(2) + (j as f32 - c[1]).powi(2) + (k as f32 - c[2]).powi(2))
            .sqrt();
        T::from_f32_saturating((250.0 * (1.0 - d / r)).clamp(0.0, 250.0))
    })
    .expect("seed volume")
}

fn gzip(bytes: &[u8]) -> Vec<u8> {
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    e.write_all(bytes).expect("gzip");
    e.finish().expect("gzip")
}

struct Seeds {
    root: PathBuf,
}

impl Seeds {
    fn put(&self, target: &str, name: &str, control: Option<u8>, bytes: &[u8]) {
        let dir = self.root.join(target);
        std::fs::create_dir_all(&dir).expect("corpus folder");
        let mut data = Vec::with_capacity(bytes.len() + 1);
        data.extend(control);
        data.extend_from_slice(bytes);
        std::fs::write(dir.join(name), &data).expect("seed");
        println!("{target}/{name}: {} bytes", data.len());
    }
    /// A structure file written by `write` into a temporary file (what it reports is dropped;
    /// an error stops the run), seeded with control bytes 0 (as is) and 3 (checksums
    /// recomputed: the same file, but the mutations reach the fields).
    fn structure<R, E: std::fmt::Debug>(
        &self,
        target: &str,
        name: &str,
        write: impl FnOnce(&Path) -> Result<R, E>,
    ) {
        let dir = tempfile::tempdir().expect("tempdir");
        let p = dir.path().join(name);
        write(&p).expect(target);
        let bytes = std::fs::read(&p).expect("read back");
        self.put(target, &format!("{name}.0"), Some(0), &bytes);
        self.put(target, &format!("{name}.3"), Some(3), &bytes);
    }
}

fn zlib(bytes: &[u8]) -> Vec<u8> {
    let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::default());
    z.write_all(bytes).expect("zlib");
    z.finish().expect("zlib")
}

fn base64(bytes: &[u8]) -> String {
    use base64::Engine;
    base64::engine::general_purpose::STANDARD.encode(bytes)
}

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/corpus");
    let s = Seeds { root };
    let dims = [6, 5, 4];

    // NRRD: attached (u8; u16 big-endian; f32; gzip), detached raw and detached gzip.
    let v8 = volume::<u8>(dims);
    let v16 = volume::<u16>(dims);
    let v32 = volume::<f32>(dims);
    let attached = |voxel, data: &[u8], extra: &str| {
        let mut h = nrrd::header_text(voxel, dims, [1.0, 1.0, 2.0], None).into_bytes();
        h.extend_from_slice(extra.as_bytes());
        h.push(b'\n');
        h.extend_from_slice(data);
        h
    };
    s.put(
        "nrrd",
        "u8.nrrd",
        Some(0),
        &attached(VoxelType::U8, &fuzz::le_bytes(&v8), ""),
    );
    let be: Vec<u8> = v16.data().iter().flat_map(|v| v.to_be_bytes()).collect();
    let text = String::from_utf8(attached(VoxelType::U16, &[], "")).expect("text");
    let mut h = text
        .replace("endian: little", "endian: big")
        .replace(
            "spacings: 1 1 2",
            "space directions: (1,0,0) (0,2,0) none\nspacings: nan 1 1",
        )
        .into_bytes();
    h.extend_from_slice(&be);
    s.put("nrrd", "u16be.nrrd", Some(0), &h);
    s.put(
        "nrrd",
        "f32.nrrd",
        Some(0),
        &attached(VoxelType::F32, &fuzz::le_bytes(&v32), ""),
    );
    let text = String::from_utf8(attached(VoxelType::U8, &[], "")).expect("text");
    let mut h = text.replace("encoding: raw", "encoding: gzip").into_bytes();
    h.extend_from_slice(&gzip(&fuzz::le_bytes(&v8)));
    s.put("nrrd", "gzip.nrrd", Some(0), &h);
    let mut h = nrrd::header_text(VoxelType::U16, dims, [1.0; 3], Some("v.raw")).into_bytes();
    h.extend_from_slice(b"byte skip: 2\nline skip: 0\n\n\0\0\0");
    h.extend_from_slice(&fuzz::le_bytes(&v16));
    s.put("nrrd", "detached.nhdr", Some(1), &h);
    let text = nrrd::header_text(VoxelType::U8, dims, [1.0; 3], Some("v.raw.gz"));
    let mut h = text.replace("encoding: raw", "encoding: gz").into_bytes();
    h.push(0);
    h.extend_from_slice(&gzip(&fuzz::le_bytes(&v8)));
    s.put("nrrd", "detached-gz.nhdr", Some(3), &h);

    // NIfTI: u8 and f32 .nii, u16 .nii.gz.
    s.put(
        "nifti",
        "u8.nii",
        Some(0),
        &fuzz::nifti_file(dims, [1.0, 1.5, 2.0], 2, 8, &fuzz::le_bytes(&v8)),
    );
    s.put(
        "nifti",
        "f32.nii",
        Some(0),
        &fuzz::nifti_file(dims, [1.0, 1.5, 2.0], 16, 32, &fuzz::le_bytes(&v32)),
    );
    let nii = fuzz::nifti_file(dims, [1.0, 1.5, 2.0], 512, 16, &fuzz::le_bytes(&v16));
    s.put("nifti", "u16.nii.gz", Some(1), &gzip(&nii));

    // Raw: dims, type (bit 7: big-endian), samples.
    let mut r = vec![6, 5, 4, 0];
    r.extend_from_slice(&fuzz::le_bytes(&v8));
    s.put("raw", "u8.raw", None, &r);
    let mut r = vec![6, 5, 4, 0x81];
    r.extend_from_slice(&be);
    s.put("raw", "u16be.raw", None, &r);
    let mut r = vec![6, 5, 4, 2];
    r.extend_from_slice(&fuzz::le_bytes(&v32));
    s.put("raw", "f32.raw", None, &r);

    // MetaImage: .mha u8 and u16 (written by the writer), an i16 big-endian zlib-compressed
    // .mha with a placement, and a detached .mhd.
    let tmp = tempfile::tempdir().expect("temporary folder");
    let mha = |v: AnyVolume, name: &str| {
        let p = tmp.path().join(name);
        structures::volume::metaimage::write_metaimage(&p, &v).expect("write");
        std::fs::read(&p).expect("read back")
    };
    s.put(
        "metaimage",
        "u8.mha",
        Some(0),
        &mha(v8.clone().into(), "u8.mha"),
    );
    s.put(
        "metaimage",
        "f32.mha",
        Some(0),
        &mha(v32.clone().into(), "f32.mha"),
    );
    let signed: Vec<u8> = v16
        .data()
        .iter()
        .flat_map(|v| (*v as i16 - 100).to_be_bytes())
        .collect();
    let mut m = format!(
        "ObjectType = Image\nNDims = 3\nDimSize = {} {} {}\nElementType = MET_SHORT\n\
         ElementSpacing = 1 1.5 2\nOffset = -3 4 5\nTransformMatrix = 0 1 0 1 0 0 0 0 1\n\
         BinaryData = True\nBinaryDataByteOrderMSB = True\nCompressedData = True\n\
         ElementDataFile = LOCAL\n",
        dims[0], dims[1], dims[2]
    )
    .into_bytes();
    m.extend_from_slice(&zlib(&signed));
    s.put("metaimage", "i16-zlib.mha", Some(0), &m);
    let mut m = format!(
        "NDims = 3\nDimSize = {} {} {}\nElementType = MET_USHORT\nHeaderSize = 3\n\
         ElementDataFile = v.raw\n",
        dims[0], dims[1], dims[2]
    )
    .into_bytes();
    m.extend_from_slice(&[0, 1, 2, 3]);
    m.extend_from_slice(&fuzz::le_bytes(&v16));
    s.put("metaimage", "detached.mhd", Some(1), &m);

    // Legacy VTK: ASCII u8, BINARY (big-endian) f32.
    let n = dims[0] * dims[1] * dims[2];
    let legacy = |mode: &str, ty: &str| {
        format!(
            "# vtk DataFile Version 3.0\nseed\n{mode}\nDATASET STRUCTURED_POINTS\n\
             DIMENSIONS {} {} {}\nSPACING 1 1.5 2\nORIGIN 0 0 0\nPOINT_DATA {n}\n\
             SCALARS v {ty} 1\nLOOKUP_TABLE default\n",
            dims[0], dims[1], dims[2]
        )
    };
    let ascii: Vec<String> = v8.data().iter().map(|v| v.to_string()).collect();
    let t = legacy("ASCII", "unsigned_char") + &ascii.join(" ") + "\n";
    s.put("vtk", "u8-ascii.vtk", None, t.as_bytes());
    let mut b = legacy("BINARY", "float").into_bytes();
    b.extend(v32.data().iter().flat_map(|v| v.to_be_bytes()));
    b.push(b'\n');
    s.put("vtk", "f32-binary.vtk", None, &b);

    // VTK XML: ascii u8, appended raw u16 (UInt32 header), inline zlib f32.
    let vti = |ty: &str, format: &str, inline: &str, compressor: &str| {
        format!(
            "<?xml version=\"1.0\"?>\n<VTKFile type=\"ImageData\" version=\"1.0\" \
             byte_order=\"LittleEndian\" header_type=\"UInt32\"{compressor}>\n\
             <ImageData WholeExtent=\"0 {} 0 {} 0 {}\" Origin=\"0 0 0\" Spacing=\"1 1.5 2\">\n\
             <Piece Extent=\"0 {} 0 {} 0 {}\">\n<PointData Scalars=\"v\">\n\
             <DataArray type=\"{ty}\" Name=\"v\" format=\"{format}\" offset=\"0\">{inline}</DataArray>\n\
             </PointData>\n</Piece>\n</ImageData>\n",
            dims[0] - 1, dims[1] - 1, dims[2] - 1, dims[0] - 1, dims[1] - 1, dims[2] - 1
        )
    };
    let t = vti("UInt8", "ascii", &ascii.join(" "), "") + "</VTKFile>\n";
    s.put("vti", "u8-ascii.vti", None, t.as_bytes());
    let mut b = vti("UInt16", "appended", "", "").into_bytes();
    b.extend_from_slice(b"<AppendedData encoding=\"raw\">\n_");
    let d16 = fuzz::le_bytes(&v16);
    b.extend_from_slice(&(d16.len() as u32).to_le_bytes());
    b.extend_from_slice(&d16);
    b.extend_from_slice(b"\n</AppendedData>\n</VTKFile>\n");
    s.put("vti", "u16-appended.vti", None, &b);
    let d32 = fuzz::le_bytes(&v32);
    let z = zlib(&d32);
    let mut head = Vec::new();
    for v in [1u32, d32.len() as u32, 0, z.len() as u32] {
        head.extend_from_slice(&v.to_le_bytes());
    }
    let inline = base64(&head) + &base64(&z);
    let t = vti(
        "Float32",
        "binary",
        &inline,
        " compressor=\"vtkZLibDataCompressor\"",
    ) + "</VTKFile>\n";
    s.put("vti", "f32-zlib.vti", None, t.as_bytes());

    // Structure files.
    let tdims = [7, 6, 5];
    let tp = |layout| TreeletParams { height: 3, layout };
    let (paper, compact) = (tp(Layout::Paper), tp(Layout::Compact));
    s.structure("treelet", "u8-paper.treelet", |p| {
        treelet::build(&volume::<u8>([6, 5, 3]), paper, p, Default::default())
    });
    s.structure("treelet", "u16-compact.treelet", |p| {
        treelet::build(&volume::<u16>(tdims), compact, p, Default::default())
    });
    s.structure("treelet", "f32-paper.treelet", |p| {
        treelet::build(&volume::<f32>([5, 4, 3]), paper, p, Default::default())
    });
    s.structure("wald", "u8.wald", |p| {
        wald::build(&volume::<u8>(tdims), 2, p, &Progress::none())
    });
    s.structure("wald", "f32.wald", |p| {
        wald::build(&volume::<f32>([5, 4, 3]), 1, p, &Progress::none())
    });
    let gp = GridParams {
        depth: 2,
        l1: 2,
        l2: 2,
    };
    s.structure("grid", "u8.grid", |p| {
        grid::build(&volume::<u8>(tdims), gp, p, &Progress::none())
    });
    s.structure("grid", "f32.grid", |p| {
        grid::build(
            &volume::<f32>([5, 4, 3]),
            GridParams { depth: 3, ..gp },
            p,
            &Progress::none(),
        )
    });
    s.structure("octree", "u8.octree", |p| {
        Octree::write(&volume::<u8>(tdims), p)
    });
    s.structure("octree", "f32.octree", |p| {
        Octree::write(&volume::<f32>([5, 4, 3]), p)
    });
}
