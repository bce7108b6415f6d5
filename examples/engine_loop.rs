//! What an engine's frame loop does with shadow-volume: prepare a caster once, then every frame
//! rebuild the volume for a moving light into the same buffers (no allocation once warm), in
//! both layouts, and time it.
//!
//! Run with `cargo run --release --example engine_loop`.

use std::time::{Duration, Instant};

use glam::Vec3;
use shadow_volume::Light;
use shadow_volume::caster::{ShadowCaster, VolumeOptions, VolumeScratch};
use shadow_volume::mesh::{shapes, weld};
use shadow_volume::volume::{Caps, VolumeBuffers, VolumeIndexBuffer};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // Load time: a smooth 200k-triangle mesh, welded and prepared once.
    let start = Instant::now();
    let mesh = weld::weld(&shapes::large_torus(200_000), weld::Weld::Exact)?.mesh;
    let caster = ShadowCaster::new(&mesh);
    let gpu_vertices = caster.to_extrusion_vertices(); // uploaded once; the shader extrudes
    println!(
        "prepared {} triangles in {:.1} ms ({} shared GPU vertices)",
        mesh.triangles().len(),
        start.elapsed().as_secs_f64() * 1e3,
        gpu_vertices.vertices().len()
    );

    let mut scratch = VolumeScratch::new();
    let mut cpu = VolumeBuffers::new();
    let mut gpu = VolumeIndexBuffer::new();
    let (mut cpu_time, mut gpu_time) = (Duration::ZERO, Duration::ZERO);
    let frames = 120;
    for frame in 0..frames {
        let angle = frame as f32 * 0.05;
        let light = Light::point(Vec3::new(4.0 * angle.cos(), 3.0, 4.0 * angle.sin()))?;
        // z-fail everywhere is simplest; an engine picks z-pass when the camera is outside.
        let options = VolumeOptions { caps: Caps::ZFail, ..Default::default() };

        let t = Instant::now();
        let stats = caster.build(&light, &options, &mut scratch, &mut cpu)?;
        cpu_time += t.elapsed();
        // Upload `cpu.vertices()` (bytemuck::cast_slice) and draw `cpu.indices()[cpu.ranges().zfail()]`.

        let t = Instant::now();
        caster.build_indices(&light, &options, &mut scratch, &mut gpu)?;
        gpu_time += t.elapsed();
        // Upload `gpu.indices()`, and `gpu.extra_vertices()` (if any: far vertices for edges
        // split at their bisector) at vertex 2N on, then draw with the extrusion shader.

        if frame % 40 == 0 {
            println!(
                "frame {frame:3}: {} silhouette edges, {} triangles, {} exact facing tests",
                stats.silhouette_edges,
                stats.side_triangles + stats.far_cap_triangles + stats.near_cap_triangles,
                stats.exact_facing_fallbacks
            );
        }
    }
    let per_frame = |d: Duration| d.as_secs_f64() * 1e3 / frames as f64;
    println!(
        "CPU layout: {:.3} ms per frame; GPU index layout: {:.3} ms per frame",
        per_frame(cpu_time),
        per_frame(gpu_time)
    );
    Ok(())
}
