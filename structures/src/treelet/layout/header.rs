//! The header page of a treelet file: written from a [`Geometry`] and read back with every
//! field checked against the layout the file's dims and parameters imply.

use std::path::Path;

use super::{
    Geometry, Layout, Level, Quant, CRC_AT, HEADER_FIXED, LEVEL_ENTRY, MAGIC, PAGE, VERSION,
};
use crate::accel::StructureError;
use crate::format::{
    check_spacing, read_header_page, read_placement, voxel_code, voxel_of, Fields, Head,
};
use crate::volume::{VolumeMeta, VoxelType};

impl Geometry {
    /// The file's header page, with the volume's placement (see [`crate::format`]).
    pub fn header_page(
        &self,
        spacing: [f32; 3],
        meta: &VolumeMeta,
        quant: &Quant,
        crc_table_crc: u32,
    ) -> Vec<u8> {
        let mut f = Fields::new(MAGIC, VERSION);
        f.u8(voxel_code(self.voxel, 1) as u8)
            .u8(self.layout.code())
            .u8(self.layout.leaf_cells() as u8)
            .u8(self.height as u8)
            .u64s(&self.dims)
            .f32s(&spacing)
            .u32(self.levels.len() as u32)
            .f32s(&[quant.base, quant.step, quant.hi_off])
            .u32(crc_table_crc)
            .u64s(&[self.file_len, self.data_offset, self.data_pages()]);
        debug_assert_eq!(f.len(), HEADER_FIXED);
        for l in &self.levels {
            f.u32s(&[l.root, l.height])
                .u64(l.count)
                .u32(l.stored_nodes)
                .u32s(&l.block)
                .u64s(&[l.record, l.per_page, l.offset, l.bytes]);
        }
        let reserved = CRC_AT - f.len();
        f.zeros(reserved);
        f.seal_placed(CRC_AT, PAGE, meta)
    }
}

/// What the header says.
#[derive(Clone, Debug, PartialEq)]
pub struct Header {
    pub geometry: Geometry,
    pub spacing: [f32; 3],
    /// The volume's file type and world placement.
    pub meta: VolumeMeta,
    pub quant: Quant,
    pub crc_table_crc: u32,
}

/// Read and check the header of the treelet file at `path`: magic, version, checksum, every
/// field against the layout its dims and parameters imply, and the file's length.
pub fn read_header(path: &Path) -> Result<Header, StructureError> {
    let (h, len) = read_header_page(path, "treelet", MAGIC, VERSION, PAGE, CRC_AT)?;
    let bad = |why: String| crate::format::bad(path, why);
    let f = Head(&h);
    let (u32_at, u64_at, f32_at) = (|o| f.u32(o), |o| f.u64(o), |o| f.f32(o));
    let voxel = voxel_of(path, h[12] as u32, 1)?;
    let layout =
        Layout::from_code(h[13]).ok_or_else(|| bad(format!("unknown layout {}", h[13])))?;
    let dims = [u64_at(16), u64_at(24), u64_at(32)];
    if dims.iter().any(|&d| !(2..(1 << 31)).contains(&d)) {
        return Err(bad(format!("dims {dims:?} out of range")));
    }
    crate::volume::check_dims(dims, voxel).map_err(|e| bad(e.to_string()))?;
    let height = h[15] as u32;
    let geometry = Geometry::new(dims, voxel, height, layout).map_err(|e| bad(e.to_string()))?;
    if h[14] as u32 != layout.leaf_cells() {
        return Err(bad(format!(
            "leaf size {} does not match layout {layout}",
            h[14]
        )));
    }
    let spacing = f.f32s::<3>(40);
    check_spacing(path, spacing)?;
    let quant = Quant {
        base: f32_at(56),
        step: f32_at(60),
        hi_off: f32_at(64),
        max_code: Quant::new(voxel, 0.0, 1.0).max_code,
    };
    // Integer codes are fixed buckets; f32 codes divide the value range: the step and the
    // width of a code's range are the same positive finite number.
    let quant_ok = match voxel {
        VoxelType::U8 | VoxelType::U16 => quant == Quant::new(voxel, 0.0, 1.0),
        VoxelType::F32 => {
            quant.base.is_finite()
                && quant.step.is_finite()
                && quant.step > 0.0
                && quant.hi_off == quant.step
        }
    };
    if !quant_ok {
        return Err(bad(format!(
            "node quantization out of range (base {}, step {}, width {})",
            quant.base, quant.step, quant.hi_off
        )));
    }
    if u32_at(52) as usize != geometry.levels.len()
        || u64_at(72) != geometry.file_len
        || u64_at(80) != geometry.data_offset
        || u64_at(88) != geometry.data_pages()
    {
        return Err(bad(
            "level count or file layout does not match the volume's dims and height".into(),
        ));
    }
    for (t, l) in geometry.levels.iter().enumerate() {
        let o = HEADER_FIXED + LEVEL_ENTRY * t;
        let e = |k: usize| u64::from_le_bytes(h[o + k..o + k + 8].try_into().expect("8 bytes"));
        let e32 = |k: usize| u32::from_le_bytes(h[o + k..o + k + 4].try_into().expect("4 bytes"));
        let read = Level {
            root: e32(0),
            height: e32(4),
            count: e(8),
            stored_nodes: e32(16),
            block: [e32(20), e32(24), e32(28)],
            record: e(32),
            per_page: e(40),
            offset: e(48),
            bytes: e(56),
        };
        if &read != l {
            return Err(bad(format!(
                "level {t} of the header does not match the layout its dims and height imply"
            )));
        }
    }
    if len != geometry.file_len {
        return Err(bad(format!(
            "file is {len} bytes, its header says {} (truncated or extended)",
            geometry.file_len
        )));
    }
    let meta = read_placement(path, &h, voxel, spacing, dims.map(|d| d as usize))?;
    Ok(Header {
        geometry,
        spacing,
        meta,
        quant,
        crc_table_crc: u32_at(68),
    })
}
