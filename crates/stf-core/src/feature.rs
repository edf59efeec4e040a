//! Frame features, space-time features and picking (§4.2–4.3, §6 "Selection").

use glam::{DVec3, Vec3};
use serde::{Deserialize, Serialize};

use crate::mesh::TriMesh;

/// One connected component `C_k^t` of a frame's region: a vertex set of frame `frame`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameFeature {
    /// t: 0-based index of the frame in its sequence.
    pub frame: usize,
    /// k: index of the component in its frame.
    pub component: usize,
    /// Sorted vertex indices into the frame mesh.
    pub vertices: Vec<u32>,
    /// Area-weighted centroid `C(S)`.
    pub centroid: DVec3,
    /// Area `A(S)`.
    pub area: f64,
    /// Enclosed volume `V(S)`, when the component is a closed surface.
    pub volume: Option<f64>,
    /// Whether the component is a closed surface (ARCHITECTURE.md D11), e.g. a droplet;
    /// open components are patches of a larger surface.
    pub closed: bool,
}

/// The id of a space-time feature within its [`crate::FeatureSet`]: features are numbered
/// by first frame, then component (what `stf extract` lists and projects name). Not an
/// index into a slice of features ([`crate::FeatureSet::position_of`] finds that).
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize,
)]
#[serde(transparent)]
pub struct FeatureId(pub usize);

impl std::fmt::Display for FeatureId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // As the number, so that widths and alignment apply.
        std::fmt::Display::fmt(&self.0, f)
    }
}

impl std::str::FromStr for FeatureId {
    type Err = std::num::ParseIntError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        s.trim().parse().map(FeatureId)
    }
}

/// A chain of frame features over consecutive frames: one path of the path cover.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SpaceTimeFeature {
    /// Its id in its feature set.
    pub id: FeatureId,
    /// One frame feature per frame, frames consecutive and ascending.
    pub frames: Vec<FrameFeature>,
}

impl SpaceTimeFeature {
    /// First frame `t^s`.
    pub fn start(&self) -> usize {
        self.frames.first().map_or(0, |f| f.frame)
    }

    /// Last frame `t^e` (inclusive).
    pub fn end(&self) -> usize {
        self.frames.last().map_or(0, |f| f.frame)
    }

    /// The number of frames it spans, `t^e − t^s + 1`.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// Whether it has no frame feature (never true of a feature from extraction).
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// The frame feature at frame `t`, if the feature spans it.
    pub fn at(&self, t: usize) -> Option<&FrameFeature> {
        let s = self.start();
        if t < s {
            return None;
        }
        self.frames.get(t - s).filter(|f| f.frame == t)
    }
}

/// What a click designates: a point on (or near) the surface, or a camera ray.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PickQuery {
    /// A point in the frame's coordinates.
    Point(Vec3),
    /// A ray from the camera.
    Ray {
        /// Where the ray starts.
        origin: Vec3,
        /// Its direction; need not be normalised (zero picks nothing).
        direction: Vec3,
    },
}

/// Picks the feature under a click at frame `t` (the paper's selection).
///
/// A ray is first intersected with `mesh` (the nearest hit); no hit picks nothing. The
/// feature picked is the one owning the selected vertex nearest to the point, if that
/// vertex lies within `max_distance` (use `f32::INFINITY` for no limit). Returns the index
/// into `features`.
pub fn pick(
    features: &[SpaceTimeFeature],
    mesh: &TriMesh,
    t: usize,
    query: PickQuery,
    max_distance: f32,
) -> Option<usize> {
    let p = match query {
        PickQuery::Point(p) => p,
        PickQuery::Ray { origin, direction } => {
            origin + direction.normalize_or_zero() * ray_hit(mesh, origin, direction)?
        }
    };
    let mut best: Option<(f32, usize)> = None;
    for (fi, f) in features.iter().enumerate() {
        let Some(ff) = f.at(t) else { continue };
        for &v in &ff.vertices {
            let Some(q) = mesh.positions.get(v as usize) else {
                continue;
            };
            let d = q.distance_squared(p);
            if best.is_none_or(|(bd, _)| d < bd) {
                best = Some((d, fi));
            }
        }
    }
    best.filter(|(d, _)| d.sqrt() <= max_distance)
        .map(|(_, i)| i)
}

/// Distance along the (normalised) ray to the nearest triangle hit (Möller–Trumbore).
pub fn ray_hit(mesh: &TriMesh, origin: Vec3, direction: Vec3) -> Option<f32> {
    let d = direction.normalize_or_zero();
    if d == Vec3::ZERO {
        return None;
    }
    let mut best: Option<f32> = None;
    for t in 0..mesh.triangles.len() {
        let Some(dist) =
            crate::mesh::measures::line_triangle(origin, d, mesh.corners(t), 1e-12, 0.0)
        else {
            continue;
        };
        if dist > 0.0 && best.is_none_or(|b| dist < b) {
            best = Some(dist);
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::icosphere;

    fn ff(frame: usize, vertices: Vec<u32>) -> FrameFeature {
        FrameFeature {
            frame,
            component: 0,
            vertices,
            centroid: DVec3::ZERO,
            area: 1.0,
            volume: None,
            closed: false,
        }
    }

    #[test]
    fn pick_by_ray_and_point() {
        let m = icosphere(1.0, 2);
        let top: Vec<u32> = (0..m.vertex_count() as u32)
            .filter(|&v| m.positions[v as usize].z > 0.5)
            .collect();
        let bottom: Vec<u32> = (0..m.vertex_count() as u32)
            .filter(|&v| m.positions[v as usize].z < -0.5)
            .collect();
        let feats = vec![
            SpaceTimeFeature {
                id: crate::feature::FeatureId(0),
                frames: vec![ff(4, top.clone()), ff(5, top)],
            },
            SpaceTimeFeature {
                id: crate::feature::FeatureId(1),
                frames: vec![ff(5, bottom)],
            },
        ];
        let down = PickQuery::Ray {
            origin: Vec3::new(0.0, 0.0, 5.0),
            direction: -Vec3::Z,
        };
        assert_eq!(pick(&feats, &m, 5, down, f32::INFINITY), Some(0));
        let up = PickQuery::Ray {
            origin: Vec3::new(0.0, 0.0, -5.0),
            direction: Vec3::Z,
        };
        assert_eq!(pick(&feats, &m, 5, up, f32::INFINITY), Some(1));
        // Feature 1 does not exist at frame 4; the ray from below still picks the nearest
        // selected vertex at frame 4 (on top) unless a radius forbids it.
        assert_eq!(pick(&feats, &m, 4, up, f32::INFINITY), Some(0));
        assert_eq!(pick(&feats, &m, 4, up, 0.2), None);
        let miss = PickQuery::Ray {
            origin: Vec3::new(3.0, 0.0, 5.0),
            direction: -Vec3::Z,
        };
        assert_eq!(pick(&feats, &m, 5, miss, f32::INFINITY), None);
        assert_eq!(
            pick(&feats, &m, 7, PickQuery::Point(Vec3::Z), f32::INFINITY),
            None
        );
    }

    #[test]
    fn at_finds_the_frame() {
        let f = SpaceTimeFeature {
            id: crate::feature::FeatureId(0),
            frames: vec![ff(3, vec![]), ff(4, vec![])],
        };
        assert_eq!((f.start(), f.end()), (3, 4));
        assert_eq!(f.at(4).map(|x| x.frame), Some(4));
        assert!(f.at(2).is_none() && f.at(5).is_none());
    }
}
