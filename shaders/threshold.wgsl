// Eq. 3: the selection mask, one bit per vertex, 32 vertices per word (so the readback is
// 32 times smaller than the curvature). Mirrors stf_core::detect::threshold.

struct Params {
    vertex_count: u32,
    lambda: f32,
    gamma: f32,
    mode: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> curvature: array<f32>;
@group(0) @binding(2) var<storage, read_write> mask: array<u32>;

@compute @workgroup_size(256)
fn main(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let w = (wid.y * groups.x + wid.x) * 256u + lid;
    let first = w * 32u;
    if first >= params.vertex_count {
        return;
    }
    let last = min(first + 32u, params.vertex_count);
    var bits = 0u;
    for (var i = first; i < last; i++) {
        let c = curvature[i];
        let v = select(c, abs(c), params.mode == 1u);
        if v > params.gamma {
            bits |= 1u << (i - first);
        }
    }
    mask[w] = bits;
}
