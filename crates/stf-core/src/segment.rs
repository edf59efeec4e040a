//! Segmentation (§4.2, Eq. 4): the connected components of a region, each a frame feature.
//!
//! Components are found by a search over the one-ring restricted to R and are
//! numbered by their smallest vertex, so the order does not depend on the thread count.
//! Measures of a component C (used by Eq. 5):
//! - area: the sum of the mixed Voronoi areas of its vertices (robust for thin patches,
//!   which may contain no whole triangle);
//! - centroid: the area-weighted mean of its vertices (the plain mean when the area is 0);
//! - closed: no vertex of C has a neighbour outside C (C is a whole connected piece of the
//!   mesh) and every edge at its vertices has exactly two faces, so a whole droplet is
//!   closed, a patch of a larger surface is not, and non-manifold or boundary edges make a
//!   component open;
//! - volume: the divergence-theorem volume of its triangles, only when closed.

use glam::DVec3;

use crate::detect::Region;
use crate::feature::FrameFeature;
use crate::kept::zeroed_in;
use crate::laplacian::FrameGeometry;
use crate::mesh::{TriMesh, VertexAdjacency};

/// The connected components of `r`, each a sorted list of vertices.
///
/// Each vertex is labelled with its component by a search from the component's smallest
/// vertex; the lists are then filled in one ascending pass over the labels, so they come
/// out sorted without a sort.
pub fn components(adj: &VertexAdjacency, r: &Region) -> Vec<Vec<u32>> {
    components_in(adj, r, &mut Vec::new())
}

/// [`components`], its labels in the array of `labels` (kept from frame to frame by the
/// extraction, ARCHITECTURE.md D24), which holds them after.
pub(crate) fn components_in(
    adj: &VertexAdjacency,
    r: &Region,
    labels: &mut Vec<u32>,
) -> Vec<Vec<u32>> {
    // Component k is labelled k + 1, so that the labels start as zeros.
    const NONE: u32 = 0;
    let n = adj.vertex_count();
    zeroed_in(labels, n);
    let label = &mut labels[..];
    let mut sizes: Vec<usize> = Vec::new();
    let mut stack = Vec::new();
    let inside = &r.mask()[..n.min(r.vertex_count())];
    for (s, &seed) in inside.iter().enumerate() {
        // The region's flag first: most vertices are outside it.
        if !seed || label[s] != NONE {
            continue;
        }
        // Fewer than u32::MAX components (vertex indices are u32): k + 1 does not wrap.
        let k = sizes.len() as u32 + 1;
        label[s] = k;
        stack.push(s as u32);
        let mut size = 0;
        while let Some(v) = stack.pop() {
            size += 1;
            for &w in adj.of(v as usize) {
                if label[w as usize] == NONE && r.contains(w as usize) {
                    label[w as usize] = k;
                    stack.push(w);
                }
            }
        }
        sizes.push(size);
    }
    let mut out: Vec<Vec<u32>> = sizes.iter().map(|&s| Vec::with_capacity(s)).collect();
    for (v, &k) in label.iter().enumerate() {
        if let Some(c) = out.get_mut((k as usize).wrapping_sub(1)) {
            c.push(v as u32);
        }
    }
    out
}

/// Components of `r` with their measures, as frame features of frame `frame`.
pub fn frame_features(
    mesh: &TriMesh,
    geometry: &FrameGeometry,
    r: &Region,
    frame: usize,
) -> Vec<FrameFeature> {
    frame_features_renumbered(mesh, geometry, r, frame, None, &mut Vec::new())
}

/// [`frame_features`] of a mesh numbered again ([`crate::mesh::order`]) with `old_of`, the
/// former index of each vertex: the features of the mesh as it was numbered, bit for bit
/// (vertices in their former indices, components numbered and measures summed in their
/// former order). Labels of vertices are made in the array of `labels`.
pub(crate) fn frame_features_renumbered(
    mesh: &TriMesh,
    geometry: &FrameGeometry,
    r: &Region,
    frame: usize,
    old_of: Option<&[u32]>,
    labels: &mut Vec<u32>,
) -> Vec<FrameFeature> {
    let lap = &geometry.laplacian;
    let adj = &lap.adjacency;
    // A vertex's index in the frame as numbered.
    let old = |v: u32| old_of.and_then(|o| o.get(v as usize).copied()).unwrap_or(v);
    let mut comps = components_in(adj, r, labels);
    if old_of.is_some() {
        for c in comps.iter_mut() {
            c.sort_unstable_by_key(|&v| old(v));
        }
        comps.sort_unstable_by_key(|c| c.first().map(|&v| old(v)));
    }
    // A component is closed iff no vertex has a neighbour outside it (so it is a whole
    // connected piece of the mesh) and every edge at its vertices has two faces.
    let closed: Vec<bool> = comps
        .iter()
        .map(|c| {
            c.iter().all(|&v| {
                geometry.closed_star[v as usize]
                    && adj.of(v as usize).iter().all(|&w| r.contains(w as usize))
            })
        })
        .collect();
    let mut volume = vec![0f64; comps.len()];
    if closed.iter().any(|&c| c) {
        // Component k's vertices labelled k + 1, as in `components`.
        zeroed_in(labels, mesh.vertex_count());
        let label = &mut labels[..];
        for (k, c) in comps.iter().enumerate() {
            if closed[k] {
                for &v in c {
                    label[v as usize] = k as u32 + 1;
                }
            }
        }
        for (t, tri) in mesh.triangles.iter().enumerate() {
            let k = label[tri[0] as usize];
            if k != 0 {
                let [a, b, c] = mesh.corners(t).map(|p| p.as_dvec3());
                volume[k as usize - 1] += a.dot(b.cross(c)) / 6.0;
            }
        }
    }
    comps
        .into_iter()
        .enumerate()
        .map(|(k, vertices)| {
            let mut area = 0f64;
            let mut acc = DVec3::ZERO;
            let mut mean = DVec3::ZERO;
            for &v in &vertices {
                let a = lap.areas[v as usize] as f64;
                let p = mesh.positions[v as usize].as_dvec3();
                area += a;
                acc += a * p;
                mean += p;
            }
            let centroid = if area > 0.0 {
                acc / area
            } else {
                mean / vertices.len() as f64
            };
            let vertices = match old_of {
                Some(_) => vertices.iter().map(|&v| old(v)).collect(),
                None => vertices,
            };
            FrameFeature {
                frame,
                component: k,
                centroid,
                area,
                volume: closed[k].then(|| volume[k].abs()),
                closed: closed[k],
                vertices,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::{grid_plane, icosphere};
    use glam::Vec3;

    #[test]
    fn two_spheres_are_two_closed_components_with_their_volumes() {
        let mut m = icosphere(1.0, 3);
        let mut b = icosphere(0.5, 3);
        for p in &mut b.positions {
            *p += Vec3::new(5.0, 0.0, 0.0);
        }
        m.append(&b);
        let g = FrameGeometry::build(&m);
        let f = frame_features(&m, &g, &Region::full(m.vertex_count()), 3);
        assert_eq!(f.len(), 2);
        assert!(f.iter().all(|c| c.closed && c.frame == 3));
        let v0 = 4.0 / 3.0 * std::f64::consts::PI;
        assert!((f[0].volume.unwrap() - v0).abs() < 0.02 * v0);
        assert!((f[1].volume.unwrap() - v0 / 8.0).abs() < 0.02 * v0 / 8.0);
        assert!((f[1].centroid - glam::DVec3::new(5.0, 0.0, 0.0)).length() < 1e-4);
        assert!((f[0].area - 4.0 * std::f64::consts::PI).abs() < 0.02 * 4.0 * std::f64::consts::PI);
    }

    /// The components of `r` by a union-find over the edges of `m` with both ends in `r`:
    /// each list ascending, the lists in order of their smallest vertex.
    fn components_by_union_find(m: &TriMesh, r: &Region) -> Vec<Vec<u32>> {
        fn root(parent: &mut [usize], mut v: usize) -> usize {
            while parent[v] != v {
                parent[v] = parent[parent[v]];
                v = parent[v];
            }
            v
        }
        let n = m.vertex_count();
        let mut parent: Vec<usize> = (0..n).collect();
        for t in &m.triangles {
            for k in 0..3 {
                let (a, b) = (t[k] as usize, t[(k + 1) % 3] as usize);
                if r.contains(a) && r.contains(b) {
                    let (ra, rb) = (root(&mut parent, a), root(&mut parent, b));
                    parent[ra.max(rb)] = ra.min(rb);
                }
            }
        }
        let mut lists: Vec<Vec<u32>> = Vec::new();
        let mut list_of = vec![usize::MAX; n];
        for v in (0..n).filter(|&v| r.contains(v)) {
            let root = root(&mut parent, v);
            if list_of[root] == usize::MAX {
                list_of[root] = lists.len();
                lists.push(Vec::new());
            }
            lists[list_of[root]].push(v as u32);
        }
        lists
    }

    #[test]
    fn components_are_those_a_union_find_of_the_region_edges_gives() {
        // Random regions of a jittered grid and of two spheres.
        let mut rng = crate::synth::SplitMix64(7);
        let mut two = icosphere(1.0, 2);
        two.append(&icosphere(0.5, 2));
        for m in [grid_plane(17, 13, 1.0, 0.3, 3), two] {
            let adj = VertexAdjacency::from_mesh(&m);
            for density in [0, 20, 50, 80, 100] {
                let mask = (0..m.vertex_count()).map(|_| rng.next_u64() % 100 < density);
                let r = Region::from_mask(mask.collect());
                let oracle = components_by_union_find(&m, &r);
                assert_eq!(components(&adj, &r), oracle, "density {density}%");
                // In another frame's labels, of more and of fewer vertices, the same.
                for len in [m.vertex_count() + 50, 3] {
                    let mut labels = vec![7; len];
                    let kept = components_in(&adj, &r, &mut labels);
                    assert_eq!(kept, oracle, "density {density}%, {len} labels");
                }
            }
        }
    }

    #[test]
    fn a_cap_of_a_sphere_is_open() {
        let m = icosphere(1.0, 3);
        let g = FrameGeometry::build(&m);
        let r = Region::from_mask(m.positions.iter().map(|p| p.z > 0.3).collect());
        let f = frame_features(&m, &g, &r, 0);
        assert_eq!(f.len(), 1);
        assert!(!f[0].closed && f[0].volume.is_none());
    }

    #[test]
    fn strips_split_into_components() {
        let m = grid_plane(10, 10, 1.0, 0.0, 0);
        let g = FrameGeometry::build(&m);
        // Columns 1 and 5: two vertical strips, one vertex wide.
        let r = Region::from_mask((0..100).map(|i| i % 10 == 1 || i % 10 == 5).collect());
        let f = frame_features(&m, &g, &r, 0);
        assert_eq!(f.len(), 2);
        assert_eq!(f[0].vertices.len(), 10);
        assert_eq!(f[0].vertices[0], 1);
        assert!(f[0].area > 0.0);
    }

    #[test]
    fn non_manifold_edge_makes_a_component_open() {
        // Three triangles on one edge (a "book" of three pages), closed by nothing.
        let m = TriMesh {
            positions: vec![
                Vec3::ZERO,
                Vec3::X,
                Vec3::Y,
                Vec3::Z,
                Vec3::new(0.0, -1.0, 0.0),
            ],
            triangles: vec![[0, 1, 2], [1, 0, 3], [0, 1, 4]],
        };
        let g = FrameGeometry::build(&m);
        let f = frame_features(&m, &g, &Region::full(5), 0);
        assert_eq!(f.len(), 1);
        assert!(!f[0].closed);
    }
}
