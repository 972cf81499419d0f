//! The host end of the serial link: byte transports and a typed client.
//!
//! - [`Transport`]: bytes out, bytes in with a timeout. [`open`] makes one from a `--link`
//!   spec: `sim` (the firmware library in-process behind an in-memory link, with optional
//!   fault injection), `tcp:HOST:PORT`, `unix:PATH`, `serial:/dev/ttyX[@BAUD]`.
//! - [`Client`]: one command at a time (stop and wait), with timeouts and retransmission under
//!   the same request id, so the device executes it once whatever the link loses.

pub mod client;
pub mod journal;
pub mod qemu;
pub mod sim;

use std::io::{self, Read, Write};
use std::time::Duration;

use anyhow::{bail, Context};
use skyroad_shared::GraphView;

pub use client::{Answer, Client, ClientError, ClientStats, CostSample};
pub use journal::Journal;
pub use qemu::Qemu;
pub use sim::{BoardSimLink, Faults, Restarts, SimLink};

/// A byte link to a ground station.
pub trait Transport {
    /// Sends bytes.
    fn send(&mut self, bytes: &[u8]) -> io::Result<()>;
    /// Receives what has arrived, waiting up to `timeout`; `Ok(0)` when nothing came.
    fn recv(&mut self, buf: &mut [u8], timeout: Duration) -> io::Result<usize>;
    /// Whether a `recv` that returns nothing means the reply is lost for sure (an in-process
    /// link answers synchronously), so the client may retry without waiting.
    fn synchronous(&self) -> bool {
        false
    }
}

impl<T: Transport + ?Sized> Transport for &mut T {
    fn send(&mut self, bytes: &[u8]) -> io::Result<()> {
        (**self).send(bytes)
    }
    fn recv(&mut self, buf: &mut [u8], timeout: Duration) -> io::Result<usize> {
        (**self).recv(buf, timeout)
    }
    fn synchronous(&self) -> bool {
        (**self).synchronous()
    }
}

impl<T: Transport + ?Sized> Transport for Box<T> {
    fn send(&mut self, bytes: &[u8]) -> io::Result<()> {
        (**self).send(bytes)
    }
    fn recv(&mut self, buf: &mut [u8], timeout: Duration) -> io::Result<usize> {
        (**self).recv(buf, timeout)
    }
    fn synchronous(&self) -> bool {
        (**self).synchronous()
    }
}

/// A stream socket or serial port.
pub(crate) struct Stream<S> {
    pub(crate) s: S,
    pub(crate) set_timeout: fn(&mut S, Duration) -> io::Result<()>,
}

impl<S: Read + Write> Transport for Stream<S> {
    fn send(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.s.write_all(bytes)?;
        self.s.flush()
    }

    fn recv(&mut self, buf: &mut [u8], timeout: Duration) -> io::Result<usize> {
        (self.set_timeout)(&mut self.s, timeout.max(Duration::from_millis(1)))?;
        match self.s.read(buf) {
            Ok(0) => Err(io::Error::new(
                io::ErrorKind::UnexpectedEof,
                "the ground station closed the link",
            )),
            Ok(n) => Ok(n),
            // A signal that arrived during the read (EINTR) is no link error: nothing came
            // yet. Ctrl-C and SIGTERM are handled on the handler's thread, which exits with
            // 130; turned into an error here, the main thread's exit with 1 could win the
            // race (seen under load: "hello: link: Interrupted system call").
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::WouldBlock
                        | io::ErrorKind::TimedOut
                        | io::ErrorKind::Interrupted
                ) =>
            {
                Ok(0)
            }
            Err(e) => Err(e),
        }
    }
}

/// Default serial speed.
pub const DEFAULT_BAUD: u32 = 115_200;

/// Reads a signing key: a file of 64 hexadecimal digits (`--key-file`). The error names the
/// file and what is wrong, never the key.
pub fn read_key(path: &std::path::Path) -> anyhow::Result<skyroad_shared::sign::Key> {
    let text = crate::input::read(path, crate::input::limits::KEY, "key file")?;
    skyroad_shared::sign::Key::from_hex(&text)
        .map_err(|e| anyhow::anyhow!("{}: not a signing key: {e}", path.display()))
}

/// [`open`], then [`Client::with_key`] with the key of `key_file` (the host link 1), the
/// simulated ground station provisioned with the same key for `sim`.
pub fn client_for<'g>(
    spec: &str,
    graph: GraphView<'g>,
    cfg: skyroad_firmware::Config,
    faults: Option<Faults>,
    key_file: Option<&std::path::Path>,
) -> anyhow::Result<Client<Box<dyn Transport + 'g>>> {
    let Some(path) = key_file else {
        return Ok(Client::new(open(spec, graph, cfg, faults)?));
    };
    let key = read_key(path)?;
    let t: Box<dyn Transport + 'g> = if spec == "sim" {
        Box::new(SimLink::new(graph, cfg, faults)?.with_key(key.clone()))
    } else {
        open(spec, graph, cfg, faults)?
    };
    Ok(Client::new(t).with_key(key, 1))
}

/// Opens a transport from a `--link` spec. `graph` and `cfg` are what the `sim` ground
/// station runs; `faults` applies to `sim` only.
pub fn open<'g>(
    spec: &str,
    graph: GraphView<'g>,
    cfg: skyroad_firmware::Config,
    faults: Option<Faults>,
) -> anyhow::Result<Box<dyn Transport + 'g>> {
    if spec == "sim" {
        return Ok(Box::new(SimLink::new(graph, cfg, faults)?));
    }
    if faults.is_some() {
        bail!("--fault-rate only applies to --link sim (a real link brings its own faults)");
    }
    open_device(spec)
}

/// Opens a link to a real (or emulated) ground station: every spec but `sim`.
pub fn open_device(spec: &str) -> anyhow::Result<Box<dyn Transport>> {
    if spec == "sim" {
        bail!("--link sim needs a graph to run");
    }
    if spec == "qemu" || spec.starts_with("qemu:") {
        let elf = spec
            .strip_prefix("qemu:")
            .map_or_else(qemu::default_elf, std::path::PathBuf::from);
        return Ok(Box::new(Qemu::start(&elf, false)?));
    }
    if let Some(addr) = spec.strip_prefix("tcp:") {
        let s = std::net::TcpStream::connect(addr)
            .with_context(|| format!("--link {spec}: cannot connect"))?;
        s.set_nodelay(true)?;
        return Ok(Box::new(Stream {
            s,
            set_timeout: |s, t| s.set_read_timeout(Some(t)),
        }));
    }
    if let Some(path) = spec.strip_prefix("unix:") {
        let s = std::os::unix::net::UnixStream::connect(path)
            .with_context(|| format!("--link {spec}: cannot connect"))?;
        return Ok(Box::new(Stream {
            s,
            set_timeout: |s, t| s.set_read_timeout(Some(t)),
        }));
    }
    if let Some(dev) = spec.strip_prefix("serial:") {
        let (path, baud) = match dev.rsplit_once('@') {
            Some((p, b)) => (
                p,
                b.parse::<u32>()
                    .with_context(|| format!("--link {spec}: baud rate {b:?} is not a number"))?,
            ),
            None => (dev, DEFAULT_BAUD),
        };
        let port = serialport::new(path, baud)
            .timeout(Duration::from_millis(100))
            .open()
            .with_context(|| format!("--link {spec}: cannot open {path}"))?;
        return Ok(Box::new(Stream {
            s: port,
            set_timeout: |s, t| s.set_timeout(t).map_err(io::Error::from),
        }));
    }
    bail!("--link {spec:?}: expected sim, qemu[:ELF], tcp:HOST:PORT, unix:PATH or serial:/dev/ttyX[@BAUD]")
}
