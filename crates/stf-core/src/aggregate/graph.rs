//! Candidate edges between consecutive frames and their cost (Eq. 5).
//!
//! `ω_ij = ω_d (d_ij / l)² + ω_s (s_ij / l²)² + ω_v (v_ij / l³)²`, with d the centroid
//! distance, s the area difference, v the volume difference (only when both are closed,
//! otherwise the term is 0) and l = L(M). The cost is dimensionless, so the cutoff ε is too.

use glam::DVec3;
use serde::{Deserialize, Serialize};

use crate::feature::FrameFeature;

/// `(ω_d, ω_s, ω_v)`; the paper uses (0.6, 0.2, 0.2).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CostWeights {
    /// ω_d, on the squared centroid distance over l.
    pub distance: f64,
    /// ω_s, on the squared area difference over l².
    pub area: f64,
    /// ω_v, on the squared volume difference over l³ (closed pairs only).
    pub volume: f64,
}

impl Default for CostWeights {
    fn default() -> Self {
        Self {
            distance: 0.6,
            area: 0.2,
            volume: 0.2,
        }
    }
}

/// Eq. 5 for one pair, measuring the distance from `from_centroid` (the centroid of `a`, or
/// its prediction).
pub fn edge_cost(
    a: &FrameFeature,
    from_centroid: DVec3,
    b: &FrameFeature,
    l: f64,
    w: &CostWeights,
) -> f64 {
    let d = (from_centroid - b.centroid).length() / l;
    let s = (a.area - b.area).abs() / (l * l);
    let v = match (a.volume, b.volume) {
        (Some(va), Some(vb)) => (va - vb).abs() / (l * l * l),
        _ => 0.0,
    };
    w.distance * d * d + w.area * s * s + w.volume * v * v
}

/// Every edge `(i, j, ω)` from `tails` (frame t) to `heads` (frame t+1) with ω ≤ ε,
/// in (i, j) order.
pub fn build_frame_pair(
    tails: &[FrameFeature],
    heads: &[FrameFeature],
    tail_centroids: &[DVec3],
    l: f64,
    w: &CostWeights,
    epsilon: f64,
) -> Vec<(usize, usize, f64)> {
    let mut edges = Vec::new();
    // ω ≤ ε bounds the distance by r = l·√(ε/ω_d): only heads within r in x are candidates,
    // which keeps frames with thousands of features from costing n×m evaluations.
    let r = if w.distance > 0.0 {
        l * (epsilon / w.distance).sqrt()
    } else {
        f64::INFINITY
    };
    let mut by_x: Vec<usize> = (0..heads.len()).collect();
    by_x.sort_by(|&a, &b| {
        heads[a]
            .centroid
            .x
            .total_cmp(&heads[b].centroid.x)
            .then(a.cmp(&b))
    });
    let xs: Vec<f64> = by_x.iter().map(|&j| heads[j].centroid.x).collect();
    let mut near = Vec::new();
    for (i, a) in tails.iter().enumerate() {
        let x = tail_centroids[i].x;
        let lo = xs.partition_point(|&v| v < x - r);
        let hi = xs.partition_point(|&v| v <= x + r);
        near.clear();
        near.extend_from_slice(&by_x[lo..hi.max(lo)]);
        near.sort_unstable();
        for &j in &near {
            let c = edge_cost(a, tail_centroids[i], &heads[j], l, w);
            if c <= epsilon {
                edges.push((i, j, c));
            }
        }
    }
    edges
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ff(c: [f64; 3], area: f64, volume: Option<f64>) -> FrameFeature {
        FrameFeature {
            frame: 0,
            component: 0,
            vertices: vec![],
            centroid: DVec3::from(c),
            area,
            volume,
            closed: volume.is_some(),
        }
    }

    #[test]
    fn cost_is_dimensionless() {
        // Scaling the whole scene by s leaves every cost unchanged.
        let w = CostWeights::default();
        let a = ff([0.0, 0.0, 0.0], 1.0, Some(0.5));
        let b = ff([0.3, 0.1, 0.0], 1.4, Some(0.45));
        let c1 = edge_cost(&a, a.centroid, &b, 2.0, &w);
        let s = 7.5;
        let a2 = ff([0.0; 3], s * s, Some(0.5 * s * s * s));
        let b2 = ff([0.3 * s, 0.1 * s, 0.0], 1.4 * s * s, Some(0.45 * s * s * s));
        let c2 = edge_cost(&a2, a2.centroid, &b2, 2.0 * s, &w);
        assert!((c1 - c2).abs() < 1e-12);
        let expect =
            0.6 * (0.1f64 / 4.0) + 0.2 * (0.4f64 / 4.0).powi(2) + 0.2 * (0.05f64 / 8.0).powi(2);
        assert!((c1 - expect).abs() < 1e-12);
    }

    #[test]
    fn volume_term_only_when_both_closed() {
        let w = CostWeights {
            distance: 0.0,
            area: 0.0,
            volume: 1.0,
        };
        let a = ff([0.0; 3], 1.0, Some(1.0));
        let b = ff([0.0; 3], 1.0, None);
        assert_eq!(edge_cost(&a, a.centroid, &b, 1.0, &w), 0.0);
    }

    #[test]
    fn cutoff_keeps_edges_at_most_epsilon() {
        let t = [ff([0.0; 3], 0.0, None)];
        let h = [
            ff([0.5, 0.0, 0.0], 0.0, None),
            ff([1.0, 0.0, 0.0], 0.0, None),
        ];
        let e = build_frame_pair(&t, &h, &[t[0].centroid], 1.0, &CostWeights::default(), 0.15);
        assert_eq!(e.len(), 1);
        assert_eq!((e[0].0, e[0].1), (0, 0));
        assert!((e[0].2 - 0.15).abs() < 1e-12);
    }
}
