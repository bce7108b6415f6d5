// shadow-volume, pose::gpu: linear blend skinning of the GPU layout's 2N vertices, then their
// extrusion, with the formula and order of `Skin::apply` and `Light::extrude`.

// A joint matrix's affine part, three rows (`GpuJointMatrix`, 48 bytes).
struct JointMatrix {
    row0: vec4<f32>,
    row1: vec4<f32>,
    row2: vec4<f32>,
}

// `blend + weight · joint`, row by row. Start from `JointMatrix()` (zero) and add every
// influence of JOINTS_0 / WEIGHTS_0, then of JOINTS_1 / WEIGHTS_1, ..., in order.
fn add_influence(blend: JointMatrix, joint: JointMatrix, weight: f32) -> JointMatrix {
    return JointMatrix(blend.row0 + weight * joint.row0, blend.row1 + weight * joint.row1, blend.row2 + weight * joint.row2);
}

// The four joints of a `GpuInfluences` entry from its first two words: u16 pairs, low half first.
// Its four f32 weights are the next four words.
fn influence_joints(packed: vec2<u32>) -> vec4<u32> {
    return vec4(packed.x & 0xffffu, packed.x >> 16u, packed.y & 0xffffu, packed.y >> 16u);
}

// The blended matrix times the position: `(Σ w · M) · (p, 1)`.
fn skin_position(blend: JointMatrix, position: vec3<f32>) -> vec3<f32> {
    let p = vec4(position, 1.0);
    return vec3(dot(blend.row0, p), dot(blend.row1, p), dot(blend.row2, p));
}

// A vertex of the 2N layout after skinning: the w = 1 copy stays; the w = 0 copy goes to
// infinity away from the homogeneous light, `p - L` for a point light (x, y, z, 1) and the apex
// direction `-L.xyz = d` for a directional light (-d, 0).
fn extrude_skinned(skinned: vec3<f32>, w: f32, light: vec4<f32>) -> vec4<f32> {
    return select(vec4(skinned * light.w - light.xyz, 0.0), vec4(skinned, 1.0), w == 1.0);
}
