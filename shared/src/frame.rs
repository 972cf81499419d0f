//! Framing: how a message becomes bytes on the serial link and back.
//!
//! ```text
//! frame   = COBS(version | payload | crc32_le(version | payload)) 0x00
//! payload = postcard(HostFrame) or postcard(DeviceFrame)
//! ```
//!
//! A signed frame ([`crate::sign`]) has the version byte's high bit set and the signature
//! (link, timestamp, tag) between the payload and the CRC, which covers it.
//!
//! The CRC is CRC-32/ISO-HDLC (the zlib one, [`crate::graph::CRC32`]) over the version byte
//! and the payload, stored little-endian. COBS removes every zero byte, so `0x00` only ever
//! ends a frame: a receiver that joins mid-stream or loses bytes resynchronises at the next
//! delimiter. Empty frames (two delimiters in a row) are ignored, so a sender may start with
//! a delimiter to flush a half-received frame at the other end.
//!
//! [`FrameReader`] takes bytes in any chunks with a fixed buffer and hands each complete
//! frame's payload, or the [`FrameError`] that spoiled it, to a callback. Nothing here
//! allocates or panics.
//!
//! Framing knows nothing of the messages: the protocol maps its errors onto the wire's
//! [`crate::protocol::LinkError`], and a client tells a peer that speaks another protocol
//! version ([`FrameError::Version`], an intact frame) from a damaged frame.

use heapless::Vec;
use serde::{de::DeserializeOwned, Serialize};

use crate::graph::CRC32;
use crate::sign::{Key, Signature, SIGNED, SIG_LEN};
use crate::PROTOCOL_VERSION;

/// Why the bytes between two delimiters are not a frame of this protocol version.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum FrameError {
    /// Not valid COBS.
    BadCobs,
    /// The CRC does not match: damaged on the way.
    BadCrc,
    /// Too short to hold a version byte and a CRC.
    Truncated,
    /// Longer than [`MAX_FRAME`]; dropped up to the next delimiter.
    Oversized,
    /// An intact frame (its CRC matches) of another protocol version: the peer speaks
    /// `found`, this side [`PROTOCOL_VERSION`]. Retrying cannot help.
    Version {
        /// The version byte the frame carries.
        found: u8,
    },
}

impl core::fmt::Display for FrameError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::BadCobs => write!(f, "frame is not valid COBS"),
            Self::BadCrc => write!(f, "frame CRC mismatch"),
            Self::Truncated => write!(f, "frame too short"),
            Self::Oversized => write!(f, "frame longer than the largest frame"),
            Self::Version { found } => write!(
                f,
                "the peer speaks protocol {found}, this side speaks protocol {PROTOCOL_VERSION}"
            ),
        }
    }
}

impl core::error::Error for FrameError {}

/// Largest payload (postcard bytes of one frame, before version and CRC).
pub const MAX_PAYLOAD: usize = 2560;
/// Largest frame after COBS decoding: version byte, payload, signature, CRC.
pub const MAX_DECODED: usize = 1 + MAX_PAYLOAD + SIG_LEN + 4;
/// Largest frame on the wire, delimiter included.
pub const MAX_FRAME: usize = cobs::max_encoding_length(MAX_DECODED) + 1;

/// Why a frame could not be built.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EncodeError {
    /// The message is larger than [`MAX_PAYLOAD`] or the output buffer.
    TooLarge,
}

impl core::fmt::Display for EncodeError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "message larger than a frame ({MAX_PAYLOAD} payload bytes)"
        )
    }
}

impl core::error::Error for EncodeError {}

/// postcard's output appended to a heapless `Vec` it borrows: no buffer of the largest
/// payload to zero first, and no `Vec` moved (a move copies all `N` bytes of it).
struct VecFlavor<'a, const N: usize>(&'a mut heapless::Vec<u8, N>);

impl<const N: usize> postcard::ser_flavors::Flavor for VecFlavor<'_, N> {
    type Output = ();

    fn try_extend(&mut self, data: &[u8]) -> postcard::Result<()> {
        self.0
            .extend_from_slice(data)
            .map_err(|_| postcard::Error::SerializeBufferFull)
    }

    fn try_push(&mut self, data: u8) -> postcard::Result<()> {
        self.0
            .push(data)
            .map_err(|_| postcard::Error::SerializeBufferFull)
    }

    fn finalize(self) -> postcard::Result<Self::Output> {
        Ok(())
    }
}

/// Serialises `msg` with postcard into `out`, emptied first, of at most [`MAX_PAYLOAD`]
/// bytes: the same bytes as [`to_payload`], without a zeroed buffer of the largest payload.
/// Too large: `out` is left with part of it.
pub fn to_payload_vec<T: Serialize>(
    msg: &T,
    out: &mut heapless::Vec<u8, MAX_PAYLOAD>,
) -> Result<(), EncodeError> {
    out.clear();
    postcard::serialize_with_flavor(msg, VecFlavor(out)).map_err(|_| EncodeError::TooLarge)
}

/// Bytes a frame of `payload` bytes takes at most, delimiter included, signed or not: what
/// [`frame_parts_with`] needs of its output.
pub const fn frame_len_max(payload: usize, signed: bool) -> usize {
    let extra = if signed { SIG_LEN } else { 0 };
    cobs::max_encoding_length(payload + extra + 5) + 1
}

/// Serialises `msg` with postcard into `out`; returns the payload length.
pub fn to_payload<T: Serialize>(msg: &T, out: &mut [u8]) -> Result<usize, EncodeError> {
    let cap = out.len().min(MAX_PAYLOAD);
    let out = out.get_mut(..cap).ok_or(EncodeError::TooLarge)?;
    postcard::to_slice(msg, out)
        .map(|s| s.len())
        .map_err(|_| EncodeError::TooLarge)
}

/// Builds a frame from payload pieces (concatenated: postcard is a concatenation of fields,
/// so a cached encoding of a message can follow a fresh sequence number). Returns the frame
/// length, delimiter included.
pub fn frame_parts(parts: &[&[u8]], out: &mut [u8]) -> Result<usize, EncodeError> {
    frame_parts_signed(parts, None, out)
}

/// [`frame_parts`], signed with `key` as sender `link` at `timestamp` when given.
pub fn frame_parts_signed(
    parts: &[&[u8]],
    sign: Option<(&Key, u8, u64)>,
    out: &mut [u8],
) -> Result<usize, EncodeError> {
    let sig = sign.map(|(key, link, timestamp)| signature(key, parts, link, timestamp));
    frame_parts_with(parts, sig.as_ref(), out)
}

/// The signature of a frame of payload `parts` (concatenated), sent by `link` at
/// `timestamp` (cut to 48 bits): the tag hashes the version byte of a signed frame, then the
/// parts in order.
pub fn signature(key: &Key, parts: &[&[u8]], link: u8, timestamp: u64) -> Signature {
    let timestamp = timestamp & crate::sign::MAX_TIMESTAMP;
    let version = [PROTOCOL_VERSION | SIGNED];
    let body = core::iter::once(&version[..]).chain(parts.iter().copied());
    Signature {
        link,
        timestamp,
        tag: key.tag(body, link, timestamp),
    }
}

/// [`frame_parts`] carrying `sig` when given (made by [`signature`] over the same parts).
pub fn frame_parts_with(
    parts: &[&[u8]],
    sig: Option<&Signature>,
    out: &mut [u8],
) -> Result<usize, EncodeError> {
    let len: usize = parts.iter().map(|p| p.len()).sum();
    if len > MAX_PAYLOAD || out.len() < frame_len_max(len, sig.is_some()) {
        return Err(EncodeError::TooLarge);
    }
    let mut digest = CRC32.digest();
    let mut enc = cobs::CobsEncoder::new(out);
    let version = [PROTOCOL_VERSION | if sig.is_some() { SIGNED } else { 0 }];
    digest.update(&version);
    enc.push(&version).map_err(|_| EncodeError::TooLarge)?;
    for p in parts {
        digest.update(p);
        enc.push(p).map_err(|_| EncodeError::TooLarge)?;
    }
    if let Some(sig) = sig {
        let sig = sig.to_bytes();
        digest.update(&sig);
        enc.push(&sig).map_err(|_| EncodeError::TooLarge)?;
    }
    enc.push(&digest.finalize().to_le_bytes())
        .map_err(|_| EncodeError::TooLarge)?;
    let n = enc.finalize();
    let end = out.get_mut(n).ok_or(EncodeError::TooLarge)?;
    *end = 0;
    Ok(n + 1)
}

/// Serialises `msg` and frames it into `out`; returns the frame length.
pub fn encode<T: Serialize>(msg: &T, out: &mut [u8]) -> Result<usize, EncodeError> {
    encode_signed(msg, None, out)
}

/// [`encode`], signed with `key` as sender `link` at `timestamp` when given.
pub fn encode_signed<T: Serialize>(
    msg: &T,
    sign: Option<(&Key, u8, u64)>,
    out: &mut [u8],
) -> Result<usize, EncodeError> {
    let mut payload = [0u8; MAX_PAYLOAD];
    let n = to_payload(msg, &mut payload)?;
    frame_parts_signed(&[payload.get(..n).unwrap_or(&[])], sign, out)
}

/// Decodes a payload that must be exactly one `T`: `None` when it does not decode or has
/// trailing bytes (the device answers [`crate::protocol::LinkError::BadMessage`]).
pub fn from_payload<T: DeserializeOwned>(payload: &[u8]) -> Option<T> {
    match postcard::take_from_bytes::<T>(payload) {
        Ok((v, [])) => Some(v),
        _ => None,
    }
}

/// The request id of a host payload whose command did not decode (its first two fields are
/// the sequence number and the request id), so the error reply can name it.
pub fn request_id_of(payload: &[u8]) -> Option<u32> {
    postcard::take_from_bytes::<(u32, u32)>(payload)
        .ok()
        .map(|((_, id), _)| id)
}

/// The bytes of a host payload after its sequence number (the request id and the command):
/// what a retransmission repeats exactly. `None` if the sequence number is not a varint.
pub fn after_seq(payload: &[u8]) -> Option<&[u8]> {
    // A u32 varint is at most 5 bytes; its last byte has the high bit clear.
    let end = payload.iter().take(5).position(|&b| b & 0x80 == 0)?;
    payload.get(end + 1..)
}

/// Reassembles frames from a byte stream with a fixed buffer of `N` bytes (at least
/// [`MAX_FRAME`] to receive every valid frame: `N - 1` bytes and the delimiter; a longer run
/// without a delimiter is [`FrameError::Oversized`]).
#[derive(Clone, Debug, Default)]
pub struct FrameReader<const N: usize = MAX_FRAME> {
    buf: Vec<u8, N>,
    overflow: bool,
}

impl<const N: usize> FrameReader<N> {
    /// An empty reader.
    pub const fn new() -> Self {
        Self {
            buf: Vec::new(),
            overflow: false,
        }
    }

    /// Bytes of a frame received so far.
    pub fn partial(&self) -> usize {
        self.buf.len()
    }

    /// Forgets a half-received frame.
    pub fn reset(&mut self) {
        self.buf.clear();
        self.overflow = false;
    }

    /// Takes bytes; for each frame they complete, calls `on_frame` with it (version and CRC
    /// checked, its signature not yet) or with the error that spoiled it.
    pub fn feed(&mut self, bytes: &[u8], mut on_frame: impl FnMut(Result<Frame<'_>, FrameError>)) {
        for &b in bytes {
            if b != 0 {
                // The delimiter counts towards the frame's length: at most N - 1 bytes before it.
                if !self.overflow && (self.buf.len() + 1 >= N || self.buf.push(b).is_err()) {
                    self.overflow = true;
                }
                continue;
            }
            if self.overflow {
                on_frame(Err(FrameError::Oversized));
            } else if !self.buf.is_empty() {
                on_frame(check(&mut self.buf));
            }
            self.reset();
        }
    }
}

/// A frame whose CRC and version checked out.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Frame<'a> {
    /// What a signature covers: the version byte and the payload.
    pub body: &'a [u8],
    /// The payload.
    pub payload: &'a [u8],
    /// Its signature, if signed (checked by the receiver: [`crate::sign::verify`]).
    pub signature: Option<Signature>,
}

/// COBS-decodes `buf` (a frame without its delimiter) in place; the decoded length. The
/// `cobs` crate's state machine, byte by byte: its `decode_in_place` indexes the buffer in
/// ways the compiler cannot prove in bounds, which leaves panic paths in the firmware. The
/// output never overtakes the input (each byte after the first yields at most one).
fn cobs_decode_in_place(buf: &mut [u8]) -> Option<usize> {
    let mut state = cobs::DecoderState::Idle;
    let mut out = 0;
    for i in 0..=buf.len() {
        // The delimiter the reader cut off ends the frame.
        let b = buf.get(i).copied().unwrap_or(0);
        match state.feed(b) {
            Ok(cobs::DecodeResult::DataContinue(x)) => {
                *buf.get_mut(out)? = x;
                out += 1;
            }
            Ok(cobs::DecodeResult::DataComplete) => return Some(out),
            Ok(_) => {}
            Err(_) => return None,
        }
    }
    None
}

/// COBS-decodes a frame in place and checks its length, CRC and version.
fn check(buf: &mut [u8]) -> Result<Frame<'_>, FrameError> {
    let n = cobs_decode_in_place(buf).ok_or(FrameError::BadCobs)?;
    let decoded = buf.get(..n).ok_or(FrameError::BadCobs)?;
    if n < 5 {
        return Err(FrameError::Truncated);
    }
    let (body, crc) = decoded.split_at(n - 4);
    let stored = u32::from_le_bytes([
        crc.first().copied().unwrap_or(0),
        crc.get(1).copied().unwrap_or(0),
        crc.get(2).copied().unwrap_or(0),
        crc.get(3).copied().unwrap_or(0),
    ]);
    if CRC32.checksum(body) != stored {
        return Err(FrameError::BadCrc);
    }
    match body.split_first() {
        Some((&PROTOCOL_VERSION, payload)) => Ok(Frame {
            body,
            payload,
            signature: None,
        }),
        Some((&v, rest)) if v == PROTOCOL_VERSION | SIGNED => {
            let cut = rest
                .len()
                .checked_sub(SIG_LEN)
                .ok_or(FrameError::Truncated)?;
            let (payload, sig) = rest.split_at(cut);
            let sig: &[u8; SIG_LEN] = sig.try_into().map_err(|_| FrameError::Truncated)?;
            Ok(Frame {
                body: body.get(..1 + cut).ok_or(FrameError::Truncated)?,
                payload,
                signature: Some(Signature::from_bytes(sig)),
            })
        }
        Some((&found, _)) => Err(FrameError::Version {
            found: found & !SIGNED,
        }),
        None => Err(FrameError::Truncated),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::{Command, HostFrame};

    fn frames(bytes: &[u8]) -> std::vec::Vec<Result<std::vec::Vec<u8>, FrameError>> {
        let mut r = FrameReader::<MAX_FRAME>::new();
        let mut got = std::vec::Vec::new();
        r.feed(bytes, |f| got.push(f.map(|p| p.payload.to_vec())));
        got
    }

    #[test]
    fn a_frame_round_trips_in_any_chunking() {
        let msg = HostFrame {
            seq: 7,
            req_id: 300,
            cmd: Command::Tick { k: 0 },
        };
        let mut out = [0u8; MAX_FRAME];
        let n = encode(&msg, &mut out).unwrap();
        assert_eq!(out[n - 1], 0);
        assert!(!out[..n - 1].contains(&0));
        for chunk in 1..=n {
            let mut r = FrameReader::<MAX_FRAME>::new();
            let mut got = std::vec::Vec::new();
            for c in out[..n].chunks(chunk) {
                r.feed(c, |f| {
                    got.push(from_payload::<HostFrame>(f.unwrap().payload).unwrap())
                });
            }
            assert_eq!(got, std::slice::from_ref(&msg));
        }
    }

    #[test]
    fn every_corruption_kind_is_named() {
        let msg = HostFrame {
            seq: 1,
            req_id: 2,
            cmd: Command::Status,
        };
        let mut out = [0u8; MAX_FRAME];
        let n = encode(&msg, &mut out).unwrap();
        // A flipped payload bit: CRC.
        let mut bad = out[..n].to_vec();
        bad[3] ^= 0x10;
        if bad[3] == 0 {
            bad[3] = 0x55;
        }
        assert!(matches!(
            frames(&bad)[..],
            [Err(FrameError::BadCrc | FrameError::BadCobs)]
        ));
        // Too short.
        assert_eq!(frames(&[3, 1, 2, 0]), [Err(FrameError::Truncated)]);
        // A COBS code pointing past the end.
        assert_eq!(frames(&[9, 1, 2, 0]), [Err(FrameError::BadCobs)]);
        // Oversized: dropped up to the delimiter, and the next frame still arrives.
        let mut long = std::vec![1u8; MAX_FRAME + 10];
        long.push(0);
        long.extend_from_slice(&out[..n]);
        let got = frames(&long);
        assert_eq!(got.len(), 2);
        assert_eq!(got[0], Err(FrameError::Oversized));
        assert_eq!(
            from_payload::<HostFrame>(got[1].as_ref().unwrap()),
            Some(msg)
        );
        // Another version with a valid CRC.
        let mut other = [0u8; 16];
        let body = [PROTOCOL_VERSION + 1, 0, 0, 9];
        let mut whole = body.to_vec();
        whole.extend_from_slice(&CRC32.checksum(&body).to_le_bytes());
        let m = cobs::encode(&whole, &mut other);
        let mut f = other[..m].to_vec();
        f.push(0);
        assert_eq!(
            frames(&f),
            [Err(FrameError::Version {
                found: PROTOCOL_VERSION + 1
            })]
        );
        // Delimiters alone are no frames.
        assert!(frames(&[0, 0, 0]).is_empty());
        // The longest run the wire may carry is MAX_FRAME - 1 bytes and its delimiter: one
        // byte more is Oversized, not decoded (a frame of MAX_FRAME bytes with the delimiter).
        for (run, want_oversized) in [(MAX_FRAME - 1, false), (MAX_FRAME, true)] {
            let mut f = std::vec![1u8; run];
            f.push(0);
            let got = frames(&f);
            assert_eq!(got.len(), 1);
            assert_eq!(
                got[0] == Err(FrameError::Oversized),
                want_oversized,
                "run {run}"
            );
        }
    }

    #[test]
    fn trailing_bytes_and_unknown_variants_are_bad_messages() {
        let msg = HostFrame {
            seq: 1,
            req_id: 2,
            cmd: Command::Status,
        };
        let mut p = [0u8; 64];
        let n = to_payload(&msg, &mut p).unwrap();
        assert_eq!(from_payload::<HostFrame>(&p[..n]), Some(msg));
        assert_eq!(from_payload::<HostFrame>(&p[..n + 1]), None);
        // Variant 99 of Command does not exist.
        assert_eq!(from_payload::<HostFrame>(&[1, 2, 99]), None);
        assert_eq!(request_id_of(&[1, 2, 99]), Some(2));
        assert_eq!(after_seq(&[0x81, 0x01, 2, 99]), Some(&[2u8, 99][..]));
        assert_eq!(after_seq(&[0x81, 0x81, 0x81, 0x81, 0x81, 2]), None);
    }

    crate::seeded_proptest! {
        /// The byte-wise decoder decodes as the crate's `decode_in_place`, on frames and on
        /// garbage alike.
        #[test]
        fn cobs_decoding_agrees_with_the_crate(
            data in proptest::collection::vec(proptest::num::u8::ANY, 0..700),
            garbage in proptest::collection::vec(1u8..=255, 0..300),
        ) {
            let mut enc = std::vec![0u8; cobs::max_encoding_length(data.len())];
            let n = cobs::encode(&data, &mut enc);
            enc.truncate(n);
            for input in [enc, garbage] {
                let (mut a, mut b) = (input.clone(), input.clone());
                let ours = cobs_decode_in_place(&mut a);
                let theirs = cobs::decode_in_place(&mut b).ok();
                proptest::prop_assert_eq!(ours, theirs, "{:?}", input);
                if let Some(n) = ours {
                    proptest::prop_assert_eq!(&a[..n], &b[..n]);
                }
            }
        }
    }

    #[test]
    fn payloads_into_a_vec_are_the_slice_bytes_and_refused_past_the_largest() {
        let msg = HostFrame {
            seq: 7,
            req_id: 300,
            cmd: Command::Tick { k: 70_000 },
        };
        let mut buf = [0u8; MAX_PAYLOAD];
        let n = to_payload(&msg, &mut buf).unwrap();
        let mut v = heapless::Vec::new();
        v.extend_from_slice(b"old").unwrap();
        to_payload_vec(&msg, &mut v).unwrap();
        assert_eq!(&v[..], &buf[..n]);
        let big: heapless::Vec<u8, 4096> = (0..MAX_PAYLOAD).map(|_| 0xaa).collect();
        assert_eq!(to_payload_vec(&big, &mut v), Err(EncodeError::TooLarge));
        let fits: heapless::Vec<u8, 4096> = (0..MAX_PAYLOAD - 2).map(|_| 0xaa).collect();
        to_payload_vec(&fits, &mut v).unwrap();
        assert_eq!(v.len(), MAX_PAYLOAD);
        // The frame bound is what framing needs: a frame of every length fits it exactly.
        for len in [0, 1, 253, 254, 255, 1000, MAX_PAYLOAD] {
            let p = std::vec![1u8; len];
            for key in [None, Some(crate::sign::Key::new([3; 32]))] {
                let need = frame_len_max(len, key.is_some());
                let mut out = std::vec![0u8; need];
                let sign = key.as_ref().map(|k| (k, 1, 5));
                assert!(frame_parts_signed(&[&p], sign, &mut out).is_ok(), "{len}");
                let mut short = std::vec![0u8; need - 1];
                assert!(
                    frame_parts_signed(&[&p], sign, &mut short).is_err(),
                    "{len}"
                );
            }
        }
    }

    #[test]
    fn a_full_cobs_block_at_the_end_is_not_followed_by_an_empty_one() {
        // 254 non-zero bytes (version, payload, CRC) make one full block, code 0xff; the
        // encoder does not add a trailing 0x01 block, and the decoder reads the frame either
        // way (as the document says).
        let mut body = std::vec![7u8; 250];
        body.insert(0, PROTOCOL_VERSION);
        let crc = CRC32.checksum(&body).to_le_bytes();
        assert!(!crc.contains(&0), "pick a body whose CRC has no zero byte");
        body.extend_from_slice(&crc);
        assert_eq!(body.len(), 255);
        // 255 bytes: a full block of 254, then a block of 1.
        let mut out = [0u8; 300];
        let n = cobs::encode(&body[..254], &mut out);
        assert_eq!(&out[..2], &[0xff, PROTOCOL_VERSION]);
        assert_eq!(n, 255, "no 0x01 block after a full one at the end");
        let mut with_extra = out[..n].to_vec();
        with_extra.push(0x01);
        let mut a = out[..n].to_vec();
        let da = cobs::decode_in_place(&mut a).unwrap();
        let db = cobs::decode_in_place(&mut with_extra).unwrap();
        assert_eq!(&a[..da], &body[..254]);
        assert_eq!(&with_extra[..db], &body[..254]);
    }
}
