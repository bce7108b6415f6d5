// A skinned caster: its vertices skinned with every influence set of their source vertex
// (shadow_volume::pose::gpu), in the depth pre-pass, the colour pass and the volume pass alike,
// so that a z-fail near cap (the caster's own faces again) ties the pre-pass depth exactly.
// Prepended: passes.wgsl (Draw at group 0, to_wgpu_clip), shadow_volume::pose::gpu::SKINNING_WGSL
// (JointMatrix, add_influence, influence_joints, skin_position, extrude_skinned) and shadow.wgsl (SceneOut, the
// fragment entry points).

struct Skin {
    // 2N: the vertices with influences. Later ones (a light's extra far vertices) are posed.
    vertex_count: u32,
    // JOINTS_n / WEIGHTS_n sets: set s holds entries s * 2N .. (s + 1) * 2N of `influences`.
    sets: u32,
    pad0: u32,
    pad1: u32,
}

@group(1) @binding(0) var<uniform> skin: Skin;
@group(1) @binding(1) var<storage, read> joint_matrices: array<JointMatrix>;
// GpuInfluences, six words each: the four u16 joints in two words (low half first), then the
// four f32 weights.
@group(1) @binding(2) var<storage, read> influences: array<u32>;

// Skin::apply: Σ w · M over every influence of every set, in order, then times the position. A
// vertex whose weights are all 0 in every set (GpuInfluences::POSED), or past the 2N, is drawn
// as it is.
fn skinned_position(position: vec3<f32>, vertex: u32) -> vec3<f32> {
    if vertex >= skin.vertex_count {
        return position;
    }
    var blend = JointMatrix();
    var weighted = false;
    for (var s = 0u; s < skin.sets; s++) {
        let w = (s * skin.vertex_count + vertex) * 6u;
        let joints = influence_joints(vec2(influences[w], influences[w + 1u]));
        for (var i = 0u; i < 4u; i++) {
            let weight = bitcast<f32>(influences[w + 2u + i]);
            weighted = weighted || weight != 0.0;
            blend = add_influence(blend, joint_matrices[joints[i]], weight);
        }
    }
    if !weighted {
        return position;
    }
    return skin_position(blend, position);
}

// The caster in the depth pre-pass: its triangles over the w = 1 copies.
@vertex
fn vs_skinned_depth(@builtin(vertex_index) vertex: u32, @location(0) v: vec4<f32>) -> @builtin(position) @invariant vec4<f32> {
    return to_wgpu_clip(draw.model_view_projection * vec4(skinned_position(v.xyz, vertex), 1.0));
}

// The caster in the colour pass, as vs_skinned_depth places it.
@vertex
fn vs_skinned_shade(@builtin(vertex_index) vertex: u32, @location(0) v: vec4<f32>) -> SceneOut {
    let skinned = skinned_position(v.xyz, vertex);
    return SceneOut(to_wgpu_clip(draw.model_view_projection * vec4(skinned, 1.0)), skinned, draw.light);
}

// The 2N base vertices (and the light's extra far vertices) in the volume pass.
@vertex
fn vs_skinned_volume(@builtin(vertex_index) vertex: u32, @location(0) v: vec4<f32>) -> @builtin(position) @invariant vec4<f32> {
    return to_wgpu_clip(draw.model_view_projection * extrude_skinned(skinned_position(v.xyz, vertex), v.w, draw.light));
}
