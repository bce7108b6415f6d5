//! What can be wrong with a `.svol` file, a bake about to be written, or a baked entry's freshness.

use std::fmt;
use std::path::PathBuf;

use crate::light::{Light, LightError};
use crate::volume::VolumeError;

/// One of an entry's two data sections.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum SectionKind {
    Vertices,
    Indices,
}

impl fmt::Display for SectionKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            SectionKind::Vertices => "vertex",
            SectionKind::Indices => "index",
        })
    }
}

/// A `.svol` file cannot be loaded. Every variant names the byte offset where the problem was
/// found and, for problems inside the entry table or a data section, the entry.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SvolError {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The file ends before the data it declares.
    #[error(
        "truncated at byte {len}: the {what} needs bytes up to {needed}; the file was cut short, re-copy or re-bake it"
    )]
    Truncated { what: &'static str, needed: u64, len: u64 },
    /// The file does not start with the `.svol` magic.
    #[error("byte 0: not a .svol file (magic {found:02x?}){hint}", hint = magic_hint(found))]
    BadMagic { found: [u8; 8] },
    /// A version this build does not read.
    #[error(
        "byte 8: format version {found} is not supported (this build reads version {supported}){why}; re-bake it",
        why = version_hint(*found)
    )]
    UnsupportedVersion { found: u32, supported: u32 },
    /// The byte-order mark does not read back as `0x01020304`.
    #[error(
        "byte 12: byte-order mark reads {found:#010x}, not 0x01020304: the file is not little-endian or this host is big-endian; .svol is little-endian only"
    )]
    WrongByteOrder { found: u32 },
    /// The header's bytes do not match its checksum.
    #[error(
        "byte 56: header checksum {stored:#018x} does not match the header ({computed:#018x}); the file is corrupt, re-bake it"
    )]
    HeaderChecksum { stored: u64, computed: u64 },
    /// The provenance block's bytes do not match its checksum.
    #[error(
        "byte {offset}: provenance checksum {stored:#018x} does not match the block ({computed:#018x}); the file is corrupt, re-bake it"
    )]
    ProvenanceChecksum { offset: u64, stored: u64, computed: u64 },
    /// The entry table's bytes do not match the checksum in the header.
    #[error(
        "byte {offset}: entry table checksum {stored:#018x} does not match the table ({computed:#018x}); the file is corrupt, re-bake it"
    )]
    TableChecksum { offset: u64, stored: u64, computed: u64 },
    /// A data section's bytes do not match its checksum.
    #[error(
        "byte {offset}: entry {entry}'s {section} section does not match its checksum ({stored:#018x}, computed {computed:#018x}); the file is corrupt, re-bake it"
    )]
    SectionChecksum { entry: usize, section: SectionKind, offset: u64, stored: u64, computed: u64 },
    /// A header or record field holds a value this version does not define.
    #[error("byte {offset}{at}: {field} is {value}, expected {expected}; the file was written by another version or is corrupt", at = entry_at(*entry))]
    BadField { entry: Option<usize>, offset: u64, field: &'static str, value: u64, expected: &'static str },
    /// A count whose byte size cannot fit in the file; checked before anything is allocated.
    #[error("byte {offset}: {field} {count} needs {needs} bytes but the file has {len}; the file is corrupt")]
    AbsurdCount { offset: u64, field: &'static str, count: u64, needs: u64, len: u64 },
    /// The file is longer than the header says.
    #[error(
        "byte {expected}: the header says the file ends here but it has {len} bytes; something was appended, re-bake it"
    )]
    TrailingBytes { expected: u64, len: u64 },
    /// A data section reaches outside the data area (into the header, the table, or past the end).
    #[error(
        "byte {offset}: entry {entry}'s {section} section ({len} bytes at {start}) lies outside the data area {data_start}..{file_len}; the file is corrupt"
    )]
    SectionOutOfBounds {
        entry: usize,
        section: SectionKind,
        offset: u64,
        start: u64,
        len: u64,
        data_start: u64,
        file_len: u64,
    },
    /// Two data sections share bytes.
    #[error(
        "byte {offset}: entry {entry}'s {section} section overlaps entry {other_entry}'s {other_section} section; the file is corrupt"
    )]
    SectionOverlap { entry: usize, section: SectionKind, offset: u64, other_entry: usize, other_section: SectionKind },
    /// A section is not aligned in the file, or the bytes handed to the loader are not aligned in
    /// memory (use [`SvolFile::from_bytes`](super::SvolFile::from_bytes), which copies, instead).
    #[error("byte {offset}{at}: address {address:#x} is not aligned to {required} bytes{hint}", at = entry_at(*entry), hint = if entry.is_none() { " in memory; load with SvolFile::from_bytes or SvolFile::open, which align" } else { "; the file is corrupt" })]
    Misaligned { entry: Option<usize>, offset: u64, address: u64, required: usize },
    /// A section's length is not a whole number of its elements.
    #[error(
        "byte {offset}: entry {entry}'s {section} section is {len} bytes, not a multiple of {element_size}; the file is corrupt"
    )]
    SectionLength { entry: usize, section: SectionKind, offset: u64, len: u64, element_size: usize },
    /// A padding byte is not zero.
    #[error("byte {offset}: padding byte is {value:#04x}, not 0; the file is corrupt")]
    NonZeroPadding { offset: u64, value: u8 },
    /// The index ranges do not add up to the index section.
    #[error(
        "byte {offset}: entry {entry}'s ranges cover {ranges} indices but its index section holds {indices}; the file is corrupt"
    )]
    RangesNotTiling { entry: usize, offset: u64, ranges: u64, indices: u64 },
    /// An index range is not made of whole triangles.
    #[error(
        "byte {offset}: entry {entry}'s {part} range of {count} indices is not whole triangles; the file is corrupt"
    )]
    PartialTriangle { entry: usize, offset: u64, part: &'static str, count: u32 },
    /// An index names a vertex the entry does not have.
    #[error(
        "byte {offset}: entry {entry}'s index {position} is {index}, but it has {vertex_count} vertices; the file is corrupt"
    )]
    IndexOutOfRange { entry: usize, offset: u64, position: u64, index: u32, vertex_count: u64 },
    /// A vertex coordinate is NaN or infinite.
    #[error("byte {offset}: entry {entry}'s vertex {vertex} is not finite ({value:?}); the file is corrupt")]
    NonFiniteVertex { entry: usize, offset: u64, vertex: u64, value: [f32; 4] },
    /// The stored light is not a valid light.
    #[error("byte {offset}: entry {entry}'s light is invalid: {source}; the file is corrupt")]
    BadLight {
        entry: usize,
        offset: u64,
        #[source]
        source: LightError,
    },
    /// The stored bounds are not finite or not ordered.
    #[error("byte {offset}: entry {entry}'s bounds {min:?}..{max:?} are not finite and ordered; the file is corrupt")]
    BadBounds { entry: usize, offset: u64, min: [f32; 3], max: [f32; 3] },
}

impl SvolError {
    /// The byte offset the problem was found at, where there is one.
    pub fn offset(&self) -> Option<u64> {
        use SvolError::*;
        match *self {
            Io { .. } => None,
            Truncated { len, .. } => Some(len),
            BadMagic { .. } => Some(0),
            UnsupportedVersion { .. } => Some(8),
            WrongByteOrder { .. } => Some(12),
            HeaderChecksum { .. } => Some(56),
            TrailingBytes { expected, .. } => Some(expected),
            NonZeroPadding { offset, .. } => Some(offset),
            TableChecksum { offset, .. }
            | ProvenanceChecksum { offset, .. }
            | SectionChecksum { offset, .. }
            | BadField { offset, .. }
            | AbsurdCount { offset, .. }
            | SectionOutOfBounds { offset, .. }
            | SectionOverlap { offset, .. }
            | Misaligned { offset, .. }
            | SectionLength { offset, .. }
            | RangesNotTiling { offset, .. }
            | PartialTriangle { offset, .. }
            | IndexOutOfRange { offset, .. }
            | NonFiniteVertex { offset, .. }
            | BadLight { offset, .. }
            | BadBounds { offset, .. } => Some(offset),
        }
    }

    /// The entry the problem is in, where known.
    pub fn entry(&self) -> Option<usize> {
        use SvolError::*;
        match *self {
            BadField { entry, .. } | Misaligned { entry, .. } => entry,
            SectionChecksum { entry, .. }
            | SectionOutOfBounds { entry, .. }
            | SectionOverlap { entry, .. }
            | SectionLength { entry, .. }
            | RangesNotTiling { entry, .. }
            | PartialTriangle { entry, .. }
            | IndexOutOfRange { entry, .. }
            | NonFiniteVertex { entry, .. }
            | BadLight { entry, .. }
            | BadBounds { entry, .. } => Some(entry),
            _ => None,
        }
    }
}

fn entry_at(entry: Option<usize>) -> String {
    entry.map(|e| format!(" (entry {e})")).unwrap_or_default()
}

fn version_hint(found: u32) -> &'static str {
    if found == 1 {
        ": version 1 stored the hash of the caster's renumbered mesh, which no loaded mesh matches, so its bakes cannot be checked for staleness"
    } else if found == 2 {
        ": version 2 hashed the mesh's vertex numbering, which this version's hash ignores, so its bakes cannot be checked for staleness; re-bake them"
    } else if found == 3 {
        ": version 3 recorded no provenance (shard, lights, mesh and options digests), so `merge` cannot check that its shards belong together"
    } else {
        ""
    }
}

fn magic_hint(found: &[u8; 8]) -> &'static str {
    // A text-mode copy turns CR LF into LF, shifting the rest of the magic.
    if found.starts_with(b"SVOL\n") || found.starts_with(b"SVOL\r\r\n") {
        "; it looks like a text-mode transfer changed line endings: copy it as binary"
    } else {
        ""
    }
}

/// A bake cannot be written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum WriteError {
    /// Writing failed.
    #[error("cannot write{}: {source}", path.as_ref().map(|p| format!(" {}", p.display())).unwrap_or_default())]
    Io {
        path: Option<PathBuf>,
        #[source]
        source: std::io::Error,
    },
    /// An entry's volume is inconsistent.
    #[error("entry {entry}: {source}")]
    BadVolume {
        entry: usize,
        #[source]
        source: VolumeError,
    },
    /// Finite extrusion was asked for with a light that has no range.
    #[error(
        "entry {entry}: extrusion to the light's range needs a light with a range; give the light one or extrude to infinity"
    )]
    ExtrusionNeedsRange { entry: usize },
    /// A [`SvolWriter`](super::SvolWriter) was given more or fewer entries than it declared.
    #[error("{written} entries written to a .svol writer declared for {declared}")]
    EntryCount { declared: usize, written: usize },
    /// More entries, or a bigger file, than the format can describe.
    #[error("{what} is too large for the .svol format")]
    TooLarge { what: &'static str },
    /// The file would grow past its output budget ([`WriteOptions::max_bytes`](super::WriteOptions)).
    /// `entries` is how many entries it would then hold (0: the header and table alone).
    #[error(
        "the bake would exceed its output budget of {max_bytes} bytes ({} MiB): it needs at least {needed}",
        max_bytes / (1024 * 1024)
    )]
    OverBudget { max_bytes: u64, needed: u64, entries: usize },
    /// The declared entry count is not the one the provenance implies (instances × lights).
    #[error(
        "a .svol writer declared for {declared} entries, but its provenance says {provenance} (instances × lights)"
    )]
    ProvenanceEntries { declared: usize, provenance: usize },
}

impl From<std::io::Error> for WriteError {
    fn from(source: std::io::Error) -> WriteError {
        WriteError::Io { path: None, source }
    }
}

/// A baked entry no longer matches the scene it was baked for.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Stale {
    /// The mesh changed since the bake.
    #[error("the mesh changed since the bake (hash {baked:#018x}, now {current:#018x}); re-bake")]
    Mesh { baked: u64, current: u64 },
    /// The light moved or changed range since the bake.
    #[error("the light changed since the bake ({baked:?}, now {current:?}); re-bake")]
    Light { baked: Light, current: Light },
}
