//! Writing a user's file without ever leaving it half-written.
//!
//! The content goes to a hidden temporary file (`.<name>.XXXXXX.tmp`) created by the
//! `tempfile` crate in the destination's folder (same file system, so the final rename is
//! atomic), is flushed and synced to disk, and is then persisted (renamed) over the
//! destination. On any failure the temporary file is removed (`tempfile` deletes it when
//! it is dropped unpersisted) and the destination keeps its previous content (or stays
//! absent). A new file gets the permissions `File::create` would give it (0o666 less the
//! umask on Unix), not `tempfile`'s private 0o600. Every exporter of the project (OBJ,
//! PLY, glTF) and the code and session files write through this function.

use std::io::{self, BufWriter, Write};
use std::path::Path;

/// Writes the bytes produced by `write` to `path` atomically (temporary file, fsync,
/// rename). `write` receives a buffered writer; its error (or an I/O error of the
/// temporary file) is returned and `path` is left untouched.
pub fn write_atomically<E>(
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> Result<(), E>,
) -> Result<(), AtomicWriteError<E>> {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "export".to_owned());
    let prefix = format!(".{name}.");
    let mut builder = tempfile::Builder::new();
    builder.prefix(&prefix).suffix(".tmp");
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        // Like File::create: the umask still applies to this mode.
        builder.permissions(std::fs::Permissions::from_mode(0o666));
    }
    let mut tmp = builder.tempfile_in(dir).map_err(AtomicWriteError::Io)?;
    {
        let mut buffered = BufWriter::new(tmp.as_file_mut());
        write(&mut buffered).map_err(AtomicWriteError::Content)?;
        buffered.flush().map_err(AtomicWriteError::Io)?;
    }
    tmp.as_file().sync_all().map_err(AtomicWriteError::Io)?;
    // On failure the returned PersistError owns the temporary file and deletes it.
    tmp.persist(path)
        .map(drop)
        .map_err(|e| AtomicWriteError::Io(e.error))
}

/// Why [`write_atomically`] failed: the file system, or the content producer.
#[derive(Debug)]
pub enum AtomicWriteError<E> {
    Io(io::Error),
    Content(E),
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::fs;
    use std::path::PathBuf;

    fn temp_dir(tag: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("mien-atomic-{tag}-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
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
    fn the_temporary_file_is_hidden_and_in_the_destination_folder() {
        let dir = temp_dir("where");
        let path = dir.join("face.glb");
        let mut seen = Vec::new();
        write_atomically::<io::Error>(&path, |w| {
            w.write_all(b"x")?;
            seen = fs::read_dir(&dir)
                .unwrap()
                .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .collect();
            Ok(())
        })
        .unwrap();
        assert_eq!(seen.len(), 1, "{seen:?}");
        assert!(
            seen[0].starts_with(".face.glb.") && seen[0].ends_with(".tmp"),
            "{seen:?}"
        );
        fs::remove_dir_all(&dir).unwrap();
    }

    #[cfg(unix)]
    #[test]
    fn a_new_file_gets_the_permissions_of_file_create() {
        use std::os::unix::fs::PermissionsExt;
        let dir = temp_dir("mode");
        let reference = dir.join("reference");
        fs::File::create(&reference).unwrap();
        let path = dir.join("a.ply");
        write_atomically::<io::Error>(&path, |w| w.write_all(b"x")).unwrap();
        let mode = |p: &Path| fs::metadata(p).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode(&path), mode(&reference));
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_relative_path_without_folder_writes_in_the_current_folder() {
        // Path::parent of "a.bin" is "", which must mean ".".
        let name = format!("mien-atomic-relative-{}.tmp-test", std::process::id());
        let path = Path::new(&name);
        write_atomically::<io::Error>(path, |w| w.write_all(b"ok")).unwrap();
        assert_eq!(fs::read(path).unwrap(), b"ok");
        fs::remove_file(path).unwrap();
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
