// GPU silhouettes (issue 19): facing per face, multiplicity per edge record, and the volume's
// indices over a caster's 2N vertices, appended through workgroup and global atomics. Three
// entry points, dispatched in order: `face_pass` (facing, and the caps from it), `edge_pass`
// (multiplicities and side quads), `finish` (the indirect draws' arguments).
//
// One dispatch covers K slots (the z workgroup id): each slot names a light, a caster of the
// bound buffers (one caster, or several concatenated with their offsets in `casters`) and the
// method, and has its own range of the output buffer (a header of HEADER_WORDS words, then
// room for its indices) and of the scratch. A single light is a batch of one.

struct Caster {
    // Where this caster's records start in `faces`, `edges` and `vertices`.
    face_offset: u32,
    face_count: u32,
    edge_offset: u32,
    edge_count: u32,
    // Edge records (caster-local): manifold ones below `manifold_end`, inconsistent ones below
    // `inconsistent_end`, boundary-like ones after (their second face is absent).
    manifold_end: u32,
    inconsistent_end: u32,
    // The caster's 2N vertices start here; the indices written are absolute.
    vertex_offset: u32,
    // N: local vertex v's far copy is v + N.
    vertex_count: u32,
}

struct Slot {
    // The light, homogeneous, scaled by a power of two (the sign of every facing value is kept).
    light: vec4<f32>,
    // The word where this slot's header starts; its indices follow the header.
    base: u32,
    // Room for indices after the header.
    capacity: u32,
    // 0 back faces, 1 lit faces, 2 two-sided.
    casting: u32,
    // 1: caps (z-fail); 2: a directional light (apex triangles, no far cap); 4: relative
    // planes (a skinned caster's, recomputed on the GPU): D = n·(L.xyz − a·L.w) from corner a.
    flags: u32,
    // Index into `casters`.
    caster: u32,
    // This slot's facing of local face f at scratch_base + f, then the multiplicity (i32 bits)
    // of local edge record e at scratch_base + face_count + e.
    scratch_base: u32,
    _pad0: u32,
    _pad1: u32,
}

struct Face {
    // The fast path's f32 plane (ShadowCaster::face_planes), in its power-of-two scale.
    plane: vec4<f32>,
    // |e1(v)||e2(v)| at each corner, in the plane's scale (w unused).
    band: vec4<f32>,
    // The corners, caster-local (w unused).
    corners: vec4<u32>,
}

const HEADER_WORDS: u32 = 8u;
// Header words after the five arguments of `draw_indexed_indirect`: the indices asked for
// (whether or not they fitted), the overflow flag, and the wide-far-edge flag (a side quad's
// far edge spans more than 120° from the point light, which the GPU path does not split).
const NEEDED: u32 = 5u;
const OVERFLOW: u32 = 6u;
const WIDE: u32 = 7u;
// The crate's in-plane band, 2^-18 (facing::IN_PLANE_BAND), exact in f32.
const BAND: f32 = 3.814697265625e-6;
const BACK: u32 = 0u;
const LIT: u32 = 1u;
const IN_PLANE: u32 = 2u;
const CAPS: u32 = 1u;
const DIRECTIONAL: u32 = 2u;
const RELATIVE: u32 = 4u;
const GROUP: u32 = 64u;
const NONE: u32 = 0xffffffffu;
// gpu_silhouette_batch::MAX_SLOTS and MAX_CASTERS.
const MAX_SLOTS: u32 = 256u;
const MAX_CASTERS: u32 = 256u;

// Uniforms, not storage buffers: downlevel devices allow four storage buffers per stage.
@group(0) @binding(0) var<uniform> casters: array<Caster, MAX_CASTERS>;
@group(0) @binding(1) var<storage, read> faces: array<Face>;
// The casters' 2N-vertex layouts, one after another: (x, y, z, 1) copies first in each.
@group(0) @binding(2) var<storage, read> vertices: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> scratch: array<u32>;
// Every slot's header and indices; all access is atomic, as slots share the binding.
@group(0) @binding(4) var<storage, read_write> output: array<atomic<u32>>;
// Edge records: v0, v1, face 0, face 1 (caster-local).
@group(0) @binding(5) var<storage, read> edges: array<vec4<u32>>;
@group(0) @binding(6) var<uniform> slots: array<Slot, MAX_SLOTS>;

var<workgroup> group_count: atomic<u32>;
var<workgroup> group_base: u32;

// The invocation's item, for dispatches of up to 65535 × 65535 groups.
fn item(group: vec3<u32>, groups: vec3<u32>, local: u32) -> u32 {
    return (group.y * groups.x + group.x) * GROUP + local;
}

fn vertex(caster: Caster, v: u32) -> vec3<f32> {
    return vertices[caster.vertex_offset + v].xyz;
}

// The rule of crate::facing in f32: D = plane·L, S = max over the corners of |L − v|·|e1||e2|
// (|L.xyz| for a directional light), lit when D > β·S, back when D < −β·S, else in-plane.
fn facing_of(slot: Slot, caster: Caster, face: Face) -> u32 {
    let l = slot.light;
    var value = dot(face.plane, l);
    if (slot.flags & RELATIVE) != 0u {
        value = dot(face.plane.xyz, l.xyz - vertex(caster, face.corners.x) * l.w);
    }
    var scale = 0.0;
    if l.w == 0.0 {
        scale = length(l.xyz) * max(max(face.band.x, face.band.y), face.band.z);
    } else {
        for (var k = 0u; k < 3u; k++) {
            scale = max(scale, length(l.xyz - vertex(caster, face.corners[k]) * l.w) * face.band[k]);
        }
    }
    let band = BAND * scale;
    if value > band {
        return LIT;
    }
    if value < -band {
        return BACK;
    }
    return IN_PLANE;
}

// CastingRule::sign: +1 swept as a back face, −1 as a lit face, 0 when the face casts nothing.
fn cast_sign(slot: Slot, facing: u32) -> i32 {
    let back = facing == BACK && slot.casting != 1u;
    let lit = facing == LIT && slot.casting != 0u;
    return select(0, 1, back) - select(0, 1, lit);
}

// Reserves `count` indices for this invocation in the slot's range: one atomic per invocation
// on the workgroup's counter, one per workgroup on the slot's. Every invocation of the group
// must call it. Returns the first word to write, or NONE when the group's share would not fit.
fn reserve(slot: Slot, count: u32, local: u32) -> u32 {
    if local == 0u {
        atomicStore(&group_count, 0u);
    }
    workgroupBarrier();
    let offset = atomicAdd(&group_count, count);
    workgroupBarrier();
    if local == 0u {
        group_base = atomicAdd(&output[slot.base + NEEDED], atomicLoad(&group_count));
    }
    let base = workgroupUniformLoad(&group_base);
    let start = base + offset;
    // Overflow is also caught by `finish` from the count needed; this keeps writes in range.
    if start + count > slot.capacity || start + count < start || start < base {
        atomicStore(&output[slot.base + OVERFLOW], 1u);
        return NONE;
    }
    return slot.base + HEADER_WORDS + start;
}

@compute @workgroup_size(64)
fn face_pass(
    @builtin(workgroup_id) group: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
    @builtin(local_invocation_index) local: u32,
) {
    let slot = slots[group.z];
    let caster = casters[slot.caster];
    let i = item(group, groups, local);
    var sign = 0;
    var corners = vec3<u32>(0u);
    if i < caster.face_count {
        let face = faces[caster.face_offset + i];
        let facing = facing_of(slot, caster, face);
        scratch[slot.scratch_base + i] = facing;
        sign = cast_sign(slot, facing);
        corners = face.corners.xyz + vec3(caster.vertex_offset);
    }
    let caps = (slot.flags & CAPS) != 0u && sign != 0;
    let far = caps && (slot.flags & DIRECTIONAL) == 0u;
    let count = select(0u, 3u, caps) + select(0u, 3u, far);
    let at = reserve(slot, count, local);
    if count == 0u || at == NONE {
        return;
    }
    let n = caster.vertex_count;
    let a = corners.x;
    let b = corners.y;
    let c = corners.z;
    // Near cap: the face itself, reversed when swept as a back face; far cap: its far copies,
    // the other way round.
    let back = sign > 0;
    atomicStore(&output[at], a);
    atomicStore(&output[at + 1u], select(b, c, back));
    atomicStore(&output[at + 2u], select(c, b, back));
    if far {
        atomicStore(&output[at + 3u], a + n);
        atomicStore(&output[at + 4u], select(c, b, back) + n);
        atomicStore(&output[at + 5u], select(b, c, back) + n);
    }
}

// The canonical order of positions (volume::build's canonical_less; −0 equals 0 under `<`).
fn canonical_less(p: vec3<f32>, q: vec3<f32>) -> bool {
    if p.x != q.x {
        return p.x < q.x;
    }
    if p.y != q.y {
        return p.y < q.y;
    }
    return p.z < q.z;
}

@compute @workgroup_size(64)
fn edge_pass(
    @builtin(workgroup_id) group: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
    @builtin(local_invocation_index) local: u32,
) {
    let slot = slots[group.z];
    let caster = casters[slot.caster];
    let i = item(group, groups, local);
    var m = 0;
    var v = vec2<u32>(0u);
    if i < caster.edge_count {
        let e = edges[caster.edge_offset + i];
        v = e.xy;
        let first = cast_sign(slot, scratch[slot.scratch_base + e.z]);
        if i < caster.manifold_end {
            // The second face traverses the edge backwards.
            m = first - cast_sign(slot, scratch[slot.scratch_base + e.w]);
        } else if i < caster.inconsistent_end {
            m = first + cast_sign(slot, scratch[slot.scratch_base + e.w]);
        } else {
            m = first;
        }
        scratch[slot.scratch_base + caster.face_count + i] = bitcast<u32>(m);
    }
    let directional = (slot.flags & DIRECTIONAL) != 0u;
    if m != 0 && !directional {
        // Seen from the light, the edge's far copies lie in directions a·w − L and b·w − L; more
        // than 120° apart (cos < −1/2), the CPU would split the edge at its bisector.
        let l = slot.light;
        let da = vertex(caster, v.x) * l.w - l.xyz;
        let db = vertex(caster, v.y) * l.w - l.xyz;
        if dot(da, db) < -0.5 * length(da) * length(db) {
            atomicStore(&output[slot.base + WIDE], 1u);
        }
    }
    let repeats = u32(abs(m));
    let per = select(6u, 3u, directional);
    let count = repeats * per;
    let at = reserve(slot, count, local);
    if count == 0u || at == NONE {
        return;
    }
    let n = caster.vertex_count;
    let a = select(v.y, v.x, m > 0);
    let b = select(v.x, v.y, m > 0);
    let o = caster.vertex_offset;
    var quad = array<u32, 6>(a + o, b + o, a + n + o, 0u, 0u, 0u);
    if !directional {
        // The diagonal joins the canonically smaller endpoint's near copy to the other's far copy.
        if canonical_less(vertex(caster, a), vertex(caster, b)) {
            quad = array<u32, 6>(a + o, b + o, b + n + o, a + o, b + n + o, a + n + o);
        } else {
            quad = array<u32, 6>(a + o, b + o, a + n + o, b + o, b + n + o, a + n + o);
        }
    }
    var w = at;
    for (var r = 0u; r < repeats; r++) {
        for (var k = 0u; k < per; k++) {
            atomicStore(&output[w], quad[k]);
            w++;
        }
    }
}

// One invocation per slot: its indirect draw's arguments from the count, or nothing to draw on
// overflow or wide far edges.
@compute @workgroup_size(1)
fn finish(@builtin(workgroup_id) group: vec3<u32>) {
    let slot = slots[group.z];
    let h = slot.base;
    let needed = atomicLoad(&output[h + NEEDED]);
    let fits = needed <= slot.capacity && atomicLoad(&output[h + OVERFLOW]) == 0u;
    atomicStore(&output[h], select(0u, needed, fits && atomicLoad(&output[h + WIDE]) == 0u));
    atomicStore(&output[h + 1u], 1u);
    atomicStore(&output[h + 2u], h + HEADER_WORDS);
    atomicStore(&output[h + 3u], 0u);
    atomicStore(&output[h + 4u], 0u);
    atomicStore(&output[h + OVERFLOW], select(1u, 0u, fits));
}
