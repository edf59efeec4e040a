//! The selected paste drawn over the view (§6 space-time deformation): its footprint on
//! the target, the path of its centre over the clip's frames (drag a point to bend the
//! trajectory), and a gizmo at its base: arrows move it along x, y and z; three rings
//! turn it about the clip's axes (z is the surface normal it is aligned to); a square on
//! each axis scales it along that axis, and the square between them scales it uniformly.

use eframe::egui::{self, Color32, Pos2, Rect, Stroke};
use glam::{Quat, Vec3};
use stf_core::clip::{FeatureClip, FrameRep};
use stf_core::edit::clip_edit::{Interpolation, Key as EditKey, TrajectoryPoint};
use stf_core::edit::{ClipEdit, Placement};
use stf_core::mesh::Aabb;

use crate::app::PastePreview;
use crate::{Command, EditorApp, PasteIndex};

/// An axis of the world (for moves) or of the pasted clip (for turns and scales).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Axis {
    X,
    Y,
    Z,
}

impl Axis {
    pub const ALL: [Axis; 3] = [Axis::X, Axis::Y, Axis::Z];

    fn index(self) -> usize {
        self as usize
    }

    fn color(self) -> Color32 {
        match self {
            Axis::X => Color32::from_rgb(230, 70, 70),
            Axis::Y => Color32::from_rgb(70, 200, 70),
            Axis::Z => Color32::from_rgb(80, 120, 255),
        }
    }
}

/// A part of the gizmo the pointer can drag.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Handle {
    /// The arrow along a world axis.
    Move(Axis),
    /// The ring about a clip axis: changes `rotate_deg` about it.
    Turn(Axis),
    /// The square on a clip axis: changes `scale` along it.
    Scale(Axis),
    /// The square between the x and y axes: scales all three.
    ScaleAll,
}

/// Ring radius, axis-square and uniform-square distances from the centre, in arrow lengths.
const RING: f32 = 0.8;
const AXIS_SQUARE: f32 = 1.3;
const SQUARE: f32 = 0.6;

/// Where the gizmo is: its centre and the pasted clip's axes (x, y, z = the normal).
#[derive(Debug, Clone, Copy)]
struct GizmoFrame {
    at: Vec3,
    axes: [Vec3; 3],
}

impl GizmoFrame {
    /// A point of the ring about `axis`, at `angle` from its first in-plane axis.
    fn ring_point(&self, axis: Axis, angle: f32, radius: f32) -> Vec3 {
        let (a, b) = self.ring_plane(axis);
        self.at + radius * (angle.cos() * a + angle.sin() * b)
    }

    /// The two axes spanning the plane of the ring about `axis`.
    fn ring_plane(&self, axis: Axis) -> (Vec3, Vec3) {
        let [x, y, z] = self.axes;
        match axis {
            Axis::X => (y, z),
            Axis::Y => (z, x),
            Axis::Z => (x, y),
        }
    }
}

impl EditorApp {
    fn gizmo_length(&self) -> f32 {
        0.12 * self.state.bbox().diagonal().max(1e-3)
    }

    /// The gizmo's frame for paste `k`: on the surface point it lands on (its preview),
    /// else at its `at` with the clip's own axes.
    fn gizmo_frame(&mut self, k: PasteIndex) -> Option<GizmoFrame> {
        let (_, edit) = self.state.paste(k)?;
        let at = edit.at;
        let clip = self.state.clip_of(k)?;
        // Not aligned, the preview's turn is the identity: the clip keeps its own axes.
        let (at, turn) = match self.state.paste_preview(k) {
            Some(PastePreview { at, turn, .. }) => (at, turn),
            None => (at.unwrap_or(clip.anchor()), Quat::IDENTITY),
        };
        Some(GizmoFrame {
            at,
            axes: [turn * Vec3::X, turn * Vec3::Y, turn * Vec3::Z],
        })
    }

    /// Where `handle` of the selected paste's gizmo is on screen.
    pub fn gizmo_handle(&mut self, handle: Handle) -> Option<Pos2> {
        let k = self.state.selected_paste()?;
        let g = self.gizmo_frame(k)?;
        let len = self.gizmo_length();
        let p = match handle {
            Handle::Move(a) => g.at + len * unit(a),
            Handle::Turn(a) => g.ring_point(a, 1.25 * std::f32::consts::PI, RING * len),
            Handle::Scale(a) => g.at + AXIS_SQUARE * len * g.axes[a.index()],
            Handle::ScaleAll => g.at + SQUARE * len * (g.axes[0] + g.axes[1]).normalize(),
        };
        self.view.camera.project(self.view.viewport_rect, p)
    }

    /// The gizmo's centre, its x, y and z arrow tips, a point of the ring about z and the
    /// uniform scale square, on screen.
    pub fn gizmo_handles(&mut self) -> Option<[Pos2; 6]> {
        let k = self.state.selected_paste()?;
        let g = self.gizmo_frame(k)?;
        let o = self.view.camera.project(self.view.viewport_rect, g.at)?;
        Some([
            o,
            self.gizmo_handle(Handle::Move(Axis::X))?,
            self.gizmo_handle(Handle::Move(Axis::Y))?,
            self.gizmo_handle(Handle::Move(Axis::Z))?,
            self.gizmo_handle(Handle::Turn(Axis::Z))?,
            self.gizmo_handle(Handle::ScaleAll)?,
        ])
    }

    /// Draws the selected paste's footprint, path and gizmo and handles drags on them;
    /// returns whether the pointer is using one of them.
    pub(crate) fn gizmo_ui(
        &mut self,
        ui: &egui::Ui,
        rect: Rect,
        painter: &egui::Painter,
        response: &egui::Response,
    ) -> bool {
        let Some(k) = self.state.selected_paste() else {
            return false;
        };
        let Some(clip) = self.state.clip_of(k) else {
            return false;
        };
        let Some((_, edit)) = self.state.paste(k) else {
            return false;
        };
        let edit = edit.clone();
        let preview = self.state.paste_preview(k);
        if let Some(p) = &preview {
            let dot = Color32::from_rgba_unmultiplied(255, 170, 40, 150);
            for q in &p.footprint {
                if let Some(s) = self.view.camera.project(rect, *q) {
                    painter.circle_filled(s, 1.5, dot);
                }
            }
        }
        let pointer = ui.input(|i| i.pointer.hover_pos());
        let pressed = ui.input(|i| i.pointer.primary_pressed());
        if !ui.input(|i| i.pointer.primary_down()) {
            self.view.gizmo_drag = None;
            self.view.trajectory_drag = None;
        }
        let mut used = self.view.gizmo_drag.is_some() || self.view.trajectory_drag.is_some();
        used |= self.trajectory_ui(
            k,
            &edit,
            &clip,
            preview.as_ref(),
            rect,
            painter,
            response,
            pointer,
            pressed,
        );
        let Some(g) = self.gizmo_frame(k) else {
            return used;
        };
        let Some(o) = self.view.camera.project(rect, g.at) else {
            return used;
        };
        let len = self.gizmo_length();
        let camera = self.view.camera;
        let project = |p: Vec3| camera.project(rect, p);

        // Hit test: squares first, then arrows, then the nearest ring.
        let mut hot: Option<(Handle, f32)> = None;
        fn consider(hot: &mut Option<(Handle, f32)>, h: Handle, d: f32, within: f32) {
            if d < within && hot.is_none_or(|(_, best)| d < best) {
                *hot = Some((h, d));
            }
        }
        let squares: Vec<(Handle, Pos2)> = Axis::ALL
            .iter()
            .map(|&a| {
                (
                    Handle::Scale(a),
                    g.at + AXIS_SQUARE * len * g.axes[a.index()],
                )
            })
            .chain([(
                Handle::ScaleAll,
                g.at + SQUARE * len * (g.axes[0] + g.axes[1]).normalize(),
            )])
            .filter_map(|(h, p)| Some((h, project(p)?)))
            .collect();
        let arrows: Vec<(Axis, Pos2)> = Axis::ALL
            .iter()
            .filter_map(|&a| Some((a, project(g.at + len * unit(a))?)))
            .collect();
        let rings: Vec<(Axis, Vec<Pos2>)> = Axis::ALL
            .iter()
            .map(|&a| {
                let pts = (0..=48)
                    .filter_map(|i| {
                        let angle = i as f32 / 48.0 * std::f32::consts::TAU;
                        project(g.ring_point(a, angle, RING * len))
                    })
                    .collect();
                (a, pts)
            })
            .collect();
        if let Some(p) = pointer {
            for &(h, q) in &squares {
                consider(&mut hot, h, p.distance(q), 7.0);
            }
            if hot.is_none() {
                for &(a, tip) in &arrows {
                    consider(
                        &mut hot,
                        Handle::Move(a),
                        distance_to_segment(p, o, tip),
                        5.0,
                    );
                }
            }
            if hot.is_none() {
                for (a, pts) in &rings {
                    let d = pts
                        .windows(2)
                        .map(|w| distance_to_segment(p, w[0], w[1]))
                        .fold(f32::INFINITY, f32::min);
                    consider(&mut hot, Handle::Turn(*a), d, 5.0);
                }
            }
        }
        let hot = hot.map(|(h, _)| h);
        if pressed && self.view.gizmo_drag.is_none() && self.view.trajectory_drag.is_none() {
            if let Some(h) = hot {
                self.view.gizmo_drag = Some(h);
                used = true;
            }
        }
        let active = |h: Handle| hot == Some(h) || self.view.gizmo_drag == Some(h);

        for (a, pts) in &rings {
            let w = if active(Handle::Turn(*a)) { 3.0 } else { 1.5 };
            painter.add(egui::Shape::line(pts.clone(), Stroke::new(w, a.color())));
        }
        for &(a, tip) in &arrows {
            let w = if active(Handle::Move(a)) { 4.0 } else { 2.5 };
            painter.line_segment([o, tip], Stroke::new(w, a.color()));
            painter.circle_filled(tip, 4.0, a.color());
        }
        for &(h, q) in &squares {
            let color = match h {
                Handle::Scale(a) => a.color(),
                _ => Color32::LIGHT_GRAY,
            };
            let r = Rect::from_center_size(q, egui::vec2(9.0, 9.0));
            painter.rect_filled(r, 1.0, if active(h) { Color32::WHITE } else { color });
        }
        painter.circle_stroke(o, 6.0, Stroke::new(1.5, Color32::WHITE));

        let Some(h) = self.view.gizmo_drag else {
            return used;
        };
        let delta = response.drag_delta();
        if delta == egui::Vec2::ZERO {
            return true;
        }
        let mut e = edit.clone();
        let label = match h {
            Handle::Move(a) => {
                let Some(&(_, tip)) = arrows.iter().find(|(x, _)| *x == a) else {
                    return true;
                };
                let axis2d = tip - o;
                let s = delta.dot(axis2d) / axis2d.length_sq().max(1e-6) * len;
                // Steps add up from the point the edit asks for, not from where the
                // placement (made in the background) lands it, which adds the surface
                // snap and the trajectory's offset at this frame; a paste in place
                // starts from where it shows.
                e.at = Some(edit.at.unwrap_or(g.at) + unit(a) * s);
                "move paste"
            }
            Handle::Turn(a) => {
                let Some(p) = pointer else {
                    return true;
                };
                let (u, v) = (p - delta - o, p - o);
                // Screen y points down, so a turn that looks counter-clockwise with the
                // axis towards the eye is a negative screen angle; seen from behind it
                // flips.
                let facing = if (camera.eye() - g.at).dot(g.axes[a.index()]) >= 0.0 {
                    1.0
                } else {
                    -1.0
                };
                let d = -(u.x * v.y - u.y * v.x)
                    .atan2(u.x * v.x + u.y * v.y)
                    .to_degrees()
                    * facing;
                if !d.is_finite() {
                    return true;
                }
                e.rotate_deg[a.index()] += d;
                "turn paste"
            }
            Handle::Scale(_) | Handle::ScaleAll => {
                let Some(&(_, q)) = squares.iter().find(|(x, _)| *x == h) else {
                    return true;
                };
                let dir = q - o;
                let f = 1.0 + delta.dot(dir) / dir.length_sq().max(1.0);
                if !(f.is_finite() && f > 0.0) {
                    return true;
                }
                match h {
                    Handle::Scale(a) => e.scale[a.index()] *= f,
                    _ => e.scale *= f,
                }
                e.scale = e.scale.clamp(Vec3::splat(1e-3), Vec3::splat(1e3));
                "scale paste"
            }
        };
        if e != edit {
            self.send(Command::EditPaste {
                paste: k,
                edit: Box::new(e),
                label,
            });
        }
        true
    }

    /// The path of the clip's centre over all its frames, as pasted; dragging a point
    /// moves the trajectory there (§6). Returns whether a point is being dragged.
    #[allow(clippy::too_many_arguments)]
    fn trajectory_ui(
        &mut self,
        k: PasteIndex,
        edit: &ClipEdit,
        clip: &FeatureClip,
        preview: Option<&PastePreview>,
        rect: Rect,
        painter: &egui::Painter,
        response: &egui::Response,
        pointer: Option<Pos2>,
        pressed: bool,
    ) -> bool {
        let timing = edit.timing();
        let mut path = Vec::new();
        for (i, f) in clip.frames.iter().enumerate() {
            let Some(e) = edit.at_frame(clip, timing.target_frame_of(i)) else {
                continue;
            };
            let b = f.parts.iter().fold(Aabb::EMPTY, |b, p| {
                b.union(match &p.rep {
                    FrameRep::Mesh(m) => m.bounding_box(),
                    FrameRep::Stamp(s) => Aabb {
                        min: s.origin,
                        max: s.origin,
                    },
                })
            });
            if !b.min.is_finite() {
                continue;
            }
            // Aligned on the surface: the base lands on the preview's point, turned.
            let placement = match (preview, clip.base()) {
                (Some(p), Some(base)) if edit.align && edit.at.is_some() => Placement {
                    anchor: base.origin,
                    at: p.at,
                    rotation: p.turn * e.placement.rotation,
                    scale: e.placement.scale,
                },
                _ => e.placement,
            };
            let c = placement.target_from_clip(0.5 * (b.min + b.max)) + e.offset;
            path.push((i as u32, c));
        }
        let camera = self.view.camera;
        let screen: Vec<(u32, Vec3, Pos2)> = path
            .iter()
            .filter_map(|&(i, c)| camera.project(rect, c).map(|s| (i, c, s)))
            .collect();
        let color = Color32::from_rgb(120, 220, 255);
        for w in screen.windows(2) {
            painter.line_segment([w[0].2, w[1].2], Stroke::new(1.5, color));
        }
        let mut used = false;
        for &(i, _, s) in &screen {
            let hot = pointer.is_some_and(|p| p.distance(s) < 6.0);
            painter.circle_filled(s, if hot { 5.0 } else { 3.0 }, color);
            if hot && pressed && self.view.gizmo_drag.is_none() {
                self.view.trajectory_drag = Some(i);
                used = true;
            }
        }
        let Some(i) = self.view.trajectory_drag else {
            return used;
        };
        let Some(&(_, c, _)) = screen.iter().find(|(q, _, _)| *q == i) else {
            return true;
        };
        let d = camera.drag_in_view_plane(rect, c, response.drag_delta());
        if d == Vec3::ZERO {
            return true;
        }
        let mut e = edit.clone();
        let old = stf_core::edit::clip_edit::evaluate(
            &e.trajectory
                .iter()
                .map(|p| EditKey {
                    time: p.frame as f32,
                    value: p.offset,
                    interpolation: Interpolation::Linear,
                })
                .collect::<Vec<_>>(),
            i as f32,
        )
        .unwrap_or(Vec3::ZERO);
        match e.trajectory.iter_mut().find(|p| p.frame == i) {
            Some(p) => p.offset += d,
            None => {
                e.trajectory.push(TrajectoryPoint {
                    frame: i,
                    offset: old + d,
                });
                e.trajectory.sort_by_key(|p| p.frame);
            }
        }
        self.send(Command::EditPaste {
            paste: k,
            edit: Box::new(e),
            label: "trajectory",
        });
        true
    }
}

fn unit(a: Axis) -> Vec3 {
    match a {
        Axis::X => Vec3::X,
        Axis::Y => Vec3::Y,
        Axis::Z => Vec3::Z,
    }
}

fn distance_to_segment(p: Pos2, a: Pos2, b: Pos2) -> f32 {
    let ab = b - a;
    let t = ((p - a).dot(ab) / ab.length_sq().max(1e-6)).clamp(0.0, 1.0);
    p.distance(a + ab * t)
}
