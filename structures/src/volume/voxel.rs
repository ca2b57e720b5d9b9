//! The voxel types a volume can hold: u8, u16, f32.

use std::fmt;

use super::{AnyVolume, Volume};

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
    /// The names and aliases [`FileType`](super::FileType) accepts, of the three file types
    /// that are voxel types.
    fn from_str(s: &str) -> Result<Self, String> {
        match s.parse::<super::FileType>() {
            Ok(t) if t.is_native() => Ok(t.stored()),
            _ => Err(format!(
                "unknown voxel type `{s}` (expected u8, u16 or f32)"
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
    /// `volume` as the [`AnyVolume`] variant of this type (what `AnyVolume::from` does for
    /// every voxel type).
    fn into_any(volume: Volume<Self>) -> AnyVolume;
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

/// `from_bytes` and `write_le` of a voxel type, from its `from_le_bytes`/`from_be_bytes` and
/// `to_le_bytes`.
macro_rules! byte_methods {
    ($t:ty) => {
        #[inline]
        fn from_bytes(bytes: &[u8], le: bool) -> Self {
            const N: usize = std::mem::size_of::<$t>();
            let mut b = [0u8; N];
            b.copy_from_slice(&bytes[..N]);
            if le {
                <$t>::from_le_bytes(b)
            } else {
                <$t>::from_be_bytes(b)
            }
        }
        #[inline]
        fn write_le(self, out: &mut [u8]) {
            let b = self.to_le_bytes();
            out[..b.len()].copy_from_slice(&b);
        }
    };
}

/// [`Voxel`] for an unsigned integer type: its whole range, exact in f32.
macro_rules! integer_voxel {
    ($t:ty, $tag:ident) => {
        impl Voxel for $t {
            const TYPE: VoxelType = VoxelType::$tag;
            const MIN: Self = 0;
            const MAX: Self = <$t>::MAX;
            #[inline]
            fn to_f32(self) -> f32 {
                self as f32
            }
            #[inline]
            fn from_f32_saturating(v: f32) -> Self {
                v.round().clamp(0.0, <$t>::MAX as f32) as $t
            }
            byte_methods!($t);
            #[inline]
            fn into_any(volume: Volume<Self>) -> AnyVolume {
                AnyVolume::$tag(volume)
            }
        }
    };
}

integer_voxel!(u8, U8);
integer_voxel!(u16, U16);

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
    byte_methods!(f32);
    #[inline]
    fn into_any(volume: Volume<Self>) -> AnyVolume {
        AnyVolume::F32(volume)
    }
}
