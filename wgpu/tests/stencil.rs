//! The wgpu renderer's stencil against the crate's CPU rasterizer, on the repository's fixtures
//! (the welded bunny, the elephant, the elephant with holes, which casts two-sided) and a torus
//! (nested silhouette loops), for z-pass and z-fail.
//!
//! Both sides get the same input: the GPU extrudes the 2N-vertex layout in its vertex shader
//! and multiplies by the view-projection; the CPU takes `ExtrusionVertices::shade` (the same
//! formula) and glam's product. Differences are explained as in `tests/gl_reference.rs` (the
//! classification is shared, `tests/opengl/common.rs`): depth ties (a z-fail near cap is the
//! caster's own triangle again, and the driver sets up its depth plane from another vertex order)
//! and pixel centres within snapping distance of an edge.
//!
//! Without an adapter (Vulkan, then GL) the tests print a notice and pass on a developer's
//! machine, but FAIL under CI (`CI` set): run `bash .ci/install-vulkan` first.
//!
//! Known: on wgpu's GL fallback (llvmpipe) the z-fail comparison does not hold yet. Its shader
//! remaps depth (z * 2 - w), which multiplies the near-cap ties, and one case (light inside the
//! bunny, camera in its shadow) differs by ~12% of pixels for a reason not yet explained. The
//! match is established on Vulkan (lavapipe), which CI installs.

#[path = "../../tests/opengl/common.rs"]
mod common;
#[path = "shared/cpu_scene.rs"]
mod cpu_scene;

use common::{Agreement, Buffers, Scene, Sensitivity};
use cpu_scene::cpu_scene;
use glam::Vec3;
use shadow_volume::Light;
use shadow_volume::bake::svol::{BakeOptions, EntryToWrite, SvolFile, mesh_hash, save_svol_atomic};
use shadow_volume::caster::{VolumeOptions, VolumeScratch};
use shadow_volume::mesh::{load_path, shapes, weld};
use shadow_volume::verify::compare::{Method, View};
use shadow_volume::verify::run::{default_camera, default_light};
use shadow_volume::volume::VolumeBuffers;
use shadow_volume_wgpu::{Frame, Gpu, Renderer, ShadowScene, Volume, reverse_z_view};

const WIDTH: u32 = 320;
const HEIGHT: u32 = 240;

/// The GPU, or `None` after a skip notice; panics under CI.
fn gpu() -> Option<(Gpu, Renderer)> {
    match Gpu::new() {
        Ok(gpu) => {
            eprintln!("adapter: {} ({:?}), depth {:?}", gpu.info.name, gpu.info.backend, gpu.depth_format);
            let renderer = Renderer::new(&gpu);
            Some((gpu, renderer))
        }
        Err(why) if std::env::var_os("CI").is_some() => {
            panic!("CI is set but wgpu finds no adapter; run `bash .ci/install-vulkan`.\n{why}")
        }
        Err(why) => {
            eprintln!("SKIPPED: no wgpu adapter (run `bash .ci/install-vulkan` as root to enable): {why}");
            None
        }
    }
}

/// A mesh of `fixtures/`, welded as the CLI does.
fn fixture(name: &str) -> ShadowScene {
    let path = format!("{}/../fixtures/{name}", env!("CARGO_MANIFEST_DIR"));
    ShadowScene::new(&weld::weld(&load_path(path).unwrap(), weld::Weld::Exact).unwrap().mesh).unwrap()
}

fn bunny() -> ShadowScene {
    fixture("bunny.obj")
}

/// Compares one frame with the CPU; returns the agreement and the CPU's shadowed pixel count.
fn agreement(name: &str, scene: &Scene, frame: &Frame) -> (Agreement, usize) {
    let cpu = scene.cpu();
    let n = cpu.stencil.len();
    assert_eq!(frame.stencil.len(), n, "{name}: stencil size");
    let sens = if cpu.stencil == frame.stencil {
        Sensitivity { tie: vec![false; n], edge: vec![false; n] }
    } else {
        Sensitivity::of(scene, &cpu)
    };
    let gpu =
        Buffers { stencil: frame.stencil.clone(), depth: frame.depth.clone().unwrap_or_else(|| vec![f32::NAN; n]) };
    let a = Agreement::of(scene.width, scene.height, &cpu, &gpu, &sens);
    if a.differ() > 0 {
        eprintln!(
            "{name}: stencil differs at {} of {} px (ties {}, edges {}, unexplained {}), masks at {} (gross {})",
            a.differ(),
            a.pixels,
            a.differ_tie,
            a.differ_edge,
            a.differ_unexplained,
            a.mask_differ,
            a.mask_gross
        );
    }
    assert_eq!(a.mask_gross, 0, "{name}: shadow masks differ away from ties and boundaries: {a:?}");
    (a, cpu.stencil.iter().filter(|&&s| s != 0).count())
}

/// At least 99.9% of pixels identical, and every difference a depth tie or an edge.
fn check_total(label: &str, total: &Agreement, shadowed: usize) {
    eprintln!(
        "{label}: {} px ({shadowed} shadowed on the CPU); stencil identical at {} ({:.3}%), differs at {} \
         (depth ties {}, edges {}, unexplained {}); depth exact at {}, within 1e-6 at {}",
        total.pixels,
        total.stencil_exact,
        100.0 * total.stencil_exact as f64 / total.pixels as f64,
        total.differ(),
        total.differ_tie,
        total.differ_edge,
        total.differ_unexplained,
        total.depth_exact,
        total.depth_close,
    );
    assert!(shadowed > total.pixels / 20, "{label}: the scenes show shadows ({shadowed} px)");
    assert!(total.stencil_exact as f64 >= 0.999 * total.pixels as f64, "{label}: under 99.9% identical: {total:?}");
    assert_eq!(total.differ_unexplained, 0, "{label}: differences neither ties nor edges: {total:?}");
}

/// Lights: the default point light above, a directional light, a point light inside the
/// bunny. Cameras: the default one outside, and one in the shadow (z-pass is wrong there
/// against truth, but GPU and CPU must still agree).
fn cases(shadow: &ShadowScene) -> Vec<(String, Light, View)> {
    let bounds = shadow.caster.mesh().bounds();
    let radius = bounds.size().length() * 0.5;
    let lights = [
        ("point", default_light(&bounds).unwrap()),
        ("directional", Light::directional(Vec3::new(0.45, -1.0, -0.3)).unwrap()),
        ("inside", Light::point(bounds.center() + Vec3::new(0.013, 0.021, -0.007) * radius).unwrap()),
    ];
    let (eye, target) = default_camera(&bounds);
    let mut out = Vec::new();
    for (li, (lname, light)) in lights.into_iter().enumerate() {
        let h = light.homogeneous();
        let away = if light.is_directional() {
            -h.truncate().normalize()
        } else {
            (bounds.center() - h.truncate()).normalize_or(Vec3::Y)
        };
        let shadow_eye = bounds.center() + away * radius * 1.4 + Vec3::new(0.11, 0.0, 0.07) * radius;
        let shadow_target = bounds.center() + Vec3::new(0.3, -1.0, 0.2) * radius;
        for (ci, (cname, eye, target)) in
            [("outside", eye, target), ("in-shadow", shadow_eye, shadow_target)].into_iter().enumerate()
        {
            // Vary the field of view a little so that pixel grids do not line up between cases.
            let fov = 0.75 + 0.05 * (li * 2 + ci) as f32 / 6.0;
            out.push((
                format!("{lname} light, {cname} camera"),
                light,
                reverse_z_view(eye, target, fov, radius * 0.05, WIDTH, HEIGHT),
            ));
        }
    }
    out
}

/// Every case of [`cases`], both methods, GPU-extruded, against the CPU.
fn check_gpu_extrusion(label: &str, shadow: &ShadowScene) {
    let Some((gpu, renderer)) = gpu() else { return };
    let (mut total, mut shadowed) = (Agreement::default(), 0);
    for (name, light, view) in cases(shadow) {
        for method in [Method::ZPass, Method::ZFail] {
            let volume = shadow.volume_indices(&light, method).unwrap();
            let shaded = shadow.shaded(&light, &volume);
            let frame =
                renderer.render(&gpu, WIDTH, HEIGHT, &shadow.scene(&view, light), shadow.gpu_extruded(&volume), method);
            let frame = frame.unwrap();
            let scene = cpu_scene(&shadow.positions, &shadow.indices, &view, &shaded, &volume.indices, method);
            let (a, s) = agreement(&format!("{label}: {name}, {method:?}"), &scene, &frame);
            total.add(&a);
            shadowed += s;
        }
    }
    check_total(&format!("{label}, GPU extrusion"), &total, shadowed);
}

#[test]
fn gpu_extruded_stencil_matches_the_cpu_rasterizer() {
    check_gpu_extrusion("bunny", &bunny());
}

#[test]
fn gpu_extruded_stencil_matches_the_cpu_rasterizer_on_the_elephant() {
    check_gpu_extrusion("elephant", &fixture("elephant.off"));
}

/// An open scan: it casts two-sided, every face with its own sign.
#[test]
fn gpu_extruded_stencil_matches_the_cpu_rasterizer_on_the_elephant_with_holes() {
    let shadow = fixture("elephant-with-holes.off");
    assert!(!shadow.caster.is_closed(), "the fixture has holes");
    check_gpu_extrusion("elephant with holes", &shadow);
}

/// Nested silhouette loops (rim and hole) and a light in the hole's axis.
#[test]
fn gpu_extruded_stencil_matches_the_cpu_rasterizer_on_a_torus() {
    check_gpu_extrusion("torus", &ShadowScene::new(&shapes::torus(1.0, 0.35, 48, 24)).unwrap());
}

/// The `.svol` bake of the same lights, drawn from the loaded file's views (no copy on the CPU:
/// the slices handed to wgpu lie inside the file's bytes).
#[test]
fn svol_bake_drawn_from_its_views_matches_the_cpu_rasterizer() {
    let Some((gpu, renderer)) = gpu() else { return };
    let shadow = bunny();
    let cases = cases(&shadow);
    let mut volumes = Vec::new();
    for (_, light, _) in &cases {
        let mut volume = VolumeBuffers::new();
        shadow.caster.build(light, &VolumeOptions::default(), &mut VolumeScratch::new(), &mut volume).unwrap();
        volumes.push(volume);
    }
    let hash = mesh_hash(shadow.caster.mesh());
    let entries: Vec<EntryToWrite<'_>> = cases
        .iter()
        .zip(&volumes)
        .map(|((_, light, _), volume)| EntryToWrite {
            mesh_hash: hash,
            light: *light,
            options: BakeOptions::default(),
            volume,
        })
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bunny.svol");
    save_svol_atomic(&path, &entries).unwrap();
    let file = SvolFile::open(&path).unwrap();
    assert_eq!(file.len(), cases.len());
    let bytes = file.as_bytes().as_ptr_range();
    let (mut total, mut shadowed) = (Agreement::default(), 0);
    for ((name, light, view), entry) in cases.iter().zip(file.entries()) {
        assert_eq!(entry.light(), *light);
        let vertices = entry.vertices();
        let indices = &entry.indices()[entry.ranges().zfail()];
        for view_of in [vertices.as_ptr().cast::<u8>(), indices.as_ptr().cast::<u8>()] {
            assert!(bytes.contains(&view_of), "{name}: the views point into the file's bytes");
        }
        let frame = renderer
            .render(
                &gpu,
                WIDTH,
                HEIGHT,
                &shadow.scene(view, *light),
                Volume::Extruded { vertices, indices },
                Method::ZFail,
            )
            .unwrap();
        let scene = cpu_scene(&shadow.positions, &shadow.indices, view, vertices, indices, Method::ZFail);
        let (a, s) = agreement(&format!("{name}, .svol ZFail"), &scene, &frame);
        total.add(&a);
        shadowed += s;
    }
    check_total("bunny, .svol", &total, shadowed);
}

/// The colour pass adds light only where the stencil is 0 (`lit_stencil_state`): every shadowed
/// pixel keeps the ambient colour exactly, and lit pixels facing the light are brighter. Also writes
/// the PNG.
#[test]
fn lighting_pass_tests_the_stencil_against_zero() {
    let Some((gpu, renderer)) = gpu() else { return };
    let shadow = bunny();
    let (name, light, view) = cases(&shadow).swap_remove(0);
    let volume = shadow.volume_indices(&light, Method::ZFail).unwrap();
    let frame =
        renderer.render(&gpu, WIDTH, HEIGHT, &shadow.scene(&view, light), shadow.gpu_extruded(&volume), Method::ZFail);
    let frame = frame.unwrap();
    let cpu = shadow.cpu_stencil(&view, &shadow.shaded(&light, &volume), &volume.indices, Method::ZFail).unwrap();
    let pixel = |i: usize| &frame.color[4 * i..4 * i + 4];
    let depth = frame.depth.as_ref();
    let shadowed: Vec<usize> = (0..cpu.len()).filter(|&i| frame.stencil[i] != 0).collect();
    assert!(shadowed.len() > cpu.len() / 20, "{name}: a shadow is drawn");
    let ambient = pixel(shadowed[0]).to_vec();
    for &i in &shadowed {
        assert_eq!(pixel(i), &ambient[..], "{name}: pixel {i} is shadowed but lit");
    }
    let lit_brighter = (0..cpu.len())
        .filter(|&i| frame.stencil[i] == 0 && depth.is_none_or(|d| d[i] > 0.0))
        .filter(|&i| pixel(i)[..3].iter().zip(&ambient).all(|(l, a)| l > a))
        .count();
    assert!(lit_brighter > cpu.len() / 4, "{name}: lit pixels get the light ({lit_brighter})");
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("bunny.png");
    frame.write_png(&png).unwrap();
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&png).unwrap()));
    let info = decoder.read_info().unwrap().info().clone();
    assert_eq!((info.width, info.height), (WIDTH, HEIGHT));
}
