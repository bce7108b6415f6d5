//! Atomic file replacement: readers see either the complete old file or the complete new one.
//!
//! [`write_atomic`] writes into a temporary file in the target's directory, fsyncs it, renames it
//! over the target (atomic on POSIX file systems) and fsyncs the directory so the rename itself
//! survives a crash. On any error the temporary file is removed.
//!
//! Every temporary file being written is listed in a process-wide registry, so that a signal
//! handler can remove them before the process exits: [`remove_temp_files_in_progress`] (the
//! `shadow-volume` tool calls it on SIGINT, SIGTERM and SIGHUP).
//!
//! A process killed mid-write (SIGKILL, power loss) cannot clean up, so it may leave a temporary
//! file behind. Temporary names are recognisable — `.<target name>.tmp.<pid>.<n>` — so
//! [`is_temp_name`] and [`stray_temp_files`] can find them; nothing in this crate ever loads one.
//! The next [`AtomicFile::create`] for the same target removes those whose process is gone
//! ([`clear_stale_temp_files`]; Linux only, where `/proc/<pid>` tells; elsewhere they stay).

use std::ffi::OsStr;
use std::fs::{self, File, OpenOptions};
use std::io;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

/// Marks a temporary file, between the target's name and the pid.
const TEMP_MARK: &str = ".tmp.";

static COUNTER: AtomicU64 = AtomicU64::new(0);

/// The temporary files this process is writing, for [`remove_temp_files_in_progress`].
static IN_PROGRESS: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

fn in_progress() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    // A panic while holding the lock leaves the list itself intact.
    IN_PROGRESS.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

fn forget(temp: &Path) {
    let mut list = in_progress();
    if let Some(k) = list.iter().position(|p| p == temp) {
        list.swap_remove(k);
    }
}

/// Removes every temporary file this process is writing (an [`AtomicFile`] not yet committed or
/// dropped) and returns how many it removed. For a signal handler that is about to exit the
/// process: the targets keep their old content, and nothing is left behind. The writers' later
/// commits fail, so call it only when the process is going away.
pub fn remove_temp_files_in_progress() -> usize {
    let list = std::mem::take(&mut *in_progress());
    list.iter().filter(|temp| fs::remove_file(temp).is_ok()).count()
}

/// Removes the temporary files left next to `path` by processes that are gone (killed
/// mid-write), and returns them. A temporary file's name holds its writer's pid; on Linux the
/// writer is gone when `/proc/<pid>` is absent. Elsewhere, or without `/proc`, nothing is
/// removed. Pids are those of this host (and PID namespace): on a file system shared between
/// hosts or containers, a file of a writer elsewhere may look stale, so give each writer its own
/// target name there (as `bake --shard` does with `{shard}`).
pub fn clear_stale_temp_files(path: &Path) -> io::Result<Vec<PathBuf>> {
    if !cfg!(target_os = "linux") || !Path::new("/proc/self").exists() {
        return Ok(Vec::new());
    }
    let own = std::process::id();
    let mut removed = Vec::new();
    for temp in stray_temp_files(path)? {
        let Some(pid) = temp_pid(&temp) else { continue };
        if pid != own && !Path::new("/proc").join(pid.to_string()).exists() && fs::remove_file(&temp).is_ok() {
            removed.push(temp);
        }
    }
    Ok(removed)
}

/// The writer's pid in a temporary file's name (`.<name>.tmp.<pid>.<n>`).
fn temp_pid(temp: &Path) -> Option<u32> {
    let name = temp.file_name()?.to_str()?;
    let rest = &name[name.rfind(TEMP_MARK)? + TEMP_MARK.len()..];
    rest.split('.').next()?.parse().ok()
}

/// Writes `path` atomically: `write` fills a fresh temporary file in the same directory, which then
/// replaces `path` in one rename. `path` keeps its old content if anything fails.
///
/// ```
/// use std::io::Write;
/// use shadow_volume::bake::atomic::write_atomic;
///
/// let dir = tempfile::tempdir()?;
/// let path = dir.path().join("hello.txt");
/// write_atomic(&path, |file| file.write_all(b"hello"))?;
/// assert_eq!(std::fs::read(&path)?, b"hello");
/// # Ok::<(), std::io::Error>(())
/// ```
pub fn write_atomic<E, F>(path: &Path, write: F) -> Result<(), E>
where
    E: From<io::Error>,
    F: FnOnce(&mut File) -> Result<(), E>,
{
    let mut file = AtomicFile::create(path)?;
    write(&mut file.file)?;
    Ok(file.commit()?)
}

/// A file being written in place of `target`: a fresh temporary file in the same directory that
/// [`AtomicFile::commit`] fsyncs and renames over the target. Dropped without a commit (an error,
/// a panic), it removes the temporary file and the target keeps its old content. For writers that
/// stream (and seek) rather than fill the file in one closure, as [`write_atomic`] does.
///
/// ```
/// use std::io::Write;
/// use shadow_volume::bake::atomic::AtomicFile;
///
/// let dir = tempfile::tempdir()?;
/// let path = dir.path().join("hello.txt");
/// let mut file = AtomicFile::create(&path)?;
/// file.write_all(b"hello")?;
/// assert!(!path.exists()); // nothing is visible before the commit
/// file.commit()?;
/// assert_eq!(std::fs::read(&path)?, b"hello");
/// # Ok::<(), std::io::Error>(())
/// ```
#[derive(Debug)]
pub struct AtomicFile {
    file: File,
    temp: PathBuf,
    target: PathBuf,
    dir: PathBuf,
    committed: bool,
}

impl AtomicFile {
    /// Creates the temporary file for `path` (named `.<name>.tmp.<pid>.<n>`, next to it), after
    /// clearing stale ones of earlier writers that are gone ([`clear_stale_temp_files`]).
    pub fn create(path: impl AsRef<Path>) -> io::Result<AtomicFile> {
        let target = path.as_ref().to_path_buf();
        let (dir, name) = split(&target)?;
        // Best effort: a directory that cannot be listed fails below, with the create.
        let _ = clear_stale_temp_files(&target);
        let (temp, file) = create_temp(&dir, name)?;
        in_progress().push(temp.clone());
        Ok(AtomicFile { file, temp, target, dir, committed: false })
    }

    /// The file this one will replace.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// Fsyncs the content, renames it over the target and fsyncs the directory, so that the
    /// rename survives a crash. On error the temporary file is removed.
    pub fn commit(mut self) -> io::Result<()> {
        self.file.sync_all()?;
        fs::rename(&self.temp, &self.target)?;
        self.committed = true;
        forget(&self.temp);
        sync_dir(&self.dir)
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if !self.committed {
            // Removing a temp file that a failed rename left (or never made) is harmless.
            let _ = fs::remove_file(&self.temp);
            forget(&self.temp);
        }
    }
}

impl io::Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.file.write(buf)
    }
    fn write_all(&mut self, buf: &[u8]) -> io::Result<()> {
        self.file.write_all(buf)
    }
    fn flush(&mut self) -> io::Result<()> {
        self.file.flush()
    }
}

impl io::Seek for AtomicFile {
    fn seek(&mut self, pos: io::SeekFrom) -> io::Result<u64> {
        self.file.seek(pos)
    }
}

/// Whether `file_name` is a temporary file that [`write_atomic`] made for a target named `target`.
pub fn is_temp_name(file_name: &OsStr, target: &OsStr) -> bool {
    let (Some(name), Some(target)) = (file_name.to_str(), target.to_str()) else { return false };
    let Some(rest) = name.strip_prefix('.').and_then(|r| r.strip_prefix(target)) else { return false };
    let Some(rest) = rest.strip_prefix(TEMP_MARK) else { return false };
    let mut parts = rest.split('.');
    let numeric = |p: Option<&str>| p.is_some_and(|p| !p.is_empty() && p.bytes().all(|b| b.is_ascii_digit()));
    numeric(parts.next()) && numeric(parts.next()) && parts.next().is_none()
}

/// Temporary files left next to `path` by interrupted [`write_atomic`] calls (for example a killed
/// process). Some may belong to a write still in progress in another process.
pub fn stray_temp_files(path: &Path) -> io::Result<Vec<PathBuf>> {
    let (dir, name) = split(path)?;
    let mut found = Vec::new();
    for entry in fs::read_dir(&dir)? {
        let entry = entry?;
        if is_temp_name(&entry.file_name(), name) {
            found.push(entry.path());
        }
    }
    found.sort();
    Ok(found)
}

fn split(path: &Path) -> io::Result<(PathBuf, &OsStr)> {
    let name = path.file_name().ok_or_else(|| {
        io::Error::new(io::ErrorKind::InvalidInput, format!("{} does not name a file", path.display()))
    })?;
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    Ok((dir, name))
}

fn create_temp(dir: &Path, name: &OsStr) -> io::Result<(PathBuf, File)> {
    let pid = std::process::id();
    loop {
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let mut temp_name = std::ffi::OsString::from(".");
        temp_name.push(name);
        temp_name.push(format!("{TEMP_MARK}{pid}.{n}"));
        let temp = dir.join(temp_name);
        // create_new: never clobber another writer's temporary file.
        match OpenOptions::new().write(true).create_new(true).open(&temp) {
            Ok(file) => return Ok((temp, file)),
            Err(e) if e.kind() == io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(e),
        }
    }
}

#[cfg(unix)]
fn sync_dir(dir: &Path) -> io::Result<()> {
    File::open(dir)?.sync_all()
}

#[cfg(not(unix))]
fn sync_dir(_dir: &Path) -> io::Result<()> {
    // Directories cannot be opened for syncing on this platform; the rename is still atomic.
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    #[test]
    fn replaces_content_and_leaves_no_temp() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.svol");
        fs::write(&path, b"old").unwrap();
        write_atomic(&path, |f| f.write_all(b"new")).unwrap();
        assert_eq!(fs::read(&path).unwrap(), b"new");
        assert!(stray_temp_files(&path).unwrap().is_empty());
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn failure_keeps_old_content_and_removes_temp() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.svol");
        fs::write(&path, b"old").unwrap();
        let err = write_atomic(&path, |f| {
            f.write_all(b"partial")?;
            Err(io::Error::other("boom"))
        })
        .unwrap_err();
        assert_eq!(err.to_string(), "boom");
        assert_eq!(fs::read(&path).unwrap(), b"old");
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn temp_names_are_recognised() {
        let t = OsStr::new("a.svol");
        assert!(is_temp_name(OsStr::new(".a.svol.tmp.123.0"), t));
        assert!(!is_temp_name(OsStr::new("a.svol"), t));
        assert!(!is_temp_name(OsStr::new(".a.svol.tmp.123"), t));
        assert!(!is_temp_name(OsStr::new(".a.svol.tmp.12x.0"), t));
        assert!(!is_temp_name(OsStr::new(".b.svol.tmp.1.0"), t));
        assert!(!is_temp_name(OsStr::new(".a.svol.tmp.1.0.2"), t));
    }

    #[test]
    fn stray_temps_are_listed() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.svol");
        let stray = dir.path().join(".a.svol.tmp.99.7");
        fs::write(&stray, b"junk").unwrap();
        fs::write(dir.path().join("other"), b"x").unwrap();
        assert_eq!(stray_temp_files(&path).unwrap(), vec![stray]);
    }

    #[test]
    fn dropped_atomic_file_leaves_the_old_content_and_no_temp() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.svol");
        fs::write(&path, b"old").unwrap();
        let mut file = AtomicFile::create(&path).unwrap();
        file.write_all(b"half").unwrap();
        assert_eq!(stray_temp_files(&path).unwrap().len(), 1);
        drop(file);
        assert_eq!(fs::read(&path).unwrap(), b"old");
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn temp_pids_are_read_from_the_name() {
        assert_eq!(temp_pid(Path::new("/x/.a.tmp.b.svol.tmp.123.4")), Some(123));
        assert_eq!(temp_pid(Path::new(".a.svol")), None);
    }

    #[test]
    fn path_without_file_name_is_an_error() {
        let err = write_atomic(Path::new("/"), |_f| Ok::<(), io::Error>(())).unwrap_err();
        assert_eq!(err.kind(), io::ErrorKind::InvalidInput);
    }
}
