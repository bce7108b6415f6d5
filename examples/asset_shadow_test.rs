//! What a game's test suite can assert about its own asset with `shadow_volume::testing`:
//! under adversarial lights (at a vertex, on an edge, in a face's plane, inside, far away,
//! directional) the asset's volume is closed, finite and winds as exact segment tests on the
//! mesh say, and from adversarial cameras its stencil matches ray-traced truth.
//!
//! Run with `cargo run --example asset_shadow_test --features proptest,truth,obj`
//! (optionally with a mesh path; the default is `fixtures/bunny.obj`). Exits non-zero on the
//! first failing case, after proptest has shrunk it.

use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use shadow_volume::Casting;
use shadow_volume::caster::{ShadowCaster, VolumeOptions};
use shadow_volume::mesh::{load_path, weld};
use shadow_volume::testing::{self, CameraPlace, VolumeDefect};
use shadow_volume::verify::compare::Method;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path =
        std::env::args().nth(1).unwrap_or_else(|| concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/bunny.obj").into());
    let asset = weld::weld(&load_path(&path)?, weld::Weld::Exact)?.mesh;
    let caster = ShadowCaster::new(&asset);
    println!("{path}: {} triangles, closed: {}", asset.triangles().len(), caster.is_closed());
    let points = testing::sample_points(&asset.bounds(), 64, 1);
    let config = |cases| Config { cases, failure_persistence: None, ..Config::default() };

    // Cheap exact checks for many lights.
    let (checked, snapped) = (std::cell::Cell::new(0), std::cell::Cell::new(0));
    TestRunner::new(config(64)).run(&testing::adversarial_light(&asset), |light| {
        // Faces whose plane passes within f32 rounding of the light cast nothing: docs/precision.md.
        snapped.set(snapped.get() + testing::snapped_faces(&caster, &light));
        let volume = testing::check_volume(&caster, &light, &VolumeOptions::default(), &points);
        volume.map_err(|e| TestCaseError::fail(format!("{light:?}: {e}")))?;
        checked.set(checked.get() + 1);
        Ok(())
    })?;
    println!("volumes: {} lights checked, {} faces in-plane by the band", checked.get(), snapped.get());

    // The stencil against truth for a few lights and cameras (slower: a ray per pixel).
    let scene = testing::adversarial_light(&asset).prop_flat_map(|light| {
        let camera = testing::adversarial_camera(&asset, &light);
        (Just(light), camera)
    });
    let stencils = std::cell::Cell::new(0);
    TestRunner::new(config(8)).run(&scene, |(light, (view, place))| {
        if place == CameraPlace::InCaster {
            return Ok(()); // inside a caster neither the stencil nor truth defines a shadow
        }
        match testing::check_stencil(&caster, &light, &view, Method::ZFail, Casting::Auto) {
            Ok(_) => stencils.set(stencils.get() + 1),
            // The camera may look past the asset when the light is far off its bounds.
            Err(VolumeDefect::Verify(shadow_volume::verify::run::VerifyError::NothingCovered)) => {}
            Err(e) => return Err(TestCaseError::fail(format!("{place:?} {light:?}: {e}"))),
        }
        Ok(())
    })?;
    println!("stencils: {} views match truth (0 gross mismatches)", stencils.get());
    Ok(())
}
