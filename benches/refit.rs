//! Refit (issue 18 item 1) on every bench mesh (real scans, the smooth torus and its noisy
//! shuffled twin; see `common::scans`), warm, one thread, side by side in one run:
//! - refit (two poses in turn, so every call moves every vertex) against the per-light z-pass
//!   build of the same mesh, for one light. Target: refit ≤ the z-pass build.
//! - refit against a streaming pass over the bytes it reads and writes: the input positions,
//!   the vertex order and the triangles read, the caster's positions and the face planes with
//!   their error bounds (20 B per face) written. Target ≤ 2×.
//! - re-preparing the posed mesh (`ShadowCaster::new`, what a deforming caster cost before
//!   refit) against refit.
//!
//! `SHADOW_VOLUME_BENCH_TRIANGLES` sizes the procedural meshes, `SHADOW_VOLUME_SCANS` adds scans.

mod common;

use std::hint::black_box;

use common::scans;
use criterion::{Criterion, criterion_group};
use glam::{Mat3, Vec3};
use shadow_volume::caster::{ShadowCaster, VolumeOptions, VolumeScratch};
use shadow_volume::mesh::Mesh;
use shadow_volume::{Light, VolumeBuffers};

/// A pose: the mesh twisted about the vertical through its centre, by up to `twist` radians
/// from bottom to top, and swollen by a ripple; every vertex moves.
fn pose(mesh: &Mesh, twist: f32) -> Vec<Vec3> {
    let bounds = mesh.bounds();
    let (center, size) = (bounds.center(), bounds.size().max_element());
    mesh.positions()
        .iter()
        .map(|&p| {
            let q = (p - center) / size;
            let turned = Mat3::from_rotation_y(twist * q.y) * q * (1.0 + 0.05 * (7.0 * q.x + 5.0 * q.z).sin());
            center + turned * size
        })
        .collect()
}

/// The bytes a refit must touch at least once: what it reads (input positions, the vertex
/// order, the triangles) and what it writes (caster positions, and per face four plane
/// components and an error bound).
struct RefitBytes {
    read: Vec<u64>,
    write: Vec<u32>,
}

impl RefitBytes {
    fn new(caster: &ShadowCaster) -> RefitBytes {
        let (vertices, faces) = (caster.mesh().positions().len(), caster.mesh().triangles().len());
        let read_bytes = vertices * 12 + vertices * 4 + faces * 12;
        let write_words = vertices * 3 + faces * 5;
        RefitBytes { read: vec![1; read_bytes.div_ceil(8)], write: vec![0; write_words] }
    }

    /// Reads every byte once (independent lanes) and writes every byte once (plain stores).
    fn stream(&mut self, seed: u32) -> u64 {
        let bits = self
            .read
            .chunks_exact(4)
            .fold([0u64; 4], |acc, x| [acc[0] ^ x[0], acc[1] ^ x[1], acc[2] ^ x[2], acc[3] ^ x[3]]);
        for (k, slot) in self.write.iter_mut().enumerate() {
            *slot = k as u32 ^ seed;
        }
        bits[0] ^ bits[1] ^ bits[2] ^ bits[3]
    }
}

fn refit(c: &mut Criterion) {
    let mut meshes = scans::real_scans();
    meshes.extend(scans::procedural(scans::procedural_size()));
    let mut summary = Vec::new();
    for bench in meshes {
        let rest = &bench.mesh;
        let poses = [pose(rest, 0.6), pose(rest, -0.4)];
        let posed_meshes = poses.each_ref().map(|p| Mesh::new(p.clone(), rest.triangles().to_vec()).unwrap());
        let mut caster = ShadowCaster::new(rest);
        // The rigid caster the per-light build runs on (in the first pose).
        let rigid = ShadowCaster::new(&posed_meshes[0]);
        let bounds = rest.bounds();
        let light = Light::point(bounds.center() + bounds.size() * Vec3::new(0.7, 1.5, 0.4)).unwrap();
        let zpass = VolumeOptions::zpass();
        let (mut scratch, mut volume) = (VolumeScratch::new(), VolumeBuffers::new());
        let mut bytes = RefitBytes::new(&caster);
        let turn = std::cell::Cell::new(0usize);
        let name = format!("{} ({} faces)", bench.name, rest.triangles().len());
        let rounds = if rest.triangles().len() > 300_000 { 7 } else { 15 };
        let medians = common::print_ratios(
            &format!("{name}: refit, warm, 1 thread"),
            rounds,
            &mut [
                ("z-pass build, one light", &mut || {
                    black_box(rigid.build(&light, &zpass, &mut scratch, &mut volume).unwrap());
                }),
                ("refit (two poses in turn)", &mut || {
                    turn.set(turn.get() + 1);
                    black_box(caster.refit(&poses[turn.get() % 2]).unwrap());
                }),
                ("streaming, refit's bytes read and written", &mut || {
                    black_box(bytes.stream(turn.get() as u32));
                }),
                ("re-prepare the posed mesh (ShadowCaster::new)", &mut || {
                    black_box(ShadowCaster::new(&posed_meshes[turn.get() % 2]));
                }),
            ],
        );
        let [build, refit, stream, prepare] = [0, 1, 2, 3].map(|k| medians[k].as_secs_f64());
        let line = format!(
            "{name}: refit / z-pass build {:.2} (target <= 1), refit / streaming {:.2} (target <= 2), re-prepare / refit {:.1}; refit {:.1} ns/face",
            refit / build,
            refit / stream,
            prepare / refit,
            refit * 1e9 / rest.triangles().len() as f64,
        );
        println!("  {line}");
        summary.push(line);
        c.bench_function(&format!("refit/{}", bench.name), |b| {
            b.iter(|| {
                turn.set(turn.get() + 1);
                black_box(caster.refit(&poses[turn.get() % 2]).unwrap())
            })
        });
    }
    println!("\nrefit summary");
    for line in summary {
        println!("  {line}");
    }
}

criterion_group!(benches, refit);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
}
