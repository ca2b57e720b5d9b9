//! The voxel types a volume can hold: u8, u16, f32.

use std::fmt;

/// The scalar types a volume can hold.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum VoxelType {
    U8,
    U16,
    F32,
}

impl VoxelType {
    /// Bytes per sample.
    pub const fn size(self) -> usize {
        match self {
            VoxelType::U8 => 1,
            VoxelType::U16 => 2,
            VoxelType::F32 => 4,
        }
    }

    /// The short name used on the command line and in results (`u8`, `u16`, `f32`).
    pub const fn name(self) -> &'static str {
        match self {
            VoxelType::U8 => "u8",
            VoxelType::U16 => "u16",
            VoxelType::F32 => "f32",
        }
    }

    /// All voxel types, in the order used by tests and tables.
    pub const ALL: [VoxelType; 3] = [VoxelType::U8, VoxelType::U16, VoxelType::F32];
}

impl fmt::Display for VoxelType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for VoxelType {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "u8" | "uint8" => Ok(VoxelType::U8),
            "u16" | "uint16" => Ok(VoxelType::U16),
            "f32" | "float" | "float32" => Ok(VoxelType::F32),
            other => Err(format!(
                "unknown voxel type `{other}` (expected u8, u16 or f32)"
            )),
        }
    }
}

mod sealed {
    pub trait Sealed {}
    impl Sealed for u8 {}
    impl Sealed for u16 {}
    impl Sealed for f32 {}
}

/// A voxel type: `u8`, `u16` or `f32`. Structures are generic over it, so min/max per node are
/// stored in the voxel type and the hot loops are monomorphised.
pub trait Voxel:
    sealed::Sealed
    + bytemuck::Pod
    + Copy
    + Default
    + PartialOrd
    + Send
    + Sync
    + fmt::Debug
    + fmt::Display
    + 'static
{
    /// The run-time tag of this type.
    const TYPE: VoxelType;
    /// The smallest value of the type (`0` for integers, `-inf` is never stored for f32).
    const MIN: Self;
    /// The largest value of the type.
    const MAX: Self;
    /// The value as `f32`; exact for `u8` and `u16`.
    fn to_f32(self) -> f32;
    /// The nearest value of the type, clamped to its range (NaN maps to 0). Used by generators.
    fn from_f32_saturating(v: f32) -> Self;
    /// Decode from little-endian (`le == true`) or big-endian bytes of length `TYPE.size()`.
    fn from_bytes(bytes: &[u8], le: bool) -> Self;
    /// Encode as little-endian bytes into `out` (length `TYPE.size()`).
    fn write_le(self, out: &mut [u8]);
    /// The smaller of two values (for f32, NaN is never present: volumes are validated).
    #[inline]
    fn min_v(self, other: Self) -> Self {
        if other < self {
            other
        } else {
            self
        }
    }
    /// The larger of two values.
    #[inline]
    fn max_v(self, other: Self) -> Self {
        if other > self {
            other
        } else {
            self
        }
    }
}

impl Voxel for u8 {
    const TYPE: VoxelType = VoxelType::U8;
    const MIN: Self = 0;
    const MAX: Self = u8::MAX;
    #[inline]
    fn to_f32(self) -> f32 {
        self as f32
    }
    #[inline]
    fn from_f32_saturating(v: f32) -> Self {
        v.round().clamp(0.0, 255.0) as u8
    }
    #[inline]
    fn from_bytes(bytes: &[u8], _le: bool) -> Self {
        bytes[0]
    }
    #[inline]
    fn write_le(self, out: &mut [u8]) {
        out[0] = self;
    }
}

impl Voxel for u16 {
    const TYPE: VoxelType = VoxelType::U16;
    const MIN: Self = 0;
    const MAX: Self = u16::MAX;
    #[inline]
    fn to_f32(self) -> f32 {
        self as f32
    }
    #[inline]
    fn from_f32_saturating(v: f32) -> Self {
        v.round().clamp(0.0, 65535.0) as u16
    }
    #[inline]
    fn from_bytes(bytes: &[u8], le: bool) -> Self {
        let b = [bytes[0], bytes[1]];
        if le {
            u16::from_le_bytes(b)
        } else {
            u16::from_be_bytes(b)
        }
    }
    #[inline]
    fn write_le(self, out: &mut [u8]) {
        out.copy_from_slice(&self.to_le_bytes());
    }
}

impl Voxel for f32 {
    const TYPE: VoxelType = VoxelType::F32;
    const MIN: Self = f32::MIN;
    const MAX: Self = f32::MAX;
    #[inline]
    fn to_f32(self) -> f32 {
        self
    }
    #[inline]
    fn from_f32_saturating(v: f32) -> Self {
        if v.is_nan() {
            0.0
        } else {
            v.clamp(f32::MIN, f32::MAX)
        }
    }
    #[inline]
    fn from_bytes(bytes: &[u8], le: bool) -> Self {
        let b = [bytes[0], bytes[1], bytes[2], bytes[3]];
        if le {
            f32::from_le_bytes(b)
        } else {
            f32::from_be_bytes(b)
        }
    }
    #[inline]
    fn write_le(self, out: &mut [u8]) {
        out.copy_from_slice(&self.to_le_bytes());
    }
}
