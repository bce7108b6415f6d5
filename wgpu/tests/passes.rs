//! The engine-facing passes (`shadow_volume_wgpu::passes`, issue 19 item 1) against the crate's
//! CPU rasterizer: the stencil they leave equals the CPU's on ≥ 99.9% of pixels, every
//! difference a depth tie or a pixel centre at an edge (the classification of
//! `tests/gl_reference.rs`, shared through `tests/opengl/common.rs`), for
//! `Depth24PlusStencil8` and `Depth32FloatStencil8`, reverse-Z and GL-style depth, both volume
//! layouts, a `.svol` entry, unclipped depth with a finite far plane, and a `scene::FramePlan`
//! with a mirrored instance and scissored draws. Controls that draw without the per-draw
//! scissor, without mirroring, or clipped must differ.
//!
//! Without an adapter the tests print a notice and pass on a developer's machine, but FAIL under
//! CI (`CI` set): run `bash .ci/install-vulkan` first.

#[path = "../../tests/opengl/common.rs"]
mod common;
#[path = "shared/cpu_scene.rs"]
mod cpu_scene;
#[path = "shared/engine_frame.rs"]
mod engine_frame;

use common::{Agreement, Buffers, Draw, Scene, Sensitivity};
use cpu_scene::{at_lavapipe_precision, expand};
use engine_frame::Output;
use glam::{Affine3A, Mat4, Quat, Vec3, Vec4};
use shadow_volume::bake::svol::{BakeOptions, EntryToWrite, SvolFile, mesh_hash, save_svol_atomic};
use shadow_volume::caster::{ShadowCaster, VolumeOptions, VolumeScratch};
use shadow_volume::mesh::{Mesh, load_path, shapes, weld};
use shadow_volume::scene::{Camera, DrawPlan, FramePlan, Layout, LightId, Savings, SceneLight};
use shadow_volume::verify::compare::{Method, ProjectionKind, View, volume_state};
use shadow_volume::verify::raster::project;
use shadow_volume::verify::run::{default_camera, default_light, ground_quad};
use shadow_volume::volume::{Caps, HVertex, VolumeBuffers, VolumeError, VolumeIndexBuffer};
use shadow_volume_wgpu::gpu_silhouette::{GpuCaster, GpuSilhouetteOptions, SilhouettePipelines, shade_all};
use shadow_volume_wgpu::passes::{
    DepthConvention, DepthDraw, DrawUniforms, GpuMesh, IndirectVolumeDraw, PassConfig, PassError, PlanVolumes,
    ShadowPasses, UploadedVolume, VolumeDraw, method_of,
};
use shadow_volume_wgpu::{Gpu, ShadowScene};

const WIDTH: u32 = 320;
const HEIGHT: u32 = 240;

/// The GPU, or `None` after a skip notice; panics under CI.
fn gpu() -> Option<Gpu> {
    match Gpu::new() {
        Ok(gpu) if gpu.stencil_copies => {
            eprintln!("adapter: {} ({:?}), features {:?}", gpu.info.name, gpu.info.backend, gpu.device.features());
            Some(gpu)
        }
        Ok(gpu) if std::env::var_os("CI").is_some() => {
            panic!("CI is set but {} cannot copy the stencil out; run `bash .ci/install-vulkan`", gpu.info.name)
        }
        Ok(gpu) => {
            eprintln!("SKIPPED: {} cannot copy the stencil out (run `bash .ci/install-vulkan`)", gpu.info.name);
            None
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

/// The stencil formats the device has.
fn formats(gpu: &Gpu) -> Vec<wgpu::TextureFormat> {
    let mut out = vec![wgpu::TextureFormat::Depth24PlusStencil8];
    if gpu.device.features().contains(wgpu::Features::DEPTH32FLOAT_STENCIL8) {
        out.push(wgpu::TextureFormat::Depth32FloatStencil8);
    } else {
        assert!(std::env::var_os("CI").is_none(), "lavapipe has Depth32FloatStencil8");
    }
    out
}

/// The passes for `view`'s depth convention (taken from its camera) and `format`.
fn passes_for(gpu: &Gpu, view: &View, format: wgpu::TextureFormat, unclipped_depth: bool) -> ShadowPasses {
    let camera = Camera::from_view(view).unwrap();
    let convention = DepthConvention::of_camera(&camera);
    let config = PassConfig { unclipped_depth, ..PassConfig::for_device(&gpu.device, format, convention) };
    let passes = ShadowPasses::new(&gpu.device, config).unwrap();
    // Only a finite far plane with clipped depth is refused (the control that shows why).
    let finite = matches!(view.kind, ProjectionKind::DepthClamp | ProjectionKind::FiniteUnclamped);
    let expected = if finite && !unclipped_depth { Err(PassError::FarPlaneClipsVolumes) } else { Ok(()) };
    assert_eq!(passes.check_camera(&camera), expected, "{:?}, unclipped {unclipped_depth}", view.kind);
    passes
}

/// An engine's frame: a depth-stencil-only render pass (depth pre-pass, volume pass), then the
/// lighting mask into an `R8Unorm` target.
fn render(gpu: &Gpu, passes: &ShadowPasses, depth: &[DepthDraw<'_>], volumes: &[VolumeDraw<'_>]) -> Output {
    render_with(gpu, passes, depth, volumes, &[])
}

/// [`render`], and GPU-built volumes drawn indirectly after `volumes`.
fn render_with(
    gpu: &Gpu,
    passes: &ShadowPasses,
    depth: &[DepthDraw<'_>],
    volumes: &[VolumeDraw<'_>],
    indirect: &[IndirectVolumeDraw<'_>],
) -> Output {
    engine_frame::render(gpu, passes, (WIDTH, HEIGHT), depth, volumes, indirect)
}

/// The CPU's frame: the same draws with the rasterizer's states for `view`.
struct CpuFrame {
    scene: Scene,
}

impl CpuFrame {
    fn new(view: &View) -> CpuFrame {
        CpuFrame {
            scene: Scene {
                width: view.width,
                height: view.height,
                clip_control: view.clip_control(),
                depth_clamp: view.kind == ProjectionKind::DepthClamp,
                clear_depth: view.clear_depth(),
                clear_stencil: 0,
                draws: Vec::new(),
            },
        }
    }

    fn depth(&mut self, view: &View, mvp: Mat4, positions: &[Vec3], indices: &[u32]) {
        let vertices: Vec<HVertex> = positions.iter().map(|p| p.extend(1.0).to_array()).collect();
        let state = at_lavapipe_precision(view.depth_state());
        self.scene.draws.push(Draw { state, tris: expand(&project(mvp, &vertices), indices) });
    }

    #[allow(clippy::too_many_arguments)] // a draw's state and its triangles
    fn volume(
        &mut self,
        view: &View,
        mvp: Mat4,
        vertices: &[HVertex],
        indices: &[u32],
        method: Method,
        mirrored: bool,
        scissor: Option<shadow_volume::scene::ScreenRect>,
    ) {
        let mut state = at_lavapipe_precision(volume_state(view, method));
        if mirrored {
            std::mem::swap(&mut state.stencil_front, &mut state.stencil_back);
        }
        state.scissor = scissor.map(Into::into);
        self.scene.draws.push(Draw { state, tris: expand(&project(mvp, vertices), indices) });
    }
}

/// One GPU frame against the CPU; its agreement and the CPU's shadowed pixels. Also checks the
/// lighting mask: lit exactly where the GPU's stencil is 0.
fn agreement(name: &str, scene: &Scene, out: &Output) -> (Agreement, usize) {
    let cpu = scene.cpu();
    let n = cpu.stencil.len();
    assert_eq!(out.stencil.len(), n, "{name}: stencil size");
    let wrong_mask = out.stencil.iter().zip(&out.mask).filter(|&(&s, &m)| (s == 0) != (m == 255)).count();
    assert_eq!(wrong_mask, 0, "{name}: the lighting mask is 1 exactly where the stencil is 0");
    let sens = if cpu.stencil == out.stencil {
        Sensitivity { tie: vec![false; n], edge: vec![false; n] }
    } else {
        Sensitivity::of(scene, &cpu)
    };
    let gpu = Buffers { stencil: out.stencil.clone(), depth: out.depth.clone().unwrap_or_else(|| vec![f32::NAN; n]) };
    let a = Agreement::of(scene.width, scene.height, &cpu, &gpu, &sens);
    eprintln!(
        "{name}: stencil identical at {:.3}% of {} px, differs at {} (ties {}, edges {}, unexplained {}), masks gross {}",
        100.0 * a.stencil_exact as f64 / a.pixels as f64,
        a.pixels,
        a.differ(),
        a.differ_tie,
        a.differ_edge,
        a.differ_unexplained,
        a.mask_gross
    );
    (a, cpu.stencil.iter().filter(|&&s| s != 0).count())
}

/// ≥ 99.9% identical, every difference a tie or an edge, no gross mask difference.
fn assert_matches(label: &str, a: &Agreement, shadowed: usize) {
    assert!(shadowed > a.pixels / 50, "{label}: the frames show shadows ({shadowed} px of {})", a.pixels);
    assert!(a.stencil_exact as f64 >= 0.999 * a.pixels as f64, "{label}: under 99.9% identical: {a:?}");
    assert_eq!(a.differ_unexplained, 0, "{label}: differences neither ties nor edges: {a:?}");
    assert_eq!(a.mask_gross, 0, "{label}: shadow masks differ away from ties and edges: {a:?}");
}

fn bunny() -> ShadowScene {
    let path = format!("{}/../fixtures/bunny.obj", env!("CARGO_MANIFEST_DIR"));
    ShadowScene::new(&weld::weld(&load_path(path).unwrap(), weld::Weld::Exact).unwrap().mesh).unwrap()
}

/// The bunny's camera for a projection kind (a finite far plane for depth clamp).
fn bunny_view(shadow: &ShadowScene, kind: ProjectionKind, far: f32) -> View {
    let bounds = shadow.caster.mesh().bounds();
    let (eye, target) = default_camera(&bounds);
    let near = bounds.size().length() * 0.025;
    View::look_at(eye, target, Vec3::Y, 0.8, near, far, kind, WIDTH, HEIGHT)
}

/// Both formats × reverse-Z and GL depth × z-pass and z-fail, the GPU layout for a point light
/// and `VolumeBuffers` for a directional one.
#[test]
fn passes_match_the_cpu_rasterizer_for_both_formats_and_depth_conventions() {
    let Some(gpu) = gpu() else { return };
    let shadow = bunny();
    let bounds = shadow.caster.mesh().bounds();
    let lights =
        [default_light(&bounds).unwrap(), shadow_volume::Light::directional(Vec3::new(0.45, -1.0, -0.3)).unwrap()];
    let scene_mesh = GpuMesh::new(&gpu.device, &shadow.positions, &shadow.indices).unwrap();
    let (mut total, mut shadowed) = (Agreement::default(), 0);
    for format in formats(&gpu) {
        for kind in [ProjectionKind::ReverseZ, ProjectionKind::GlInfinite] {
            let view = bunny_view(&shadow, kind, f32::INFINITY);
            let vp = view.view_projection();
            let passes = passes_for(&gpu, &view, format, false);
            for method in [Method::ZPass, Method::ZFail] {
                for (li, light) in lights.iter().enumerate() {
                    let caps = if method == Method::ZPass { Caps::ZPass } else { Caps::ZFail };
                    let options = VolumeOptions { caps, ..Default::default() };
                    let mut cpu = CpuFrame::new(&view);
                    cpu.depth(&view, vp, &shadow.positions, &shadow.indices);
                    // The GPU layout for the point light, CPU-extruded for the directional one.
                    let (volume, shaded, indices) = if li == 0 {
                        let mut per_light = VolumeIndexBuffer::new();
                        shadow
                            .caster
                            .build_indices(light, &options, &mut VolumeScratch::new(), &mut per_light)
                            .unwrap();
                        let volume =
                            UploadedVolume::from_gpu_layout(&gpu.device, shadow.extrusion.vertices(), &per_light)
                                .unwrap();
                        let count = (shadow.extrusion.vertices().len() + per_light.extra_vertices().len()) as u32;
                        let shaded: Vec<HVertex> = (0..count)
                            .map(|i| shadow.extrusion.shade_with_extra(i, per_light.extra_vertices(), light))
                            .collect();
                        (volume, shaded, per_light.indices().to_vec())
                    } else {
                        let mut buffers = VolumeBuffers::new();
                        shadow.caster.build(light, &options, &mut VolumeScratch::new(), &mut buffers).unwrap();
                        let volume = UploadedVolume::from_volume_buffers(&gpu.device, &buffers).unwrap();
                        (volume, buffers.vertices().to_vec(), buffers.indices().to_vec())
                    };
                    let range = volume.indices_for(method);
                    cpu.volume(
                        &view,
                        vp,
                        &shaded,
                        &indices[range.start as usize..range.end as usize],
                        method,
                        false,
                        None,
                    );
                    let draw = VolumeDraw {
                        volume: &volume,
                        indices: range,
                        method,
                        mirrored: false,
                        scissor: None,
                        model_view_projection: vp,
                        light: light.homogeneous(),
                    };
                    let depth = [DepthDraw { mesh: &scene_mesh, model_view_projection: vp }];
                    let out = render(&gpu, &passes, &depth, &[draw]);
                    let name = format!("{format:?}, {kind:?}, {method:?}, {:?}", volume.layout());
                    let (a, s) = agreement(&name, &cpu.scene, &out);
                    assert_eq!(a.mask_gross, 0, "{name}: {a:?}");
                    if out.depth.is_some() {
                        // The pre-pass's depth is the CPU's window depth ((z/w + 1)/2 for GL).
                        eprintln!("{name}: depth within 1e-6 of the CPU's at {} of {} px", a.depth_close, a.pixels);
                        assert!(a.depth_close as f64 >= 0.999 * a.pixels as f64, "{name}: depth differs: {a:?}");
                    }
                    total.add(&a);
                    shadowed += s;
                }
            }
        }
    }
    eprintln!(
        "all formats and conventions: stencil identical at {:.4}% of {} px",
        100.0 * total.stencil_exact as f64 / total.pixels as f64,
        total.pixels
    );
    assert_matches("formats × conventions", &total, shadowed);
}

/// A `.svol` entry drawn from its views, both formats.
#[test]
fn passes_draw_an_svol_entry_as_the_cpu_rasterizer_does() {
    let Some(gpu) = gpu() else { return };
    let shadow = bunny();
    let light = default_light(&shadow.caster.mesh().bounds()).unwrap();
    let mut volume = VolumeBuffers::new();
    shadow.caster.build(&light, &VolumeOptions::default(), &mut VolumeScratch::new(), &mut volume).unwrap();
    let entry = EntryToWrite {
        mesh_hash: mesh_hash(shadow.caster.mesh()),
        light,
        options: BakeOptions::default(),
        volume: &volume,
    };
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bunny.svol");
    save_svol_atomic(&path, &[entry]).unwrap();
    let file = SvolFile::open(&path).unwrap();
    let entry = file.entry(0).unwrap();
    let view = bunny_view(&shadow, ProjectionKind::ReverseZ, f32::INFINITY);
    let vp = view.view_projection();
    let scene_mesh = GpuMesh::new(&gpu.device, &shadow.positions, &shadow.indices).unwrap();
    let uploaded = UploadedVolume::from_svol_entry(&gpu.device, &entry).unwrap();
    let range = uploaded.indices_for(Method::ZFail);
    let mut cpu = CpuFrame::new(&view);
    cpu.depth(&view, vp, &shadow.positions, &shadow.indices);
    cpu.volume(
        &view,
        vp,
        entry.vertices(),
        &entry.indices()[range.start as usize..range.end as usize],
        Method::ZFail,
        false,
        None,
    );
    let (mut total, mut shadowed) = (Agreement::default(), 0);
    for format in formats(&gpu) {
        let passes = passes_for(&gpu, &view, format, false);
        let draw = VolumeDraw {
            volume: &uploaded,
            indices: range.clone(),
            method: Method::ZFail,
            mirrored: false,
            scissor: None,
            model_view_projection: vp,
            light: Vec4::ZERO,
        };
        let depth = [DepthDraw { mesh: &scene_mesh, model_view_projection: vp }];
        let out = render(&gpu, &passes, &depth, std::slice::from_ref(&draw));
        let (a, s) = agreement(&format!(".svol entry, {format:?}"), &cpu.scene, &out);
        total.add(&a);
        shadowed += s;
        // The same triangles in 40 draws (stencil counts commute): more draws than the uniforms
        // were made for, so their buffer grows within the pass, and each draw keeps its block.
        let chunk = (range.len() / 40).next_multiple_of(3) as u32;
        let chunks: Vec<VolumeDraw<'_>> = (range.start..range.end)
            .step_by(chunk as usize)
            .map(|start| VolumeDraw { indices: start..(start + chunk).min(range.end), ..draw.clone() })
            .collect();
        assert!(chunks.len() >= 40);
        assert_eq!(
            render(&gpu, &passes, &depth, &chunks).stencil,
            out.stencil,
            "{format:?}: in {} draws",
            chunks.len()
        );
    }
    assert_matches(".svol entry", &total, shadowed);
}

/// Unclipped depth (where the adapter has it) lets a finite far plane draw z-fail volumes: the
/// far cap is clamped, as the CPU's depth clamp does. Without it the far plane clips the far cap
/// and the stencil must differ.
#[test]
fn unclipped_depth_keeps_far_caps_with_a_finite_far_plane() {
    let Some(gpu) = gpu() else { return };
    let shadow = bunny();
    let bounds = shadow.caster.mesh().bounds();
    let light = default_light(&bounds).unwrap();
    // Beside the light, looking along its shadow: view rays end inside the volume, where only
    // its far cap closes it. The far plane holds the bunny and its shadow, not the far cap.
    let radius = bounds.size().length() * 0.5;
    let centre = bounds.center();
    let eye = light.homogeneous().truncate() + Vec3::new(0.5, 0.3, 0.3) * radius;
    let target = centre + Vec3::new(0.136, -0.5, -0.09) * radius;
    let view = View::look_at(
        eye,
        target,
        Vec3::Y,
        0.8,
        radius * 0.05,
        radius * 12.0,
        ProjectionKind::DepthClamp,
        WIDTH,
        HEIGHT,
    );
    let vp = view.view_projection();
    if !gpu.device.features().contains(wgpu::Features::DEPTH_CLIP_CONTROL) {
        let config = PassConfig {
            unclipped_depth: true,
            ..PassConfig::for_device(
                &gpu.device,
                wgpu::TextureFormat::Depth24PlusStencil8,
                DepthConvention::ZERO_TO_ONE,
            )
        };
        assert!(matches!(ShadowPasses::new(&gpu.device, config), Err(PassError::MissingFeature { .. })));
        assert!(std::env::var_os("CI").is_none(), "lavapipe has DEPTH_CLIP_CONTROL");
        eprintln!("SKIPPED: the adapter has no DEPTH_CLIP_CONTROL");
        return;
    }
    let mut buffers = VolumeBuffers::new();
    shadow.caster.build(&light, &VolumeOptions::zfail(), &mut VolumeScratch::new(), &mut buffers).unwrap();
    let uploaded = UploadedVolume::from_volume_buffers(&gpu.device, &buffers).unwrap();
    let scene_mesh = GpuMesh::new(&gpu.device, &shadow.positions, &shadow.indices).unwrap();
    let mut cpu = CpuFrame::new(&view);
    cpu.depth(&view, vp, &shadow.positions, &shadow.indices);
    cpu.volume(&view, vp, buffers.vertices(), buffers.indices(), Method::ZFail, false, None);
    let draw = VolumeDraw {
        volume: &uploaded,
        indices: uploaded.indices_for(Method::ZFail),
        method: Method::ZFail,
        mirrored: false,
        scissor: None,
        model_view_projection: vp,
        light: Vec4::ZERO,
    };
    let depth = [DepthDraw { mesh: &scene_mesh, model_view_projection: vp }];
    let format = *formats(&gpu).last().unwrap();
    let unclipped = passes_for(&gpu, &view, format, true);
    let out = render(&gpu, &unclipped, &depth, std::slice::from_ref(&draw));
    let (a, shadowed) = agreement("unclipped depth, finite far plane", &cpu.scene, &out);
    assert_matches("unclipped depth", &a, shadowed);
    // The control: clipped, the far cap is cut away and z-fail counts go wrong.
    let clipped = passes_for(&gpu, &view, format, false);
    let out = render(&gpu, &clipped, &depth, &[draw]);
    let (a, _) = agreement("clipped depth, finite far plane (control)", &cpu.scene, &out);
    assert!((a.stencil_exact as f64) < 0.999 * a.pixels as f64 && a.mask_gross > 0, "clipping must show: {a:?}");
}

/// Bad input is refused with typed errors before anything is drawn.
#[test]
fn bad_formats_volumes_and_draws_are_refused() {
    let Some(gpu) = gpu() else { return };
    let device = &gpu.device;
    let config = PassConfig::for_device(device, wgpu::TextureFormat::Depth32Float, DepthConvention::REVERSE_Z);
    assert_eq!(ShadowPasses::new(device, config).unwrap_err(), PassError::NoStencil(wgpu::TextureFormat::Depth32Float));
    let vertices = [[0.0, 0.0, 0.0, 1.0], [1.0, 0.0, 0.0, 1.0], [0.0, 1.0, 0.0, 1.0]];
    let ranges = shadow_volume::volume::VolumeRanges { side_indices: 3, ..Default::default() };
    let layout = shadow_volume_wgpu::passes::VolumeLayout::Extruded;
    let out_of_range = UploadedVolume::from_parts(device, layout, &vertices, &[], &[0, 1, 3], ranges).unwrap_err();
    assert_eq!(out_of_range, PassError::Volume(VolumeError::IndexOutOfRange { at: 2, index: 3, vertex_count: 3 }));
    let nan = [[f32::NAN, 0.0, 0.0, 1.0], [1.0, 0.0, 0.0, 1.0], [0.0, 1.0, 0.0, 1.0]];
    let not_finite = UploadedVolume::from_parts(device, layout, &nan, &[], &[0, 1, 2], ranges).unwrap_err();
    assert_eq!(not_finite, PassError::Volume(VolumeError::NonFiniteVertex { vertex: 0 }));
    assert!(matches!(
        GpuMesh::new(device, &[Vec3::ZERO], &[0, 0]),
        Err(PassError::Volume(VolumeError::PartialTriangle { .. }))
    ));
    let passes = ShadowPasses::new(
        device,
        PassConfig::for_device(device, wgpu::TextureFormat::Depth24PlusStencil8, DepthConvention::REVERSE_Z),
    )
    .unwrap();
    // Cameras the passes cannot draw: another depth convention, or a far plane that clips
    // volumes when depth is clipped.
    let eye = (Vec3::new(0.0, 2.0, 6.0), Vec3::ZERO);
    let camera_of = |kind, far| {
        let view = View::look_at(eye.0, eye.1, Vec3::Y, 1.0, 0.1, far, kind, 64, 48);
        Camera::from_view(&view).unwrap()
    };
    let reverse_z = camera_of(ProjectionKind::ReverseZ, f32::INFINITY);
    assert_eq!(passes.check_camera(&reverse_z), Ok(()));
    let gl = camera_of(ProjectionKind::GlInfinite, f32::INFINITY);
    assert_eq!(
        passes.check_camera(&gl),
        Err(PassError::DepthConventionMismatch { camera: DepthConvention::GL, passes: DepthConvention::REVERSE_Z })
    );
    let gl_passes = ShadowPasses::new(
        device,
        PassConfig::for_device(device, wgpu::TextureFormat::Depth24PlusStencil8, DepthConvention::GL),
    )
    .unwrap();
    assert_eq!(gl_passes.check_camera(&gl), Ok(()), "the nudged GL projection keeps infinity inside");
    let finite = camera_of(ProjectionKind::FiniteUnclamped, 50.0);
    let zero_to_one = |unclipped_depth| {
        let config = PassConfig {
            unclipped_depth,
            ..PassConfig::for_device(device, wgpu::TextureFormat::Depth24PlusStencil8, DepthConvention::ZERO_TO_ONE)
        };
        ShadowPasses::new(device, config).unwrap()
    };
    assert_eq!(zero_to_one(false).check_camera(&finite), Err(PassError::FarPlaneClipsVolumes));
    if device.features().contains(wgpu::Features::DEPTH_CLIP_CONTROL) {
        assert_eq!(zero_to_one(true).check_camera(&finite), Ok(()), "unclipped depth draws any far plane");
    }
    let volume = UploadedVolume::from_parts(device, layout, &vertices, &[], &[0, 1, 2], ranges).unwrap();
    let draw = VolumeDraw {
        volume: &volume,
        indices: 0..6,
        method: Method::ZPass,
        mirrored: false,
        scissor: None,
        model_view_projection: Mat4::IDENTITY,
        light: Vec4::ZERO,
    };
    let texture = device.create_texture(&wgpu::TextureDescriptor {
        label: None,
        size: wgpu::Extent3d { width: 4, height: 4, depth_or_array_layers: 1 },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: wgpu::TextureFormat::Depth24PlusStencil8,
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
        view_formats: &[],
        texture_binding_view_dimension: None,
    });
    let view = texture.create_view(&Default::default());
    let mut encoder = device.create_command_encoder(&Default::default());
    let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
        label: None,
        color_attachments: &[],
        depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
            view: &view,
            depth_ops: Some(passes.depth_stencil_ops().0),
            stencil_ops: Some(passes.depth_stencil_ops().1),
        }),
        timestamp_writes: None,
        occlusion_query_set: None,
        multiview_mask: None,
    });
    let mut uniforms = DrawUniforms::new(device, &passes, 1);
    let refused = passes.volume_pass(device, &gpu.queue, &mut uniforms, &mut pass, (4, 4), &[draw]);
    assert_eq!(refused, Err(PassError::DrawOutOfRange { indices: 0..6, index_count: 3 }));
    let words = device.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size: 32,
        usage: wgpu::BufferUsages::INDIRECT | wgpu::BufferUsages::INDEX | wgpu::BufferUsages::VERTEX,
        mapped_at_creation: false,
    });
    for offset in [2, 16] {
        let indirect = IndirectVolumeDraw {
            vertices: &words,
            indices: &words,
            indirect: &words,
            indirect_offset: offset,
            method: Method::ZFail,
            mirrored: false,
            scissor: None,
            model_view_projection: Mat4::IDENTITY,
            light: Vec4::ZERO,
        };
        let refused = passes.volume_pass_indirect(device, &gpu.queue, &mut uniforms, &mut pass, (4, 4), &[indirect]);
        assert_eq!(refused, Err(PassError::IndirectOutOfRange { offset, buffer_size: 32 }), "offset {offset}");
    }
    drop(pass);
    gpu.queue.submit([encoder.finish()]);
}

/// A scene of three tori under a ranged point light over a ground, one instance mirrored.
struct PlanScene {
    scene: shadow_volume::scene::Scene,
    ground: Mesh,
}

fn plan_scene() -> PlanScene {
    let mut scene = shadow_volume::scene::Scene::new();
    let torus = scene.add_caster(ShadowCaster::new(&shapes::torus(1.0, 0.35, 32, 16)));
    let tilt = Quat::from_rotation_x(0.5) * Quat::from_rotation_z(0.3);
    scene.add_instance(torus, Affine3A::from_rotation_translation(tilt, Vec3::new(-2.8, 1.1, 0.0))).unwrap();
    // Mirrored: a negative scale along x (the tilt makes its winding matter on screen).
    let mirror = Affine3A::from_scale_rotation_translation(Vec3::new(-1.0, 1.0, 1.0), tilt, Vec3::new(0.2, 1.3, 0.6));
    scene.add_instance(torus, mirror).unwrap();
    scene
        .add_instance(
            torus,
            Affine3A::from_rotation_translation(Quat::from_rotation_y(0.7) * tilt, Vec3::new(2.9, 1.2, -0.6)),
        )
        .unwrap();
    scene.add_light(SceneLight::point(Vec3::new(0.3, 2.6, 1.0)).unwrap().with_range(3.2).unwrap());
    PlanScene { scene, ground: ground_quad(Vec3::ZERO, 40.0, 0.0).unwrap() }
}

/// The plan's frame on the CPU, with each draw's scissor when `scissor` and its mirroring when
/// `mirroring` (the controls leave one out).
fn plan_cpu(ps: &PlanScene, plan: &FramePlan, view: &View, scissor: bool, mirroring: bool) -> Scene {
    let vp = view.view_projection();
    let mut cpu = CpuFrame::new(view);
    let ground_indices: Vec<u32> = ps.ground.triangles().iter().flatten().copied().collect();
    for i in 0..ps.scene.instance_count() {
        let (caster, transform) = ps.scene.instance(shadow_volume::scene::InstanceId(i as u32)).unwrap();
        let mesh = ps.scene.caster(caster).unwrap().mesh();
        let indices: Vec<u32> = mesh.triangles().iter().flatten().copied().collect();
        cpu.depth(view, vp * Mat4::from(transform), mesh.positions(), &indices);
    }
    cpu.depth(view, vp, ps.ground.positions(), &ground_indices);
    for draw in plan.draws(LightId(0)) {
        let (_, transform) = ps.scene.instance(draw.instance).unwrap();
        let (vertices, indices) = plan_volume(ps, plan, draw);
        cpu.volume(
            view,
            vp * Mat4::from(transform),
            &vertices,
            &indices,
            method_of(draw),
            mirroring && draw.mirrored,
            if scissor { draw.scissor } else { None },
        );
    }
    cpu.scene
}

/// A draw's volume as the CPU draws it (object space): in the GPU layout, the caster's `2N`
/// vertices and the extra far vertices extruded as the vertex shader does, with the
/// object-space light.
fn plan_volume(ps: &PlanScene, plan: &FramePlan, draw: &DrawPlan) -> (Vec<HVertex>, Vec<u32>) {
    if plan.layout() == Layout::Gpu {
        let per_light = plan.volume_indices(draw);
        let light = ps.scene.object_space_light(draw.instance, draw.light).unwrap();
        let extrude =
            |v: &HVertex| if v[3] == 1.0 { *v } else { light.extrude(Vec3::new(v[0], v[1], v[2])).to_array() };
        let vertices =
            plan.caster_vertices(draw.caster).iter().chain(per_light.extra_vertices()).map(extrude).collect();
        (vertices, per_light.indices()[draw.indices.clone()].to_vec())
    } else {
        let volume = plan.volume(draw);
        (volume.vertices().to_vec(), volume.indices()[draw.indices.clone()].to_vec())
    }
}

/// A `FramePlan` drawn as it is (each draw's method, mirroring, scissor and volume) equals the
/// CPU rasterizer drawing the same plan; drawn without the scissors or without mirroring, it
/// does not.
#[test]
fn a_frame_plan_with_mirrored_and_scissored_draws_matches_the_cpu_rasterizer() {
    let Some(gpu) = gpu() else { return };
    let ps = plan_scene();
    let formats = formats(&gpu);
    // Some runs draw every instance z-fail (caps included); both of the plan's layouts.
    let every_zfail = Savings { choose_method: false, ..Savings::ALL };
    let (d32, d24) = (*formats.last().unwrap(), formats[0]);
    let runs = [
        (ProjectionKind::ReverseZ, d32, Savings::ALL, Layout::Cpu),
        (ProjectionKind::GlInfinite, d24, every_zfail, Layout::Cpu),
        (ProjectionKind::ReverseZ, d24, every_zfail, Layout::Gpu),
        (ProjectionKind::GlInfinite, d32, Savings::ALL, Layout::Gpu),
    ];
    for (kind, format, savings, layout) in runs {
        let view = View::look_at(
            Vec3::new(0.5, 9.0, 11.0),
            Vec3::new(0.0, 0.0, 0.5),
            Vec3::Y,
            0.9,
            0.1,
            f32::INFINITY,
            kind,
            WIDTH,
            HEIGHT,
        );
        let camera = Camera::from_view(&view).unwrap();
        let mut plan = FramePlan::with_layout(layout);
        ps.scene.plan(&camera, savings, &mut plan).unwrap();
        let draws = plan.draws(LightId(0));
        assert_eq!(draws.len(), 3, "every torus is in the light's reach");
        for d in draws {
            eprintln!(
                "{kind:?}: draw {:?} {:?}, mirrored {}, scissor {:?}",
                d.instance, d.method, d.mirrored, d.scissor
            );
        }
        assert!(draws.iter().any(|d| d.mirrored), "one draw is mirrored");
        if savings == every_zfail {
            assert!(draws.iter().all(|d| d.method == Caps::ZFail), "{kind:?}: every draw z-fail");
        }
        assert!(draws.iter().all(|d| d.scissor.is_some()), "the ranged light scissors every draw");
        let vp = view.view_projection();
        let passes = passes_for(&gpu, &view, format, false);
        let mut volumes = PlanVolumes::new();
        volumes.upload(&gpu.device, &ps.scene, &plan, LightId(0), vp).unwrap();
        let meshes: Vec<(GpuMesh, Mat4)> = (0..ps.scene.instance_count())
            .map(|i| {
                let (caster, transform) = ps.scene.instance(shadow_volume::scene::InstanceId(i as u32)).unwrap();
                let mesh = ps.scene.caster(caster).unwrap().mesh();
                let indices: Vec<u32> = mesh.triangles().iter().flatten().copied().collect();
                (GpuMesh::new(&gpu.device, mesh.positions(), &indices).unwrap(), vp * Mat4::from(transform))
            })
            .chain(std::iter::once({
                let indices: Vec<u32> = ps.ground.triangles().iter().flatten().copied().collect();
                (GpuMesh::new(&gpu.device, ps.ground.positions(), &indices).unwrap(), vp)
            }))
            .collect();
        let depth: Vec<DepthDraw<'_>> =
            meshes.iter().map(|(mesh, mvp)| DepthDraw { mesh, model_view_projection: *mvp }).collect();
        let cpu = plan_cpu(&ps, &plan, &view, true, true);
        let label = format!("frame plan, {kind:?}, {format:?}, {layout:?} layout");
        // One buffer per draw, and in the GPU layout one per caster (all three share one).
        assert_eq!(volumes.uploads(), 3 + usize::from(layout == Layout::Gpu), "{label}: first frame uploads");
        let out = render(&gpu, &passes, &depth, &volumes.draws());
        let (a, shadowed) = agreement(&label, &cpu, &out);
        assert!(shadowed > a.pixels / 100, "{label}: shadows are drawn ({shadowed})");
        assert!(a.stencil_exact as f64 >= 0.999 * a.pixels as f64, "{label}: under 99.9% identical: {a:?}");
        assert_eq!((a.differ_unexplained, a.mask_gross), (0, 0), "{label}: {a:?}");
        // A warm frame where nothing moved uploads nothing and draws the same.
        ps.scene.plan(&camera, savings, &mut plan).unwrap();
        volumes.upload(&gpu.device, &ps.scene, &plan, LightId(0), vp).unwrap();
        assert_eq!(volumes.uploads(), 0, "{label}: a warm frame uploads nothing");
        assert_eq!(render(&gpu, &passes, &depth, &volumes.draws()).stencil, out.stencil, "{label}: warm frame");

        // The scene exercises both: the CPU's own frame changes without either.
        let cpu_stencil = cpu.cpu().stencil;
        for (what, other) in [
            ("scissor", plan_cpu(&ps, &plan, &view, false, true)),
            ("mirroring", plan_cpu(&ps, &plan, &view, true, false)),
        ] {
            let changed = other.cpu().stencil.iter().zip(&cpu_stencil).filter(|(x, y)| x != y).count();
            eprintln!("{label}: without {what}, the CPU's stencil changes at {changed} px");
            assert!(changed > a.pixels / 200, "{label}: the plan's {what} matters to this scene ({changed} px)");
        }
        // Controls: the GPU drawing the plan without each must differ from the plan's frame.
        let unscissored: Vec<VolumeDraw<'_>> =
            volumes.draws().into_iter().map(|d| VolumeDraw { scissor: None, ..d }).collect();
        let unmirrored: Vec<VolumeDraw<'_>> =
            volumes.draws().into_iter().map(|d| VolumeDraw { mirrored: false, ..d }).collect();
        for (what, draws) in [("scissor", unscissored), ("mirroring", unmirrored)] {
            let out = render(&gpu, &passes, &depth, &draws);
            let (a, _) = agreement(&format!("{label}, control without {what}"), &cpu, &out);
            assert!(
                (a.stencil_exact as f64) < 0.999 * a.pixels as f64,
                "{label}: ignoring the {what} must show: {a:?}"
            );
        }
    }
}

/// The GPU layout with a light's extra far vertices (a light just under a bar's bottom face
/// sees the face's long edges span more than 120°, so their edges at infinity are split):
/// drawn after the 2N shared vertices and extruded by the same shader.
#[test]
fn gpu_layout_with_extra_far_vertices_matches_the_cpu_rasterizer() {
    let Some(gpu) = gpu() else { return };
    let shadow = ShadowScene::new(&shapes::cuboid(Vec3::ZERO, Vec3::new(4.0, 1.0, 1.0))).unwrap();
    let bounds = shadow.caster.mesh().bounds();
    let (eye, target) = default_camera(&bounds);
    let view = View::look_at(eye, target, Vec3::Y, 0.9, 0.05, f32::INFINITY, ProjectionKind::ReverseZ, WIDTH, HEIGHT);
    let vp = view.view_projection();
    let passes = passes_for(&gpu, &view, *formats(&gpu).last().unwrap(), false);
    let scene_mesh = GpuMesh::new(&gpu.device, &shadow.positions, &shadow.indices).unwrap();
    let (mut total, mut shadowed, mut extra) = (Agreement::default(), 0, 0);
    // Between the bar and the ground (1e-3 of the bar's size below it).
    for light in [Vec3::new(2.0, -0.002, 0.5), Vec3::new(1.2, -0.002, 0.3)] {
        let light = shadow_volume::Light::point(light).unwrap();
        for method in [Method::ZPass, Method::ZFail] {
            let caps = if method == Method::ZPass { Caps::ZPass } else { Caps::ZFail };
            let mut per_light = VolumeIndexBuffer::new();
            let options = VolumeOptions { caps, ..Default::default() };
            shadow.caster.build_indices(&light, &options, &mut VolumeScratch::new(), &mut per_light).unwrap();
            extra += per_light.extra_vertices().len();
            let volume = UploadedVolume::from_gpu_layout(&gpu.device, shadow.extrusion.vertices(), &per_light).unwrap();
            let count = (shadow.extrusion.vertices().len() + per_light.extra_vertices().len()) as u32;
            let shaded: Vec<HVertex> =
                (0..count).map(|i| shadow.extrusion.shade_with_extra(i, per_light.extra_vertices(), &light)).collect();
            let range = volume.indices_for(method);
            let mut cpu = CpuFrame::new(&view);
            cpu.depth(&view, vp, &shadow.positions, &shadow.indices);
            cpu.volume(
                &view,
                vp,
                &shaded,
                &per_light.indices()[range.start as usize..range.end as usize],
                method,
                false,
                None,
            );
            let draw = VolumeDraw {
                volume: &volume,
                indices: range,
                method,
                mirrored: false,
                scissor: None,
                model_view_projection: vp,
                light: light.homogeneous(),
            };
            let out = render(&gpu, &passes, &[DepthDraw { mesh: &scene_mesh, model_view_projection: vp }], &[draw]);
            let name = format!(
                "bar, light {:?}, {method:?}, {} extra far vertices",
                light.homogeneous(),
                per_light.extra_vertices().len()
            );
            let (a, s) = agreement(&name, &cpu.scene, &out);
            total.add(&a);
            shadowed += s;
        }
    }
    assert!(extra > 0, "some light splits edges at infinity");
    assert_matches("bar, extra far vertices", &total, shadowed);
}

/// A volume built on the GPU (`gpu_silhouette`) drawn by the passes indirectly, its index
/// count never read: the stencil equals the CPU rasterizer's drawing the indices read back,
/// for both formats and methods, mirrored and scissored too (a mirrored draw of an unmirrored
/// volume negates every count, so its mask is the same and its stencil not).
#[test]
fn gpu_built_volumes_drawn_indirectly_match_the_cpu_rasterizer() {
    let Some(gpu) = gpu() else { return };
    let shadow = bunny();
    let bounds = shadow.caster.mesh().bounds();
    let light = default_light(&bounds).unwrap();
    let view = bunny_view(&shadow, ProjectionKind::ReverseZ, f32::INFINITY);
    let vp = view.view_projection();
    let pipelines = SilhouettePipelines::new(&gpu).unwrap();
    let caster = GpuCaster::new(&gpu, &shadow.caster).unwrap();
    let output = pipelines.output(&gpu, &caster, caster.max_indices().min(u64::from(u32::MAX)) as u32).unwrap();
    let scene_mesh = GpuMesh::new(&gpu.device, &shadow.positions, &shadow.indices).unwrap();
    let depth = [DepthDraw { mesh: &scene_mesh, model_view_projection: vp }];
    let shaded = shade_all(&shadow.extrusion, &light);
    let (mut total, mut shadowed) = (Agreement::default(), 0);
    for format in formats(&gpu) {
        let passes = passes_for(&gpu, &view, format, false);
        for method in [Method::ZPass, Method::ZFail] {
            pipelines.run(&gpu, &caster, &output, &light, &GpuSilhouetteOptions::for_method(method)).unwrap();
            let indices = output.read_back(&gpu).unwrap().indices;
            assert!(!indices.is_empty());
            let draw = IndirectVolumeDraw::from_gpu_silhouette(&caster, &output, method, vp, light.homogeneous());
            let left_half = shadow_volume::scene::ScreenRect { x: 0, y: 0, width: WIDTH / 2, height: HEIGHT };
            for (mirrored, scissor) in [(false, None), (true, Some(left_half))] {
                let mut cpu = CpuFrame::new(&view);
                cpu.depth(&view, vp, &shadow.positions, &shadow.indices);
                cpu.volume(&view, vp, &shaded, &indices, method, mirrored, scissor);
                let draw = IndirectVolumeDraw { mirrored, scissor, ..draw.clone() };
                let out = render_with(&gpu, &passes, &depth, &[], &[draw]);
                let name = format!("GPU-built, {format:?}, {method:?}, mirrored {mirrored}, scissor {scissor:?}");
                let (a, s) = agreement(&name, &cpu.scene, &out);
                total.add(&a);
                shadowed += s;
            }
        }
    }
    assert_matches("GPU-built volumes, indirect", &total, shadowed);
}

/// Volumes of three lights built in one batch (`gpu_silhouette_batch`) and drawn indirectly at
/// their slots' offsets leave the same stencil as the same lights built one per output, pixel
/// for pixel (the triangles are the same; stencil arithmetic does not depend on their order).
#[test]
fn batched_gpu_volumes_drawn_at_their_slots_equal_one_output_per_light() {
    use shadow_volume::Light;
    use shadow_volume_wgpu::gpu_silhouette_batch::BatchPipelines;
    let Some(gpu) = gpu() else { return };
    let shadow = bunny();
    let bounds = shadow.caster.mesh().bounds();
    let view = bunny_view(&shadow, ProjectionKind::ReverseZ, f32::INFINITY);
    let vp = view.view_projection();
    let (centre, size) = (bounds.center(), bounds.size().max_element());
    let lights = [
        default_light(&bounds).unwrap(),
        Light::directional(Vec3::new(0.3, -1.0, 0.2)).unwrap(),
        Light::point(centre + Vec3::new(-1.5, 2.0, 1.0) * size).unwrap(),
    ];
    let single = SilhouettePipelines::new(&gpu).unwrap();
    let batch = BatchPipelines::new(&gpu).unwrap();
    let caster = GpuCaster::new(&gpu, &shadow.caster).unwrap();
    let capacity = caster.max_indices().min(u64::from(u32::MAX)) as u32;
    let batched = batch.output(&gpu, &caster, &[capacity; 3]).unwrap();
    let outputs: Vec<_> = (0..3).map(|_| single.output(&gpu, &caster, capacity).unwrap()).collect();
    let scene_mesh = GpuMesh::new(&gpu.device, &shadow.positions, &shadow.indices).unwrap();
    let depth = [DepthDraw { mesh: &scene_mesh, model_view_projection: vp }];
    let passes = passes_for(&gpu, &view, formats(&gpu)[0], false);
    for method in [Method::ZPass, Method::ZFail] {
        let options = GpuSilhouetteOptions::for_method(method);
        batch.run(&gpu, &caster, &batched, &lights, &options).unwrap();
        for (slot, light) in lights.iter().enumerate() {
            single.run(&gpu, &caster, &outputs[slot], light, &options).unwrap();
            let one = render_with(
                &gpu,
                &passes,
                &depth,
                &[],
                &[IndirectVolumeDraw::from_gpu_silhouette(&caster, &outputs[slot], method, vp, light.homogeneous())],
            );
            let from_batch = render_with(
                &gpu,
                &passes,
                &depth,
                &[],
                &[batched.indirect_draw(&caster, slot, method, vp, light.homogeneous())],
            );
            let shadowed = one.stencil.iter().filter(|&&s| s != 0).count();
            assert!(shadowed > 0, "{method:?}, light {slot}: an empty shadow proves nothing");
            assert!(one.stencil == from_batch.stencil, "{method:?}, light {slot}: the batched slot's stencil differs");
            eprintln!("{method:?}, light {slot}: {shadowed} shadowed pixels, batched slot identical");
        }
    }
}
