// mesh.wgsl — studio-lit triangle meshes for mien-render (crates/mien-render).
//
// Conventions: world units are millimetres, right-handed, +y up. Matrices are
// column-major and act on column vectors; clip_from_world = clip_from_view *
// view_from_world, wgpu NDC depth 0..1. Lighting happens in view space (camera looks down
// -z), where the light directions are given. All colours are linear until the final
// optional sRGB encode (for non-sRGB targets).
//
// Vertices are pulled from storage buffers. Two vertex entry points:
// - vs_main, for the wireframe: the draw is non-indexed with 3 vertices per triangle,
//   vertex_index / 3 is the triangle and vertex_index % 3 its corner. This gives every
//   corner a one-hot barycentric coordinate for the anti-aliased wireframe while the
//   per-vertex data stays shared (update_positions rewrites n vertices, not 3m corners).
// - vs_indexed, for everything else: an indexed draw over the same index buffer, so
//   vertex_index is the mesh vertex itself and the rasterizer can reuse shaded vertices
//   shared by neighbouring triangles (about 6 triangles per vertex on a face mesh); the
//   barycentric output is constant and unused.
//
// Keep Frame / Slot in sync with crates/mien-render/src/uniforms.rs and viridis() with
// crates/mien-render/src/colormap.rs.

struct Light {
    dir_intensity: vec4<f32>,   // xyz: view-space direction toward the light, w: intensity
    color_specular: vec4<f32>,  // rgb: linear colour, a: specular strength
}

struct Frame {
    clip_from_world: mat4x4<f32>,
    view_from_world: mat4x4<f32>,  // rigid, so its 3x3 part also transforms normals
    lights: array<Light, 3>,       // key, fill, rim
    wire: vec4<f32>,               // rgb: wire colour, a: width in pixels
    params: vec4<f32>,             // x: ambient, y: encode sRGB (0/1), z: back-face brightness, w: normal-map strength
    bg_top: vec4<f32>,             // background gradient, linear RGBA, top of the target
    bg_bottom: vec4<f32>,          // ... and bottom
}

struct Slot {
    color: vec4<f32>,         // rgb: albedo, a: opacity
    scalar_range: vec4<f32>,  // t = (s - x) * y + z
    flags: vec4<u32>,         // x: FLAG_* bits
}

const FLAG_HAS_UV: u32 = 1u;
const FLAG_HAS_TANGENT: u32 = 2u;
const FLAG_SCALARS: u32 = 4u;
const FLAG_NORMAL_MAP: u32 = 8u;
const FLAG_WIREFRAME: u32 = 16u;

const SHININESS: f32 = 48.0;

@group(0) @binding(0) var<uniform> frame: Frame;

@group(1) @binding(0) var<uniform> slot: Slot;
@group(1) @binding(1) var<storage, read> indices: array<u32>;
@group(1) @binding(2) var<storage, read> positions: array<f32>;  // packed xyz
@group(1) @binding(3) var<storage, read> normals: array<f32>;    // packed xyz
@group(1) @binding(4) var<storage, read> uvs: array<vec2<f32>>;
@group(1) @binding(5) var<storage, read> tangents: array<vec4<f32>>;
@group(1) @binding(6) var<storage, read> scalars: array<f32>;

@group(2) @binding(0) var normal_map: texture_2d<f32>;
@group(2) @binding(1) var normal_sampler: sampler;

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) view_pos: vec3<f32>,
    @location(1) view_normal: vec3<f32>,
    @location(2) view_tangent: vec4<f32>,
    @location(3) uv: vec2<f32>,
    @location(4) scalar: f32,
    @location(5) bary: vec3<f32>,
}

fn load_vec3(data_is_normals: bool, v: u32) -> vec3<f32> {
    let i = 3u * v;
    if data_is_normals {
        return vec3<f32>(normals[i], normals[i + 1u], normals[i + 2u]);
    }
    return vec3<f32>(positions[i], positions[i + 1u], positions[i + 2u]);
}

fn shade_vertex(v: u32, bary: vec3<f32>) -> VsOut {
    let world_pos = load_vec3(false, v);
    let world_normal = load_vec3(true, v);
    let bits = slot.flags.x;

    var out: VsOut;
    out.clip = frame.clip_from_world * vec4<f32>(world_pos, 1.0);
    out.view_pos = (frame.view_from_world * vec4<f32>(world_pos, 1.0)).xyz;
    out.view_normal = (frame.view_from_world * vec4<f32>(world_normal, 0.0)).xyz;
    out.view_tangent = vec4<f32>(0.0, 0.0, 0.0, 1.0);
    if (bits & FLAG_HAS_TANGENT) != 0u {
        let t = tangents[v];
        out.view_tangent = vec4<f32>((frame.view_from_world * vec4<f32>(t.xyz, 0.0)).xyz, t.w);
    }
    out.uv = vec2<f32>(0.0);
    if (bits & FLAG_HAS_UV) != 0u {
        out.uv = uvs[v];
    }
    out.scalar = 0.0;
    if (bits & FLAG_SCALARS) != 0u {
        out.scalar = scalars[v];
    }
    out.bary = bary;
    return out;
}

@vertex
fn vs_main(@builtin(vertex_index) vertex_index: u32) -> VsOut {
    let corner = vertex_index % 3u;
    let bary = vec3<f32>(f32(corner == 0u), f32(corner == 1u), f32(corner == 2u));
    return shade_vertex(indices[vertex_index], bary);
}

@vertex
fn vs_indexed(@builtin(vertex_index) vertex_index: u32) -> VsOut {
    return shade_vertex(vertex_index, vec3<f32>(1.0));
}

// Lean stage for the common case, no normal map and no wireframe: only the varyings the
// lighting and the heatmap need, which on a software rasterizer cuts the per-triangle
// setup (every varying is interpolated per triangle) and the per-fragment work.
struct LeanOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) view_pos: vec3<f32>,
    @location(1) view_normal: vec3<f32>,
    @location(2) scalar: f32,
}

// Indexed draw: vertex_index is the mesh vertex.
@vertex
fn vs_lean(@builtin(vertex_index) v: u32) -> LeanOut {
    let world_pos = load_vec3(false, v);
    var out: LeanOut;
    out.clip = frame.clip_from_world * vec4<f32>(world_pos, 1.0);
    out.view_pos = (frame.view_from_world * vec4<f32>(world_pos, 1.0)).xyz;
    out.view_normal = (frame.view_from_world * vec4<f32>(load_vec3(true, v), 0.0)).xyz;
    out.scalar = 0.0;
    if (slot.flags.x & FLAG_SCALARS) != 0u {
        out.scalar = scalars[v];
    }
    return out;
}

@fragment
fn fs_lean(in: LeanOut, @builtin(front_facing) front: bool) -> @location(0) vec4<f32> {
    let rgb = shade_surface(normalize(in.view_normal), in.view_pos, in.scalar, front);
    return finish(rgb, slot.color.a);
}

// Background gradient: one triangle covering the whole target, drawn first (no depth
// test or write), interpolating bg_bottom (NDC y = -1) to bg_top (NDC y = +1).
struct BackgroundOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) color: vec4<f32>,
}

@vertex
fn vs_background(@builtin(vertex_index) i: u32) -> BackgroundOut {
    // (-1, -1), (3, -1), (-1, 3): covers the NDC square.
    let x = f32((i << 1u) & 2u) * 2.0 - 1.0;
    let y = f32(i & 2u) * 2.0 - 1.0;
    var out: BackgroundOut;
    out.clip = vec4<f32>(x, y, 1.0, 1.0);
    out.color = mix(frame.bg_bottom, frame.bg_top, (y + 1.0) * 0.5);
    return out;
}

@fragment
fn fs_background(in: BackgroundOut) -> @location(0) vec4<f32> {
    return finish(in.color.rgb, in.color.a);
}

// Degree-6 polynomial fit of viridis (Matt Zucker, CC0); returns sRGB-encoded colour.
fn viridis(t_in: f32) -> vec3<f32> {
    let t = clamp(t_in, 0.0, 1.0);
    let c0 = vec3<f32>(0.27772733, 0.0054073445, 0.3340998);
    let c1 = vec3<f32>(0.10509304, 1.4046135, 1.3845901);
    let c2 = vec3<f32>(-0.33086183, 0.21484756, 0.09509516);
    let c3 = vec3<f32>(-4.6342306, -5.799101, -19.332441);
    let c4 = vec3<f32>(6.22827, 14.179933, 56.69055);
    let c5 = vec3<f32>(4.776385, -13.745145, -65.35303);
    let c6 = vec3<f32>(-5.435456, 4.6458526, 26.312435);
    return clamp(c0 + t * (c1 + t * (c2 + t * (c3 + t * (c4 + t * (c5 + t * c6))))), vec3<f32>(0.0), vec3<f32>(1.0));
}

fn srgb_to_linear(c: vec3<f32>) -> vec3<f32> {
    let lo = c / 12.92;
    let hi = pow((c + 0.055) / 1.055, vec3<f32>(2.4));
    return select(hi, lo, c <= vec3<f32>(0.04045));
}

fn linear_to_srgb(c_in: vec3<f32>) -> vec3<f32> {
    let c = clamp(c_in, vec3<f32>(0.0), vec3<f32>(1.0));
    let lo = c * 12.92;
    let hi = 1.055 * pow(c, vec3<f32>(1.0 / 2.4)) - 0.055;
    return select(hi, lo, c <= vec3<f32>(0.0031308));
}

// Blinn-Phong with the three view-space lights; n and v unit, v toward the eye.
fn studio_light(n: vec3<f32>, v: vec3<f32>, albedo: vec3<f32>) -> vec3<f32> {
    var c = albedo * frame.params.x;
    for (var i = 0u; i < 3u; i = i + 1u) {
        let light = frame.lights[i];
        let l = light.dir_intensity.xyz;
        let ndl = max(dot(n, l), 0.0);
        let h = normalize(l + v);
        let spec = light.color_specular.a * pow(max(dot(n, h), 0.0), SHININESS) * step(0.0001, ndl);
        c = c + light.color_specular.rgb * light.dir_intensity.w * (albedo * ndl + vec3<f32>(spec));
    }
    return c;
}

fn finish(rgb: vec3<f32>, alpha: f32) -> vec4<f32> {
    var out = max(rgb, vec3<f32>(0.0));
    if frame.params.y > 0.5 {
        out = linear_to_srgb(out);
    }
    return vec4<f32>(out, alpha);
}

// The lit colour (linear) of a surface point: view-space normal n (unit, facing the
// front side), view-space position, per-vertex scalar (heatmap when FLAG_SCALARS).
fn shade_surface(n_front: vec3<f32>, view_pos: vec3<f32>, scalar: f32, front: bool) -> vec3<f32> {
    // Two-sided: shade back faces (open scans seen from behind) with the flipped normal,
    // darker but never black.
    var n = n_front;
    var side = 1.0;
    if !front {
        n = -n;
        side = frame.params.z;
    }
    let v = normalize(-view_pos);

    var rgb: vec3<f32>;
    if (slot.flags.x & FLAG_SCALARS) != 0u {
        // Heatmap: keep the colour map readable, only mild shading from the key light.
        var albedo = vec3<f32>(0.25);
        if scalar == scalar {  // NaN scalars stay grey
            albedo = srgb_to_linear(viridis((scalar - slot.scalar_range.x) * slot.scalar_range.y + slot.scalar_range.z));
        }
        let key = max(dot(n, frame.lights[0].dir_intensity.xyz), 0.0);
        rgb = albedo * (0.6 + 0.4 * key);
    } else {
        rgb = studio_light(n, v, slot.color.rgb);
    }
    return rgb * side;
}

// Full-featured fragment stage: normal map and wireframe (with vs_main or vs_indexed).
@fragment
fn fs_main(in: VsOut, @builtin(front_facing) front: bool) -> @location(0) vec4<f32> {
    // Derivatives and implicit-LOD sampling must stay in uniform control flow.
    let bary_width = fwidth(in.bary);
    let map_texel = textureSample(normal_map, normal_sampler, vec2<f32>(in.uv.x, 1.0 - in.uv.y)).xyz;
    let bits = slot.flags.x;

    // Geometric-side normal, then the normal map in the tangent frame of that normal.
    var n = normalize(in.view_normal);
    if (bits & FLAG_NORMAL_MAP) != 0u {
        let t_raw = in.view_tangent.xyz - n * dot(n, in.view_tangent.xyz);
        if dot(t_raw, t_raw) > 1e-12 {
            let t = normalize(t_raw);
            let b = in.view_tangent.w * cross(n, t);
            // Strength scales the tangent-space slope (xy) before normalising: 0 is flat,
            // 1 the map as authored, above 1 exaggerated.
            let m = map_texel * 2.0 - 1.0;
            let xy = m.xy * frame.params.w;
            n = normalize(t * xy.x + b * xy.y + n * max(m.z, 1e-4));
        }
    }
    var rgb = shade_surface(n, in.view_pos, in.scalar, front);

    if (bits & FLAG_WIREFRAME) != 0u {
        // Distance to the nearest edge in pixels; coverage of a line of width w.
        let d = in.bary / max(bary_width, vec3<f32>(1e-6));
        let edge = min(min(d.x, d.y), d.z);
        let coverage = clamp(0.5 * frame.wire.a + 0.5 - edge, 0.0, 1.0);
        rgb = mix(rgb, frame.wire.rgb, coverage);
    }
    return finish(rgb, slot.color.a);
}
