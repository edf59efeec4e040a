//! Compressed (CSR) incidence and adjacency of a triangle mesh.
//!
//! Rows are built per vertex in parallel chunks and concatenated in vertex order, so the
//! result does not depend on the thread count. Neighbours in a row are sorted by index.
//! Non-manifold edges are simply edges with more than two faces: they appear once in each
//! endpoint's row.

use rayon::prelude::*;

use super::TriMesh;
use crate::kept::zeroed;

/// Vertices handled by one parallel task.
pub(crate) const CHUNK: usize = 4096;

/// Below this many elements a pass runs on the calling thread: frames of a sequence are
/// already analysed in parallel, and splitting a small frame costs more than it saves.
pub(crate) const PAR_MIN: usize = 1 << 16;

/// Runs `f(chunk_index, chunk)` over `CHUNK`-sized pieces of `out`, in parallel when large.
pub(crate) fn for_chunks_mut<T: Send>(out: &mut [T], f: impl Fn(usize, &mut [T]) + Sync + Send) {
    if out.len() <= PAR_MIN {
        out.chunks_mut(CHUNK)
            .enumerate()
            .for_each(|(c, ch)| f(c, ch));
    } else {
        out.par_chunks_mut(CHUNK)
            .enumerate()
            .for_each(|(c, ch)| f(c, ch));
    }
}

/// `f(chunk_index)` for every `CHUNK`-sized piece of `0..n`, in order, in parallel when
/// `parallel`.
fn map_chunks<R: Send>(n: usize, parallel: bool, f: impl Fn(usize) -> R + Sync + Send) -> Vec<R> {
    let k = n.div_ceil(CHUNK);
    if !parallel {
        (0..k).map(f).collect()
    } else {
        (0..k).into_par_iter().map(f).collect()
    }
}

/// Vertex → incident triangles.
#[derive(Debug, Clone, Default)]
pub struct VertexTriangles {
    /// Row starts: the triangles of vertex `v` are `triangles[offsets[v]..offsets[v + 1]]`;
    /// `n + 1` entries for `n` vertices, starting at 0 (empty for a default value).
    pub offsets: Vec<u32>,
    /// Concatenated rows of triangle indices, ascending within each row; a vertex used by
    /// no triangle has an empty row.
    pub triangles: Vec<u32>,
}

impl VertexTriangles {
    /// Builds the incidence of `mesh` (one pass over the triangles).
    ///
    /// Panics if a triangle names a vertex out of range, which a [`TriMesh`] built by
    /// [`TriMesh::from_raw`] does not.
    pub fn build(mesh: &TriMesh) -> Self {
        Self::build_in(mesh, Self::default())
    }

    /// [`VertexTriangles::build`] in the arrays of `spare` (another mesh's incidence,
    /// whatever its size): a frame analysed after another reuses memory already mapped
    /// (ARCHITECTURE.md D24). The same result, and the same panic on a triangle naming a
    /// vertex out of range.
    pub fn build_in(mesh: &TriMesh, spare: Self) -> Self {
        let n = mesh.positions.len();
        // Vertex v's count at `v + 2`, so that after the running sums `cursor[v + 1]` is
        // where row v starts; filling the row moves it to the row's end, which is where
        // row v + 1 starts: the offsets are then in place, without a second array of the
        // frame's size (which the kernel mapped and zeroed for every frame).
        // Checked once, for the unchecked loops below (ARCHITECTURE.md D31): every vertex
        // in range, and the corners (so every count and running sum) within u32.
        let corners = mesh.triangles.as_flattened();
        assert!(
            corners.is_empty() || (crate::scan::largest(corners) as usize) < n,
            "a triangle names a vertex out of range ({n} vertices)"
        );
        assert!(
            corners.len() <= u32::MAX as usize,
            "more corners than u32 counts"
        );
        let mut cursor = zeroed(spare.offsets, n + 2);
        for &v in corners {
            // SAFETY: v < n (asserted above) and `cursor` has n + 2 entries.
            unsafe { *cursor.get_unchecked_mut(v as usize + 2) += 1 };
        }
        for i in 0..=n {
            cursor[i + 1] += cursor[i];
        }
        // Every entry is written below, so that the spare's are not cleared first.
        let mut triangles = sized(spare.triangles, cursor[n + 1] as usize);
        for (ti, t) in mesh.triangles.iter().enumerate() {
            for &v in t {
                // SAFETY: v + 1 ≤ n < n + 2 entries. Row v's cursor starts at the sum of
                // the counts before v and moves once for each of the count(v) corners
                // naming v, which the loop above counted (the same corners), so it stays
                // below the sum to v, at most `triangles.len()`; no sum wraps (asserted).
                unsafe {
                    let c = cursor.get_unchecked_mut(v as usize + 1);
                    *triangles.get_unchecked_mut(*c as usize) = ti as u32;
                    *c += 1;
                }
            }
        }
        cursor.truncate(n + 1);
        Self {
            offsets: cursor,
            triangles,
        }
    }

    /// The triangles incident to vertex `v`, ascending. Panics if `v` is out of range.
    #[inline]
    pub fn of(&self, v: usize) -> &[u32] {
        &self.triangles[self.offsets[v] as usize..self.offsets[v + 1] as usize]
    }
}

/// `len` values in the array of `spare` (taken and grown as in [`zeroed`]), the first of
/// `spare`'s kept as they are (to be overwritten), zeros after.
fn sized(mut spare: Vec<u32>, len: usize) -> Vec<u32> {
    if spare.capacity() == 0 {
        return vec![0; len];
    }
    spare.truncate(len);
    spare.resize(len, 0);
    spare
}

/// Vertex → neighbouring vertices (the paper's `neib`, Eq. 9), sorted per row.
#[derive(Debug, Clone, Default)]
pub struct VertexAdjacency {
    /// Row starts: the neighbours of vertex `v` are `neighbors[offsets[v]..offsets[v + 1]]`;
    /// `n + 1` entries for `n` vertices, starting at 0 (empty for a default value).
    pub offsets: Vec<u32>,
    /// Concatenated rows of neighbour indices: the other vertices of the triangles incident
    /// to `v`, each once, ascending, never `v` itself; empty for an isolated vertex.
    pub neighbors: Vec<u32>,
}

impl VertexAdjacency {
    /// Builds the adjacency of `mesh` from its incidence `vt` (which must have been built
    /// from the same mesh), in parallel chunks for large meshes; the result does not depend
    /// on the thread count.
    pub fn build(mesh: &TriMesh, vt: &VertexTriangles) -> Self {
        Self::build_rows(mesh, vt, mesh.positions.len() > PAR_MIN)
    }

    /// [`VertexAdjacency::build`] with the rows split between threads even for a small
    /// mesh: for one frame worked on alone (a paste), where no other frame keeps the
    /// threads busy. The same result.
    pub fn build_split(mesh: &TriMesh, vt: &VertexTriangles) -> Self {
        Self::build_rows(mesh, vt, true)
    }

    fn build_rows(mesh: &TriMesh, vt: &VertexTriangles, parallel: bool) -> Self {
        let n = mesh.positions.len();
        let chunks: Vec<(Vec<u32>, Vec<u32>)> = map_chunks(n, parallel, |c| {
            let lo = c * CHUNK;
            let hi = (lo + CHUNK).min(n);
            let mut lens = Vec::with_capacity(hi - lo);
            let mut nbrs = Vec::with_capacity((hi - lo) * 7);
            let mut row = Vec::with_capacity(32);
            for v in lo..hi {
                row.clear();
                let corners = vt
                    .of(v)
                    .iter()
                    .flat_map(|&t| mesh.triangles[t as usize])
                    .filter(|&w| w as usize != v);
                if vt.of(v).len() <= INSERT_MAX {
                    corners.for_each(|w| insert_sorted(&mut row, w));
                } else {
                    // A high valence (a fan's centre, hostile input): insertion would be
                    // quadratic in it.
                    row.extend(corners);
                    row.sort_unstable();
                    row.dedup();
                }
                lens.push(row.len() as u32);
                nbrs.extend_from_slice(&row);
            }
            (lens, nbrs)
        });
        let mut offsets = Vec::with_capacity(n + 1);
        offsets.push(0u32);
        let mut neighbors = Vec::with_capacity(chunks.iter().map(|c| c.1.len()).sum());
        for (lens, nbrs) in chunks {
            for l in lens {
                let last = *offsets.last().unwrap_or(&0);
                offsets.push(last + l);
            }
            neighbors.extend_from_slice(&nbrs);
        }
        Self { offsets, neighbors }
    }

    /// Builds the adjacency of `mesh`, computing its [`VertexTriangles`] on the way.
    pub fn from_mesh(mesh: &TriMesh) -> Self {
        Self::build(mesh, &VertexTriangles::build(mesh))
    }

    /// Number of vertices (rows); 0 for a default value.
    pub fn vertex_count(&self) -> usize {
        self.offsets.len().saturating_sub(1)
    }

    /// The neighbours of vertex `v`, ascending. Panics if `v` is out of range.
    #[inline]
    pub fn of(&self, v: usize) -> &[u32] {
        &self.neighbors[self.offsets[v] as usize..self.offsets[v + 1] as usize]
    }

    /// The positions of vertex `v`'s row in [`neighbors`](Self::neighbors), for arrays
    /// with one value per directed edge (such as per-edge weights). Panics if `v` is out of
    /// range.
    #[inline]
    pub fn range(&self, v: usize) -> std::ops::Range<usize> {
        self.offsets[v] as usize..self.offsets[v + 1] as usize
    }
}

/// Incident triangles up to which a row is built by sorted insertion.
const INSERT_MAX: usize = 16;

/// Inserts `w` into the ascending `row` unless it is there. Rows hold about six
/// neighbours, each met twice: a scan from the end does less than sorting the twelve and
/// removing the repeats.
#[inline]
fn insert_sorted(row: &mut Vec<u32>, w: u32) {
    let mut i = row.len();
    while i > 0 && row[i - 1] > w {
        i -= 1;
    }
    if i > 0 && row[i - 1] == w {
        return;
    }
    row.push(w);
    let mut j = row.len() - 1;
    while j > i {
        row.swap(j, j - 1);
        j -= 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    #[test]
    fn tetrahedron_every_vertex_sees_the_other_three() {
        let m = TriMesh {
            positions: vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::Z],
            triangles: vec![[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]],
        };
        let vt = VertexTriangles::build(&m);
        let a = VertexAdjacency::build(&m, &vt);
        for v in 0..4 {
            assert_eq!(vt.of(v).len(), 3);
            let expect: Vec<u32> = (0..4).filter(|&w| w != v as u32).collect();
            assert_eq!(a.of(v), expect.as_slice());
        }
    }

    #[test]
    fn rows_are_the_sorted_distinct_corners_of_the_incident_triangles() {
        // Random triangles: repeated corners, non-manifold edges, triangles naming a vertex
        // twice; over 600 vertices valences are low (rows built by insertion), over 40
        // they are high (sorted). The oracle collects and sorts.
        let mut rng = crate::synth::SplitMix64(7);
        let mut spare = VertexTriangles::default();
        // Fewer and more triangles than the mesh before, so that the arrays carried over
        // hold values to be overwritten, or are too small.
        for (n, faces) in [(600u32, 700), (40, 400), (900, 900), (300, 100)] {
            let triangles: Vec<[u32; 3]> = (0..faces)
                .map(|_| {
                    let mut r = || (rng.next_u64() % n as u64) as u32;
                    [r(), r(), r()]
                })
                .collect();
            let m = TriMesh {
                positions: vec![Vec3::ZERO; n as usize],
                triangles,
            };
            let vt = VertexTriangles::build(&m);
            // In the arrays of the mesh before, larger or smaller: the same incidence.
            let carried = VertexTriangles::build_in(&m, std::mem::take(&mut spare));
            assert_eq!(
                (&carried.offsets, &carried.triangles),
                (&vt.offsets, &vt.triangles)
            );
            spare = carried;
            let a = VertexAdjacency::build(&m, &vt);
            assert_eq!(a.neighbors, VertexAdjacency::build_split(&m, &vt).neighbors);
            let mut long = 0;
            for v in 0..n {
                let mut expect: Vec<u32> = m
                    .triangles
                    .iter()
                    .filter(|t| t.contains(&v))
                    .flatten()
                    .copied()
                    .filter(|&w| w != v)
                    .collect();
                expect.sort_unstable();
                expect.dedup();
                assert_eq!(a.of(v as usize), expect.as_slice(), "vertex {v} of {n}");
                // Each triangle once per corner that is v, ascending.
                let faces: Vec<u32> = (0..m.triangles.len() as u32)
                    .flat_map(|t| {
                        let k = m.triangles[t as usize].iter().filter(|&&c| c == v).count();
                        std::iter::repeat_n(t, k)
                    })
                    .collect();
                assert_eq!(vt.of(v as usize), faces.as_slice(), "vertex {v} of {n}");
                long += usize::from(vt.of(v as usize).len() > INSERT_MAX);
            }
            // Both ways of building a row were taken.
            assert_eq!(long > 0, n == 40, "{long} long rows of {n}");
        }
    }

    /// A triangle naming a vertex past the last (by one, or by the most a `u32` can) is
    /// refused before any array is written unchecked; no triangle at all is an empty
    /// incidence.
    #[test]
    fn a_vertex_out_of_range_panics_before_the_unchecked_fill() {
        for bad in [3, u32::MAX] {
            let m = TriMesh {
                positions: vec![Vec3::ZERO; 3],
                triangles: vec![[0, 1, 2], [2, 1, bad]],
            };
            let caught = std::panic::catch_unwind(|| VertexTriangles::build(&m));
            assert!(caught.is_err(), "vertex {bad} of 3");
        }
        let none = TriMesh {
            positions: vec![Vec3::ZERO; 2],
            triangles: Vec::new(),
        };
        let vt = VertexTriangles::build(&none);
        assert_eq!((vt.offsets, vt.triangles.len()), (vec![0, 0, 0], 0));
    }

    #[test]
    fn isolated_vertex_has_an_empty_row() {
        let m = TriMesh {
            positions: vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::Z],
            triangles: vec![[0, 1, 2]],
        };
        let a = VertexAdjacency::from_mesh(&m);
        assert!(a.of(3).is_empty());
        assert_eq!(a.vertex_count(), 4);
    }
}
