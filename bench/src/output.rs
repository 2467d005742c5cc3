//! Where an output goes, and writing it without destroying what is at its path: a regular file
//! (or a path that does not exist yet) is written under a temporary name beside it and renamed
//! into place, so that it is whole or absent; a symlink is followed and its target treated so (the
//! link stays); a FIFO, a character device or `-` (stdout) is written straight into, as a shell
//! redirection would. Every output's folder is checked before anything runs.

use crate::exit::UsageError;
use anyhow::{Context, Result};
use std::io::Write;
use std::os::unix::fs::FileTypeExt;
use std::path::{Path, PathBuf};

/// Set once an output of the command writes to stdout (`-`): the text for a person then goes to
/// stderr, so that stdout carries the data alone.
static STDOUT_TAKEN: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Says that an output writes to stdout: [`print`] then writes to stderr.
pub fn take_stdout() {
    STDOUT_TAKEN.store(true, std::sync::atomic::Ordering::Relaxed);
}

/// The first failure to write the text for a person to stdout other than its reader going away
/// (a full disk, an I/O error): the command goes on, and ends with exit 1 naming it.
static PRINT_FAILED: std::sync::OnceLock<String> = std::sync::OnceLock::new();

/// Prints text for a person: to stdout, or to stderr when an output writes its data there. A
/// reader that went away (`| head`) is not an error: the rest of the text is dropped, as `yes |
/// head` drops it, and the command goes on (its files, its report, its exit status). Any other
/// failure (`> /dev/full`) is kept for [`print_failure`]: the command goes on to write its other
/// outputs, then fails.
pub fn print(text: &str) {
    let (written, to) = match STDOUT_TAKEN.load(std::sync::atomic::Ordering::Relaxed) {
        true => (std::io::stderr().lock().write_all(text.as_bytes()), "stderr"),
        false => {
            (std::io::stdout().lock().write_all(text.as_bytes()).and_then(|()| std::io::stdout().flush()), "stdout")
        }
    };
    if let Err(e) = written
        && e.kind() != std::io::ErrorKind::BrokenPipe
    {
        let _ = PRINT_FAILED.set(format!("writing the summary to {to}: {e}; the summary is lost"));
    }
}

/// The failure [`print`] met, if any, as the command's error (exit 1).
pub fn print_failure() -> Result<()> {
    match PRINT_FAILED.get() {
        Some(why) => Err(anyhow::anyhow!("{why}")),
        None => Ok(()),
    }
}

/// What writing to a path means.
#[derive(Debug, PartialEq, Eq)]
pub enum Target {
    /// A regular file, or nothing yet: through a temporary name and a rename.
    File(PathBuf),
    /// A FIFO or a character device: opened and written, never replaced.
    Stream(PathBuf),
    /// `-`.
    Stdout,
}

impl Target {
    /// The path a file beside this one would take its name from (None for a stream).
    pub fn file(&self) -> Option<&Path> {
        match self {
            Target::File(path) => Some(path),
            _ => None,
        }
    }
}

/// What `path` names once its symlinks are followed (a dangling link names its target). A path
/// through a process's open files (`/dev/stdout`, `/dev/fd/N`, `/proc/self/fd/N`) is that open
/// file, written into as a shell redirection would, never replaced: the standard output's is
/// [`Target::Stdout`] (so that two outputs on it are refused and the summary goes to stderr).
pub fn target(path: &Path) -> Result<Target> {
    if path == Path::new("-") {
        return Ok(Target::Stdout);
    }
    let given = path;
    let mut path = path.to_path_buf();
    for _ in 0..40 {
        if let Some(fd) = open_file_number(&path) {
            return Ok(if fd == 1 { Target::Stdout } else { Target::Stream(given.to_path_buf()) });
        }
        match std::fs::symlink_metadata(&path) {
            Ok(m) if m.file_type().is_symlink() => {
                let to = std::fs::read_link(&path).with_context(|| format!("reading the link {}", path.display()))?;
                path = path.parent().map_or_else(|| to.clone(), |dir| dir.join(&to));
            }
            Ok(m) if m.is_dir() => anyhow::bail!("{} is a folder", path.display()),
            Ok(m) if m.file_type().is_fifo() || m.file_type().is_char_device() => return Ok(Target::Stream(path)),
            Ok(m) if m.file_type().is_block_device() || m.file_type().is_socket() => {
                anyhow::bail!("{} is a block device or a socket, not a file", path.display())
            }
            _ => return Ok(Target::File(path)),
        }
    }
    anyhow::bail!("{}: too many levels of symbolic links", path.display())
}

/// N of `/dev/fd/N` or `/proc/self/fd/N` (this process's own open file N).
fn open_file_number(path: &Path) -> Option<u32> {
    let text = path.to_str()?;
    let number = text.strip_prefix("/dev/fd/").or_else(|| text.strip_prefix("/proc/self/fd/"))?;
    number.parse().ok()
}

/// An output as the user gave it: `--csv out.csv`, `--rerun save=run.rrd`.
pub fn given(flag: &str, path: &Path) -> String {
    match flag.ends_with('=') {
        true => format!("{flag}{}", path.display()),
        false => format!("{flag} {}", path.display()),
    }
}

/// Refuses, before anything runs, an output `flag` cannot write to `path`: its folder is
/// missing or not writable, or the path is a folder (exit 2, naming the flag).
pub fn check(flag: &str, path: &Path) -> Result<(), UsageError> {
    let refuse = |why: String| UsageError::Message(format!("{}: {why}", given(flag, path)));
    match target(path).map_err(|e| refuse(format!("{e:#}")))? {
        Target::Stdout | Target::Stream(_) => Ok(()),
        Target::File(file) => {
            let folder = match file.parent() {
                Some(dir) if !dir.as_os_str().is_empty() => dir.to_path_buf(),
                _ => PathBuf::from("."),
            };
            if !folder.is_dir() {
                return Err(refuse(format!("the folder {} does not exist", folder.display())));
            }
            let c = std::ffi::CString::new(folder.as_os_str().as_encoded_bytes()).map_err(|e| refuse(e.to_string()))?;
            // SAFETY: a valid C string; access has no other precondition.
            if unsafe { libc::access(c.as_ptr(), libc::W_OK | libc::X_OK) } != 0 {
                return Err(refuse(format!("the folder {} is not writable", folder.display())));
            }
            Ok(())
        }
    }
}

/// Refuses, before anything runs, an output folder `flag` would replace as a whole when that would
/// destroy something: a path that is not a folder, a folder holding files but not `marker` (so
/// not an earlier output of the command), the current folder or one above it, or a folder that
/// holds one of `forbidden` (the plan and the files it reads), at any depth; and a folder whose
/// parent (where the new one is made first) is missing or read-only.
pub fn check_out_dir(flag: &str, path: &Path, marker: &str, forbidden: &[&Path]) -> Result<(), UsageError> {
    let refuse = |why: String| UsageError::Message(format!("{flag} {}: {why}; nothing was run", path.display()));
    if let Ok(m) = std::fs::symlink_metadata(path) {
        if !m.is_dir() {
            return Err(refuse("exists and is not a folder (it would be replaced by one)".into()));
        }
        let real = std::fs::canonicalize(path).map_err(|e| refuse(e.to_string()))?;
        let cwd = std::env::current_dir().and_then(std::fs::canonicalize).map_err(|e| refuse(e.to_string()))?;
        if cwd.starts_with(&real) {
            return Err(refuse("is the current folder or one above it, which the results would replace".into()));
        }
        if let Some(held) = forbidden.iter().find(|f| std::fs::canonicalize(f).is_ok_and(|f| f.starts_with(&real))) {
            return Err(refuse(format!(
                "holds {}, which the plan reads, and the results would replace it",
                held.display()
            )));
        }
        let holds_files = std::fs::read_dir(&real).map_err(|e| refuse(e.to_string()))?.next().is_some();
        if holds_files && !real.join(marker).exists() {
            return Err(refuse(format!(
                "holds files but no {marker}, so it is not an earlier output of this command, and it would be replaced"
            )));
        }
    }
    let parent = match path.parent() {
        Some(dir) if !dir.as_os_str().is_empty() => dir.to_path_buf(),
        _ => PathBuf::from("."),
    };
    check(flag, &parent.join("x"))
        .map_err(|_| refuse(format!("its folder {} is missing or not writable", parent.display())))
}

/// Writes what `fill` writes to `path`, as [`target`] says (a file whole or not at all).
pub fn write(path: &Path, fill: impl FnOnce(&mut dyn Write) -> std::io::Result<()>) -> Result<()> {
    let mut out = Streamed::open(path)?;
    if let Err(e) = fill(&mut out) {
        return Err(e).with_context(|| format!("writing {}", out.destination().display()));
    }
    out.commit()
}

/// An output written as it comes (a long run's CSV, its .hlog files), buffered: a file under a
/// temporary name beside it until [`Streamed::commit`] renames it into place (dropped
/// uncommitted, the temporary file is removed); a FIFO, a device or stdout written straight into.
pub struct Streamed {
    sink: Sink,
}

enum Sink {
    /// Stdout, and whether its reader went away (what comes after is dropped).
    Stdout(std::io::BufWriter<ClosableStdout>),
    Stream(std::io::BufWriter<std::fs::File>, PathBuf),
    /// The temporary file, its path and the final one.
    File(Option<std::io::BufWriter<std::fs::File>>, PathBuf, PathBuf),
}

impl Streamed {
    pub fn open(path: &Path) -> Result<Streamed> {
        Streamed::with_buffer(path, 64 * 1024)
    }

    /// As [`Streamed::open`], with a buffer of `buffer_bytes` (a small one for a file written a
    /// few hundred bytes at a time, so that its buffer is all in use from the start: a long run's
    /// memory then does not grow as it fills).
    pub fn with_buffer(path: &Path, buffer_bytes: usize) -> Result<Streamed> {
        let sink = match target(path)? {
            Target::Stdout => {
                take_stdout();
                Sink::Stdout(std::io::BufWriter::with_capacity(buffer_bytes, ClosableStdout { closed: false }))
            }
            Target::Stream(stream) => {
                // Appended to: an open file reached through /dev/fd (`2> log`) keeps what its
                // process wrote before (a FIFO or a device is the same either way).
                let file = std::fs::OpenOptions::new()
                    .append(true)
                    .open(&stream)
                    .with_context(|| format!("opening {}", stream.display()))?;
                Sink::Stream(std::io::BufWriter::with_capacity(buffer_bytes, file), stream)
            }
            Target::File(file) => {
                let tmp = PathBuf::from(format!("{}.tmp-{}", file.display(), std::process::id()));
                let f = std::fs::File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
                Sink::File(Some(std::io::BufWriter::with_capacity(buffer_bytes, f)), tmp, file)
            }
        };
        Ok(Streamed { sink })
    }

    /// What is being written, as the user knows it: the file (not its temporary name), the
    /// stream, or `-`.
    pub fn destination(&self) -> &Path {
        match &self.sink {
            Sink::Stdout(_) => Path::new("-"),
            Sink::Stream(_, path) | Sink::File(_, _, path) => path,
        }
    }

    /// Flushes, and puts a file under its final name.
    pub fn commit(mut self) -> Result<()> {
        match &mut self.sink {
            Sink::Stdout(out) => out.flush().context("writing to stdout"),
            Sink::Stream(out, path) => out.flush().with_context(|| format!("writing {}", path.display())),
            Sink::File(out, tmp, file) => {
                let synced = match out.take() {
                    Some(out) => out.into_inner().map_err(|e| e.into_error()).and_then(|f| f.sync_data()),
                    None => Ok(()),
                };
                let done = synced.with_context(|| format!("writing {}", file.display())).and_then(|()| {
                    std::fs::rename(&tmp, &file).with_context(|| format!("renaming to {}", file.display()))
                });
                if done.is_err() {
                    let _ = std::fs::remove_file(&tmp);
                }
                done
            }
        }
    }
}

impl Write for Streamed {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        match &mut self.sink {
            Sink::Stdout(out) => out.write(buf),
            Sink::Stream(out, _) | Sink::File(Some(out), _, _) => out.write(buf),
            Sink::File(None, _, _) => Err(std::io::Error::other("written after its commit")),
        }
    }

    fn flush(&mut self) -> std::io::Result<()> {
        match &mut self.sink {
            Sink::Stdout(out) => out.flush(),
            Sink::Stream(out, _) | Sink::File(Some(out), _, _) => out.flush(),
            Sink::File(None, _, _) => Ok(()),
        }
    }
}

/// Stdout, whose reader may go away before the end (`hil-bench sim --csv - | head`): from then
/// on what is written is dropped, and the run goes on.
struct ClosableStdout {
    closed: bool,
}

impl ClosableStdout {
    fn unless_closed(&mut self, done: std::io::Result<usize>, len: usize) -> std::io::Result<usize> {
        match done {
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => {
                self.closed = true;
                Ok(len)
            }
            done => done,
        }
    }
}

impl Write for ClosableStdout {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        if self.closed {
            return Ok(buf.len());
        }
        let done = std::io::stdout().lock().write(buf);
        self.unless_closed(done, buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        if self.closed {
            return Ok(());
        }
        let done = std::io::stdout().lock().flush().map(|()| 0);
        self.unless_closed(done, 0).map(|_| ())
    }
}

impl Drop for Streamed {
    fn drop(&mut self) {
        // Not committed (an error on the way): the temporary file goes, the old file stays.
        if let Sink::File(out @ Some(_), tmp, _) = &mut self.sink {
            drop(out.take());
            let _ = std::fs::remove_file(tmp);
        }
    }
}

/// A lock on an output folder for one command's run (`test --out DIR`): `DIR.lock` beside the
/// folder (which is replaced as a whole, so the lock cannot live in it), held with flock(2), so
/// the kernel lets it go when its holder dies however it dies; the file holds the holder's pid.
/// Removed when dropped.
pub struct OutLock {
    /// Held open: the lock lasts as long as the descriptor.
    _file: std::fs::File,
    path: PathBuf,
}

impl OutLock {
    /// Takes the lock, or refuses (exit 2) naming the pid that holds it; a lock file left by a
    /// process that died is taken over and said on stderr.
    pub fn take(flag: &str, dir: &Path) -> Result<OutLock> {
        use std::io::{Read, Seek};
        use std::os::fd::AsRawFd;
        let name = dir.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_else(|| "out".into());
        let path = dir.with_file_name(format!("{name}.lock"));
        let refuse = |why: String| UsageError::Message(format!("{flag} {}: {why}; nothing was run", dir.display()));
        loop {
            let mut file = std::fs::OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .open(&path)
                .map_err(|e| refuse(format!("cannot open its lock {}: {e}", path.display())))?;
            let mut holder = String::new();
            // SAFETY: flock on a descriptor this function owns.
            let locked = unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } == 0;
            let _ = file.read_to_string(&mut holder);
            let holder = holder.trim().to_string();
            if !locked {
                let who = if holder.is_empty() { "another command".to_string() } else { format!("pid {holder}") };
                return Err(refuse(format!(
                    "another `hil-bench test` ({who}) is writing into it (its lock {}); wait for it, or give another --out",
                    path.display()
                ))
                .into());
            }
            // The file may have been removed (its holder finished) between the open and the lock:
            // then this lock is on a file nobody else sees; open again.
            let same = |a: &std::fs::Metadata, b: &std::fs::Metadata| {
                use std::os::unix::fs::MetadataExt;
                a.ino() == b.ino() && a.dev() == b.dev()
            };
            match (file.metadata(), std::fs::metadata(&path)) {
                (Ok(held), Ok(named)) if same(&held, &named) => {}
                _ => continue,
            }
            if !holder.is_empty() {
                eprintln!(
                    "hil-bench: {flag} {}: took over the lock {} left by pid {holder}, which no longer runs",
                    dir.display(),
                    path.display()
                );
            }
            file.set_len(0)?;
            file.rewind()?;
            write!(file, "{}", std::process::id())?;
            return Ok(OutLock { _file: file, path });
        }
    }
}

impl Drop for OutLock {
    fn drop(&mut self) {
        // Removed while still held: a second command waiting on the old file opens again.
        let _ = std::fs::remove_file(&self.path);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_symlink_is_followed_and_a_fifo_or_device_is_a_stream() {
        let dir = std::env::temp_dir().join(format!("hil-output-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let real = dir.join("real.csv");
        let link = dir.join("link.csv");
        let _ = std::fs::remove_file(&link);
        std::os::unix::fs::symlink("real.csv", &link).unwrap();
        assert_eq!(target(&link).unwrap(), Target::File(real.clone()), "a dangling link names its target");
        write(&link, |w| w.write_all(b"x\n")).unwrap();
        assert!(std::fs::symlink_metadata(&link).unwrap().file_type().is_symlink(), "the link stays");
        assert_eq!(std::fs::read(&real).unwrap(), b"x\n");
        assert_eq!(target(Path::new("/dev/null")).unwrap(), Target::Stream(PathBuf::from("/dev/null")));
        write(Path::new("/dev/null"), |w| w.write_all(b"into the void")).unwrap();
        assert!(std::fs::metadata("/dev/null").unwrap().file_type().is_char_device(), "/dev/null stays a device");
        assert_eq!(target(Path::new("-")).unwrap(), Target::Stdout);
        assert!(check("--csv", &dir.join("missing/x.csv")).unwrap_err().to_string().contains("does not exist"));
        assert!(check("--csv", &dir).unwrap_err().to_string().contains("is a folder"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
