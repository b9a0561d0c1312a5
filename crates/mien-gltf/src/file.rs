//! Writing an export to disk without ever leaving a half-written user file.
//!
//! The bytes go to a hidden temporary file in the destination's folder (same file
//! system, so the final rename is atomic), are flushed to disk, and the temporary file
//! is then renamed over the destination. On any failure the temporary file is removed
//! and the destination keeps its previous content (or stays absent).

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::GltfError;

/// Writes `bytes` to `path` atomically (temporary file, fsync, rename).
pub(crate) fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), GltfError> {
    let io = |source| GltfError::Io {
        path: path.to_path_buf(),
        source,
    };
    let tmp = temporary_path(path);
    let result = (|| {
        let mut file = fs::File::create(&tmp)?;
        file.write_all(bytes)?;
        file.sync_all()?;
        drop(file);
        fs::rename(&tmp, path)
    })();
    if let Err(err) = result {
        // Best effort: the temporary file may not exist (creation failed).
        let _ = fs::remove_file(&tmp);
        return Err(io(err));
    }
    Ok(())
}

fn temporary_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "export".to_owned());
    path.with_file_name(format!(".{name}.{}.tmp", std::process::id()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_and_replaces() {
        let dir = std::env::temp_dir().join(format!("mien-gltf-file-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let path = dir.join("a.bin");
        write_atomically(&path, b"one").unwrap();
        write_atomically(&path, b"two").unwrap();
        assert_eq!(fs::read(&path).unwrap(), b"two");
        let leftovers: Vec<_> = fs::read_dir(&dir).unwrap().collect();
        assert_eq!(leftovers.len(), 1, "no temporary file is left behind");
        fs::remove_dir_all(&dir).unwrap();
    }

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
