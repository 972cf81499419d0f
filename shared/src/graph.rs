//! The `graph.bin` format: a precomputed skyroad segment graph, read in place from flash.
//!
//! All integers and floats are little-endian. The file is one header followed by six
//! sections and an optional seventh, back to back, with no padding between them:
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
//! | 66 | 1 | landmark count `K` (0 to [`MAX_LANDMARKS`]; format 2: reserved, zero) |
//! | 67 | 1 | landmark layout: 1 from format 5 on ([`LANDMARK_PAIRS`]: rows in pairs, section 7), 0 before |
//! | 68 | 4 | skyroad count |
//! | 72 | 4 | segment count `S` |
//! | 76 | 4 | edge count `E` |
//! | 80 | 4 | strongly connected component count (component 0 is the largest) |
//! | 84 | 4 | narrowest skyroad width measured on the grid, metres (f32) |
//! | 88 | 4 | cell-map run count `R` |
//! | 92 | 1 | route metric of the landmarks ([`RouteMetric`]; format 6 on, 1 when written) |
//! | 93 | 1 | cell-map run width ([`RunWidth`]: 0 narrow, 1 wide; format 7 on, 0 in format 6) |
//! | 94 | 2 | reserved, zero |
//!
//! Formats 2 to 5 end the header at byte 92 ([`HEADER_LEN_V5`]); their landmarks were
//! computed under [`RouteMetric::Centres`].
//!
//! Sections, in order:
//! 1. floors, [`FLOOR_RECORD_LEN`] bytes each: altitude (f32), nominal direction code (u8,
//!    see [`Direction`]), 3 reserved bytes, first segment id (u32), segment count (u32).
//!    Segments are numbered floor by floor: floor 0's first is 0, each next floor's first is
//!    the previous first plus count, and the counts add up to `S`; a floor holds fewer than
//!    [`NO_LOCAL`] segments in a narrow cell map, fewer than [`NO_LOCAL_WIDE`] in a wide one.
//! 2. segments, [`SEGMENT_RECORD_LEN`] bytes each: floor index (u16, 0-based), direction code
//!    (u8), flags (u8, [`Segment::FLAG_CUL_DE_SAC`]), skyroad id (u32), component id (u32),
//!    cell count (u32), centre x, y, z in metres (3 x f32).
//! 3. edge offsets: `S + 1` u32, CSR row starts; offset 0 is 0 and the last is `E`.
//! 4. edge targets: `E` u32 segment ids, each row sorted ascending.
//! 5. cell-map rows: `floors * ny + 1` u32, CSR starts into the runs of row `floor * ny + iy`;
//!    the first is 0, the last `R`, and every row has at least one run.
//! 6. cell-map runs, [`RunWidth::record_len`] bytes each: first cell `ix` and the segment
//!    holding cells `ix..` up to the next run's first cell (or `nx`), as an id local to the
//!    floor (floor's first segment + local) or none. [`RunWidth::Narrow`] (the only width
//!    before format 7) stores both as u16, none as [`NO_LOCAL`]; [`RunWidth::Wide`] as u32,
//!    none as [`NO_LOCAL_WIDE`], for a grid wider than [`MAX_NX`] cells or a floor of
//!    [`NO_LOCAL`] segments or more (a district). A writer takes the narrow width whenever it
//!    can. A row's first run starts at
//!    0, starts increase, and neighbouring runs name different segments, so each row has one
//!    encoding. A real city's rows change segment every few dozen cells: 4 bytes per run
//!    instead of 4 per cell is 10 to 20 times smaller (Lower Manhattan at 2 m: 20 MB in
//!    format 1, 1.2 MB here).
//! 7. landmarks, only when `K > 0` (format 3): the distance unit in metres (f32), the `K`
//!    landmark segment ids (u32), then per segment `v` one row of `2 K` u16, `D(L, v)` and
//!    `D(v, L)` for each landmark `L`: shortest path costs in whole units over the whole
//!    graph with each edge's cost (the A*'s metric) rounded down to whole units
//!    ([`Landmarks`]); [`NO_DISTANCE`] where there is no path. A landmark's own row holds
//!    zeros for itself. Format 5 orders a row by pairs of landmarks, `D(L0, v)`, `D(L1, v)`,
//!    `D(v, L0)`, `D(v, L1)`, then the next pair, an odd `K`'s last landmark alone as
//!    `D(L, v)`, `D(v, L)`: a pair's two terms of a kind are one 32-bit word, as the
//!    firmware's SIMD bound takes them. Formats 3 and 4 stored each landmark's two distances
//!    side by side (still read).
//! 8. georeference, from format 4 on and only when the file holds [`GEO_LEN`] bytes after the
//!    sections above: projection code (u32, 1: a transverse Mercator on WGS84 with scale 1 at
//!    its centre), 4 reserved bytes (zero), then the projection's centre longitude and
//!    latitude, the grid origin's longitude and latitude (degrees) and the city frame's
//!    rotation (degrees counter-clockwise from east), five f64 ([`GeoRef`]). Without it (or in
//!    an older file) the graph has no georeference.
//!
//! [`GraphView::from_bytes`] checks every one of these facts once; afterwards no accessor can
//! fail or panic, and out-of-range ids given by a caller answer `None`.

use core::fmt;

/// File magic.
pub const MAGIC: [u8; 8] = *b"SKYGRAPH";
/// The format version this crate writes (1 stored a `u32` per cell; 2 had no landmarks; 3 no
/// georeference; 4 a landmark's two distances side by side; 5 no route metric, its landmarks
/// priced centre to centre; 6 only 16-bit cell-map runs).
pub const FORMAT_VERSION: u16 = 7;
/// Header byte 67 in format 5: the landmark rows are in pairs (section 7). It is under the
/// CRC, unlike the version: a format-5 file whose version a bit flip made 4 reads a landmark
/// field above 16 and is refused, and a format-4 file made 5 lacks it and is refused too.
pub const LANDMARK_PAIRS: u8 = 1;
/// Length of the georeference section (section 8).
pub const GEO_LEN: usize = 48;
/// Projection code of a transverse Mercator on WGS84 (the only one so far).
pub const PROJECTION_TMERC: u32 = 1;

/// Where the city is on the Earth (section 8): the city frame is the transverse Mercator
/// about (`centre_lon`, `centre_lat`) turned `rotation_deg` counter-clockwise, with the grid
/// origin at (`origin_lon`, `origin_lat`). Degrees, WGS84.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GeoRef {
    /// The projection's central meridian.
    pub centre_lon: f64,
    /// The projection's latitude of origin.
    pub centre_lat: f64,
    /// The grid origin's longitude.
    pub origin_lon: f64,
    /// The grid origin's latitude.
    pub origin_lat: f64,
    /// The city frame's x axis, counter-clockwise from east.
    pub rotation_deg: f64,
}

impl GeoRef {
    /// Whether every value is a finite angle in range (longitudes within +-180, latitudes
    /// within +-85, the rotation within +-360).
    pub fn is_valid(&self) -> bool {
        let ok = |v: f64, lim: f64| v.is_finite() && v.abs() <= lim;
        ok(self.centre_lon, 180.0)
            && ok(self.centre_lat, 85.0)
            && ok(self.origin_lon, 180.0)
            && ok(self.origin_lat, 85.0)
            && ok(self.rotation_deg, 360.0)
    }
}
/// The oldest format version this crate reads: a format-2 file reads as one without
/// landmarks.
pub const MIN_FORMAT_VERSION: u16 = 2;
/// The most landmarks a graph may carry.
pub const MAX_LANDMARKS: usize = 16;
/// A landmark distance that is unknown (no path, or beyond `u16::MAX - 1` units).
pub const NO_DISTANCE: u16 = u16::MAX;
/// Header length in bytes (format 6 on).
pub const HEADER_LEN: usize = 96;
/// Header length of formats 2 to 5, which had no route metric field.
pub const HEADER_LEN_V5: usize = 92;

/// How a route's moves are priced (header byte 92): the metric the landmark distances were
/// computed under. Their bound is tightest for a search that prices moves the same way, and
/// stays a lower bound for one that never prices a move lower (as flown over centres).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[repr(u8)]
pub enum RouteMetric {
    /// Every edge the straight line between the two centres (the paper's Eq. 6 taken
    /// literally; formats 2 to 5, and the what-if of `inspect --hop-cost centre`).
    Centres = 0,
    /// As flown: along a floor the straight line between the centres, a hop between floors
    /// the climb plus the offset along each floor's axis (`|dx| + |dy| + |dz|`). What the
    /// firmware prices routes with.
    #[default]
    Flown = 1,
}

impl RouteMetric {
    /// Decodes header byte 92; `None` for an unknown code.
    pub const fn from_code(code: u8) -> Option<Self> {
        match code {
            0 => Some(Self::Centres),
            1 => Some(Self::Flown),
            _ => None,
        }
    }

    /// The header code.
    pub const fn code(self) -> u8 {
        self as u8
    }
}

/// Bytes per floor record.
pub const FLOOR_RECORD_LEN: usize = 16;
/// Bytes per narrow cell-map run ([`RunWidth::Narrow`]).
pub const RUN_RECORD_LEN: usize = 4;
/// Bytes per wide cell-map run ([`RunWidth::Wide`]).
pub const WIDE_RUN_RECORD_LEN: usize = 8;
/// A narrow cell-map run's local segment id for cells that belong to no segment; also one
/// more than the most segments a floor of a narrow cell map holds.
pub const NO_LOCAL: u16 = u16::MAX;
/// A wide cell-map run's local segment id for cells that belong to no segment.
pub const NO_LOCAL_WIDE: u32 = u32::MAX;
/// The most cells along x of a narrow cell map (a run's first cell is a `u16`).
pub const MAX_NX: u32 = u16::MAX as u32;

/// How wide a cell-map run's two fields are (header byte 93, format 7 on).
///
/// Narrow is 0, what format 6 holds in the byte, so that a graph that fits format 6 keeps its
/// bytes and its CRC (its identity) in format 7: only the version differs, and it is not under
/// the CRC. A narrow format-7 file whose version a bit flip made 6 therefore reads as the
/// same graph; a wide one made 6 is refused (format 6's byte 93 is zero).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[repr(u8)]
pub enum RunWidth {
    /// `ix` and the local segment as u16 ([`RUN_RECORD_LEN`] bytes): grids of at most
    /// [`MAX_NX`] cells along x, floors of fewer than [`NO_LOCAL`] segments. Every format
    /// before 7.
    #[default]
    Narrow = 0,
    /// Both as u32 ([`WIDE_RUN_RECORD_LEN`] bytes): any grid and floor the header's counts
    /// allow.
    Wide = 1,
}

impl RunWidth {
    /// Decodes header byte 93 of a format-7 file; `None` for an unknown code.
    pub const fn from_code(code: u8) -> Option<Self> {
        match code {
            0 => Some(Self::Narrow),
            1 => Some(Self::Wide),
            _ => None,
        }
    }

    /// The header code.
    pub const fn code(self) -> u8 {
        self as u8
    }

    /// Bytes per run.
    pub const fn record_len(self) -> usize {
        match self {
            Self::Narrow => RUN_RECORD_LEN,
            Self::Wide => WIDE_RUN_RECORD_LEN,
        }
    }

    /// The narrowest width that holds a grid `nx` cells wide whose largest floor has
    /// `max_floor` segments.
    pub const fn for_grid(nx: u32, max_floor: usize) -> Self {
        if nx <= MAX_NX && max_floor < NO_LOCAL as usize {
            Self::Narrow
        } else {
            Self::Wide
        }
    }
}
/// Bytes per segment record.
pub const SEGMENT_RECORD_LEN: usize = 28;
/// Cell-map value of a cell that belongs to no segment (keep-out or too narrow).
pub const NO_SEGMENT: u32 = u32::MAX;
/// Offset of the first byte covered by the CRC.
const CRC_START: usize = 20;
/// A run's local segment for none, as [`GraphView`]'s run reader gives it at either width.
const NO_RUN_SEGMENT: u32 = NO_LOCAL_WIDE;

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

/// Index of a segment in the graph, `0..segment_count`, as the graph's reader takes and
/// gives it (a format may hold more segments than a [`Seg`] counts).
pub type SegmentId = u32;

/// A segment as the device stores it and the wire carries it: the same index as
/// [`SegmentId`], in two bytes (graphs of up to 65 535 segments). The firmware's paths,
/// searches and tables and every segment in a message are this one type.
pub type Seg = u16;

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
    /// Number of cell-map runs.
    pub runs: u32,
    /// Number of landmarks (section 7; 0 without).
    pub landmarks: u16,
    /// Whether the landmark rows are in pairs (format 5 on; section 7).
    pub landmark_pairs: bool,
    /// The route metric the landmarks were computed under (byte 92 from format 6 on;
    /// [`RouteMetric::Centres`] before).
    pub route_metric: RouteMetric,
    /// The cell-map runs' width (byte 93 from format 7 on; [`RunWidth::Narrow`] before).
    pub run_width: RunWidth,
    /// The header's length in bytes: [`HEADER_LEN`], or [`HEADER_LEN_V5`] up to format 5.
    pub header_len: u16,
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
        /// The newest version this build reads (it reads [`MIN_FORMAT_VERSION`] on).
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
    /// The cell-map row starts are not monotone, leave a row empty or miss the run count.
    BadRowOffsets {
        /// Row, `floor * ny + iy`.
        row: u32,
    },
    /// A cell-map run is out of order, out of the grid, names a segment its floor does not
    /// hold, or repeats its predecessor's segment.
    BadRun {
        /// Run index.
        run: u32,
        /// What is wrong: `start` or `segment`.
        field: &'static str,
    },
    /// The landmark section is inconsistent: its unit, a landmark's id, or its zero distance
    /// to itself.
    BadLandmark {
        /// Landmark index, `0..K`.
        landmark: u32,
        /// What is wrong: `unit`, `segment` or `distances`.
        field: &'static str,
    },
    /// The header-length field is not this format's header length.
    HeaderLength {
        /// The field's value.
        stored: usize,
        /// The header length of the file's format version: [`HEADER_LEN`], or
        /// [`HEADER_LEN_V5`] up to format 5.
        expected: usize,
    },
}

impl fmt::Display for GraphError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::Truncated { needed, got } => {
                write!(f, "truncated graph: need {needed} bytes, got {got}")
            }
            Self::BadMagic => write!(f, "not a skyroad graph (magic is not SKYGRAPH)"),
            Self::BadLandmark { landmark, field } => {
                write!(f, "graph landmark {landmark}: bad `{field}`")
            }
            Self::UnsupportedVersion { found, supported } => write!(
                f,
                "graph format version {found} is not supported (this build reads versions {MIN_FORMAT_VERSION} to {supported})"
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
            Self::BadRowOffsets { row } => {
                write!(f, "graph cell-map row starts are invalid at row {row}")
            }
            Self::BadRun { run, field } => {
                write!(f, "graph cell-map run {run}: field `{field}` is out of range")
            }
            Self::HeaderLength { stored, expected } => write!(
                f,
                "graph header-length field (bytes 10..12) says {stored} bytes; the format version's headers are {expected} bytes"
            ),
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
    /// Cell-map row-starts section length.
    pub rows: usize,
    /// Cell-map runs section length.
    pub runs: usize,
    /// Landmarks section length (0 without).
    pub landmarks: usize,
    /// Georeference section length (0 without; [`Layout::new`] leaves it 0).
    pub geo: usize,
    /// Header length ([`Layout::new`]: this format's, [`HEADER_LEN`]).
    pub header: usize,
}

impl Layout {
    /// Section lengths for these counts; `None` if they overflow `usize`.
    pub fn new(
        floors: u16,
        segments: u32,
        edges: u32,
        ny: u32,
        runs: u32,
        run_width: RunWidth,
        landmarks: u16,
    ) -> Option<Self> {
        let s = usize::try_from(segments).ok()?;
        let k = usize::from(landmarks);
        let e = usize::try_from(edges).ok()?;
        let rows = usize::try_from(ny).ok()?.checked_mul(usize::from(floors))?;
        Some(Self {
            floors: usize::from(floors).checked_mul(FLOOR_RECORD_LEN)?,
            segments: s.checked_mul(SEGMENT_RECORD_LEN)?,
            offsets: s.checked_add(1)?.checked_mul(4)?,
            targets: e.checked_mul(4)?,
            rows: rows.checked_add(1)?.checked_mul(4)?,
            runs: usize::try_from(runs)
                .ok()?
                .checked_mul(run_width.record_len())?,
            landmarks: Self::landmarks_len(s, k)?,
            geo: 0,
            header: HEADER_LEN,
        })
    }

    /// Length of the landmark section for `segments` segments and `k` landmarks (0 for
    /// none): the unit, the ids, and a row of `2 k` u16 a segment. `None` on overflow.
    pub fn landmarks_len(segments: usize, k: usize) -> Option<usize> {
        match k {
            0 => Some(0),
            _ => segments.checked_mul(4 * k)?.checked_add(4 + 4 * k),
        }
    }

    /// Total file length including the header.
    pub fn total(&self) -> Option<usize> {
        self.header
            .checked_add(self.floors)?
            .checked_add(self.segments)?
            .checked_add(self.offsets)?
            .checked_add(self.targets)?
            .checked_add(self.rows)?
            .checked_add(self.runs)?
            .checked_add(self.landmarks)?
            .checked_add(self.geo)
    }

    /// The cell map's bytes: row starts and runs.
    pub fn cell_map(&self) -> usize {
        self.rows.saturating_add(self.runs)
    }
}

/// The landmark distances of a graph (section 7): lower bounds on the cost of any path, for
/// the A* heuristic (ALT: A*, landmarks, triangle inequality). For a landmark `L` and any
/// segments `v`, `t`, `d(v, t) >= D(L, t) - D(L, v)` and `d(v, t) >= D(v, L) - D(t, L)` in
/// units, where `D` are shortest paths with every edge's cost rounded down to whole units:
/// `D` is itself a shortest-path distance, so the bound holds for the rounded costs and hence
/// for the real ones, and it is consistent (it drops by at most an edge's rounded cost along
/// the edge), so the A* needs no reopening. Closing segments or reserving them only makes
/// paths longer, so the bounds hold for every G(W, X).
///
/// Only the unit, the ids and each landmark's zero distance to itself are checked when the
/// graph is read: distances that are not lower bounds (a file built wrong on purpose with a
/// valid CRC) make the A* slower or its paths longer, never a panic.
#[derive(Clone, Copy, Debug)]
pub struct Landmarks<'a> {
    unit: f32,
    k: usize,
    ids: &'a [u8],
    rows: &'a [u8],
    pairs: bool,
    metric: RouteMetric,
}

/// The landmark distances of a search's goal, copied once per search ([`Landmarks::goal`]).
#[derive(Clone, Copy, Debug)]
pub struct GoalDistances {
    /// Per landmark, `D(L, t)` and `D(t, L)` in units; an unknown one is replaced by the
    /// value that turns its term off (0 and [`NO_DISTANCE`]).
    row: [i32; 2 * MAX_LANDMARKS],
}

impl<'a> Landmarks<'a> {
    /// The smallest unit the writer uses, metres (an edge's cost loses less than one unit
    /// to the rounding).
    pub const MIN_UNIT: f32 = 1.0 / 16.0;

    /// Number of landmarks, `1..=MAX_LANDMARKS`.
    pub fn count(&self) -> usize {
        self.k
    }

    /// The distance unit, metres.
    pub fn unit(&self) -> f32 {
        self.unit
    }

    /// The route metric the distances were computed under: their bound is tightest for a
    /// search that prices moves the same way (see [`RouteMetric`]).
    pub fn metric(&self) -> RouteMetric {
        self.metric
    }

    /// Landmark `k`'s segment, or `None` past the count.
    pub fn segment(&self, k: usize) -> Option<SegmentId> {
        (k < self.k).then(|| u32_at(self.ids, 4 * k))
    }

    /// Segment `v`'s row as stored, little-endian `u16`s, `4 K` bytes (empty out of range):
    /// in pairs of landmarks when [`Landmarks::pairs`] (format 5), else per landmark
    /// `D(L, v)` then `D(v, L)` (the module's section 7). For a bound computed otherwise
    /// than by [`Landmarks::bound`] (the firmware's, with the Cortex-M4's SIMD instructions).
    pub fn row(&self, v: SegmentId) -> &'a [u8] {
        let len = 4 * self.k;
        let start = (v as usize).saturating_mul(len);
        self.rows
            .get(start..start.saturating_add(len))
            .unwrap_or(&[])
    }

    /// Every segment's row ([`Landmarks::row`]), `4 K` bytes each in segment order: for a
    /// reader that finds a row itself, with one range check.
    pub fn rows(&self) -> &'a [u8] {
        self.rows
    }

    /// Whether the rows are in pairs of landmarks (format 5 on), `D(L0, v)`, `D(L1, v)`,
    /// `D(v, L0)`, `D(v, L1)`, ..., an odd count's last landmark alone; else (formats 3
    /// and 4) `D(L, v)`, `D(v, L)` landmark by landmark.
    pub fn pairs(&self) -> bool {
        self.pairs
    }

    /// Where landmark `k`'s `D(L, v)` and `D(v, L)` lie in a row, bytes.
    fn offsets(&self, k: usize) -> (usize, usize) {
        let (pair, second) = (8 * (k / 2), 2 * (k % 2));
        if !self.pairs {
            (4 * k, 4 * k + 2)
        } else if second == 0 && k + 1 == self.k {
            // An odd count's last landmark, alone.
            (pair, pair + 2)
        } else {
            (pair + second, pair + 4 + second)
        }
    }

    /// `(d(L_k, v), d(v, L_k))` in units for landmark `k` ([`NO_DISTANCE`] unknown), or
    /// `None` out of range.
    pub fn distances(&self, k: usize, v: SegmentId) -> Option<(u16, u16)> {
        let row = self.row(v);
        let (from, to) = self.offsets(k);
        (k < self.k && !row.is_empty()).then(|| (u16_at(row, from), u16_at(row, to)))
    }

    /// The goal's distances, for [`Landmarks::bound`].
    pub fn goal(&self, t: SegmentId) -> GoalDistances {
        let mut row = [0; 2 * MAX_LANDMARKS];
        for (k, r) in row.chunks_exact_mut(2).enumerate().take(self.k) {
            if let (Some((from, to)), [rf, rt]) = (self.distances(k, t), r) {
                // Off: D(L, t) - D(L, v) <= 0, and D(v, L) - 65535 <= 0.
                *rf = if from == NO_DISTANCE {
                    0
                } else {
                    i32::from(from)
                };
                *rt = i32::from(to);
            }
        }
        GoalDistances { row }
    }

    /// A lower bound, metres, on the cost of every path from `v` to the goal (0 when no
    /// landmark knows both ends).
    ///
    /// `v`'s own unknown distances need no test: `D(L, t) - NO_DISTANCE` is negative, and
    /// `D(v, L)` unknown with `D(t, L)` known means that `v` cannot reach `L`, so it cannot
    /// reach the goal either, and any bound is a lower bound for it. The reference form,
    /// landmark by landmark (the firmware's searches take it two at a time in SIMD lanes).
    pub fn bound(&self, v: SegmentId, goal: &GoalDistances) -> f32 {
        let mut best = 0i32;
        for (k, g) in goal.row.chunks_exact(2).enumerate().take(self.k) {
            if let (Some((from_v, to_v)), &[from_t, to_t]) = (self.distances(k, v), g) {
                best = best
                    .max(from_t - i32::from(from_v))
                    .max(i32::from(to_v) - to_t);
            }
        }
        // Exact in f32 with the writer's units (powers of two; distances below 2^16).
        best as f32 * self.unit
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
    rows: &'a [u8],
    runs: &'a [u8],
    landmarks: &'a [u8],
    geo: &'a [u8],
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
        // The shortest header any readable format has; the version's own is checked below.
        if bytes.len() < HEADER_LEN_V5 {
            return Err(GraphError::Truncated {
                needed: HEADER_LEN_V5,
                got: bytes.len(),
            });
        }
        if bytes_at::<8>(bytes, 0) != MAGIC {
            return Err(GraphError::BadMagic);
        }
        let version = u16_at(bytes, 8);
        if !(MIN_FORMAT_VERSION..=FORMAT_VERSION).contains(&version) {
            return Err(GraphError::UnsupportedVersion {
                found: version,
                supported: FORMAT_VERSION,
            });
        }
        let header_len = usize::from(u16_at(bytes, 10));
        let expected_header = if version >= 6 {
            HEADER_LEN
        } else {
            HEADER_LEN_V5
        };
        if header_len != expected_header {
            return Err(GraphError::HeaderLength {
                stored: header_len,
                expected: expected_header,
            });
        }
        if bytes.len() < header_len {
            return Err(GraphError::Truncated {
                needed: header_len,
                got: bytes.len(),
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
        // Format 6's metric byte, then three reserved zero bytes; before it, centre to centre.
        let route_metric = match (version, RouteMetric::from_code(u8_at(bytes, 92))) {
            (..=5, _) => RouteMetric::Centres,
            (_, Some(m)) if bytes_at::<2>(bytes, 94) == [0; 2] => m,
            _ => {
                return Err(GraphError::BadHeader {
                    field: "route_metric",
                })
            }
        };
        // Format 7's run width; format 6 keeps byte 93 reserved (zero), its runs narrow.
        let run_width = match (version, u8_at(bytes, 93)) {
            (..=5, _) | (6, 0) => RunWidth::Narrow,
            (6, _) => {
                return Err(GraphError::BadHeader {
                    field: "route_metric",
                })
            }
            (_, code) => {
                RunWidth::from_code(code).ok_or(GraphError::BadHeader { field: "run_width" })?
            }
        };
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
            runs: u32_at(bytes, 88),
            landmarks: match version {
                2 => 0,
                3 | 4 => u16_at(bytes, 66),
                // Format 5's layout byte must say pairs (see `LANDMARK_PAIRS`).
                _ => match bytes_at::<2>(bytes, 66) {
                    [k, LANDMARK_PAIRS] => u16::from(k),
                    _ => u16::MAX,
                },
            },
            landmark_pairs: version >= 5,
            route_metric,
            run_width,
            header_len: header_len as u16,
        };
        if usize::from(header.landmarks) > MAX_LANDMARKS {
            return Err(GraphError::BadHeader { field: "landmarks" });
        }
        if header.nx == 0 {
            return Err(GraphError::BadHeader { field: "nx" });
        }
        if header.run_width == RunWidth::Narrow && header.nx > MAX_NX {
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
        let mut layout = Layout::new(
            header.floors,
            header.segments,
            header.edges,
            header.ny,
            header.runs,
            header.run_width,
            header.landmarks,
        )
        .ok_or(GraphError::BadHeader { field: "counts" })?;
        layout.header = header_len;
        let expected = layout
            .total()
            .ok_or(GraphError::BadHeader { field: "counts" })?;
        // Format 4 may end with the georeference.
        let with_geo = version >= 4 && expected.checked_add(GEO_LEN) == Some(total);
        if expected != total && !with_geo {
            return Err(GraphError::LengthMismatch {
                expected,
                got: total,
            });
        }
        let (_, rest) = split(bytes, header_len);
        let (floors, rest) = split(rest, layout.floors);
        let (segments, rest) = split(rest, layout.segments);
        let (offsets, rest) = split(rest, layout.offsets);
        let (targets, rest) = split(rest, layout.targets);
        let (rows, rest) = split(rest, layout.rows);
        let (runs, rest) = split(rest, layout.runs);
        let (landmarks, geo) = split(rest, layout.landmarks);
        let view = Self {
            header,
            floors,
            segments,
            offsets,
            targets,
            rows,
            runs,
            landmarks,
            geo,
        };
        if with_geo {
            let valid = u32_at(geo, 0) == PROJECTION_TMERC
                && u32_at(geo, 4) == 0
                && view.georef().is_some_and(|g| g.is_valid());
            if !valid {
                return Err(GraphError::BadHeader {
                    field: "georeference",
                });
            }
        }
        view.validate_sections()?;
        Ok(view)
    }

    fn validate_sections(&self) -> Result<(), GraphError> {
        let h = &self.header;
        let mut next_first = 0u32;
        let mut largest_floor = 0u32;
        let mut below = f32::NEG_INFINITY;
        for f in 0..u32::from(h.floors) {
            let off = f as usize * FLOOR_RECORD_LEN;
            let alt = f32_at(self.floors, off);
            let (first, count) = (u32_at(self.floors, off + 8), u32_at(self.floors, off + 12));
            // Floors go up (a move between two centres is a hop exactly when their
            // altitudes differ: the route metric relies on it).
            let above = alt > below;
            below = alt;
            if !alt.is_finite()
                || !above
                || Direction::from_code(u8_at(self.floors, off + 4)).is_none()
                || first != next_first
                || (h.run_width == RunWidth::Narrow && count >= u32::from(NO_LOCAL))
            {
                return Err(GraphError::BadFloor { floor: f });
            }
            next_first = first.saturating_add(count);
            largest_floor = largest_floor.max(count);
        }
        if next_first != h.segments {
            return Err(GraphError::BadFloor {
                floor: u32::from(h.floors) - 1,
            });
        }
        // One graph, one encoding: wide runs only where narrow ones cannot hold it, so that
        // the CRC stays the graph's identity.
        if h.run_width != RunWidth::for_grid(h.nx, largest_floor as usize) {
            return Err(GraphError::BadHeader { field: "run_width" });
        }
        // Segment s lies on the floor whose range holds it.
        let mut floor = 0u16;
        for s in 0..h.segments {
            let off = s as usize * SEGMENT_RECORD_LEN;
            let bad = |field| Err(GraphError::BadSegment { segment: s, field });
            while self
                .floor_range(floor)
                .is_some_and(|(first, n)| s >= first + n)
            {
                floor += 1;
            }
            if u16_at(self.segments, off) != floor {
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
            // z is its floor's altitude, to the bit.
            let floor_alt = f32_at(self.floors, usize::from(floor) * FLOOR_RECORD_LEN);
            if f32_at(self.segments, off + 24).to_bits() != floor_alt.to_bits() {
                return bad("center");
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
        let rows = u32::from(h.floors) * h.ny;
        let mut prev = 0u32;
        for r in 0..=rows {
            let o = u32_at(self.rows, r as usize * 4);
            let ok = if r == 0 { o == 0 } else { o > prev };
            if !ok || o > h.runs || (r == rows && o != h.runs) {
                return Err(GraphError::BadRowOffsets { row: r });
            }
            prev = o;
        }
        for r in 0..rows {
            // u16: r / ny < floors.
            let (_, count) = self.floor_range((r / h.ny) as u16).unwrap_or((0, 0));
            let (a, b) = self.row_span(r);
            for k in a..b {
                let (start, local) = self.run(k);
                let bad = |field| Err(GraphError::BadRun { run: k, field });
                let start_ok = if k == a {
                    start == 0
                } else {
                    start > self.run(k - 1).0
                };
                if !start_ok || start >= h.nx {
                    return bad("start");
                }
                if (local != NO_RUN_SEGMENT && local >= count)
                    || (k > a && self.run(k - 1).1 == local)
                {
                    return bad("segment");
                }
            }
        }
        if let Some(lm) = self.landmarks() {
            if !(lm.unit.is_finite() && lm.unit > 0.0) {
                return Err(GraphError::BadLandmark {
                    landmark: 0,
                    field: "unit",
                });
            }
            for k in 0..lm.count() {
                let bad = |field| {
                    Err(GraphError::BadLandmark {
                        landmark: k as u32,
                        field,
                    })
                };
                let id = u32_at(lm.ids, 4 * k);
                if id >= h.segments {
                    return bad("segment");
                }
                // Its distances to and from itself are zero.
                if lm.distances(k, id) != Some((0, 0)) {
                    return bad("distances");
                }
            }
        }
        Ok(())
    }

    /// Where the city is (section 8), or `None` when the graph has no georeference (an
    /// older format, or a city without one).
    pub fn georef(&self) -> Option<GeoRef> {
        if self.geo.len() != GEO_LEN {
            return None;
        }
        let f = |i: usize| f64::from_le_bytes(bytes_at(self.geo, 8 + 8 * i));
        Some(GeoRef {
            centre_lon: f(0),
            centre_lat: f(1),
            origin_lon: f(2),
            origin_lat: f(3),
            rotation_deg: f(4),
        })
    }

    /// The landmark distances (section 7), or `None` when the graph has none.
    pub fn landmarks(&self) -> Option<Landmarks<'a>> {
        let k = usize::from(self.header.landmarks);
        if k == 0 {
            return None;
        }
        let (unit, rest) = split(self.landmarks, 4);
        let (ids, rows) = split(rest, 4 * k);
        Some(Landmarks {
            unit: f32_at(unit, 0),
            k,
            ids,
            rows,
            pairs: self.header.landmark_pairs,
            metric: self.header.route_metric,
        })
    }

    /// Floor `floor`'s first segment and segment count (from its record).
    fn floor_range(&self, floor: u16) -> Option<(u32, u32)> {
        if floor >= self.header.floors {
            return None;
        }
        let off = usize::from(floor) * FLOOR_RECORD_LEN;
        Some((u32_at(self.floors, off + 8), u32_at(self.floors, off + 12)))
    }

    /// The runs `a..b` of cell-map row `r`.
    fn row_span(&self, r: u32) -> (u32, u32) {
        let at = r as usize * 4;
        (u32_at(self.rows, at), u32_at(self.rows, at + 4))
    }

    /// Run `k`: first cell and local segment ([`NO_RUN_SEGMENT`] for none), whatever the
    /// width.
    #[inline]
    fn run(&self, k: u32) -> (u32, u32) {
        match self.header.run_width {
            RunWidth::Narrow => {
                let at = k as usize * RUN_RECORD_LEN;
                let local = match u16_at(self.runs, at + 2) {
                    NO_LOCAL => NO_RUN_SEGMENT,
                    l => u32::from(l),
                };
                (u32::from(u16_at(self.runs, at)), local)
            }
            RunWidth::Wide => {
                let at = k as usize * WIDE_RUN_RECORD_LEN;
                (u32_at(self.runs, at), u32_at(self.runs, at + 4))
            }
        }
    }

    /// The segments of floor `floor` (0-based): `first..first + count`.
    pub fn floor_segments(&self, floor: u16) -> Option<core::ops::Range<SegmentId>> {
        self.floor_range(floor)
            .map(|(first, count)| first..first + count)
    }

    /// The cell map's runs along row `iy` of floor `floor`: `(ix_start, ix_end, segment)`
    /// for consecutive cell ranges covering `0..nx`. Empty for a row out of range.
    pub fn row_runs(&self, floor: u16, iy: u32) -> RowRuns<'_, 'a> {
        let h = &self.header;
        let (first, _) = self.floor_range(floor).unwrap_or((0, 0));
        let (k, end) = if floor < h.floors && iy < h.ny {
            self.row_span(u32::from(floor) * h.ny + iy)
        } else {
            (0, 0)
        };
        RowRuns {
            graph: self,
            first,
            k,
            end,
        }
    }

    /// Bytes of the cell map (row starts and runs).
    pub fn cell_map_bytes(&self) -> usize {
        self.rows.len() + self.runs.len()
    }

    /// Bytes of the landmark section (0 without).
    pub fn landmark_bytes(&self) -> usize {
        self.landmarks.len()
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
        // One range check: the 12 bytes as an array, whose indices below need none.
        let c: &[u8; 12] = self
            .segments
            .get(off..off.checked_add(12)?)?
            .try_into()
            .ok()?;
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

    /// The segment holding cell `(ix, iy)` of floor `floor`, if any. A binary search over
    /// the row's runs: O(log runs in the row).
    pub fn cell_segment(&self, floor: u16, ix: u32, iy: u32) -> Option<SegmentId> {
        let h = &self.header;
        if floor >= h.floors || ix >= h.nx || iy >= h.ny {
            return None;
        }
        let (first, _) = self.floor_range(floor)?;
        let (mut lo, mut hi) = self.row_span(u32::from(floor) * h.ny + iy);
        // Invariant: run `lo` starts at or before ix (the row's first starts at 0), runs from
        // `hi` on start after it.
        while hi - lo > 1 {
            let mid = lo + (hi - lo) / 2;
            if self.run(mid).0 <= ix {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        match self.run(lo).1 {
            NO_RUN_SEGMENT => None,
            local => Some(first + local),
        }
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

/// Iterator over the cell-map runs of one row: see [`GraphView::row_runs`].
#[derive(Clone, Debug)]
pub struct RowRuns<'g, 'a> {
    graph: &'g GraphView<'a>,
    first: u32,
    k: u32,
    end: u32,
}

impl Iterator for RowRuns<'_, '_> {
    type Item = (u32, u32, Option<SegmentId>);

    fn next(&mut self) -> Option<Self::Item> {
        if self.k >= self.end {
            return None;
        }
        let (start, local) = self.graph.run(self.k);
        self.k += 1;
        let stop = if self.k < self.end {
            self.graph.run(self.k).0
        } else {
            self.graph.header.nx
        };
        let seg = (local != NO_RUN_SEGMENT).then(|| self.first + local);
        Some((start, stop, seg))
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
        /// `floors * ny * nx` segment ids or [`NO_SEGMENT`], indexed `[floor][iy][ix]`;
        /// stored run-length encoded.
        pub cell_map: Vec<u32>,
        /// Landmark distances for the A* heuristic (section 7), if any.
        pub landmarks: Option<LandmarkData>,
        /// Where the city is (section 8), if known.
        pub georef: Option<GeoRef>,
    }

    /// The landmark section as written ([`super::Landmarks`] reads it).
    #[derive(Clone, Debug, Default, PartialEq)]
    pub struct LandmarkData {
        /// Distance unit, metres (at least [`super::Landmarks::MIN_UNIT`]).
        pub unit: f32,
        /// The landmark segments, at most [`MAX_LANDMARKS`].
        pub segments: Vec<u32>,
        /// Per segment, per landmark, `(d(L, v), d(v, L))` in units rounded down, or
        /// [`NO_DISTANCE`]: `segments.len()` pairs per graph segment.
        pub distances: Vec<(u16, u16)>,
        /// The route metric the distances were computed under (header byte 92).
        pub metric: super::RouteMetric,
    }

    /// A format-7 file's bytes (with a narrow cell map) as format `version` (2 to 6) wrote
    /// them: format 6 is the same bytes under its version; formats 2 to 5 the 92-byte header
    /// without the route metric field, the landmark layout byte 0 below format 5, the
    /// lengths and the CRC made right. The sections are left as they are: below format 5 a
    /// caller with landmarks reorders their rows, and formats 2 and 3 have no landmarks and no
    /// georeference. For the tests of the older formats' reading, and nothing else.
    pub fn as_format(bytes: &[u8], version: u16) -> Vec<u8> {
        let mut b = bytes.to_vec();
        // Only a narrow format-7 file becomes an older one (anything else comes back as it
        // was).
        if b.len() < HEADER_LEN
            || u16_at(&b, 8) < 7
            || u8_at(&b, 93) != RunWidth::Narrow.code()
            || !(2..=6).contains(&version)
        {
            return b;
        }
        let put = |b: &mut Vec<u8>, at: usize, v: &[u8]| {
            if let Some(slot) = b.get_mut(at..at + v.len()) {
                slot.copy_from_slice(v);
            }
        };
        put(&mut b, 8, &version.to_le_bytes());
        if version == 6 {
            // The same bytes: format 6's byte 93, reserved, is narrow's 0.
            return b;
        }
        b.drain(HEADER_LEN_V5..HEADER_LEN);
        let total = b.len() as u32;
        put(&mut b, 10, &(HEADER_LEN_V5 as u16).to_le_bytes());
        put(&mut b, 12, &total.to_le_bytes());
        if version < 5 {
            put(&mut b, 67, &[0]);
        }
        let crc = CRC32.checksum(b.get(CRC_START..).unwrap_or(&[]));
        put(&mut b, 16, &crc.to_le_bytes());
        b
    }

    /// Serialises `data`, then checks the result with [`GraphView::from_bytes`] so that an
    /// inconsistent graph can never be written.
    pub fn encode(data: &GraphData) -> Result<Vec<u8>, GraphError> {
        let count = |n: usize, field| u32::try_from(n).map_err(|_| GraphError::BadHeader { field });
        let floors = u16::try_from(data.floors.len())
            .map_err(|_| GraphError::BadHeader { field: "floors" })?;
        let segments = count(data.segments.len(), "segments")?;
        let edges = count(data.edge_targets.len(), "edges")?;
        if data.nx == 0 {
            return Err(GraphError::BadHeader { field: "nx" });
        }
        if data.ny == 0 {
            return Err(GraphError::BadHeader { field: "ny" });
        }
        // Each floor's range of segment ids; segments must come floor by floor.
        let mut per_floor = std::vec![0usize; data.floors.len()];
        let mut last = 0u16;
        for (i, s) in data.segments.iter().enumerate() {
            match per_floor.get_mut(usize::from(s.floor)) {
                Some(n) if s.floor >= last => *n += 1,
                _ => {
                    return Err(GraphError::BadSegment {
                        segment: count(i, "segments")?,
                        field: "floor",
                    })
                }
            }
            last = s.floor;
        }
        let mut first = Vec::with_capacity(per_floor.len());
        let mut next = 0u32;
        for &n in &per_floor {
            first.push(next);
            next += n as u32;
        }
        // The counts fit a u32 (the segments did), so a wide cell map names every floor's.
        let run_width = RunWidth::for_grid(data.nx, per_floor.iter().copied().max().unwrap_or(0));
        // The cell map, run-length encoded row by row.
        let (nx, ny) = (data.nx as usize, data.ny as usize);
        let cells = nx
            .checked_mul(ny)
            .and_then(|c| c.checked_mul(data.floors.len()))
            .ok_or(GraphError::BadHeader { field: "counts" })?;
        if data.cell_map.len() != cells {
            return Err(GraphError::LengthMismatch {
                expected: cells,
                got: data.cell_map.len(),
            });
        }
        let mut rows: Vec<u32> = Vec::with_capacity(ny * data.floors.len() + 1);
        let mut runs: Vec<(u32, u32)> = Vec::new();
        rows.push(0);
        for (r, row) in data.cell_map.chunks_exact(nx).enumerate() {
            // r / ny < floors, as the map has floors * ny rows.
            let f = r / ny;
            let base = first.get(f).copied().unwrap_or(0);
            let held = per_floor.get(f).copied().unwrap_or(0);
            for (ix, &v) in row.iter().enumerate() {
                let local = if v == NO_SEGMENT {
                    NO_RUN_SEGMENT
                } else {
                    match v.checked_sub(base) {
                        Some(l) if (l as usize) < held => l,
                        _ => {
                            return Err(GraphError::BadRun {
                                run: count(runs.len(), "runs")?,
                                field: "segment",
                            })
                        }
                    }
                };
                if ix == 0 || runs.last().is_some_and(|&(_, l)| l != local) {
                    runs.push((ix as u32, local));
                }
            }
            rows.push(count(runs.len(), "runs")?);
        }
        let n_runs = count(runs.len(), "runs")?;
        let k = match &data.landmarks {
            None => 0,
            Some(l) => {
                if l.segments.is_empty()
                    || l.segments.len() > MAX_LANDMARKS
                    || l.distances.len() != l.segments.len() * data.segments.len()
                {
                    return Err(GraphError::BadHeader { field: "landmarks" });
                }
                l.segments.len() as u16
            }
        };
        let mut layout = Layout::new(floors, segments, edges, data.ny, n_runs, run_width, k)
            .ok_or(GraphError::BadHeader { field: "counts" })?;
        if data.georef.is_some() {
            layout.geo = GEO_LEN;
        }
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
        // K and the layout byte (the rows in pairs, below).
        out.extend_from_slice(&[k as u8, LANDMARK_PAIRS]);
        out.extend_from_slice(&data.skyroads.to_le_bytes());
        out.extend_from_slice(&segments.to_le_bytes());
        out.extend_from_slice(&edges.to_le_bytes());
        out.extend_from_slice(&data.components.to_le_bytes());
        out.extend_from_slice(&data.min_width_m.to_le_bytes());
        out.extend_from_slice(&n_runs.to_le_bytes());
        // The landmarks' metric; a graph without landmarks is written for the flown one.
        let metric = data
            .landmarks
            .as_ref()
            .map_or(RouteMetric::Flown, |l| l.metric);
        out.extend_from_slice(&[metric.code(), run_width.code(), 0, 0]);
        debug_assert_eq!(out.len(), HEADER_LEN);
        for ((f, &first), &n) in data.floors.iter().zip(&first).zip(&per_floor) {
            out.extend_from_slice(&f.altitude_m.to_le_bytes());
            out.extend_from_slice(&[f.direction.code(), 0, 0, 0]);
            out.extend_from_slice(&first.to_le_bytes());
            out.extend_from_slice(&(n as u32).to_le_bytes());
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
        for r in &rows {
            out.extend_from_slice(&r.to_le_bytes());
        }
        for &(start, local) in &runs {
            match run_width {
                // Narrow: `for_grid` saw every start below MAX_NX and local below NO_LOCAL.
                RunWidth::Narrow => {
                    let local = if local == NO_RUN_SEGMENT {
                        NO_LOCAL
                    } else {
                        local as u16
                    };
                    out.extend_from_slice(&(start as u16).to_le_bytes());
                    out.extend_from_slice(&local.to_le_bytes());
                }
                RunWidth::Wide => {
                    out.extend_from_slice(&start.to_le_bytes());
                    out.extend_from_slice(&local.to_le_bytes());
                }
            }
        }
        if let Some(l) = &data.landmarks {
            out.extend_from_slice(&l.unit.to_le_bytes());
            for id in &l.segments {
                out.extend_from_slice(&id.to_le_bytes());
            }
            // Each row in pairs of landmarks: the pair's two D(L, v), then its two D(v, L);
            // an odd count's last landmark alone (section 7).
            for row in l.distances.chunks_exact(l.segments.len()) {
                for pair in row.chunks(2) {
                    for (from, _) in pair {
                        out.extend_from_slice(&from.to_le_bytes());
                    }
                    for (_, to) in pair {
                        out.extend_from_slice(&to.to_le_bytes());
                    }
                }
            }
        }
        if let Some(g) = &data.georef {
            out.extend_from_slice(&PROJECTION_TMERC.to_le_bytes());
            out.extend_from_slice(&0u32.to_le_bytes());
            for v in [
                g.centre_lon,
                g.centre_lat,
                g.origin_lon,
                g.origin_lat,
                g.rotation_deg,
            ] {
                out.extend_from_slice(&v.to_le_bytes());
            }
        }
        debug_assert_eq!(out.len(), total);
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
        encode(&sample_data()).expect("sample graph is valid")
    }

    /// `b` with its CRC made right again, so that what a test edited is what gets read.
    fn reseal(mut b: Vec<u8>) -> Vec<u8> {
        let crc = CRC32.checksum(&b[CRC_START..]);
        b[16..20].copy_from_slice(&crc.to_le_bytes());
        b
    }

    /// A graph whose cell map needs wide runs: 70 000 cells along x (more than a u16 counts),
    /// one floor of three segments, one row with a run starting past 65 535.
    fn wide_data() -> GraphData {
        let base = sample_data();
        let nx = 70_000u32;
        let mut cell_map = vec![NO_SEGMENT; nx as usize];
        cell_map[..10].fill(0);
        cell_map[10..20].fill(1);
        cell_map[66_000..66_010].fill(2);
        let on_floor_0 = |mut s: Segment| {
            s.floor = 0;
            s.skyroad = 0;
            s.center[2] = 10.0;
            s
        };
        GraphData {
            nx,
            ny: 1,
            floors: vec![base.floors[0]],
            skyroads: 1,
            segments: base.segments.iter().copied().map(on_floor_0).collect(),
            cell_map,
            ..base
        }
    }

    fn wide_sample() -> Vec<u8> {
        encode(&wide_data()).expect("wide sample graph is valid")
    }

    fn sample_data() -> GraphData {
        let seg = |floor, dir, x| Segment {
            floor,
            direction: dir,
            flags: 0,
            skyroad: u32::from(floor),
            component: 0,
            cells: 2,
            center: [x, 1.0, 10.0 + f32::from(floor) * 10.0],
        };
        GraphData {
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
            landmarks: None,
            georef: None,
        }
    }

    /// The georeference (section 8) round-trips; an older file, or one without it, has none;
    /// a bad projection code or angle, or trailing bytes in a format 3 file, are refused.
    #[test]
    fn the_georeference_round_trips_and_older_files_have_none() {
        let plain = sample();
        assert_eq!(GraphView::from_bytes(&plain).unwrap().georef(), None);
        let geo = GeoRef {
            centre_lon: -74.006_976_3,
            centre_lat: 40.709_023_1,
            origin_lon: -74.017_924_8,
            origin_lat: 40.703_051_4,
            rotation_deg: 28.5,
        };
        let mut data = sample_data();
        data.georef = Some(geo);
        let bytes = encode(&data).unwrap();
        assert_eq!(bytes.len(), plain.len() + GEO_LEN);
        assert_eq!(GraphView::from_bytes(&bytes).unwrap().georef(), Some(geo));
        // A bad section is refused by name (the CRC recomputed so that it is what is read).
        // Format 3 had no section 8 (nor format 5's layout byte 67): the same bytes as
        // version 3 are refused, and a version-3 file without it reads.
        let as_v3 = |b: &[u8]| as_format(b, 3);
        assert!(matches!(
            GraphView::from_bytes(&as_v3(&bytes)),
            Err(GraphError::LengthMismatch { .. })
        ));
        assert_eq!(
            GraphView::from_bytes(&as_v3(&plain)).unwrap().georef(),
            None
        );
        // Without its layout byte a format-5 file read as format 3 is refused.
        let mut no_byte = as_format(&plain, 5);
        no_byte[8..10].copy_from_slice(&3u16.to_le_bytes());
        assert_eq!(
            GraphView::from_bytes(&no_byte).err(),
            Some(GraphError::BadHeader { field: "landmarks" })
        );
        // A format-7 (or 6) file whose version a bit flip turned into 5 or 4 is refused by
        // its header length, and a format-5 file made 6 by its own.
        for v in [4u16, 5] {
            let mut b = plain.clone();
            b[8..10].copy_from_slice(&v.to_le_bytes());
            assert!(matches!(
                GraphView::from_bytes(&b),
                Err(GraphError::HeaderLength {
                    stored: 96,
                    expected: 92
                })
            ));
        }
        let mut b = as_format(&plain, 5);
        b[8..10].copy_from_slice(&6u16.to_le_bytes());
        assert!(matches!(
            GraphView::from_bytes(&b),
            Err(GraphError::HeaderLength {
                stored: 92,
                expected: 96
            })
        ));
        let at = bytes.len() - GEO_LEN;
        let mut bad_code = bytes.clone();
        bad_code[at] = 2;
        let mut bad_lat = bytes.clone();
        bad_lat[at + 16..at + 24].copy_from_slice(&91.0f64.to_le_bytes());
        for b in [bad_code, bad_lat] {
            assert_eq!(
                GraphView::from_bytes(&reseal(b)).err(),
                Some(GraphError::BadHeader {
                    field: "georeference"
                })
            );
        }
    }

    /// Format 6 says which metric the landmarks were computed under; a format-5 file reads
    /// as centre to centre; an unknown code, a reserved byte set, floors that do not go up or
    /// a centre off its floor's altitude are refused.
    #[test]
    fn the_route_metric_is_in_the_header() {
        let mut data = sample_data();
        data.landmarks = Some(LandmarkData {
            unit: 1.0 / 16.0,
            segments: vec![0],
            distances: vec![(0, 0), (32, 64), (64, 32)],
            metric: RouteMetric::Flown,
        });
        let bytes = encode(&data).unwrap();
        let g = GraphView::from_bytes(&bytes).unwrap();
        assert_eq!(g.header().route_metric, RouteMetric::Flown);
        assert_eq!(g.header().header_len as usize, HEADER_LEN);
        assert_eq!(g.landmarks().unwrap().metric(), RouteMetric::Flown);
        assert_eq!(bytes[92..96], [1, 0, 0, 0]);
        let old = as_format(&bytes, 5);
        assert_eq!(old.len(), bytes.len() - 4);
        let g = GraphView::from_bytes(&old).unwrap();
        assert_eq!(g.landmarks().unwrap().metric(), RouteMetric::Centres);
        assert_eq!(g.landmarks().unwrap().distances(0, 1), Some((32, 64)));
        for (at, v) in [(92, 2u8), (94, 1), (95, 0x80)] {
            let mut b = bytes.clone();
            b[at] = v;
            assert_eq!(
                GraphView::from_bytes(&reseal(b)).err(),
                Some(GraphError::BadHeader {
                    field: "route_metric"
                }),
                "byte {at} = {v}"
            );
        }
        let mut flat = sample_data();
        flat.floors[1].altitude_m = 10.0;
        flat.segments[2].center[2] = 10.0;
        assert_eq!(encode(&flat).err(), Some(GraphError::BadFloor { floor: 1 }));
        let mut off = sample_data();
        off.segments[1].center[2] = 10.5;
        assert_eq!(
            encode(&off).err(),
            Some(GraphError::BadSegment {
                segment: 1,
                field: "center"
            })
        );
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

    /// A grid wider than a u16 counts is written with wide runs (header byte 93) and reads
    /// back cell for cell; the same file read as format 6, which has no wide runs, is refused
    /// by name, as is an unknown width code.
    #[test]
    fn wide_cell_maps_round_trip() {
        let data = wide_data();
        let bytes = wide_sample();
        let g = GraphView::from_bytes(&bytes).unwrap();
        assert_eq!(g.header().run_width, RunWidth::Wide);
        assert_eq!(bytes[93], RunWidth::Wide.code());
        assert_eq!(g.header().runs, 5);
        assert_eq!(g.cell_map_bytes(), 2 * 4 + 5 * WIDE_RUN_RECORD_LEN);
        for ix in [
            0, 9, 10, 19, 20, 65_535, 65_999, 66_000, 66_009, 66_010, 69_999,
        ] {
            let want = Some(data.cell_map[ix as usize]).filter(|&v| v != NO_SEGMENT);
            assert_eq!(g.cell_segment(0, ix, 0), want, "cell {ix}");
        }
        let runs: Vec<_> = g.row_runs(0, 0).collect();
        assert_eq!(
            runs,
            [
                (0, 10, Some(0)),
                (10, 20, Some(1)),
                (20, 66_000, None),
                (66_000, 66_010, Some(2)),
                (66_010, 70_000, None)
            ]
        );
        let mut as_6 = bytes.clone();
        as_6[8..10].copy_from_slice(&6u16.to_le_bytes());
        assert_eq!(
            GraphView::from_bytes(&as_6).err(),
            Some(GraphError::BadHeader {
                field: "route_metric"
            })
        );
        let mut unknown = bytes.clone();
        unknown[93] = 2;
        assert_eq!(
            GraphView::from_bytes(&reseal(unknown)).err(),
            Some(GraphError::BadHeader { field: "run_width" })
        );
        // One graph, one encoding: wide runs where narrow ones would do are refused (here the
        // grid made narrower than a u16 counts).
        let mut narrowable = bytes.clone();
        narrowable[52..56].copy_from_slice(&60_000u32.to_le_bytes());
        assert_eq!(
            GraphView::from_bytes(&reseal(narrowable)).err(),
            Some(GraphError::BadHeader { field: "run_width" })
        );
        // The width at its boundaries: 65 535 cells along x are narrow, one more wide.
        for (nx, want) in [(65_535u32, RunWidth::Narrow), (65_536, RunWidth::Wide)] {
            let mut d = wide_data();
            d.nx = nx;
            d.cell_map.truncate(nx as usize);
            let g = encode(&d).unwrap();
            assert_eq!(
                GraphView::from_bytes(&g).unwrap().header().run_width,
                want,
                "nx {nx}"
            );
        }
        // A narrow graph is written narrow, and as format 6 it is the same bytes.
        let narrow = sample();
        assert_eq!(narrow[93], RunWidth::Narrow.code());
        let v6 = as_format(&narrow, 6);
        assert_eq!(v6[10..], narrow[10..]);
        assert_eq!(
            GraphView::from_bytes(&v6).unwrap().header().format_version,
            6
        );
        // A narrow cell map is refused a grid wider than a u16 counts.
        let mut too_wide = narrow.clone();
        too_wide[52..56].copy_from_slice(&70_000u32.to_le_bytes());
        assert_eq!(
            GraphView::from_bytes(&reseal(too_wide)).err(),
            Some(GraphError::BadHeader { field: "nx" })
        );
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

    /// Re-stamps the CRC after an edit, so only the structural checks can catch it.
    fn fix_crc(bytes: &mut [u8]) {
        let crc = CRC32.checksum(&bytes[CRC_START..]);
        bytes[16..20].copy_from_slice(&crc.to_le_bytes());
    }

    #[test]
    fn run_errors_are_caught_even_with_a_fixed_crc() {
        let bytes = sample();
        let g = GraphView::from_bytes(&bytes).expect("valid");
        // Sample rows (4 cells): [0 0 1 1] [- - - -] [2 2 2 2] [2 2 2 2]: 2 + 1 + 1 + 1 runs.
        assert_eq!(g.header().runs, 5);
        let rows = HEADER_LEN + 2 * FLOOR_RECORD_LEN + 3 * SEGMENT_RECORD_LEN + 4 * 4 + 5 * 4;
        let runs = rows + 5 * 4;
        let edit = |at: usize, v: u16| {
            let mut b = bytes.clone();
            b[at..at + 2].copy_from_slice(&v.to_le_bytes());
            fix_crc(&mut b);
            GraphView::from_bytes(&b).err()
        };
        let bad = |run, field| Some(GraphError::BadRun { run, field });
        // First run of a row not at 0; a later run not after its predecessor; past nx.
        assert_eq!(edit(runs, 1), bad(0, "start"));
        assert_eq!(edit(runs + 4, 0), bad(1, "start"));
        assert_eq!(edit(runs + 4, 4), bad(1, "start"));
        // Floor 0 holds 2 segments; local 2 is not one; repeating the neighbour's segment.
        assert_eq!(edit(runs + 6, 2), bad(1, "segment"));
        assert_eq!(edit(runs + 6, 0), bad(1, "segment"));
        // Floor 1's single segment is local 0, not 1.
        assert_eq!(edit(runs + 3 * 4 + 2, 1), bad(3, "segment"));
        // An empty row.
        let mut b = bytes.clone();
        b[rows + 4..rows + 8].copy_from_slice(&0u32.to_le_bytes());
        fix_crc(&mut b);
        assert_eq!(
            GraphView::from_bytes(&b).err(),
            Some(GraphError::BadRowOffsets { row: 1 })
        );
        // A floor record whose first segment does not follow the previous floor's.
        let mut b = bytes.clone();
        let floor1 = HEADER_LEN + FLOOR_RECORD_LEN;
        b[floor1 + 8..floor1 + 12].copy_from_slice(&1u32.to_le_bytes());
        fix_crc(&mut b);
        assert_eq!(
            GraphView::from_bytes(&b).err(),
            Some(GraphError::BadFloor { floor: 1 })
        );
    }

    #[test]
    fn writer_refuses_what_the_format_cannot_hold() {
        let bytes = sample();
        let g = GraphView::from_bytes(&bytes).expect("valid");
        let mut data = GraphData {
            city_hash: [0; 32],
            nx: 4,
            ny: 2,
            cell_m: 1.0,
            floors: (0..2).map(|f| g.floor(f).expect("floor")).collect(),
            skyroads: 2,
            segments: (0..3).map(|s| g.segment(s).expect("segment")).collect(),
            edge_offsets: vec![0, 2, 3, 5],
            edge_targets: vec![1, 2, 2, 0, 1],
            components: 1,
            min_width_m: 2.0,
            cell_map: vec![0; 16],
            landmarks: None,
            georef: None,
        };
        // Floor 0's two rows are one run each; floor 1's first cell names floor 0's segment.
        data.cell_map[8] = 1;
        assert_eq!(
            encode(&data).err(),
            Some(GraphError::BadRun {
                run: 2,
                field: "segment"
            })
        );
        // One floor with more segments than a u16 local id can name.
        let crowded = GraphData {
            nx: 1,
            ny: 1,
            floors: vec![data.floors[0]],
            segments: vec![data.segments[0]; usize::from(NO_LOCAL)],
            edge_offsets: vec![0; usize::from(NO_LOCAL) + 1],
            edge_targets: vec![],
            cell_map: vec![NO_SEGMENT],
            landmarks: None,
            ..data.clone()
        };
        // It is written with wide runs; one segment fewer, narrow ones.
        let wide = encode(&crowded).unwrap();
        let g = GraphView::from_bytes(&wide).unwrap();
        assert_eq!(g.header().run_width, RunWidth::Wide);
        assert_eq!(g.cell_map_bytes(), 2 * 4 + WIDE_RUN_RECORD_LEN);
        assert_eq!(g.cell_segment(0, 0, 0), None);
        let fits = GraphData {
            segments: vec![data.segments[0]; usize::from(NO_LOCAL) - 1],
            edge_offsets: vec![0; usize::from(NO_LOCAL)],
            ..crowded
        };
        let narrow = encode(&fits).unwrap();
        let g = GraphView::from_bytes(&narrow).unwrap();
        assert_eq!(g.header().run_width, RunWidth::Narrow);
        assert_eq!(g.cell_map_bytes(), 2 * 4 + RUN_RECORD_LEN);
        data.cell_map = vec![NO_SEGMENT; 16];
        data.segments.swap(0, 2); // not floor by floor
        assert_eq!(
            encode(&data).err(),
            Some(GraphError::BadSegment {
                segment: 1,
                field: "floor"
            })
        );
    }

    crate::seeded_proptest! {
        #[test]
        fn run_length_cell_map_round_trips(
            nx in 1u32..40,
            ny in 1u32..12,
            floors in 1u16..4,
            per_floor in 1u32..6,
            cells in proptest::collection::vec(0u32..8, 40 * 12 * 4),
        ) {
            let n = (nx * ny) as usize;
            let s = per_floor * u32::from(floors);
            // Values 0..per_floor are the floor's own segments, the rest no segment.
            let cell_map: Vec<u32> = (0..n * usize::from(floors))
                .map(|i| {
                    let f = (i / n) as u32;
                    match cells[i] {
                        v if v < per_floor => f * per_floor + v,
                        _ => NO_SEGMENT,
                    }
                })
                .collect();
            let data = GraphData {
                city_hash: [0; 32],
                nx,
                ny,
                cell_m: 2.0,
                floors: (0..floors)
                    .map(|f| Floor { altitude_m: f32::from(f), direction: Direction::PlusX })
                    .collect(),
                skyroads: 1,
                segments: (0..s)
                    .map(|i| Segment {
                        floor: (i / per_floor) as u16,
                        direction: Direction::PlusX,
                        flags: 0,
                        skyroad: 0,
                        component: 0,
                        cells: 1,
                        center: [0.0, 0.0, f32::from((i / per_floor) as u16)],
                    })
                    .collect(),
                edge_offsets: vec![0; s as usize + 1],
                edge_targets: vec![],
                components: 1,
                min_width_m: 1.0,
                cell_map: cell_map.clone(),
                landmarks: None,
                georef: None,
            };
            let bytes = encode(&data).expect("valid");
            let g = GraphView::from_bytes(&bytes).expect("valid");
            let mut changes = 0;
            for f in 0..floors {
                prop_assert_eq!(g.floor_segments(f), Some(u32::from(f) * per_floor..u32::from(f + 1) * per_floor));
                for iy in 0..ny {
                    let row = (usize::from(f) * ny as usize + iy as usize) * nx as usize;
                    let want = |ix: u32| Some(cell_map[row + ix as usize]).filter(|&v| v != NO_SEGMENT);
                    for ix in 0..nx {
                        prop_assert_eq!(g.cell_segment(f, ix, iy), want(ix));
                        changes += usize::from(ix > 0 && cell_map[row + ix as usize] != cell_map[row + ix as usize - 1]);
                    }
                    let mut at = 0;
                    for (a, b, seg) in g.row_runs(f, iy) {
                        prop_assert_eq!(a, at);
                        prop_assert!(b > a);
                        for ix in a..b {
                            prop_assert_eq!(seg, want(ix));
                        }
                        at = b;
                    }
                    prop_assert_eq!(at, nx);
                }
            }
            // One run per row plus one per change: the encoding is the canonical one.
            prop_assert_eq!(g.header().runs as usize, usize::from(floors) * ny as usize + changes);
            prop_assert_eq!(g.cell_segment(0, nx, 0), None);
            prop_assert_eq!(g.cell_segment(floors, 0, 0), None);
        }

        #[test]
        fn single_bit_flips_are_rejected(bit in 0usize..(8 * 300)) {
            for wide in [false, true] {
                let mut bytes = if wide { wide_sample() } else { sample() };
                let bit = bit % (bytes.len() * 8);
                bytes[bit / 8] ^= 1 << (bit % 8);
                // The version is outside the CRC. One flip turns 7 into 6, and a narrow file
                // then reads as the same graph (format 6 is format 7 with narrow runs only);
                // a wide one is refused (format 6's byte 93 is zero). 5 and 3 have a shorter
                // header; 15, 39, 135, ... are not read at all.
                let read = GraphView::from_bytes(&bytes);
                if bit == 64 && !wide {
                    let (flipped, original) = (read.unwrap(), sample());
                    let original = GraphView::from_bytes(&original).unwrap();
                    prop_assert_eq!(flipped.header().format_version, 6);
                    prop_assert_eq!(
                        Header { format_version: 7, ..*flipped.header() },
                        *original.header()
                    );
                    for f in 0..2 {
                        for iy in 0..2 {
                            prop_assert!(flipped.row_runs(f, iy).eq(original.row_runs(f, iy)));
                        }
                    }
                } else {
                    prop_assert!(read.is_err(), "flip {} wide {}", bit, wide);
                }
            }
        }

        #[test]
        fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
            let _ = GraphView::from_bytes(&bytes);
        }
    }
}
