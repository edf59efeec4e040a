//! Shared by the editor's tests and its benchmark: scratch folders, the real `drop` scene,
//! the headless window, and the paper's Figure 9 edit.
// Each test binary uses a part of this.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;

use eframe::egui;
use egui_kittest::Harness;
use stf_core::edit::clip_edit::{ClipEdit, TrajectoryPoint};
use stf_core::project::{Procedural, SequenceSpec};
use stf_editor::{EditorApp, EditorState, Options};

#[path = "../../../stf-core/tests/support/scratch.rs"]
mod scratch;
/// An empty scratch folder for one test, named after the test binary and `tag`.
pub use scratch::scratch_dir as tmp;

/// The real `drop` scene under `STF_DATA` or `../shared/data`; `None` (skip) where it is
/// absent, but a `STF_DATA` without it is a failure.
pub fn drop_scene() -> Option<PathBuf> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let data = match std::env::var_os("STF_DATA") {
        Some(p) => root.join(p),
        None => root.join("../shared/data"),
    };
    if !data.join("drop").is_dir() {
        assert!(
            std::env::var_os("STF_DATA").is_none(),
            "STF_DATA has no drop scene"
        );
        eprintln!("skipping: no real data");
        return None;
    }
    Some(data.join("drop"))
}

/// The demo's ball falling into its pool, `frames` frames written as PLY files into
/// `dir/ball drop` (a name with a space), for a source sequence on disk.
pub fn demo_frames_on_disk(dir: &std::path::Path, frames: usize) -> PathBuf {
    let src = dir.join("ball drop");
    std::fs::create_dir_all(&src).unwrap();
    let demo = SequenceSpec::generated(Procedural::Drop {
        frames,
        cell: stf_core::synth::DemoDrop::default().cell,
    })
    .open(std::path::Path::new("."))
    .unwrap();
    for t in 0..demo.frame_count() {
        let m = demo.load(t).unwrap().0;
        let path = src.join(format!("frame_{t:04}.ply"));
        stf_core::io::write_mesh(&path, &m, stf_core::io::MeshFormat::Ply).unwrap();
    }
    src
}

/// Figure 9's input, the real `drop` scene, and a scratch folder for it; `None`: skip.
pub fn figure9_scene() -> Option<(PathBuf, PathBuf)> {
    Some((drop_scene()?, tmp("figure9")))
}

/// The editor's window headless on wgpu, computing on the CPU backend.
pub fn build_harness(options: Options) -> Harness<'static, EditorApp> {
    Harness::builder()
        .with_size(egui::vec2(1280.0, 800.0))
        .with_accessibility_check(false)
        .wgpu()
        .build_eframe(|cc| {
            EditorApp::new(
                cc,
                Options {
                    backend: stf_gpu::Backend::Cpu,
                    // A fixed budget: the timeline shows it, and snapshots must not
                    // depend on the machine's memory.
                    cache_bytes: options.cache_bytes.or(Some(512 << 20)),
                    ..options
                },
            )
        })
}

/// The demo's falling ball: the highest of the features that start at frame 0.
pub fn falling_ball(set: &stf_core::FeatureSet) -> &stf_core::SpaceTimeFeature {
    set.features
        .iter()
        .filter(|f| f.start() == 0)
        .max_by(|a, b| a.frames[0].centroid.z.total_cmp(&b.frames[0].centroid.z))
        .unwrap()
}

/// Figure 9's group from frame 12 of `drop`: the crown, the jet and seven droplets.
pub fn figure9_group() -> [stf_core::FeatureId; 10] {
    [1usize, 3, 11, 13, 16, 19, 20, 21, 24, 29].map(stf_core::FeatureId)
}

/// Figure 9's pastes: where (at which frame) and turned by how much about z.
pub const FIGURE9_PASTES: [([f32; 3], f32, usize); 2] =
    [([0.6, 1.0, 0.15], 0.0, 0), ([1.4, 1.0, 0.15], 90.0, 10)];

/// Figure 9's target: a static 2 m plane of 176² vertices at z = 0.15 for 80 frames.
pub fn figure9_plane() -> SequenceSpec {
    SequenceSpec::generated(Procedural::Plane {
        resolution: 176,
        size: 2.0,
        origin: glam::Vec3::new(0.0, 0.0, 0.15),
        frames: 80,
    })
}

/// Figure 9's edit of each paste: turned by `turn` degrees about z, slowed, faded, and
/// raised along a trajectory from frame 24 to 34.
pub fn figure9_edit(edit: &mut ClipEdit, turn: f32) {
    edit.rotate_deg = glam::Vec3::new(0.0, 0.0, turn);
    edit.time_scale = 2.0;
    edit.fade_out = 12;
    edit.trajectory = vec![
        TrajectoryPoint {
            frame: 24,
            offset: glam::Vec3::ZERO,
        },
        TrajectoryPoint {
            frame: 34,
            offset: glam::Vec3::new(0.0, 0.0, 0.15),
        },
    ];
}

/// Figure 9's result at frame 24: the pastes raised the plane around both points.
pub fn assert_figure9_raised(m: &stf_core::TriMesh) {
    let raised = m.positions.iter().filter(|p| p.z > 0.2).count();
    assert!(raised > 40, "{raised} raised vertices");
}

/// Updates `s` until it is idle, with `check` after every update; fails after `limit`.
pub fn settle_state(
    s: &mut EditorState,
    limit: std::time::Duration,
    mut check: impl FnMut(&EditorState),
) {
    let start = std::time::Instant::now();
    loop {
        s.update(false);
        check(s);
        if s.is_idle() {
            return;
        }
        assert!(
            start.elapsed() < limit,
            "the editor did not settle: {}",
            s.status
        );
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
}
