//! A skinned caster drawn by the wgpu renderer (issue 18): a cylinder whose upper half bends
//! about an elbow, at 0°, 45° and 90°. The GPU gets the rest pose's 2N vertices, their joints and
//! weights (`pose::gpu`) and the frame's joint matrices, and skins the caster (in depth and in
//! the volume) in its vertex shader; the
//! indices come from CPU facing on CPU-skinned positions (`Skin::apply`, `DeformingCaster::refit`,
//! `ShadowCaster::build_indices`). The CPU rasterizer draws the same indices over the CPU-skinned
//! caster's extrusion vertices. Their stencils must agree on ≥ 99.9% of pixels, for z-pass and
//! z-fail, with every difference a depth tie or a pixel centre at an edge (the classification of
//! `tests/gl_reference.rs`, shared through `tests/opengl/common.rs`, as in `stencil.rs`).
//!
//! The same cylinder with its weights split over two influence sets (JOINTS_0 / WEIGHTS_0 and
//! JOINTS_1 / WEIGHTS_1) must agree as well, and must not once the second set is left out.
//!
//! Without an adapter the tests print a notice and pass on a developer's machine, but FAIL under
//! CI (`CI` set): run `bash .ci/install-vulkan` first.

#[path = "../../tests/opengl/common.rs"]
mod common;
#[path = "shared/cpu_scene.rs"]
mod cpu_scene;
#[path = "shared/skinned_cylinder.rs"]
mod skinned_cylinder;

use common::Agreement;
use cpu_scene::cpu_scene;
use glam::Vec3;
use shadow_volume::Light;
use shadow_volume::caster::{DeformingCaster, VolumeOptions, VolumeScratch};
use shadow_volume::mesh::{Mesh, weld::Weld};
use shadow_volume::pose::gpu::{GpuInfluences, write_base_extrusion_vertices};
use shadow_volume::pose::{JointMatrices, Skin};
use shadow_volume::verify::compare::{Method, View};
use shadow_volume::verify::run::ground_quad;
use shadow_volume::volume::{Caps, ExtrusionVertices, HVertex, VolumeIndexBuffer};
use shadow_volume_wgpu::{Gpu, Renderer, SkinnedCaster, SkinnedPipelines, SkinnedVolume, reverse_z_view};
use skinned_cylinder::{agreement, bent, cylinder, skin_of, skin_of_two_sets};

const WIDTH: u32 = 320;
const HEIGHT: u32 = 240;
const POSES_DEGREES: [f32; 3] = [0.0, 45.0, 90.0];

/// The GPU and its pipelines, or `None` after a skip notice; panics under CI.
fn gpu() -> Option<(Gpu, Renderer, SkinnedPipelines)> {
    let found = Gpu::new().and_then(|gpu| {
        let renderer = Renderer::new(&gpu);
        let skinned = SkinnedPipelines::new(&gpu, &renderer)?;
        Ok((renderer, skinned, gpu))
    });
    match found {
        Ok((renderer, skinned, gpu)) => {
            eprintln!("adapter: {} ({:?}), depth {:?}", gpu.info.name, gpu.info.backend, gpu.depth_format);
            Some((gpu, renderer, skinned))
        }
        Err(why) if std::env::var_os("CI").is_some() => {
            panic!("CI is set but wgpu finds no adapter for skinned volumes; run `bash .ci/install-vulkan`.\n{why}")
        }
        Err(why) => {
            eprintln!("SKIPPED: no wgpu adapter for skinned volumes (run `bash .ci/install-vulkan` as root): {why}");
            None
        }
    }
}

struct Skinned {
    rest: Mesh,
    skin: Skin,
    caster: DeformingCaster,
    ground: Mesh,
    /// Uploaded once: the rest pose's 2N vertices and their joints and weights.
    base: Vec<HVertex>,
    influences: Vec<GpuInfluences>,
}

impl Skinned {
    fn new(skin_of: fn(&Mesh) -> Skin) -> Skinned {
        let rest = cylinder(9, 24);
        let skin = skin_of(&rest);
        let caster = DeformingCaster::new(&rest, Weld::Exact).unwrap();
        assert!(caster.caster().is_closed());
        let ground = ground_quad(Vec3::new(0.0, 0.0, 0.0), 60.0, -0.05).unwrap();
        let (mut base, mut influences) = (Vec::new(), Vec::new());
        write_base_extrusion_vertices(&caster, rest.positions(), &mut base).unwrap();
        skin.write_gpu_influences(&caster, &mut influences).unwrap();
        Skinned { rest, skin, caster, ground, base, influences }
    }
}

fn cases() -> Vec<(&'static str, Light, View)> {
    let view = |eye: Vec3, target: Vec3, fov: f32| reverse_z_view(eye, target, fov, 0.1, WIDTH, HEIGHT);
    vec![
        (
            "point light",
            Light::point(Vec3::new(1.3, 3.2, 1.0)).unwrap(),
            view(Vec3::new(1.0, 2.6, 3.0), Vec3::new(-0.9, 0.2, -0.6), 0.8),
        ),
        (
            "directional light",
            Light::directional(Vec3::new(0.9, -0.8, -0.35)).unwrap(),
            view(Vec3::new(-1.0, 2.8, 3.0), Vec3::new(1.0, 0.2, -0.6), 0.85),
        ),
        // Just off the side of the cylinder's foot: the silhouette edges next to the light span
        // more than 120° seen from it, so some edges at infinity are split, and their extra far
        // vertices are drawn unskinned.
        (
            "near point light",
            Light::point(Vec3::new(0.4015, 0.375, -0.0529)).unwrap(),
            view(Vec3::new(1.8, 2.4, 2.6), Vec3::new(-0.6, 0.2, -0.3), 0.8),
        ),
    ]
}

/// What the GPU is given of the skin's influences.
#[derive(Clone, Copy, PartialEq)]
enum Given {
    /// Every set, as `Skin::write_gpu_influences` writes them.
    AllSets,
    /// All-zero weights: the GPU draws the rest pose (the check that the comparison sees a
    /// skinning error).
    Unskinned,
    /// The first set only, as a draw that ignores the others would skin.
    FirstSet,
}

/// Every pose, light and method: the GPU-skinned volume against the CPU rasterizer, which skins
/// with every set of `skin_of`'s skin. Each frame's name, agreement, CPU shadowed pixels and
/// extra far vertices.
fn run(
    gpu: &Gpu,
    renderer: &Renderer,
    pipelines: &SkinnedPipelines,
    skin_of: fn(&Mesh) -> Skin,
    given: Given,
) -> Vec<(String, Agreement, usize, usize)> {
    let mut skinned = Skinned::new(skin_of);
    let (mut matrices, mut gpu_matrices, mut posed) = (JointMatrices::new(), Vec::new(), Vec::new());
    let unskinned = vec![GpuInfluences::POSED; skinned.influences.len()];
    let influences = match given {
        Given::AllSets => &skinned.influences[..],
        Given::Unskinned => &unskinned[..],
        Given::FirstSet => &skinned.influences[..skinned.base.len()],
    };
    let ground_indices: Vec<u32> = skinned.ground.triangles().iter().flatten().copied().collect();
    let mut out = Vec::new();
    for degrees in POSES_DEGREES {
        skinned.skin.update_joint_matrices(&bent(degrees), &mut matrices).unwrap();
        matrices.write_gpu(&mut gpu_matrices);
        skinned.skin.apply(&matrices, skinned.rest.positions(), &mut posed).unwrap();
        skinned.caster.refit(&posed).unwrap();
        let caster = skinned.caster.caster();
        let scene_mesh = Mesh::merge(&[caster.mesh().clone(), skinned.ground.clone()]).unwrap();
        let scene_indices: Vec<u32> = scene_mesh.triangles().iter().flatten().copied().collect();
        let cpu_vertices = ExtrusionVertices::new(caster.mesh());
        let caster_triangles: Vec<u32> = caster.mesh().triangles().iter().flatten().copied().collect();
        for (name, light, view) in cases() {
            for method in [Method::ZPass, Method::ZFail] {
                let caps = if method == Method::ZPass { Caps::ZPass } else { Caps::ZFail };
                let mut volume = VolumeIndexBuffer::new();
                let options = VolumeOptions { caps, ..Default::default() };
                caster.build_indices(&light, &options, &mut VolumeScratch::new(), &mut volume).unwrap();
                let range = if method == Method::ZPass { volume.ranges().zpass() } else { volume.ranges().zfail() };
                let indices = &volume.indices()[range];
                // The GPU: the ground, and the caster skinned by the shader.
                let scene = shadow_volume_wgpu::Scene {
                    positions: skinned.ground.positions(),
                    indices: &ground_indices,
                    view_projection: view.view_projection(),
                    light,
                };
                let drawn_caster = SkinnedCaster {
                    vertices: &skinned.base,
                    influences,
                    joint_matrices: &gpu_matrices,
                    triangles: &caster_triangles,
                };
                let drawn = SkinnedVolume { extra_vertices: volume.extra_vertices(), indices };
                let frame = renderer
                    .render_skinned(gpu, pipelines, WIDTH, HEIGHT, &scene, drawn_caster, drawn, method)
                    .unwrap();
                let count = (cpu_vertices.vertices().len() + volume.extra_vertices().len()) as u32;
                let shaded: Vec<HVertex> =
                    (0..count).map(|i| cpu_vertices.shade_with_extra(i, volume.extra_vertices(), &light)).collect();
                let cpu = cpu_scene(scene_mesh.positions(), &scene_indices, &view, &shaded, indices, method);
                let (a, shadowed) = agreement(&cpu, &frame);
                out.push((format!("{degrees}°, {name}, {method:?}"), a, shadowed, volume.extra_vertices().len()));
            }
        }
    }
    out
}

#[test]
fn gpu_skinned_stencil_matches_the_cpu_rasterizer_at_three_poses() {
    let Some((gpu, renderer, pipelines)) = gpu() else { return };
    assert_agrees("skinned cylinder", run(&gpu, &renderer, &pipelines, skin_of, Given::AllSets));
}

/// Two influence sets: the vertex shader sums both, as `Skin::apply` does.
#[test]
fn two_influence_sets_are_skinned_as_the_cpu_skins_them() {
    let Some((gpu, renderer, pipelines)) = gpu() else { return };
    let skinned = Skinned::new(skin_of_two_sets);
    assert_eq!(skinned.influences.len(), 2 * skinned.base.len(), "two sets of 2N influences");
    let frames = run(&gpu, &renderer, &pipelines, skin_of_two_sets, Given::AllSets);
    assert_agrees("skinned cylinder, two influence sets", frames);
}

/// The comparison sees the second set: drawn with the first set only, every frame disagrees
/// (the elbow's share of the weights is missing, at rest too).
#[test]
fn leaving_out_the_second_influence_set_disagrees() {
    let Some((gpu, renderer, pipelines)) = gpu() else { return };
    for (name, a, _, _) in run(&gpu, &renderer, &pipelines, skin_of_two_sets, Given::FirstSet) {
        let identical = a.stencil_exact as f64 / a.pixels as f64;
        eprintln!("first set only, {name}: stencil identical at {:.3}%", 100.0 * identical);
        assert!(
            identical < 0.999 && a.mask_gross > 0,
            "{name}: a volume skinned with one of two sets must differ: {a:?}"
        );
    }
}

/// Every frame at least 99.9% identical to the CPU, every difference a depth tie or an edge.
fn assert_agrees(label: &str, frames: Vec<(String, Agreement, usize, usize)>) {
    let (mut total, mut shadowed_total, mut extra_total) = (Agreement::default(), 0, 0);
    for (name, a, shadowed, extra) in frames {
        eprintln!(
            "{name}: stencil identical at {:.3}% of {} px ({shadowed} shadowed on the CPU, {extra} extra far vertices); differs at {} \
             (depth ties {}, edges {}, unexplained {}), masks gross {}",
            100.0 * a.stencil_exact as f64 / a.pixels as f64,
            a.pixels,
            a.differ(),
            a.differ_tie,
            a.differ_edge,
            a.differ_unexplained,
            a.mask_gross
        );
        assert!(shadowed > a.pixels / 40, "{name}: the frame shows a shadow ({shadowed} px)");
        assert!(a.stencil_exact as f64 >= 0.999 * a.pixels as f64, "{name}: under 99.9% identical: {a:?}");
        assert_eq!(a.mask_gross, 0, "{name}: shadow masks differ away from ties and edges: {a:?}");
        total.add(&a);
        shadowed_total += shadowed;
        extra_total += extra;
    }
    assert!(extra_total > 0, "the near light splits edges at infinity, so extra far vertices are drawn");
    eprintln!(
        "{label}, 3 poses × 3 lights × z-pass/z-fail: stencil identical at {:.4}% of {} px \
         ({shadowed_total} shadowed), differs at {} (depth ties {}, edges {}, unexplained {})",
        100.0 * total.stencil_exact as f64 / total.pixels as f64,
        total.pixels,
        total.differ(),
        total.differ_tie,
        total.differ_edge,
        total.differ_unexplained
    );
    assert_eq!(total.differ_unexplained, 0, "differences neither ties nor edges: {total:?}");
}

/// The comparison sees skinning: the same volumes drawn over the unskinned rest pose (all
/// weights 0, passed through) disagree with the CPU at the bent poses.
#[test]
fn an_unskinned_volume_disagrees_once_the_elbow_bends() {
    let Some((gpu, renderer, pipelines)) = gpu() else { return };
    for (name, a, _, _) in run(&gpu, &renderer, &pipelines, skin_of, Given::Unskinned) {
        let identical = a.stencil_exact as f64 / a.pixels as f64;
        eprintln!("unskinned, {name}: stencil identical at {:.3}%", 100.0 * identical);
        if name.starts_with("0°") {
            assert!(identical >= 0.999, "{name}: the rest pose needs no skinning: {a:?}");
        } else {
            assert!(identical < 0.999 && a.mask_gross > 0, "{name}: a bent pose drawn unskinned must differ: {a:?}");
        }
    }
}

/// Influences that are not whole sets (one and a half, say), or that name a joint without a
/// matrix, are refused, not drawn misread.
#[test]
fn influences_not_in_whole_sets_or_without_joint_matrices_are_refused() {
    let Some((gpu, renderer, pipelines)) = gpu() else { return };
    let skinned = Skinned::new(skin_of);
    let half = skinned.base.len() / 2;
    let one_and_a_half: Vec<GpuInfluences> =
        skinned.influences.iter().chain(&skinned.influences[..half]).copied().collect();
    let (_, light, view) = cases().swap_remove(0);
    let scene = shadow_volume_wgpu::Scene {
        positions: skinned.ground.positions(),
        indices: &[0, 1, 2],
        view_projection: view.view_projection(),
        light,
    };
    let volume = SkinnedVolume { extra_vertices: &[], indices: &[] };
    let one_joint = [Default::default()];
    for (influences, joint_matrices, expected) in [
        (&one_and_a_half[..], &one_joint[..], "whole influence sets"),
        (&skinned.influences[..], &[][..], "but there are 0 joint matrices"),
        (&skinned.influences[..], &one_joint[..], "joint 1, but there are 1 joint matrices"),
    ] {
        let caster = SkinnedCaster { vertices: &skinned.base, influences, joint_matrices, triangles: &[] };
        let refused = renderer.render_skinned(&gpu, &pipelines, WIDTH, HEIGHT, &scene, caster, volume, Method::ZFail);
        let why = refused.expect_err(expected).to_string();
        assert!(why.contains(expected), "{why}");
    }
}
