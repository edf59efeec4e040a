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
    let active: Vec<usize> = (0..mesh.triangles.len())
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
    // Whether a triangle is active, and the last pass that split it (each is split at most
    // once per pass), kept across passes.
    let m = mesh.triangles.len();
    let mut is_active = Vec::with_capacity(m + 2 * room);
    is_active.resize(m, false);
    for &f in &active {
        is_active[f] = true;
    }
    let mut touched = Vec::with_capacity(m + 2 * room);
    touched.resize(m, 0u32);
    let mut pass = 0u32;
    // The long edges of the active triangles, longest first, each once (`edge_key`). An
    // edge that is not split keeps its end points and so its length, and stays an edge of
    // an active triangle (the pieces of an active triangle are active): it is carried to
    // the next pass unmeasured, and only the edges that splits make are measured.
    let mut candidates: Vec<u128> = Vec::new();
    // The long edges measured this pass, sorted, and the buffer swapped with
    // `candidates`: the merge's output at the start of a pass, the keys the pass carries
    // at its end.
    let mut fresh: Vec<u128> = Vec::new();
    let mut carried: Vec<u128> = Vec::new();
    let mut faces: Vec<u32> = Vec::new();
    // Per triangle, the last edge query that found it at the edge's second end.
    let mut at_b: Vec<u32> = Vec::new();
    let mut query = 0u32;
    // Per vertex, the last pass that listed it among the end points to measure.
    let mut marked: Vec<u32> = Vec::new();
    let mut ends: Vec<u32> = Vec::new();
    // The edges to measure: at first every edge of the active triangles, then those that
    // the last pass made edges of active triangles (some twice).
    let mut edges: Vec<(u32, u32)> = Vec::with_capacity(3 * active.len());
    for &f in &active {
        let t = mesh.triangles[f];
        edges.extend((0..3).map(|e| (t[e], t[(e + 1) % 3])));
    }
    let mut lengths: Vec<f32> = Vec::new();
    loop {
        // The end points, each once, handed to the guide first; then the edges measured
        // at once.
        ends.clear();
        marked.resize(mesh.positions.len(), u32::MAX);
        for &(a, b) in &edges {
            for v in [a, b] {
                if std::mem::replace(&mut marked[v as usize], pass) != pass {
                    ends.push(v);
                }
            }
        }
        guide.prepare(mesh, &ends);
        guide.lengths(mesh, &edges, &mut lengths);
        fresh.clear();
        for (&(a, b), &l) in edges.iter().zip(&lengths) {
            let l2 = if l.is_finite() { l * l } else { 0.0 };
            if l2 > limit2 {
                fresh.push(edge_key(l2, a.min(b), a.max(b)));
            }
        }
        // Longest first; ties by vertex ids, so the result does not depend on the order.
        // (Equal keys are equal entries, so an unstable sort gives the same order.)
        fresh.sort_unstable();
        merge_distinct(&candidates, &fresh, &mut carried);
        std::mem::swap(&mut candidates, &mut carried);
        if candidates.is_empty() || added >= max_new_vertices {
            return added;
        }
        pass += 1;
        edges.clear();
        carried.clear();
        let mut split_any = false;
        for (i, &key) in candidates.iter().enumerate() {
            if added >= max_new_vertices {
                carried.extend_from_slice(&candidates[i..]);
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
            if faces.is_empty() {
                continue; // no longer an edge of the mesh
            }
            if faces.iter().any(|&f| touched[f as usize] == pass) {
                carried.push(key); // a neighbour changed this pass; the edge comes back
                continue;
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
                let g = (mesh.triangles.len() - 1) as u32;
                // f keeps p and s and gains m; g takes q from f and shares s and m.
                for x in vt.row_mut(q).iter_mut() {
                    if *x == f {
                        *x = g;
                    }
                }
                vt.row_mut(s).push(g);
                vt.row_mut(m).extend([f, g]);
                let was_active = is_active[f as usize];
                let keep = was_active || guide.select(mesh, [p, m, s]);
                is_active[f as usize] = keep;
                let keep_g = keep || guide.select(mesh, [m, q, s]);
                is_active.push(keep_g);
                // The edges now of an active triangle and not measured before: those at
                // m, the old ones of a triangle that was not active, and the split edge
                // itself where a triangle that names a vertex twice had it twice.
                let again = |x: u32, y: u32| !was_active || (x.min(y), x.max(y)) == (a, b);
                if keep {
                    edges.extend([(p, m), (m, s)]);
                    if again(s, p) {
                        edges.push((s, p));
                    }
                }
                if keep_g {
                    edges.push((m, q));
                    if !keep {
                        edges.push((s, m));
                    }
                    if again(q, s) {
                        edges.push((q, s));
                    }
                }
            }
        }
        std::mem::swap(&mut candidates, &mut carried);
        if !split_any {
            return added;
        }
    }
}

/// `a` and `b` (each ascending) merged into `out`, ascending, each key once.
fn merge_distinct(a: &[u128], b: &[u128], out: &mut Vec<u128>) {
    out.clear();
    out.reserve(a.len() + b.len());
    let (mut i, mut j) = (0, 0);
    while i < a.len() || j < b.len() {
        let x = if j == b.len() || (i < a.len() && a[i] <= b[j]) {
            i += 1;
            a[i - 1]
        } else {
            j += 1;
            b[j - 1]
        };
        if out.last() != Some(&x) {
            out.push(x);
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

    /// The pass rule as the module states it, measured from scratch every pass: every
    /// edge of every active triangle measured, the long ones sorted longest first (ties by
    /// end points) and split in that order unless a triangle on the edge was split
    /// earlier in the pass; the pieces of an active triangle are active.
    fn refine_by_the_rule(
        mesh: &mut TriMesh,
        max_edge: f32,
        budget: usize,
        select: impl Fn([Vec3; 3]) -> bool,
        length: impl Fn(Vec3, Vec3) -> f32,
    ) -> usize {
        let corners = |m: &TriMesh, t: [u32; 3]| t.map(|v| m.positions[v as usize]);
        let sorted = |t: [u32; 3], e: usize| (t[e].min(t[(e + 1) % 3]), t[e].max(t[(e + 1) % 3]));
        let mut active: Vec<bool> = mesh
            .triangles
            .iter()
            .map(|&t| select(corners(mesh, t)))
            .collect();
        let mut added = 0;
        loop {
            let mut long: Vec<(f32, u32, u32)> = Vec::new();
            for (f, &t) in mesh.triangles.iter().enumerate() {
                for e in (0..3).filter(|_| active[f]) {
                    let (a, b) = sorted(t, e);
                    let l = length(mesh.positions[a as usize], mesh.positions[b as usize]);
                    let l2 = if l.is_finite() { l * l } else { 0.0 };
                    if l2 > max_edge * max_edge {
                        long.push((l2, a, b));
                    }
                }
            }
            long.sort_by(|x, y| y.0.total_cmp(&x.0).then((x.1, x.2).cmp(&(y.1, y.2))));
            long.dedup();
            if long.is_empty() || added >= budget {
                return added;
            }
            let mut touched = vec![false; mesh.triangles.len()];
            let mut split_any = false;
            for (_, a, b) in long {
                if added >= budget {
                    break;
                }
                let faces: Vec<usize> = (0..mesh.triangles.len())
                    .filter(|&f| (0..3).any(|e| sorted(mesh.triangles[f], e) == (a, b)))
                    .collect();
                if faces.is_empty() || faces.iter().any(|&f| touched[f]) {
                    continue;
                }
                let m = mesh.positions.len() as u32;
                mesh.positions
                    .push(0.5 * (mesh.positions[a as usize] + mesh.positions[b as usize]));
                added += 1;
                split_any = true;
                for f in faces {
                    let t = mesh.triangles[f];
                    let r = (0..3).find(|&e| sorted(t, e) == (a, b)).unwrap_or(0);
                    let (p, q, s) = (t[r], t[(r + 1) % 3], t[(r + 2) % 3]);
                    mesh.triangles[f] = [p, m, s];
                    mesh.triangles.push([m, q, s]);
                    touched[f] = true;
                    touched.push(true);
                    let keep = active[f] || select(corners(mesh, [p, m, s]));
                    active[f] = keep;
                    active.push(keep || select(corners(mesh, [m, q, s])));
                }
            }
            if !split_any {
                return added;
            }
        }
    }

    /// Triangles as a sorted list, each rotated to start at its smallest index (the
    /// order in which an edge's triangles are split only renumbers the pieces).
    fn triangle_set(m: &TriMesh) -> Vec<[u32; 3]> {
        let mut t: Vec<[u32; 3]> = m
            .triangles
            .iter()
            .map(|t| {
                let r = (0..3).min_by_key(|&e| t[e]).unwrap_or(0);
                [t[r], t[(r + 1) % 3], t[(r + 2) % 3]]
            })
            .collect();
        t.sort_unstable();
        t
    }

    #[test]
    fn carrying_unsplit_edges_gives_what_measuring_every_pass_gives() {
        // A bump stretches edges near one pole, so lengths differ from the positions'
        // and passes leave many long edges unsplit; a partial selection makes the active
        // set grow through splits. A plane with a third triangle on one interior edge
        // (non-manifold) and one naming a vertex twice covers the other edge kinds.
        let bump = |p: Vec3| p + 1.5 * (-(p - Vec3::Z).length_squared() / 0.2).exp() * p;
        let length = |a: Vec3, b: Vec3| bump(a).distance(bump(b));
        let mut plane = grid_plane(5, 5, 1.0, 0.0, 0);
        let apex = plane.positions.len() as u32;
        plane.positions.push(Vec3::new(0.4, 0.4, 0.5));
        let [a, b, _] = plane.triangles[12];
        plane.triangles.push([a, b, apex]);
        plane.triangles.push([a, a, b]);
        for (mesh, max_edge, select) in [
            (
                icosphere(1.0, 2),
                0.2,
                (|c: [Vec3; 3]| c[0].z > -0.3) as fn([Vec3; 3]) -> bool,
            ),
            (plane, 0.08, |c: [Vec3; 3]| c[0].x < 0.6),
        ] {
            for budget in [usize::MAX, 60, 7] {
                let (mut fast, mut rule) = (mesh.clone(), mesh.clone());
                let added =
                    refine_long_edges_by(&mut fast, max_edge, budget, select, |_, a, _, b| {
                        length(a, b)
                    });
                let expected = refine_by_the_rule(&mut rule, max_edge, budget, select, length);
                assert!(added > 0);
                assert_eq!(added, expected, "budget {budget}");
                let bits = |m: &TriMesh| {
                    m.positions
                        .iter()
                        .map(|p| p.to_array().map(f32::to_bits))
                        .collect::<Vec<_>>()
                };
                assert_eq!(bits(&fast), bits(&rule), "budget {budget}");
                assert_eq!(triangle_set(&fast), triangle_set(&rule), "budget {budget}");
            }
        }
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
