//! A bounded, deterministic mutation soak over the loaders: the seed files of the fuzz targets,
//! with bytes flipped, fields overwritten, truncated, spliced and chunks moved, go through the
//! same checks as `fuzz/` (included below). Any panic fails the test; typed errors are fine.
//! The coverage-guided runs live in `fuzz/` (see fuzz/README.md); this keeps their oracle in CI.
#![cfg(all(feature = "bake", feature = "obj", feature = "gltf"))]

use std::path::Path;

use shadow_volume::bake::svol::{SvolError, SvolFile};

#[path = "../fuzz/src/lib.rs"]
mod checks;

/// xorshift64*: deterministic across platforms and runs.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn below(&mut self, n: usize) -> usize {
        if n == 0 { 0 } else { (self.next() % n as u64) as usize }
    }
}

/// Values that sit on validation boundaries: zero, one, all ones, sign bits, float specials.
const INTERESTING: [u64; 10] = [0, 1, 3, 64, 0x7f, 0x80, 0xffff_ffff, 0x7f80_0000, 0x7fc0_0000, u64::MAX];

/// One to four random edits of `input`, `other` being another seed of the same target.
fn mutate(rng: &mut Rng, input: &[u8], other: &[u8]) -> Vec<u8> {
    let mut out = input.to_vec();
    for _ in 0..1 + rng.below(4) {
        let len = out.len();
        match rng.below(7) {
            0 if len > 0 => {
                let at = rng.below(len);
                out[at] ^= 1 << rng.below(8);
            }
            1 if len > 0 => {
                let at = rng.below(len);
                out[at] = INTERESTING[rng.below(INTERESTING.len())] as u8;
            }
            2 if len >= 8 => {
                // An aligned little-endian word, where the binary formats keep their fields.
                let width = if rng.below(2) == 0 { 4 } else { 8 };
                let at = rng.below(len - width + 1) & !(width - 1);
                let value = INTERESTING[rng.below(INTERESTING.len())].to_le_bytes();
                out[at..at + width].copy_from_slice(&value[..width]);
            }
            3 => out.truncate(rng.below(len + 1)),
            4 => {
                let cut = rng.below(len + 1);
                let from = rng.below(other.len() + 1);
                out.truncate(cut);
                out.extend_from_slice(&other[from..]);
            }
            5 if len > 0 => {
                let start = rng.below(len);
                let end = start + rng.below((len - start).min(64) + 1);
                out.drain(start..end);
            }
            _ if len > 0 => {
                let start = rng.below(len);
                let chunk: Vec<u8> = out[start..(start + 1 + rng.below(32)).min(len)].to_vec();
                let at = rng.below(out.len() + 1);
                out.splice(at..at, chunk);
            }
            _ => out.push(rng.next() as u8),
        }
    }
    out
}

fn seeds(target: &str) -> Vec<Vec<u8>> {
    let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures");
    checks::seeds(&fixtures).into_iter().filter(|(t, _, _)| *t == target).map(|(_, _, bytes)| bytes).collect()
}

/// Runs `iterations` mutants of the seeds of `target` through `check`. Large seeds (the full
/// fixtures) get a tenth of the mutants so the whole soak stays within a few seconds.
fn soak(target: &str, iterations: usize, check: fn(&[u8])) {
    let seeds = seeds(target);
    assert!(!seeds.is_empty(), "no seeds for {target}");
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15 ^ target.len() as u64);
    for (k, seed) in seeds.iter().enumerate() {
        check(seed);
        let other = &seeds[(k + 1) % seeds.len()];
        let n = if seed.len() > 16 * 1024 { iterations / 10 } else { iterations };
        for _ in 0..n {
            check(&mutate(&mut rng, seed, other));
        }
    }
}

#[test]
fn svol_reader_soak() {
    soak("svol_reader", 3000, checks::svol_reader);
}

#[test]
fn svol_resealed_soak() {
    soak("svol_resealed", 3000, checks::svol_resealed);
}

#[test]
fn obj_intake_soak() {
    soak("obj_intake", 1000, checks::obj_intake);
}

#[test]
fn gltf_intake_soak() {
    soak("gltf_intake", 1000, checks::gltf_intake);
}

#[test]
fn off_intake_soak() {
    soak("off_intake", 1000, checks::off_intake);
}

/// The seeds are valid files (except the `.gltf` with an external buffer, which parsing without a
/// base directory must refuse), so the mutants start from inputs that reach deep.
#[test]
fn seeds_load() {
    let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures");
    for (target, name, bytes) in checks::seeds(&fixtures) {
        let ok = match target {
            "svol_reader" | "svol_resealed" => SvolFile::from_bytes(&bytes).is_ok(),
            "obj_intake" => shadow_volume::mesh::obj::parse_obj(&bytes, &name).is_ok(),
            "gltf_intake" => shadow_volume::mesh::gltf::parse_gltf(&bytes, None, &name).is_ok(),
            "off_intake" => shadow_volume::mesh::off::parse_off(std::str::from_utf8(&bytes).unwrap(), &name).is_ok(),
            other => panic!("unknown target {other}"),
        };
        let refused = name == "hierarchy.gltf" || name.starts_with("bomb");
        assert_eq!(ok, !refused, "{target}/{name}");
    }
}

/// The bomb seeds are refused by the budget check, which runs before anything is decoded; a
/// scaled-down one that fits the budget still loads, so the check is no blanket refusal.
#[test]
fn gltf_bombs_are_over_budget() {
    use shadow_volume::MeshError;
    use shadow_volume::mesh::gltf::parse_gltf;
    for (primitives, nodes, size) in [(100, 1, 16 * 1024), (1, 300, 16 * 1024), (1000, 1, 120_000), (3, 3, 16 * 1024)] {
        let bytes = checks::gltf_bomb(primitives, nodes, size);
        assert_eq!(bytes.len(), size);
        let result = parse_gltf(&bytes, None, "bomb.gltf");
        if primitives * nodes > 9 {
            let err = result.unwrap_err();
            assert!(matches!(err.kind(), MeshError::OverBudget { .. }), "{primitives} x {nodes}: {err}");
        } else {
            let mesh = result.unwrap();
            assert_eq!(mesh.triangles().len(), primitives * nodes * (size / 12 / 3));
        }
    }
}

/// Resealing recomputes the integrity fields exactly as the writer does, so it leaves a valid
/// file unchanged, and it turns a data flip from a checksum error into a content error.
#[test]
fn reseal_matches_the_writer() {
    for (name, bytes) in checks::svol_seeds() {
        let mut copy = bytes.clone();
        checks::reseal(&mut copy);
        assert_eq!(copy, bytes, "{name}");
    }
    let (_, mut bytes) = checks::svol_seeds().into_iter().find(|(n, _)| n == "one.svol").unwrap();
    let file = SvolFile::from_bytes(&bytes).unwrap();
    let vertices = file.describe().entries[0].sections[0].offset as usize;
    // The first vertex's x becomes +infinity.
    bytes[vertices..vertices + 4].copy_from_slice(&f32::INFINITY.to_le_bytes());
    assert!(matches!(SvolFile::from_bytes(&bytes), Err(SvolError::SectionChecksum { .. })));
    checks::reseal(&mut bytes);
    assert!(matches!(SvolFile::from_bytes(&bytes), Err(SvolError::NonFiniteVertex { vertex: 0, .. })));
}
