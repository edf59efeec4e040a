//! The paste panel (§5–6): the current clip, the pastes, and the selected paste's
//! placement, time, fades and keys.

use eframe::egui;
use glam::Vec3;
use stf_core::edit::clip_edit::{Interpolation, Key as EditKey};
use stf_core::project::ClipRef;

use super::vec3_edit;
use crate::app::Tool;
use crate::{Command, EditorApp, PasteIndex};

impl EditorApp {
    pub(crate) fn paste_ui(&mut self, ui: &mut egui::Ui) {
        ui.heading("Paste");
        match &self.state.current_clip {
            Some(r @ ClipRef::Features { features, .. }) => {
                let ready = self.state.clip(r).is_some();
                let ids: Vec<String> = features.iter().map(|f| f.to_string()).collect();
                ui.label(format!(
                    "clip: features {}{}",
                    ids.join(", "),
                    if ready { "" } else { " (copying…)" }
                ));
            }
            Some(ClipRef::File(p)) => {
                ui.label(format!("clip: {}", p.display()));
            }
            None => {
                ui.label("no clip: pick features and Copy, or import one");
            }
        }
        ui.horizontal(|ui| {
            ui.selectable_value(
                &mut self.view.tool,
                Tool::Place,
                "Place (click the surface)",
            );
            if ui.button("Paste in place").clicked() {
                self.send(Command::PasteAt(None));
            }
        });
        let pastes = self.state.pastes().len();
        let selected = self.state.selected_paste();
        for k in (0..pastes).map(PasteIndex) {
            if ui
                .selectable_label(selected == Some(k), format!("paste {}", k.0 + 1))
                .clicked()
            {
                self.send(Command::SelectPaste(Some(k)));
            }
        }
        let cuts = self.state.cut_count();
        if cuts > 0 {
            ui.label(format!(
                "{cuts} cut operation{}",
                if cuts > 1 { "s" } else { "" }
            ));
        }
        let Some(k) = selected else {
            return;
        };
        if let Some(why) = self.state.paste_preview_failure(k) {
            ui.colored_label(
                ui.visuals().error_fg_color,
                format!("cannot be placed: {why}"),
            );
        }
        let Some((_, edit)) = self.state.paste(k) else {
            return;
        };
        let before = edit.clone();
        let mut e = before.clone();
        let clip = self.state.clip_of(k);
        let anchor = clip.as_ref().map_or(Vec3::ZERO, |c| c.anchor());
        let mut at = e.at.unwrap_or(anchor);
        egui::Grid::new("edit").num_columns(2).show(ui, |ui| {
            ui.label("position");
            vec3_edit(ui, &mut at, 0.005);
            ui.end_row();
            ui.label("rotation °");
            vec3_edit(ui, &mut e.rotate_deg, 1.0);
            ui.end_row();
            ui.label("scale");
            vec3_edit(ui, &mut e.scale, 0.01);
            ui.end_row();
            ui.label("first frame");
            ui.add(egui::DragValue::new(&mut e.frame).range(-10_000..=10_000));
            ui.end_row();
            ui.label("time scale");
            ui.add(
                egui::DragValue::new(&mut e.time_scale)
                    .speed(0.01)
                    .range(0.05..=20.0),
            );
            ui.end_row();
            ui.label("fade in / out");
            ui.horizontal(|ui| {
                ui.add(egui::DragValue::new(&mut e.fade_in).range(0..=1000));
                ui.add(egui::DragValue::new(&mut e.fade_out).range(0..=1000));
            });
            ui.end_row();
        });
        if e.at.is_some() || at != anchor {
            e.at = Some(at);
        }
        // Keys at the clip time of the current frame.
        let u = clip
            .as_ref()
            .and_then(|c| e.at_frame(c, self.state.project_frame(self.state.t())))
            .map(|a| a.u);
        ui.horizontal(|ui| {
            ui.label("key at this frame:");
            ui.add_enabled_ui(u.is_some(), |ui| {
                let u = u.unwrap_or(0.0);
                fn key<T>(time: f32, value: T) -> EditKey<T> {
                    EditKey {
                        time,
                        value,
                        interpolation: Interpolation::Smooth,
                    }
                }
                if ui.button("move").clicked() {
                    upsert(&mut e.keyframes.translation, key(u, Vec3::ZERO));
                }
                if ui.button("rotation").clicked() {
                    upsert(&mut e.keyframes.rotate_deg, key(u, Vec3::ZERO));
                }
                if ui.button("scale").clicked() {
                    upsert(&mut e.keyframes.scale, key(u, Vec3::ONE));
                }
                if ui.button("fade").clicked() {
                    upsert(&mut e.keyframes.fade, key(u, 1.0));
                }
            });
        });
        let keys = &mut e.keyframes;
        ui.label(format!(
            "keys: move {}, rotation {}, scale {}, fade {}; trajectory points {}",
            keys.translation.len(),
            keys.rotate_deg.len(),
            keys.scale.len(),
            keys.fade.len(),
            e.trajectory.len()
        ));
        for key in &mut keys.translation {
            ui.horizontal(|ui| {
                ui.label(format!("move @{:.1}", key.time));
                vec3_edit(ui, &mut key.value, 0.005);
            });
        }
        for key in &mut keys.fade {
            ui.horizontal(|ui| {
                ui.label(format!("fade @{:.1}", key.time));
                ui.add(egui::Slider::new(&mut key.value, 0.0..=1.0));
            });
        }
        ui.horizontal(|ui| {
            if ui.button("Clear keys and trajectory").clicked() {
                e.keyframes = Default::default();
                e.trajectory.clear();
            }
            if ui.button("Delete paste").clicked() {
                self.send(Command::DeletePaste(k));
            }
        });
        if e != before {
            self.send(Command::EditPaste {
                paste: k,
                edit: Box::new(e),
                label: "edit paste",
            });
        }
    }
}

/// Adds `key`, replacing one at the same time.
fn upsert<T: Copy>(keys: &mut Vec<EditKey<T>>, key: EditKey<T>) {
    match keys.iter_mut().find(|k| (k.time - key.time).abs() < 1e-3) {
        Some(k) => *k = key,
        None => {
            keys.push(key);
            keys.sort_by(|a, b| a.time.total_cmp(&b.time));
        }
    }
}
