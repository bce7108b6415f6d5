// Skinned casters for GPU silhouettes: once per frame, before the silhouette dispatches of
// every light (in their compute pass or in one of its own), `skin_pass` skins the caster's 2N base vertices into the vertex buffer the silhouette
// passes (and the draws) read, and `plane_pass` recomputes every face's plane and band products
// in f32 from the skinned positions. Prepended: shadow_volume::pose::gpu::SKINNING_WGSL
// (JointMatrix, add_influence, influence_joints, skin_position).

struct SkinParams {
    // N: vertex k's far copy is k + N; both get the same skinned position.
    vertex_count: u32,
    face_count: u32,
    // JOINTS_n / WEIGHTS_n sets: set s's influences are entries s * 2N .. (s + 1) * 2N.
    sets: u32,
    // Where the caster's 2N vertices and its faces start in `vertices` and `faces`: 0 for the
    // caster's own buffers, its offsets for its part of a caster set.
    vertex_offset: u32,
    face_offset: u32,
    pad0: u32,
    pad1: u32,
    pad2: u32,
}

// As in silhouette.wgsl.
struct Face {
    plane: vec4<f32>,
    band: vec4<f32>,
    corners: vec4<u32>,
}

const GROUP: u32 = 64u;

@group(0) @binding(0) var<uniform> skin: SkinParams;
// The 2N base vertices (pose::gpu::write_base_extrusion_vertices).
@group(0) @binding(1) var<storage, read> base: array<vec4<f32>>;
// GpuInfluences, six words each: the four u16 joints in two words (low half first), then the
// four f32 weights.
@group(0) @binding(2) var<storage, read> influences: array<u32>;
@group(0) @binding(3) var<storage, read> joint_matrices: array<JointMatrix>;
// The caster's 2N vertices, skinned: what the silhouette passes and the volume draw read.
@group(0) @binding(4) var<storage, read_write> vertices: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read_write> faces: array<Face>;

fn item(group: vec3<u32>, groups: vec3<u32>, local: u32) -> u32 {
    return (group.y * groups.x + group.x) * GROUP + local;
}

// Skin::apply: Σ w · M over every influence of every set, in order, then times the position.
@compute @workgroup_size(64)
fn skin_pass(
    @builtin(workgroup_id) group: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
    @builtin(local_invocation_index) local: u32,
) {
    let k = item(group, groups, local);
    let n = skin.vertex_count;
    if k >= n {
        return;
    }
    var blend = JointMatrix();
    for (var s = 0u; s < skin.sets; s++) {
        let w = (s * 2u * n + k) * 6u;
        let joints = influence_joints(vec2(influences[w], influences[w + 1u]));
        for (var i = 0u; i < 4u; i++) {
            blend = add_influence(blend, joint_matrices[joints[i]], bitcast<f32>(influences[w + 2u + i]));
        }
    }
    // Computed once for both copies, so that they hold the same bits.
    let p = skin_position(blend, base[k].xyz);
    vertices[skin.vertex_offset + k] = vec4(p, 1.0);
    vertices[skin.vertex_offset + k + n] = vec4(p, 0.0);
}

// The face's plane through its first corner, n = (b − a) × (c − a), and the band products
// |e1(v)||e2(v)| at each corner, in f32 and unscaled; the silhouette's face pass then evaluates
// D = n·(L − a·L.w) (its "relative planes" flag).
@compute @workgroup_size(64)
fn plane_pass(
    @builtin(workgroup_id) group: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
    @builtin(local_invocation_index) local: u32,
) {
    let i = item(group, groups, local);
    if i >= skin.face_count {
        return;
    }
    let f = skin.face_offset + i;
    // Corners are caster-local.
    let corners = faces[f].corners + vec4(skin.vertex_offset);
    let a = vertices[corners.x].xyz;
    let b = vertices[corners.y].xyz;
    let c = vertices[corners.z].xyz;
    let n = cross(b - a, c - a);
    let ab = length(b - a);
    let ac = length(c - a);
    let bc = length(c - b);
    faces[f].plane = vec4(n, -dot(n, a));
    faces[f].band = vec4(ab * ac, ab * bc, ac * bc, 0.0);
}
