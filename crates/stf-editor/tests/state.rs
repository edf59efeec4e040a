//! The editor's logic on the CPU, without a window or a wgpu adapter: the state is driven
//! by the same commands the panels send, and its export is compared byte for byte with
//! what `stf apply` writes for the saved project (one code path: the session's export).
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: failures may panic

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use stf_core::project::{Operation, Project};
use stf_core::session::{EditSession, FramesOutput};
use stf_editor::app::{demo_target, document_for};
use stf_editor::{Command, Document, EditorError, EditorState, PasteIndex};

mod common;
use common::{settle_state, tmp};

fn open(doc: Document, start: Option<i64>) -> EditorState {
    let mut s = EditorState::new(
        Document::on_target(demo_target(), PathBuf::from(".")),
        Arc::new(stf_core::CpuKernels),
        Arc::new(|| {}),
    );
    s.load(doc, start);
    settle(&mut s);
    s
}

/// Runs the frame loop until the background work is done.
fn settle(s: &mut EditorState) {
    settle_state(s, Duration::from_secs(600), |_| {});
}

/// Runs the frame loop (input still) until `done`, failing after two minutes.
fn wait_until(s: &mut EditorState, what: &str, done: impl Fn(&EditorState) -> bool) {
    let start = Instant::now();
    while !done(s) {
        assert!(start.elapsed() < Duration::from_secs(120), "{what}");
        s.update(false);
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// The edited frame `name` that an export wrote into `dir/exported`.
fn exported_frame(dir: &Path, name: &str) -> stf_core::TriMesh {
    let path = dir.join("exported").join(name);
    stf_core::io::read_mesh(&path, &Default::default())
        .unwrap()
        .0
}

/// Picks feature `id` alone and copies it, the clip made.
fn copy_feature(s: &mut EditorState, id: stf_core::FeatureId) {
    s.apply(Command::Pick {
        feature: id,
        add: false,
    })
    .unwrap();
    s.apply(Command::Copy).unwrap();
    settle(s);
}

/// What `stf apply` writes for the project saved at `saved`, file name → bytes.
fn apply(saved: &Path, dir: &Path) -> Vec<(String, Vec<u8>)> {
    let project = Project::read(saved).unwrap();
    let mut session = EditSession::open(project, saved.parent().unwrap()).unwrap();
    let format = session.project().format();
    session
        .write_frames(
            FramesOutput::new(dir, format),
            &[saved],
            &stf_core::Run::default(),
            &|_| {},
        )
        .unwrap();
    files(dir)
}

fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            (
                e.file_name().to_string_lossy().into_owned(),
                std::fs::read(e.path()).unwrap(),
            )
        })
        .collect();
    out.sort();
    out
}

/// Exports the state's frames and checks them against `stf apply` of the saved project.
fn export_equals_apply(s: &mut EditorState, dir: &Path, frames: usize) {
    let saved = dir.join("project.json");
    s.apply(Command::Save(saved.clone())).unwrap();
    assert!(!s.doc.is_dirty());
    let exported = dir.join("exported");
    s.apply(Command::ExportFrames(exported.clone())).unwrap();
    settle(s);
    assert!(
        s.status.starts_with(&format!("exported {frames} frames")),
        "{}",
        s.status
    );
    let got = files(&exported);
    let expected = apply(&saved, &dir.join("applied"));
    assert_eq!(got.len(), frames);
    assert_eq!(
        got.iter().map(|(n, _)| n).collect::<Vec<_>>(),
        expected.iter().map(|(n, _)| n).collect::<Vec<_>>()
    );
    for ((name, a), (_, b)) in got.iter().zip(&expected) {
        assert!(
            a == b,
            "{name}: the editor's export differs from stf apply's"
        );
    }
}

#[test]
fn demo_detect_pick_copy_paste_undo_export_equals_apply() {
    let dir = tmp("demo");
    let mut s = open(document_for(None).unwrap(), None);
    assert_eq!(s.frame_count(), 48);
    let set = s.features().cloned().unwrap();
    assert!(set.features.len() >= 3);
    assert!(s.features_are_current());

    // A higher γ selects fewer vertices of the current frame, detected in the background
    // while the parameters have not settled (no extraction of the whole sequence yet);
    // back to the old γ, the old region and features at once (they are cached).
    let before = s.region_len().unwrap();
    let mut d = s.doc.project.extract.detect.clone();
    d.gamma = 30.0;
    s.apply(Command::SetDetection(d.clone())).unwrap();
    let start = Instant::now();
    while !s.detection_is_current() {
        assert!(start.elapsed() < Duration::from_secs(60));
        std::thread::sleep(Duration::from_millis(2));
        s.update(true);
    }
    assert!(s.region_len().unwrap() < before);
    assert!(
        !s.features_are_current(),
        "the sequence waits for the parameters to settle"
    );
    s.apply(Command::Undo).unwrap();
    s.update(true);
    assert_eq!(s.region_len(), Some(before));
    assert!(s.features_are_current(), "the earlier features are kept");

    // Pick the falling ball, copy it, paste it moved, slowed and faded.
    let ball = common::falling_ball(&set);
    s.apply(Command::Pick {
        feature: ball.id,
        add: false,
    })
    .unwrap();
    assert_eq!(s.selection, vec![ball.id]);
    s.apply(Command::Copy).unwrap();
    settle(&mut s);
    let clip = s.clip(s.current_clip.as_ref().unwrap()).unwrap();
    s.apply(Command::PasteAt(Some(
        clip.anchor() + glam::Vec3::new(0.25, 0.2, 0.0),
    )))
    .unwrap();
    assert_eq!(s.selected_paste(), Some(PasteIndex(0)));
    let mut edit = s.paste(PasteIndex(0)).unwrap().1.clone();
    edit.frame = 3;
    edit.time_scale = 1.5;
    edit.fade_out = 4;
    s.apply(Command::EditPaste {
        paste: PasteIndex(0),
        edit: Box::new(edit),
        label: "edit paste",
    })
    .unwrap();
    settle(&mut s);
    assert!(s.has_edits());
    // At frame 5 the pasted ball is there: more vertices than the source frame.
    s.apply(Command::SetFrame(5)).unwrap();
    settle(&mut s);
    let shown = s.edited_frame().unwrap();
    assert!(shown.mesh.vertex_count() > s.source_frame(5).unwrap().mesh.vertex_count());

    // The gizmo's preview is made off the UI thread: not there on the first call, then
    // what the library computes; on another frame the last one stays until the new one.
    let k = PasteIndex(0);
    assert_eq!(s.paste_preview(k), None);
    assert!(s.preview_pending());
    settle(&mut s);
    // Where the library places `edit` on frame `t`.
    let placed = |s: &EditorState, edit: &stf_core::edit::ClipEdit, t: usize| {
        let mesh = &s.source_frame(t).unwrap().mesh;
        let p = stf_core::edit::paste_preview(mesh, &clip, edit, s.project_frame(t));
        p.unwrap().unwrap().0.at
    };
    let p5 = s.paste_preview(k).expect("the preview of frame 5");
    let edit = s.paste(k).unwrap().1.clone();
    assert_eq!((p5.t, p5.at), (5, placed(&s, &edit, 5)));
    s.apply(Command::SetFrame(6)).unwrap();
    settle(&mut s);
    assert_eq!(
        s.paste_preview(k).map(|p| p.t),
        Some(5),
        "the last one, until made"
    );
    settle(&mut s);
    assert_eq!(s.paste_preview(k).map(|p| p.t), Some(6));
    // Edited on the same frame (a gizmo drag), it is placed in the background too: the
    // last placement stays, marked as not current, until the new one is made.
    assert!(s.paste_preview_is_current(k));
    let before = s.paste_preview(k).unwrap();
    let mut moved = s.paste(k).unwrap().1.clone();
    moved.at = moved.at.map(|a| a + glam::Vec3::new(0.05, 0.0, 0.0));
    s.apply(Command::EditPaste {
        paste: k,
        edit: Box::new(moved.clone()),
        label: "move paste",
    })
    .unwrap();
    assert_eq!(s.paste_preview(k), Some(before), "the last one, while made");
    assert!(!s.paste_preview_is_current(k));
    assert!(s.preview_pending());
    settle(&mut s);
    let now = s.paste_preview(k).expect("placed");
    assert!(s.paste_preview_is_current(k));
    assert_eq!((now.t, now.at), (6, placed(&s, &moved, 6)));
    assert_ne!(
        placed(&s, &moved, 6),
        placed(&s, &edit, 6),
        "the move moved it"
    );
    s.apply(Command::Undo).unwrap();
    s.apply(Command::SetFrame(5)).unwrap();
    settle(&mut s);

    // Undo and redo the paste.
    s.apply(Command::Undo).unwrap();
    s.apply(Command::Undo).unwrap();
    assert!(s.doc.project.operations.is_empty());
    s.apply(Command::Redo).unwrap();
    s.apply(Command::Redo).unwrap();
    assert_eq!(s.doc.project.operations.len(), 1);
    settle(&mut s);
    export_equals_apply(&mut s, &dir, 48);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn commands_that_cannot_run_say_why_and_change_nothing() {
    let dir = tmp("refused");
    let mut s = open(document_for(None).unwrap(), None);
    let version = s.doc.version;
    assert!(matches!(
        s.apply(Command::Copy),
        Err(EditorError::NothingSelected)
    ));
    assert!(matches!(
        s.apply(Command::PasteAt(None)),
        Err(EditorError::NoClip)
    ));
    assert!(matches!(
        s.apply(Command::DeletePaste(PasteIndex(3))),
        Err(EditorError::NoPaste(3))
    ));
    let mut d = s.doc.project.extract.detect.clone();
    d.lambda = 3.0;
    assert!(matches!(
        s.apply(Command::SetDetection(d)),
        Err(EditorError::Refused { .. })
    ));
    assert!(
        s.status.contains("lambda") || s.status.contains("λ"),
        "{}",
        s.status
    );
    // An export into a folder that holds something is refused before anything is written.
    let busy = dir.join("busy");
    std::fs::create_dir_all(&busy).unwrap();
    std::fs::write(busy.join("notes.txt"), "mine").unwrap();
    assert!(matches!(
        s.apply(Command::ExportFrames(busy.clone())),
        Err(EditorError::Core(_))
    ));
    assert_eq!(files(&busy).len(), 1);
    assert_eq!(s.doc.version, version, "nothing changed the project");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The paper's Figure 9 as the README makes it in the editor, from the real `drop` scene,
/// on the CPU: the crown with its jet and droplets copied as one clip, exported, then
/// pasted twice into a still plane, turned, slowed and faded; the export is `stf apply`'s.
#[test]
fn figure9_on_real_data_exports_what_stf_apply_writes() {
    let Some((drop, dir)) = common::figure9_scene() else {
        return;
    };
    let mut s = open(document_for(Some(&drop)).unwrap(), Some(12));
    assert_eq!(s.t(), 12);
    s.apply(Command::Select(common::figure9_group().to_vec()))
        .unwrap();
    s.apply(Command::Copy).unwrap();
    settle(&mut s);
    let clip_file = dir.join("crown.stf");
    s.apply(Command::ExportClip(clip_file.clone())).unwrap();

    let plane = common::figure9_plane();
    s.load(Document::on_target(plane, PathBuf::from(".")), None);
    settle(&mut s);
    assert_eq!(s.frame_count(), 80);
    s.apply(Command::ImportClip(clip_file)).unwrap();
    for (k, (at, turn, frame)) in common::FIGURE9_PASTES.into_iter().enumerate() {
        s.apply(Command::SetFrame(frame)).unwrap();
        s.apply(Command::PasteAt(Some(glam::Vec3::from_array(at))))
            .unwrap();
        let mut e = s.paste(PasteIndex(k)).unwrap().1.clone();
        common::figure9_edit(&mut e, turn);
        s.apply(Command::EditPaste {
            paste: PasteIndex(k),
            edit: Box::new(e),
            label: "edit paste",
        })
        .unwrap();
    }
    assert!(s
        .doc
        .project
        .operations
        .iter()
        .all(|op| matches!(op, Operation::Paste { .. })));
    settle(&mut s);
    export_equals_apply(&mut s, &dir, 80);
    common::assert_figure9_raised(&exported_frame(&dir, "frame_0024.ply"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_sequence_numbered_from_1001_keeps_its_numbers_through_paste_and_export() {
    use stf_core::extract::FramesInMemory;
    use stf_core::io::output::{write_frames, FrameNaming};
    let dir = tmp("numbered");
    // The demo's frames as a farm names them: fluid.1001.ply ...
    let demo = demo_target().open(Path::new("")).unwrap();
    let frames = (0..demo.frame_count())
        .map(|t| demo.load(t).unwrap().0)
        .collect();
    let input = dir.join("fluid");
    std::fs::create_dir_all(&input).unwrap();
    let numbered = FramesInMemory {
        first_number: 1001,
        ..FramesInMemory::generated(frames)
    };
    let naming = FrameNaming {
        prefix: "fluid.".into(),
        ..FrameNaming::default()
    };
    let out = FramesOutput {
        naming: Some(naming),
        ..FramesOutput::new(&input, stf_core::io::MeshFormat::Ply)
    };
    write_frames(&numbered, &out, &|| {}).unwrap();

    let doc = Document::on_target(stf_core::project::SequenceSpec::files("fluid"), dir.clone());
    // The frame asked for first is a number too: 1005 is the fifth.
    let mut s = open(doc, Some(1005));
    assert_eq!(s.project_frame(0), 1001);
    assert_eq!(s.t(), 4);
    let set = s.features().cloned().unwrap();
    let ball = common::falling_ball(&set);
    copy_feature(&mut s, ball.id);
    // Pasted at the fourth frame: the project names it 1004.
    s.apply(Command::SetFrame(3)).unwrap();
    let clip = s.clip(s.current_clip.as_ref().unwrap()).unwrap();
    s.apply(Command::PasteAt(Some(
        clip.anchor() + glam::Vec3::new(0.25, 0.2, 0.0),
    )))
    .unwrap();
    assert_eq!(s.paste(PasteIndex(0)).unwrap().1.frame, 1004);
    settle(&mut s);
    let shown = s.edited_frame().unwrap();
    assert!(shown.mesh.vertex_count() > s.source_frame(3).unwrap().mesh.vertex_count());
    export_equals_apply(&mut s, &dir, 48);
    // Before the paste, the exported frames are the input's files.
    for n in 1001..=1003 {
        let name = format!("fluid.{n}.ply");
        assert_eq!(
            std::fs::read(dir.join("exported").join(&name)).unwrap(),
            std::fs::read(input.join(&name)).unwrap(),
            "{name}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_frame_that_cannot_be_read_is_said_once_and_other_news_stays() {
    let dir = tmp("unreadable");
    let seq = dir.join("seq");
    std::fs::create_dir_all(&seq).unwrap();
    let sphere = stf_core::synth::icosphere(0.5, 2);
    for t in 0..4 {
        let path = seq.join(format!("frame_{t:04}.ply"));
        stf_core::io::write_mesh(&path, &sphere, stf_core::io::MeshFormat::Ply).unwrap();
    }
    // Frame 2 cut short: its header promises more than the file holds.
    let bad = seq.join("frame_0002.ply");
    let bytes = std::fs::read(&bad).unwrap();
    std::fs::write(&bad, &bytes[..bytes.len() / 2]).unwrap();
    let doc = Document::on_target(stf_core::project::SequenceSpec::files("seq"), dir.clone());
    let mut s = open(doc, None);
    s.apply(Command::SetFrame(2)).unwrap();
    let start = Instant::now();
    while s.frame_failure(2).is_none() || !s.is_idle() {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "frame 2 never failed: {}",
            s.status
        );
        s.update(false);
        std::thread::sleep(Duration::from_millis(5));
    }
    // The update after the failure is known says it, naming the file.
    s.update(false);
    assert!(s.status.contains("frame_0002.ply"), "{}", s.status);
    // Other news while the playhead stays there is not overwritten by the same failure.
    s.status = "other news".into();
    let said = s.status.clone();
    for _ in 0..20 {
        s.update(false);
        std::thread::sleep(Duration::from_millis(5));
    }
    assert_eq!(s.status, said);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_paste_that_cannot_be_placed_is_said_once_and_not_retried() {
    let mut s = open(document_for(None).unwrap(), None);
    let set = s.features().cloned().unwrap();
    // An open feature of the pool's surface: its clip has a base stamp, placed on the
    // target's surface under the paste point.
    let pool = set
        .features
        .iter()
        .filter(|f| !f.frames[0].closed)
        .max_by(|a, b| a.frames[0].area.total_cmp(&b.frames[0].area))
        .unwrap();
    copy_feature(&mut s, pool.id);
    let clip = s.clip(s.current_clip.as_ref().unwrap()).unwrap();
    assert!(clip.base().is_some(), "the copied clip has a base stamp");
    // Twenty metres above the pool: no surface within four times the stamp's size.
    let far = clip.anchor() + glam::Vec3::new(0.0, 0.0, 20.0);
    s.apply(Command::PasteAt(Some(far))).unwrap();
    let k = PasteIndex(0);
    assert_eq!(s.paste_preview(k), None);
    assert!(s.preview_pending());
    settle(&mut s);
    // Said (by the placement and by the edited frame, which cannot be made either), and
    // kept for the paste's panel.
    assert!(s.status.contains("more than four times"), "{}", s.status);
    let why = s.paste_preview_failure(k).expect("the placement's failure");
    assert!(why.contains("more than four times"), "{why}");
    // Not tried again at every pass while the paste stays as it is.
    assert_eq!(s.paste_preview(k), None);
    assert!(!s.preview_pending());
    // Moved back over the pool, it is placed.
    let mut edit = s.paste(k).unwrap().1.clone();
    edit.at = Some(clip.anchor());
    s.apply(Command::EditPaste {
        paste: k,
        edit: Box::new(edit),
        label: "move paste",
    })
    .unwrap();
    assert_eq!(s.paste_preview(k), None);
    assert!(s.preview_pending());
    settle(&mut s);
    assert!(s.paste_preview(k).is_some());
    assert_eq!(s.paste_preview_failure(k), None);
}

#[test]
fn a_stopped_extraction_stays_stopped_until_started_or_the_parameters_change() {
    use stf_core::project::{Procedural, SequenceSpec};
    // Long enough that its extraction still runs when it is stopped.
    let plane = SequenceSpec::generated(Procedural::Plane {
        resolution: 64,
        size: 1.0,
        origin: glam::Vec3::ZERO,
        frames: 5000,
    });
    let mut s = EditorState::new(
        Document::on_target(demo_target(), PathBuf::from(".")),
        Arc::new(stf_core::CpuKernels),
        Arc::new(|| {}),
    );
    s.load(Document::on_target(plane, PathBuf::from(".")), None);
    let extracting = |s: &EditorState| s.job_views()[1].is_some();
    let wait_for_extraction = |s: &mut EditorState| wait_until(s, "no extraction", extracting);
    let stop = |s: &mut EditorState| {
        s.apply(Command::StopExtraction).unwrap();
        assert!(s.extraction_stopped());
        settle(s);
        assert!(!extracting(s));
    };

    wait_for_extraction(&mut s);
    stop(&mut s);
    assert!(s.features().is_none(), "stopped before its end");
    // Idle and still for longer than a change takes to settle: not started again.
    std::thread::sleep(Duration::from_millis(600));
    for _ in 0..10 {
        s.update(false);
    }
    assert!(!extracting(&s) && s.extraction_stopped());

    s.apply(Command::StartExtraction).unwrap();
    assert!(!s.extraction_stopped());
    wait_for_extraction(&mut s);
    stop(&mut s);

    // Other parameters are not stopped.
    let mut d = s.doc.project.extract.detect.clone();
    d.gamma += 1.0;
    s.apply(Command::SetDetection(d)).unwrap();
    s.update(false);
    assert!(!s.extraction_stopped());
    wait_for_extraction(&mut s);
    stop(&mut s);
}

/// A second sequence added as a source: its features are extracted in the background
/// (the same as the session extracts them for `stf apply`), picked, copied and pasted as
/// the target's are, and the export equals `stf apply` of the saved project, which names
/// the source and its features. Refused: a path that is no sequence, the same source
/// twice, an unknown source or feature.
#[test]
fn a_source_sequence_is_added_and_its_features_pasted_as_stf_apply_does() {
    use stf_core::project::{ClipRef, Procedural, SequenceSpec};
    use stf_core::session::SequenceId;
    let dir = tmp("source");
    let src = common::demo_frames_on_disk(&dir, 16);
    let target = SequenceSpec::generated(Procedural::Plane {
        resolution: 48,
        size: 2.0,
        origin: glam::Vec3::ZERO,
        frames: 16,
    });
    let mut s = open(Document::on_target(target, PathBuf::from(".")), None);

    let none = SequenceSpec::files(dir.join("no such folder"));
    assert!(s.apply(Command::AddSource(none)).is_err());
    assert!(s.doc.project.sources.is_empty() && !s.doc.is_dirty());
    s.apply(Command::AddSource(SequenceSpec::files(&src)))
        .unwrap();
    assert_eq!(s.source_names(), ["ball_drop"]);
    let again = s.apply(Command::AddSource(SequenceSpec::files(&src)));
    assert!(
        matches!(&again, Err(EditorError::SourceExists(n)) if n == "ball_drop"),
        "{again:?}"
    );
    // The same folder spelled otherwise.
    let spelled = SequenceSpec::files(src.join("..").join("ball drop"));
    assert!(matches!(
        s.apply(Command::AddSource(spelled)),
        Err(EditorError::SourceExists(_))
    ));
    assert_eq!(s.source_names().len(), 1);
    assert!(s.source_features("ball_drop").is_none());
    settle(&mut s);
    let set = s
        .source_features("ball_drop")
        .expect("the source's features");
    assert!(!s.source_extraction_failed("ball_drop"));
    let mut session = EditSession::open(s.doc.project.clone(), &s.doc.base).unwrap();
    let expected = session
        .features(
            &SequenceId::Source("ball_drop".into()),
            &stf_core::Run::default(),
        )
        .unwrap();
    assert!(*set == *expected, "the editor's extraction of the source");
    assert!(s.features().is_some(), "the target's features are kept");

    let ball = common::falling_ball(&set).id;
    let unknown = Command::CopyFromSource {
        source: "nope".into(),
        features: vec![ball],
    };
    assert!(matches!(s.apply(unknown), Err(EditorError::NoSource(_))));
    let missing = Command::CopyFromSource {
        source: "ball_drop".into(),
        features: vec![stf_core::FeatureId(100_000)],
    };
    assert!(s.apply(missing).is_err());
    assert!(s.current_clip.is_none());
    s.apply(Command::CopyFromSource {
        source: "ball_drop".into(),
        features: vec![ball, ball],
    })
    .unwrap();
    assert_eq!(
        s.current_clip,
        Some(ClipRef::Features {
            sequence: Some("ball_drop".into()),
            features: vec![ball],
            stamp: Default::default(),
        })
    );
    settle(&mut s);
    let clip = s.clip(s.current_clip.as_ref().unwrap()).expect("the clip");
    assert!(!clip.is_empty());
    s.apply(Command::SetFrame(2)).unwrap();
    s.apply(Command::PasteAt(Some(glam::Vec3::new(0.3, -0.2, 0.0))))
        .unwrap();
    settle(&mut s);
    assert!(s.has_edits());
    export_equals_apply(&mut s, &dir, 16);
    // The ball is in the edited frames: above the plane, at the paste's first frame.
    let m = exported_frame(&dir, "frame_0002.ply");
    let top = m.positions.iter().map(|p| p.z).fold(f32::MIN, f32::max);
    assert!(top > 0.3, "highest point {top}");

    // Undone, the paste goes, then the source.
    s.apply(Command::Undo).unwrap();
    assert!(s.doc.project.operations.is_empty());
    s.apply(Command::Undo).unwrap();
    assert!(s.doc.project.sources.is_empty());
    let _ = std::fs::remove_dir_all(&dir);
}

/// A source's extraction stops with the target's Stop (the editor then settles, nothing
/// restarts it until Extract), and gives way to the target's when the target's features
/// are wanted again (a brush stroke on the target, which leaves the source's key alone).
#[test]
fn a_source_extraction_stops_with_stop_and_gives_way_to_the_target() {
    use stf_core::detect::{PaintMode, PaintStroke};
    use stf_core::project::{Procedural, SequenceSpec};
    let plane = |frames| {
        SequenceSpec::generated(Procedural::Plane {
            resolution: 64,
            size: 1.0,
            origin: glam::Vec3::ZERO,
            frames,
        })
    };
    let mut s = open(Document::on_target(plane(4), PathBuf::from(".")), None);
    assert!(s.features_are_current());
    // Long enough to be running whenever it is looked at.
    s.apply(Command::AddSource(plane(5000))).unwrap();
    assert_eq!(s.source_names(), ["generated"]);
    let source_running = |s: &EditorState| s.extracting_source() == Some("generated");
    wait_until(&mut s, "the source's extraction", source_running);

    s.apply(Command::StopExtraction).unwrap();
    settle(&mut s);
    assert!(s.extraction_stopped() && s.sources_waiting());
    std::thread::sleep(Duration::from_millis(600));
    for _ in 0..10 {
        s.update(false);
    }
    assert!(s.job_views()[1].is_none(), "nothing restarted it");
    s.apply(Command::StartExtraction).unwrap();
    wait_until(&mut s, "the source's extraction again", source_running);

    // A stroke on the target: its extraction runs (and ends) while the source's waits.
    s.apply(Command::Paint(PaintStroke {
        frame: 0,
        center: glam::Vec3::ZERO,
        radius: 0.1,
        mode: PaintMode::Add,
    }))
    .unwrap();
    s.update(false);
    assert!(!s.features_are_current());
    wait_until(&mut s, "the target's features", |s| {
        s.features_are_current()
    });
    assert!(s.source_features("generated").is_none());
    wait_until(&mut s, "the source's extraction after", source_running);
    s.apply(Command::StopExtraction).unwrap();
    settle(&mut s);
}
