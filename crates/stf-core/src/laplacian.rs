//! Cotangent Laplace–Beltrami operator and the normalised diffusion operator built from it.
//!
//! Conventions (DESIGN point 1). The operator is the positive semidefinite one of geometry
//! processing,
//!
//! ```text
//! Δf_i = 1/A_i · Σ_j w_ij (f_i − f_j),   w_ij = (cot α_ij + cot β_ij) / 2,
//! ```
//!
//! with A_i the mixed Voronoi area of Meyer et al. 2003 (obtuse triangles split by halves and
//! quarters). With outward normals, `n·Δpos` (the paper's Eq. 1) is then `+2H`: `2/r` on a
//! sphere of radius r, 0 on a plane, positive on crests and negative in troughs. That sign is
//! also the one for which Eq. 2, `f − λΔf`, smooths rather than sharpens.
//!
//! For diffusion the weights are clamped at zero and divided by their row sum,
//! `Δ̂f_i = Σ_j ŵ_ij (f_i − f_j)` with `ŵ_ij = max(w_ij, 0) / Σ_k max(w_ik, 0)` (uniform
//! weights when that sum is zero). One step of Eq. 2 is then the convex combination
//! `(1 − λ) f_i + λ Σ_j ŵ_ij f_j`, which never leaves the range of the input for
//! λ ∈ [0, 1]; λ = 1 is a neighbourhood average.
//!
//! Boundary and degenerate rules: a triangle whose corner angle cannot be measured (zero or
//! non-finite cross product) contributes no weight and no area, so zero-area slivers give
//! finite values; a vertex with zero area gets Δ = 0; rows with no neighbour (isolated
//! vertices) are left unchanged by diffusion. Boundary vertices use the same one-sided sum.
//! Non-manifold edges sum the cotangents of all their faces.
//!
//! Reference: M. Meyer, M. Desbrun, P. Schröder, A. Barr, "Discrete differential-geometry
//! operators for triangulated 2-manifolds", 2003; Botsch et al., "Polygon Mesh Processing".

use glam::{DVec3, Vec3};
use rayon::prelude::*;

use crate::mesh::adjacency::{VertexAdjacency, VertexTriangles, CHUNK};
use crate::mesh::TriMesh;

/// The cotangent Laplacian of one mesh: weights aligned with `adjacency.neighbors`.
#[derive(Debug, Clone)]
pub struct CotanLaplacian {
    pub adjacency: VertexAdjacency,
    /// `w_ij`, unclamped, one per entry of `adjacency.neighbors`.
    pub weights: Vec<f32>,
    /// Mixed Voronoi area of each vertex.
    pub areas: Vec<f32>,
}

/// Cotangent of the angle between `u` and `v`, or `None` when it cannot be measured.
#[inline]
fn cot(u: DVec3, v: DVec3) -> Option<f64> {
    let c = u.cross(v).length();
    let d = u.dot(v);
    let scale = u.length_squared() * v.length_squared();
    if !(c * c > 1e-24 * scale) || !c.is_finite() || !d.is_finite() {
        return None;
    }
    Some(d / c)
}

impl CotanLaplacian {
    pub fn build(mesh: &TriMesh, vt: &VertexTriangles, adjacency: VertexAdjacency) -> Self {
        let n = mesh.positions.len();
        let mut weights = vec![0f32; adjacency.neighbors.len()];
        let mut areas = vec![0f32; n];
        // Split the weight array at row boundaries of each chunk of vertices.
        let mut w_chunks: Vec<&mut [f32]> = Vec::with_capacity(n.div_ceil(CHUNK));
        let mut rest: &mut [f32] = &mut weights;
        for c in 0..n.div_ceil(CHUNK) {
            let lo = adjacency.offsets[c * CHUNK] as usize;
            let hi = adjacency.offsets[((c + 1) * CHUNK).min(n)] as usize;
            let (head, tail) = rest.split_at_mut(hi - lo);
            w_chunks.push(head);
            rest = tail;
        }
        w_chunks
            .into_par_iter()
            .zip(areas.par_chunks_mut(CHUNK))
            .enumerate()
            .for_each(|(c, (w_chunk, a_chunk))| {
                let base = adjacency.offsets[c * CHUNK] as usize;
                let mut row_w: Vec<f64> = Vec::with_capacity(32);
                for (k, area_out) in a_chunk.iter_mut().enumerate() {
                    let v = c * CHUNK + k;
                    let row = adjacency.of(v);
                    row_w.clear();
                    row_w.resize(row.len(), 0.0);
                    let mut area = 0.0f64;
                    let pv = mesh.positions[v].as_dvec3();
                    for &t in vt.of(v) {
                        let tri = mesh.triangles[t as usize];
                        let i = tri.iter().position(|&x| x as usize == v).unwrap_or(0);
                        let a = tri[(i + 1) % 3];
                        let b = tri[(i + 2) % 3];
                        let pa = mesh.positions[a as usize].as_dvec3();
                        let pb = mesh.positions[b as usize].as_dvec3();
                        let (Some(cot_a), Some(cot_b), Some(cot_v)) = (
                            cot(pv - pa, pb - pa),
                            cot(pv - pb, pa - pb),
                            cot(pa - pv, pb - pv),
                        ) else {
                            continue;
                        };
                        // cot at a is opposite the edge v–b, cot at b opposite v–a.
                        if let Ok(j) = row.binary_search(&b) {
                            row_w[j] += 0.5 * cot_a;
                        }
                        if let Ok(j) = row.binary_search(&a) {
                            row_w[j] += 0.5 * cot_b;
                        }
                        let tri_area = 0.5 * (pa - pv).cross(pb - pv).length();
                        area += if cot_v < 0.0 {
                            tri_area / 2.0
                        } else if cot_a < 0.0 || cot_b < 0.0 {
                            tri_area / 4.0
                        } else {
                            ((pa - pv).length_squared() * cot_b
                                + (pb - pv).length_squared() * cot_a)
                                / 8.0
                        };
                    }
                    *area_out = area as f32;
                    let r = adjacency.range(v);
                    for (dst, &w) in w_chunk[r.start - base..r.end - base].iter_mut().zip(&row_w) {
                        *dst = w as f32;
                    }
                }
            });
        Self {
            adjacency,
            weights,
            areas,
        }
    }

    pub fn from_mesh(mesh: &TriMesh) -> Self {
        let vt = VertexTriangles::build(mesh);
        let adj = VertexAdjacency::build(mesh, &vt);
        Self::build(mesh, &vt, adj)
    }

    /// `Δpos` at every vertex (the mean-curvature normal, `2H n` for outward `n`).
    pub fn apply_positions(&self, positions: &[Vec3]) -> Vec<Vec3> {
        let mut out = vec![Vec3::ZERO; positions.len()];
        out.par_chunks_mut(CHUNK)
            .enumerate()
            .for_each(|(c, chunk)| {
                for (k, o) in chunk.iter_mut().enumerate() {
                    let i = c * CHUNK + k;
                    *o = self.row_apply(i, |j| positions[j].as_dvec3()).as_vec3();
                }
            });
        out
    }

    /// `Δf` at every vertex for a scalar field.
    pub fn apply(&self, f: &[f32]) -> Vec<f32> {
        let mut out = vec![0f32; f.len()];
        out.par_chunks_mut(CHUNK)
            .enumerate()
            .for_each(|(c, chunk)| {
                for (k, o) in chunk.iter_mut().enumerate() {
                    let i = c * CHUNK + k;
                    *o = self.row_apply(i, |j| DVec3::splat(f[j] as f64)).x as f32;
                }
            });
        out
    }

    #[inline]
    fn row_apply(&self, i: usize, value: impl Fn(usize) -> DVec3) -> DVec3 {
        let a = self.areas[i] as f64;
        if !(a > 0.0) {
            return DVec3::ZERO;
        }
        let fi = value(i);
        let r = self.adjacency.range(i);
        let mut s = DVec3::ZERO;
        for (&j, &w) in self.adjacency.neighbors[r.clone()]
            .iter()
            .zip(&self.weights[r])
        {
            s += w as f64 * (fi - value(j as usize));
        }
        s / a
    }

    /// The normalised, clamped operator used for diffusion (see the module docs).
    pub fn diffusion_operator(&self) -> DiffusionOperator<'_> {
        let n = self.adjacency.vertex_count();
        let mut w = self.weights.clone();
        for i in 0..n {
            let r = self.adjacency.range(i);
            let row = &mut w[r];
            let sum: f64 = row.iter().map(|&x| x.max(0.0) as f64).sum();
            if sum > 0.0 && sum.is_finite() {
                for x in row.iter_mut() {
                    *x = (x.max(0.0) as f64 / sum) as f32;
                }
            } else if !row.is_empty() {
                let u = 1.0 / row.len() as f32;
                row.iter_mut().for_each(|x| *x = u);
            }
        }
        DiffusionOperator {
            adjacency: &self.adjacency,
            weights: w,
        }
    }
}

/// Row-stochastic averaging operator: `avg_i(f) = Σ_j ŵ_ij f_j`.
#[derive(Debug, Clone)]
pub struct DiffusionOperator<'a> {
    pub adjacency: &'a VertexAdjacency,
    /// `ŵ_ij`, aligned with `adjacency.neighbors`; every non-empty row sums to 1.
    pub weights: Vec<f32>,
}

impl DiffusionOperator<'_> {
    /// One step of Eq. 2: `out_i = f_i − λ Δ̂f_i = (1 − λ) f_i + λ avg_i(f)`.
    pub fn step(&self, f: &[f32], lambda: f32, out: &mut [f32]) {
        let adj = self.adjacency;
        out.par_chunks_mut(CHUNK)
            .enumerate()
            .for_each(|(c, chunk)| {
                for (k, o) in chunk.iter_mut().enumerate() {
                    let i = c * CHUNK + k;
                    let r = adj.range(i);
                    if r.is_empty() {
                        *o = f[i];
                        continue;
                    }
                    let mut avg = 0f32;
                    for (&j, &w) in adj.neighbors[r.clone()].iter().zip(&self.weights[r]) {
                        avg += w * f[j as usize];
                    }
                    *o = f[i] + lambda * (avg - f[i]);
                }
            });
    }

    /// β steps of Eq. 2, ping-ponging two buffers.
    pub fn diffuse(&self, f: &[f32], beta: usize, lambda: f32) -> Vec<f32> {
        let mut a = f.to_vec();
        let mut b = vec![0f32; f.len()];
        for _ in 0..beta {
            self.step(&a, lambda, &mut b);
            std::mem::swap(&mut a, &mut b);
        }
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::{grid_plane, icosphere};

    #[test]
    fn linear_precision_on_an_irregular_flat_grid() {
        // Jittered grid: the cotangent Laplacian of a linear function vanishes at interior
        // vertices, whatever the triangle shapes.
        let m = grid_plane(24, 24, 1.0, 0.35, 7);
        let lap = CotanLaplacian::from_mesh(&m);
        let f: Vec<f32> = m
            .positions
            .iter()
            .map(|p| 3.0 * p.x - 2.0 * p.y + 0.5)
            .collect();
        let lf = lap.apply(&f);
        let lp = lap.apply_positions(&m.positions);
        let boundary = crate::synth::grid_boundary(24, 24);
        let mut checked = 0;
        for i in 0..m.positions.len() {
            if boundary[i] {
                continue;
            }
            assert!(lf[i].abs() < 2e-3, "vertex {i}: Δf = {}", lf[i]);
            assert!(lp[i].length() < 2e-3, "vertex {i}: Δp = {}", lp[i]);
            checked += 1;
        }
        assert!(checked > 400);
    }

    #[test]
    fn areas_sum_to_the_surface_area() {
        let m = icosphere(0.5, 3);
        let lap = CotanLaplacian::from_mesh(&m);
        let total: f64 = lap.areas.iter().map(|&a| a as f64).sum();
        let exact = crate::mesh::measures::surface_area(&m);
        assert!((total - exact).abs() < 1e-4 * exact);
    }

    #[test]
    fn diffusion_is_a_convex_average_and_preserves_constants() {
        let m = grid_plane(10, 10, 1.0, 0.3, 3);
        let lap = CotanLaplacian::from_mesh(&m);
        let d = lap.diffusion_operator();
        for i in 0..m.positions.len() {
            let s: f32 = d.weights[lap.adjacency.range(i)].iter().sum();
            assert!((s - 1.0).abs() < 1e-5);
            assert!(d.weights[lap.adjacency.range(i)].iter().all(|&w| w >= 0.0));
        }
        let c = vec![4.25f32; m.positions.len()];
        let out = d.diffuse(&c, 20, 1.0);
        assert!(out.iter().all(|&x| (x - 4.25).abs() < 1e-5));
        // A spike never overshoots its range.
        let mut spike = vec![0f32; m.positions.len()];
        spike[55] = 1.0;
        let out = d.diffuse(&spike, 50, 1.0);
        assert!(out.iter().all(|&x| (0.0..=1.0).contains(&x)));
    }

    #[test]
    fn degenerate_triangles_give_finite_values() {
        let mut m = grid_plane(6, 6, 1.0, 0.0, 0);
        // Collapse one vertex onto its neighbour and add a zero-area sliver.
        m.positions[8] = m.positions[9];
        let n = m.positions.len() as u32;
        m.positions.push(m.positions[3]);
        m.triangles.push([3, 4, n]);
        let lap = CotanLaplacian::from_mesh(&m);
        assert!(lap.weights.iter().all(|w| w.is_finite()));
        assert!(lap.areas.iter().all(|a| a.is_finite() && *a >= 0.0));
        let lp = lap.apply_positions(&m.positions);
        assert!(lp.iter().all(|p| p.is_finite()));
    }
}
