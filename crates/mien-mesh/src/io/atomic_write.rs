//! Writing a user's file without ever leaving it half-written.
//!
//! The content goes to a hidden temporary file in the destination's folder (same file
//! system, so the final rename is atomic), is flushed and synced to disk, and the
//! temporary file is then renamed over the destination. On any failure the temporary
//! file is removed and the destination keeps its previous content (or stays absent).
//! Every exporter of the project (OBJ, PLY, glTF) writes through this function.

use std::fs;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

/// Writes the bytes produced by `write` to `path` atomically (temporary file, fsync,
/// rename). `write` receives a buffered writer; its error (or an I/O error of the
/// temporary file) is returned and `path` is left untouched.
pub fn write_atomically<E>(
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> Result<(), E>,
) -> Result<(), AtomicWriteError<E>> {
    let tmp = temporary_path(path);
    let result = (|| {
        let file = fs::File::create(&tmp).map_err(AtomicWriteError::Io)?;
        let mut buffered = BufWriter::new(file);
        write(&mut buffered).map_err(AtomicWriteError::Content)?;
        let file = buffered
            .into_inner()
            .map_err(|e| AtomicWriteError::Io(e.into_error()))?;
        file.sync_all().map_err(AtomicWriteError::Io)?;
        drop(file);
        fs::rename(&tmp, path).map_err(AtomicWriteError::Io)
    })();
    if result.is_err() {
        // Best effort: the temporary file may not exist (its creation failed).
        let _ = fs::remove_file(&tmp);
    }
    result
}

/// Why [`write_atomically`] failed: the file system, or the content producer.
#[derive(Debug)]
pub enum AtomicWriteError<E> {
    Io(io::Error),
    Content(E),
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

    fn temp_dir(tag: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("mien-atomic-{tag}-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn writes_and_replaces_without_leftovers() {
        let dir = temp_dir("replace");
        let path = dir.join("a.bin");
        write_atomically::<io::Error>(&path, |w| w.write_all(b"one")).unwrap();
        write_atomically::<io::Error>(&path, |w| w.write_all(b"two")).unwrap();
        assert_eq!(fs::read(&path).unwrap(), b"two");
        assert_eq!(
            fs::read_dir(&dir).unwrap().count(),
            1,
            "no temporary file is left behind"
        );
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_failing_producer_leaves_the_old_file() {
        let dir = temp_dir("fail");
        let path = dir.join("a.obj");
        fs::write(&path, b"previous work").unwrap();
        let result = write_atomically(&path, |w| {
            w.write_all(b"partial").map_err(|_| "io")?;
            Err("the mesh is invalid")
        });
        assert!(matches!(
            result,
            Err(AtomicWriteError::Content("the mesh is invalid"))
        ));
        assert_eq!(fs::read(&path).unwrap(), b"previous work");
        assert_eq!(fs::read_dir(&dir).unwrap().count(), 1);
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn missing_folder_is_an_io_error() {
        let path = std::env::temp_dir()
            .join("mien-atomic-no-such-dir-xyz")
            .join("a.glb");
        let result = write_atomically::<io::Error>(&path, |w| w.write_all(b"x"));
        assert!(matches!(result, Err(AtomicWriteError::Io(_))));
    }
}
