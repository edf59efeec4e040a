//! The membrane S' of an open patch (paper §5.1): the patch with its interior relaxed to
//! the solution of Δx = 0 and its border fixed. A stamp stores S − S'; a Replace paste
//! and a cut put a membrane where a feature was.
//!
//! The system is the cotangent Laplacian with its weights clamped at zero (1e-9 where a
//! weight is not positive), so it is symmetric, and positive definite on the vertices that
//! reach the border. It is solved by conjugate gradients preconditioned by its diagonal
//! (Jacobi), the three coordinates together: one sweep over the rows per iteration instead
//! of three. A cotangent row scales with nothing but angles, while the patches stf solves
//! (a refined footprint, a jet's squeezed base) mix cells of very different sizes and
//! valences; the diagonal takes the valence spread out of the iteration count.
//!
//! Boundary rules: interior vertices that cannot reach the border (a closed piece inside
//! the patch) and vertices with no neighbour stay where they are. The iteration stops when
//! ‖b − Ax‖ ≤ 1e-7 · max(‖b‖, ‖b − Ax₀‖) for each coordinate, or after max(50, min(2n,
//! 2000)) steps. The residual reported is computed again from the final x, not taken from
//! the recurrence; above [`RESIDUAL_NOTICE`] it is also reported as a notice.

use glam::{DVec3, Vec3};

use crate::laplacian::FrameGeometry;
use crate::mesh::TriMesh;

/// Relative residual above which a solve is reported through the `log` facade.
pub const RESIDUAL_NOTICE: f64 = 1e-5;

/// Squared relative residual at which a coordinate has converged.
const TOLERANCE_SQUARED: f64 = 1e-14;

/// A solved membrane.
#[derive(Clone, Debug)]
pub struct Membrane {
    /// The patch's positions with the interior relaxed; the border and the vertices that
    /// cannot reach it are unchanged.
    pub positions: Vec<Vec3>,
    /// Conjugate-gradient iterations taken (all three coordinates step together).
    pub iterations: usize,
    /// max over the coordinates of ‖b − Ax‖ / max(‖b‖, ‖b − Ax₀‖), from the final x.
    pub relative_residual: f64,
}

/// The membrane S' of a patch: positions with the interior relaxed, the border fixed.
pub fn membrane_positions(mesh: &TriMesh, boundary: &[bool]) -> Vec<Vec3> {
    solve(mesh, boundary).positions
}

/// Solves Δx = 0 on the interior of `mesh` with the vertices marked in `boundary` fixed.
/// `boundary` has one entry per vertex (missing entries count as interior).
pub fn solve(mesh: &TriMesh, boundary: &[bool]) -> Membrane {
    solve_with(mesh, boundary, Preconditioner::Jacobi)
}

/// What multiplies the residual before each search direction is made.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Preconditioner {
    /// Plain conjugate gradients (kept to measure what the diagonal gains).
    #[cfg_attr(not(test), allow(dead_code))]
    None,
    /// The inverse of the system's diagonal.
    Jacobi,
}

/// The interior's system: rows of the clamped cotangent Laplacian restricted to the free
/// vertices, the fixed neighbours moved to the right-hand side.
struct InteriorSystem<'a> {
    geometry: &'a FrameGeometry,
    weights: Vec<f64>,
    /// Free vertices, in vertex order.
    interior: Vec<usize>,
    /// Position in `interior` of each vertex, `usize::MAX` for a fixed one.
    index: Vec<usize>,
    /// Σ_j w_ij over each free vertex's row.
    diagonal: Vec<f64>,
}

impl InteriorSystem<'_> {
    /// y = A x over the free vertices.
    fn apply(&self, x: &[DVec3], y: &mut [DVec3]) {
        let adj = &self.geometry.laplacian.adjacency;
        for (k, &i) in self.interior.iter().enumerate() {
            let r = adj.range(i);
            let mut s = DVec3::ZERO;
            for (&j, &wj) in adj.neighbors[r.clone()].iter().zip(&self.weights[r]) {
                let kj = self.index[j as usize];
                if kj != usize::MAX {
                    s += wj * x[kj];
                }
            }
            y[k] = self.diagonal[k] * x[k] - s;
        }
    }

    /// The fixed neighbours' pull on each free vertex.
    fn right_hand_side(&self, positions: &[DVec3]) -> Vec<DVec3> {
        let adj = &self.geometry.laplacian.adjacency;
        self.interior
            .iter()
            .map(|&i| {
                let r = adj.range(i);
                let mut b = DVec3::ZERO;
                for (&j, &wj) in adj.neighbors[r.clone()].iter().zip(&self.weights[r]) {
                    if self.index[j as usize] == usize::MAX {
                        b += wj * positions[j as usize];
                    }
                }
                b
            })
            .collect()
    }
}

/// Σ a_k ⊙ b_k, per coordinate.
fn dot(a: &[DVec3], b: &[DVec3]) -> DVec3 {
    a.iter().zip(b).fold(DVec3::ZERO, |s, (a, b)| s + *a * *b)
}

/// The cotangent weights clamped at zero, 1e-9 where not positive: symmetric, and
/// positive so that the system is definite (in the same order as the adjacency).
fn clamped_weights(geometry: &FrameGeometry) -> Vec<f64> {
    geometry
        .laplacian
        .weights
        .iter()
        .map(|&x| (x.max(0.0) as f64).max(1e-9))
        .collect()
}

fn solve_with(mesh: &TriMesh, boundary: &[bool], preconditioner: Preconditioner) -> Membrane {
    let geometry = FrameGeometry::build(mesh);
    let adj = &geometry.laplacian.adjacency;
    let n = mesh.vertex_count();
    let fixed = |i: usize| boundary.get(i).copied().unwrap_or(false);
    let weights = clamped_weights(&geometry);
    let mut reaches: Vec<bool> = (0..n).map(fixed).collect();
    let mut queue: Vec<usize> = (0..n).filter(|&i| fixed(i)).collect();
    while let Some(i) = queue.pop() {
        for &j in adj.of(i) {
            if !reaches[j as usize] {
                reaches[j as usize] = true;
                queue.push(j as usize);
            }
        }
    }
    let interior: Vec<usize> = (0..n)
        .filter(|&i| !fixed(i) && reaches[i] && !adj.of(i).is_empty())
        .collect();
    if interior.is_empty() {
        return Membrane {
            positions: mesh.positions.clone(),
            iterations: 0,
            relative_residual: 0.0,
        };
    }
    let mut index = vec![usize::MAX; n];
    for (k, &i) in interior.iter().enumerate() {
        index[i] = k;
    }
    let diagonal: Vec<f64> = interior
        .iter()
        .map(|&i| weights[adj.range(i)].iter().sum())
        .collect();
    let system = InteriorSystem {
        geometry: &geometry,
        weights,
        interior,
        index,
        diagonal,
    };
    let inverse_diagonal: Vec<f64> = match preconditioner {
        Preconditioner::None => vec![1.0; system.diagonal.len()],
        Preconditioner::Jacobi => system.diagonal.iter().map(|d| 1.0 / d).collect(),
    };
    let precondition = |r: &[DVec3], z: &mut [DVec3]| {
        for ((z, r), m) in z.iter_mut().zip(r).zip(&inverse_diagonal) {
            *z = *m * *r;
        }
    };

    let mut out: Vec<DVec3> = mesh.positions.iter().map(|p| p.as_dvec3()).collect();
    let b = system.right_hand_side(&out);
    let m = b.len();
    let mut x: Vec<DVec3> = system.interior.iter().map(|&i| out[i]).collect();
    let mut ax = vec![DVec3::ZERO; m];
    system.apply(&x, &mut ax);
    let mut r: Vec<DVec3> = b.iter().zip(&ax).map(|(b, a)| *b - *a).collect();
    let reference = dot(&b, &b).max(dot(&r, &r)).max(DVec3::splat(1e-300));
    let tolerance = TOLERANCE_SQUARED * reference;
    let mut z = vec![DVec3::ZERO; m];
    precondition(&r, &mut z);
    let mut p = z.clone();
    let mut rz = dot(&r, &z);
    let mut rr = dot(&r, &r);
    let mut active = rr.cmpgt(tolerance);
    let mut ap = vec![DVec3::ZERO; m];
    let mut iterations = 0;
    for _ in 0..(2 * m).clamp(50, 2000) {
        if !active.any() {
            break;
        }
        iterations += 1;
        system.apply(&p, &mut ap);
        let pap = dot(&p, &ap);
        // A coordinate whose curvature along p is not positive and finite has broken down
        // (or converged to rounding): it keeps its last x.
        active &= pap.cmpgt(DVec3::ZERO) & pap.is_finite_mask();
        let alpha = DVec3::select(active, rz / pap, DVec3::ZERO);
        for k in 0..m {
            x[k] += alpha * p[k];
            r[k] -= alpha * ap[k];
        }
        precondition(&r, &mut z);
        let rz_new = dot(&r, &z);
        let beta = DVec3::select(active, rz_new / rz, DVec3::ZERO);
        for k in 0..m {
            p[k] = z[k] + beta * p[k];
        }
        rz = rz_new;
        rr = dot(&r, &r);
        active &= rr.cmpgt(tolerance);
    }

    system.apply(&x, &mut ax);
    let rr_true: DVec3 = b
        .iter()
        .zip(&ax)
        .fold(DVec3::ZERO, |s, (b, a)| s + (*b - *a) * (*b - *a));
    let relative_residual = (rr_true / reference).max_element().sqrt();
    if !relative_residual.is_finite() || relative_residual > RESIDUAL_NOTICE {
        log::warn!(
            "the membrane of a patch of {} free vertices reached a relative residual of \
             {relative_residual:.1e} in {iterations} iterations (wanted 1e-7)",
            m
        );
    }
    for (k, &i) in system.interior.iter().enumerate() {
        out[i] = x[k];
    }
    Membrane {
        positions: out.iter().map(|p| p.as_vec3()).collect(),
        iterations,
        relative_residual,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clip::stamp::boundary_vertices;
    use crate::mesh::TriMesh;

    /// An n × n grid of unit cells in z = 0, right triangles only (no negative weight).
    fn regular_grid(n: usize) -> TriMesh {
        let mut positions = Vec::new();
        for j in 0..n {
            for i in 0..n {
                positions.push(Vec3::new(i as f32, j as f32, 0.0));
            }
        }
        let mut triangles = Vec::new();
        for j in 0..n - 1 {
            for i in 0..n - 1 {
                let a = (j * n + i) as u32;
                let (b, c, d) = (a + 1, a + n as u32, a + n as u32 + 1);
                triangles.push([a, b, d]);
                triangles.push([a, d, c]);
            }
        }
        TriMesh {
            positions,
            triangles,
        }
    }

    /// A small irregular patch: a grid whose rows are spaced geometrically (rows 0.6 to
    /// 0.004 apart), jittered, with a bump.
    fn graded_patch(n: usize) -> TriMesh {
        let mut m = regular_grid(n);
        for (k, p) in m.positions.iter_mut().enumerate() {
            let y = 0.8f32.powf(p.y) * 3.0;
            let jitter = ((k * 7919) % 13) as f32 / 13.0 - 0.5;
            let x = p.x + 0.3 * jitter;
            *p = Vec3::new(x, y, (0.4 * x).sin() * (1.3 * y).cos());
        }
        m
    }

    /// The same system (the same clamped weights), assembled dense and solved by
    /// Gauss–Jordan elimination with partial pivoting.
    fn dense_membrane(mesh: &TriMesh, boundary: &[bool]) -> Vec<Vec3> {
        let g = FrameGeometry::build(mesh);
        let adj = &g.laplacian.adjacency;
        let w = clamped_weights(&g);
        let free: Vec<usize> = (0..mesh.vertex_count()).filter(|&i| !boundary[i]).collect();
        let at = |i: usize| free.iter().position(|&f| f == i);
        let m = free.len();
        let mut a = vec![vec![0.0f64; m + 3]; m];
        for (k, &i) in free.iter().enumerate() {
            let r = adj.range(i);
            for (&j, &wj) in adj.neighbors[r.clone()].iter().zip(&w[r]) {
                a[k][k] += wj;
                match at(j as usize) {
                    Some(kj) => a[k][kj] -= wj,
                    None => {
                        let q = mesh.positions[j as usize].as_dvec3();
                        for c in 0..3 {
                            a[k][m + c] += wj * q[c];
                        }
                    }
                }
            }
        }
        for col in 0..m {
            let pivot = (col..m)
                .max_by(|&p, &q| a[p][col].abs().total_cmp(&a[q][col].abs()))
                .unwrap();
            a.swap(col, pivot);
            let pivot_row = a[col].clone();
            for (row, r) in a.iter_mut().enumerate() {
                if row != col {
                    let f = r[col] / pivot_row[col];
                    for (x, p) in r[col..].iter_mut().zip(&pivot_row[col..]) {
                        *x -= f * p;
                    }
                }
            }
        }
        let mut out = mesh.positions.clone();
        for (k, &i) in free.iter().enumerate() {
            out[i] = (DVec3::new(a[k][m], a[k][m + 1], a[k][m + 2]) / a[k][k]).as_vec3();
        }
        out
    }

    #[test]
    fn membrane_of_a_flat_patch_stays_in_its_plane() {
        // Clamped weights are not linearly precise on a jittered grid, so vertices may slide
        // within the plane (by less than a cell), but never leave it.
        let mut m = crate::synth::grid_plane(12, 12, 1.0, 0.3, 1);
        for p in &mut m.positions {
            *p = Vec3::new(p.x, 0.6 * p.y, 0.8 * p.y + 2.0); // a tilted plane
        }
        let b = boundary_vertices(&m);
        assert_eq!(b.iter().filter(|&&x| x).count(), 44);
        let base = membrane_positions(&m, &b);
        let n = Vec3::new(0.0, -0.8, 0.6);
        for (p, q) in base.iter().zip(&m.positions) {
            assert!((*p - *q).dot(n).abs() < 1e-5, "{p} left the plane");
            assert!((*p - *q).length() < 1.0 / 11.0);
        }
    }

    #[test]
    fn the_membrane_is_the_dense_solution_of_the_same_system() {
        let m = graded_patch(9);
        let b = boundary_vertices(&m);
        let dense = dense_membrane(&m, &b);
        for preconditioner in [Preconditioner::None, Preconditioner::Jacobi] {
            let s = solve_with(&m, &b, preconditioner);
            assert!(s.relative_residual <= 1e-7, "{}", s.relative_residual);
            for (p, q) in s.positions.iter().zip(&dense) {
                assert!(
                    (*p - *q).length() < 1e-5,
                    "{preconditioner:?}: {p} against {q}"
                );
            }
        }
    }

    #[test]
    fn a_membrane_stays_within_its_border_and_in_its_plane() {
        // Positive weights give the discrete maximum principle: each coordinate of an
        // interior vertex ends between the border's least and greatest, and a border in
        // z = 0 gives a membrane in z = 0.
        let mut m = regular_grid(11);
        for p in &mut m.positions {
            let r = (*p - Vec3::new(5.0, 5.0, 0.0)).length();
            if r < 4.9 {
                p.z = 2.0 * (-r * r / 8.0).exp();
            }
        }
        let b = boundary_vertices(&m);
        let s = solve(&m, &b);
        assert!(s.relative_residual <= 1e-7);
        for p in &s.positions {
            assert!(p.z.abs() < 1e-6, "{p} left the plane");
            assert!(p.x >= -1e-6 && p.x <= 10.0 + 1e-6 && p.y >= -1e-6 && p.y <= 10.0 + 1e-6);
        }
    }

    #[test]
    fn the_diagonal_takes_fewer_iterations_on_a_graded_patch() {
        let m = graded_patch(24);
        let b = boundary_vertices(&m);
        let plain = solve_with(&m, &b, Preconditioner::None);
        let jacobi = solve_with(&m, &b, Preconditioner::Jacobi);
        assert!(plain.relative_residual <= 1e-7 && jacobi.relative_residual <= 1e-7);
        assert!(
            jacobi.iterations < plain.iterations,
            "Jacobi {} against plain {}",
            jacobi.iterations,
            plain.iterations
        );
        let dense = dense_membrane(&m, &b);
        for s in [&plain, &jacobi] {
            let worst = s
                .positions
                .iter()
                .zip(&dense)
                .map(|(p, q)| (*p - *q).length())
                .fold(0.0, f32::max);
            assert!(worst < 1e-4, "{worst}");
        }
    }

    #[test]
    fn pieces_that_cannot_reach_the_border_and_empty_patches_stay() {
        // A closed tetrahedron beside a grid: it has no border to relax towards.
        let mut m = regular_grid(4);
        let base = m.positions.len() as u32;
        m.positions.extend([
            Vec3::new(10.0, 0.0, 0.0),
            Vec3::new(11.0, 0.0, 0.0),
            Vec3::new(10.0, 1.0, 0.0),
            Vec3::new(10.0, 0.0, 1.0),
        ]);
        m.triangles.extend([
            [base, base + 2, base + 1],
            [base, base + 1, base + 3],
            [base + 1, base + 2, base + 3],
            [base, base + 3, base + 2],
        ]);
        let b = boundary_vertices(&m);
        let s = solve(&m, &b);
        assert_eq!(&s.positions[base as usize..], &m.positions[base as usize..]);
        let none = solve(&m, &vec![true; m.positions.len()]);
        assert_eq!(none.positions, m.positions);
        assert_eq!(none.iterations, 0);
    }
}
