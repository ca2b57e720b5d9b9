//! The NRRD writer: attached page-aligned headers, or detached ones beside a `.raw`.

use super::*;

fn nrrd_type(t: super::VoxelType) -> &'static str {
    match t {
        super::VoxelType::U8 => "uint8",
        super::VoxelType::U16 => "uint16",
        super::VoxelType::F32 => "float",
    }
}

/// Writes a volume slab by slab (x fastest), so a volume larger than memory can be made.
/// Data goes to a temporary name; [`NrrdWriter::finish`] checks the sample count and renames.
pub struct NrrdWriter<T: Voxel> {
    /// Final path of the file that holds the voxels.
    data_path: PathBuf,
    data_tmp: PathBuf,
    /// For a detached header: the final header path and its contents.
    detached: Option<(PathBuf, String)>,
    out: std::io::BufWriter<std::fs::File>,
    expected: u64,
    written: u64,
    buf: Vec<u8>,
    _t: PhantomData<T>,
}

/// The NRRD header text for a volume (without the blank line that ends it).
pub fn header_text(
    voxel: super::VoxelType,
    dims: [usize; 3],
    spacing: [f32; 3],
    data_file: Option<&str>,
) -> String {
    let mut h = String::from("NRRD0004\n# written by isoaccel\n");
    h += &format!("type: {}\n", nrrd_type(voxel));
    h += "dimension: 3\n";
    h += &format!("sizes: {} {} {}\n", dims[0], dims[1], dims[2]);
    h += &format!("spacings: {} {} {}\n", spacing[0], spacing[1], spacing[2]);
    if voxel.size() > 1 {
        h += "endian: little\n";
    }
    h += "encoding: raw\n";
    if let Some(f) = data_file {
        h += &format!("data file: {f}\n");
    }
    h
}

impl<T: Voxel> NrrdWriter<T> {
    /// Start writing a volume of `dims` to `path` (`.nrrd`: attached header; `.nhdr`: detached
    /// header and a `.raw` file beside it).
    pub fn create(path: &Path, dims: [usize; 3], spacing: [f32; 3]) -> Result<Self, VolumeError> {
        let n = check_dims(dims.map(|d| d as u64), T::TYPE)? as u64;
        if !spacing.iter().all(|s| s.is_finite() && *s > 0.0) {
            return Err(VolumeError::BadSpacing { spacing });
        }
        let is_detached = path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("nhdr"));
        let (data_path, detached, prefix) = if is_detached {
            let (data_path, data_name) = crate::volume::raw_beside(path);
            let text = header_text(T::TYPE, dims, spacing, Some(&data_name)) + "\n";
            (data_path, Some((path.to_path_buf(), text)), Vec::new())
        } else {
            let mut text = header_text(T::TYPE, dims, spacing, None);
            // A comment line of spaces pads the header, and the empty line that ends a NRRD
            // header follows it, so that the data starts exactly on a page boundary.
            let pad = ATTACHED_HEADER_BYTES - text.len() - 3;
            text.push('#');
            text.push_str(&" ".repeat(pad));
            text.push_str("\n\n");
            debug_assert_eq!(text.len(), ATTACHED_HEADER_BYTES);
            let bytes = text.into_bytes();
            (path.to_path_buf(), None, bytes)
        };
        let data_tmp = temp_name(&data_path);
        let file = std::fs::File::create(&data_tmp).map_err(|e| VolumeError::io(&data_tmp, e))?;
        let mut out = std::io::BufWriter::with_capacity(4 << 20, file);
        out.write_all(&prefix)
            .map_err(|e| VolumeError::io(&data_tmp, e))?;
        Ok(NrrdWriter {
            data_path,
            data_tmp,
            detached,
            out,
            expected: n,
            written: 0,
            buf: Vec::new(),
            _t: PhantomData,
        })
    }

    /// Append samples (x fastest). Writing more than the volume holds is an error.
    pub fn write(&mut self, samples: &[T]) -> Result<(), VolumeError> {
        if self.written + samples.len() as u64 > self.expected {
            return Err(VolumeError::Format {
                path: self.data_path.clone(),
                why: format!(
                    "writer given {} samples, the volume holds {}",
                    self.written + samples.len() as u64,
                    self.expected
                ),
            });
        }
        let s = T::TYPE.size();
        self.buf.resize(samples.len() * s, 0);
        for (v, out) in samples.iter().zip(self.buf.chunks_exact_mut(s)) {
            v.write_le(out);
        }
        self.out
            .write_all(&self.buf)
            .map_err(|e| VolumeError::io(&self.data_tmp, e))?;
        self.written += samples.len() as u64;
        Ok(())
    }

    /// Samples written so far.
    pub fn written(&self) -> u64 {
        self.written
    }

    /// Check that every sample was written, flush, and rename into place.
    pub fn finish(self) -> Result<(), VolumeError> {
        let NrrdWriter {
            data_path,
            data_tmp,
            detached,
            out,
            expected,
            written,
            ..
        } = self;
        let fail = |e: VolumeError| {
            let _ = std::fs::remove_file(&data_tmp);
            e
        };
        if written != expected {
            return Err(fail(VolumeError::Format {
                path: data_path.clone(),
                why: format!("writer finished after {written} of {expected} samples"),
            }));
        }
        let file = out
            .into_inner()
            .map_err(|e| fail(VolumeError::io(&data_tmp, e.into_error())))?;
        file.sync_all()
            .map_err(|e| fail(VolumeError::io(&data_tmp, e)))?;
        drop(file);
        std::fs::rename(&data_tmp, &data_path).map_err(|e| fail(VolumeError::io(&data_path, e)))?;
        if let Some((header_path, text)) = detached {
            crate::format::write_atomically(&header_path, |w| w.write_all(text.as_bytes()))?;
        }
        Ok(())
    }
}

/// Write a whole volume as NRRD (see [`NrrdWriter`] for the layout).
pub fn write_nrrd<T: Voxel>(path: &Path, volume: &super::Volume<T>) -> Result<(), VolumeError> {
    let mut w = NrrdWriter::<T>::create(path, volume.dims(), volume.spacing())?;
    for chunk in volume.data().chunks(1 << 20) {
        w.write(chunk)?;
    }
    w.finish()
}
