//! Compact far caps: the stencil of every pixel equals the full cap's, in both layouts, on the
//! fixtures, on procedural shapes (nested loops, several components, two-sided casting) and in a
//! property test; and the full cap is kept, with a reason, where compact does not apply.
#![cfg(all(feature = "compact-caps", feature = "obj"))]

use glam::{Mat4, Vec3};
use proptest::prelude::*;
use shadow_volume::Casting;
use shadow_volume::Light;
use shadow_volume::caster::{ShadowCaster, VolumeOptions, VolumeScratch, VolumeStats};
use shadow_volume::mesh::{Mesh, load_path, shapes, weld};
use shadow_volume::verify::compare::{Method, ProjectionKind, View, depth_pass, draw_volume, volume_pass};
use shadow_volume::verify::raster::Framebuffer;
use shadow_volume::volume::{Caps, FarCap, FarCapFallback, HVertex, VolumeBuffers, VolumeIndexBuffer};

fn fixture(name: &str) -> Mesh {
    let raw = load_path(format!("{}/fixtures/{name}", env!("CARGO_MANIFEST_DIR"))).unwrap();
    weld::weld(&raw, weld::Weld::Exact).unwrap().mesh
}

fn options(far_cap: FarCap, casting: Casting) -> VolumeOptions {
    VolumeOptions { far_cap, casting, caps: Caps::ZFail, ..VolumeOptions::default() }
}

/// The z-fail stencil of one volume over the caster's own depth, plus a ground far below.
fn stencil(caster: &ShadowCaster, view: &View, draw: impl FnOnce(&mut Framebuffer)) -> Vec<u8> {
    let bounds = caster.mesh().bounds();
    let radius = bounds.size().length() * 0.5;
    let ground = shapes::cuboid(
        bounds.center() - Vec3::new(radius * 30.0, radius * 3.0, radius * 30.0),
        bounds.center() + Vec3::new(radius * 30.0, -radius * 2.0, radius * 30.0),
    );
    let scene = Mesh::merge(&[caster.mesh().clone(), ground]).unwrap();
    let indices: Vec<u32> = scene.triangles().iter().flatten().copied().collect();
    let mut fb = Framebuffer::new(view.width, view.height).unwrap();
    depth_pass(&mut fb, view, scene.positions(), &indices).unwrap();
    draw(&mut fb);
    fb.stencil().to_vec()
}

/// Builds compact and full volumes in both layouts and checks the stencils are identical.
/// Returns the compact build's statistics.
fn check(caster: &ShadowCaster, light: &Light, view: &View, casting: Casting) -> (VolumeStats, VolumeStats) {
    let mut scratch = VolumeScratch::new();
    let mut images = Vec::new();
    let mut stats = Vec::new();
    for far_cap in [FarCap::Compact, FarCap::Full] {
        let opts = options(far_cap, casting);
        let mut volume = VolumeBuffers::new();
        let s = caster.build(light, &opts, &mut scratch, &mut volume).unwrap();
        images.push(stencil(caster, view, |fb| {
            volume_pass(fb, view, &volume, Method::ZFail).unwrap();
        }));
        // The GPU layout, drawn through the reference shader.
        let mut gpu = VolumeIndexBuffer::new();
        let g = caster.build_indices(light, &opts, &mut scratch, &mut gpu).unwrap();
        assert_eq!((g.far_cap, g.far_cap_fallback), (s.far_cap, s.far_cap_fallback));
        // Both layouts split far edges wider than 120° (the GPU layout with extra vertices).
        assert_eq!(g, s);
        assert_eq!(gpu.ranges(), volume.ranges(), "the layouts agree part by part");
        let shared = caster.to_extrusion_vertices();
        let count = (shared.vertices().len() + gpu.extra_vertices().len()) as u32;
        let shaded: Vec<HVertex> =
            (0..count).map(|i| shared.shade_with_extra(i, gpu.extra_vertices(), light)).collect();
        images.push(stencil(caster, view, |fb| {
            draw_volume(fb, view, &shaded, &gpu.indices()[gpu.ranges().zfail()], Method::ZFail).unwrap();
        }));
        stats.push(s);
    }
    let (compact, full) = (stats[0], stats[1]);
    assert_eq!(full.far_cap, Some(FarCap::Full));
    assert_eq!(full.far_cap_fallback, None);
    let differing = |a: &[u8], b: &[u8]| a.iter().zip(b).filter(|(x, y)| x != y).count();
    for (k, image) in images.iter().enumerate().skip(1) {
        assert_eq!(differing(&images[0], image), 0, "image {k} differs from compact CPU: {compact:?}");
    }
    SHADOWED.with(|n| n.set(n.get() + images[0].iter().any(|&s| s != 0) as usize));
    (compact, full)
}

thread_local! {
    /// How many checked images held some shadow (so that agreement is not vacuous).
    static SHADOWED: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
}

fn views(caster: &ShadowCaster) -> Vec<View> {
    let bounds = caster.mesh().bounds();
    let (center, radius) = (bounds.center(), bounds.size().length() * 0.5);
    let eyes = [Vec3::new(2.0, 2.5, 3.0), Vec3::new(-3.0, 1.0, 0.5), Vec3::new(0.3, 4.0, -1.0)];
    eyes.iter()
        .zip([ProjectionKind::ReverseZ, ProjectionKind::GlInfinite, ProjectionKind::DepthClamp])
        .map(|(&e, kind)| {
            View::look_at(center + e * radius, center, Vec3::Y, 1.0, radius * 0.05, radius * 400.0, kind, 96, 72)
        })
        .collect()
}

fn lights(caster: &ShadowCaster) -> Vec<Light> {
    let bounds = caster.mesh().bounds();
    let (center, radius) = (bounds.center(), bounds.size().length() * 0.5);
    [Vec3::new(0.4, 2.0, 0.3), Vec3::new(-1.5, 1.2, 0.8), Vec3::new(0.2, 1.05, -0.1), Vec3::new(3.0, 0.5, -2.0)]
        .iter()
        .map(|&p| Light::point(center + p * radius).unwrap())
        .collect()
}

fn check_all(mesh: &Mesh, casting: Casting) -> Vec<VolumeStats> {
    let caster = ShadowCaster::new(mesh);
    let mut out = Vec::new();
    SHADOWED.with(|n| n.set(0));
    for light in lights(&caster) {
        for view in views(&caster) {
            let (compact, full) = check(&caster, &light, &view, casting);
            out.push(compact);
            if compact.far_cap == Some(FarCap::Compact) {
                assert!(compact.far_cap_triangles <= full.far_cap_triangles, "{compact:?} {full:?}");
                // The target: at most two triangles per silhouette edge.
                assert!(compact.far_cap_triangles <= 2 * compact.silhouette_edges, "{compact:?}");
            }
        }
    }
    assert!(SHADOWED.with(|n| n.get()) * 2 >= out.len(), "most views see some shadow");
    out
}

#[test]
fn compact_caps_give_the_full_caps_stencil_on_the_bunny() {
    let stats = check_all(&fixture("bunny.obj"), Casting::Auto);
    assert!(stats.iter().any(|s| s.far_cap == Some(FarCap::Compact)), "{stats:?}");
}

#[test]
fn compact_caps_give_the_full_caps_stencil_on_the_elephant() {
    let stats = check_all(&fixture("elephant.off"), Casting::Auto);
    assert!(stats.iter().any(|s| s.far_cap == Some(FarCap::Compact)), "{stats:?}");
}

#[test]
fn compact_caps_on_shapes_with_many_loops_and_two_sided_casting() {
    let tilted = |m: &Mesh| shapes::moved(m, Mat4::from_rotation_x(0.7) * Mat4::from_rotation_z(0.3));
    let cases = [
        (shapes::unit_cube(), Casting::Auto),
        (shapes::icosphere(Vec3::ZERO, 1.0, 3), Casting::Auto),
        // A torus seen from above: nested loops (outer rim, inner hole).
        (shapes::torus(1.0, 0.35, 24, 12), Casting::Auto),
        (tilted(&shapes::torus(1.0, 0.35, 24, 12)), Casting::Auto),
        (shapes::disjoint_spheres(5), Casting::Auto),
        // Open meshes cast two-sided: every face counts with its own sign.
        (shapes::grid(6, 2.0, 0.0), Casting::TwoSided),
    ];
    for (mesh, casting) in cases {
        let stats = check_all(&mesh, casting);
        assert!(stats.iter().any(|s| s.far_cap == Some(FarCap::Compact)), "{stats:?}");
    }
    // A few faces: whichever cap is smaller, with the same stencil.
    check_all(&tilted(&shapes::book()), Casting::Auto);
    // Two layers of a small open cylinder: winding 2 over the shadow, so the compact cap is not
    // smaller and the full one is kept; the stencils still agree (checked either way).
    let stats = check_all(&shapes::open_cylinder(0.6, 1.5, 16), Casting::TwoSided);
    assert!(stats.iter().all(|s| s.far_cap == Some(FarCap::Full)), "{stats:?}");
    assert!(stats.iter().any(|s| s.far_cap_fallback == Some(FarCapFallback::NotSmaller)), "{stats:?}");
}

#[test]
fn compact_cap_of_a_convex_caster_is_one_triangle_per_silhouette_edge_but_two() {
    let caster = ShadowCaster::new(&shapes::icosphere(Vec3::ZERO, 1.0, 3));
    let light = Light::point(Vec3::new(0.5, 4.0, 0.3)).unwrap();
    let mut volume = VolumeBuffers::new();
    let stats =
        caster.build(&light, &options(FarCap::Compact, Casting::Auto), &mut VolumeScratch::new(), &mut volume).unwrap();
    assert_eq!((stats.far_cap, stats.far_cap_fallback), (Some(FarCap::Compact), None));
    // One simple loop of n edges: n - 2 triangles.
    assert_eq!(stats.far_cap_triangles, stats.silhouette_edges - 2);
    assert_eq!(volume.ranges().far_cap_indices as usize, 3 * stats.far_cap_triangles);
}

#[test]
fn the_full_cap_is_kept_with_a_reason_where_compact_does_not_apply() {
    // A light in the torus's hole, in its plane: the torus surrounds it.
    let caster = ShadowCaster::new(&shapes::torus(1.0, 0.35, 24, 12));
    let light = Light::point(Vec3::new(0.05, 0.0, 0.02)).unwrap();
    let mut volume = VolumeBuffers::new();
    let mut scratch = VolumeScratch::new();
    let stats = caster.build(&light, &options(FarCap::Compact, Casting::Auto), &mut scratch, &mut volume).unwrap();
    assert_eq!((stats.far_cap, stats.far_cap_fallback), (Some(FarCap::Full), Some(FarCapFallback::NotOneSided)));
    // z-pass and directional lights have no far cap.
    let zpass = VolumeOptions { caps: Caps::ZPass, ..VolumeOptions::default() };
    let above = Light::point(Vec3::new(0.0, 3.0, 0.0)).unwrap();
    let stats = caster.build(&above, &zpass, &mut scratch, &mut volume).unwrap();
    assert_eq!((stats.far_cap, stats.far_cap_fallback), (None, None));
    let sun = Light::directional(Vec3::new(0.1, -1.0, 0.0)).unwrap();
    let stats = caster.build(&sun, &VolumeOptions::default(), &mut scratch, &mut volume).unwrap();
    assert_eq!((stats.far_cap, stats.far_cap_triangles), (None, 0));
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    #[test]
    fn compact_and_full_caps_agree_on_every_pixel(
        shape in 0usize..4,
        light in (-3.0f32..3.0, 0.5f32..4.0, -3.0f32..3.0),
        eye in (-4.0f32..4.0, -1.0f32..4.0, -4.0f32..4.0),
        angle in 0.0f32..6.3,
    ) {
        let base = match shape {
            0 => shapes::torus(1.0, 0.35, 16, 8),
            1 => shapes::disjoint_spheres(3),
            2 => shapes::book(),
            _ => shapes::open_cylinder(0.6, 1.5, 12),
        };
        let casting = if shape == 3 { Casting::TwoSided } else { Casting::Auto };
        let mesh = shapes::moved(&base, Mat4::from_rotation_x(angle) * Mat4::from_rotation_y(angle * 0.7));
        let caster = ShadowCaster::new(&mesh);
        let light = Light::point(Vec3::new(light.0, light.1, light.2) * 1.5).unwrap();
        let eye = Vec3::new(eye.0, eye.1, eye.2);
        prop_assume!(eye.length() > 2.5);
        let view = View::look_at(eye * 1.5, Vec3::ZERO, Vec3::Y, 1.0, 0.05, 500.0, ProjectionKind::ReverseZ, 64, 48);
        let mut volume = VolumeBuffers::new();
        let mut scratch = VolumeScratch::new();
        let mut images = Vec::new();
        for far_cap in [FarCap::Compact, FarCap::Full] {
            caster.build(&light, &options(far_cap, casting), &mut scratch, &mut volume).unwrap();
            images.push(stencil(&caster, &view, |fb| { volume_pass(fb, &view, &volume, Method::ZFail).unwrap(); }));
        }
        prop_assert_eq!(&images[0], &images[1]);
    }
}

#[cfg(feature = "cli")]
#[test]
fn bake_reports_the_far_cap_and_takes_far_cap_full() {
    let bunny = format!("{}/fixtures/bunny.obj", env!("CARGO_MANIFEST_DIR"));
    let bake = |extra: &[&str]| {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_shadow-volume"))
            .args(["bake", &bunny, "--light", "point:3,20,2", "--light", "dir:0,-1,0.1", "--json"])
            .args(extra)
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        json["lights"].as_array().unwrap().clone()
    };
    let compact = bake(&[]);
    let full = bake(&["--far-cap", "full"]);
    assert_eq!(compact[0]["far_cap"], "compact");
    assert_eq!(full[0]["far_cap"], "full");
    assert!(compact[0]["far_cap_triangles"].as_u64() < full[0]["far_cap_triangles"].as_u64());
    // A directional light has no far cap.
    assert!(compact[1]["far_cap"].is_null() && full[1]["far_cap"].is_null());
    assert_eq!(compact[1]["far_cap_triangles"], 0);
}

// ---------------------------------------------------------------------------------------------
// Near caps (issue 12, part 2): what can be saved there. Figures in docs/near-caps.md.

/// The z-fail stencil of `volume` over the caster's own depth and the ground.
fn zfail_stencil(caster: &ShadowCaster, view: &View, volume: &VolumeBuffers) -> Vec<u8> {
    stencil(caster, view, |fb| {
        volume_pass(fb, view, volume, Method::ZFail).unwrap();
    })
}

/// Either side of the silhouette closes the volume on the caster's surface: the faces turned
/// away from the light (the default) or those turned towards it. Both give every pixel the same
/// stencil, so the near cap may be whichever side has fewer triangles. Prints how many that
/// saves.
#[test]
fn either_side_of_the_silhouette_is_a_near_cap_with_the_same_stencil() {
    let meshes = [
        ("bunny", fixture("bunny.obj")),
        ("elephant", fixture("elephant.off")),
        ("torus", shapes::torus(1.0, 0.35, 24, 12)),
        ("icosphere", shapes::icosphere(Vec3::ZERO, 1.0, 3)),
    ];
    let mut scratch = VolumeScratch::new();
    let (mut back_total, mut smaller_total, mut images) = (0, 0, 0);
    for (name, mesh) in meshes {
        let caster = ShadowCaster::new(&mesh);
        for light in lights(&caster) {
            let mut near_caps = Vec::new();
            let mut stencils = Vec::new();
            for casting in [Casting::BackFaces, Casting::LitFaces] {
                let mut volume = VolumeBuffers::new();
                let s = caster.build(&light, &options(FarCap::Compact, casting), &mut scratch, &mut volume).unwrap();
                near_caps.push(s.near_cap_triangles);
                stencils
                    .push(views(&caster).iter().map(|view| zfail_stencil(&caster, view, &volume)).collect::<Vec<_>>());
            }
            for (k, (back, lit)) in stencils[0].iter().zip(&stencils[1]).enumerate() {
                let differing = back.iter().zip(lit).filter(|(a, b)| a != b).count();
                assert_eq!(differing, 0, "{name}, {light:?}, view {k}: back-face and lit-face near caps differ");
                images += back.iter().any(|&s| s != 0) as usize;
            }
            let [back, lit] = [near_caps[0], near_caps[1]];
            println!("near cap, {name}, {light:?}: {back} back faces, {lit} lit faces");
            back_total += back;
            smaller_total += back.min(lit);
        }
    }
    assert!(images > 0, "some view shows a shadow");
    println!(
        "near caps: back faces {back_total} triangles; the smaller side {smaller_total} ({:.1}% fewer)",
        100.0 * (1.0 - smaller_total as f64 / back_total as f64)
    );
}

/// What fewer triangles on the same surface would need, re-triangulating coplanar faces, breaks
/// the depth test: a box's back-face cap with each quad split along its other diagonal covers
/// the same faces, but its depth no longer ties with the depth pass's everywhere, so the
/// self-shadowed faces in view lose pixels of their shadow (or gain them).
#[test]
fn a_near_cap_of_other_triangles_on_the_same_faces_breaks_the_depth_ties() {
    let caster = ShadowCaster::new(&shapes::cuboid(Vec3::new(-1.0, -0.6, -0.8), Vec3::new(1.0, 0.6, 0.8)));
    // The camera sees the +x, +y and +z faces; the light is behind +z's plane, so +z is a back
    // face in view, drawn again as the near cap.
    let light = Light::point(Vec3::new(2.0, 5.0, -4.0)).unwrap();
    let mut volume = VolumeBuffers::new();
    caster.build(&light, &options(FarCap::Full, Casting::BackFaces), &mut VolumeScratch::new(), &mut volume).unwrap();
    let mut flipped = volume.indices().to_vec();
    let near = volume.ranges().near_cap();
    let at = |i: u32| Vec3::from_slice(&volume.vertices()[i as usize][..3]);
    let mut triangles: Vec<[u32; 3]> = flipped[near.clone()].chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect();
    let mut quads = 0;
    for i in 0..triangles.len() {
        for j in i + 1..triangles.len() {
            let (t1, t2) = (triangles[i], triangles[j]);
            // t1 = (u1, x, y) with x → y shared; t2 holds y → x and u2. The quad is u1, x, u2, y.
            let Some(k) = (0..3).find(|&k| !t2.contains(&t1[k])) else { continue };
            let [u1, x, y] = [t1[k], t1[(k + 1) % 3], t1[(k + 2) % 3]];
            let Some(&u2) = t2.iter().find(|v| !t1.contains(v)) else { continue };
            let normal = (at(x) - at(u1)).cross(at(y) - at(u1));
            if !(t2.contains(&x) && t2.contains(&y)) || normal.dot(at(u2) - at(u1)) != 0.0 {
                continue;
            }
            (triangles[i], triangles[j]) = ([u1, x, u2], [u1, u2, y]);
            quads += 1;
        }
    }
    flipped[near].copy_from_slice(triangles.as_flattened());
    assert!(quads >= 3, "the box's back faces pair into quads ({quads})");
    let other = VolumeBuffers::from_parts(volume.vertices().to_vec(), flipped, volume.ranges()).unwrap();
    let (mut pixels, mut differing) = (0, 0);
    for size in [(160, 120), (203, 151), (256, 192)] {
        let view = View::look_at(
            Vec3::new(3.1, 2.7, 3.6),
            Vec3::ZERO,
            Vec3::Y,
            0.9,
            0.05,
            400.0,
            ProjectionKind::ReverseZ,
            size.0,
            size.1,
        );
        let (a, b) = (zfail_stencil(&caster, &view, &volume), zfail_stencil(&caster, &view, &other));
        assert!(a.iter().any(|&s| s != 0), "the view shows a shadow");
        pixels += a.len();
        differing += a.iter().zip(&b).filter(|(x, y)| x != y).count();
    }
    println!("near cap on other triangles of the same faces: {differing} of {pixels} px change");
    assert!(differing > 0, "re-triangulated near caps kept every tie");
}
