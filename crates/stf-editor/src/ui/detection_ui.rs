//! The detection panel (§4.1: β, λ, γ, threshold mode, morphology), the brush, and the
//! view options.

use eframe::egui;
use stf_core::detect::{MorphOp, PaintMode, ThresholdMode};

use crate::app::Tool;
use crate::scene::ColorMode;
use crate::{Command, EditorApp};

impl EditorApp {
    pub(crate) fn detection_ui(&mut self, ui: &mut egui::Ui) {
        ui.heading("Detection");
        let mut d = self.state.doc.project.extract.detect.clone();
        ui.add(egui::Slider::new(&mut d.beta, 0..=200).text("β steps"));
        ui.add(egui::Slider::new(&mut d.lambda, 0.0..=1.0).text("λ"));
        ui.add(
            egui::Slider::new(&mut d.gamma, 0.0..=100.0)
                .text("γ")
                .logarithmic(true),
        );
        ui.horizontal(|ui| {
            ui.radio_value(&mut d.mode, ThresholdMode::Signed, "signed");
            ui.radio_value(&mut d.mode, ThresholdMode::Magnitude, "|curv|");
        });
        ui.label("Morphology, in order:");
        let mut remove = None;
        for (k, op) in d.morphology.iter().enumerate() {
            ui.horizontal(|ui| {
                ui.label(format!("{}. {op}", k + 1));
                if ui.small_button("x").on_hover_text("remove").clicked() {
                    remove = Some(k);
                }
            });
        }
        if let Some(k) = remove {
            d.morphology.remove(k);
        }
        ui.horizontal(|ui| {
            let names = ["erode", "dilate", "open", "close"];
            let view = &mut self.view;
            egui::ComboBox::from_id_salt("morph kind")
                .selected_text(names[view.morph_kind.min(3)])
                .show_ui(ui, |ui| {
                    for (i, n) in names.iter().enumerate() {
                        ui.selectable_value(&mut view.morph_kind, i, *n);
                    }
                });
            ui.add(
                egui::DragValue::new(&mut view.morph_order)
                    .range(1..=20)
                    .prefix("k "),
            );
            if ui.button("Add").clicked() {
                let k = view.morph_order;
                d.morphology.push(match view.morph_kind {
                    0 => MorphOp::Erode(k),
                    1 => MorphOp::Dilate(k),
                    2 => MorphOp::Open(k),
                    _ => MorphOp::Close(k),
                });
            }
        });
        if d != self.state.doc.project.extract.detect {
            // At once, not at the end of the frame: the slider's next frame shows it.
            let _ = self.state.apply(Command::SetDetection(d));
            self.state.update(true);
        }
        ui.label(format!(
            "current frame: {:.1} ms",
            self.state.last_detect_ms()
        ));
        let [_, extract, ..] = self.state.job_views();
        let extracting = extract.map(|j| j.fraction);
        let features = self.state.features().map(|f| f.features.len());
        let stopped = self.state.extraction_stopped()
            && (!self.state.features_are_current() || self.state.sources_waiting());
        let what = match self.state.extracting_source() {
            Some(name) => format!("extracting source {name}"),
            None => "extracting the sequence".into(),
        };
        match (extracting, features) {
            (Some(fraction), _) => {
                ui.horizontal(|ui| {
                    ui.add(
                        egui::ProgressBar::new(fraction)
                            .text(what)
                            .desired_width(160.0),
                    );
                    if ui.button("Stop").clicked() {
                        self.send(Command::StopExtraction);
                    }
                });
            }
            (None, n) if stopped => {
                ui.horizontal(|ui| {
                    match n {
                        Some(n) => ui.label(format!(
                            "extraction stopped ({n} features of earlier parameters)"
                        )),
                        None => ui.label("extraction stopped"),
                    };
                    if ui.button("Extract").clicked() {
                        self.send(Command::StartExtraction);
                    }
                });
            }
            (None, Some(n)) => {
                ui.label(format!("{n} features"));
            }
            (None, None) => {}
        }
        ui.separator();
        ui.heading("Paint");
        ui.horizontal(|ui| {
            ui.selectable_value(&mut self.view.tool, Tool::Paint, "Brush");
            ui.radio_value(&mut self.view.brush_mode, PaintMode::Add, "add");
            ui.radio_value(&mut self.view.brush_mode, PaintMode::Remove, "remove");
        });
        let bbox = self.state.bbox();
        let diag = if bbox.min.is_finite() {
            bbox.diagonal().max(1e-3)
        } else {
            1.0
        };
        ui.add(
            egui::Slider::new(&mut self.view.brush_radius, 0.001 * diag..=0.2 * diag)
                .text("radius"),
        );
        ui.label(format!("{} strokes", self.state.doc.project.paint.len()));
        if ui.button("Reset detection").clicked() {
            self.send(Command::ResetDetection);
        }
        ui.separator();
        ui.heading("View");
        ui.horizontal(|ui| {
            let mode = &mut self.view.color_mode;
            ui.radio_value(mode, ColorMode::Curvature, "curvature");
            ui.radio_value(mode, ColorMode::Region, "region");
            ui.radio_value(mode, ColorMode::Features, "features");
        });
        ui.checkbox(&mut self.view.show_edits, "show the edited result");
        if ui.button("Frame all (F)").clicked() {
            self.view.camera.frame_box(bbox.min, bbox.max);
        }
    }
}
