//! The `.svol` file through its public API: round trips, corruption, staleness, atomic saves.
#![cfg(feature = "bake")]

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use glam::Vec3;
use proptest::prelude::*;
use shadow_volume::bake::atomic::{is_temp_name, stray_temp_files};
use shadow_volume::bake::svol::{
    BakeOptions, Caps, CastingRule, Entry, EntryToWrite, Extrusion, Stale, SvolError, SvolFile, SvolWriter, mesh_hash,
    save_svol_atomic, write_svol,
};
use shadow_volume::volume::{VolumeBuffers, VolumeRanges};
use shadow_volume::{Light, Mesh};

/// A hand-made volume: `n` side triangles fanning over `n + 2` vertices (some at w = 0), plus
/// one far-cap and one near-cap triangle when `caps`.
fn volume(n: u32, caps: bool, seed: f32) -> VolumeBuffers {
    let vertices: Vec<[f32; 4]> = (0..n + 2)
        .map(|i| {
            let t = i as f32 * 0.37 + seed;
            [t.sin() * 3.0, t.cos(), -t, if i % 3 == 2 { 0.0 } else { 1.0 }]
        })
        .collect();
    let mut indices: Vec<u32> = (0..n).flat_map(|i| [0, i + 1, i + 2]).collect();
    let (far, near) = if caps { (3, 3) } else { (0, 0) };
    if caps {
        indices.extend([2, 5.min(n + 1), 1, 0, 1, n + 1]);
    }
    let ranges = VolumeRanges { side_indices: 3 * n, far_cap_indices: far, near_cap_indices: near };
    VolumeBuffers::from_parts(vertices, indices, ranges).unwrap()
}

fn lights() -> [Light; 3] {
    [
        Light::point(Vec3::new(1.0, 3.0, 1.0)).unwrap(),
        Light::directional(Vec3::new(0.3, -1.0, 0.2)).unwrap(),
        Light::point(Vec3::new(-2.0, 4.0, 0.5)).unwrap().with_range(12.5).unwrap(),
    ]
}

struct Bake {
    volumes: Vec<VolumeBuffers>,
    lights: Vec<Light>,
    options: Vec<BakeOptions>,
}

impl Bake {
    fn entries(&self) -> Vec<EntryToWrite<'_>> {
        (0..self.volumes.len())
            .map(|i| EntryToWrite {
                mesh_hash: 0x1234_5678_9abc_def0 ^ i as u64,
                light: self.lights[i],
                options: self.options[i],
                volume: &self.volumes[i],
            })
            .collect()
    }
    fn bytes(&self) -> Vec<u8> {
        let mut out = Vec::new();
        write_svol(&mut out, &self.entries()).unwrap();
        out
    }
}

/// Point, directional and ranged lights, each with z-pass (sides only) and z-fail layouts.
fn every_kind() -> Bake {
    let mut bake = Bake { volumes: vec![], lights: vec![], options: vec![] };
    for (l, light) in lights().into_iter().enumerate() {
        for caps in [Caps::ZPass, Caps::ZFail] {
            bake.volumes.push(volume(4 + l as u32, caps == Caps::ZFail, l as f32));
            bake.lights.push(light);
            let extrusion = if light.range().is_some() { Extrusion::ToRange } else { Extrusion::Infinite };
            let casting = match l {
                0 => CastingRule::TwoSided,
                1 => CastingRule::LitFaces,
                _ => CastingRule::BackFaces,
            };
            bake.options.push(BakeOptions { caps, casting, extrusion });
        }
    }
    bake
}

fn bits(v: &[[f32; 4]]) -> Vec<[u32; 4]> {
    v.iter().map(|p| p.map(f32::to_bits)).collect()
}

fn assert_entry_eq(e: &Entry<'_>, w: &EntryToWrite<'_>) {
    assert_eq!(e.mesh_hash(), w.mesh_hash);
    assert_eq!(
        e.light().homogeneous().to_array().map(f32::to_bits),
        w.light.homogeneous().to_array().map(f32::to_bits)
    );
    assert_eq!(e.light().range().map(f32::to_bits), w.light.range().map(f32::to_bits));
    assert_eq!(e.options(), w.options);
    assert_eq!(e.ranges(), w.volume.ranges());
    assert_eq!(bits(e.vertices()), bits(w.volume.vertices()));
    assert_eq!(e.indices(), w.volume.indices());
    assert_eq!(&e.to_volume_buffers(), w.volume);
}

#[test]
fn round_trip_every_light_and_cap_layout() {
    let bake = every_kind();
    let bytes = bake.bytes();
    let file = SvolFile::from_bytes(&bytes).unwrap();
    assert_eq!(file.len(), 6);
    for (e, w) in file.entries().zip(bake.entries()) {
        assert_entry_eq(&e, &w);
    }
    // z-pass entries hold sides only; a z-pass draw of a z-fail entry takes only the sides.
    let zfail = file.entry(1).unwrap();
    assert!(zfail.ranges().far_cap_indices > 0 && zfail.ranges().near_cap_indices > 0);
    assert_eq!(file.entry(0).unwrap().ranges().zpass(), 0..file.entry(0).unwrap().indices().len());
}

#[test]
fn round_trip_through_a_file() {
    let bake = every_kind();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("scene.svol");
    save_svol_atomic(&path, &bake.entries()).unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), bake.bytes());
    let file = SvolFile::open(&path).unwrap();
    for (e, w) in file.entries().zip(bake.entries()) {
        assert_entry_eq(&e, &w);
    }
    assert_eq!(file.as_bytes(), &bake.bytes()[..]);
}

#[test]
fn large_file_spanning_many_chunks_round_trips() {
    // Sections larger than the loader's 256 KiB validation chunk, at unaligned lengths.
    let bake = Bake {
        volumes: vec![volume(40_001, true, 0.5), volume(7, false, 1.0), volume(30_000, true, 2.0)],
        lights: lights().to_vec(),
        options: vec![BakeOptions::default(); 3],
    };
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("big.svol");
    save_svol_atomic(&path, &bake.entries()).unwrap();
    let file = SvolFile::open(&path).unwrap();
    for (e, w) in file.entries().zip(bake.entries()) {
        assert_entry_eq(&e, &w);
    }
}

#[test]
fn output_is_deterministic() {
    assert_eq!(every_kind().bytes(), every_kind().bytes());
    let empty = Bake { volumes: vec![], lights: vec![], options: vec![] };
    let file = SvolFile::from_bytes(&empty.bytes()).unwrap();
    assert!(file.is_empty());
}

#[test]
fn describe_lists_header_and_sections() {
    let bytes = every_kind().bytes();
    let file = SvolFile::from_bytes(&bytes).unwrap();
    let report = file.describe();
    assert_eq!((report.version, report.entry_count, report.section_count), (4, 6, 12));
    assert_eq!(report.file_size, bytes.len() as u64);
    assert_eq!(report.header_checksum, u64::from_le_bytes(bytes[56..64].try_into().unwrap()));
    for (e, r) in file.entries().zip(&report.entries) {
        assert_eq!(r.sections[0].len, 16 * e.vertices().len() as u64);
        assert_eq!(r.sections[1].len, 4 * e.indices().len() as u64);
        assert!(r.sections.iter().all(|s| s.offset % 64 == 0));
    }
    let text = report.to_string();
    assert!(text.contains("6 entries") && text.contains("index section"), "{text}");
}

#[test]
fn stale_when_mesh_or_light_changes() {
    let mesh = Mesh::new(vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::Z], vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
        .unwrap();
    let hash = mesh_hash(&mesh);
    let light = lights()[2];
    let v = volume(3, true, 0.0);
    let mut bytes = Vec::new();
    let options = BakeOptions { extrusion: Extrusion::ToRange, ..BakeOptions::default() };
    write_svol(&mut bytes, &[EntryToWrite { mesh_hash: hash, light, options, volume: &v }]).unwrap();
    let file = SvolFile::from_bytes(&bytes).unwrap();
    let e = file.entry(0).unwrap();
    assert_eq!(e.check_fresh(hash, &light), Ok(()));
    assert!(file.find(hash, &light).is_some());

    let moved = mesh.transformed(glam::Mat4::from_translation(Vec3::new(0.0, 1e-3, 0.0))).unwrap();
    assert!(matches!(e.check_fresh(mesh_hash(&moved), &light), Err(Stale::Mesh { baked, .. }) if baked == hash));
    let other = Light::point(Vec3::new(-2.0, 4.0, 0.5001)).unwrap().with_range(12.5).unwrap();
    assert!(matches!(e.check_fresh(hash, &other), Err(Stale::Light { .. })));
    let longer = Light::point(Vec3::new(-2.0, 4.0, 0.5)).unwrap().with_range(13.0).unwrap();
    assert!(matches!(e.check_fresh(hash, &longer), Err(Stale::Light { .. })));
    let unranged = Light::point(Vec3::new(-2.0, 4.0, 0.5)).unwrap();
    assert!(matches!(e.check_fresh(hash, &unranged), Err(Stale::Light { .. })));
    assert!(file.find(hash, &unranged).is_none());
}

#[test]
fn mesh_hash_covers_positions_and_triangles() {
    let a = Mesh::new(vec![Vec3::ZERO, Vec3::X, Vec3::Y], vec![[0, 1, 2]]).unwrap();
    let b = Mesh::new(vec![Vec3::ZERO, Vec3::X, Vec3::new(0.0, 1.0, f32::EPSILON)], vec![[0, 1, 2]]).unwrap();
    let c = Mesh::new(vec![Vec3::ZERO, Vec3::X, Vec3::Y], vec![[1, 2, 0]]).unwrap();
    let (ha, hb, hc) = (mesh_hash(&a), mesh_hash(&b), mesh_hash(&c));
    assert!(ha != hb && ha != hc && hb != hc);
    // The order of whole triangles and the numbering of vertices do not count; the triangles'
    // corners, their winding and every vertex's position do.
    let quad = |triangles| Mesh::new(vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::ONE], triangles).unwrap();
    let q = mesh_hash(&quad(vec![[0, 1, 2], [1, 3, 2]]));
    assert_eq!(q, mesh_hash(&quad(vec![[1, 3, 2], [0, 1, 2]])));
    assert_ne!(q, mesh_hash(&quad(vec![[0, 1, 2], [1, 2, 3]])));
    assert_ne!(q, mesh_hash(&quad(vec![[0, 1, 2], [0, 1, 2]])));
    let renumbered = Mesh::new(vec![Vec3::ONE, Vec3::Y, Vec3::ZERO, Vec3::X], vec![[2, 3, 1], [3, 0, 1]]).unwrap();
    assert_eq!(q, mesh_hash(&renumbered));
    let unused_moved = Mesh::new(vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::NEG_ONE], vec![[0, 1, 2]]).unwrap();
    let unused = Mesh::new(vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::ONE], vec![[0, 1, 2]]).unwrap();
    assert_ne!(mesh_hash(&unused), mesh_hash(&unused_moved));
    // Independent recomputation from the documented byte layout.
    let le = |floats: &[f32]| -> Vec<u8> { floats.iter().flat_map(|c| c.to_le_bytes()).collect() };
    let digest = |items: Vec<Vec<u8>>| {
        items.iter().fold(0u128, |sum, bytes| sum.wrapping_add(xxhash_rust::xxh3::xxh3_128(bytes)))
    };
    let mut bytes = Vec::new();
    bytes.extend(3u64.to_le_bytes());
    bytes.extend(1u64.to_le_bytes());
    bytes.extend(digest(a.positions().iter().map(|p| le(&p.to_array())).collect()).to_le_bytes());
    let corners: Vec<f32> = a.positions().iter().flat_map(|p| p.to_array()).collect();
    bytes.extend(digest(vec![le(&corners)]).to_le_bytes());
    assert_eq!(ha, xxhash_rust::xxh3::xxh3_64(&bytes));
}

#[test]
fn writer_rejects_what_the_reader_would() {
    let v = volume(2, false, 0.0);
    let options = BakeOptions { extrusion: Extrusion::ToRange, ..BakeOptions::default() };
    let entry = EntryToWrite { mesh_hash: 1, light: lights()[0], options, volume: &v };
    let err = write_svol(Vec::new(), &[entry]).unwrap_err();
    assert!(err.to_string().contains("range"), "{err}");
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    /// Every byte is checksummed or must be zero, so any change to any byte is a clean error.
    #[test]
    fn flipped_bytes_are_always_detected(
        flips in proptest::collection::vec((any::<prop::sample::Index>(), 1u8..=255), 1..4),
    ) {
        let mut bytes = small_bake();
        let mut touched = std::collections::HashSet::new();
        for (at, x) in &flips {
            let at = at.index(bytes.len());
            if touched.insert(at) {
                bytes[at] ^= x;
            }
        }
        prop_assert!(SvolFile::from_bytes(&bytes).is_err());
    }

    #[test]
    fn truncation_is_always_detected(cut in any::<prop::sample::Index>()) {
        let bytes = small_bake();
        let cut = cut.index(bytes.len());
        let err = SvolFile::from_bytes(&bytes[..cut]).unwrap_err();
        prop_assert!(matches!(err, SvolError::Truncated { len, .. } if len == cut as u64), "{}", err);
    }

    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..512)) {
        let _ = SvolFile::from_bytes(&bytes);
        let mut forged = small_bake();
        let n = bytes.len().min(forged.len());
        forged[..n].copy_from_slice(&bytes[..n]);
        let _ = SvolFile::from_bytes(&forged);
    }

    #[test]
    fn random_volumes_round_trip(n in 0u32..50, caps in any::<bool>(), seed in -10.0f32..10.0) {
        let v = if n == 0 { VolumeBuffers::new() } else { volume(n, caps, seed) };
        let entry = EntryToWrite { mesh_hash: n as u64, light: lights()[1], options: BakeOptions::default(), volume: &v };
        let mut bytes = Vec::new();
        write_svol(&mut bytes, &[entry]).unwrap();
        let file = SvolFile::from_bytes(&bytes).unwrap();
        assert_entry_eq(&file.entry(0).unwrap(), &entry);
    }

    /// Streaming entry by entry (header and table written last, over reserved space) gives the
    /// bytes the all-in-memory writer gives.
    #[test]
    fn streaming_writes_the_same_bytes(
        sizes in proptest::collection::vec((0u32..40, any::<bool>(), -10.0f32..10.0), 0..6),
    ) {
        let bake = Bake {
            volumes: sizes.iter().map(|&(n, caps, seed)| if n == 0 { VolumeBuffers::new() } else { volume(n, caps, seed) }).collect(),
            lights: (0..sizes.len()).map(|k| lights()[k % 2]).collect(),
            options: vec![BakeOptions::default(); sizes.len()],
        };
        let mut writer = SvolWriter::new(std::io::Cursor::new(Vec::new()), sizes.len()).unwrap();
        for e in bake.entries() {
            writer.push(&e).unwrap();
        }
        let streamed = writer.finish().unwrap().into_inner();
        prop_assert_eq!(streamed, bake.bytes());
    }
}

#[test]
fn streaming_writer_checks_the_declared_count_and_commits_atomically() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.svol");
    std::fs::write(&path, small_bake()).unwrap();
    let v = volume(3, true, 0.0);
    let entry = EntryToWrite { mesh_hash: 1, light: lights()[0], options: BakeOptions::default(), volume: &v };

    // Too few: refused, nothing replaced, no temporary file left.
    let mut writer = SvolWriter::create(&path, 2).unwrap();
    writer.push(&entry).unwrap();
    let err = writer.commit().unwrap_err();
    assert!(matches!(err, shadow_volume::bake::svol::WriteError::EntryCount { declared: 2, written: 1 }), "{err}");
    assert_eq!(std::fs::read(&path).unwrap(), small_bake());
    assert!(stray_temp_files(&path).unwrap().is_empty());

    // Too many: the extra push is refused.
    let mut writer = SvolWriter::create(&path, 1).unwrap();
    writer.push(&entry).unwrap();
    assert!(writer.push(&entry).is_err());
    drop(writer);
    // A bad volume is refused before anything is written; the writer stays usable.
    let ranged = EntryToWrite { options: BakeOptions { extrusion: Extrusion::ToRange, ..entry.options }, ..entry };
    let mut writer = SvolWriter::create(&path, 1).unwrap();
    assert!(writer.push(&ranged).is_err());
    writer.push(&entry).unwrap();
    assert!(std::fs::read(&path).unwrap() == small_bake(), "not replaced before the commit");
    writer.commit().unwrap();
    let mut expected = Vec::new();
    write_svol(&mut expected, &[entry]).unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), expected);
    assert!(stray_temp_files(&path).unwrap().is_empty());
}

fn small_bake() -> Vec<u8> {
    let bake = Bake {
        volumes: vec![volume(3, true, 0.0), volume(2, false, 1.0), VolumeBuffers::new()],
        lights: lights().to_vec(),
        options: vec![BakeOptions::default(); 3],
    };
    bake.bytes()
}

/// Two big bakes that a killed writer alternates between.
fn big_bake(version: u32) -> Bake {
    Bake {
        volumes: vec![volume(150_000 + version * 1_000, true, version as f32)],
        lights: vec![lights()[version as usize % 3]],
        options: vec![BakeOptions::default()],
    }
}

const CHILD_ENV: &str = "SHADOW_VOLUME_SVOL_ATOMIC_CHILD";

/// Not a test on its own: when re-invoked by `atomic_save_survives_sigkill` with the env var
/// set, it saves the two big bakes over the target, alternately, until killed.
#[test]
fn atomic_child() {
    let Ok(target) = std::env::var(CHILD_ENV) else { return };
    let bakes = [big_bake(0), big_bake(1)];
    for i in 0.. {
        save_svol_atomic(&target, &bakes[i % 2].entries()).unwrap();
    }
}

#[test]
fn atomic_save_survives_sigkill() {
    let dir = tempfile::tempdir().unwrap();
    let target = dir.path().join("bake.svol");
    let versions = [big_bake(0).bytes(), big_bake(1).bytes()];
    std::fs::write(&target, &versions[1]).unwrap();
    let mut state = 0x9e37_79b9_u32;
    let mut seen = [0usize; 2];
    let mut strays = 0;
    for _ in 0..8 {
        let mut child = Command::new(std::env::current_exe().unwrap())
            .args(["--exact", "atomic_child", "--nocapture", "--test-threads=1"])
            .env(CHILD_ENV, &target)
            .stdout(std::process::Stdio::null())
            .spawn()
            .unwrap();
        state ^= state << 13;
        state ^= state >> 17;
        state ^= state << 5;
        std::thread::sleep(Duration::from_millis(20 + u64::from(state % 400)));
        child.kill().unwrap();
        child.wait().unwrap();
        seen[check_whole(&target, &versions)] += 1;
        strays += stray_temp_files(&target).unwrap().len();
    }
    eprintln!("after kills: old/new {seen:?}, {strays} stray temp files seen");
    // The child got far enough to replace the file at least once, so kills hit real writes.
    assert!(seen[0] > 0, "the child never completed a save: {seen:?}");
    // A killed writer may leave temporary files; they are recognisable and never the target.
    for entry in std::fs::read_dir(dir.path()).unwrap() {
        let name = entry.unwrap().file_name();
        assert!(name == "bake.svol" || is_temp_name(&name, "bake.svol".as_ref()), "unexpected file {name:?}");
    }
    for stray in stray_temp_files(&target).unwrap() {
        std::fs::remove_file(stray).unwrap();
    }
}

/// Which complete version the target holds; fails if it is neither.
fn check_whole(target: &Path, versions: &[Vec<u8>; 2]) -> usize {
    let bytes = std::fs::read(target).unwrap();
    let which = versions.iter().position(|v| *v == bytes);
    assert!(which.is_some(), "target is neither complete version ({} bytes)", bytes.len());
    SvolFile::open(target).unwrap();
    which.unwrap_or_default()
}

/// Recomputes every checksum of a possibly corrupted file as the spec defines them, so the soak
/// reaches the checks behind the checksums. Leaves what it cannot make sense of alone.
fn reseal(b: &mut [u8]) {
    if b.len() < 64 {
        return;
    }
    let u64_at = |b: &[u8], at: usize| u64::from_le_bytes(b[at..at + 8].try_into().unwrap());
    let n = (u32::from_le_bytes(b[28..32].try_into().unwrap()) as usize).min((b.len() - 64) / 128);
    for i in 0..n {
        for at in [64 + 128 * i + 80, 64 + 128 * i + 104] {
            let (start, len) = (u64_at(b, at) as usize, u64_at(b, at + 8) as usize);
            if let Some(section) = start.checked_add(len).and_then(|end| b.get(start..end)) {
                let sum = xxhash_rust::xxh3::xxh3_64(section);
                b[at + 16..at + 24].copy_from_slice(&sum.to_le_bytes());
            }
        }
    }
    let table = xxhash_rust::xxh3::xxh3_64(&b[64..64 + 128 * n]);
    b[48..56].copy_from_slice(&table.to_le_bytes());
    let header = xxhash_rust::xxh3::xxh3_64(&b[..56]);
    b[56..64].copy_from_slice(&header.to_le_bytes());
    // The provenance block follows the table.
    let block = 64 + 128 * n;
    if b.len() >= block + 64 {
        let sum = xxhash_rust::xxh3::xxh3_64(&b[block..block + 56]);
        b[block + 56..block + 64].copy_from_slice(&sum.to_le_bytes());
    }
}

/// A stable-Rust stand-in for the cargo-fuzz target: mutates valid files (byte flips, field
/// overwrites with edge values, inserts, deletes, truncation), half the time resealing the
/// checksums, and checks the loader never panics and only accepts consistent files.
/// `SVOL_SOAK_ITERS=1000000 cargo test --test svol soak -- --ignored --nocapture`.
#[test]
#[ignore = "soak: run explicitly"]
fn soak_mutated_files() {
    let iterations: u64 = std::env::var("SVOL_SOAK_ITERS").ok().and_then(|s| s.parse().ok()).unwrap_or(100_000);
    let seeds = [small_bake(), every_kind().bytes()];
    let mut state = 0x2545_f491_4f6c_dd1d_u64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let (mut accepted, mut rejected) = (0u64, 0u64);
    for _ in 0..iterations {
        let original = &seeds[(next() % 2) as usize];
        let mut b = original.clone();
        for _ in 0..1 + next() % 3 {
            let len = b.len().max(1) as u64;
            let at = (next() % len) as usize;
            match next() % 6 {
                0 if !b.is_empty() => b[at] ^= 1 << (next() % 8),
                1 if !b.is_empty() => b[at] = next() as u8,
                2 if at + 8 <= b.len() => {
                    let edge = [0, 1, 3, 63, 64, u32::MAX as u64, u64::MAX, len, len.saturating_sub(64), next()];
                    let v = edge[(next() % edge.len() as u64) as usize];
                    let width = if next() % 2 == 0 { 4 } else { 8 };
                    b[at..at + width].copy_from_slice(&v.to_le_bytes()[..width]);
                }
                3 => b.insert(at.min(b.len()), next() as u8),
                4 if !b.is_empty() => {
                    b.remove(at);
                }
                _ => b.truncate(at),
            }
        }
        let resealed = next() % 2 == 0;
        if resealed {
            reseal(&mut b);
        }
        match SvolFile::from_bytes(&b) {
            Ok(file) => {
                assert!(resealed || b == *original, "an unresealed change was accepted");
                for e in file.entries() {
                    assert!(e.indices().iter().all(|&i| (i as usize) < e.vertices().len()));
                    assert_eq!(e.ranges().total_indices(), e.indices().len());
                    assert!(e.vertices().iter().flatten().all(|c| c.is_finite()));
                }
                accepted += 1;
            }
            Err(err) => {
                assert!(!err.to_string().is_empty());
                rejected += 1;
            }
        }
    }
    eprintln!("soak: {iterations} mutated files, {accepted} accepted, {rejected} rejected");
}

/// A library user's bake, step by step: load, weld, prepare, build, save; later the same user
/// checks the bake against the welded mesh they hold (not the caster's renumbered copy).
#[cfg(feature = "obj")]
#[test]
fn bake_is_fresh_for_the_mesh_the_user_welded() {
    use shadow_volume::caster::{ShadowCaster, VolumeOptions, VolumeScratch};
    use shadow_volume::mesh::load_path;
    use shadow_volume::mesh::weld::{Weld, weld};

    let bunny = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/bunny.obj");
    let welded = weld(&load_path(&bunny).unwrap(), Weld::Exact).unwrap().mesh;
    let caster = ShadowCaster::new(&welded);
    // The caster renumbers faces and vertices, so its copy differs from the user's mesh in
    // numbering only.
    assert_ne!(caster.mesh().triangles(), welded.triangles());
    assert_ne!(caster.mesh().positions(), welded.positions());
    let light = Light::point(Vec3::new(0.1, 0.4, 0.05)).unwrap();
    let (mut scratch, mut volume) = (VolumeScratch::new(), VolumeBuffers::new());
    caster.build(&light, &VolumeOptions::default(), &mut scratch, &mut volume).unwrap();

    // Whichever mesh the baker had at hand, the stored hash is the same.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bunny.svol");
    let options = BakeOptions::default();
    let entry = EntryToWrite { mesh_hash: mesh_hash(caster.mesh()), light, options, volume: &volume };
    save_svol_atomic(&path, &[entry]).unwrap();

    let file = SvolFile::open(&path).unwrap();
    let user_hash = mesh_hash(&welded);
    assert_eq!(file.entry(0).unwrap().check_fresh(user_hash, &light), Ok(()));
    assert_eq!(file.find(user_hash, &light).map(|e| e.index()), Some(0));

    // A real change to the mesh still reads as stale: one face turned over.
    let mut triangles = welded.triangles().to_vec();
    triangles[7].swap(1, 2);
    let edited = Mesh::new(welded.positions().to_vec(), triangles).unwrap();
    assert!(matches!(file.entry(0).unwrap().check_fresh(mesh_hash(&edited), &light), Err(Stale::Mesh { .. })));
}
