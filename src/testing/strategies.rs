//! proptest strategies: closed meshes (voxel staircases full of coplanar faces, spheres, tori,
//! slivers, needles, near-coplanar noise) placed at offsets up to 1e7 and scales down to 1e-4;
//! defective meshes (open, duplicate and overlapping triangles, T-junctions, zero-area faces);
//! lights at awkward places; cameras inside volumes, across them and inside casters.

use std::collections::HashMap;

use glam::{Mat4, Vec3};
use proptest::prelude::*;

use crate::light::Light;
use crate::mesh::{Mesh, shapes};
use crate::verify::compare::{ProjectionKind, View};

/// A closed voxel staircase: columns of the given heights (each at least 1) in a row along x,
/// `depth` voxels deep along z. Only boundary squares, each two triangles, on an integer grid:
/// full edges are shared, so it is closed and manifold, and its faces are coplanar in large
/// groups.
pub fn staircase(heights: &[u32], depth: u32) -> Mesh {
    let (columns, depth) = (heights.len() as i32, depth.max(1) as i32);
    let filled = |x: i32, y: i32, z: i32| {
        (0..columns).contains(&x) && (0..depth).contains(&z) && y >= 0 && y < heights[x as usize].max(1) as i32
    };
    let mut positions: Vec<Vec3> = Vec::new();
    let mut index: HashMap<[i32; 3], u32> = HashMap::new();
    let mut vertex = |p: [i32; 3]| {
        *index.entry(p).or_insert_with(|| {
            positions.push(Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32));
            positions.len() as u32 - 1
        })
    };
    let mut triangles = Vec::new();
    let top = heights.iter().copied().max().unwrap_or(1).max(1) as i32;
    for x in 0..columns {
        for y in 0..top {
            for z in 0..depth {
                if !filled(x, y, z) {
                    continue;
                }
                for axis in 0..3 {
                    for side in [0, 1] {
                        let mut n = [x, y, z];
                        n[axis] += 2 * side - 1;
                        if filled(n[0], n[1], n[2]) {
                            continue;
                        }
                        // The square at offset `side` along `axis`, wound outward.
                        let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
                        let (u, v) = if side == 1 { (u, v) } else { (v, u) };
                        let corner = |du: i32, dv: i32| {
                            let mut p = [x, y, z];
                            p[axis] += side;
                            p[u] += du;
                            p[v] += dv;
                            p
                        };
                        let q = [corner(0, 0), corner(1, 0), corner(1, 1), corner(0, 1)].map(&mut vertex);
                        triangles.push([q[0], q[1], q[2]]);
                        triangles.push([q[0], q[2], q[3]]);
                    }
                }
            }
        }
    }
    Mesh::new(positions, triangles).expect("a staircase is a valid mesh")
}

/// A tetrahedron on four points, wound outward (flat ones are kept: they are closed, with
/// zero-volume slivers for faces).
pub fn tetrahedron(p: [Vec3; 4]) -> Mesh {
    let d = p.map(|v| v.as_dvec3());
    let k = |v: glam::DVec3| robust::Coord3D { x: v.x, y: v.y, z: v.z };
    let flip = robust::orient3d(k(d[0]), k(d[1]), k(d[2]), k(d[3])) < 0.0;
    let mut triangles = vec![[0, 1, 2], [0, 3, 1], [1, 3, 2], [0, 2, 3]];
    if flip {
        triangles.iter_mut().for_each(|t| t.swap(1, 2));
    }
    Mesh::new(p.to_vec(), triangles).expect("four finite points make a valid mesh")
}

/// `mesh` with every coordinate moved by up to `amplitude` times the mesh's size (uniform
/// noise from `seed`): neighbours that were coplanar become nearly so.
pub fn with_noise(mesh: &Mesh, amplitude: f32, seed: u64) -> Mesh {
    let mut state = seed | 1;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
    };
    let scale = mesh.bounds().size().max_element() * amplitude;
    let positions = mesh.positions().iter().map(|&p| p + Vec3::new(next(), next(), next()) * scale).collect();
    Mesh::new(positions, mesh.triangles().to_vec()).expect("noise keeps a mesh finite")
}

/// Closed shapes about the unit cube, before placement.
pub fn closed_shape() -> impl Strategy<Value = Mesh> {
    let coordinate = -2.0f32..2.0;
    let point = || (-2.0f32..2.0, -2.0f32..2.0, -2.0f32..2.0).prop_map(|(x, y, z)| Vec3::new(x, y, z));
    prop_oneof![
        (1u32..4, 1u32..4, 1u32..4)
            .prop_map(|(x, y, z)| shapes::cuboid(Vec3::ZERO, Vec3::new(x as f32, y as f32, z as f32))),
        (proptest::collection::vec(1u32..5, 1..5), 1u32..3).prop_map(|(heights, depth)| staircase(&heights, depth)),
        (0u32..3).prop_map(|level| shapes::icosphere(Vec3::ZERO, 1.0, level)),
        (3u32..10, 3u32..8).prop_map(|(rings, sides)| shapes::torus(1.0, 0.4, rings, sides)),
        [point(), point(), point(), point()].prop_map(tetrahedron),
        // Needles: long and thin.
        (coordinate, 1e-4f32..1e-2).prop_map(|(x, t)| shapes::cuboid(Vec3::new(x, 0.0, 0.0), Vec3::new(x + 4.0, t, t))),
        // Slivers: an icosphere squashed flat.
        (1e-5f32..1e-2, 0u32..2).prop_map(|(flat, level)| {
            shapes::icosphere(Vec3::ZERO, 1.0, level)
                .transformed(Mat4::from_scale(Vec3::new(1.0, flat, 1.0)))
                .expect("finite")
        }),
        // Near-coplanar neighbours: a flat-topped staircase with 1e-6 noise.
        (2u32..5, any::<u64>()).prop_map(|(n, seed)| with_noise(&staircase(&vec![2; n as usize], 2), 1e-6, seed)),
    ]
}

/// A placement: a power-of-two scale from 2⁻¹³ (about 1e-4) to 2¹⁰, then an offset of 0 or
/// 1e5 to 1e7 along each axis. Power-of-two scales keep integer meshes exact where f32 can.
pub fn placement() -> impl Strategy<Value = Mat4> {
    let offset = prop_oneof![3 => Just(0.0f32), 1 => Just(1e5), 1 => Just(1e6), 1 => Just(1e7), 1 => Just(-1e7)];
    (-13i32..11, offset.clone(), offset.clone(), offset).prop_map(|(exponent, x, y, z)| {
        Mat4::from_translation(Vec3::new(x, y, z)) * Mat4::from_scale(Vec3::splat(2f32.powi(exponent)))
    })
}

/// Closed meshes from [`closed_shape`], half of them placed by [`placement`]. Topologically
/// closed whatever rounding does to the positions.
pub fn closed_mesh() -> impl Strategy<Value = Mesh> {
    let placed = (closed_shape(), placement())
        .prop_filter_map("placement overflowed f32", |(mesh, matrix)| mesh.transformed(matrix).ok());
    prop_oneof![closed_shape(), placed]
}

/// How a [`defective_mesh`] was broken.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Defect {
    /// A triangle removed: boundary edges.
    Open,
    /// A triangle repeated: non-manifold edges.
    Duplicate,
    /// A triangle and its reverse added: overlapping, non-manifold.
    Overlapping,
    /// An edge split by a vertex on one side only: a T-junction, open.
    TJunction,
    /// A T-junction sealed by a zero-area triangle: closed, with a zero-area face.
    ZeroAreaSeal,
}

/// A closed shape broken in one way, with the way.
pub fn defective_mesh() -> impl Strategy<Value = (Mesh, Defect)> {
    let defect = prop_oneof![
        Just(Defect::Open),
        Just(Defect::Duplicate),
        Just(Defect::Overlapping),
        Just(Defect::TJunction),
        Just(Defect::ZeroAreaSeal)
    ];
    (closed_shape(), defect, any::<prop::sample::Index>())
        .prop_map(|(mesh, defect, pick)| (broken(&mesh, defect, pick), defect))
}

fn broken(mesh: &Mesh, defect: Defect, pick: prop::sample::Index) -> Mesh {
    let (mut positions, mut triangles) = mesh.clone().into_parts();
    let t = pick.index(triangles.len());
    let [a, b, c] = triangles[t];
    match defect {
        Defect::Open => {
            triangles.swap_remove(t);
        }
        Defect::Duplicate => triangles.push([a, b, c]),
        Defect::Overlapping => triangles.push([a, c, b]),
        Defect::TJunction | Defect::ZeroAreaSeal => {
            // Split edge a→b at its midpoint m in this triangle only.
            positions.push((positions[a as usize] + positions[b as usize]) * 0.5);
            let m = positions.len() as u32 - 1;
            triangles[t] = [a, m, c];
            triangles.push([m, b, c]);
            if defect == Defect::ZeroAreaSeal {
                triangles.push([b, m, a]);
            }
        }
    }
    Mesh::new(positions, triangles).expect("a broken valid mesh stays valid")
}

/// Lights at awkward places for `mesh`: at a vertex, at an edge's midpoint, on a face, in a
/// face's plane outside it (integer steps along an edge, so exact on integer meshes), inside
/// (the bounds' centre), anywhere near, very far away (1e7 times the size), and directional.
pub fn adversarial_light(mesh: &Mesh) -> BoxedStrategy<Light> {
    let (positions, triangles) = (mesh.positions().to_vec(), mesh.triangles().to_vec());
    let bounds = mesh.bounds();
    let (center, size) = (bounds.center(), bounds.size().max_element().max(f32::MIN_POSITIVE));
    let corner = move |pick: prop::sample::Index, k: usize| {
        let t = triangles[pick.index(triangles.len())];
        [t[k % 3], t[(k + 1) % 3], t[(k + 2) % 3]].map(|i| positions[i as usize])
    };
    let direction = (-1.0f32..1.0, -1.0f32..1.0, -1.0f32..1.0)
        .prop_map(|(x, y, z)| Vec3::new(x, y, z))
        .prop_filter("a direction", |d| d.length() > 0.1);
    let (c1, c2, c3, c4) = (corner.clone(), corner.clone(), corner.clone(), corner);
    let point = prop_oneof![
        (any::<prop::sample::Index>(), 0usize..3).prop_map(move |(p, k)| c1(p, k)[0]),
        (any::<prop::sample::Index>(), 0usize..3).prop_map(move |(p, k)| {
            let [a, b, _] = c2(p, k);
            (a + b) * 0.5
        }),
        (any::<prop::sample::Index>(), 0usize..3).prop_map(move |(p, k)| {
            let [a, b, c] = c3(p, k).map(|v| v.as_dvec3());
            ((a + b + 2.0 * c) * 0.25).as_vec3()
        }),
        (any::<prop::sample::Index>(), 0usize..3, -3i32..4, -3i32..4).prop_map(move |(p, k, i, j)| {
            let [a, b, c] = c4(p, k);
            a + (b - a) * i as f32 + (c - a) * j as f32
        }),
        Just(center),
        direction.clone().prop_map(move |d| center + d * size * 2.0),
        direction.clone().prop_map(move |d| center + d.normalize() * size * 1e7),
    ];
    prop_oneof![
        6 => point.prop_filter_map("a finite light", |p| Light::point(p).ok()),
        1 => direction.prop_filter_map("a direction", |d| Light::directional(d).ok()),
    ]
    .boxed()
}

/// Where a camera of [`adversarial_camera`] stands.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum CameraPlace {
    /// Outside every volume, looking at the mesh.
    Outside,
    /// In the mesh's shadow, behind it from the light, looking at the mesh.
    InVolume,
    /// Beside the mesh with a near plane wide enough to cut its volume.
    NearPlaneCuts,
    /// At the centre of the mesh's bounds (inside the caster if it is solid there).
    InCaster,
}

/// Cameras for `mesh` lit by `light`, 96 × 72 pixels, with each infinite or clamped projection,
/// standing as [`CameraPlace`] says.
pub fn adversarial_camera(mesh: &Mesh, light: &Light) -> BoxedStrategy<(View, CameraPlace)> {
    let bounds = mesh.bounds();
    let (center, radius) = (bounds.center(), (bounds.size().length() * 0.5).max(1e-6));
    let l = light.homogeneous();
    // The direction light travels past the mesh's centre.
    let away = if light.is_directional() { -l.truncate() } else { center - l.truncate() }.normalize_or(Vec3::NEG_Y);
    let kind =
        prop_oneof![Just(ProjectionKind::ReverseZ), Just(ProjectionKind::GlInfinite), Just(ProjectionKind::DepthClamp)];
    let place = prop_oneof![
        Just(CameraPlace::Outside),
        Just(CameraPlace::InVolume),
        Just(CameraPlace::NearPlaneCuts),
        Just(CameraPlace::InCaster)
    ];
    (place, kind, -1.0f32..1.0, 0.5f32..1.0)
        .prop_map(move |(place, kind, turn, fraction)| {
            let side = Vec3::new(turn, 0.5, 1.0 - turn.abs()).normalize();
            let (eye, target, near) = match place {
                CameraPlace::Outside => (center + side * radius * 3.2, center, radius * 0.05),
                CameraPlace::InVolume => (center + away * radius * (1.5 + 2.0 * fraction), center, radius * 0.05),
                CameraPlace::NearPlaneCuts => {
                    (center + (away + side).normalize() * radius * 2.0, center, radius * fraction)
                }
                CameraPlace::InCaster => (center, center + side * radius, radius * 0.01),
            };
            let up = if (target - eye).cross(Vec3::Y).length_squared() > 1e-12 { Vec3::Y } else { Vec3::X };
            (View::look_at(eye, target, up, 1.0, near, radius * 400.0, kind, 96, 72), place)
        })
        .boxed()
}
