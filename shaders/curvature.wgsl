// Eq. 1 of §4.1: curv_i = n_i · Δpos_i with the cotangent Laplacian in CSR form,
// Δpos_i = (1 / A_i) Σ_j w_ij (p_i − p_j). Mirrors stf_core::detect::signed_curvature:
// a vertex with no (or a non-finite) area gets 0, and so does a non-finite result.

struct Params {
    vertex_count: u32,
    lambda: f32,
    gamma: f32,
    // 0: curv > γ (signed), 1: |curv| > γ (magnitude).
    mode: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> offsets: array<u32>;
@group(0) @binding(2) var<storage, read> neighbors: array<u32>;
@group(0) @binding(3) var<storage, read> weights: array<f32>;
// xyz triples, packed (no vec3 padding).
@group(0) @binding(4) var<storage, read> positions: array<f32>;
@group(0) @binding(5) var<storage, read> normals: array<f32>;
@group(0) @binding(6) var<storage, read> areas: array<f32>;
@group(0) @binding(7) var<storage, read_write> curvature: array<f32>;

// WGSL lets implementations assume finite floats, so test the exponent bits instead.
fn is_finite(x: f32) -> bool {
    return (bitcast<u32>(x) & 0x7f800000u) != 0x7f800000u;
}

fn position(i: u32) -> vec3<f32> {
    return vec3<f32>(positions[3u * i], positions[3u * i + 1u], positions[3u * i + 2u]);
}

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
    let a = areas[i];
    if !(a > 0.0) || !is_finite(a) {
        curvature[i] = 0.0;
        return;
    }
    let pi = position(i);
    var s = vec3<f32>(0.0);
    for (var k = offsets[i]; k < offsets[i + 1u]; k++) {
        s += weights[k] * (pi - position(neighbors[k]));
    }
    let n = vec3<f32>(normals[3u * i], normals[3u * i + 1u], normals[3u * i + 2u]);
    let c = dot(n, s / a);
    curvature[i] = select(0.0, c, is_finite(c));
}
