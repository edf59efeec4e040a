// The editor's 3D view: shaded triangles (headlight Lambert, two-sided) and unlit lines
// (grid, axes) into an offscreen colour + depth target; then a blit of that target into
// egui's pass.

struct Camera {
    view_proj: mat4x4<f32>,
    // Direction towards the eye, for the headlight.
    eye_dir: vec4<f32>,
}

@group(0) @binding(0) var<uniform> camera: Camera;

struct VertexIn {
    @location(0) position: vec3<f32>,
    // Zero for unlit geometry (lines).
    @location(1) normal: vec3<f32>,
    @location(2) color: vec4<f32>,
}

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) normal: vec3<f32>,
    @location(1) color: vec4<f32>,
}

@vertex
fn vs_scene(v: VertexIn) -> VertexOut {
    var out: VertexOut;
    out.clip = camera.view_proj * vec4<f32>(v.position, 1.0);
    out.normal = v.normal;
    out.color = v.color;
    return out;
}

@fragment
fn fs_scene(v: VertexOut) -> @location(0) vec4<f32> {
    let len = length(v.normal);
    if len < 1e-6 {
        return v.color;
    }
    let n = v.normal / len;
    let d = abs(dot(n, normalize(camera.eye_dir.xyz)));
    let shade = 0.25 + 0.75 * d;
    return vec4<f32>(v.color.rgb * shade, v.color.a);
}

// Blit: one triangle covering the viewport, sampling the offscreen target.
@group(0) @binding(0) var blit_texture: texture_2d<f32>;
@group(0) @binding(1) var blit_sampler: sampler;

struct BlitOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) uv: vec2<f32>,
}

@vertex
fn vs_blit(@builtin(vertex_index) i: u32) -> BlitOut {
    let p = vec2<f32>(f32((i << 1u) & 2u), f32(i & 2u));
    var out: BlitOut;
    out.clip = vec4<f32>(p * 2.0 - 1.0, 0.0, 1.0);
    out.uv = vec2<f32>(p.x, 1.0 - p.y);
    return out;
}

@fragment
fn fs_blit(v: BlitOut) -> @location(0) vec4<f32> {
    return textureSample(blit_texture, blit_sampler, v.uv);
}
