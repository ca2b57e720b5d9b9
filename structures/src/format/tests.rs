use super::*;
use crate::part::PartOf;

#[test]
fn a_sealed_header_reads_back_and_a_changed_byte_fails_its_crc() {
    let mut f = Fields::new(b"ISOTEST\0", 7);
    f.u32(voxel_code(VoxelType::U16, 0))
        .u64s(&[5, 6, 7])
        .f32s(&[1.0, 2.0, 0.5])
        .u8(9);
    let crc_at = f.len();
    let bytes = f.seal(crc_at, 128);
    assert_eq!(bytes.len(), 128);
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("h");
    std::fs::write(&p, &bytes).unwrap();
    let (head, len) = read_header_page(&p, "test", b"ISOTEST\0", 7, 128, crc_at).unwrap();
    assert_eq!(len, 128);
    let h = Head(&head);
    assert_eq!(voxel_of(&p, h.u32(12), 0).unwrap(), VoxelType::U16);
    assert_eq!(h.u64s::<3>(16), [5, 6, 7]);
    assert_eq!(h.f32s::<3>(40), [1.0, 2.0, 0.5]);
    assert_eq!(h.u8(52), 9);
    let e = read_header_page(&p, "test", b"ISOTEST\0", 8, 128, crc_at).unwrap_err();
    assert!(e.to_string().contains("version 7"), "{e}");
    let mut broken = bytes.clone();
    broken[20] ^= 1;
    std::fs::write(&p, &broken).unwrap();
    let e = read_header_page(&p, "test", b"ISOTEST\0", 7, 128, crc_at).unwrap_err();
    assert!(e.to_string().contains("checksum"), "{e}");
    let e = read_header_page(&p, "other", b"ISOOTHR\0", 7, 128, crc_at).unwrap_err();
    assert!(e.to_string().contains("not a other file"), "{e}");
    assert!(voxel_of(&p, 0, 1).is_err() && voxel_of(&p, 3, 0).is_err());
    assert_eq!(voxel_of(&p, 3, 1).unwrap(), VoxelType::F32);
    assert!(check_spacing(&p, [1.0, 0.0, 1.0]).is_err());
    assert!(check_spacing(&p, [1.0, f32::NAN, 1.0]).is_err());
    assert!(check_spacing(&p, [1.0, 2.0, 3.0]).is_ok());
}

const DIMS: [usize; 3] = [4, 5, 6];

fn placed_ct() -> VolumeMeta {
    VolumeMeta {
        file_type: FileType::I16,
        origin: [-100.0, 50.5, 20.0],
        directions: [[0.0, -0.5, 0.0], [0.5, 0.0, 0.0], [0.0, 0.0, 2.0]],
        placed: true,
        part: None,
    }
}

#[test]
fn the_placement_block_reads_back_after_the_crc_and_inside_the_fields() {
    let p = Path::new("t");
    let meta = placed_ct();
    let spacing = [0.5, 0.5, 2.0];
    // After the CRC, in the padding (wald, grid, octree).
    let mut f = Fields::new(b"ISOTEST\0", 1);
    f.u32(7);
    let short = f.seal_placed(16, 4096, &meta);
    assert_eq!(short.len(), 4096);
    assert_eq!(Head(&short).u32(16), crc32fast::hash(&short[..16]));
    // Inside the fields the CRC covers (treelet: its CRC ends the page).
    let mut f = Fields::new(b"ISOTEST\0", 1);
    f.zeros(4092 - 12);
    let long = f.seal_placed(4092, 4096, &meta);
    assert_eq!(Head(&long).u32(4092), crc32fast::hash(&long[..4092]));
    for page in [&short, &long] {
        assert_eq!(
            read_placement(p, page, VoxelType::U16, spacing, DIMS).unwrap(),
            meta
        );
        // Another voxel type does not fit it.
        let e = read_placement(p, page, VoxelType::U8, spacing, DIMS).unwrap_err();
        assert!(e.to_string().contains("not stored as u8"), "{e}");
        // Any changed byte of the block is caught by its CRC.
        for at in [
            PLACEMENT_AT,
            PLACEMENT_AT + 8,
            PLACEMENT_AT + 40,
            PLACEMENT_AT + 111,
        ] {
            let mut broken = page.clone();
            broken[at] ^= 0x10;
            let e = read_placement(p, &broken, VoxelType::U16, spacing, DIMS).unwrap_err();
            assert!(e.to_string().contains("placement"), "{e}");
        }
    }
    // A header of an earlier build: zeros there, the voxel type's own unplaced meta.
    let old = vec![0u8; 4096];
    let m = read_placement(p, &old, VoxelType::F32, [2.0; 3], DIMS).unwrap();
    assert_eq!(m, VolumeMeta::unplaced(FileType::F32, [2.0; 3]));
    assert!(read_placement(p, &old[..100], VoxelType::F32, [2.0; 3], DIMS).is_err());
}

#[test]
fn a_placement_reads_back_as_the_volume_had_it_singular_or_scaled_axes_too() {
    let p = Path::new("t");
    for odd in [
        // Singular axes (a NIfTI sform of zeros with sform_code > 0 reads like this).
        VolumeMeta {
            directions: [[0.5, 0.5, 0.0], [0.5, 0.5, 0.0], [0.0, 0.0, 2.0]],
            ..placed_ct()
        },
        // Axes scaled unlike the spacing (an sform that disagrees with pixdim).
        VolumeMeta {
            directions: [[0.7, 0.0, 0.0], [0.0, 0.7, 0.0], [0.0, 0.0, 2.5]],
            ..placed_ct()
        },
    ] {
        let mut f = Fields::new(b"ISOTEST\0", 1);
        f.u32(7);
        let page = f.seal_placed(16, 4096, &odd);
        let got = read_placement(p, &page, VoxelType::U16, [0.5, 0.5, 2.0], DIMS).unwrap();
        assert_eq!(got, odd);
    }
}

#[test]
fn a_part_block_reads_back_and_is_checked_against_the_structures_dims() {
    let p = Path::new("t");
    let part = PartOf::new(1, 3, [4, 5, 20]).unwrap();
    let dims = part.part_dims();
    let meta = VolumeMeta {
        part: Some(part),
        ..placed_ct()
    };
    for (crc_at, fields) in [(16, 16), (4092, 4092)] {
        let mut f = Fields::new(b"ISOTEST\0", 1);
        f.zeros(fields - 12);
        let page = f.seal_placed(crc_at, 4096, &meta);
        let got = read_placement(p, &page, VoxelType::U16, [0.5, 0.5, 2.0], dims).unwrap();
        assert_eq!(got, meta);
        // A structure of other dims than the part's is refused.
        let e = read_placement(p, &page, VoxelType::U16, [0.5, 0.5, 2.0], [4, 5, 6]).unwrap_err();
        assert!(e.to_string().contains("part 1/3"), "{e}");
        // Any changed byte of the block is caught.
        for at in [PART_AT, PART_AT + 9, PART_AT + 20, PART_AT + 63] {
            let mut broken = page.clone();
            broken[at] ^= 0x04;
            let e = read_placement(p, &broken, VoxelType::U16, [0.5, 0.5, 2.0], dims).unwrap_err();
            assert!(e.to_string().contains("part block"), "{e}");
        }
    }
}
