//! The preparation reorder (faces along a Morton curve, vertices by first use) changes numbers,
//! never geometry: volumes built from a mesh and from a copy with its vertex ids, face order and
//! corner rotation scrambled are the same set of triangles by position, on procedural meshes and
//! on a real scan; and the caster's numbering is exposed and consistent.

use glam::Vec3;
use shadow_volume::Light;
use shadow_volume::caster::{ShadowCaster, SilhouetteMethod, VolumeOptions, VolumeScratch};
use shadow_volume::mesh::{Mesh, load_path, reorder, shapes, weld};
use shadow_volume::volume::{Caps, FarCap, VolumeBuffers, VolumeIndexBuffer};

#[path = "common/scrambled.rs"]
mod scrambled;
use scrambled::scrambled;

#[path = "common/position_triangles.rs"]
mod position_triangles;
use position_triangles::position_triangles;

fn elephant() -> Mesh {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/elephant.off");
    weld::weld(&load_path(path).unwrap(), weld::Weld::Exact).unwrap().mesh
}

fn lights() -> [Light; 3] {
    [
        Light::point(Vec3::new(0.4, 3.0, 0.25)).unwrap(),
        Light::point(Vec3::new(-2.5, 0.3, 1.7)).unwrap(),
        Light::directional(Vec3::new(0.3, -1.0, 0.1)).unwrap(),
    ]
}

#[test]
fn scrambled_numbering_gives_the_same_volume_triangles_by_position() {
    let meshes = [
        ("icosphere", shapes::icosphere(Vec3::new(0.1, 0.2, -0.3), 1.0, 4)),
        ("torus", shapes::torus(1.5, 0.5, 48, 24)),
        ("elephant scan", elephant()),
    ];
    for (name, mesh) in meshes {
        let other = scrambled(&mesh, 0x5eed);
        let (a, b) = (ShadowCaster::new(&mesh), ShadowCaster::new(&other));
        for light in lights() {
            for caps in [Caps::ZPass, Caps::ZFail] {
                for silhouette in [SilhouetteMethod::Linear, SilhouetteMethod::Clustered] {
                    let options = VolumeOptions { caps, silhouette, far_cap: FarCap::Full, ..VolumeOptions::default() };
                    let (mut va, mut vb) = (VolumeBuffers::new(), VolumeBuffers::new());
                    let sa = a.build(&light, &options, &mut VolumeScratch::new(), &mut va).unwrap();
                    let sb = b.build(&light, &options, &mut VolumeScratch::new(), &mut vb).unwrap();
                    assert_eq!(sa.silhouette_edges, sb.silhouette_edges, "{name} {light:?} {options:?}");
                    assert!(sa.side_triangles > 0, "{name}: the test needs a silhouette");
                    for (part, ra, rb) in [
                        ("sides", va.ranges().sides(), vb.ranges().sides()),
                        ("far cap", va.ranges().far_cap(), vb.ranges().far_cap()),
                        ("near cap", va.ranges().near_cap(), vb.ranges().near_cap()),
                    ] {
                        assert_eq!(
                            position_triangles(&va, ra),
                            position_triangles(&vb, rb),
                            "{name}: {part} differ for {light:?} {options:?}"
                        );
                    }
                }
            }
        }
    }
}

/// The GPU layout indexes the caster's vertices: resolved through the caster's own extrusion
/// vertices, it gives the same triangles as the CPU layout, from the scrambled mesh as from the
/// original (a caller that uploaded the input's positions instead would draw garbage).
#[test]
fn the_gpu_layout_indexes_the_casters_numbering() {
    let mesh = scrambled(&elephant(), 7);
    let caster = ShadowCaster::new(&mesh);
    let extrusion = caster.to_extrusion_vertices();
    assert_eq!(extrusion.vertices().len(), 2 * caster.mesh().positions().len());
    for (j, p) in caster.mesh().positions().iter().enumerate() {
        assert_eq!(extrusion.vertices()[j], [p.x, p.y, p.z, 1.0]);
    }
    for light in lights() {
        let options = VolumeOptions { far_cap: FarCap::Full, ..VolumeOptions::zfail() };
        let (mut cpu, mut gpu) = (VolumeBuffers::new(), VolumeIndexBuffer::new());
        caster.build(&light, &options, &mut VolumeScratch::new(), &mut cpu).unwrap();
        caster.build_indices(&light, &options, &mut VolumeScratch::new(), &mut gpu).unwrap();
        let vertices: Vec<_> =
            gpu.indices().iter().map(|&i| extrusion.shade_with_extra(i, gpu.extra_vertices(), &light)).collect();
        let resolved =
            VolumeBuffers::from_parts(vertices, (0..gpu.indices().len() as u32).collect(), gpu.ranges()).unwrap();
        let whole = 0..cpu.indices().len();
        assert_eq!(position_triangles(&resolved, whole.clone()), position_triangles(&cpu, whole));
    }
}

#[test]
fn vertex_order_maps_caster_vertices_to_input_vertices() {
    let input = scrambled(&elephant(), 11);
    let caster = ShadowCaster::new(&input);
    let order = caster.vertex_order();
    assert_eq!(order.len(), input.positions().len());
    let mut seen = vec![false; order.len()];
    for (vertex, &original) in order.iter().enumerate() {
        assert!(!std::mem::replace(&mut seen[original as usize], true), "input vertex {original} twice");
        assert_eq!(caster.mesh().positions()[vertex], input.positions()[original as usize]);
    }
    for (face, &original) in caster.face_order().iter().enumerate() {
        let corners = caster.mesh().triangles()[face].map(|j| order[j as usize]);
        assert_eq!(corners, input.triangles()[original as usize], "caster face {face}");
    }
    // The silhouette is in caster numbers too: each of its edges is an edge of a caster face
    // (hardly ever so in the input's numbers, which are scrambled).
    let edges_of = |m: &Mesh| -> std::collections::HashSet<[u32; 2]> {
        let edge = |a: u32, b: u32| [a.min(b), a.max(b)];
        m.triangles().iter().flat_map(|t| [edge(t[0], t[1]), edge(t[1], t[2]), edge(t[2], t[0])]).collect()
    };
    let (caster_edges, input_edges) = (edges_of(caster.mesh()), edges_of(&input));
    let mut scratch = VolumeScratch::new();
    caster.build(&lights()[0], &VolumeOptions::default(), &mut scratch, &mut VolumeBuffers::new()).unwrap();
    let silhouette: Vec<[u32; 2]> =
        scratch.silhouette().iter().map(|e| [e.v[0].min(e.v[1]), e.v[0].max(e.v[1])]).collect();
    assert!(silhouette.len() > 100);
    assert!(silhouette.iter().all(|e| caster_edges.contains(e)));
    assert!(silhouette.iter().filter(|&e| input_edges.contains(e)).count() < silhouette.len() / 10);
}

/// Vertices are numbered by first use in the caster's face order: reading the faces' corners in
/// order, each vertex not seen before is the next number. That is what gives a scan, whose
/// vertex ids are scattered, the locality of the smooth mesh.
#[test]
fn vertices_are_numbered_by_first_use() {
    for mesh in [scrambled(&shapes::torus(1.5, 0.5, 64, 32), 3), scrambled(&elephant(), 5)] {
        let caster = ShadowCaster::new(&mesh);
        let mut next = 0;
        for &v in caster.mesh().triangles().iter().flatten() {
            assert!(v <= next, "vertex {v} used before vertex {next}");
            next += u32::from(v == next);
        }
        assert_eq!(next as usize, mesh.positions().len(), "every vertex is used");
        // Neighbouring faces read nearby vertices: the mean index spread within a face is small.
        let spread = |m: &Mesh| {
            let sum: u64 =
                m.triangles().iter().map(|t| u64::from(t.iter().max().unwrap() - t.iter().min().unwrap())).sum();
            sum as f64 / m.triangles().len() as f64
        };
        assert!(spread(caster.mesh()) * 8.0 < spread(&mesh), "{} vs {}", spread(caster.mesh()), spread(&mesh));
    }
}

#[test]
fn the_reorder_is_deterministic_and_a_permutation() {
    let mesh = scrambled(&shapes::icosphere(Vec3::ZERO, 1.0, 3), 9);
    let out = reorder::for_locality(&mesh);
    assert_eq!(out, reorder::for_locality(&mesh));
    let mut faces = out.face_order.clone();
    faces.sort_unstable();
    assert_eq!(faces, (0..mesh.triangles().len() as u32).collect::<Vec<_>>());
    let mut vertices = out.vertex_order.clone();
    vertices.sort_unstable();
    assert_eq!(vertices, (0..mesh.positions().len() as u32).collect::<Vec<_>>());
}
