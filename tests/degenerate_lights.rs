//! Lights at awkward places on closed meshes with exactly representable coordinates: on an edge,
//! at a vertex, inside a face, in a face's plane outside the face, and at the vertices of a voxel
//! staircase. Faces whose plane holds the light sweep flat prisms and cast under no rule, so the
//! volume stays closed, never extrudes a vertex at the light (no `(0, 0, 0, 0)`), has side
//! triangles of positive area, and winds exactly as the segment tests say. The checks are the
//! public ones of `shadow_volume::testing`.
#![cfg(feature = "proptest")]

use glam::Vec3;
use shadow_volume::Casting;
use shadow_volume::Light;
use shadow_volume::caster::{ShadowCaster, VolumeOptions, VolumeScratch};
use shadow_volume::mesh::{Mesh, shapes};
use shadow_volume::testing;
use shadow_volume::volume::{Caps, VolumeBuffers};

fn build(caster: &ShadowCaster, light: &Light, casting: Casting, caps: Caps) -> VolumeBuffers {
    let mut volume = VolumeBuffers::new();
    let options = VolumeOptions { casting, caps, ..VolumeOptions::default() };
    caster.build(light, &options, &mut VolumeScratch::new(), &mut volume).unwrap();
    volume
}

/// The cube [0, 1]³ of issue 10: 12 outward triangles.
fn unit_cube() -> Mesh {
    shapes::cuboid(Vec3::ZERO, Vec3::ONE)
}

/// Everything the brief asks of a volume for one light, under every casting rule that applies:
/// closed, every vertex a point, every triangle spanning a plane, and the winding of the exact
/// segment tests at 300 points about the mesh (of which at most a few may lie on a prism's
/// boundary, where the winding is undefined).
fn check_light(mesh: &Mesh, light: Vec3, what: &str) {
    let caster = ShadowCaster::new(mesh);
    let light = Light::point(light).unwrap();
    let points = testing::sample_points(&mesh.bounds(), 300, 7);
    for casting in [Casting::BackFaces, Casting::LitFaces, Casting::TwoSided] {
        let what = format!("{what}, {casting:?}");
        let volume = build(&caster, &light, casting, Caps::ZFail);
        testing::check_closed(&volume).unwrap_or_else(|e| panic!("{what}: {e}"));
        testing::check_vertices(&volume).unwrap_or_else(|e| panic!("{what}: {e}"));
        testing::check_triangles(&volume).unwrap_or_else(|e| panic!("{what}: {e}"));
        testing::check_winding(&caster, &light, casting, &volume, &points).unwrap_or_else(|e| panic!("{what}: {e}"));
        let decided = points.iter().filter(|&&p| testing::expected_winding(&caster, &light, p, casting).is_some());
        assert!(decided.count() >= 290, "{what}: the segment tests decide nearly every point");
    }
}

#[test]
fn cube_light_on_an_edge() {
    check_light(&unit_cube(), Vec3::new(0.5, 1.0, 1.0), "light on an edge");
}

#[test]
fn cube_light_at_a_vertex() {
    check_light(&unit_cube(), Vec3::new(1.0, 1.0, 1.0), "light at a vertex");
}

#[test]
fn cube_light_inside_a_face_and_in_a_face_plane() {
    check_light(&unit_cube(), Vec3::new(0.25, 1.0, 0.5), "light inside a face");
    check_light(&unit_cube(), Vec3::new(2.5, 1.0, 0.5), "light in a face's plane, outside it");
    check_light(&unit_cube(), Vec3::new(2.0, 1.0, 3.0), "light in two faces' planes");
}

/// Lights a few ulps off the top face's plane (in the band, `2⁻²²` and `2⁻²⁰` of the face's
/// size: the top face is in-plane and casts nothing) and just outside the band (`2⁻¹⁴`: lit),
/// above, below and beside the face: the volume is closed, well-formed and winds as the rule
/// says, and the facing is the band's.
#[test]
fn cube_lights_within_and_just_outside_the_band() {
    let cube = unit_cube();
    let caster = ShadowCaster::new(&cube);
    let mut facing = shadow_volume::facing::FaceSet::new();
    for (x, z) in [(0.5, 0.3), (0.9, 0.1), (2.5, 0.5)] {
        for (height, in_band) in [(2f32.powi(-22), true), (2f32.powi(-20), true), (2f32.powi(-14), false)] {
            for side in [1.0, -1.0] {
                let light = Vec3::new(x, 1.0 + side * height, z);
                check_light(&cube, light, &format!("light {light} off the top face's plane"));
                caster.classify(&Light::point(light).unwrap(), &mut facing);
                // The two top triangles, and for the light beside the cube, nothing else.
                assert_eq!(facing.in_plane_count(), if in_band { 2 } else { 0 }, "{light}");
            }
        }
    }
}

/// The case the stress suite found once it skipped nothing: a light "on a face" of a 3 × 3
/// torus, rounded to within a few ulps of that face's plane. The face cast a prism of near-zero
/// thickness whose far vertices pointed in nearly opposite directions, and the volume wound
/// 0.5 where the segment tests say 1. The band now takes that face as in-plane.
#[test]
fn torus_light_within_rounding_of_a_face_plane() {
    let torus = shapes::torus(1.0, 0.4, 3, 3);
    let caster = ShadowCaster::new(&torus);
    let light = Light::point(Vec3::new(0.5, -0.173_205_09, 0.346_410_19)).unwrap();
    let mut points = testing::sample_points(&torus.bounds(), 64, 3);
    points.push(Vec3::new(-1.694_603_6, 0.345_071_5, 1.471_058_2));
    for casting in [Casting::Auto, Casting::TwoSided, Casting::LitFaces] {
        let options = VolumeOptions { casting, ..VolumeOptions::default() };
        testing::check_volume(&caster, &light, &options, &points).unwrap_or_else(|e| panic!("{casting:?}: {e}"));
    }
}

/// A closed voxel staircase: columns of height 1, 2 and 3, two voxels deep.
fn staircase() -> Mesh {
    testing::staircase(&[1, 2, 3], 2)
}

#[test]
fn staircase_lights_at_integer_vertices() {
    let mesh = staircase();
    assert!(ShadowCaster::new(&mesh).is_closed());
    for light in [[2, 2, 1], [1, 1, 0], [2, 3, 2], [3, 3, 1], [1, 2, 1], [0, 1, 2], [3, 0, 0]] {
        let l = Vec3::new(light[0] as f32, light[1] as f32, light[2] as f32);
        check_light(&mesh, l, &format!("staircase, light at {light:?}"));
    }
}

#[cfg(all(feature = "truth", feature = "obj"))]
mod against_truth {
    use super::*;
    use shadow_volume::verify::compare::{Method, ProjectionKind, View};
    use shadow_volume::verify::run::{default_camera, default_ground_y, ground_quad, verify};

    fn no_gross(mesh: &Mesh, light: Vec3) {
        let caster = ShadowCaster::new(mesh);
        let bounds = mesh.bounds();
        let ground = ground_quad(bounds.center(), 60.0, default_ground_y(&bounds)).unwrap();
        let light = Light::point(light).unwrap();
        let (eye, target) = default_camera(&bounds);
        for kind in [ProjectionKind::ReverseZ, ProjectionKind::GlInfinite, ProjectionKind::DepthClamp] {
            let view = View::look_at(eye, target, Vec3::Y, 0.8, 0.05, 400.0, kind, 128, 96);
            for method in [Method::ZFail, Method::ZPass] {
                for casting in [Casting::Auto, Casting::TwoSided] {
                    let outcome = verify(&caster, Some(&ground), &light, &view, method, casting).unwrap();
                    assert!(outcome.figures.covered > 1000, "the view sees the scene");
                    assert_eq!(
                        outcome.figures.gross, 0,
                        "{light:?} {kind:?} {method:?} {casting:?}: {:?}",
                        outcome.figures
                    );
                }
            }
        }
    }

    /// The light exactly on a thin box's bottom face of `tests/stress.rs`, the pose it was
    /// found in (depth clamp) and the same pose under the GL infinite projection.
    fn thin_box_on_its_face() -> (ShadowCaster, Light, Vec<View>) {
        let (lo, hi) = (Vec3::new(1.3493937, 0.0, 0.0), Vec3::new(5.349394, 0.009838603, 0.009838603));
        let caster = ShadowCaster::new(&shapes::cuboid(lo, hi));
        let light = Light::point(Vec3::new(3.3493938, 0.0, 0.0049193017)).unwrap();
        #[rustfmt::skip]
        let found = View {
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
        let (eye, forward) = (found.eye(), -found.view.row(2).truncate());
        let fovy = 2.0 * (1.0 / found.projection.col(1).y).atan();
        let posed = |kind| View::look_at(eye, eye + forward, Vec3::Y, fovy, 0.1, 1600.0, kind, 96, 72);
        (caster, light, vec![found, posed(ProjectionKind::GlInfinite), posed(ProjectionKind::DepthClamp)])
    }

    /// What [`verify`] measures, with the volume of the GPU layout (`build_indices` over the
    /// shared vertices and the light's extra ones, through the reference shader) drawn in
    /// place of the CPU layout's.
    fn gpu_layout_figures(
        caster: &ShadowCaster,
        ground: &Mesh,
        light: &Light,
        view: &View,
        casting: Casting,
    ) -> shadow_volume::verify::compare::Figures {
        use shadow_volume::verify::compare::{depth_pass, draw_volume};
        use shadow_volume::verify::raster::{ClipControl, Framebuffer};
        use shadow_volume::verify::run::{figures_against_truth, scene_mesh};
        use shadow_volume::verify::truth::{DepthRange, RayScene, TruthParams, shadow_truth};
        let scene = scene_mesh(caster, Some(ground));
        let indices: Vec<u32> = scene.triangles().iter().flatten().copied().collect();
        let mut fb = Framebuffer::new(view.width, view.height).unwrap();
        depth_pass(&mut fb, view, scene.positions(), &indices).unwrap();
        let mut gpu = shadow_volume::volume::VolumeIndexBuffer::new();
        let options = VolumeOptions { casting, ..VolumeOptions::zfail() };
        caster.build_indices(light, &options, &mut VolumeScratch::new(), &mut gpu).unwrap();
        let shared = caster.to_extrusion_vertices();
        let count = (shared.vertices().len() + gpu.extra_vertices().len()) as u32;
        let shaded: Vec<_> = (0..count).map(|i| shared.shade_with_extra(i, gpu.extra_vertices(), light)).collect();
        draw_volume(&mut fb, view, &shaded, &gpu.indices()[gpu.ranges().zfail()], Method::ZFail).unwrap();
        let rays = RayScene::new(scene.positions(), scene.triangles()).unwrap();
        let params = TruthParams {
            inverse_view_projection: view.view_projection().as_dmat4().inverse().as_mat4(),
            depth_range: if view.clip_control() == ClipControl::NegOneToOne {
                DepthRange::NegOneToOne
            } else {
                DepthRange::ZeroToOne
            },
            width: view.width,
            height: view.height,
            light: light.homogeneous(),
        };
        let truth = shadow_truth(&rays, &params).unwrap();
        let mask: Vec<bool> =
            fb.stencil().iter().zip(truth.pixels()).map(|(&s, p)| s != 0 || p.back_facing_light).collect();
        figures_against_truth(&rays, &params, &truth, &mask).unwrap().0
    }

    /// Issue 21 item 10: the GPU layout kept the thin box's far edges whole (179.7° wide), so
    /// under depth clamp its sides fell behind the ground just below them (1,520 false-shadow
    /// pixels, 256 gross, with back-face and two-sided casting). It now splits them as the CPU
    /// layout does, with per-light extra far vertices, and matches truth as the CPU layout does,
    /// under depth clamp and the GL infinite projection.
    #[test]
    fn a_light_exactly_on_a_thin_boxs_face_casts_no_false_shadow_in_the_gpu_layout() {
        let (caster, light, views) = thin_box_on_its_face();
        let bounds = caster.mesh().bounds();
        let ground =
            ground_quad(bounds.center(), bounds.size().max_element() * 60.0, default_ground_y(&bounds)).unwrap();
        for view in &views {
            for casting in [Casting::BackFaces, Casting::LitFaces, Casting::TwoSided] {
                let what = format!("{:?} {casting:?}", view.kind);
                let gpu = gpu_layout_figures(&caster, &ground, &light, view, casting);
                let cpu = verify(&caster, Some(&ground), &light, view, Method::ZFail, casting).unwrap().figures;
                assert!(gpu.covered > 1000, "{what}: the view sees the scene");
                assert_eq!(gpu.gross, 0, "{what}: GPU layout {gpu:?}, CPU layout {cpu:?}");
                assert!(gpu.false_shadow + gpu.leak <= 4, "{what}: GPU layout {gpu:?}");
                assert_eq!((gpu.false_shadow, gpu.leak), (cpu.false_shadow, cpu.leak), "{what}");
            }
        }
    }

    #[test]
    fn cube_light_on_an_edge_matches_truth() {
        no_gross(&unit_cube(), Vec3::new(0.5, 1.0, 1.0));
    }

    #[test]
    fn cube_light_at_a_vertex_matches_truth() {
        no_gross(&unit_cube(), Vec3::new(1.0, 1.0, 1.0));
    }

    #[test]
    fn staircase_light_at_a_vertex_matches_truth() {
        no_gross(&staircase(), Vec3::new(2.0, 3.0, 2.0));
    }
}

/// The widest angle, in degrees, between the two directions of an edge at infinity (both
/// vertices with w = 0) of any triangle of `volume`; 0 when there is none.
fn widest_far_edge(volume: &VolumeBuffers) -> f64 {
    let direction = |v: [f32; 4]| glam::DVec3::new(v[0] as f64, v[1] as f64, v[2] as f64);
    volume
        .triangles(0..volume.indices().len())
        .flat_map(|t| [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])])
        .filter(|(p, q)| p[3] == 0.0 && q[3] == 0.0)
        .map(|(p, q)| direction(p).angle_between(direction(q)).to_degrees())
        .fold(0.0, f64::max)
}

/// A light on a thin box's face, or just off a long edge, sees that edge's ends in nearly
/// opposite directions. Under depth clamp with a finite far plane, such an edge at infinity
/// gets noise for depth where it crosses the camera's w = 0 plane (see
/// `a_light_exactly_on_a_thin_boxs_face_casts_no_false_shadow` in `tests/stress.rs`), so the
/// CPU layout splits every far edge wider than 120° at its bisector. The volume stays closed,
/// well-formed and winds as the segment tests say; the GPU layout splits the same edges, with
/// a per-light extra vertex for each bisector, into the same triangles.
#[test]
fn far_edges_wider_than_120_degrees_are_split() {
    let thin = shapes::cuboid(Vec3::new(1.3493937, 0.0, 0.0), Vec3::new(5.349394, 0.009838603, 0.009838603));
    let needle = shapes::cuboid(Vec3::ZERO, Vec3::new(4.0, 0.01, 0.01));
    let cases = [
        (&thin, Vec3::new(3.3493938, 0.0, 0.0049193017), "on the thin box's bottom face"),
        (&needle, Vec3::new(2.0, 0.0167, 0.005), "0.0067 above a needle"),
        (&needle, Vec3::new(1.0, -0.003, -0.002), "beside a needle's edge"),
    ];
    for (mesh, light, what) in cases {
        let caster = ShadowCaster::new(mesh);
        let light = Light::point(light).unwrap();
        // Points about the box's cube, not its thin bounds (nearly all of those lie within a
        // rounding of some prism's side plane, where the winding is undefined).
        let bounds = mesh.bounds();
        let half = Vec3::splat(bounds.size().max_element() / 2.0);
        let cube = shadow_volume::mesh::Bounds { min: bounds.center() - half, max: bounds.center() + half };
        let points = testing::sample_points(&cube, 300, 7);
        for casting in [Casting::BackFaces, Casting::LitFaces, Casting::TwoSided] {
            for caps in [Caps::ZFail, Caps::ZPass] {
                let options = VolumeOptions { casting, caps, ..VolumeOptions::default() };
                let (mut cpu, mut gpu) = (VolumeBuffers::new(), shadow_volume::volume::VolumeIndexBuffer::new());
                let stats = caster.build(&light, &options, &mut VolumeScratch::new(), &mut cpu).unwrap();
                let gpu_stats = caster.build_indices(&light, &options, &mut VolumeScratch::new(), &mut gpu).unwrap();
                let widest = widest_far_edge(&cpu);
                assert!(widest <= 120.0 + 1e-4, "{what}, {casting:?}, {caps:?}: a far edge spans {widest}°");
                testing::check_vertices(&cpu).unwrap_or_else(|e| panic!("{what}: {e}"));
                testing::check_triangles(&cpu).unwrap_or_else(|e| panic!("{what}: {e}"));
                if caps == Caps::ZFail {
                    testing::check_closed(&cpu).unwrap_or_else(|e| panic!("{what}, {casting:?}: {e}"));
                    let checked = testing::check_winding(&caster, &light, casting, &cpu, &points);
                    checked.unwrap_or_else(|e| panic!("{what}, {casting:?}: {e}"));
                    let decided =
                        points.iter().filter(|&&p| testing::expected_winding(&caster, &light, p, casting).is_some());
                    assert!(decided.count() >= 250, "{what}: the segment tests decide most points");
                }
                // The GPU layout splits the same edges, with one extra vertex per split, and
                // its volume shaded is the CPU layout's, bit for bit.
                assert_eq!(gpu_stats, stats, "{what}, {casting:?}, {caps:?}");
                assert_eq!(gpu.extra_vertices().len(), stats.far_edges_split, "{what}, {casting:?}, {caps:?}");
                assert_eq!(gpu.ranges(), cpu.ranges(), "{what}, {casting:?}, {caps:?}");
                let shared = caster.to_extrusion_vertices();
                let shaded = gpu.indices().iter().map(|&i| shared.shade_with_extra(i, gpu.extra_vertices(), &light));
                let extruded = cpu.indices().iter().map(|&i| cpu.vertices()[i as usize]);
                assert!(shaded.eq(extruded), "{what}, {casting:?}, {caps:?}: the layouts' triangles differ");
                if casting == Casting::BackFaces && caps == Caps::ZFail {
                    assert!(stats.far_edges_split > 0, "{what}: the light sees an edge's ends > 120° apart");
                }
            }
        }
    }
}
