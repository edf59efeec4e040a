//! The timeline: playback, the frame slider, progress of background work, and a track
//! with the selected features' spans and one bar per paste (drag to move it in time, drag
//! its end to retime it: §6 temporal deformation).

use eframe::egui::{self, Color32, Pos2, Rect, Sense, Stroke};

use crate::{Command, EditorApp, PasteIndex};

impl EditorApp {
    pub(crate) fn timeline_ui(&mut self, ui: &mut egui::Ui) {
        let n = self.state.frame_count();
        ui.horizontal(|ui| {
            let view = &mut self.view;
            if ui
                .button(if view.playing { "Pause" } else { "Play" })
                .clicked()
            {
                view.playing = !view.playing;
            }
            let wrap = view.looping;
            if ui.button("<").on_hover_text("previous frame").clicked() {
                self.send(Command::Step { by: -1, wrap });
            }
            if ui.button(">").on_hover_text("next frame").clicked() {
                self.send(Command::Step { by: 1, wrap });
            }
            ui.checkbox(&mut self.view.looping, "loop");
            ui.add(
                egui::DragValue::new(&mut self.view.fps)
                    .range(1.0..=120.0)
                    .suffix(" fps"),
            );
            // The slider shows frame numbers, as the sequence's files name them.
            let first = self.state.project_frame(0);
            let mut f = self.state.project_frame(self.state.t());
            let last = first + n.saturating_sub(1) as i64;
            ui.add(egui::Slider::new(&mut f, first..=last).text("frame"));
            let t = self.state.frame_of_project_frame(f);
            if t != self.state.t() {
                self.send(Command::SetFrame(t));
            }
            let [load, _, copy, export] = self.state.job_views();
            for job in [load, copy].into_iter().flatten() {
                ui.add(
                    egui::ProgressBar::new(job.fraction)
                        .text(job.label.to_string())
                        .desired_width(200.0),
                );
            }
            if let Some(c) = self.state.cache_stats() {
                let mb = |b: usize| b as f64 / (1u64 << 20) as f64;
                let reading = if self.state.source_frame(self.state.t()).is_none() {
                    " · reading this frame"
                } else {
                    ""
                };
                ui.label(format!(
                    "cache {:.0}/{:.0} MB · {} frames{reading}",
                    mb(c.bytes),
                    mb(c.budget),
                    c.frames
                ))
                .on_hover_text("stf-editor --cache-mb N sets the budget");
            }
            if let Some(job) = export {
                ui.add(
                    egui::ProgressBar::new(job.fraction)
                        .text("exporting")
                        .desired_width(200.0),
                );
                if ui.button("Cancel export").clicked() {
                    self.send(Command::CancelExport);
                }
            }
        });
        self.track_ui(ui, n);
    }

    fn track_ui(&mut self, ui: &mut egui::Ui, n: usize) {
        let pastes = self.state.pastes().len();
        let height = 18.0 * (1 + pastes) as f32 + 8.0;
        let (rect, response) = ui.allocate_exact_size(
            egui::vec2(ui.available_width(), height),
            Sense::click_and_drag(),
        );
        let painter = ui.painter_at(rect);
        painter.rect_filled(rect, 2.0, Color32::from_gray(30));
        if n == 0 {
            return;
        }
        let x_of = |t: f32| rect.min.x + (t + 0.5) / n as f32 * rect.width();
        let t_of = |x: f32| ((x - rect.min.x) / rect.width() * n as f32 - 0.5).round() as i64;
        for t in (0..n).step_by(if n > 100 { 10 } else { 5 }) {
            painter.line_segment(
                [
                    Pos2::new(x_of(t as f32), rect.min.y),
                    Pos2::new(x_of(t as f32), rect.min.y + 4.0),
                ],
                Stroke::new(1.0, Color32::GRAY),
            );
        }
        // The frames the cache holds: a thin bar along the bottom of the frame row.
        for t in (0..n).filter(|&t| self.state.source_frame(t).is_some()) {
            let r = Rect::from_x_y_ranges(
                x_of(t as f32 - 0.5)..=x_of(t as f32 + 0.5),
                rect.min.y + 17.0..=rect.min.y + 19.0,
            );
            painter.rect_filled(r, 0.0, Color32::from_rgb(70, 110, 160));
        }
        if let Some(set) = self.state.features() {
            for f in set
                .features
                .iter()
                .filter(|f| self.state.selection.contains(&f.id))
            {
                let r = Rect::from_x_y_ranges(
                    x_of(f.start() as f32 - 0.5)..=x_of(f.end() as f32 + 0.5),
                    rect.min.y + 5.0..=rect.min.y + 17.0,
                );
                painter.rect_filled(r, 2.0, Color32::from_rgb(200, 170, 30));
            }
        }
        let mut change = None;
        for k in (0..pastes).map(PasteIndex) {
            let (Some((_, edit)), Some(clip)) = (self.state.paste(k), self.state.clip_of(k)) else {
                continue;
            };
            let edit = edit.clone();
            let Some(span) = edit.timing().target_frames(clip.len()) else {
                continue;
            };
            let y = rect.min.y + 22.0 + 18.0 * k.0 as f32;
            // Pastes name frames as the project does; the track counts from 0.
            let first = self.state.project_frame(0);
            let bar = Rect::from_x_y_ranges(
                x_of((*span.start() - first) as f32 - 0.5)
                    ..=x_of((*span.end() - first) as f32 + 0.5),
                y..=y + 14.0,
            );
            let on = self.state.selected_paste() == Some(k);
            painter.rect_filled(
                bar,
                3.0,
                if on {
                    Color32::from_rgb(90, 150, 230)
                } else {
                    Color32::from_rgb(60, 100, 160)
                },
            );
            let id = ui.scope_id().with(("paste bar", k.0));
            let body = ui.interact(
                bar.shrink2(egui::vec2(6.0, 0.0)),
                id,
                Sense::click_and_drag(),
            );
            let handle = ui.interact(
                Rect::from_x_y_ranges(bar.max.x - 6.0..=bar.max.x + 2.0, bar.y_range()),
                id.with("end"),
                Sense::drag(),
            );
            if body.clicked() || body.drag_started() {
                self.send(Command::SelectPaste(Some(k)));
            }
            let mut e = edit.clone();
            if body.dragged() {
                e.frame += (body.drag_delta().x / rect.width() * n as f32).round() as i64;
            }
            if handle.dragged() {
                if let Some(p) = handle.interact_pointer_pos() {
                    let end = (t_of(p.x) + first) as f32 + 0.5;
                    let scale =
                        ((end - e.frame as f32) / clip.len().max(1) as f32).clamp(0.05, 20.0);
                    e.time_scale = (scale * 20.0).round() / 20.0;
                }
            }
            if e != edit {
                change = Some(Command::EditPaste {
                    paste: k,
                    edit: Box::new(e),
                    label: "retime paste",
                });
            }
        }
        let x = x_of(self.state.t() as f32);
        painter.line_segment(
            [Pos2::new(x, rect.min.y), Pos2::new(x, rect.max.y)],
            Stroke::new(2.0, Color32::WHITE),
        );
        match change {
            Some(c) => self.send(c),
            None => {
                if response.clicked() || response.dragged() {
                    if let Some(p) = response.interact_pointer_pos() {
                        if p.y < rect.min.y + 20.0 || pastes == 0 {
                            self.send(Command::SetFrame(t_of(p.x).clamp(0, n as i64 - 1) as usize));
                        }
                    }
                }
            }
        }
    }
}
