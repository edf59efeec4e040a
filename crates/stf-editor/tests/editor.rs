//! The editor driven headless through egui_kittest on wgpu (lavapipe without a GPU): the
//! demo opens, the γ slider changes the region, a click in the view picks a feature, copy
//! and paste, undo and redo, save and reload, export against `stf apply`'s path, the
//! unsaved-work prompt, autosave and recovery, and snapshot images.
//!
//! Skipped without a wgpu adapter unless `STF_REQUIRE_GPU=1`.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: failures may panic

use std::path::Path;
use std::time::{Duration, Instant};

use eframe::egui::{self, accesskit::Role, Key, Modifiers};
use egui_kittest::kittest::Queryable;
use egui_kittest::{Harness, SnapshotOptions};
use stf_core::extract::FrameSource;
use stf_core::project::{PreparedProject, Project};
use stf_editor::{Command, EditorApp, Options};

mod common;
use common::tmp;

fn harness(options: Options) -> Option<Harness<'static, EditorApp>> {
    stf_gpu::test_context("stf-editor kittest")?;
    Some(common::build_harness(options))
}

/// Clicks the widget labelled `label` and lets the frame after it run.
fn click(h: &mut Harness<'static, EditorApp>, label: &str) {
    h.get_by_label(label).click();
    h.run_steps(2);
}

/// Copies the selection, then pastes it in place, each run to the end.
fn copy_and_paste_in_place(h: &mut Harness<'static, EditorApp>) {
    click(h, "Copy");
    settle(h);
    click(h, "Paste in place");
    settle(h);
}

/// Steps until the background work is done.
fn settle(h: &mut Harness<'static, EditorApp>) {
    let start = Instant::now();
    while !h.state().is_idle() {
        assert!(
            start.elapsed() < Duration::from_secs(300),
            "the editor did not settle"
        );
        std::thread::sleep(Duration::from_millis(10));
        h.step();
    }
    h.run_steps(2);
}

fn click_at(h: &mut Harness<'static, EditorApp>, p: egui::Pos2, modifiers: Modifiers) {
    h.hover_at(p);
    h.step();
    for pressed in [true, false] {
        h.event(egui::Event::PointerButton {
            pos: p,
            button: egui::PointerButton::Primary,
            pressed,
            modifiers,
        });
        h.step();
    }
}

/// The frames `stf apply` writes for a saved project: the same library path it takes.
fn apply(project: &Path) -> Vec<Vec<u8>> {
    let p = Project::read(project).unwrap();
    let base = project.parent().unwrap().to_path_buf();
    let prepared = PreparedProject::prepare(p, &base, &stf_core::Run::default(), &|_| {}).unwrap();
    let format = prepared.project.format();
    (0..prepared.frame_count())
        .map(|t| format.encode(&prepared.load(t).unwrap().0).unwrap())
        .collect()
}

/// Exports the editor's frames to `out` off the UI thread and checks them, byte for byte,
/// against what `stf apply` makes of the project saved at `saved`.
fn export_equals_apply(
    h: &mut Harness<'static, EditorApp>,
    saved: &Path,
    out: &Path,
    frames: usize,
) {
    h.state_mut()
        .state
        .apply(Command::ExportFrames(out.to_path_buf()))
        .unwrap();
    settle(h);
    let status = h.state().state.status.clone();
    assert!(
        status.starts_with(&format!("exported {frames} frames")),
        "{status}"
    );
    let expected = apply(saved);
    assert_eq!(expected.len(), frames);
    for (t, bytes) in expected.iter().enumerate() {
        let got = std::fs::read(out.join(format!("frame_{t:04}.ply"))).unwrap();
        assert!(got == *bytes, "frame {t} differs from stf apply's");
    }
}

#[test]
fn demo_pick_copy_paste_undo_save_export() {
    let dir = tmp("main");
    let Some(mut h) = harness(Options {
        recovery: Some(dir.join("recovery.json")),
        ..Default::default()
    }) else {
        return;
    };
    settle(&mut h);
    assert_eq!(h.state().state.frame_count(), 48);
    let features = h.state().state.features().cloned().unwrap();
    assert!(features.features.len() >= 3);

    // The γ slider: a higher threshold selects fewer vertices on this frame, detected in
    // the background before the whole sequence is extracted again.
    let before = h.state().state.region_len().unwrap();
    h.get_by_role_and_label(Role::Slider, "γ")
        .set_value_accesskit(30.0);
    h.run_steps(2);
    assert_eq!(h.state().state.doc.project.extract.detect.gamma, 30.0);
    let start = std::time::Instant::now();
    while !h.state().state.detection_is_current() {
        assert!(start.elapsed().as_secs() < 60, "the detection never came");
        std::thread::sleep(std::time::Duration::from_millis(5));
        h.step();
    }
    assert!(!h.state().state.features_are_current());
    let after = h.state().state.region_len().unwrap();
    assert!(after < before, "region {before} -> {after}");
    settle(&mut h);
    h.get_by_role_and_label(Role::Slider, "γ")
        .set_value_accesskit(12.0);
    h.run_steps(2);
    settle(&mut h);
    assert_eq!(h.state().state.region_len(), Some(before));

    // Pick the falling ball by clicking its centre in the view at frame 0.
    let features = h.state().state.features().cloned().unwrap();
    let ball = common::falling_ball(&features);
    let c = ball.frames[0].centroid.as_vec3();
    let rect = h.state().view.viewport_rect;
    let p = h.state().view.camera.project(rect, c).unwrap();
    assert!(rect.contains(p));
    click_at(&mut h, p, Modifiers::NONE);
    assert_eq!(
        h.state().state.selection,
        vec![ball.id],
        "{}",
        h.state().state.status
    );

    // Copy it and paste it in place; the preview shows the pasted ball.
    copy_and_paste_in_place(&mut h);
    assert_eq!(h.state().state.doc.project.operations.len(), 1);
    assert!(h.state().state.doc.is_dirty());
    h.snapshot_options(
        "demo_pasted",
        &SnapshotOptions::new()
            .threshold(2.0)
            .max_failed_pixels(4000),
    );

    // Undo and redo, from the keyboard.
    h.key_press_modifiers(Modifiers::COMMAND, Key::Z);
    h.run_steps(2);
    assert!(h.state().state.doc.project.operations.is_empty());
    h.key_press_modifiers(Modifiers::COMMAND | Modifiers::SHIFT, Key::Z);
    h.run_steps(2);
    assert_eq!(h.state().state.doc.project.operations.len(), 1);

    // Move it in space and time, then save and reload.
    h.state_mut()
        .state
        .doc
        .edit("edit paste", |p| {
            if let Some(stf_core::project::Operation::Paste { edit, .. }) = p.operations.get_mut(0)
            {
                edit.at = Some(glam::Vec3::new(0.2, -0.1, 0.4));
                edit.frame = 3;
                edit.time_scale = 1.5;
                edit.fade_out = 4;
            }
        })
        .unwrap();
    h.run_steps(2);
    let saved = dir.join("project.json");
    h.state_mut().save(&saved);
    assert!(!h.state().state.doc.is_dirty());
    let reread = Project::read(&saved).unwrap();
    assert_eq!(reread, h.state().state.doc.project);

    // Export off the UI thread, then compare with what `stf apply` makes of the saved
    // project: the same bytes, frame by frame.
    let out = dir.join("exported");
    export_equals_apply(&mut h, &saved, &out, 48);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn unsaved_work_is_asked_about_autosaved_and_recovered() {
    let dir = tmp("recover");
    let recovery = dir.join("recovery.json");
    let Some(mut h) = harness(Options {
        recovery: Some(recovery.clone()),
        ..Default::default()
    }) else {
        return;
    };
    settle(&mut h);
    h.state_mut().autosave_every = Duration::ZERO;
    h.get_by_role_and_label(Role::Slider, "β steps")
        .set_value_accesskit(25.0);
    h.run_steps(3);
    assert!(h.state().state.doc.is_dirty());
    assert!(recovery.is_file(), "autosave wrote the recovery file");

    // Starting over on the demo asks first.
    click(&mut h, "File");
    click(&mut h, "New on the demo");
    assert_eq!(h.state().modal_title(), Some("Unsaved changes"));
    click(&mut h, "Cancel");
    assert_eq!(
        h.state().state.doc.project.extract.detect.beta,
        25,
        "nothing was dropped"
    );
    drop(h);

    // The next start offers the recovery file.
    let mut h = harness(Options {
        recovery: Some(recovery.clone()),
        ..Default::default()
    })
    .unwrap();
    h.run_steps(2);
    assert_eq!(h.state().modal_title(), Some("Recover unsaved work?"));
    click(&mut h, "Recover");
    settle(&mut h);
    assert_eq!(h.state().state.doc.project.extract.detect.beta, 25);
    assert!(h.state().state.doc.is_dirty(), "recovered work is unsaved");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The paper's Figure 9 made in the editor from the real `drop` scene, as the README
/// describes it, then checked against `stf apply` of the saved project.
#[test]
fn figure9_on_real_data_matches_stf_apply() {
    let Some((drop, dir)) = common::figure9_scene() else {
        return;
    };
    let Some(mut h) = harness(Options {
        input: Some(drop),
        frame: Some(12),
        ..Default::default()
    }) else {
        return;
    };
    settle(&mut h);
    // The crown, the jet and seven droplets: the first clicked in the feature list, the
    // group set as Ctrl-clicks would (kittest does not carry held modifiers into
    // `InputState::modifiers`).
    let group = common::figure9_group();
    h.get_by_label_contains("#1 frames").click();
    h.run_steps(2);
    assert_eq!(h.state().state.selection, vec![stf_core::FeatureId(1)]);
    h.state_mut().state.selection = group.to_vec();
    let mut chosen = h.state().state.selection.clone();
    chosen.sort_unstable();
    assert_eq!(chosen, group);
    click(&mut h, "Copy");
    settle(&mut h);
    let clip = dir.join("crown.stf");
    let _ = h.state_mut().state.apply(Command::ExportClip(clip.clone()));
    assert!(clip.is_file(), "{}", h.state().state.status);

    h.state_mut().new_target(common::figure9_plane());
    settle(&mut h);
    assert_eq!(h.state().state.frame_count(), 80);
    h.state_mut()
        .state
        .apply(Command::ImportClip(clip.clone()))
        .unwrap();
    for (at, rot, frame) in common::FIGURE9_PASTES {
        h.state_mut().state.apply(Command::SetFrame(frame)).unwrap();
        h.state_mut()
            .state
            .apply(Command::PasteAt(Some(glam::Vec3::from_array(at))))
            .unwrap();
        let k = h.state().state.doc.project.operations.len() - 1;
        h.state_mut()
            .state
            .doc
            .edit("edit paste", |p| {
                if let Some(stf_core::project::Operation::Paste { edit, .. }) =
                    p.operations.get_mut(k)
                {
                    common::figure9_edit(edit, rot);
                }
            })
            .unwrap();
        h.run_steps(2);
    }
    settle(&mut h);
    h.state_mut().state.apply(Command::SetFrame(24)).unwrap();
    h.run_steps(3);
    let saved = dir.join("figure9.json");
    h.state_mut().save(&saved);
    let out = dir.join("frames");
    export_equals_apply(&mut h, &saved, &out, 80);
    let (m, _) = stf_core::io::Sequence::open(&out)
        .unwrap()
        .load(24, &Default::default())
        .unwrap();
    common::assert_figure9_raised(&m);
    let _ = std::fs::remove_dir_all(&dir);
}

fn drag(h: &mut Harness<'static, EditorApp>, from: egui::Pos2, to: egui::Pos2) {
    h.hover_at(from);
    h.step();
    h.drag_at(from);
    h.step();
    for k in 1..=4 {
        h.hover_at(from + (to - from) * (k as f32 / 4.0));
        h.step();
    }
    h.drop_at(to);
    placed(h);
}

/// Steps until the selected paste's placement (made in the background) is the one for the
/// paste as it is now, then until the editor is idle.
fn placed(h: &mut Harness<'static, EditorApp>) {
    let start = Instant::now();
    while !h
        .state()
        .state
        .selected_paste()
        .is_none_or(|k| h.state().state.paste_preview_is_current(k))
    {
        assert!(start.elapsed() < Duration::from_secs(300), "not placed");
        std::thread::sleep(Duration::from_millis(5));
        h.step();
    }
    settle(h);
}

#[test]
fn the_gizmo_moves_turns_and_scales_a_paste() {
    let Some(mut h) = harness(Options::default()) else {
        return;
    };
    settle(&mut h);
    h.get_by_label_contains("#1 frames").click();
    h.run_steps(2);
    copy_and_paste_in_place(&mut h);
    let edit = |h: &Harness<'static, EditorApp>| match &h.state().state.doc.project.operations[0] {
        stf_core::project::Operation::Paste { edit, .. } => (**edit).clone(),
        _ => unreachable!("a paste"),
    };
    let [o, x, ..] = h.state_mut().gizmo_handles().expect("a selected paste");
    let anchor = edit(&h).at;
    assert!(anchor.is_none(), "pasted in place");

    // Drag the x arrow's tip further out by half its length, in four steps whose
    // placements are made in the background: the paste moves along +x by half the
    // arrow's length, every step counted.
    let k = h.state().state.selected_paste().unwrap();
    let from = h.state_mut().state.paste_preview(k).expect("placed").at;
    let len = 0.12 * h.state().state.bbox().diagonal();
    drag(&mut h, x, x + (x - o) * 0.5);
    let at = edit(&h).at.expect("moved");
    let moved = at - from;
    assert!(
        (moved.x - 0.5 * len).abs() < 0.1 * len && moved.y.abs() < 0.05 * len,
        "moved by {moved}, the arrow is {len} long"
    );
    let [o2, ..] = h.state_mut().gizmo_handles().unwrap();
    assert!(o2.distance(o) > 5.0, "the gizmo followed the paste");
    assert!(at.x.is_finite());

    // With a trajectory offset along y, the placement (where the gizmo shows) is offset,
    // but a move along x moves the edit's own point along x only: the offset is not
    // taken into the edit at each step.
    let mut e = edit(&h);
    e.trajectory = vec![stf_core::edit::clip_edit::TrajectoryPoint {
        frame: 0,
        offset: glam::Vec3::new(0.0, 0.3 * len, 0.0),
    }];
    h.state_mut()
        .state
        .apply(Command::EditPaste {
            paste: k,
            edit: Box::new(e),
            label: "trajectory",
        })
        .unwrap();
    placed(&mut h);
    let [o, x, ..] = h.state_mut().gizmo_handles().unwrap();
    drag(&mut h, x, x + (x - o) * 0.5);
    let moved = edit(&h).at.expect("moved") - at;
    assert!(
        (moved.x - 0.5 * len).abs() < 0.1 * len && moved.y.abs() < 1e-4 * len,
        "moved by {moved} with the offset, the arrow is {len} long"
    );
    h.key_press_modifiers(Modifiers::COMMAND, Key::Z);
    h.key_press_modifiers(Modifiers::COMMAND, Key::Z);
    h.run_steps(2);
    placed(&mut h);
    assert_eq!(edit(&h).at, Some(at), "both undone");

    // Drag the ring a quarter turn: rotate_deg.z changes; the scale square: scale grows.
    let [o, _, _, _, ring2, square2] = h.state_mut().gizmo_handles().unwrap();
    let r = ring2 - o;
    let quarter = o + egui::vec2(-r.y, r.x);
    drag(&mut h, ring2, o + (r + (quarter - o)) * 0.7);
    let turned = edit(&h).rotate_deg.z;
    assert!(turned.abs() > 10.0, "turned by {turned}°");
    drag(&mut h, square2, square2 + (square2 - o) * 0.8);
    let s = edit(&h).scale;
    assert!(
        s.x > 1.2 && (s.x - s.y).abs() < 1e-5 && (s.x - s.z).abs() < 1e-5,
        "scale {s}"
    );
    // All of it is one undo step per handle.
    h.key_press_modifiers(Modifiers::COMMAND, Key::Z);
    h.run_steps(2);
    assert_eq!(edit(&h).scale, glam::Vec3::ONE);

    // The rings about x and y turn about those axes only; an axis square scales along
    // its axis only.
    use stf_editor::ui::gizmo_ui::{Axis, Handle};
    for (axis, k) in [(Axis::X, 0), (Axis::Y, 1)] {
        let before = edit(&h).rotate_deg;
        let o = h.state_mut().gizmo_handles().unwrap()[0];
        let p = h.state_mut().gizmo_handle(Handle::Turn(axis)).unwrap();
        let r = p - o;
        drag(&mut h, p, o + (r + egui::vec2(-r.y, r.x)) * 0.7);
        let after = edit(&h).rotate_deg;
        let d = after - before;
        assert!(d[k].abs() > 5.0, "turn about {axis:?}: {d}");
        assert!(
            (0..3).filter(|&j| j != k).all(|j| d[j] == 0.0),
            "turn about {axis:?}: {d}"
        );
    }
    let o = h.state_mut().gizmo_handles().unwrap()[0];
    let q = h.state_mut().gizmo_handle(Handle::Scale(Axis::Y)).unwrap();
    drag(&mut h, q, q + (q - o) * 0.5);
    let s = edit(&h).scale;
    assert!(s.y > 1.1 && s.x == 1.0 && s.z == 1.0, "scale along y: {s}");
}

/// The Sources panel: a folder typed in and added, its features listed once extracted,
/// one picked and copied as the clip.
#[test]
fn a_source_is_added_and_a_feature_of_it_copied_from_the_sources_panel() {
    let dir = tmp("sources panel");
    let src = common::demo_frames_on_disk(&dir, 16);
    let Some(mut h) = harness(Options::default()) else {
        return;
    };
    settle(&mut h);
    click(&mut h, "Sources");
    h.state_mut().view.paths.source = src.display().to_string();
    click(&mut h, "Add source");
    assert_eq!(h.state().state.source_names(), ["ball_drop"]);
    assert!(
        h.query_by_label("Copy from ball_drop").is_none(),
        "still extracting"
    );
    settle(&mut h);
    let set = h.state().state.source_features("ball_drop").unwrap();
    let ball = common::falling_ball(&set);
    let label = format!("#{} frames {}–{}", ball.id, ball.start(), ball.end());
    click(&mut h, &label);
    click(&mut h, "Copy from ball_drop");
    assert_eq!(
        h.state().state.current_clip,
        Some(stf_core::project::ClipRef::Features {
            sequence: Some("ball_drop".into()),
            features: vec![ball.id],
            stamp: Default::default(),
        }),
        "{}",
        h.state().state.status
    );
    let _ = std::fs::remove_dir_all(&dir);
}
