//! Skinned casters in GPU silhouettes (issue 19): the cylinder of `skinned.rs`, its upper half
//! bent about an elbow at 0°, 45° and 90°, skinned in a compute pass
//! (`SkinningPipelines::encode`), its face planes recomputed there in f32, then the GPU
//! silhouette of each light over the skinned buffers. Checked against the CPU path on
//! CPU-skinned positions (`Skin::apply`, `DeformingCaster::refit`, `ShadowCaster::classify` and
//! `build_indices`): the skinned positions, each facing bit (every disagreement at the band's
//! edge, counted), the volume's closure, and the stencil against the CPU rasterizer (≥ 99.9%).
//! In a batch of lights, and in a caster set beside a rigid caster (refreshed after each
//! frame's skinning), every slot equals its single run.
//!
//! Without an adapter the tests print a notice and pass on a developer's machine, but FAIL under
//! CI (`CI` set): run `bash .ci/install-vulkan` first.

#[path = "../../tests/opengl/common.rs"]
mod common;
#[path = "shared/cpu_scene.rs"]
mod cpu_scene;
#[path = "shared/gpu_triangles.rs"]
mod gpu_triangles;
#[path = "shared/skinned_cylinder.rs"]
mod skinned_cylinder;

use common::Agreement;
use cpu_scene::cpu_scene;
use glam::{DVec3, Vec3};
use gpu_triangles::position_triangles;
use shadow_volume::Light;
use shadow_volume::caster::{DeformingCaster, VolumeOptions, VolumeScratch};
use shadow_volume::facing::{FaceSet, Facing, IN_PLANE_BAND};
use shadow_volume::mesh::{Mesh, weld::Weld};
use shadow_volume::pose::gpu::GpuJointMatrix;
use shadow_volume::pose::{JointMatrices, Skin};
use shadow_volume::verify::compare::{Method, View};
use shadow_volume::verify::run::ground_quad;
use shadow_volume::volume::{Caps, ExtrusionVertices, HVertex, VolumeIndexBuffer};
use shadow_volume_wgpu::gpu_silhouette::{
    GpuCaster, GpuSilhouetteError, GpuSilhouetteOptions, GpuSilhouetteReadback, SilhouettePipelines, shade_all,
    unmatched_edges,
};
use shadow_volume_wgpu::gpu_silhouette_batch::BatchPipelines;
use shadow_volume_wgpu::gpu_silhouette_set::{GpuCasterSet, SetSlot, SlotRun};
use shadow_volume_wgpu::skinned_silhouette::{
    FrameSkinning, SetSkinning, SkinnedGpuCaster, SkinnedSilhouetteError, SkinningPipelines,
};
use shadow_volume_wgpu::{Gpu, Renderer, reverse_z_view};
use skinned_cylinder::{agreement, bent, cylinder, skin_of};

const WIDTH: u32 = 320;
const HEIGHT: u32 = 240;
const POSES_DEGREES: [f32; 3] = [0.0, 45.0, 90.0];
const CAPACITY: u32 = 1 << 16;
const U: f64 = f32::EPSILON as f64 / 2.0;

struct Setup {
    gpu: Gpu,
    renderer: Renderer,
    silhouettes: SilhouettePipelines,
    batch: BatchPipelines,
    skinning: SkinningPipelines,
}

/// The GPU and its pipelines, or `None` after a skip notice; panics under CI.
fn setup() -> Option<Setup> {
    match Gpu::new() {
        Ok(gpu) => {
            eprintln!("adapter: {} ({:?}), depth {:?}", gpu.info.name, gpu.info.backend, gpu.depth_format);
            let renderer = Renderer::new(&gpu);
            let silhouettes = SilhouettePipelines::new(&gpu).unwrap();
            let skinning = SkinningPipelines::new(&gpu).unwrap();
            let batch = BatchPipelines::new(&gpu).unwrap();
            Some(Setup { gpu, renderer, silhouettes, batch, skinning })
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
    ]
}

/// The crate's rule for face `t` over `positions` in f64: `(D, β·S)`, and the bound the module
/// docs give for the GPU's f32 evaluation of `D` (sixteen units of rounding on
/// `|n|·(|L.xyz| + |L.w|·|a|)`, in 1-norms, plus eight on the band).
fn facing_terms(positions: &[DVec3], t: [u32; 3], light: &Light) -> (f64, f64, f64) {
    let [a, b, c] = t.map(|i| positions[i as usize]);
    let n = (b - a).cross(c - a);
    let l = light.homogeneous().as_dvec4();
    let q = l.truncate();
    let value = n.dot(q - a * l.w);
    let (ab, ac, bc) = ((b - a).length(), (c - a).length(), (c - b).length());
    let products = [ab * ac, ab * bc, ac * bc];
    let scale = (0..3).map(|k| (q - [a, b, c][k] * l.w).length() * products[k]).fold(0.0, f64::max);
    let band = IN_PLANE_BAND * scale;
    let rounding = 16.0
        * U
        * (b - a).abs().element_sum()
        * (c - a).abs().element_sum()
        * (q.abs().element_sum() + l.w.abs() * a.abs().element_sum())
        + 8.0 * U * band;
    (value, band, rounding)
}

fn rule(value: f64, band: f64) -> Facing {
    if value > band {
        Facing::Lit
    } else if value < -band {
        Facing::Back
    } else {
        Facing::InPlane
    }
}

struct Posed {
    /// The GPU's skinned 2N vertices, read back.
    gpu_vertices: Vec<HVertex>,
    /// The CPU-posed caster's mesh (caster order).
    cpu_mesh: Mesh,
}

impl Posed {
    /// The caster posed by the GPU: its first N skinned vertices, with the caster's triangles.
    fn gpu_mesh(&self) -> Mesh {
        let n = self.cpu_mesh.positions().len();
        let positions = self.gpu_vertices[..n].iter().map(|v| Vec3::from_slice(&v[..3])).collect();
        Mesh::new(positions, self.cpu_mesh.triangles().to_vec()).unwrap()
    }
}

struct Skinned {
    rest: Mesh,
    skin: Skin,
    caster: DeformingCaster,
    on_gpu: SkinnedGpuCaster,
    ground: Mesh,
}

impl Skinned {
    fn new(setup: &Setup) -> Skinned {
        let rest = cylinder(9, 24);
        let skin = skin_of(&rest);
        let caster = DeformingCaster::new(&rest, Weld::Exact).unwrap();
        assert!(caster.caster().is_closed());
        let on_gpu = SkinnedGpuCaster::new(&setup.gpu, &setup.skinning, &caster, rest.positions(), &skin).unwrap();
        let ground = ground_quad(Vec3::ZERO, 60.0, -0.05).unwrap();
        Skinned { rest, skin, caster, on_gpu, ground }
    }

    /// Poses the caster at `degrees` on the CPU and on the GPU.
    fn pose(&mut self, setup: &Setup, degrees: f32) -> Posed {
        let joint_rows = self.pose_cpu(degrees);
        setup.skinning.run(&setup.gpu, &self.on_gpu, &joint_rows).unwrap();
        let gpu_vertices = self.on_gpu.read_vertices(&setup.gpu).unwrap();
        Posed { gpu_vertices, cpu_mesh: self.caster.caster().mesh().clone() }
    }

    /// Poses the CPU caster at `degrees` (`Skin::apply`, `refit`); the pose's joint rows for the GPU.
    fn pose_cpu(&mut self, degrees: f32) -> Vec<GpuJointMatrix> {
        let (joint_rows, matrices) = joint_rows(&self.skin, degrees);
        let mut posed = Vec::new();
        self.skin.apply(&matrices, self.rest.positions(), &mut posed).unwrap();
        self.caster.refit(&posed).unwrap();
        joint_rows
    }
}

/// The joint matrices of the elbow bent by `degrees`, as rows for the GPU and for `Skin::apply`.
fn joint_rows(skin: &Skin, degrees: f32) -> (Vec<GpuJointMatrix>, JointMatrices) {
    let (mut matrices, mut rows) = (JointMatrices::new(), Vec::new());
    skin.update_joint_matrices(&bent(degrees), &mut matrices).unwrap();
    matrices.write_gpu(&mut rows);
    (rows, matrices)
}

/// The skinned positions agree with `Skin::apply` to f32 rounding, both copies alike, and they
/// do move with the elbow (the check sees the skinning).
#[test]
fn the_compute_pass_skins_as_skin_apply_does() {
    let Some(setup) = setup() else { return };
    let mut skinned = Skinned::new(&setup);
    for degrees in POSES_DEGREES {
        let posed = skinned.pose(&setup, degrees);
        let cpu = posed.cpu_mesh.positions();
        let n = cpu.len();
        assert_eq!(posed.gpu_vertices.len(), 2 * n);
        let mut drift = 0.0f32;
        for (k, p) in cpu.iter().enumerate() {
            let [near, far] = [posed.gpu_vertices[k], posed.gpu_vertices[n + k]];
            assert_eq!((near[3], far[3]), (1.0, 0.0), "vertex {k}: w");
            assert_eq!(near[..3], far[..3], "vertex {k}: both copies hold the same bits");
            let g = Vec3::from_slice(&near[..3]);
            // Σ of four weighted rows, then a dot with (p, 1): a dozen roundings on terms of
            // size |p|₁ + 1 (the rows are a rotation and a translation of 1).
            let bound = 16.0 * f32::EPSILON * (p.abs().element_sum() + 1.0);
            assert!((g - *p).abs().max_element() <= bound, "{degrees}°, vertex {k}: GPU {g} vs CPU {p}");
            drift = drift.max((g - *p).abs().max_element());
        }
        eprintln!("{degrees}°: GPU-skinned positions within {drift:e} of Skin::apply");
        if degrees > 0.0 {
            // The top's centre swings about the elbow towards −x: 0.7 at 45°, 1 at 90°.
            let rest_left = skinned.rest.positions().iter().map(|p| p.x).fold(f32::MAX, f32::min);
            let gpu_left = posed.gpu_vertices[..n].iter().map(|v| v[0]).fold(f32::MAX, f32::min);
            assert!(rest_left - gpu_left > 0.2, "{degrees}°: the bent top swings out ({gpu_left} vs {rest_left})");
        }
    }
}

/// One light's GPU facing bits against the rule in f64 on the GPU's own positions and against
/// `classify` on the CPU-skinned ones, each disagreement checked at the band's edge; how many
/// differ from each.
fn check_bits(label: &str, skinned: &Skinned, posed: &Posed, light: &Light, facing: &[Facing]) -> (usize, usize) {
    let n = posed.cpu_mesh.positions().len();
    let gpu_positions: Vec<DVec3> =
        posed.gpu_vertices[..n].iter().map(|v| Vec3::from_slice(&v[..3]).as_dvec3()).collect();
    let cpu_positions: Vec<DVec3> = posed.cpu_mesh.positions().iter().map(|p| p.as_dvec3()).collect();
    // The positions themselves differ only by the skinning's rounding (as
    // `the_compute_pass_skins_as_skin_apply_does` bounds it), so that `moved` below is rounding.
    for (g, c) in gpu_positions.iter().zip(&cpu_positions) {
        let bound = 16.0 * f64::from(f32::EPSILON) * (c.abs().element_sum() + 1.0);
        assert!((*g - *c).abs().max_element() <= bound, "{label}: GPU-skinned {g} vs CPU-skinned {c}");
    }
    let (mut differ_own, mut differ_cpu) = (0, 0);
    let mut cpu = FaceSet::new();
    skinned.caster.caster().classify(light, &mut cpu);
    for (f, t) in posed.cpu_mesh.triangles().iter().enumerate() {
        let bit = facing[f];
        let (value, band, rounding) = facing_terms(&gpu_positions, *t, light);
        if bit != rule(value, band) {
            differ_own += 1;
            assert!(
                (value.abs() - band).abs() <= rounding,
                "{label}: face {f} is {bit:?} on the GPU, {:e} off the band's edge on its own positions (bound {rounding:e})",
                (value.abs() - band).abs()
            );
        }
        if bit != cpu.facing(f as u32) {
            differ_cpu += 1;
            let (cpu_value, cpu_band, _) = facing_terms(&cpu_positions, *t, light);
            let moved = (cpu_value - value).abs() + (cpu_band - band).abs();
            assert!(
                (cpu_value.abs() - cpu_band).abs() <= rounding + moved,
                "{label}: face {f} is {bit:?} on the GPU and {:?} on the CPU, {:e} off the band's edge \
                     (f32 bound {rounding:e}, moved by the skinning's rounding {moved:e})",
                cpu.facing(f as u32),
                (cpu_value.abs() - cpu_band).abs()
            );
        }
    }
    (differ_own, differ_cpu)
}

/// Per pose and light: the GPU's facing bits against the rule in f64 on the GPU's own positions
/// (disagreements only within the f32 evaluation bound of the band's edge) and against
/// `classify` on the CPU-skinned positions (disagreements only where the rounding of the
/// positions and of the evaluation together reach the band's edge), counted; the z-fail volume
/// closed whatever the bits.
#[test]
fn gpu_skinned_facing_differs_from_classify_only_at_the_band_edge_and_the_volume_is_closed() {
    let Some(setup) = setup() else { return };
    let mut skinned = Skinned::new(&setup);
    let (mut faces, mut differ_own, mut differ_cpu) = (0, 0, 0);
    for degrees in POSES_DEGREES {
        let posed = skinned.pose(&setup, degrees);
        let gpu_mesh = posed.gpu_mesh();
        let extrusion = ExtrusionVertices::new(&gpu_mesh);
        for (name, light, _) in cases() {
            for method in [Method::ZPass, Method::ZFail] {
                let output = setup.silhouettes.output(&setup.gpu, skinned.on_gpu.caster(), CAPACITY).unwrap();
                let options = GpuSilhouetteOptions::for_method(method);
                setup.silhouettes.run(&setup.gpu, skinned.on_gpu.caster(), &output, &light, &options).unwrap();
                let readback = output.read_back(&setup.gpu).unwrap();
                assert!(!readback.status.overflowed);
                let label = format!("{degrees}°, {name}, {method:?}");
                if method == Method::ZFail {
                    assert_eq!(unmatched_edges(&extrusion, &[], &light, &readback.indices), 0, "{label}: closed");
                    assert!(
                        unmatched_edges(&extrusion, &[], &light, &readback.indices[3..]) > 0,
                        "the check sees a gap"
                    );
                    continue;
                }
                let (own, cpu) = check_bits(&label, &skinned, &posed, &light, &readback.facing);
                (differ_own, differ_cpu) = (differ_own + own, differ_cpu + cpu);
                faces += readback.facing.len();
            }
        }
    }
    eprintln!(
        "skinned cylinder, 3 poses × 2 lights: {differ_own} of {faces} GPU facing bits differ from the rule on the GPU's \
         positions, {differ_cpu} from classify on the CPU-skinned positions, every one at the band's edge"
    );
}

/// Lights placed so that one face of the bent cylinder has its facing value at the band's edge,
/// `|D| ≈ β·S` on the CPU-skinned positions (within ±25%, in 9 steps; a point light over the
/// face and a directional light grazing it): the CPU's answers there change between lit and
/// in-plane, and every bit on which the GPU differs is within rounding of the band's edge.
#[test]
fn gpu_skinned_facing_near_the_band_edge_differs_only_there() {
    let Some(setup) = setup() else { return };
    let mut skinned = Skinned::new(&setup);
    let (mut lights_run, mut differ_own, mut differ_cpu, mut cpu_in_plane, mut cpu_clear) = (0, 0, 0, 0, 0);
    for degrees in [45.0, 90.0] {
        let posed = skinned.pose(&setup, degrees);
        let output = setup.silhouettes.output(&setup.gpu, skinned.on_gpu.caster(), CAPACITY).unwrap();
        let mesh = posed.cpu_mesh.clone();
        let faces = mesh.triangles().len();
        for f in (0..faces).step_by(faces / 6 + 1) {
            let corners = mesh.triangles()[f].map(|i| mesh.positions()[i as usize].as_dvec3());
            let [a, b, c] = corners;
            let n = (b - a).cross(c - a);
            let unit = n.normalize();
            let centroid = (a + b + c) / 3.0;
            let (ab, ac, bc) = ((b - a).length(), (c - a).length(), (c - b).length());
            let products = [ab * ac, ab * bc, ac * bc];
            // A point light at height t over the centroid: D = |n|·t, S ≈ max |centroid − v|·p(v).
            let reach = (0..3).map(|k| (centroid - corners[k]).length() * products[k]).fold(0.0, f64::max);
            let t0 = IN_PLANE_BAND * reach / n.length();
            // A directional light along the face's first edge, tilted by s: D = |n|·s, S = |l|·max p.
            let along = (b - a).normalize();
            let s0 = IN_PLANE_BAND * products.iter().fold(0.0f64, |m, &k| m.max(k)) / n.length();
            for step in (-16..=16).step_by(4) {
                let factor = 1.0 + f64::from(step) / 64.0;
                let point = Light::point((centroid + unit * t0 * factor).as_vec3()).unwrap();
                let directional = Light::directional((-(along + unit * s0 * factor)).as_vec3()).unwrap();
                for light in [point, directional] {
                    let options = GpuSilhouetteOptions::default();
                    setup.silhouettes.run(&setup.gpu, skinned.on_gpu.caster(), &output, &light, &options).unwrap();
                    let readback = output.read_back(&setup.gpu).unwrap();
                    let mut cpu = FaceSet::new();
                    skinned.caster.caster().classify(&light, &mut cpu);
                    match cpu.facing(f as u32) {
                        Facing::InPlane => cpu_in_plane += 1,
                        _ => cpu_clear += 1,
                    }
                    let label = format!("{degrees}°, face {f}, {light:?}");
                    let (own, cpu) = check_bits(&label, &skinned, &posed, &light, &readback.facing);
                    (differ_own, differ_cpu) = (differ_own + own, differ_cpu + cpu);
                    lights_run += 1;
                }
            }
        }
    }
    eprintln!(
        "{lights_run} lights at a skinned face's band edge: the CPU says in-plane {cpu_in_plane} times, lit or back {cpu_clear}; \
         {differ_own} GPU facing bits differ from the rule on the GPU's positions, {differ_cpu} from classify on the \
         CPU-skinned positions, each within rounding of the band's edge"
    );
    assert!(cpu_in_plane > lights_run / 8 && cpu_clear > lights_run / 8, "the lights straddle the band's edge");
}

/// Every pose, light and method: the stencil of the GPU-skinned GPU silhouette, drawn with the
/// caster from the same skinned buffer, against the CPU rasterizer drawing the CPU path on
/// CPU-skinned positions: ≥ 99.9% identical, every difference a depth tie or an edge.
#[test]
fn gpu_skinned_silhouette_stencil_matches_the_cpu_rasterizer_at_three_poses() {
    let Some(setup) = setup() else { return };
    let mut skinned = Skinned::new(&setup);
    let (mut total, mut shadowed_total) = (Agreement::default(), 0);
    for degrees in POSES_DEGREES {
        let posed = skinned.pose(&setup, degrees);
        let caster = skinned.caster.caster();
        let cpu_scene_mesh = Mesh::merge(&[posed.cpu_mesh.clone(), skinned.ground.clone()]).unwrap();
        let scene_indices: Vec<u32> = cpu_scene_mesh.triangles().iter().flatten().copied().collect();
        // The GPU draws the caster from its skinned buffer's first N vertices (an engine binds
        // the buffer itself; here they are read back into the scene).
        let gpu_caster = posed.gpu_mesh();
        let gpu_scene_mesh = Mesh::merge(&[gpu_caster, skinned.ground.clone()]).unwrap();
        let cpu_vertices = ExtrusionVertices::new(caster.mesh());
        for (name, light, view) in cases() {
            for method in [Method::ZPass, Method::ZFail] {
                let caps = if method == Method::ZPass { Caps::ZPass } else { Caps::ZFail };
                let mut volume = VolumeIndexBuffer::new();
                let options = VolumeOptions { caps, ..Default::default() };
                caster.build_indices(&light, &options, &mut VolumeScratch::new(), &mut volume).unwrap();
                let range = if method == Method::ZPass { volume.ranges().zpass() } else { volume.ranges().zfail() };
                let indices = &volume.indices()[range];
                let count = (cpu_vertices.vertices().len() + volume.extra_vertices().len()) as u32;
                let shaded: Vec<HVertex> =
                    (0..count).map(|i| cpu_vertices.shade_with_extra(i, volume.extra_vertices(), &light)).collect();
                let cpu = cpu_scene(cpu_scene_mesh.positions(), &scene_indices, &view, &shaded, indices, method);

                let output = setup.silhouettes.output(&setup.gpu, skinned.on_gpu.caster(), CAPACITY).unwrap();
                let gpu_options = GpuSilhouetteOptions::for_method(method);
                setup.silhouettes.run(&setup.gpu, skinned.on_gpu.caster(), &output, &light, &gpu_options).unwrap();
                let scene = shadow_volume_wgpu::Scene {
                    positions: gpu_scene_mesh.positions(),
                    indices: &scene_indices,
                    view_projection: view.view_projection(),
                    light,
                };
                let frame = setup
                    .renderer
                    .render_gpu_silhouette(&setup.gpu, WIDTH, HEIGHT, &scene, skinned.on_gpu.caster(), &output, method)
                    .unwrap();
                let (a, shadowed) = agreement(&cpu, &frame);
                let label = format!("{degrees}°, {name}, {method:?}");
                eprintln!(
                    "{label}: stencil identical at {:.3}% of {} px ({shadowed} shadowed on the CPU); differs at {} \
                     (depth ties {}, edges {}, unexplained {}), masks gross {}",
                    100.0 * a.stencil_exact as f64 / a.pixels as f64,
                    a.pixels,
                    a.differ(),
                    a.differ_tie,
                    a.differ_edge,
                    a.differ_unexplained,
                    a.mask_gross
                );
                assert!(shadowed > a.pixels / 40, "{label}: the frame shows a shadow ({shadowed} px)");
                assert!(a.stencil_exact as f64 >= 0.999 * a.pixels as f64, "{label}: under 99.9% identical: {a:?}");
                assert_eq!(a.mask_gross, 0, "{label}: shadow masks differ away from ties and edges: {a:?}");
                total.add(&a);
                shadowed_total += shadowed;
            }
        }
    }
    eprintln!(
        "GPU-skinned GPU silhouettes, 3 poses × 2 lights × z-pass/z-fail: stencil identical at {:.4}% of {} px \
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

/// Joint matrices that are not one per joint are refused with a typed error, not read past.
#[test]
fn joint_matrices_not_one_per_joint_are_refused() {
    let Some(setup) = setup() else { return };
    let skinned = Skinned::new(&setup);
    let one = [GpuJointMatrix::default()];
    match setup.skinning.run(&setup.gpu, &skinned.on_gpu, &one) {
        Err(SkinnedSilhouetteError::JointCount { expected: 2, got: 1 }) => {}
        other => panic!("one matrix for two joints: {other:?}"),
    }
}

/// The triangles as a sorted list (workgroups append in no fixed order), shifted down by `offset`.
fn triangles_from(indices: &[u32], offset: u32) -> Vec<[u32; 3]> {
    let mut list: Vec<[u32; 3]> = indices.chunks_exact(3).map(|t| [t[0], t[1], t[2]].map(|i| i - offset)).collect();
    list.sort_unstable();
    list
}

/// `got` (a batch or set slot, its indices `offset` into the set's vertices) equals `expected`
/// (a single run): status, facing, multiplicities and triangles.
fn assert_same_slot(name: &str, got: &GpuSilhouetteReadback, offset: u32, expected: &GpuSilhouetteReadback) {
    // A real comparison: the single run fitted and drew something.
    expected.status.check().unwrap();
    assert!(!expected.indices.is_empty(), "{name}: an empty single run");
    assert_eq!(got.status, expected.status, "{name}");
    assert_eq!(got.facing, expected.facing, "{name}");
    assert_eq!(got.multiplicities, expected.multiplicities, "{name}");
    assert_eq!(triangles_from(&got.indices, offset), triangles_from(&expected.indices, 0), "{name}");
}

/// The rigid unit cube, and a set of it (caster 0) beside the skinned caster (caster 1).
fn cube_and_set(gpu: &Gpu, skinned: &Skinned) -> (GpuCaster, GpuCasterSet) {
    let rigid =
        GpuCaster::new(gpu, &shadow_volume::ShadowCaster::new(&shadow_volume::mesh::shapes::unit_cube())).unwrap();
    let set = GpuCasterSet::new(gpu, &[&rigid, skinned.on_gpu.caster()]).unwrap();
    (rigid, set)
}

/// The lights of the batch and set tests (the cases' and one more), and the set's slots and
/// runs: the rigid cube under the first light, then the skinned caster under each.
fn set_runs(options: GpuSilhouetteOptions) -> (Vec<Light>, Vec<SetSlot>, Vec<SlotRun>) {
    let mut lights: Vec<Light> = cases().into_iter().map(|(_, light, _)| light).collect();
    lights.push(Light::point(Vec3::new(-3.0, 4.0, -2.0)).unwrap());
    let slots: Vec<SetSlot> = std::iter::once(0)
        .chain(lights.iter().map(|_| 1))
        .map(|caster| SetSlot { caster, capacity: CAPACITY })
        .collect();
    let runs: Vec<SlotRun> =
        std::iter::once(&lights[0]).chain(&lights).map(|&light| SlotRun { light, options }).collect();
    (lights, slots, runs)
}

/// Records with `record` into a fresh encoder and submits it, without validation errors.
fn submit(gpu: &Gpu, record: &dyn Fn(&mut wgpu::CommandEncoder)) {
    let scope = gpu.device.push_error_scope(wgpu::ErrorFilter::Validation);
    let mut encoder = gpu.device.create_command_encoder(&Default::default());
    record(&mut encoder);
    gpu.queue.submit([encoder.finish()]);
    assert!(pollster::block_on(scope.pop()).is_none(), "wgpu validation");
}

/// At each pose: the skinned caster's lights in one batch, and the skinned caster beside a rigid
/// one in a caster set (refreshed in the frame's encoder after the skinning pass), slot for
/// slot equal to single runs over the skinned caster.
#[test]
fn a_skinned_caster_in_a_batch_and_in_a_caster_set_equals_its_single_runs() {
    let Some(setup) = setup() else { return };
    let gpu = &setup.gpu;
    let skinned = Skinned::new(&setup);
    let (rigid, set) = cube_and_set(gpu, &skinned);
    let options = GpuSilhouetteOptions::for_method(Method::ZFail);
    let (lights, slots, runs) = set_runs(options);
    let batch = setup.batch.output(gpu, skinned.on_gpu.caster(), &vec![CAPACITY; lights.len()]).unwrap();
    let in_set = setup.batch.set_output(gpu, &set, &slots).unwrap();
    let single = setup.silhouettes.output(gpu, skinned.on_gpu.caster(), CAPACITY).unwrap();
    let offset = set.vertex_offset(1).unwrap();
    for degrees in POSES_DEGREES {
        // One frame: skin, refresh the set's copy, every silhouette.
        let (joint_rows, _) = joint_rows(&skinned.skin, degrees);
        submit(gpu, &|encoder| {
            setup.skinning.encode(gpu, encoder, &skinned.on_gpu, &joint_rows).unwrap();
            set.refresh(encoder, 1, skinned.on_gpu.caster()).unwrap();
            setup.batch.encode(gpu, encoder, skinned.on_gpu.caster(), &batch, &lights, &options).unwrap();
            setup.batch.encode_set(gpu, encoder, &set, &in_set, &runs).unwrap();
        });
        let cube = setup.silhouettes.output(gpu, &rigid, CAPACITY).unwrap();
        setup.silhouettes.run(gpu, &rigid, &cube, &lights[0], &options).unwrap();
        assert_same_slot(
            &format!("{degrees}°, rigid cube"),
            &in_set.read_back(gpu, 0).unwrap(),
            0,
            &cube.read_back(gpu).unwrap(),
        );
        for (k, light) in lights.iter().enumerate() {
            setup.silhouettes.run(gpu, skinned.on_gpu.caster(), &single, light, &options).unwrap();
            let expected = single.read_back(gpu).unwrap();
            let name = format!("{degrees}°, light {k}");
            assert_same_slot(&format!("{name}, batch"), &batch.read_back(gpu, k).unwrap(), 0, &expected);
            assert_same_slot(&format!("{name}, set"), &in_set.read_back(gpu, k + 1).unwrap(), offset, &expected);
            eprintln!(
                "{name}: {} indices, the batch's and the set's slots equal the single run",
                expected.indices.len()
            );
        }
    }
}

/// Poses for the one-pass path; each differs from the one before, and from `STALE_DEGREES`.
const ONE_PASS_POSES_DEGREES: [f32; 4] = [0.0, 30.0, 60.0, 90.0];
/// A pose the caster's buffers (and the set's part) are put in before each one-pass frame: a
/// silhouette dispatch that ran before its frame's skinning would see this pose, not the frame's.
const STALE_DEGREES: f32 = -60.0;

/// At four poses: the skinning recorded in the silhouettes' own compute pass
/// (`encode_with_silhouette`, `encode_with_batch`, and `encode_with_set` skinning straight into
/// the set's part) equals the two-pass path (its own skinning pass, then the silhouettes; for
/// the set, `refresh` between) slot for slot: status, facing, multiplicities, triangles. Each
/// one-pass frame starts from a stale pose, so a skinning recorded after the silhouette
/// dispatches would differ. The one-pass volume against the CPU on CPU-skinned positions:
/// facing bits differ only at the band's edge, the volume is closed, and where every bit agrees
/// (and no far edge is split) it is the CPU's volume triangle for triangle.
#[test]
fn skinning_in_the_silhouettes_compute_pass_equals_the_two_pass_path_and_the_cpu() {
    let Some(setup) = setup() else { return };
    let gpu = &setup.gpu;
    let mut skinned = Skinned::new(&setup);
    let (_, set) = cube_and_set(gpu, &skinned);
    let member = skinned.on_gpu.set_member(gpu, &setup.skinning, &set, 1).unwrap();
    let offset = set.vertex_offset(1).unwrap();
    let options = GpuSilhouetteOptions::for_method(Method::ZFail);
    let (lights, slots, runs) = set_runs(options);
    let batch_output = || setup.batch.output(gpu, skinned.on_gpu.caster(), &vec![CAPACITY; lights.len()]).unwrap();
    let (batch_two, batch_one) = (batch_output(), batch_output());
    let (set_two, set_one) =
        (setup.batch.set_output(gpu, &set, &slots).unwrap(), setup.batch.set_output(gpu, &set, &slots).unwrap());
    let single = setup.silhouettes.output(gpu, skinned.on_gpu.caster(), CAPACITY).unwrap();
    let (stale, _) = joint_rows(&skinned.skin, STALE_DEGREES);
    let make_stale = |on_gpu: &SkinnedGpuCaster| {
        submit(gpu, &|encoder| {
            setup.skinning.encode(gpu, encoder, on_gpu, &stale).unwrap();
            set.refresh(encoder, 1, on_gpu.caster()).unwrap();
        })
    };
    let (mut slots_compared, mut equal_to_cpu, mut differ_cpu, mut faces) = (0, 0, 0, 0);
    for degrees in ONE_PASS_POSES_DEGREES {
        let rows = skinned.pose_cpu(degrees);
        // The two-pass path: its own skinning pass, then every silhouette.
        submit(gpu, &|encoder| {
            setup.skinning.encode(gpu, encoder, &skinned.on_gpu, &rows).unwrap();
            set.refresh(encoder, 1, skinned.on_gpu.caster()).unwrap();
            setup.batch.encode(gpu, encoder, skinned.on_gpu.caster(), &batch_two, &lights, &options).unwrap();
            setup.batch.encode_set(gpu, encoder, &set, &set_two, &runs).unwrap();
        });
        let two_pass_vertices = skinned.on_gpu.read_vertices(gpu).unwrap();
        let mut two_pass_singles = Vec::new();
        for light in &lights {
            setup.silhouettes.run(gpu, skinned.on_gpu.caster(), &single, light, &options).unwrap();
            two_pass_singles.push(single.read_back(gpu).unwrap());
        }
        let skinning = FrameSkinning { caster: &skinned.on_gpu, joint_matrices: &rows };
        // One pass per frame, each from the stale pose.
        make_stale(&skinned.on_gpu);
        submit(gpu, &|encoder| {
            let (batch, lights) = (&setup.batch, &lights);
            setup.skinning.encode_with_batch(gpu, encoder, skinning, batch, &batch_one, lights, &options).unwrap();
        });
        make_stale(&skinned.on_gpu);
        submit(gpu, &|encoder| {
            let members = [SetSkinning { member: &member, joint_matrices: &rows }];
            setup.skinning.encode_with_set(gpu, encoder, &members, &setup.batch, &set, &set_one, &runs).unwrap();
        });
        for (k, light) in lights.iter().enumerate() {
            let name = format!("{degrees}°, light {k}");
            let expected = &two_pass_singles[k];
            assert_same_slot(&format!("{name}, batch"), &batch_one.read_back(gpu, k).unwrap(), 0, expected);
            assert_same_slot(&format!("{name}, two-pass batch"), &batch_two.read_back(gpu, k).unwrap(), 0, expected);
            let set_slot = set_one.read_back(gpu, k + 1).unwrap();
            assert_same_slot(&format!("{name}, set"), &set_slot, offset, expected);
            assert_same_slot(
                &format!("{name}, two-pass set"),
                &set_two.read_back(gpu, k + 1).unwrap(),
                offset,
                expected,
            );
            make_stale(&skinned.on_gpu);
            submit(gpu, &|encoder| {
                let silhouettes = &setup.silhouettes;
                setup
                    .skinning
                    .encode_with_silhouette(gpu, encoder, skinning, silhouettes, &single, light, &options)
                    .unwrap();
            });
            let one_pass = single.read_back(gpu).unwrap();
            assert_same_slot(&format!("{name}, single"), &one_pass, 0, expected);
            slots_compared += 5;

            // Against the CPU on CPU-skinned positions.
            let gpu_vertices = skinned.on_gpu.read_vertices(gpu).unwrap();
            assert_eq!(gpu_vertices, two_pass_vertices, "{name}: the one-pass skinning's vertices");
            let posed = Posed { gpu_vertices, cpu_mesh: skinned.caster.caster().mesh().clone() };
            let (_, cpu_differ) = check_bits(&name, &skinned, &posed, light, &one_pass.facing);
            let gpu_mesh = posed.gpu_mesh();
            let extrusion = ExtrusionVertices::new(&gpu_mesh);
            assert_eq!(unmatched_edges(&extrusion, &[], light, &one_pass.indices), 0, "{name}: closed");
            let mut volume = VolumeIndexBuffer::new();
            let cpu_options = VolumeOptions { caps: Caps::ZFail, ..Default::default() };
            skinned.caster.caster().build_indices(light, &cpu_options, &mut VolumeScratch::new(), &mut volume).unwrap();
            if cpu_differ == 0 && volume.extra_vertices().is_empty() {
                let shaded = shade_all(&extrusion, light);
                let cpu_indices = &volume.indices()[volume.ranges().zfail()];
                assert_eq!(
                    position_triangles(&shaded, &one_pass.indices),
                    position_triangles(&shaded, cpu_indices),
                    "{name}: the one-pass volume is the CPU's"
                );
                equal_to_cpu += 1;
            }
            differ_cpu += cpu_differ;
            faces += one_pass.facing.len();
        }
    }
    eprintln!(
        "skinning in the silhouettes' compute pass, 4 poses × {} lights: {slots_compared} single, batch and set slots \
         equal to the two-pass path; {equal_to_cpu} volumes equal to the CPU's triangle for triangle; {differ_cpu} of \
         {faces} facing bits differ from classify, each at the band's edge",
        lights.len()
    );
    assert!(equal_to_cpu > 0, "some volume is compared with the CPU's");
}

/// The one-pass entry points refuse, with typed errors and before anything is encoded: joint
/// matrices not one per joint, a set member used with another set, and a member made for a
/// set's caster that is not this one.
#[test]
fn one_pass_skinning_refuses_wrong_joints_foreign_sets_and_mismatched_members() {
    let Some(setup) = setup() else { return };
    let gpu = &setup.gpu;
    let skinned = Skinned::new(&setup);
    let (_, set) = cube_and_set(gpu, &skinned);
    let other_set = GpuCasterSet::new(gpu, &[skinned.on_gpu.caster()]).unwrap();
    let light = cases()[0].1;
    let options = GpuSilhouetteOptions::for_method(Method::ZFail);
    let single = setup.silhouettes.output(gpu, skinned.on_gpu.caster(), CAPACITY).unwrap();
    let one = [GpuJointMatrix::default()];
    let wrong = FrameSkinning { caster: &skinned.on_gpu, joint_matrices: &one };
    let mut encoder = gpu.device.create_command_encoder(&Default::default());
    match setup.skinning.encode_with_silhouette(gpu, &mut encoder, wrong, &setup.silhouettes, &single, &light, &options)
    {
        Err(SkinnedSilhouetteError::JointCount { expected: 2, got: 1 }) => {}
        other => panic!("one matrix for two joints, single: {other:?}"),
    }
    let batch = setup.batch.output(gpu, skinned.on_gpu.caster(), &[CAPACITY]).unwrap();
    match setup.skinning.encode_with_batch(gpu, &mut encoder, wrong, &setup.batch, &batch, &[light], &options) {
        Err(SkinnedSilhouetteError::JointCount { expected: 2, got: 1 }) => {}
        other => panic!("one matrix for two joints, batch: {other:?}"),
    }
    // Caster 0 of the set is the cube, not this caster; caster 2 does not exist.
    match skinned.on_gpu.set_member(gpu, &setup.skinning, &set, 0) {
        Err(SkinnedSilhouetteError::Silhouette(GpuSilhouetteError::MismatchedCaster { caster: 0 })) => {}
        other => panic!("a member for the cube's part: {other:?}"),
    }
    match skinned.on_gpu.set_member(gpu, &setup.skinning, &set, 2) {
        Err(SkinnedSilhouetteError::Silhouette(GpuSilhouetteError::NoSuchCaster { caster: 2, casters: 2 })) => {}
        other => panic!("a member past the set: {other:?}"),
    }
    let (rows, _) = joint_rows(&skinned.skin, 30.0);
    let foreign = skinned.on_gpu.set_member(gpu, &setup.skinning, &other_set, 0).unwrap();
    let output = setup.batch.set_output(gpu, &set, &[SetSlot { caster: 1, capacity: CAPACITY }]).unwrap();
    let runs = [SlotRun { light, options }];
    let members = [SetSkinning { member: &foreign, joint_matrices: &rows }];
    match setup.skinning.encode_with_set(gpu, &mut encoder, &members, &setup.batch, &set, &output, &runs) {
        Err(SkinnedSilhouetteError::Silhouette(GpuSilhouetteError::ForeignOutput)) => {}
        other => panic!("a member of another set: {other:?}"),
    }
    let member = skinned.on_gpu.set_member(gpu, &setup.skinning, &set, 1).unwrap();
    let members = [SetSkinning { member: &member, joint_matrices: &one }];
    match setup.skinning.encode_with_set(gpu, &mut encoder, &members, &setup.batch, &set, &output, &runs) {
        Err(SkinnedSilhouetteError::JointCount { expected: 2, got: 1 }) => {}
        other => panic!("one matrix for two joints, set: {other:?}"),
    }
    // Nothing was encoded by the refusals: the encoder finishes and submits cleanly, and the
    // right call still works afterwards.
    let members = [SetSkinning { member: &member, joint_matrices: &rows }];
    setup.skinning.encode_with_set(gpu, &mut encoder, &members, &setup.batch, &set, &output, &runs).unwrap();
    let scope = gpu.device.push_error_scope(wgpu::ErrorFilter::Validation);
    gpu.queue.submit([encoder.finish()]);
    assert!(pollster::block_on(scope.pop()).is_none());
    output.read_status(gpu, 0).unwrap().check().unwrap();
}
