//! Signed curvature (Eq. 1) and its diffusion (Eq. 2).
//!
//! `curv(n) = norm(n) · Δpos(n)` with the positive semidefinite cotangent Laplacian of
//! [`crate::laplacian`], so that with outward normals it equals twice the mean curvature:
//! `2/r` on a sphere, 0 on a plane, positive on crests. Vertices with no area or no normal
//! get 0. Diffusion runs β steps of `curv ← curv − λ Δ̂ curv` with the normalised operator,
//! which lowers the spatial frequency of the curvature without moving the surface.

use glam::Vec3;

use crate::laplacian::CotanLaplacian;
use crate::mesh::TriMesh;

/// Eq. 1 at every vertex: `Δpos` of each vertex projected as it is made, not held (16 MB
/// at 1.35M vertices).
pub fn signed_curvature(mesh: &TriMesh, lap: &CotanLaplacian, normals: &[Vec3]) -> Vec<f32> {
    lap.map_positions(&mesh.positions, |i, d| {
        let c = normals.get(i).map_or(f32::NAN, |n| n.dot(d));
        if c.is_finite() {
            c
        } else {
            0.0
        }
    })
}

/// β steps of Eq. 2.
pub fn diffuse_curvature(
    lap: &CotanLaplacian,
    curvature: &[f32],
    beta: usize,
    lambda: f32,
) -> Vec<f32> {
    lap.diffusion_operator().diffuse(curvature, beta, lambda)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detect::FrameGeometry;
    use crate::synth::{grid_plane, icosphere};

    #[test]
    fn icosphere_curvature_is_two_over_r() {
        for &r in &[0.075f32, 1.0, 20.0] {
            let m = icosphere(r, 4);
            let g = FrameGeometry::build(&m);
            let c = signed_curvature(&m, &g.laplacian, &g.normals);
            let expect = 2.0 / r;
            let worst = c
                .iter()
                .map(|&x| ((x - expect) / expect).abs())
                .fold(0f32, f32::max);
            assert!(worst < 0.02, "r = {r}: worst relative error {worst}");
        }
    }

    #[test]
    fn inverted_sphere_is_negative() {
        let mut m = icosphere(2.0, 3);
        m.flip_winding();
        let g = FrameGeometry::build(&m);
        let c = signed_curvature(&m, &g.laplacian, &g.normals);
        assert!(c.iter().all(|&x| (x + 1.0).abs() < 0.02));
    }

    #[test]
    fn plane_curvature_is_zero_including_border() {
        let m = grid_plane(20, 15, 2.0, 0.4, 11);
        let g = FrameGeometry::build(&m);
        let c = signed_curvature(&m, &g.laplacian, &g.normals);
        assert!(
            c.iter().all(|&x| x.abs() < 1e-3),
            "max {:?}",
            c.iter().cloned().fold(0f32, |a, b| a.max(b.abs()))
        );
    }

    #[test]
    fn diffusion_of_sphere_curvature_keeps_it() {
        let m = icosphere(1.0, 3);
        let g = FrameGeometry::build(&m);
        let c = signed_curvature(&m, &g.laplacian, &g.normals);
        let d = diffuse_curvature(&g.laplacian, &c, 25, 1.0);
        let (lo, hi) = c
            .iter()
            .fold((f32::MAX, f32::MIN), |(a, b), &x| (a.min(x), b.max(x)));
        assert!(d.iter().all(|&x| x >= lo - 1e-5 && x <= hi + 1e-5));
        // Diffusion reduces the spread.
        let spread = |v: &[f32]| {
            let m = v.iter().sum::<f32>() / v.len() as f32;
            v.iter().map(|x| (x - m).powi(2)).sum::<f32>()
        };
        assert!(spread(&d) <= spread(&c));
    }
}
