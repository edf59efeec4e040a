//! The 3D view: the scene drawn by [`crate::viewport`], the camera (orbit, pan, zoom),
//! the tools (pick §6 selection, paint §4.1, place §6 paste), the curvature legend, and
//! the selected paste's gizmo ([`super::gizmo_ui`]).

use eframe::egui::{self, Color32, Pos2, Rect, Sense};
use eframe::egui_wgpu;
use glam::Vec3;
use stf_core::detect::PaintStroke;

use crate::app::Tool;
use crate::scene::{self, ColorMode};
use crate::viewport::ViewportCallback;
use crate::{Command, EditorApp};

impl EditorApp {
    pub(crate) fn viewport_ui(&mut self, ui: &mut egui::Ui, has_gpu: bool) {
        let size = ui.available_size();
        let (rect, response) = ui.allocate_exact_size(size, Sense::click_and_drag());
        self.view.viewport_rect = rect;
        let painter = ui.painter_at(rect);
        if has_gpu {
            let ppp = ui.pixels_per_point();
            let camera = &self.view.camera;
            let cb = ViewportCallback {
                view_proj: camera.view_proj(rect.aspect_ratio()),
                eye_dir: (camera.eye() - camera.target).normalize_or_zero(),
                size_px: [
                    (rect.width() * ppp).round() as u32,
                    (rect.height() * ppp).round() as u32,
                ],
                scene: self.view.scene.clone(),
            };
            painter.add(egui_wgpu::Callback::new_paint_callback(rect, cb));
        } else {
            painter.rect_filled(rect, 0.0, Color32::from_gray(32));
            painter.text(
                rect.center(),
                egui::Align2::CENTER_CENTER,
                "no wgpu device: the 3D view is off",
                egui::FontId::proportional(16.0),
                Color32::GRAY,
            );
        }
        if self.state.frame_count() == 0 {
            let [load, ..] = self.state.job_views();
            let label = load.map_or("no sequence".to_string(), |j| {
                format!("{} {:.0} %", j.label, 100.0 * j.fraction)
            });
            painter.text(
                rect.center(),
                egui::Align2::CENTER_CENTER,
                label,
                egui::FontId::proportional(18.0),
                Color32::WHITE,
            );
            return;
        }
        let overlay_used = self.gizmo_ui(ui, rect, &painter, &response);

        // Camera: drag orbits (in the pick tool), right or middle drag pans, wheel zooms.
        if !overlay_used {
            if response.dragged_by(egui::PointerButton::Primary) && self.view.tool == Tool::Select {
                self.view.camera.orbit(response.drag_delta());
            }
            if response.dragged_by(egui::PointerButton::Secondary)
                || response.dragged_by(egui::PointerButton::Middle)
            {
                self.view.camera.pan(response.drag_delta(), rect.height());
            }
        }
        if response.hovered() {
            let scroll = ui.input(|i| i.smooth_scroll_delta.y);
            if scroll != 0.0 {
                self.view.camera.zoom((scroll * 0.002).exp());
            }
        }
        let pointer = response.interact_pointer_pos();
        let t = self.state.t();
        let hit = |app: &Self, p: Pos2| -> Option<Vec3> {
            let frame = app.state.source_frame(t)?;
            let mesh = &frame.mesh;
            let (o, d) = app.view.camera.ray(rect, p);
            stf_core::feature::ray_hit(mesh, o, d).map(|s| o + d * s)
        };
        match self.view.tool {
            Tool::Select if response.clicked() && !overlay_used => {
                if let (Some(p), Some(set), Some(frame)) = (
                    pointer,
                    self.state.features().cloned(),
                    self.state.source_frame(t),
                ) {
                    let (o, d) = self.view.camera.ray(rect, p);
                    let picked = stf_core::feature::pick(
                        &set.features,
                        &frame.mesh,
                        t,
                        stf_core::feature::PickQuery::Ray {
                            origin: o,
                            direction: d,
                        },
                        0.03 * self.state.bbox().diagonal(),
                    );
                    let add = ui.input(|i| i.modifiers.command || i.modifiers.shift);
                    match picked {
                        Some(i) => self.send(Command::Pick {
                            feature: set.features[i].id,
                            add,
                        }),
                        None if !add => self.send(Command::Select(Vec::new())),
                        None => {}
                    }
                }
            }
            Tool::Paint if response.dragged() || response.clicked() => {
                if let Some(c) = pointer.and_then(|p| hit(self, p)) {
                    self.send(Command::Paint(PaintStroke {
                        // Never negative: strokes are on frames of the target.
                        frame: self.state.project_frame(t).max(0) as usize,
                        center: c,
                        radius: self.view.brush_radius,
                        mode: self.view.brush_mode,
                    }));
                }
            }
            Tool::Place if response.clicked() => {
                if let Some(c) = pointer.and_then(|p| hit(self, p)) {
                    self.send(Command::PasteAt(Some(c)));
                    self.view.tool = Tool::Select;
                }
            }
            _ => {}
        }
        if self.view.color_mode == ColorMode::Curvature && !self.showing_edits() {
            legend(&painter, rect, self.state.doc.project.extract.detect.gamma);
        }
        let hint = match self.view.tool {
            Tool::Select => {
                "click: pick a feature (Ctrl: group) · drag: orbit · right drag: pan · wheel: zoom"
            }
            Tool::Paint => "drag: paint the region · right drag: pan · wheel: zoom",
            Tool::Place => "click the surface to place the clip",
        };
        painter.text(
            rect.left_bottom() + egui::vec2(8.0, -8.0),
            egui::Align2::LEFT_BOTTOM,
            hint,
            egui::FontId::proportional(12.0),
            Color32::from_gray(170),
        );
        painter.text(
            rect.right_bottom() - egui::vec2(8.0, 8.0),
            egui::Align2::RIGHT_BOTTOM,
            format!(
                "frame {} / {}",
                t,
                self.state.frame_count().saturating_sub(1)
            ),
            egui::FontId::proportional(13.0),
            Color32::WHITE,
        );
    }
}

/// The curvature colour bar over ±2γ.
fn legend(painter: &egui::Painter, rect: Rect, gamma: f32) {
    let bar = Rect::from_min_size(rect.min + egui::vec2(12.0, 12.0), egui::vec2(160.0, 12.0));
    for i in 0..32 {
        let x = -1.0 + 2.0 * (i as f32 + 0.5) / 32.0;
        let c = scene::diverging(x);
        let r = Rect::from_min_size(
            bar.min + egui::vec2(bar.width() * i as f32 / 32.0, 0.0),
            egui::vec2(bar.width() / 32.0 + 0.5, bar.height()),
        );
        painter.rect_filled(
            r,
            0.0,
            Color32::from_rgb(
                (c[0] * 255.0) as u8,
                (c[1] * 255.0) as u8,
                (c[2] * 255.0) as u8,
            ),
        );
    }
    let font = egui::FontId::proportional(11.0);
    for (at, align, text) in [
        (
            bar.left_bottom(),
            egui::Align2::LEFT_TOP,
            format!("{:.0}", -2.0 * gamma),
        ),
        (
            bar.center_bottom(),
            egui::Align2::CENTER_TOP,
            "curvature (1/m)".to_string(),
        ),
        (
            bar.right_bottom(),
            egui::Align2::RIGHT_TOP,
            format!("{:.0}", 2.0 * gamma),
        ),
    ] {
        painter.text(
            at + egui::vec2(0.0, 2.0),
            align,
            text,
            font.clone(),
            Color32::WHITE,
        );
    }
}
