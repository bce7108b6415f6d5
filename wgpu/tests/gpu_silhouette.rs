//! GPU silhouettes (issue 19, items 2 and 3) against the CPU path, on lavapipe: each face's
//! facing bit against `ShadowCaster::classify` (disagreements only at the band's edge), the
//! silhouette against the CPU's record for record, the read-back volume closed and equal to
//! the CPU's by position, and the stencil against the CPU rasterizer's, for the fixtures, a
//! two-sided open mesh, a light inside a caster and a directional light. Also: an index buffer
//! too small is reported and nothing is drawn.
//!
//! Without an adapter the tests print a notice and pass on a developer's machine, but FAIL
//! under CI (`CI` set): run `bash .ci/install-vulkan` first.

#[path = "../../tests/opengl/common.rs"]
mod common;
#[path = "shared/cpu_scene.rs"]
mod cpu_scene;
#[path = "shared/gpu_triangles.rs"]
mod gpu_triangles;

use std::collections::HashMap;

use common::{Agreement, Buffers, Scene, Sensitivity};
use cpu_scene::cpu_scene;
use glam::Vec3;
use gpu_triangles::position_triangles;
use shadow_volume::caster::{Casting, SilhouetteMethod, VolumeOptions, VolumeScratch};
use shadow_volume::facing::{FaceSet, Facing, IN_PLANE_BAND};
use shadow_volume::mesh::{load_path, shapes, weld};
use shadow_volume::verify::compare::{Method, View};
use shadow_volume::verify::run::{default_camera, default_light};
use shadow_volume::volume::{Caps, VolumeIndexBuffer};
use shadow_volume::{Light, Mesh};
use shadow_volume_wgpu::gpu_silhouette::{
    GpuCaster, GpuSilhouetteError, GpuSilhouetteOptions, GpuSilhouetteReadback, SilhouettePipelines, shade_all,
    unmatched_edges,
};
use shadow_volume_wgpu::{Frame, Gpu, Renderer, ShadowScene, reverse_z_view};

const WIDTH: u32 = 320;
const HEIGHT: u32 = 240;
/// Room for every test volume (the elephant's z-fail volumes need about 200k indices).
const CAPACITY: u32 = 1 << 22;

struct Setup {
    gpu: Gpu,
    renderer: Renderer,
    pipelines: SilhouettePipelines,
}

/// The GPU, or `None` after a skip notice; panics under CI.
fn setup() -> Option<Setup> {
    match Gpu::new() {
        Ok(gpu) => {
            eprintln!("adapter: {} ({:?}), depth {:?}", gpu.info.name, gpu.info.backend, gpu.depth_format);
            let renderer = Renderer::new(&gpu);
            let pipelines = SilhouettePipelines::new(&gpu).unwrap();
            Some(Setup { gpu, renderer, pipelines })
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

fn fixture(name: &str) -> ShadowScene {
    let path = format!("{}/../fixtures/{name}", env!("CARGO_MANIFEST_DIR"));
    ShadowScene::new(&weld::weld(&load_path(path).unwrap(), weld::Weld::Exact).unwrap().mesh).unwrap()
}

/// The fixtures, the open elephant (two-sided casting) and a torus (nested loops).
fn meshes() -> Vec<(&'static str, ShadowScene)> {
    vec![
        ("bunny", fixture("bunny.obj")),
        ("elephant", fixture("elephant.off")),
        ("elephant with holes", fixture("elephant-with-holes.off")),
        ("torus", ShadowScene::new(&shapes::torus(1.0, 0.35, 48, 24)).unwrap()),
    ]
}

/// The default point light, a directional light and a point light inside the caster.
fn lights(shadow: &ShadowScene) -> Vec<(&'static str, Light)> {
    let bounds = shadow.caster.mesh().bounds();
    let radius = bounds.size().length() * 0.5;
    vec![
        ("point", default_light(&bounds).unwrap()),
        ("directional", Light::directional(Vec3::new(0.45, -1.0, -0.3)).unwrap()),
        ("inside", Light::point(bounds.center() + Vec3::new(0.013, 0.021, -0.007) * radius).unwrap()),
    ]
}

/// The lights with a camera outside and one in the shadow.
fn cases(shadow: &ShadowScene) -> Vec<(String, Light, View)> {
    let bounds = shadow.caster.mesh().bounds();
    let radius = bounds.size().length() * 0.5;
    let (eye, target) = default_camera(&bounds);
    let mut out = Vec::new();
    for (li, (lname, light)) in lights(shadow).into_iter().enumerate() {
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

/// Runs the GPU silhouette for `light` and reads everything back.
fn gpu_volume(
    setup: &Setup,
    caster: &GpuCaster,
    light: &Light,
    options: &GpuSilhouetteOptions,
) -> (shadow_volume_wgpu::gpu_silhouette::GpuVolumeOutput, GpuSilhouetteReadback) {
    let output = setup.pipelines.output(&setup.gpu, caster, CAPACITY).unwrap();
    setup.pipelines.run(&setup.gpu, caster, &output, light, options).unwrap();
    let readback = output.read_back(&setup.gpu).unwrap();
    assert!(!readback.status.overflowed, "{:?}", readback.status);
    (output, readback)
}

/// Faces whose GPU facing differs from `classify`.
fn disagreeing_faces(shadow: &ShadowScene, light: &Light, gpu: &[Facing]) -> Vec<u32> {
    let mut cpu = FaceSet::new();
    shadow.caster.classify(light, &mut cpu);
    (0..gpu.len() as u32).filter(|&f| cpu.facing(f) != gpu[f as usize]).collect()
}

/// How far face `f`'s facing value lies from the band's edge, against what f32 rounding can
/// move it: `(||D| − β·S|, bound)` in f64 from the vertices. The bound is 6 units of f32
/// rounding on the terms of the shader's dot product (the plane's rounding to f32, four
/// products and three sums; the scaled light is exact) and 8 on the band (the corner products'
/// rounding, a length and a product).
fn band_edge_distance(mesh: &Mesh, light: &Light, f: u32) -> (f64, f64) {
    let corners = mesh.triangles()[f as usize].map(|i| mesh.positions()[i as usize].as_dvec3());
    let [a, b, c] = corners;
    let n = (b - a).cross(c - a);
    let l = light.homogeneous().as_dvec4();
    let (ab, ac, bc) = ((b - a).length(), (c - a).length(), (c - b).length());
    let products = [ab * ac, ab * bc, ac * bc];
    let value = n.dot(l.truncate()) - n.dot(a) * l.w;
    let scale = if l.w == 0.0 {
        l.truncate().length() * products.iter().fold(0.0f64, |m, &k| m.max(k))
    } else {
        (0..3).map(|k| (l.truncate() - corners[k] * l.w).length() * products[k]).fold(0.0, f64::max)
    };
    let terms = (n * l.truncate()).abs().element_sum() + (n.dot(a) * l.w).abs();
    let u = f64::from(f32::EPSILON) / 2.0;
    let band = IN_PLANE_BAND * scale;
    ((value.abs() - band).abs(), 6.0 * u * terms + 8.0 * u * band)
}

/// Each light's facing on the GPU against `classify`, every disagreement at the band's edge;
/// returns the faces compared and how many differ.
fn check_facing(setup: &Setup, name: &str, shadow: &ShadowScene) -> (usize, usize) {
    let caster = GpuCaster::new(&setup.gpu, &shadow.caster).unwrap();
    let (mut faces, mut differ) = (0, 0);
    for (lname, light) in lights(shadow) {
        let (_, readback) = gpu_volume(setup, &caster, &light, &GpuSilhouetteOptions::default());
        assert_eq!(readback.facing.len(), shadow.caster.mesh().triangles().len());
        let disagree = disagreeing_faces(shadow, &light, &readback.facing);
        for &f in &disagree {
            let (distance, bound) = band_edge_distance(shadow.caster.mesh(), &light, f);
            assert!(
                distance <= bound,
                "{name}, {lname} light: face {f} is {:?} on the GPU, off the band's edge by {distance:e} (bound {bound:e})",
                readback.facing[f as usize]
            );
        }
        eprintln!(
            "{name}, {lname} light: {} faces, {} facing bits differ from classify",
            readback.facing.len(),
            disagree.len()
        );
        faces += readback.facing.len();
        differ += disagree.len();
    }
    (faces, differ)
}

#[test]
fn gpu_facing_agrees_with_classify_except_at_the_band_edge() {
    let Some(setup) = setup() else { return };
    let (mut faces, mut differ) = (0, 0);
    for (name, shadow) in meshes() {
        let (f, d) = check_facing(&setup, name, &shadow);
        (faces, differ) = (faces + f, differ + d);
    }
    eprintln!("facing: {differ} of {faces} faces differ from classify, every one at the band's edge");
}

/// Lights placed so that one face's facing value lies at the band's edge, `|D| ≈ β·S` (within
/// ±25%, in 17 steps, a point light over the face and a directional light grazing it): the
/// CPU's answers there change between lit (or back) and in-plane, and every face on which the
/// GPU differs is within f32 rounding of the band's edge.
#[test]
fn gpu_facing_near_the_band_edge_differs_only_there() {
    let Some(setup) = setup() else { return };
    let (mut lights_run, mut differ, mut cpu_in_plane, mut cpu_clear) = (0, 0, 0, 0);
    // The bunny (small faces far from the origin, where f32 cannot resolve the band well) and
    // an icosphere about the origin (where it can, so a GPU without the band would fail).
    for shadow in [fixture("bunny.obj"), ShadowScene::new(&shapes::icosphere(Vec3::ZERO, 1.0, 1)).unwrap()] {
        let caster = GpuCaster::new(&setup.gpu, &shadow.caster).unwrap();
        let output = setup.pipelines.output(&setup.gpu, &caster, CAPACITY).unwrap();
        let mesh = shadow.caster.mesh();
        let faces = mesh.triangles().len();
        for f in (0..faces).step_by(faces / 4) {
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
            for step in (-16..=16).step_by(2) {
                let factor = 1.0 + f64::from(step) / 64.0;
                let point = Light::point((centroid + unit * t0 * factor).as_vec3()).unwrap();
                let towards = along + unit * s0 * factor;
                let directional = Light::directional((-towards).as_vec3()).unwrap();
                for light in [point, directional] {
                    setup
                        .pipelines
                        .run(&setup.gpu, &caster, &output, &light, &GpuSilhouetteOptions::default())
                        .unwrap();
                    let readback = output.read_back(&setup.gpu).unwrap();
                    let mut cpu = FaceSet::new();
                    shadow.caster.classify(&light, &mut cpu);
                    match cpu.facing(f as u32) {
                        Facing::InPlane => cpu_in_plane += 1,
                        _ => cpu_clear += 1,
                    }
                    for g in disagreeing_faces(&shadow, &light, &readback.facing) {
                        let (distance, bound) = band_edge_distance(mesh, &light, g);
                        assert!(
                            distance <= bound,
                            "face {g} under {light:?}: off the band's edge by {distance:e} (bound {bound:e})"
                        );
                        differ += 1;
                    }
                    lights_run += 1;
                }
            }
        }
    }
    eprintln!(
        "{lights_run} lights at a face's band edge: the CPU says in-plane {cpu_in_plane} times, lit or back {cpu_clear}; \
         {differ} GPU facing bits differ, each within rounding of the band's edge"
    );
    assert!(cpu_in_plane > lights_run / 8 && cpu_clear > lights_run / 8, "the lights straddle the band's edge");
}

/// A light in the plane of a cube's faces, and one on its edge: in-plane faces on the GPU as on
/// the CPU (the band in f32 keeps exact zeros in the band).
#[test]
fn gpu_facing_finds_in_plane_faces() {
    let Some(setup) = setup() else { return };
    let shadow = ShadowScene::new(&shapes::cuboid(Vec3::ZERO, Vec3::ONE)).unwrap();
    let caster = GpuCaster::new(&setup.gpu, &shadow.caster).unwrap();
    for (light, in_plane) in [
        (Light::point(Vec3::new(0.5, 1.0, 1.0)).unwrap(), 4),
        (Light::point(Vec3::new(0.5, 1.0, 3.0)).unwrap(), 2),
        (Light::directional(Vec3::new(0.0, 0.0, -1.0)).unwrap(), 8),
    ] {
        let (_, readback) = gpu_volume(&setup, &caster, &light, &GpuSilhouetteOptions::default());
        assert_eq!(readback.facing.iter().filter(|&&f| f == Facing::InPlane).count(), in_plane, "{light:?}");
        assert!(disagreeing_faces(&shadow, &light, &readback.facing).is_empty(), "{light:?}");
    }
}

/// Silhouette records `(v, m)` with `m ≠ 0`, sorted, leaving out vertex pairs in `excluded`.
fn records(
    records: impl Iterator<Item = ([u32; 2], i32)>,
    excluded: &std::collections::HashSet<[u32; 2]>,
) -> Vec<([u32; 2], i32)> {
    let key = |v: [u32; 2]| [v[0].min(v[1]), v[0].max(v[1])];
    let mut out: Vec<_> = records.filter(|&(v, m)| m != 0 && !excluded.contains(&key(v))).collect();
    out.sort_unstable();
    out
}

/// Each light's silhouette on the GPU against the CPU's, record for record with
/// multiplicities, leaving out edges on faces whose bits differ (each casting rule the mesh
/// allows); returns the records compared and the vertex pairs left out.
fn check_records(setup: &Setup, name: &str, shadow: &ShadowScene) -> (usize, usize) {
    let (mut compared, mut left_out) = (0, 0);
    let caster = GpuCaster::new(&setup.gpu, &shadow.caster).unwrap();
    let mut castings = vec![Casting::Auto];
    if shadow.caster.is_closed() {
        castings.extend([Casting::LitFaces, Casting::TwoSided]);
    }
    for (lname, light) in lights(shadow) {
        for &casting in &castings {
            let options = GpuSilhouetteOptions { casting, caps: Caps::ZPass };
            let (_, readback) = gpu_volume(setup, &caster, &light, &options);
            let mut scratch = VolumeScratch::new();
            let cpu_options = VolumeOptions {
                casting,
                caps: Caps::ZPass,
                silhouette: SilhouetteMethod::Linear,
                ..Default::default()
            };
            shadow.caster.build_indices(&light, &cpu_options, &mut scratch, &mut VolumeIndexBuffer::new()).unwrap();
            // Edges with a face whose bits disagree are left out on both sides.
            let disagree: std::collections::HashSet<u32> =
                disagreeing_faces(shadow, &light, &readback.facing).into_iter().collect();
            let topology = shadow.caster.topology();
            let excluded: std::collections::HashSet<[u32; 2]> = topology
                .edges()
                .iter()
                .filter(|e| e.faces.iter().any(|f| disagree.contains(f)))
                .map(|e| [e.v[0].min(e.v[1]), e.v[0].max(e.v[1])])
                .collect();
            let gpu = records(topology.edges().iter().zip(&readback.multiplicities).map(|(e, &m)| (e.v, m)), &excluded);
            let cpu = records(scratch.silhouette().iter().map(|e| (e.v, e.multiplicity)), &excluded);
            assert!(!cpu.is_empty() || lname == "inside", "{name}, {lname} light: a silhouette");
            assert_eq!(gpu, cpu, "{name}, {lname} light, {casting:?}: the GPU's silhouette records");
            compared += cpu.len();
            left_out += excluded.len();
        }
    }
    (compared, left_out)
}

#[test]
fn gpu_silhouette_equals_the_cpu_record_for_record() {
    let Some(setup) = setup() else { return };
    let (mut compared, mut left_out) = (0, 0);
    for (name, shadow) in meshes() {
        let (c, l) = check_records(&setup, name, &shadow);
        (compared, left_out) = (compared + c, left_out + l);
    }
    eprintln!(
        "silhouette: {compared} records equal to the CPU's; {left_out} vertex pairs left out for disagreeing bits"
    );
}

/// Each light's GPU volume read back: closed with both caps (and the CPU's too), and equal to
/// the CPU's by position where every bit agrees and no far edge was split; returns how many
/// were closed and how many equal.
fn check_closure(setup: &Setup, name: &str, shadow: &ShadowScene) -> (usize, usize) {
    let (mut equal, mut closed) = (0, 0);
    let caster = GpuCaster::new(&setup.gpu, &shadow.caster).unwrap();
    for (lname, light) in lights(shadow) {
        for method in [Method::ZPass, Method::ZFail] {
            let options = GpuSilhouetteOptions::for_method(method);
            let (_, readback) = gpu_volume(setup, &caster, &light, &options);
            assert_eq!(readback.status.index_count as usize, readback.indices.len());
            assert_eq!(readback.status.needed, readback.status.index_count);
            assert!(u64::from(readback.status.needed) <= caster.max_indices());
            let label = format!("{name}, {lname} light, {method:?}");
            // Sides alone (z-pass) are open at the caster; with both caps the volume closes.
            if method == Method::ZFail {
                let open = unmatched_edges(&shadow.extrusion, &[], &light, &readback.indices);
                assert_eq!(open, 0, "{label}: the GPU volume is closed");
                let cpu = shadow.volume_indices(&light, method).unwrap();
                assert_eq!(unmatched_edges(&shadow.extrusion, &cpu.extra_vertices, &light, &cpu.indices), 0);
                // The check sees a missing triangle.
                assert!(unmatched_edges(&shadow.extrusion, &[], &light, &readback.indices[3..]) > 0);
                closed += 1;
            }
            // Against the CPU's volume (full far cap), where every bit agrees and no far
            // edge was split.
            let cpu = shadow.volume_indices(&light, method).unwrap();
            if disagreeing_faces(shadow, &light, &readback.facing).is_empty() && cpu.extra_vertices.is_empty() {
                let shaded = shade_all(&shadow.extrusion, &light);
                assert_eq!(
                    position_triangles(&shaded, &readback.indices),
                    position_triangles(&shaded, &cpu.indices),
                    "{label}: the GPU volume's triangles"
                );
                equal += 1;
            } else {
                eprintln!("{label}: bits differ or far edges split; compared for closure only");
            }
        }
    }
    (closed, equal)
}

#[test]
fn gpu_volume_is_closed_and_equals_the_cpu_volume_by_position() {
    let Some(setup) = setup() else { return };
    let (mut closed, mut equal) = (0, 0);
    for (name, shadow) in meshes() {
        let (c, e) = check_closure(&setup, name, &shadow);
        (closed, equal) = (closed + c, equal + e);
    }
    eprintln!("{closed} z-fail GPU volumes closed; {equal} GPU volumes equal to the CPU's triangle for triangle");
    assert!(equal > 0);
}

fn agreement(scene: &Scene, frame: &Frame) -> (Agreement, usize) {
    let cpu = scene.cpu();
    let n = cpu.stencil.len();
    let sens = if cpu.stencil == frame.stencil {
        Sensitivity { tie: vec![false; n], edge: vec![false; n] }
    } else {
        Sensitivity::of(scene, &cpu)
    };
    let gpu =
        Buffers { stencil: frame.stencil.clone(), depth: frame.depth.clone().unwrap_or_else(|| vec![f32::NAN; n]) };
    (Agreement::of(scene.width, scene.height, &cpu, &gpu, &sens), cpu.stencil.iter().filter(|&&s| s != 0).count())
}

/// Every case, both methods: the GPU-silhouette stencil against the CPU rasterizer drawing the
/// CPU path's volume, at least 99.9% identical over the cases, and (per light kind) too.
fn check_stencil(label: &str, shadow: &ShadowScene) {
    let Some(setup) = setup() else { return };
    let caster = GpuCaster::new(&setup.gpu, &shadow.caster).unwrap();
    let (mut total, mut shadowed) = (Agreement::default(), 0);
    let mut per_light: HashMap<String, Agreement> = HashMap::new();
    for (name, light, view) in cases(shadow) {
        for method in [Method::ZPass, Method::ZFail] {
            let options = GpuSilhouetteOptions::for_method(method);
            let (output, _) = gpu_volume(&setup, &caster, &light, &options);
            let frame = setup
                .renderer
                .render_gpu_silhouette(&setup.gpu, WIDTH, HEIGHT, &shadow.scene(&view, light), &caster, &output, method)
                .unwrap();
            let cpu = shadow.volume_indices(&light, method).unwrap();
            let scene = cpu_scene(
                &shadow.positions,
                &shadow.indices,
                &view,
                &shadow.shaded(&light, &cpu),
                &cpu.indices,
                method,
            );
            let (a, s) = agreement(&scene, &frame);
            if a.differ() > 0 {
                eprintln!(
                    "{label}: {name}, {method:?}: stencil differs at {} of {} px (ties {}, edges {}, unexplained {}), masks at {} (gross {})",
                    a.differ(),
                    a.pixels,
                    a.differ_tie,
                    a.differ_edge,
                    a.differ_unexplained,
                    a.mask_differ,
                    a.mask_gross
                );
            }
            per_light.entry(name.split(',').next().unwrap().to_string()).or_default().add(&a);
            total.add(&a);
            shadowed += s;
        }
    }
    let share = |a: &Agreement| a.stencil_exact as f64 / a.pixels as f64;
    eprintln!(
        "{label}, GPU silhouettes: {} px ({shadowed} shadowed on the CPU), stencil identical at {:.4}%",
        total.pixels,
        100.0 * share(&total)
    );
    assert!(shadowed > total.pixels / 20, "{label}: the scenes show shadows ({shadowed} px)");
    for (light, a) in &per_light {
        assert!(share(a) >= 0.999, "{label}, {light}: under 99.9% identical: {a:?}");
    }
    assert_eq!(total.mask_gross, 0, "{label}: shadow masks differ away from ties and boundaries: {total:?}");
    assert_eq!(total.differ_unexplained, 0, "{label}: differences neither ties nor edges: {total:?}");
}

#[test]
fn gpu_silhouette_stencil_matches_the_cpu_rasterizer_on_the_bunny() {
    check_stencil("bunny", &fixture("bunny.obj"));
}

#[test]
fn gpu_silhouette_stencil_matches_the_cpu_rasterizer_on_the_elephant() {
    check_stencil("elephant", &fixture("elephant.off"));
}

/// An open scan: it casts two-sided, on the GPU as on the CPU.
#[test]
fn gpu_silhouette_stencil_matches_the_cpu_rasterizer_on_the_elephant_with_holes() {
    let shadow = fixture("elephant-with-holes.off");
    assert!(!shadow.caster.is_closed(), "the fixture has holes");
    check_stencil("elephant with holes", &shadow);
}

#[test]
fn gpu_silhouette_stencil_matches_the_cpu_rasterizer_on_a_torus() {
    check_stencil("torus", &ShadowScene::new(&shapes::torus(1.0, 0.35, 48, 24)).unwrap());
}

/// The CGAL scans the benches use, when `SHADOW_VOLUME_SCANS` names them (`export
/// SHADOW_VOLUME_SCANS="$(scripts/fetch-scans)"`): every check above on each. Skipped with a
/// notice when it is unset (the scans are not in the repository).
#[test]
fn gpu_silhouette_matches_the_cpu_on_the_scans() {
    let Ok(paths) = std::env::var("SHADOW_VOLUME_SCANS") else {
        eprintln!("SKIPPED: set SHADOW_VOLUME_SCANS (scripts/fetch-scans) to check the CGAL scans");
        return;
    };
    let Some(setup) = setup() else { return };
    for path in paths.split(':').filter(|p| !p.is_empty()) {
        let name = path.rsplit('/').next().unwrap_or(path);
        let shadow = ShadowScene::new(&weld::weld(&load_path(path).unwrap(), weld::Weld::Exact).unwrap().mesh).unwrap();
        let (faces, differ) = check_facing(&setup, name, &shadow);
        let (records, left_out) = check_records(&setup, name, &shadow);
        let (closed, equal) = check_closure(&setup, name, &shadow);
        eprintln!(
            "{name}: {differ} of {faces} facing bits differ; {records} silhouette records equal ({left_out} pairs left out); \
             {closed} z-fail volumes closed, {equal} volumes equal to the CPU's by position"
        );
        check_stencil(name, &shadow);
    }
}

/// An index buffer one index too small: the GPU reports the overflow with the count it
/// needed, the indirect draw draws nothing (the stencil stays 0), and never a truncated volume.
#[test]
fn an_index_buffer_that_would_overflow_is_reported_and_not_drawn() {
    let Some(setup) = setup() else { return };
    let shadow = fixture("bunny.obj");
    let caster = GpuCaster::new(&setup.gpu, &shadow.caster).unwrap();
    let (name, light, view) = cases(&shadow).swap_remove(0);
    let options = GpuSilhouetteOptions::for_method(Method::ZFail);
    let (_, fitting) = gpu_volume(&setup, &caster, &light, &options);
    let needed = fitting.status.needed;
    assert!(needed > 0);
    for capacity in [needed - 1, needed / 2, 0] {
        let output = setup.pipelines.output(&setup.gpu, &caster, capacity).unwrap();
        setup.pipelines.run(&setup.gpu, &caster, &output, &light, &options).unwrap();
        let status = output.read_status(&setup.gpu).unwrap();
        assert!(status.overflowed, "{name}, capacity {capacity}: {status:?}");
        assert_eq!((status.needed, status.index_count, status.capacity), (needed, 0, capacity));
        let frame = setup
            .renderer
            .render_gpu_silhouette(
                &setup.gpu,
                WIDTH,
                HEIGHT,
                &shadow.scene(&view, light),
                &caster,
                &output,
                Method::ZFail,
            )
            .unwrap();
        assert!(frame.stencil.iter().all(|&s| s == 0), "{name}, capacity {capacity}: nothing is drawn");
    }
    // Exactly enough room fits.
    let output = setup.pipelines.output(&setup.gpu, &caster, needed).unwrap();
    setup.pipelines.run(&setup.gpu, &caster, &output, &light, &options).unwrap();
    let status = output.read_status(&setup.gpu).unwrap();
    assert!(!status.overflowed && status.index_count == needed, "{status:?}");
}

/// Timestamp queries around the compute pass: a positive GPU time on a device that has them,
/// `None` on one created without them.
#[test]
fn gpu_silhouette_time_from_timestamp_queries() {
    let Some(setup) = setup() else { return };
    let shadow = fixture("bunny.obj");
    let light = lights(&shadow)[0].1;
    let options = GpuSilhouetteOptions::for_method(Method::ZFail);
    let untimed = GpuCaster::new(&setup.gpu, &shadow.caster).unwrap();
    let output = setup.pipelines.output(&setup.gpu, &untimed, CAPACITY).unwrap();
    if !setup.gpu.device.features().contains(wgpu::Features::TIMESTAMP_QUERY) {
        assert_eq!(setup.pipelines.time(&setup.gpu, &untimed, &output, &light, &options).unwrap(), None);
    }
    let gpu = Gpu::with_features(wgpu::Features::TIMESTAMP_QUERY).unwrap();
    let pipelines = SilhouettePipelines::new(&gpu).unwrap();
    let caster = GpuCaster::new(&gpu, &shadow.caster).unwrap();
    let output = pipelines.output(&gpu, &caster, CAPACITY).unwrap();
    let time = pipelines.time(&gpu, &caster, &output, &light, &options).unwrap();
    if gpu.device.features().contains(wgpu::Features::TIMESTAMP_QUERY) {
        let ms = time.expect("a time where the device has timestamp queries");
        assert!(ms > 0.0 && ms.is_finite(), "{ms}");
        eprintln!("bunny, z-fail: GPU silhouette {ms:.3} ms on {}", gpu.info.name);
        // The timed run builds the same volume.
        let status = output.read_status(&gpu).unwrap();
        assert!(!status.overflowed && status.index_count > 0);
    } else {
        assert_eq!(time, None);
    }
}

/// One-sided casting on an open mesh is refused, as on the CPU.
#[test]
fn one_sided_casting_on_an_open_mesh_is_refused() {
    let Some(setup) = setup() else { return };
    let shadow = fixture("elephant-with-holes.off");
    let caster = GpuCaster::new(&setup.gpu, &shadow.caster).unwrap();
    let output = setup.pipelines.output(&setup.gpu, &caster, 16).unwrap();
    let light = lights(&shadow)[0].1;
    let options = GpuSilhouetteOptions { casting: Casting::BackFaces, caps: Caps::ZFail };
    match setup.pipelines.run(&setup.gpu, &caster, &output, &light, &options) {
        Err(GpuSilhouetteError::NotClosed(counts)) => assert!(counts.boundary > 0),
        other => panic!("expected NotClosed, got {other:?}"),
    }
}

fn check_command(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_shadow-volume-wgpu")).arg("check").args(args).output().unwrap()
}

/// `check MESH --light ... --gpu-silhouette --json`: per light, the stencil's agreement, the
/// facing bits, the silhouette records and closure, and exit 0 when all pass.
#[test]
fn check_command_reports_agreement_per_light() {
    if setup().is_none() {
        return;
    }
    let bunny = format!("{}/../fixtures/bunny.obj", env!("CARGO_MANIFEST_DIR"));
    let out = check_command(&[
        &bunny,
        "--light",
        "point:0.1,0.4,0.2",
        "--light",
        "dir:0.45,-1,-0.3",
        "--gpu-silhouette",
        "--json",
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(0), "{stdout}{}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.trim_end().ends_with("\"pass\":true}"), "{stdout}");
    assert_eq!(stdout.matches("\"closed\":true").count(), 2, "{stdout}");
    assert_eq!(stdout.matches("\"silhouette_equal\":true").count(), 2, "{stdout}");
    assert_eq!(stdout.matches("\"gpu_ms\":").count(), 2, "{stdout}");
    for agreement in stdout.split("\"agreement\":").skip(1) {
        let value: f64 = agreement.split(',').next().unwrap().parse().unwrap();
        assert!(value >= 0.999, "{stdout}");
    }
    // Text, the CPU-built volume drawn.
    let out = check_command(&[&bunny, "--light", "point:0.1,0.4,0.2"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(0), "{stdout}");
    assert!(
        stdout.starts_with("point:0.1,0.4,0.2: stencil identical to the CPU rasterizer at ")
            && stdout.contains("volume closed"),
        "{stdout}"
    );
}

/// Usage errors and unreadable meshes exit 2 with a message, before any GPU work.
#[test]
fn check_command_refuses_bad_arguments() {
    for (args, message) in [
        (&["m.obj"][..], "give at least one --light"),
        (&["m.obj", "--light", "spot:0,1,0"][..], "unknown kind \"spot\""),
        (&["/nonexistent/mesh.obj", "--light", "point:0,1,0"][..], "/nonexistent/mesh.obj"),
    ] {
        let out = check_command(args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(message), "{args:?}: {stderr}");
    }
}
