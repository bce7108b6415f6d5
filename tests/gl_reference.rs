//! The CPU stencil rasterizer against real OpenGL: Mesa's llvmpipe (software, through EGL
//! surfaceless) renders the same clip-space triangles with the same state, and the stencil
//! buffers are compared.
//!
//! The reference renderer is the C program in `tests/opengl/`, built here with
//! `tests/opengl/build.sh` (gcc, EGL and OpenGL development files; `.ci/install-gl` installs
//! them). When it cannot be built or finds no llvmpipe context, the tests print a notice and
//! pass on a developer's machine, but FAIL when the environment variable `CI` is set, so CI
//! never silently skips the comparison.
//!
//! Both sides get bit-identical input: every vertex is multiplied by the view-projection
//! matrix once, here, and the clip-space `Vec4`s are handed to the crate's `rasterize` and,
//! as raw f32, to GL's pass-through vertex shader.
//!
//! What differs, and why (each differing pixel is classified by [`Sensitivity`]):
//! - Depth ties. A z-fail near cap is the caster's own triangle, drawn again with its vertices
//!   in another order. llvmpipe sets up its f32 depth plane from that order, so the cap's depth
//!   is a few 1e-7 off the depth pass's, with a sign that is linear over the triangle; the CPU
//!   (f64 plane, rounded once) reproduces the stored depth, so the strict test fails there.
//! - Edges of triangles llvmpipe clips at the viewport (it has no x/y guard band): the new
//!   vertex is rounded off the edge, so a centre within ~1/256 px of that edge may flip.
#![cfg(all(feature = "truth", feature = "obj"))]

#[path = "opengl/common.rs"]
mod common;

use common::{Agreement, Draw, Scene, Sensitivity, gl, run_gl};
use glam::{Vec3, Vec4};
use shadow_volume::Light;
use shadow_volume::caster::{ShadowCaster, VolumeOptions, VolumeScratch};
use shadow_volume::mesh::{Mesh, load_path, shapes, weld};
use shadow_volume::verify::compare::{Method, ProjectionKind, View, depth_pass, volume_pass, volume_state};
use shadow_volume::verify::raster::{
    ClipControl, CompareFunc, Framebuffer, RasterState, StencilFace, StencilOp, project,
};
use shadow_volume::verify::run::{default_camera, default_ground_y, default_light, ground_quad};
use shadow_volume::volume::{Caps, VolumeBuffers};

// ---------------------------------------------------------------------------------------------
// Shadow-volume scenes.

fn fixture(name: &str) -> Mesh {
    let raw = load_path(format!("{}/fixtures/{name}", env!("CARGO_MANIFEST_DIR"))).unwrap();
    weld::weld(&raw, weld::Weld::Exact).unwrap().mesh
}

fn expand(clip: &[Vec4], indices: &[u32]) -> Vec<[Vec4; 3]> {
    indices.chunks_exact(3).map(|t| [0, 1, 2].map(|k| clip[t[k] as usize])).collect()
}

/// The scene a verification run draws: the mesh on a ground quad into depth, then its volume
/// into the stencil, with the crate's own states for `view` and `method`.
fn volume_scene(
    caster: &ShadowCaster,
    ground: Option<&Mesh>,
    light: &Light,
    view: &View,
    method: Method,
) -> (Scene, Mesh, VolumeBuffers) {
    let scene_mesh = match ground {
        Some(ground) => Mesh::merge(&[caster.mesh().clone(), ground.clone()]).unwrap(),
        None => caster.mesh().clone(),
    };
    let vp = view.view_projection();
    let clip: Vec<Vec4> = scene_mesh.positions().iter().map(|p| vp * p.extend(1.0)).collect();
    let indices: Vec<u32> = scene_mesh.triangles().iter().flatten().copied().collect();
    let caps = if method == Method::ZPass { Caps::ZPass } else { Caps::ZFail };
    let mut volume = VolumeBuffers::new();
    // Compact far caps (not the library default), so that llvmpipe checks them too.
    let options = VolumeOptions { caps, far_cap: shadow_volume::volume::FarCap::Compact, ..Default::default() };
    caster.build(light, &options, &mut VolumeScratch::new(), &mut volume).unwrap();
    let ranges = volume.ranges();
    let range = if method == Method::ZPass { ranges.zpass() } else { ranges.zfail() };
    let volume_clip = project(vp, volume.vertices());
    let scene = Scene {
        width: view.width,
        height: view.height,
        clip_control: view.clip_control(),
        depth_clamp: view.kind == ProjectionKind::DepthClamp,
        clear_depth: view.clear_depth(),
        clear_stencil: 0,
        draws: vec![
            Draw { state: view.depth_state(), tris: expand(&clip, &indices) },
            Draw { state: volume_state(view, method), tris: expand(&volume_clip, &volume.indices()[range]) },
        ],
    };
    (scene, scene_mesh, volume)
}

struct Case {
    name: String,
    view: View,
    scene: Scene,
}

/// Lights and cameras around `mesh`: a point light above, a directional light, a point light
/// at the centre of the bounds (inside the bunny and elephant), and a camera from outside
/// plus one inside the shadow (where z-pass goes wrong against truth but must still agree
/// with GL), each with all three far-plane remedies and both methods.
fn cases(name: &str, mesh: &Mesh, width: u32, height: u32) -> Vec<Case> {
    let caster = ShadowCaster::new(mesh);
    let bounds = mesh.bounds();
    let radius = bounds.size().length() * 0.5;
    let ground = ground_quad(bounds.center(), radius * 60.0, default_ground_y(&bounds)).unwrap();
    let lights = [
        ("point", default_light(&bounds).unwrap()),
        ("directional", Light::directional(Vec3::new(0.45, -1.0, -0.3)).unwrap()),
        ("inside", Light::point(bounds.center() + Vec3::new(0.013, 0.021, -0.007) * radius).unwrap()),
    ];
    let (eye, target) = default_camera(&bounds);
    let mut out = Vec::new();
    for (li, (lname, light)) in lights.iter().enumerate() {
        // In the shadow: below the mesh, on the far side from the light.
        let away = (bounds.center() - light.homogeneous().truncate() * light.homogeneous().w).normalize_or(Vec3::Y);
        let away = if light.is_directional() { -light.homogeneous().truncate().normalize() } else { away };
        let shadow_eye = bounds.center() + away * radius * 1.4 + Vec3::new(0.11, 0.0, 0.07) * radius;
        let cameras =
            [("outside", eye, target), ("in-shadow", shadow_eye, bounds.center() + Vec3::new(0.3, -1.0, 0.2) * radius)];
        for (ci, (cname, eye, target)) in cameras.iter().enumerate() {
            for (ki, kind) in [ProjectionKind::ReverseZ, ProjectionKind::GlInfinite, ProjectionKind::DepthClamp]
                .into_iter()
                .enumerate()
            {
                // Vary the field of view a little so pixel grids do not line up between cases.
                let fov = 0.75 + 0.05 * (li * 6 + ci * 3 + ki) as f32 / 18.0;
                let view =
                    View::look_at(*eye, *target, Vec3::Y, fov, radius * 0.05, radius * 400.0, kind, width, height);
                for method in [Method::ZPass, Method::ZFail] {
                    let (scene, _, _) = volume_scene(&caster, Some(&ground), light, &view, method);
                    out.push(Case {
                        name: format!("{name} {lname} light, {cname} camera, {kind:?} {method:?}"),
                        view,
                        scene,
                    });
                }
            }
        }
    }
    out
}

/// The index of `case` in `cases`.
fn gross_index(cases: &[Case], case: &Case) -> usize {
    cases.iter().position(|c| std::ptr::eq(c, case)).unwrap_or(usize::MAX)
}

/// Differences allowed between CPU and GL stencils, as a fraction of all pixels. Every one must
/// also be explained by a depth tie or an edge (see [`Sensitivity`]).
const MAX_DIFFER_FRACTION: f64 = 1e-3;

fn compare_cases(label: &str, cases: &[Case]) {
    compare_cases_showing(label, cases, 1.0 / 20.0, &[]);
}

/// [`compare_cases`], asking that at least `shadowed_fraction` of all pixels be in shadow on
/// the CPU (so that agreement is not vacuous), and that the cases whose masks differ grossly
/// be exactly `known` (indices into `cases`, each a documented open finding).
fn compare_cases_showing(label: &str, cases: &[Case], shadowed_fraction: f64, known: &[usize]) {
    let Some(exe) = gl() else { return };
    let scenes: Vec<&Scene> = cases.iter().map(|c| &c.scene).collect();
    let gl_images = run_gl(exe, &scenes).unwrap();
    let mut total = Agreement::default();
    let mut shadowed = 0usize;
    let mut gross = Vec::new();
    for (case, gl) in cases.iter().zip(&gl_images) {
        let cpu = case.scene.cpu();
        let n = cpu.stencil.len();
        // Perturbed renders only where there is something to explain.
        let sens = if cpu.stencil == gl.stencil {
            Sensitivity { tie: vec![false; n], edge: vec![false; n] }
        } else {
            Sensitivity::of(&case.scene, &cpu)
        };
        let a = Agreement::of(case.view.width, case.view.height, &cpu, gl, &sens);
        shadowed += cpu.stencil.iter().filter(|&&s| s != 0).count();
        if a.differ() > 0 {
            eprintln!(
                "{}: stencil differs at {} of {} px (ties {}, edges {}, unexplained {}), masks at {} (gross {})",
                case.name,
                a.differ(),
                a.pixels,
                a.differ_tie,
                a.differ_edge,
                a.differ_unexplained,
                a.mask_differ,
                a.mask_gross
            );
        }
        let index = gross_index(cases, case);
        if a.mask_gross > 0 {
            gross.push((index, format!("{}: {a:?}", case.name)));
        }
        // The totals (and their 0.1% bound) are over the scenes that are not open findings.
        if !known.contains(&index) {
            total.add(&a);
        }
    }
    eprintln!(
        "{label}: {} scenes, {} px ({} shadowed on the CPU); stencil exact at {} ({:.3}%), differs at {} \
         (depth ties {}, edges {}, unexplained {}); masks differ at {}; depth exact at {}, within 1e-6 at {}",
        cases.len(),
        total.pixels,
        shadowed,
        total.stencil_exact,
        100.0 * total.stencil_exact as f64 / total.pixels as f64,
        total.differ(),
        total.differ_tie,
        total.differ_edge,
        total.differ_unexplained,
        total.mask_differ,
        total.depth_exact,
        total.depth_close,
    );
    let found: Vec<usize> = gross.iter().map(|(k, _)| *k).collect();
    let listed: Vec<&str> = gross.iter().map(|(_, text)| text.as_str()).collect();
    assert_eq!(
        found,
        known,
        "{label}: the scenes whose shadow masks differ away from ties and mask boundaries (of {}):\n{}",
        cases.len(),
        listed.join("\n")
    );
    assert!(
        shadowed as f64 > total.pixels as f64 * shadowed_fraction,
        "{label}: the scenes show shadows ({shadowed} px)"
    );
    let untied = (total.differ() - total.differ_tie) as f64 / total.pixels as f64;
    assert!(
        untied < MAX_DIFFER_FRACTION,
        "{label}: {:.4}% of stencil pixels differ away from ties: {total:?}",
        100.0 * untied
    );
}

/// The point-light cases draw compact far caps (asked for in `volume_scene`), so llvmpipe checks
/// those; the light inside the caster falls back to the full cap.
#[test]
fn point_light_cases_draw_compact_far_caps() {
    use shadow_volume::volume::{FarCap, FarCapFallback};
    for mesh in [fixture("bunny.obj"), fixture("elephant.off"), shapes::torus(1.0, 0.35, 48, 24)] {
        let caster = ShadowCaster::new(&mesh);
        let bounds = mesh.bounds();
        let inside = Light::point(bounds.center() + Vec3::new(0.013, 0.021, -0.007) * bounds.size().length() * 0.5);
        let build = |light: &Light| {
            let mut volume = VolumeBuffers::new();
            let options = VolumeOptions { far_cap: FarCap::Compact, ..Default::default() };
            caster.build(light, &options, &mut VolumeScratch::new(), &mut volume).unwrap()
        };
        let stats = build(&default_light(&bounds).unwrap());
        assert_eq!(stats.far_cap, Some(FarCap::Compact), "{stats:?}");
        let stats = build(&inside.unwrap());
        assert_eq!((stats.far_cap, stats.far_cap_fallback), (Some(FarCap::Full), Some(FarCapFallback::NotOneSided)));
    }
}

#[test]
fn bunny_volumes_match_llvmpipe() {
    compare_cases("bunny", &cases("bunny", &fixture("bunny.obj"), 160, 120));
}

#[test]
fn elephant_volumes_match_llvmpipe() {
    compare_cases("elephant", &cases("elephant", &fixture("elephant.off"), 160, 120));
}

#[test]
fn torus_volumes_match_llvmpipe() {
    compare_cases("torus", &cases("torus", &shapes::torus(1.0, 0.35, 48, 24), 160, 120));
}

/// Issue 10's lights at awkward places: exactly on an edge and at a vertex of the cube [0, 1]³.
/// Faces whose plane holds the light cast nothing, so no far vertex is `(0, 0, 0, 0)` (which real
/// GL cannot clip), GL draws what the CPU does, and GL's shadow matches ray-traced truth. (Before,
/// GL agreed with the CPU on a wrong stencil: the agreement alone cannot catch this.)
#[test]
fn degenerate_light_volumes_match_llvmpipe_and_truth() {
    use shadow_volume::verify::compare::compare;
    use shadow_volume::verify::raster::ClipControl;
    use shadow_volume::verify::truth::{DepthRange, RayScene, TruthParams, shadow_truth};

    let cube = shapes::cuboid(Vec3::ZERO, Vec3::ONE);
    let mut out = Vec::new();
    let mut truths = Vec::new();
    for (name, light) in [("light on an edge", Vec3::new(0.5, 1.0, 1.0)), ("light at a vertex", Vec3::ONE)] {
        let caster = ShadowCaster::new(&cube);
        let bounds = cube.bounds();
        let ground = ground_quad(bounds.center(), 60.0, default_ground_y(&bounds)).unwrap();
        let light = Light::point(light).unwrap();
        let (eye, target) = default_camera(&bounds);
        for kind in [ProjectionKind::ReverseZ, ProjectionKind::GlInfinite, ProjectionKind::DepthClamp] {
            let view = View::look_at(eye, target, Vec3::Y, 0.8, 0.05, 400.0, kind, 160, 120);
            for method in [Method::ZPass, Method::ZFail] {
                let (scene, scene_mesh, volume) = volume_scene(&caster, Some(&ground), &light, &view, method);
                assert!(volume.vertices().iter().all(|v| *v != [0.0; 4]), "{name}: a (0, 0, 0, 0) vertex");
                let rays = RayScene::new(scene_mesh.positions(), scene_mesh.triangles()).unwrap();
                let depth_range = if view.clip_control() == ClipControl::NegOneToOne {
                    DepthRange::NegOneToOne
                } else {
                    DepthRange::ZeroToOne
                };
                let params = TruthParams {
                    inverse_view_projection: view.view_projection().inverse(),
                    depth_range,
                    width: view.width,
                    height: view.height,
                    light: light.homogeneous(),
                };
                truths.push(shadow_truth(&rays, &params).unwrap());
                out.push(Case { name: format!("cube, {name}, {kind:?} {method:?}"), view, scene });
            }
        }
    }
    compare_cases("degenerate lights", &out);
    let Some(exe) = gl() else { return };
    let scenes: Vec<&Scene> = out.iter().map(|c| &c.scene).collect();
    for ((case, truth), gl) in out.iter().zip(&truths).zip(&run_gl(exe, &scenes).unwrap()) {
        let pixels = truth.pixels();
        let mask: Vec<bool> = gl.stencil.iter().zip(pixels).map(|(&s, p)| s != 0 || p.back_facing_light).collect();
        let truth_mask: Vec<Option<bool>> = pixels.iter().map(|p| p.covered.then_some(p.shadowed)).collect();
        let (figures, _, _) = compare(case.view.width, case.view.height, &mask, &truth_mask);
        assert_eq!(figures.gross, 0, "{}: GL's shadow against truth: {figures:?}", case.name);
    }
}

/// Issue 10's stress generators through real GL: a fixed sample of closed meshes (coplanar
/// staircases, slivers, needles, 1e-6 noise, offsets to 1e7 and scales to 1e-4) under
/// adversarial lights (at a vertex, on an edge or face, in a face's plane, inside, 1e7 away,
/// directional) and cameras (outside, in the volume, cut by the near plane, in the caster),
/// each drawn with both methods. llvmpipe's stencil must equal the CPU rasterizer's under the
/// same rule as the fixtures: no gross mask difference, and differences only at depth ties
/// (at most 0.1% elsewhere, each explained by an edge). Deterministic: one seed.
///
/// Open finding (z-fail; listed rather than hidden: the test fails when any other scene
/// differs, and when this one is fixed):
/// - case 59, sample 29: camera inside the caster (documented behaviour: no method is right
///   there), a light 2e7 away (2,790 gross px).
///
/// Cases 19 (a tetrahedron, camera in the volume, depth clamp: 1,380 gross px) and 49 (a light
/// within rounding of a face's plane, near plane cutting the volume: 1,033) differed before the
/// facing band (`facing::IN_PLANE_BAND`); with it they agree.
#[cfg(feature = "proptest")]
#[test]
fn stress_sample_matches_llvmpipe() {
    use proptest::prelude::{Just, Strategy};
    use proptest::strategy::ValueTree;
    use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};
    use shadow_volume::testing;

    const SAMPLES: usize = 30;
    let seed = TestRng::from_seed(RngAlgorithm::ChaCha, &[10; 32]);
    let mut runner = TestRunner::new_with_rng(Config::default(), seed);
    let scene = testing::closed_mesh()
        .prop_flat_map(|mesh| {
            let light = testing::adversarial_light(&mesh);
            (Just(mesh), light)
        })
        .prop_flat_map(|(mesh, light)| {
            let camera = testing::adversarial_camera(&mesh, &light);
            (Just(mesh), Just(light), camera)
        });
    let (mut cases, mut places, mut lit) = (Vec::new(), std::collections::BTreeMap::new(), 0);
    for sample in 0..SAMPLES {
        let (mesh, light, (view, place)) = scene.new_tree(&mut runner).unwrap().current();
        let caster = ShadowCaster::new(&mesh);
        // The ground as `testing::check_stencil` sets it: under the mesh, when the light is above.
        let bounds = mesh.bounds();
        let ground_y = default_ground_y(&bounds);
        let l = light.homogeneous();
        let above = if light.is_directional() { l.y > 0.0 } else { l.y > ground_y };
        let extent = bounds.size().max_element().max(f32::MIN_POSITIVE) * 60.0;
        let ground = above.then(|| ground_quad(bounds.center(), extent, ground_y)).and_then(Result::ok);
        *places.entry(format!("{place:?}")).or_insert(0) += 1;
        for method in [Method::ZPass, Method::ZFail] {
            let (scene, _, _) = volume_scene(&caster, ground.as_ref(), &light, &view, method);
            lit += scene.cpu().stencil.iter().any(|&s| s != 0) as usize;
            let name = format!(
                "stress sample {sample}: {} triangles, {light:?}, {place:?} camera, {:?} {method:?}",
                mesh.triangles().len(),
                view.kind
            );
            cases.push(Case { name, view, scene });
        }
    }
    eprintln!("stress sample: {} scenes; cameras {places:?}; {lit} with some shadow", cases.len());
    assert!(lit * 4 >= cases.len(), "most sampled scenes show no shadow ({lit} of {})", cases.len());
    compare_cases_showing("stress sample", &cases, 0.0, &[59]);
}

/// The scenes above are what `verify` draws: the same stencil from the crate's own passes.
#[test]
fn scenes_are_what_the_verify_passes_draw() {
    let mesh = shapes::torus(1.0, 0.35, 24, 12);
    let caster = ShadowCaster::new(&mesh);
    let bounds = mesh.bounds();
    let ground = ground_quad(bounds.center(), 50.0, default_ground_y(&bounds)).unwrap();
    let (eye, target) = default_camera(&bounds);
    for kind in [ProjectionKind::ReverseZ, ProjectionKind::GlInfinite, ProjectionKind::DepthClamp] {
        let view = View::look_at(eye, target, Vec3::Y, 0.8, 0.05, 400.0, kind, 64, 48);
        for method in [Method::ZPass, Method::ZFail] {
            let (scene, scene_mesh, volume) =
                volume_scene(&caster, Some(&ground), &default_light(&bounds).unwrap(), &view, method);
            let mut fb = Framebuffer::new(64, 48).unwrap();
            let indices: Vec<u32> = scene_mesh.triangles().iter().flatten().copied().collect();
            depth_pass(&mut fb, &view, scene_mesh.positions(), &indices).unwrap();
            volume_pass(&mut fb, &view, &volume, method).unwrap();
            let ours = scene.cpu();
            assert_eq!(fb.stencil(), &ours.stencil[..], "{kind:?} {method:?}");
            assert!(ours.stencil.iter().any(|&s| s != 0), "{kind:?} {method:?} shows a shadow");
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Bit-exact scenes: no depth can tie within rounding, so every pixel must match.

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f32 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (self.0 >> 40) as f32 / (1u64 << 24) as f32
    }
    fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.next()
    }
}

/// How far out random vertices go, in NDC. llvmpipe clips at the viewport itself (no guard band
/// for x and y): a clipped triangle's new vertex is rounded off its edge and snaps up to 1/256 px
/// away, so pixel centres near such edges can flip. On screen nothing is clipped.
const SPREAD: f32 = 1.0;

/// A clip-space vertex at NDC `(x, y)` and window depth `depth`, with clip `w`.
fn at(x: f32, y: f32, depth: f32, w: f32, clip: ClipControl) -> Vec4 {
    let z = if clip == ClipControl::NegOneToOne { 2.0 * depth - 1.0 } else { depth };
    Vec4::new(x * w, y * w, z * w, w)
}

/// Random triangles of constant window depth (z/w is the same at all three vertices, so depth
/// planes are flat and exact in any precision) at levels 1/64 apart, perspective `w` per vertex,
/// some vertices exactly on pixel centres (fill-rule ties), all on screen. A jittered grid
/// tiles the screen for the depth pass (shared edges), large triangles go over it, and a
/// "volume" draw of both windings runs distinct stencil ops per face and depth outcome.
fn exact_scene(seed: u64, width: u32, height: u32, clip: ClipControl, depth_clamp: bool, reverse: bool) -> Scene {
    let mut rng = Rng(seed);
    // Levels strictly inside (0, 1); with depth clamp also beyond, to be clamped to 0 or 1.
    let level = |rng: &mut Rng| {
        let k = (rng.next() * 62.0) as i32 + 1;
        if depth_clamp && rng.next() < 0.15 { if rng.next() < 0.5 { -0.25 } else { 1.25 } } else { k as f32 / 64.0 }
    };
    let vertex = |rng: &mut Rng, spread: f32| {
        let (mut x, mut y) = (rng.range(-spread, spread), rng.range(-spread, spread));
        if rng.next() < 0.3 {
            // Snap to a pixel centre: exact in f32 for power-of-two sizes.
            x = (((x + 1.0) * 0.5 * width as f32).floor() + 0.5) / width as f32 * 2.0 - 1.0;
            y = (((y + 1.0) * 0.5 * height as f32).floor() + 0.5) / height as f32 * 2.0 - 1.0;
        }
        (x, y, rng.range(0.5, 3.0))
    };
    // Depth pass: a jittered 6×5 grid over the screen, then large triangles on top.
    let (gx, gy) = (6, 5);
    let mut grid = Vec::new();
    for j in 0..=gy {
        for i in 0..=gx {
            let jitter =
                |rng: &mut Rng, k: usize, n: usize| if k == 0 || k == n { 0.0 } else { rng.range(-0.12, 0.12) };
            let x = -1.0 + 2.0 * i as f32 / gx as f32 + jitter(&mut rng, i, gx);
            let y = -1.0 + 2.0 * j as f32 / gy as f32 + jitter(&mut rng, j, gy);
            grid.push((x, y, rng.range(0.5, 3.0)));
        }
    }
    let mut depth_tris = Vec::new();
    for j in 0..gy {
        for i in 0..gx {
            let c = |di: usize, dj: usize| grid[(j + dj) * (gx + 1) + i + di];
            for tri in [[c(0, 0), c(1, 0), c(1, 1)], [c(0, 0), c(1, 1), c(0, 1)]] {
                let d = level(&mut rng);
                depth_tris.push(tri.map(|(x, y, w)| at(x, y, d, w, clip)));
            }
        }
    }
    for _ in 0..12 {
        let d = level(&mut rng);
        depth_tris.push([(); 3].map(|_| vertex(&mut rng, SPREAD)).map(|(x, y, w)| at(x, y, d, w, clip)));
    }
    let mut volume_tris = Vec::new();
    for _ in 0..60 {
        let d = level(&mut rng) + 0.5 / 64.0; // between the scene's levels: never equal to one
        volume_tris.push([(); 3].map(|_| vertex(&mut rng, SPREAD)).map(|(x, y, w)| at(x, y, d, w, clip)));
    }
    let depth_state = RasterState::new()
        .with_depth_test(true)
        .with_depth_func(if reverse { CompareFunc::Greater } else { CompareFunc::Less })
        .with_depth_clamp(depth_clamp)
        .with_clip_control(clip);
    let face = |dpfail, dppass| StencilFace { dpfail, dppass, ..StencilFace::default() };
    let volume_state = depth_state
        .with_depth_write(false)
        .with_stencil_test(true)
        .with_stencil_front(face(StencilOp::Invert, StencilOp::IncrWrap))
        .with_stencil_back(face(StencilOp::Incr, StencilOp::DecrWrap));
    Scene {
        width,
        height,
        clip_control: clip,
        depth_clamp,
        clear_depth: if reverse { 0.0 } else { 1.0 },
        clear_stencil: 0,
        draws: vec![Draw { state: depth_state, tris: depth_tris }, Draw { state: volume_state, tris: volume_tris }],
    }
}

/// Largest depth difference allowed in the flat scenes, in f32 ulps.
const MAX_FLAT_DEPTH_ULPS: u32 = 8;

#[test]
fn flat_scenes_match_llvmpipe_bit_for_bit() {
    let Some(exe) = gl() else { return };
    let mut scenes = Vec::new();
    for (k, (clip, clamp, reverse)) in [
        (ClipControl::ZeroToOne, false, false),
        (ClipControl::ZeroToOne, false, true),
        (ClipControl::NegOneToOne, false, false),
        (ClipControl::ZeroToOne, true, false),
        (ClipControl::NegOneToOne, true, true),
    ]
    .into_iter()
    .enumerate()
    {
        for (s, (w, h)) in [(256, 128), (200, 150), (64, 64)].into_iter().enumerate() {
            scenes.push(exact_scene(1000 + 10 * k as u64 + s as u64, w, h, clip, clamp, reverse));
        }
    }
    let refs: Vec<&Scene> = scenes.iter().collect();
    let gl_images = run_gl(exe, &refs).unwrap();
    let (mut pixels, mut nonzero, mut max_ulps) = (0, 0, 0);
    for (i, (scene, gl)) in scenes.iter().zip(&gl_images).enumerate() {
        let cpu = scene.cpu();
        let bad: Vec<usize> = (0..cpu.stencil.len()).filter(|&p| cpu.stencil[p] != gl.stencil[p]).collect();
        let w = scene.width as usize;
        let first: Vec<_> = bad.iter().take(8).map(|&p| (p % w, p / w, cpu.stencil[p], gl.stencil[p])).collect();
        assert!(bad.is_empty(), "scene {i}: stencil differs at {} px; (x, y, cpu, gl): {first:?}", bad.len());
        // Depth only nearly: z = depth · w is rounded, so z/w differs from the level by an ulp or
        // so per vertex and each side interpolates that in its own precision.
        let ulps =
            (0..cpu.depth.len()).map(|p| cpu.depth[p].to_bits().abs_diff(gl.depth[p].to_bits())).max().unwrap_or(0);
        max_ulps = max_ulps.max(ulps);
        assert!(ulps <= MAX_FLAT_DEPTH_ULPS, "scene {i}: depth differs by {ulps} ulps");
        pixels += cpu.stencil.len();
        nonzero += cpu.stencil.iter().filter(|&&s| s != 0).count();
    }
    eprintln!(
        "flat scenes: {} scenes, {pixels} px, stencil bit-identical ({nonzero} px nonzero), depth within {max_ulps} ulps",
        scenes.len()
    );
    assert!(nonzero > pixels / 4, "the volumes reach the stencil ({nonzero} of {pixels} px)");
}

/// The same comparison on meshes outside the repository, named by
/// `SHADOW_VOLUME_GL_MESHES=a.off:b.obj` (run with `--ignored`).
#[test]
#[ignore = "needs SHADOW_VOLUME_GL_MESHES, a ':'-separated list of mesh files"]
fn external_meshes_match_llvmpipe() {
    let list = std::env::var("SHADOW_VOLUME_GL_MESHES").expect("set SHADOW_VOLUME_GL_MESHES to mesh paths");
    for path in list.split(':').filter(|p| !p.is_empty()) {
        let raw = load_path(path).unwrap();
        let mesh = weld::weld(&raw, weld::Weld::Exact).unwrap().mesh;
        let name = std::path::Path::new(path).file_name().unwrap().to_string_lossy().into_owned();
        compare_cases(&name, &cases(&name, &mesh, 160, 120));
    }
}

/// `tests/stress.rs`'s light exactly on a thin box's bottom face, on llvmpipe. Whole far
/// edges 179.7° wide made GL, like the CPU rasterizer, shadow the ground just below the sides
/// under depth clamp and a finite far plane (the clipper's vertex where such an edge crosses
/// w = 0 has noise for depth): 1,565 pixels on the CPU and 404 on llvmpipe, when the GPU layout
/// kept them whole. Both layouts now split them (the GPU layout with per-light extra far
/// vertices, which the reference shader extrudes like the others), and give GL the true
/// shadow: the 6 pixels truth shadows, and GL 2 of them (`docs/precision.md`).
#[test]
fn a_light_on_a_thin_boxs_face_gets_split_far_edges_in_both_layouts_on_llvmpipe() {
    use shadow_volume::volume::VolumeIndexBuffer;
    let caster = ShadowCaster::new(&shapes::cuboid(
        Vec3::new(1.3493937, 0.0, 0.0),
        Vec3::new(5.349394, 0.009838603, 0.009838603),
    ));
    let light = Light::point(Vec3::new(3.3493938, 0.0, 0.0049193017)).unwrap();
    #[rustfmt::skip]
    let view = View {
        view: glam::Mat4::from_cols_array(&[
            0.7873748, -0.35417646, 0.50457895, 0.0, 0.0, 0.81849116, 0.57451916, 0.0,
            -0.61647457, -0.4523619, 0.6444593, 0.0, -2.6341958, 1.1844753, -8.096069, 1.0,
        ]),
        projection: glam::Mat4::from_cols_array(&[
            1.3728657, 0.0, 0.0, 0.0, 0.0, 1.8304876, 0.0, 0.0,
            0.0, 0.0, -1.000125, -1.0, 0.0, 0.0, -0.100013115, 0.0,
        ]),
        kind: ProjectionKind::DepthClamp,
        width: 96,
        height: 72,
    };
    let bounds = caster.mesh().bounds();
    let ground = ground_quad(bounds.center(), bounds.size().max_element() * 60.0, default_ground_y(&bounds)).unwrap();
    let (cpu_layout, _, _) = volume_scene(&caster, Some(&ground), &light, &view, Method::ZFail);
    // The same scene with the GPU layout's volume, as its reference shader extrudes it.
    let mut gpu = VolumeIndexBuffer::new();
    let options = VolumeOptions { far_cap: shadow_volume::volume::FarCap::Compact, ..VolumeOptions::zfail() };
    let stats = caster.build_indices(&light, &options, &mut VolumeScratch::new(), &mut gpu).unwrap();
    assert!(stats.far_edges_split > 0 && gpu.extra_vertices().len() == stats.far_edges_split, "{stats:?}");
    let shared = caster.to_extrusion_vertices();
    let count = (shared.vertices().len() + gpu.extra_vertices().len()) as u32;
    let shaded: Vec<_> = (0..count).map(|i| shared.shade_with_extra(i, gpu.extra_vertices(), &light)).collect();
    let clip = project(view.view_projection(), &shaded);
    let gpu_layout = Scene {
        draws: vec![
            Draw { state: cpu_layout.draws[0].state, tris: cpu_layout.draws[0].tris.clone() },
            Draw { state: cpu_layout.draws[1].state, tris: expand(&clip, &gpu.indices()[gpu.ranges().zfail()]) },
        ],
        ..cpu_layout
    };
    let shadowed = |stencil: &[u8]| stencil.iter().filter(|&&s| s != 0).count();
    let (cpu_layout_cpu, gpu_layout_cpu) = (cpu_layout.cpu().stencil, gpu_layout.cpu().stencil);
    assert_eq!(cpu_layout_cpu, gpu_layout_cpu, "the layouts draw the same volume");
    assert!(shadowed(&gpu_layout_cpu) <= 8, "GPU layout on the CPU rasterizer: {}", shadowed(&gpu_layout_cpu));
    let Some(exe) = gl() else { return };
    let images = run_gl(exe, &[&cpu_layout, &gpu_layout]).unwrap();
    let (cpu_layout_gl, gpu_layout_gl) = (shadowed(&images[0].stencil), shadowed(&images[1].stencil));
    eprintln!(
        "thin box: shadowed pixels, CPU rasterizer {}; GL: CPU layout {cpu_layout_gl}, GPU layout {gpu_layout_gl}",
        shadowed(&gpu_layout_cpu)
    );
    assert!(cpu_layout_gl <= 8 && gpu_layout_gl <= 8, "GL: CPU layout {cpu_layout_gl}, GPU layout {gpu_layout_gl}");
}
