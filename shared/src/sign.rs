//! Frame signatures: MAVLink 2's construction on this protocol's frames.
//!
//! ```text
//! signed frame = COBS(version | 0x80, payload, link, timestamp, tag, crc32_le(all before)) 0x00
//! link         = u8: which sender (the host 1.., the device 0)
//! timestamp    = u48 little-endian: 10 us units since 2015-01-01 UTC, or any counter, strictly
//!                increasing per link
//! tag          = the first 6 bytes of SHA-256(key | 32 zero bytes | version | payload | link |
//!                timestamp)
//! ```
//!
//! The key is padded with zeros to one SHA-256 block (64 bytes), as HMAC pads its key: that
//! block depends on the key alone, so its compression is done once, when the key is
//! provisioned ([`Key::new`] keeps the hash state after it), and a frame costs only the
//! compressions of its own bytes: two for a frame of 100 bytes instead of three. The zeros
//! are public and fixed; the secret in front of every message is the same 256-bit key.
//!
//! Why this and not an HMAC: the same security argument MAVLink 2 rests on (a 256-bit secret
//! key in front of the message; SHA-256's length extension needs the whole digest, of which
//! only 48 bits are sent, and the CRC and COBS framing end the message anyway), at half the
//! cost: HMAC-SHA256 hashes two extra blocks (the outer hash's) for every frame, which on a
//! Cortex-M4 is the difference between meeting the 5 000-instruction budget for a 100-byte
//! frame and not. 48 bits make a forgery a 2^-48 guess per frame, and each
//! guess costs the forger a frame on a 115 200 baud link.
//!
//! Replays: a receiver keeps, per link, the last timestamp it accepted ([`Replay`]) and
//! refuses a frame whose timestamp is not newer. The CRC covers the signature, so line noise
//! stays a CRC error and never looks like an attack.
//!
//! The key is never printed: [`Key`]'s `Debug` hides it.
use sha2::digest::generic_array::GenericArray;

/// Bytes of a key.
pub const KEY_LEN: usize = 32;
/// Bytes a signature adds to a frame: link, timestamp, tag.
pub const SIG_LEN: usize = 1 + 6 + 6;
/// The version byte's flag of a signed frame.
pub const SIGNED: u8 = 0x80;
/// Largest timestamp (48 bits).
pub const MAX_TIMESTAMP: u64 = (1 << 48) - 1;

/// A signing key (32 secret bytes), with the SHA-256 state after its padded block.
#[derive(Clone)]
pub struct Key {
    bytes: [u8; KEY_LEN],
    /// SHA-256's state after `bytes` and the zeros to the end of the block.
    prefix: [u32; 8],
}

/// Bytes the tag hashes after the frame's: its link and timestamp.
const TAIL: usize = 1 + 6;

/// SHA-256's initial state (FIPS 180-4, 5.3.3).
const IV: [u32; 8] = [
    0x6a09_e667,
    0xbb67_ae85,
    0x3c6e_f372,
    0xa54f_f53a,
    0x510e_527f,
    0x9b05_688c,
    0x1f83_d9ab,
    0x5be0_cd19,
];

/// One SHA-256 block into `state` (the crate's compression function).
fn compress(state: &mut [u32; 8], block: &[u8; 64]) {
    sha2::compress256(
        state,
        core::slice::from_ref(GenericArray::from_slice(block)),
    );
}

/// The rest of a SHA-256 whose first block is compressed in `state`: `parts`, then `tail`,
/// hashed as their concatenation and padded (FIPS 180-4, 5.1.1).
///
/// Measured on the board (a 100-byte frame's check, besides its two compressions): about
/// 570 instructions with every byte through a block buffer, 380 with whole blocks compressed
/// where they lie (only the bytes around them pass through the buffer, and the padding's
/// zeros written only over bytes an earlier block left there), and the tail one fixed-size
/// store: 4 840 for the whole check (`Cost.check`). A clone of the crate's `Sha256` after
/// the key's block buffers every byte, and its finalisation takes 296 B more flash, which
/// the signing's 10 KB budget has not to spare.
fn finish<'a>(
    state: [u32; 8],
    parts: impl IntoIterator<Item = &'a [u8]>,
    tail: &[u8; TAIL],
) -> [u32; 8] {
    let mut h = Tail {
        state,
        block: [0; 64],
        fill: 0,
        stale: false,
        total: 64,
    };
    for part in parts {
        h.absorb(part);
    }
    // The tail as one fixed-size store where it fits (it almost always does).
    // (The block must keep a byte for the padding's first: a full block is compressed.)
    let fill = h.fill;
    match h
        .block
        .get_mut(fill..fill + TAIL)
        .filter(|_| fill + TAIL < 64)
        .and_then(|d| <&mut [u8; TAIL]>::try_from(d).ok())
    {
        Some(d) => {
            *d = *tail;
            h.fill += TAIL;
            h.total += TAIL as u64;
        }
        None => h.absorb(tail),
    }
    h.pad()
}

/// A SHA-256 after its first block, absorbing the rest ([`finish`]).
struct Tail {
    state: [u32; 8],
    block: [u8; 64],
    /// Bytes of `block` in use.
    fill: usize,
    /// Whether bytes of `block` past `fill` may be non-zero (a block was compressed from it).
    stale: bool,
    /// Bytes hashed, the first block's included.
    total: u64,
}

impl Tail {
    fn absorb(&mut self, mut part: &[u8]) {
        self.total += part.len() as u64;
        if self.fill > 0 {
            let n = part.len().min(64 - self.fill);
            let (now, rest) = part.split_at(n);
            if let Some(dst) = self.block.get_mut(self.fill..self.fill + n) {
                dst.copy_from_slice(now);
            }
            self.fill += n;
            part = rest;
            if self.fill < 64 {
                return;
            }
            compress(&mut self.state, &self.block);
            (self.fill, self.stale) = (0, true);
        }
        let whole = part.chunks_exact(64);
        let rest = whole.remainder();
        for b in whole {
            if let Ok(b) = b.try_into() {
                compress(&mut self.state, b);
            }
        }
        if let Some(dst) = self.block.get_mut(..rest.len()) {
            dst.copy_from_slice(rest);
        }
        self.fill = rest.len();
    }

    /// Pads (FIPS 180-4, 5.1.1) and compresses the last block or two.
    fn pad(mut self) -> [u32; 8] {
        let fill = self.fill;
        if let Some(b) = self.block.get_mut(fill) {
            *b = 0x80;
        }
        if self.stale {
            if let Some(rest) = self.block.get_mut(fill + 1..) {
                rest.fill(0);
            }
        }
        if fill + 1 > 56 {
            compress(&mut self.state, &self.block);
            self.block = [0; 64];
        }
        if let Some(len) = self.block.get_mut(56..) {
            len.copy_from_slice(&(self.total * 8).to_be_bytes());
        }
        compress(&mut self.state, &self.block);
        self.state
    }
}

impl PartialEq for Key {
    fn eq(&self, other: &Self) -> bool {
        self.bytes == other.bytes
    }
}

impl Eq for Key {}

impl core::fmt::Debug for Key {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("Key(<secret>)")
    }
}

/// Why a key's text is not a key.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KeyError {
    /// Not 64 hexadecimal digits (whitespace around them allowed): how many digits there were.
    Length(usize),
    /// A character that is not a hexadecimal digit, at this position.
    NotHex(usize),
    /// All 32 bytes zero: the value of an unprovisioned or erased key, never a secret.
    Zero,
}

impl core::fmt::Display for KeyError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Length(n) => write!(f, "expected 64 hexadecimal digits (32 bytes), found {n}"),
            Self::NotHex(i) => write!(f, "character {i} is not a hexadecimal digit"),
            Self::Zero => write!(
                f,
                "all 32 bytes are zero: not a secret (generate one, e.g. `openssl rand -hex 32`)"
            ),
        }
    }
}

impl core::error::Error for KeyError {}

impl Key {
    /// A key from its bytes (compresses its block once: about one frame's signing).
    pub fn new(bytes: [u8; KEY_LEN]) -> Self {
        let mut block = [0u8; 64];
        if let Some(k) = block.get_mut(..KEY_LEN) {
            k.copy_from_slice(&bytes);
        }
        let mut prefix = IV;
        compress(&mut prefix, &block);
        Self { bytes, prefix }
    }

    /// A key from 64 hexadecimal digits (a key file's text; surrounding whitespace allowed).
    /// All zeros is refused ([`KeyError::Zero`]): it is what an unprovisioned key looks like.
    pub fn from_hex(text: &[u8]) -> Result<Self, KeyError> {
        let start = text
            .iter()
            .position(|b| !b.is_ascii_whitespace())
            .unwrap_or(text.len());
        let end = text
            .iter()
            .rposition(|b| !b.is_ascii_whitespace())
            .map_or(start, |i| i + 1);
        let digits = text.get(start..end).unwrap_or(&[]);
        if digits.len() != 2 * KEY_LEN {
            return Err(KeyError::Length(digits.len()));
        }
        let hex = |i: usize| -> Result<u8, KeyError> {
            let c = digits.get(i).copied().unwrap_or(b' ');
            match c {
                b'0'..=b'9' => Ok(c - b'0'),
                b'a'..=b'f' => Ok(c - b'a' + 10),
                b'A'..=b'F' => Ok(c - b'A' + 10),
                _ => Err(KeyError::NotHex(start + i)),
            }
        };
        let mut out = [0u8; KEY_LEN];
        for (i, b) in out.iter_mut().enumerate() {
            *b = (hex(2 * i)? << 4) | hex(2 * i + 1)?;
        }
        if out == [0; KEY_LEN] {
            return Err(KeyError::Zero);
        }
        Ok(Self::new(out))
    }

    /// The tag of `body` (version byte and payload, in pieces hashed as their
    /// concatenation) sent on `link` at `timestamp`.
    pub fn tag<'a>(
        &self,
        body: impl IntoIterator<Item = &'a [u8]>,
        link: u8,
        timestamp: u64,
    ) -> [u8; 6] {
        let [t0, t1, t2, t3, t4, t5, _, _] = timestamp.to_le_bytes();
        let tail = [link, t0, t1, t2, t3, t4, t5];
        let state = finish(self.prefix, body, &tail);
        let [a, b, c, e] = state[0].to_be_bytes();
        let [f, g, ..] = state[1].to_be_bytes();
        [a, b, c, e, f, g]
    }
}

/// The signature a frame carries.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Signature {
    /// The sender's link.
    pub link: u8,
    /// Its timestamp (48 bits).
    pub timestamp: u64,
    /// The tag.
    pub tag: [u8; 6],
}

impl Signature {
    /// The signature's bytes as the frame carries them.
    pub fn to_bytes(&self) -> [u8; SIG_LEN] {
        let [t0, t1, t2, t3, t4, t5, _, _] = self.timestamp.to_le_bytes();
        let [a, b, c, d, e, f] = self.tag;
        [self.link, t0, t1, t2, t3, t4, t5, a, b, c, d, e, f]
    }

    /// Reads the signature block of a frame.
    pub fn from_bytes(b: &[u8; SIG_LEN]) -> Self {
        let [link, t0, t1, t2, t3, t4, t5, a, c, d, e, f, g] = *b;
        Self {
            link,
            timestamp: u64::from_le_bytes([t0, t1, t2, t3, t4, t5, 0, 0]),
            tag: [a, c, d, e, f, g],
        }
    }
}

/// Why a frame's signature was not accepted. A refused frame changes nothing.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum SignError {
    /// Signing is on and the frame is not signed.
    Unsigned,
    /// The tag is not the key's for this frame (a wrong key, or a changed frame).
    BadSignature,
    /// The timestamp is not newer than the last one accepted on its link.
    Replay,
    /// A signed frame, and this side has no key to check it with.
    NoKey,
    /// More links than the receiver keeps timestamps for.
    TooManyLinks,
}

impl core::fmt::Display for SignError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Unsigned => write!(f, "unsigned frame, and signing is on"),
            Self::BadSignature => write!(f, "bad signature"),
            Self::Replay => write!(
                f,
                "replayed frame (timestamp not newer than the link's last)"
            ),
            Self::NoKey => write!(f, "signed frame, and no key to check it"),
            Self::TooManyLinks => write!(f, "more signing links than kept"),
        }
    }
}

impl core::error::Error for SignError {}

/// The last timestamp accepted on each of up to `LINKS` links.
#[derive(Clone, Debug, Default)]
pub struct Replay<const LINKS: usize> {
    last: heapless::Vec<(u8, u64), LINKS>,
}

impl<const LINKS: usize> Replay<LINKS> {
    /// Nothing seen yet.
    pub const fn new() -> Self {
        Self {
            last: heapless::Vec::new(),
        }
    }

    /// Whether `timestamp` on `link` is newer than the last accepted there (nothing changes).
    pub fn check(&self, link: u8, timestamp: u64) -> Result<(), SignError> {
        match self.last.iter().find(|(l, _)| *l == link) {
            Some(&(_, last)) if timestamp <= last => Err(SignError::Replay),
            Some(_) => Ok(()),
            None if self.last.is_full() => Err(SignError::TooManyLinks),
            None => Ok(()),
        }
    }

    /// Records `timestamp` as `link`'s last (after [`Replay::check`] passed).
    pub fn accept(&mut self, link: u8, timestamp: u64) {
        if let Some(e) = self.last.iter_mut().find(|(l, _)| *l == link) {
            e.1 = e.1.max(timestamp);
        } else {
            let _ = self.last.push((link, timestamp));
        }
    }

    /// The newest timestamp accepted on any link.
    pub fn newest(&self) -> u64 {
        self.last.iter().map(|&(_, t)| t).max().unwrap_or(0)
    }
}

/// Checks the signature of a frame whose body (version byte and payload) is `body`, against
/// `key` and the replay state; on success records its timestamp.
pub fn verify<const LINKS: usize>(
    key: &Key,
    body: &[u8],
    sig: &Signature,
    replay: &mut Replay<LINKS>,
) -> Result<(), SignError> {
    // Constant time: the tag comparison does not stop at the first differing byte.
    let want = key.tag([body], sig.link, sig.timestamp);
    let diff = want
        .iter()
        .zip(&sig.tag)
        .fold(0u8, |acc, (a, b)| acc | (a ^ b));
    if diff != 0 {
        return Err(SignError::BadSignature);
    }
    replay.check(sig.link, sig.timestamp)?;
    replay.accept(sig.link, sig.timestamp);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_parse_from_hex_and_never_print() {
        let text = b"  000102030405060708090a0b0c0d0e0f101112131415161718191A1B1C1D1E1F\n";
        let k = Key::from_hex(text).unwrap();
        assert_eq!(k, Key::new(core::array::from_fn(|i| i as u8)));
        assert_eq!(std::format!("{k:?}"), "Key(<secret>)");
        assert_eq!(Key::from_hex(b"00"), Err(KeyError::Length(2)));
        assert_eq!(Key::from_hex(&[b'0'; 64]), Err(KeyError::Zero));
        let mut bad = text.to_vec();
        bad[5] = b'g';
        assert_eq!(Key::from_hex(&bad), Err(KeyError::NotHex(5)));
    }

    #[test]
    fn the_tag_is_sha256_of_the_padded_key_the_body_link_and_timestamp() {
        let key: [u8; KEY_LEN] = core::array::from_fn(|i| i as u8 * 3);
        let body: &[u8] =
            b"\x86 a frame of some length, longer than one block would hold once padded: 64+";
        let mut plain = std::vec::Vec::new();
        plain.extend_from_slice(&key);
        plain.extend_from_slice(&[0; 32]);
        plain.extend_from_slice(body);
        plain.push(3);
        plain.extend_from_slice(&0x0102_0304_0506u64.to_le_bytes()[..6]);
        use sha2::Digest;
        let d: [u8; 32] = sha2::Sha256::digest(&plain).into();
        assert_eq!(Key::new(key).tag([body], 3, 0x0102_0304_0506), d[..6]);
        // Every length across the block boundaries, in pieces of every split.
        for n in 0..200usize {
            let body: std::vec::Vec<u8> = (0..n).map(|i| i as u8 ^ 0x5a).collect();
            let mut plain = std::vec::Vec::from(&key[..]);
            plain.extend_from_slice(&[0; 32]);
            plain.extend_from_slice(&body);
            plain.extend_from_slice(&[9, 1, 0, 0, 0, 0, 0]);
            let d: [u8; 32] = sha2::Sha256::digest(&plain).into();
            let (a, b) = body.split_at(n / 3);
            assert_eq!(Key::new(key).tag([a, b], 9, 1), d[..6], "{n} bytes");
            // Three pieces cut anywhere: whole blocks inside a piece, across two, or none.
            for i in (0..=n).step_by(5) {
                for j in (i..=n).step_by(7) {
                    let (a, rest) = body.split_at(i);
                    let (b, c) = rest.split_at(j - i);
                    assert_eq!(
                        Key::new(key).tag([a, b, c], 9, 1),
                        d[..6],
                        "{n} at {i}, {j}"
                    );
                }
            }
        }
    }

    #[test]
    fn a_tag_depends_on_key_body_link_and_timestamp_and_replays_are_refused() {
        let k = Key::new([7; KEY_LEN]);
        let body: &[u8] = b"\x85hello";
        let t = k.tag([body], 1, 1000);
        assert_ne!(t, Key::new([8; KEY_LEN]).tag([body], 1, 1000));
        assert_ne!(t, k.tag([&b"\x85hellp"[..]], 1, 1000));
        assert_ne!(t, k.tag([body], 2, 1000));
        assert_ne!(t, k.tag([body], 1, 1001));
        // Pieces hash as their concatenation.
        assert_eq!(t, k.tag([&b"\x85he"[..], &b"llo"[..]], 1, 1000));
        let sig = Signature {
            link: 1,
            timestamp: 1000,
            tag: t,
        };
        assert_eq!(Signature::from_bytes(&sig.to_bytes()), sig);
        let mut r = Replay::<2>::new();
        assert_eq!(verify(&k, body, &sig, &mut r), Ok(()));
        assert_eq!(verify(&k, body, &sig, &mut r), Err(SignError::Replay));
        let mut flipped = sig;
        flipped.tag[5] ^= 1;
        assert_eq!(
            verify(&k, body, &flipped, &mut Replay::<2>::new()),
            Err(SignError::BadSignature)
        );
        // Another link has its own clock; a third does not fit in two.
        let s2 = Signature {
            link: 2,
            timestamp: 5,
            tag: k.tag([body], 2, 5),
        };
        assert_eq!(verify(&k, body, &s2, &mut r), Ok(()));
        let s3 = Signature {
            link: 3,
            timestamp: 5,
            tag: k.tag([body], 3, 5),
        };
        assert_eq!(verify(&k, body, &s3, &mut r), Err(SignError::TooManyLinks));
        assert_eq!(r.newest(), 1000);
    }
}
