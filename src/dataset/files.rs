//! Files that survive a crash: atomic writes (aside, synced, renamed, the
//! folder synced), folder locks, and small helpers. Datasets, training
//! runs and experiments all write through them.

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

use super::error::{DatasetError, io_err};

/// The folder `path` lies in: `.` for a bare file name (whose parent is
/// the empty path, which no call opens).
pub(super) fn folder_of(path: &Path) -> &Path {
    path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."))
}

/// Syncs a folder so that a rename inside it survives power loss.
///
/// # Errors
/// [`DatasetError::Io`] naming the folder.
pub fn sync_dir(dir: &Path) -> Result<(), DatasetError> {
    File::open(dir).and_then(|d| d.sync_all()).map_err(io_err(dir))
}

/// Writes a file atomically: temporary sibling, sync, rename, sync the folder.
///
/// # Errors
/// [`DatasetError::Io`] naming the file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), DatasetError> {
    write_atomic_with(path, |w| w.write_all(bytes))
}

/// [`write_atomic`] for a file written piece by piece: `write` streams it
/// (buffered) into the temporary file, so a large one need not be in
/// memory whole. A failed write leaves the old file (or none) in place.
///
/// A symbolic link is followed: the file it names is written (aside, then
/// renamed, beside that file), and the link stays. An output that is a
/// character device or a FIFO (`/dev/null`, a pipe, `/dev/stdout` on a
/// terminal or a pipe) is written in place, since a device cannot be
/// replaced, and so is a regular file named through `/dev` or `/proc`
/// (`/dev/stdout` redirected to a file: appended to); a folder, a socket or
/// a block device is refused. None of these is ever renamed over.
///
/// # Errors
/// [`DatasetError::Io`] naming the file.
pub fn write_atomic_with(path: &Path, write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>) -> Result<(), DatasetError> {
    use std::os::unix::fs::FileTypeExt as _;
    // What the path names in the end, as the kernel follows it (links into
    // /proc, such as /dev/stdout's, included).
    let in_place = match std::fs::metadata(path) {
        Ok(m) if m.file_type().is_char_device() || m.file_type().is_fifo() => true,
        Ok(m) if !m.is_file() => {
            return Err(DatasetError::Io {
                path: path.to_owned(),
                message: "not a regular file (a folder, a socket or a block device): refused as an output".into(),
            });
        }
        // A regular file behind /dev/stdout or /dev/fd/N (a redirect): it
        // is the shell's, written where it stands (appended, as `>>` does).
        Ok(_) => path.starts_with("/dev") || path.starts_with("/proc"),
        Err(_) => false,
    };
    if in_place {
        let mut w = std::io::BufWriter::new(File::options().append(true).open(path).map_err(io_err(path))?);
        return write(&mut w).and_then(|()| w.flush()).map_err(io_err(path));
    }
    let target = follow_links(path)?;
    let path = target.as_path();
    let dir = folder_of(path);
    std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    let written = (|| {
        let mut w = std::io::BufWriter::new(File::create(&tmp)?);
        write(&mut w)?;
        w.into_inner().map_err(std::io::IntoInnerError::into_error)?.sync_all()
    })();
    if let Err(e) = written {
        // Not left behind to fill a disk that is full already.
        let _ = std::fs::remove_file(&tmp);
        return Err(io_err(&tmp)(e));
    }
    std::fs::rename(&tmp, path).map_err(io_err(path))?;
    sync_dir(dir)
}

/// The file that `path` names once its symbolic links are followed (a
/// link to a file not there yet names that file); `path` itself when it
/// is no link.
fn follow_links(path: &Path) -> Result<PathBuf, DatasetError> {
    let mut at = path.to_owned();
    for _ in 0..40 {
        match std::fs::symlink_metadata(&at) {
            Ok(m) if m.file_type().is_symlink() => {
                let to = std::fs::read_link(&at).map_err(io_err(&at))?;
                at = if to.is_absolute() { to } else { folder_of(&at).join(to) };
            }
            _ => return Ok(at),
        }
    }
    Err(DatasetError::Io { path: path.to_owned(), message: "too many levels of symbolic links".into() })
}

/// Takes the exclusive lock of `dir/.lock` (made if missing; `dir` must
/// exist), held until the file is dropped: `None` when another process (or
/// another open of it in this one) holds it. A dataset, a training run and
/// a pipeline's or experiment's folder each have one.
///
/// # Errors
/// [`DatasetError::Io`] when the file cannot be opened or locked.
pub fn try_lock_folder(dir: &Path) -> Result<Option<File>, DatasetError> {
    let path = dir.join(".lock");
    let f = File::options().create(true).truncate(false).write(true).open(&path).map_err(io_err(&path))?;
    match f.try_lock() {
        Ok(()) => Ok(Some(f)),
        Err(std::fs::TryLockError::WouldBlock) => Ok(None),
        Err(std::fs::TryLockError::Error(e)) => Err(io_err(&path)(e)),
    }
}

/// Removes a file; one that is not there is fine.
pub(super) fn remove_if_there(path: &Path) -> Result<(), DatasetError> {
    match std::fs::remove_file(path) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(io_err(path)(e)),
    }
}
