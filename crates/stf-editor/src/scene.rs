//! What the 3D view shows: the colours of the source frame (diffused curvature, the
//! region, the features, the selection) and the triangles and lines handed to the
//! renderer.

use glam::Vec3;
use stf_core::detect::Detection;
use stf_core::extract::FeatureSet;
use stf_core::mesh::Aabb;
use stf_core::TriMesh;

use crate::viewport::{SceneData, SceneVertex};

/// How the source frame is coloured.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ColorMode {
    /// Diffused curvature, diverging map over ±2γ.
    #[default]
    Curvature,
    /// The region R (after morphology and painting).
    Region,
    /// Frame features in distinct colours.
    Features,
}

/// Diverging blue–white–red over [−1, 1].
pub fn diverging(x: f32) -> [f32; 3] {
    let x = if x.is_finite() {
        x.clamp(-1.0, 1.0)
    } else {
        0.0
    };
    let (lo, mid, hi) = ([0.23, 0.30, 0.75], [0.87, 0.87, 0.87], [0.71, 0.02, 0.15]);
    let (a, b, s) = if x < 0.0 { (mid, lo, -x) } else { (mid, hi, x) };
    [
        a[0] + (b[0] - a[0]) * s,
        a[1] + (b[1] - a[1]) * s,
        a[2] + (b[2] - a[2]) * s,
    ]
}

/// A distinct colour per feature id (golden-ratio hues).
pub fn feature_color(id: stf_core::FeatureId) -> [f32; 3] {
    let id = id.0;
    let h = (id as f32 * 0.618_034).fract();
    let k = |n: f32| {
        let k = (n + h * 6.0) % 6.0;
        0.85 - 0.6 * (k.min(4.0 - k).clamp(0.0, 1.0))
    };
    [k(5.0), k(3.0), k(1.0)]
}

pub const HIGHLIGHT: [f32; 3] = [1.0, 0.85, 0.1];
const NEUTRAL: [f32; 3] = [0.62, 0.68, 0.76];

/// Colours of the source frame's vertices.
pub fn source_colors(
    mesh: &TriMesh,
    t: usize,
    mode: ColorMode,
    detection: Option<&Detection>,
    gamma: f32,
    features: Option<&FeatureSet>,
    selected: &[stf_core::FeatureId],
) -> Vec<[f32; 3]> {
    let n = mesh.vertex_count();
    let mut c = match (mode, detection) {
        (ColorMode::Curvature, Some(d)) if d.diffused.len() == n => {
            let scale = 1.0 / (2.0 * gamma.abs()).max(1e-6);
            d.diffused.iter().map(|&k| diverging(k * scale)).collect()
        }
        (ColorMode::Region, Some(d)) if d.region.vertex_count() == n => d
            .region
            .mask()
            .iter()
            .map(|&r| if r { [0.95, 0.45, 0.15] } else { NEUTRAL })
            .collect(),
        _ => vec![NEUTRAL; n],
    };
    if let Some(set) = features {
        for f in &set.features {
            let Some(ff) = f.at(t) else { continue };
            let color = if selected.contains(&f.id) {
                Some(HIGHLIGHT)
            } else if mode == ColorMode::Features {
                Some(feature_color(f.id))
            } else {
                None
            };
            if let Some(color) = color {
                for &v in &ff.vertices {
                    if let Some(x) = c.get_mut(v as usize) {
                        *x = color;
                    }
                }
            }
        }
    }
    c
}

/// The triangles and lines of the view: `mesh` coloured per vertex, the ground grid and
/// the axes under `bbox`.
pub fn scene_data(
    version: u64,
    mesh: &TriMesh,
    normals: &[Vec3],
    colors: &[[f32; 3]],
    bbox: Aabb,
) -> SceneData {
    let vertices = mesh
        .positions
        .iter()
        .enumerate()
        .map(|(i, p)| SceneVertex {
            position: p.to_array(),
            normal: normals.get(i).copied().unwrap_or(Vec3::Z).to_array(),
            color: {
                let c = colors.get(i).copied().unwrap_or(NEUTRAL);
                [c[0], c[1], c[2], 1.0]
            },
        })
        .collect();
    let triangles = mesh.triangles.iter().flatten().copied().collect();
    let mut lines = Vec::new();
    if bbox.min.is_finite() && bbox.max.is_finite() {
        let line = |lines: &mut Vec<SceneVertex>, a: Vec3, b: Vec3, color: [f32; 4]| {
            for p in [a, b] {
                lines.push(SceneVertex {
                    position: p.to_array(),
                    normal: [0.0; 3],
                    color,
                });
            }
        };
        let c = 0.5 * (bbox.min + bbox.max);
        let half = 0.75 * (bbox.max - bbox.min).truncate().max_element().max(1e-3);
        let z = bbox.min.z;
        let n = 10;
        let grid = [0.35, 0.37, 0.40, 1.0];
        for k in 0..=n {
            let s = -half + 2.0 * half * k as f32 / n as f32;
            line(
                &mut lines,
                Vec3::new(c.x + s, c.y - half, z),
                Vec3::new(c.x + s, c.y + half, z),
                grid,
            );
            line(
                &mut lines,
                Vec3::new(c.x - half, c.y + s, z),
                Vec3::new(c.x + half, c.y + s, z),
                grid,
            );
        }
        let o = Vec3::new(c.x - half, c.y - half, z);
        let l = 0.4 * half;
        line(&mut lines, o, o + Vec3::X * l, [0.9, 0.2, 0.2, 1.0]);
        line(&mut lines, o, o + Vec3::Y * l, [0.2, 0.8, 0.2, 1.0]);
        line(&mut lines, o, o + Vec3::Z * l, [0.3, 0.4, 1.0, 1.0]);
    }
    SceneData {
        version,
        vertices,
        triangles,
        lines,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colour_maps_stay_in_range_and_distinguish_features() {
        for x in [-5.0, -1.0, -0.3, 0.0, 0.4, 1.0, 9.0, f32::NAN] {
            assert!(diverging(x).iter().all(|c| (0.0..=1.0).contains(c)));
        }
        assert_eq!(diverging(0.0), [0.87, 0.87, 0.87]);
        let a = feature_color(stf_core::FeatureId(1));
        let b = feature_color(stf_core::FeatureId(2));
        assert!(a.iter().zip(&b).map(|(x, y)| (x - y).abs()).sum::<f32>() > 0.2);
    }
}
