//! `--link qemu[:ELF]`: the real firmware binary in QEMU's `mps2-an386`, its UART0 on a unix
//! socket. QEMU is started here and shut down when the link is dropped, on success, on error,
//! and on Ctrl-C (the terminal's SIGINT reaches QEMU too, as it shares our process group).

use std::io;
use std::os::unix::net::UnixStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Context};

use super::{Stream, Transport};

/// The board's release build, where `scripts/build-firmware` puts it.
pub fn default_elf() -> PathBuf {
    match std::env::var_os("SKYROAD_FIRMWARE_ELF") {
        Some(p) => PathBuf::from(p),
        None => Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../target/board/thumbv7em-none-eabihf/release/skyroad-mps2-an386"),
    }
}

/// QEMU running the firmware.
pub struct Qemu {
    child: Child,
    stream: Option<Stream<UnixStream>>,
    socket: PathBuf,
    dir: tempfile::TempDir,
}

impl Qemu {
    /// Starts QEMU with `elf`; with `icount`, under `-icount shift=0` (one virtual nanosecond
    /// per instruction: deterministic instruction counts). Connects to the UART. Every start
    /// is a new boot of the ground station, with a new random boot seed.
    pub fn start(elf: &Path, icount: bool) -> anyhow::Result<Self> {
        Self::start_seeded(elf, icount, Some(rand::random::<u32>() | 1))
    }

    /// [`Qemu::start`] with this boot seed, or none (`None`: the RAM the board reads it from
    /// left zero, as a QEMU started by hand without the loader device leaves it; a firmware
    /// with a key then refuses signed commands).
    pub fn start_seeded(elf: &Path, icount: bool, seed: Option<u32>) -> anyhow::Result<Self> {
        if !elf.is_file() {
            bail!(
                "{}: no firmware ELF; build it with scripts/build-firmware (or give --link qemu:PATH)",
                elf.display()
            );
        }
        let dir = tempfile::tempdir().context("a temporary directory for QEMU's socket")?;
        let socket = dir.path().join("uart0.sock");
        let log = std::fs::File::create(dir.path().join("defmt.bin"))?;
        let err = std::fs::File::create(dir.path().join("qemu.stderr"))?;
        let mut cmd = Command::new("qemu-system-arm");
        cmd.args([
            "-machine",
            "mps2-an386",
            "-cpu",
            "cortex-m4",
            "-display",
            "none",
            "-monitor",
            "none",
            "-semihosting-config",
            "enable=on,target=native",
            "-chardev",
        ])
        .arg(format!(
            "socket,id=uart0,path={},server=on,wait=on",
            socket.display()
        ))
        .args(["-serial", "chardev:uart0", "-kernel"])
        .arg(elf);
        // This boot's seed, where the board reads it (its memory.x, BOOTSEED).
        if let Some(seed) = seed {
            cmd.args(["-device"])
                .arg(format!("loader,addr=0x203ffff0,data={seed:#x},data-len=4"));
        }
        if icount {
            cmd.args(["-icount", "shift=0"]);
        }
        // More QEMU arguments, for profiling: `SKYROAD_QEMU_ARGS="-singlestep -d exec,nochain
        // -D trace.log"` logs every instruction executed (docs/firmware.md, "Profiling the firmware").
        if let Ok(extra) = std::env::var("SKYROAD_QEMU_ARGS") {
            cmd.args(extra.split_whitespace());
        }
        let child = cmd
            .stdin(Stdio::null())
            .stdout(log)
            .stderr(err)
            .spawn()
            .context("cannot start qemu-system-arm (apt-get install qemu-system-arm)")?;
        // A SIGTERM to host-tools alone would otherwise leave QEMU running and its socket
        // directory behind (Ctrl-C reaches QEMU through the process group anyway).
        crate::output::register_child(child.id(), true);
        crate::output::register_temporary(dir.path());
        let mut q = Self {
            child,
            stream: None,
            socket,
            dir,
        };
        q.connect()?;
        Ok(q)
    }

    /// (Re)connects to the UART socket; QEMU waits for the first client before it starts the
    /// CPU, so the first connect is retried until the socket exists.
    pub fn connect(&mut self) -> anyhow::Result<()> {
        self.stream = None;
        let deadline = Instant::now() + Duration::from_secs(20);
        loop {
            if let Some(status) = self.child.try_wait()? {
                bail!(
                    "QEMU exited ({status}) before the UART connected: {}",
                    self.stderr().trim()
                );
            }
            match UnixStream::connect(&self.socket) {
                Ok(s) => {
                    self.stream = Some(Stream {
                        s,
                        set_timeout: |s, t| s.set_read_timeout(Some(t)),
                    });
                    return Ok(());
                }
                Err(e) if Instant::now() >= deadline => {
                    return Err(e).context(format!("connecting to {}", self.socket.display()))
                }
                Err(_) => std::thread::sleep(Duration::from_millis(20)),
            }
        }
    }

    /// Closes the UART connection (QEMU keeps running and accepts the next one).
    pub fn disconnect(&mut self) {
        self.stream = None;
    }

    /// What QEMU wrote to stderr.
    pub fn stderr(&self) -> String {
        std::fs::read_to_string(self.dir.path().join("qemu.stderr")).unwrap_or_default()
    }

    /// The raw defmt frames the firmware logged over semihosting (`defmt-print -e ELF`).
    pub fn defmt_log(&self) -> PathBuf {
        self.dir.path().join("defmt.bin")
    }

    /// Whether QEMU has exited, and how (a firmware panic or HardFault exits non-zero).
    pub fn exited(&mut self) -> io::Result<Option<std::process::ExitStatus>> {
        self.child.try_wait()
    }

    fn stream(&mut self) -> io::Result<&mut Stream<UnixStream>> {
        self.stream
            .as_mut()
            .ok_or_else(|| io::Error::new(io::ErrorKind::NotConnected, "UART not connected"))
    }
}

impl Transport for Qemu {
    fn send(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.stream()?.send(bytes)
    }

    fn recv(&mut self, buf: &mut [u8], timeout: Duration) -> io::Result<usize> {
        let r = self.stream()?.recv(buf, timeout);
        if r.is_err() {
            if let Ok(Some(status)) = self.child.try_wait() {
                return Err(io::Error::other(format!(
                    "QEMU exited ({status}): the firmware stopped"
                )));
            }
        }
        r
    }
}

impl Drop for Qemu {
    fn drop(&mut self) {
        self.stream = None;
        let _ = self.child.kill();
        let _ = self.child.wait();
        crate::output::register_child(self.child.id(), false);
        crate::output::forget_temporary(self.dir.path());
    }
}
