//! The meshes every geometry bench reports on: real scans as well as procedural meshes, since a
//! scan's noisy normals, long broken silhouettes and scattered vertex order change the picture.
//!
//! - Real scans in the repository: `fixtures/bunny.obj` (npm `bunny`) and `fixtures/elephant.off`
//!   (CGAL). Larger ones come from registry packages at bench time: `scripts/fetch-scans` unpacks
//!   Debian's `libcgal-demo` and prints a `SHADOW_VOLUME_SCANS` value (paths separated by `:`).
//! - Procedural: the smooth torus, and a scan-like torus of the same size with radial noise and
//!   its vertex ids shuffled, as a scanner leaves them. `SHADOW_VOLUME_BENCH_TRIANGLES` sets their
//!   size (default 1,000,000).
#![allow(dead_code)]

use shadow_volume::glam::Vec3;
use shadow_volume::mesh::{Mesh, load_path, shapes, weld};

/// What a mesh stands for in a bench's table.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    RealScan,
    Smooth,
    ScanLike,
}

pub struct BenchMesh {
    pub name: String,
    pub kind: Kind,
    pub mesh: Mesh,
}

/// The fixtures, then the scans named in `SHADOW_VOLUME_SCANS`, each welded exactly.
pub fn real_scans() -> Vec<BenchMesh> {
    let fixtures = ["bunny.obj", "elephant.off"].map(|f| format!("{}/fixtures/{f}", env!("CARGO_MANIFEST_DIR")));
    let extra = std::env::var("SHADOW_VOLUME_SCANS").unwrap_or_default();
    let paths = fixtures.into_iter().chain(extra.split(':').filter(|p| !p.is_empty()).map(String::from));
    paths
        .filter_map(|path| {
            let name = path.rsplit('/').next().unwrap_or(&path).to_string();
            let loaded = load_path(&path).map_err(|e| e.to_string());
            match loaded.and_then(|m| weld::weld(&m, weld::Weld::Exact).map(|w| w.mesh).map_err(|e| e.to_string())) {
                Ok(mesh) => Some(BenchMesh { name, kind: Kind::RealScan, mesh }),
                Err(e) => {
                    eprintln!("skipping {path}: {e}");
                    None
                }
            }
        })
        .collect()
}

/// The triangle count of the procedural meshes.
pub fn procedural_size() -> usize {
    std::env::var("SHADOW_VOLUME_BENCH_TRIANGLES").ok().and_then(|s| s.parse().ok()).unwrap_or(1_000_000)
}

/// The smooth torus and its scan-like twin, both with at least `triangles` triangles.
pub fn procedural(triangles: usize) -> Vec<BenchMesh> {
    let smooth = shapes::large_torus(triangles);
    let scan_like = scan_like(&smooth, 0x5eed);
    vec![
        BenchMesh { name: format!("torus {}", smooth.triangles().len()), kind: Kind::Smooth, mesh: smooth },
        BenchMesh {
            name: format!("noisy shuffled torus {}", scan_like.triangles().len()),
            kind: Kind::ScanLike,
            mesh: scan_like,
        },
    ]
}

/// Real scans first, then the procedural pair.
pub fn all() -> Vec<BenchMesh> {
    let mut meshes = real_scans();
    meshes.extend(procedural(procedural_size()));
    meshes
}

/// `mesh` with each vertex pushed along its offset from the y axis by up to 1% noise, and its
/// vertex ids and triangle order shuffled (the shape and the topology are unchanged).
pub fn scan_like(mesh: &Mesh, seed: u64) -> Mesh {
    let mut state = seed | 1;
    let mut next = move || {
        // xorshift64*: deterministic, no dependency.
        state ^= state >> 12;
        state ^= state << 25;
        state ^= state >> 27;
        state.wrapping_mul(0x2545_f491_4f6c_dd1d)
    };
    let n = mesh.positions().len();
    let mut order: Vec<u32> = (0..n as u32).collect();
    for i in (1..n).rev() {
        order.swap(i, (next() % (i as u64 + 1)) as usize);
    }
    let mut new_id = vec![0u32; n];
    let mut positions = vec![Vec3::ZERO; n];
    for (new, &old) in order.iter().enumerate() {
        new_id[old as usize] = new as u32;
        let p = mesh.positions()[old as usize];
        let radial = Vec3::new(p.x, 0.0, p.z).normalize_or_zero();
        let noise = (next() >> 11) as f32 / (1u64 << 53) as f32 - 0.5;
        positions[new] = p + radial * (0.02 * noise);
    }
    let mut triangles: Vec<[u32; 3]> = mesh.triangles().iter().map(|t| t.map(|i| new_id[i as usize])).collect();
    for i in (1..triangles.len()).rev() {
        triangles.swap(i, (next() % (i as u64 + 1)) as usize);
    }
    Mesh::new(positions, triangles).expect("a shuffled valid mesh stays valid")
}
