//! A GLB copy of baked volumes that any glTF viewer opens: one node and mesh per light.
//!
//! glTF positions are plain `[f32; 3]`, so vertices at infinity (w = 0) cannot be stored. They are
//! sent to a finite distance instead ([`FiniteReach`]):
//!
//! - point light L, far vertex (d, 0) with d = v − L: to L + d̂ · r, where r is the light's range
//!   when it has one, else the light's distance to the scene's centre plus ten scene radii, so
//!   the far end always lies well past the scene;
//! - directional light: every side triangle (a, b, apex) that meets the apex at infinity becomes
//!   the quad a, b, b + d̂ · 10R, a + d̂ · 10R (R the scene radius), as two triangles. Triangles
//!   with two or three vertices at infinity span no finite area and are dropped.
//!
//! Positions are computed in f64. A light whose finite copy has a vertex beyond f32 is refused
//! with [`GlbError::FiniteCopyOverflow`], naming it, rather than written with infinities.
//!
//! Winding is kept (outward, counter-clockwise). The copy is for looking at, not for stencil
//! counting: a camera beyond the finite far end sees it as open. A light whose volume is empty
//! gets a node without a mesh (glTF meshes need at least one primitive).
//!
//! ```
//! use glam::Vec3;
//! use shadow_volume::Light;
//! use shadow_volume::bake::glb::{FiniteReach, write_glb};
//! use shadow_volume::caster::{ShadowCaster, VolumeOptions, VolumeScratch};
//! use shadow_volume::mesh::shapes;
//! use shadow_volume::volume::VolumeBuffers;
//!
//! let cube = shapes::unit_cube();
//! let caster = ShadowCaster::new(&cube);
//! let light = Light::point(Vec3::new(0.3, 4.0, 0.2))?;
//! let mut volume = VolumeBuffers::new();
//! caster.build(&light, &VolumeOptions::default(), &mut VolumeScratch::new(), &mut volume)?;
//!
//! let mut bytes = Vec::new();
//! write_glb(&mut bytes, &[(light, &volume)], FiniteReach::of_bounds(&cube.bounds()))?;
//! let gltf = gltf::Gltf::from_slice(&bytes)?;
//! assert_eq!(gltf.meshes().count(), 1);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use glam::{DVec3, Vec3, Vec4};
use gltf_json as json;
use json::validation::{Checked, USize64};

use crate::bake::atomic::write_atomic;
use crate::light::Light;
use crate::mesh::{Bounds, Mesh};
use crate::volume::VolumeBuffers;

/// How far vertices at infinity are sent: the scene's bounding sphere.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FiniteReach {
    pub center: Vec3,
    pub radius: f32,
}

impl FiniteReach {
    /// The sphere around a box (half its diagonal, in f64 and at most `f32::MAX`); a degenerate
    /// box counts as radius 1.
    pub fn of_bounds(bounds: &Bounds) -> FiniteReach {
        let (min, max) = (bounds.min.as_dvec3(), bounds.max.as_dvec3());
        let radius = ((max - min).length() * 0.5).min(f32::MAX as f64) as f32;
        FiniteReach { center: ((min + max) * 0.5).as_vec3(), radius: if radius > 0.0 { radius } else { 1.0 } }
    }
}

/// A GLB could not be written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum GlbError {
    #[error("cannot write{}: {source}", path.as_ref().map(|p| format!(" {}", p.display())).unwrap_or_default())]
    Io {
        path: Option<PathBuf>,
        #[source]
        source: std::io::Error,
    },
    /// GLB lengths are 32-bit.
    #[error("the volumes need {bytes} bytes, more than a GLB file can hold (4 GiB); export fewer lights")]
    TooLarge { bytes: u64 },
    /// The glTF document could not be encoded.
    #[error("cannot encode the glTF document: {0}")]
    Encode(String),
    /// The finite copy of a light's volume (see [`finite_volume`]) has a vertex beyond f32.
    #[error(
        "light{light} (homogeneous {position:?}): the finite copy of its volume's vertex {vertex} lies beyond the range of f32 (about 3.4e38); give the light a smaller range, or bring the scene nearer the origin"
    )]
    FiniteCopyOverflow { light: usize, position: [f32; 4], vertex: usize },
}

/// A vertex of a volume's finite copy lies beyond the range of f32.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("the finite copy of volume vertex {vertex} lies beyond the range of f32")]
pub struct FiniteCopyOverflow {
    /// The volume vertex (an index into [`VolumeBuffers::vertices`]) whose copy overflows.
    pub vertex: usize,
}

impl From<std::io::Error> for GlbError {
    fn from(source: std::io::Error) -> GlbError {
        GlbError::Io { path: None, source }
    }
}

/// A volume made finite: positions and counter-clockwise triangles.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FiniteVolume {
    pub positions: Vec<[f32; 3]>,
    pub indices: Vec<u32>,
}

/// `volume` (baked for `light`) with its vertices at infinity brought to a finite distance, as
/// the module docs describe.
pub fn finite_volume(
    volume: &VolumeBuffers,
    light: &Light,
    reach: FiniteReach,
) -> Result<FiniteVolume, FiniteCopyOverflow> {
    // In f64: |d|² overflows f32 for |d| past about 1.8e19, and `dist + 10 R` near 3e38.
    let vertices = volume.vertices();
    let l = light.homogeneous().as_dvec4();
    let (center, radius) = (reach.center.as_dvec3(), reach.radius as f64);
    let mut out = FiniteVolume::default();
    let overflow = |vertex: usize| FiniteCopyOverflow { vertex };
    let single = |p: DVec3, vertex: usize| {
        let p = p.as_vec3();
        if p.is_finite() { Ok(p.to_array()) } else { Err(overflow(vertex)) }
    };
    let at_w = |v: [f32; 4]| Vec4::from_array(v).as_dvec4();
    if !light.is_directional() {
        let far = light.range().map_or_else(|| (l.truncate() - center).length() + 10.0 * radius, f64::from);
        out.positions = vertices
            .iter()
            .enumerate()
            .map(|(k, &v)| {
                let v = at_w(v);
                let p =
                    if v.w != 0.0 { v.truncate() / v.w } else { l.truncate() + v.truncate().normalize_or_zero() * far };
                single(p, k)
            })
            .collect::<Result<_, _>>()?;
        out.indices = volume.indices().to_vec();
        return Ok(out);
    }
    // Directional: finite vertices keep their index; each gets a far copy at index + n on demand.
    let push = -l.truncate().normalize_or_zero() * 10.0 * radius;
    let finite = |v: [f32; 4]| v[3] != 0.0;
    out.positions = vertices
        .iter()
        .enumerate()
        .map(|(k, &v)| {
            let v = at_w(v);
            single(v.truncate() / if v.w != 0.0 { v.w } else { 1.0 }, k)
        })
        .collect::<Result<_, _>>()?;
    let mut far_copy: Vec<u32> = vec![u32::MAX; vertices.len()];
    let mut far = |k: u32, positions: &mut Vec<[f32; 3]>| {
        if far_copy[k as usize] == u32::MAX {
            far_copy[k as usize] = positions.len() as u32;
            let near = vertices[k as usize];
            positions.push(single(at_w(near).truncate() / at_w(near).w + push, k as usize)?);
        }
        Ok(far_copy[k as usize])
    };
    for t in volume.indices().chunks_exact(3) {
        let at_infinity = t.iter().filter(|&&i| !finite(vertices[i as usize])).count();
        match at_infinity {
            0 => out.indices.extend_from_slice(t),
            1 => {
                // Rotate so the apex comes last: (a, b, apex) keeps its cyclic order.
                let k = t.iter().position(|&i| !finite(vertices[i as usize])).unwrap_or(2);
                let (a, b) = (t[(k + 1) % 3], t[(k + 2) % 3]);
                let (fa, fb) = (far(a, &mut out.positions)?, far(b, &mut out.positions)?);
                out.indices.extend_from_slice(&[a, b, fb, a, fb, fa]);
            }
            _ => {}
        }
    }
    // Only finite vertices that a kept triangle uses matter; unused ones (the apex) stay as
    // harmless points.
    Ok(out)
}

/// Writes a GLB with one node and mesh per `(light, volume)`, named `light<k>`.
pub fn write_glb<W: Write>(writer: W, volumes: &[(Light, &VolumeBuffers)], reach: FiniteReach) -> Result<(), GlbError> {
    let mut document = Document::new();
    for (k, (light, volume)) in volumes.iter().enumerate() {
        let finite = finite_volume(volume, light, reach).map_err(|e| GlbError::FiniteCopyOverflow {
            light: k,
            position: light.homogeneous().to_array(),
            vertex: e.vertex,
        })?;
        document.push_node(format!("light{k}"), &finite.positions, &finite.indices);
    }
    document.write(writer, "shadow volumes")
}

/// Writes `mesh` as a GLB with one node, named `mesh`: positions and counter-clockwise triangles.
///
/// ```
/// use shadow_volume::bake::glb::write_mesh_glb;
/// use shadow_volume::mesh::{gltf::parse_gltf, shapes};
///
/// let cube = shapes::unit_cube();
/// let mut bytes = Vec::new();
/// write_mesh_glb(&mut bytes, &cube)?;
/// assert_eq!(parse_gltf(&bytes, None, "cube.glb")?, cube);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn write_mesh_glb<W: Write>(writer: W, mesh: &Mesh) -> Result<(), GlbError> {
    let positions: Vec<[f32; 3]> = mesh.positions().iter().map(|p| p.to_array()).collect();
    let mut document = Document::new();
    document.push_node("mesh".into(), &positions, bytemuck::cast_slice(mesh.triangles()));
    document.write(writer, "mesh")
}

/// A glTF document being assembled: its JSON root, binary chunk and scene nodes.
struct Document {
    root: json::Root,
    bin: Vec<u8>,
    nodes: Vec<json::Index<json::Node>>,
}

impl Document {
    fn new() -> Document {
        let root = json::Root {
            asset: json::Asset {
                copyright: None,
                extensions: None,
                extras: Default::default(),
                generator: Some(format!("shadow-volume {}", env!("CARGO_PKG_VERSION"))),
                min_version: None,
                version: "2.0".into(),
            },
            ..empty_root()
        };
        Document { root, bin: Vec::new(), nodes: Vec::new() }
    }

    /// Adds a node with a triangle mesh; a node without a mesh when there are no triangles
    /// (glTF meshes need at least one primitive).
    fn push_node(&mut self, name: String, positions: &[[f32; 3]], indices: &[u32]) {
        let (root, bin) = (&mut self.root, &mut self.bin);
        let buffer = json::Index::new(0);
        let mesh = if indices.is_empty() {
            None
        } else {
            let (min, max) = extent(positions);
            let positions_view =
                push_view(root, bin, buffer, bytemuck::cast_slice(positions), json::buffer::Target::ArrayBuffer);
            let indices_view =
                push_view(root, bin, buffer, bytemuck::cast_slice(indices), json::buffer::Target::ElementArrayBuffer);
            let position_accessor = root.push(accessor(
                positions_view,
                positions.len(),
                json::accessor::ComponentType::F32,
                json::accessor::Type::Vec3,
                Some((min, max)),
            ));
            let index_accessor = root.push(accessor(
                indices_view,
                indices.len(),
                json::accessor::ComponentType::U32,
                json::accessor::Type::Scalar,
                None,
            ));
            let primitive = json::mesh::Primitive {
                attributes: BTreeMap::from([(Checked::Valid(json::mesh::Semantic::Positions), position_accessor)]),
                extensions: None,
                extras: Default::default(),
                indices: Some(index_accessor),
                material: None,
                mode: Checked::Valid(json::mesh::Mode::Triangles),
                targets: None,
            };
            Some(root.push(json::Mesh {
                extensions: None,
                extras: Default::default(),
                name: Some(name.clone()),
                primitives: vec![primitive],
                weights: None,
            }))
        };
        self.nodes.push(root.push(json::Node {
            camera: None,
            children: None,
            extensions: None,
            extras: Default::default(),
            matrix: None,
            mesh,
            name: Some(name),
            rotation: None,
            scale: None,
            translation: None,
            skin: None,
            weights: None,
        }));
    }

    /// Finishes the document as one scene of every node and writes it as GLB.
    fn write<W: Write>(self, writer: W, scene_name: &str) -> Result<(), GlbError> {
        let Document { mut root, bin, nodes } = self;
        if !bin.is_empty() {
            root.buffers.push(json::Buffer {
                byte_length: USize64(bin.len() as u64),
                name: None,
                uri: None,
                extensions: None,
                extras: Default::default(),
            });
        }
        let scene = root.push(json::Scene {
            extensions: None,
            extras: Default::default(),
            name: Some(scene_name.into()),
            nodes,
        });
        root.scene = Some(scene);

        let text = json::serialize::to_vec(&root).map_err(|e| GlbError::Encode(e.to_string()))?;
        // 12-byte header, two 8-byte chunk headers, chunks padded to 4 bytes.
        let total = 28 + text.len().next_multiple_of(4) as u64 + bin.len().next_multiple_of(4) as u64;
        if total > u64::from(u32::MAX) {
            return Err(GlbError::TooLarge { bytes: total });
        }
        let glb = gltf::binary::Glb {
            header: gltf::binary::Header { magic: *b"glTF", version: 2, length: total as u32 },
            json: text.into(),
            bin: (!bin.is_empty()).then(|| bin.into()),
        };
        let mut out = std::io::BufWriter::new(writer);
        glb.to_writer(&mut out).map_err(|e| match e {
            gltf::Error::Io(source) => GlbError::from(source),
            other => GlbError::Encode(other.to_string()),
        })?;
        out.flush()?;
        Ok(())
    }
}

/// Writes a GLB atomically (see [`crate::bake::atomic`]).
pub fn save_glb_atomic(
    path: impl AsRef<Path>,
    volumes: &[(Light, &VolumeBuffers)],
    reach: FiniteReach,
) -> Result<(), GlbError> {
    let path = path.as_ref();
    write_atomic(path, |file| write_glb(&mut *file, volumes, reach)).map_err(|e| match e {
        GlbError::Io { path: None, source } => GlbError::Io { path: Some(path.to_path_buf()), source },
        other => other,
    })
}

fn empty_root() -> json::Root {
    json::Root {
        accessors: Vec::new(),
        animations: Vec::new(),
        asset: json::Asset {
            copyright: None,
            extensions: None,
            extras: Default::default(),
            generator: None,
            min_version: None,
            version: "2.0".into(),
        },
        buffers: Vec::new(),
        buffer_views: Vec::new(),
        scene: None,
        extensions: None,
        extras: Default::default(),
        extensions_used: Vec::new(),
        extensions_required: Vec::new(),
        cameras: Vec::new(),
        images: Vec::new(),
        materials: Vec::new(),
        meshes: Vec::new(),
        nodes: Vec::new(),
        samplers: Vec::new(),
        scenes: Vec::new(),
        skins: Vec::new(),
        textures: Vec::new(),
    }
}

/// Appends `bytes` to the binary chunk (4-byte aligned) and a view of them to `root`.
fn push_view(
    root: &mut json::Root,
    bin: &mut Vec<u8>,
    buffer: json::Index<json::Buffer>,
    bytes: &[u8],
    target: json::buffer::Target,
) -> json::Index<json::buffer::View> {
    bin.resize(bin.len().next_multiple_of(4), 0);
    let offset = bin.len();
    bin.extend_from_slice(bytes);
    root.push(json::buffer::View {
        buffer,
        byte_length: USize64(bytes.len() as u64),
        byte_offset: Some(USize64(offset as u64)),
        byte_stride: None,
        name: None,
        target: Some(Checked::Valid(target)),
        extensions: None,
        extras: Default::default(),
    })
}

fn accessor(
    view: json::Index<json::buffer::View>,
    count: usize,
    component: json::accessor::ComponentType,
    type_: json::accessor::Type,
    extent: Option<([f32; 3], [f32; 3])>,
) -> json::Accessor {
    json::Accessor {
        buffer_view: Some(view),
        byte_offset: None,
        count: USize64(count as u64),
        component_type: Checked::Valid(json::accessor::GenericComponentType(component)),
        extensions: None,
        extras: Default::default(),
        type_: Checked::Valid(type_),
        min: extent.map(|(min, _)| json::Value::from(min.to_vec())),
        max: extent.map(|(_, max)| json::Value::from(max.to_vec())),
        name: None,
        normalized: false,
        sparse: None,
    }
}

fn extent(positions: &[[f32; 3]]) -> ([f32; 3], [f32; 3]) {
    let mut min = Vec3::splat(f32::INFINITY);
    let mut max = Vec3::splat(f32::NEG_INFINITY);
    for p in positions {
        min = min.min(Vec3::from_array(*p));
        max = max.max(Vec3::from_array(*p));
    }
    (min.to_array(), max.to_array())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::caster::{ShadowCaster, VolumeOptions, VolumeScratch};
    use crate::mesh::shapes;

    fn bake(light: Light) -> (VolumeBuffers, FiniteReach) {
        let cube = shapes::unit_cube();
        let mut volume = VolumeBuffers::new();
        ShadowCaster::new(&cube)
            .build(&light, &VolumeOptions::default(), &mut VolumeScratch::new(), &mut volume)
            .unwrap();
        (volume, FiniteReach::of_bounds(&cube.bounds()))
    }

    #[test]
    fn point_light_far_vertices_lie_on_the_rays_at_the_reach() {
        let light = Light::point(Vec3::new(0.3, 4.0, 0.2)).unwrap();
        let (volume, reach) = bake(light);
        let finite = finite_volume(&volume, &light, reach).unwrap();
        assert_eq!(finite.indices, volume.indices());
        let l = Vec3::new(0.3, 4.0, 0.2);
        let far = (l - reach.center).length() + 10.0 * reach.radius;
        for (v, p) in volume.vertices().iter().zip(&finite.positions) {
            let p = Vec3::from_array(*p);
            if v[3] == 0.0 {
                assert!(((p - l).length() - far).abs() < 1e-3 * far);
                // On the ray from the light through the silhouette vertex.
                assert!((p - l).normalize().dot(Vec3::new(v[0], v[1], v[2]).normalize()) > 0.99999);
            } else {
                assert_eq!(p.to_array(), [v[0], v[1], v[2]]);
            }
        }
    }

    #[test]
    fn reach_of_huge_bounds_is_half_the_diagonal() {
        let reach = FiniteReach::of_bounds(&shapes::cuboid(Vec3::splat(-1e38), Vec3::splat(1e38)).bounds());
        assert!((reach.radius / (1e38 * 3f32.sqrt()) - 1.0).abs() < 1e-6, "{reach:?}");
        let widest = FiniteReach::of_bounds(&shapes::cuboid(Vec3::splat(-3e38), Vec3::splat(3e38)).bounds());
        assert_eq!(widest.radius, f32::MAX);
        let corner = FiniteReach::of_bounds(&shapes::cuboid(Vec3::splat(3e38), Vec3::splat(3.2e38)).bounds());
        assert_eq!(corner.center, Vec3::splat(3.1e38));
    }

    #[test]
    fn directional_sides_become_parallel_quads() {
        let light = Light::directional(Vec3::new(0.1, -1.0, 0.05)).unwrap();
        let (volume, reach) = bake(light);
        let finite = finite_volume(&volume, &light, reach).unwrap();
        let sides = volume.ranges().side_indices as usize / 3;
        let caps = (volume.indices().len() / 3) - sides;
        // Each side triangle meets the apex once: two triangles for each; caps kept.
        assert_eq!(finite.indices.len() / 3, 2 * sides + caps);
        let d = Vec3::new(0.1, -1.0, 0.05).normalize();
        for t in finite.indices.chunks_exact(3) {
            let [a, b, c] = [t[0], t[1], t[2]].map(|i| Vec3::from_array(finite.positions[i as usize]));
            assert!(a.is_finite() && b.is_finite() && c.is_finite());
            // Every far vertex is a finite vertex pushed along d by 10 radii.
            for i in t {
                if *i as usize >= volume.vertices().len() {
                    let p = Vec3::from_array(finite.positions[*i as usize]);
                    let back = p - d * 10.0 * reach.radius;
                    assert!(
                        finite.positions[..volume.vertices().len()]
                            .iter()
                            .any(|q| (Vec3::from_array(*q) - back).length() < 1e-4)
                    );
                }
            }
        }
    }

    fn bake_mesh(mesh: &crate::mesh::Mesh, light: Light) -> (VolumeBuffers, FiniteReach) {
        let mut volume = VolumeBuffers::new();
        ShadowCaster::new(mesh)
            .build(&light, &VolumeOptions::default(), &mut VolumeScratch::new(), &mut volume)
            .unwrap();
        (volume, FiniteReach::of_bounds(&mesh.bounds()))
    }

    #[test]
    fn far_vertices_of_a_huge_scene_lie_on_their_rays() {
        // |v - L|² overflows f32 here (about 1e41), though every far copy is representable.
        let cube = shapes::cuboid(Vec3::splat(-1e20), Vec3::splat(1e20));
        let l = Vec3::new(0.3e20, 4e20, 0.2e20);
        let light = Light::point(l).unwrap().with_range(1e21).unwrap();
        let (volume, reach) = bake_mesh(&cube, light);
        let finite = finite_volume(&volume, &light, reach).unwrap();
        let mut far_vertices = 0;
        for (v, p) in volume.vertices().iter().zip(&finite.positions) {
            if v[3] == 0.0 {
                far_vertices += 1;
                let offset = Vec3::from_array(*p).as_dvec3() - l.as_dvec3();
                assert!((offset.length() / 1e21 - 1.0).abs() < 1e-5, "{p:?}");
                let d = Vec3::new(v[0], v[1], v[2]).as_dvec3();
                assert!(offset.normalize().dot(d.normalize()) > 0.99999);
            }
        }
        assert!(far_vertices > 0);
    }

    #[test]
    fn unrepresentable_finite_copies_are_refused_naming_the_light() {
        let huge = shapes::cuboid(Vec3::splat(-1e38), Vec3::splat(1e38));
        let good = Light::point(Vec3::new(0.0, 2e38, 0.0)).unwrap().with_range(1e38).unwrap();
        // No range: the far end goes ten scene radii past the scene, beyond f32.
        let point = Light::point(Vec3::new(0.0, 2e38, 0.0)).unwrap();
        let wide = shapes::cuboid(Vec3::splat(-3e37), Vec3::splat(3e37));
        let sun = Light::directional(Vec3::new(0.1, -1.0, 0.05)).unwrap();
        for (mesh, bad) in [(&huge, point), (&wide, sun)] {
            let (good_volume, reach) = bake_mesh(mesh, good);
            let (bad_volume, _) = bake_mesh(mesh, bad);
            let error = finite_volume(&bad_volume, &bad, reach).unwrap_err();
            assert!(error.vertex < bad_volume.vertices().len());
            let mut bytes = Vec::new();
            match write_glb(&mut bytes, &[(good, &good_volume), (bad, &bad_volume)], reach) {
                Err(GlbError::FiniteCopyOverflow { light: 1, vertex, .. }) => assert_eq!(vertex, error.vertex),
                other => panic!("{other:?}"),
            }
        }
    }

    #[test]
    fn glb_parses_with_one_mesh_per_light() {
        let lights =
            [Light::point(Vec3::new(0.3, 4.0, 0.2)).unwrap(), Light::directional(Vec3::new(0.0, -1.0, 0.2)).unwrap()];
        let baked: Vec<_> = lights.iter().map(|l| bake(*l)).collect();
        let volumes: Vec<_> = lights.iter().zip(&baked).map(|(l, (v, _))| (*l, v)).collect();
        let mut bytes = Vec::new();
        write_glb(&mut bytes, &volumes, baked[0].1).unwrap();
        let gltf = gltf::Gltf::from_slice(&bytes).unwrap();
        assert_eq!(gltf.meshes().count(), 2);
        assert_eq!(gltf.nodes().count(), 2);
        let blob = gltf.blob.as_deref().unwrap();
        for mesh in gltf.meshes() {
            for primitive in mesh.primitives() {
                let reader = primitive.reader(|_| Some(blob));
                assert!(reader.read_positions().unwrap().all(|p| p.iter().all(|c| c.is_finite())));
                let n = reader.read_positions().unwrap().count() as u32;
                assert!(reader.read_indices().unwrap().into_u32().all(|i| i < n));
            }
        }
    }
}
