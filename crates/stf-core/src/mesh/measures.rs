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

/// Area of the triangle with corners `p` (half the length of [`triangle_cross`]); 0 for a
/// degenerate triangle.
pub fn triangle_area(p: [Vec3; 3]) -> f32 {
    0.5 * triangle_cross(p).length()
}

/// Total area of the surface: the sum of [`triangle_area`] over all triangles, in f64 and
/// triangle order (squared length units of the input; 0 for a mesh without triangles).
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

/// The point of triangle `t` closest to `p` (Ericson, "Real-Time Collision Detection",
/// 5.1.5); degenerate triangles give a point on their edges.
pub fn closest_point_on_triangle(p: Vec3, t: [Vec3; 3]) -> Vec3 {
    let [a, b, c] = t;
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = va + vb + vc;
    if denom.abs() < f32::MIN_POSITIVE {
        return a;
    }
    let (v, w) = (vb / denom, vc / denom);
    a + ab * v + ac * w
}

/// Where the line `origin + s·d` (`d` of unit length) crosses triangle `t`
/// (Möller–Trumbore): the signed distance `s`, or `None` where the line is parallel to
/// within `min_det` or passes outside the triangle by more than `slack` in barycentric
/// coordinates.
pub fn line_triangle(origin: Vec3, d: Vec3, t: [Vec3; 3], min_det: f32, slack: f32) -> Option<f32> {
    let [a, b, c] = t;
    let (e1, e2) = (b - a, c - a);
    let h = d.cross(e2);
    let det = e1.dot(h);
    if det.abs() < min_det {
        return None;
    }
    let f = 1.0 / det;
    let s = origin - a;
    let u = f * s.dot(h);
    if !(-slack..=1.0 + slack).contains(&u) {
        return None;
    }
    let q = s.cross(e1);
    let v = f * d.dot(q);
    if v < -slack || u + v > 1.0 + slack {
        return None;
    }
    Some(f * e2.dot(q))
}

/// Barycentric weights of `p` (projected on the triangle's plane) in triangle `t`; the
/// first corner's when the triangle is degenerate.
pub fn barycentric(p: Vec3, t: [Vec3; 3]) -> [f32; 3] {
    let [a, b, c] = t;
    let n = (b - a).cross(c - a);
    let area2 = n.length_squared();
    if area2 <= f32::MIN_POSITIVE {
        return [1.0, 0.0, 0.0];
    }
    let wa = (b - p).cross(c - p).dot(n) / area2;
    let wb = (c - p).cross(a - p).dot(n) / area2;
    [wa, wb, 1.0 - wa - wb]
}

/// Distance from `p` to the nearest of `triangles` of `mesh` (brute force).
pub fn distance_to_triangles(mesh: &TriMesh, triangles: &[usize], p: Vec3) -> f32 {
    triangles
        .iter()
        .map(|&t| closest_point_on_triangle(p, mesh.corners(t)).distance(p))
        .fold(f32::INFINITY, f32::min)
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
    fn closest_points_on_a_triangle() {
        let t = [Vec3::ZERO, Vec3::X, Vec3::Y];
        let near = |p: Vec3, e: Vec3| (closest_point_on_triangle(p, t) - e).length() < 1e-6;
        assert!(near(Vec3::new(0.2, 0.2, 3.0), Vec3::new(0.2, 0.2, 0.0)));
        assert!(near(Vec3::new(-1.0, -1.0, 0.0), Vec3::ZERO));
        assert!(near(Vec3::new(2.0, 0.0, 1.0), Vec3::X));
        assert!(near(Vec3::new(1.0, 1.0, 0.0), Vec3::new(0.5, 0.5, 0.0)));
        assert!(near(Vec3::new(0.5, -2.0, 0.0), Vec3::new(0.5, 0.0, 0.0)));
        assert!(near(Vec3::new(-3.0, 0.4, 0.0), Vec3::new(0.0, 0.4, 0.0)));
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
