//! End to end: volumes drawn by the stencil rasterizer against ray-traced truth, on fixtures
//! and procedural meshes, many lights and cameras, every projection remedy.
#![cfg(all(feature = "truth", feature = "obj"))]

use glam::{Vec3, Vec4};
use shadow_volume::Casting;
use shadow_volume::Light;
use shadow_volume::caster::ShadowCaster;
use shadow_volume::mesh::{Mesh, load_path, shapes, weld};
use shadow_volume::verify::compare::{Figures, Method, ProjectionKind, View};
use shadow_volume::verify::run::{
    VerifyError, bounds_radius, check_view, default_camera, default_ground_y, default_light, ground_quad, refine_gross,
    verify,
};
use shadow_volume::verify::truth::{DepthRange, RayScene, TruthParams, TruthSampler, shadow_truth};

fn fixture(name: &str) -> Mesh {
    let raw = load_path(format!("{}/fixtures/{name}", env!("CARGO_MANIFEST_DIR"))).unwrap();
    weld::weld(&raw, weld::Weld::Exact).unwrap().mesh
}

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f32 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (self.0 >> 40) as f32 / (1u64 << 24) as f32
    }
    fn unit(&mut self) -> Vec3 {
        loop {
            let v = Vec3::new(self.next(), self.next(), self.next()) * 2.0 - 1.0;
            if v.length_squared() > 0.05 && v.length_squared() < 1.0 {
                return v.normalize();
            }
        }
    }
}

fn run_many(mesh: &Mesh, cases: usize, seed: u64) {
    let caster = ShadowCaster::new(mesh);
    let bounds = mesh.bounds();
    let radius = bounds.size().length() * 0.5;
    let ground = ground_quad(bounds.center(), radius * 60.0, default_ground_y(&bounds)).unwrap();
    let mut rng = Rng(seed);
    for case in 0..cases {
        let up = rng.unit();
        let light = if case % 3 == 0 {
            Light::directional(-(up * Vec3::new(0.6, 0.0, 0.6) + Vec3::Y)).unwrap()
        } else {
            Light::point(
                bounds.center()
                    + (up.abs() * Vec3::new(1.0, 0.0, 1.0) * 2.0 - Vec3::new(1.0, 0.0, 1.0)
                        + Vec3::Y * (1.2 + rng.next()))
                        * radius
                        * 1.5,
            )
            .unwrap()
        };
        let (eye, target) = default_camera(&bounds);
        let eye =
            target + (eye - target).length() * (rng.unit() * Vec3::new(1.0, 0.3, 1.0) + Vec3::Y * 0.8).normalize();
        let kind = [ProjectionKind::ReverseZ, ProjectionKind::GlInfinite, ProjectionKind::DepthClamp][case % 3];
        let view = View::look_at(eye, target, Vec3::Y, 0.8, radius * 0.05, radius * 400.0, kind, 96, 72);
        for method in [Method::ZFail, Method::ZPass] {
            let outcome = verify(&caster, Some(&ground), &light, &view, method, Casting::Auto).unwrap();
            assert!(outcome.figures.covered > 1000, "the view sees the scene");
            assert_eq!(
                outcome.figures.gross, 0,
                "case {case} {method:?} {kind:?} light {light:?}: {:?}",
                outcome.figures
            );
        }
    }
}

#[test]
fn zfail_and_zpass_match_truth_on_the_bunny() {
    run_many(&fixture("bunny.obj"), 12, 1);
}

#[test]
fn zfail_and_zpass_match_truth_on_the_elephant() {
    run_many(&fixture("elephant.off"), 9, 2);
}

#[test]
fn zfail_and_zpass_match_truth_on_a_torus_and_a_box() {
    run_many(&shapes::torus(1.0, 0.35, 40, 20), 9, 3);
    run_many(&shapes::moved(&shapes::unit_cube(), glam::Mat4::from_rotation_y(0.4)), 9, 4);
}

/// Case 5 (z-fail, depth clamp) has one "gross" leak at pixel (52, 29). Root cause: not the
/// volume. The pixel's sample point lies 1.8e-5 world units (under 1/1000 px) inside the side
/// wall of a silhouette edge, and the truth there is a lit sliver narrower than a pixel: moving
/// the sample by 1/64 px flips the truth to lit, ±1/4 px gives shadow again. The rasterizer
/// snaps wall vertices to 1/256 px and stores f32 depth, so the wall lands one depth ulp in
/// front of the surface instead of two behind it. The 3×3 "near a boundary" rule samples truth
/// only at pixel centres and cannot see a sub-pixel lit sliver, so the pixel counts as gross.
#[test]
fn two_sided_open_scan_matches_truth() {
    run_many(&fixture("elephant-with-holes.off"), 6, 5);
}

fn tetrahedron(scale: f32) -> Mesh {
    let p = [Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::Z].map(|v| v * scale);
    Mesh::new(p.to_vec(), vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]).unwrap()
}

/// The scene, light and camera `verify` uses by default, for `mesh` at a `width × height` view.
fn default_setup(mesh: &Mesh, width: u32, height: u32) -> Result<(Mesh, Light, View), VerifyError> {
    let bounds = mesh.bounds();
    let radius = bounds_radius(&bounds) as f32;
    let light = default_light(&bounds)?;
    let ground = ground_quad(bounds.center(), radius * 60.0, default_ground_y(&bounds))?;
    let (eye, target) = default_camera(&bounds);
    let view = View::look_at(
        eye,
        target,
        Vec3::Y,
        0.8,
        radius * 0.05,
        radius * 1000.0,
        ProjectionKind::ReverseZ,
        width,
        height,
    );
    Ok((ground, light, view))
}

/// Issue 8 item 11: the default light, ground and camera, the BVH and the truth's normals all
/// worked in f32 and broke past about 1e10 (false leaks) and 1e19 (panics). The same
/// tetrahedron must verify identically at every scale that fits, and be refused past that.
#[test]
fn large_coordinates_verify_like_small_ones_or_are_refused() {
    let mut reference = None;
    for scale in [1.0, 1e12, 1e13, 1e19, 1e20, 1e30] {
        let mesh = tetrahedron(scale);
        let (ground, light, view) = default_setup(&mesh, 128, 96).unwrap();
        let caster = ShadowCaster::new(&mesh);
        let o = verify(&caster, Some(&ground), &light, &view, Method::ZFail, Casting::Auto).unwrap();
        let f = o.figures;
        assert!(f.covered > 10_000 && f.truth_shadowed > 0, "scale {scale}: {f:?}");
        assert_eq!((f.gross, f.gross_upper_bound), (0, 0), "scale {scale}: {f:?}");
        assert!(f.leak + f.false_shadow <= 4, "scale {scale}: {f:?}");
        let counts = (f.covered, f.truth_shadowed);
        assert_eq!(*reference.get_or_insert(counts), counts, "scale {scale}");
    }
    // Past f32: the ground quad (60 radii wide) or the light does not fit.
    for scale in [1e37, 3e38] {
        let result = default_setup(&tetrahedron(scale), 128, 96);
        assert!(matches!(result, Err(VerifyError::OutOfRange { .. })), "scale {scale}: {:?}", result.err());
    }
}

/// Issue 8 item 12: a run that sees nothing checked nothing, and a far plane in front of the
/// near plane is no projection: both are errors, not passes.
#[test]
fn runs_that_check_nothing_or_cannot_exist_are_errors() {
    let mesh = shapes::icosphere(Vec3::ZERO, 1.0, 2);
    let caster = ShadowCaster::new(&mesh);
    let light = Light::point(Vec3::new(1.0, 5.0, 0.5)).unwrap();
    let look = |target: Vec3, near: f32, far: f32, kind: ProjectionKind| {
        View::look_at(Vec3::new(0.0, 2.0, 6.0), target, Vec3::Y, 0.8, near, far, kind, 64, 48)
    };
    let run = |view: &View| verify(&caster, None, &light, view, Method::ZFail, Casting::Auto);
    // Control: the same camera facing the sphere.
    assert!(run(&look(Vec3::ZERO, 0.1, 100.0, ProjectionKind::ReverseZ)).unwrap().figures.covered > 100);
    let away = look(Vec3::new(0.0, 2.0, 12.0), 0.1, 100.0, ProjectionKind::ReverseZ);
    assert!(matches!(run(&away), Err(VerifyError::NothingCovered)), "{:?}", run(&away).err());
    for kind in [ProjectionKind::FiniteUnclamped, ProjectionKind::DepthClamp] {
        let inverted = look(Vec3::ZERO, 10.0, 1.0, kind);
        assert!(
            matches!(run(&inverted), Err(VerifyError::InvalidProjection(_))),
            "{kind:?}: {:?}",
            run(&inverted).err()
        );
        assert!(matches!(check_view(&inverted), Err(VerifyError::InvalidProjection(_))));
        assert!(check_view(&look(Vec3::ZERO, 1.0, 10.0, kind)).is_ok());
    }
}

/// Issue 8 item 13: past 16 candidates none were refined, so `gross` was an upper bound
/// printed as a count. Every candidate is refined now: 40 candidates along a shadow edge (each
/// within 1 px of it) are all cleared, and the ones far from any edge are proven.
#[test]
fn every_gross_candidate_is_refined() {
    // Top-down orthographic view of a ground square; a slab outside the view shadows its left
    // part under a 45° sun, up to x = -0.6 (column 12.8 of a 64×64 image).
    let ground = shapes::grid(4, 2.0, 0.0);
    let wall = shapes::cuboid(Vec3::new(-3.0, 0.5, -2.0), Vec3::new(-1.2, 0.6, 2.0));
    let both = Mesh::merge(&[ground.clone(), wall]).unwrap();
    let scene_with_wall = RayScene::new(both.positions(), both.triangles()).unwrap();
    let projection = glam::camera::rh::proj::directx::orthographic(-1.0, 1.0, -1.0, 1.0, 0.1, 10.0);
    let eye_view = glam::camera::rh::view::look_at_mat4(Vec3::new(0.0, 5.0, 0.0), Vec3::ZERO, Vec3::NEG_Z);
    let params = TruthParams {
        inverse_view_projection: (projection * eye_view).inverse(),
        depth_range: DepthRange::ZeroToOne,
        width: 64,
        height: 64,
        light: Vec4::new(-1.0, 1.0, 0.0, 0.0),
    };
    let image = shadow_truth(&scene_with_wall, &params).unwrap();
    let truth_mask: Vec<Option<bool>> = image.pixels().iter().map(|p| p.covered.then_some(p.shadowed)).collect();
    let boundary_column = (0..64).find(|&x| truth_mask[32 * 64 + x] != truth_mask[32 * 64 + x + 1]).unwrap();
    let mut gross = vec![false; 64 * 64];
    for y in 12..52 {
        gross[y * 64 + boundary_column] = true; // within 1 px of the edge
    }
    for y in [20, 40] {
        gross[y * 64 + 5] = true; // deep in the shadow
        gross[y * 64 + 58] = true; // far out in the light
    }
    let mut figures = Figures::default();
    let sampler = TruthSampler::new(&scene_with_wall, &params).unwrap();
    refine_gross(&sampler, 64, &truth_mask, &mut gross, &mut figures);
    assert_eq!((figures.gross, figures.gross_upper_bound), (4, 4), "{figures:?}");
    let proven: Vec<usize> = (0..gross.len()).filter(|&i| gross[i]).collect();
    assert_eq!(proven, vec![20 * 64 + 5, 20 * 64 + 58, 40 * 64 + 5, 40 * 64 + 58]);
}

/// Issue 8 item 14: primary rays were rebuilt from points a near-plane distance apart in f32,
/// so a near plane at 1e-5 striped the truth (4338 gross) and 1e-6 ruined it. The truth must
/// not depend on the near plane. What fixed it is the unprojection in f64 (`pixel_ray`):
/// unprojecting in f32 again, with everything else kept, gives 56 gross at near 1e-5 here.
#[test]
fn a_tiny_near_plane_changes_nothing() {
    // The reproduction: the bunny on its default ground under its default light.
    let mesh = fixture("bunny.obj");
    let caster = ShadowCaster::new(&mesh);
    let (ground, light, _) = default_setup(&mesh, 160, 120).unwrap();
    let run = |near: f32| {
        let view = View::look_at(
            Vec3::new(0.0, 5.0, 20.0),
            Vec3::ZERO,
            Vec3::Y,
            45f32.to_radians(),
            near,
            1e4,
            ProjectionKind::ReverseZ,
            160,
            120,
        );
        verify(&caster, Some(&ground), &light, &view, Method::ZFail, Casting::Auto).unwrap()
    };
    let reference = run(0.5);
    assert!(reference.figures.truth_shadowed > 1000, "{:?}", reference.figures);
    for near in [1e-5, 1e-6, 1e-10] {
        let o = run(near);
        assert_eq!(o.figures.gross, 0, "near {near}: {:?}", o.figures);
        let differ = o
            .truth
            .pixels()
            .iter()
            .zip(reference.truth.pixels())
            .filter(|(a, b)| (a.covered, a.shadowed) != (b.covered, b.shadowed))
            .count();
        assert!(differ <= 20, "near {near}: {differ} truth pixels differ from near 0.5");
    }
}

/// Issue 8 item 15: a light just inside a closed mesh (at a face's centroid, rounded inwards)
/// shadows everything outside it. The occlusion segment stopped ε short of the light and so
/// skipped the face it crosses right next to it: 80% of the view came out lit.
#[test]
fn a_light_just_inside_the_surface_shadows_everything() {
    let mesh = shapes::icosphere(Vec3::new(0.0, 1.2, 0.0), 1.0, 2);
    let p = mesh.positions();
    let coord = |v: Vec3| robust::Coord3D { x: v.x, y: v.y, z: v.z };
    // Strictly inside a convex mesh: strictly below every face plane (orient3d > 0), exactly.
    let inside = |q: Vec3| {
        mesh.triangles().iter().all(|t| {
            robust::orient3d(coord(p[t[0] as usize]), coord(p[t[1] as usize]), coord(p[t[2] as usize]), coord(q)) > 0.0
        })
    };
    let light = mesh
        .triangles()
        .iter()
        .map(|t| {
            let c = t.map(|i| p[i as usize].as_dvec3());
            ((c[0] + c[1] + c[2]) / 3.0).as_vec3()
        })
        .find(|&c| inside(c))
        .expect("some face's rounded centroid lies inside");
    let caster = ShadowCaster::new(&mesh);
    let ground = ground_quad(Vec3::ZERO, 40.0, 0.0).unwrap();
    let centre = Vec3::new(0.0, 1.2, 0.0);
    let eye = light + (light - centre).normalize() * 6.0 + Vec3::Y;
    let view = View::look_at(eye, Vec3::new(0.0, 0.6, 0.0), Vec3::Y, 1.0, 0.05, 1e3, ProjectionKind::ReverseZ, 96, 72);
    let o = verify(&caster, Some(&ground), &Light::point(light).unwrap(), &view, Method::ZFail, Casting::Auto).unwrap();
    let f = o.figures;
    assert!(f.covered > 5000, "{f:?}");
    assert_eq!(f.truth_shadowed, f.covered, "everything is in shadow: {f:?}");
    // This light is within the facing band (2⁻¹⁸ relative) of the face it nearly touches, so the
    // volume takes it as on that face (docs/precision.md) and the face casts nothing: the volume
    // is held to truth only for a light clearly inside, 2⁻¹² of the radius in from that face.
    let deeper = light + (centre - light).normalize() * (1.0 / 4096.0);
    let o =
        verify(&caster, Some(&ground), &Light::point(deeper).unwrap(), &view, Method::ZFail, Casting::Auto).unwrap();
    let f = o.figures;
    assert_eq!(f.truth_shadowed, f.covered, "everything is in shadow: {f:?}");
    assert_eq!(f.gross, 0, "{f:?}");
}

/// Issue 8 item 13, the gross pixels left at 6000² on the bunny: a light grazing a receiver
/// (n·l ≈ 0.007) whose segment to the light passes through a fold of the mesh thinner than the
/// truth's offset ε. The volume shadows those points, rightly (the segment from the surface
/// point crosses the fold), but the offset occlusion ray passes over the fold and calls them
/// lit. Here: a plate 1e-4 thick on the ground, the sun 1e-4 rad above the horizon, so the
/// ground between (H − ε)/1e-4 and H/1e-4 in front of the plate (about 24 px) is such a band.
#[test]
fn a_shadow_thinner_than_the_truth_offset_is_not_gross() {
    let plate = shapes::cuboid(Vec3::new(-1.0, 0.0, 0.0), Vec3::new(1.0, 1e-4, 0.2));
    let caster = ShadowCaster::new(&plate);
    let ground = ground_quad(Vec3::ZERO, 6.0, 0.0).unwrap();
    let sun = Light::directional(Vec3::new(0.1, -1e-4, -1.0)).unwrap();
    let view = View::look_at(
        Vec3::new(0.0, 2.0, -0.8),
        Vec3::new(0.0, 0.0, -0.8),
        Vec3::Z,
        45f32.to_radians(),
        0.05,
        1e3,
        ProjectionKind::ReverseZ,
        1024,
        1024,
    );
    for method in [Method::ZPass, Method::ZFail] {
        let o = verify(&caster, Some(&ground), &sun, &view, method, Casting::Auto).unwrap();
        let f = o.figures;
        assert!(f.truth_shadowed > 10_000, "{method:?}: {f:?}");
        assert_eq!((f.gross, f.gross_upper_bound), (0, 0), "{method:?}: {f:?}");
        // The band is there, and it is the exact truth that clears it.
        assert!(f.false_shadow > 10_000 && f.truth_corrected > 10_000, "{method:?}: {f:?}");
    }
}

/// The eye 0.2 above a closed box's top face, looking down past its edge, with near plane
/// `near`, and a light above.
fn over_the_box_top(near: f32) -> (Mesh, View, Light) {
    let cube = shapes::cuboid(Vec3::new(-1.0, 0.0, -1.0), Vec3::new(1.0, 1.5, 1.0));
    let eye = Vec3::new(0.8, 1.7, 0.0);
    let view =
        View::look_at(eye, Vec3::new(2.5, 0.0, 0.0), Vec3::Y, 0.8, near, 100.0, ProjectionKind::ReverseZ, 96, 72);
    (cube, view, Light::point(Vec3::new(-1.5, 5.0, 0.8)).unwrap())
}

#[test]
fn a_near_plane_cutting_the_caster_is_reported_and_left_out_of_the_verdict() {
    let (cube, view, light) = over_the_box_top(0.3);
    let ground = ground_quad(Vec3::ZERO, 40.0, -0.01).unwrap();
    let caster = ShadowCaster::new(&cube);
    let o = verify(&caster, Some(&ground), &light, &view, Method::ZFail, Casting::Auto).unwrap();
    assert_eq!(o.near_clip.casters().len(), 1);
    assert_eq!(o.near_clip.casters()[0].triangles, 2, "the top face");
    let f = o.figures;
    assert!(f.near_clipped > 1000 && f.covered > 1000, "{f:?}");
    assert_eq!(f.gross, 0, "{f:?}");
    // The pixels left out are the ones the volume gets wrong: inside the box, which truth
    // shades and the back-face volume does not enclose.
    let wrong_inside = (0..o.mask.len()).filter(|&i| {
        o.near_clip.pixels()[i] && o.truth.pixels()[i].covered && o.mask[i] != o.truth.pixels()[i].shadowed
    });
    assert!(wrong_inside.count() > 1000);
    // Two-sided casting is right there: nothing is left out.
    let o = verify(&caster, Some(&ground), &light, &view, Method::ZFail, Casting::TwoSided).unwrap();
    assert!(o.near_clip.is_empty() && o.figures.near_clipped == 0 && o.figures.gross == 0, "{:?}", o.figures);
    // A nearer near plane cuts nothing.
    let (_, view, _) = over_the_box_top(0.05);
    let o = verify(&caster, Some(&ground), &light, &view, Method::ZFail, Casting::Auto).unwrap();
    assert!(o.near_clip.is_empty() && o.figures.near_clipped == 0 && o.figures.gross == 0, "{:?}", o.figures);
    // With the eye inside the box the view is refused.
    let inside = View::look_at(
        Vec3::new(0.3, 1.0, 0.2),
        Vec3::ZERO,
        Vec3::Y,
        0.8,
        0.05,
        100.0,
        ProjectionKind::ReverseZ,
        32,
        24,
    );
    let refused = verify(&caster, Some(&ground), &light, &inside, Method::ZFail, Casting::Auto);
    assert!(matches!(refused, Err(VerifyError::EyeInsideCaster { caster: 0 })), "{refused:?}");
}

#[cfg(feature = "scene")]
#[test]
fn the_scene_check_reports_near_clipped_instances_and_leaves_their_pixels_out() {
    use shadow_volume::glam::Affine3A;
    use shadow_volume::scene::verify::{SceneCheck, SceneCheckError};
    use shadow_volume::scene::{FramePlan, Savings, Scene, SceneLight};

    let (cube, view, light) = over_the_box_top(0.3);
    let mut scene = Scene::new();
    let id = scene.add_caster(ShadowCaster::new(&cube));
    // A second instance far off, which the near plane does not reach.
    scene.add_instance(id, Affine3A::from_translation(Vec3::new(0.0, 0.0, -30.0))).unwrap();
    scene.add_instance(id, Affine3A::IDENTITY).unwrap();
    scene.add_light(SceneLight::point(light.homogeneous().truncate()).unwrap());
    let ground = ground_quad(Vec3::ZERO, 80.0, -0.01).unwrap();
    let mut check = SceneCheck::new(&scene, Some(&ground), &view).unwrap();
    let clip = check.near_clip();
    assert_eq!(clip.casters().iter().map(|c| (c.caster, c.triangles)).collect::<Vec<_>>(), [(1, 2)]);
    let render = check.render(&scene, Savings::ALL, &mut FramePlan::new()).unwrap();
    let f = check.figures(0, &render.lights[0].mask).unwrap();
    assert!(f.near_clipped > 1000 && f.near_clipped == check.near_clipped_in_reach(0), "{f:?}");
    assert_eq!(f.gross, 0, "{f:?}");
    // The same scene from a nearer near plane: nothing cut, nothing left out.
    let (_, view, _) = over_the_box_top(0.05);
    let mut check = SceneCheck::new(&scene, Some(&ground), &view).unwrap();
    assert!(check.near_clip().is_empty());
    let render = check.render(&scene, Savings::ALL, &mut FramePlan::new()).unwrap();
    let f = check.figures(0, &render.lights[0].mask).unwrap();
    assert!(f.near_clipped == 0 && f.gross == 0, "{f:?}");
    // The eye inside an instance is refused.
    let inside = View::look_at(
        Vec3::new(0.3, 1.0, 0.2),
        Vec3::ZERO,
        Vec3::Y,
        0.8,
        0.05,
        100.0,
        ProjectionKind::ReverseZ,
        32,
        24,
    );
    assert!(matches!(
        SceneCheck::new(&scene, Some(&ground), &inside),
        Err(SceneCheckError::EyeInsideInstance { instance: 1 })
    ));
}
