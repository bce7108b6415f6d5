//! One test per load error: each corrupts a valid file in one way, resealing checksums where
//! needed so that the intended check (not an earlier checksum) is the one that fires.

use glam::Vec3;
use xxhash_rust::xxh3::xxh3_64;

use super::*;
use crate::Light;
use crate::volume::{VolumeBuffers, VolumeRanges};

fn volumes() -> (VolumeBuffers, VolumeBuffers) {
    // A z-fail tetrahedron-ish piece: 5 vertices (80 bytes, so 48 bytes of padding follow).
    let v = vec![
        [0.0, 0.0, 0.0, 1.0],
        [1.0, 0.0, 0.0, 1.0],
        [0.0, 1.0, 0.0, 1.0],
        [-1.0, -1.0, -1.0, 0.0],
        [2.0, 3.0, -4.0, 1.0],
    ];
    let ranges = VolumeRanges { side_indices: 6, far_cap_indices: 3, near_cap_indices: 3 };
    let a = VolumeBuffers::from_parts(v, vec![0, 1, 3, 1, 2, 3, 3, 4, 0, 0, 2, 1], ranges).unwrap();
    let ranges = VolumeRanges { side_indices: 3, far_cap_indices: 0, near_cap_indices: 0 };
    let b =
        VolumeBuffers::from_parts(vec![[0.0; 4], [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]], vec![0, 1, 2], ranges)
            .unwrap();
    (a, b)
}

fn sample() -> Vec<u8> {
    let (a, b) = volumes();
    let point = Light::point(Vec3::new(0.0, 5.0, 0.0)).unwrap().with_range(20.0).unwrap();
    let sun = Light::directional(Vec3::new(0.0, -1.0, 0.0)).unwrap();
    let options = BakeOptions { caps: Caps::ZFail, ..BakeOptions::default() };
    let entries = [
        EntryToWrite { mesh_hash: 7, light: point, options, volume: &a },
        EntryToWrite { mesh_hash: 8, light: sun, options: BakeOptions::default(), volume: &b },
    ];
    let mut out = Vec::new();
    write_svol(&mut out, &entries).unwrap();
    out
}

fn u64_at(b: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(b[at..at + 8].try_into().unwrap())
}

fn put_u32(b: &mut [u8], at: usize, v: u32) {
    b[at..at + 4].copy_from_slice(&v.to_le_bytes());
}

fn put_u64(b: &mut [u8], at: usize, v: u64) {
    b[at..at + 8].copy_from_slice(&v.to_le_bytes());
}

/// Offset of entry `i`'s record field `at`.
fn rec(i: usize, at: usize) -> usize {
    HEADER_SIZE + i * ENTRY_SIZE + at
}

/// Recomputes every checksum after a deliberate corruption.
fn reseal(b: &mut [u8]) {
    let n = u32::from_le_bytes(b[28..32].try_into().unwrap()) as usize;
    let in_table = n.min((b.len() - HEADER_SIZE) / ENTRY_SIZE);
    for i in 0..in_table {
        for at in [80, 104] {
            let (start, len) = (u64_at(b, rec(i, at)) as usize, u64_at(b, rec(i, at + 8)) as usize);
            // Empty sections keep their stored checksum, so a test can corrupt it.
            if let Some(section) = start.checked_add(len).and_then(|end| b.get(start..end)).filter(|s| !s.is_empty()) {
                let sum = xxh3_64(section);
                put_u64(b, rec(i, at + 16), sum);
            }
        }
    }
    let table = xxh3_64(&b[HEADER_SIZE..HEADER_SIZE + in_table * ENTRY_SIZE]);
    put_u64(b, 48, table);
    let header = xxh3_64(&b[..56]);
    put_u64(b, 56, header);
    let block = HEADER_SIZE + in_table * ENTRY_SIZE;
    if b.len() >= block + PROVENANCE_SIZE {
        let sum = xxh3_64(&b[block..block + 56]);
        put_u64(b, block + 56, sum);
    }
}

fn load(b: &[u8]) -> Result<SvolFile, SvolError> {
    SvolFile::from_bytes(b)
}

fn corrupt(edit: impl FnOnce(&mut Vec<u8>), seal: bool) -> SvolError {
    let mut b = sample();
    edit(&mut b);
    if seal {
        reseal(&mut b);
    }
    load(&b).unwrap_err()
}

#[test]
fn sample_loads() {
    let file = load(&sample()).unwrap();
    assert_eq!(file.len(), 2);
    let (a, b) = volumes();
    assert_eq!(file.entry(0).unwrap().to_volume_buffers(), a);
    assert_eq!(file.entry(1).unwrap().to_volume_buffers(), b);
    // reseal must be a no-op on a valid file, or the tests below prove nothing.
    let mut resealed = sample();
    reseal(&mut resealed);
    assert_eq!(resealed, sample());
}

#[test]
fn io_error_names_the_path() {
    let err = SvolFile::open("/nonexistent/dir/x.svol").unwrap_err();
    assert!(matches!(&err, SvolError::Io { path, .. } if path.ends_with("x.svol")), "{err}");
    assert!(err.to_string().contains("/nonexistent/dir/x.svol"));
}

#[test]
fn truncated() {
    let b = sample();
    for cut in [0, 5, 10, 14, 40, 63, 64, 100, b.len() - 1] {
        match load(&b[..cut]).unwrap_err() {
            SvolError::Truncated { len, .. } => assert_eq!(len, cut as u64),
            other => panic!("cut at {cut}: {other}"),
        }
    }
}

#[test]
fn bad_magic() {
    let err = corrupt(|b| b[0] = b'X', false);
    assert!(matches!(err, SvolError::BadMagic { found } if found[0] == b'X'));
    assert_eq!(err.offset(), Some(0));
    // A text-mode transfer (CR LF to LF) is recognised and named.
    let mut b = sample();
    b.remove(4);
    let err = load(&b).unwrap_err();
    assert!(err.to_string().contains("text-mode"), "{err}");
}

#[test]
fn unsupported_version() {
    let err = corrupt(|b| put_u32(b, 8, 5), false);
    assert!(matches!(err, SvolError::UnsupportedVersion { found: 5, supported: 4 }), "{err}");
    // Version 3 had no provenance block: refused, saying what merge would miss.
    let err = corrupt(|b| put_u32(b, 8, 3), false);
    assert!(matches!(err, SvolError::UnsupportedVersion { found: 3, supported: 4 }), "{err}");
    assert!(err.to_string().contains("no provenance"), "{err}");
    // Version 1 had the same layout but hashed the caster's renumbered mesh: refused, saying why.
    let err = corrupt(|b| put_u32(b, 8, 1), false);
    assert!(matches!(err, SvolError::UnsupportedVersion { found: 1, supported: 4 }), "{err}");
    assert!(err.to_string().contains("renumbered mesh"), "{err}");
    // Version 2 hashed the vertex numbering, which the caster's reorder changes.
    let err = corrupt(|b| put_u32(b, 8, 2), false);
    assert!(matches!(err, SvolError::UnsupportedVersion { found: 2, supported: 4 }), "{err}");
    assert!(err.to_string().contains("vertex numbering"), "{err}");
}

#[test]
fn wrong_byte_order() {
    let err = corrupt(|b| b[12..16].copy_from_slice(&BYTE_ORDER_MARK.to_be_bytes()), false);
    assert!(matches!(err, SvolError::WrongByteOrder { found: 0x0403_0201 }), "{err}");
}

#[test]
fn header_checksum() {
    let err = corrupt(|b| b[30] ^= 1, false);
    assert!(matches!(err, SvolError::HeaderChecksum { .. }), "{err}");
    let err = corrupt(|b| b[57] ^= 1, false);
    assert!(matches!(err, SvolError::HeaderChecksum { .. }), "{err}");
}

#[test]
fn table_checksum() {
    let err = corrupt(|b| b[rec(1, 0)] ^= 0x10, false);
    assert!(matches!(err, SvolError::TableChecksum { offset: 64, .. }), "{err}");
}

#[test]
fn section_checksum() {
    let b = sample();
    let start = u64_at(&b, rec(1, 104)) as usize;
    let err = corrupt(|b| b[start + 2] ^= 0x01, false);
    assert!(
        matches!(err, SvolError::SectionChecksum { entry: 1, section: SectionKind::Indices, offset, .. } if offset == start as u64),
        "{err}"
    );
}

#[test]
fn section_checksum_wins_over_bad_content() {
    // An out-of-range index without resealing: corruption, reported as such.
    let b = sample();
    let start = u64_at(&b, rec(0, 104)) as usize;
    let err = corrupt(|b| put_u32(b, start, 99), false);
    assert!(matches!(err, SvolError::SectionChecksum { entry: 0, .. }), "{err}");
}

#[test]
fn empty_section_checksum() {
    let (a, _) = volumes();
    let empty = VolumeBuffers::new();
    let light = Light::point(Vec3::ONE).unwrap();
    let entries = [
        EntryToWrite { mesh_hash: 1, light, options: BakeOptions::default(), volume: &empty },
        EntryToWrite { mesh_hash: 2, light, options: BakeOptions::default(), volume: &a },
    ];
    let mut b = Vec::new();
    write_svol(&mut b, &entries).unwrap();
    let file = load(&b).unwrap();
    assert!(file.entry(0).unwrap().vertices().is_empty());
    assert_eq!(file.entry(0).unwrap().bounds(), None);
    put_u64(&mut b, rec(0, 96), 5);
    reseal(&mut b); // leaves empty sections' checksums alone (they have no bytes to hash)
    let err = load(&b).unwrap_err();
    assert!(matches!(err, SvolError::SectionChecksum { entry: 0, section: SectionKind::Vertices, .. }), "{err}");
}

#[test]
fn bad_fields() {
    let cases: [(usize, u8, &str); 5] = [
        (rec(0, 29), 2, "caps"),
        (rec(0, 30), 9, "casting faces"),
        (rec(1, 31), 2, "two-sided flag"),
        (rec(1, 34), 1, "reserved byte"),
        (rec(1, 75), 1, "reserved byte"),
    ];
    for (at, value, name) in cases {
        let err = corrupt(|b| b[at] = value, true);
        assert!(
            matches!(err, SvolError::BadField { field, offset, .. } if field == name && offset == at as u64),
            "{name}: {err}"
        );
    }
    let err = corrupt(|b| put_u32(b, 20, 1), true);
    assert!(matches!(err, SvolError::BadField { field: "flags", entry: None, offset: 20, .. }), "{err}");
    let err = corrupt(|b| put_u32(b, 24, 16), true);
    assert!(matches!(err, SvolError::BadField { field: "section alignment", .. }), "{err}");
    let err = corrupt(|b| put_u32(b, 32, 3), true);
    assert!(matches!(err, SvolError::BadField { field: "section count", .. }), "{err}");
    // Extrusion to range on a light without one (entry 1 is directional).
    let err = corrupt(|b| b[rec(1, 32)] = 1, true);
    assert!(matches!(err, SvolError::BadField { field: "extrusion", entry: Some(1), .. }), "{err}");
}

#[test]
fn absurd_count_is_caught_before_allocating() {
    let err = corrupt(
        |b| {
            put_u32(b, 28, u32::MAX / 2);
            put_u32(b, 32, u32::MAX / 2 * 2);
        },
        true,
    );
    assert!(matches!(err, SvolError::AbsurdCount { field: "entry count", offset: 28, .. }), "{err}");
}

#[test]
fn trailing_bytes() {
    let err = corrupt(|b| b.push(0), false);
    let len = sample().len() as u64;
    assert!(matches!(err, SvolError::TrailingBytes { expected, .. } if expected == len), "{err}");
}

#[test]
fn section_out_of_bounds() {
    let len = sample().len() as u64;
    let err = corrupt(|b| put_u64(b, rec(1, 80), len), true);
    assert!(matches!(err, SvolError::SectionOutOfBounds { entry: 1, section: SectionKind::Vertices, .. }), "{err}");
    // Into the entry table.
    let err = corrupt(|b| put_u64(b, rec(0, 104), 64), true);
    assert!(matches!(err, SvolError::SectionOutOfBounds { entry: 0, section: SectionKind::Indices, .. }), "{err}");
    // A length that overflows.
    let err = corrupt(|b| put_u64(b, rec(0, 88), u64::MAX - 15), true);
    assert!(matches!(err, SvolError::SectionOutOfBounds { entry: 0, .. }), "{err}");
}

#[test]
fn section_overlap() {
    let b = sample();
    let start = u64_at(&b, rec(0, 104));
    let err = corrupt(|b| put_u64(b, rec(1, 104), start), true);
    assert!(
        matches!(
            err,
            SvolError::SectionOverlap {
                entry: 1,
                section: SectionKind::Indices,
                other_entry: 0,
                other_section: SectionKind::Indices,
                ..
            }
        ),
        "{err}"
    );
}

#[test]
fn misaligned_section() {
    let b = sample();
    let start = u64_at(&b, rec(1, 80));
    let err = corrupt(|b| put_u64(b, rec(1, 80), start + 16), true);
    assert!(matches!(err, SvolError::Misaligned { entry: Some(1), required: 64, .. }), "{err}");
}

#[test]
fn misaligned_memory_is_refused_by_from_slice_and_copied_by_from_bytes() {
    let b = sample();
    let mut aligned = AlignedBytes::zeroed(b.len() + 1);
    aligned.as_mut_slice()[1..].copy_from_slice(&b);
    let err = SvolFile::from_slice(&aligned.as_slice()[1..]).unwrap_err();
    assert!(matches!(err, SvolError::Misaligned { entry: None, offset: 0, required: 16, .. }), "{err}");
    let copied = SvolFile::from_bytes(&aligned.as_slice()[1..]).unwrap();
    let in_place = AlignedBytes::copy_from(&b);
    let borrowed = SvolFile::from_slice(in_place.as_slice()).unwrap();
    assert_eq!(copied.entry(0).unwrap().vertices(), borrowed.entry(0).unwrap().vertices());
    // Zero-copy: the view points into the caller's bytes.
    let view = borrowed.entry(0).unwrap().vertices();
    let start = in_place.as_slice().as_ptr() as usize;
    assert!((start..start + b.len()).contains(&(view.as_ptr() as usize)));
}

#[test]
fn section_length() {
    let err = corrupt(|b| put_u64(b, rec(0, 88), 84), true);
    assert!(matches!(err, SvolError::SectionLength { entry: 0, element_size: 16, .. }), "{err}");
    let err = corrupt(|b| put_u64(b, rec(0, 112), 47), true);
    assert!(matches!(err, SvolError::SectionLength { entry: 0, element_size: 4, .. }), "{err}");
}

#[test]
fn non_zero_padding() {
    let b = sample();
    // Entry 0 has 80 bytes of vertices; the 48 bytes after them are padding.
    let pad = u64_at(&b, rec(0, 80)) as usize + 80;
    for at in [pad, pad + 47, b.len() - 1] {
        let err = corrupt(|b| b[at] = 0x20, false);
        assert!(matches!(err, SvolError::NonZeroPadding { offset, value: 0x20 } if offset == at as u64), "{at}: {err}");
    }
}

#[test]
fn ranges_not_tiling() {
    let err = corrupt(|b| put_u32(b, rec(0, 64), 6), true);
    assert!(matches!(err, SvolError::RangesNotTiling { entry: 0, ranges: 15, indices: 12, .. }), "{err}");
}

#[test]
fn partial_triangle() {
    let err = corrupt(|b| put_u32(b, rec(0, 68), 2), true);
    assert!(matches!(err, SvolError::PartialTriangle { entry: 0, part: "near cap", count: 2, .. }), "{err}");
}

#[test]
fn index_out_of_range() {
    let b = sample();
    let start = u64_at(&b, rec(0, 104));
    let err = corrupt(|b| put_u32(b, start as usize + 4 * 7, 5), true);
    assert!(
        matches!(err, SvolError::IndexOutOfRange { entry: 0, position: 7, index: 5, vertex_count: 5, offset } if offset == start + 28),
        "{err}"
    );
}

#[test]
fn non_finite_vertex() {
    let b = sample();
    let start = u64_at(&b, rec(0, 80));
    for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
        let err = corrupt(|b| b[start as usize + 36..start as usize + 40].copy_from_slice(&bad.to_le_bytes()), true);
        assert!(
            matches!(err, SvolError::NonFiniteVertex { entry: 0, vertex: 2, offset, .. } if offset == start + 32),
            "{err}"
        );
    }
}

#[test]
fn bad_light() {
    let err = corrupt(|b| b[rec(0, 20)..rec(0, 24)].copy_from_slice(&0.5f32.to_le_bytes()), true);
    assert!(matches!(err, SvolError::BadLight { entry: 0, source: crate::LightError::BadW(_), .. }), "{err}");
    let err = corrupt(|b| b[rec(1, 8)..rec(1, 12)].copy_from_slice(&f32::NAN.to_le_bytes()), true);
    assert!(matches!(err, SvolError::BadLight { entry: 1, source: crate::LightError::NonFinite(_), .. }), "{err}");
    let err = corrupt(|b| b[rec(0, 24)..rec(0, 28)].copy_from_slice(&(-1.0f32).to_le_bytes()), true);
    assert!(matches!(err, SvolError::BadLight { entry: 0, source: crate::LightError::BadRange(_), .. }), "{err}");
}

#[test]
fn bad_bounds() {
    let err = corrupt(|b| b[rec(0, 36)..rec(0, 40)].copy_from_slice(&f32::NAN.to_le_bytes()), true);
    assert!(matches!(err, SvolError::BadBounds { entry: 0, .. }), "{err}");
    // min above max.
    let err = corrupt(|b| b[rec(0, 36)..rec(0, 40)].copy_from_slice(&100.0f32.to_le_bytes()), true);
    assert!(matches!(err, SvolError::BadBounds { entry: 0, .. }), "{err}");
}

#[test]
fn every_error_names_offset_and_display_is_nonempty() {
    let b = sample();
    let start = u64_at(&b, rec(0, 104)) as usize;
    let err = corrupt(|b| put_u32(b, start, 99), true);
    assert_eq!(err.offset(), Some(start as u64));
    assert_eq!(err.entry(), Some(0));
    assert!(err.to_string().starts_with(&format!("byte {start}:")), "{err}");
}

#[test]
fn bounds_are_those_of_finite_vertices() {
    let file = load(&sample()).unwrap();
    let bounds = file.entry(0).unwrap().bounds().unwrap();
    // The w = 0 vertex (-1, -1, -1, 0) is excluded.
    assert_eq!(bounds.min, Vec3::new(0.0, 0.0, -4.0));
    assert_eq!(bounds.max, Vec3::new(2.0, 3.0, 0.0));
    // Every vertex of entry 1 is at w = 0: no finite bounds.
    assert_eq!(file.entry(1).unwrap().bounds(), None);
}

/// The sample with a provenance: shard 1 of 3 of five lights (lights 2..4), one instance.
fn sample_with_provenance() -> (Vec<u8>, Provenance) {
    let (a, b) = volumes();
    let lights: Vec<Light> = (0..5).map(|k| Light::point(Vec3::new(k as f32, 5.0, 0.0)).unwrap()).collect();
    let provenance = Provenance::new(7, &lights, 99, 1).shard(1, 3).unwrap();
    assert_eq!(provenance.lights(), 2..4);
    let mut writer =
        SvolWriter::with_options(std::io::Cursor::new(Vec::new()), 2, WriteOptions::default().provenance(provenance))
            .unwrap();
    for (light, volume) in [(lights[2], &a), (lights[3], &b)] {
        writer.push(&EntryToWrite { mesh_hash: 7, light, options: BakeOptions::default(), volume }).unwrap();
    }
    (writer.finish().unwrap().into_inner(), provenance)
}

#[test]
fn provenance_round_trips_and_is_checked() {
    let (good, provenance) = sample_with_provenance();
    let file = load(&good).unwrap();
    assert_eq!(file.provenance(), Some(provenance));
    assert_eq!(file.describe().provenance, Some(provenance));
    assert!(file.describe().to_string().contains("shard 1 of 3, lights 2..4 of 5"), "{}", file.describe());
    assert_eq!(load(&sample()).unwrap().provenance(), None);
    let block = HEADER_SIZE + 2 * ENTRY_SIZE;
    let edit = |f: &dyn Fn(&mut Vec<u8>), seal: bool| {
        let mut b = good.clone();
        f(&mut b);
        if seal {
            reseal(&mut b);
        }
        load(&b).unwrap_err()
    };
    // Any flipped bit in the block fails its checksum.
    let err = edit(&|b| b[block + 30] ^= 4, false);
    assert!(matches!(err, SvolError::ProvenanceChecksum { offset, .. } if offset == (block + 56) as u64), "{err}");
    // Resealed, each field is still checked against the others and the entry count.
    let cases: [(usize, u32, &str); 5] = [
        (0, 3, "shard index"),
        (20, 6, "end light"),
        (16, 5, "first light"),
        (8, 2, "instances"),
        (4, 0, "provenance (none recorded)"),
    ];
    for (at, value, name) in cases {
        let err = edit(&|b| put_u32(b, block + at, value), true);
        assert!(matches!(err, SvolError::BadField { field, entry: None, .. } if field == name), "{name}: {err}");
    }
    let err = edit(&|b| b[block + 50] = 1, true);
    assert!(matches!(err, SvolError::BadField { field: "reserved byte", .. }), "{err}");
}

#[test]
fn writer_refuses_a_provenance_that_disagrees_with_the_entry_count() {
    let lights = [Light::point(Vec3::Y).unwrap(); 4];
    let provenance = Provenance::new(1, &lights, 2, 3); // 3 instances × 4 lights
    let cursor = std::io::Cursor::new(Vec::new());
    let err = SvolWriter::with_options(cursor, 4, WriteOptions::default().provenance(provenance)).unwrap_err();
    assert!(matches!(err, WriteError::ProvenanceEntries { declared: 4, provenance: 12 }), "{err}");
}

#[test]
fn writer_stops_at_its_budget() {
    let (a, _) = volumes();
    let light = Light::point(Vec3::Y).unwrap();
    let entry = EntryToWrite { mesh_hash: 1, light, options: BakeOptions::default(), volume: &a };
    // Header 64 + table 2 × 128 + provenance 64 = 384; one entry adds 128 + 64 bytes.
    let cursor = std::io::Cursor::new(Vec::new());
    let mut writer = SvolWriter::with_options(cursor, 2, WriteOptions::default().max_bytes(600)).unwrap();
    writer.push(&entry).unwrap();
    assert_eq!(writer.bytes_written(), 384 + 128 + 48);
    let err = writer.push(&entry).unwrap_err();
    assert!(matches!(err, WriteError::OverBudget { max_bytes: 600, needed: 768, entries: 2 }), "{err}");
    let budget = WriteOptions::default().max_bytes(383);
    let err = SvolWriter::with_options(std::io::Cursor::new(Vec::new()), 2, budget).unwrap_err();
    assert!(matches!(err, WriteError::OverBudget { needed: 384, entries: 0, .. }), "{err}");
}
