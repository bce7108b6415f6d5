//! Writing: deterministic bytes (equal input, identical file), atomic replacement on disk.

use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use glam::Vec3;
use xxhash_rust::xxh3::Xxh3Default;

use super::error::WriteError;
use super::provenance::{PROVENANCE_SIZE, Provenance, none_bytes};
use super::{
    ALIGNMENT, BYTE_ORDER_MARK, BakeOptions, Caps, CastingRule, ENTRY_SIZE, Extrusion, HEADER_SIZE, MAGIC, VERSION,
    hash_words,
};
use crate::bake::atomic::AtomicFile;
use crate::light::Light;
use crate::mesh::Bounds;
use crate::volume::{VolumeBuffers, VolumeError};

/// One (mesh, light) volume to store.
#[derive(Clone, Copy, Debug)]
pub struct EntryToWrite<'a> {
    /// [`mesh_hash`](super::mesh_hash) of the mesh the volume was built from.
    pub mesh_hash: u64,
    pub light: Light,
    pub options: BakeOptions,
    pub volume: &'a VolumeBuffers,
}

/// Writes a `.svol` file holding `entries`, in order. The output depends only on the input.
/// Volumes are checked first, so a file this writes always loads. This needs every volume in
/// memory at once; [`SvolWriter`] streams them instead.
pub fn write_svol<W: Write>(writer: W, entries: &[EntryToWrite<'_>]) -> Result<(), WriteError> {
    check_entry_count(entries.len())?;
    for (entry, e) in entries.iter().enumerate() {
        check_entry(entry, e)?;
    }
    let data_start = data_start(entries.len());
    let mut cursor = data_start;
    let mut table = Vec::with_capacity(entries.len() * ENTRY_SIZE);
    for e in entries {
        let vertices: &[u32] = bytemuck::cast_slice(e.volume.vertices());
        let vertex_section = place(&mut cursor, vertices);
        let index_section = place(&mut cursor, e.volume.indices());
        table.extend_from_slice(&record(e, vertex_section, index_section));
    }
    let file_size = cursor.next_multiple_of(ALIGNMENT as u64);

    // Large sections bypass the buffer; it only gathers the small writes.
    let mut out = BufWriter::with_capacity(64 * 1024, writer);
    out.write_all(&header(entries.len(), file_size, &table))?;
    out.write_all(&table)?;
    out.write_all(&none_bytes())?;
    let mut written = data_start;
    for e in entries {
        written = write_sections(&mut out, written, e)?;
    }
    pad(&mut out, written)?;
    out.flush()?;
    Ok(())
}

/// Writes a `.svol` file atomically: `path` holds either its old content or the complete new
/// file, even if the process dies mid-write. See [`crate::bake::atomic`] for stray temporary files.
pub fn save_svol_atomic(path: impl AsRef<Path>, entries: &[EntryToWrite<'_>]) -> Result<(), WriteError> {
    let mut writer = SvolWriter::create(path, entries.len())?;
    for e in entries {
        writer.push(e)?;
    }
    writer.commit()
}

/// Writes a `.svol` file entry by entry, so that only one volume need be in memory at a time:
/// build a volume, [`push`](SvolWriter::push) it, reuse its buffers for the next. The number of
/// entries is declared up front; the header and entry table are reserved, then written last by
/// seeking back, so the bytes are exactly those [`write_svol`] writes for the same entries.
///
/// [`SvolWriter::create`] writes to a temporary file that [`SvolWriter::commit`] renames over the
/// target: until then (and if the process dies, or the writer is dropped) the target keeps its
/// old content.
///
/// ```
/// use glam::Vec3;
/// use shadow_volume::Light;
/// use shadow_volume::bake::svol::{BakeOptions, EntryToWrite, SvolFile, SvolWriter, mesh_hash};
/// use shadow_volume::caster::{ShadowCaster, VolumeOptions, VolumeScratch};
/// use shadow_volume::mesh::shapes;
/// use shadow_volume::volume::VolumeBuffers;
///
/// let mesh = shapes::icosphere(Vec3::ZERO, 1.0, 3);
/// let caster = ShadowCaster::new(&mesh);
/// let lights = [Light::point(Vec3::new(0.0, 4.0, 0.0))?, Light::directional(Vec3::NEG_Y)?];
/// let dir = tempfile::tempdir()?;
/// let path = dir.path().join("sphere.svol");
///
/// let mut writer = SvolWriter::create(&path, lights.len())?;
/// let (mut scratch, mut volume) = (VolumeScratch::new(), VolumeBuffers::new());
/// for light in lights {
///     let stats = caster.build(&light, &VolumeOptions::default(), &mut scratch, &mut volume)?;
///     let options = BakeOptions { casting: stats.casting, ..BakeOptions::default() };
///     writer.push(&EntryToWrite { mesh_hash: mesh_hash(&mesh), light, options, volume: &volume })?;
/// }
/// writer.commit()?;
/// assert_eq!(SvolFile::open(&path)?.len(), 2);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug)]
pub struct SvolWriter<W: Write + Seek = AtomicFile> {
    out: BufWriter<W>,
    declared: usize,
    table: Vec<u8>,
    /// Bytes written so far: the end of the last section.
    written: u64,
    /// Named in I/O errors.
    path: Option<PathBuf>,
    provenance: Option<Provenance>,
    max_bytes: Option<u64>,
}

/// What a [`SvolWriter`] records besides the entries, and the most it may write.
///
/// ```
/// use shadow_volume::bake::svol::{SvolWriter, WriteError, WriteOptions};
///
/// let dir = tempfile::tempdir()?;
/// // 1,000 entries need a 128 KB table: more than a 4 KB budget, refused before any write.
/// let options = WriteOptions::default().max_bytes(4096);
/// let err = SvolWriter::create_with(dir.path().join("big.svol"), 1000, options).unwrap_err();
/// assert!(matches!(err, WriteError::OverBudget { max_bytes: 4096, .. }));
/// assert_eq!(std::fs::read_dir(dir.path())?.count(), 0);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[non_exhaustive]
pub struct WriteOptions {
    /// The bake's provenance; `None` writes a file that records none (which `merge` refuses).
    pub provenance: Option<Provenance>,
    /// The most bytes the file may have; a push that would go past it fails with
    /// [`WriteError::OverBudget`] before writing its sections.
    pub max_bytes: Option<u64>,
}

impl WriteOptions {
    pub fn provenance(self, provenance: Provenance) -> WriteOptions {
        WriteOptions { provenance: Some(provenance), ..self }
    }
    pub fn max_bytes(self, max_bytes: u64) -> WriteOptions {
        WriteOptions { max_bytes: Some(max_bytes), ..self }
    }
}

impl SvolWriter<AtomicFile> {
    /// Starts writing `entry_count` entries to a temporary file next to `path`.
    pub fn create(path: impl AsRef<Path>, entry_count: usize) -> Result<SvolWriter<AtomicFile>, WriteError> {
        SvolWriter::create_with(path, entry_count, WriteOptions::default())
    }

    /// [`SvolWriter::create`] with a provenance and an output budget. A budget smaller than the
    /// header and entry table is refused before the temporary file is created.
    pub fn create_with(
        path: impl AsRef<Path>,
        entry_count: usize,
        options: WriteOptions,
    ) -> Result<SvolWriter<AtomicFile>, WriteError> {
        let path = path.as_ref();
        let named = |e: WriteError| name_path(e, path);
        check_start(entry_count, &options).map_err(named)?;
        let file = AtomicFile::create(path).map_err(|e| named(e.into()))?;
        let mut writer = SvolWriter::with_options(file, entry_count, options).map_err(named)?;
        writer.path = Some(path.to_path_buf());
        Ok(writer)
    }

    /// Completes the file, fsyncs it and renames it over the target. Fails, leaving the target
    /// untouched, if fewer entries were pushed than declared.
    pub fn commit(self) -> Result<(), WriteError> {
        let path = self.path.clone();
        let file = self.finish()?;
        file.commit().map_err(|e| WriteError::Io { path, source: e })
    }
}

impl<W: Write + Seek> SvolWriter<W> {
    /// Starts a file of `entry_count` entries at the writer's current position 0, reserving the
    /// header, the entry table and the provenance block.
    pub fn new(out: W, entry_count: usize) -> Result<SvolWriter<W>, WriteError> {
        SvolWriter::with_options(out, entry_count, WriteOptions::default())
    }

    /// [`SvolWriter::new`] with a provenance and an output budget.
    pub fn with_options(out: W, entry_count: usize, options: WriteOptions) -> Result<SvolWriter<W>, WriteError> {
        check_start(entry_count, &options)?;
        let data_start = data_start(entry_count);
        let mut out = BufWriter::with_capacity(64 * 1024, out);
        out.seek(SeekFrom::Start(0))?;
        // Zeros until the end: a file cut short here never loads (its magic is missing).
        for _ in 0..data_start / ALIGNMENT as u64 {
            out.write_all(&[0u8; ALIGNMENT])?;
        }
        Ok(SvolWriter {
            out,
            declared: entry_count,
            table: Vec::with_capacity(entry_count * ENTRY_SIZE),
            written: data_start,
            path: None,
            provenance: options.provenance,
            max_bytes: options.max_bytes,
        })
    }

    /// Entries pushed so far.
    pub fn len(&self) -> usize {
        self.table.len() / ENTRY_SIZE
    }

    pub fn is_empty(&self) -> bool {
        self.table.is_empty()
    }

    /// Bytes the file holds so far (header, table and provenance block included).
    pub fn bytes_written(&self) -> u64 {
        self.written
    }

    /// Checks and writes the next entry. The volume is not kept: its buffers can be reused.
    pub fn push(&mut self, e: &EntryToWrite<'_>) -> Result<(), WriteError> {
        let entry = self.len();
        if entry == self.declared {
            return Err(WriteError::EntryCount { declared: self.declared, written: entry + 1 });
        }
        check_entry(entry, e)?;
        let mut cursor = self.written;
        let vertex_section = place(&mut cursor, bytemuck::cast_slice(e.volume.vertices()));
        let index_section = place(&mut cursor, e.volume.indices());
        if let Some(max_bytes) = self.max_bytes {
            let needed = cursor.next_multiple_of(ALIGNMENT as u64);
            if needed > max_bytes {
                return Err(WriteError::OverBudget { max_bytes, needed, entries: entry + 1 });
            }
        }
        self.written = write_sections(&mut self.out, self.written, e).map_err(|e| self.io(e))?;
        debug_assert_eq!(self.written, cursor);
        self.table.extend_from_slice(&record(e, vertex_section, index_section));
        Ok(())
    }

    /// Writes the final padding, then the header, entry table and provenance block over their
    /// reserved space, and flushes. Fails if fewer entries were pushed than declared.
    pub fn finish(mut self) -> Result<W, WriteError> {
        if self.len() != self.declared {
            return Err(WriteError::EntryCount { declared: self.declared, written: self.len() });
        }
        let file_size = pad(&mut self.out, self.written).map_err(|e| self.io(e))?;
        let head = header(self.declared, file_size, &self.table);
        let provenance = self.provenance.map_or_else(none_bytes, Provenance::to_bytes);
        let result = (|| {
            self.out.seek(SeekFrom::Start(0))?;
            self.out.write_all(&head)?;
            self.out.write_all(&self.table)?;
            self.out.write_all(&provenance)?;
            self.out.flush()
        })();
        result.map_err(|e| self.io(e))?;
        let path = self.path.take();
        self.out.into_inner().map_err(|e| WriteError::Io { path, source: e.into_error() })
    }

    fn io(&self, source: std::io::Error) -> WriteError {
        WriteError::Io { path: self.path.clone(), source }
    }
}

/// Where the data area starts in a file of `entry_count` entries: after the header, the entry
/// table and the provenance block.
pub(super) fn data_start(entry_count: usize) -> u64 {
    (HEADER_SIZE + entry_count * ENTRY_SIZE + PROVENANCE_SIZE) as u64
}

/// The entry count fits, agrees with the provenance, and the fixed part fits the budget.
fn check_start(entry_count: usize, options: &WriteOptions) -> Result<(), WriteError> {
    check_entry_count(entry_count)?;
    if let Some(p) = options.provenance
        && p.entry_count() != entry_count
    {
        return Err(WriteError::ProvenanceEntries { declared: entry_count, provenance: p.entry_count() });
    }
    if let Some(max_bytes) = options.max_bytes {
        let needed = data_start(entry_count);
        if needed > max_bytes {
            return Err(WriteError::OverBudget { max_bytes, needed, entries: 0 });
        }
    }
    Ok(())
}

fn name_path(e: WriteError, path: &Path) -> WriteError {
    match e {
        WriteError::Io { path: None, source } => WriteError::Io { path: Some(path.to_path_buf()), source },
        other => other,
    }
}

fn check_entry_count(count: usize) -> Result<(), WriteError> {
    if count > (u32::MAX / 2) as usize {
        return Err(WriteError::TooLarge { what: "the number of entries" });
    }
    Ok(())
}

/// The header of a file of `entry_count` entries, `file_size` bytes, whose entry table is `table`.
fn header(entry_count: usize, file_size: u64, table: &[u8]) -> [u8; HEADER_SIZE] {
    let mut header = [0u8; HEADER_SIZE];
    header[0..8].copy_from_slice(&MAGIC);
    header[8..12].copy_from_slice(&VERSION.to_le_bytes());
    header[12..16].copy_from_slice(&BYTE_ORDER_MARK.to_le_bytes());
    header[16..20].copy_from_slice(&(HEADER_SIZE as u32).to_le_bytes());
    // 20..24: flags, 0.
    header[24..28].copy_from_slice(&(ALIGNMENT as u32).to_le_bytes());
    header[28..32].copy_from_slice(&(entry_count as u32).to_le_bytes());
    header[32..36].copy_from_slice(&(2 * entry_count as u32).to_le_bytes());
    header[36..40].copy_from_slice(&(ENTRY_SIZE as u32).to_le_bytes());
    header[40..48].copy_from_slice(&file_size.to_le_bytes());
    header[48..56].copy_from_slice(&xxhash_rust::xxh3::xxh3_64(table).to_le_bytes());
    let checksum = xxhash_rust::xxh3::xxh3_64(&header[..56]);
    header[56..64].copy_from_slice(&checksum.to_le_bytes());
    header
}

/// Writes an entry's vertex then index section, each after padding to the alignment, starting
/// at file offset `written`; returns the offset after them.
fn write_sections<W: Write>(out: &mut W, mut written: u64, e: &EntryToWrite<'_>) -> std::io::Result<u64> {
    let vertices: &[u32] = bytemuck::cast_slice(e.volume.vertices());
    for words in [vertices, e.volume.indices()] {
        written = pad(out, written)?;
        write_words(out, words)?;
        written += 4 * words.len() as u64;
    }
    Ok(written)
}

fn check_entry(entry: usize, e: &EntryToWrite<'_>) -> Result<(), WriteError> {
    let v = e.volume;
    let bad = |source| WriteError::BadVolume { entry, source };
    crate::volume::validate(v.vertices().len(), v.indices(), v.ranges()).map_err(bad)?;
    if let Some(vertex) = v.vertices().iter().position(|p| !p.iter().all(|c| c.is_finite())) {
        return Err(bad(VolumeError::NonFiniteVertex { vertex }));
    }
    if e.options.extrusion == Extrusion::ToRange && e.light.range().is_none() {
        return Err(WriteError::ExtrusionNeedsRange { entry });
    }
    Ok(())
}

/// (offset, length in bytes, checksum) of a section placed at the next aligned offset.
fn place(cursor: &mut u64, words: &[u32]) -> (u64, u64, u64) {
    let start = cursor.next_multiple_of(ALIGNMENT as u64);
    let len = 4 * words.len() as u64;
    let mut hasher = Xxh3Default::new();
    hash_words(&mut hasher, words);
    *cursor = start + len;
    (start, len, hasher.digest())
}

fn pad<W: Write>(out: &mut W, written: u64) -> std::io::Result<u64> {
    let to = written.next_multiple_of(ALIGNMENT as u64);
    out.write_all(&[0u8; ALIGNMENT][..(to - written) as usize])?;
    Ok(to)
}

fn write_words<W: Write>(out: &mut W, words: &[u32]) -> std::io::Result<()> {
    if cfg!(target_endian = "little") {
        out.write_all(bytemuck::cast_slice(words))
    } else {
        for chunk in words.chunks(4096) {
            let le: Vec<u8> = chunk.iter().flat_map(|w| w.to_le_bytes()).collect();
            out.write_all(&le)?;
        }
        Ok(())
    }
}

/// Bounds of the vertices with w ≠ 0, as (x/w, y/w, z/w), skipping any that divide to infinity.
fn finite_bounds(volume: &VolumeBuffers) -> Option<Bounds> {
    let points: Vec<Vec3> = volume
        .vertices()
        .iter()
        .filter(|v| v[3] != 0.0)
        .map(|v| Vec3::new(v[0], v[1], v[2]) / v[3])
        .filter(|p| p.is_finite())
        .collect();
    Bounds::of_points(&points)
}

fn record(e: &EntryToWrite<'_>, vertices: (u64, u64, u64), indices: (u64, u64, u64)) -> [u8; ENTRY_SIZE] {
    let mut r = [0u8; ENTRY_SIZE];
    let mut put = |at: usize, bytes: &[u8]| r[at..at + bytes.len()].copy_from_slice(bytes);
    put(0, &e.mesh_hash.to_le_bytes());
    for (k, c) in e.light.homogeneous().to_array().iter().enumerate() {
        put(8 + 4 * k, &c.to_le_bytes());
    }
    put(24, &e.light.range().unwrap_or(0.0).to_le_bytes());
    let o = e.options;
    let bounds = finite_bounds(e.volume);
    put(
        28,
        &[
            e.light.range().is_some() as u8,
            (o.caps == Caps::ZFail) as u8,
            (o.casting == CastingRule::LitFaces) as u8,
            (o.casting == CastingRule::TwoSided) as u8,
            (o.extrusion == Extrusion::ToRange) as u8,
            bounds.is_some() as u8,
        ],
    );
    if let Some(b) = bounds {
        for k in 0..3 {
            put(36 + 4 * k, &b.min[k].to_le_bytes());
            put(48 + 4 * k, &b.max[k].to_le_bytes());
        }
    }
    let ranges = e.volume.ranges();
    put(60, &ranges.side_indices.to_le_bytes());
    put(64, &ranges.far_cap_indices.to_le_bytes());
    put(68, &ranges.near_cap_indices.to_le_bytes());
    for (at, (start, len, checksum)) in [(80, vertices), (104, indices)] {
        put(at, &start.to_le_bytes());
        put(at + 8, &len.to_le_bytes());
        put(at + 16, &checksum.to_le_bytes());
    }
    r
}
