//! Mesh repair: hole filling and orientation on real scans and constructed cases, and the
//! repaired scan checked against ray-traced truth with one-sided casting.
#![cfg(feature = "repair")]

use glam::Vec3;
use shadow_volume::mesh::repair::{
    FillMethod, HoleRefusal, MAX_SPACE_FILL_VERTICES, RepairOptions, fill_holes, orient, repair,
};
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

/// The triangles from `first_new` on that meet another triangle of `mesh` beyond what they
/// share, by parry3d (an independent test, in f32): each triangle shrunk towards its centroid
/// by 1% of its size (the mesh scaled to a size of 1000 first), so that neighbours sharing an
/// edge or a vertex meet only if they fold onto or cut through each other.
fn intersecting_new_triangles(mesh: &Mesh, first_new: usize) -> Vec<(usize, usize)> {
    use parry3d::math::Pose;
    use parry3d::query::intersection_test;
    use parry3d::shape::Triangle;
    let scale = 1000.0 / mesh.bounds().size().max_element();
    let shrunk: Vec<(Triangle, shadow_volume::mesh::Bounds)> = mesh
        .triangles()
        .iter()
        .map(|t| {
            // Scaled to a size of 1000: parry's tolerances are absolute.
            let p = t.map(|v| (mesh.positions()[v as usize] - mesh.bounds().min) * scale);
            let centroid = (p[0] + p[1] + p[2]) / 3.0;
            let q = p.map(|v| centroid + (v - centroid) * 0.99);
            let v = |p: Vec3| parry3d::math::Vector::new(p.x, p.y, p.z);
            let bounds = shadow_volume::mesh::Bounds { min: q[0].min(q[1]).min(q[2]), max: q[0].max(q[1]).max(q[2]) };
            (Triangle::new(v(q[0]), v(q[1]), v(q[2])), bounds)
        })
        .collect();
    let overlap = |a: &shadow_volume::mesh::Bounds, b: &shadow_volume::mesh::Bounds| {
        a.min.cmple(b.max).all() && b.min.cmple(a.max).all()
    };
    let mut found = Vec::new();
    for i in first_new..shrunk.len() {
        for j in 0..shrunk.len() {
            if j == i || (j >= first_new && j < i) || !overlap(&shrunk[i].1, &shrunk[j].1) {
                continue;
            }
            let hit = intersection_test(&Pose::IDENTITY, &shrunk[i].0, &Pose::IDENTITY, &shrunk[j].0).unwrap();
            if hit.intersecting {
                found.push((i, j));
            }
        }
    }
    found
}

/// Issue 21 item 11: the 3 loops whose projection is not simple were refused; they are filled
/// in 3D now, so every one of the 171 is, and the scan comes out closed and outward, with no
/// fill triangle crossing the surface or another fill.
#[test]
fn elephant_with_holes_is_closed_by_filling_every_hole() {
    let mesh = fixture("elephant-with-holes.off");
    let before = diagnose(&mesh);
    assert!(before.boundary_edges > 1000, "the fixture is open: {before:?}");
    let (repaired, report) = repair(&mesh, &RepairOptions::default());
    let after = diagnose(&repaired);
    assert_eq!(repaired.triangles().len(), mesh.triangles().len() + report.triangles_added);
    assert!(report.holes_refused.is_empty(), "{:?}", report.holes_refused);
    assert_eq!((report.holes_filled, report.holes_filled_in_3d), (171, 3));
    assert!(after.closed, "{after:?}");
    assert!(after.signed_volume > 0.0);
    assert_eq!((after.non_manifold_edges, after.inconsistent_edges), (0, 0));
    let crossings = intersecting_new_triangles(&repaired, mesh.triangles().len());
    assert!(crossings.is_empty(), "fill triangles meet others: {crossings:?}");
    // The loops the plane fill refused (their projection is not simple) are the 3D ones.
    let (_, holes) = fill_holes(&shadow_volume::mesh::repair::orient(&mesh).0);
    let in_space: Vec<usize> = holes.filled.iter().filter(|h| h.method == FillMethod::Space).map(|h| h.index).collect();
    assert_eq!(in_space, PLANE_REFUSED_ELEPHANT_HOLES, "{:?}", holes.filled);
}

/// The loops of `elephant-with-holes.off` (after orientation) that the plane fill refused
/// before issue 21, each because its projection onto its best-fit plane is not simple.
const PLANE_REFUSED_ELEPHANT_HOLES: [usize; 3] = [9, 24, 71];

/// A thick helical ribbon (1.5 turns, radius 1 to 2, rising 0.3 a turn, 0.1 thick) without its
/// top face: the hole's rim is two helices joined at the ends, and its projection along the
/// axis (and onto any plane) overlaps itself, but the top helicoid fills it.
fn helical_ribbon_without_its_top(stations: u32) -> Mesh {
    let (turns, pitch, thickness) = (1.5f32, 0.3f32, 0.1f32);
    let mut positions = Vec::new();
    for k in 0..stations {
        let theta = std::f32::consts::TAU * turns * k as f32 / (stations - 1) as f32;
        let z = pitch * theta / std::f32::consts::TAU;
        let (s, c) = theta.sin_cos();
        for (r, dz) in [(1.0, 0.0), (2.0, 0.0), (2.0, thickness), (1.0, thickness)] {
            positions.push(Vec3::new(r * c, r * s, z + dz));
        }
    }
    // Corners at station k: 4k + (0 inner bottom, 1 outer bottom, 2 outer top, 3 inner top).
    let at = |k: u32, corner: u32| 4 * k + corner;
    let mut triangles = Vec::new();
    let mut quad = |a: u32, b: u32, c: u32, d: u32| triangles.extend([[a, b, c], [a, c, d]]);
    for k in 0..stations - 1 {
        // Bottom, outer wall, inner wall (the top, corners 2 → 3, is the hole).
        for (p, q) in [(0, 1), (1, 2), (3, 0)] {
            quad(at(k, p), at(k + 1, p), at(k + 1, q), at(k, q));
        }
    }
    let last = stations - 1;
    quad(at(0, 0), at(0, 3), at(0, 2), at(0, 1));
    quad(at(last, 0), at(last, 1), at(last, 2), at(last, 3));
    Mesh::new(positions, triangles).unwrap()
}

#[test]
fn a_helical_hole_whose_projection_overlaps_itself_is_filled_in_3d() {
    let ribbon = helical_ribbon_without_its_top(25);
    let (oriented, _) = orient(&ribbon);
    let (filled, report) = fill_holes(&oriented);
    assert!(report.refused.is_empty(), "{:?}", report.refused);
    let [hole] = report.filled.as_slice() else { panic!("one hole: {report:?}") };
    assert_eq!((hole.vertices, hole.triangles, hole.method), (50, 48, FillMethod::Space));
    let d = diagnose(&filled);
    assert!(d.closed && d.non_manifold_edges == 0 && d.inconsistent_edges == 0, "{d:?}");
    let crossings = intersecting_new_triangles(&filled, oriented.triangles().len());
    assert!(crossings.is_empty(), "fill triangles meet others: {crossings:?}");
    // The fill is the top helicoid: the volume is the ribbon's, its 24 segments' projected
    // area times the thickness. The top's quads are twisted, so each diagonal moves it by up to
    // a tetrahedron (about 2% in all).
    let (repaired, _) = repair(&ribbon, &RepairOptions::default());
    let volume = diagnose(&repaired).signed_volume;
    let segment = std::f64::consts::TAU * 1.5 / 24.0;
    let expected = 24.0 * 0.5 * (2.0f64 * 2.0 - 1.0) * segment.sin() * 0.1;
    assert!((volume - expected).abs() < 0.03 * expected, "volume {volume}, expected about {expected}");
}

/// A loop too long for the 3D search is refused with its size, when no plane fill is valid.
#[test]
fn a_non_planar_hole_longer_than_the_3d_limit_is_refused_naming_its_size() {
    let stations = (MAX_SPACE_FILL_VERTICES as u32) / 2 + 1;
    let (oriented, _) = orient(&helical_ribbon_without_its_top(stations));
    let (_, report) = fill_holes(&oriented);
    let [hole] = report.refused.as_slice() else { panic!("one refusal: {report:?}") };
    let vertices = 2 * stations as usize;
    assert_eq!(hole.reason, HoleRefusal::TooLongForSpaceFill { vertices, max: MAX_SPACE_FILL_VERTICES });
    assert!(hole.to_string().contains(&format!("{vertices} vertices")), "{hole}");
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
    // Flat and crossing itself: both triangulations fold over themselves, in 3D as on the plane.
    assert!(matches!(hole.reason, HoleRefusal::Intersecting { .. }), "{hole:?}");
    let text = hole.to_string();
    assert!(text.contains("hole 0 (4 vertices") && text.contains("intersects the surface or itself"), "{text}");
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
    assert_eq!((json["holes_filled"].as_u64(), json["holes_filled_in_3d"].as_u64()), (Some(171), Some(3)));
    assert_eq!(json["closed"], true, "every hole filled: {json}");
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
