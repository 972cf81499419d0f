//! Reading input files so that no input can exhaust the host: every read is bounded by what
//! its format allows, and a file that never ends (`/dev/zero`, a FIFO nobody closes, a
//! device) fails with the limit named instead of growing until the machine runs out of
//! memory.
//!
//! - [`read`] and [`read_to_string`] take at most `limit` bytes and fail naming the file,
//!   what it is (`what`) and the limit when there is more.
//! - [`regular`] refuses what is not a regular file (a directory, a device, a FIFO, a socket)
//!   where only a regular file makes sense (a journal, which is read and then appended to).
//!
//! The limits are per format, next to each reader: [`limits`].

use std::fs::File;
use std::io::Read;
use std::path::Path;

use anyhow::{bail, Context};

/// The largest input each format may be, in bytes: generous for any real use, small enough
/// that a mistaken `/dev/zero` fails at once.
pub mod limits {
    /// A signing key file: 64 hexadecimal digits, with room for spaces, newlines and a `0x`.
    pub const KEY: u64 = 4 * 1024;
    /// A city file (`city.json`): 100 000 points a footprint is its largest building.
    pub const CITY: u64 = 1 << 30;
    /// A GeoJSON of building footprints.
    pub const GEOJSON: u64 = 4 << 30;
    /// A `graph.bin`: a 10 x 10 km district at 2 m cells is a few hundred MB.
    pub const GRAPH: u64 = 2 << 30;
    /// A `simulate --log` file.
    pub const LOG: u64 = 2 << 30;
    /// A QGroundControl `.plan`.
    pub const PLAN: u64 = 256 << 20;
    /// A requests CSV (`simulate --requests`).
    pub const REQUESTS: u64 = 1 << 30;
    /// A `link --commands` file of JSON lines, one command each.
    pub const COMMANDS: u64 = 256 << 20;
    /// A host journal of what a ground station accepted.
    pub const JOURNAL: u64 = 4 << 30;
}

/// Reads `path` whole, at most `limit` bytes; `what` names the kind of file in the error
/// ("graph", "key file").
pub fn read(path: &Path, limit: u64, what: &str) -> anyhow::Result<Vec<u8>> {
    let file =
        File::open(path).with_context(|| format!("{}: cannot read the {what}", path.display()))?;
    // A regular file says its size: one too large fails before a byte is read.
    if let Ok(m) = file.metadata() {
        if m.is_file() && m.len() > limit {
            return Err(too_large(path, limit, what));
        }
    }
    read_from(file, path, limit, what)
}

fn too_large(path: &Path, limit: u64, what: &str) -> anyhow::Error {
    anyhow::anyhow!(
        "{}: the {what} is larger than {limit} bytes, the most this host reads of one (is it the right file?)",
        path.display()
    )
}

/// [`read`], as UTF-8 text.
pub fn read_to_string(path: &Path, limit: u64, what: &str) -> anyhow::Result<String> {
    let bytes = read(path, limit, what)?;
    String::from_utf8(bytes).map_err(|e| {
        anyhow::anyhow!(
            "{}: the {what} is not UTF-8 text (byte {})",
            path.display(),
            e.utf8_error().valid_up_to()
        )
    })
}

/// Reads an open `file` (named `path`) to its end, at most `limit` bytes.
pub fn read_from(file: impl Read, path: &Path, limit: u64, what: &str) -> anyhow::Result<Vec<u8>> {
    let mut bytes = Vec::new();
    file.take(limit.saturating_add(1))
        .read_to_end(&mut bytes)
        .with_context(|| format!("{}: cannot read the {what}", path.display()))?;
    if bytes.len() as u64 > limit {
        return Err(too_large(path, limit, what));
    }
    Ok(bytes)
}

/// Fails unless `path` is a regular file (or does not exist yet): a directory, a device, a
/// FIFO or a socket is refused naming what it is, before anything reads or writes it.
pub fn regular(path: &Path, what: &str) -> anyhow::Result<()> {
    use std::os::unix::fs::FileTypeExt;
    let meta = match std::fs::metadata(path) {
        Ok(m) => m,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => {
            return Err(e).with_context(|| format!("{}: cannot read the {what}", path.display()))
        }
    };
    let t = meta.file_type();
    let kind = if t.is_file() {
        return Ok(());
    } else if t.is_dir() {
        "a directory"
    } else if t.is_char_device() || t.is_block_device() {
        "a device"
    } else if t.is_fifo() {
        "a FIFO"
    } else if t.is_socket() {
        "a socket"
    } else {
        "not a regular file"
    };
    bail!(
        "{}: the {what} must be a regular file, this is {kind}",
        path.display()
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_endless_file_fails_at_the_limit_naming_it() {
        let e = read(Path::new("/dev/zero"), 1000, "plan").unwrap_err();
        let msg = format!("{e:#}");
        assert!(
            msg.contains("/dev/zero") && msg.contains("plan") && msg.contains("1000"),
            "{msg}"
        );
    }

    #[test]
    fn a_file_within_the_limit_reads_whole() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("k");
        std::fs::write(&p, b"abc").unwrap();
        assert_eq!(read(&p, 3, "key file").unwrap(), b"abc");
        assert!(read(&p, 2, "key file").is_err());
        assert_eq!(read_to_string(&p, 3, "key file").unwrap(), "abc");
    }

    #[test]
    fn special_files_are_not_regular() {
        let e = regular(Path::new("/dev/full"), "journal").unwrap_err();
        assert!(format!("{e}").contains("a device"), "{e}");
        assert!(regular(Path::new("/"), "journal").is_err());
        assert!(regular(Path::new("/no/such/file"), "journal").is_ok());
    }
}
