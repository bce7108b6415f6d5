//! The lecture's exercises ("Reflexões, Sombras e Projective Texturing: Shadow Volumes e Shadow
//! Maps"), run through the CPU rasterizer with GL semantics: stencil-masked planar reflection,
//! planar projected shadows drawn once per pixel, the near- and far-plane problems of
//! shadow volumes with each remedy, and shadow maps, checked against ray-traced truth.
#![cfg(feature = "truth")]

use glam::{Mat4, Vec3, Vec4};
use proptest::prelude::*;
use shadow_volume::Casting;
use shadow_volume::caster::VolumeScratch;
use shadow_volume::caster::{ShadowCaster, VolumeOptions};
use shadow_volume::mesh::{Mesh, shapes};
use shadow_volume::verify::compare::{Method, ProjectionKind, View};
use shadow_volume::verify::planar::{planar_shadow_matrix, reflection_matrix, rewound};
use shadow_volume::verify::raster::{
    CompareFunc, CullMode, Framebuffer, NO_PRIMITIVE, RasterState, StencilFace, StencilOp, rasterize,
};
use shadow_volume::verify::run::{auto_method, ground_quad, scene_mesh, verify, verify_with};
use shadow_volume::verify::truth::RayScene;
use shadow_volume::volume::{Extrusion, VolumeBuffers};
use shadow_volume::{Light, verify::run::VerifyOutcome};

const W: u32 = 128;

/// A camera outside every volume of the hanging-box scenes, looking at the scene centre.
fn outside_camera() -> View {
    View::look_at(
        Vec3::new(6.0, 5.0, 6.0),
        Vec3::new(0.0, 0.5, 0.0),
        Vec3::Y,
        0.9,
        0.05,
        100.0,
        ProjectionKind::ReverseZ,
        W,
        H,
    )
}
const H: u32 = 96;

/// Clip-space triangles of `mesh` drawn through `model` and `view`.
fn clip_triangles(view: &View, model: Mat4, positions: &[Vec3], triangles: &[[u32; 3]]) -> Vec<[Vec4; 3]> {
    let mvp = view.view_projection() * model;
    triangles.iter().map(|t| t.map(|i| mvp * positions[i as usize].extend(1.0))).collect()
}

fn both_faces(face: StencilFace) -> RasterState {
    RasterState::new().with_stencil_test(true).with_stencil(face)
}

/// Pixels where a primitive id at least `base` was written.
fn drawn(fb: &Framebuffer, base: u32) -> Vec<bool> {
    fb.primitive_ids().unwrap().iter().map(|&id| id != NO_PRIMITIVE && id >= base).collect()
}

fn count(mask: &[bool]) -> usize {
    mask.iter().filter(|&&b| b).count()
}

// --- Reflections -----------------------------------------------------------------------------

const OBJECT_IDS: u32 = 0;
const REFLECTION_IDS: u32 = 1000;

struct Mirror {
    view: View,
    mirror: Mesh,
    object: Mesh,
    reflection: Mat4,
}

fn mirror_scene() -> Mirror {
    // A 2 × 2 mirror on y = 0 and a cube above it that overhangs its edge at x = 1, so its
    // reflection reaches past the mirror.
    let view = View::look_at(
        Vec3::new(0.0, 4.0, 3.5),
        Vec3::new(0.3, -0.3, 0.0),
        Vec3::Y,
        0.9,
        0.1,
        50.0,
        ProjectionKind::DepthClamp,
        W,
        H,
    );
    let object = shapes::cuboid(Vec3::new(0.5, 0.3, -0.3), Vec3::new(1.3, 1.1, 0.5));
    let reflection = reflection_matrix(Vec4::new(0.0, 1.0, 0.0, 0.0)).unwrap();
    Mirror { view, mirror: ground_quad(Vec3::ZERO, 2.0, 0.0).unwrap(), object, reflection }
}

/// The lecture's order: the original cube, the mirror into the stencil only (when `stencil`),
/// then the reflected cube (stencil EQUAL 1 when `stencil`). Returns the framebuffer.
fn draw_reflection(m: &Mirror, stencil: bool, rewind: bool, cull: CullMode) -> Framebuffer {
    let mut fb = Framebuffer::new(W, H).unwrap();
    fb.enable_primitive_ids().unwrap();
    let depth = RasterState::new().with_depth_test(true).with_depth_func(CompareFunc::Less);
    let object = clip_triangles(&m.view, Mat4::IDENTITY, m.object.positions(), m.object.triangles());
    rasterize(&mut fb, &depth.with_primitive_id_base(OBJECT_IDS), &object).unwrap();
    if stencil {
        // glStencilFunc(GL_NEVER, 1, ~0); glStencilOp(GL_REPLACE, GL_REPLACE, GL_REPLACE).
        let mark = both_faces(StencilFace {
            func: CompareFunc::Never,
            reference: 1,
            sfail: StencilOp::Replace,
            dpfail: StencilOp::Replace,
            dppass: StencilOp::Replace,
            ..StencilFace::default()
        });
        let mirror = clip_triangles(&m.view, Mat4::IDENTITY, m.mirror.positions(), m.mirror.triangles());
        rasterize(&mut fb, &mark.with_depth_test(true), &mirror).unwrap();
    }
    // glStencilFunc(GL_EQUAL, 1, ~0); glStencilOp(GL_KEEP, GL_KEEP, GL_KEEP).
    let test = StencilFace { func: CompareFunc::Equal, reference: 1, ..StencilFace::default() };
    let state =
        depth.with_stencil(test).with_stencil_test(stencil).with_primitive_id_base(REFLECTION_IDS).with_cull(cull);
    let triangles = if rewind { rewound(m.object.triangles()) } else { m.object.triangles().to_vec() };
    let reflected = clip_triangles(&m.view, m.reflection, m.object.positions(), &triangles);
    rasterize(&mut fb, &state, &reflected).unwrap();
    fb
}

/// The mirror's pixel footprint, found without the stencil: where its primitive ids land.
fn mirror_footprint(m: &Mirror) -> Vec<bool> {
    let mut fb = Framebuffer::new(W, H).unwrap();
    fb.enable_primitive_ids().unwrap();
    let mirror = clip_triangles(&m.view, Mat4::IDENTITY, m.mirror.positions(), m.mirror.triangles());
    rasterize(&mut fb, &RasterState::default(), &mirror).unwrap();
    drawn(&fb, 0)
}

#[test]
fn reflection_matrix_mirrors_across_the_plane() {
    let m = mirror_scene();
    for p in m.object.positions() {
        let q = m.reflection.transform_point3(*p);
        assert_eq!(q, Vec3::new(p.x, -p.y, p.z));
    }
    // A tilted plane: the midpoint of p and its mirror image lies on the plane, the image is
    // at the same distance, and reflecting twice gives p back.
    let plane = Vec4::new(1.0, 2.0, -0.5, 0.7);
    let r = reflection_matrix(plane).unwrap();
    let n = plane.truncate().normalize();
    let signed = |p: Vec3| p.dot(n) + plane.w / plane.truncate().length();
    for p in [Vec3::new(1.0, 2.0, 3.0), Vec3::new(-4.0, 0.5, 2.0), Vec3::ZERO] {
        let q = r.transform_point3(p);
        assert!(signed((p + q) * 0.5).abs() < 1e-5);
        assert!((signed(q) + signed(p)).abs() < 1e-5);
        assert!((q - p).cross(n).length() < 1e-5, "the image moves along the normal");
        assert!((r.transform_point3(q) - p).length() < 1e-5);
    }
    assert!((r.determinant() + 1.0).abs() < 1e-5, "a mirror flips winding");
    assert_eq!(reflection_matrix(Vec4::new(0.0, 0.0, 0.0, 1.0)), None);
}

#[test]
fn the_stencil_confines_the_reflection_to_the_mirror() {
    let m = mirror_scene();
    let footprint = mirror_footprint(&m);
    assert!(count(&footprint) > 1000, "the mirror is in view");

    let masked = draw_reflection(&m, true, true, CullMode::Back);
    // GL_NEVER fails every fragment, and sfail = REPLACE writes ref 1 exactly on the footprint;
    // the reflected cube's KEEP ops leave it so.
    let marked: Vec<bool> = masked.stencil().iter().map(|&s| s == 1).collect();
    assert_eq!(marked, footprint);
    assert!(masked.stencil().iter().all(|&s| s <= 1));

    let unmasked = draw_reflection(&m, false, true, CullMode::Back);
    let (with, without) = (drawn(&masked, REFLECTION_IDS), drawn(&unmasked, REFLECTION_IDS));
    let leaked = (0..with.len()).filter(|&i| without[i] && !footprint[i]).count();
    assert!(leaked > 50, "without the stencil the reflection leaks past the mirror ({leaked} px)");
    assert!(
        (0..with.len()).all(|i| !with[i] || footprint[i]),
        "with the stencil every reflection pixel is on the mirror"
    );
    let inside = (0..with.len()).filter(|&i| without[i] && footprint[i]).count();
    assert!(inside > 100, "the reflection is visible in the mirror");
    assert_eq!(count(&with), inside, "the stencil removes nothing on the mirror");
    // Per-pixel tests make each pixel independent: inside the footprint the same fragment wins.
    let (a, b) = (masked.primitive_ids().unwrap(), unmasked.primitive_ids().unwrap());
    assert!((0..with.len()).filter(|&i| footprint[i]).all(|i| a[i] == b[i]));
}

#[test]
fn a_mirror_flips_winding() {
    let m = mirror_scene();
    // Rewound and back-face culled, the reflection shows the same faces as with no culling
    // (the depth test picks the near faces of a closed cube).
    let culled = draw_reflection(&m, false, true, CullMode::Back);
    let unculled = draw_reflection(&m, false, true, CullMode::None);
    assert_eq!(culled.primitive_ids(), unculled.primitive_ids());
    // Not rewound, culling keeps the faces turned away: the far side of the reflected cube.
    let wrong = draw_reflection(&m, false, false, CullMode::Back);
    let differing = (0..(W * H) as usize)
        .filter(|&i| wrong.primitive_ids().unwrap()[i] != unculled.primitive_ids().unwrap()[i])
        .count();
    assert!(differing > 100, "{differing} px show other faces");
}

// --- Planar projected shadows ------------------------------------------------------------------

/// The lecture's matrix for the plane y = 0, written row by row.
fn lecture_matrix(l: Vec3) -> Mat4 {
    Mat4::from_cols_array_2d(&[
        [l.y, -l.x, 0.0, 0.0],
        [0.0, 0.0, 0.0, 0.0],
        [0.0, -l.z, l.y, 0.0],
        [0.0, -1.0, 0.0, l.y],
    ])
    .transpose()
}

#[test]
fn planar_shadow_matrix_is_the_lectures_for_the_xz_plane() {
    let floor = Vec4::new(0.0, 1.0, 0.0, 0.0);
    for l in [Vec3::new(1.0, 3.0, 1.0), Vec3::new(-2.5, 7.0, 0.25), Vec3::new(0.0, 0.5, -4.0)] {
        let m = planar_shadow_matrix(floor, l.extend(1.0));
        assert_eq!(m, lecture_matrix(l));
        // The lecture's scalar formulas, sa = (ly·a − a_y·l) / (ly − a_y) in x and z.
        let a = Vec3::new(0.3, 0.2 * l.y, -0.7);
        let s = m * a.extend(1.0);
        let s = s.truncate() / s.w;
        let expect = Vec3::new((l.y * a.x - l.x * a.y) / (l.y - a.y), 0.0, (l.y * a.z - l.z * a.y) / (l.y - a.y));
        assert!((s - expect).length() < 1e-5, "{s} vs {expect}");
    }
    // The plane's orientation does not matter.
    let l = Vec4::new(1.0, 3.0, 1.0, 1.0);
    assert_eq!(planar_shadow_matrix(-floor, l), planar_shadow_matrix(floor, l));
}

fn plane_strategy() -> impl Strategy<Value = Vec4> {
    (-1.0f32..1.0, -1.0f32..1.0, -1.0f32..1.0, -2.0f32..2.0)
        .prop_filter("a normal", |(x, y, z, _)| Vec3::new(*x, *y, *z).length() > 0.2)
        .prop_map(|(x, y, z, d)| Vec4::new(x, y, z, d))
}

fn vec3_strategy(r: f32) -> impl Strategy<Value = Vec3> {
    (-r..r, -r..r, -r..r).prop_map(|(x, y, z)| Vec3::new(x, y, z))
}

proptest! {
    /// Projected points lie on the plane and on the line from the light through the point.
    #[test]
    fn projected_points_lie_on_the_plane_and_the_light_ray(
        plane in plane_strategy(),
        light in vec3_strategy(5.0),
        directional in any::<bool>(),
        a in vec3_strategy(5.0),
    ) {
        let l = light.extend(if directional { 0.0 } else { 1.0 });
        let unit = plane / plane.truncate().length();
        let (pl, pa) = (unit.dot(l), unit.dot(a.extend(1.0)));
        // Skip lights (nearly) on or parallel to the plane, and points level with the light
        // (their shadow is at infinity).
        prop_assume!(pl.abs() > 0.1 * l.truncate().length().max(1.0));
        prop_assume!((pl - pa * l.w).abs() > 0.1);
        if directional {
            prop_assume!(light.length() > 0.5);
        }
        let s = planar_shadow_matrix(plane, l) * a.extend(1.0);
        prop_assert!(s.w.abs() > 1e-6, "{s}");
        let s = s.truncate() / s.w;
        let scale = 1.0 + s.length() + a.length() + light.length();
        prop_assert!(unit.dot(s.extend(1.0)).abs() < 1e-4 * scale, "off the plane: {s}");
        let along = if directional { light } else { a - light };
        let cross = (s - a).cross(along);
        prop_assert!(cross.length() < 1e-4 * scale * scale, "not on the light ray: {s} {cross}");
    }
}

#[test]
fn planar_shadow_is_darkened_once_per_pixel_and_stays_on_the_receiver() {
    let view = View::look_at(
        Vec3::new(-0.5, 3.5, 3.0),
        Vec3::new(-0.5, 0.0, 0.0),
        Vec3::Y,
        0.9,
        0.1,
        50.0,
        ProjectionKind::DepthClamp,
        W,
        H,
    );
    let receiver = ground_quad(Vec3::ZERO, 2.0, 0.0).unwrap();
    let object = shapes::cuboid(Vec3::new(-0.5, 1.0, -0.5), Vec3::new(0.5, 2.0, 0.5));
    let light = Vec4::new(2.0, 4.0, 0.3, 1.0);
    let flatten = planar_shadow_matrix(Vec4::new(0.0, 1.0, 0.0, 0.0), light);
    let shadow = clip_triangles(&view, flatten, object.positions(), object.triangles());

    // How many fragments of the flattened object each pixel gets (no tests, INCR on pass).
    let mut counter = Framebuffer::new(W, H).unwrap();
    let incr = StencilFace { dppass: StencilOp::Incr, ..StencilFace::default() };
    rasterize(&mut counter, &both_faces(incr), &shadow).unwrap();
    let layers = counter.stencil().to_vec();
    let receiver_px = mirror_footprint(&Mirror {
        view,
        mirror: receiver.clone(),
        object: object.clone(),
        reflection: Mat4::IDENTITY,
    });
    let shadow_px: Vec<bool> = layers.iter().map(|&n| n > 0).collect();
    assert!(layers.iter().filter(|&&n| n >= 2).count() > 100, "flattened faces overlap");
    let off_receiver = (0..layers.len()).filter(|&i| shadow_px[i] && !receiver_px[i]).count();
    assert!(off_receiver > 50, "the flattened shadow reaches past the receiver ({off_receiver} px)");

    // Naive: every fragment blends final = dest · 0.2, so overlaps darken twice or more.
    let mut naive = Framebuffer::new(W, H).unwrap();
    let naive_stats = rasterize(&mut naive, &RasterState::default(), &shadow).unwrap();
    let total: u64 = layers.iter().map(|&n| u64::from(n)).sum();
    assert_eq!(naive_stats.fragments_passed, total);

    // The lecture's steps 2–9: receiver sets stencil 1; then stencil EQUAL 1, depth test off,
    // ZERO on pass, so a pixel takes the first shadow fragment and rejects the rest.
    let mut fb = Framebuffer::new(W, H).unwrap();
    let set = StencilFace { reference: 1, dppass: StencilOp::Replace, ..StencilFace::default() };
    let receiver_clip = clip_triangles(&view, Mat4::IDENTITY, receiver.positions(), receiver.triangles());
    rasterize(&mut fb, &both_faces(set).with_depth_test(true), &receiver_clip).unwrap();
    let once =
        StencilFace { func: CompareFunc::Equal, reference: 1, dppass: StencilOp::Zero, ..StencilFace::default() };
    let stats = rasterize(&mut fb, &both_faces(once), &shadow).unwrap();

    let darkened: Vec<bool> = (0..layers.len()).map(|i| shadow_px[i] && receiver_px[i]).collect();
    assert_eq!(stats.fragments_passed as usize, count(&darkened), "each shadow pixel blends exactly once");
    assert!(count(&darkened) > 300);
    for i in 0..layers.len() {
        let expect = if darkened[i] { 0 } else { u8::from(receiver_px[i]) };
        assert_eq!(fb.stencil()[i], expect, "pixel {i}");
    }
    // As intensities: one 0.2 factor everywhere in the shadow with the trick, 0.2^n without.
    let uniform = (0..layers.len()).filter(|&i| darkened[i]).all(|i| fb.stencil()[i] == 0);
    assert!(uniform && (0..layers.len()).any(|i| darkened[i] && layers[i] >= 2));
}

// --- Shadow volumes: the near-plane and far-plane problems -------------------------------------

fn check(outcome: &VerifyOutcome) -> &VerifyOutcome {
    assert!(outcome.figures.covered > (W * H) as usize / 2, "the scene fills the view");
    assert!(outcome.figures.truth_shadowed > 200, "the view sees shadow: {:?}", outcome.figures);
    outcome
}

/// A box hanging over a ground plane, lit from above.
fn hanging_box() -> (ShadowCaster, Mesh, Light) {
    let caster = ShadowCaster::new(&shapes::cuboid(Vec3::new(-1.0, 1.5, -1.0), Vec3::new(1.0, 2.5, 1.0)));
    (caster, ground_quad(Vec3::ZERO, 40.0, 0.0).unwrap(), Light::point(Vec3::new(0.2, 6.0, 0.1)).unwrap())
}

#[test]
fn near_plane_problem_zpass_fails_inside_the_volume_and_zfail_does_not() {
    let (caster, ground, light) = hanging_box();
    let scene = scene_mesh(&caster, Some(&ground));
    let rays = RayScene::from_mesh(&scene);
    // The eye stands under the box, in its shadow, looking out over the ground.
    let eye = Vec3::new(0.1, 0.7, 0.2);
    let lamp = light.homogeneous().truncate();
    assert!(rays.occluded(eye, lamp - eye, 0.0, 1.0), "the eye is in the shadow volume");
    let view = View::look_at(eye, Vec3::new(4.0, 0.0, 1.0), Vec3::Y, 1.0, 0.05, 100.0, ProjectionKind::ReverseZ, W, H);

    let zpass = verify(&caster, Some(&ground), &light, &view, Method::ZPass, Casting::Auto).unwrap();
    let f = check(&zpass).figures;
    // Every count starts one short: shadowed ground reads lit and lit ground reads shadowed.
    // Refinement stops at its sample budget: the proven count is a lower bound.
    assert!(f.gross > 100 && f.gross_upper_bound > f.covered / 4, "z-pass is grossly wrong from inside: {f:?}");
    assert!(f.leak > 0 && f.false_shadow > 0, "{f:?}");
    let zfail = verify(&caster, Some(&ground), &light, &view, Method::ZFail, Casting::Auto).unwrap();
    assert_eq!(check(&zfail).figures.gross, 0, "{:?}", zfail.figures);
    assert_eq!(auto_method(caster.mesh(), &rays, &light, &view), Method::ZFail);
}

#[test]
fn auto_method_takes_zpass_only_from_outside_every_volume() {
    let (caster, ground, light) = hanging_box();
    let rays = RayScene::from_mesh(&scene_mesh(&caster, Some(&ground)));
    let lamp = light.homogeneous().truncate();
    let outside = outside_camera();
    assert_eq!(auto_method(caster.mesh(), &rays, &light, &outside), Method::ZPass);
    let zpass = verify(&caster, Some(&ground), &light, &outside, Method::ZPass, Casting::Auto).unwrap();
    assert_eq!(check(&zpass).figures.gross, 0, "{:?}", zpass.figures);

    // The eye sees the light, but the near rectangle reaches into the shadow: the eye is just
    // outside the side wall under the box's +x top edge, looking along it.
    let wall_x = 0.2 + (6.0 - 1.0) * (1.0 - 0.2) / (6.0 - 2.5); // that wall at y = 1
    let eye = Vec3::new(wall_x + 0.01, 1.0, 0.0);
    assert!(!rays.occluded(eye, lamp - eye, 0.0, 1.0), "the eye itself is lit");
    let straddling = View::look_at(eye, eye + Vec3::Z, Vec3::Y, 1.6, 0.3, 100.0, ProjectionKind::ReverseZ, W, H);
    assert!(straddling.near_corners().iter().any(|c| c.x < wall_x - 0.1), "a near corner is in the shadow");
    assert_eq!(auto_method(caster.mesh(), &rays, &light, &straddling), Method::ZFail);
    let zpass = verify(&caster, Some(&ground), &light, &straddling, Method::ZPass, Casting::Auto).unwrap();
    assert!(zpass.figures.gross > 0, "{:?}", zpass.figures);
}

#[test]
fn auto_method_sees_a_volume_between_the_near_corners() {
    // A thin plate high under the light casts a thin slab of shadow. The eye and all four
    // near-plane corners see the light, but the slab cuts through the near rectangle.
    let caster = ShadowCaster::new(&shapes::cuboid(Vec3::new(-0.05, 4.0, -6.0), Vec3::new(0.05, 5.0, 6.0)));
    let ground = ground_quad(Vec3::ZERO, 40.0, 0.0).unwrap();
    let light = Light::point(Vec3::new(0.0, 10.0, 0.0)).unwrap();
    let rays = RayScene::from_mesh(&scene_mesh(&caster, Some(&ground)));
    let eye = Vec3::new(0.4, 1.0, 0.0);
    let view = View::look_at(eye, eye + Vec3::Z, Vec3::Y, 1.6, 0.5, 100.0, ProjectionKind::ReverseZ, W, H);
    let lamp = light.homogeneous().truncate();
    for p in std::iter::once(eye).chain(view.near_corners()) {
        assert!(!rays.occluded(p, lamp - p, 0.0, 1.0), "{p} sees the light");
    }
    assert_eq!(auto_method(caster.mesh(), &rays, &light, &view), Method::ZFail);
    let zpass = verify(&caster, Some(&ground), &light, &view, Method::ZPass, Casting::Auto).unwrap();
    assert!(zpass.figures.gross > 0, "z-pass is wrong here: {:?}", zpass.figures);
    let zfail = verify(&caster, Some(&ground), &light, &view, Method::ZFail, Casting::Auto).unwrap();
    assert_eq!(zfail.figures.gross, 0, "{:?}", zfail.figures);
}

/// A wide flat box under a low light: seen from above, rays through its shadow on the ground
/// leave the volume through the far cap, which sits at infinity.
fn far_cap_scene(kind: ProjectionKind, far: f32) -> (ShadowCaster, Mesh, Light, View) {
    let caster = ShadowCaster::new(&shapes::cuboid(Vec3::new(-1.0, 1.0, -1.0), Vec3::new(1.0, 1.5, 1.0)));
    let light = Light::point(Vec3::new(0.0, 3.0, 0.0)).unwrap().with_range(RANGE).unwrap();
    let view = View::look_at(Vec3::new(0.5, 8.0, 0.3), Vec3::ZERO, Vec3::Y, 0.8, 0.05, far, kind, W, H);
    // The whole ground is within the light's range, where finite volumes are complete.
    (caster, ground_quad(Vec3::ZERO, 20.0, 0.0).unwrap(), light, view)
}

const RANGE: f32 = 20.0;

/// How far the finite (ranged) volume of the far-cap scene reaches from its light.
fn finite_reach() -> f32 {
    let (caster, _, light, _) = far_cap_scene(ProjectionKind::FiniteUnclamped, 1.0);
    let options = VolumeOptions { extrusion: Extrusion::ToRange, ..VolumeOptions::default() };
    let mut volume = VolumeBuffers::new();
    caster.build(&light, &options, &mut VolumeScratch::new(), &mut volume).unwrap();
    let l = light.homogeneous().truncate();
    volume.vertices().iter().map(|v| (Vec3::new(v[0], v[1], v[2]) - l).length()).fold(0.0, f32::max)
}

/// A far plane beyond every finite volume vertex, seen from the scene's eye.
fn far_beyond_finite_volume() -> f32 {
    let (_, _, light, view) = far_cap_scene(ProjectionKind::FiniteUnclamped, 1.0);
    (view.eye() - light.homogeneous().truncate()).length() + finite_reach() + 1.0
}

#[test]
fn far_plane_problem_zfail_leaks_with_a_clipped_far_cap() {
    // Any finite far plane clips the far cap at infinity.
    let far = far_beyond_finite_volume();
    let (caster, ground, light, view) = far_cap_scene(ProjectionKind::FiniteUnclamped, far);
    let leaky = verify(&caster, Some(&ground), &light, &view, Method::ZFail, Casting::Auto).unwrap();
    let f = check(&leaky).figures;
    // Every ray that leaves a volume through the clipped far cap misses its +1: shadow behind
    // the box reads lit, and rays that enter the volume below the ground read shadowed.
    assert!(f.gross > 100 && f.leak > 100, "the clipped far cap leaks: {f:?}");
}

#[test]
fn far_plane_remedies_each_fix_the_leak() {
    let far = far_beyond_finite_volume();
    for kind in [ProjectionKind::ReverseZ, ProjectionKind::GlInfinite, ProjectionKind::DepthClamp] {
        let (caster, ground, light, view) = far_cap_scene(kind, far);
        let o = verify(&caster, Some(&ground), &light, &view, Method::ZFail, Casting::Auto).unwrap();
        assert_eq!(check(&o).figures.gross, 0, "{kind:?}: {:?}", o.figures);
    }
    // The lecture's other remedy: an attenuated light, a finite volume (w = 1, just past the
    // range sphere) and a far plane beyond it, with the plain finite projection.
    let (caster, ground, light, view) = far_cap_scene(ProjectionKind::FiniteUnclamped, far);
    let eye_to_light = (view.eye() - light.homogeneous().truncate()).length();
    assert!(eye_to_light < RANGE, "the far plane covers the whole volume");
    let options = VolumeOptions { extrusion: Extrusion::ToRange, ..VolumeOptions::default() };
    let o = verify_with(&caster, Some(&ground), &light, &view, Method::ZFail, &options).unwrap();
    assert!(o.volume.vertices().iter().all(|v| v[3] == 1.0), "a finite volume");
    assert_eq!(check(&o).figures.gross, 0, "{:?}", o.figures);
    // And the finite volume does need that far plane: a nearer one clips its far cap.
    let (caster, ground, light, near_far) = far_cap_scene(ProjectionKind::FiniteUnclamped, 12.0);
    let clipped = verify_with(&caster, Some(&ground), &light, &near_far, Method::ZFail, &options).unwrap();
    assert!(check(&clipped).figures.gross > 100, "{:?}", clipped.figures);
}

// --- Shadow maps -------------------------------------------------------------------------------

/// Shadow-map mismatches against truth on the hanging box, seen from outside: a depth map
/// rendered from the light at `size`² texels, then per camera pixel the lecture's test
/// "shadowed if d1 > d2" with `d1` the point's depth from the light, `d2` the map's, plus
/// `bias`. Returns (false shadows, leaks) over covered pixels that face the light.
fn shadow_map_errors(size: u32, bias: f32) -> (usize, usize) {
    let (caster, ground, light) = hanging_box();
    let scene = scene_mesh(&caster, Some(&ground));
    let lamp = light.homogeneous().truncate();
    // The light looks obliquely down towards the camera's side, so the ground's light depth varies
    // across each texel (a receiver square to the light's axis would show no acne).
    let light_view =
        View::look_at(lamp, Vec3::new(2.5, 0.0, 2.5), Vec3::Z, 2.0, 1.0, 20.0, ProjectionKind::DepthClamp, size, size);
    let mut map = Framebuffer::new(size, size).unwrap();
    let indices: Vec<u32> = scene.triangles().iter().flatten().copied().collect();
    shadow_volume::verify::compare::depth_pass(&mut map, &light_view, scene.positions(), &indices).unwrap();

    let camera = outside_camera();
    let rays = RayScene::from_mesh(&scene);
    let params = shadow_volume::verify::truth::TruthParams {
        inverse_view_projection: camera.view_projection().inverse(),
        depth_range: shadow_volume::verify::truth::DepthRange::ZeroToOne,
        width: W,
        height: H,
        light: light.homogeneous(),
    };
    let truth = shadow_volume::verify::truth::shadow_truth(&rays, &params).unwrap();
    let light_vp = light_view.view_projection();
    let (mut false_shadow, mut leak, mut counted) = (0, 0, 0);
    for p in truth.pixels().iter().filter(|p| p.covered && !p.back_facing_light) {
        let clip = light_vp * p.position.extend(1.0);
        let ndc = clip.truncate() / clip.w;
        // Texel of the point: GL window x, y up; image row 0 at the top.
        let (tx, ty) = ((ndc.x * 0.5 + 0.5) * size as f32, (ndc.y * 0.5 + 0.5) * size as f32);
        // Only points the light's frustum sees (the far ground is outside it).
        if !((0.0..size as f32).contains(&tx) && (0.0..size as f32).contains(&ty) && ndc.z <= 1.0) {
            continue;
        }
        counted += 1;
        let stored = map.depth_at(tx as u32, size - 1 - ty as u32).unwrap();
        let shadowed = ndc.z > stored + bias;
        false_shadow += usize::from(shadowed && !p.shadowed);
        leak += usize::from(!shadowed && p.shadowed);
    }
    assert!(counted > (W * H) as usize / 3, "the map covers most of the view ({counted} px)");
    (false_shadow, leak)
}

#[test]
fn shadow_maps_show_acne_without_bias_and_resolution_errors() {
    // Depth slope across one texel of the ground, in depth units, is well under 1e-3 here.
    let bias = 1e-3;
    let (acne, _) = shadow_map_errors(512, 0.0);
    let (fine_false, fine_leak) = shadow_map_errors(512, bias);
    let (coarse_false, coarse_leak) = shadow_map_errors(32, bias);
    // Without bias the lit ground shadows itself wherever its depth rises inside a texel.
    assert!(acne > 20 * (fine_false + 1), "acne {acne} vs biased {fine_false}");
    // A fine map is nearly right. A coarse one misses outline pixels (blocky edges leak), and
    // the same bias no longer covers the depth change across its larger texels (acne returns).
    let (fine, coarse) = (fine_false + fine_leak, coarse_false + coarse_leak);
    assert!(fine < 40, "fine map errors {fine}");
    assert!(coarse_leak > 5 * (fine_leak + 1), "coarse leaks {coarse_leak} vs fine {fine_leak}");
    assert!(coarse > 3 * fine, "coarse {coarse} vs fine {fine}");
}
