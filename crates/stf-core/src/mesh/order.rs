//! Vertex order by first use: a mesh's vertices numbered again in the order its triangles
//! first name them.
//!
//! Surface extractors write vertices in about that order, and the per-frame geometry reads
//! such a mesh block by block from memory it has just read (ARCHITECTURE.md D20). A mesh
//! numbered otherwise (`stf subdivide` numbers new vertices after the old ones) makes every
//! per-vertex pass wait on memory; [`first_use_order`] finds the order and
//! [`renumbered`] applies it. Triangles keep their order and their corners' order, so each
//! vertex keeps its incident triangles in the same order; vertices no triangle uses come
//! after the used ones, in their own order.

use super::TriMesh;

/// The new index of each vertex of `mesh` by first use, or `None` when the mesh is
/// numbered so already. Indices must be in range (a validated mesh).
pub fn first_use_order(mesh: &TriMesh) -> Option<Vec<u32>> {
    let (mut new_of, mut next, mut same) = (vec![u32::MAX; mesh.positions.len()], 0, true);
    for &v in mesh.triangles.as_flattened() {
        first_number(&mut new_of, &mut next, &mut same, v);
    }
    (!numbered_rest(&mut new_of, next, same)).then_some(new_of)
}

/// The new index of vertex `v` (`v` itself if out of range), given one at its first use:
/// `next`, after which `next` moves on and `same` says whether every vertex so far is
/// numbered as it was. The pass of [`first_use_order`] and [`renumbered_by_first_use`],
/// whose counter and flag stay in registers as their own locals (kept in a struct with
/// the array, LLVM kept them in memory through the loop: +12M instructions on a
/// 1.32M-vertex frame).
#[inline(always)]
fn first_number(new_of: &mut [u32], next: &mut u32, same: &mut bool, v: u32) -> u32 {
    let Some(slot) = new_of.get_mut(v as usize) else {
        return v;
    };
    if *slot == u32::MAX {
        *same &= *next == v;
        *slot = *next;
        *next += 1;
    }
    *slot
}

/// Numbers the vertices no corner named ([`first_number`]) after the others, in their
/// own order; whether every vertex keeps its index.
fn numbered_rest(new_of: &mut [u32], mut next: u32, mut same: bool) -> bool {
    for (v, slot) in new_of.iter_mut().enumerate() {
        if *slot == u32::MAX {
            same &= next as usize == v;
            *slot = next;
            next += 1;
        }
    }
    same
}

/// `mesh` with vertex `v` moved to `new_of[v]` (a permutation, as [`first_use_order`]
/// gives), and the old index of each new vertex.
pub fn renumbered(mut mesh: TriMesh, new_of: &[u32]) -> (TriMesh, Vec<u32>) {
    let mut old_of = Vec::new();
    moved(&mut mesh, new_of, &mut old_of, &mut Vec::new());
    for t in mesh.triangles.iter_mut() {
        *t = t.map(|v| new_of.get(v as usize).copied().unwrap_or(v));
    }
    (mesh, old_of)
}

/// `mesh` numbered by first use, and the old index of each new vertex, as
/// [`first_use_order`] and [`renumbered`] give them, in one pass over the triangles less:
/// each corner takes its new index in the pass that finds the order, where that index is
/// known. `None` (and the mesh as it was) when the mesh is numbered so already. Indices
/// must be in range (a validated mesh).
pub fn renumbered_by_first_use(mesh: TriMesh) -> (TriMesh, Option<Vec<u32>>) {
    renumbered_by_first_use_in(mesh, &mut Vec::new(), &mut Renumbering::default())
}

/// The arrays of a renumbering by first use that outlive it, kept to renumber the next
/// frame in ([`renumbered_by_first_use_in`]): at 1.35M vertices they are 21 MB that the
/// kernel would otherwise map and zero again for every frame (ARCHITECTURE.md D24).
#[derive(Debug, Default)]
pub(crate) struct Renumbering {
    /// The old index of each new vertex, for the caller to give back after use.
    pub(crate) old_of: Vec<u32>,
    /// The positions as they were before the move.
    positions: Vec<glam::Vec3>,
}

/// [`renumbered_by_first_use`] with the new index of each vertex made in the array of
/// `new_of` and the rest in those of `spare`, which keeps the positions as they were
/// after; the old indices are returned in its array. The same result.
pub(crate) fn renumbered_by_first_use_in(
    mut mesh: TriMesh,
    new_of: &mut Vec<u32>,
    spare: &mut Renumbering,
) -> (TriMesh, Option<Vec<u32>>) {
    new_of.clear();
    new_of.resize(mesh.positions.len(), u32::MAX);
    let (mut next, mut same) = (0, true);
    // Where the mesh is numbered so already, each corner is given its own index.
    for v in mesh.triangles.as_flattened_mut() {
        *v = first_number(new_of, &mut next, &mut same, *v);
    }
    if numbered_rest(new_of, next, same) {
        return (mesh, None);
    }
    let mut old_of = std::mem::take(&mut spare.old_of);
    moved(&mut mesh, new_of, &mut old_of, &mut spare.positions);
    (mesh, Some(old_of))
}

/// Moves `mesh`'s positions to their new indices `new_of` (a permutation), by way of the
/// array of `spare`, which holds the former positions after; the old index of each new
/// vertex in `old_of`.
fn moved(mesh: &mut TriMesh, new_of: &[u32], old_of: &mut Vec<u32>, spare: &mut Vec<glam::Vec3>) {
    crate::kept::zeroed_in(old_of, mesh.positions.len());
    for (old, &new) in new_of.iter().enumerate() {
        if let Some(o) = old_of.get_mut(new as usize) {
            *o = old as u32;
        }
    }
    spare.clear();
    spare.extend(old_of.iter().map(|&old| mesh.positions[old as usize]));
    std::mem::swap(&mut mesh.positions, spare);
}

/// `mesh` with vertex `v` moved to `(v * step) % n`: a shuffle for tests (`step` prime to
/// the vertex count `n`).
#[cfg(test)]
pub(crate) fn shuffled(mesh: TriMesh, step: usize) -> TriMesh {
    let n = mesh.positions.len();
    let new_of: Vec<u32> = (0..n).map(|v| ((v * step) % n) as u32).collect();
    let mut seen = vec![false; n];
    for &v in &new_of {
        assert!(
            !std::mem::replace(&mut seen[v as usize], true),
            "{step} is not prime to {n}"
        );
    }
    renumbered(mesh, &new_of).0
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::icosphere;

    #[test]
    fn renumbering_by_first_use_is_a_permutation_that_keeps_every_triangle() {
        let mut m = icosphere(1.0, 3);
        // An unused vertex in the middle.
        m.positions.insert(7, glam::Vec3::splat(9.0));
        for t in m.triangles.iter_mut() {
            *t = t.map(|v| if v >= 7 { v + 1 } else { v });
        }
        let new_of = first_use_order(&m).expect("an icosphere is not numbered by first use");
        let (r, old_of) = renumbered(m.clone(), &new_of);
        // A permutation, and its inverse.
        let mut seen = vec![false; m.positions.len()];
        for (old, &new) in new_of.iter().enumerate() {
            assert!(!seen[new as usize]);
            seen[new as usize] = true;
            assert_eq!(old_of[new as usize] as usize, old);
        }
        // The same triangles, corners in the same order, in the same order.
        for (a, b) in m.triangles.iter().zip(&r.triangles) {
            assert_eq!(
                a.map(|v| m.positions[v as usize]),
                b.map(|v| r.positions[v as usize])
            );
        }
        // Each position moved whole to its new place, the unused vertex's too.
        for (new, &old) in old_of.iter().enumerate() {
            assert_eq!(r.positions[new], m.positions[old as usize], "vertex {old}");
        }
        // In one pass less, the same mesh and the same map.
        let (fused, fused_old_of) = renumbered_by_first_use(m.clone());
        assert_eq!(
            (&fused.positions, &fused.triangles),
            (&r.positions, &r.triangles)
        );
        assert_eq!(fused_old_of.as_ref(), Some(&old_of));
        // In the arrays of a larger and of a smaller mesh's renumbering, the same.
        for other in [icosphere(1.0, 4), icosphere(1.0, 2)] {
            let (mut scratch, mut spare) = (Vec::new(), Renumbering::default());
            let (_, other_old_of) = renumbered_by_first_use_in(other, &mut scratch, &mut spare);
            spare.old_of = other_old_of.expect("an icosphere is not numbered by first use");
            let (kept, kept_old_of) =
                renumbered_by_first_use_in(m.clone(), &mut scratch, &mut spare);
            assert_eq!(
                (&kept.positions, &kept.triangles, kept_old_of.as_ref()),
                (&r.positions, &r.triangles, Some(&old_of))
            );
        }
        // Numbered by first use now (the unused vertex last), so nothing more to do.
        assert_eq!(first_use_order(&r), None);
        let (again, none) = renumbered_by_first_use(r.clone());
        assert_eq!(
            (none, &again.triangles, &again.positions),
            (None, &r.triangles, &r.positions)
        );
        assert_eq!(*old_of.last().unwrap(), 7);
        let firsts: Vec<u32> = r.triangles.iter().flatten().copied().collect();
        let mut max = 0;
        for v in firsts {
            assert!(v <= max + 1);
            max = max.max(v);
        }
    }
}
