//! The sample types files hold, and how they become the three the structures support.
//!
//! Structures hold `u8`, `u16` or `f32` samples ([`VoxelType`]). Files hold more
//! ([`FileType`]); a reader converts on load, once:
//!
//! | file type | stored as | stored value | exact? |
//! |---|---|---|---|
//! | `u8`, `u16`, `f32` | itself | `v` | yes |
//! | `i8` | `u8` | `v + 128` | yes |
//! | `i16` | `u16` | `v + 32768` | yes |
//! | `u32`, `i32` | `f32` | `v` rounded to f32 | below 2^24 in magnitude; above, to the nearest f32 (a relative error ≤ 2^-24) |
//! | `f64` | `f32` | `v` rounded to f32 | to the nearest f32; a value beyond f32's range is infinite and refused |
//!
//! The offset of `i8`/`i16` is the volume's *value offset* ([`VolumeMeta::value_offset`]):
//! `stored = file value + offset`. Iso-values given in the file's units are mapped the same way
//! ([`VolumeMeta::stored_iso`]): trilinear interpolation commutes with adding a constant (the
//! weights sum to one), so the surface `file field = c` is the surface `stored field = c +
//! offset`. In f32 an iso-value `c + offset` is exact as long as it needs at most 24 significant
//! bits: every whole number in the `i16` range, and fractions down to 2^-8 (`i16`) or 2^-15
//! (`i8`); the solver itself works in f64 on the corner values, where the shift costs nothing
//! measurable (far below the 1e-4 cell-interval tolerance of its refinement).

use std::fmt;

use super::VoxelType;

/// The sample types a volume file may hold (what a reader accepts), before conversion.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum FileType {
    U8,
    I8,
    U16,
    I16,
    U32,
    I32,
    F32,
    F64,
}

impl FileType {
    /// Every file type, in the order of the table in the module docs.
    pub const ALL: [FileType; 8] = [
        FileType::U8,
        FileType::I8,
        FileType::U16,
        FileType::I16,
        FileType::U32,
        FileType::I32,
        FileType::F32,
        FileType::F64,
    ];

    /// Bytes per sample in the file.
    pub const fn size(self) -> usize {
        match self {
            FileType::U8 | FileType::I8 => 1,
            FileType::U16 | FileType::I16 => 2,
            FileType::U32 | FileType::I32 | FileType::F32 => 4,
            FileType::F64 => 8,
        }
    }

    /// Short name (`u8`, `i8`, `u16`, `i16`, `u32`, `i32`, `f32`, `f64`).
    pub const fn name(self) -> &'static str {
        match self {
            FileType::U8 => "u8",
            FileType::I8 => "i8",
            FileType::U16 => "u16",
            FileType::I16 => "i16",
            FileType::U32 => "u32",
            FileType::I32 => "i32",
            FileType::F32 => "f32",
            FileType::F64 => "f64",
        }
    }

    /// The voxel type the samples are stored as.
    pub const fn stored(self) -> VoxelType {
        match self {
            FileType::U8 | FileType::I8 => VoxelType::U8,
            FileType::U16 | FileType::I16 => VoxelType::U16,
            FileType::U32 | FileType::I32 | FileType::F32 | FileType::F64 => VoxelType::F32,
        }
    }

    /// `stored = file value + value_offset`.
    pub const fn value_offset(self) -> f64 {
        match self {
            FileType::I8 => 128.0,
            FileType::I16 => 32768.0,
            _ => 0.0,
        }
    }

    /// The file type that is a voxel type itself.
    pub const fn of(t: VoxelType) -> FileType {
        match t {
            VoxelType::U8 => FileType::U8,
            VoxelType::U16 => FileType::U16,
            VoxelType::F32 => FileType::F32,
        }
    }

    /// Whether the samples are stored as they are in the file (no conversion).
    pub const fn is_native(self) -> bool {
        matches!(self, FileType::U8 | FileType::U16 | FileType::F32)
    }

    /// What the conversion does, for `info`.
    pub fn conversion(self) -> &'static str {
        match self {
            FileType::U8 | FileType::U16 | FileType::F32 => "none",
            FileType::I8 => "stored as u8 = value + 128 (exact)",
            FileType::I16 => "stored as u16 = value + 32768 (exact)",
            FileType::U32 | FileType::I32 => {
                "stored as f32 (exact below 2^24 in magnitude, rounded above)"
            }
            FileType::F64 => "stored as f32 (rounded to nearest)",
        }
    }
}

impl fmt::Display for FileType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for FileType {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "u8" | "uint8" => Ok(FileType::U8),
            "i8" | "int8" => Ok(FileType::I8),
            "u16" | "uint16" => Ok(FileType::U16),
            "i16" | "int16" => Ok(FileType::I16),
            "u32" | "uint32" => Ok(FileType::U32),
            "i32" | "int32" => Ok(FileType::I32),
            "f32" | "float" | "float32" => Ok(FileType::F32),
            "f64" | "double" | "float64" => Ok(FileType::F64),
            other => Err(format!(
                "unknown voxel type `{other}` (expected u8, i8, u16, i16, u32, i32, f32 or f64)"
            )),
        }
    }
}

/// Decode one sample of `t` from `bytes` (length `t.size()`) to its stored value as f64
/// (the offset applied; the caller narrows to the stored type).
#[inline]
pub(crate) fn decode_one(t: FileType, b: &[u8], le: bool) -> f64 {
    macro_rules! num {
        ($ty:ty, $n:expr) => {{
            let mut a = [0u8; $n];
            a.copy_from_slice(&b[..$n]);
            if le {
                <$ty>::from_le_bytes(a)
            } else {
                <$ty>::from_be_bytes(a)
            }
        }};
    }
    match t {
        FileType::U8 => b[0] as f64,
        FileType::I8 => b[0] as i8 as f64 + 128.0,
        FileType::U16 => num!(u16, 2) as f64,
        FileType::I16 => num!(i16, 2) as f64 + 32768.0,
        FileType::U32 => num!(u32, 4) as f64,
        FileType::I32 => num!(i32, 4) as f64,
        FileType::F32 => num!(f32, 4) as f64,
        FileType::F64 => num!(f64, 8),
    }
}

/// Where a volume sits in world space, and what its samples were in the file.
///
/// World position of voxel `(i, j, k)` is `origin + directions · (i, j, k)` (the columns of
/// `directions` are the world vectors of one step along i, j and k; their lengths are the
/// spacing). The structures and `hits` work in voxel space; `render` maps `--eye`/`--target`
/// from world space through this placement (see the README).
#[derive(Clone, Debug, PartialEq)]
pub struct VolumeMeta {
    /// The sample type the file holds.
    pub file_type: FileType,
    /// World position of voxel `(0, 0, 0)`.
    pub origin: [f64; 3],
    /// `directions[r][c]`: component `r` of the world vector of a step along axis `c`.
    pub directions: [[f64; 3]; 3],
    /// Whether the file gave an origin or orientation (else the defaults: origin 0, axes
    /// along x, y, z scaled by the spacing).
    pub placed: bool,
    /// The part of a bigger volume these samples are (data-parallel rendering, see
    /// [`crate::part`]); `None` for a whole volume. The placement above is the whole volume's.
    pub part: Option<crate::part::PartOf>,
}

impl VolumeMeta {
    /// Origin 0 and axis-aligned directions of `spacing`, for a file of type `file_type`.
    pub fn unplaced(file_type: FileType, spacing: [f32; 3]) -> VolumeMeta {
        let mut d = [[0.0; 3]; 3];
        for (a, s) in spacing.iter().enumerate() {
            d[a][a] = *s as f64;
        }
        VolumeMeta {
            file_type,
            origin: [0.0; 3],
            directions: d,
            placed: false,
            part: None,
        }
    }

    /// `stored = file value + value_offset`.
    pub fn value_offset(&self) -> f64 {
        self.file_type.value_offset()
    }

    /// An iso-value in the file's units as the stored samples see it.
    pub fn stored_iso(&self, iso: f32) -> f32 {
        (iso as f64 + self.value_offset()) as f32
    }

    /// A stored value in the file's units.
    pub fn file_value(&self, stored: f32) -> f64 {
        stored as f64 - self.value_offset()
    }

    /// Whether every axis points along +x, +y, +z respectively (a diagonal matrix with a
    /// positive diagonal).
    pub fn is_axis_aligned(&self) -> bool {
        (0..3).all(|r| (0..3).all(|c| (r == c) == (self.directions[r][c] != 0.0)))
            && (0..3).all(|a| self.directions[a][a] > 0.0)
    }

    /// The per-axis spacing the directions imply (the lengths of the columns).
    pub fn spacing(&self) -> [f64; 3] {
        let d = &self.directions;
        [0, 1, 2].map(|c| (d[0][c] * d[0][c] + d[1][c] * d[1][c] + d[2][c] * d[2][c]).sqrt())
    }

    /// The voxel-space position of world point `p` (`None` when the directions are singular).
    pub fn world_to_voxel(&self, p: [f64; 3]) -> Option<[f64; 3]> {
        let inv = invert(self.directions)?;
        let q = [0, 1, 2].map(|r| p[r] - self.origin[r]);
        Some([0, 1, 2].map(|r| inv[r][0] * q[0] + inv[r][1] * q[1] + inv[r][2] * q[2]))
    }

    /// The determinant of the directions (negative: the axes are mirrored).
    pub fn determinant(&self) -> f64 {
        det(&self.directions)
    }
}

fn det(m: &[[f64; 3]; 3]) -> f64 {
    m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
        - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
}

/// The inverse of a 3×3 matrix, `None` when it is singular or not finite.
pub(crate) fn invert(m: [[f64; 3]; 3]) -> Option<[[f64; 3]; 3]> {
    let d = det(&m);
    if !(d.is_finite() && d != 0.0) {
        return None;
    }
    let c =
        |r0: usize, c0: usize, r1: usize, c1: usize| m[r0][c0] * m[r1][c1] - m[r0][c1] * m[r1][c0];
    let adj = [
        [c(1, 1, 2, 2), -c(0, 1, 2, 2), c(0, 1, 1, 2)],
        [-c(1, 0, 2, 2), c(0, 0, 2, 2), -c(0, 0, 1, 2)],
        [c(1, 0, 2, 1), -c(0, 0, 2, 1), c(0, 0, 1, 1)],
    ];
    let inv = adj.map(|row| row.map(|v| v / d));
    inv.iter().flatten().all(|v| v.is_finite()).then_some(inv)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn voxel_types_parse_as_their_file_types_do() {
        for (name, t) in [
            ("u8", VoxelType::U8),
            ("uint8", VoxelType::U8),
            ("u16", VoxelType::U16),
            ("uint16", VoxelType::U16),
            ("f32", VoxelType::F32),
            ("float", VoxelType::F32),
            ("float32", VoxelType::F32),
        ] {
            assert_eq!(name.parse::<VoxelType>(), Ok(t), "{name}");
        }
        for name in ["i8", "int16", "u32", "double", "f64", "", "U8"] {
            assert_eq!(
                name.parse::<VoxelType>(),
                Err(format!(
                    "unknown voxel type `{name}` (expected u8, u16 or f32)"
                )),
                "{name}"
            );
        }
    }

    #[test]
    fn offsets_are_exact_for_every_i16_and_i8() {
        for v in i16::MIN..=i16::MAX {
            let stored = decode_one(FileType::I16, &v.to_le_bytes(), true);
            assert_eq!(stored, v as f64 + 32768.0);
            assert!((0.0..=65535.0).contains(&stored));
            let meta = VolumeMeta::unplaced(FileType::I16, [1.0; 3]);
            assert_eq!(meta.stored_iso(v as f32), stored as f32);
        }
        for v in i8::MIN..=i8::MAX {
            let stored = decode_one(FileType::I8, &[v as u8], true);
            assert_eq!(stored, v as f64 + 128.0);
        }
    }

    #[test]
    fn big_endian_and_wide_types_decode() {
        assert_eq!(
            decode_one(FileType::I16, &(-500i16).to_be_bytes(), false),
            32268.0
        );
        assert_eq!(
            decode_one(FileType::U32, &70000u32.to_le_bytes(), true),
            70000.0
        );
        assert_eq!(
            decode_one(FileType::I32, &(-7i32).to_be_bytes(), false),
            -7.0
        );
        assert_eq!(
            decode_one(FileType::F64, &0.25f64.to_le_bytes(), true),
            0.25
        );
    }

    #[test]
    fn world_to_voxel_inverts_a_placement() {
        let meta = VolumeMeta {
            file_type: FileType::U8,
            origin: [10.0, -5.0, 2.0],
            directions: [[0.0, -2.0, 0.0], [0.5, 0.0, 0.0], [0.0, 0.0, 3.0]],
            placed: true,
            part: None,
        };
        let v = meta
            .world_to_voxel([10.0 - 4.0, -5.0 + 1.5, 2.0 + 3.0])
            .unwrap();
        for (got, want) in v.iter().zip([3.0, 2.0, 1.0]) {
            assert!((got - want).abs() < 1e-12, "{v:?}");
        }
        assert!(!meta.is_axis_aligned());
        assert!(VolumeMeta::unplaced(FileType::U8, [1.0, 2.0, 3.0]).is_axis_aligned());
        let mut singular = meta.clone();
        singular.directions[2] = [0.0; 3];
        assert!(singular.world_to_voxel([0.0; 3]).is_none());
    }

    #[test]
    fn names_parse_back() {
        for t in FileType::ALL {
            assert_eq!(t.name().parse::<FileType>(), Ok(t));
        }
        assert!("i64".parse::<FileType>().is_err());
    }
}
