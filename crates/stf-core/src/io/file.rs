//! Reading input files safely: regular files only, with a size bound checked before any
//! byte is read.
//!
//! A path may be a symbolic link (sequences of links are common on render farms); what it
//! resolves to must be a regular file. Devices (`/dev/zero`), FIFOs, sockets and
//! directories are refused before they are opened, so a hostile name can neither block the
//! reader nor make it read without end. The bound is checked against the file's size, and
//! the read itself stops one byte past it in case the file grows meanwhile.

use std::io::Read;
use std::path::Path;

use crate::error::{Error, ErrorKind, Result};

/// The largest mesh file read (16 GiB).
pub const MAX_MESH_BYTES: u64 = 16 << 30;
/// The largest clip or feature file read (8 GiB).
pub const MAX_CLIP_BYTES: u64 = 8 << 30;
/// The largest text document read: projects, trajectories, keyframes (64 MiB).
pub const MAX_DOCUMENT_BYTES: u64 = 64 << 20;

/// What `meta` is, in words, when it is not a regular file.
fn file_type_name(meta: &std::fs::Metadata) -> Option<&'static str> {
    let t = meta.file_type();
    if t.is_file() {
        return None;
    }
    if t.is_dir() {
        return Some("a directory");
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if t.is_fifo() {
            return Some("a FIFO");
        }
        if t.is_char_device() || t.is_block_device() {
            return Some("a device");
        }
        if t.is_socket() {
            return Some("a socket");
        }
    }
    Some("not a file")
}

/// Checks that `path` resolves to a regular file and returns its size. A dangling link or a
/// link loop is the I/O error of following it.
pub fn regular_file_size(path: &Path) -> Result<u64> {
    let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
    match file_type_name(&meta) {
        Some(what) => Err(Error::new(ErrorKind::NotAFile(what)).with_path(path)),
        None => Ok(meta.len()),
    }
}

/// Reads a regular file of at most `limit` bytes; `what` names it in the error.
pub fn read_bounded(path: &Path, limit: u64, what: &'static str) -> Result<Vec<u8>> {
    let (file, size) = open_regular(path)?;
    read_open_bounded(path, file, size, limit, what)
}

/// Opens a regular file and gives the size of the file opened (not of the path a moment
/// before).
pub fn open_regular(path: &Path) -> Result<(std::fs::File, u64)> {
    regular_file_size(path)?;
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let size = file.metadata().map_err(|e| Error::io(path, e))?.len();
    Ok((file, size))
}

/// [`read_bounded`] of a file opened at `path` ([`open_regular`]) of `size` bytes, read
/// from where it stands.
pub fn read_open_bounded(
    path: &Path,
    file: std::fs::File,
    size: u64,
    limit: u64,
    what: &'static str,
) -> Result<Vec<u8>> {
    let too_large = |size| Error::new(ErrorKind::TooLarge { what, size, limit }).with_path(path);
    if size > limit {
        return Err(too_large(size));
    }
    let mut bytes = Vec::new();
    bytes
        .try_reserve_exact(size as usize)
        .map_err(|_| too_large(size))?;
    file.take(limit + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| Error::io(path, e))?;
    if bytes.len() as u64 > limit {
        return Err(too_large(bytes.len() as u64));
    }
    Ok(bytes)
}

/// Reads one of stf's binary files (a clip, a feature set, a chunk) of at most
/// [`MAX_CLIP_BYTES`] and decodes it with `decode`; errors name the file.
pub fn read_decoded<T>(
    path: &Path,
    what: &'static str,
    decode: impl FnOnce(&[u8]) -> Result<T>,
) -> Result<T> {
    let bytes = read_bounded(path, MAX_CLIP_BYTES, what)?;
    decode(&bytes).map_err(|e| e.with_path(path))
}

/// Reads a UTF-8 text document (a project, a trajectory) of at most
/// [`MAX_DOCUMENT_BYTES`].
pub fn read_document(path: &Path) -> Result<String> {
    let bytes = read_bounded(path, MAX_DOCUMENT_BYTES, "the document")?;
    String::from_utf8(bytes).map_err(|e| {
        Error::malformed(
            "text",
            format!("not UTF-8 at byte {}", e.utf8_error().valid_up_to()),
        )
        .with_path(path)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_regular_files_within_the_bound_are_read() {
        let d = std::env::temp_dir().join(format!("stf-file-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        let f = d.join("a.bin");
        std::fs::write(&f, [7u8; 100]).unwrap();
        assert_eq!(read_bounded(&f, 100, "x").unwrap().len(), 100);
        let e = read_bounded(&f, 99, "the mesh").unwrap_err();
        assert!(
            matches!(e.kind, ErrorKind::TooLarge { size: 100, .. }),
            "{e}"
        );
        let e = read_bounded(&d, 100, "x").unwrap_err();
        assert!(matches!(e.kind, ErrorKind::NotAFile("a directory")), "{e}");
        #[cfg(unix)]
        {
            // A device behind a link, a FIFO, a dangling link and a loop: refused unopened.
            let zero = d.join("zero.ply");
            std::os::unix::fs::symlink("/dev/zero", &zero).unwrap();
            let e = read_bounded(&zero, u64::MAX, "x").unwrap_err();
            assert!(matches!(e.kind, ErrorKind::NotAFile("a device")), "{e}");
            let fifo = d.join("fifo.ply");
            let made = std::process::Command::new("mkfifo").arg(&fifo).status();
            if made.is_ok_and(|s| s.success()) {
                let e = read_bounded(&fifo, 100, "x").unwrap_err();
                assert!(matches!(e.kind, ErrorKind::NotAFile("a FIFO")), "{e}");
            }
            let dangling = d.join("dangling.ply");
            std::os::unix::fs::symlink(d.join("nothing"), &dangling).unwrap();
            assert!(matches!(
                read_bounded(&dangling, 100, "x").unwrap_err().kind,
                ErrorKind::Io(_)
            ));
            let l = d.join("loop.ply");
            std::os::unix::fs::symlink(&l, &l).unwrap();
            assert!(read_bounded(&l, 100, "x").is_err());
        }
        std::fs::remove_dir_all(&d).unwrap();
    }
}
