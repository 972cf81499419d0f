//! The `graph.bin` format: a precomputed skyroad segment graph, read in place from flash.
//!
//! All integers and floats are little-endian. The file is one header followed by five
//! sections, back to back, with no padding between them:
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 8 | magic `SKYGRAPH` |
//! | 8 | 2 | format version ([`FORMAT_VERSION`]) |
//! | 10 | 2 | header length in bytes ([`HEADER_LEN`]) |
//! | 12 | 4 | total file length in bytes |
//! | 16 | 4 | CRC-32/ISO-HDLC of bytes `20..total` (everything after this field) |
//! | 20 | 32 | SHA-256 of the source city file |
//! | 52 | 4 | grid `nx` (cells along x) |
//! | 56 | 4 | grid `ny` |
//! | 60 | 4 | `cell_m` (f32) |
//! | 64 | 2 | floor count |
//! | 66 | 2 | reserved, zero |
//! | 68 | 4 | skyroad count |
//! | 72 | 4 | segment count `S` |
//! | 76 | 4 | edge count `E` |
//! | 80 | 4 | strongly connected component count (component 0 is the largest) |
//! | 84 | 4 | narrowest skyroad width measured on the grid, metres (f32) |
//!
//! Sections, in order:
//! 1. floors, [`FLOOR_RECORD_LEN`] bytes each: altitude (f32), nominal direction code (u8,
//!    see [`Direction`]), 3 reserved bytes.
//! 2. segments, [`SEGMENT_RECORD_LEN`] bytes each: floor index (u16, 0-based), direction code
//!    (u8), flags (u8, [`Segment::FLAG_CUL_DE_SAC`]), skyroad id (u32), component id (u32),
//!    cell count (u32), centre x, y, z in metres (3 x f32).
//! 3. edge offsets: `S + 1` u32, CSR row starts; offset 0 is 0 and the last is `E`.
//! 4. edge targets: `E` u32 segment ids, each row sorted ascending.
//! 5. cell map: `floors * ny * nx` u32, indexed `[floor][iy][ix]`, the segment holding the
//!    cell or [`NO_SEGMENT`].
//!
//! [`GraphView::from_bytes`] checks every one of these facts once; afterwards no accessor can
//! fail or panic, and out-of-range ids given by a caller answer `None`.

use core::fmt;

/// File magic.
pub const MAGIC: [u8; 8] = *b"SKYGRAPH";
/// The only format version this crate reads and writes.
pub const FORMAT_VERSION: u16 = 1;
/// Header length in bytes.
pub const HEADER_LEN: usize = 88;
/// Bytes per floor record.
pub const FLOOR_RECORD_LEN: usize = 8;
/// Bytes per segment record.
pub const SEGMENT_RECORD_LEN: usize = 28;
/// Cell-map value of a cell that belongs to no segment (keep-out or too narrow).
pub const NO_SEGMENT: u32 = u32::MAX;
/// Offset of the first byte covered by the CRC.
const CRC_START: usize = 20;

/// The CRC's lookup table: slice-by-16 (16 KiB, about 8x faster) with the `std` feature,
/// where graphs are encoded and checked by the megabyte; the 1 KiB byte-wise table on the
/// firmware, which checks its graph once at start-up.
#[cfg(feature = "std")]
pub type CrcTable = crc::Table<16>;
/// The CRC's lookup table (see the `std` variant).
#[cfg(not(feature = "std"))]
pub type CrcTable = crc::Table<1>;

/// CRC used by the graph format (and by the wire protocol): CRC-32/ISO-HDLC, the zlib one.
pub const CRC32: crc::Crc<u32, CrcTable> = crc::Crc::<u32, CrcTable>::new(&crc::CRC_32_ISO_HDLC);

/// Index of a segment in the graph, `0..segment_count`.
pub type SegmentId = u32;

/// A horizontal direction of motion: a floor's nominal direction or a skyroad's.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[repr(u8)]
pub enum Direction {
    /// East.
    PlusX = 0,
    /// North.
    PlusY = 1,
    /// West.
    MinusX = 2,
    /// South.
    MinusY = 3,
}

impl Direction {
    /// Decodes a direction code; `None` for codes above 3.
    pub const fn from_code(code: u8) -> Option<Self> {
        match code {
            0 => Some(Self::PlusX),
            1 => Some(Self::PlusY),
            2 => Some(Self::MinusX),
            3 => Some(Self::MinusY),
            _ => None,
        }
    }

    /// The code stored in `graph.bin`.
    pub const fn code(self) -> u8 {
        self as u8
    }

    /// Unit vector `[dx, dy]`.
    pub const fn vector(self) -> [i8; 2] {
        match self {
            Self::PlusX => [1, 0],
            Self::PlusY => [0, 1],
            Self::MinusX => [-1, 0],
            Self::MinusY => [0, -1],
        }
    }

    /// The reverse direction.
    pub const fn opposite(self) -> Self {
        match self {
            Self::PlusX => Self::MinusX,
            Self::PlusY => Self::MinusY,
            Self::MinusX => Self::PlusX,
            Self::MinusY => Self::PlusY,
        }
    }

    /// Turned 90 degrees counter-clockwise about +z (the paper's n2 from n1).
    pub const fn ccw(self) -> Self {
        match self {
            Self::PlusX => Self::PlusY,
            Self::PlusY => Self::MinusX,
            Self::MinusX => Self::MinusY,
            Self::MinusY => Self::PlusX,
        }
    }

    /// True when the two directions lie on the same axis (equal or opposite).
    pub const fn is_parallel(self, other: Self) -> bool {
        (self as u8) % 2 == (other as u8) % 2
    }
}

/// One skyroad segment: a node of the graph.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Segment {
    /// Floor index, 0-based (floor `h` of the paper is index `h - 1`).
    pub floor: u16,
    /// Direction of travel along the segment.
    pub direction: Direction,
    /// Bit flags, see [`Segment::FLAG_CUL_DE_SAC`].
    pub flags: u8,
    /// Skyroad the segment belongs to (unique across floors).
    pub skyroad: u32,
    /// Strongly connected component; 0 is the largest.
    pub component: u32,
    /// Number of grid cells in the segment.
    pub cells: u32,
    /// Centre in metres `[x, y, z]`.
    pub center: [f32; 3],
}

impl Segment {
    /// The segment has no downstream successor on its own floor (its skyroad ends against a
    /// keep-out zone): it can be left only by a vertical passing zone.
    pub const FLAG_CUL_DE_SAC: u8 = 1;
}

/// One floor of the airspace.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Floor {
    /// Altitude in metres.
    pub altitude_m: f32,
    /// Nominal direction n1 of the floor.
    pub direction: Direction,
}

/// The fixed-size header fields.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Header {
    /// Format version of the blob.
    pub format_version: u16,
    /// SHA-256 of the city file the graph was built from.
    pub city_hash: [u8; 32],
    /// CRC-32 stored in the blob; it identifies the graph (the hello handshake compares it).
    pub crc: u32,
    /// Cells along x.
    pub nx: u32,
    /// Cells along y.
    pub ny: u32,
    /// Cell size in metres.
    pub cell_m: f32,
    /// Number of floors.
    pub floors: u16,
    /// Number of skyroads.
    pub skyroads: u32,
    /// Number of segments.
    pub segments: u32,
    /// Number of directed edges.
    pub edges: u32,
    /// Number of strongly connected components.
    pub components: u32,
    /// Narrowest skyroad width measured on the grid, metres.
    pub min_width_m: f32,
}

/// Why a blob is not a valid graph.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum GraphError {
    /// Fewer bytes than the header or the sections need.
    Truncated {
        /// Bytes required.
        needed: usize,
        /// Bytes present.
        got: usize,
    },
    /// The first 8 bytes are not `SKYGRAPH`.
    BadMagic,
    /// A format version this build does not read.
    UnsupportedVersion {
        /// Version in the blob.
        found: u16,
        /// Version this build reads.
        supported: u16,
    },
    /// The header length or the total length disagrees with the blob.
    LengthMismatch {
        /// Length the header announces (or the sections add up to).
        expected: usize,
        /// Length present.
        got: usize,
    },
    /// The CRC does not match the contents.
    BadCrc {
        /// CRC stored in the header.
        stored: u32,
        /// CRC of the contents.
        computed: u32,
    },
    /// A header field is out of range (named).
    BadHeader {
        /// The field.
        field: &'static str,
    },
    /// A floor record is invalid.
    BadFloor {
        /// Floor index.
        floor: u32,
    },
    /// A segment record has an out-of-range field.
    BadSegment {
        /// Segment id.
        segment: u32,
        /// The field.
        field: &'static str,
    },
    /// The CSR offsets are not monotone or do not end at the edge count.
    BadEdgeOffsets {
        /// Segment whose row is wrong.
        segment: u32,
    },
    /// An edge points outside the segment range.
    BadEdgeTarget {
        /// Edge index.
        edge: u32,
    },
    /// A cell-map entry names a segment that does not exist or lies on another floor.
    BadCell {
        /// Index into the cell map.
        index: u32,
    },
}

impl fmt::Display for GraphError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::Truncated { needed, got } => {
                write!(f, "truncated graph: need {needed} bytes, got {got}")
            }
            Self::BadMagic => write!(f, "not a skyroad graph (magic is not SKYGRAPH)"),
            Self::UnsupportedVersion { found, supported } => write!(
                f,
                "graph format version {found} is not supported (this build reads version {supported})"
            ),
            Self::LengthMismatch { expected, got } => {
                write!(f, "graph length mismatch: expected {expected} bytes, got {got}")
            }
            Self::BadCrc { stored, computed } => write!(
                f,
                "graph CRC mismatch: stored {stored:#010x}, computed {computed:#010x} (corrupted file)"
            ),
            Self::BadHeader { field } => write!(f, "graph header field `{field}` is out of range"),
            Self::BadFloor { floor } => write!(f, "graph floor record {floor} is invalid"),
            Self::BadSegment { segment, field } => {
                write!(f, "graph segment {segment}: field `{field}` is out of range")
            }
            Self::BadEdgeOffsets { segment } => {
                write!(f, "graph edge offsets are not monotone at segment {segment}")
            }
            Self::BadEdgeTarget { edge } => {
                write!(f, "graph edge {edge} points outside the segment range")
            }
            Self::BadCell { index } => write!(f, "graph cell map entry {index} is invalid"),
        }
    }
}

impl core::error::Error for GraphError {}

fn bytes_at<const N: usize>(b: &[u8], off: usize) -> [u8; N] {
    let mut out = [0u8; N];
    if let Some(src) = off.checked_add(N).and_then(|end| b.get(off..end)) {
        out.copy_from_slice(src);
    }
    out
}
fn u16_at(b: &[u8], off: usize) -> u16 {
    u16::from_le_bytes(bytes_at(b, off))
}
fn u32_at(b: &[u8], off: usize) -> u32 {
    u32::from_le_bytes(bytes_at(b, off))
}
fn f32_at(b: &[u8], off: usize) -> f32 {
    f32::from_le_bytes(bytes_at(b, off))
}
fn u8_at(b: &[u8], off: usize) -> u8 {
    b.get(off).copied().unwrap_or(0)
}

/// Byte lengths of the five sections for the given counts, or `None` on overflow.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Layout {
    /// Floors section length.
    pub floors: usize,
    /// Segments section length.
    pub segments: usize,
    /// Edge-offsets section length.
    pub offsets: usize,
    /// Edge-targets section length.
    pub targets: usize,
    /// Cell-map section length.
    pub cells: usize,
}

impl Layout {
    /// Section lengths for these counts; `None` if they overflow `usize`.
    pub fn new(floors: u16, segments: u32, edges: u32, nx: u32, ny: u32) -> Option<Self> {
        let s = usize::try_from(segments).ok()?;
        let e = usize::try_from(edges).ok()?;
        let cells = usize::try_from(nx)
            .ok()?
            .checked_mul(usize::try_from(ny).ok()?)?
            .checked_mul(usize::from(floors))?;
        Some(Self {
            floors: usize::from(floors).checked_mul(FLOOR_RECORD_LEN)?,
            segments: s.checked_mul(SEGMENT_RECORD_LEN)?,
            offsets: s.checked_add(1)?.checked_mul(4)?,
            targets: e.checked_mul(4)?,
            cells: cells.checked_mul(4)?,
        })
    }

    /// Total file length including the header.
    pub fn total(&self) -> Option<usize> {
        HEADER_LEN
            .checked_add(self.floors)?
            .checked_add(self.segments)?
            .checked_add(self.offsets)?
            .checked_add(self.targets)?
            .checked_add(self.cells)
    }
}

/// A validated, zero-copy view of a `graph.bin` blob.
#[derive(Clone, Copy, Debug)]
pub struct GraphView<'a> {
    header: Header,
    floors: &'a [u8],
    segments: &'a [u8],
    offsets: &'a [u8],
    targets: &'a [u8],
    cells: &'a [u8],
}

fn split(b: &[u8], len: usize) -> (&[u8], &[u8]) {
    let len = len.min(b.len());
    b.split_at(len)
}

impl<'a> GraphView<'a> {
    /// Validates `bytes` once and returns a view whose accessors cannot fail.
    ///
    /// Checks, in order: length of the header, magic, version, header length, total length,
    /// CRC, header ranges, then every floor, segment, edge offset, edge target and cell entry.
    /// Cost: one pass over the blob (CRC) plus one pass over the sections; no allocation.
    pub fn from_bytes(bytes: &'a [u8]) -> Result<Self, GraphError> {
        if bytes.len() < HEADER_LEN {
            return Err(GraphError::Truncated {
                needed: HEADER_LEN,
                got: bytes.len(),
            });
        }
        if bytes_at::<8>(bytes, 0) != MAGIC {
            return Err(GraphError::BadMagic);
        }
        let version = u16_at(bytes, 8);
        if version != FORMAT_VERSION {
            return Err(GraphError::UnsupportedVersion {
                found: version,
                supported: FORMAT_VERSION,
            });
        }
        let header_len = usize::from(u16_at(bytes, 10));
        if header_len != HEADER_LEN {
            return Err(GraphError::LengthMismatch {
                expected: header_len,
                got: HEADER_LEN,
            });
        }
        let total = usize::try_from(u32_at(bytes, 12)).unwrap_or(usize::MAX);
        if total > bytes.len() {
            return Err(GraphError::Truncated {
                needed: total,
                got: bytes.len(),
            });
        }
        if total != bytes.len() {
            return Err(GraphError::LengthMismatch {
                expected: total,
                got: bytes.len(),
            });
        }
        let stored = u32_at(bytes, 16);
        let computed = CRC32.checksum(bytes.get(CRC_START..).unwrap_or(&[]));
        if stored != computed {
            return Err(GraphError::BadCrc { stored, computed });
        }
        let header = Header {
            format_version: version,
            city_hash: bytes_at(bytes, 20),
            crc: stored,
            nx: u32_at(bytes, 52),
            ny: u32_at(bytes, 56),
            cell_m: f32_at(bytes, 60),
            floors: u16_at(bytes, 64),
            skyroads: u32_at(bytes, 68),
            segments: u32_at(bytes, 72),
            edges: u32_at(bytes, 76),
            components: u32_at(bytes, 80),
            min_width_m: f32_at(bytes, 84),
        };
        if header.nx == 0 {
            return Err(GraphError::BadHeader { field: "nx" });
        }
        if header.ny == 0 {
            return Err(GraphError::BadHeader { field: "ny" });
        }
        if !(header.cell_m.is_finite() && header.cell_m > 0.0) {
            return Err(GraphError::BadHeader { field: "cell_m" });
        }
        if header.floors == 0 {
            return Err(GraphError::BadHeader { field: "floors" });
        }
        if header.segments == NO_SEGMENT {
            return Err(GraphError::BadHeader { field: "segments" });
        }
        if header.components > header.segments {
            return Err(GraphError::BadHeader {
                field: "components",
            });
        }
        if header.segments > 0 && header.components == 0 {
            return Err(GraphError::BadHeader {
                field: "components",
            });
        }
        if header.skyroads > header.segments {
            return Err(GraphError::BadHeader { field: "skyroads" });
        }
        if !(header.min_width_m.is_finite() && header.min_width_m >= 0.0) {
            return Err(GraphError::BadHeader {
                field: "min_width_m",
            });
        }
        let layout = Layout::new(
            header.floors,
            header.segments,
            header.edges,
            header.nx,
            header.ny,
        )
        .ok_or(GraphError::BadHeader { field: "counts" })?;
        let expected = layout
            .total()
            .ok_or(GraphError::BadHeader { field: "counts" })?;
        if expected != total {
            return Err(GraphError::LengthMismatch {
                expected,
                got: total,
            });
        }
        let (_, rest) = split(bytes, HEADER_LEN);
        let (floors, rest) = split(rest, layout.floors);
        let (segments, rest) = split(rest, layout.segments);
        let (offsets, rest) = split(rest, layout.offsets);
        let (targets, cells) = split(rest, layout.targets);
        let view = Self {
            header,
            floors,
            segments,
            offsets,
            targets,
            cells,
        };
        view.validate_sections()?;
        Ok(view)
    }

    fn validate_sections(&self) -> Result<(), GraphError> {
        let h = &self.header;
        for f in 0..u32::from(h.floors) {
            let off = f as usize * FLOOR_RECORD_LEN;
            let alt = f32_at(self.floors, off);
            if !alt.is_finite() || Direction::from_code(u8_at(self.floors, off + 4)).is_none() {
                return Err(GraphError::BadFloor { floor: f });
            }
        }
        for s in 0..h.segments {
            let off = s as usize * SEGMENT_RECORD_LEN;
            let bad = |field| Err(GraphError::BadSegment { segment: s, field });
            if u16_at(self.segments, off) >= h.floors {
                return bad("floor");
            }
            if Direction::from_code(u8_at(self.segments, off + 2)).is_none() {
                return bad("direction");
            }
            if u32_at(self.segments, off + 4) >= h.skyroads {
                return bad("skyroad");
            }
            if u32_at(self.segments, off + 8) >= h.components {
                return bad("component");
            }
            for k in 0..3 {
                if !f32_at(self.segments, off + 16 + 4 * k).is_finite() {
                    return bad("center");
                }
            }
        }
        let mut prev = 0u32;
        for s in 0..=h.segments {
            let o = u32_at(self.offsets, s as usize * 4);
            let ok = if s == 0 { o == 0 } else { o >= prev };
            if !ok || o > h.edges || (s == h.segments && o != h.edges) {
                return Err(GraphError::BadEdgeOffsets { segment: s });
            }
            prev = o;
        }
        for e in 0..h.edges {
            if u32_at(self.targets, e as usize * 4) >= h.segments {
                return Err(GraphError::BadEdgeTarget { edge: e });
            }
        }
        let per_floor = h.nx as usize * h.ny as usize;
        for (i, chunk) in self.cells.chunks_exact(4).enumerate() {
            let v = u32::from_le_bytes(bytes_at(chunk, 0));
            if v == NO_SEGMENT {
                continue;
            }
            let floor = i / per_floor;
            let seg_floor = self.segment(v).map(|s| usize::from(s.floor));
            if seg_floor != Some(floor) {
                return Err(GraphError::BadCell {
                    index: u32::try_from(i).unwrap_or(u32::MAX),
                });
            }
        }
        Ok(())
    }

    /// The header.
    pub fn header(&self) -> &Header {
        &self.header
    }

    /// Number of segments.
    pub fn segment_count(&self) -> u32 {
        self.header.segments
    }

    /// Number of directed edges.
    pub fn edge_count(&self) -> u32 {
        self.header.edges
    }

    /// Number of floors.
    pub fn floor_count(&self) -> u16 {
        self.header.floors
    }

    /// Floor `index` (0-based), or `None` if out of range.
    pub fn floor(&self, index: u16) -> Option<Floor> {
        if index >= self.header.floors {
            return None;
        }
        let off = usize::from(index) * FLOOR_RECORD_LEN;
        Some(Floor {
            altitude_m: f32_at(self.floors, off),
            direction: Direction::from_code(u8_at(self.floors, off + 4))?,
        })
    }

    /// Segment `id`, or `None` if out of range.
    pub fn segment(&self, id: SegmentId) -> Option<Segment> {
        if id >= self.header.segments {
            return None;
        }
        let off = id as usize * SEGMENT_RECORD_LEN;
        let b = self.segments;
        Some(Segment {
            floor: u16_at(b, off),
            direction: Direction::from_code(u8_at(b, off + 2))?,
            flags: u8_at(b, off + 3),
            skyroad: u32_at(b, off + 4),
            component: u32_at(b, off + 8),
            cells: u32_at(b, off + 12),
            center: [
                f32_at(b, off + 16),
                f32_at(b, off + 20),
                f32_at(b, off + 24),
            ],
        })
    }

    /// Component id of segment `id` (O(1)), or `None` if out of range.
    pub fn component(&self, id: SegmentId) -> Option<u32> {
        if id >= self.header.segments {
            return None;
        }
        Some(u32_at(self.segments, id as usize * SEGMENT_RECORD_LEN + 8))
    }

    /// Centre of segment `id` in metres (O(1)), or `None` if out of range.
    #[inline]
    pub fn center(&self, id: SegmentId) -> Option<[f32; 3]> {
        // The segment section holds exactly `segments` records, so this one bounds check
        // also rejects an id out of range. The A* calls this once per edge it relaxes.
        let off = (id as usize).checked_mul(SEGMENT_RECORD_LEN)? + 16;
        let (c, _) = self.segments.get(off..)?.split_first_chunk::<12>()?;
        Some([
            f32::from_le_bytes([c[0], c[1], c[2], c[3]]),
            f32::from_le_bytes([c[4], c[5], c[6], c[7]]),
            f32::from_le_bytes([c[8], c[9], c[10], c[11]]),
        ])
    }

    /// Segments reachable in one move from `id`, ascending; empty if `id` is out of range.
    #[inline]
    pub fn successors(&self, id: SegmentId) -> Successors<'a> {
        if id >= self.header.segments {
            return Successors { bytes: &[] };
        }
        let start = u32_at(self.offsets, id as usize * 4) as usize * 4;
        let end = u32_at(self.offsets, id as usize * 4 + 4) as usize * 4;
        Successors {
            bytes: self.targets.get(start..end).unwrap_or(&[]),
        }
    }

    /// The segment holding cell `(ix, iy)` of floor `floor`, if any.
    pub fn cell_segment(&self, floor: u16, ix: u32, iy: u32) -> Option<SegmentId> {
        let h = &self.header;
        if floor >= h.floors || ix >= h.nx || iy >= h.ny {
            return None;
        }
        let per_floor = h.nx as usize * h.ny as usize;
        let i = usize::from(floor) * per_floor + iy as usize * h.nx as usize + ix as usize;
        let v = u32_at(self.cells, i * 4);
        (v != NO_SEGMENT).then_some(v)
    }

    /// The segment holding the point `(x, y, z)` in metres: the nearest floor by altitude,
    /// then the cell under the point.
    pub fn locate(&self, x: f32, y: f32, z: f32) -> Option<SegmentId> {
        let h = &self.header;
        if !(x.is_finite() && y.is_finite() && z.is_finite()) || x < 0.0 || y < 0.0 {
            return None;
        }
        let mut best: Option<(u16, f32)> = None;
        for f in 0..h.floors {
            let d = self
                .floor(f)
                .map_or(f32::INFINITY, |fl| (fl.altitude_m - z).abs());
            if best.is_none_or(|(_, bd)| d < bd) {
                best = Some((f, d));
            }
        }
        let (floor, _) = best?;
        // Truncation is the cell rule: cell ix spans [ix * cell_m, (ix + 1) * cell_m).
        let ix = (x / h.cell_m) as u32;
        let iy = (y / h.cell_m) as u32;
        self.cell_segment(floor, ix, iy)
    }
}

/// Iterator over the successors of one segment.
#[derive(Clone, Debug)]
pub struct Successors<'a> {
    bytes: &'a [u8],
}

impl Iterator for Successors<'_> {
    type Item = SegmentId;

    #[inline]
    fn next(&mut self) -> Option<SegmentId> {
        let (head, tail) = self.bytes.split_first_chunk::<4>()?;
        self.bytes = tail;
        Some(u32::from_le_bytes(*head))
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        let n = self.bytes.len() / 4;
        (n, Some(n))
    }
}

impl ExactSizeIterator for Successors<'_> {}

#[cfg(any(test, feature = "std"))]
pub mod encode {
    //! The host-side writer of `graph.bin`.
    extern crate std;
    use super::*;
    use std::vec::Vec;

    /// Everything a graph holds, in owned form.
    #[derive(Clone, Debug, PartialEq)]
    pub struct GraphData {
        /// SHA-256 of the source city file.
        pub city_hash: [u8; 32],
        /// Cells along x.
        pub nx: u32,
        /// Cells along y.
        pub ny: u32,
        /// Cell size, metres.
        pub cell_m: f32,
        /// Floors, bottom up.
        pub floors: Vec<Floor>,
        /// Number of skyroads.
        pub skyroads: u32,
        /// Segments.
        pub segments: Vec<Segment>,
        /// CSR row starts, `segments.len() + 1` entries.
        pub edge_offsets: Vec<u32>,
        /// CSR targets.
        pub edge_targets: Vec<u32>,
        /// Number of strongly connected components.
        pub components: u32,
        /// Narrowest skyroad, metres.
        pub min_width_m: f32,
        /// `floors * ny * nx` segment ids or [`NO_SEGMENT`].
        pub cell_map: Vec<u32>,
    }

    /// Serialises `data`, then checks the result with [`GraphView::from_bytes`] so that an
    /// inconsistent graph can never be written.
    pub fn encode(data: &GraphData) -> Result<Vec<u8>, GraphError> {
        let count = |n: usize, field| u32::try_from(n).map_err(|_| GraphError::BadHeader { field });
        let floors = u16::try_from(data.floors.len())
            .map_err(|_| GraphError::BadHeader { field: "floors" })?;
        let segments = count(data.segments.len(), "segments")?;
        let edges = count(data.edge_targets.len(), "edges")?;
        let layout = Layout::new(floors, segments, edges, data.nx, data.ny)
            .ok_or(GraphError::BadHeader { field: "counts" })?;
        let total = layout
            .total()
            .ok_or(GraphError::BadHeader { field: "counts" })?;
        let total_u32 = count(total, "total length")?;
        let mut out = Vec::with_capacity(total);
        out.extend_from_slice(&MAGIC);
        out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
        out.extend_from_slice(&(HEADER_LEN as u16).to_le_bytes());
        out.extend_from_slice(&total_u32.to_le_bytes());
        out.extend_from_slice(&0u32.to_le_bytes());
        out.extend_from_slice(&data.city_hash);
        out.extend_from_slice(&data.nx.to_le_bytes());
        out.extend_from_slice(&data.ny.to_le_bytes());
        out.extend_from_slice(&data.cell_m.to_le_bytes());
        out.extend_from_slice(&floors.to_le_bytes());
        out.extend_from_slice(&0u16.to_le_bytes());
        out.extend_from_slice(&data.skyroads.to_le_bytes());
        out.extend_from_slice(&segments.to_le_bytes());
        out.extend_from_slice(&edges.to_le_bytes());
        out.extend_from_slice(&data.components.to_le_bytes());
        out.extend_from_slice(&data.min_width_m.to_le_bytes());
        debug_assert_eq!(out.len(), HEADER_LEN);
        for f in &data.floors {
            out.extend_from_slice(&f.altitude_m.to_le_bytes());
            out.extend_from_slice(&[f.direction.code(), 0, 0, 0]);
        }
        for s in &data.segments {
            out.extend_from_slice(&s.floor.to_le_bytes());
            out.extend_from_slice(&[s.direction.code(), s.flags]);
            out.extend_from_slice(&s.skyroad.to_le_bytes());
            out.extend_from_slice(&s.component.to_le_bytes());
            out.extend_from_slice(&s.cells.to_le_bytes());
            for c in s.center {
                out.extend_from_slice(&c.to_le_bytes());
            }
        }
        if data.edge_offsets.len() != data.segments.len() + 1 {
            return Err(GraphError::BadEdgeOffsets { segment: segments });
        }
        for o in &data.edge_offsets {
            out.extend_from_slice(&o.to_le_bytes());
        }
        for t in &data.edge_targets {
            out.extend_from_slice(&t.to_le_bytes());
        }
        let cells = layout.cells / 4;
        if data.cell_map.len() != cells {
            return Err(GraphError::LengthMismatch {
                expected: cells,
                got: data.cell_map.len(),
            });
        }
        for c in &data.cell_map {
            out.extend_from_slice(&c.to_le_bytes());
        }
        let crc = CRC32.checksum(out.get(CRC_START..).unwrap_or(&[]));
        if let Some(slot) = out.get_mut(16..20) {
            slot.copy_from_slice(&crc.to_le_bytes());
        }
        GraphView::from_bytes(&out)?;
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::encode::*;
    use super::*;
    use proptest::prelude::*;

    fn sample() -> Vec<u8> {
        let seg = |floor, dir, x| Segment {
            floor,
            direction: dir,
            flags: 0,
            skyroad: u32::from(floor),
            component: 0,
            cells: 2,
            center: [x, 1.0, 10.0 + f32::from(floor) * 10.0],
        };
        let data = GraphData {
            city_hash: [7; 32],
            nx: 4,
            ny: 2,
            cell_m: 1.0,
            floors: vec![
                Floor {
                    altitude_m: 10.0,
                    direction: Direction::PlusX,
                },
                Floor {
                    altitude_m: 20.0,
                    direction: Direction::PlusY,
                },
            ],
            skyroads: 2,
            segments: vec![
                seg(0, Direction::PlusX, 1.0),
                seg(0, Direction::PlusX, 3.0),
                seg(1, Direction::PlusY, 2.0),
            ],
            edge_offsets: vec![0, 2, 3, 5],
            edge_targets: vec![1, 2, 2, 0, 1],
            components: 1,
            min_width_m: 2.0,
            cell_map: vec![
                0, 0, 1, 1, NO_SEGMENT, NO_SEGMENT, NO_SEGMENT, NO_SEGMENT, 2, 2, 2, 2, 2, 2, 2, 2,
            ],
        };
        encode(&data).expect("sample graph is valid")
    }

    #[test]
    fn round_trip() {
        let bytes = sample();
        let g = GraphView::from_bytes(&bytes).expect("valid");
        assert_eq!(g.segment_count(), 3);
        assert_eq!(g.successors(0).collect::<Vec<_>>(), vec![1, 2]);
        assert_eq!(g.successors(2).collect::<Vec<_>>(), vec![0, 1]);
        assert_eq!(g.successors(3).count(), 0);
        assert_eq!(g.cell_segment(0, 2, 0), Some(1));
        assert_eq!(g.cell_segment(0, 2, 1), None);
        assert_eq!(g.locate(2.5, 0.5, 11.0), Some(1));
        assert_eq!(g.locate(2.5, 0.5, 19.0), Some(2));
        assert_eq!(g.floor(1).map(|f| f.direction), Some(Direction::PlusY));
        assert_eq!(g.segment(2).map(|s| s.center), Some([2.0, 1.0, 20.0]));
        assert_eq!(g.header().city_hash, [7; 32]);
    }

    #[test]
    fn wrong_version_is_named() {
        let mut bytes = sample();
        bytes[8] = 9;
        assert_eq!(
            GraphView::from_bytes(&bytes).err(),
            Some(GraphError::UnsupportedVersion {
                found: 9,
                supported: FORMAT_VERSION
            })
        );
    }

    #[test]
    fn every_truncation_is_rejected() {
        let bytes = sample();
        for n in 0..bytes.len() {
            assert!(
                GraphView::from_bytes(&bytes[..n]).is_err(),
                "prefix of {n} bytes accepted"
            );
        }
        let mut longer = bytes.clone();
        longer.push(0);
        assert!(GraphView::from_bytes(&longer).is_err());
    }

    #[test]
    fn index_errors_are_caught_even_with_a_fixed_crc() {
        // A writer bug (not corruption) must still be caught: bad index, correct CRC.
        let mut bytes = sample();
        let target0 = HEADER_LEN + 2 * FLOOR_RECORD_LEN + 3 * SEGMENT_RECORD_LEN + 4 * 4;
        bytes[target0..target0 + 4].copy_from_slice(&99u32.to_le_bytes());
        let crc = CRC32.checksum(&bytes[CRC_START..]);
        bytes[16..20].copy_from_slice(&crc.to_le_bytes());
        assert_eq!(
            GraphView::from_bytes(&bytes).err(),
            Some(GraphError::BadEdgeTarget { edge: 0 })
        );
    }

    proptest! {
        #[test]
        fn single_bit_flips_are_rejected(bit in 0usize..(8 * 300)) {
            let mut bytes = sample();
            let bit = bit % (bytes.len() * 8);
            bytes[bit / 8] ^= 1 << (bit % 8);
            prop_assert!(GraphView::from_bytes(&bytes).is_err());
        }

        #[test]
        fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
            let _ = GraphView::from_bytes(&bytes);
        }
    }
}
