//! Writing output files so that a failed or interrupted command leaves nothing behind and a
//! user's other files are never damaged.
//!
//! - A regular file (new or existing) is written to a temporary file beside it, synced, and
//!   renamed over it only once complete ([`write()`], or [`stage`] then [`Staged::commit`] for
//!   several outputs that land together).
//! - **Symlinks are followed**: the file a link points to is replaced and the link stays a
//!   link (as `cp` and editors do). A dangling link is refused: creating its target could
//!   land anywhere.
//! - **Devices and FIFOs are written through** (`-o /dev/null`, `-o /dev/stdout`, a named
//!   pipe): opened for writing and written, never replaced by a regular file.
//! - A directory or a socket is refused.
//! - An output that is the same file as one of the command's inputs is refused
//!   ([`refuse_same`]), whatever path names it (links, `./`, `..`).
//! - Temporary files are registered while they exist; [`install_signal_cleanup`] makes
//!   Ctrl-C and SIGTERM delete them before the process exits.

use std::fs::{self, OpenOptions};
use std::io::Write;
use std::os::unix::fs::{FileTypeExt, MetadataExt, OpenOptionsExt};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use anyhow::{bail, Context};

/// Temporary files (and directories) that exist now, deleted by the signal handler.
static LIVE: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());
/// Child processes to kill on a signal (QEMU under `--link qemu`).
static CHILDREN: Mutex<Vec<u32>> = Mutex::new(Vec::new());

fn live() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    LIVE.lock().unwrap_or_else(|e| e.into_inner())
}

/// Deletes every registered temporary file and directory and kills registered children on
/// SIGINT, SIGTERM or SIGHUP, then exits with 128 + 2 (as a shell reports an interrupted
/// command). Call once, early in `main`.
pub fn install_signal_cleanup() -> anyhow::Result<()> {
    ctrlc::set_handler(|| {
        remove_temporaries();
        std::process::exit(130);
    })
    .context("installing the Ctrl-C handler")
}

/// Deletes the temporary files of outputs not yet committed and the registered temporary
/// directories, and kills the registered children (what the signal handler does).
pub fn remove_temporaries() {
    for p in live().drain(..) {
        if p.is_dir() {
            let _ = fs::remove_dir_all(p);
        } else {
            let _ = fs::remove_file(p);
        }
    }
    let children: Vec<u32> = CHILDREN
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .drain(..)
        .collect();
    for pid in children {
        if let Some(pid) = i32::try_from(pid)
            .ok()
            .and_then(rustix::process::Pid::from_raw)
        {
            let _ = rustix::process::kill_process(pid, rustix::process::Signal::KILL);
        }
    }
}

/// Registers a temporary directory for removal on a signal (until [`forget_temporary`]).
pub fn register_temporary(dir: &Path) {
    live().push(dir.to_path_buf());
}

/// Takes a path back from the signal handler's list (it was removed normally).
pub fn forget_temporary(dir: &Path) {
    forget(dir);
}

/// Registers a child process to kill on a signal (`on`), or takes it back.
pub fn register_child(pid: u32, on: bool) {
    let mut c = CHILDREN.lock().unwrap_or_else(|e| e.into_inner());
    c.retain(|&p| p != pid);
    if on {
        c.push(pid);
    }
}

/// An output ready to be put in place; dropped without [`Staged::commit`], it leaves nothing.
#[must_use = "an output is only written by commit"]
pub struct Staged {
    /// A complete temporary file, renamed over `target` by commit.
    tmp: Option<tempfile::NamedTempFile>,
    target: PathBuf,
    /// For a device or FIFO: the bytes commit writes to it.
    through: Option<Vec<u8>>,
    /// The path the user gave, for messages.
    shown: PathBuf,
}

impl Staged {
    /// Puts the output in place: renames the temporary file over its target, or writes the
    /// bytes through to a device or FIFO.
    pub fn commit(mut self) -> anyhow::Result<()> {
        if let Some(bytes) = self.through.take() {
            return OpenOptions::new()
                .write(true)
                .open(&self.shown)
                .and_then(|mut f| f.write_all(&bytes).and_then(|()| f.flush()))
                .with_context(|| format!("{}: cannot write", self.shown.display()));
        }
        let Some(tmp) = self.tmp.take() else {
            return Ok(());
        };
        let tmp_path = tmp.path().to_path_buf();
        let r = tmp.persist(&self.target);
        forget(&tmp_path);
        r.map(drop)
            .with_context(|| format!("{}: cannot rename into place", self.shown.display()))
    }
}

impl Drop for Staged {
    fn drop(&mut self) {
        // The temporary file deletes itself when `tmp` drops, right after this.
        if let Some(t) = &self.tmp {
            forget(t.path());
        }
    }
}

fn forget(p: &Path) {
    live().retain(|q| q != p);
}

/// Writes `bytes` to `path` (see the module docs for what kind of path gets what).
pub fn write(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    stage(path, bytes)?.commit()
}

/// Prepares `bytes` for `path` without touching `path` yet.
pub fn stage(path: &Path, bytes: &[u8]) -> anyhow::Result<Staged> {
    let shown = path.to_path_buf();
    let target = match fs::metadata(path) {
        Ok(m) => {
            let t = m.file_type();
            if t.is_dir() {
                bail!("{}: is a directory, expected a file name", path.display());
            }
            if t.is_char_device() || t.is_block_device() || t.is_fifo() {
                return Ok(Staged {
                    tmp: None,
                    target: path.to_path_buf(),
                    through: Some(bytes.to_vec()),
                    shown,
                });
            }
            if t.is_socket() {
                bail!("{}: is a socket, expected a file name", path.display());
            }
            // A regular file, maybe behind symlinks: replace the file, keep the links.
            fs::canonicalize(path).with_context(|| format!("{}: cannot resolve", path.display()))?
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            if fs::symlink_metadata(path).is_ok() {
                bail!(
                    "{}: is a symbolic link to a file that does not exist; refusing to create its target (give the target's path)",
                    path.display()
                );
            }
            path.to_path_buf()
        }
        Err(e) => return Err(e).with_context(|| format!("{}: cannot read", path.display())),
    };
    let dir = match target.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    // Like any new file (0666 less the umask), not tempfile's private 0600: the outputs are
    // meant to be read by other tools and users.
    // The name is registered before the file exists, so a signal at any moment finds it.
    let mut tmp = tempfile::Builder::new()
        .prefix(".host-tools-")
        .make_in(&dir, |p| {
            live().push(p.to_path_buf());
            OpenOptions::new()
                .write(true)
                .create_new(true)
                .mode(0o666)
                .open(p)
                .inspect_err(|_| forget(p))
        })
        .with_context(|| format!("{}: cannot create a temporary file", dir.display()))?;
    if let Err(e) = tmp.write_all(bytes).and_then(|()| tmp.as_file().sync_all()) {
        forget(tmp.path());
        return Err(e).with_context(|| format!("{}: cannot write", shown.display()));
    }
    Ok(Staged {
        tmp: Some(tmp),
        target,
        through: None,
        shown,
    })
}

/// Removes the files of `dir` whose names `ours` claims (a command's own outputs of an
/// earlier run), leaving every other file; returns how many went.
pub fn remove_own(dir: &Path, ours: impl Fn(&str) -> bool) -> anyhow::Result<usize> {
    let mut removed = 0;
    for e in fs::read_dir(dir).with_context(|| format!("{}: cannot list", dir.display()))? {
        let e = e.with_context(|| format!("{}: cannot list", dir.display()))?;
        if e.file_name().to_str().is_some_and(&ours) {
            fs::remove_file(e.path())
                .with_context(|| format!("{}: cannot remove", e.path().display()))?;
            removed += 1;
        }
    }
    Ok(removed)
}

/// Refuses an output that is the same file as an input (`what` names the input for the
/// message, e.g. "the city file").
pub fn refuse_same(output: &Path, inputs: &[(&str, &Path)]) -> anyhow::Result<()> {
    let Ok(out) = fs::metadata(output) else {
        return Ok(());
    };
    if !out.file_type().is_file() {
        return Ok(());
    }
    for (what, input) in inputs {
        if let Ok(m) = fs::metadata(input) {
            if m.dev() == out.dev() && m.ino() == out.ino() {
                bail!(
                    "{}: is {what} ({}); refusing to overwrite an input with the output: give another output path",
                    output.display(),
                    input.display()
                );
            }
        }
    }
    Ok(())
}

/// What names one output file, whatever path a user gave for it: an existing regular file's
/// device and inode, or a file yet to be made by its directory's real path and its name.
#[derive(PartialEq, Eq)]
enum FileId {
    Inode(u64, u64),
    Path(PathBuf),
}

/// The file `path` names, `None` for a device or FIFO (written through, so two outputs may
/// share `/dev/null`) or what cannot be resolved (writing it fails with its own message).
fn file_id(path: &Path) -> Option<FileId> {
    match fs::metadata(path) {
        Ok(m) if m.file_type().is_file() => Some(FileId::Inode(m.dev(), m.ino())),
        Ok(_) => None,
        Err(_) => {
            // The nearest ancestor that exists, resolved, and the rest of the path (its
            // folders may be made by the command, as `--psi-dir` is).
            let abs = std::path::absolute(path).ok()?;
            let mut rest = Vec::new();
            let mut at = abs.as_path();
            loop {
                if let Ok(real) = fs::canonicalize(at) {
                    let id = rest.iter().rev().fold(real, |p: PathBuf, c| p.join(c));
                    return Some(FileId::Path(id));
                }
                rest.push(at.file_name()?.to_os_string());
                at = at.parent()?;
            }
        }
    }
}

/// Refuses two outputs of one command on one file (`outputs`: the option naming each and
/// its path), whatever paths name it (links, `./`, `..`): the second would replace the
/// first.
pub fn refuse_shared(outputs: &[(&str, &Path)]) -> anyhow::Result<()> {
    let ids: Vec<_> = outputs.iter().map(|(_, p)| file_id(p)).collect();
    for (j, b) in ids.iter().enumerate() {
        let Some(b) = b else { continue };
        if let Some(i) = ids[..j].iter().position(|a| a.as_ref() == Some(b)) {
            let ((wa, pa), (wb, pb)) = (outputs[i], outputs[j]);
            bail!(
                "{}: {wb} is the same file as {wa} ({}); one would replace the other: give each output its own path",
                pb.display(),
                pa.display()
            );
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_outputs_on_one_file_are_refused_whatever_path_names_it() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        let a = d.join("a.json");
        let dotted = d.join(".").join("a.json");
        // Not there yet: the same directory and name.
        let e = refuse_shared(&[("--json", &a), ("--geojson", &dotted)]).unwrap_err();
        assert!(
            format!("{e}").contains("--geojson is the same file as --json"),
            "{e}"
        );
        // There, and named through a link.
        fs::write(&a, b"x").unwrap();
        let link = d.join("l.json");
        std::os::unix::fs::symlink(&a, &link).unwrap();
        assert!(refuse_shared(&[("--log", &a), ("--journal", &link)]).is_err());
        assert!(refuse_shared(&[("--log", &a), ("--journal", &d.join("b"))]).is_ok());
        // In a folder yet to be made.
        let (n, m) = (d.join("new/x.npy"), d.join("new/./x.npy"));
        assert!(refuse_shared(&[("-o", &n), ("--psi-dir", &m)]).is_err());
        // Devices are written through: two outputs may both go to /dev/null.
        let null = Path::new("/dev/null");
        assert!(refuse_shared(&[("--json", null), ("--geojson", null)]).is_ok());
    }
}
