//! Whole-mesh measures: area, enclosed volume, area-weighted centroid and vertex normals.
//!
//! Sums run in f64 in triangle order, so they are exact up to rounding and deterministic.
//! The volume is the divergence-theorem sum Σ p0·(p1×p2)/6; it is the enclosed volume only
//! when the surface is closed, and positive for outward winding.

use glam::{DVec3, Vec3};

use super::adjacency::{VertexTriangles, CHUNK};
use super::TriMesh;

/// Twice the area vector of a triangle (its unnormalised normal, by winding).
#[inline]
pub fn triangle_cross(p: [Vec3; 3]) -> Vec3 {
    (p[1] - p[0]).cross(p[2] - p[0])
}

pub fn triangle_area(p: [Vec3; 3]) -> f32 {
    0.5 * triangle_cross(p).length()
}

pub fn surface_area(mesh: &TriMesh) -> f64 {
    (0..mesh.triangles.len())
        .map(|t| triangle_area(mesh.corners(t)) as f64)
        .sum()
}

/// Signed enclosed volume (positive for a closed surface wound outward).
pub fn signed_volume(mesh: &TriMesh) -> f64 {
    signed_volume_of(mesh, 0..mesh.triangles.len())
}

/// Signed volume contribution of the given triangles.
pub fn signed_volume_of(mesh: &TriMesh, triangles: impl IntoIterator<Item = usize>) -> f64 {
    triangles
        .into_iter()
        .map(|t| {
            let [a, b, c] = mesh.corners(t).map(|p| p.as_dvec3());
            a.dot(b.cross(c)) / 6.0
        })
        .sum()
}

/// Area-weighted centroid of the surface (the mean vertex when the area is zero).
pub fn centroid(mesh: &TriMesh) -> DVec3 {
    let mut acc = DVec3::ZERO;
    let mut area = 0.0;
    for t in 0..mesh.triangles.len() {
        let p = mesh.corners(t);
        let a = triangle_area(p) as f64;
        acc += a * (p[0] + p[1] + p[2]).as_dvec3() / 3.0;
        area += a;
    }
    if area > 0.0 {
        acc / area
    } else {
        mesh.positions.iter().map(|p| p.as_dvec3()).sum::<DVec3>()
            / mesh.positions.len().max(1) as f64
    }
}

/// Area-weighted vertex normals (unit length; zero for isolated vertices or when every
/// incident triangle is degenerate).
pub fn vertex_normals(mesh: &TriMesh, vt: &VertexTriangles) -> Vec<Vec3> {
    let n = mesh.positions.len();
    let mut out = vec![Vec3::ZERO; n];
    super::adjacency::for_chunks_mut(&mut out, |c, chunk| {
        for (k, normal) in chunk.iter_mut().enumerate() {
            let v = c * CHUNK + k;
            let mut s = Vec3::ZERO;
            for &t in vt.of(v) {
                s += triangle_cross(mesh.corners(t as usize));
            }
            *normal = s.normalize_or_zero();
        }
    });
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cube() -> TriMesh {
        let p = (0..8)
            .map(|i| Vec3::new((i & 1) as f32, ((i >> 1) & 1) as f32, ((i >> 2) & 1) as f32))
            .collect();
        let q = [
            [0, 2, 3, 1],
            [4, 5, 7, 6],
            [0, 1, 5, 4],
            [2, 6, 7, 3],
            [0, 4, 6, 2],
            [1, 3, 7, 5],
        ];
        let triangles = q
            .iter()
            .flat_map(|f| [[f[0], f[1], f[2]], [f[0], f[2], f[3]]])
            .collect();
        TriMesh {
            positions: p,
            triangles,
        }
    }

    #[test]
    fn unit_cube_measures() {
        let m = cube();
        assert!((surface_area(&m) - 6.0).abs() < 1e-12);
        assert!((signed_volume(&m) - 1.0).abs() < 1e-12);
        assert!((centroid(&m) - DVec3::splat(0.5)).length() < 1e-12);
        let mut f = m.clone();
        f.flip_winding();
        assert!((signed_volume(&f) + 1.0).abs() < 1e-12);
    }

    #[test]
    fn volume_is_translation_invariant_for_closed_surfaces() {
        let mut m = cube();
        for p in &mut m.positions {
            *p += Vec3::new(10.0, -3.0, 2.0);
        }
        assert!((signed_volume(&m) - 1.0).abs() < 1e-5);
    }

    #[test]
    fn cube_corner_normals_point_outward() {
        let m = cube();
        let vt = VertexTriangles::build(&m);
        let n = vertex_normals(&m, &vt);
        for (p, n) in m.positions.iter().zip(&n) {
            assert!(n.dot(*p - Vec3::splat(0.5)) > 0.0);
        }
    }
}
