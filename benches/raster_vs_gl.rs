//! The CPU stencil rasterizer against Mesa's llvmpipe (real OpenGL, software, 2 threads each),
//! drawing the same depth pass and z-fail shadow volume into the same buffers at 1024×1024, for
//! two scans (bunny, elephant) and a 600k-triangle torus. Both sides get identical clip-space
//! triangles; each reports the median of 31 draws of each pass (`RASTER_VS_GL_REPEATS=N` sets
//! another count, such as 1 under callgrind). `-- NAME` runs only that case.
//! Needs the GL harness (`bash .ci/install-gl`); without it only the CPU side runs.

#[path = "../tests/opengl/common.rs"]
mod gl_common;

use std::time::Instant;

use gl_common::{Draw, Scene, renderer, run_gl_timed};
use glam::{Vec3, Vec4};
use shadow_volume::Light;
use shadow_volume::caster::{ShadowCaster, VolumeOptions, VolumeScratch};
use shadow_volume::mesh::{load_path, shapes, weld};
use shadow_volume::verify::compare::{Method, ProjectionKind, View, volume_state};
use shadow_volume::verify::raster::{Framebuffer, project, rasterize};
use shadow_volume::verify::run::{default_ground_y, ground_quad};
use shadow_volume::volume::{Caps, VolumeBuffers};

/// Draws per pass: `RASTER_VS_GL_REPEATS`, or 31.
fn repeats() -> usize {
    std::env::var("RASTER_VS_GL_REPEATS").ok().and_then(|n| n.parse().ok()).filter(|&n| n > 0).unwrap_or(31)
}

/// Median of [`repeats`] timed runs of `f`, in nanoseconds.
fn median_ns(mut f: impl FnMut()) -> f64 {
    let repeats = repeats();
    let mut samples: Vec<f64> = (0..repeats)
        .map(|_| {
            let start = Instant::now();
            f();
            start.elapsed().as_secs_f64() * 1e9
        })
        .collect();
    samples.sort_by(f64::total_cmp);
    samples[repeats / 2]
}

/// One case: the scene's depth pass and a z-fail volume pass, on both rasterizers.
fn case(name: &str, mesh: &shadow_volume::Mesh) {
    let caster = ShadowCaster::new(mesh);
    let bounds = mesh.bounds();
    let radius = bounds.size().length() * 0.5;
    let ground = ground_quad(bounds.center(), radius * 60.0, default_ground_y(&bounds)).unwrap();
    let (w, h) = (1024, 1024);
    // A close camera and a low light: the volume covers much of the screen.
    let eye = bounds.center() + Vec3::new(0.6, 0.5, 1.0).normalize() * radius * 1.6;
    let view = View::look_at(
        eye,
        bounds.center(),
        Vec3::Y,
        1.2,
        radius * 0.02,
        radius * 1000.0,
        ProjectionKind::ReverseZ,
        w,
        h,
    );
    let light = Light::point(bounds.center() + Vec3::new(-1.5, 0.8, -0.6) * radius).unwrap();
    let mut volume = VolumeBuffers::new();
    caster
        .build(
            &light,
            &VolumeOptions { caps: Caps::ZFail, ..Default::default() },
            &mut VolumeScratch::new(),
            &mut volume,
        )
        .unwrap();

    let scene_mesh = shadow_volume::Mesh::merge(&[caster.mesh().clone(), ground]).unwrap();
    let vp = view.view_projection();
    let clip: Vec<Vec4> = scene_mesh.positions().iter().map(|p| vp * p.extend(1.0)).collect();
    let scene_tris: Vec<[Vec4; 3]> = scene_mesh.triangles().iter().map(|t| t.map(|i| clip[i as usize])).collect();
    let volume_clip = project(vp, volume.vertices());
    let volume_tris: Vec<[Vec4; 3]> =
        volume.indices().chunks_exact(3).map(|t| [0, 1, 2].map(|k| volume_clip[t[k] as usize])).collect();
    let state = volume_state(&view, Method::ZFail);
    let depth_state = view.depth_state();

    // CPU: each pass `repeats()` times into the same buffers, as the GL harness repeats its last
    // draw (the depth pass after its first run then fails every depth test, on both sides).
    let mut fb = Framebuffer::new(w, h).unwrap();
    fb.clear_depth(view.clear_depth());
    let depth_fragments = rasterize(&mut fb, &depth_state, &scene_tris).unwrap().fragments_rasterized;
    let cpu_depth = median_ns(|| {
        rasterize(&mut fb, &depth_state, &scene_tris).unwrap();
    });
    let mut fragments = 0;
    let cpu_volume = median_ns(|| fragments = rasterize(&mut fb, &state, &volume_tris).unwrap().fragments_rasterized);
    println!(
        "\n{name}: depth pass {} triangles, {depth_fragments} fragments; z-fail volume pass {} triangles, {fragments} fragments; {w}x{h}",
        scene_tris.len(),
        volume_tris.len()
    );
    println!(
        "  CPU rasterizer (2 threads)       depth {:>9.3} ms   volume {:>9.3} ms",
        cpu_depth / 1e6,
        cpu_volume / 1e6
    );

    let exe = match renderer() {
        Ok(exe) => exe,
        Err(why) => {
            println!("  llvmpipe: not available ({why}); run `bash .ci/install-gl`");
            return;
        }
    };
    let scene = |draws| Scene {
        width: w,
        height: h,
        clip_control: view.clip_control(),
        depth_clamp: false,
        clear_depth: view.clear_depth(),
        clear_stencil: 0,
        draws,
    };
    let depth_only = scene(vec![Draw { state: depth_state, tris: scene_tris.clone() }]);
    let with_volume = scene(vec![Draw { state: depth_state, tris: scene_tris }, Draw { state, tris: volume_tris }]);
    let (_, times) = run_gl_timed(exe, &[&depth_only, &with_volume], repeats() as u32).unwrap();
    let (gl_depth, gl_volume) = (times[0], times[1]);
    println!(
        "  Mesa llvmpipe (LP_NUM_THREADS=2) depth {:>9.3} ms   volume {:>9.3} ms",
        gl_depth / 1e6,
        gl_volume / 1e6
    );
    println!(
        "  CPU rasterizer time is {:.2}x llvmpipe's (depth {:.2}x, volume {:.2}x)",
        (cpu_depth + cpu_volume) / (gl_depth + gl_volume),
        cpu_depth / gl_depth,
        cpu_volume / gl_volume
    );
}

fn main() {
    let scan = |file: &str| {
        let raw = load_path(format!("{}/fixtures/{file}", env!("CARGO_MANIFEST_DIR"))).unwrap();
        weld::weld(&raw, weld::Weld::Exact).unwrap().mesh
    };
    // A filter argument (as `cargo bench -- NAME` passes) picks cases by name.
    let filter: Vec<String> = std::env::args().skip(1).filter(|a| !a.starts_with('-')).collect();
    let wanted = |name: &str| filter.is_empty() || filter.iter().any(|f| name.contains(f.as_str()));
    if wanted("bunny") {
        case("bunny", &scan("bunny.obj"));
    }
    if wanted("elephant") {
        case("elephant", &scan("elephant.off"));
    }
    if wanted("torus_600k") {
        case("torus_600k", &shapes::large_torus(600_000));
    }
}
