//! Aggregation (§4.3): frame features linked over time into space-time features.
//!
//! Two trackers ([`Tracker`]). The default, [`track`], links by a motion model of each
//! feature's own history with scale-free shape terms, gates scaled by size and speed and a
//! minimum-cost association per frame pair (ARCHITECTURE.md D5): right on sprays where
//! Eq. 5 swaps droplets. The paper's tracker (`Tracker::Paper`) is kept for comparison:
//!
//! 1. [`graph::build_frame_pair`] gives the candidate edges between frames t and t+1 with
//!    the cost of Eq. 5, keeping an edge iff its cost is at most ε (a dimensionless cutoff,
//!    ARCHITECTURE.md D4).
//! 2. [`cover`] chooses a vertex-disjoint path cover. Because every edge joins consecutive
//!    frames, a path cover is exactly one bipartite matching per frame pair (each frame
//!    feature has at most one successor and one predecessor). The paper's Algorithm 1,
//!    with the in/out-degree rule its proof intends, is [`cover::assign_greedy`]; the
//!    optimal matching (most links, then least total cost) is [`cover::assign_optimal`].
//! 3. Optionally (beyond the paper) the distance term measures from the
//!    centroid predicted by the previous link, `c_i + (c_i − c_pred(i))`, which keeps fast
//!    droplets linked.
//!
//! The whole candidate DAG is returned as a `petgraph` graph for display and inspection.

pub mod cover;
pub mod graph;
pub mod metrics;
pub mod track;

use petgraph::graph::{DiGraph, NodeIndex};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::feature::{FrameFeature, SpaceTimeFeature};

pub use graph::CostWeights;

/// How each frame pair's links are chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum Assignment {
    /// The paper's Algorithm 1 (Kruskal-like, ascending cost), degree rule fixed.
    #[default]
    Greedy,
    /// Maximum number of links, then minimum total cost (Hungarian algorithm).
    Optimal,
}

/// Which tracker links frame features.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Tracker {
    /// The motion tracker ([`track`]).
    #[default]
    Motion,
    /// Eq. 5 and Algorithm 1 (`weights`, `epsilon`, `assignment`, `predict`).
    Paper,
}

/// Parameters of aggregation (§4.3). Fields marked "Paper tracker" apply only with
/// [`Tracker::Paper`], "Motion tracker" only with [`Tracker::Motion`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AggregateParams {
    /// Which tracker links frame features (ARCHITECTURE.md D5).
    pub tracker: Tracker,
    /// Motion tracker: the acceleration free-flying features share, in length units per
    /// frame² (z-up metres at 30 fps: (0, 0, −0.0109)); `None` estimates it.
    pub gravity: Option<glam::DVec3>,
    /// Paper tracker: Eq. 5's weights.
    pub weights: CostWeights,
    /// Paper tracker: ε, edges with ω > ε are discarded.
    pub epsilon: f64,
    /// Paper tracker: greedy (Algorithm 1) or optimal matching.
    pub assignment: Assignment,
    /// Paper tracker: measure distances from the centroid predicted by the previous link.
    pub predict: bool,
}

impl Default for AggregateParams {
    fn default() -> Self {
        Self {
            tracker: Tracker::Motion,
            gravity: None,
            weights: CostWeights::default(),
            epsilon: 0.01,
            assignment: Assignment::Greedy,
            predict: false,
        }
    }
}

impl AggregateParams {
    /// The paper's tracker with its defaults (Eq. 5, ε = 0.01, greedy Algorithm 1).
    pub fn paper() -> Self {
        Self {
            tracker: Tracker::Paper,
            ..Self::default()
        }
    }
}

impl AggregateParams {
    /// Checks that the weights and ε are finite and in [0, 1e6], and gravity, when given,
    /// finite and at most 1e9 per component.
    pub fn validate(&self) -> Result<()> {
        let w = &self.weights;
        if ![w.distance, w.area, w.volume, self.epsilon]
            .iter()
            .all(|x| x.is_finite() && *x >= 0.0)
        {
            return Err(Error::invalid_parameter(
                "cost weights and epsilon must be finite and non-negative",
            ));
        }
        if ![w.distance, w.area, w.volume, self.epsilon]
            .iter()
            .all(|x| *x <= 1e6)
        {
            return Err(Error::invalid_parameter(
                "cost weights and epsilon must be at most 1e6",
            ));
        }
        if self
            .gravity
            .is_some_and(|g| !g.is_finite() || g.abs().max_element() > 1e9)
        {
            return Err(Error::invalid_parameter(
                "gravity must be three finite numbers (length units per frame²)",
            ));
        }
        Ok(())
    }
}

/// A node of the frame-feature graph: frame and component index.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct FrameFeatureId {
    /// t: the frame (0-based).
    pub frame: usize,
    /// k: the component's index in its frame ([`FrameFeature::component`]).
    pub component: usize,
}

/// The result of aggregation.
#[derive(Debug, Clone)]
pub struct Aggregation {
    /// Every candidate edge (ω ≤ ε) with its cost.
    pub graph: DiGraph<FrameFeatureId, f64>,
    /// The chosen links `(t, i) → (t + 1, j)` with their costs.
    pub links: Vec<(FrameFeatureId, FrameFeatureId, f64)>,
    /// The paths of the links: one space-time feature per frame feature without a
    /// predecessor, numbered by first frame, then component.
    pub features: Vec<SpaceTimeFeature>,
    /// The gravity the motion tracker used (given or estimated); `None` for the paper's.
    pub gravity: Option<glam::DVec3>,
}

/// Links the frame features of consecutive frames into space-time features.
///
/// `frames[t]` holds the frame features of frame t (their `frame` field must be t and their
/// `component` their index). `characteristic_length` is L(M) of the whole sequence. Features
/// are numbered by first frame, then component.
pub fn aggregate(
    frames: Vec<Vec<FrameFeature>>,
    characteristic_length: f64,
    params: &AggregateParams,
) -> Result<Aggregation> {
    params.validate()?;
    if !(characteristic_length > 0.0 && characteristic_length.is_finite()) {
        return Err(Error::invalid_parameter(format!(
            "characteristic length must be positive, got {characteristic_length}"
        )));
    }
    let mut g = DiGraph::new();
    let nodes: Vec<Vec<NodeIndex>> = frames
        .iter()
        .enumerate()
        .map(|(t, ff)| {
            (0..ff.len())
                .map(|k| {
                    g.add_node(FrameFeatureId {
                        frame: t,
                        component: k,
                    })
                })
                .collect()
        })
        .collect();
    let (pairs, gravity) = match params.tracker {
        Tracker::Motion => {
            let tracking = track::track(&frames, characteristic_length, params.gravity);
            let pairs: Vec<_> = tracking
                .candidates
                .into_iter()
                .zip(tracking.links)
                .collect();
            (pairs, Some(tracking.gravity))
        }
        Tracker::Paper => (paper_links(&frames, characteristic_length, params), None),
    };
    let mut next: Vec<Vec<Option<usize>>> = frames.iter().map(|f| vec![None; f.len()]).collect();
    let mut prev: Vec<Vec<Option<usize>>> = next.clone();
    let mut links = Vec::new();
    for (t, (edges, chosen)) in pairs.into_iter().enumerate() {
        for &(i, j, w) in &edges {
            g.add_edge(nodes[t][i], nodes[t + 1][j], w);
        }
        for (i, j, w) in chosen {
            next[t][i] = Some(j);
            prev[t + 1][j] = Some(i);
            links.push((
                FrameFeatureId {
                    frame: t,
                    component: i,
                },
                FrameFeatureId {
                    frame: t + 1,
                    component: j,
                },
                w,
            ));
        }
    }
    // Paths start at nodes without a predecessor.
    let mut slots: Vec<Vec<Option<FrameFeature>>> = frames
        .into_iter()
        .map(|f| f.into_iter().map(Some).collect())
        .collect();
    let mut features = Vec::new();
    for t in 0..slots.len() {
        for k in 0..slots[t].len() {
            if prev[t].get(k).copied().flatten().is_some() {
                continue;
            }
            let mut path = Vec::new();
            let (mut tt, mut kk) = (t, k);
            loop {
                if let Some(f) = slots[tt][kk].take() {
                    path.push(f);
                }
                match next[tt][kk] {
                    Some(j) => {
                        tt += 1;
                        kk = j;
                    }
                    None => break,
                }
            }
            features.push(SpaceTimeFeature {
                id: crate::feature::FeatureId(features.len()),
                frames: path,
            });
        }
    }
    Ok(Aggregation {
        graph: g,
        links,
        features,
        gravity,
    })
}

/// The paper's tracker: per frame pair, the candidate edges of Eq. 5 under ε and the links
/// Algorithm 1 (or the optimal matching) chooses.
#[allow(clippy::type_complexity)]
fn paper_links(
    frames: &[Vec<FrameFeature>],
    characteristic_length: f64,
    params: &AggregateParams,
) -> Vec<(Vec<(usize, usize, f64)>, Vec<(usize, usize, f64)>)> {
    let mut prev: Vec<Vec<Option<usize>>> = frames.iter().map(|f| vec![None; f.len()]).collect();
    let mut out = Vec::new();
    for t in 0..frames.len().saturating_sub(1) {
        let predicted: Vec<glam::DVec3> = frames[t]
            .iter()
            .enumerate()
            .map(
                |(i, f)| match (params.predict, t.checked_sub(1).and_then(|_| prev[t][i])) {
                    (true, Some(p)) => 2.0 * f.centroid - frames[t - 1][p].centroid,
                    _ => f.centroid,
                },
            )
            .collect();
        let edges = graph::build_frame_pair(
            &frames[t],
            &frames[t + 1],
            &predicted,
            characteristic_length,
            &params.weights,
            params.epsilon,
        );
        let chosen = match params.assignment {
            Assignment::Greedy => cover::assign_greedy(&edges),
            Assignment::Optimal => cover::assign_optimal(&edges),
        };
        for &(i, j, _) in &chosen {
            prev[t + 1][j] = Some(i);
        }
        out.push((edges, chosen));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    fn ff(frame: usize, component: usize, c: [f64; 3], area: f64) -> FrameFeature {
        FrameFeature {
            frame,
            component,
            vertices: vec![component as u32],
            centroid: DVec3::from(c),
            area,
            volume: None,
            closed: false,
        }
    }

    #[test]
    fn two_tracks_cross_without_swapping() {
        // Two blobs moving along x in opposite directions at y = 0 and y = 1.
        let frames: Vec<Vec<FrameFeature>> = (0..6)
            .map(|t| {
                let x = t as f64 * 0.1;
                vec![
                    ff(t, 0, [x, 0.0, 0.0], 0.01),
                    ff(t, 1, [1.0 - x, 1.0, 0.0], 0.02),
                ]
            })
            .collect();
        for (tracker, assignment) in [
            (Tracker::Paper, Assignment::Greedy),
            (Tracker::Paper, Assignment::Optimal),
            (Tracker::Motion, Assignment::Greedy),
        ] {
            let params = AggregateParams {
                tracker,
                assignment,
                ..Default::default()
            };
            let a = aggregate(frames.clone(), 10.0, &params).unwrap();
            assert_eq!(a.features.len(), 2);
            for f in &a.features {
                assert_eq!((f.start(), f.end()), (0, 5));
                let y = f.frames[0].centroid.y;
                assert!(f.frames.iter().all(|x| x.centroid.y == y));
            }
            assert_eq!(a.links.len(), 10);
            assert_eq!(a.graph.node_count(), 12);
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(100))]
        /// Every frame feature lies on exactly one path, paths advance one frame per step,
        /// and every link is a candidate edge (ω ≤ ε).
        #[test]
        fn path_cover_is_vertex_disjoint_and_consecutive(
            counts in proptest::collection::vec(0usize..6, 1..8),
            seed in 0u64..1000,
            greedy in proptest::bool::ANY,
            predict in proptest::bool::ANY,
            paper in proptest::bool::ANY,
        ) {
            let mut rng = crate::synth::SplitMix64(seed);
            let frames: Vec<Vec<FrameFeature>> = counts.iter().enumerate().map(|(t, &n)| {
                (0..n).map(|k| ff(t, k, [rng.next_f32() as f64, rng.next_f32() as f64, 0.0], rng.next_f32() as f64 * 0.1)).collect()
            }).collect();
            let params = AggregateParams {
                tracker: if paper { Tracker::Paper } else { Tracker::Motion },
                assignment: if greedy { Assignment::Greedy } else { Assignment::Optimal },
                predict,
                epsilon: 0.05,
                ..Default::default()
            };
            let a = aggregate(frames.clone(), 1.0, &params).unwrap();
            let mut seen = std::collections::HashSet::new();
            for f in &a.features {
                proptest::prop_assert!(!f.frames.is_empty());
                for w in f.frames.windows(2) {
                    proptest::prop_assert_eq!(w[1].frame, w[0].frame + 1);
                }
                for x in &f.frames {
                    proptest::prop_assert!(seen.insert((x.frame, x.component)), "frame feature on two paths");
                }
            }
            let total: usize = counts.iter().sum();
            proptest::prop_assert_eq!(seen.len(), total);
            let cutoff = if paper { params.epsilon } else { track::GATE };
            for (s, t, w) in &a.links {
                proptest::prop_assert_eq!(t.frame, s.frame + 1);
                proptest::prop_assert!(*w <= cutoff);
            }
        }
    }

    #[test]
    fn cutoff_splits_a_jump() {
        let frames = vec![
            vec![ff(0, 0, [0.0; 3], 0.0)],
            vec![ff(1, 0, [9.0, 0.0, 0.0], 0.0)],
        ];
        let params = AggregateParams {
            epsilon: 0.3,
            ..AggregateParams::paper()
        };
        let a = aggregate(frames, 10.0, &params).unwrap();
        // ω = 0.6 · 0.81 > 0.3: no edge, two one-frame features.
        assert_eq!(a.features.len(), 2);
        assert_eq!(a.graph.edge_count(), 0);
    }

    #[test]
    fn prediction_keeps_a_fast_drop_linked_to_itself() {
        // A fast drop falls past a static blob; without prediction it is matched to the
        // blob's position at the wrong moment.
        let l = 1.0;
        let mut frames = Vec::new();
        for t in 0..4 {
            let z = 1.0 - 0.3 * t as f64;
            frames.push(vec![
                ff(t, 0, [0.0, 0.0, z], 0.001),
                ff(t, 1, [0.0, 0.0, 0.4 - 0.001 * t as f64], 0.001),
            ]);
        }
        // At frame 2 the drop (z = 0.4) and the blob coincide; they reorder by index.
        let params = AggregateParams {
            predict: true,
            epsilon: 1.0,
            ..AggregateParams::paper()
        };
        let a = aggregate(frames, l, &params).unwrap();
        let drop = a
            .features
            .iter()
            .find(|f| f.frames[0].centroid.z == 1.0)
            .unwrap();
        let zs: Vec<f64> = drop.frames.iter().map(|f| f.centroid.z).collect();
        assert!(zs.windows(2).all(|w| w[1] < w[0] - 0.2), "{zs:?}");
    }
}
