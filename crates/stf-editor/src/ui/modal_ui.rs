//! Dialogs: unsaved changes (save, discard, cancel), recovering autosaved work, errors.

use eframe::egui;

use crate::app::{Document, Modal};
use crate::EditorApp;

impl EditorApp {
    pub(crate) fn modal_ui(&mut self, ctx: &egui::Context) {
        let Some(modal) = self.modal.take() else {
            return;
        };
        let mut keep = true;
        let mut then = None;
        match &modal {
            Modal::Discard(action) => {
                egui::Modal::new(egui::Id::unique("discard")).show(ctx, |ui| {
                    ui.heading("Unsaved changes");
                    ui.label("The project has changes that are not saved.");
                    ui.horizontal(|ui| {
                        if ui.button("Save").clicked() {
                            let p = std::path::PathBuf::from(&self.view.paths.save);
                            self.save(&p);
                            if !self.state.doc.is_dirty() {
                                then = Some(action.clone());
                            }
                            keep = false;
                        }
                        if ui.button("Discard").clicked() {
                            then = Some(action.clone());
                            keep = false;
                        }
                        if ui.button("Cancel").clicked() {
                            keep = false;
                        }
                    });
                });
            }
            Modal::Recover(path) => {
                egui::Modal::new(egui::Id::unique("recover")).show(ctx, |ui| {
                    ui.heading("Recover unsaved work?");
                    ui.label(format!(
                        "An autosaved project was left at {}.",
                        path.display()
                    ));
                    ui.horizontal(|ui| {
                        if ui.button("Recover").clicked() {
                            match Document::recovered(path) {
                                Ok(d) => self.start(d),
                                Err(e) => self.state.status = format!("recover: {e}"),
                            }
                            keep = false;
                        }
                        if ui.button("Discard").clicked() {
                            let _ = std::fs::remove_file(path);
                            keep = false;
                        }
                    });
                });
            }
            Modal::Error(e) => {
                egui::Modal::new(egui::Id::unique("error")).show(ctx, |ui| {
                    ui.heading("Error");
                    ui.label(e);
                    if ui.button("OK").clicked() {
                        keep = false;
                    }
                });
            }
        }
        if keep && self.modal.is_none() {
            self.modal = Some(modal);
        }
        if let Some(t) = then {
            self.run_then(t);
        }
    }
}
