//! Writing an export to disk without ever leaving a half-written user file.
//!
//! The bytes go to a hidden temporary file in the destination's folder (same file
//! system, so the final rename is atomic), are flushed to disk, and the temporary file
//! is then renamed over the destination. On any failure the temporary file is removed
//! and the destination keeps its previous content (or stays absent).

use std::path::Path;

use mien_mesh::io::{AtomicWriteError, write_atomically as write_file_atomically};

use crate::GltfError;

/// Writes `bytes` to `path` atomically (temporary file, fsync, rename), through the
/// project's one atomic writer in `mien_mesh::io`.
pub(crate) fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), GltfError> {
    write_file_atomically(path, |w| w.write_all(bytes)).map_err(|e| GltfError::Io {
        path: path.to_path_buf(),
        source: match e {
            AtomicWriteError::Io(source) | AtomicWriteError::Content(source) => source,
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missing_folder_is_an_io_error() {
        let path = std::env::temp_dir()
            .join("mien-gltf-no-such-dir-xyz")
            .join("a.glb");
        assert!(matches!(
            write_atomically(&path, b"x"),
            Err(GltfError::Io { .. })
        ));
    }
}
