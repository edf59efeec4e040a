//! Paste (§5.2, ARCHITECTURE.md D7): insert one frame of a clip into a target frame.
//!
//! The clip is placed by an affine map `T(x) = at + L (x − anchor)`, `L = R · diag(scale)`,
//! where `anchor` is a fixed point of the clip (its first frame's centre), so a clip pasted
//! with `at = anchor`, no rotation and unit scale lands where it was copied from.
//!
//! - A mesh representation is transformed by T and appended to the target.
//! - A stamp is inserted as the paper says, with two refinements:
//!   1. if the target's edges under the stamp are longer than its detail (the source's
//!      median edge, times `refine_factor`), they are bisected first ([`crate::mesh::refine`]);
//!   2. Π grows by dilation from the target vertex nearest the placed stamp origin (Eq. 7)
//!      through the vertices whose preimage under T lies over the stamp's extent (within
//!      one extent of its plane), and keeps those over a covered texel. The paper grows
//!      over the footprint itself, which finds nothing when the origin is uncovered (the
//!      crater inside a crown).
//!
//!   Π is relaxed to its membrane Π' (the footprint is where S' covered the maps, so
//!   pasting a stamp back where it came from relaxes the same patch the cut did); each Π'
//!   vertex samples the maps bilinearly at its projection; the displacement, mapped by L,
//!   is rotated by the rotation taking the placed stamp normal to the Π' normal, and added
//!   to Π'. Where the stamp covers only part of a vertex's texels the result blends toward
//!   the untouched target by the covered fraction, so the target keeps its own detail
//!   outside the stamp.
//! - `weight` scales the displacement (fade in and out); a mesh part is added only when
//!   `weight ≥ 0.5` (meshes cannot be faded by displacement).
//!
//! Several pastes apply in order, each to the result of the previous one; overlapping
//! stamps therefore compose (the later one relaxes and displaces the earlier result).

use glam::{Mat3, Quat, Vec2, Vec3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::footprint::{self, Footprint};
use crate::clip::membrane::membrane_positions;
use crate::clip::stamp::{boundary_vertices, Stamp};
use crate::clip::{sub_mesh, FrameRep};
use crate::error::{Error, Result};
use crate::mesh::{TriMesh, VertexAdjacency, VertexTriangles};

/// Where and how a clip is placed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Placement {
    /// The clip point that `at` receives.
    pub anchor: Vec3,
    /// The target point the anchor goes to.
    pub at: Vec3,
    /// The rotation R about the anchor, applied after the scale.
    pub rotation: Quat,
    /// Per-axis scale in the clip's axes, applied before the rotation (non-zero; a
    /// negative product mirrors, and appended meshes are rewound).
    pub scale: Vec3,
}

impl Placement {
    /// The placement that leaves a clip where it was copied from: `at = anchor`, no
    /// rotation, unit scale.
    pub fn identity(anchor: Vec3) -> Self {
        Self {
            anchor,
            at: anchor,
            rotation: Quat::IDENTITY,
            scale: Vec3::ONE,
        }
    }

    /// The linear part of the placement, `L = R · diag(scale)`.
    pub fn linear(&self) -> Mat3 {
        Mat3::from_quat(self.rotation) * Mat3::from_diagonal(self.scale)
    }

    /// A clip point in the target: `T(x) = at + L (x − anchor)`.
    pub fn target_from_clip(&self, x: Vec3) -> Vec3 {
        self.at + self.linear() * (x - self.anchor)
    }

    /// A clip-space normal carried into the target (inverse transpose, normalised).
    pub fn normal_to_target(&self, n: Vec3) -> Vec3 {
        (self.linear().inverse().transpose() * n).normalize_or_zero()
    }

    /// Checks that every field is finite and no scale component is within 1e-6 of zero.
    pub fn validate(&self) -> Result<()> {
        let ok = self.anchor.is_finite()
            && self.at.is_finite()
            && self.rotation.is_finite()
            && self.scale.is_finite()
            && self.scale.abs().min_element() > 1e-6;
        if ok {
            Ok(())
        } else {
            Err(Error::invalid_parameter(
                "placement must be finite with non-zero scale",
            ))
        }
    }
}

/// When a clip plays in the target (ARCHITECTURE.md D8): clip frame k of a clip pasted at
/// target frame `t0` with time scale `time_scale` shows at target frame `t0 + k·time_scale`,
/// so target frame t shows clip time `(t − t0) / time_scale`, a fractional clip frame
/// (what is shown between clip frames: [`super::clip_edit`]).
/// Fades ramp the displacement weight linearly over the first `fade_in` and the last
/// `fade_out` target frames of the clip's span.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    /// The target frame where the clip's first frame shows (in the frames the caller
    /// passes as `t`).
    pub t0: i64,
    /// Target frames per clip frame: 2 plays the clip at half speed; in [0.01, 100].
    pub time_scale: f32,
    /// Target frames over which the weight ramps up at the start of the span (0: none).
    pub fade_in: u32,
    /// Target frames over which the weight ramps down at the end of the span (0: none).
    pub fade_out: u32,
}

impl Default for Timing {
    fn default() -> Self {
        Self {
            t0: 0,
            time_scale: 1.0,
            fade_in: 0,
            fade_out: 0,
        }
    }
}

impl Timing {
    /// Checks that the time scale is finite and in [0.01, 100], and the first frame a
    /// frame number ([`crate::io::sequence::FRAME_NUMBER_LIMIT`] at most either way).
    pub fn validate(&self) -> Result<()> {
        if !(self.time_scale.is_finite() && self.time_scale >= 0.01 && self.time_scale <= 100.0) {
            return Err(Error::invalid_parameter(format!(
                "time scale must be in [0.01, 100], got {}",
                self.time_scale
            )));
        }
        let limit = crate::io::sequence::FRAME_NUMBER_LIMIT;
        if self.t0.unsigned_abs() > limit.unsigned_abs() {
            return Err(Error::invalid_parameter(format!(
                "frame {} is beyond ±2^40 and not a frame number",
                self.t0
            )));
        }
        Ok(())
    }

    /// The target frame where clip frame `k` shows (rounded to the nearest frame).
    pub fn target_frame_of(&self, k: usize) -> i64 {
        // Saturating: a `Timing` that was never validated must not overflow either.
        self.t0
            .saturating_add((k as f32 * self.time_scale).round() as i64)
    }

    /// The target frames a clip of `clip_len` frames plays in, first and last included
    /// (`None` for an empty clip).
    pub fn target_frames(&self, clip_len: usize) -> Option<std::ops::RangeInclusive<i64>> {
        let last = clip_len.checked_sub(1)?;
        Some(self.t0..=self.target_frame_of(last))
    }

    /// The clip time (a fractional clip frame in `[0, clip_len − 1]`) at target frame `t`
    /// and the fade weight, if the clip plays then.
    pub fn clip_time_at(&self, clip_len: usize, t: i64) -> Option<(f32, f32)> {
        if clip_len == 0 {
            return None;
        }
        let span = self.target_frame_of(clip_len - 1) - self.t0; // last target frame offset
        let dt = t.checked_sub(self.t0)?;
        if dt < 0 || dt > span {
            return None;
        }
        let u = (dt as f32 / self.time_scale).min((clip_len - 1) as f32);
        let ramp = |n: u32, x: i64| {
            if n == 0 {
                1.0
            } else {
                ((x as f32 + 1.0) / (n as f32 + 1.0)).min(1.0)
            }
        };
        let w = ramp(self.fade_in, dt).min(ramp(self.fade_out, span - dt));
        Some((u, w))
    }
}

/// Bilinear sample of a stamp at plane coordinates `p`: (covered fraction, displacement,
/// normal), each texel weighted by its coverage.
pub fn sample(stamp: &Stamp, p: Vec2) -> (f32, Vec3, Vec3) {
    let g = stamp.grid();
    let ts = g.texel_size();
    let f = (p - g.min) / ts - 0.5;
    let (fx, fy) = (f.x.floor(), f.y.floor());
    let (tx, ty) = (f.x - fx, f.y - fy);
    let mut cov = 0.0;
    let mut d = Vec3::ZERO;
    let mut n = Vec3::ZERO;
    for (dx, dy, w) in [
        (0, 0, (1.0 - tx) * (1.0 - ty)),
        (1, 0, tx * (1.0 - ty)),
        (0, 1, (1.0 - tx) * ty),
        (1, 1, tx * ty),
    ] {
        let (i, j) = (fx as i64 + dx, fy as i64 + dy);
        if i < 0 || j < 0 || i >= g.nx as i64 || j >= g.ny as i64 {
            continue;
        }
        let k = j as usize * g.nx + i as usize;
        if stamp.coverage[k] {
            cov += w;
            d += w * Vec3::from(stamp.displacement[k]);
            n += w * Vec3::from(stamp.normal_map[k]);
        }
    }
    if cov > 0.0 {
        (cov, d / cov, (n / cov).normalize_or_zero())
    } else {
        (0.0, Vec3::ZERO, Vec3::ZERO)
    }
}

/// What a stamp does to the surface under it (ARCHITECTURE.md D7).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PasteMode {
    /// §5.2 as the paper writes it: the vertices of Π are displaced, so the target keeps
    /// its own detail under the stamp (waves under a pasted wake).
    #[default]
    Add,
    /// The detail of Π is replaced: Π is relaxed to its membrane Π' and displaced from
    /// there. For pasting over a feature of the same kind to substitute it (equivalent to
    /// cutting it first); after a cut the surface is already relaxed and both agree.
    Replace,
}

/// How pastes are done.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PasteOptions {
    /// Refine the target under a stamp before inserting it, splitting its edges longer
    /// than `refine_factor` × the stamp's detail (the source's median edge, as placed).
    pub refine: bool,
    /// The edge length, in stamp details, above which the target is refined (default 2).
    pub refine_factor: f32,
    /// Whether a stamp adds to the target's detail or replaces it (default: add).
    pub mode: PasteMode,
}

impl Default for PasteOptions {
    fn default() -> Self {
        Self {
            refine: true,
            refine_factor: 2.0,
            mode: PasteMode::Add,
        }
    }
}

/// One stamp to insert: `weight` scales its displacement (fades); `blend` is its share
/// when stamps of neighbouring clip frames are blended in time (the shares sum to 1).
/// `on_surface` finds its footprint over the target surface from the point nearest its
/// placed origin instead of by projection on its plane ([`super::footprint`]).
#[derive(Debug, Clone, Copy)]
pub struct StampLayer<'a> {
    /// The stamp, in clip space.
    pub stamp: &'a Stamp,
    /// Where it is placed in the target.
    pub placement: Placement,
    /// Scales the stamp's displacement (fades; 1: the full stamp).
    pub weight: f32,
    /// Its share of a blend of neighbouring clip frames' stamps (1 when alone).
    pub blend: f32,
    /// Find the footprint over the target surface rather than by projection on the
    /// stamp's plane.
    pub on_surface: bool,
}

/// Pastes one clip frame into `target` with displacement weight `weight`.
pub fn paste_frame(
    target: &TriMesh,
    rep: &FrameRep,
    placement: &Placement,
    weight: f32,
    options: &PasteOptions,
) -> Result<TriMesh> {
    target.validate()?;
    placement.validate()?;
    match rep {
        FrameRep::Mesh(m) => {
            let mut out = target.clone();
            append_mesh(&mut out, m, placement, weight);
            Ok(out)
        }
        FrameRep::Stamp(s) => paste_stamps(
            target,
            &[StampLayer {
                stamp: s,
                placement: *placement,
                weight,
                blend: 1.0,
                on_surface: false,
            }],
            options,
        ),
    }
}

/// Appends a mesh part under `placement` if `weight ≥ ½`.
pub fn append_mesh(out: &mut TriMesh, m: &TriMesh, placement: &Placement, weight: f32) {
    if weight < 0.5 {
        return;
    }
    let mut placed = m.clone();
    for p in &mut placed.positions {
        *p = placement.target_from_clip(*p);
    }
    if placement.scale.x * placement.scale.y * placement.scale.z < 0.0 {
        placed.flip_winding(); // a mirror turns the surface inside out
    }
    out.append(&placed);
}

/// Binned surface-area split of `order` (triangle indices into `boxes`): in 2D the chance
/// that a query point falls in a box is its area, so a split costs the left box's area
/// times its count plus the right's, tried at 16 bins of the centres along either axis.
/// Reorders `order` so that the left part comes first and returns its length; `None`
/// when the centres cannot be told apart, and the caller halves instead.
fn sah_split(boxes: &[(Vec2, Vec2)], order: &mut [u32]) -> Option<usize> {
    const BINS: usize = 16;
    const EMPTY: (Vec2, Vec2) = (Vec2::splat(f32::INFINITY), Vec2::splat(f32::NEG_INFINITY));
    let centre = |k: u32| {
        let (l, h) = boxes[k as usize];
        0.5 * (l + h)
    };
    let (mut clo, mut chi) = EMPTY;
    for &k in order.iter() {
        clo = clo.min(centre(k));
        chi = chi.max(centre(k));
    }
    let area = |(lo, hi): (Vec2, Vec2)| {
        let d = (hi - lo).max(Vec2::ZERO);
        d.x * d.y
    };
    let grow = |(lo, hi): (Vec2, Vec2), (l, h): (Vec2, Vec2)| (lo.min(l), hi.max(h));
    // NaN or equal centres give no width, and a NaN centre falls in bin 0.
    let width = chi - clo;
    let bin = |k: u32, axis: usize| {
        ((centre(k)[axis] - clo[axis]) / width[axis] * BINS as f32).clamp(0.0, (BINS - 1) as f32)
            as usize
    };
    let mut best: Option<(f32, usize, usize)> = None;
    for axis in 0..2 {
        if !(width[axis] > 0.0 && width[axis].is_finite()) {
            continue;
        }
        let mut bins = [(EMPTY, 0usize); BINS];
        for &k in order.iter() {
            let b = &mut bins[bin(k, axis)];
            b.0 = grow(b.0, boxes[k as usize]);
            b.1 += 1;
        }
        // Box and count of bins i.. for each i, then one sweep from the left.
        let mut right = [(0.0f32, 0usize); BINS];
        let (mut acc, mut n) = (EMPTY, 0);
        for i in (1..BINS).rev() {
            acc = grow(acc, bins[i].0);
            n += bins[i].1;
            right[i] = (area(acc), n);
        }
        let (mut acc, mut n) = (EMPTY, 0);
        for i in 1..BINS {
            acc = grow(acc, bins[i - 1].0);
            n += bins[i - 1].1;
            let (right_area, right_n) = right[i];
            if n == 0 || right_n == 0 {
                continue;
            }
            let cost = area(acc) * n as f32 + right_area * right_n as f32;
            if best.is_none_or(|(c, ..)| cost < c) {
                best = Some((cost, axis, i));
            }
        }
    }
    let (_, axis, split) = best?;
    let mut left = 0;
    for i in 0..order.len() {
        if bin(order[i], axis) < split {
            order.swap(i, left);
            left += 1;
        }
    }
    Some(left)
}

/// Point location in a vector stamp's base triangles (their (u, v) projection), through a
/// bounding-box hierarchy: a membrane squeezes most of a tall patch's triangles into a small
/// spot, where a uniform grid would put them all in one bucket. The hierarchy is kept with
/// the stamp for its next paste (ARCHITECTURE.md D22).
struct VectorLocator<'a> {
    v: &'a crate::clip::stamp::VectorStamp,
    tree: std::sync::Arc<LocatorTree>,
}

/// The hierarchy of a [`VectorLocator`], a function of its stamp's base and triangles.
pub(crate) struct LocatorTree {
    /// Triangle indices, ordered so that every node's triangles are contiguous.
    order: Vec<u32>,
    /// The box of triangle `order[i]` grown well past where its barycentric slack
    /// reaches: a point outside it is not in the triangle, which is then not measured.
    reach: Vec<(Vec2, Vec2)>,
    nodes: Vec<BoxNode>,
}

/// A node of the hierarchy: its box (grown by `BOX_SLACK`), the most any height
/// interpolated in it can be, and either its two children or its triangles.
struct BoxNode {
    lo: Vec2,
    hi: Vec2,
    top: f32,
    /// Children (left, right) when `count` is 0, else `order[first..first + count]`.
    first: u32,
    count: u32,
}

const LEAF: usize = 8;

/// How far outside a base triangle (in barycentric weight) a point still samples it.
const SLACK_W: f32 = 1e-3;

/// How far outside a node's box (in stamp coordinates) a point is still searched in it:
/// a point on a shared edge or vertex (as the vertices of a relaxed patch are) is inside
/// the triangles there only up to rounding.
const BOX_SLACK: f32 = 1e-6;

/// Depth below which a node is split where the surface-area cost is least; deeper nodes
/// are halved, so that no input, however uneven, makes the tree deeper than
/// `SAH_DEPTH` + 30 for `u32` triangle counts.
const SAH_DEPTH: usize = 24;

/// The traversal stack: it holds at most the tree's depth + 1 entries (54 + 1, above).
const STACK: usize = 64;

impl<'a> VectorLocator<'a> {
    /// The locator of `v`: the hierarchy kept with it when its base and triangles are
    /// those it was built from, else built now (and kept); `None` for an empty stamp.
    fn new(v: &'a crate::clip::stamp::VectorStamp) -> Option<Self> {
        let tree = v
            .locator
            .get_or_build(v.fingerprint(), || LocatorTree::build(v))?;
        Some(Self { v, tree })
    }

    /// (covered, displacement, normal) at plane point `p`: see [`LocatorTree::sample`].
    fn sample(&self, p: Vec2) -> (f32, Vec3, Vec3) {
        self.tree.sample(self.v, p)
    }
}

impl LocatorTree {
    fn build(v: &crate::clip::stamp::VectorStamp) -> Option<Self> {
        if v.triangles.is_empty() || v.base.is_empty() {
            return None;
        }
        let boxes: Vec<(Vec2, Vec2)> = v
            .triangles
            .iter()
            .map(|t| {
                let c = t.map(|i| v.base[i as usize].truncate());
                (c[0].min(c[1]).min(c[2]), c[0].max(c[1]).max(c[2]))
            })
            .collect();
        // A height interpolated in a triangle with weights of at least −SLACK_W each is
        // at most its highest corner plus 2·SLACK_W of its height range; a little more
        // covers the rounding. NaN corners give an infinite bound (never pruned).
        let tops: Vec<f32> = v
            .triangles
            .iter()
            .map(|t| {
                let z = t.map(|i| v.base[i as usize].z);
                let (lo, hi) = (z[0].min(z[1]).min(z[2]), z[0].max(z[1]).max(z[2]));
                let top = hi + 2.0 * SLACK_W * (hi - lo) + 1e-5 * (hi.abs() + lo.abs());
                if top.is_nan() {
                    f32::INFINITY
                } else {
                    top
                }
            })
            .collect();
        let mut order: Vec<u32> = (0..v.triangles.len() as u32).collect();
        let mut nodes = Vec::new();
        // Iterative build: (node index, range start, range end, depth).
        nodes.push(BoxNode {
            lo: Vec2::ZERO,
            hi: Vec2::ZERO,
            top: f32::INFINITY,
            first: 0,
            count: 0,
        });
        let mut stack = vec![(0usize, 0usize, order.len(), 0usize)];
        while let Some((node, a, b, depth)) = stack.pop() {
            let (mut lo, mut hi) = (Vec2::splat(f32::INFINITY), Vec2::splat(f32::NEG_INFINITY));
            let mut top = f32::NEG_INFINITY;
            for &k in &order[a..b] {
                lo = lo.min(boxes[k as usize].0);
                hi = hi.max(boxes[k as usize].1);
                top = top.max(tops[k as usize]);
            }
            nodes[node].lo = lo - BOX_SLACK;
            nodes[node].hi = hi + BOX_SLACK;
            nodes[node].top = top;
            if b - a <= LEAF {
                nodes[node].first = a as u32;
                nodes[node].count = (b - a) as u32;
                continue;
            }
            let sah = (depth < SAH_DEPTH)
                .then(|| sah_split(&boxes, &mut order[a..b]))
                .flatten();
            let mid = match sah {
                Some(m) => a + m,
                None => {
                    let axis = usize::from(hi.y - lo.y > hi.x - lo.x);
                    let mid = (a + b) / 2;
                    let centre = |k: &u32| {
                        let (l, h) = boxes[*k as usize];
                        (l + h)[axis]
                    };
                    order[a..b]
                        .select_nth_unstable_by(mid - a, |x, y| centre(x).total_cmp(&centre(y)));
                    mid
                }
            };
            let left = nodes.len();
            for _ in 0..2 {
                nodes.push(BoxNode {
                    lo,
                    hi,
                    top,
                    first: 0,
                    count: 0,
                });
            }
            nodes[node].first = left as u32;
            stack.push((left, a, mid, depth + 1));
            stack.push((left + 1, mid, b, depth + 1));
        }
        // Weights of at least −SLACK_W each keep a point within the triangle scaled by
        // 1 + 3·SLACK_W about its centroid, so inside its box grown by 3·SLACK_W of its
        // size; ten times that covers the rounding of the weights.
        let reach = order
            .iter()
            .map(|&k| {
                let (lo, hi) = boxes[k as usize];
                let grow = Vec2::splat(30.0 * SLACK_W * (hi - lo).max_element() + 1e-6);
                (lo - grow, hi + grow)
            })
            .collect();
        Some(Self {
            order,
            reach,
            nodes,
        })
    }

    /// (covered, displacement, normal) of `v` (the stamp the tree was built over) at
    /// plane point `p`, interpolated at its exact barycentric position in the base
    /// triangle under it.
    fn sample(&self, v: &crate::clip::stamp::VectorStamp, p: Vec2) -> (f32, Vec3, Vec3) {
        // A point on a shared edge or vertex (as the vertices of a relaxed patch are) is
        // inside the triangles there only up to rounding, so a small tolerance; where S'
        // folds over itself several triangles contain the point, and the top one (largest
        // height above the plane) is taken, as the raster's depth test does.
        // Depth first; a node whose `top` is below the best height so far holds no
        // triangle that could replace it, so skipping it changes nothing. Equal heights go
        // to the lower triangle index, so the result does not depend on the search order:
        // the highest triangle, the first of those equally high.
        let mut best: Option<(f32, u32, [usize; 3], [f32; 3])> = None;
        // A node is pushed only when `p` is in its box (grown by `BOX_SLACK`), with its
        // top: the two children of a node, side by side in `nodes`, are tested together,
        // and nodes that miss are never popped.
        let contains =
            |n: &BoxNode| p.x >= n.lo.x && p.y >= n.lo.y && p.x <= n.hi.x && p.y <= n.hi.y;
        let mut stack = [(0u32, 0f32); STACK];
        let mut depth = 0;
        if let Some(root) = self.nodes.first().filter(|&r| contains(r)) {
            stack[0] = (0, root.top);
            depth = 1;
        }
        while depth > 0 {
            depth -= 1;
            let (i, top) = stack[depth];
            if best.is_some_and(|(h, ..)| top < h) {
                continue;
            }
            let node = &self.nodes[i as usize];
            if node.count == 0 {
                for c in [node.first, node.first + 1] {
                    let child = &self.nodes[c as usize];
                    if contains(child) && !best.is_some_and(|(h, ..)| child.top < h) {
                        stack[depth] = (c, child.top);
                        depth += 1;
                    }
                }
                continue;
            }
            let leaf = node.first as usize..(node.first + node.count) as usize;
            for (&k, &(lo, hi)) in self.order[leaf.clone()].iter().zip(&self.reach[leaf]) {
                if p.cmplt(lo).any() || p.cmpgt(hi).any() {
                    continue;
                }
                let t = v.triangles[k as usize].map(|x| x as usize);
                let Some((w, height)) = weights_and_height(v, t, p) else {
                    continue;
                };
                if best.is_none_or(|(h, bk, ..)| height > h || (height == h && k < bk)) {
                    best = Some((height, k, t, w));
                }
            }
        }
        match best {
            Some((_, _, t, w)) => interpolated(v, t, w),
            None => (0.0, Vec3::ZERO, Vec3::ZERO),
        }
    }
}

/// The barycentric weights of `p` in base triangle `t` of a vector stamp and the height
/// they interpolate there; `None` for a degenerate triangle or a point outside it by more
/// than `SLACK_W` in any weight.
fn weights_and_height(
    v: &crate::clip::stamp::VectorStamp,
    t: [usize; 3],
    p: Vec2,
) -> Option<([f32; 3], f32)> {
    let [a, b, c] = t.map(|x| v.base[x].truncate());
    let area = (b - a).perp_dot(c - a);
    if area.abs() <= 1e-20 {
        return None;
    }
    let wa = (b - p).perp_dot(c - p) / area;
    let wb = (c - p).perp_dot(a - p) / area;
    let w = [wa, wb, 1.0 - wa - wb];
    if w[0].min(w[1]).min(w[2]) < -SLACK_W {
        return None;
    }
    let height = w[0] * v.base[t[0]].z + w[1] * v.base[t[1]].z + w[2] * v.base[t[2]].z;
    Some((w, height))
}

/// (covered, displacement, normal) of a vector stamp in triangle `t` at weights `w`,
/// clamped to the triangle.
fn interpolated(
    v: &crate::clip::stamp::VectorStamp,
    t: [usize; 3],
    w: [f32; 3],
) -> (f32, Vec3, Vec3) {
    let w = w.map(|x| x.max(0.0));
    let sum = (w[0] + w[1] + w[2]).max(f32::MIN_POSITIVE);
    let w = w.map(|x| x / sum);
    let d = w[0] * v.displacement[t[0]] + w[1] * v.displacement[t[1]] + w[2] * v.displacement[t[2]];
    let n = w[0] * v.normal[t[0]] + w[1] * v.normal[t[1]] + w[2] * v.normal[t[2]];
    (1.0, d, n.normalize_or_zero())
}

/// A stamp placed in the target: the map from target points to stamp coordinates.
pub(super) struct Placed<'a> {
    s: &'a Stamp,
    p: Placement,
    l: Mat3,
    l_inv: Mat3,
    /// World axes of the stamp frame (u, v, n) as columns.
    frame: Mat3,
    /// Carries clip normals into the target (the inverse transpose of `l`).
    normal_map: Mat3,
    band: f32,
    /// For vector stamps: exact sampling instead of the maps.
    vector: Option<VectorLocator<'a>>,
}

impl<'a> Placed<'a> {
    fn new(s: &'a Stamp, p: Placement) -> Self {
        let l = p.linear();
        Self {
            s,
            p,
            l,
            l_inv: l.inverse(),
            frame: Mat3::from_cols(s.tangent_u, s.tangent_v, s.normal),
            normal_map: l.inverse().transpose(),
            band: (s.extent_max - s.extent_min).length(),
            vector: s.vector.as_ref().and_then(VectorLocator::new),
        }
    }

    /// The stamp at plane point `p`: exact for a vector stamp, else bilinear in the maps.
    pub(super) fn sample(&self, p: Vec2) -> (f32, Vec3, Vec3) {
        match &self.vector {
            Some(v) => v.sample(p),
            None => sample(self.s, p),
        }
    }

    /// Stamp coordinates (u, v, height above the plane) of a target point.
    pub(super) fn to_stamp(&self, q: Vec3) -> Vec3 {
        let w = self.p.anchor + self.l_inv * (q - self.p.at) - self.s.origin;
        Vec3::new(
            w.dot(self.s.tangent_u),
            w.dot(self.s.tangent_v),
            w.dot(self.s.normal),
        )
    }

    /// Whether a target point lies over the stamp's extent, within one extent of its plane.
    pub(super) fn over_extent(&self, q: Vec3) -> bool {
        let c = self.to_stamp(q);
        let (lo, hi) = (self.s.extent_min, self.s.extent_max);
        c.x >= lo.x && c.x <= hi.x && c.y >= lo.y && c.y <= hi.y && c.z.abs() <= self.band
    }

    /// Whether stamp-plane coordinates lie over the extent.
    pub(super) fn inside_extent(&self, c: Vec2) -> bool {
        self.inside_extent_by(c, 0.0)
    }

    /// Whether stamp-plane coordinates lie over the extent grown by `margin`.
    fn inside_extent_by(&self, c: Vec2, margin: f32) -> bool {
        let (lo, hi) = (self.s.extent_min - margin, self.s.extent_max + margin);
        c.x >= lo.x && c.x <= hi.x && c.y >= lo.y && c.y <= hi.y
    }

    pub(super) fn placed_origin(&self) -> Vec3 {
        self.p.target_from_clip(self.s.origin)
    }

    /// The placed stamp's tangent axes: a unit step in stamp u or v, in the target.
    pub(super) fn axis_u(&self) -> Vec3 {
        self.l * self.s.tangent_u
    }

    pub(super) fn axis_v(&self) -> Vec3 {
        self.l * self.s.tangent_v
    }

    /// The placed stamp normal.
    pub(super) fn normal(&self) -> Vec3 {
        (self.normal_map * self.s.normal).normalize_or(Vec3::Z)
    }

    /// The farthest placed extent corner from the placed origin.
    pub(super) fn radius(&self) -> f32 {
        let (lo, hi) = (self.s.extent_min, self.s.extent_max);
        [lo, hi, Vec2::new(lo.x, hi.y), Vec2::new(hi.x, lo.y)]
            .iter()
            .map(|c| (c.x * self.axis_u() + c.y * self.axis_v()).length())
            .fold(0.0, f32::max)
    }

    /// The radius the target's normals are smoothed over: a quarter of the placed extent.
    pub(super) fn smoothing_radius(&self) -> f32 {
        let e = self.s.extent_max - self.s.extent_min;
        0.25 * (e.x * self.axis_u() + e.y * self.axis_v()).length()
    }

    /// The stamp's detail length as placed in the target.
    fn detail(&self) -> f32 {
        let su = (self.l * self.s.tangent_u).length();
        let sv = (self.l * self.s.tangent_v).length();
        self.s.detail * su.min(sv)
    }
}

/// Inserts stamps into `target` (§5.2): the stamps of one clip frame, or of neighbouring
/// clip frames blended in time.
///
/// 1. Each layer's footprint: target vertices with their stamp coordinates, by projection
///    on the stamp's plane or over the surface ([`super::footprint`]). A layer whose
///    footprint is empty (no target surface under or near it) is an error naming the
///    point; layers of zero weight are skipped.
/// 2. Refinement (`options.refine`): triangles of a footprint whose edges, once displaced,
///    are longer than `refine_factor` × the stamp's detail are bisected (bounded work:
///    twice the vertices under the stamp, plus four times a vector stamp's patch or half
///    a map's covered texels, one budget shared by the layers of a frame); new vertices
///    interpolate the footprint.
/// 3. Π is the set of footprint vertices over a covered texel of some layer. Each samples
///    the maps; the displacement, carried into the target by the placement and the
///    footprint's transport, is turned by the rotation taking the placed S' normal to the
///    smoothed target normal (§5.2's rot) and added to the vertex of Π
///    ([`PasteMode::Add`]) or of its membrane Π' ([`PasteMode::Replace`], whose border
///    stays put). Where the stamps cover only part of a vertex's texels the result blends
///    toward the untouched target by the covered fraction.
pub fn paste_stamps(
    target: &TriMesh,
    layers: &[StampLayer],
    options: &PasteOptions,
) -> Result<TriMesh> {
    paste_stamps_with_stats(target, layers, options).map(|(m, _)| m)
}

/// What one insertion did to the target.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PasteStats {
    /// Vertices added by refinement.
    pub refined: usize,
    /// Vertices of Π moved by the stamps.
    pub displaced: usize,
    /// Triangles at Π whose orientation reversed (normal against its own before).
    pub flipped: usize,
    /// Triangles at Π whose area fell below 1e-6 of what it was.
    pub degenerate: usize,
}

/// [`paste_stamps`] and what it did ([`PasteStats`]).
pub fn paste_stamps_with_stats(
    target: &TriMesh,
    layers: &[StampLayer],
    options: &PasteOptions,
) -> Result<(TriMesh, PasteStats)> {
    paste_stamps_sharing(target, &std::cell::OnceCell::new(), layers, options)
}

/// The target's incidence and one-ring adjacency, built at most once for a frame's paste
/// (the clip's placement, the footprints and refinement read them).
pub(crate) struct Topology {
    pub(crate) incidence: VertexTriangles,
    pub(crate) adjacency: VertexAdjacency,
}

impl Topology {
    pub(crate) fn of(mesh: &TriMesh) -> Self {
        let incidence = VertexTriangles::build(mesh);
        // One frame pasted alone: its rows are split between threads.
        let adjacency = VertexAdjacency::build_split(mesh, &incidence);
        Self {
            incidence,
            adjacency,
        }
    }
}

/// [`paste_stamps_with_stats`] with the target's topology built at most once in `topology`
/// (shared with the placement of the same frame).
pub(crate) fn paste_stamps_sharing(
    target: &TriMesh,
    topology: &std::cell::OnceCell<Topology>,
    layers: &[StampLayer],
    options: &PasteOptions,
) -> Result<(TriMesh, PasteStats)> {
    let mut stats = PasteStats::default();
    target.validate()?;
    for l in layers {
        l.placement.validate()?;
        // Sampling indexes the maps by the stamp's own sizes: a hand-built stamp is checked.
        l.stamp.validate()?;
    }
    let layers: Vec<&StampLayer> = layers.iter().filter(|l| l.weight > 0.0).collect();
    // Each layer's locator is built on its own thread (a vector stamp's is a box tree).
    let placed: Vec<Placed> = layers
        .par_iter()
        .map(|l| Placed::new(l.stamp, l.placement))
        .collect();
    if placed.is_empty() || target.vertex_count() == 0 {
        return Ok((target.clone(), stats));
    }
    let topology = topology.get_or_init(|| Topology::of(target));
    let adj = &topology.adjacency;
    // Footprints once, on the target as given; refinement keeps every one of them up to
    // date as it splits edges, so they hold for the refined mesh too.
    // Room in the footprints for what refinement may add at most (its budget below, of
    // footprints of at most every vertex), so that their arrays are not moved when it
    // starts.
    let sources: Vec<usize> = placed.iter().map(refinement_source).collect();
    let n = target.vertex_count();
    let room = if options.refine {
        n + sources
            .iter()
            .map(|&s| refinement_budget(s, n))
            .max()
            .unwrap_or(0)
    } else {
        n
    };
    let mut footprints = footprints_of(target, adj, &placed, &layers, room)?;
    // The mesh refined, with room for the vertices and triangles refinement may add.
    let extra = room - n;
    let mut mesh = TriMesh {
        positions: Vec::with_capacity(room),
        triangles: Vec::with_capacity(target.triangle_count() + 2 * extra),
    };
    mesh.positions.extend_from_slice(&target.positions);
    mesh.triangles.extend_from_slice(&target.triangles);
    let mut samples = Samples {
        of: vec![Vec::new(); placed.len()],
    };
    if options.refine {
        // Layers of one frame (or the two clip frames blended in time) share one budget,
        // the largest any of them would have alone, spent by the heaviest layer first: the
        // layers of a blend cover nearly the same vertices.
        let budget = sources
            .iter()
            .zip(&footprints)
            .map(|(&s, fp)| refinement_budget(s, fp.vertices().count()))
            .max()
            .unwrap_or(0);
        // Refinement adds at most `budget` vertices: room for them at once, so the
        // per-vertex arrays are not copied as they grow (the footprints have it already).
        let room = mesh.vertex_count() + budget;
        for row in &mut samples.of {
            row.reserve(room);
        }
        let margins: Vec<f32> = placed
            .iter()
            .map(|p| {
                let h = options.refine_factor * p.detail();
                h / p.axis_u().length().min(p.axis_v().length()).max(1e-12)
            })
            .collect();
        if placed.len() == 1 {
            let p = &placed[0];
            let mut guide = RefineByDisplacement {
                p,
                layer: 0,
                footprints: &mut footprints,
                margin: margins[0],
                moved: Vec::with_capacity(room),
                samples: &mut samples,
            };
            let h = options.refine_factor * p.detail();
            stats.refined += crate::mesh::refine::refine_guided_from(
                &mut mesh,
                &topology.incidence,
                h,
                budget,
                &mut guide,
            );
        } else {
            // The layers of a blend cover nearly the same vertices: one refinement of the
            // union of their footprints, an edge split when any layer stretches it past
            // that layer's own limit (lengths in units of the limit).
            let mut guide = RefineByBlend {
                placed: &placed,
                footprints: &mut footprints,
                margins: &margins,
                limits: placed
                    .iter()
                    .map(|p| options.refine_factor * p.detail())
                    .collect(),
                moved: (0..placed.len())
                    .map(|_| Vec::with_capacity(room))
                    .collect(),
                samples: &mut samples,
            };
            stats.refined += crate::mesh::refine::refine_guided_from(
                &mut mesh,
                &topology.incidence,
                1.0,
                budget,
                &mut guide,
            );
        }
    }
    let mut in_pi = vec![false; mesh.vertex_count()];
    for (k, (p, fp)) in placed.iter().zip(&footprints).enumerate() {
        for (v, c) in fp.vertices() {
            if p.inside_extent(c) && samples.get(k, p, v, c).0 > 0.0 {
                in_pi[v] = true;
            }
        }
    }
    let pi: Vec<u32> = (0..mesh.vertex_count() as u32)
        .filter(|&v| in_pi[v as usize])
        .collect();
    if pi.is_empty() {
        return Ok((without_room(mesh), stats));
    }
    // The displaced positions; the mesh keeps the refined ones until the end.
    let mut displaced = mesh.positions.clone();
    // Replace: Π relaxed to its membrane Π' is the base, its normals the target's.
    let mut base: Option<(Vec<Vec3>, Vec<Vec3>, Vec<bool>)> = None;
    if options.mode == PasteMode::Replace {
        let (sub, source) = sub_mesh(&mesh, &pi);
        let boundary = boundary_vertices(&sub);
        let relaxed = TriMesh {
            positions: membrane_positions(&sub, &boundary),
            triangles: sub.triangles.clone(),
        };
        let vt = crate::mesh::VertexTriangles::build(&relaxed);
        let normals = crate::mesh::measures::vertex_normals(&relaxed, &vt);
        let n = mesh.vertex_count();
        let (mut pos, mut nrm, mut fixed) =
            (mesh.positions.clone(), vec![Vec3::ZERO; n], vec![false; n]);
        for (i, &v) in source.iter().enumerate() {
            pos[v as usize] = relaxed.positions[i];
            nrm[v as usize] = normals[i];
            fixed[v as usize] = boundary[i];
        }
        base = Some((pos, nrm, fixed));
    }
    for &v in &pi {
        let v = v as usize;
        if base.as_ref().is_some_and(|b| b.2[v]) {
            continue;
        }
        let (mut total, mut disp) = (0.0f32, Vec3::ZERO);
        for (k, ((p, layer), fp)) in placed.iter().zip(&layers).zip(&footprints).enumerate() {
            let Some(c) = fp.coords.get(v).copied().flatten() else {
                continue;
            };
            if !p.inside_extent(c) {
                continue;
            }
            let (cov, d, n0) = samples.get(k, p, v, c);
            if cov <= 0.0 {
                continue;
            }
            let carry = fp.transport[v];
            let d_placed = carry * (p.l * (p.frame * d));
            let n0_placed = (carry * (p.normal_map * (p.frame * n0))).normalize_or_zero();
            let n_target = match &base {
                Some(b) => b.1[v],
                None => fp.normal[v],
            };
            let rot = if n0_placed != Vec3::ZERO && n_target != Vec3::ZERO {
                Quat::from_rotation_arc(n0_placed, n_target)
            } else {
                Quat::IDENTITY
            };
            let share = layer.blend * cov.min(1.0);
            total += share;
            disp += share * layer.weight * (rot * d_placed);
        }
        if total <= 0.0 {
            continue;
        }
        let from = base.as_ref().map_or(mesh.positions[v], |b| b.0[v]);
        let moved = from + disp / total;
        let orig = mesh.positions[v];
        displaced[v] = orig + total.min(1.0) * (moved - orig);
        stats.displaced += 1;
    }
    for (k, t) in mesh.triangles.iter().enumerate() {
        if !t.iter().any(|&v| in_pi[v as usize]) {
            continue;
        }
        let before = crate::mesh::measures::triangle_cross(mesh.corners(k));
        let after = crate::mesh::measures::triangle_cross(t.map(|v| displaced[v as usize]));
        if after.length() < 1e-6 * before.length() {
            stats.degenerate += 1;
        } else if after.dot(before) < 0.0 {
            stats.flipped += 1;
        }
    }
    mesh.positions = displaced;
    Ok((without_room(mesh), stats))
}

/// The vertices a layer's stamp may need refinement to add besides twice its footprint's:
/// a vector stamp's patch is rebuilt at its own resolution, so it may take four times its
/// vertices; a map half its covered texels.
fn refinement_source(p: &Placed) -> usize {
    match &p.s.vector {
        Some(v) => 4 * v.base.len(),
        None => p.s.coverage.iter().filter(|&&c| c).count() / 2,
    }
}

/// The vertices refinement may add for a layer of `source` ([`refinement_source`]) over
/// a footprint of `footprint` vertices.
fn refinement_budget(source: usize, footprint: usize) -> usize {
    (2 * footprint + source + 256).min(200_000)
}

/// `mesh` without the room left for refinement, as a copy would be (shrunk in place).
fn without_room(mut mesh: TriMesh) -> TriMesh {
    mesh.positions.shrink_to_fit();
    mesh.triangles.shrink_to_fit();
    mesh
}

/// The target vertices that `layers` would move (Π, without refinement): a preview of a
/// paste's footprint. A layer that finds no surface adds nothing (the paste itself is an
/// error then, naming the point), so that a preview still shows where the others land.
pub fn footprint_vertices(target: &TriMesh, layers: &[StampLayer]) -> Result<Vec<u32>> {
    target.validate()?;
    let layers: Vec<&StampLayer> = layers.iter().filter(|l| l.weight > 0.0).collect();
    for l in &layers {
        l.placement.validate()?;
        l.stamp.validate()?;
    }
    let placed: Vec<Placed> = layers
        .iter()
        .map(|l| Placed::new(l.stamp, l.placement))
        .collect();
    let adj = VertexAdjacency::from_mesh(target);
    let footprints = footprints_found(target, &adj, &placed, &layers, target.vertex_count());
    let mut in_pi = vec![false; target.vertex_count()];
    for (p, fp) in placed.iter().zip(&footprints) {
        let Some(fp) = fp else { continue };
        for (v, c) in fp.vertices() {
            if p.inside_extent(c) && p.sample(c).0 > 0.0 {
                in_pi[v] = true;
            }
        }
    }
    Ok((0..target.vertex_count() as u32)
        .filter(|&v| in_pi[v as usize])
        .collect())
}

/// Each layer's footprint on `mesh`; a layer that finds no surface is an error naming its
/// point, the first in layer order.
fn footprints_of(
    mesh: &TriMesh,
    adj: &VertexAdjacency,
    placed: &[Placed],
    layers: &[&StampLayer],
    room: usize,
) -> Result<Vec<Footprint>> {
    let found = footprints_found(mesh, adj, placed, layers, room);
    let mut footprints = Vec::with_capacity(placed.len());
    for ((p, l), fp) in placed.iter().zip(layers).zip(found) {
        let Some(fp) = fp else {
            let o = p.placed_origin();
            return Err(Error::invalid_parameter(format!(
                "paste at ({:.4}, {:.4}, {:.4}): no target surface within {:.4} of the placed \
                 stamp (the stamp would change nothing)",
                o.x,
                o.y,
                o.z,
                reach(p, l.on_surface)
            )));
        };
        footprints.push(fp);
    }
    Ok(footprints)
}

/// How far from its placed origin a layer looks for the surface. A later clip frame's
/// stamp sits on its own S' (a crater below the pool's level): its origin may lie a little
/// off the surface.
fn reach(p: &Placed, on_surface: bool) -> f32 {
    if on_surface {
        3.0 * p.radius()
    } else {
        p.radius()
    }
}

/// Each layer's footprint on `mesh` ([`super::footprint`]), `None` for a layer that finds
/// no surface. The layers find them at once (each is independent of the others; those
/// over the surface share their smoothing).
fn footprints_found(
    mesh: &TriMesh,
    adj: &VertexAdjacency,
    placed: &[Placed],
    layers: &[&StampLayer],
    room: usize,
) -> Vec<Option<Footprint>> {
    let surface: Vec<(&Placed, f32)> = placed
        .iter()
        .zip(layers)
        .filter(|(_, l)| l.on_surface)
        .map(|(p, _)| (p, reach(p, true)))
        .collect();
    let mut over_surface = footprint::on_surface(mesh, adj, &surface, room).into_iter();
    let projected: Vec<Option<Footprint>> = placed
        .par_iter()
        .zip(layers.par_iter())
        .map(|(p, l)| {
            (!l.on_surface)
                .then(|| footprint::projected(mesh, adj, p, room))
                .filter(|f| !f.is_empty())
        })
        .collect();
    layers
        .iter()
        .zip(projected)
        .map(|(l, fp)| {
            if l.on_surface {
                over_surface.next().flatten()
            } else {
                fp
            }
        })
        .collect()
}

/// Each layer's stamp sampled at its footprint's vertices, each once: refinement, the
/// choice of Π and the displacement all read the same values.
struct Samples {
    of: Vec<Vec<Option<Sample>>>,
}

/// A stamp sampled at a point: (covered fraction, displacement, normal).
type Sample = (f32, Vec3, Vec3);

impl Samples {
    /// Layer `k`'s sample at vertex `v`, at stamp-plane point `c` (the vertex's own).
    fn get(&mut self, k: usize, p: &Placed, v: usize, c: Vec2) -> Sample {
        *slot(&mut self.of[k], v).get_or_insert_with(|| p.sample(c))
    }
}

/// The entry of a per-vertex cache for vertex `v`, the cache grown to hold it.
fn slot<T: Clone>(cache: &mut Vec<Option<T>>, v: usize) -> &mut Option<T> {
    if cache.len() <= v {
        cache.resize(v + 1, None);
    }
    &mut cache[v]
}

/// Keeps `x` for vertex `v` in a per-vertex cache.
fn put<T: Clone>(cache: &mut Vec<Option<T>>, v: usize, x: T) {
    *slot(cache, v) = Some(x);
}

/// Refinement guided by a footprint: triangles in it near the stamp's extent, edge lengths
/// after the stamp's displacement (so edges split where the stamp stretches the surface, a
/// jet's column, not only where the target is coarse), new vertices added to the footprint.
struct RefineByDisplacement<'a, 'b> {
    p: &'a Placed<'b>,
    /// The layer refined; every layer's footprint learns of the new vertices.
    layer: usize,
    footprints: &'a mut [Footprint],
    /// How far outside the extent triangles are still refined, in stamp coordinates.
    margin: f32,
    moved: Vec<Option<Vec3>>,
    samples: &'a mut Samples,
}

impl RefineByDisplacement<'_, '_> {
    fn displaced(&mut self, mesh: &TriMesh, v: u32) -> Vec3 {
        let k = self.layer;
        displaced(
            mesh,
            self.p,
            &self.footprints[k],
            k,
            v as usize,
            &mut self.moved,
            self.samples,
        )
    }
}

impl crate::mesh::refine::RefineGuide for RefineByDisplacement<'_, '_> {
    fn select(&mut self, _mesh: &TriMesh, t: [u32; 3]) -> bool {
        self.footprints[self.layer]
            .corners(t)
            .is_some_and(|c| c.iter().any(|&c| self.p.inside_extent_by(c, self.margin)))
    }

    fn length(&mut self, mesh: &TriMesh, a: u32, b: u32) -> f32 {
        self.displaced(mesh, a).distance(self.displaced(mesh, b))
    }

    fn split(&mut self, new: u32, a: u32, b: u32) {
        for fp in self.footprints.iter_mut() {
            fp.split(new, a, b);
        }
    }

    fn lengths(&mut self, mesh: &TriMesh, edges: &[(u32, u32)], out: &mut Vec<f32>) {
        let moved = std::slice::from_ref(&self.moved);
        if !measure_all(moved, &[1.0], edges, out) {
            out.extend(edges.iter().map(|&(a, b)| self.length(mesh, a, b)));
        }
    }

    fn prepare(&mut self, mesh: &TriMesh, vertices: &[u32]) {
        let fp = &self.footprints[self.layer];
        displace_all(
            mesh,
            self.p,
            fp,
            self.layer,
            vertices,
            &mut self.moved,
            self.samples,
        );
    }
}

/// The lengths of `edges` measured as refinement measures them one at a time (the largest
/// over layers of the displaced length in units of the layer's `limits`, 0 for a layer
/// without a positive limit), on several threads, into `out`, when there are enough of
/// them and every end point is displaced already by every measured layer (`moved`, per
/// layer); `false`, with `out` emptied, when not.
fn measure_all(
    moved: &[Vec<Option<Vec3>>],
    limits: &[f32],
    edges: &[(u32, u32)],
    out: &mut Vec<f32>,
) -> bool {
    out.clear();
    let at = |k: usize, v: u32| moved[k].get(v as usize).copied().flatten();
    let known = |k: usize, v: u32| !is_limit(limits[k]) || at(k, v).is_some();
    if edges.len() < DISPLACE_PARALLEL_MIN
        || !edges
            .iter()
            .all(|&(a, b)| (0..moved.len()).all(|k| known(k, a) && known(k, b)))
    {
        return false;
    }
    out.par_extend(edges.par_iter().map(|&(a, b)| {
        (0..moved.len())
            .map(|k| {
                let h = limits[k];
                if !is_limit(h) {
                    return 0.0;
                }
                let (pa, pb) = (
                    at(k, a).unwrap_or(Vec3::ZERO),
                    at(k, b).unwrap_or(Vec3::ZERO),
                );
                pa.distance(pb) / h
            })
            .fold(0.0, f32::max)
    }));
    true
}

/// Below this many vertices to displace, refinement displaces them as it measures.
const DISPLACE_PARALLEL_MIN: usize = 256;

/// The displaced positions (and stamp samples) of the `vertices` that layer `k` has not
/// displaced yet, computed on several threads and kept as [`displaced`] keeps them, one
/// at a time, giving the same values.
fn displace_all(
    mesh: &TriMesh,
    p: &Placed,
    fp: &Footprint,
    k: usize,
    vertices: &[u32],
    moved: &mut Vec<Option<Vec3>>,
    samples: &mut Samples,
) {
    let need: Vec<u32> = vertices
        .iter()
        .copied()
        .filter(|&v| moved.get(v as usize).is_none_or(Option::is_none))
        .collect();
    if need.len() < DISPLACE_PARALLEL_MIN {
        return;
    }
    let cached = &samples.of[k];
    let found: Vec<(Vec3, Option<Sample>)> = need
        .par_iter()
        .map(|&v| {
            let v = v as usize;
            let q = mesh.positions[v];
            let Some(c) = fp.coords.get(v).copied().flatten() else {
                return (q, None);
            };
            let s = cached
                .get(v)
                .copied()
                .flatten()
                .unwrap_or_else(|| p.sample(c));
            (moved_by(q, p, fp, v, s), Some(s))
        })
        .collect();
    for (&v, (m, s)) in need.iter().zip(found) {
        put(moved, v as usize, m);
        if let Some(s) = s {
            put(&mut samples.of[k], v as usize, s);
        }
    }
}

/// Refinement of the union of several layers' footprints (the stamps of a blend): a
/// triangle is refined when some layer would refine it, an edge's length is the largest
/// of its displaced lengths under each layer, each in units of that layer's limit.
struct RefineByBlend<'a, 'b> {
    placed: &'a [Placed<'b>],
    footprints: &'a mut [Footprint],
    margins: &'a [f32],
    limits: Vec<f32>,
    /// Per layer, the displaced positions computed so far.
    moved: Vec<Vec<Option<Vec3>>>,
    samples: &'a mut Samples,
}

impl RefineByBlend<'_, '_> {
    fn displaced(&mut self, mesh: &TriMesh, k: usize, v: u32) -> Vec3 {
        let (p, fp) = (&self.placed[k], &self.footprints[k]);
        displaced(mesh, p, fp, k, v as usize, &mut self.moved[k], self.samples)
    }
}

/// Vertex `v` moved by layer `k`'s stamp as refinement measures edges (the displacement
/// at its coverage, not yet turned to the target's normal), kept in `moved`.
fn displaced(
    mesh: &TriMesh,
    p: &Placed,
    fp: &Footprint,
    k: usize,
    v: usize,
    moved: &mut Vec<Option<Vec3>>,
    samples: &mut Samples,
) -> Vec3 {
    if let Some(m) = *slot(moved, v) {
        return m;
    }
    let q = mesh.positions[v];
    let m = match fp.coords.get(v).copied().flatten() {
        Some(c) => moved_by(q, p, fp, v, samples.get(k, p, v, c)),
        None => q,
    };
    moved[v] = Some(m);
    m
}

/// Vertex `v` of the footprint `fp`, at `q`, moved by the stamp `p` sampled there
/// (`sample`): its displacement carried into the target, scaled by the coverage.
fn moved_by(q: Vec3, p: &Placed, fp: &Footprint, v: usize, sample: Sample) -> Vec3 {
    let (cov, d, _) = sample;
    if cov > 0.0 {
        q + cov.min(1.0) * (fp.transport[v] * (p.l * (p.frame * d)))
    } else {
        q
    }
}

/// Whether a layer's edge-length limit is one refinement measures against (finite and
/// positive); a layer without one does not refine.
fn is_limit(h: f32) -> bool {
    h.is_finite() && h > 0.0
}

impl crate::mesh::refine::RefineGuide for RefineByBlend<'_, '_> {
    fn select(&mut self, _mesh: &TriMesh, t: [u32; 3]) -> bool {
        (0..self.placed.len()).any(|k| {
            self.footprints[k].corners(t).is_some_and(|c| {
                c.iter()
                    .any(|&c| self.placed[k].inside_extent_by(c, self.margins[k]))
            })
        })
    }

    fn length(&mut self, mesh: &TriMesh, a: u32, b: u32) -> f32 {
        (0..self.placed.len())
            .map(|k| {
                let h = self.limits[k];
                if !is_limit(h) {
                    return 0.0;
                }
                let d = self
                    .displaced(mesh, k, a)
                    .distance(self.displaced(mesh, k, b));
                d / h
            })
            .fold(0.0, f32::max)
    }

    fn split(&mut self, new: u32, a: u32, b: u32) {
        for fp in self.footprints.iter_mut() {
            fp.split(new, a, b);
        }
    }

    fn lengths(&mut self, mesh: &TriMesh, edges: &[(u32, u32)], out: &mut Vec<f32>) {
        if !measure_all(&self.moved, &self.limits, edges, out) {
            out.extend(edges.iter().map(|&(a, b)| self.length(mesh, a, b)));
        }
    }

    fn prepare(&mut self, mesh: &TriMesh, vertices: &[u32]) {
        for k in 0..self.placed.len() {
            if is_limit(self.limits[k]) {
                let (p, fp) = (&self.placed[k], &self.footprints[k]);
                displace_all(mesh, p, fp, k, vertices, &mut self.moved[k], self.samples);
            }
        }
    }
}

#[cfg(test)]
#[path = "paste_tests.rs"]
mod tests;
