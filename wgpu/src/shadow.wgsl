// The offscreen demo's colour shading, after the engine passes (passes.wgsl, prepended: Draw at
// group 0, to_wgpu_clip): ambient on every surface the depth pre-pass drew, then the light added
// where the stencil is 0. Positions are computed as vs_depth computes them and `invariant`, so
// that the depth test EQUAL finds the pre-pass depth bit for bit.

struct SceneOut {
    @builtin(position) @invariant clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    // The homogeneous light, (x, y, z, 1) or (-d, 0), from the draw's uniforms.
    @location(1) @interpolate(flat) light: vec4<f32>,
}

@vertex
fn vs_shade(@location(0) position: vec3<f32>) -> SceneOut {
    return SceneOut(to_wgpu_clip(draw.model_view_projection * vec4(position, 1.0)), position, draw.light);
}

const ALBEDO = vec3(0.80, 0.74, 0.66);
const AMBIENT = 0.18;

@fragment
fn fs_ambient(in: SceneOut) -> @location(0) vec4<f32> {
    return vec4(ALBEDO * AMBIENT, 1.0);
}

// Added on top of the ambient where the stencil is 0 (lit).
@fragment
fn fs_lit(in: SceneOut) -> @location(0) vec4<f32> {
    // Flat normal from screen-space derivatives; framebuffer y points down.
    let normal = normalize(cross(dpdy(in.world), dpdx(in.world)));
    let to_light = normalize(in.light.xyz - in.world * in.light.w);
    return vec4(ALBEDO * (1.0 - AMBIENT) * max(dot(normal, to_light), 0.0), 1.0);
}

// Stencil readback where depth-stencil copies are unavailable (wgpu's GL backend): one
// full-screen triangle per stencil value k, stencil test EQUAL k, writes k / 255 into R8Unorm.
struct StencilValue {
    @builtin(position) clip: vec4<f32>,
    @location(0) @interpolate(flat) value: f32,
}

@vertex
fn vs_stencil_value(@builtin(vertex_index) i: u32, @location(0) value: f32) -> StencilValue {
    let xy = vec2(f32((i << 1u) & 2u), f32(i & 2u)) * 2.0 - 1.0;
    return StencilValue(vec4(xy, 0.0, 1.0), value);
}

@fragment
fn fs_stencil_value(in: StencilValue) -> @location(0) vec4<f32> {
    return vec4(in.value, 0.0, 0.0, 1.0);
}
