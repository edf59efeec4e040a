// The stamp raster of §5.1: triangles of S' in the stamp frame, drawn orthographically
// down the normal into two float targets, the greatest depth winning (depth test
// Greater, cleared to 0). Mirrors stf_core::clip::raster::rasterize, whose grid maps
// texel row 0 to extent_min.y.
//
// Targets: 0 = (d.u, d.v, d.n, n.u), 1 = (n.v, n.n, height, coverage = 1).

struct Frame {
    extent_min: vec2<f32>,
    extent_size: vec2<f32>,
    depth_min: f32,
    depth_scale: f32,
    _pad: vec2<f32>,
}

@group(0) @binding(0) var<uniform> frame: Frame;

struct VertexIn {
    @location(0) point: vec2<f32>,
    @location(1) depth: f32,
    @location(2) attr_a: vec4<f32>,
    @location(3) attr_b: vec3<f32>,
}

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) @interpolate(linear) attr_a: vec4<f32>,
    @location(1) @interpolate(linear) attr_b: vec3<f32>,
}

@vertex
fn vs_main(v: VertexIn) -> VertexOut {
    let t = (v.point - frame.extent_min) / frame.extent_size;
    // Row 0 of the grid is the top row of the framebuffer.
    let ndc = vec2<f32>(2.0 * t.x - 1.0, 1.0 - 2.0 * t.y);
    // Depth into [0.25, 0.75] so that every fragment passes Greater against the clear 0.
    let z = 0.25 + 0.5 * clamp((v.depth - frame.depth_min) * frame.depth_scale, 0.0, 1.0);
    var out: VertexOut;
    out.clip = vec4<f32>(ndc, z, 1.0);
    out.attr_a = v.attr_a;
    out.attr_b = v.attr_b;
    return out;
}

struct FragmentOut {
    @location(0) a: vec4<f32>,
    @location(1) b: vec4<f32>,
}

@fragment
fn fs_main(v: VertexOut) -> FragmentOut {
    var out: FragmentOut;
    out.a = v.attr_a;
    out.b = vec4<f32>(v.attr_b, 1.0);
    return out;
}
