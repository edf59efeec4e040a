//! Cut (§6, ARCHITECTURE.md D9): remove a feature from its source animation.
//!
//! A closed frame feature (a droplet) is removed with its triangles; vertices no longer
//! used are dropped and the rest renumbered in order. An open frame feature (a wave on a
//! larger surface) keeps its triangles but its interior is replaced by the membrane S' of
//! the stamp construction, which removes the detail and keeps the surface watertight: the
//! patch border does not move.

use crate::clip::membrane::membrane_positions;
use crate::clip::stamp::boundary_vertices;
use crate::clip::sub_mesh;
use crate::error::{Error, Result};
use crate::extract::FeatureSet;
use crate::feature::FrameFeature;
use crate::mesh::TriMesh;

/// Checks, before any frame is cut, that cutting the features at `indices` of `set` leaves
/// every frame something: a frame whose vertices all belong to cut closed features would be
/// empty, and stf neither writes nor reads empty frames. The error names the frame.
pub fn check_cut_leaves_frames(set: &FeatureSet, indices: &[usize]) -> Result<()> {
    for (t, summary) in set.frames.iter().enumerate() {
        let removed: usize = indices
            .iter()
            .filter_map(|&i| set.features.get(i)?.at(t))
            .filter(|f| f.closed)
            .map(|f| f.vertices.len())
            .sum();
        if removed >= summary.vertices {
            let ids: Vec<String> = indices
                .iter()
                .filter_map(|&i| set.features.get(i).map(|f| f.id.to_string()))
                .collect();
            return Err(Error::invalid_parameter(format!(
                "cutting feature {} removes every vertex of frame {t}, and stf does not \
                 write empty frames; cut fewer features or choose frames with --frames",
                ids.join(",")
            ))
            .with_frame(t as i64));
        }
    }
    Ok(())
}

/// The frame `mesh` with `feature` cut out.
pub fn cut_frame(mesh: &TriMesh, feature: &FrameFeature) -> Result<TriMesh> {
    cut_features(mesh, &[feature])
}

/// The frame `mesh` with several features of it cut out. Their vertex indices all refer to
/// `mesh`: open patches are relaxed first (positions only), then the closed parts are
/// removed together, so the order of `features` does not matter.
pub fn cut_features(mesh: &TriMesh, features: &[&FrameFeature]) -> Result<TriMesh> {
    mesh.validate()?;
    let mut out = mesh.clone();
    for f in features.iter().filter(|f| !f.closed) {
        relax_patch(&mut out, mesh, f);
    }
    let closed: Vec<u32> = features
        .iter()
        .filter(|f| f.closed)
        .flat_map(|f| f.vertices.iter().copied())
        .collect();
    if closed.is_empty() {
        return Ok(out);
    }
    Ok(remove_vertices(&out, &closed))
}

/// Removes the triangles whose three vertices are all in `vertices`, then the vertices no
/// longer used; the rest keep their order.
fn remove_vertices(mesh: &TriMesh, vertices: &[u32]) -> TriMesh {
    let mut gone = vec![false; mesh.vertex_count()];
    for &v in vertices {
        if let Some(g) = gone.get_mut(v as usize) {
            *g = true;
        }
    }
    let kept: Vec<[u32; 3]> = mesh
        .triangles
        .iter()
        .copied()
        .filter(|t| !t.iter().all(|&v| gone[v as usize]))
        .collect();
    let mut used = vec![false; mesh.vertex_count()];
    for t in &kept {
        for &v in t {
            used[v as usize] = true;
        }
    }
    let mut remap = vec![u32::MAX; mesh.vertex_count()];
    let mut positions = Vec::with_capacity(mesh.vertex_count());
    for (v, &u) in used.iter().enumerate() {
        if u {
            remap[v] = positions.len() as u32;
            positions.push(mesh.positions[v]);
        }
    }
    let triangles = kept.iter().map(|t| t.map(|v| remap[v as usize])).collect();
    TriMesh {
        positions,
        triangles,
    }
}

/// Replaces the interior of an open patch of `source` by its membrane, in `out`.
fn relax_patch(out: &mut TriMesh, source: &TriMesh, feature: &FrameFeature) {
    let (sub, source) = sub_mesh(source, &feature.vertices);
    if sub.triangles.is_empty() {
        return;
    }
    let boundary = boundary_vertices(&sub);
    let base = membrane_positions(&sub, &boundary);
    for (k, &v) in source.iter().enumerate() {
        out.positions[v as usize] = base[k];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::{grid_plane, icosphere};
    use glam::{DVec3, Vec3};

    fn ff(vertices: Vec<u32>, closed: bool) -> FrameFeature {
        FrameFeature {
            frame: 0,
            component: 0,
            vertices,
            centroid: DVec3::ZERO,
            area: 0.0,
            volume: None,
            closed,
        }
    }

    #[test]
    fn cutting_a_droplet_removes_exactly_its_component() {
        let mut m = grid_plane(8, 8, 1.0, 0.0, 0);
        let n0 = m.vertex_count();
        let t0 = m.triangle_count();
        let mut ball = icosphere(0.1, 1);
        for p in &mut ball.positions {
            *p += Vec3::Z;
        }
        m.append(&ball);
        let c = cut_frame(
            &m,
            &ff((n0 as u32..m.vertex_count() as u32).collect(), true),
        )
        .unwrap();
        assert_eq!(c.vertex_count(), n0);
        assert_eq!(c.triangle_count(), t0);
        assert_eq!(c.positions[..], m.positions[..n0]);
    }

    #[test]
    fn cutting_a_bump_flattens_it_and_keeps_the_border() {
        let centre = Vec3::new(0.5, 0.5, 0.0);
        let mut m = grid_plane(21, 21, 1.0, 0.0, 0);
        for p in &mut m.positions {
            p.z = 0.1 * (-(*p - centre).length_squared() / 0.01).exp();
        }
        let inside: Vec<u32> = (0u32..)
            .zip(&m.positions)
            .filter(|(_, p)| (**p - centre).truncate().length() < 0.3)
            .map(|(v, _)| v)
            .collect();
        let c = cut_frame(&m, &ff(inside.clone(), false)).unwrap();
        assert_eq!(c.triangles, m.triangles);
        let max_z = inside
            .iter()
            .map(|&v| c.positions[v as usize].z)
            .fold(0f32, f32::max);
        // The border ring lies at r ≥ 0.25, where the bump is 0.1·e^(−6.25) ≈ 1.9e-4 high:
        // the membrane cannot rise above its border.
        let border_z = 0.1 * (-0.0625f32 / 0.01).exp();
        assert!(
            max_z <= border_z * 1.01,
            "bump not removed: {max_z} (peak was 0.1)"
        );
        // Vertices outside the feature do not move.
        for v in 0..m.vertex_count() {
            if !inside.contains(&(v as u32)) {
                assert_eq!(c.positions[v], m.positions[v]);
            }
        }
    }
}
