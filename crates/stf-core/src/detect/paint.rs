//! Painting (§4.1): the user adds or removes every vertex within a radius of a point.

use glam::Vec3;
use serde::{Deserialize, Serialize};

use super::Region;
use crate::mesh::TriMesh;

/// Whether a brush stroke adds vertices to the region or removes them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum PaintMode {
    /// The stroke's vertices join the region.
    Add,
    /// The stroke's vertices leave the region.
    Remove,
}

/// One brush stroke: a ball of `radius` around `center`, applied to one frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PaintStroke {
    /// The frame it applies to (0-based sequence index).
    pub frame: usize,
    /// The ball's centre, in the frame's coordinates.
    pub center: Vec3,
    /// The ball's radius in length units (inclusive: a vertex at exactly `radius` counts).
    pub radius: f32,
    /// Add or remove.
    pub mode: PaintMode,
}

/// Adds or removes every vertex within `radius` (Euclidean) of `center`.
pub fn paint(mesh: &TriMesh, region: &mut Region, center: Vec3, radius: f32, mode: PaintMode) {
    let r2 = radius * radius;
    for (i, p) in mesh.positions.iter().enumerate() {
        if p.distance_squared(center) <= r2 {
            match mode {
                PaintMode::Add => region.insert(i),
                PaintMode::Remove => region.remove(i),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::grid_plane;

    #[test]
    fn add_then_remove_is_identity_on_an_empty_region() {
        let m = grid_plane(11, 11, 1.0, 0.0, 0);
        let mut r = Region::empty(m.vertex_count());
        paint(
            &m,
            &mut r,
            Vec3::new(0.5, 0.5, 0.0),
            0.2 + 1e-4,
            PaintMode::Add,
        );
        // Grid spacing 0.1: vertices within 0.2 of the centre form the discrete disc of 13.
        assert_eq!(r.len(), 13);
        paint(&m, &mut r, Vec3::new(0.5, 0.5, 0.0), 0.3, PaintMode::Remove);
        assert!(r.is_empty());
    }
}
