// One step of Eq. 2 with the normalised, clamped operator of stf_core::laplacian:
// out_i = f_i + λ (Σ_j ŵ_ij f_j − f_i); rows with no neighbour are copied.
// The host ping-pongs two buffers for β steps.

struct Params {
    vertex_count: u32,
    lambda: f32,
    gamma: f32,
    mode: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> offsets: array<u32>;
@group(0) @binding(2) var<storage, read> neighbors: array<u32>;
@group(0) @binding(3) var<storage, read> diffusion_weights: array<f32>;
@group(0) @binding(4) var<storage, read> current: array<f32>;
@group(0) @binding(5) var<storage, read_write> next: array<f32>;

@compute @workgroup_size(256)
fn main(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let i = (wid.y * groups.x + wid.x) * 256u + lid;
    if i >= params.vertex_count {
        return;
    }
    let s = offsets[i];
    let e = offsets[i + 1u];
    let fi = current[i];
    if s == e {
        next[i] = fi;
        return;
    }
    var avg = 0.0;
    for (var k = s; k < e; k++) {
        avg += diffusion_weights[k] * current[neighbors[k]];
    }
    next[i] = fi + params.lambda * (avg - fi);
}
