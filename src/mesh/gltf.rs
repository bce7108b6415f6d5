//! glTF 2.0 / GLB intake: every mesh primitive of the default scene, with node transforms.
//!
//! What is read:
//! - The default scene; if the file names none, every scene in order; if it has no scenes,
//!   every root node (a node that is nobody's child).
//! - Each node's world transform is `parent × local` down the hierarchy, applied with
//!   [`Mesh::transformed`] semantics: a negative determinant (a mirror) flips the winding so
//!   triangles still face outward. A mesh used by several nodes is instanced once per node.
//! - Mode `TRIANGLES`; `TRIANGLE_STRIP` and `TRIANGLE_FAN` are converted to triangle lists with
//!   the glTF specification's vertex order (degenerate strip triangles are kept; welding drops
//!   them). Points and lines give [`MeshError::UnsupportedPrimitive`].
//! - `POSITION` as float `VEC3` (quantized positions are refused), indices as unsigned 8, 16
//!   or 32-bit scalars, or implicit `0..n` without an index accessor. Sparse accessors apply.
//!   Skins and morph targets are ignored: positions are the bind pose.
//! - Buffers from the GLB `BIN` chunk, `data:` URIs (base64) and external files relative to the
//!   `.gltf` file. Images are never loaded.
//!
//! Every offset, length, stride and count is checked against the bytes actually present, so a
//! lying file gets [`MeshError::Malformed`] rather than a panic or a huge allocation. The one
//! allocation not backed by file bytes, an accessor without a buffer view (all zeros), is
//! limited to as many elements as the input has bytes, and instancing may not expand the file
//! beyond [`MAX_EXPANSION`] times its size (at least [`MIN_OUTPUT_BUDGET`]). Elements are named by index
//! (`"node 3 mesh 0 primitive 1"`): the `gltf` crate's `names` feature is off in this build.

use std::path::{Path, PathBuf};

use glam::{Mat4, Quat, Vec3, Vec4};
use gltf::accessor::{DataType, Dimensions};
use gltf::mesh::Mode;

use super::{Mesh, MeshError};

/// Reads a `.gltf` or `.glb` file; external buffers are resolved next to it.
pub fn load_gltf(path: impl AsRef<Path>) -> Result<Mesh, MeshError> {
    let path = path.as_ref();
    let bytes = super::load::read_file(path)?;
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    parse_gltf(&bytes, Some(dir), path)
}

/// Parses glTF JSON or GLB bytes (told apart by the `glTF` magic). External buffer files are
/// resolved against `base_dir`; with `None` they are refused, so GLB or self-contained JSON
/// (data URIs) can be parsed without touching the file system. `name` is used in errors.
pub fn parse_gltf(bytes: &[u8], base_dir: Option<&Path>, name: impl AsRef<Path>) -> Result<Mesh, MeshError> {
    let path = name.as_ref();
    let malformed = |message: String| MeshError::Malformed { path: path.to_path_buf(), message };
    if bytes.starts_with(b"glTF") {
        check_glb_header(bytes).map_err(malformed)?;
    }
    let invalid = |e: gltf::Error| malformed(e.to_string());
    let (json, blob) = if bytes.starts_with(b"glTF") {
        let glb = gltf::Glb::from_slice(bytes).map_err(invalid)?;
        (glb.json, glb.bin)
    } else {
        (bytes.into(), None)
    };
    let root: gltf::json::Root =
        gltf::json::deserialize::from_slice(&json).map_err(|e| malformed(format!("invalid glTF JSON: {e}")))?;
    check_position_indices(&root).map_err(malformed)?;
    let doc = gltf::Document::from_json(root).map_err(invalid)?;
    let mut reader = Reader {
        path,
        base_dir,
        blob: blob.as_deref(),
        buffers: vec![None; doc.buffers().len()],
        zero_limit: bytes.len(),
    };
    let doc = &doc;

    let instances = collect_instances(doc).map_err(malformed)?;

    // Each primitive is read once, however many nodes instance its mesh.
    let mut cache: Vec<Option<Vec<(usize, Mesh)>>> = vec![None; doc.meshes().len()];
    let mut total_vertices = 0usize;
    let mut total_triangles = 0usize;
    for inst in &instances {
        if cache[inst.mesh].is_none() {
            let mesh = doc.meshes().nth(inst.mesh).expect("validated mesh index");
            let mut prims = Vec::new();
            for prim in mesh.primitives() {
                if let Some(m) = reader.primitive(&mesh, &prim)? {
                    prims.push((prim.index(), m));
                }
            }
            cache[inst.mesh] = Some(prims);
        }
        for (_, m) in cache[inst.mesh].as_deref().unwrap_or_default() {
            total_vertices = total_vertices.saturating_add(m.positions().len());
            total_triangles = total_triangles.saturating_add(m.triangles().len());
        }
    }
    // Instancing can multiply a small file into a huge mesh: check before building it.
    if total_vertices > u32::MAX as usize {
        return Err(MeshError::TooManyVertices { count: total_vertices }.in_file(path, "all instances"));
    }
    let input = bytes.len() + reader.buffers.iter().flatten().map(Vec::len).sum::<usize>();
    check_expansion(total_vertices, total_triangles, input).map_err(malformed)?;

    // Appended one instance at a time, so the peak is the result plus one instance.
    let mut positions: Vec<Vec3> = Vec::with_capacity(total_vertices);
    let mut triangles: Vec<[u32; 3]> = Vec::with_capacity(total_triangles);
    for inst in &instances {
        for (p, m) in cache[inst.mesh].as_deref().unwrap_or_default() {
            let part = m
                .transformed(inst.world)
                .map_err(|e| e.in_file(path, format!("node {} mesh {} primitive {p}", inst.node, inst.mesh)))?;
            let base = positions.len() as u32; // total_vertices <= u32::MAX was checked above
            let (part_positions, part_triangles) = part.into_parts();
            positions.extend(part_positions);
            triangles.extend(part_triangles.into_iter().map(|t| t.map(|i| i + base)));
        }
    }
    if triangles.is_empty() {
        let err = MeshError::Empty { vertices: positions.len(), triangles: 0 };
        return Err(err.in_file(path, "the scene has no triangle meshes"));
    }
    Mesh::new(positions, triangles).map_err(|e| e.in_file(path, "all instances"))
}

/// The most bytes of output geometry a file may expand to by instancing, as a multiple of its
/// own size (the floor is [`MIN_OUTPUT_BUDGET`]).
pub const MAX_EXPANSION: usize = 256;

/// Output geometry any file may expand to by instancing: 1 GiB.
pub const MIN_OUTPUT_BUDGET: usize = 1 << 30;

/// Refuses scenes whose instanced vertices and triangles (12 bytes each) would take more than
/// `max(MIN_OUTPUT_BUDGET, MAX_EXPANSION × input bytes)`, so a small file cannot make a huge
/// allocation by instancing one mesh from many nodes.
fn check_expansion(vertices: usize, triangles: usize, input: usize) -> Result<(), String> {
    let output = vertices.saturating_add(triangles).saturating_mul(12);
    let budget = MIN_OUTPUT_BUDGET.max(input.saturating_mul(MAX_EXPANSION));
    if output > budget {
        return Err(format!(
            "instancing expands {input} bytes of input into {vertices} vertices and {triangles} triangles \
             ({output} bytes), more than the {budget}-byte budget"
        ));
    }
    Ok(())
}

/// The GLB header checks the `gltf` crate leaves to arithmetic that could wrap.
fn check_glb_header(bytes: &[u8]) -> Result<(), String> {
    if bytes.len() < 20 {
        return Err(format!("GLB file of {} bytes is too short for its headers", bytes.len()));
    }
    let word = |at: usize| u32::from_le_bytes([bytes[at], bytes[at + 1], bytes[at + 2], bytes[at + 3]]);
    let (version, length) = (word(4), word(8));
    if version != 2 {
        return Err(format!("GLB version {version} is not supported (expected 2)"));
    }
    if length < 20 || length as usize > bytes.len() {
        return Err(format!("GLB header declares {length} bytes, but the file has {}", bytes.len()));
    }
    Ok(())
}

/// gltf-json 1.4.1's validation indexes the accessor list with each POSITION index before
/// checking it, so an out-of-range one would panic there: check it first.
fn check_position_indices(root: &gltf::json::Root) -> Result<(), String> {
    let positions = gltf::json::validation::Checked::Valid(gltf::Semantic::Positions);
    for (m, mesh) in root.meshes.iter().enumerate() {
        for (p, prim) in mesh.primitives.iter().enumerate() {
            if let Some(index) = prim.attributes.get(&positions)
                && index.value() >= root.accessors.len()
            {
                return Err(format!(
                    "mesh {m} primitive {p}: POSITION names accessor {}, but there are {}",
                    index.value(),
                    root.accessors.len()
                ));
            }
        }
    }
    Ok(())
}

/// One mesh placed by one node.
struct Instance {
    node: usize,
    mesh: usize,
    world: Mat4,
}

fn collect_instances(doc: &gltf::Document) -> Result<Vec<Instance>, String> {
    let roots: Vec<Vec<gltf::Node>> = if let Some(scene) = doc.default_scene() {
        vec![scene.nodes().collect()]
    } else if doc.scenes().len() > 0 {
        doc.scenes().map(|s| s.nodes().collect()).collect()
    } else {
        let mut is_child = vec![false; doc.nodes().len()];
        doc.nodes().flat_map(|n| n.children()).for_each(|c| is_child[c.index()] = true);
        vec![doc.nodes().filter(|n| !is_child[n.index()]).collect()]
    };
    let mut instances = Vec::new();
    for (scene, nodes) in roots.into_iter().enumerate() {
        // Depth-first with an explicit stack (deep hierarchies must not overflow the call
        // stack), children in file order; a node seen twice means a cycle or a shared child.
        let mut seen = vec![false; doc.nodes().len()];
        let mut stack: Vec<(gltf::Node, Mat4)> = nodes.into_iter().rev().map(|n| (n, Mat4::IDENTITY)).collect();
        while let Some((node, parent)) = stack.pop() {
            let index = node.index();
            if std::mem::replace(&mut seen[index], true) {
                return Err(format!(
                    "node {index} is reached twice in scene {scene}: the node hierarchy is not a tree"
                ));
            }
            let world = parent * local_matrix(&node)?;
            if let Some(mesh) = node.mesh() {
                instances.push(Instance { node: index, mesh: mesh.index(), world });
            }
            let children: Vec<gltf::Node> = node.children().collect();
            stack.extend(children.into_iter().rev().map(|c| (c, world)));
        }
    }
    Ok(instances)
}

/// A node's local transform as an affine matrix.
fn local_matrix(node: &gltf::Node) -> Result<Mat4, String> {
    let index = node.index();
    let m = match node.transform() {
        gltf::scene::Transform::Matrix { matrix } => {
            let m = Mat4::from_cols_array_2d(&matrix);
            if (m.row(3) - Vec4::W).abs().max_element() > 1e-6 {
                return Err(format!("node {index} has a projective matrix (last row {:?})", m.row(3)));
            }
            m
        }
        gltf::scene::Transform::Decomposed { translation, rotation, scale } => {
            let q = Quat::from_array(rotation);
            let len = q.length();
            if !(len > 0.0 && len.is_finite()) {
                return Err(format!("node {index} has an invalid rotation {rotation:?}"));
            }
            Mat4::from_scale_rotation_translation(Vec3::from(scale), q / len, Vec3::from(translation))
        }
    };
    if !m.is_finite() {
        return Err(format!("node {index} has a non-finite transform"));
    }
    Ok(m)
}

struct Reader<'a> {
    path: &'a Path,
    base_dir: Option<&'a Path>,
    blob: Option<&'a [u8]>,
    /// Buffers loaded so far, each cut to its declared length.
    buffers: Vec<Option<Vec<u8>>>,
    /// Most elements an accessor without a buffer view may have (the input's byte count).
    zero_limit: usize,
}

impl Reader<'_> {
    fn malformed(&self, message: String) -> MeshError {
        MeshError::Malformed { path: self.path.to_path_buf(), message }
    }

    /// One primitive as a local-space mesh; `None` if it has no triangles.
    fn primitive(&mut self, mesh: &gltf::Mesh, prim: &gltf::Primitive) -> Result<Option<Mesh>, MeshError> {
        let element = format!("mesh {} primitive {}", mesh.index(), prim.index());
        let mode = prim.mode();
        if !matches!(mode, Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan) {
            return Err(MeshError::UnsupportedPrimitive {
                path: self.path.to_path_buf(),
                mesh: format!("mesh {}", mesh.index()),
                primitive: prim.index(),
                mode: format!("{mode:?}"),
            });
        }
        let positions = prim
            .get(&gltf::Semantic::Positions)
            .ok_or_else(|| self.malformed(format!("{element} has no POSITION attribute")))?;
        if positions.data_type() != DataType::F32
            || positions.dimensions() != Dimensions::Vec3
            || positions.normalized()
        {
            let message = format!(
                "{element}: POSITION accessor {} is {:?} {:?}; only float VEC3 positions are supported",
                positions.index(),
                positions.data_type(),
                positions.dimensions()
            );
            return Err(self.malformed(message));
        }
        self.load_buffers_for(&positions)?;
        let points = self
            .read(&positions, |b| Vec3::new(f32_at(b, 0), f32_at(b, 4), f32_at(b, 8)))
            .map_err(|m| self.malformed(format!("{element}: POSITION accessor {}: {m}", positions.index())))?;

        let indices: Vec<u32> = match prim.indices() {
            None => (0..points.len() as u32).collect(),
            Some(acc) => {
                let decode: fn(&[u8]) -> u32 = match (acc.data_type(), acc.dimensions()) {
                    (DataType::U8, Dimensions::Scalar) => |b| u32::from(b[0]),
                    (DataType::U16, Dimensions::Scalar) => |b| u32::from(u16::from_le_bytes([b[0], b[1]])),
                    (DataType::U32, Dimensions::Scalar) => |b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]),
                    (t, d) => {
                        let message =
                            format!("{element}: index accessor {} is {t:?} {d:?}, not an unsigned scalar", acc.index());
                        return Err(self.malformed(message));
                    }
                };
                self.load_buffers_for(&acc)?;
                self.read(&acc, decode)
                    .map_err(|m| self.malformed(format!("{element}: index accessor {}: {m}", acc.index())))?
            }
        };

        let triangles: Vec<[u32; 3]> = match mode {
            Mode::Triangles => {
                if !indices.len().is_multiple_of(3) {
                    return Err(MeshError::PartialTriangle { len: indices.len() }.in_file(self.path, element));
                }
                indices.chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect()
            }
            // glTF 2.0 §3.7.2.1: strip triangle i is (v[i], v[i + 1 + i % 2], v[i + 2 - i % 2]).
            Mode::TriangleStrip => (0..indices.len().saturating_sub(2))
                .map(|i| [indices[i], indices[i + 1 + i % 2], indices[i + 2 - i % 2]])
                .collect(),
            // Fan triangle i is (v[i + 1], v[i + 2], v[0]).
            _ => (0..indices.len().saturating_sub(2)).map(|i| [indices[i + 1], indices[i + 2], indices[0]]).collect(),
        };
        if triangles.is_empty() {
            return Ok(None);
        }
        Mesh::new(points, triangles).map(Some).map_err(|e| e.in_file(self.path, element))
    }

    /// Reads every element of an accessor (sparse substitutions applied) with `decode`, which
    /// gets exactly one element's bytes.
    fn read<T: Copy>(&self, acc: &gltf::Accessor, decode: impl Fn(&[u8]) -> T) -> Result<Vec<T>, String> {
        let elem = component_size(acc.data_type()) * acc.dimensions().multiplicity();
        let count = acc.count();
        let zeros = [0u8; 64];
        let mut out = match acc.view() {
            Some(view) => {
                let data = self.view(&view)?;
                let stride = view.stride().unwrap_or(elem);
                if stride < elem {
                    return Err(format!(
                        "buffer view {} has stride {stride}, less than the {elem}-byte element",
                        view.index()
                    ));
                }
                let offset = acc.offset();
                if count > 0 {
                    (count - 1)
                        .checked_mul(stride)
                        .and_then(|n| n.checked_add(offset))
                        .and_then(|n| n.checked_add(elem))
                        .filter(|&end| end <= data.len())
                        .ok_or_else(|| {
                            format!(
                                "{count} elements of {elem} bytes at offset {offset} with stride {stride} do not fit buffer view {} ({} bytes)",
                                view.index(),
                                data.len()
                            )
                        })?;
                }
                (0..count).map(|i| decode(&data[offset + i * stride..][..elem])).collect()
            }
            None => {
                if count > self.zero_limit {
                    return Err(format!("{count} elements with no buffer view is more than the file could describe"));
                }
                vec![decode(&zeros[..elem]); count]
            }
        };
        if let Some(sparse) = acc.sparse() {
            let n = sparse.count();
            if n > count {
                return Err(format!("{n} sparse substitutions for {count} elements"));
            }
            let (index_view, values_view) = (sparse.indices().view(), sparse.values().view());
            let isize = match sparse.indices().index_type() {
                gltf::accessor::sparse::IndexType::U8 => 1,
                gltf::accessor::sparse::IndexType::U16 => 2,
                gltf::accessor::sparse::IndexType::U32 => 4,
            };
            let index_bytes = sub_slice(self.view(&index_view)?, sparse.indices().offset(), n, isize)
                .ok_or_else(|| format!("{n} sparse indices do not fit buffer view {}", index_view.index()))?;
            let values = sub_slice(self.view(&values_view)?, sparse.values().offset(), n, elem)
                .ok_or_else(|| format!("{n} sparse values do not fit buffer view {}", values_view.index()))?;
            for (i, value) in values.chunks_exact(elem).enumerate() {
                let b = &index_bytes[i * isize..][..isize];
                let target = match isize {
                    1 => usize::from(b[0]),
                    2 => usize::from(u16::from_le_bytes([b[0], b[1]])),
                    _ => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize,
                };
                let slot = out
                    .get_mut(target)
                    .ok_or_else(|| format!("sparse index {target} is out of range for {count} elements"))?;
                *slot = decode(value);
            }
        }
        Ok(out)
    }

    /// Loads (once) every buffer the accessor's data and sparse substitutions live in. An
    /// unreadable external file is [`MeshError::Io`]; anything else wrong is `Malformed`.
    fn load_buffers_for(&mut self, acc: &gltf::Accessor) -> Result<(), MeshError> {
        let mut views: Vec<gltf::buffer::View> = acc.view().into_iter().collect();
        if let Some(sparse) = acc.sparse() {
            views.extend([sparse.indices().view(), sparse.values().view()]);
        }
        for view in views {
            let buffer = view.buffer();
            let index = buffer.index();
            if self.buffers[index].is_none() {
                let data = self.load_buffer(&buffer)?;
                self.buffers[index] = Some(data);
            }
        }
        Ok(())
    }

    /// The bytes of a buffer view whose buffer [`Self::load_buffers_for`] loaded.
    fn view(&self, view: &gltf::buffer::View) -> Result<&[u8], String> {
        let index = view.buffer().index();
        let data = self.buffers[index].as_deref().ok_or_else(|| format!("buffer {index} was not loaded"))?;
        let (offset, length) = (view.offset(), view.length());
        offset.checked_add(length).filter(|&end| end <= data.len()).map(|end| &data[offset..end]).ok_or_else(|| {
            format!(
                "buffer view {} (bytes {offset}..+{length}) runs past the end of buffer {index} ({} bytes)",
                view.index(),
                data.len()
            )
        })
    }

    fn load_buffer(&self, buffer: &gltf::Buffer) -> Result<Vec<u8>, MeshError> {
        let index = buffer.index();
        let element = || format!("buffer {index}");
        let malformed = |m: String| self.malformed(format!("buffer {index}: {m}"));
        let mut data = match buffer.source() {
            gltf::buffer::Source::Bin => {
                self.blob.ok_or_else(|| malformed("refers to a GLB BIN chunk, but there is none".into()))?.to_vec()
            }
            gltf::buffer::Source::Uri(uri) if uri.starts_with("data:") => decode_data_uri(uri).map_err(malformed)?,
            gltf::buffer::Source::Uri(uri) => {
                let relative = relative_path(uri).map_err(malformed)?;
                let dir = self
                    .base_dir
                    .ok_or_else(|| malformed(format!("is the external file {uri:?}, but no directory was given")))?;
                super::load::read_file(&dir.join(relative)).map_err(|e| e.in_file(self.path, element()))?
            }
        };
        let length = buffer.length();
        if data.len() < length {
            return Err(malformed(format!("declares {length} bytes, but only {} are present", data.len())));
        }
        data.truncate(length);
        Ok(data)
    }
}

#[inline]
fn f32_at(b: &[u8], at: usize) -> f32 {
    f32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

fn component_size(t: DataType) -> usize {
    match t {
        DataType::I8 | DataType::U8 => 1,
        DataType::I16 | DataType::U16 => 2,
        DataType::U32 | DataType::F32 => 4,
    }
}

/// `n` tightly packed elements of `size` bytes at `offset`, if they fit.
fn sub_slice(data: &[u8], offset: usize, n: usize, size: usize) -> Option<&[u8]> {
    let end = n.checked_mul(size)?.checked_add(offset)?;
    data.get(offset..end)
}

/// A relative file path from a URI reference: percent-escapes decoded; schemes and absolute
/// paths refused (a model should not reach outside its own folder tree by accident).
fn relative_path(uri: &str) -> Result<PathBuf, String> {
    let scheme_end = uri.find(':');
    let first_slash = uri.find(['/', '\\']);
    if scheme_end.is_some_and(|c| first_slash.is_none_or(|s| c < s)) {
        return Err(format!("the URI {uri:?} is not a relative file path"));
    }
    let mut bytes = Vec::with_capacity(uri.len());
    let raw = uri.as_bytes();
    let mut i = 0;
    while i < raw.len() {
        if raw[i] == b'%' {
            let hex = raw.get(i + 1..i + 3).and_then(|h| std::str::from_utf8(h).ok());
            let byte = hex.and_then(|h| u8::from_str_radix(h, 16).ok());
            bytes.push(byte.ok_or_else(|| format!("bad percent-escape in URI {uri:?}"))?);
            i += 3;
        } else {
            bytes.push(raw[i]);
            i += 1;
        }
    }
    let text = String::from_utf8(bytes).map_err(|_| format!("URI {uri:?} does not decode to UTF-8"))?;
    let path = PathBuf::from(text);
    if path.is_absolute() || path.has_root() {
        return Err(format!("the URI {uri:?} is an absolute path"));
    }
    Ok(path)
}

/// The payload of a `data:[<media type>];base64,<data>` URI.
fn decode_data_uri(uri: &str) -> Result<Vec<u8>, String> {
    let (header, payload) = uri["data:".len()..].split_once(',').ok_or("data URI without a comma")?;
    if !header.ends_with(";base64") {
        return Err("only base64 data URIs are supported".into());
    }
    decode_base64(payload)
}

/// Standard base64 (the URL-safe `-` and `_` are accepted too), padding optional.
fn decode_base64(text: &str) -> Result<Vec<u8>, String> {
    let raw = text.as_bytes();
    let body = raw.strip_suffix(b"==").or_else(|| raw.strip_suffix(b"=")).unwrap_or(raw);
    if body.len() % 4 == 1 || (body.len() != raw.len() && !raw.len().is_multiple_of(4)) {
        return Err(format!("base64 data of {} characters is truncated or badly padded", raw.len()));
    }
    let mut out = Vec::with_capacity(body.len() / 4 * 3 + 2);
    let (mut acc, mut bits) = (0u32, 0u32);
    for (i, &c) in body.iter().enumerate() {
        let v = match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' | b'-' => 62,
            b'/' | b'_' => 63,
            _ => return Err(format!("invalid base64 character {:?} at position {i}", c as char)),
        };
        acc = (acc << 6) | u32::from(v);
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
            acc &= (1 << bits) - 1;
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_round_trips_known_vectors() {
        // RFC 4648 §10 test vectors.
        let cases =
            [("", ""), ("f", "Zg=="), ("fo", "Zm8="), ("foo", "Zm9v"), ("foob", "Zm9vYg=="), ("fooba", "Zm9vYmE=")];
        for (plain, coded) in cases {
            assert_eq!(decode_base64(coded).unwrap(), plain.as_bytes(), "{coded}");
            assert_eq!(decode_base64(coded.trim_end_matches('=')).unwrap(), plain.as_bytes(), "{coded}");
        }
        assert_eq!(decode_base64("Zm9vYmFy").unwrap(), b"foobar");
        assert_eq!(decode_base64("//8=").unwrap(), [0xff, 0xff]);
        for bad in ["Z", "Zm9vY", "Zm9v!", "Zg=", "Z==="] {
            assert!(decode_base64(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn data_uris() {
        assert_eq!(decode_data_uri("data:application/octet-stream;base64,AAEC").unwrap(), [0, 1, 2]);
        assert!(decode_data_uri("data:text/plain,hello").is_err());
        assert!(decode_data_uri("data:application/octet-stream;base64").is_err());
    }

    #[test]
    fn uri_paths() {
        assert_eq!(relative_path("mesh%20data.bin").unwrap(), PathBuf::from("mesh data.bin"));
        assert_eq!(relative_path("sub/a.bin").unwrap(), PathBuf::from("sub/a.bin"));
        for bad in ["http://example.com/a.bin", "file:///etc/passwd", "/etc/passwd", "a%2.bin", "c:x.bin"] {
            assert!(relative_path(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn expansion_budget() {
        assert!(check_expansion(1000, 1000, 100).is_ok());
        assert!(check_expansion(MIN_OUTPUT_BUDGET / 24, MIN_OUTPUT_BUDGET / 24, 10).is_ok());
        assert!(check_expansion(MIN_OUTPUT_BUDGET / 12, 1, 10).is_err());
        assert!(check_expansion(MIN_OUTPUT_BUDGET / 12, 1, 1 << 30).is_ok(), "a big file may be big");
        assert!(check_expansion(usize::MAX, usize::MAX, 10).is_err(), "saturating sums");
    }

    #[test]
    fn glb_header_checks() {
        assert!(check_glb_header(b"glTF").is_err());
        let mut h = b"glTF\x02\0\0\0\x04\0\0\0\0\0\0\0\0\0\0\0".to_vec();
        assert!(check_glb_header(&h).is_err(), "declared length below the header size");
        h[8] = 20;
        assert!(check_glb_header(&h).is_ok());
        h[4] = 1;
        assert!(check_glb_header(&h).is_err(), "version 1");
    }
}
