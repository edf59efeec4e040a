//! Welding of duplicate vertices.
//!
//! OBJ exporters split vertices at seams, which cuts the surface into patches that share no
//! vertex. `weld` merges every vertex into the first (lowest index) vertex within `eps` of
//! it, found through a uniform hash grid of cell `eps`, and drops faces that then repeat a
//! vertex. The result is deterministic: it depends on vertex order only.

use std::collections::HashMap;

use glam::Vec3;

use super::{Repairs, TriMesh};

/// Merges the vertices of `mesh` that lie within `eps` of each other (length units of the
/// input) and drops the faces that collapse.
///
/// Vertices are visited in index order; each is merged into an already kept vertex at
/// distance ≤ `eps` (the first found in the 27 grid cells around it), otherwise kept, so
/// kept vertices keep their relative order. Distances are measured to kept vertices only,
/// so a chain of points each within `eps` of the next is not merged transitively. Faces
/// keep their order and winding; those that then use a vertex twice are dropped.
/// Unreferenced vertices are kept.
///
/// The returned [`Repairs`] counts only [`Repairs::welded_vertices`] and
/// [`Repairs::dropped_repeated_index_faces`]. The mesh is returned unchanged (with zero
/// repairs) when `eps` is NaN or ≤ 0, or when a coordinate exceeds 2⁵² × `eps`, where the
/// hash grid can no longer separate points.
pub fn weld(mesh: &TriMesh, eps: f32) -> (TriMesh, Repairs) {
    let mut repairs = Repairs::default();
    if eps.is_nan() || eps <= 0.0 {
        return (mesh.clone(), repairs);
    }
    // Beyond 2^52 cells the grid cannot tell points apart: such meshes are not welded
    // (`welded_vertices` stays 0).
    let limit = (1u64 << 52) as f32;
    if mesh
        .positions
        .iter()
        .any(|p| p.abs().max_element() / eps > limit)
    {
        return (mesh.clone(), repairs);
    }
    let cell = |p: Vec3| -> (i64, i64, i64) {
        let q = (p / eps).floor();
        (q.x as i64, q.y as i64, q.z as i64)
    };
    let mut grid: HashMap<(i64, i64, i64), Vec<u32>> = HashMap::new();
    let mut remap = vec![0u32; mesh.positions.len()];
    let mut positions: Vec<Vec3> = Vec::with_capacity(mesh.positions.len());
    for (i, &p) in mesh.positions.iter().enumerate() {
        let (cx, cy, cz) = cell(p);
        let mut found = None;
        'search: for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    if let Some(list) = grid.get(&(cx + dx, cy + dy, cz + dz)) {
                        for &k in list {
                            if (positions[k as usize] - p).length() <= eps {
                                found = Some(k);
                                break 'search;
                            }
                        }
                    }
                }
            }
        }
        remap[i] = match found {
            Some(k) => {
                repairs.welded_vertices += 1;
                k
            }
            None => {
                let k = positions.len() as u32;
                positions.push(p);
                grid.entry((cx, cy, cz)).or_default().push(k);
                k
            }
        };
    }
    let mut triangles = Vec::with_capacity(mesh.triangles.len());
    for t in &mesh.triangles {
        let r = t.map(|v| remap[v as usize]);
        if r[0] == r[1] || r[1] == r[2] || r[0] == r[2] {
            repairs.dropped_repeated_index_faces += 1;
        } else {
            triangles.push(r);
        }
    }
    (
        TriMesh {
            positions,
            triangles,
        },
        repairs,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn split_quad_is_rejoined() {
        // Two triangles sharing an edge, but with the shared vertices duplicated.
        let m = TriMesh {
            positions: vec![
                Vec3::ZERO,
                Vec3::X,
                Vec3::new(1.0, 1.0, 0.0),
                Vec3::ZERO,
                Vec3::new(1.0, 1.0, 1e-7),
                Vec3::Y,
            ],
            triangles: vec![[0, 1, 2], [3, 4, 5]],
        };
        let (w, r) = weld(&m, 1e-5);
        assert_eq!(w.positions.len(), 4);
        assert_eq!(r.welded_vertices, 2);
        assert_eq!(w.triangles, vec![[0, 1, 2], [0, 2, 3]]);
    }

    #[test]
    fn collapsed_faces_are_dropped() {
        let m = TriMesh {
            positions: vec![Vec3::ZERO, Vec3::splat(1e-9), Vec3::X, Vec3::Y],
            triangles: vec![[0, 1, 2], [0, 2, 3]],
        };
        let (w, r) = weld(&m, 1e-6);
        assert_eq!(w.triangles.len(), 1);
        assert_eq!(r.dropped_repeated_index_faces, 1);
    }
}
