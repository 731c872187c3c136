//! Small helpers: safetensors encoding of plain arrays, and atomic file writes.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use safetensors::tensor::TensorView;
use safetensors::{Dtype, SafeTensors};

use crate::OracleError;

/// Little-endian bytes of `f32` values.
pub(crate) fn f32_bytes(values: &[f32]) -> Vec<u8> {
    let mut out = Vec::with_capacity(values.len() * 4);
    for v in values {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out
}

/// Little-endian bytes of `u64` values.
pub(crate) fn u64_bytes(values: &[u64]) -> Vec<u8> {
    let mut out = Vec::with_capacity(values.len() * 8);
    for v in values {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out
}

/// `f32` values of little-endian bytes (the length was checked by safetensors).
pub(crate) fn bytes_f32(bytes: &[u8]) -> Vec<f32> {
    bytes
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect()
}

/// `u64` values of little-endian 8-byte integers (`i64` are reinterpreted bit for bit).
pub(crate) fn bytes_u64(bytes: &[u8]) -> Vec<u64> {
    bytes
        .chunks_exact(8)
        .map(|c| u64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]))
        .collect()
}

/// One named tensor to serialise.
pub(crate) struct Named {
    pub name: String,
    pub dtype: Dtype,
    pub shape: Vec<usize>,
    pub bytes: Vec<u8>,
}

/// Serialises named tensors into a safetensors buffer.
pub(crate) fn serialize(path: &Path, tensors: &[Named]) -> Result<Vec<u8>, OracleError> {
    let mut views = Vec::with_capacity(tensors.len());
    for t in tensors {
        let view = TensorView::new(t.dtype, t.shape.clone(), &t.bytes).map_err(|e| {
            OracleError::file(path, format!("cannot encode tensor {}: {e}", t.name))
        })?;
        views.push((t.name.clone(), view));
    }
    safetensors::serialize(views, None)
        .map_err(|e| OracleError::file(path, format!("cannot encode safetensors: {e}")))
}

/// Reads a whole file; a missing file gives a clear message.
pub(crate) fn read(path: &Path) -> Result<Vec<u8>, OracleError> {
    match fs::read(path) {
        Ok(bytes) => Ok(bytes),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            Err(OracleError::file(path, "missing (no such file)"))
        }
        Err(e) => Err(OracleError::io(path, e)),
    }
}

/// Parses a safetensors buffer, naming the file in the error.
pub(crate) fn parse<'a>(path: &Path, bytes: &'a [u8]) -> Result<SafeTensors<'a>, OracleError> {
    SafeTensors::deserialize(bytes).map_err(|e| {
        OracleError::file(
            path,
            format!("not a valid safetensors file (truncated or corrupt?): {e}"),
        )
    })
}

/// Writes `bytes` to a temporary file beside `path`, then renames it to `path`.
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), OracleError> {
    let name = path
        .file_name()
        .ok_or_else(|| OracleError::file(path, "not a file path"))?
        .to_string_lossy()
        .into_owned();
    let tmp: PathBuf = path.with_file_name(format!(".{name}.tmp-{}", std::process::id()));
    let result = (|| {
        let mut f = fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()
    })();
    if let Err(e) = result {
        let _ = fs::remove_file(&tmp);
        return Err(OracleError::io(&tmp, e));
    }
    fs::rename(&tmp, path).map_err(|e| {
        let _ = fs::remove_file(&tmp);
        OracleError::io(path, e)
    })
}
