//! The vehicle's link for `mission upload`: the address parsed once ([`Address`]), a UDP
//! socket or a serial port whose every read ends by a deadline ([`Link::recv`]), and the loop
//! that runs an [`Exchange`] over it ([`run`]).
//!
//! Framing is the `mavlink` crate's parser ([`mavlink::MavlinkReader`]) over our own reads.
//! The crate's own serial connection retries a timed-out read inside `recv` forever, and its
//! reader keeps reading while bytes arrive, so a quiet line, a line of garbage (a wrong baud
//! rate) or a vehicle gone silent never returned; here a read past its deadline fails with
//! `TimedOut`, which the reader passes up, keeping any partial frame for the next call.
use std::io::{self, Read, Write};
use std::net::{SocketAddr, ToSocketAddrs, UdpSocket};
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use mavlink::dialects::common::MavMessage;
use mavlink::error::MessageReadError;
use mavlink::{MavHeader, MavlinkReader, MavlinkVersion};

use super::exchange::{Exchange, Poll, Uploaded};

/// Where the vehicle is.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Address {
    /// Send to a vehicle listening at this address.
    UdpOut(SocketAddr),
    /// Listen here; answer whoever sends.
    UdpIn(SocketAddr),
    /// A serial device at a baud rate.
    Serial {
        /// The device path.
        device: String,
        /// Bits a second.
        baud: u32,
    },
}

impl Address {
    /// `udpout:HOST:PORT`, `udpin:HOST:PORT` or `serial:DEVICE@BAUD`, checked before anything
    /// is opened: a port of 0, a host that does not resolve, a baud rate of 0 are refused.
    pub fn parse(text: &str) -> anyhow::Result<Self> {
        let expected = "expected udpout:HOST:PORT, udpin:HOST:PORT or serial:DEVICE@BAUD";
        let Some((kind, rest)) = text.split_once(':') else {
            bail!("--mavlink {text:?}: {expected}");
        };
        match kind {
            "udpout" | "udpin" => {
                let Some((host, port)) = rest.rsplit_once(':') else {
                    bail!("--mavlink {text:?}: no port: {expected}");
                };
                let port: u16 = port.parse().map_err(|_| {
                    anyhow::anyhow!("--mavlink {text:?}: port {port:?}: expected 1 to 65535")
                })?;
                if port == 0 {
                    bail!("--mavlink {text:?}: port 0: expected 1 to 65535");
                }
                let host = host.trim_start_matches('[').trim_end_matches(']');
                if host.is_empty() {
                    bail!("--mavlink {text:?}: no host: {expected}");
                }
                let addr = (host, port)
                    .to_socket_addrs()
                    .with_context(|| format!("--mavlink {text:?}: host {host:?} does not resolve"))?
                    .next()
                    .with_context(|| format!("--mavlink {text:?}: host {host:?} has no address"))?;
                Ok(if kind == "udpout" {
                    Self::UdpOut(addr)
                } else {
                    Self::UdpIn(addr)
                })
            }
            "serial" => {
                let Some((device, baud)) = rest.rsplit_once('@') else {
                    bail!("--mavlink {text:?}: no baud rate: {expected}");
                };
                let baud: u32 = baud.parse().ok().filter(|&b| b > 0).with_context(|| {
                    format!("--mavlink {text:?}: baud rate {baud:?}: expected a positive number")
                })?;
                if device.is_empty() {
                    bail!("--mavlink {text:?}: no device: {expected}");
                }
                Ok(Self::Serial {
                    device: device.to_string(),
                    baud,
                })
            }
            _ => bail!("--mavlink {text:?}: {expected}"),
        }
    }
}

enum Kind {
    Udp {
        socket: UdpSocket,
        /// Where sends go: the vehicle's address (udpout), or whoever spoke last (udpin).
        peer: Option<SocketAddr>,
        listening: bool,
        /// The datagram being read, and how far.
        datagram: Vec<u8>,
        at: usize,
    },
    Serial(Box<dyn serialport::SerialPort>),
}

/// The byte stream under the parser: each read returns what arrived by `until`, or fails with
/// `TimedOut` once it has passed (even with bytes still coming).
struct Port {
    kind: Kind,
    until: Instant,
    /// How long a write may block (a serial line that does not drain).
    write_timeout: Duration,
}

impl Read for Port {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        loop {
            let left = self.until.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(io::ErrorKind::TimedOut.into());
            }
            match &mut self.kind {
                Kind::Udp {
                    socket,
                    peer,
                    listening,
                    datagram,
                    at,
                } => {
                    if *at < datagram.len() {
                        let n = buf.len().min(datagram.len() - *at);
                        buf[..n].copy_from_slice(&datagram[*at..*at + n]);
                        *at += n;
                        return Ok(n);
                    }
                    socket.set_read_timeout(Some(left))?;
                    datagram.resize(65_536, 0);
                    *at = 0;
                    match socket.recv_from(datagram) {
                        Ok((n, from)) => {
                            datagram.truncate(n);
                            if *listening {
                                *peer = Some(from);
                            }
                        }
                        Err(e) => {
                            datagram.clear();
                            match e.kind() {
                                io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut => {
                                    return Err(io::ErrorKind::TimedOut.into())
                                }
                                io::ErrorKind::Interrupted => {}
                                // An ICMP "port unreachable" of an earlier send: nobody there
                                // yet; the wait for a HEARTBEAT says so. Not a busy loop: wait.
                                io::ErrorKind::ConnectionRefused => {
                                    std::thread::sleep(left.min(Duration::from_millis(20)))
                                }
                                _ => return Err(e),
                            }
                        }
                    }
                }
                Kind::Serial(port) => {
                    port.set_timeout(left)?;
                    return match port.read(buf) {
                        Ok(0) => Err(io::Error::new(
                            io::ErrorKind::UnexpectedEof,
                            "the serial line hung up",
                        )),
                        Ok(n) => Ok(n),
                        Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                        Err(e) => Err(e),
                    };
                }
            }
        }
    }
}

impl Port {
    fn send(&mut self, bytes: &[u8]) -> io::Result<()> {
        match &mut self.kind {
            Kind::Udp { socket, peer, .. } => match peer {
                Some(to) => match socket.send_to(bytes, *to) {
                    Ok(_) => Ok(()),
                    // A vehicle not up yet; the wait for its HEARTBEAT bounds this.
                    Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => Ok(()),
                    Err(e) => Err(e),
                },
                // Listening, and nobody has spoken yet.
                None => Ok(()),
            },
            Kind::Serial(port) => {
                port.set_timeout(self.write_timeout)?;
                port.write_all(bytes)
            }
        }
    }
}

/// An open link to the vehicle.
pub struct Link {
    reader: MavlinkReader<Port>,
    start: Instant,
}

impl Link {
    /// Opens `address`; a serial write may block at most `write_timeout`.
    pub fn open(address: &Address, write_timeout: Duration) -> anyhow::Result<Self> {
        let kind = match address {
            Address::UdpOut(to) => {
                let any: SocketAddr = if to.is_ipv4() {
                    "0.0.0.0:0".parse()?
                } else {
                    "[::]:0".parse()?
                };
                Kind::Udp {
                    socket: UdpSocket::bind(any).context("cannot open a UDP socket")?,
                    peer: Some(*to),
                    listening: false,
                    datagram: Vec::new(),
                    at: 0,
                }
            }
            Address::UdpIn(at) => Kind::Udp {
                socket: UdpSocket::bind(at).with_context(|| format!("cannot listen on {at}"))?,
                peer: None,
                listening: true,
                datagram: Vec::new(),
                at: 0,
            },
            Address::Serial { device, baud } => Kind::Serial(
                serialport::new(device, *baud)
                    .timeout(write_timeout)
                    .open()
                    .with_context(|| format!("{device}: cannot open the serial port"))?,
            ),
        };
        let start = Instant::now();
        let port = Port {
            kind,
            until: start,
            write_timeout,
        };
        Ok(Self {
            reader: MavlinkReader::new(port),
            start,
        })
    }

    /// Time since the link opened: the exchange's clock.
    pub fn now(&self) -> Duration {
        self.start.elapsed()
    }

    /// Sends one message, as MAVLink 2.
    pub fn send(&mut self, header: MavHeader, msg: &MavMessage) -> anyhow::Result<()> {
        let mut bytes = Vec::with_capacity(280);
        mavlink::write_versioned_msg(&mut bytes, MavlinkVersion::V2, header, msg)
            .context("cannot encode a MAVLink message")?;
        self.reader
            .get_mut()
            .send(&bytes)
            .context("cannot send to the vehicle")
    }

    /// The next message (MAVLink 1 or 2: many vehicles and pymavlink still send 1), or `None`
    /// when none came by `until` (from the start). A frame that fails its CRC is skipped; one
    /// of a message this dialect does not know is `None`.
    pub fn recv(&mut self, until: Duration) -> anyhow::Result<Option<(MavHeader, MavMessage)>> {
        self.reader.get_mut().until = self.start + until;
        match self.reader.read_any_message::<MavMessage>() {
            Ok(m) => Ok(Some(m)),
            Err(MessageReadError::Io(e)) if e.kind() == io::ErrorKind::TimedOut => Ok(None),
            Err(MessageReadError::Io(e)) => Err(e).context("cannot read from the vehicle"),
            Err(_) => Ok(None),
        }
    }
}

/// Runs `exchange` over `link` until it ends.
pub fn run(exchange: &mut Exchange<'_>, link: &mut Link) -> anyhow::Result<Uploaded> {
    loop {
        match exchange.poll(link.now()) {
            Poll::Send(header, msg) => link.send(header, &msg)?,
            Poll::Wait(until) => {
                if let Some((header, msg)) = link.recv(until)? {
                    exchange.receive(link.now(), &header, &msg);
                }
            }
            Poll::Done(done) => return Ok(done),
            Poll::Failed(f) => return Err(f.into()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn addresses_parse_and_bad_ones_are_named() {
        assert_eq!(
            Address::parse("udpout:127.0.0.1:14550").unwrap(),
            Address::UdpOut("127.0.0.1:14550".parse().unwrap())
        );
        assert_eq!(
            Address::parse("udpin:[::1]:14550").unwrap(),
            Address::UdpIn("[::1]:14550".parse().unwrap())
        );
        assert_eq!(
            Address::parse("serial:/dev/ttyUSB0@57600").unwrap(),
            Address::Serial {
                device: "/dev/ttyUSB0".into(),
                baud: 57600
            }
        );
        for (bad, want) in [
            ("udpout:127.0.0.1:0", "port 0: expected 1 to 65535"),
            ("udpin:0.0.0.0:0", "port 0: expected 1 to 65535"),
            (
                "udpout:127.0.0.1:99999",
                "port \"99999\": expected 1 to 65535",
            ),
            ("udpout:127.0.0.1", "no port"),
            ("udpout::14550", "no host"),
            ("udpout:no-such-host.invalid:14550", "does not resolve"),
            ("serial:/dev/ttyUSB0", "no baud rate"),
            ("serial:/dev/ttyUSB0@0", "baud rate \"0\""),
            ("serial:@57600", "no device"),
            ("tcp:1.2.3.4:5", "expected udpout:HOST:PORT"),
            ("nonsense", "expected udpout:HOST:PORT"),
        ] {
            let e = format!("{:#}", Address::parse(bad).unwrap_err());
            assert!(e.contains(want), "{bad}: {e}");
        }
    }

    use crate::cmd::mission::exchange::{Failure, Limits, GCS_COMPONENT, GCS_SYSTEM};
    use crate::cmd::mission::items::Item;
    use mavlink::dialects::common::{
        MavAutopilot, MavCmd, MavFrame, MavMissionResult, MavMissionType, MavModeFlag, MavState,
        MavType, HEARTBEAT_DATA, MISSION_ACK_DATA, MISSION_REQUEST_INT_DATA,
    };
    use std::fs::File;
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::{mpsc, Arc};

    /// A pseudo-terminal: the master end (the vehicle's side of the line) and the slave's
    /// path (the serial device host-tools opens).
    fn pty() -> (File, String) {
        use rustix::pty::{grantpt, openpt, ptsname, unlockpt, OpenptFlags};
        let master = openpt(OpenptFlags::RDWR | OpenptFlags::NOCTTY).unwrap();
        grantpt(&master).unwrap();
        unlockpt(&master).unwrap();
        let name = ptsname(&master, Vec::new()).unwrap();
        (File::from(master), name.into_string().unwrap())
    }

    fn items(n: u16) -> Vec<Item> {
        (0..n)
            .map(|i| Item {
                command: MavCmd::MAV_CMD_NAV_WAYPOINT,
                frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
                params: [0.0, 0.0, 0.0, f32::NAN],
                x: 407_000_000 + i32::from(i),
                y: -740_000_000,
                z: 25.0,
                autocontinue: true,
            })
            .collect()
    }

    /// Uploads over `serial:DEV@57600` in a thread; fails the test if it has not returned
    /// within `within` (before the fix, it never did).
    fn upload_within(
        device: &str,
        n: u16,
        limits: Limits,
        within: Duration,
    ) -> (anyhow::Result<Uploaded>, Duration) {
        let address = Address::parse(&format!("serial:{device}@57600")).unwrap();
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            let t = Instant::now();
            let r = crate::cmd::mission::upload(&address, &items(n), limits);
            let _ = tx.send((r, t.elapsed()));
        });
        rx.recv_timeout(within)
            .unwrap_or_else(|_| panic!("the upload over {device} did not return in {within:?}"))
    }

    fn vehicle_send(line: &mut File, seq: &mut u8, msg: &MavMessage) {
        let header = MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: *seq,
        };
        *seq = seq.wrapping_add(1);
        mavlink::write_versioned_msg(line, MavlinkVersion::V2, header, msg).unwrap();
    }

    fn vehicle_heartbeat() -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
            base_mode: MavModeFlag::empty(),
            system_status: MavState::MAV_STATE_STANDBY,
            mavlink_version: 3,
        })
    }

    fn request(seq: u16) -> MavMessage {
        MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
            seq,
            target_system: GCS_SYSTEM,
            target_component: GCS_COMPONENT,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        })
    }

    /// Reads (and drops) what host-tools sends, so its writes never block on a full line.
    fn drain(master: &File) {
        let mut m = master.try_clone().unwrap();
        std::thread::spawn(move || {
            let mut buf = [0u8; 4096];
            while matches!(m.read(&mut buf), Ok(n) if n > 0) {}
        });
    }

    const LIMITS: Limits = Limits {
        timeout: Duration::from_millis(200),
        retries: 2,
        wait: Duration::from_millis(800),
    };

    #[test]
    fn a_quiet_serial_line_fails_within_the_wait() {
        let (master, dev) = pty();
        drain(&master);
        let (r, took) = upload_within(&dev, 3, LIMITS, Duration::from_secs(10));
        let e = format!("{:#}", r.unwrap_err());
        assert!(e.contains("no vehicle HEARTBEAT in 0.8 s"), "{e}");
        assert!(took < Duration::from_millis(1500), "{took:?}");
    }

    #[test]
    fn a_serial_line_of_garbage_fails_within_the_wait() {
        let (master, dev) = pty();
        drain(&master);
        let stop = Arc::new(AtomicBool::new(false));
        let mut line = master.try_clone().unwrap();
        let stopped = stop.clone();
        std::thread::spawn(move || {
            // A vehicle at another baud rate: a stream of bytes that never frame, with
            // MAVLink 2's start byte among them.
            let mut x = 0x2545_f491_4f6c_dd1d_u64;
            while !stopped.load(Ordering::Relaxed) {
                let chunk: Vec<u8> = (0..256)
                    .map(|_| {
                        x ^= x << 13;
                        x ^= x >> 7;
                        x ^= x << 17;
                        if x % 7 == 0 {
                            0xfd
                        } else {
                            x as u8
                        }
                    })
                    .collect();
                if line.write_all(&chunk).is_err() {
                    break;
                }
            }
        });
        let (r, took) = upload_within(&dev, 3, LIMITS, Duration::from_secs(10));
        stop.store(true, Ordering::Relaxed);
        let e = format!("{:#}", r.unwrap_err());
        assert!(e.contains("no vehicle HEARTBEAT in 0.8 s"), "{e}");
        assert!(took < Duration::from_millis(1500), "{took:?}");
    }

    /// A vehicle on the line's other end: heartbeats until the MISSION_COUNT, then asks
    /// for items up to `asks` of them, then says nothing more (or accepts the mission, with
    /// `accept`).
    fn vehicle(master: File, asks: u16, accept: bool) {
        std::thread::spawn(move || {
            let mut line = master.try_clone().unwrap();
            let mut reader = MavlinkReader::new(master);
            let mut seq = 0;
            // The host speaks first (its heartbeat): the port is open and raw by then.
            while !matches!(
                reader.read_any_message::<MavMessage>(),
                Ok((_, MavMessage::HEARTBEAT(_)))
            ) {}
            vehicle_send(&mut line, &mut seq, &vehicle_heartbeat());
            loop {
                let Ok((_, msg)) = reader.read_any_message::<MavMessage>() else {
                    return;
                };
                match msg {
                    MavMessage::HEARTBEAT(_) => {
                        vehicle_send(&mut line, &mut seq, &vehicle_heartbeat())
                    }
                    MavMessage::MISSION_COUNT(c) if asks > 0 => {
                        vehicle_send(&mut line, &mut seq, &request(0));
                        let _ = c;
                    }
                    MavMessage::MISSION_ITEM_INT(it) if it.seq + 1 < asks => {
                        vehicle_send(&mut line, &mut seq, &request(it.seq + 1))
                    }
                    MavMessage::MISSION_ITEM_INT(it) if accept && it.seq + 1 == asks => {
                        vehicle_send(
                            &mut line,
                            &mut seq,
                            &MavMessage::MISSION_ACK(MISSION_ACK_DATA {
                                target_system: GCS_SYSTEM,
                                target_component: GCS_COMPONENT,
                                mavtype: MavMissionResult::MAV_MISSION_ACCEPTED,
                                mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
                                opaque_id: 0,
                            }),
                        )
                    }
                    _ => {}
                }
            }
        });
    }

    #[test]
    fn a_vehicle_silent_mid_upload_on_serial_fails_within_the_retries() {
        let (master, dev) = pty();
        vehicle(master, 2, false);
        let (r, took) = upload_within(&dev, 5, LIMITS, Duration::from_secs(10));
        let e = format!("{:#}", r.unwrap_err());
        assert!(
            e.contains("the vehicle stopped answering: no reply to MISSION_ITEM_INT 1 after 2 retries of 200 ms"),
            "{e}"
        );
        // The wait for the heartbeat, then three timeouts of the last item.
        assert!(
            took < Duration::from_millis(800 + 3 * 200 + 700),
            "{took:?}"
        );
    }

    #[test]
    fn a_mission_uploads_over_a_serial_line() {
        let (master, dev) = pty();
        vehicle(master, 4, true);
        let (r, _) = upload_within(&dev, 4, LIMITS, Duration::from_secs(10));
        let done = r.unwrap();
        assert_eq!((done.items, done.resent, done.rerequested), (4, 0, 0));
    }

    #[test]
    fn a_port_that_is_not_there_is_named() {
        let e = format!(
            "{:#}",
            Link::open(
                &Address::parse("serial:/nonexistent/tty@57600").unwrap(),
                Duration::from_millis(100)
            )
            .err()
            .unwrap()
        );
        assert!(
            e.contains("/nonexistent/tty: cannot open the serial port"),
            "{e}"
        );
        let _ = Failure::NoItems;
    }
}
