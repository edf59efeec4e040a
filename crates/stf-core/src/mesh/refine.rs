//! Local refinement by edge bisection, so that a stamp's detail survives on a coarse target
//! (ARCHITECTURE.md D7).
//!
//! Each pass collects the edges longer than `max_edge` of the triangles selected by a
//! predicate, longest first, and splits each at its midpoint together with every triangle
//! that shares it (two on a manifold edge, one on a border, all of them on a non-manifold
//! edge), so the mesh stays conforming and keeps its manifoldness and orientation. A
//! triangle is split at most once per pass; passes repeat until no selected edge is too
//! long or the vertex budget is spent. Longest-edge-first bisection keeps the smallest
//! angle bounded below (Rivara 1984), so repeated passes do not produce slivers.
//!
//! Boundary rules: new vertices lie on the straight edge (the target is relaxed and
//! displaced afterwards, so no smoothing is done here). Triangles outside the predicate
//! are split only where they share a split edge.

use glam::Vec3;
use std::borrow::Cow;

use super::{TriMesh, VertexTriangles};

/// Splits edges longer than `max_edge` in the triangles where `select(corners)` holds, and
/// returns the number of vertices added (at most `max_new_vertices`).
pub fn refine_long_edges(
    mesh: &mut TriMesh,
    max_edge: f32,
    max_new_vertices: usize,
    select: impl Fn([Vec3; 3]) -> bool,
) -> usize {
    refine_long_edges_by(mesh, max_edge, max_new_vertices, select, |_, a, _, b| {
        a.distance(b)
    })
}

/// What guides [`refine_guided`]: which triangles to refine, how long an edge is, and what
/// to do when an edge is split (per-vertex data for the new vertex, say).
pub trait RefineGuide {
    /// Whether triangle `t` (vertex indices into `mesh`) is refined.
    fn select(&mut self, mesh: &TriMesh, t: [u32; 3]) -> bool;
    /// The length of edge (a, b) that is compared with the limit: a function of the two
    /// vertices alone (and of the same value for (b, a)), which does not change while the
    /// refinement runs; an edge that was short enough is not measured again until a split
    /// replaces its triangle.
    fn length(&mut self, mesh: &TriMesh, a: u32, b: u32) -> f32 {
        mesh.positions[a as usize].distance(mesh.positions[b as usize])
    }
    /// Vertex `new` was made at the midpoint of edge (a, b).
    fn split(&mut self, _new: u32, _a: u32, _b: u32) {}
    /// Called before each pass measures edges, with the end points of the edges it will
    /// measure, each once: a guide whose `length` caches per vertex may fill its cache for
    /// them at once (on several threads). By default nothing.
    fn prepare(&mut self, _mesh: &TriMesh, _vertices: &[u32]) {}
    /// The lengths of `edges` into `out` (cleared first), in their order: by default
    /// [`RefineGuide::length`] of each in turn. A guide may measure them at once (on
    /// several threads), each to the value `length` gives.
    fn lengths(&mut self, mesh: &TriMesh, edges: &[(u32, u32)], out: &mut Vec<f32>) {
        out.clear();
        out.extend(edges.iter().map(|&(a, b)| self.length(mesh, a, b)));
    }
}

/// As [`refine_long_edges`] with edge lengths measured by `length(i, p_i, j, p_j)` for
/// vertices i and j at p_i and p_j: for example after a displacement, so that edges are
/// split where a stamp stretches them. Vertex indices are stable (new vertices are
/// appended), so `length` may cache per vertex.
pub fn refine_long_edges_by(
    mesh: &mut TriMesh,
    max_edge: f32,
    max_new_vertices: usize,
    select: impl Fn([Vec3; 3]) -> bool,
    length: impl FnMut(u32, Vec3, u32, Vec3) -> f32,
) -> usize {
    struct Closures<S, L>(S, L);
    impl<S: Fn([Vec3; 3]) -> bool, L: FnMut(u32, Vec3, u32, Vec3) -> f32> RefineGuide
        for Closures<S, L>
    {
        fn select(&mut self, mesh: &TriMesh, t: [u32; 3]) -> bool {
            (self.0)(t.map(|v| mesh.positions[v as usize]))
        }
        fn length(&mut self, mesh: &TriMesh, a: u32, b: u32) -> f32 {
            (self.1)(a, mesh.positions[a as usize], b, mesh.positions[b as usize])
        }
    }
    refine_guided(
        mesh,
        max_edge,
        max_new_vertices,
        &mut Closures(select, length),
    )
}

/// Bisects the edges longer than `max_edge` (as `guide` measures them) of the triangles
/// `guide` selects, and returns the number of vertices added (at most
/// `max_new_vertices`). A mesh with a vertex index out of range is left as it is.
pub fn refine_guided(
    mesh: &mut TriMesh,
    max_edge: f32,
    max_new_vertices: usize,
    guide: &mut impl RefineGuide,
) -> usize {
    let n = mesh.positions.len();
    if mesh.triangles.iter().flatten().any(|&v| v as usize >= n) {
        return 0;
    }
    let incidence = VertexTriangles::build(mesh);
    refine_guided_from(mesh, &incidence, max_edge, max_new_vertices, guide)
}

/// [`refine_guided`] with the incidence of `mesh` as given already built (`incidence`,
/// which must be of the same triangles).
pub(crate) fn refine_guided_from(
    mesh: &mut TriMesh,
    incidence: &VertexTriangles,
    max_edge: f32,
    max_new_vertices: usize,
    guide: &mut impl RefineGuide,
) -> usize {
    if !(max_edge.is_finite() && max_edge > 0.0) {
        return 0;
    }
    let n = mesh.positions.len();
    if incidence.offsets.len() != n + 1 || mesh.triangles.iter().flatten().any(|&v| v as usize >= n)
    {
        return 0;
    }
    let limit2 = max_edge * max_edge;
    let mut added = 0;
    // Only triangles selected at the start, and the pieces split off them, are examined.
    let mut active: Vec<usize> = (0..mesh.triangles.len())
        .filter(|&f| guide.select(mesh, mesh.triangles[f]))
        .collect();
    if active.is_empty() {
        return 0;
    }
    let mut vt = Incidence {
        base: incidence,
        slot: vec![UNCHANGED; n],
        rows: Vec::new(),
    };
    // Room for what the budget may add (up to as many vertices again as the mesh has; two
    // triangles per split edge of a manifold mesh), so the arrays are not copied as they
    // grow.
    let room = max_new_vertices.min(n + 1024);
    mesh.positions.reserve(room);
    mesh.triangles.reserve(2 * room);
    // Active triangles found with no edge too long, unchanged since: their edges (and the
    // guide's lengths of them, a function of the end points) are the same next pass, so
    // they are not measured again until a split changes them.
    let mut settled = vec![false; mesh.triangles.len()];
    // Whether a triangle is active, and the last pass that split it (each is split at most
    // once per pass), kept across passes.
    let mut is_active = vec![false; mesh.triangles.len()];
    for &f in &active {
        is_active[f] = true;
    }
    let mut touched = vec![0u32; mesh.triangles.len()];
    for flags in [&mut settled, &mut is_active] {
        flags.reserve(2 * room);
    }
    touched.reserve(2 * room);
    active.reserve(2 * room);
    let mut pass = 0u32;
    let mut candidates: Vec<u128> = Vec::new();
    let mut faces: Vec<u32> = Vec::new();
    // Per triangle, the last edge query that found it at the edge's second end.
    let mut at_b: Vec<u32> = Vec::new();
    let mut query = 0u32;
    // Per vertex, the last pass that listed it among the end points to measure.
    let mut marked: Vec<u32> = Vec::new();
    let mut ends: Vec<u32> = Vec::new();
    let mut edges: Vec<(u32, u32)> = Vec::new();
    let mut lengths: Vec<f32> = Vec::new();
    loop {
        // Candidate edges of the active triangles, keyed by their squared length and their
        // sorted end points (`edge_key`).
        candidates.clear();
        // Every edge of the triangles not settled, measured at once (their end points,
        // each once, handed to the guide first), then read in the same order.
        ends.clear();
        edges.clear();
        marked.resize(mesh.positions.len(), u32::MAX);
        for &f in &active {
            if !settled[f] {
                let t = mesh.triangles[f];
                for v in t {
                    if std::mem::replace(&mut marked[v as usize], pass) != pass {
                        ends.push(v);
                    }
                }
                edges.extend((0..3).map(|e| (t[e], t[(e + 1) % 3])));
            }
        }
        guide.prepare(mesh, &ends);
        guide.lengths(mesh, &edges, &mut lengths);
        let mut measured = edges.iter().zip(&lengths);
        for &f in &active {
            if settled[f] {
                continue;
            }
            let before = candidates.len();
            for (&(a, b), &l) in measured.by_ref().take(3) {
                let l2 = if l.is_finite() { l * l } else { 0.0 };
                if l2 > limit2 {
                    candidates.push(edge_key(l2, a.min(b), a.max(b)));
                }
            }
            settled[f] = candidates.len() == before;
        }
        if candidates.is_empty() || added >= max_new_vertices {
            return added;
        }
        // Longest first; ties by vertex ids, so the result does not depend on the order.
        // (Equal keys are equal entries, so an unstable sort gives the same order.)
        candidates.sort_unstable();
        candidates.dedup_by(|x, y| *x as u64 == *y as u64);
        pass += 1;
        let mut split_any = false;
        for &key in &candidates {
            if added >= max_new_vertices {
                break;
            }
            let (a, b) = ((key >> 32) as u32, key as u32);
            // Every triangle on the edge (neighbours outside the active set too).
            // Those at b marked, then a's that are marked, in a's order: linear in the two
            // rows, which refinement lengthens around the vertices it splits next to.
            faces.clear();
            query = query.wrapping_add(1);
            if query == 0 {
                at_b.fill(0);
                query = 1;
            }
            at_b.resize(mesh.triangles.len(), 0);
            for &f in vt.row(b).iter() {
                at_b[f as usize] = query;
            }
            faces.extend(
                vt.row(a)
                    .iter()
                    .copied()
                    .filter(|&f| at_b[f as usize] == query),
            );
            if faces.is_empty() || faces.iter().any(|&f| touched[f as usize] == pass) {
                continue; // a neighbour changed this pass; the edge comes back next pass
            }
            let m = mesh.positions.len() as u32;
            mesh.positions
                .push(0.5 * (mesh.positions[a as usize] + mesh.positions[b as usize]));
            guide.split(m, a, b);
            added += 1;
            split_any = true;
            for &f in &faces {
                let t = mesh.triangles[f as usize];
                // Rotate so that the split edge is (t[0], t[1]) in the triangle's order.
                let r = (0..3)
                    .find(|&e| {
                        let (p, q) = (t[e], t[(e + 1) % 3]);
                        (p.min(q), p.max(q)) == (a, b)
                    })
                    .unwrap_or(0);
                let (p, q, s) = (t[r], t[(r + 1) % 3], t[(r + 2) % 3]);
                touched[f as usize] = pass;
                mesh.triangles[f as usize] = [p, m, s];
                mesh.triangles.push([m, q, s]);
                touched.push(pass);
                settled[f as usize] = false;
                settled.push(false);
                let g = (mesh.triangles.len() - 1) as u32;
                // f keeps p and s and gains m; g takes q from f and shares s and m.
                for x in vt.row_mut(q).iter_mut() {
                    if *x == f {
                        *x = g;
                    }
                }
                vt.row_mut(s).push(g);
                vt.row_mut(m).extend([f, g]);
                let keep = is_active[f as usize] || guide.select(mesh, [p, m, s]);
                if keep && !is_active[f as usize] {
                    is_active[f as usize] = true;
                    active.push(f as usize);
                }
                is_active.push(false);
                if keep || guide.select(mesh, [m, q, s]) {
                    is_active[g as usize] = true;
                    active.push(g as usize);
                }
            }
        }
        if !split_any {
            return added;
        }
    }
}

/// The triangles at each vertex as refinement changes them: the incidence of the mesh as
/// given, and a copy of each row once it changes (a few hundred, where a paste refines,
/// instead of one list per vertex of the whole target). Rows are ascending and hold each
/// triangle once, even one that names a vertex twice.
struct Incidence<'a> {
    base: &'a VertexTriangles,
    /// Per vertex, where its changed row is in `rows` (`UNCHANGED`: not changed).
    slot: Vec<u32>,
    rows: Vec<Vec<u32>>,
}

const UNCHANGED: u32 = u32::MAX;

/// The sort key of a candidate edge (a, b), a < b, of squared length `l2` (positive, so
/// its bits order like its value): ascending keys are the longest first, then by end
/// points, the order of `(l2 descending, (a, b) ascending)`.
fn edge_key(l2: f32, a: u32, b: u32) -> u128 {
    (u128::from(!l2.to_bits()) << 64) | (u128::from(a) << 32) | u128::from(b)
}

impl Incidence<'_> {
    fn row(&self, v: u32) -> Cow<'_, [u32]> {
        if let Some(&k) = self.slot.get(v as usize).filter(|&&k| k != UNCHANGED) {
            return Cow::Borrowed(&self.rows[k as usize]);
        }
        let r = base_row(self.base, v);
        if r.windows(2).any(|w| w[0] == w[1]) {
            let mut r = r.to_vec();
            r.dedup();
            Cow::Owned(r)
        } else {
            Cow::Borrowed(r)
        }
    }

    fn row_mut(&mut self, v: u32) -> &mut Vec<u32> {
        let i = v as usize;
        if self.slot.len() <= i {
            self.slot.resize(i + 1, UNCHANGED);
        }
        if self.slot[i] == UNCHANGED {
            // Room for the triangles splits add to the row: with room for 4, a jet's
            // blended paste grew some 8,000 rows again.
            let base = base_row(self.base, v);
            let mut r = Vec::with_capacity(base.len() + 12);
            r.extend_from_slice(base);
            r.dedup();
            self.slot[i] = self.rows.len() as u32;
            self.rows.push(r);
        }
        &mut self.rows[self.slot[i] as usize]
    }
}

/// The row of `v` in `base`; empty for a vertex added since.
fn base_row(base: &VertexTriangles, v: u32) -> &[u32] {
    if (v as usize) + 1 < base.offsets.len() {
        base.of(v as usize)
    } else {
        &[]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::measures::surface_area as area;
    use crate::synth::{grid_plane, icosphere};
    use std::collections::HashMap;

    fn edge_counts(m: &TriMesh) -> HashMap<(u32, u32), usize> {
        let mut c = HashMap::new();
        for t in &m.triangles {
            for e in 0..3 {
                let (a, b) = (t[e], t[(e + 1) % 3]);
                *c.entry((a.min(b), a.max(b))).or_insert(0) += 1;
            }
        }
        c
    }

    #[test]
    fn a_closed_sphere_stays_closed_and_keeps_its_area() {
        let mut m = icosphere(1.0, 1);
        let before = area(&m) as f32;
        let added = refine_long_edges(&mut m, 0.2, usize::MAX, |c| c[0].z > 0.3);
        assert!(added > 0);
        assert!(edge_counts(&m).values().all(|&n| n == 2), "not closed");
        // Bisection on straight edges keeps the piecewise-flat surface: same area.
        assert!((area(&m) as f32 - before).abs() < 1e-4 * before);
        // Every selected edge is now short enough.
        for t in &m.triangles {
            let c = t.map(|v| m.positions[v as usize]);
            if c[0].z > 0.3 {
                for e in 0..3 {
                    assert!(c[e].distance(c[(e + 1) % 3]) <= 0.2 + 1e-6);
                }
            }
        }
        // Euler characteristic of a sphere.
        let (v, e, f) = (
            m.vertex_count() as i64,
            edge_counts(&m).len() as i64,
            m.triangle_count() as i64,
        );
        assert_eq!(v - e + f, 2);
    }

    #[test]
    fn orientation_is_kept_and_the_border_stays_a_border() {
        let mut m = grid_plane(4, 4, 1.0, 0.0, 0);
        refine_long_edges(&mut m, 0.05, usize::MAX, |c| c.iter().any(|p| p.x < 0.5));
        for t in &m.triangles {
            let c = t.map(|v| m.positions[v as usize]);
            assert!((c[1] - c[0]).cross(c[2] - c[0]).z > 0.0, "flipped triangle");
        }
        let borders = edge_counts(&m).values().filter(|&&n| n == 1).count();
        assert!(edge_counts(&m).values().all(|&n| n <= 2));
        assert!(borders > 12);
        assert!((area(&m) - 1.0).abs() < 1e-5);
    }

    #[test]
    fn the_budget_and_bad_lengths_are_respected() {
        let mut m = grid_plane(3, 3, 1.0, 0.0, 0);
        let before = m.clone();
        assert_eq!(refine_long_edges(&mut m, f32::NAN, 10, |_| true), 0);
        assert_eq!(refine_long_edges(&mut m, 0.0, 10, |_| true), 0);
        assert_eq!(m, before);
        assert_eq!(refine_long_edges(&mut m, 1e-4, 7, |_| true), 7);
        assert_eq!(m.vertex_count(), before.vertex_count() + 7);
    }

    #[test]
    fn a_triangle_naming_a_vertex_twice_is_refined_and_a_bad_index_is_left_alone() {
        // A plane of 18 triangles and one that names vertex 0 twice, on the edge (0, 1).
        let mut m = grid_plane(3, 3, 1.0, 0.0, 0);
        m.triangles.push([0, 0, 1]);
        let area_before = area(&m);
        let added = refine_long_edges(&mut m, 0.2, usize::MAX, |_| true);
        assert!(added > 0);
        assert!((area(&m) - area_before).abs() < 1e-5);
        for t in &m.triangles {
            let c = t.map(|v| m.positions[v as usize]);
            for e in 0..3 {
                assert!(c[e].distance(c[(e + 1) % 3]) <= 0.2 + 1e-6);
            }
        }
        // A vertex index out of range: nothing is refined, nothing panics.
        let mut bad = grid_plane(3, 3, 1.0, 0.0, 0);
        bad.triangles.push([0, 1, 99]);
        let before = bad.clone();
        assert_eq!(refine_long_edges(&mut bad, 0.2, usize::MAX, |_| true), 0);
        assert_eq!(bad, before);
    }
}
