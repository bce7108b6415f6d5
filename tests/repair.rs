//! Mesh repair: hole filling and orientation on real scans and constructed cases, and the
//! repaired scan checked against ray-traced truth with one-sided casting.
#![cfg(feature = "repair")]

use glam::Vec3;
use shadow_volume::mesh::repair::{HoleRefusal, RepairOptions, fill_holes, orient, repair};
use shadow_volume::mesh::{Mesh, load_path, shapes, weld};
use shadow_volume::topology::{MeshDiagnostics, Topology};

fn fixture(name: &str) -> Mesh {
    let raw = load_path(format!("{}/fixtures/{name}", env!("CARGO_MANIFEST_DIR"))).unwrap();
    weld::weld(&raw, weld::Weld::Exact).unwrap().mesh
}

fn diagnose(mesh: &Mesh) -> MeshDiagnostics {
    MeshDiagnostics::compute(mesh, &Topology::build(mesh), mesh.positions().len(), 0)
}

/// A triangle as its rotation starting at the smallest index, so windings compare.
fn canonical(t: [u32; 3]) -> [u32; 3] {
    let k = (0..3).min_by_key(|&k| t[k]).unwrap();
    [t[k], t[(k + 1) % 3], t[(k + 2) % 3]]
}

#[test]
fn elephant_with_holes_closes_or_reports_each_refused_loop() {
    let mesh = fixture("elephant-with-holes.off");
    let before = diagnose(&mesh);
    assert!(before.boundary_edges > 1000, "the fixture is open: {before:?}");
    let (repaired, report) = repair(&mesh, &RepairOptions::default());
    let after = diagnose(&repaired);
    assert!(report.holes_filled > 0, "{report:?}");
    assert_eq!(repaired.triangles().len(), mesh.triangles().len() + report.triangles_added);
    // Every boundary edge left belongs to a refused loop.
    let refused_edges: usize = report.holes_refused.iter().map(|h| h.vertices.len()).sum();
    assert_eq!(after.boundary_edges, refused_edges, "{:?}", report.holes_refused);
    for hole in &report.holes_refused {
        let text = hole.to_string();
        assert!(text.starts_with(&format!("hole {}", hole.index)), "{text}");
    }
    if report.holes_refused.is_empty() {
        assert!(after.closed, "{after:?}");
        assert!(after.signed_volume > 0.0);
        assert_eq!((after.non_manifold_edges, after.inconsistent_edges), (0, 0));
    }
}

#[test]
fn flipped_faces_are_made_consistent_with_the_majority() {
    let sphere = shapes::icosphere(Vec3::new(1.0, 2.0, 3.0), 1.5, 3);
    let (positions, mut triangles) = sphere.clone().into_parts();
    let mut flipped = 0;
    for (k, t) in triangles.iter_mut().enumerate() {
        if k % 7 == 3 || k % 11 == 0 {
            t.swap(1, 2);
            flipped += 1;
        }
    }
    let scrambled = Mesh::new(positions, triangles).unwrap();
    assert!(diagnose(&scrambled).inconsistent_edges > 0);
    let (fixed, report) = orient(&scrambled);
    assert_eq!(report.faces_flipped, flipped);
    assert_eq!((report.components, report.non_orientable_edges, report.components_turned_outward), (1, 0, 0));
    let got: Vec<[u32; 3]> = fixed.triangles().iter().map(|&t| canonical(t)).collect();
    let want: Vec<[u32; 3]> = sphere.triangles().iter().map(|&t| canonical(t)).collect();
    assert_eq!(got, want);
}

#[test]
fn inward_sphere_is_turned_outward() {
    let inward = shapes::inward_sphere(3);
    assert!(diagnose(&inward).signed_volume < 0.0);
    let (fixed, report) = repair(&inward, &RepairOptions::default());
    assert_eq!(report.faces_flipped, inward.triangles().len());
    assert_eq!(report.components_turned_outward, 1);
    let d = diagnose(&fixed);
    assert!(d.closed && d.signed_volume > 0.0, "{d:?}");
}

#[test]
fn mostly_inward_scrambled_sphere_with_a_hole_ends_closed_and_outward() {
    // Inward, a few faces the other way, and a hole: only orient + fill + orient again fixes it.
    let (positions, mut triangles) = shapes::inward_sphere(3).into_parts();
    triangles.truncate(triangles.len() - 5);
    triangles.iter_mut().step_by(9).for_each(|t| t.swap(1, 2));
    let mesh = Mesh::new(positions, triangles).unwrap();
    let (fixed, report) = repair(&mesh, &RepairOptions::default());
    assert!(report.holes_filled > 0 && report.holes_refused.is_empty(), "{report:?}");
    let d = diagnose(&fixed);
    assert!(d.closed && d.signed_volume > 0.0, "{d:?}");
}

/// A cone over a bow-tie loop in the plane z = 0, lobes of unequal area: the loop has a
/// best-fit plane but crosses itself on it.
fn bow_tie_cone() -> Mesh {
    let rim =
        [Vec3::new(-2.0, -2.0, 0.0), Vec3::new(-2.0, 2.0, 0.0), Vec3::new(1.0, -1.0, 0.0), Vec3::new(1.0, 1.0, 0.0)];
    let mut positions = rim.to_vec();
    positions.push(Vec3::new(-0.5, 0.0, 1.0));
    // Faces run against the loop 0 → 1 → 2 → 3, so it is their boundary's fill direction.
    let triangles = (0..4u32).map(|i| [(i + 1) % 4, i, 4]).collect();
    Mesh::new(positions, triangles).unwrap()
}

#[test]
fn non_simple_hole_is_refused_with_a_reason_naming_it() {
    let cone = bow_tie_cone();
    let (same, report) = fill_holes(&cone);
    assert_eq!(same, cone, "a refused loop changes nothing");
    assert_eq!((report.filled.len(), report.triangles_added), (0, 0));
    let [hole] = report.refused.as_slice() else { panic!("one refusal: {report:?}") };
    assert_eq!(hole.vertices.len(), 4);
    assert!(matches!(hole.reason, HoleRefusal::Crossing(..)), "{hole:?}");
    let text = hole.to_string();
    assert!(text.contains("hole 0 (4 vertices") && text.contains("not simple"), "{text}");
}

#[test]
fn coincident_projections_are_refused() {
    // A flat loop with a spike out and back: vertices 2 and 4 are distinct but at one position.
    let positions = vec![
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(2.0, 0.0, 0.0),
        Vec3::new(2.0, 2.0, 0.0),
        Vec3::new(0.0, 2.0, 0.0),
        Vec3::new(2.0, 2.0, 0.0),
        Vec3::new(1.0, 1.0, 3.0), // apex
        Vec3::new(3.0, 3.0, 0.0),
    ];
    let rim: [u32; 6] = [0, 1, 2, 6, 4, 3];
    let triangles = (0..6).map(|i| [rim[(i + 1) % 6], rim[i], 5]).collect();
    let (_, report) = fill_holes(&Mesh::new(positions, triangles).unwrap());
    let [hole] = report.refused.as_slice() else { panic!("one refusal: {report:?}") };
    assert_eq!(hole.reason, HoleRefusal::CoincidentVertices(2, 4), "{hole}");
}

#[test]
fn open_cylinder_gets_both_caps_outward() {
    let tube = shapes::open_cylinder(1.0, 2.0, 24);
    let (capped, report) = repair(&tube, &RepairOptions::default());
    assert_eq!((report.holes_filled, report.triangles_added, report.faces_flipped), (2, 44, 0));
    let d = diagnose(&capped);
    assert!(d.closed && d.signed_volume > 0.0, "{d:?}");
    // The closed cylinder's volume: the caps are flat polygons over the rim.
    let polygon_area = 0.5 * 24.0 * (std::f64::consts::TAU / 24.0).sin();
    assert!((d.signed_volume - polygon_area * 2.0).abs() < 1e-4, "{}", d.signed_volume);
}

#[test]
fn options_select_the_steps() {
    let inward_open = {
        let (positions, mut triangles) = shapes::inward_sphere(2).into_parts();
        triangles.pop();
        Mesh::new(positions, triangles).unwrap()
    };
    let only_fill = RepairOptions { fill_holes: true, orient: false };
    let (filled, report) = repair(&inward_open, &only_fill);
    assert_eq!((report.holes_filled, report.faces_flipped), (1, 0));
    assert!(diagnose(&filled).signed_volume < 0.0, "no orientation asked for");
    let only_orient = RepairOptions { fill_holes: false, orient: true };
    let (oriented, report) = repair(&inward_open, &only_orient);
    assert_eq!((report.holes_filled, report.faces_flipped), (0, 0), "open: the sign of its volume means nothing");
    assert_eq!(oriented, inward_open);
}

#[test]
fn non_manifold_edges_are_left_alone_and_counted() {
    // Three fins on one edge.
    let positions = vec![Vec3::ZERO, Vec3::Y, Vec3::X, Vec3::Z, Vec3::new(-1.0, 0.0, -1.0)];
    let triangles = vec![[0, 1, 2], [0, 1, 3], [1, 0, 4]];
    let mesh = Mesh::new(positions, triangles).unwrap();
    let (oriented, report) = orient(&mesh);
    assert_eq!((report.non_manifold_edges, report.faces_flipped, report.components), (1, 0, 3));
    assert_eq!(oriented, mesh);
}

#[cfg(feature = "truth")]
#[test]
fn repaired_scan_casts_one_sided_and_matches_truth() {
    use shadow_volume::Light;
    use shadow_volume::caster::ShadowCaster;
    use shadow_volume::verify::compare::{Method, ProjectionKind, View};
    use shadow_volume::verify::run::{default_camera, default_ground_y, ground_quad, verify};
    use shadow_volume::{Casting, CastingRule};

    // The closed elephant made into a broken scan: holes where the faces around a few vertices
    // were, wound inward, with scattered faces the other way.
    let (positions, triangles) = fixture("elephant.off").into_parts();
    let holes = [100, 900, 1700, 2500];
    let mut triangles: Vec<[u32; 3]> =
        triangles.into_iter().filter(|t| !t.iter().any(|v| holes.contains(v))).map(|[a, b, c]| [a, c, b]).collect();
    triangles.iter_mut().step_by(13).for_each(|t| t.swap(1, 2));
    let broken = Mesh::new(positions, triangles).unwrap();
    let (mesh, report) = repair(&broken, &RepairOptions::default());
    assert_eq!((report.holes_filled, report.holes_refused.len()), (holes.len(), 0), "{report:?}");
    assert!(diagnose(&mesh).closed);
    let caster = ShadowCaster::new(&mesh);
    let bounds = mesh.bounds();
    let radius = bounds.size().length() * 0.5;
    let ground = ground_quad(bounds.center(), radius * 60.0, default_ground_y(&bounds)).unwrap();
    let (eye, target) = default_camera(&bounds);
    let lights = [
        Light::point(bounds.center() + Vec3::new(-0.6, 2.2, 0.4) * radius).unwrap(),
        Light::point(bounds.center() + Vec3::new(1.5, 0.6, -1.1) * radius).unwrap(),
        Light::directional(Vec3::new(0.3, -1.0, 0.5)).unwrap(),
    ];
    for light in lights {
        for (method, kind) in [(Method::ZFail, ProjectionKind::ReverseZ), (Method::ZPass, ProjectionKind::GlInfinite)] {
            let view = View::look_at(eye, target, Vec3::Y, 0.8, radius * 0.05, radius * 400.0, kind, 128, 96);
            let outcome = verify(&caster, Some(&ground), &light, &view, method, Casting::Auto).unwrap();
            assert_eq!(outcome.stats.casting, CastingRule::BackFaces, "the repaired scan is closed and outward");
            assert!(outcome.figures.truth_shadowed > 100, "{:?}", outcome.figures);
            assert_eq!(outcome.figures.gross, 0, "{light:?} {method:?}: {:?}", outcome.figures);
        }
    }
}

/// The closed elephant made into a broken scan: simple holes where the faces around a few
/// vertices were, wound inward, with scattered faces the other way.
#[cfg(feature = "cli")]
fn broken_elephant_file(dir: &std::path::Path) -> std::path::PathBuf {
    let (positions, triangles) = fixture("elephant.off").into_parts();
    let holes = [100, 900, 1700, 2500];
    let mut triangles: Vec<[u32; 3]> =
        triangles.into_iter().filter(|t| !t.iter().any(|v| holes.contains(v))).map(|[a, b, c]| [a, c, b]).collect();
    triangles.iter_mut().step_by(13).for_each(|t| t.swap(1, 2));
    let path = dir.join("broken-elephant.obj");
    let mut bytes = Vec::new();
    shadow_volume::mesh::write::write_obj(&mut bytes, &Mesh::new(positions, triangles).unwrap()).unwrap();
    std::fs::write(&path, bytes).unwrap();
    path
}

#[cfg(feature = "cli")]
fn run_cli(args: &[&str]) -> (std::process::ExitStatus, serde_json::Value, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_shadow-volume")).args(args).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    let json = serde_json::from_slice(&out.stdout).unwrap_or(serde_json::Value::Null);
    (out.status, json, stderr)
}

#[cfg(feature = "cli")]
#[test]
fn cli_repair_reports_fills_refusals_and_the_result() {
    let dir = tempfile::tempdir().unwrap();
    let input = format!("{}/fixtures/elephant-with-holes.off", env!("CARGO_MANIFEST_DIR"));
    let out = dir.path().join("repaired.obj");
    let (status, json, stderr) = run_cli(&["repair", &input, "-o", out.to_str().unwrap(), "--json"]);
    assert!(status.success(), "{stderr}");
    let (library, report) = repair(&fixture("elephant-with-holes.off"), &RepairOptions::default());
    assert_eq!(json["holes_filled"], report.holes_filled);
    assert_eq!(json["triangles_added"], report.triangles_added);
    assert_eq!(json["faces_flipped"], report.faces_flipped);
    let refused = json["holes_refused"].as_array().unwrap();
    assert_eq!(refused.len(), report.holes_refused.len());
    for (got, want) in refused.iter().zip(&report.holes_refused) {
        assert_eq!(got["index"], want.index);
        assert_eq!(got["reason"], want.reason.to_string());
    }
    // The inspect keys describe the written file.
    let written = weld::weld(&load_path(&out).unwrap(), weld::Weld::Exact).unwrap().mesh;
    let d = diagnose(&written);
    assert_eq!(written.triangles().len(), library.triangles().len());
    assert_eq!(json["triangles"], d.triangles);
    assert_eq!(json["boundary_edges"], d.boundary_edges);
    assert_eq!(json["closed"], d.closed);
    for key in ["vertices", "welded_vertices", "edges", "components", "genus", "signed_volume", "inconsistent_edges"] {
        assert!(json.get(key).is_some(), "{key} missing: {json}");
    }
}

#[cfg(feature = "cli")]
#[test]
fn cli_repair_writes_an_outward_glb() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("inward.obj");
    let inward = shapes::inward_sphere(2);
    let mut bytes = Vec::new();
    shadow_volume::mesh::write::write_obj(&mut bytes, &inward).unwrap();
    std::fs::write(&input, bytes).unwrap();
    let out = dir.path().join("outward.glb");
    let (status, json, stderr) =
        run_cli(&["repair", input.to_str().unwrap(), "-o", out.to_str().unwrap(), "--orient", "--json"]);
    assert!(status.success(), "{stderr}");
    assert_eq!(json["faces_flipped"], inward.triangles().len());
    assert_eq!(json["holes_filled"], 0);
    let d = diagnose(&load_path(&out).unwrap());
    assert!(d.closed && d.signed_volume > 0.0, "{d:?}");

    let (status, _, stderr) = run_cli(&["repair", input.to_str().unwrap(), "-o", "out.stl"]);
    assert_eq!(status.code(), Some(2));
    assert!(stderr.contains(".obj or .glb"), "{stderr}");
}

#[cfg(feature = "cli")]
#[test]
fn cli_bake_and_verify_repair_a_scan_in_one_step() {
    let dir = tempfile::tempdir().unwrap();
    let input = broken_elephant_file(dir.path());
    let input = input.to_str().unwrap();
    let bake = |extra: &[&str]| {
        let mut args = vec!["bake", input, "--light", "point:0.3,1.5,0.2", "--json", "--quiet"];
        args.extend_from_slice(extra);
        let (status, json, stderr) = run_cli(&args);
        assert!(status.success(), "{stderr}");
        json
    };
    let plain = bake(&[]);
    assert_eq!((plain["closed"].as_bool(), plain["lights"][0]["casting"].as_str()), (Some(false), Some("TwoSided")));
    let repaired = bake(&["--fill-holes", "--orient"]);
    assert_eq!(
        (repaired["closed"].as_bool(), repaired["lights"][0]["casting"].as_str()),
        (Some(true), Some("BackFaces"))
    );

    let (status, json, stderr) =
        run_cli(&["verify", input, "--fill-holes", "--orient", "--size", "160x120", "--json", "--max-gross", "0"]);
    assert!(status.success(), "{stderr}");
    assert_eq!(json["casting"], "BackFaces");
    assert_eq!(json["figures"]["gross"], 0);
}
