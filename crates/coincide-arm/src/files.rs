//! Files read and written by coincide, held to one contract.
//!
//! - **Input** is a regular file (a symbolic link to one is followed) of bounded size:
//!   never a FIFO (opening one blocks until a writer comes), a device (`/dev/zero` reads
//!   without end), a socket or a folder. The file is opened without blocking and checked
//!   again on the open descriptor, so a path swapped for a FIFO between the check and
//!   the open cannot hold the program.
//! - **Temporary files** (`.partial`, `.tmp`) are [`TempPath`]s: removed when dropped
//!   (every refusal and error path), and by [`remove_temp_files`] from a signal handler
//!   (SIGINT, SIGTERM), so an interrupted command leaves nothing behind but what it had
//!   finished.

use std::fs::{File, Metadata};
use std::io::Read;
use std::os::unix::fs::{FileTypeExt, OpenOptionsExt};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// What a path that is not a regular file is, for a message ("a FIFO").
pub fn file_kind(meta: &Metadata) -> &'static str {
    let t = meta.file_type();
    if t.is_file() {
        "a regular file"
    } else if t.is_dir() {
        "a folder"
    } else if t.is_fifo() {
        "a FIFO (named pipe)"
    } else if t.is_char_device() {
        "a character device"
    } else if t.is_block_device() {
        "a block device"
    } else if t.is_socket() {
        "a socket"
    } else {
        "not a regular file"
    }
}

fn invalid(message: String) -> std::io::Error {
    std::io::Error::new(std::io::ErrorKind::InvalidInput, message)
}

fn not_regular(meta: &Metadata) -> std::io::Error {
    invalid(format!(
        "it is {}, not a regular file; give the path of a file",
        file_kind(meta)
    ))
}

fn too_large(max_bytes: u64) -> std::io::Error {
    invalid(format!(
        "it is larger than {max_bytes} bytes, more than such a file holds"
    ))
}

/// Checks, without opening it, that `path` is a regular file (links followed) of at
/// most `max_bytes`.
pub fn check_input_file(path: &Path, max_bytes: u64) -> std::io::Result<()> {
    let meta = std::fs::metadata(path)?;
    if !meta.is_file() {
        return Err(not_regular(&meta));
    }
    if meta.len() > max_bytes {
        return Err(too_large(max_bytes));
    }
    Ok(())
}

/// Opens an input file of at most `max_bytes` for reading: checked before the open,
/// opened without blocking (`O_NONBLOCK`: a FIFO put in its place does not hold the
/// open), and checked again on the descriptor. Read it through `take(max_bytes + 1)`
/// (or [`read_input_file`]): a file that grows is still bounded.
pub fn open_input_file(path: &Path, max_bytes: u64) -> std::io::Result<File> {
    check_input_file(path, max_bytes)?;
    let file = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK | libc::O_NOCTTY)
        .open(path)?;
    let meta = file.metadata()?;
    if !meta.is_file() {
        return Err(not_regular(&meta));
    }
    if meta.len() > max_bytes {
        return Err(too_large(max_bytes));
    }
    Ok(file)
}

/// Reads an input file of at most `max_bytes` whole ([`open_input_file`]).
pub fn read_input_file(path: &Path, max_bytes: u64) -> std::io::Result<Vec<u8>> {
    let mut bytes = Vec::new();
    open_input_file(path, max_bytes)?
        .take(max_bytes + 1)
        .read_to_end(&mut bytes)?;
    if bytes.len() as u64 > max_bytes {
        return Err(too_large(max_bytes));
    }
    Ok(bytes)
}

/// Opens (creating it if missing) a lock file beside an output: a regular file only,
/// opened without blocking, so a FIFO or a device under the lock's name is refused
/// rather than waited on.
pub fn open_lock_file(path: &Path) -> std::io::Result<File> {
    if let Ok(meta) = std::fs::metadata(path) {
        if !meta.is_file() {
            return Err(not_regular(&meta));
        }
    }
    let file = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .custom_flags(libc::O_NONBLOCK | libc::O_NOCTTY)
        .open(path)?;
    let meta = file.metadata()?;
    if !meta.is_file() {
        return Err(not_regular(&meta));
    }
    Ok(file)
}

/// The temporary files alive in this process, for [`remove_temp_files`].
static TEMP_FILES: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());
/// Set by [`remove_temp_files`]: the process is ending, and no new temporary file may
/// be made (one made after the sweep would be left behind).
static ENDING: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

fn registry() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    TEMP_FILES.lock().unwrap_or_else(|e| e.into_inner())
}

/// A temporary file's path: removed when dropped unless it was [`persist`](Self::persist)ed
/// (renamed over its final name) or [`released`](Self::release), and removed by
/// [`remove_temp_files`] if the process is interrupted first.
#[derive(Debug)]
pub struct TempPath {
    path: Option<PathBuf>,
}

impl TempPath {
    /// Registers `path` as temporary (nothing is created). Once the process is ending
    /// ([`remove_temp_files`] was called, by a signal), the calling thread waits here for
    /// the exit instead: nothing it would write could be kept.
    pub fn new(path: impl Into<PathBuf>) -> Self {
        let path = path.into();
        let mut files = registry();
        while ENDING.load(std::sync::atomic::Ordering::SeqCst) {
            drop(files);
            std::thread::sleep(std::time::Duration::from_secs(1));
            files = registry();
        }
        files.push(path.clone());
        Self { path: Some(path) }
    }

    pub fn path(&self) -> &Path {
        self.path.as_deref().unwrap_or(Path::new(""))
    }

    /// Renames the file over `to`; on failure the file is removed.
    pub fn persist(mut self, to: &Path) -> std::io::Result<()> {
        let from = self.path.take().unwrap_or_default();
        unregister(&from);
        std::fs::rename(&from, to).inspect_err(|_| {
            let _ = std::fs::remove_file(&from);
        })
    }

    /// Stops tracking the file without removing it (it has been linked into place by
    /// other means, or removed already).
    pub fn release(mut self) -> PathBuf {
        let path = self.path.take().unwrap_or_default();
        unregister(&path);
        path
    }
}

fn unregister(path: &Path) {
    let mut files = registry();
    if let Some(i) = files.iter().rposition(|p| p == path) {
        files.swap_remove(i);
    }
}

impl Drop for TempPath {
    fn drop(&mut self) {
        if let Some(path) = self.path.take() {
            let _ = std::fs::remove_file(&path);
            unregister(&path);
        }
    }
}

/// Whether [`remove_temp_files`] was called: the process is ending on a signal, and
/// what fails in it now (a temporary file swept away) is the signal's doing, not an
/// error to report.
pub fn process_ending() -> bool {
    ENDING.load(std::sync::atomic::Ordering::SeqCst)
}

/// Removes every temporary file still alive, for a SIGINT/SIGTERM handler before the
/// process exits: no new temporary file can be made after it is called, and the sweep is
/// made twice, 50 ms apart, so that a file registered but not yet created at the first
/// is gone too. Returns how many were removed.
pub fn remove_temp_files() -> usize {
    ENDING.store(true, std::sync::atomic::Ordering::SeqCst);
    let sweep = || {
        registry()
            .iter()
            .filter(|p| std::fs::remove_file(p).is_ok())
            .count()
    };
    let first = sweep();
    std::thread::sleep(std::time::Duration::from_millis(50));
    first + sweep()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("coincide-arm-files-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir.join(name)
    }

    #[test]
    fn a_fifo_or_a_device_is_refused_without_blocking() {
        let fifo = scratch("pipe");
        let _ = std::fs::remove_file(&fifo);
        let status = std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap();
        assert!(status.success());
        let e = read_input_file(&fifo, 1024).unwrap_err();
        assert!(e.to_string().contains("FIFO"), "{e}");
        let e = open_lock_file(&fifo).unwrap_err();
        assert!(e.to_string().contains("FIFO"), "{e}");
        let e = read_input_file(Path::new("/dev/zero"), 1024).unwrap_err();
        assert!(e.to_string().contains("character device"), "{e}");
        let link = scratch("zero.jsonl");
        let _ = std::fs::remove_file(&link);
        std::os::unix::fs::symlink("/dev/zero", &link).unwrap();
        let e = read_input_file(&link, 1024).unwrap_err();
        assert!(e.to_string().contains("character device"), "{e}");
    }

    #[test]
    fn a_regular_file_reads_within_its_bound() {
        let f = scratch("small.txt");
        std::fs::write(&f, b"12345").unwrap();
        assert_eq!(read_input_file(&f, 5).unwrap(), b"12345");
        assert!(read_input_file(&f, 4)
            .unwrap_err()
            .to_string()
            .contains("larger"));
    }

    #[test]
    fn a_temporary_file_is_removed_unless_persisted() {
        let (a, b) = (scratch("a.partial"), scratch("b.final"));
        {
            let t = TempPath::new(&a);
            std::fs::write(t.path(), b"x").unwrap();
        }
        assert!(!a.exists(), "dropped: removed");
        let t = TempPath::new(&a);
        std::fs::write(t.path(), b"y").unwrap();
        t.persist(&b).unwrap();
        assert_eq!(std::fs::read(&b).unwrap(), b"y");
        // The signal handler's sweep (`remove_temp_files`) ends the process's temporary
        // files for good, so it is tested in a process of its own: the binary's
        // `sigterm_*` tests.
        let t = TempPath::new(scratch("c.partial"));
        std::fs::write(t.path(), b"z").unwrap();
        let c = t.path().to_path_buf();
        assert!(registry().contains(&c), "registered while it lives");
        drop(t);
        assert!(!c.exists() && !registry().contains(&c));
    }
}
