//! End to end: volumes drawn by the stencil rasterizer against ray-traced truth, on fixtures
//! and procedural meshes, many lights and cameras, every projection remedy.
#![cfg(all(feature = "truth", feature = "obj"))]

use glam::Vec3;
use shadow_volume::Light;
use shadow_volume::caster::ShadowCaster;
use shadow_volume::mesh::{Mesh, load_path, shapes, weld};
use shadow_volume::silhouette::Casting;
use shadow_volume::verify::compare::{Method, ProjectionKind, View};
use shadow_volume::verify::run::{default_camera, default_ground_y, ground_quad, verify};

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
    let ground = ground_quad(bounds.center(), radius * 60.0, default_ground_y(&bounds));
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
