//! The CPU stencil rasterizer against Mesa's llvmpipe (real OpenGL, software, 2 threads each),
//! drawing the same z-fail shadow volume into the same depth buffer at 1024×1024. Both sides
//! get identical clip-space triangles; each reports the median of 31 draws of the volume pass.
//! Needs the GL harness (`bash .ci/install-gl`); without it only the CPU side runs.

#[path = "../tests/opengl/common.rs"]
mod gl_common;

use std::time::Instant;

use gl_common::{Draw, Scene, renderer, run_gl_timed};
use glam::{Vec3, Vec4};
use shadow_volume::Light;
use shadow_volume::caster::{ShadowCaster, VolumeOptions, VolumeScratch};
use shadow_volume::mesh::{load_path, weld};
use shadow_volume::verify::compare::{Method, ProjectionKind, View, volume_state};
use shadow_volume::verify::raster::{Framebuffer, project, rasterize};
use shadow_volume::verify::run::{default_ground_y, ground_quad};
use shadow_volume::volume::{Caps, VolumeBuffers};

const REPEATS: usize = 31;

fn main() {
    let raw = load_path(format!("{}/fixtures/bunny.obj", env!("CARGO_MANIFEST_DIR"))).unwrap();
    let mesh = weld::weld(&raw, weld::Weld::Exact).unwrap().mesh;
    let caster = ShadowCaster::new(&mesh);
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

    // CPU: depth pass once, then the volume pass REPEATS times into the same buffers.
    let mut fb = Framebuffer::new(w, h).unwrap();
    fb.clear_depth(view.clear_depth());
    rasterize(&mut fb, &view.depth_state(), &scene_tris).unwrap();
    let mut samples = Vec::with_capacity(REPEATS);
    let mut fragments = 0;
    for _ in 0..REPEATS {
        let start = Instant::now();
        fragments = rasterize(&mut fb, &state, &volume_tris).unwrap().fragments_rasterized;
        samples.push(start.elapsed().as_secs_f64() * 1e9);
    }
    samples.sort_by(f64::total_cmp);
    let cpu = samples[REPEATS / 2];
    println!("\nz-fail volume pass, {} triangles, {} fragments, {w}x{h}", volume_tris.len(), fragments);
    println!(
        "  CPU rasterizer (2 threads)       {:>9.3} ms   {:>7.1} M fragments/s",
        cpu / 1e6,
        fragments as f64 / cpu * 1e3
    );

    let exe = match renderer() {
        Ok(exe) => exe,
        Err(why) => {
            println!("  llvmpipe: not available ({why}); run `bash .ci/install-gl`");
            return;
        }
    };
    let scene = Scene {
        width: w,
        height: h,
        clip_control: view.clip_control(),
        depth_clamp: false,
        clear_depth: view.clear_depth(),
        clear_stencil: 0,
        draws: vec![Draw { state: view.depth_state(), tris: scene_tris }, Draw { state, tris: volume_tris }],
    };
    let (_, times) = run_gl_timed(exe, &[&scene], REPEATS as u32).unwrap();
    let gl = times[0];
    println!(
        "  Mesa llvmpipe (LP_NUM_THREADS=2) {:>9.3} ms   {:>7.1} M fragments/s",
        gl / 1e6,
        fragments as f64 / gl * 1e3
    );
    println!("  CPU rasterizer time is {:.2}x llvmpipe's", cpu / gl);
}
