//! Bad files of every format, through one matrix (issue 8): a small valid file per format is
//! truncated at every section boundary, has header fields set out of range (with the header
//! checksum recomputed, so the field check itself answers), and has bytes flipped in every
//! region. Each must give a clear error naming the file, or (flips only) exactly the intact
//! file's hits on a fixed ray set. Volume formats (NRRD attached and detached, raw, NIfTI)
//! carry no checksums of their own: a flipped sample is a different, valid volume, so there a
//! flip must give an error or a volume that passes the readers' checks.
//!
//! The per-field checks of the volume readers are in `structures/tests/volume_io.rs`; this
//! file adds the truncation and flip matrices over them.

#[path = "../fuzz/src/lib.rs"]
#[allow(dead_code)]
mod fuzz;

use std::ops::Range;
use std::path::{Path, PathBuf};

use fuzz::Kind;
use harness::conformance::Rng;
use structures::progress::Progress;
use structures::volume::{metaimage, nifti, nrrd, raw, vtk};
use structures::{
    grid, octree, treelet, wald, Accelerator, AnyVolume, GridParams, Layout, NoStats, Octree,
    Outcome, Query, Reference, TreeletParams, Volume, VolumeError, Voxel, VoxelType,
};

/// A smooth blob with some noise, values in 0..=250 (crossed by [`fuzz::ISOS`]).
fn volume<T: Voxel>(dims: [usize; 3]) -> Volume<T> {
    let c = dims.map(|d| d as f32 * 0.5);
    let r = dims.iter().copied().max().unwrap() as f32 * 0.55;
    Volume::from_fn(dims, |i, j, k| {
        let d = ((i as f32 - c[0]).powi(2) + (j as f32 - c[1]).powi(2) + (k as f32 - c[2]).powi(2))
            .sqrt();
        let noise = ((i * 7 + j * 13 + k * 29) % 17) as f32;
        T::from_f32_saturating((240.0 * (1.0 - d / r)).clamp(0.0, 240.0) + noise * 0.5)
    })
    .unwrap()
}

/// A named byte range of a file.
#[derive(Clone)]
struct Region {
    name: String,
    at: Range<usize>,
}

fn region(name: impl Into<String>, at: Range<usize>) -> Region {
    Region {
        name: name.into(),
        at,
    }
}

/// The regions to try: the first eight (headers and tables: every format has fewer sections
/// before its repeated records) and at most 40 of the rest.
fn pick(regions: &[Region]) -> Vec<Region> {
    let head = regions.len().min(8);
    let mut out = regions[..head].to_vec();
    out.extend(some(&regions[head..], 40));
    out
}

/// Keep at most `n` of many equal records (the first two, the last, some between).
fn some<T: Clone>(v: &[T], n: usize) -> Vec<T> {
    if v.len() <= n {
        return v.to_vec();
    }
    let mut out: Vec<T> = (0..n - 1).map(|k| v[k * v.len() / n].clone()).collect();
    out.push(v[v.len() - 1].clone());
    out
}

/// A built structure file, its regions in file order and the hits of the intact file.
struct Subject {
    kind: Kind,
    dir: tempfile::TempDir,
    good: Vec<u8>,
    regions: Vec<Region>,
    intact: Vec<Outcome>,
}

impl Subject {
    fn bad_path(&self) -> PathBuf {
        self.dir.path().join(format!("bad.{}", self.kind.name()))
    }

    /// Write `bytes` as the bad file and open and trace it.
    fn try_bytes(&self, bytes: &[u8]) -> Result<Vec<Outcome>, String> {
        let p = self.bad_path();
        std::fs::write(&p, bytes).unwrap();
        fuzz::open_and_trace(self.kind, &p)
    }

    /// An error naming the bad file, or panic with `what`.
    fn error(&self, bytes: &[u8], what: &str) -> String {
        match self.try_bytes(bytes) {
            Ok(_) => panic!("{} {what}: opened and traced", self.kind.name()),
            Err(e) => {
                let name = format!("bad.{}", self.kind.name());
                assert!(
                    e.contains(&name),
                    "{what}: the error does not name the file: {e}"
                );
                e
            }
        }
    }
}

fn build(kind: Kind) -> Subject {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join(format!("good.{}", kind.name()));
    let dims = [19, 14, 11];
    let reference = |v: Volume<u8>| Reference::new(std::sync::Arc::new(v));
    let (oracle, regions) = match kind {
        Kind::Treelet => {
            let v = volume::<u8>(dims);
            let params = TreeletParams {
                height: 3,
                layout: Layout::Paper,
            };
            treelet::build(&v, params, &p, Default::default()).unwrap();
            (reference(v), treelet_regions(&p))
        }
        Kind::Wald => {
            let v = volume::<u8>(dims);
            wald::build(&v, 2, &p, &Progress::none()).unwrap();
            (reference(v), wald_regions(&p))
        }
        Kind::Grid => {
            let v = volume::<u8>([35, 19, 21]);
            let params = GridParams {
                depth: 3,
                l1: 2,
                l2: 4,
            };
            grid::build(&v, params, &p, &Progress::none()).unwrap();
            (reference(v), grid_regions(&p))
        }
        Kind::Octree => {
            let v = volume::<u8>(dims);
            Octree::write(&v, &p).unwrap();
            (reference(v), octree_regions(&p))
        }
    };
    let good = std::fs::read(&p).unwrap();
    let intact = fuzz::open_and_trace(kind, &p).unwrap();
    // The intact file is right: the oracle's hits, and enough of them to notice a change.
    let mut oracle = oracle;
    oracle.prepare(&Query::new(&fuzz::ISOS).unwrap()).unwrap();
    let rays = fuzz::rays(oracle.dims());
    for (ray, got) in rays.iter().zip(&intact) {
        assert_eq!(*got, oracle.intersect(ray, &mut NoStats), "{}", kind.name());
    }
    assert!(intact.iter().filter(|o| o.hit().is_some()).count() > rays.len() / 2);
    // Regions tile the file.
    let mut at = 0;
    for r in &regions {
        assert_eq!(
            r.at.start,
            at,
            "{}: region {} starts at {at}",
            kind.name(),
            r.name
        );
        at = r.at.end;
    }
    assert_eq!(at, good.len(), "{}: regions cover the file", kind.name());
    Subject {
        kind,
        dir,
        good,
        regions,
        intact,
    }
}

const PAGE: usize = 4096;

/// Treelet: header fields, level table, header padding and checksum; the page checksum table;
/// every page of every level (records inside pages are their own boundaries).
fn treelet_regions(p: &Path) -> Vec<Region> {
    let g = treelet::layout::read_header(p).unwrap().geometry;
    let table = 96 + 64 * g.levels.len();
    let mut r = vec![
        region("header fields", 0..96),
        region("level table", 96..table),
        region("header padding", table..PAGE - 4),
        region("header checksum", PAGE - 4..PAGE),
        region("page checksum table", PAGE..g.data_offset as usize),
    ];
    for (t, l) in g.levels.iter().enumerate() {
        let (start, end) = (l.offset as usize, (l.offset + l.bytes) as usize);
        let pages: Vec<usize> = (start..end).step_by(PAGE).collect();
        for page in pages {
            // The first record of the page and the rest (mid-record cuts fall in between).
            let split = page + (l.record as usize).min(PAGE) / 2;
            r.push(region(
                format!("level {t} page {page} first half-record"),
                page..split,
            ));
            r.push(region(
                format!("level {t} page {page} rest"),
                split..page + PAGE,
            ));
        }
    }
    r
}

/// The header of a wald, grid or octree file: its fields up to `fields`, their checksum (four
/// bytes) and padding up to `body`, where the rest of the file starts.
fn header_regions(fields: usize, body: usize) -> Vec<Region> {
    vec![
        region("header fields", 0..fields),
        region("header checksum", fields..fields + 4),
        region("header padding", fields + 4..body),
    ]
}

fn wald_regions(p: &Path) -> Vec<Region> {
    let (h, bricks, _) = wald::file::read_meta(p).unwrap();
    let nodes_end = (h.nodes_offset + h.nodes_bytes) as usize;
    let table_end = h.table_offset as usize + h.bricks as usize * wald::file::TABLE_ENTRY;
    let mut r = header_regions(136, PAGE);
    r.extend([
        region("node ranges", PAGE..nodes_end),
        region("node padding", nodes_end..h.table_offset as usize),
        region("brick table", h.table_offset as usize..table_end),
        region("brick table padding", table_end..h.bricks_offset as usize),
    ]);
    let starts: Vec<usize> = bricks
        .iter()
        .filter(|b| b.size[0] > 0)
        .map(|b| b.offset as usize)
        .chain([h.crc_offset as usize])
        .collect();
    let mut at = h.bricks_offset as usize;
    for w in starts.windows(2) {
        if w[0] > at {
            r.push(region("brick padding", at..w[0]));
        }
        r.push(region(format!("brick at {}", w[0]), w[0]..w[1]));
        at = w[1];
    }
    r.push(region(
        "page checksum table",
        h.crc_offset as usize..h.file_len as usize,
    ));
    r
}

fn grid_regions(p: &Path) -> Vec<Region> {
    let h = grid::read_header(p).unwrap();
    let macro_end = (h.macro_offset + h.macro_bytes) as usize;
    let brick = (h.crc_offset - h.bricks_offset) as usize / h.bricks as usize;
    let mut r = header_regions(120, PAGE);
    r.extend([
        region("macrocells", PAGE..macro_end),
        region("macrocell padding", macro_end..h.bricks_offset as usize),
    ]);
    for b in 0..h.bricks as usize {
        let o = h.bricks_offset as usize + b * brick;
        r.push(region(format!("brick {b}"), o..o + brick));
    }
    r.push(region(
        "brick checksum table",
        h.crc_offset as usize..h.file_len as usize,
    ));
    r
}

fn octree_regions(p: &Path) -> Vec<Region> {
    let l = octree::file::read_header(p).unwrap();
    let body = octree::file::HEADER_BYTES;
    let bricks = body + l.bricks_offset() as usize;
    let mut r = header_regions(144, body);
    for n in 0..l.nodes as usize {
        let o = body + n * l.node_bytes();
        r.push(region(format!("node {n}"), o..o + l.node_bytes()));
    }
    for b in 0..l.bricks as usize {
        let o = bricks + b * l.brick_bytes();
        r.push(region(format!("brick {b}"), o..o + l.brick_bytes()));
    }
    r
}

/// Truncated at 0 and 1 bytes, at every region boundary and one byte either side, and one
/// byte short of the whole file: the length check names the problem.
fn truncations(s: &Subject) -> usize {
    let mut cuts = vec![0, 1, s.good.len() - 1];
    for r in pick(&s.regions) {
        cuts.extend([r.at.start.saturating_sub(1), r.at.start, r.at.start + 1]);
    }
    cuts.retain(|&c| c < s.good.len());
    cuts.sort();
    cuts.dedup();
    for &cut in &cuts {
        let e = s.error(&s.good[..cut], &format!("cut at {cut}"));
        assert!(
            e.contains("shorter than") || e.contains("truncated"),
            "{} cut at {cut}: {e}",
            s.kind.name()
        );
    }
    cuts.len()
}

/// A header field set to `value` (little-endian bytes at `at`) with the header checksum
/// recomputed, and the words its error must contain.
struct Field {
    name: &'static str,
    at: usize,
    value: Vec<u8>,
    expect: &'static str,
}

fn f(name: &'static str, at: usize, value: impl AsRef<[u8]>, expect: &'static str) -> Field {
    Field {
        name,
        at,
        value: value.as_ref().to_vec(),
        expect,
    }
}

fn u64s(v: &[u64]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

const BIG: u64 = u64::MAX;

fn fields(kind: Kind) -> Vec<Field> {
    let nan = f32::NAN.to_le_bytes();
    // What the treelet file says, or what the others say.
    let treelet_or = |treelet, other| {
        if kind == Kind::Treelet {
            treelet
        } else {
            other
        }
    };
    // Treelet checks the range itself ("dims … out of range"), the others name the rule.
    let dims_checks = |at: usize| {
        let rule = |why| treelet_or("out of range", why);
        vec![
            f("dims 0", at, u64s(&[0]), rule("at least 2")),
            f("dims 1", at + 8, u64s(&[1]), rule("at least 2")),
            f("dims 2^32", at, u64s(&[1 << 32]), rule("2^32")),
            f("dims u64::MAX", at + 16, u64s(&[BIG]), rule("2^32")),
            f(
                "dims overflow",
                at,
                u64s(&[u32::MAX as u64, u32::MAX as u64, u32::MAX as u64]),
                rule("overflows"),
            ),
            // 2^62 samples: addressable, but the layout they imply is far beyond the file.
            f(
                "dims huge",
                at,
                u64s(&[(1 << 31) - 1, 1 << 15, 1 << 16]),
                treelet_or("would exceed 2^64 bytes", "inconsistent"),
            ),
            f(
                "dims large",
                at,
                u64s(&[1 << 20, 1 << 10, 1 << 10]),
                treelet_or("does not match", "inconsistent"),
            ),
            f(
                "dims past the address space",
                at,
                u64s(&[1 << 21, 1 << 21, 1 << 21]),
                "address space",
            ),
        ]
    };
    let mut v = match kind {
        Kind::Treelet => vec![
            f("voxel type", 12, [0], "unknown voxel type code 0"),
            f("voxel type", 12, [9], "unknown voxel type code 9"),
            f("layout", 13, [7], "unknown layout"),
            f("leaf size", 14, [2], "leaf size"),
            f("height 0", 15, [0], "height 0 is out of range"),
            f("height 2", 15, [2], "height 2 is out of range"),
            f("height 13", 15, [13], "height 13 is out of range"),
            f("height 4", 15, [4], "layout does not match"),
            f("spacing NaN", 40, nan, "spacing"),
            f("spacing 0", 44, 0f32.to_le_bytes(), "spacing"),
            f("spacing -1", 48, (-1f32).to_le_bytes(), "spacing"),
            f("level count", 52, 99u32.to_le_bytes(), "level count"),
            f("quantization base NaN", 56, nan, "quantization"),
            f(
                "quantization step 0",
                60,
                0f32.to_le_bytes(),
                "quantization",
            ),
            f("quantization width NaN", 64, nan, "quantization"),
            f(
                "quantization width",
                64,
                14f32.to_le_bytes(),
                "quantization",
            ),
            f(
                "CRC table checksum",
                68,
                1u32.to_le_bytes(),
                "checksum table",
            ),
            f("file length", 72, u64s(&[BIG]), "layout does not match"),
            f("data offset", 80, u64s(&[0]), "layout does not match"),
            f("data pages", 88, u64s(&[BIG]), "layout does not match"),
            f("level 0 root", 96, 5u32.to_le_bytes(), "level 0"),
            f("level 1 count", 96 + 64 + 8, u64s(&[BIG]), "level 1"),
            f("level 1 record", 96 + 64 + 32, u64s(&[BIG]), "level 1"),
            f("level 1 offset", 96 + 64 + 48, u64s(&[BIG]), "level 1"),
            f("level 1 bytes", 96 + 64 + 56, u64s(&[1 << 63]), "level 1"),
        ],
        Kind::Wald => vec![
            f(
                "voxel type",
                12,
                3u32.to_le_bytes(),
                "unknown voxel type code 3",
            ),
            f("spacing NaN", 40, nan, "spacing"),
            f("spacing inf", 44, f32::INFINITY.to_le_bytes(), "spacing"),
            f("leaf cells 0", 52, 0u32.to_le_bytes(), "leaves"),
            f("leaf cells 3", 52, 3u32.to_le_bytes(), "(levels)"),
            f("levels", 56, 99u32.to_le_bytes(), "(levels)"),
            f("brick level", 60, 63u32.to_le_bytes(), "(brick level)"),
            f("page size", 64, 8192u32.to_le_bytes(), "page size"),
            f("nodes offset", 68, u64s(&[0]), "(nodes offset)"),
            f("nodes bytes", 76, u64s(&[BIG]), "(nodes bytes)"),
            f("table offset", 84, u64s(&[BIG]), "(brick table offset)"),
            f("bricks", 92, u64s(&[BIG]), "(brick count)"),
            f("bricks offset", 100, u64s(&[BIG - 7]), "(bricks offset)"),
            f(
                "bricks bytes",
                108,
                u64s(&[BIG]),
                "(bricks bytes or checksum table offset)",
            ),
            f("file length", 116, u64s(&[BIG]), "its header says"),
            f(
                "checksum table offset",
                124,
                u64s(&[BIG]),
                "(bricks bytes or checksum table offset)",
            ),
            f(
                "checksum table checksum",
                132,
                1u32.to_le_bytes(),
                "checksum table",
            ),
        ],
        Kind::Grid => vec![
            f(
                "voxel type",
                12,
                7u32.to_le_bytes(),
                "unknown voxel type code 7",
            ),
            f("spacing NaN", 40, nan, "spacing"),
            f("depth 0", 52, 0u32.to_le_bytes(), "depth"),
            f("depth 1", 52, 1u32.to_le_bytes(), "depth"),
            f("depth 9", 52, 9u32.to_le_bytes(), "depth"),
            f("depth 2", 52, 2u32.to_le_bytes(), "(macrocell bytes)"),
            f("l1 3", 56, 3u32.to_le_bytes(), "powers of two"),
            f("l1 0", 56, 0u32.to_le_bytes(), "powers of two"),
            f("l2 32", 60, 32u32.to_le_bytes(), "powers of two"),
            f("l2 2", 60, 2u32.to_le_bytes(), "(bricks offset)"),
            f("macro offset", 64, u64s(&[0]), "(macrocell offset)"),
            f("macro bytes", 72, u64s(&[BIG]), "(macrocell bytes)"),
            f("bricks offset", 80, u64s(&[BIG]), "(bricks offset)"),
            f("bricks", 88, u64s(&[BIG]), "(brick count)"),
            f("file length", 96, u64s(&[BIG]), "its header says"),
            f("macrocell checksum", 104, 1u32.to_le_bytes(), "macrocell"),
            f(
                "brick table offset",
                108,
                u64s(&[BIG]),
                "(checksum table offset)",
            ),
            f(
                "brick table checksum",
                116,
                1u32.to_le_bytes(),
                "checksum table",
            ),
        ],
        Kind::Octree => vec![
            f(
                "voxel type",
                12,
                5u32.to_le_bytes(),
                "unknown voxel type code 5",
            ),
            f("spacing NaN", 40, nan, "spacing"),
            f("root exponent 0", 52, 0u32.to_le_bytes(), "(root exponent)"),
            f(
                "root exponent",
                52,
                u32::MAX.to_le_bytes(),
                "(root exponent)",
            ),
            f("node bytes", 56, 0u32.to_le_bytes(), "(node bytes)"),
            f("nodes", 60, u64s(&[BIG]), "(node count)"),
            f("bricks", 68, u64s(&[1 << 40]), "(brick count)"),
            f("body offset", 76, u64s(&[0]), "(body offset)"),
            f("body length", 84, u64s(&[BIG]), "(body length)"),
            f("root min NaN", 92, f64::NAN.to_le_bytes(), "root"),
            f("root max below min", 100, (-1f64).to_le_bytes(), "root"),
            f("root max +inf", 100, f64::INFINITY.to_le_bytes(), "root"),
            f(
                "root range narrower",
                100,
                100f64.to_le_bytes(),
                "parent records",
            ),
            f("root rep", 108, 77.5f64.to_le_bytes(), "representative"),
            f("body checksum", 116, 1u32.to_le_bytes(), "body checksum"),
        ],
    };
    v.extend(dims_checks(16));
    v
}

fn field_checks(s: &Subject) -> usize {
    let all = fields(s.kind);
    for fld in &all {
        let mut b = s.good.clone();
        b[fld.at..fld.at + fld.value.len()].copy_from_slice(&fld.value);
        fuzz::fix_checksums(s.kind, &mut b, false);
        let e = s.error(&b, fld.name);
        assert!(
            e.contains(fld.expect),
            "{} field {}: expected `{}` in: {e}",
            s.kind.name(),
            fld.name,
            fld.expect
        );
    }
    all.len()
}

/// Flipped bytes in every region: an error naming the file, or the intact file's hits.
/// Returns (tries, errors).
fn flips(s: &Subject, per_region: usize, seed: u64) -> (usize, usize) {
    let mut rng = Rng::new(seed);
    let (mut tries, mut errors) = (0, 0);
    for r in pick(&s.regions) {
        for _ in 0..per_region {
            let at = r.at.start + rng.below(r.at.len().max(1));
            let mut b = s.good.clone();
            b[at] ^= 1 << rng.below(8);
            tries += 1;
            match s.try_bytes(&b) {
                Ok(hits) => assert!(
                    hits == s.intact,
                    "{}: byte {at} flipped ({}) changed the hits silently",
                    s.kind.name(),
                    r.name
                ),
                Err(e) => {
                    assert!(
                        e.contains(&format!("bad.{}", s.kind.name())),
                        "{} byte {at} ({}): {e}",
                        s.kind.name(),
                        r.name
                    );
                    errors += 1;
                }
            }
        }
    }
    (tries, errors)
}

fn matrix(kind: Kind) {
    let s = build(kind);
    let cuts = truncations(&s);
    let fields = field_checks(&s);
    let (tries, errors) = flips(&s, 3, 0x5EED ^ kind as u64);
    assert!(errors > 0, "{}: no flip was noticed", kind.name());
    println!(
        "{}: {cuts} truncations, {fields} fields, {tries} flips ({errors} errors, {} identical)",
        kind.name(),
        tries - errors
    );
}

#[test]
fn treelet_bad_files() {
    matrix(Kind::Treelet);
}

#[test]
fn wald_bad_files() {
    matrix(Kind::Wald);
}

#[test]
fn grid_bad_files() {
    matrix(Kind::Grid);
}

#[test]
fn octree_bad_files() {
    matrix(Kind::Octree);
}

// ---- volume formats ----

/// Two volumes are the same: type, dims, spacing and every sample.
fn same(a: &AnyVolume, b: &AnyVolume) -> bool {
    let data = match (a, b) {
        (AnyVolume::U8(x), AnyVolume::U8(y)) => x.data() == y.data(),
        (AnyVolume::U16(x), AnyVolume::U16(y)) => x.data() == y.data(),
        (AnyVolume::F32(x), AnyVolume::F32(y)) => x.data() == y.data(),
        _ => false,
    };
    data && a.dims() == b.dims() && a.spacing() == b.spacing()
}

/// A volume a reader returned passes the readers' checks.
fn valid(v: &AnyVolume) -> bool {
    let dims_ok = v.dims().iter().all(|&d| d >= 2);
    let (lo, hi) = v.value_range_f32();
    dims_ok && lo.is_finite() && hi.is_finite() && lo <= hi
}

fn volume_error(r: Result<AnyVolume, VolumeError>, name: &str, what: &str) -> String {
    match r {
        Ok(v) => panic!("{what}: read {:?}", v.dims()),
        Err(e) => {
            let s = e.to_string();
            assert!(
                s.contains(name),
                "{what}: the error does not name {name}: {s}"
            );
            s
        }
    }
}

/// Cuts at 0, 1, every boundary ±1 and one byte short; each an error naming `name` with one
/// of `words`; and flips at random places of every region, each an error naming the file or
/// a valid volume.
fn volume_matrix(
    write: impl Fn(&[u8]) -> PathBuf,
    read: impl Fn(&Path) -> Result<AnyVolume, VolumeError>,
    good: &[u8],
    boundaries: &[usize],
    words: &[&str],
) -> (usize, usize) {
    let mut cuts = vec![0, 1, good.len() - 1];
    for &b in boundaries {
        cuts.extend([b.saturating_sub(1), b, b + 1]);
    }
    cuts.retain(|&c| c < good.len());
    cuts.sort();
    cuts.dedup();
    let intact = read(&write(good)).expect("the intact file reads");
    for &cut in &cuts {
        let p = write(&good[..cut]);
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        let r = read(&p);
        if r.as_ref().is_ok_and(|v| same(v, &intact)) {
            // Only the text after the last field was cut (a detached header's last newline).
            continue;
        }
        let e = volume_error(r, &name, &format!("{name} cut at {cut}"));
        assert!(
            words.iter().any(|w| e.contains(w)),
            "{name} cut at {cut}: {e}"
        );
    }
    let mut rng = Rng::new(0xF11F);
    let mut edges = vec![0];
    edges.extend_from_slice(boundaries);
    edges.push(good.len());
    let mut flips = 0;
    for w in edges.windows(2).filter(|w| w[1] > w[0]) {
        for _ in 0..12 {
            let at = w[0] + rng.below(w[1] - w[0]);
            let mut b = good.to_vec();
            b[at] ^= 1 << rng.below(8);
            let p = write(&b);
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            match read(&p) {
                Ok(v) => assert!(valid(&v), "{name} byte {at} flipped: an invalid volume"),
                Err(e) => assert!(e.to_string().contains(&name), "{name} byte {at}: {e}"),
            }
            flips += 1;
        }
    }
    (cuts.len(), flips)
}

fn gzip(bytes: &[u8]) -> Vec<u8> {
    use std::io::Write;
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    e.write_all(bytes).unwrap();
    e.finish().unwrap()
}

#[test]
fn nrrd_bad_files() {
    let dir = tempfile::tempdir().unwrap();
    let dims = [9, 7, 5];
    let v = volume::<f32>(dims);
    let short = [
        "shorter",
        "truncated",
        "ends early",
        "needs",
        "NRRD",
        "empty",
    ];
    // Attached, raw encoding: header lines, the blank line, the samples.
    let header = nrrd::header_text(VoxelType::F32, dims, [1.0, 1.0, 2.0], None);
    let mut good = header.clone().into_bytes();
    good.push(b'\n');
    let data_at = good.len();
    good.extend_from_slice(&fuzz::le_bytes(&v));
    let mut lines: Vec<usize> = header.match_indices('\n').map(|(i, _)| i + 1).collect();
    lines.push(data_at);
    lines.extend([data_at + 4, data_at + 4 * 9, data_at + 4 * 63]);
    let p = dir.path().join("bad.nrrd");
    let write = |b: &[u8]| {
        std::fs::write(&p, b).unwrap();
        p.clone()
    };
    let (c1, f1) = volume_matrix(write, nrrd::read_nrrd, &good, &lines, &short);
    // Attached, gzip: a cut or flipped stream is refused (the gzip CRC covers the samples).
    let mut gz = header
        .replace("encoding: raw", "encoding: gzip")
        .into_bytes();
    gz.push(b'\n');
    let gz_at = gz.len();
    let stream = gzip(&fuzz::le_bytes(&v));
    gz.extend_from_slice(&stream);
    let b = [gz_at, gz_at + 10, gz_at + stream.len() / 2, gz.len() - 8];
    let (c2, f2) = volume_matrix(write, nrrd::read_nrrd, &gz, &b, &short);
    // A flipped byte in the compressed samples is always an error.
    let mut rng = Rng::new(7);
    for _ in 0..24 {
        let at = gz_at + 10 + rng.below(stream.len() - 18);
        let mut c = gz.clone();
        c[at] ^= 1 << rng.below(8);
        std::fs::write(&p, &c).unwrap();
        volume_error(nrrd::read_nrrd(&p), "bad.nrrd", &format!("gzip byte {at}"));
    }
    // Detached: the .nhdr cut anywhere, and the data file cut anywhere.
    let h = nrrd::header_text(VoxelType::F32, dims, [1.0; 3], Some("bad.raw"));
    let nhdr = dir.path().join("bad.nhdr");
    let raw_p = dir.path().join("bad.raw");
    std::fs::write(&raw_p, fuzz::le_bytes(&v)).unwrap();
    let hl: Vec<usize> = h.match_indices('\n').map(|(i, _)| i + 1).collect();
    let write_h = |b: &[u8]| {
        std::fs::write(&nhdr, b).unwrap();
        nhdr.clone()
    };
    let (c3, f3) = volume_matrix(write_h, nrrd::read_nrrd, h.as_bytes(), &hl, &short);
    std::fs::write(&nhdr, &h).unwrap();
    let data = fuzz::le_bytes(&v);
    for cut in [0, 1, 4, 4 * 9, data.len() / 2, data.len() - 1] {
        std::fs::write(&raw_p, &data[..cut]).unwrap();
        let e = volume_error(
            nrrd::read_nrrd(&nhdr),
            "bad.raw",
            &format!("data cut {cut}"),
        );
        assert!(e.contains("needs"), "{e}");
    }
    println!(
        "nrrd: {} truncations, {} flips",
        c1 + c2 + c3 + 6,
        f1 + f2 + f3 + 24
    );
}

#[test]
fn raw_bad_files() {
    let dir = tempfile::tempdir().unwrap();
    let dims = [9, 7, 5];
    let p = dir.path().join("bad.raw");
    for voxel in VoxelType::ALL {
        let good = match voxel {
            VoxelType::U8 => fuzz::le_bytes(&volume::<u8>(dims)),
            VoxelType::U16 => fuzz::le_bytes(&volume::<u16>(dims)),
            VoxelType::F32 => fuzz::le_bytes(&volume::<f32>(dims)),
        };
        let s = voxel.size();
        let rows = [s, s * 9, s * 63, good.len() / 2];
        let write = |b: &[u8]| {
            std::fs::write(&p, b).unwrap();
            p.clone()
        };
        let read = |q: &Path| raw::read_raw(q, dims, voxel, voxel == VoxelType::U16);
        volume_matrix(write, read, &good, &rows, &["needs"]);
        // Dims that do not match the file, or are out of range.
        std::fs::write(&p, &good).unwrap();
        for (d, why) in [
            ([9, 7, 6], "needs"),
            ([0, 7, 5], "at least 2"),
            ([9, 1, 5], "at least 2"),
            ([usize::MAX, 2, 2], "2^32"),
            ([1 << 21, 1 << 21, 1 << 21], "address space|overflows"),
        ] {
            let e = match raw::read_raw(&p, d, voxel, false) {
                Ok(_) => panic!("{d:?} read"),
                Err(e) => e.to_string(),
            };
            assert!(why.split('|').any(|w| e.contains(w)), "{d:?}: {e}");
            assert!(e.contains("bad.raw"), "{e}");
        }
    }
}

#[test]
fn nifti_bad_files() {
    let dir = tempfile::tempdir().unwrap();
    let dims = [9, 7, 5];
    let good = fuzz::nifti_file(
        dims,
        [1.0; 3],
        512,
        16,
        &fuzz::le_bytes(&volume::<u16>(dims)),
    );
    let p = dir.path().join("bad.nii");
    let write = |b: &[u8]| {
        std::fs::write(&p, b).unwrap();
        p.clone()
    };
    // Header fields (dim at 40, datatype 70, pixdim 76, vox_offset 108, scaling 112, magic
    // 344), the extension bytes, the samples.
    let b = [40, 56, 70, 76, 108, 112, 120, 344, 348, 352, 354, 352 + 18];
    let words = ["needs", "NIfTI", "header", "magic", "end", "fill"];
    volume_matrix(write, nifti::read_nifti, &good, &b, &words);
    // Compressed: cut anywhere, and any flip inside the deflate stream, is an error.
    let gz = gzip(&good);
    let q = dir.path().join("bad.nii.gz");
    let write_gz = |b: &[u8]| {
        std::fs::write(&q, b).unwrap();
        q.clone()
    };
    let gb = [10, 20, gz.len() / 2, gz.len() - 8, gz.len() - 4];
    volume_matrix(write_gz, nifti::read_nifti, &gz, &gb, &words);
}

/// The line starts of a text header (where each line begins), up to `end`.
fn line_starts(bytes: &[u8], end: usize) -> Vec<usize> {
    let mut v: Vec<usize> = bytes[..end]
        .iter()
        .enumerate()
        .filter(|(_, &b)| b == b'\n')
        .map(|(i, _)| i + 1)
        .collect();
    v.push(end);
    v
}

#[test]
fn metaimage_bad_files() {
    let dir = tempfile::tempdir().unwrap();
    let dims = [9, 7, 5];
    let words = ["needs", "MetaImage", "ends early", "truncated"];
    let p = dir.path().join("bad.mha");
    let write = |b: &[u8]| {
        std::fs::write(&p, b).unwrap();
        p.clone()
    };
    for v in [
        AnyVolume::from(volume::<u8>(dims)),
        volume::<u16>(dims).into(),
        volume::<f32>(dims).into(),
    ] {
        metaimage::write_metaimage(&p, &v).unwrap();
        let good = std::fs::read(&p).unwrap();
        let text_end = good
            .windows(24)
            .position(|w| w == b"ElementDataFile = LOCAL\n")
            .unwrap()
            + 24;
        let mut b = line_starts(&good, text_end);
        b.extend([text_end + 4, text_end + 4 * 9, good.len() / 2]);
        volume_matrix(write, metaimage::read_metaimage, &good, &b, &words);
    }
    // Compressed: every cut, and flips of the stream, are errors or valid volumes.
    let data = fuzz::le_bytes(&volume::<u16>(dims));
    let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::default());
    std::io::Write::write_all(&mut z, &data).unwrap();
    let stream = z.finish().unwrap();
    let mut good = b"ObjectType = Image\nNDims = 3\nDimSize = 9 7 5\nElementType = MET_SHORT\n\
        CompressedData = True\nElementDataFile = LOCAL\n"
        .to_vec();
    let at = good.len();
    good.extend_from_slice(&stream);
    let mut b = line_starts(&good, at);
    b.extend([at + 2, at + stream.len() / 2, good.len() - 4]);
    volume_matrix(write, metaimage::read_metaimage, &good, &b, &words);
}

#[test]
fn vtk_bad_files() {
    let dir = tempfile::tempdir().unwrap();
    let v = volume::<f32>([9, 7, 5]);
    let words = ["needs", "VTK", "ends early", "truncated", "samples"];
    let p = dir.path().join("bad.vtk");
    let write = |b: &[u8]| {
        std::fs::write(&p, b).unwrap();
        p.clone()
    };
    for binary in [false, true] {
        let mut good = format!(
            "# vtk DataFile Version 3.0\nbad files\n{}\nDATASET STRUCTURED_POINTS\n\
             DIMENSIONS 9 7 5\nSPACING 1 1 2\nORIGIN 0 0 0\nPOINT_DATA 315\nSCALARS v float\n\
             LOOKUP_TABLE default\n",
            if binary { "BINARY" } else { "ASCII" }
        )
        .into_bytes();
        let at = good.len();
        if binary {
            good.extend(v.data().iter().flat_map(|x| x.to_be_bytes()));
        } else {
            let t: Vec<String> = v.data().iter().map(|x| x.to_string()).collect();
            good.extend_from_slice(t.join(" ").as_bytes());
            // (A cut of the last digit alone would be a valid volume of other samples.)
            good.push(b'\n');
        }
        let mut b = line_starts(&good, at);
        b.extend([at + 4, at + 40, good.len() / 2]);
        volume_matrix(write, vtk::read_vtk, &good, &b, &words);
    }
}

#[test]
fn vti_bad_files() {
    let dir = tempfile::tempdir().unwrap();
    let v = volume::<u16>([9, 7, 5]);
    let data = fuzz::le_bytes(&v);
    let words = ["needs", "VTK", "ends", "truncated", "samples", "not"];
    let p = dir.path().join("bad.vti");
    let write = |b: &[u8]| {
        std::fs::write(&p, b).unwrap();
        p.clone()
    };
    let head = |format: &str| {
        format!(
            "<?xml version=\"1.0\"?>\n<VTKFile type=\"ImageData\" byte_order=\"LittleEndian\" \
             header_type=\"UInt32\">\n<ImageData WholeExtent=\"0 8 0 6 0 4\" Origin=\"0 0 0\" \
             Spacing=\"1 1 2\">\n<Piece Extent=\"0 8 0 6 0 4\">\n<PointData>\n\
             <DataArray type=\"UInt16\" Name=\"v\" format=\"{format}\" offset=\"0\">"
        )
    };
    // ascii inline.
    let t: Vec<String> = v.data().iter().map(|x| x.to_string()).collect();
    let mut good = head("ascii").into_bytes();
    let at = good.len();
    good.extend_from_slice(t.join(" ").as_bytes());
    good.push(b'\n');
    let end = good.len();
    good.extend_from_slice(b"</DataArray>\n</PointData>\n</Piece>\n</ImageData>\n</VTKFile>\n");
    let mut b = line_starts(&good, at);
    b.extend([at + 3, (at + end) / 2, end]);
    volume_matrix(write, vtk::read_vti, &good, &b, &words);
    // Appended raw.
    let mut good = head("appended").into_bytes();
    good.extend_from_slice(
        b"</DataArray>\n</PointData>\n</Piece>\n</ImageData>\n<AppendedData encoding=\"raw\">\n_",
    );
    let at = good.len();
    good.extend_from_slice(&(data.len() as u32).to_le_bytes());
    good.extend_from_slice(&data);
    good.extend_from_slice(b"\n</AppendedData>\n</VTKFile>\n");
    let mut b = line_starts(&good, at);
    b.extend([at + 4, at + 40, at + 4 + data.len()]);
    volume_matrix(write, vtk::read_vti, &good, &b, &words);
}
