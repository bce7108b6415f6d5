//! The numerical stress suite of issue 10, on the public generators and checks of
//! `shadow_volume::testing`: adversarial lights (at a vertex, on an edge, on a face, in a face's
//! plane outside it, inside, 1e7 away, directional) on closed meshes full of coplanar faces,
//! slivers, needles and near-coplanar noise, placed at offsets up to 1e7 and scales down to
//! 1e-4; defective meshes; and a rasterized sample with cameras inside volumes, cut by the
//! near plane and inside casters. Each test prints its cases, passes and worst case.
#![cfg(feature = "proptest")]

use std::cell::{Cell, RefCell};
use std::collections::HashMap;

use glam::Vec3;
use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use shadow_volume::Casting;
use shadow_volume::Light;
use shadow_volume::caster::{ShadowCaster, VolumeOptions};
use shadow_volume::testing::{self, Defect};

fn runner(cases: u32) -> TestRunner {
    TestRunner::new(Config { cases, failure_persistence: None, ..Config::default() })
}

fn casting() -> impl Strategy<Value = Casting> {
    prop_oneof![Just(Casting::Auto), Just(Casting::BackFaces), Just(Casting::LitFaces), Just(Casting::TwoSided)]
}

/// Adds to `total` (cases, faces) the faces that the in-plane band takes for `light`.
fn count_snapped(total: &Cell<(usize, usize)>, caster: &ShadowCaster, light: &Light) {
    let faces = testing::snapped_faces(caster, light);
    let (cases, sum) = total.get();
    total.set((cases + (faces > 0) as usize, sum + faces));
}

/// The largest number of volume triangles seen, with the case that had it.
#[derive(Default)]
struct Worst {
    triangles: usize,
    case: String,
}

impl Worst {
    fn see(&mut self, triangles: usize, case: impl FnOnce() -> String) {
        if triangles > self.triangles {
            *self = Worst { triangles, case: case() };
        }
    }
}

#[test]
fn closed_meshes_under_adversarial_lights() {
    let cases = 8000;
    let (passes, snapped) = (Cell::new(0), Cell::new((0, 0)));
    let worst = RefCell::new(Worst::default());
    let scene = testing::closed_mesh().prop_flat_map(|mesh| {
        let light = testing::adversarial_light(&mesh);
        (Just(mesh), light, casting(), any::<u64>())
    });
    runner(cases)
        .run(&scene, |(mesh, light, casting, seed)| {
            let caster = ShadowCaster::new(&mesh);
            prop_assert!(caster.is_closed());
            count_snapped(&snapped, &caster, &light);
            let points = testing::sample_points(&mesh.bounds(), 12, seed);
            let options = VolumeOptions { casting, ..VolumeOptions::default() };
            let volume = testing::check_volume(&caster, &light, &options, &points);
            let volume = volume.map_err(|e| TestCaseError::fail(format!("{light:?} {casting:?}: {e}")))?;
            worst.borrow_mut().see(volume.indices().len() / 3, || {
                format!("{} triangles, {light:?}, {casting:?}", mesh.triangles().len())
            });
            passes.set(passes.get() + 1);
            Ok(())
        })
        .unwrap();
    let worst = worst.into_inner();
    let (snapped_cases, snapped_faces) = snapped.get();
    println!(
        "closed: {cases} cases, {} passed (none skipped); {snapped_cases} cases with {snapped_faces} faces in-plane by the band; largest volume {} triangles ({})",
        passes.get(),
        worst.triangles,
        worst.case
    );
    assert_eq!(passes.get(), cases);
}

#[test]
fn defective_meshes_get_the_documented_two_sided_volume() {
    let cases = 2000;
    let counts: RefCell<HashMap<Defect, usize>> = RefCell::default();
    let snapped = Cell::new((0, 0));
    let scene = testing::defective_mesh().prop_flat_map(|(mesh, defect)| {
        let light = testing::adversarial_light(&mesh);
        (Just(mesh), Just(defect), light, any::<u64>())
    });
    runner(cases)
        .run(&scene, |(mesh, defect, light, seed)| {
            let caster = ShadowCaster::new(&mesh);
            // Sealed T-junctions stay closed; everything else falls back to two-sided casting.
            prop_assert_eq!(caster.is_closed(), defect == Defect::ZeroAreaSeal, "{:?}", defect);
            count_snapped(&snapped, &caster, &light);
            let points = testing::sample_points(&mesh.bounds(), 12, seed);
            let checked = testing::check_volume(&caster, &light, &VolumeOptions::default(), &points);
            checked.map_err(|e| TestCaseError::fail(format!("{defect:?} {light:?}: {e}")))?;
            *counts.borrow_mut().entry(defect).or_default() += 1;
            Ok(())
        })
        .unwrap();
    let counts = counts.into_inner();
    let (snapped_cases, snapped_faces) = snapped.get();
    println!(
        "defective: {cases} cases, {} passed {counts:?} (none skipped); {snapped_cases} cases with {snapped_faces} faces in-plane by the band",
        counts.values().sum::<usize>(),
    );
    assert_eq!(counts.values().sum::<usize>(), cases as usize);
}

/// A point light 1e7 sizes away casts what the directional light from there casts, everywhere
/// off the boundaries.
#[test]
fn far_point_lights_approach_the_directional_limit() {
    let cases = 500;
    let scene = (testing::closed_shape(), (-1.0f32..1.0, -1.0f32..1.0, -1.0f32..1.0), any::<u64>());
    let disagreements = Cell::new(0usize);
    runner(cases)
        .run(&scene, |(mesh, (x, y, z), seed)| {
            let towards = Vec3::new(x, y, z);
            prop_assume!(towards.length() > 0.1);
            let bounds = mesh.bounds();
            let size = bounds.size().max_element();
            let far = Light::point(bounds.center() + towards.normalize() * size * 1e7).unwrap();
            let sun = Light::directional(-towards).unwrap();
            let caster = ShadowCaster::new(&mesh);
            let points = testing::sample_points(&bounds, 16, seed);
            let check = |light: &Light| testing::check_volume(&caster, light, &VolumeOptions::default(), &points);
            let (far_volume, sun_volume) = (check(&far), check(&sun));
            let far_volume = far_volume.map_err(|e| TestCaseError::fail(format!("far: {e}")))?;
            let sun_volume = sun_volume.map_err(|e| TestCaseError::fail(format!("sun: {e}")))?;
            for &p in &points {
                let near = |w: f64| w.round() as i64;
                let (a, b) = (testing::winding_number(&far_volume, p), testing::winding_number(&sun_volume, p));
                disagreements.set(disagreements.get() + (near(a) != near(b)) as usize);
            }
            Ok(())
        })
        .unwrap();
    println!("far lights: {cases} cases, {} sample points where 1e7 and the limit differ", disagreements.get());
    assert_eq!(disagreements.get(), 0);
}

#[cfg(feature = "truth")]
mod rasterized {
    use super::*;
    use shadow_volume::mesh::shapes;
    use shadow_volume::testing::CameraPlace;
    use shadow_volume::verify::compare::{Method, ProjectionKind, View};
    use shadow_volume::verify::run::{VerifyError, choose_method, default_ground_y, ground_quad};

    /// Whether a point light lies exactly in some face's plane and inside that face (closed
    /// triangle), decided in f64 on the f32 inputs.
    fn light_on_a_face(caster: &ShadowCaster, light: &Light) -> bool {
        if light.is_directional() {
            return false;
        }
        let l = light.homogeneous().truncate().as_dvec3();
        let mesh = caster.mesh();
        mesh.triangles().iter().any(|t| {
            let [a, b, c] = t.map(|i| mesh.positions()[i as usize].as_dvec3());
            let n = (b - a).cross(c - a);
            n.dot(l - a) == 0.0 && [(a, b), (b, c), (c, a)].iter().all(|&(p, q)| (q - p).cross(l - p).dot(n) >= 0.0)
        })
    }

    /// log2 of the smallest non-zero `|D|/S` (the facing rule's measure, `src/facing.rs`) over
    /// the faces within the band (`2⁻¹⁸`) of a point light: how far off the face, relatively.
    fn nearest_band_plane(caster: &ShadowCaster, light: &Light) -> f64 {
        let mesh = caster.mesh();
        let l = light.homogeneous().truncate().as_dvec3();
        let relative = mesh.triangles().iter().map(|t| {
            let [a, b, c] = t.map(|i| mesh.positions()[i as usize].as_dvec3());
            let (ab, ac, bc) = ((b - a).length(), (c - a).length(), (c - b).length());
            let corners = [(a, ab * ac), (b, ab * bc), (c, ac * bc)];
            let scale = corners.iter().map(|&(v, edges)| (l - v).length() * edges).fold(0.0, f64::max);
            (b - a).cross(c - a).dot(l - a).abs() / scale
        });
        relative.filter(|&r| r > 0.0 && r <= 2f64.powi(-18)).fold(f64::INFINITY, f64::min).log2()
    }

    /// Found by the rasterized sample with CI's pinned seed: a light exactly on the bottom face
    /// of a thin box (in its plane, inside it). Every other face is back, so the silhouette is
    /// that face's boundary and its sides lie in the light's plane, reaching from the long edges
    /// (4 units, the light 0.005 from them) to far vertices 179.7° apart. With depth clamp and a
    /// finite far plane, the clipper's vertex where such a far edge crosses w = 0 had noise for
    /// depth, which tilted the sides behind the ground just below: 1,559 false-shadow ground
    /// pixels (256 gross) with z-fail. Far edges wider than 120° are now split at their bisector.
    #[test]
    fn a_light_exactly_on_a_thin_boxs_face_casts_no_false_shadow() {
        let (lo, hi) = (Vec3::new(1.3493937, 0.0, 0.0), Vec3::new(5.349394, 0.009838603, 0.009838603));
        let caster = ShadowCaster::new(&shapes::cuboid(lo, hi));
        let light = Light::point(Vec3::new(3.3493938, 0.0, 0.0049193017)).unwrap();
        assert!(light_on_a_face(&caster, &light));
        let view = View {
            view: glam::Mat4::from_cols_array(&[
                0.7873748,
                -0.35417646,
                0.50457895,
                0.0,
                0.0,
                0.81849116,
                0.57451916,
                0.0,
                -0.61647457,
                -0.4523619,
                0.6444593,
                0.0,
                -2.6341958,
                1.1844753,
                -8.096069,
                1.0,
            ]),
            projection: glam::Mat4::from_cols_array(&[
                1.3728657,
                0.0,
                0.0,
                0.0,
                0.0,
                1.8304876,
                0.0,
                0.0,
                0.0,
                0.0,
                -1.000125,
                -1.0,
                0.0,
                0.0,
                -0.100013115,
                0.0,
            ]),
            kind: ProjectionKind::DepthClamp,
            width: 96,
            height: 72,
        };
        let figures = testing::check_stencil(&caster, &light, &view, Method::ZFail, Casting::Auto);
        assert!(figures.is_ok(), "{figures:?}");
        // The same pose under the other projections (the camera is in the shadowed half-space
        // above the face's plane, so z-fail), and every casting rule.
        let forward = -view.view.row(2).truncate();
        let fovy = 2.0 * (1.0 / view.projection.col(1).y).atan();
        for kind in [ProjectionKind::ReverseZ, ProjectionKind::GlInfinite, ProjectionKind::DepthClamp] {
            let eye = view.eye();
            let posed = View::look_at(eye, eye + forward, Vec3::Y, fovy, 0.1, 1600.0, kind, 96, 72);
            for casting in [Casting::BackFaces, Casting::LitFaces, Casting::TwoSided] {
                let figures = testing::check_stencil(&caster, &light, &posed, Method::ZFail, casting);
                let figures = figures.unwrap_or_else(|e| panic!("{kind:?} {casting:?}: {e}"));
                assert!(figures.false_shadow + figures.leak <= 4, "{kind:?} {casting:?}: {figures:?}");
            }
        }
    }

    /// The case the rasterized sample found: a light 2.4e7 above a torus, the camera outside.
    /// Volume sides reach `(v - L, 0)`, about 1e7 in clip space, and the guard band clips them;
    /// clipping from that far endpoint put the new vertex ~1/3 of the screen off the edge's
    /// line, so z-pass and z-fail alike gave 170 gross false-shadow pixels.
    #[test]
    fn a_light_far_above_casts_the_true_shadow_with_either_method() {
        let mesh = shapes::torus(1.0, 0.4, 3, 3);
        let bounds = mesh.bounds();
        let light = Light::point(bounds.center() + Vec3::Y * bounds.size().max_element() * 1e7).unwrap();
        let side = Vec3::new(0.511, 0.5, 0.489).normalize();
        let radius = bounds.size().length() * 0.5;
        let view = View::look_at(
            bounds.center() + side * radius * 3.2,
            bounds.center(),
            Vec3::Y,
            1.0,
            radius * 0.05,
            radius * 400.0,
            ProjectionKind::GlInfinite,
            96,
            72,
        );
        let caster = ShadowCaster::new(&mesh);
        for method in [Method::ZPass, Method::ZFail] {
            let figures = testing::check_stencil(&caster, &light, &view, method, Casting::Auto);
            let figures = figures.unwrap_or_else(|e| panic!("{method:?}: {e}"));
            assert!(figures.truth_shadowed > 50, "the shadow must be in view: {figures:?}");
        }
    }

    /// docs/precision.md: the rasterized shadow of a mesh far from the origin. Its f32 input
    /// is exact, but the f32 view transform rounds every vertex by about an ulp of the offset
    /// (1 unit at 1e7), which moves boundaries by `ulp · focal length / distance` pixels.
    /// Re-centring the scene on the camera (subtracting an f32-exact offset) removes that.
    #[test]
    fn offsets_up_to_1e7_place_shadow_boundaries_within_the_view_transforms_rounding() {
        let sphere = shapes::icosphere(Vec3::ZERO, 64.0, 2);
        let run = |mesh: &shadow_volume::mesh::Mesh, shift: Vec3| {
            let light = Light::point(shift + Vec3::new(-40.0, 150.0, 25.0)).unwrap();
            let eye = shift + Vec3::new(120.0, 150.0, 230.0);
            let view = View::look_at(eye, shift, Vec3::Y, 0.8, 3.0, 1e5, ProjectionKind::ReverseZ, 128, 96);
            testing::check_stencil(&ShadowCaster::new(mesh), &light, &view, Method::ZFail, Casting::Auto)
        };
        let mut uncentred = Vec::new();
        for offset in [0.0, 1e5, 1e6, 1e7] {
            let shift = Vec3::new(offset, offset * 0.5, -offset);
            let moved = shapes::moved(&sphere, glam::Mat4::from_translation(shift));
            // ulp(1e6) = 1/16: a twelfth of a pixel here, so no mismatch is gross.
            if offset <= 1e6 {
                run(&moved, shift).unwrap_or_else(|e| panic!("offset {offset}: {e}"));
            }
            // The same f32 mesh, rounded at the offset, re-centred exactly: the input resolves.
            let centred = shapes::moved(&moved, glam::Mat4::from_translation(-shift));
            run(&centred, Vec3::ZERO).unwrap_or_else(|e| panic!("offset {offset}, re-centred: {e}"));
            let gross = match run(&moved, shift) {
                Ok(figures) | Err(testing::VolumeDefect::Gross { figures }) => figures.gross,
                Err(e) => panic!("offset {offset}: {e}"),
            };
            uncentred.push((offset, gross));
        }
        println!("offset and gross pixels uncentred (the view transform's rounding): {uncentred:?}");
    }

    /// Rasterized against truth on a sample of unplaced shapes, with every kind of camera; the
    /// counting method is the conservative automatic choice.
    #[test]
    fn a_rasterized_sample_matches_truth() {
        let cases = 80;
        // Per camera place: cases, and cases with gross mismatches.
        let places: RefCell<HashMap<CameraPlace, (usize, usize)>> = RefCell::default();
        // Lights the band puts on the surface: cases, and cases with gross mismatches.
        let on_surface = Cell::new((0usize, 0usize));
        // Per band light: log2 of D/S for its nearest band face, and gross pixels.
        let band_heights: RefCell<Vec<(f64, usize)>> = RefCell::default();
        // Lights exactly on a face (held to truth).
        let on_face = Cell::new(0usize);
        // Views in which the mesh covers no pixel centre (or only near-clipped ones).
        let uncovered = Cell::new(0usize);
        // Cameras inside the caster, which verify refuses.
        let refused = Cell::new(0usize);
        let scene = testing::closed_shape().prop_flat_map(|mesh| {
            let light = testing::adversarial_light(&mesh);
            (Just(mesh), light)
        });
        let scene = scene.prop_flat_map(|(mesh, light)| {
            let camera = testing::adversarial_camera(&mesh, &light);
            (Just(mesh), Just(light), camera)
        });
        runner(cases)
            .run(&scene, |(mesh, light, (view, place))| {
                let caster = ShadowCaster::new(&mesh);
                let bounds = mesh.bounds();
                let ground =
                    ground_quad(bounds.center(), bounds.size().max_element() * 60.0, default_ground_y(&bounds))
                        .unwrap();
                // Conservative with the ground in the scene, whether or not the check keeps it.
                let method = choose_method(&caster, Some(&ground), &light, &view).unwrap();
                let figures = testing::check_stencil(&caster, &light, &view, method, Casting::Auto);
                // A light within the band of a face it nearly touches is taken as on the surface
                // (docs/precision.md); truth takes it as given, on one side: counted, not held
                // to truth. A light exactly on a face is held to truth like any other.
                if testing::light_on_surface_by_the_band(&caster, &light) {
                    let gross = match figures {
                        Ok(_) => 0,
                        Err(testing::VolumeDefect::Gross { figures }) => figures.gross,
                        Err(testing::VolumeDefect::Verify(
                            VerifyError::NothingCovered
                            | VerifyError::AllNearClipped { .. }
                            | VerifyError::EyeInsideCaster { .. },
                        )) => 0,
                        Err(e) => return Err(TestCaseError::fail(format!("{light:?} {method:?}: {e}"))),
                    };
                    let (cases, with_gross) = on_surface.get();
                    on_surface.set((cases + 1, with_gross + (gross > 0) as usize));
                    band_heights.borrow_mut().push((nearest_band_plane(&caster, &light), gross));
                    return Ok(());
                }
                on_face.set(on_face.get() + light_on_a_face(&caster, &light) as usize);
                let gross = match figures {
                    // Inside a caster the camera sees faces from behind, where neither the
                    // stencil nor truth defines a shadow: counted, not held to truth.
                    Err(testing::VolumeDefect::Gross { figures }) if place == CameraPlace::InCaster => figures.gross,
                    // ... which verify now refuses, naming the fix.
                    Err(testing::VolumeDefect::Verify(VerifyError::EyeInsideCaster { .. }))
                        if place == CameraPlace::InCaster =>
                    {
                        refused.set(refused.get() + 1);
                        0
                    }
                    // ... and may see no pixel truth counts as covered at all; so may a near plane
                    // that cuts away a needle, or a needle thinner than the pixels between their
                    // centres: nothing to compare, no mismatch (counted, and bounded below).
                    Err(testing::VolumeDefect::Verify(
                        VerifyError::NothingCovered | VerifyError::AllNearClipped { .. },
                    )) => {
                        uncovered.set(uncovered.get() + 1);
                        0
                    }
                    other => other
                        .map(|_| 0)
                        .map_err(|e| TestCaseError::fail(format!("{place:?} {light:?} {method:?}: {e}")))?,
                };
                let mut places = places.borrow_mut();
                let entry = places.entry(place).or_default();
                entry.0 += 1;
                entry.1 += (gross > 0) as usize;
                Ok(())
            })
            .unwrap();
        println!(
            "rasterized: {cases} cases, (cases, with gross) per camera: {:?}; light exactly on a face (held to truth): {}; light on the surface by the band (cases, with gross): {:?}; covering no pixel: {}; eye inside the caster (refused): {}",
            places.into_inner(),
            on_face.get(),
            on_surface.get(),
            uncovered.get(),
            refused.get()
        );
        let heights: Vec<String> =
            band_heights.into_inner().iter().map(|(h, gross)| format!("2^{h:.1}: {gross}")).collect();
        println!("band lights, D/S of the nearest band face: gross pixels: {}", heights.join(", "));
        assert!(
            uncovered.get() * 4 < cases as usize,
            "most views must cover the mesh: {} of {cases} did not",
            uncovered.get()
        );
    }
}
