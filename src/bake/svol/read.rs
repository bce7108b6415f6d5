//! Loading: parse and validate everything, then hand out zero-copy views.

use std::fmt;
use std::fs::File;
use std::io::Read;
use std::path::Path;

use glam::{Vec3, Vec4};
use xxhash_rust::xxh3::{Xxh3Default, xxh3_64};

use super::error::{SectionKind, Stale, SvolError};
use super::provenance::{PROVENANCE_SIZE, Provenance};
use super::{
    ALIGNMENT, BYTE_ORDER_MARK, BakeOptions, Caps, CastingRule, ENTRY_SIZE, Extrusion, HEADER_SIZE, MAGIC, VERSION,
};
use crate::light::Light;
use crate::mesh::Bounds;
use crate::volume::{HVertex, VolumeBuffers, VolumeRanges};

/// Bytes validated per step: small enough to still be in cache after being read or hashed.
const CHUNK: usize = 256 * 1024;
/// The memory alignment [`SvolFile::from_slice`] requires and [`AlignedBytes`] guarantees.
pub(super) const MEMORY_ALIGNMENT: usize = 16;

/// An owned byte buffer whose start is 16-byte aligned, so `[f32; 4]` and `u32` views of a
/// `.svol` file's sections can be taken in place. (A `Vec<u8>` is only 1-byte aligned.)
#[derive(Clone)]
pub struct AlignedBytes {
    words: Vec<u128>,
    start: usize,
    len: usize,
}

impl AlignedBytes {
    /// `len` zero bytes. Large buffers come straight from the allocator's zeroed pages.
    pub fn zeroed(len: usize) -> AlignedBytes {
        // One spare word lets the start move to a 16-byte boundary where u128 is only 8-aligned.
        let words = vec![0u128; len.div_ceil(16) + 1];
        let misalign = (words.as_ptr() as usize) % MEMORY_ALIGNMENT;
        let start = (MEMORY_ALIGNMENT - misalign) % MEMORY_ALIGNMENT;
        AlignedBytes { words, start, len }
    }

    /// An aligned copy of `bytes`.
    pub fn copy_from(bytes: &[u8]) -> AlignedBytes {
        let mut aligned = AlignedBytes::zeroed(bytes.len());
        aligned.as_mut_slice().copy_from_slice(bytes);
        aligned
    }

    pub fn as_slice(&self) -> &[u8] {
        &bytemuck::cast_slice::<u128, u8>(&self.words)[self.start..self.start + self.len]
    }

    pub fn as_mut_slice(&mut self) -> &mut [u8] {
        &mut bytemuck::cast_slice_mut::<u128, u8>(&mut self.words)[self.start..self.start + self.len]
    }
}

impl AsRef<[u8]> for AlignedBytes {
    fn as_ref(&self) -> &[u8] {
        self.as_slice()
    }
}

impl fmt::Debug for AlignedBytes {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "AlignedBytes({} bytes)", self.len)
    }
}

/// The header fields a loaded file keeps.
#[derive(Clone, Copy, Debug)]
struct Header {
    entry_count: u32,
    section_count: u32,
    file_size: u64,
    table_checksum: u64,
    header_checksum: u64,
}

impl Header {
    fn table_end(&self) -> u64 {
        HEADER_SIZE as u64 + self.entry_count as u64 * ENTRY_SIZE as u64
    }

    /// After the table and the provenance block.
    fn data_start(&self) -> u64 {
        self.table_end() + PROVENANCE_SIZE as u64
    }
}

#[derive(Clone, Copy, Debug)]
struct SectionMeta {
    start: u64,
    len: u64,
    checksum: u64,
}

#[derive(Clone, Debug)]
struct EntryMeta {
    mesh_hash: u64,
    light: Light,
    options: BakeOptions,
    bounds: Option<Bounds>,
    ranges: VolumeRanges,
    vertices: SectionMeta,
    indices: SectionMeta,
}

/// A validated `.svol` file: the bytes (owned, or borrowed with [`SvolFile::from_slice`]) and its
/// parsed entry table. Entries are views into the bytes.
#[derive(Debug)]
pub struct SvolFile<B = AlignedBytes> {
    bytes: B,
    header: Header,
    provenance: Option<Provenance>,
    entries: Vec<EntryMeta>,
}

impl SvolFile<AlignedBytes> {
    /// Reads and validates a file. Validation runs chunk by chunk right after each chunk is read,
    /// while it is still in cache, so it adds little to the cost of the read.
    pub fn open(path: impl AsRef<Path>) -> Result<SvolFile, SvolError> {
        let path = path.as_ref();
        let io = |source| SvolError::Io { path: path.to_path_buf(), source };
        let mut file = File::open(path).map_err(io)?;
        let len = file.metadata().map_err(io)?.len();
        let mut head = [0u8; HEADER_SIZE];
        let head_len = len.min(HEADER_SIZE as u64) as usize;
        file.read_exact(&mut head[..head_len]).map_err(io)?;
        let header = parse_header(&head[..head_len], len)?;
        let size = usize::try_from(len).map_err(|_| SvolError::AbsurdCount {
            offset: 40,
            field: "file size",
            count: len,
            needs: len,
            len: usize::MAX as u64,
        })?;
        let mut buf = AlignedBytes::zeroed(size);
        let bytes = buf.as_mut_slice();
        bytes[..HEADER_SIZE].copy_from_slice(&head);
        let data_start = header.data_start() as usize;
        file.read_exact(&mut bytes[HEADER_SIZE..data_start]).map_err(io)?;
        let (provenance, entries, mut check) = parse_table(&bytes[..data_start], &header)?;
        let mut pos = data_start;
        while pos < size {
            let end = (pos / CHUNK + 1).saturating_mul(CHUNK).min(size);
            file.read_exact(&mut bytes[pos..end]).map_err(io)?;
            check.feed(bytes, end)?;
            pos = end;
        }
        check.finish()?;
        Ok(SvolFile { bytes: buf, header, provenance, entries })
    }

    /// Validates a copy of `bytes`, made to align the sections. Use [`SvolFile::from_slice`] to
    /// avoid the copy when the bytes are already 16-byte aligned.
    pub fn from_bytes(bytes: &[u8]) -> Result<SvolFile, SvolError> {
        SvolFile::from_aligned(AlignedBytes::copy_from(bytes))
    }

    /// Validates an aligned buffer, taking ownership without copying.
    pub fn from_aligned(bytes: AlignedBytes) -> Result<SvolFile, SvolError> {
        let (header, provenance, entries) = validate(bytes.as_slice())?;
        Ok(SvolFile { bytes, header, provenance, entries })
    }
}

impl<'a> SvolFile<&'a [u8]> {
    /// Validates `bytes` in place: zero-copy. Fails with [`SvolError::Misaligned`] (entry `None`)
    /// if `bytes` does not start on a 16-byte boundary; [`SvolFile::from_bytes`] copies instead.
    pub fn from_slice(bytes: &'a [u8]) -> Result<SvolFile<&'a [u8]>, SvolError> {
        let address = bytes.as_ptr() as usize;
        if !address.is_multiple_of(MEMORY_ALIGNMENT) {
            return Err(SvolError::Misaligned {
                entry: None,
                offset: 0,
                address: address as u64,
                required: MEMORY_ALIGNMENT,
            });
        }
        let (header, provenance, entries) = validate(bytes)?;
        Ok(SvolFile { bytes, header, provenance, entries })
    }
}

impl<B: AsRef<[u8]>> SvolFile<B> {
    /// The number of entries.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Which shard of which bake this file is, if its writer recorded it. Entry `k` is
    /// [`Provenance::entry_origin`]`(k)`.
    pub fn provenance(&self) -> Option<Provenance> {
        self.provenance
    }

    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Entry `index`, in file order.
    pub fn entry(&self, index: usize) -> Option<Entry<'_>> {
        let meta = self.entries.get(index)?;
        Some(Entry { bytes: self.bytes.as_ref(), meta, index })
    }

    /// All entries, in file order.
    pub fn entries(&self) -> impl ExactSizeIterator<Item = Entry<'_>> + '_ {
        let bytes = self.bytes.as_ref();
        self.entries.iter().enumerate().map(move |(index, meta)| Entry { bytes, meta, index })
    }

    /// The first entry baked for this mesh and light, if any.
    pub fn find(&self, mesh_hash: u64, light: &Light) -> Option<Entry<'_>> {
        self.entries().find(|e| e.check_fresh(mesh_hash, light).is_ok())
    }

    /// The whole file's bytes.
    pub fn as_bytes(&self) -> &[u8] {
        self.bytes.as_ref()
    }

    /// Gives the bytes back.
    pub fn into_inner(self) -> B {
        self.bytes
    }

    /// Header fields, sections and checksums, for `shadow-volume inspect`.
    pub fn describe(&self) -> Report {
        Report {
            version: VERSION,
            byte_order_mark: BYTE_ORDER_MARK,
            header_size: HEADER_SIZE as u32,
            flags: 0,
            alignment: ALIGNMENT as u32,
            entry_count: self.header.entry_count,
            section_count: self.header.section_count,
            entry_size: ENTRY_SIZE as u32,
            file_size: self.header.file_size,
            table_checksum: self.header.table_checksum,
            header_checksum: self.header.header_checksum,
            provenance: self.provenance,
            entries: self.entries().map(|e| e.report()).collect(),
        }
    }
}

/// One baked (mesh, light) volume, viewed in place.
#[derive(Clone, Copy, Debug)]
pub struct Entry<'a> {
    bytes: &'a [u8],
    meta: &'a EntryMeta,
    index: usize,
}

impl<'a> Entry<'a> {
    /// Position in the file's entry table.
    pub fn index(&self) -> usize {
        self.index
    }
    /// The [`mesh_hash`](super::mesh_hash) of the mesh the volume was baked from.
    pub fn mesh_hash(&self) -> u64 {
        self.meta.mesh_hash
    }
    /// The light the volume was baked for, range included.
    pub fn light(&self) -> Light {
        self.meta.light
    }
    pub fn options(&self) -> BakeOptions {
        self.meta.options
    }
    /// Bounds of the finite (w ≠ 0) vertices; `None` if there are none.
    pub fn bounds(&self) -> Option<Bounds> {
        self.meta.bounds
    }
    pub fn ranges(&self) -> VolumeRanges {
        self.meta.ranges
    }
    /// The homogeneous vertices, in place in the file's bytes.
    pub fn vertices(&self) -> &'a [HVertex] {
        // Length and alignment were validated on open, so the cast cannot fail.
        bytemuck::try_cast_slice(section_bytes(self.bytes, &self.meta.vertices)).unwrap_or(&[])
    }
    /// The triangle indices (sides, far cap, near cap), in place in the file's bytes.
    pub fn indices(&self) -> &'a [u32] {
        bytemuck::try_cast_slice(section_bytes(self.bytes, &self.meta.indices)).unwrap_or(&[])
    }
    /// A copy as owned buffers.
    pub fn to_volume_buffers(&self) -> VolumeBuffers {
        // Validated on open: indices in range, ranges tile the indices, vertices finite.
        VolumeBuffers { vertices: self.vertices().to_vec(), indices: self.indices().to_vec(), ranges: self.meta.ranges }
    }
    /// Whether this entry was baked for exactly this mesh and light (bitwise equal position and
    /// range). The mesh is checked first.
    pub fn check_fresh(&self, mesh_hash: u64, light: &Light) -> Result<(), Stale> {
        if mesh_hash != self.meta.mesh_hash {
            return Err(Stale::Mesh { baked: self.meta.mesh_hash, current: mesh_hash });
        }
        let baked = self.meta.light;
        let same = baked.homogeneous().to_array().map(f32::to_bits) == light.homogeneous().to_array().map(f32::to_bits)
            && baked.range().map(f32::to_bits) == light.range().map(f32::to_bits);
        if !same {
            return Err(Stale::Light { baked, current: *light });
        }
        Ok(())
    }

    fn report(&self) -> EntryReport {
        let section = |kind, s: &SectionMeta| SectionReport { kind, offset: s.start, len: s.len, checksum: s.checksum };
        EntryReport {
            index: self.index,
            mesh_hash: self.meta.mesh_hash,
            light: self.meta.light,
            options: self.meta.options,
            bounds: self.meta.bounds,
            ranges: self.meta.ranges,
            vertex_count: self.meta.vertices.len / 16,
            sections: [
                section(SectionKind::Vertices, &self.meta.vertices),
                section(SectionKind::Indices, &self.meta.indices),
            ],
        }
    }
}

fn section_bytes<'a>(bytes: &'a [u8], s: &SectionMeta) -> &'a [u8] {
    bytes.get(s.start as usize..(s.start + s.len) as usize).unwrap_or(&[])
}

/// Everything [`SvolFile::describe`] reports.
#[derive(Clone, Debug, PartialEq)]
pub struct Report {
    pub version: u32,
    pub byte_order_mark: u32,
    pub header_size: u32,
    pub flags: u32,
    pub alignment: u32,
    pub entry_count: u32,
    pub section_count: u32,
    pub entry_size: u32,
    pub file_size: u64,
    pub table_checksum: u64,
    pub header_checksum: u64,
    /// `None` when the writer recorded none.
    pub provenance: Option<Provenance>,
    pub entries: Vec<EntryReport>,
}

/// One entry in a [`Report`].
#[derive(Clone, Debug, PartialEq)]
pub struct EntryReport {
    pub index: usize,
    pub mesh_hash: u64,
    pub light: Light,
    pub options: BakeOptions,
    pub bounds: Option<Bounds>,
    pub ranges: VolumeRanges,
    pub vertex_count: u64,
    pub sections: [SectionReport; 2],
}

/// One data section in a [`Report`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SectionReport {
    pub kind: SectionKind,
    pub offset: u64,
    pub len: u64,
    pub checksum: u64,
}

impl fmt::Display for Report {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "svol version {}, {} bytes, little-endian (mark {:#010x})",
            self.version, self.file_size, self.byte_order_mark
        )?;
        writeln!(
            f,
            "header {} bytes, flags {:#x}, alignment {}, checksum {:#018x}",
            self.header_size, self.flags, self.alignment, self.header_checksum
        )?;
        writeln!(
            f,
            "{} entries of {} bytes, {} sections, table checksum {:#018x}",
            self.entry_count, self.entry_size, self.section_count, self.table_checksum
        )?;
        match &self.provenance {
            Some(p) => writeln!(f, "provenance: {p}")?,
            None => writeln!(f, "provenance: none recorded (merge refuses this file)")?,
        }
        for e in &self.entries {
            let l = e.light.homogeneous();
            write!(f, "entry {}: mesh {:#018x}, light ({}, {}, {}, {})", e.index, e.mesh_hash, l.x, l.y, l.z, l.w)?;
            if let Some(r) = e.light.range() {
                write!(f, " range {r}")?;
            }
            let o = e.options;
            writeln!(f, ", {:?} caps, {:?} casting, {:?} extrusion", o.caps, o.casting, o.extrusion)?;
            match e.bounds {
                Some(b) => writeln!(f, "  bounds {:?} .. {:?}", b.min.to_array(), b.max.to_array())?,
                None => writeln!(f, "  no finite bounds")?,
            }
            let r = e.ranges;
            writeln!(
                f,
                "  {} vertices; indices: {} sides, {} far cap, {} near cap",
                e.vertex_count, r.side_indices, r.far_cap_indices, r.near_cap_indices
            )?;
            for s in &e.sections {
                writeln!(f, "  {} section at {}, {} bytes, checksum {:#018x}", s.kind, s.offset, s.len, s.checksum)?;
            }
        }
        Ok(())
    }
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

fn u64_at(b: &[u8], at: usize) -> u64 {
    u64::from(u32_at(b, at)) | (u64::from(u32_at(b, at + 4)) << 32)
}

fn f32_at(b: &[u8], at: usize) -> f32 {
    f32::from_bits(u32_at(b, at))
}

/// Validates a whole in-memory file.
fn validate(bytes: &[u8]) -> Result<(Header, Option<Provenance>, Vec<EntryMeta>), SvolError> {
    let len = bytes.len() as u64;
    let header = parse_header(&bytes[..bytes.len().min(HEADER_SIZE)], len)?;
    let data_start = header.data_start() as usize;
    let (provenance, entries, mut check) = parse_table(&bytes[..data_start], &header)?;
    let mut pos = data_start;
    while pos < bytes.len() {
        pos = (pos / CHUNK + 1).saturating_mul(CHUNK).min(bytes.len());
        check.feed(bytes, pos)?;
    }
    check.finish()?;
    Ok((header, provenance, entries))
}

/// Checks the header (`head` is the first `min(64, len)` bytes of a file of `len` bytes),
/// including that the file is as long as it says and the entry table fits in it.
fn parse_header(head: &[u8], len: u64) -> Result<Header, SvolError> {
    let need = |what, needed: usize| {
        if head.len() < needed { Err(SvolError::Truncated { what, needed: needed as u64, len }) } else { Ok(()) }
    };
    need("magic", 8)?;
    let mut found = [0u8; 8];
    found.copy_from_slice(&head[..8]);
    if found != MAGIC {
        return Err(SvolError::BadMagic { found });
    }
    need("version", 12)?;
    let version = u32_at(head, 8);
    if version != VERSION {
        return Err(SvolError::UnsupportedVersion { found: version, supported: VERSION });
    }
    need("byte-order mark", 16)?;
    // Native order: only a little-endian file on a little-endian host reads back right, and the
    // views need both.
    let mark = u32::from_ne_bytes([head[12], head[13], head[14], head[15]]);
    if mark != BYTE_ORDER_MARK {
        return Err(SvolError::WrongByteOrder { found: mark });
    }
    need("header", HEADER_SIZE)?;
    let stored = u64_at(head, 56);
    let computed = xxh3_64(&head[..56]);
    if stored != computed {
        return Err(SvolError::HeaderChecksum { stored, computed });
    }
    let field =
        |offset: u64, field, value: u64, expected| SvolError::BadField { entry: None, offset, field, value, expected };
    let header_size = u32_at(head, 16);
    if header_size as usize != HEADER_SIZE {
        return Err(field(16, "header size", header_size.into(), "64"));
    }
    let flags = u32_at(head, 20);
    if flags != 0 {
        return Err(field(20, "flags", flags.into(), "0"));
    }
    let alignment = u32_at(head, 24);
    if alignment as usize != ALIGNMENT {
        return Err(field(24, "section alignment", alignment.into(), "64"));
    }
    let entry_count = u32_at(head, 28);
    let section_count = u32_at(head, 32);
    if u64::from(section_count) != 2 * u64::from(entry_count) {
        return Err(field(32, "section count", section_count.into(), "twice the entry count"));
    }
    let entry_size = u32_at(head, 36);
    if entry_size as usize != ENTRY_SIZE {
        return Err(field(36, "entry record size", entry_size.into(), "128"));
    }
    let file_size = u64_at(head, 40);
    if len < file_size {
        return Err(SvolError::Truncated { what: "file", needed: file_size, len });
    }
    if len > file_size {
        return Err(SvolError::TrailingBytes { expected: file_size, len });
    }
    let header =
        Header { entry_count, section_count, file_size, table_checksum: u64_at(head, 48), header_checksum: stored };
    if header.data_start() > len {
        return Err(SvolError::AbsurdCount {
            offset: 28,
            field: "entry count",
            count: entry_count.into(),
            needs: header.data_start(),
            len,
        });
    }
    Ok(header)
}

/// Checks the entry table and the provenance block (`table` is the file's bytes up to the
/// data area) and lays out the data area for [`DataCheck`].
fn parse_table(table: &[u8], header: &Header) -> Result<(Option<Provenance>, Vec<EntryMeta>, DataCheck), SvolError> {
    let table_end = header.table_end() as usize;
    let records = &table[HEADER_SIZE..table_end];
    let computed = xxh3_64(records);
    if computed != header.table_checksum {
        return Err(SvolError::TableChecksum { offset: HEADER_SIZE as u64, stored: header.table_checksum, computed });
    }
    let provenance = parse_provenance(&table[table_end..], table_end as u64, header.entry_count)?;
    let data_start = header.data_start();
    let mut entries = Vec::with_capacity(header.entry_count as usize);
    let mut sections = Vec::with_capacity(header.section_count as usize);
    for (i, record) in records.chunks_exact(ENTRY_SIZE).enumerate() {
        let base = (HEADER_SIZE + i * ENTRY_SIZE) as u64;
        let meta = parse_record(record, i, base, data_start, header.file_size)?;
        for (kind, s, at) in [(SectionKind::Vertices, &meta.vertices, 80), (SectionKind::Indices, &meta.indices, 104)] {
            if s.len > 0 {
                sections.push(Placed { start: s.start, end: s.start + s.len, entry: i, kind, field: base + at });
            }
        }
        entries.push(meta);
    }
    // Sections may come in any order in the file; sort to find overlaps and the padding between.
    sections.sort_unstable_by_key(|s| (s.start, s.entry, s.kind == SectionKind::Indices));
    let mut regions = Vec::with_capacity(sections.len() * 2 + 1);
    let mut cursor = data_start;
    let mut previous: Option<&Placed> = None;
    for s in &sections {
        if let Some(p) = previous.filter(|p| s.start < p.end) {
            return Err(SvolError::SectionOverlap {
                entry: s.entry,
                section: s.kind,
                offset: s.field,
                other_entry: p.entry,
                other_section: p.kind,
            });
        }
        if s.start > cursor {
            regions.push(Region { start: cursor, end: s.start, section: None });
        }
        regions.push(Region { start: s.start, end: s.end, section: Some((s.entry, s.kind)) });
        cursor = s.end;
        previous = Some(s);
    }
    if header.file_size > cursor {
        regions.push(Region { start: cursor, end: header.file_size, section: None });
    }
    let vertex_counts = entries.iter().map(|e| e.vertices.len / 16).collect();
    let check = DataCheck {
        regions,
        at: 0,
        cursor: data_start as usize,
        hasher: Xxh3Default::new(),
        content: None,
        vertex_counts,
        checksums: entries.iter().map(|e| [e.vertices.checksum, e.indices.checksum]).collect(),
    };
    Ok((provenance, entries, check))
}

/// Checks the provenance block (`b`, at file offset `base`) of a file of `entry_count` entries.
fn parse_provenance(b: &[u8], base: u64, entry_count: u32) -> Result<Option<Provenance>, SvolError> {
    let stored = u64_at(b, 56);
    let computed = xxh3_64(&b[..56]);
    if stored != computed {
        return Err(SvolError::ProvenanceChecksum { offset: base + 56, stored, computed });
    }
    let field = |at: u64, field, value: u64, expected| SvolError::BadField {
        entry: None,
        offset: base + at,
        field,
        value,
        expected,
    };
    let word = |k: usize| u32_at(b, 4 * k);
    let (index, count, instances, light_count, first, end) = (word(0), word(1), word(2), word(3), word(4), word(5));
    if count == 0 {
        return match (4..56).find(|&at| b[at] != 0) {
            Some(at) => Err(field(at as u64, "provenance (none recorded)", b[at].into(), "0")),
            None => Ok(None),
        };
    }
    if index >= count {
        return Err(field(0, "shard index", index.into(), "below the shard count"));
    }
    if end > light_count {
        return Err(field(20, "end light", end.into(), "at most the bake's light count"));
    }
    if first > end {
        return Err(field(16, "first light", first.into(), "at most the end light"));
    }
    if u64::from(instances) * u64::from(end - first) != u64::from(entry_count) {
        return Err(field(8, "instances", instances.into(), "entry count / lights held"));
    }
    if let Some(at) = (48..56).find(|&at| b[at] != 0) {
        return Err(field(at as u64, "reserved byte", b[at].into(), "0"));
    }
    Ok(Some(Provenance {
        shard_index: index,
        shard_count: count,
        instances,
        light_count,
        first_light: first,
        end_light: end,
        mesh_digest: u64_at(b, 24),
        lights_digest: u64_at(b, 32),
        options_digest: u64_at(b, 40),
    }))
}

struct Placed {
    start: u64,
    end: u64,
    entry: usize,
    kind: SectionKind,
    field: u64,
}

fn parse_record(r: &[u8], entry: usize, base: u64, data_start: u64, file_len: u64) -> Result<EntryMeta, SvolError> {
    let field = |at: usize, field, value: u64, expected| SvolError::BadField {
        entry: Some(entry),
        offset: base + at as u64,
        field,
        value,
        expected,
    };
    let flag = |at: usize, name| match r[at] {
        0 => Ok(false),
        1 => Ok(true),
        v => Err(field(at, name, v.into(), "0 or 1")),
    };
    let has_range = flag(28, "has-range flag")?;
    let caps = match r[29] {
        0 => Caps::ZPass,
        1 => Caps::ZFail,
        v => return Err(field(29, "caps", v.into(), "0 (z-pass) or 1 (z-fail)")),
    };
    let casting = match (r[30], flag(31, "two-sided flag")?) {
        (0, false) => CastingRule::BackFaces,
        (1, false) => CastingRule::LitFaces,
        (0, true) => CastingRule::TwoSided,
        (v, _) => return Err(field(30, "casting faces", v.into(), "0 (back, or two-sided) or 1 (lit)")),
    };
    let extrusion = match r[32] {
        0 => Extrusion::Infinite,
        1 => Extrusion::ToRange,
        v => return Err(field(32, "extrusion", v.into(), "0 (infinite) or 1 (to range)")),
    };
    let has_bounds = flag(33, "has-bounds flag")?;
    if let Some(at) = (34..36).chain(72..80).find(|&at| r[at] != 0) {
        return Err(field(at, "reserved byte", r[at].into(), "0"));
    }

    let position = Vec4::new(f32_at(r, 8), f32_at(r, 12), f32_at(r, 16), f32_at(r, 20));
    let bad_light = |at: u64, source| SvolError::BadLight { entry, offset: base + at, source };
    let mut light = Light::from_homogeneous(position).map_err(|e| bad_light(8, e))?;
    let range_bits = u32_at(r, 24);
    if has_range {
        light = light.with_range(f32::from_bits(range_bits)).map_err(|e| bad_light(24, e))?;
    } else if range_bits != 0 {
        return Err(field(24, "range (no range flagged)", range_bits.into(), "0"));
    }
    if extrusion == Extrusion::ToRange && !has_range {
        return Err(field(32, "extrusion", 1, "0 (infinite) for a light without range"));
    }

    let min = [36, 40, 44].map(|at| f32_at(r, at));
    let max = [48, 52, 56].map(|at| f32_at(r, at));
    let bounds = if has_bounds {
        let ordered = (0..3).all(|k| min[k].is_finite() && max[k].is_finite() && min[k] <= max[k]);
        if !ordered {
            return Err(SvolError::BadBounds { entry, offset: base + 36, min, max });
        }
        Some(Bounds { min: Vec3::from_array(min), max: Vec3::from_array(max) })
    } else {
        if let Some(at) = (36..60).find(|&at| r[at] != 0) {
            return Err(field(at, "bounds (none flagged)", r[at].into(), "0"));
        }
        None
    };

    let counts = [60, 64, 68].map(|at| u32_at(r, at));
    for ((count, name), at) in counts.iter().zip(["side", "far cap", "near cap"]).zip([60, 64, 68]) {
        if !count.is_multiple_of(3) {
            return Err(SvolError::PartialTriangle { entry, offset: base + at, part: name, count: *count });
        }
    }
    let ranges = VolumeRanges { side_indices: counts[0], far_cap_indices: counts[1], near_cap_indices: counts[2] };

    let section = |kind, at: usize, element_size: usize| -> Result<SectionMeta, SvolError> {
        let s = SectionMeta { start: u64_at(r, at), len: u64_at(r, at + 8), checksum: u64_at(r, at + 16) };
        let offset = base + at as u64;
        if !s.len.is_multiple_of(element_size as u64) {
            return Err(SvolError::SectionLength { entry, section: kind, offset, len: s.len, element_size });
        }
        if !s.start.is_multiple_of(ALIGNMENT as u64) {
            return Err(SvolError::Misaligned { entry: Some(entry), offset, address: s.start, required: ALIGNMENT });
        }
        if s.start < data_start || s.start.checked_add(s.len).is_none_or(|end| end > file_len) {
            return Err(SvolError::SectionOutOfBounds {
                entry,
                section: kind,
                offset,
                start: s.start,
                len: s.len,
                data_start,
                file_len,
            });
        }
        if s.len == 0 {
            // Empty sections are not in the data walk; their checksum is still checked.
            let computed = xxh3_64(&[]);
            if s.checksum != computed {
                return Err(SvolError::SectionChecksum {
                    entry,
                    section: kind,
                    offset: offset + 16,
                    stored: s.checksum,
                    computed,
                });
            }
        }
        Ok(s)
    };
    let vertices = section(SectionKind::Vertices, 80, 16)?;
    let indices = section(SectionKind::Indices, 104, 4)?;
    let total = u64::from(counts[0]) + u64::from(counts[1]) + u64::from(counts[2]);
    if total != indices.len / 4 {
        return Err(SvolError::RangesNotTiling { entry, offset: base + 60, ranges: total, indices: indices.len / 4 });
    }
    Ok(EntryMeta {
        mesh_hash: u64_at(r, 0),
        light,
        options: BakeOptions { caps, casting, extrusion },
        bounds,
        ranges,
        vertices,
        indices,
    })
}

/// A contiguous piece of the data area: a section, or padding between sections.
#[derive(Clone, Copy, Debug)]
struct Region {
    start: u64,
    end: u64,
    section: Option<(usize, SectionKind)>,
}

/// Walks the data area in file order, checking each byte once as it becomes available:
/// padding must be zero, sections must match their checksums and hold valid content.
struct DataCheck {
    regions: Vec<Region>,
    at: usize,
    cursor: usize,
    hasher: Xxh3Default,
    /// The first content problem in the current section, reported only if its checksum matches.
    content: Option<SvolError>,
    vertex_counts: Vec<u64>,
    checksums: Vec<[u64; 2]>,
}

impl DataCheck {
    /// Checks `bytes[cursor..upto]`; `bytes` is the whole file.
    fn feed(&mut self, bytes: &[u8], upto: usize) -> Result<(), SvolError> {
        while self.cursor < upto {
            let Some(&region) = self.regions.get(self.at) else { return Ok(()) };
            let end = (region.end as usize).min(upto);
            let piece = &bytes[self.cursor..end];
            match region.section {
                None => {
                    if let Some(k) = piece.iter().position(|&b| b != 0) {
                        return Err(SvolError::NonZeroPadding { offset: (self.cursor + k) as u64, value: piece[k] });
                    }
                }
                Some((entry, kind)) => {
                    self.hasher.update(piece);
                    if self.content.is_none() {
                        self.content = check_content(
                            piece,
                            self.cursor as u64,
                            region.start,
                            entry,
                            kind,
                            self.vertex_counts[entry],
                        );
                    }
                }
            }
            self.cursor = end;
            if end as u64 == region.end {
                self.close(region)?;
            }
        }
        Ok(())
    }

    fn close(&mut self, region: Region) -> Result<(), SvolError> {
        self.at += 1;
        let Some((entry, kind)) = region.section else { return Ok(()) };
        let computed = self.hasher.digest();
        self.hasher.reset();
        let stored = self.checksums[entry][(kind == SectionKind::Indices) as usize];
        if computed != stored {
            return Err(SvolError::SectionChecksum { entry, section: kind, offset: region.start, stored, computed });
        }
        self.content.take().map_or(Ok(()), Err)
    }

    fn finish(self) -> Result<(), SvolError> {
        // Unreachable for a file of the header's size; kept so a short feed can never pass.
        match self.regions.get(self.at) {
            None => Ok(()),
            Some(r) => Err(SvolError::Truncated { what: "data", needed: r.end, len: self.cursor as u64 }),
        }
    }
}

/// Checks part of a section (`piece` starts at file offset `at`; the section at `start`).
fn check_content(
    piece: &[u8],
    at: u64,
    start: u64,
    entry: usize,
    kind: SectionKind,
    vertex_count: u64,
) -> Option<SvolError> {
    let misaligned = || SvolError::Misaligned { entry: Some(entry), offset: at, address: at, required: 4 };
    let Ok(words) = bytemuck::try_cast_slice::<u8, u32>(piece) else { return Some(misaligned()) };
    match kind {
        SectionKind::Vertices => {
            // Exponent all ones means NaN or infinity; branch-free so it vectorizes.
            let bad = words.iter().fold(0u32, |acc, &w| acc | u32::from(w & 0x7f80_0000 == 0x7f80_0000));
            if bad == 0 {
                return None;
            }
            let Ok(vertices) = bytemuck::try_cast_slice::<u8, HVertex>(piece) else { return Some(misaligned()) };
            let (k, v) = vertices.iter().enumerate().find(|(_, v)| !v.iter().all(|c| c.is_finite()))?;
            let offset = at + 16 * k as u64;
            Some(SvolError::NonFiniteVertex { entry, offset, vertex: (offset - start) / 16, value: *v })
        }
        SectionKind::Indices => {
            let limit = u32::try_from(vertex_count).ok()?;
            let bad = words.iter().fold(0u32, |acc, &i| acc | u32::from(i >= limit));
            if bad == 0 {
                return None;
            }
            let k = words.iter().position(|&i| i >= limit)?;
            let offset = at + 4 * k as u64;
            Some(SvolError::IndexOutOfRange {
                entry,
                offset,
                position: (offset - start) / 4,
                index: words[k],
                vertex_count,
            })
        }
    }
}
