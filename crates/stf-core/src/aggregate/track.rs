//! The motion tracker: frame features linked by a motion model of each feature's own
//! history (ARCHITECTURE.md D5), the default in place of Eq. 5 and Algorithm 1.
//!
//! Eq. 5 divides area and volume differences by L² and L³, so on a spray (droplets of a few
//! millimetres in a scene of metres) size is ignored, and its single cutoff ε admits
//! centroid jumps of L·√(ε/ω_d) whatever a feature's size and speed. Here:
//!
//! - **Motion.** A feature seen in two frames predicts its next centroid: a closed one
//!   (a droplet in flight) ballistically, `c + (c − c_prev) + g`, an open one (a patch of a
//!   larger surface) by half its velocity, `c + ½(c − c_prev)`, since a patch's centroid
//!   also moves as its region grows and shrinks. The distance term is the distance to the
//!   prediction in units of `σ = ¼ r + v/20 + 1e-4 L`, with r the feature's radius
//!   (`√(A/4π)` closed, `√(A/π)` open) and v its speed per frame: gates scale with size
//!   and speed.
//! - **Gravity** `g` (length units per frame²) is what closed features in flight share:
//!   it is estimated as the median second difference of the closed tracks of a first pass
//!   run without it, then the pass is run again with it (twice at most), unless the user
//!   gives it. Fewer than eight samples: no gravity.
//! - **First links.** A feature seen once has no velocity. Two hypotheses are scored and the
//!   better kept: the velocity of the established closed features near it (within ten
//!   radii, when they agree to 30 %), and a three-frame look-ahead: the candidate j at t+1
//!   and the best k at t+2 must fit one ballistic path, `c_k ≈ 2c_j − c_i + g`. A link
//!   without either support costs a fixed penalty on top of its jump.
//! - **Shape** is scale-free: `|ln(A_j/A_i)| / 0.25`, plus `|ln(V_j/V_i)| / 0.35` when both are
//!   closed (0.5 for the area term when either is open); a closed–open change costs 2.
//! - **Association** per frame pair is a maximum-weight matching: a link costs its score,
//!   an unmatched tail (a death) or head (a birth) costs half the gate (4), so a link is
//!   taken only below the gate (8) and the total over the frame pair is least. Costs are
//!   distances, not squares: two wrong links never sum to less than one right link and one
//!   long wrong one by the triangle inequality, which the squared cost of Eq. 5 violates.
//!
//! Complexity per frame pair with n tails and m heads: candidates come from a uniform grid
//! (at most [`MAX_CANDIDATES`] per tail), so O((n + m)·k) for k features per gate, and the
//! matching is exact (Hungarian) on each connected part of at most [`MAX_EXACT`] nodes,
//! greedy by ascending cost beyond; memory O(n + m + edges).

use std::collections::HashMap;

use glam::DVec3;

use crate::feature::FrameFeature;

/// A link costs at most this (in units of the motion and shape scores).
pub const GATE: f64 = 8.0;
/// The cost of leaving a tail without successor or a head without predecessor.
const UNMATCHED: f64 = GATE / 2.0;
/// A first link with no support from neighbours or look-ahead.
const UNSUPPORTED: f64 = 2.0;
/// Changing from closed to open (a droplet landing) or back.
const TRANSITION: f64 = 2.0;
/// Candidates kept per tail, nearest first.
pub const MAX_CANDIDATES: usize = 16;
/// Largest connected part matched exactly.
pub const MAX_EXACT: usize = 400;

/// What the tracker needs of a frame feature.
#[derive(Debug, Clone, Copy)]
struct Node {
    c: DVec3,
    area: f64,
    volume: Option<f64>,
    closed: bool,
    r: f64,
}

impl Node {
    fn of(f: &FrameFeature) -> Self {
        let area = f.area.max(0.0);
        let r = if f.closed {
            (area / (4.0 * std::f64::consts::PI)).sqrt()
        } else {
            (area / std::f64::consts::PI).sqrt()
        };
        Node {
            c: f.centroid,
            area,
            volume: f.volume.filter(|v| *v > 0.0),
            closed: f.closed,
            r,
        }
    }
}

/// Scale-free shape score of linking `a` to `b`.
fn shape(a: &Node, b: &Node) -> f64 {
    let log_ratio = |x: f64, y: f64| {
        if x > 0.0 && y > 0.0 {
            (x / y).ln().abs()
        } else if x == y {
            0.0
        } else {
            GATE
        }
    };
    let area_scale = if a.closed && b.closed { 0.25 } else { 0.5 };
    let mut s = log_ratio(a.area, b.area) / area_scale;
    if let (Some(va), Some(vb)) = (a.volume, b.volume) {
        s += log_ratio(va, vb) / 0.35;
    }
    if a.closed != b.closed {
        s += TRANSITION;
    }
    s
}

/// The motion tracker's result: links per frame pair `(i, j, cost)` and the gravity used.
#[derive(Debug, Clone)]
pub struct Tracking {
    /// Per frame pair (t, t + 1): the chosen links `(i, j, cost)` from component i of
    /// frame t to component j of frame t + 1.
    pub links: Vec<Vec<(usize, usize, f64)>>,
    /// Candidate edges per frame pair, for display.
    pub candidates: Vec<Vec<(usize, usize, f64)>>,
    /// The gravity used, length units per frame²: given, estimated, or zero when fewer
    /// than eight samples allowed no estimate.
    pub gravity: DVec3,
}

/// Heads of one frame in a uniform grid, for neighbour queries.
struct Grid {
    cell: f64,
    cells: HashMap<(i64, i64, i64), Vec<usize>>,
}

impl Grid {
    fn new(points: &[DVec3], cell: f64) -> Self {
        let mut cells: HashMap<(i64, i64, i64), Vec<usize>> = HashMap::new();
        for (k, p) in points.iter().enumerate() {
            cells.entry(Self::key(*p, cell)).or_default().push(k);
        }
        Grid { cell, cells }
    }

    fn key(p: DVec3, cell: f64) -> (i64, i64, i64) {
        let q = (p / cell).floor();
        (q.x as i64, q.y as i64, q.z as i64)
    }

    /// Indices of points within `radius` of `p`: a scan of the cells it covers, or of every
    /// cell when that is fewer.
    fn within(&self, points: &[DVec3], p: DVec3, radius: f64, out: &mut Vec<usize>) {
        out.clear();
        let span = (radius / self.cell).ceil().min(1e6) as i64;
        let cube = (2 * span + 1).pow(3);
        let r2 = radius * radius;
        if cube as usize > self.cells.len() {
            for idx in self.cells.values() {
                out.extend(idx.iter().filter(|&&k| points[k].distance_squared(p) <= r2));
            }
        } else {
            let (x, y, z) = Self::key(p, self.cell);
            for i in -span..=span {
                for j in -span..=span {
                    for k in -span..=span {
                        if let Some(idx) = self.cells.get(&(x + i, y + j, z + k)) {
                            out.extend(
                                idx.iter().filter(|&&q| points[q].distance_squared(p) <= r2),
                            );
                        }
                    }
                }
            }
        }
        out.sort_unstable();
    }
}

/// Links `frames` (frame features per frame) with the motion tracker. `l` is L(M), used
/// only for a numerical floor of σ; `gravity` is given or estimated.
pub fn track(frames: &[Vec<FrameFeature>], l: f64, gravity: Option<DVec3>) -> Tracking {
    let nodes: Vec<Vec<Node>> = frames
        .iter()
        .map(|f| f.iter().map(Node::of).collect())
        .collect();
    let floor = 1e-4 * l.max(1e-12);
    let Some(g) = gravity else {
        let mut g = DVec3::ZERO;
        let mut result = link_pass(&nodes, g, floor);
        for _ in 0..2 {
            let Some(next) = estimate_gravity(&nodes, &result.links) else {
                break;
            };
            let changed = (next - g).length() > 0.05 * next.length().max(floor);
            g = next;
            result = link_pass(&nodes, g, floor);
            if !changed {
                break;
            }
        }
        return result;
    };
    link_pass(&nodes, g, floor)
}

/// The median second difference of closed tracks, when at least eight are measured.
fn estimate_gravity(nodes: &[Vec<Node>], links: &[Vec<(usize, usize, f64)>]) -> Option<DVec3> {
    let prev = predecessors(nodes, links);
    let mut samples: Vec<DVec3> = Vec::new();
    for t in 2..nodes.len() {
        for (k, n) in nodes[t].iter().enumerate() {
            let Some(j) = prev[t][k] else { continue };
            let Some(i) = prev[t - 1][j] else { continue };
            let (b, a) = (&nodes[t - 1][j], &nodes[t - 2][i]);
            if n.closed && b.closed && a.closed {
                samples.push(n.c - 2.0 * b.c + a.c);
            }
        }
    }
    if samples.len() < 8 {
        return None;
    }
    let median = |f: fn(&DVec3) -> f64| {
        let mut v: Vec<f64> = samples.iter().map(f).collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    Some(DVec3::new(
        median(|v| v.x),
        median(|v| v.y),
        median(|v| v.z),
    ))
}

fn predecessors(
    nodes: &[Vec<Node>],
    links: &[Vec<(usize, usize, f64)>],
) -> Vec<Vec<Option<usize>>> {
    let mut prev: Vec<Vec<Option<usize>>> = nodes.iter().map(|n| vec![None; n.len()]).collect();
    for (t, ls) in links.iter().enumerate() {
        for &(i, j, _) in ls {
            prev[t + 1][j] = Some(i);
        }
    }
    prev
}

/// The prediction of a tail: where it should be next and the σ of that guess.
#[derive(Debug, Clone, Copy)]
struct Prediction {
    at: DVec3,
    sigma: f64,
}

fn sigma(r: f64, speed: f64, floor: f64) -> f64 {
    0.25 * r + 0.05 * speed + floor
}

/// One pass over every frame pair with gravity `g`.
fn link_pass(nodes: &[Vec<Node>], g: DVec3, floor: f64) -> Tracking {
    let frames = nodes.len();
    let mut prev: Vec<Vec<Option<usize>>> = nodes.iter().map(|n| vec![None; n.len()]).collect();
    let mut links = Vec::with_capacity(frames.saturating_sub(1));
    let mut candidates = Vec::with_capacity(frames.saturating_sub(1));
    let centres: Vec<Vec<DVec3>> = nodes
        .iter()
        .map(|n| n.iter().map(|x| x.c).collect())
        .collect();
    let grids: Vec<Grid> = nodes
        .iter()
        .zip(&centres)
        .map(|(n, c)| Grid::new(c, grid_cell(n, floor)))
        .collect();
    let mut near = Vec::new();
    let mut near2 = Vec::new();
    for t in 0..frames.saturating_sub(1) {
        let (tails, heads) = (&nodes[t], &nodes[t + 1]);
        // Velocities of the established tails (seen at t − 1 too).
        let velocity: Vec<Option<DVec3>> = (0..tails.len())
            .map(|i| prev[t][i].map(|p| tails[i].c - nodes[t - 1][p].c))
            .collect();
        let mut edges: Vec<(usize, usize, f64)> = Vec::new();
        for (i, a) in tails.iter().enumerate() {
            let mut scored: Vec<(usize, f64)> = Vec::new();
            match velocity[i] {
                Some(v) => {
                    let prior_closed = prev[t][i].is_some_and(|p| nodes[t - 1][p].closed);
                    let p = predict(a, prior_closed, v, g, floor);
                    grids[t + 1].within(&centres[t + 1], p.at, GATE * p.sigma, &mut near);
                    for &j in &near {
                        let cost = (heads[j].c - p.at).length() / p.sigma + shape(a, &heads[j]);
                        scored.push((j, cost));
                    }
                }
                None => {
                    let prior =
                        neighbour_velocity(tails, &velocity, i, &grids[t], &centres[t], &mut near2);
                    let reach = first_link_reach(a, prior, g, floor);
                    grids[t + 1].within(&centres[t + 1], a.c, reach, &mut near);
                    for &j in &near {
                        let b = &heads[j];
                        let jump = b.c - a.c;
                        let mut motion = f64::INFINITY;
                        if let Some(v) = prior {
                            let s = sigma(a.r, v.length(), floor) + 0.3 * v.length();
                            motion = motion.min((b.c - (a.c + v + g)).length() / s);
                        }
                        if let Some(look) = nodes.get(t + 2) {
                            let at = b.c + jump + if b.closed { g } else { DVec3::ZERO };
                            let s = sigma(b.r, jump.length(), floor);
                            grids[t + 2].within(&centres[t + 2], at, GATE * s, &mut near2);
                            for &k in &near2 {
                                let fit = (look[k].c - at).length() / s + 0.5 * shape(b, &look[k]);
                                motion = motion.min(fit);
                            }
                        }
                        if !motion.is_finite() {
                            motion = UNSUPPORTED + jump.length() / reach.max(floor);
                        }
                        scored.push((j, motion + shape(a, b)));
                    }
                }
            }
            scored.retain(|&(_, c)| c <= GATE);
            scored.sort_by(|x, y| x.1.total_cmp(&y.1).then(x.0.cmp(&y.0)));
            scored.truncate(MAX_CANDIDATES);
            edges.extend(scored.into_iter().map(|(j, c)| (i, j, c)));
        }
        edges.sort_by_key(|e| (e.0, e.1));
        let chosen = super::cover::assign_min_cost(&edges, UNMATCHED);
        for &(i, j, _) in &chosen {
            prev[t + 1][j] = Some(i);
        }
        links.push(chosen);
        candidates.push(edges);
    }
    Tracking {
        links,
        candidates,
        gravity: g,
    }
}

/// A grid cell of about the typical gate of a frame's features.
fn grid_cell(nodes: &[Node], floor: f64) -> f64 {
    let mut r: Vec<f64> = nodes.iter().map(|n| n.r).collect();
    r.sort_by(f64::total_cmp);
    let median = r.get(r.len() / 2).copied().unwrap_or(0.0);
    (4.0 * median).max(10.0 * floor)
}

fn predict(a: &Node, prior_closed: bool, v: DVec3, g: DVec3, floor: f64) -> Prediction {
    if a.closed && prior_closed {
        Prediction {
            at: a.c + v + g,
            sigma: sigma(a.r, v.length(), floor),
        }
    } else if a.closed {
        // Just detached from a larger surface: the velocity from an open centroid is rough.
        Prediction {
            at: a.c + v + g,
            sigma: sigma(a.r, v.length(), floor) + 0.5 * v.length(),
        }
    } else {
        // An open patch's centroid also moves as its region grows and shrinks: trust half
        // its velocity, and let a wrong link's jump widen the next gate only a little.
        Prediction {
            at: a.c + 0.5 * v,
            sigma: sigma(a.r, 0.0, floor) + 0.1 * v.length(),
        }
    }
}

/// The mean velocity of the established closed features within ten radii of tail `i`, if
/// there are some and they agree (their spread is under 30 % of their mean speed).
fn neighbour_velocity(
    tails: &[Node],
    velocity: &[Option<DVec3>],
    i: usize,
    grid: &Grid,
    centres: &[DVec3],
    near: &mut Vec<usize>,
) -> Option<DVec3> {
    let a = &tails[i];
    if !a.closed {
        return None;
    }
    grid.within(centres, a.c, 10.0 * a.r.max(1e-12), near);
    let vs: Vec<DVec3> = near
        .iter()
        .filter(|&&k| k != i && tails[k].closed)
        .filter_map(|&k| velocity[k])
        .collect();
    if vs.is_empty() {
        return None;
    }
    let mean = vs.iter().copied().sum::<DVec3>() / vs.len() as f64;
    let spread =
        (vs.iter().map(|v| (*v - mean).length_squared()).sum::<f64>() / vs.len() as f64).sqrt();
    (spread <= 0.3 * mean.length()).then_some(mean)
}

/// How far a first link may reach: the neighbours' speed with room to spare, or, without
/// neighbours, 40 radii for a closed feature (a droplet of radius r moving up to 40 r per
/// frame) and two for an open patch (a wave crest moves by less than its size per frame),
/// whichever is larger.
fn first_link_reach(a: &Node, prior: Option<DVec3>, g: DVec3, floor: f64) -> f64 {
    let free = if a.closed {
        40.0 * a.r + 10.0 * g.length()
    } else {
        2.0 * a.r
    };
    let from_prior = prior.map_or(0.0, |v| {
        2.0 * v.length() + GATE * sigma(a.r, v.length(), floor)
    });
    free.max(from_prior).max(floor)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A closed droplet of radius r at c.
    fn droplet(frame: usize, component: usize, c: DVec3, r: f64) -> FrameFeature {
        FrameFeature {
            frame,
            component,
            vertices: vec![component as u32],
            centroid: c,
            area: 4.0 * std::f64::consts::PI * r * r,
            volume: Some(4.0 / 3.0 * std::f64::consts::PI * r * r * r),
            closed: true,
        }
    }

    /// Frames of ballistic droplets `(p0, v0, r, birth)` under `g` (per frame²), each frame's
    /// features in the order given (so indices do not follow identities).
    fn ballistic(
        tracks: &[(DVec3, DVec3, f64, usize)],
        frames: usize,
        g: DVec3,
    ) -> (Vec<Vec<FrameFeature>>, Vec<Vec<usize>>) {
        let mut out = vec![Vec::new(); frames];
        let mut ids = vec![Vec::new(); frames];
        for (id, &(p0, v0, r, birth)) in tracks.iter().enumerate() {
            for (t, (f, i)) in out.iter_mut().zip(ids.iter_mut()).enumerate().skip(birth) {
                let k = (t - birth) as f64;
                let c = p0 + v0 * k + 0.5 * g * k * k;
                f.push(droplet(t, f.len(), c, r));
                i.push(id);
            }
        }
        // Reverse every other frame so that the component order carries no identity.
        for (t, (f, i)) in out.iter_mut().zip(ids.iter_mut()).enumerate() {
            if t % 2 == 1 {
                f.reverse();
                i.reverse();
                for (k, x) in f.iter_mut().enumerate() {
                    x.component = k;
                }
            }
        }
        (out, ids)
    }

    /// Whether every link joins the same identity.
    fn links_keep_identities(t: &Tracking, ids: &[Vec<usize>]) -> bool {
        t.links
            .iter()
            .enumerate()
            .all(|(f, ls)| ls.iter().all(|&(i, j, _)| ids[f][i] == ids[f + 1][j]))
    }

    #[test]
    fn sizes_tell_a_big_and_a_small_droplet_apart_at_a_near_pass() {
        // A 27.6 mm and a 7.8 mm droplet cross 2 mm apart (centre to surface distance
        // less than either moves per frame): Eq. 5 ignores their size; the tracker must not.
        let g = DVec3::new(0.0, 0.0, -0.0109);
        let tracks = [
            (
                DVec3::new(0.0, 0.0, 1.0),
                DVec3::new(0.05, 0.0, 0.0),
                0.0276,
                0,
            ),
            (
                DVec3::new(0.5, 0.0376, 1.0),
                DVec3::new(-0.05, 0.0, 0.0),
                0.0078,
                0,
            ),
        ];
        let (frames, ids) = ballistic(&tracks, 12, g);
        let t = track(&frames, 3.0, None);
        assert!(links_keep_identities(&t, &ids));
        assert_eq!(t.links.iter().map(Vec::len).sum::<usize>(), 22);
    }

    #[test]
    fn gravity_is_estimated_along_any_axis_and_at_any_frame_rate() {
        for g in [
            DVec3::new(0.0, 0.0, -9.81 / 900.0),
            DVec3::new(0.0, -9.81 / 576.0, 0.0),
            DVec3::new(9.81 / 3600.0, 0.0, 0.0),
        ] {
            let tracks: Vec<_> = (0..6)
                .map(|k| {
                    let k = k as f64;
                    (
                        DVec3::new(k, 0.3 * k, 2.0),
                        DVec3::new(0.01, 0.02 * k - 0.05, 0.03),
                        0.005 + 0.002 * k,
                        (k as usize) % 3,
                    )
                })
                .collect();
            let (frames, ids) = ballistic(&tracks, 15, g);
            let t = track(&frames, 5.0, None);
            assert!(
                (t.gravity - g).length() < 1e-6 * g.length().max(1.0),
                "{:?} for {g:?}",
                t.gravity
            );
            assert!(links_keep_identities(&t, &ids));
        }
    }

    #[test]
    fn a_new_droplet_near_an_old_position_does_not_take_over() {
        // A stream: droplets emitted 5 cm apart move 12 cm per frame, so each new droplet
        // appears 2 cm from where an older one was.
        let g = DVec3::new(0.0, 0.0, -0.0109);
        let v = DVec3::new(0.06, 0.0, 0.104);
        let tracks: Vec<_> = (0..12)
            .map(|k| {
                let birth = (k as f64 * 0.05 / v.length()) as usize;
                let lag = k as f64 * 0.05 / v.length() - birth as f64;
                (v * -lag + DVec3::new(0.0, 0.0, 0.1), v, 0.006, birth)
            })
            .collect();
        let (frames, ids) = ballistic(&tracks, 10, g);
        let t = track(&frames, 3.0, Some(g));
        assert!(links_keep_identities(&t, &ids));
        // Every droplet continues to the last frame: each frame's droplets all link on.
        let expected: usize = frames[..frames.len() - 1].iter().map(Vec::len).sum();
        let total: usize = t.links.iter().map(Vec::len).sum();
        assert_eq!(total, expected);
        // The stream does hand a new droplet a spot nearer an old one than that one moved.
        let near = (1..frames.len()).any(|f| {
            frames[f].iter().any(|b| {
                frames[f - 1]
                    .iter()
                    .any(|a| (a.centroid - b.centroid).length() < 0.03)
            })
        });
        assert!(near);
    }

    #[test]
    fn two_wrong_links_never_beat_a_right_one() {
        // Tail 0 is exactly predicted at head 0; tail 1's prediction falls between heads 0 and
        // 1. Squared costs would link 0→1 and 1→0 (0.6² + 0.6² < 0² + 1²); distances do not.
        let edges = vec![(0, 0, 0.0), (0, 1, 0.6), (1, 0, 0.6), (1, 1, 1.0)];
        let chosen = crate::aggregate::cover::assign_min_cost(&edges, UNMATCHED);
        assert_eq!(chosen, vec![(0, 0, 0.0), (1, 1, 1.0)]);
    }

    #[test]
    fn thousands_of_specks_aggregate_in_bounded_work() {
        // 3000 still specks per frame on a 1 m grid with a millimetre of jitter, over 8
        // frames: every speck is one feature, and candidates stay bounded per tail.
        let mut rng = crate::synth::SplitMix64(5);
        let frames: Vec<Vec<FrameFeature>> = (0..8)
            .map(|t| {
                (0..3000)
                    .map(|k| {
                        let c = DVec3::new(
                            (k % 55) as f64 * 0.018 + 0.001 * rng.next_f32() as f64,
                            (k / 55) as f64 * 0.018 + 0.001 * rng.next_f32() as f64,
                            0.0,
                        );
                        let mut f = droplet(t, k, c, 0.002);
                        f.closed = false;
                        f.volume = None;
                        f
                    })
                    .collect()
            })
            .collect();
        let t = track(&frames, 1.5, None);
        assert!(t
            .candidates
            .iter()
            .all(|c| c.len() <= MAX_CANDIDATES * 3000));
        let links: usize = t.links.iter().map(Vec::len).sum();
        assert_eq!(links, 7 * 3000);
        assert!(t.links.iter().all(|ls| ls.iter().all(|&(i, j, _)| i == j)));
    }
}
