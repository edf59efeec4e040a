//! Multi-object-tracking scores of space-time features against known identities.
//!
//! Each frame feature is labelled with the true object it is (or none). Then, following
//! the standard definitions (Ristani et al. 2016 for the identity scores, Bernardin and
//! Stiefelhagen 2008 and Li et al. 2009 for switches and fragments):
//!
//! - **IDF1** = 2·IDTP / (2·IDTP + IDFP + IDFN): true objects and features are matched one
//!   to one so that the number of frames where a feature is its object (IDTP) is largest
//!   (Hungarian algorithm); IDFP and IDFN count the remaining frames of features and
//!   objects;
//! - **ID switches**: consecutive frames of an object covered by different features;
//! - **fragmentations**: those of the switches where the earlier feature ends (the object's
//!   track is broken rather than handed over);
//! - **completeness**: over objects, the mean fraction of their frames covered by the one
//!   feature that covers most of them.

use std::collections::HashMap;

use crate::feature::SpaceTimeFeature;

/// Scores of a tracking against the truth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackingScores {
    /// IDF1 in [0, 1] (1: every frame on its object's feature); 0 when nothing matches.
    pub idf1: f64,
    /// ID switches, summed over objects.
    pub id_switches: usize,
    /// Fragmentations, summed over objects (at most the switches).
    pub fragmentations: usize,
    /// Mean completeness over objects, in [0, 1]; 0 when there is no object.
    pub completeness: f64,
    /// True objects with at least one labelled frame.
    pub objects: usize,
    /// Space-time features scored, labelled or not.
    pub features: usize,
}

/// Scores `features`; `truth(frame, feature, component)` is the object a frame feature is
/// (`feature` the index into `features`, `component` into its frames).
pub fn tracking_scores(
    features: &[SpaceTimeFeature],
    truth: &dyn Fn(usize, usize, usize) -> Option<usize>,
) -> TrackingScores {
    // object → frame → feature
    let mut by_object: HashMap<usize, Vec<(usize, usize)>> = HashMap::new();
    let mut feature_frames = vec![0usize; features.len()];
    for (fi, f) in features.iter().enumerate() {
        for (k, ff) in f.frames.iter().enumerate() {
            feature_frames[fi] += 1;
            if let Some(o) = truth(ff.frame, fi, k) {
                by_object.entry(o).or_default().push((ff.frame, fi));
            }
        }
    }
    let mut objects: Vec<(usize, Vec<(usize, usize)>)> = by_object.into_iter().collect();
    objects.sort_unstable_by_key(|o| o.0);
    let mut switches = 0;
    let mut fragments = 0;
    let mut completeness = 0.0;
    let mut overlap: Vec<HashMap<usize, usize>> = Vec::with_capacity(objects.len());
    let mut object_frames = 0usize;
    for (_, frames) in &mut objects {
        frames.sort_unstable();
        object_frames += frames.len();
        let mut count: HashMap<usize, usize> = HashMap::new();
        for w in frames.windows(2) {
            if w[1].1 != w[0].1 {
                switches += 1;
                if features[w[0].1].end() == w[0].0 {
                    fragments += 1;
                }
            }
        }
        for &(_, f) in frames.iter() {
            *count.entry(f).or_default() += 1;
        }
        let best = count.values().copied().max().unwrap_or(0);
        completeness += best as f64 / frames.len() as f64;
        overlap.push(count);
    }
    // Objects (rows) to features (columns), maximising the shared frames.
    let (n, m) = (objects.len(), features.len());
    let idtp = if n == 0 || m == 0 {
        0
    } else {
        let (rows, cols) = (n.min(m), n.max(m));
        let mut cost = vec![0f64; rows * cols];
        for (oi, count) in overlap.iter().enumerate() {
            for (&f, &c) in count {
                let (r, col) = if n <= m { (oi, f) } else { (f, oi) };
                cost[r * cols + col] = -(c as f64);
            }
        }
        let assignment = super::cover::hungarian(rows, cols, &cost);
        assignment
            .iter()
            .enumerate()
            .map(|(r, &c)| (-cost[r * cols + c]) as usize)
            .sum()
    };
    let total_features: usize = feature_frames.iter().sum();
    let idfp = total_features - idtp;
    let idfn = object_frames - idtp;
    let idf1 = if idtp == 0 {
        0.0
    } else {
        2.0 * idtp as f64 / (2.0 * idtp as f64 + idfp as f64 + idfn as f64)
    };
    TrackingScores {
        idf1,
        id_switches: switches,
        fragmentations: fragments,
        completeness: if n == 0 { 0.0 } else { completeness / n as f64 },
        objects: n,
        features: m,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::feature::FrameFeature;

    fn feature(id: usize, frames: &[usize]) -> SpaceTimeFeature {
        SpaceTimeFeature {
            id: crate::feature::FeatureId(id),
            frames: frames
                .iter()
                .map(|&t| FrameFeature {
                    frame: t,
                    component: 0,
                    vertices: vec![],
                    centroid: Default::default(),
                    area: 1.0,
                    volume: None,
                    closed: true,
                })
                .collect(),
        }
    }

    #[test]
    fn perfect_tracking_scores_one() {
        let f = vec![feature(0, &[0, 1, 2, 3]), feature(1, &[1, 2, 3])];
        let s = tracking_scores(&f, &|_, fi, _| Some(fi * 10));
        assert_eq!(s.idf1, 1.0);
        assert_eq!((s.id_switches, s.fragmentations), (0, 0));
        assert_eq!(s.completeness, 1.0);
    }

    #[test]
    fn a_swap_and_a_break_are_counted_and_match_a_hand_computation() {
        // Objects A (frames 0–3) and B (0–3); feature 0 is A,A,B,B and feature 1 B,B,A,A:
        // a swap at frame 2. Feature 2 covers nothing.
        let f = vec![
            feature(0, &[0, 1, 2, 3]),
            feature(1, &[0, 1, 2, 3]),
            feature(2, &[5]),
        ];
        let truth = |t: usize, fi: usize, _| match (fi, t) {
            (0, 0 | 1) | (1, 2 | 3) => Some(0),
            (0, _) | (1, _) => Some(1),
            _ => None,
        };
        let s = tracking_scores(&f, &truth);
        // Best matching: A↔0 (2 frames), B↔1 (2 frames): IDTP 4, IDFP 9 − 4, IDFN 8 − 4.
        assert!((s.idf1 - 8.0 / (8.0 + 5.0 + 4.0)).abs() < 1e-12);
        assert_eq!(s.id_switches, 2);
        assert_eq!(s.fragmentations, 0);
        assert_eq!(s.completeness, 0.5);
        // A track broken in two: one switch, one fragmentation.
        let f = vec![feature(0, &[0, 1]), feature(1, &[2, 3])];
        let s = tracking_scores(&f, &|_, _, _| Some(7));
        assert_eq!((s.id_switches, s.fragmentations), (1, 1));
        assert!((s.idf1 - 0.5).abs() < 1e-12);
    }
}
