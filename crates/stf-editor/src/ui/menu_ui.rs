//! The menu bar (new, open, save, export, quit; undo and redo) and keyboard shortcuts.

use std::path::PathBuf;

use eframe::egui::{self, Key, Modifiers};
use glam::Vec3;
use stf_core::project::{Procedural, SequenceSpec};

use super::path_field;
use crate::app::{Dialog, Then};
use crate::{Command, EditorApp};

impl EditorApp {
    pub(crate) fn menu_ui(&mut self, ui: &mut egui::Ui) {
        egui::MenuBar::new().ui(ui, |ui| {
            ui.menu_button("File", |ui| self.file_menu(ui));
            ui.menu_button("Edit", |ui| {
                for back in [true, false] {
                    let doc = &self.state.doc;
                    let (word, label, enabled) = if back {
                        ("Undo", doc.undo_label(), doc.can_undo())
                    } else {
                        ("Redo", doc.redo_label(), doc.can_redo())
                    };
                    let text = label.map_or(word.into(), |l| format!("{word} {l}"));
                    if ui.add_enabled(enabled, egui::Button::new(text)).clicked() {
                        self.send(if back { Command::Undo } else { Command::Redo });
                        ui.close();
                    }
                }
            });
            ui.separator();
            let doc = &self.state.doc;
            ui.label(format!(
                "{}{}",
                doc.path
                    .as_ref()
                    .map_or("untitled".to_string(), |p| p.display().to_string()),
                if doc.is_dirty() { " *" } else { "" }
            ));
            ui.separator();
            ui.label(&self.state.status);
        });
    }

    fn file_menu(&mut self, ui: &mut egui::Ui) {
        if ui.button("New on the demo").clicked() {
            self.guarded(Then::Demo);
            ui.close();
        }
        ui.horizontal(|ui| {
            let (r, size, z, n) = &mut self.view.paths.plane;
            ui.add(egui::DragValue::new(r).range(2..=1024).prefix("res "));
            ui.add(
                egui::DragValue::new(size)
                    .range(0.01..=1000.0)
                    .speed(0.05)
                    .prefix("size ")
                    .suffix(" m"),
            );
            ui.add(egui::DragValue::new(z).speed(0.01).prefix("z "));
            ui.add(egui::DragValue::new(n).range(1..=10_000).prefix("frames "));
            if ui.button("New on a plane").clicked() {
                let (resolution, size, z, frames) = self.view.paths.plane;
                let spec = SequenceSpec::generated(Procedural::Plane {
                    resolution,
                    size,
                    origin: Vec3::new(0.0, 0.0, z),
                    frames,
                });
                self.guarded(Then::Target(spec));
                ui.close();
            }
        });
        ui.horizontal(|ui| self.path_row(ui, Dialog::Open, "sequence or project.json", "Open"));
        ui.separator();
        ui.horizontal(|ui| self.path_row(ui, Dialog::Save, "project.json", "Save project"));
        ui.horizontal(|ui| {
            self.path_row(
                ui,
                Dialog::ExportFrames,
                "new or empty folder",
                "Export frames",
            )
        });
        ui.separator();
        if ui.button("Quit").clicked() {
            self.guarded(Then::Close);
            ui.close();
        }
    }

    /// A typed path with its dialog button, and the button that acts on it: open, save
    /// the project, or export the frames.
    fn path_row(&mut self, ui: &mut egui::Ui, dialog: Dialog, hint: &str, button: &str) {
        if path_field(ui, self.path_text(dialog), hint, 220.0) {
            self.open_dialog(dialog);
            ui.close();
        }
        if ui.button(button).clicked() {
            let path = PathBuf::from(self.path_text(dialog).as_str());
            self.act_on(dialog, path);
            ui.close();
        }
    }

    /// Ctrl+Z / Ctrl+Shift+Z / Ctrl+Y, Ctrl+S, Space (play), ← → (step), F (frame all).
    pub(crate) fn shortcuts(&mut self) {
        let ctx = self.ctx().clone();
        if ctx.egui_wants_keyboard_input() {
            return;
        }
        // Redo first: Ctrl+Z also matches Ctrl+Shift+Z.
        let (redo, undo, redo_y, save, space, left, right, f) = ctx.input_mut(|i| {
            (
                i.consume_key(Modifiers::COMMAND | Modifiers::SHIFT, Key::Z),
                i.consume_key(Modifiers::COMMAND, Key::Z),
                i.consume_key(Modifiers::COMMAND, Key::Y),
                i.consume_key(Modifiers::COMMAND, Key::S),
                i.consume_key(Modifiers::NONE, Key::Space),
                i.consume_key(Modifiers::NONE, Key::ArrowLeft),
                i.consume_key(Modifiers::NONE, Key::ArrowRight),
                i.consume_key(Modifiers::NONE, Key::F),
            )
        });
        if redo || redo_y {
            self.send(Command::Redo);
        } else if undo {
            self.send(Command::Undo);
        }
        if save {
            let p = PathBuf::from(&self.view.paths.save);
            self.save(&p);
        }
        if space {
            self.view.playing = !self.view.playing;
        }
        let wrap = self.view.looping;
        if left {
            self.send(Command::Step { by: -1, wrap });
        }
        if right {
            self.send(Command::Step { by: 1, wrap });
        }
        if f {
            let b = self.state.bbox();
            self.view.camera.frame_box(b.min, b.max);
        }
    }
}
