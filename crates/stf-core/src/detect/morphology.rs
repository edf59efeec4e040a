//! Mathematical morphology on mesh parts (Appendix B).
//!
//! `∂R` (Eq. 8), erosion (Eq. 10), dilation (Eq. 11), their order-k powers (Eq. 12–13),
//! opening (Eq. 14) and closing (Eq. 15), over the one-ring `neib` of Eq. 9.
//!
//! One deliberate change: Eq. 11 read literally drops a vertex of R that has no neighbour
//! in R, so it is not extensive. Here `dil(R) = R ∪ {n | ∃ n_i ∈ neib(n), n_i ∈ R}`, the
//! usual definition, which makes erosion and dilation dual (`ero(R) = ¬dil(¬R)`) and gives
//! `ope^k(R) ⊆ R ⊆ clo^k(R)`.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::Region;
use crate::mesh::VertexAdjacency;

/// A morphology step with its order k.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum MorphOp {
    /// `ero^k` (Eq. 10, 12): see [`erode`].
    Erode(usize),
    /// `dil^k` (Eq. 11, 13), made extensive: see [`dilate`].
    Dilate(usize),
    /// `ope^k` (Eq. 14): see [`open`].
    Open(usize),
    /// `clo^k` (Eq. 15): see [`close`].
    Close(usize),
}

impl MorphOp {
    /// The order k.
    pub fn order(&self) -> usize {
        match *self {
            MorphOp::Erode(k) | MorphOp::Dilate(k) | MorphOp::Open(k) | MorphOp::Close(k) => k,
        }
    }

    /// The step applied to `r`, over the one-ring adjacency `adj` of its mesh.
    pub fn apply(&self, adj: &VertexAdjacency, r: &Region) -> Region {
        match *self {
            MorphOp::Erode(k) => erode(adj, r, k),
            MorphOp::Dilate(k) => dilate(adj, r, k),
            MorphOp::Open(k) => open(adj, r, k),
            MorphOp::Close(k) => close(adj, r, k),
        }
    }

    /// Parses `erode:K`, `dilate:K`, `open:K` or `close:K`.
    pub fn parse(s: &str) -> Option<Self> {
        let (name, k) = s.split_once(':')?;
        let k: usize = k.trim().parse().ok()?;
        Some(match name.trim() {
            "erode" => MorphOp::Erode(k),
            "dilate" => MorphOp::Dilate(k),
            "open" => MorphOp::Open(k),
            "close" => MorphOp::Close(k),
            _ => return None,
        })
    }
}

impl std::fmt::Display for MorphOp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            MorphOp::Erode(k) => write!(f, "erode:{k}"),
            MorphOp::Dilate(k) => write!(f, "dilate:{k}"),
            MorphOp::Open(k) => write!(f, "open:{k}"),
            MorphOp::Close(k) => write!(f, "close:{k}"),
        }
    }
}

/// One pass over the vertices: `keep(v)` decides membership of the result.
fn map_vertices(adj: &VertexAdjacency, keep: impl Fn(usize) -> bool + Sync) -> Region {
    let mut mask = vec![false; adj.vertex_count()];
    mask.par_chunks_mut(4096)
        .enumerate()
        .for_each(|(c, chunk)| {
            for (k, m) in chunk.iter_mut().enumerate() {
                *m = keep(c * 4096 + k);
            }
        });
    Region::from_mask(mask)
}

fn has_neighbour(adj: &VertexAdjacency, r: &Region, v: usize, inside: bool) -> bool {
    adj.of(v).iter().any(|&w| r.contains(w as usize) == inside)
}

/// Eq. 8: the vertices of R with a neighbour outside R.
pub fn border(adj: &VertexAdjacency, r: &Region) -> Region {
    map_vertices(adj, |v| r.contains(v) && has_neighbour(adj, r, v, false))
}

/// The flags of `r` for `n` vertices (at least as many as `r` has), extended with
/// vertices outside.
fn mask_of(r: &Region, n: usize) -> Vec<bool> {
    let mut mask = r.mask().to_vec();
    mask.resize(n, false);
    mask
}

/// Eq. 10 (`dilation` false) or 11, k times, as written: each pass over every vertex and
/// its one-ring. The definition [`erode`] and [`dilate`] keep, and what they do for a
/// region of more vertices than `adj` has (whose vertices past its end an adjacency not
/// of a mesh might name).
fn passes_over_every_vertex(adj: &VertexAdjacency, r: &Region, k: usize, dilation: bool) -> Region {
    let mut r = r.clone();
    for _ in 0..k {
        let prev = r;
        r = map_vertices(adj, |v| {
            if dilation {
                prev.contains(v) || has_neighbour(adj, &prev, v, true)
            } else {
                prev.contains(v) && !has_neighbour(adj, &prev, v, false)
            }
        });
    }
    r
}

/// What the passes from the last pass's changes leave to the definition: `r` itself for
/// k = 0, and the passes over every vertex for a region of more vertices than `adj`.
fn by_definition(adj: &VertexAdjacency, r: &Region, k: usize, dilation: bool) -> Option<Region> {
    if k == 0 {
        return Some(r.clone());
    }
    (r.vertex_count() > adj.vertex_count()).then(|| passes_over_every_vertex(adj, r, k, dilation))
}

/// `passes` passes each setting to `value` the flags of the neighbours of the vertices the
/// pass before set (`last` for the first) that are not `value` yet. Returns the vertices
/// the last pass that set any set (`last` where none did): the only ones that can have a
/// neighbour not `value`, the neighbours of the others having been set by the pass after.
fn spread(
    adj: &VertexAdjacency,
    mask: &mut [bool],
    mut last: Vec<u32>,
    passes: usize,
    value: bool,
) -> Vec<u32> {
    for _ in 0..passes {
        let mut changed = Vec::new();
        for &v in &last {
            for &w in adj.of(v as usize) {
                if let Some(m) = mask.get_mut(w as usize).filter(|m| **m != value) {
                    *m = value;
                    changed.push(w);
                }
            }
        }
        if changed.is_empty() {
            break;
        }
        last = changed;
    }
    last
}

/// Eq. 10 applied k times: `ero(R) = R \ ∂R`.
///
/// The first pass removes ∂R (Eq. 8), found among the vertices of R; each later one only
/// the remaining neighbours of the vertices the pass before removed, since a vertex with a
/// neighbour outside the region has one among those (`neib` is symmetric, as a mesh's
/// one-ring is; for an adjacency that is not, the result is that of no definition).
/// Vertices past the end of `r` count as outside it; the result has `adj`'s vertex count
/// (`r` itself when k is 0).
pub fn erode(adj: &VertexAdjacency, r: &Region, k: usize) -> Region {
    if let Some(done) = by_definition(adj, r, k, false) {
        return done;
    }
    let n = adj.vertex_count();
    let mask = mask_of(r, n);
    Region::from_mask(eroded(adj, mask, 0..n as u32, k))
}

/// Eq. 10 applied k ≥ 1 times to the region `mask` of `adj`'s vertex count, whose
/// vertices with a neighbour outside it are all among `candidates`.
fn eroded(
    adj: &VertexAdjacency,
    mut mask: Vec<bool>,
    candidates: impl Iterator<Item = u32>,
    k: usize,
) -> Vec<bool> {
    let inside = |mask: &[bool], w: u32| mask.get(w as usize).copied().unwrap_or(false);
    let border: Vec<u32> = candidates
        .filter(|&v| inside(&mask, v) && adj.of(v as usize).iter().any(|&w| !inside(&mask, w)))
        .collect();
    for &v in &border {
        mask[v as usize] = false;
    }
    spread(adj, &mut mask, border, k - 1, false);
    mask
}

/// Eq. 11 (made extensive, see the module docs) applied k times.
///
/// Each pass adds the neighbours of the vertices the pass before added (of R's for the
/// first): the only vertices that can have a neighbour new to the region (`neib` is
/// symmetric, as a mesh's one-ring is; for an adjacency that is not, the result is that of
/// no definition). Not a pass over every vertex and its one-ring: on a frame where a tenth
/// of the vertices is selected that was most of the morphology's cost. Vertices past the
/// end of `r` count as outside it; the result has `adj`'s vertex count (`r` itself when
/// k is 0).
pub fn dilate(adj: &VertexAdjacency, r: &Region, k: usize) -> Region {
    if let Some(done) = by_definition(adj, r, k, true) {
        return done;
    }
    Region::from_mask(dilated_with_rim(adj, r, k).0)
}

/// [`dilate`]'s flags and the vertices of the result that can have a neighbour outside it
/// (see [`spread`]), for k ≥ 1 and a region of at most `adj`'s vertex count.
fn dilated_with_rim(adj: &VertexAdjacency, r: &Region, k: usize) -> (Vec<bool>, Vec<u32>) {
    let mut mask = mask_of(r, adj.vertex_count());
    let members: Vec<u32> = r.vertices().collect();
    let rim = spread(adj, &mut mask, members, k, true);
    (mask, rim)
}

/// Eq. 14: `dil^k(ero^k(R))`; removes parts thinner than about 2k rings.
pub fn open(adj: &VertexAdjacency, r: &Region, k: usize) -> Region {
    dilate(adj, &erode(adj, r, k), k)
}

/// Eq. 15: `ero^k(dil^k(R))`; fills gaps narrower than about 2k rings.
///
/// The erosion's first pass looks for the border of `dil^k(R)` only among the vertices the
/// dilation's last pass added (or R's own, where it added none), not among all vertices:
/// every other vertex of it has its whole one-ring inside (`neib` symmetric, as for
/// [`erode`]). The same region as the two composed.
pub fn close(adj: &VertexAdjacency, r: &Region, k: usize) -> Region {
    if k == 0 || r.vertex_count() > adj.vertex_count() {
        return erode(adj, &dilate(adj, r, k), k);
    }
    let (mask, rim) = dilated_with_rim(adj, r, k);
    Region::from_mask(eroded(adj, mask, rim.into_iter(), k))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::{grid_plane, icosphere};
    use proptest::prelude::*;

    fn random_region(n: usize, bits: &[bool]) -> Region {
        Region::from_mask((0..n).map(|i| bits[i % bits.len()]).collect())
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn morphology_identities(bits in proptest::collection::vec(any::<bool>(), 1..200), k in 0usize..3) {
            let m = icosphere(1.0, 2);
            let adj = VertexAdjacency::from_mesh(&m);
            let r = random_region(m.vertex_count(), &bits);
            let e = erode(&adj, &r, k);
            let d = dilate(&adj, &r, k);
            prop_assert!(e.is_subset_of(&r));
            prop_assert!(r.is_subset_of(&d));
            prop_assert!(open(&adj, &r, k).is_subset_of(&r));
            prop_assert!(r.is_subset_of(&close(&adj, &r, k)));
            prop_assert_eq!(close(&adj, &r, k), erode(&adj, &dilate(&adj, &r, k), k));
            // Duality.
            prop_assert_eq!(erode(&adj, &r, k), dilate(&adj, &r.complement(), k).complement());
            // Idempotence of opening and closing.
            let o = open(&adj, &r, k);
            prop_assert_eq!(open(&adj, &o, k), o);
            let c = close(&adj, &r, k);
            prop_assert_eq!(close(&adj, &c, k), c);
            // ero(R) = R \ ∂R.
            let b = border(&adj, &r);
            let mut rb = r.clone();
            for v in b.vertices() { rb.remove(v as usize); }
            prop_assert_eq!(erode(&adj, &r, 1), rb);
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]
        /// Passes from the last pass's changes against passes over every vertex, on a
        /// closed mesh and on one with a boundary, and on regions of fewer vertices than
        /// the mesh and of more.
        #[test]
        fn passes_from_the_changes_are_passes_over_every_vertex(
            bits in proptest::collection::vec(any::<bool>(), 1..300),
            k in 0usize..5,
            short in 0usize..20,
        ) {
            for m in [icosphere(1.0, 2), grid_plane(17, 13, 1.0, 0.0, 0)] {
                let adj = VertexAdjacency::from_mesh(&m);
                let n = m.vertex_count();
                for count in [n, n.saturating_sub(short)] {
                    let r = random_region(count, &bits);
                    let (e, d) = (erode(&adj, &r, k), dilate(&adj, &r, k));
                    prop_assert_eq!(e, passes_over_every_vertex(&adj, &r, k, false));
                    prop_assert_eq!(d, passes_over_every_vertex(&adj, &r, k, true));
                }
                // A mesh's one-ring names none of a longer region's extra vertices: the
                // region cut to the mesh gives the same result.
                if k > 0 {
                    let long = random_region(n + short + 1, &bits);
                    let cut = Region::from_mask(long.mask()[..n].to_vec());
                    prop_assert_eq!(erode(&adj, &long, k), erode(&adj, &cut, k));
                    prop_assert_eq!(dilate(&adj, &long, k), dilate(&adj, &cut, k));
                }
            }
        }
    }

    #[test]
    fn single_vertex_dilates_to_its_one_ring() {
        let m = grid_plane(5, 5, 1.0, 0.0, 0);
        let adj = VertexAdjacency::from_mesh(&m);
        let r = Region::from_vertices(25, [12]);
        let d = dilate(&adj, &r, 1);
        assert_eq!(d.len(), 1 + adj.of(12).len());
        assert!(erode(&adj, &r, 1).is_empty());
        assert_eq!(open(&adj, &r, 1), Region::empty(25));
    }

    #[test]
    fn parse_round_trips() {
        for op in [
            MorphOp::Erode(2),
            MorphOp::Dilate(1),
            MorphOp::Open(3),
            MorphOp::Close(0),
        ] {
            assert_eq!(MorphOp::parse(&op.to_string()), Some(op));
        }
        assert_eq!(MorphOp::parse("blur:1"), None);
    }
}
