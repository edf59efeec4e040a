//! The features panel (§6 selection): the list of space-time features, copy, cut, clip
//! files and the clip library with thumbnails.

use std::path::{Path, PathBuf};

use eframe::egui;
use glam::Vec3;
use stf_core::clip::{FeatureClip, FrameRep};
use stf_core::mesh::Aabb;

use super::path_field;
use crate::app::{Dialog, Tool};
use crate::{Command, EditorApp};

impl EditorApp {
    pub(crate) fn features_ui(&mut self, ui: &mut egui::Ui) {
        ui.heading("Features");
        let Some(set) = self.state.features().cloned() else {
            ui.label("extracting…");
            return;
        };
        ui.horizontal(|ui| {
            ui.selectable_value(&mut self.view.tool, Tool::Select, "Pick");
            if ui.button("Copy").clicked() {
                self.send(Command::Copy);
            }
            if ui.button("Cut").clicked() {
                self.send(Command::Cut);
            }
            if ui.button("Clear").clicked() {
                self.send(Command::Select(Vec::new()));
            }
        });
        egui::ScrollArea::vertical()
            .id_salt("feature list")
            .max_height(220.0)
            .show(ui, |ui| {
                let add = ui.input(|i| i.modifiers.command || i.modifiers.shift);
                for f in &set.features {
                    let closed = f.frames.iter().filter(|ff| ff.closed).count();
                    let text = format!(
                        "#{} frames {}–{} ({} mesh, {} stamp)",
                        f.id,
                        f.start(),
                        f.end(),
                        closed,
                        f.frames.len() - closed
                    );
                    let on = self.state.selection.contains(&f.id);
                    if ui.selectable_label(on, text).clicked() {
                        self.send(Command::Pick { feature: f.id, add });
                    }
                }
            });
        ui.horizontal(|ui| {
            if path_field(ui, &mut self.view.paths.clip, "clip.stf", 150.0) {
                self.open_dialog(Dialog::ImportClip);
            }
            if ui.button("Export clip").clicked() {
                self.act_on(Dialog::ExportClip, PathBuf::from(&self.view.paths.clip));
            }
            if ui
                .small_button("as…")
                .on_hover_text("export the clip to a file chosen in a dialog")
                .clicked()
            {
                self.open_dialog(Dialog::ExportClip);
            }
            if ui.button("Import clip").clicked() {
                self.act_on(Dialog::ImportClip, PathBuf::from(&self.view.paths.clip));
            }
        });
        ui.collapsing("Clip library", |ui| {
            ui.horizontal(|ui| {
                if path_field(ui, &mut self.view.paths.library, "folder", 150.0) {
                    self.open_dialog(Dialog::Library);
                }
                if ui.button("Refresh").clicked() {
                    self.refresh_library();
                }
            });
            let mut import = None;
            for e in &self.view.library {
                ui.horizontal(|ui| {
                    if let Some(t) = &e.thumbnail {
                        ui.image(t);
                    }
                    let name = e
                        .path
                        .file_name()
                        .map(|n| n.to_string_lossy().to_string())
                        .unwrap_or_default();
                    if ui.button(format!("{name} ({} frames)", e.frames)).clicked() {
                        import = Some(e.path.clone());
                    }
                });
            }
            if let Some(p) = import {
                self.send(Command::ImportClip(p));
            }
        });
    }
}

impl EditorApp {
    /// Other sequences to copy features from: add one, pick among its features (extracted
    /// in the background with the project's parameters), copy them as the clip.
    pub(crate) fn sources_ui(&mut self, ui: &mut egui::Ui) {
        // Open from the start where the project has sources.
        let open = !self.state.doc.project.sources.is_empty();
        egui::CollapsingHeader::new("Sources")
            .default_open(open)
            .show(ui, |ui| {
                ui.horizontal(|ui| {
                    if path_field(ui, &mut self.view.paths.source, "sequence folder", 150.0) {
                        self.open_dialog(Dialog::AddSource);
                    }
                    if ui.button("Add source").clicked() {
                        self.act_on(Dialog::AddSource, PathBuf::from(&self.view.paths.source));
                    }
                });
                let mut copy = None;
                for name in self.state.source_names() {
                    ui.separator();
                    ui.label(egui::RichText::new(&name).strong());
                    let Some(set) = self.state.source_features(&name) else {
                        ui.label(if self.state.source_extraction_failed(&name) {
                            "not opened or not extracted (the status line says why)"
                        } else if self.state.extraction_stopped() {
                            "extraction stopped (Extract, in the detection panel)"
                        } else {
                            "extracting…"
                        });
                        continue;
                    };
                    let picks = self.view.source_picks.entry(name.clone()).or_default();
                    picks.retain(|id| set.position_of(*id).is_ok());
                    egui::ScrollArea::vertical()
                        .id_salt(("source features", &name))
                        .max_height(160.0)
                        .show(ui, |ui| {
                            for f in &set.features {
                                let text = format!("#{} frames {}–{}", f.id, f.start(), f.end());
                                let on = picks.contains(&f.id);
                                if ui.selectable_label(on, text).clicked() {
                                    if on {
                                        picks.retain(|&x| x != f.id);
                                    } else {
                                        picks.push(f.id);
                                    }
                                }
                            }
                        });
                    let button = egui::Button::new(format!("Copy from {name}"));
                    if ui.add_enabled(!picks.is_empty(), button).clicked() {
                        copy = Some((name.clone(), picks.clone()));
                    }
                }
                if let Some((source, features)) = copy {
                    self.send(Command::CopyFromSource { source, features });
                }
            });
    }
}

/// A small rendering of a clip's first non-empty frame: its meshes, and its stamps as
/// displaced height fields.
pub(crate) fn thumbnail(
    ctx: &egui::Context,
    path: &Path,
    clip: &FeatureClip,
) -> Option<egui::TextureHandle> {
    let frame = clip.frames.iter().find(|f| !f.parts.is_empty())?;
    let meshes: Vec<_> = frame
        .parts
        .iter()
        .map(|part| match &part.rep {
            FrameRep::Mesh(m) => m.clone(),
            FrameRep::Stamp(s) => s.surface_mesh(),
        })
        .collect();
    let bbox = meshes
        .iter()
        .fold(Aabb::EMPTY, |b, m| b.union(m.bounding_box()));
    let layers: Vec<stf_core::preview::Layer> = meshes
        .iter()
        .map(|m| stf_core::preview::Layer {
            mesh: m,
            colour: Vec3::new(0.55, 0.68, 0.85),
        })
        .collect();
    let view = stf_core::preview::View::framing(bbox, -50.0, 30.0);
    let img = stf_core::preview::render(&layers, &view, 96, 72);
    let color = egui::ColorImage::from_rgb([img.width, img.height], &img.rgb);
    Some(ctx.load_texture(
        path.display().to_string(),
        color,
        egui::TextureOptions::LINEAR,
    ))
}
