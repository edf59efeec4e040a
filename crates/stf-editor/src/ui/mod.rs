//! The panels, one module each: each draws from [`crate::EditorState`] and the window's
//! [`crate::app::View`], and sends [`crate::Command`]s for whatever it changes.

pub mod detection_ui;
pub mod features_ui;
pub mod gizmo_ui;
pub mod menu_ui;
pub mod modal_ui;
pub mod paste_ui;
pub mod timeline_ui;
pub mod viewport_ui;

use eframe::egui;
use glam::Vec3;

/// Three drag values for x, y and z.
pub(crate) fn vec3_edit(ui: &mut egui::Ui, v: &mut Vec3, speed: f64) {
    ui.horizontal(|ui| {
        ui.add(egui::DragValue::new(&mut v.x).speed(speed).prefix("x "));
        ui.add(egui::DragValue::new(&mut v.y).speed(speed).prefix("y "));
        ui.add(egui::DragValue::new(&mut v.z).speed(speed).prefix("z "));
    });
}

/// A path field with a "…" button that opens a native dialog.
pub(crate) fn path_field(ui: &mut egui::Ui, text: &mut String, hint: &str, width: f32) -> bool {
    ui.add(
        egui::TextEdit::singleline(text)
            .hint_text(hint)
            .desired_width(width),
    );
    ui.small_button("…")
        .on_hover_text("choose in a file dialog")
        .clicked()
}
