//! Where a stamp lands on a target (§5.2's Π) and the stamp coordinates of each target
//! vertex there (ARCHITECTURE.md D7).
//!
//! Two ways, both giving for each vertex of the region its stamp-plane coordinates, the
//! rotation that carries the placed stamp frame to it, and a smoothed target normal:
//!
//! - **Projection** (a paste that keeps the clip's own orientation): coordinates are the
//!   orthogonal projection on the placed stamp's plane, the rotation is the identity. Exact
//!   on a plane; on a curved target the footprint projects through the surface.
//! - **Surface** (a paste placed on the surface, the default with a paste point): the
//!   footprint grows over the surface from the target point nearest the placed stamp origin,
//!   and coordinates come from a discrete exponential map (Schmidt, Grimm, Wyvill 2006):
//!   each vertex's coordinates are its neighbours' plus the edge projected on their tangent
//!   planes, whose frames are the seed frame carried by the rotation between the seed's
//!   normal and theirs (parallel transport along a great circle on a sphere). The footprint
//!   wraps a sphere, a head or a wall, and on a plane it is the projection.
//!
//! Normals are smoothed over a quarter of the placed stamp's size, so the target's own
//! detail under the stamp (ripples, a rough wall) neither turns the displacement nor
//! stretches the footprint, while the large-scale shape (a head) is followed.
//!
//! Degenerate cases: an empty region gives an empty footprint (the caller reports it); a
//! zero normal falls back to the seed's; vertices reached through zero-length edges take
//! their neighbour's coordinates.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use glam::{Mat2, Quat, Vec2, Vec3, Vec3A};
use rayon::prelude::*;

use super::paste::Placed;
use crate::mesh::{measures, Aabb, TriMesh, VertexAdjacency};

/// Per vertex of a target mesh: where the stamp is there.
#[derive(Debug, Clone)]
pub struct Footprint {
    /// Stamp-plane coordinates (u, v) of the vertex, `None` outside the region.
    pub coords: Vec<Option<Vec2>>,
    /// Rotation from the placed stamp frame at its origin to the frame at the vertex.
    pub transport: Vec<Quat>,
    /// Smoothed target normal at the vertex (zero outside the region).
    pub normal: Vec<Vec3>,
}

impl Footprint {
    /// No vertex of `n` in the region, with room for `room` vertices (those refinement
    /// may add), so that the arrays are not moved as it adds them.
    fn empty(n: usize, room: usize) -> Self {
        fn filled<T: Clone>(x: T, n: usize, room: usize) -> Vec<T> {
            let mut v = Vec::with_capacity(room.max(n));
            v.resize(n, x);
            v
        }
        Self {
            coords: filled(None, n, room),
            transport: filled(Quat::IDENTITY, n, room),
            normal: filled(Vec3::ZERO, n, room),
        }
    }

    /// Records vertex `new`, made at the midpoint of edge (a, b), by interpolation.
    pub fn split(&mut self, new: u32, a: u32, b: u32) {
        let (a, b, new) = (a as usize, b as usize, new as usize);
        if self.coords.len() <= new {
            self.coords.resize(new + 1, None);
            self.transport.resize(new + 1, Quat::IDENTITY);
            self.normal.resize(new + 1, Vec3::ZERO);
        }
        self.coords[new] = match (self.coords[a], self.coords[b]) {
            (Some(x), Some(y)) => Some(0.5 * (x + y)),
            _ => None,
        };
        self.transport[new] = self.transport[a].slerp(self.transport[b], 0.5);
        self.normal[new] = (self.normal[a] + self.normal[b]).normalize_or_zero();
    }

    /// The vertices in the region.
    pub fn vertices(&self) -> impl Iterator<Item = (usize, Vec2)> + '_ {
        self.coords
            .iter()
            .enumerate()
            .filter_map(|(v, c)| c.map(|c| (v, c)))
    }

    /// The stamp-plane coordinates of triangle `t`'s corners, when all three are in the
    /// region.
    pub fn corners(&self, t: [u32; 3]) -> Option<[Vec2; 3]> {
        let at = |v: u32| self.coords.get(v as usize).copied().flatten();
        Some([at(t[0])?, at(t[1])?, at(t[2])?])
    }

    /// Whether no vertex is in the region (the stamp lands on nothing).
    pub fn is_empty(&self) -> bool {
        self.coords.iter().all(Option::is_none)
    }
}

/// A distance in a priority queue (smallest first).
#[derive(PartialEq)]
struct Near(f32, u32);

impl Eq for Near {}

impl Ord for Near {
    fn cmp(&self, o: &Self) -> Ordering {
        o.0.total_cmp(&self.0).then(o.1.cmp(&self.1))
    }
}

impl PartialOrd for Near {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}

/// The closest point of `mesh` to `q`: (triangle, point, distance); of several equally
/// close triangles the first. Blocks of triangles are searched on several threads, each
/// skipping the triangles whose box is farther than its best so far, and the blocks'
/// answers are compared by (distance, triangle), so the answer is the one a single scan
/// gives. A triangle whose distance is NaN is never the answer.
pub fn closest_point(mesh: &TriMesh, q: Vec3) -> Option<(usize, Vec3, f32)> {
    least_over_blocks(
        mesh.triangle_count(),
        |range| closest_in(mesh, q, range),
        |&(t, _, d)| (d, t),
    )
    .map(|(t, p, d)| (t, p, d.sqrt()))
}

/// Triangles per block of a scan over a whole mesh split between threads.
pub(crate) const SCAN_BLOCK: usize = 4096;

/// The least by `key` of `best_in`'s answers for the blocks of [`SCAN_BLOCK`] of `n`
/// triangles, searched on several threads: with a key that ends in the triangle, the
/// answer of one scan whatever the thread count.
fn least_over_blocks<T: Send, K: PartialOrd>(
    n: usize,
    best_in: impl Fn(std::ops::Range<usize>) -> Option<T> + Sync,
    key: impl Fn(&T) -> K + Sync,
) -> Option<T> {
    (0..n.div_ceil(SCAN_BLOCK))
        .into_par_iter()
        .filter_map(|b| best_in(b * SCAN_BLOCK..((b + 1) * SCAN_BLOCK).min(n)))
        .reduce_with(|x, y| if key(&y) < key(&x) { y } else { x })
}

/// [`closest_point`] among the triangles `range`, with the squared distance.
fn closest_in(
    mesh: &TriMesh,
    q: Vec3,
    range: std::ops::Range<usize>,
) -> Option<(usize, Vec3, f32)> {
    let mut best: Option<(usize, Vec3, f32)> = None;
    for t in range {
        // A triangle whose box is farther than the best so far cannot be nearer (with a
        // margin far above the rounding of either distance), so the answer is the same.
        // (The box from the corners loaded one by one: built from an array of them, its
        // loads waited on the array's stores.)
        if let Some(b) = best {
            let [i, j, k] = mesh.triangles[t].map(|v| Vec3A::from(mesh.positions[v as usize]));
            let (lo, hi) = (i.min(j).min(k), i.max(j).max(k));
            let q = Vec3A::from(q);
            let gap = (lo - q).max(q - hi).max(Vec3A::ZERO);
            if gap.length_squared() * (1.0 - 1e-5) > b.2 {
                continue;
            }
        }
        let p = measures::closest_point_on_triangle(q, mesh.corners(t));
        let d = p.distance_squared(q);
        if !d.is_nan() && best.is_none_or(|b| d < b.2) {
            best = Some((t, p, d));
        }
    }
    best
}

/// Vertices within `radius` of the seeds along the surface (Dijkstra over edges), in the
/// order reached, with their distances. Seeds are (vertex, initial distance).
fn grow(
    adj: &VertexAdjacency,
    positions: &[Vec3],
    seeds: &[(u32, f32)],
    radius: f32,
) -> Vec<(u32, f32)> {
    let mut dist = vec![f32::INFINITY; positions.len()];
    let mut heap = BinaryHeap::new();
    for &(v, d) in seeds {
        if d < dist[v as usize] {
            dist[v as usize] = d;
            heap.push(Near(d, v));
        }
    }
    let mut done = vec![false; positions.len()];
    let mut order = Vec::new();
    while let Some(Near(d, v)) = heap.pop() {
        if done[v as usize] || d > radius {
            continue;
        }
        done[v as usize] = true;
        order.push((v, d));
        let p = positions[v as usize];
        for &w in adj.of(v as usize) {
            let nd = d + p.distance(positions[w as usize]);
            if nd < dist[w as usize] && nd <= radius {
                dist[w as usize] = nd;
                heap.push(Near(nd, w));
            }
        }
    }
    order
}

/// Area-weighted vertex normals smoothed `steps` times over the region (each step averages
/// a vertex with its neighbours in the region), dense over the mesh.
///
/// Only the region is touched: its raw normals are summed over the triangles at it in
/// ascending order (the sums of [`measures::vertex_normals`], bit for bit), and the steps
/// run over a compact copy of the region's inner adjacency, neighbours in `adj`'s order.
fn smoothed_normals(
    mesh: &TriMesh,
    adj: &VertexAdjacency,
    region: &[(u32, f32)],
    steps: usize,
) -> Vec<Vec3> {
    const OUTSIDE: u32 = u32::MAX;
    let mut local = vec![OUTSIDE; mesh.vertex_count()];
    for (i, &(v, _)) in region.iter().enumerate() {
        local[v as usize] = i as u32;
    }
    let mut sum = vec![Vec3::ZERO; region.len()];
    for (t, tri) in mesh.triangles.iter().enumerate() {
        if tri.iter().all(|&v| local[v as usize] == OUTSIDE) {
            continue;
        }
        let c = measures::triangle_cross(mesh.corners(t));
        for &v in tri {
            if let Some(s) = sum.get_mut(local[v as usize] as usize) {
                *s += c;
            }
        }
    }
    // Vec3A: the same per-component IEEE operations in the same order as Vec3, so the same
    // bits, one SIMD instruction each (a fifth faster).
    let mut n: Vec<Vec3A> = sum
        .iter()
        .map(|s| Vec3A::from(s.normalize_or_zero()))
        .collect();
    let mut offsets = Vec::with_capacity(region.len() + 1);
    let mut inner = Vec::new();
    offsets.push(0u32);
    for &(v, _) in region {
        inner.extend(
            adj.of(v as usize)
                .iter()
                .map(|&w| local[w as usize])
                .filter(|&l| l != OUTSIDE),
        );
        offsets.push(inner.len() as u32);
    }
    smooth_rows(&mut n, &offsets, &inner, steps);
    let mut out = vec![Vec3::ZERO; mesh.vertex_count()];
    for (&(v, _), ni) in region.iter().zip(n) {
        out[v as usize] = Vec3::from(ni);
    }
    out
}

/// `steps` smoothing steps over the rows `inner[offsets[i]..offsets[i + 1]]`: each value
/// becomes the normalised sum of itself and its row, in row order. A large region's rows
/// are split between threads; each value is computed alike whatever the split.
fn smooth_rows(n: &mut Vec<Vec3A>, offsets: &[u32], inner: &[u32], steps: usize) {
    const ROWS: usize = 1024;
    let mut next = n.clone();
    for _ in 0..steps {
        let prev: &[Vec3A] = n;
        let step = |(c, out): (usize, &mut [Vec3A])| {
            for (k, o) in out.iter_mut().enumerate() {
                let i = c * ROWS + k;
                let mut s = prev[i];
                for &j in &inner[offsets[i] as usize..offsets[i + 1] as usize] {
                    s += prev[j as usize];
                }
                *o = s.normalize_or_zero();
            }
        };
        if next.len() > 2 * ROWS {
            next.par_chunks_mut(ROWS).enumerate().for_each(step);
        } else {
            next.chunks_mut(ROWS).enumerate().for_each(step);
        }
        std::mem::swap(n, &mut next);
    }
}

/// The normals within geodesic distance `reach` of `point` (on triangle `tri`), smoothed
/// over `rho`, blended at `point` by its barycentric coordinates (not normalised).
fn smoothed_at(
    mesh: &TriMesh,
    adj: &VertexAdjacency,
    tri: usize,
    point: Vec3,
    reach: f32,
    rho: f32,
) -> Vec3 {
    let region = grow(adj, &mesh.positions, &seeds_at(mesh, tri, point), reach);
    let edge = median_edge(adj, &mesh.positions, &region);
    let normals = smoothed_normals(mesh, adj, &region, steps_for(rho, edge));
    blend_at(mesh, tri, point, &normals)
}

/// The per-vertex `values` of triangle `tri`'s corners blended at `point` by its
/// barycentric coordinates.
fn blend_at(mesh: &TriMesh, tri: usize, point: Vec3, values: &[Vec3]) -> Vec3 {
    let corners = mesh.triangles[tri];
    let w = measures::barycentric(point, mesh.corners(tri));
    let mut n = Vec3::ZERO;
    for k in 0..3 {
        n += w[k] * values[corners[k] as usize];
    }
    n
}

/// Smoothing steps for a radius: diffusion spreads about √steps edges.
fn steps_for(radius: f32, edge: f32) -> usize {
    if edge <= 0.0 || !radius.is_finite() {
        return 0;
    }
    ((radius / edge).powi(2).ceil() as usize).clamp(1, 64)
}

/// Median edge length around the given vertices.
fn median_edge(adj: &VertexAdjacency, positions: &[Vec3], region: &[(u32, f32)]) -> f32 {
    let mut l: Vec<f32> = region
        .iter()
        .take(2000)
        .flat_map(|&(v, _)| {
            adj.of(v as usize)
                .iter()
                .map(move |&w| positions[v as usize].distance(positions[w as usize]))
        })
        .collect();
    if l.is_empty() {
        return 0.0;
    }
    let k = l.len() / 2;
    *l.select_nth_unstable_by(k, f32::total_cmp).1
}

/// The footprint by orthogonal projection on the placed stamp's plane: the vertices reached
/// from the target vertex nearest the placed origin through vertices over the stamp's
/// extent (ARCHITECTURE.md D7: walking the extent, not the coverage, finds a ring-shaped
/// crown whole around its uncovered crater).
pub(super) fn projected(
    mesh: &TriMesh,
    adj: &VertexAdjacency,
    p: &Placed,
    room: usize,
) -> Footprint {
    let mut fp = Footprint::empty(mesh.vertex_count(), room);
    let origin = p.placed_origin();
    let Some(start) = (0..mesh.vertex_count()).min_by(|&a, &b| {
        mesh.positions[a]
            .distance_squared(origin)
            .total_cmp(&mesh.positions[b].distance_squared(origin))
    }) else {
        return fp;
    };
    let mut seen = vec![false; mesh.vertex_count()];
    let mut queue = vec![start as u32];
    seen[start] = true;
    let mut k = 0;
    while k < queue.len() {
        let v = queue[k] as usize;
        k += 1;
        for &w in adj.of(v) {
            if !seen[w as usize] && p.over_extent(mesh.positions[w as usize]) {
                seen[w as usize] = true;
                queue.push(w);
            }
        }
    }
    let region: Vec<(u32, f32)> = queue
        .iter()
        .copied()
        .filter(|&v| p.over_extent(mesh.positions[v as usize]))
        .map(|v| (v, 0.0))
        .collect();
    let edge = median_edge(adj, &mesh.positions, &region);
    let normals = smoothed_normals(mesh, adj, &region, steps_for(p.smoothing_radius(), edge));
    for &(v, _) in &region {
        fp.coords[v as usize] = Some(p.to_stamp(mesh.positions[v as usize]).truncate());
        fp.normal[v as usize] = normals[v as usize];
    }
    fp
}

/// A layer's footprint over the surface before its normals are smoothed: the seed (the
/// target point nearest the placed origin) and the region within the stamp's radius plus
/// the smoothing radius of it, in Dijkstra order.
struct SurfaceRegion {
    tri: usize,
    seed: Vec3,
    region: Vec<(u32, f32)>,
    steps: usize,
}

/// The footprints over the surface of placed stamps, each from the target point nearest
/// its placed origin, by a discrete exponential map; `None` for a stamp with no target
/// point within `reach` of its placed origin.
///
/// Stamps whose normals are smoothed by the same number of steps (the two clip frames of a
/// blend, nearly always) share one smoothing over the union of their regions
/// (ARCHITECTURE.md D7): each region then sees the other's vertices near its border, and
/// the smoothing is done once instead of once per stamp. A lone stamp's region is its own.
pub(super) fn on_surface(
    mesh: &TriMesh,
    adj: &VertexAdjacency,
    placed: &[(&Placed, f32)],
    room: usize,
) -> Vec<Option<Footprint>> {
    let regions: Vec<Option<SurfaceRegion>> = placed
        .par_iter()
        .map(|&(p, reach)| surface_region(mesh, adj, p, reach))
        .collect();
    // One smoothed field per distinct step count, over the union of its regions.
    let mut steps: Vec<usize> = regions.iter().flatten().map(|r| r.steps).collect();
    steps.sort_unstable();
    steps.dedup();
    let fields: Vec<Vec<Vec3>> = steps
        .iter()
        .map(|&k| {
            let union = union_of(
                mesh.vertex_count(),
                regions.iter().flatten().filter(|r| r.steps == k),
            );
            smoothed_normals(mesh, adj, &union, k)
        })
        .collect();
    placed
        .par_iter()
        .zip(&regions)
        .map(|(&(p, _), r)| {
            let r = r.as_ref()?;
            let k = steps.binary_search(&r.steps).ok()?;
            exponential_map(mesh, adj, p, r, &fields[k], room)
        })
        .collect()
}

/// The seed and region of `p`'s footprint over the surface, `None` when no target point
/// lies within `reach` of the placed origin.
fn surface_region(
    mesh: &TriMesh,
    adj: &VertexAdjacency,
    p: &Placed,
    reach: f32,
) -> Option<SurfaceRegion> {
    let (tri, seed, d) = closest_point(mesh, p.placed_origin())?;
    if d > reach {
        return None;
    }
    let rho = p.smoothing_radius();
    let region = grow(
        adj,
        &mesh.positions,
        &seeds_at(mesh, tri, seed),
        p.radius() + rho,
    );
    let edge = median_edge(adj, &mesh.positions, &region);
    Some(SurfaceRegion {
        tri,
        seed,
        steps: steps_for(rho, edge),
        region,
    })
}

/// The corners of triangle `tri`, each at its distance from `point`: the seeds of a
/// region grown from a point on the triangle.
fn seeds_at(mesh: &TriMesh, tri: usize, point: Vec3) -> Vec<(u32, f32)> {
    mesh.triangles[tri]
        .iter()
        .map(|&v| (v, mesh.positions[v as usize].distance(point)))
        .collect()
}

/// The vertices of several regions, each once, in the order first met.
fn union_of<'a>(n: usize, regions: impl Iterator<Item = &'a SurfaceRegion>) -> Vec<(u32, f32)> {
    let mut seen = vec![false; n];
    let mut union = Vec::new();
    for r in regions {
        for &(v, d) in &r.region {
            if !std::mem::replace(&mut seen[v as usize], true) {
                union.push((v, d));
            }
        }
    }
    union
}

/// The footprint of `p` over region `r`: coordinates by the discrete exponential map,
/// vertex by vertex in Dijkstra order, with frames carried by the smoothed `normals`.
fn exponential_map(
    mesh: &TriMesh,
    adj: &VertexAdjacency,
    p: &Placed,
    r: &SurfaceRegion,
    normals: &[Vec3],
    room: usize,
) -> Option<Footprint> {
    let (region, seed) = (&r.region, r.seed);
    let n_seed = blend_at(mesh, r.tri, seed, normals).normalize_or(p.normal());
    let mut fp = Footprint::empty(mesh.vertex_count(), room);
    // Seed tangent basis, and the map from it to stamp coordinates.
    let e1 = (p.axis_u() - p.axis_u().dot(n_seed) * n_seed)
        .normalize_or(n_seed.any_orthonormal_vector());
    let e2 = n_seed.cross(e1);
    let (au, av) = (p.axis_u(), p.axis_v());
    let m = Mat2::from_cols(
        Vec2::new(au.dot(e1), au.dot(e2)),
        Vec2::new(av.dot(e1), av.dot(e2)),
    );
    if m.determinant().abs() < 1e-12 {
        return None;
    }
    let m_inv = m.inverse();
    let c_seed = p.to_stamp(seed).truncate();
    // The exponential map in the seed basis, vertex by vertex in Dijkstra order.
    let mut dem: Vec<Option<Vec2>> = vec![None; mesh.vertex_count()];
    let frame = |v: usize| -> (Quat, Vec3, Vec3) {
        let n = if normals[v] == Vec3::ZERO {
            n_seed
        } else {
            normals[v]
        };
        let q = Quat::from_rotation_arc(n_seed, n);
        (q, q * e1, q * e2)
    };
    for &(v, _) in region {
        let vi = v as usize;
        let pv = mesh.positions[vi];
        let mut sum = Vec2::ZERO;
        let mut wsum = 0.0;
        for &u in adj.of(vi) {
            let Some(du) = dem[u as usize] else { continue };
            let (_, f1, f2) = frame(u as usize);
            let e = pv - mesh.positions[u as usize];
            let wgt = 1.0 / (e.length() + 1e-12);
            sum += wgt * (du + Vec2::new(e.dot(f1), e.dot(f2)));
            wsum += wgt;
        }
        let here = if wsum > 0.0 {
            sum / wsum
        } else {
            // A seed corner: straight from the seed point.
            let e = pv - seed;
            Vec2::new(e.dot(e1), e.dot(e2))
        };
        dem[vi] = Some(here);
        fp.coords[vi] = Some(c_seed + m_inv * here);
        fp.transport[vi] = frame(vi).0;
        fp.normal[vi] = if normals[vi] == Vec3::ZERO {
            n_seed
        } else {
            normals[vi]
        };
    }
    Some(fp)
}

/// The target's normal at `point` (on triangle `tri`), smoothed over `radius` as footprints
/// smooth it: the direction a stamp placed there is turned to. Detail finer than the
/// radius (a ripple) does not tilt it; shape coarser than it (a head) does.
pub fn surface_normal(
    mesh: &TriMesh,
    adj: &VertexAdjacency,
    tri: usize,
    point: Vec3,
    radius: f32,
) -> Vec3 {
    let n = smoothed_at(mesh, adj, tri, point, 2.0 * radius.max(1e-12), radius);
    let face = measures::triangle_cross(mesh.corners(tri)).normalize_or_zero();
    n.normalize_or(face)
}

/// The intersection of the line `from + s·dir` with `mesh` nearest `from`, within `|s| ≤
/// reach` (brute force over the triangles).
pub fn along_line(mesh: &TriMesh, from: Vec3, dir: Vec3, reach: f32) -> Option<Vec3> {
    let d = dir.normalize_or_zero();
    if d == Vec3::ZERO {
        return None;
    }
    // A crossing within `reach` lies in the segment's box: a triangle whose box, grown far
    // beyond the slack and the rounding of a crossing, misses it is not tested. (Only a
    // triangle nearly parallel to the line, whose crossing is rounding noise, could have
    // passed the test from farther away.)
    let segment = Aabb::from_points(&[from - reach * d, from + reach * d])
        .grown(1e-4 * (from.abs().max_element() + reach));
    // The nearest crossing, of equally near ones the first triangle's.
    let nearest_in = |range: std::ops::Range<usize>| {
        let mut best: Option<(f32, usize)> = None;
        for t in range {
            let c = mesh.corners(t);
            let bx = Aabb::from_points(&c);
            if !bx
                .grown(1e-2 * (bx.max - bx.min).max_element())
                .overlaps(&segment)
            {
                continue;
            }
            let Some(along) = measures::line_triangle(from, d, c, 1e-20, 1e-6) else {
                continue;
            };
            if along.abs() <= reach && best.is_none_or(|(b, _)| along.abs() < b.abs()) {
                best = Some((along, t));
            }
        }
        best
    };
    least_over_blocks(mesh.triangle_count(), nearest_in, |&(s, t)| (s.abs(), t))
        .map(|(s, _)| from + s * d)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::icosphere;

    /// `mesh` with its triangles listed `n` times over.
    fn repeated(mesh: &TriMesh, n: usize) -> TriMesh {
        TriMesh {
            triangles: mesh.triangles.repeat(n),
            ..mesh.clone()
        }
    }

    #[test]
    fn the_closest_point_is_the_brute_force_one() {
        // Every triangle tested, no box skipped: the oracle.
        let oracle = |mesh: &TriMesh, q: Vec3| {
            let mut best: Option<(usize, Vec3, f32)> = None;
            for t in 0..mesh.triangle_count() {
                let p = measures::closest_point_on_triangle(q, mesh.corners(t));
                let d = p.distance_squared(q);
                if best.is_none_or(|b| d < b.2) {
                    best = Some((t, p, d));
                }
            }
            best.map(|(t, p, d)| (t, p, d.sqrt()))
        };
        let mut mesh = icosphere(1.0, 3);
        for p in &mut mesh.positions {
            *p *= 1.0 + 0.2 * (5.0 * p.x).sin() * (3.0 * p.y).cos();
        }
        // Points inside, outside, on the surface and at a vertex.
        let mut queries = vec![Vec3::ZERO, mesh.positions[7], Vec3::splat(3.0)];
        for k in 0..200 {
            let a = k as f32 * 0.731;
            let r = 0.2 + 0.01 * k as f32;
            queries.push(Vec3::new(r * a.cos(), r * a.sin(), r * (1.7 * a).sin()));
        }
        for &q in &queries {
            assert_eq!(closest_point(&mesh, q), oracle(&mesh, q), "at {q}");
        }
        // The triangles four times over: two blocks of the scan, every answer tied with
        // copies in both, and the first copy is the answer.
        let copies = repeated(&mesh, 4);
        assert!(copies.triangle_count() > SCAN_BLOCK);
        for &q in &queries {
            let got = closest_point(&copies, q);
            assert_eq!(got, oracle(&copies, q), "at {q}");
            assert!(got.is_some_and(|(t, ..)| t < mesh.triangle_count()));
        }
        assert_eq!(closest_point(&TriMesh::default(), Vec3::ZERO), None);
    }

    #[test]
    fn the_crossing_along_a_line_is_the_brute_force_one() {
        let oracle = |mesh: &TriMesh, from: Vec3, dir: Vec3, reach: f32| {
            let d = dir.normalize_or_zero();
            let mut best: Option<f32> = None;
            for t in 0..mesh.triangle_count() {
                let Some(s) = measures::line_triangle(from, d, mesh.corners(t), 1e-20, 1e-6) else {
                    continue;
                };
                if s.abs() <= reach && best.is_none_or(|b| s.abs() < b.abs()) {
                    best = Some(s);
                }
            }
            best.map(|s| from + s * d)
        };
        let mut mesh = icosphere(1.0, 3);
        for p in &mut mesh.positions {
            *p *= 1.0 + 0.2 * (5.0 * p.x).sin() * (3.0 * p.y).cos();
        }
        let mut hits = 0;
        for k in 0..300 {
            let a = k as f32 * 0.731;
            let r = 0.2 + 0.006 * k as f32;
            let from = Vec3::new(r * a.cos(), r * a.sin(), r * (1.7 * a).sin());
            let dir = Vec3::new((2.3 * a).sin(), (1.1 * a).cos(), 0.4);
            // Short reaches (the paste's: a little more than twice the distance) and long.
            for reach in [0.01, 0.1, 0.5, 3.0] {
                let got = along_line(&mesh, from, dir, reach);
                assert_eq!(
                    got,
                    oracle(&mesh, from, dir, reach),
                    "from {from} reach {reach}"
                );
                hits += usize::from(got.is_some());
            }
        }
        assert!(
            hits > 200,
            "{hits} crossings: the lines should meet the surface"
        );
        // Over two blocks of the scan, with ties between the copies.
        let copies = repeated(&mesh, 4);
        assert!(copies.triangle_count() > SCAN_BLOCK);
        for k in 0..60 {
            let a = k as f32 * 0.731;
            let r = 0.2 + 0.03 * k as f32;
            let from = Vec3::new(r * a.cos(), r * a.sin(), r * (1.7 * a).sin());
            let dir = Vec3::new((2.3 * a).sin(), (1.1 * a).cos(), 0.4);
            for reach in [0.1, 3.0] {
                let got = along_line(&copies, from, dir, reach);
                assert_eq!(got, oracle(&copies, from, dir, reach), "from {from}");
            }
        }
        assert_eq!(along_line(&mesh, Vec3::ZERO, Vec3::ZERO, 1.0), None);
    }
}
