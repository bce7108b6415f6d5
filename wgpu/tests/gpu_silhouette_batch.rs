//! Batched GPU silhouettes (issue 19, "many lights × casters in one dispatch"): K lights of one
//! caster in one dispatch per pass, each light's volume in its own slot of one buffer, must equal
//! one single-light run per light: the same status (count needed, count drawn, flags) and the
//! same triangles (as a multiset: workgroups append in no fixed order), for 1, 3 and 8 lights
//! mixing point and directional, z-pass and z-fail, closed and two-sided open casters. A slot
//! too small for its volume is flagged and draws nothing, and leaves the other slots intact.
//!
//! Several casters in one dispatch: a `GpuCasterSet` of three casters and slots naming (caster,
//! light, method). Each slot must equal its own single run (status, facing, multiplicities, and
//! the triangle multiset shifted by its caster's vertex offset); a slot too small is flagged
//! without touching its neighbours; drawing every slot through
//! `ShadowPasses::volume_pass_indirect` gives the stencil of separate runs drawn separately; bad
//! caster and slot indices, empty and oversized sets and batches, and outputs of another set are
//! refused with typed errors.
//!
//! Without an adapter the tests print a notice and pass on a developer's machine, but FAIL
//! under CI (`CI` set): run `bash .ci/install-vulkan` first.

#[path = "shared/engine_frame.rs"]
mod engine_frame;

use glam::{Mat4, Vec3};
use shadow_volume::caster::{Casting, ShadowCaster};
use shadow_volume::mesh::shapes;
use shadow_volume::scene::Camera;
use shadow_volume::verify::compare::{Method, ProjectionKind, View};
use shadow_volume::verify::run::ground_quad;
use shadow_volume::volume::Caps;
use shadow_volume::{Light, Mesh};
use shadow_volume_wgpu::Gpu;
use shadow_volume_wgpu::gpu_silhouette::{
    GpuCaster, GpuSilhouetteError, GpuSilhouetteOptions, GpuSilhouetteReadback, HEADER_WORDS, IndexStatus,
    SilhouettePipelines,
};
use shadow_volume_wgpu::gpu_silhouette_batch::{BatchPipelines, MAX_LIGHTS};
use shadow_volume_wgpu::gpu_silhouette_set::{GpuCasterSet, MAX_CASTERS, SetSlot, SlotRun};
use shadow_volume_wgpu::passes::{DepthConvention, DepthDraw, GpuMesh, IndirectVolumeDraw, PassConfig, ShadowPasses};

const CAPACITY: u32 = 1 << 18;
const WIDTH: u32 = 320;
const HEIGHT: u32 = 240;

struct Setup {
    gpu: Gpu,
    single: SilhouettePipelines,
    batch: BatchPipelines,
}

fn setup() -> Option<Setup> {
    match Gpu::new() {
        Ok(gpu) => {
            let single = SilhouettePipelines::new(&gpu).unwrap();
            let batch = BatchPipelines::new(&gpu).unwrap();
            Some(Setup { gpu, single, batch })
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

/// Eight lights around the origin, point and directional alternating, none close enough to see
/// a far edge wider than 120°.
fn lights() -> Vec<Light> {
    vec![
        Light::point(Vec3::new(0.3, 4.0, 0.2)).unwrap(),
        Light::directional(Vec3::new(0.2, -1.0, 0.1)).unwrap(),
        Light::point(Vec3::new(-3.5, 1.5, 2.0)).unwrap(),
        Light::directional(Vec3::new(1.0, -0.3, -0.6)).unwrap(),
        Light::point(Vec3::new(2.5, -3.0, -1.0)).unwrap(),
        Light::directional(Vec3::new(-0.4, 0.7, 1.0)).unwrap(),
        Light::point(Vec3::new(0.1, 0.4, -5.0)).unwrap(),
        Light::directional(Vec3::new(0.0, 0.0, 1.0)).unwrap(),
    ]
}

/// The triangles as a sorted list: equal lists mean the same multiset of triangles, each with
/// its own winding (the rotation a triangle is written in is fixed by the shader).
fn triangles(indices: &[u32]) -> Vec<[u32; 3]> {
    assert_eq!(indices.len() % 3, 0);
    let mut list: Vec<[u32; 3]> = indices.chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect();
    list.sort_unstable();
    list
}

/// One single-light run per light: its status and sorted triangles.
fn singles(
    setup: &Setup,
    caster: &GpuCaster,
    lights: &[Light],
    options: &GpuSilhouetteOptions,
) -> Vec<(IndexStatus, Vec<[u32; 3]>)> {
    let output = setup.single.output(&setup.gpu, caster, CAPACITY).unwrap();
    lights
        .iter()
        .map(|light| {
            setup.single.run(&setup.gpu, caster, &output, light, options).unwrap();
            let back = output.read_back(&setup.gpu).unwrap();
            (back.status, triangles(&back.indices))
        })
        .collect()
}

fn casters() -> Vec<(&'static str, Mesh, GpuSilhouetteOptions)> {
    let z_fail = GpuSilhouetteOptions::for_method(Method::ZFail);
    let z_pass = GpuSilhouetteOptions::for_method(Method::ZPass);
    let two_sided = GpuSilhouetteOptions { casting: Casting::TwoSided, caps: Caps::ZFail };
    vec![
        ("torus z-fail", shapes::torus(1.0, 0.35, 48, 24), z_fail),
        ("torus z-pass", shapes::torus(1.0, 0.35, 48, 24), z_pass),
        ("icosphere z-fail", shapes::icosphere(Vec3::new(0.2, 0.1, -0.1), 0.8, 3), z_fail),
        ("open cylinder two-sided", shapes::open_cylinder(0.6, 1.2, 40), two_sided),
    ]
}

#[test]
fn a_batch_equals_one_run_per_light_for_1_3_and_8_lights() {
    let Some(setup) = setup() else { return };
    let all = lights();
    for (name, mesh, options) in casters() {
        let caster = ShadowCaster::new(&mesh);
        let on_gpu = GpuCaster::new(&setup.gpu, &caster).unwrap();
        let expected = singles(&setup, &on_gpu, &all, &options);
        for (status, triangles) in &expected {
            // A real comparison: every single-light volume fitted and is drawn.
            status.check().unwrap();
            assert!(!triangles.is_empty(), "{name}: an empty single-light volume");
        }
        for k in [1, 3, 8] {
            let output = setup.batch.output(&setup.gpu, &on_gpu, &vec![CAPACITY; k]).unwrap();
            setup.batch.run(&setup.gpu, &on_gpu, &output, &all[..k], &options).unwrap();
            assert_eq!(output.slot_count(), k);
            for (slot, (status, expected_triangles)) in expected[..k].iter().enumerate() {
                let header = output.read_header(&setup.gpu, slot).unwrap();
                // The indirect arguments: one instance, from the slot's first index word.
                assert_eq!(
                    header[1..5],
                    [1, output.base(slot) + HEADER_WORDS, 0, 0],
                    "{name}, {k} lights, slot {slot}"
                );
                assert_eq!(output.indirect_offset(slot), 4 * u64::from(output.base(slot)));
                assert_eq!(output.read_status(&setup.gpu, slot).unwrap(), *status, "{name}, {k} lights, slot {slot}");
                let indices = output.read_indices(&setup.gpu, slot).unwrap();
                assert_eq!(&triangles(&indices), expected_triangles, "{name}, {k} lights, slot {slot}");
            }
        }
    }
}

#[test]
fn an_overflowing_slot_is_flagged_and_draws_nothing_while_the_others_are_intact() {
    let Some(setup) = setup() else { return };
    let all = lights();
    let mesh = shapes::torus(1.0, 0.35, 48, 24);
    let caster = ShadowCaster::new(&mesh);
    let on_gpu = GpuCaster::new(&setup.gpu, &caster).unwrap();
    let options = GpuSilhouetteOptions::for_method(Method::ZFail);
    let expected = singles(&setup, &on_gpu, &all[..3], &options);
    // The middle slot is one index short; its neighbours have exactly the room they need, so any
    // write past the middle slot's range would land in the next slot's header or indices.
    let capacities: Vec<u32> = expected
        .iter()
        .enumerate()
        .map(|(slot, (status, _))| if slot == 1 { status.needed - 1 } else { status.needed })
        .collect();
    let output = setup.batch.output(&setup.gpu, &on_gpu, &capacities).unwrap();
    setup.batch.run(&setup.gpu, &on_gpu, &output, &all[..3], &options).unwrap();
    let short = output.read_status(&setup.gpu, 1).unwrap();
    assert!(short.overflowed, "{short:?}");
    assert_eq!(short.index_count, 0, "an overflowing slot must draw nothing");
    assert_eq!(short.needed, expected[1].0.needed);
    assert!(output.read_indices(&setup.gpu, 1).unwrap().is_empty());
    assert!(matches!(short.check(), Err(GpuSilhouetteError::IndexOverflow { needed, capacity })
        if needed == expected[1].0.needed && capacity == expected[1].0.needed - 1));
    for slot in [0, 2] {
        let mut status = expected[slot].0;
        status.capacity = capacities[slot];
        assert_eq!(output.read_status(&setup.gpu, slot).unwrap(), status, "slot {slot}");
        assert_eq!(triangles(&output.read_indices(&setup.gpu, slot).unwrap()), expected[slot].1, "slot {slot}");
    }
}

#[test]
fn a_batch_refuses_a_light_count_other_than_its_slots_and_an_empty_batch() {
    let Some(setup) = setup() else { return };
    let caster = ShadowCaster::new(&shapes::unit_cube());
    let on_gpu = GpuCaster::new(&setup.gpu, &caster).unwrap();
    let output = setup.batch.output(&setup.gpu, &on_gpu, &[64, 64]).unwrap();
    let options = GpuSilhouetteOptions::for_method(Method::ZFail);
    let error = setup.batch.run(&setup.gpu, &on_gpu, &output, &lights()[..3], &options).unwrap_err();
    assert!(matches!(error, GpuSilhouetteError::LightCountMismatch { lights: 3, slots: 2 }), "{error}");
    let error = setup.batch.output(&setup.gpu, &on_gpu, &[]).unwrap_err();
    assert!(matches!(error, GpuSilhouetteError::TooManyLights { lights: 0, .. }), "{error}");
    // One-sided casting of an open mesh is refused, as by the single-light path.
    let open = GpuCaster::new(&setup.gpu, &ShadowCaster::new(&shapes::open_cylinder(0.6, 1.2, 8))).unwrap();
    let output = setup.batch.output(&setup.gpu, &open, &[64]).unwrap();
    let one_sided = GpuSilhouetteOptions { casting: Casting::BackFaces, caps: Caps::ZFail };
    let error = setup.batch.run(&setup.gpu, &open, &output, &lights()[..1], &one_sided).unwrap_err();
    assert!(matches!(error, GpuSilhouetteError::NotClosed(_)), "{error}");
}

/// Three casters side by side above the ground (y = −1.2): a torus, an icosphere and an open
/// cylinder (cast two-sided), each in world space.
fn set_meshes() -> Vec<Mesh> {
    let torus = shapes::torus(0.8, 0.3, 40, 20).transformed(Mat4::from_translation(Vec3::new(-2.0, 0.0, 0.0)));
    let cylinder = shapes::open_cylinder(0.5, 1.0, 24).transformed(Mat4::from_translation(Vec3::new(2.0, 0.0, 0.3)));
    vec![torus.unwrap(), shapes::icosphere(Vec3::new(0.0, 0.2, -0.1), 0.7, 3), cylinder.unwrap()]
}

/// The options for a caster (two-sided for the open cylinder) and a method.
fn set_options(caster: usize, method: Method) -> GpuSilhouetteOptions {
    let caps = if method == Method::ZPass { Caps::ZPass } else { Caps::ZFail };
    let casting = if caster == 2 { Casting::TwoSided } else { Casting::Auto };
    GpuSilhouetteOptions { casting, caps }
}

fn set_lights() -> [Light; 3] {
    [
        Light::point(Vec3::new(0.3, 5.0, 0.2)).unwrap(),
        Light::directional(Vec3::new(0.2, -1.0, 0.1)).unwrap(),
        Light::point(Vec3::new(-4.0, 3.5, 2.5)).unwrap(),
    ]
}

/// Slots mixing every caster, light and method, the same caster more than once, not in order.
fn slots_and_runs() -> (Vec<SetSlot>, Vec<SlotRun>) {
    let lights = set_lights();
    let picks = [
        (1, 0, Method::ZFail),
        (0, 1, Method::ZPass),
        (2, 2, Method::ZFail),
        (0, 0, Method::ZFail),
        (2, 1, Method::ZPass),
        (1, 2, Method::ZPass),
        (0, 2, Method::ZFail),
    ];
    picks
        .iter()
        .map(|&(caster, light, method)| {
            (
                SetSlot { caster, capacity: CAPACITY },
                SlotRun { light: lights[light], options: set_options(caster, method) },
            )
        })
        .unzip()
}

/// One single run of `caster`: everything it left.
fn single(setup: &Setup, caster: &GpuCaster, run: &SlotRun, capacity: u32) -> GpuSilhouetteReadback {
    let output = setup.single.output(&setup.gpu, caster, capacity).unwrap();
    setup.single.run(&setup.gpu, caster, &output, &run.light, &run.options).unwrap();
    output.read_back(&setup.gpu).unwrap()
}

fn gpu_casters(gpu: &Gpu) -> Vec<GpuCaster> {
    set_meshes().iter().map(|mesh| GpuCaster::new(gpu, &ShadowCaster::new(mesh)).unwrap()).collect()
}

#[test]
fn each_slot_of_a_caster_set_equals_its_own_single_run() {
    let Some(setup) = setup() else { return };
    let casters = gpu_casters(&setup.gpu);
    let set = GpuCasterSet::new(&setup.gpu, &casters.iter().collect::<Vec<_>>()).unwrap();
    assert_eq!(set.caster_count(), 3);
    let (slots, runs) = slots_and_runs();
    let output = setup.batch.set_output(&setup.gpu, &set, &slots).unwrap();
    setup.batch.run_set(&setup.gpu, &set, &output, &runs).unwrap();
    let mut offset = 0;
    for (c, caster) in casters.iter().enumerate() {
        // The casters lie one after another in the set's vertex buffer.
        assert_eq!(set.vertex_offset(c).unwrap(), offset);
        offset += (caster.vertices.size() / 16) as u32;
    }
    for (s, (slot, run)) in slots.iter().zip(&runs).enumerate() {
        let expected = single(&setup, &casters[slot.caster], run, CAPACITY);
        // A real comparison: every single run fitted and drew something.
        expected.status.check().unwrap();
        assert!(!expected.indices.is_empty(), "slot {s}: an empty single run");
        let got = output.read_back(&setup.gpu, s).unwrap();
        let name = format!("slot {s} (caster {}, {:?})", slot.caster, run.options);
        assert_eq!(got.status, expected.status, "{name}");
        assert_eq!(got.facing, expected.facing, "{name}");
        assert_eq!(got.multiplicities, expected.multiplicities, "{name}");
        let offset = set.vertex_offset(slot.caster).unwrap();
        let local: Vec<u32> = got.indices.iter().map(|&i| i.checked_sub(offset).unwrap()).collect();
        assert_eq!(triangles(&local), triangles(&expected.indices), "{name}");
        assert_eq!(output.read_indices(&setup.gpu, s).unwrap(), got.indices, "{name}");
        eprintln!("{name}: {} indices, equal to its single run", got.indices.len());
    }
}

#[test]
fn an_overflowing_set_slot_is_flagged_and_its_neighbours_are_intact() {
    let Some(setup) = setup() else { return };
    let casters = gpu_casters(&setup.gpu);
    let set = GpuCasterSet::new(&setup.gpu, &casters.iter().collect::<Vec<_>>()).unwrap();
    let (slots, runs) = slots_and_runs();
    let (slots, runs) = (&slots[..3], &runs[..3]);
    let expected: Vec<GpuSilhouetteReadback> =
        slots.iter().zip(runs).map(|(slot, run)| single(&setup, &casters[slot.caster], run, CAPACITY)).collect();
    // The middle slot is one index short; its neighbours have exactly the room they need, so a
    // write past the middle slot's range would land in the next slot's header or indices.
    let exact: Vec<SetSlot> = slots
        .iter()
        .zip(&expected)
        .enumerate()
        .map(|(s, (slot, e))| SetSlot { caster: slot.caster, capacity: e.status.needed - u32::from(s == 1) })
        .collect();
    let output = setup.batch.set_output(&setup.gpu, &set, &exact).unwrap();
    setup.batch.run_set(&setup.gpu, &set, &output, runs).unwrap();
    let short = output.read_status(&setup.gpu, 1).unwrap();
    assert!(short.overflowed && short.index_count == 0, "{short:?}");
    assert_eq!(short.needed, expected[1].status.needed);
    assert!(matches!(short.check(), Err(GpuSilhouetteError::IndexOverflow { .. })));
    assert!(output.read_indices(&setup.gpu, 1).unwrap().is_empty());
    for s in [0, 2] {
        let got = output.read_back(&setup.gpu, s).unwrap();
        let mut status = expected[s].status;
        status.capacity = exact[s].capacity;
        assert_eq!(got.status, status, "slot {s}");
        let offset = set.vertex_offset(slots[s].caster).unwrap();
        let local: Vec<u32> = got.indices.iter().map(|&i| i - offset).collect();
        assert_eq!(triangles(&local), triangles(&expected[s].indices), "slot {s}");
    }
}

/// The stencil of a depth-stencil pass: the depth pre-pass of the scene, then `draws` indirectly.
fn stencil(gpu: &Gpu, passes: &ShadowPasses, depth: &[DepthDraw<'_>], draws: &[IndirectVolumeDraw<'_>]) -> Vec<u8> {
    engine_frame::render(gpu, passes, (WIDTH, HEIGHT), depth, &[], draws).stencil
}

#[test]
fn a_caster_set_drawn_indirectly_gives_the_stencil_of_separate_runs() {
    let Some(setup) = setup() else { return };
    let gpu = &setup.gpu;
    let meshes = set_meshes();
    let casters = gpu_casters(gpu);
    let set = GpuCasterSet::new(gpu, &casters.iter().collect::<Vec<_>>()).unwrap();
    // The scene for depth: the casters and the ground.
    let (mut positions, mut indices) = (Vec::new(), Vec::new());
    let ground = ground_quad(Vec3::ZERO, 12.0, -1.2).unwrap();
    for mesh in meshes.iter().chain([&ground]) {
        let base = positions.len() as u32;
        positions.extend_from_slice(mesh.positions());
        indices.extend(mesh.triangles().iter().flatten().map(|&i| i + base));
    }
    let scene = GpuMesh::new(&gpu.device, &positions, &indices).unwrap();
    let view = View::look_at(
        Vec3::new(1.0, 4.0, 7.5),
        Vec3::new(0.0, -0.8, 0.0),
        Vec3::Y,
        0.9,
        0.2,
        f32::INFINITY,
        ProjectionKind::ReverseZ,
        WIDTH,
        HEIGHT,
    );
    let vp: Mat4 = view.view_projection();
    let convention = DepthConvention::of_camera(&Camera::from_view(&view).unwrap());
    let passes =
        ShadowPasses::new(&gpu.device, PassConfig::for_device(&gpu.device, gpu.depth_format, convention)).unwrap();
    let depth = [DepthDraw { mesh: &scene, model_view_projection: vp }];
    let lights = set_lights();
    for method in [Method::ZPass, Method::ZFail] {
        for light in &lights {
            // Every caster under one light, in one set output, against one output per caster.
            let slots: Vec<SetSlot> = (0..3).map(|caster| SetSlot { caster, capacity: CAPACITY }).collect();
            let runs: Vec<SlotRun> =
                (0..3).map(|caster| SlotRun { light: *light, options: set_options(caster, method) }).collect();
            let output = setup.batch.set_output(gpu, &set, &slots).unwrap();
            setup.batch.run_set(gpu, &set, &output, &runs).unwrap();
            let h = light.homogeneous();
            let set_draws: Vec<IndirectVolumeDraw<'_>> =
                (0..3).map(|s| set.indirect_draw(&output, s, method, vp, h).unwrap()).collect();
            let outputs: Vec<_> = casters
                .iter()
                .zip(&runs)
                .map(|(caster, run)| {
                    let output = setup.single.output(gpu, caster, CAPACITY).unwrap();
                    setup.single.run(gpu, caster, &output, &run.light, &run.options).unwrap();
                    output.read_status(gpu).unwrap().check().unwrap();
                    output
                })
                .collect();
            let separate: Vec<IndirectVolumeDraw<'_>> = casters
                .iter()
                .zip(&outputs)
                .map(|(caster, output)| IndirectVolumeDraw::from_gpu_silhouette(caster, output, method, vp, h))
                .collect();
            let from_set = stencil(gpu, &passes, &depth, &set_draws);
            let expected = stencil(gpu, &passes, &depth, &separate);
            let shadowed = expected.iter().filter(|&&s| s != 0).count();
            assert!(shadowed > 1000, "{method:?}, {light:?}: {shadowed} shadowed pixels prove little");
            let differ = from_set.iter().zip(&expected).filter(|(a, b)| a != b).count();
            assert_eq!(differ, 0, "{method:?}, {light:?}: {differ} stencil values differ");
            eprintln!("{method:?}, {light:?}: {shadowed} shadowed pixels, the set's stencil identical");
        }
    }
}

#[test]
fn caster_sets_refuse_bad_indices_sizes_and_foreign_outputs() {
    let Some(setup) = setup() else { return };
    let gpu = &setup.gpu;
    let casters = gpu_casters(gpu);
    let all: Vec<&GpuCaster> = casters.iter().collect();
    let set = GpuCasterSet::new(gpu, &all).unwrap();
    let error = GpuCasterSet::new(gpu, &[]).unwrap_err();
    assert!(matches!(error, GpuSilhouetteError::TooManyCasters { casters: 0, limit: MAX_CASTERS }), "{error}");
    let too_many = vec![all[1]; MAX_CASTERS + 1];
    let error = GpuCasterSet::new(gpu, &too_many).unwrap_err();
    assert!(matches!(error, GpuSilhouetteError::TooManyCasters { casters, .. } if casters == MAX_CASTERS + 1));
    // A caster index past the set's.
    let error = setup.batch.set_output(gpu, &set, &[SetSlot { caster: 3, capacity: 64 }]).unwrap_err();
    assert!(matches!(error, GpuSilhouetteError::NoSuchCaster { caster: 3, casters: 3 }), "{error}");
    assert!(matches!(set.vertex_offset(7), Err(GpuSilhouetteError::NoSuchCaster { caster: 7, casters: 3 })));
    assert!(matches!(set.max_indices(3), Err(GpuSilhouetteError::NoSuchCaster { .. })));
    // No slots, and more than a batch holds.
    let error = setup.batch.set_output(gpu, &set, &[]).unwrap_err();
    assert!(matches!(error, GpuSilhouetteError::TooManyLights { lights: 0, .. }), "{error}");
    let many = vec![SetSlot { caster: 0, capacity: 16 }; MAX_LIGHTS + 1];
    let error = setup.batch.set_output(gpu, &set, &many).unwrap_err();
    assert!(matches!(error, GpuSilhouetteError::TooManyLights { lights, .. } if lights == MAX_LIGHTS + 1), "{error}");
    // Runs other than one per slot.
    let slots = [SetSlot { caster: 0, capacity: 1 << 16 }, SetSlot { caster: 2, capacity: 1 << 16 }];
    let output = setup.batch.set_output(gpu, &set, &slots).unwrap();
    let run = SlotRun { light: set_lights()[0], options: set_options(0, Method::ZFail) };
    let error = setup.batch.run_set(gpu, &set, &output, &[run]).unwrap_err();
    assert!(matches!(error, GpuSilhouetteError::LightCountMismatch { lights: 1, slots: 2 }), "{error}");
    // One-sided casting of the open cylinder (slot 1) is refused, as for a single run.
    let one_sided = SlotRun {
        light: set_lights()[0],
        options: GpuSilhouetteOptions { casting: Casting::BackFaces, caps: Caps::ZFail },
    };
    let error = setup.batch.run_set(gpu, &set, &output, &[run, one_sided]).unwrap_err();
    assert!(matches!(error, GpuSilhouetteError::NotClosed(_)), "{error}");
    // A slot index past the output's.
    for error in [
        output.read_status(gpu, 2).unwrap_err(),
        output.read_indices(gpu, 5).unwrap_err(),
        output.read_back(gpu, 2).unwrap_err(),
        set.indirect_draw(&output, 2, Method::ZFail, Mat4::IDENTITY, set_lights()[0].homogeneous()).unwrap_err(),
    ] {
        assert!(matches!(error, GpuSilhouetteError::NoSuchSlot { slots: 2, .. }), "{error}");
    }
    // An output of another set, or of one caster, is not encoded with this set (and back).
    let other = GpuCasterSet::new(gpu, &all).unwrap();
    let two = [run, SlotRun { light: set_lights()[1], options: set_options(2, Method::ZPass) }];
    let error = setup.batch.run_set(gpu, &other, &output, &two).unwrap_err();
    assert!(matches!(error, GpuSilhouetteError::ForeignOutput), "{error}");
    let single = setup.batch.output(gpu, &casters[0], &[64]).unwrap();
    let error = setup.batch.run_set(gpu, &set, &single, &[run]).unwrap_err();
    assert!(matches!(error, GpuSilhouetteError::ForeignOutput), "{error}");
    let error = setup.batch.run(gpu, &casters[1], &single, &[run.light], &run.options).unwrap_err();
    assert!(matches!(error, GpuSilhouetteError::ForeignOutput), "{error}");
    // Refreshing a caster of the set with one of other counts.
    let mut encoder = gpu.device.create_command_encoder(&Default::default());
    let error = set.refresh(&mut encoder, 0, &casters[1]).unwrap_err();
    assert!(matches!(error, GpuSilhouetteError::MismatchedCaster { caster: 0 }), "{error}");
    assert!(matches!(set.refresh(&mut encoder, 3, &casters[0]), Err(GpuSilhouetteError::NoSuchCaster { .. })));
    set.refresh(&mut encoder, 0, &casters[0]).unwrap();
}
