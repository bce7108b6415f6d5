//! `shadow-volume-wgpu [OUT.png]`: draws the welded bunny fixture on a ground quad with the
//! package's engine passes (depth pre-pass, volume pass into the stencil, then colour lit where
//! the stencil is 0), its z-pass and z-fail volumes extruded on the GPU, writes the z-fail frame
//! to OUT.png (default `shadow-wgpu.png`), then draws the `.svol` bake of the same light from its
//! zero-copy views, and prints how every stencil agrees with the crate's CPU rasterizer. `--help`
//! lists the files it writes.
//!
//! `shadow-volume-wgpu check MESH --light ...`: checks the GPU path against the CPU on any mesh
//! (see `check.rs`; writes no files).

use std::error::Error;
use std::path::PathBuf;

use shadow_volume::bake::svol::{BakeOptions, EntryToWrite, SvolFile, mesh_hash, save_svol_atomic};
use shadow_volume::caster::{VolumeOptions, VolumeScratch};
use shadow_volume::mesh::{load_path, weld};
use shadow_volume::verify::compare::Method;
use shadow_volume::verify::run::{default_camera, default_light};
use shadow_volume::volume::VolumeBuffers;
use shadow_volume_wgpu::{Gpu, Renderer, ShadowScene, Volume, reverse_z_view};

mod check;

const WIDTH: u32 = 640;
const HEIGHT: u32 = 480;

fn identical(a: &[u8], b: &[u8]) -> f64 {
    100.0 * a.iter().zip(b).filter(|(x, y)| x == y).count() as f64 / a.len().max(1) as f64
}

const HELP: &str = "\
usage: shadow-volume-wgpu [OUT.png]
       shadow-volume-wgpu check MESH --light point:X,Y,Z|dir:X,Y,Z ... [--gpu-silhouette] [--json] [--size WxH]

Draws the bunny fixture on a ground quad, offscreen through wgpu (Vulkan, or OpenGL ES), with
the package's engine passes (shadow_volume_wgpu::passes), as an engine's frame would:
  1. depth pre-pass: the bunny and the ground into depth (reverse-Z, infinite projection);
  2. volume pass: the bunny's shadow volume into the stencil, z-pass, then (another frame)
     z-fail with caps, its 2N vertices extruded in the vertex shader;
  3. colour: ambient on every surface, the point light added where the stencil is 0.
Then it draws the .svol bake of the same light (vertices extruded on the CPU, read from the
file's zero-copy views) with z-fail, and prints how each frame's stencil agrees with
shadow-volume's CPU rasterizer.

Files written (each replaced if it exists):
  OUT.png    the lit frame with the GPU-extruded z-fail volume, 640x480 RGBA (default:
             shadow-wgpu.png): shadowed surfaces ambient only
  OUT.svol   the bake of the same light and volume, beside OUT.png with the extension .svol
             (default: shadow-wgpu.svol), written atomically and read back to draw
`check` compares the GPU path with the CPU on MESH, per light, and writes no files.

Nothing else is written, apart from a private, empty runtime directory in the system's temporary
directory while the run lasts, when XDG_RUNTIME_DIR is unset (see below).

Exit status: 0 on success, 1 when no adapter is found or a step fails.

Environment: with XDG_RUNTIME_DIR unset or not an absolute path, the run restarts itself once
with a private, empty one, so that Mesa's Vulkan device-select layer does not print
\"error: XDG_RUNTIME_DIR is invalid\" (it looks for a Wayland display that an offscreen run does
not use).
";

fn main() -> Result<(), Box<dyn Error>> {
    if std::env::args_os().nth(1).is_some_and(|a| a == "--help" || a == "-h") {
        print!("{HELP}");
        return Ok(());
    }
    if let Some(code) = runtime_dir::rerun_with_private_runtime_dir() {
        std::process::exit(code);
    }
    if std::env::args_os().nth(1).is_some_and(|a| a == "check") {
        std::process::exit(check::main(std::env::args_os().skip(2)));
    }
    let out = PathBuf::from(std::env::args_os().nth(1).unwrap_or_else(|| "shadow-wgpu.png".into()));
    let fixture = concat!(env!("CARGO_MANIFEST_DIR"), "/../fixtures/bunny.obj");
    let mesh = weld::weld(&load_path(fixture)?, weld::Weld::Exact)?.mesh;
    let shadow = ShadowScene::new(&mesh)?;
    let bounds = shadow.caster.mesh().bounds();
    let (eye, target) = default_camera(&bounds);
    let light = default_light(&bounds)?;
    let view = reverse_z_view(eye, target, 0.8, bounds.size().length() * 0.025, WIDTH, HEIGHT);

    let gpu = Gpu::new()?;
    println!(
        "adapter: {} ({:?}, {:?}), depth {:?}",
        gpu.info.name, gpu.info.backend, gpu.info.device_type, gpu.depth_format
    );
    let renderer = Renderer::new(&gpu);
    let scene = shadow.scene(&view, light);
    for method in [Method::ZPass, Method::ZFail] {
        let volume = shadow.volume_indices(&light, method)?;
        let frame = renderer.render(&gpu, WIDTH, HEIGHT, &scene, shadow.gpu_extruded(&volume), method)?;
        let cpu = shadow.cpu_stencil(&view, &shadow.shaded(&light, &volume), &volume.indices, method)?;
        println!(
            "GPU extrusion, {method:?}: stencil identical to the CPU rasterizer at {:.3}% of pixels",
            identical(&frame.stencil, &cpu)
        );
        if method == Method::ZFail {
            frame.write_png(&out)?;
            println!("wrote {}", out.display());
        }
    }

    // The bake of the same light, drawn from the file's views.
    let mut volume = VolumeBuffers::new();
    shadow.caster.build(&light, &VolumeOptions::default(), &mut VolumeScratch::new(), &mut volume)?;
    let svol = out.with_extension("svol");
    let entry = EntryToWrite {
        mesh_hash: mesh_hash(shadow.caster.mesh()),
        light,
        options: BakeOptions::default(),
        volume: &volume,
    };
    save_svol_atomic(&svol, &[entry])?;
    let file = SvolFile::open(&svol)?;
    let entry = file.entry(0).ok_or("the bake has no entry")?;
    let indices = &entry.indices()[entry.ranges().zfail()];
    let frame = renderer.render(
        &gpu,
        WIDTH,
        HEIGHT,
        &scene,
        Volume::Extruded { vertices: entry.vertices(), indices },
        Method::ZFail,
    )?;
    let cpu = shadow.cpu_stencil(&view, entry.vertices(), indices, Method::ZFail)?;
    println!(
        "{} drawn from its views, ZFail: stencil identical to the CPU rasterizer at {:.3}% of pixels",
        svol.display(),
        identical(&frame.stencil, &cpu)
    );
    Ok(())
}

/// Keeps driver noise out of a successful run. Mesa's Vulkan device-select layer (an implicit
/// layer, loaded with lavapipe) asks Wayland for the display's GPU while wgpu enumerates
/// adapters, and libwayland-client prints "error: XDG_RUNTIME_DIR is invalid or not set in the
/// environment." whenever that variable is unset or relative (CI, containers, ssh), although an
/// offscreen run needs no display. Setting the variable in-process takes `unsafe`
/// (`std::env::set_var`, with other threads possibly reading the environment), so the binary
/// runs itself once more with a private, empty directory: no Wayland socket is in it, and the
/// layer falls back quietly.
mod runtime_dir {
    use std::path::Path;

    /// Set in the re-run, so that it never runs itself again.
    const RERUN: &str = "SHADOW_VOLUME_WGPU_RERUN";

    /// What libwayland-client accepts: set, and an absolute path.
    fn is_valid(dir: Option<&std::ffi::OsStr>) -> bool {
        dir.is_some_and(|d| Path::new(d).is_absolute())
    }

    /// `Some(exit code)` when the run was made by a child with a private runtime directory;
    /// `None` to go on in this process (the variable is fine, this is the re-run, or the re-run
    /// could not start: then the noise is printed, and nothing else changes).
    pub fn rerun_with_private_runtime_dir() -> Option<i32> {
        if !cfg!(target_os = "linux") || is_valid(std::env::var_os("XDG_RUNTIME_DIR").as_deref()) {
            return None;
        }
        if std::env::var_os(RERUN).is_some() {
            return None;
        }
        let dir = std::env::temp_dir().join(format!("shadow-volume-wgpu-runtime-{}", std::process::id()));
        let mut builder = std::fs::DirBuilder::new();
        #[cfg(unix)]
        std::os::unix::fs::DirBuilderExt::mode(&mut builder, 0o700);
        builder.create(&dir).ok()?;
        let status = std::env::current_exe().ok().and_then(|exe| {
            std::process::Command::new(exe)
                .args(std::env::args_os().skip(1))
                .env("XDG_RUNTIME_DIR", &dir)
                .env(RERUN, "1")
                .status()
                .ok()
        });
        let _ = std::fs::remove_dir_all(&dir);
        // Killed by a signal: no code; report failure.
        status.map(|s| s.code().unwrap_or(1))
    }
}
