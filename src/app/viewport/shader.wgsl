// The viewport's shaders: point splats, shaded block meshes, lines, and the blit of the
// offscreen image into egui's render pass.

struct Uniforms {
    clip_from_world: mat4x4<f32>,
    // xyz: eye position (scene frame)
    eye: vec4<f32>,
    // x, y: viewport size in pixels; z: minimum splat diameter (px); w: splat diameter (m)
    viewport: vec4<f32>,
    // x: focal length (px); y: mesh opacity
    params: vec4<f32>,
};

@group(0) @binding(0) var<uniform> u: Uniforms;

struct PointOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) color: vec4<f32>,
    @location(1) corner: vec2<f32>,
};

@vertex
fn vs_point(@builtin(vertex_index) vi: u32, @location(0) pos: vec3<f32>, @location(1) color: vec4<f32>) -> PointOut {
    var corners = array<vec2<f32>, 6>(
        vec2<f32>(-1.0, -1.0), vec2<f32>(1.0, -1.0), vec2<f32>(1.0, 1.0),
        vec2<f32>(-1.0, -1.0), vec2<f32>(1.0, 1.0), vec2<f32>(-1.0, 1.0));
    let c = corners[vi % 6u];
    var clip = u.clip_from_world * vec4<f32>(pos, 1.0);
    let size_px = max(u.viewport.z, u.viewport.w * u.params.x / max(clip.w, 1e-4));
    clip.x += c.x * size_px / u.viewport.x * clip.w;
    clip.y += c.y * size_px / u.viewport.y * clip.w;
    var out: PointOut;
    out.clip = clip;
    out.color = color;
    out.corner = c;
    return out;
}

@fragment
fn fs_point(in: PointOut) -> @location(0) vec4<f32> {
    let r2 = dot(in.corner, in.corner);
    if (r2 > 1.0) {
        discard;
    }
    // A little darker towards the rim, so that dense splats still read as a surface.
    return vec4<f32>(in.color.rgb * (1.0 - 0.25 * r2), 1.0);
}

struct MeshOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) color: vec4<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) world: vec3<f32>,
};

@vertex
fn vs_mesh(@location(0) pos: vec3<f32>, @location(1) normal: vec3<f32>, @location(2) color: vec4<f32>) -> MeshOut {
    var out: MeshOut;
    out.clip = u.clip_from_world * vec4<f32>(pos, 1.0);
    out.color = color;
    out.normal = normal;
    out.world = pos;
    return out;
}

@fragment
fn fs_mesh(in: MeshOut) -> @location(0) vec4<f32> {
    let n = normalize(in.normal);
    let to_eye = normalize(u.eye.xyz - in.world);
    // A headlight plus a little sky light from above.
    let diffuse = abs(dot(n, to_eye));
    let sky = 0.5 + 0.5 * n.z;
    let shade = 0.25 + 0.6 * diffuse + 0.15 * sky;
    return vec4<f32>(in.color.rgb * shade, in.color.a * u.params.y);
}

struct LineOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) color: vec4<f32>,
};

@vertex
fn vs_line(@location(0) pos: vec3<f32>, @location(1) color: vec4<f32>) -> LineOut {
    var out: LineOut;
    var clip = u.clip_from_world * vec4<f32>(pos, 1.0);
    // Pulled slightly towards the eye so that edges win against their own faces.
    clip.z -= 0.0005 * clip.w;
    out.clip = clip;
    out.color = color;
    return out;
}

@fragment
fn fs_line(in: LineOut) -> @location(0) vec4<f32> {
    return in.color;
}

struct BlitOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) uv: vec2<f32>,
};

@group(0) @binding(0) var blit_texture: texture_2d<f32>;
@group(0) @binding(1) var blit_sampler: sampler;

@vertex
fn vs_blit(@builtin(vertex_index) vi: u32) -> BlitOut {
    // One triangle covering the viewport.
    let x = f32((vi << 1u) & 2u);
    let y = f32(vi & 2u);
    var out: BlitOut;
    out.clip = vec4<f32>(x * 2.0 - 1.0, 1.0 - y * 2.0, 0.0, 1.0);
    out.uv = vec2<f32>(x, y);
    return out;
}

@fragment
fn fs_blit(in: BlitOut) -> @location(0) vec4<f32> {
    return textureSample(blit_texture, blit_sampler, in.uv);
}

fn to_linear(c: vec3<f32>) -> vec3<f32> {
    let lo = c / 12.92;
    let hi = pow((c + 0.055) / 1.055, vec3<f32>(2.4));
    return select(hi, lo, c <= vec3<f32>(0.04045));
}

// For sRGB targets: our image holds display (gamma) values, the target expects linear ones.
@fragment
fn fs_blit_srgb(in: BlitOut) -> @location(0) vec4<f32> {
    let c = textureSample(blit_texture, blit_sampler, in.uv);
    return vec4<f32>(to_linear(c.rgb), c.a);
}

struct FastOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) color: vec4<f32>,
};

// One-pixel points, for frames drawn while the camera moves.
@vertex
fn vs_point_fast(@location(0) pos: vec3<f32>, @location(1) color: vec4<f32>) -> FastOut {
    var out: FastOut;
    out.clip = u.clip_from_world * vec4<f32>(pos, 1.0);
    out.color = color;
    return out;
}

@fragment
fn fs_point_fast(in: FastOut) -> @location(0) vec4<f32> {
    return vec4<f32>(in.color.rgb, 1.0);
}
