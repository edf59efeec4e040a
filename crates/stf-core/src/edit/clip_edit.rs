//! The edits of a pasted clip (§6, ARCHITECTURE.md D8) and their evaluation at a target frame.
//!
//! A [`ClipEdit`] holds a base placement (translation, rotation, non-uniform scale about
//! the clip's anchor), timing (time offset, time scale, fades), per-frame trajectory
//! offsets and, beyond the paper, keyframed translation, rotation, scale and fade along the
//! clip's time. At target frame t the clip time is `u = (t − t0) / time_scale`
//! (fractional); then
//!
//! - translation `at + key_translation(u) + trajectory(u)`, rotation
//!   `key_rotation(u) · rotation`, scale `scale ⊙ key_scale(u)`, and weight
//!   `fade_ramp(t) · key_fade(u)`;
//! - the animated offsets (trajectory and keyed translation) move mesh parts by the whole
//!   offset and stamps only within their plane: a stamp lives on the surface it is pasted
//!   on, so raising a splash's trajectory lifts its droplets and leaves its crown on the
//!   water;
//! - a stamp part between two clip frames that both hold a stamp of the same feature is the
//!   blend of the two (weights `1 − α`, `α`, `α = u − ⌊u⌋`), so a clip slowed down moves
//!   smoothly; a mesh part, or a stamp next to a mesh, shows the nearest clip frame
//!   (meshes of different frames share no vertices);
//! - a mesh part is shown while its weight is at least ½ (a mesh has no displacement to
//!   scale);
//! - in one frame the stamps are inserted first, in feature order, then the meshes are
//!   appended, so a stamp's Π never grows onto a pasted droplet.
//!
//! Keys hold their first value before the first key and their last after the last;
//! between keys, `linear`, `smooth` (smoothstep, zero velocity at the keys) or `step`.

use glam::{EulerRot, Quat, Vec3};
use serde::{Deserialize, Serialize};

use super::paste::{append_mesh, PasteOptions, PasteStats, Placement, StampLayer, Timing};
use crate::clip::{FeatureClip, FrameRep};
use crate::error::{Error, Result};
use crate::mesh::attributes::PastedPart;
use crate::mesh::{TriMesh, COORDINATE_LIMIT};

/// The largest scale factor of a paste (a millimetre droplet made a kilometre wide).
pub const MAX_SCALE: f32 = 1e6;

/// The curve between two keys.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Interpolation {
    /// Constant speed from this key's value to the next's.
    #[default]
    Linear,
    /// Smoothstep: zero velocity at both keys.
    Smooth,
    /// This key's value until the next key.
    Step,
}

/// A value at a clip time; `interpolation` is the curve from this key to the next.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Key<T> {
    /// Clip frame (0 is the clip's first frame; fractions allowed).
    pub time: f32,
    /// The value at `time`.
    pub value: T,
    /// The curve from this key to the next (ignored on the last key).
    #[serde(default)]
    pub interpolation: Interpolation,
}

/// Values that keys interpolate.
pub trait Lerp: Copy {
    /// The value a fraction `s` ∈ [0, 1] of the way from `self` to `other`.
    fn lerp_to(self, other: Self, s: f32) -> Self;
    /// Whether every component is finite.
    fn finite(self) -> bool;
}

impl Lerp for f32 {
    fn lerp_to(self, other: Self, s: f32) -> Self {
        self + (other - self) * s
    }
    fn finite(self) -> bool {
        self.is_finite()
    }
}

impl Lerp for Vec3 {
    fn lerp_to(self, other: Self, s: f32) -> Self {
        self.lerp(other, s)
    }
    fn finite(self) -> bool {
        self.is_finite()
    }
}

/// The value of a track of keys at clip time `u`, or `None` for an empty track.
pub fn evaluate<T: Lerp>(keys: &[Key<T>], u: f32) -> Option<T> {
    let first = keys.first()?;
    if u <= first.time {
        return Some(first.value);
    }
    for w in keys.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        if u < b.time {
            let s = ((u - a.time) / (b.time - a.time)).clamp(0.0, 1.0);
            let s = match a.interpolation {
                Interpolation::Linear => s,
                Interpolation::Smooth => s * s * (3.0 - 2.0 * s),
                Interpolation::Step => 0.0,
            };
            return Some(a.value.lerp_to(b.value, s));
        }
    }
    keys.last().map(|k| k.value)
}

fn validate_track<T: Lerp>(name: &str, keys: &[Key<T>]) -> Result<()> {
    for (i, k) in keys.iter().enumerate() {
        if !(k.time.is_finite() && k.value.finite()) {
            return Err(Error::invalid_parameter(format!(
                "{name} key {i}: time and value must be finite"
            )));
        }
        if i > 0 && k.time <= keys[i - 1].time {
            return Err(Error::invalid_parameter(format!(
                "{name} key {i}: times must increase (got {} after {})",
                k.time,
                keys[i - 1].time
            )));
        }
    }
    Ok(())
}

/// Keyframed edit parameters along the clip's time; empty tracks change nothing.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Keyframes {
    /// Added to the placement's translation.
    pub translation: Vec<Key<Vec3>>,
    /// Rotation in degrees about x, then y, then z, applied after the base rotation.
    pub rotate_deg: Vec<Key<Vec3>>,
    /// Multiplies the base scale per axis.
    pub scale: Vec<Key<Vec3>>,
    /// Multiplies the displacement weight; clamped to [0, 1].
    pub fade: Vec<Key<f32>>,
}

/// A per-frame offset of the clip's path (§6, trajectory editing).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrajectoryPoint {
    /// Clip frame.
    pub frame: u32,
    /// Added to the paste point at that clip frame, in the target's axes and units (not
    /// rotated or scaled); a stamp moves only within its plane.
    pub offset: Vec3,
}

/// Everything about one paste of a clip.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ClipEdit {
    /// Where the clip goes; `None`: where it was copied from. With `align`, a point on or
    /// near the target surface where the clip's base (its first stamp) lands; without, the
    /// point the clip's anchor (its first frame's centre) goes to.
    pub at: Option<Vec3>,
    /// With `at`: snap to the target surface nearest `at`, turn the clip's base normal to
    /// the surface's normal there, and find stamps' footprints over the surface (default).
    /// Off: the clip keeps its own orientation and stamps project along their normal.
    pub align: bool,
    /// Rotation in degrees about x, then y, then z, in the clip's frame (aligned: z is the
    /// surface normal, so `rotate_deg.z` turns the clip about it).
    pub rotate_deg: Vec3,
    /// Non-uniform scale about the anchor.
    pub scale: Vec3,
    /// Target frame of the clip's first frame.
    pub frame: i64,
    /// 2 plays the clip at half speed.
    pub time_scale: f32,
    /// Linear fade of the displacement in over the first N target frames.
    pub fade_in: u32,
    /// Linear fade of the displacement over the last N target frames.
    pub fade_out: u32,
    /// Offsets of the path at clip frames, linear in between, held outside.
    pub trajectory: Vec<TrajectoryPoint>,
    /// Keyed translation, rotation, scale and fade along the clip's time.
    pub keyframes: Keyframes,
    /// How the stamps are inserted into the target.
    pub paste: PasteOptions,
}

impl Default for ClipEdit {
    fn default() -> Self {
        Self {
            at: None,
            align: true,
            rotate_deg: Vec3::ZERO,
            scale: Vec3::ONE,
            frame: 0,
            time_scale: 1.0,
            fade_in: 0,
            fade_out: 0,
            trajectory: Vec::new(),
            keyframes: Keyframes::default(),
            paste: PasteOptions::default(),
        }
    }
}

/// The rotation of `rotate_deg`: degrees about x, then y, then z.
pub fn rotation_from_deg(d: Vec3) -> Quat {
    Quat::from_euler(
        EulerRot::ZYX,
        d.z.to_radians(),
        d.y.to_radians(),
        d.x.to_radians(),
    )
}

/// A clip edit evaluated at one target frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EditAt {
    /// Clip time (fractional clip frame).
    pub u: f32,
    /// Displacement weight in [0, 1]: the fade ramps times the keyed fade (a mesh part shows
    /// only at ½ or more).
    pub weight: f32,
    /// Placement without the animated offsets.
    pub placement: Placement,
    /// Trajectory plus keyed translation.
    pub offset: Vec3,
}

impl ClipEdit {
    /// When the clip plays: its first frame at target frame `frame`, slowed by
    /// `time_scale`, with its fades.
    pub fn timing(&self) -> Timing {
        Timing {
            t0: self.frame,
            time_scale: self.time_scale,
            fade_in: self.fade_in,
            fade_out: self.fade_out,
        }
    }

    /// Checks the time scale (in [0.01, 100]), that `at`, the rotation, scale and keys are
    /// finite, scales non-zero and at most [`MAX_SCALE`], offsets within
    /// [`COORDINATE_LIMIT`], and key times increasing.
    pub fn validate(&self) -> Result<()> {
        self.timing().validate()?;
        let finite = self.at.is_none_or(|a| a.is_finite())
            && self.rotate_deg.is_finite()
            && self.scale.is_finite()
            && self.scale.abs().min_element() > 1e-6;
        if !finite {
            return Err(Error::invalid_parameter(
                "edit: at, rotate_deg and scale must be finite, scale non-zero",
            ));
        }
        // Placed coordinates must stay within the range every reader accepts.
        let far = |v: Vec3| v.abs().max_element() > COORDINATE_LIMIT;
        if self.at.is_some_and(far) || self.scale.abs().max_element() > MAX_SCALE {
            return Err(Error::invalid_parameter(format!(
                "edit: |at| must be at most {COORDINATE_LIMIT:e} and |scale| at most {MAX_SCALE:e}"
            )));
        }
        let k = &self.keyframes;
        let offsets = self.trajectory.iter().map(|p| p.offset);
        if offsets
            .chain(k.translation.iter().map(|k| k.value))
            .any(far)
            || k.scale
                .iter()
                .any(|s| s.value.abs().max_element() > MAX_SCALE)
        {
            return Err(Error::invalid_parameter(format!(
                "edit: trajectory offsets and translation keys must be at most \
                 {COORDINATE_LIMIT:e}, scale keys at most {MAX_SCALE:e}"
            )));
        }
        let traj: Vec<Key<Vec3>> = self.trajectory_keys();
        validate_track("trajectory", &traj)?;
        let k = &self.keyframes;
        validate_track("translation", &k.translation)?;
        validate_track("rotate_deg", &k.rotate_deg)?;
        validate_track("scale", &k.scale)?;
        validate_track("fade", &k.fade)?;
        if k.scale.iter().any(|s| s.value.abs().min_element() <= 1e-6) {
            return Err(Error::invalid_parameter("scale keys must be non-zero"));
        }
        Ok(())
    }

    fn trajectory_keys(&self) -> Vec<Key<Vec3>> {
        self.trajectory
            .iter()
            .map(|p| Key {
                time: p.frame as f32,
                value: p.offset,
                interpolation: Interpolation::Linear,
            })
            .collect()
    }

    /// The edit at target frame `t` for a clip, if the clip plays then.
    pub fn at_frame(&self, clip: &FeatureClip, t: i64) -> Option<EditAt> {
        let (u, ramp) = self.timing().clip_time_at(clip.len(), t)?;
        let k = &self.keyframes;
        let anchor = clip.anchor();
        let rotation = evaluate(&k.rotate_deg, u).map_or(Quat::IDENTITY, rotation_from_deg)
            * rotation_from_deg(self.rotate_deg);
        let scale = self.scale * evaluate(&k.scale, u).unwrap_or(Vec3::ONE);
        let fade = evaluate(&k.fade, u).unwrap_or(1.0).clamp(0.0, 1.0);
        let offset = evaluate(&self.trajectory_keys(), u).unwrap_or(Vec3::ZERO)
            + evaluate(&k.translation, u).unwrap_or(Vec3::ZERO);
        Some(EditAt {
            u,
            weight: ramp * fade,
            placement: Placement {
                anchor,
                at: self.at.unwrap_or(anchor),
                rotation,
                scale,
            },
            offset,
        })
    }
}

/// `target` with `clip` pasted as `edit` says at target frame `t` (a copy of `target` if
/// the clip does not play then).
///
/// ```
/// use glam::Vec3;
/// use stf_core::clip::{FeatureClip, StampOptions};
/// use stf_core::edit::{paste_clip_frame, ClipEdit};
/// use stf_core::extract::FrameSource;
/// use stf_core::synth::{demo_drop_sequence, DemoDrop};
/// use stf_core::{extract, CpuKernels, ExtractParams, Run};
///
/// let frames = demo_drop_sequence(&DemoDrop { frames: 10, cell: 0.025, ..DemoDrop::default() });
/// let set = extract(&frames, "demo", &ExtractParams::default(), &Run::default())?;
/// let ball = set.features.iter().find(|f| f.start() == 0 && f.frames[0].closed).unwrap();
/// let clip = FeatureClip::from_features(&[ball], "demo", set.characteristic_length,
///     &StampOptions::default(), &CpuKernels, |t| frames.load(t).map(|(m, _)| m))?;
/// // A second ball, 0.3 m to the side, two frames later, at half speed.
/// let edit = ClipEdit {
///     at: Some(clip.anchor() + Vec3::new(0.3, 0.0, 0.0)),
///     frame: 2,
///     time_scale: 2.0,
///     ..ClipEdit::default()
/// };
/// let (target, _) = frames.load(2)?;
/// let edited = paste_clip_frame(&target, &clip, &edit, 2)?;
/// // The ball's mesh is added beside the original one.
/// let near = |m: &stf_core::TriMesh| {
///     let at = edit.at.unwrap();
///     m.positions.iter().filter(|p| p.distance(at) < 0.15).count()
/// };
/// assert!(edited.vertex_count() > target.vertex_count());
/// assert!(near(&edited) > near(&target));
/// # Ok::<(), stf_core::Error>(())
/// ```
pub fn paste_clip_frame(
    target: &TriMesh,
    clip: &FeatureClip,
    edit: &ClipEdit,
    t: i64,
) -> Result<TriMesh> {
    paste_clip_frame_with_stats(target, clip, edit, t).map(|(m, _)| m)
}

/// [`paste_clip_frame`] and what the stamps did to the target.
pub fn paste_clip_frame_with_stats(
    target: &TriMesh,
    clip: &FeatureClip,
    edit: &ClipEdit,
    t: i64,
) -> Result<(TriMesh, PasteStats)> {
    pasted_frame(target, clip, edit, t).map(|(m, s, _)| (m, s))
}

/// [`paste_clip_frame`] and the mesh parts it appended with their motion
/// ([`PastedPart`]: what gives pasted droplets their own velocity).
pub fn paste_clip_frame_with_parts(
    target: &TriMesh,
    clip: &FeatureClip,
    edit: &ClipEdit,
    t: i64,
) -> Result<(TriMesh, Vec<PastedPart>)> {
    pasted_frame(target, clip, edit, t).map(|(m, _, p)| (m, p))
}

fn pasted_frame(
    target: &TriMesh,
    clip: &FeatureClip,
    edit: &ClipEdit,
    t: i64,
) -> Result<(TriMesh, PasteStats, Vec<PastedPart>)> {
    // The target's topology, built once for the placement, the stamps' footprints and
    // refinement.
    let topology = std::cell::OnceCell::new();
    let Some(frame) = FramePaste::new(target, &topology, clip, edit, t)? else {
        return Ok((target.clone(), PasteStats::default(), Vec::new()));
    };
    let (mut out, stats) = if frame.layers.is_empty() {
        (target.clone(), PasteStats::default())
    } else {
        super::paste::paste_stamps_sharing(target, &topology, &frame.layers, &edit.paste)?
    };
    let mut parts = Vec::new();
    for (m, motion) in frame.meshes {
        let start = out.positions.len();
        append_mesh(&mut out, m, &frame.mesh_placement, frame.weight);
        if out.positions.len() > start {
            parts.push(PastedPart {
                vertices: start..out.positions.len(),
                velocity: frame.mesh_placement.linear() * motion / edit.time_scale,
            });
        }
    }
    Ok((out, stats, parts))
}

/// A mesh part's motion per clip frame at clip frame `k`: its centroid's between `k` and
/// the next clip frame (or the previous one at the end), zero where the part is a mesh in
/// only one of them.
fn part_motion(clip: &FeatureClip, f: crate::clip::ClipFeatureIndex, k: usize) -> Vec3 {
    let centroid = |k: usize| match clip.frames.get(k)?.part(f)? {
        FrameRep::Mesh(m) if !m.positions.is_empty() => {
            Some(m.positions.iter().sum::<Vec3>() / m.positions.len() as f32)
        }
        _ => None,
    };
    let step = |a: usize, b: usize| Some(centroid(b)? - centroid(a)?);
    step(k, k + 1)
        .or_else(|| k.checked_sub(1).and_then(|j| step(j, k)))
        .unwrap_or(Vec3::ZERO)
}

/// What a paste does at target frame `t`, before it is done: where the clip lands (its
/// base placed on the surface, when aligned) and the target vertices its stamps would
/// move (Π, without refinement), for a preview. `None` when the clip does not play then.
pub fn paste_preview(
    target: &TriMesh,
    clip: &FeatureClip,
    edit: &ClipEdit,
    t: i64,
) -> Result<Option<(Placement, Vec<u32>)>> {
    let Some(frame) = FramePaste::new(target, &std::cell::OnceCell::new(), clip, edit, t)? else {
        return Ok(None);
    };
    let footprint = super::paste::footprint_vertices(target, &frame.layers)?;
    Ok(Some((frame.mesh_placement, footprint)))
}

/// The parts of a clip placed for one target frame.
struct FramePaste<'a> {
    layers: Vec<StampLayer<'a>>,
    /// Mesh parts with their motion per clip frame, in the clip's frame.
    meshes: Vec<(&'a TriMesh, Vec3)>,
    mesh_placement: Placement,
    weight: f32,
}

impl<'a> FramePaste<'a> {
    fn new(
        target: &TriMesh,
        topology: &std::cell::OnceCell<super::paste::Topology>,
        clip: &'a FeatureClip,
        edit: &ClipEdit,
        t: i64,
    ) -> Result<Option<Self>> {
        edit.validate()?;
        let Some(e) = edit.at_frame(clip, t) else {
            return Ok(None);
        };
        let last = clip.len() - 1;
        let k0 = (e.u.floor() as usize).min(last);
        let k1 = (k0 + 1).min(last);
        let alpha = e.u - k0 as f32;
        let nearest = if alpha < 0.5 { k0 } else { k1 };
        let on_surface = edit.align && edit.at.is_some() && clip.base().is_some();
        let placement = match (on_surface, clip.base()) {
            (true, Some(base)) => placed_on_surface_with(target, topology, base, &e.placement)?,
            _ => e.placement,
        };
        let moved = |offset: Vec3| Placement {
            at: placement.at + offset,
            ..placement
        };
        let mut layers = Vec::new();
        let mut meshes = Vec::new();
        for f in clip.feature_indices() {
            let a = clip.frames[k0].part(f);
            let b = clip.frames[k1].part(f);
            match (a, b) {
                (Some(FrameRep::Stamp(sa)), Some(FrameRep::Stamp(sb))) if k1 != k0 => {
                    for (s, blend) in [(sa, 1.0 - alpha), (sb, alpha)] {
                        if blend > 0.0 {
                            layers.push(StampLayer {
                                stamp: s,
                                placement: moved(in_plane(s, &placement, e.offset)),
                                weight: e.weight,
                                blend,
                                on_surface,
                            });
                        }
                    }
                }
                _ => match clip.frames[nearest].part(f) {
                    Some(FrameRep::Stamp(s)) => layers.push(StampLayer {
                        stamp: s,
                        placement: moved(in_plane(s, &placement, e.offset)),
                        weight: e.weight,
                        blend: 1.0,
                        on_surface,
                    }),
                    Some(FrameRep::Mesh(m)) => meshes.push((m, part_motion(clip, f, nearest))),
                    None => {}
                },
            }
        }
        Ok(Some(Self {
            layers,
            meshes,
            mesh_placement: moved(e.offset),
            weight: e.weight,
        }))
    }
}

/// The placement of a clip whose base stamp lands on the target surface: the surface point
/// nearest `p.at` (within four times the base stamp's placed size, else an error naming the
/// point) receives the base's origin, and the base's normal (as `p` rotates and
/// scales it) turns to the surface's normal there, averaged over a quarter of the placed
/// stamp's size. The user's rotation and scale apply in the clip's frame before that
/// turn, so `rotate_deg.z` turns the clip about the surface normal.
pub fn placed_on_surface(
    target: &TriMesh,
    base: &crate::clip::Stamp,
    p: &Placement,
) -> Result<Placement> {
    placed_on_surface_with(target, &std::cell::OnceCell::new(), base, p)
}

/// [`placed_on_surface`] with the target's topology built at most once in `topology`.
fn placed_on_surface_with(
    target: &TriMesh,
    topology: &std::cell::OnceCell<super::paste::Topology>,
    base: &crate::clip::Stamp,
    p: &Placement,
) -> Result<Placement> {
    let user = Placement {
        anchor: base.origin,
        at: p.at,
        ..*p
    };
    let ext = base.extent_max - base.extent_min;
    let size = (ext.x * (user.linear() * base.tangent_u))
        .length()
        .max((ext.y * (user.linear() * base.tangent_v)).length());
    if !p.at.is_finite() {
        return Err(Error::invalid_parameter(format!(
            "paste at ({}, {}, {}): the point is not finite",
            p.at.x, p.at.y, p.at.z
        )));
    }
    let Some((tri, point, d)) = super::footprint::closest_point(target, p.at) else {
        return Err(Error::invalid_parameter("the target has no triangles"));
    };
    if d > 4.0 * size {
        return Err(Error::invalid_parameter(format!(
            "paste at ({:.4}, {:.4}, {:.4}): the nearest target surface is {d:.4} away, more \
             than four times the size of the clip's base stamp ({size:.4})",
            p.at.x, p.at.y, p.at.z
        )));
    }
    let adj = &topology
        .get_or_init(|| super::paste::Topology::of(target))
        .adjacency;
    let n_target = super::footprint::surface_normal(target, adj, tri, point, 0.25 * size);
    // The point under `at` along that normal, not the closest one: on a rippled surface the
    // closest point slides sideways with the ripple's slope.
    let point =
        super::footprint::along_line(target, p.at, n_target, 2.0 * d + 1e-6).unwrap_or(point);
    let n_base = user.normal_to_target(base.normal);
    let turn = if n_base != Vec3::ZERO && n_target != Vec3::ZERO {
        Quat::from_rotation_arc(n_base, n_target)
    } else {
        Quat::IDENTITY
    };
    Ok(Placement {
        anchor: base.origin,
        at: point,
        rotation: turn * p.rotation,
        scale: p.scale,
    })
}

/// The part of `offset` within the placed stamp's plane.
fn in_plane(s: &crate::clip::Stamp, p: &Placement, offset: Vec3) -> Vec3 {
    let n = p.normal_to_target(s.normal);
    offset - offset.dot(n) * n
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clip::{ClipFrame, ClipPart, Stamp, StampOptions};
    use crate::format::Text;
    use crate::synth::{grid_plane, icosphere};

    fn key<T>(time: f32, value: T, interpolation: Interpolation) -> Key<T> {
        Key {
            time,
            value,
            interpolation,
        }
    }

    #[test]
    fn tracks_hold_outside_and_interpolate_inside() {
        let k = [
            key(1.0, 0.0f32, Interpolation::Linear),
            key(3.0, 4.0, Interpolation::Smooth),
            key(5.0, 0.0, Interpolation::Step),
            key(6.0, 9.0, Interpolation::Linear),
        ];
        assert_eq!(evaluate::<f32>(&[], 2.0), None);
        assert_eq!(evaluate(&k, -10.0), Some(0.0));
        assert_eq!(evaluate(&k, 2.0), Some(2.0));
        assert_eq!(evaluate(&k, 3.0), Some(4.0));
        assert_eq!(evaluate(&k, 4.0), Some(2.0)); // smoothstep is ½ at the middle
        let early = evaluate(&k, 3.2).unwrap();
        assert!(
            early > 4.0 - 0.2 * 4.0 && early < 4.0,
            "smooth starts slowly"
        );
        assert_eq!(evaluate(&k, 5.5), Some(0.0));
        assert_eq!(evaluate(&k, 6.0), Some(9.0));
        assert_eq!(evaluate(&k, 60.0), Some(9.0));
        let bad = ClipEdit {
            keyframes: Keyframes {
                fade: vec![
                    key(2.0, 1.0, Interpolation::Linear),
                    key(1.0, 0.0, Interpolation::Linear),
                ],
                ..Default::default()
            },
            ..Default::default()
        };
        assert!(bad.validate().is_err());
    }

    fn ball_clip(frames: usize) -> FeatureClip {
        FeatureClip {
            source: Text::from("test"),
            source_characteristic_length: 1.0,
            features: vec![crate::feature::FeatureId(7)],
            frames: (0..frames)
                .map(|k| ClipFrame {
                    source_frame: 10 + k,
                    parts: vec![ClipPart {
                        feature: crate::clip::ClipFeatureIndex(0),
                        rep: FrameRep::Mesh({
                            let mut b = icosphere(0.1, 1);
                            for p in &mut b.positions {
                                *p += Vec3::new(0.0, 0.0, k as f32);
                            }
                            b
                        }),
                    }],
                })
                .collect(),
        }
    }

    #[test]
    fn trajectory_and_keys_move_a_mesh_part() {
        let clip = ball_clip(4);
        let target = grid_plane(3, 3, 1.0, 0.0, 0);
        let edit = ClipEdit {
            at: Some(Vec3::new(5.0, 0.0, 0.0)),
            frame: 20,
            trajectory: vec![
                TrajectoryPoint {
                    frame: 0,
                    offset: Vec3::ZERO,
                },
                TrajectoryPoint {
                    frame: 2,
                    offset: Vec3::new(0.0, 0.0, 1.0),
                },
            ],
            keyframes: Keyframes {
                translation: vec![key(3.0, Vec3::new(0.0, 2.0, 0.0), Interpolation::Linear)],
                ..Default::default()
            },
            ..Default::default()
        };
        let centre = |t: i64| {
            let out = paste_clip_frame(&target, &clip, &edit, t).unwrap();
            let ball = &out.positions[target.vertex_count()..];
            ball.iter().copied().sum::<Vec3>() / ball.len() as f32
        };
        // Clip frame 1 is one up in the source, the trajectory adds ½, the key adds y 2.
        let c = centre(21);
        assert!((c - Vec3::new(5.0, 2.0, 1.5)).length() < 1e-4, "{c}");
        let c = centre(23);
        assert!((c - Vec3::new(5.0, 2.0, 4.0)).length() < 1e-4, "{c}");
        assert_eq!(paste_clip_frame(&target, &clip, &edit, 24).unwrap(), target);
    }

    #[test]
    fn keyed_fade_hides_a_mesh_and_scale_keys_multiply() {
        let clip = ball_clip(3);
        let target = grid_plane(3, 3, 1.0, 0.0, 0);
        let edit = ClipEdit {
            keyframes: Keyframes {
                fade: vec![
                    key(0.0, 1.0, Interpolation::Linear),
                    key(2.0, 0.0, Interpolation::Linear),
                ],
                scale: vec![key(0.0, Vec3::splat(2.0), Interpolation::Linear)],
                ..Default::default()
            },
            ..Default::default()
        };
        let n = |t| {
            paste_clip_frame(&target, &clip, &edit, t)
                .unwrap()
                .vertex_count()
        };
        assert!(n(0) > target.vertex_count());
        assert_eq!(n(2), target.vertex_count()); // fade 0 at the last frame
        let out = paste_clip_frame(&target, &clip, &edit, 0).unwrap();
        let r = out.positions[target.vertex_count()..]
            .iter()
            .map(|p| p.length())
            .fold(0.0, f32::max);
        assert!((r - 0.2).abs() < 1e-4, "radius {r}");
    }

    fn bump_stamp(centre: Vec3, amp: f32, options: &StampOptions) -> Stamp {
        let mut m = grid_plane(31, 31, 1.0, 0.0, 0);
        for p in &mut m.positions {
            p.z = amp * (-(*p - centre).truncate().length_squared() / 0.01).exp();
        }
        let keep: Vec<u32> = (0..m.vertex_count() as u32)
            .filter(|&v| (m.positions[v as usize] - centre).truncate().length() < 0.35)
            .collect();
        let (s, _) = crate::clip::sub_mesh(&m, &keep);
        Stamp::build(&s, 1.0, options, &crate::kernels::CpuKernels).unwrap()
    }

    /// A clip of one feature whose frames are `stamps`, in order.
    fn clip_of_stamps(stamps: impl IntoIterator<Item = Stamp>) -> FeatureClip {
        FeatureClip {
            source: Text::from("bumps"),
            source_characteristic_length: 1.0,
            features: vec![crate::feature::FeatureId(0)],
            frames: stamps
                .into_iter()
                .enumerate()
                .map(|(k, s)| ClipFrame {
                    source_frame: k,
                    parts: vec![ClipPart {
                        feature: crate::clip::ClipFeatureIndex(0),
                        rep: FrameRep::Stamp(Box::new(s)),
                    }],
                })
                .collect(),
        }
    }

    #[test]
    fn a_paste_point_that_is_not_finite_is_named_as_such() {
        let base = bump_stamp(Vec3::new(0.5, 0.5, 0.0), 0.1, &StampOptions::default());
        let target = grid_plane(11, 11, 1.0, 0.0, 0);
        let at = Placement {
            at: Vec3::new(f32::NAN, 0.5, 0.0),
            ..Placement::identity(base.origin)
        };
        let e = placed_on_surface(&target, &base, &at).unwrap_err();
        assert!(e.to_string().contains("not finite"), "{e}");
        let inside = Placement {
            at: Vec3::new(0.5, 0.5, 0.0),
            ..at
        };
        assert!(placed_on_surface(&target, &base, &inside).is_ok());
    }

    /// A blended paste of two vector stamps on a target of three scan blocks (the closest
    /// point and the crossing searched in parallel, refinement measuring on several
    /// threads) gives the same bits on one thread and on three.
    #[test]
    fn a_blended_vector_paste_does_not_depend_on_the_thread_count() {
        let c = Vec3::new(0.5, 0.5, 0.0);
        let vector = StampOptions {
            vector: true,
            ..StampOptions::default()
        };
        let clip = clip_of_stamps([0.1, 0.3].map(|a| bump_stamp(c, a, &vector)));
        assert!(clip.frames.iter().all(|f| matches!(
            &f.parts[0].rep,
            FrameRep::Stamp(s) if s.vector.is_some()
        )));
        let target = grid_plane(71, 71, 1.0, 0.0, 0);
        assert!(target.triangle_count() > 2 * crate::edit::footprint::SCAN_BLOCK);
        let edit = ClipEdit {
            time_scale: 2.0,
            at: Some(c + Vec3::new(0.03, -0.02, 0.0)),
            ..Default::default()
        };
        let bits = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let m = pool.install(|| paste_clip_frame(&target, &clip, &edit, 1).unwrap());
            assert!(m.vertex_count() > target.vertex_count(), "refined");
            let p: Vec<[u32; 3]> = m
                .positions
                .iter()
                .map(|p| p.to_array().map(f32::to_bits))
                .collect();
            (p, m.triangles)
        };
        assert_eq!(bits(1), bits(3));
    }

    #[test]
    fn slowed_stamps_blend_between_clip_frames() {
        let c = Vec3::new(0.5, 0.5, 0.0);
        let clip = clip_of_stamps([0.05, 0.15].map(|a| bump_stamp(c, a, &StampOptions::default())));
        let target = grid_plane(31, 31, 1.0, 0.0, 0);
        let edit = ClipEdit {
            time_scale: 2.0,
            at: Some(c),
            ..Default::default()
        };
        let peak = |t| {
            paste_clip_frame(&target, &clip, &edit, t)
                .unwrap()
                .positions
                .iter()
                .map(|p| p.z)
                .fold(f32::MIN, f32::max)
        };
        let (p0, p1, p2) = (peak(0), peak(1), peak(2));
        assert!((p0 - 0.05).abs() < 0.01, "{p0}");
        assert!((p2 - 0.15).abs() < 0.01, "{p2}");
        // Halfway in time, halfway in height: blended, not the nearest frame.
        assert!((p1 - 0.10).abs() < 0.01, "{p1}");
        // A vertical trajectory offset leaves a stamp on the surface.
        let raised = ClipEdit {
            trajectory: vec![TrajectoryPoint {
                frame: 0,
                offset: Vec3::new(0.0, 0.0, 5.0),
            }],
            ..edit.clone()
        };
        let q = paste_clip_frame(&target, &clip, &raised, 0).unwrap();
        let top = q.positions.iter().map(|p| p.z).fold(f32::MIN, f32::max);
        assert!((top - p0).abs() < 1e-5);
    }
}
