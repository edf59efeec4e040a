//! Midpoint (1→4) subdivision: every edge gets its midpoint, every triangle four children.
//!
//! The surface does not move (positions of new vertices lie on the old edges), so measures
//! are unchanged and the mesh stays manifold wherever it was. Used to make large test and
//! benchmark frames from real ones.

use std::collections::HashMap;

use super::TriMesh;

/// One step of midpoint (1→4) subdivision of `mesh`.
///
/// The original vertices keep their indices; the midpoint of each distinct edge (shared
/// edges get one midpoint, keyed by the unordered vertex pair) is appended after them in
/// order of first use. Triangle `t` becomes triangles `4t..4t + 4` (three corner children
/// then the central one), all with the winding of their parent. Unreferenced vertices are
/// kept. The result has 4× the triangles, and its area and signed volume are those of the
/// input up to rounding.
pub fn subdivide_midpoint(mesh: &TriMesh) -> TriMesh {
    let mut positions = mesh.positions.clone();
    let mut midpoint: HashMap<(u32, u32), u32> =
        HashMap::with_capacity(mesh.triangles.len() * 3 / 2);
    let mut triangles = Vec::with_capacity(mesh.triangles.len() * 4);
    let mut mid = |a: u32, b: u32, positions: &mut Vec<glam::Vec3>| -> u32 {
        let key = (a.min(b), a.max(b));
        *midpoint.entry(key).or_insert_with(|| {
            positions.push(0.5 * (positions[a as usize] + positions[b as usize]));
            (positions.len() - 1) as u32
        })
    };
    for &[a, b, c] in &mesh.triangles {
        let ab = mid(a, b, &mut positions);
        let bc = mid(b, c, &mut positions);
        let ca = mid(c, a, &mut positions);
        triangles.extend_from_slice(&[[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]);
    }
    TriMesh {
        positions,
        triangles,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::measures::{signed_volume, surface_area};
    use crate::synth::icosphere;

    #[test]
    fn counts_follow_euler_and_measures_are_kept() {
        let m = icosphere(1.0, 1);
        let s = subdivide_midpoint(&m);
        assert_eq!(s.triangles.len(), 4 * m.triangles.len());
        // Closed genus 0: V - E + F = 2, E = 3F/2.
        let e = 3 * s.triangles.len() / 2;
        assert_eq!(s.positions.len() + s.triangles.len(), e + 2);
        assert!((surface_area(&s) - surface_area(&m)).abs() < 1e-4);
        assert!((signed_volume(&s) - signed_volume(&m)).abs() < 1e-4);
    }
}
